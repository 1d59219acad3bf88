//! The simulation loop: mesh → solver → re-mesh from the simulated geometries, until every increment keeps
//! good quads.
//!
//! Iteration k writes `DIR/iter_k/` (`mesh.inp`, `mesh.json`, the prepared deck `analysis.inp`), runs the solver
//! there, reads every converged increment's nodal displacements and judges each increment's deformed quads by
//! their min scaled Jacobian. It passes when the solver reached the full load (the deck's total time) and every
//! converged increment keeps min SJ ≥ `min_sj`. Otherwise the next mesh is the same request with `steps`: the
//! positions of the request's points at the converged increments (`transfer`), `steps_mode` optimize, so the
//! service builds one mesh valid at every one of those geometries. A solver that stopped early still hands its
//! converged increments on; when an earlier iteration got further, its later increments are kept too, so the
//! next mesh sees the whole load path known so far. At most `max_steps` increments, spread over the load,
//! become steps (multi-geometry meshing costs grow with the step count).
//!
//! The service never runs this: a solver is a local program, the loop is the CLI's and the library's.
//! The solver's word is never enough (it can finish through inverted elements): the judge is the quads.

pub mod ccx;
pub mod deck;
pub mod field;
pub mod judge;
pub mod transfer;

use crate::budget::Budget;
use crate::io::svg::Layers;
use crate::io::Export;
use crate::mesh::geom::P2;
use crate::pipeline::{self, Limits, Meshed};
use crate::quality::scaled_jacobians;
use crate::request::{Geometry, MeshRequest, StepsMode};
use judge::deformed;
use serde::Serialize;
use std::path::Path;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// The loop's parameters; `Default` is the CLI's defaults.
#[derive(Debug, Clone)]
pub struct LoopSettings {
    /// Every converged increment must keep its quads' min scaled Jacobian at least this (default 0.3).
    pub min_sj: f64,
    /// Iterations at most, the first mesh included (default 4).
    pub max_iterations: usize,
    /// The solver command, called as `CMD -i analysis` in the iteration's directory (default `ccx`).
    pub solver: String,
    /// A solver run longer than this is stopped and counts as a failed iteration (default 30 min).
    pub solver_timeout: Duration,
    /// Increments handed to the next mesh as steps, at most (default 8: the multi-geometry mesh's cost grows
    /// with the steps, and neighbouring increments of a smooth load path add little).
    pub max_steps: usize,
    /// The deadline of each meshing call (default 5 min, the CLI's `mesh`).
    pub mesh_deadline: Duration,
}

impl Default for LoopSettings {
    fn default() -> Self {
        LoopSettings {
            min_sj: 0.3,
            max_iterations: 4,
            solver: "ccx".into(),
            solver_timeout: Duration::from_secs(1800),
            max_steps: 8,
            mesh_deadline: Duration::from_secs(300),
        }
    }
}

/// One iteration as `report.json` lists it.
#[derive(Debug, Clone, Serialize)]
pub struct IterationReport {
    pub dir: String,
    pub quads: usize,
    pub algorithm: String,
    /// The solver exited 0 with "Job finished" and no *ERROR.
    pub solver_finished: bool,
    /// Load fraction reached: the last converged increment's total time over the deck's total time.
    pub fraction: f64,
    /// Converged increments read from the `.dat` file.
    pub increments: usize,
    /// The lowest min scaled Jacobian of the deformed quads over the converged increments (None: none converged).
    pub worst_sj: Option<f64>,
    /// The increment (1-based) where it is lowest.
    pub worst_increment: Option<usize>,
    /// The first increment (1-based) whose deformed boundary crosses itself: the rubber passed through itself
    /// (the deck models no self-contact there). Such an iteration does not pass, and only the increments
    /// before it shape the next mesh.
    pub self_crossing_increment: Option<usize>,
    /// Steps (simulated geometries) the mesh was built for; 0 for the first mesh.
    pub mesh_steps: usize,
    pub passed: bool,
    pub message: String,
    /// Wall time of the iteration: meshing, solver and reading.
    pub seconds: f64,
}

/// `report.json`.
#[derive(Debug, Clone, Serialize)]
pub struct LoopReport {
    pub completed: bool,
    /// The best iteration: the one that passed, else the one that got furthest (load fraction, then worst min
    /// SJ). Re-meshing is not monotone (a mesh for nearly the same geometries can come out worse), so the answer
    /// is the best mesh seen, not the last.
    #[serde(rename = "final")]
    pub final_dir: Option<String>,
    pub min_sj: f64,
    pub iterations: Vec<IterationReport>,
    /// The final mesh drawn at its worst increment (file name in DIR).
    pub svg: Option<String>,
    pub seconds: f64,
}

/// Why the loop could not run: bad input (exit 2) or a failure of the machine (exit 1).
#[derive(Debug, Clone)]
pub enum LoopError {
    Input(String),
    Io(String),
}

impl std::fmt::Display for LoopError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            LoopError::Input(s) | LoopError::Io(s) => f.write_str(s),
        }
    }
}

fn io_err(what: &Path) -> impl Fn(std::io::Error) -> LoopError + '_ {
    move |e| LoopError::Io(format!("{}: {e}", what.display()))
}

/// The request's points as the steps list them: outer, holes, features; and how many lists are loops.
fn request_points(req: &MeshRequest) -> Result<(Vec<Vec<P2>>, usize), LoopError> {
    match &req.geometry {
        Geometry::Polygon {
            outer,
            holes,
            features,
            ..
        } => {
            let mut lists = vec![outer.clone()];
            lists.extend(holes.iter().cloned());
            let loops = lists.len();
            lists.extend(features.iter().cloned());
            Ok((lists, loops))
        }
        _ => Err(LoopError::Input(
            "the loop re-meshes a polygon or DXF request (geometry.type \"polygon\" or \"dxf\"): the \
             simulated geometries are given as positions of the section's points"
                .into(),
        )),
    }
}

/// A simulated geometry: the request's points at one converged increment, its load fraction, and the simulated
/// mesh with its displacement there (the interior motion the next mesh follows).
#[derive(Debug, Clone)]
struct Geometry2 {
    fraction: f64,
    points: Vec<[f64; 2]>,
    field: Option<(Arc<field::MeshField>, Arc<Vec<P2>>)>,
}

/// The min scaled Jacobian of the deformed quads at each increment, and the first increment whose deformed
/// boundary crosses itself (None: none does).
fn judge_all(m: &Meshed, incs: &[ccx::Increment]) -> (Vec<f64>, Option<usize>) {
    let loops = m
        .chains
        .iter()
        .filter(|c| c.closed)
        .map(|c| c.vertices.clone())
        .collect::<Vec<_>>();
    let mut crossing = None;
    let sj = incs
        .iter()
        .enumerate()
        .map(|(k, inc)| {
            let v = deformed(&m.answer.vertices, &inc.u);
            if crossing.is_none() && judge::loops_cross(&v, &loops) {
                crossing = Some(k);
            }
            judge::min_sj(&v, &m.answer.quads)
        })
        .collect();
    (sj, crossing)
}

/// At most `max` of `g` (sorted by fraction), spread evenly over the list, the last always kept.
fn spread(g: &[Geometry2], max: usize) -> Vec<Geometry2> {
    if g.len() <= max || max < 2 {
        return g.iter().rev().take(max.max(1)).rev().cloned().collect();
    }
    (0..max)
        .map(|i| g[(i * (g.len() - 1) + (max - 1) / 2) / (max - 1)].clone())
        .collect()
}

/// The mesh of iteration k: the request itself, or the request with the simulated geometries as steps.
fn mesh_request(req: &MeshRequest, steps: &[Geometry2]) -> MeshRequest {
    let mut r = req.clone();
    if !steps.is_empty() {
        r.steps = Some(steps.iter().map(|g| g.points.clone()).collect());
        let mut o = r.options.take().unwrap_or_default();
        o.steps_mode = Some(StepsMode::Optimize);
        r.options = Some(o);
    }
    r
}

/// The mesh of an iteration: the request, or the request with the simulated geometries as steps whose interior
/// follows the simulated displacement fields.
fn mesh_for(
    req: &MeshRequest,
    steps: &[Geometry2],
    limits: &Limits,
    budget: &Budget,
) -> crate::problem::Result<Meshed> {
    let r = mesh_request(req, steps);
    let fields: Option<Vec<_>> = steps
        .iter()
        .map(|g| g.field.as_ref().map(|(f, u)| (f.clone(), u.to_vec())))
        .collect();
    match fields {
        Some(f) if !f.is_empty() => {
            pipeline::mesh_moving(&r, limits, budget, &field::SimulatedMotion { steps: f })
        }
        _ => pipeline::mesh(&r, limits, budget),
    }
}

/// The increment (0-based) of the lowest min SJ, and that value; the first one on ties.
fn worst_of(sj: &[f64]) -> (Option<usize>, Option<f64>) {
    sj.iter()
        .enumerate()
        .fold(None, |acc: Option<(usize, f64)>, (i, &v)| match acc {
            Some((_, w)) if w <= v => acc,
            _ => Some((i, v)),
        })
        .unzip()
}

/// An iteration's mesh files: the deck the analysis includes and the service's JSON answer.
fn write_mesh(m: &Meshed, dir: &Path) -> Result<(), LoopError> {
    let write = |name: &str, bytes: &[u8]| {
        let p = dir.join(name);
        std::fs::write(&p, bytes).map_err(io_err(&p))
    };
    write(
        deck::MESH_INCLUDE,
        crate::io::inp::write_inp(&m.export()).as_bytes(),
    )?;
    write("mesh.json", &m.answer.to_json().unwrap_or_default())
}

/// What one solver run gave: the judged increments and the geometries for the next mesh.
struct Solved {
    run: ccx::SolverRun,
    incs: Vec<ccx::Increment>,
    sj: Vec<f64>,
    fraction: f64,
    /// The first increment (0-based) whose deformed boundary crosses itself.
    crossing: Option<usize>,
}

fn solve(
    m: &Meshed,
    dir: &Path,
    deck: &deck::PreparedDeck,
    s: &LoopSettings,
) -> Result<Solved, LoopError> {
    let p = dir.join("analysis.inp");
    std::fs::write(&p, deck.text.as_bytes()).map_err(io_err(&p))?;
    let run = ccx::run(&s.solver, dir, "analysis", s.solver_timeout)
        .map_err(|e| LoopError::Io(e.to_string()))?;
    let dat = std::fs::read_to_string(dir.join("analysis.dat")).unwrap_or_default();
    let incs = ccx::increments(&dat, m.answer.vertices.len());
    let (sj, crossing) = judge_all(m, &incs);
    let fraction = incs.last().map_or(0.0, |i| i.time / deck.total_time);
    Ok(Solved {
        run,
        incs,
        sj,
        fraction,
        crossing,
    })
}

/// Runs the loop on `req` with the analysis deck `deck_text` (read from `deck_dir`), writing into `out`.
/// `progress` gets each iteration as it ends.
pub fn run(
    req: &MeshRequest,
    deck_text: &str,
    deck_dir: &Path,
    out: &Path,
    s: &LoopSettings,
    progress: &mut dyn FnMut(&IterationReport),
) -> Result<LoopReport, LoopError> {
    let t0 = Instant::now();
    let limits = Limits::default();
    let input_problem = |p: crate::problem::Problem| {
        LoopError::Input(serde_json::to_string_pretty(&p.body()).unwrap_or_else(|_| p.to_string()))
    };
    // a DXF drawing becomes its region's polygon once, so every iteration's steps keep its point order
    let polygon = pipeline::as_polygon(req, &limits).map_err(input_problem)?;
    let req = &polygon;
    let (lists, loops) = request_points(req)?;
    let deck = deck::prepare(deck_text, deck_dir).map_err(|e| LoopError::Input(e.to_string()))?;
    if !(s.min_sj > -1.0 && s.min_sj <= 1.0) || s.max_iterations == 0 {
        return Err(LoopError::Input(
            "--min-sj must lie in (-1, 1] and --max-iterations be at least 1".into(),
        ));
    }
    std::fs::create_dir_all(out).map_err(io_err(out))?;
    let mut report = LoopReport {
        completed: false,
        final_dir: None,
        min_sj: s.min_sj,
        iterations: Vec::new(),
        svg: None,
        seconds: 0.0,
    };
    // every simulated geometry known so far, by iteration
    let mut known: Vec<Vec<Geometry2>> = Vec::new();
    let mut steps: Vec<Geometry2> = Vec::new();
    let mut best: Option<(Score, Meshed, Option<Worst>)> = None;
    // each iteration's mesh fingerprint: a mesh met again would give the same run again
    let mut seen: Vec<(u64, String)> = Vec::new();
    for k in 0..s.max_iterations {
        let ti = Instant::now();
        let name = format!("iter_{k}");
        let dir = out.join(&name);
        std::fs::create_dir_all(&dir).map_err(io_err(&dir))?;
        let m = match mesh_for(req, &steps, &limits, &Budget::new(s.mesh_deadline)) {
            Ok(m) => m,
            Err(p) if k == 0 => return Err(input_problem(p)),
            Err(p) => {
                let it = failed_mesh(&name, steps.len(), &p.to_string(), ti);
                progress(&it);
                report.iterations.push(it);
                break;
            }
        };
        write_mesh(&m, &dir)?;
        if let Some(why) = not_worth_solving(&m, s.min_sj, &mut seen, &name) {
            let mut it = failed_mesh(&name, steps.len(), &why, ti);
            it.quads = m.answer.quads.len();
            it.algorithm = m.answer.diagnostics.algorithm.to_string();
            it.message = why;
            progress(&it);
            report.iterations.push(it);
            break;
        }
        let sol = solve(&m, &dir, &deck, s)?;
        let (worst_increment, worst_sj) = worst_of(&sol.sj);
        let full = sol.fraction >= 1.0 - 1e-9;
        let passed = sol.run.finished
            && full
            && sol.crossing.is_none()
            && worst_sj.is_some_and(|w| w >= s.min_sj);
        let message = verdict(&sol, worst_sj, s.min_sj, full);
        let it = IterationReport {
            dir: name.clone(),
            quads: m.answer.quads.len(),
            algorithm: m.answer.diagnostics.algorithm.to_string(),
            solver_finished: sol.run.finished,
            fraction: sol.fraction,
            increments: sol.incs.len(),
            worst_sj,
            worst_increment: worst_increment.map(|i| i + 1),
            self_crossing_increment: sol.crossing.map(|i| i + 1),
            mesh_steps: steps.len(),
            passed,
            message,
            seconds: ti.elapsed().as_secs_f64(),
        };
        progress(&it);
        report.iterations.push(it);
        let worst = worst_increment.map(|i| Worst {
            increment: i + 1,
            verts: deformed(&m.answer.vertices, &sol.incs[i].u),
            time: sol.incs[i].time,
        });
        let geoms = simulated(&m, &sol, &lists, loops, deck.total_time);
        let score = (passed, sol.fraction, worst_sj.unwrap_or(f64::NEG_INFINITY));
        if best.as_ref().is_none_or(|(b, ..)| better(score, *b)) {
            report.final_dir = Some(name);
            best = Some((score, m, worst));
        }
        if passed {
            report.completed = true;
            break;
        }
        if geoms.is_empty() {
            // nothing converged: the next mesh would be the same one
            if let Some(it) = report.iterations.last_mut() {
                it.message
                    .push_str("; no converged increment to re-mesh from, the loop stops");
            }
            break;
        }
        known.push(geoms);
        steps = spread(&load_path(&known), s.max_steps);
    }
    if let Some((_, m, Some(w))) = &best {
        let file = "final_worst.svg";
        let p = out.join(file);
        std::fs::write(&p, worst_svg(m, w)).map_err(io_err(&p))?;
        report.svg = Some(file.into());
    }
    report.seconds = t0.elapsed().as_secs_f64();
    let p = out.join("report.json");
    let text = serde_json::to_string_pretty(&report).map_err(|e| LoopError::Io(e.to_string()))?;
    std::fs::write(&p, text + "\n").map_err(io_err(&p))?;
    Ok(report)
}

/// An iteration's (passed, load fraction, worst min SJ).
type Score = (bool, f64, f64);

/// Whether an iteration's score beats another's, in that order.
fn better(a: Score, b: Score) -> bool {
    if a.0 != b.0 {
        return a.0;
    }
    if (a.1 - b.1).abs() > 1e-9 {
        return a.1 > b.1;
    }
    a.2 > b.2
}

fn failed_mesh(name: &str, steps: usize, why: &str, t: Instant) -> IterationReport {
    IterationReport {
        dir: name.into(),
        quads: 0,
        algorithm: String::new(),
        solver_finished: false,
        fraction: 0.0,
        increments: 0,
        worst_sj: None,
        worst_increment: None,
        self_crossing_increment: None,
        mesh_steps: steps,
        passed: false,
        message: format!("no mesh for the simulated geometries: {why}"),
        seconds: t.elapsed().as_secs_f64(),
    }
}

fn verdict(sol: &Solved, worst: Option<f64>, min_sj: f64, full: bool) -> String {
    let mut why = Vec::new();
    if let Some(m) = &sol.run.message {
        why.push(m.clone());
    }
    if !full {
        why.push(format!("load fraction {:.3} reached", sol.fraction));
    }
    if let Some(k) = sol.crossing {
        why.push(format!(
            "the deformed boundary crosses itself from increment {} (load {:.3}): the section passes through itself \
             where the deck has no self-contact",
            k + 1,
            sol.fraction_at(k)
        ));
    }
    match worst {
        None => why.push("no converged increment".into()),
        Some(w) if w < min_sj => why.push(format!("min SJ {w:.3} < {min_sj}")),
        Some(_) => {}
    }
    if why.is_empty() {
        format!("full load, every increment keeps min SJ >= {min_sj}")
    } else {
        why.join("; ")
    }
}

impl Solved {
    fn fraction_at(&self, k: usize) -> f64 {
        if self.incs.is_empty() || self.fraction <= 0.0 {
            return 0.0;
        }
        let last = self.incs[self.incs.len() - 1].time;
        self.incs
            .get(k)
            .map_or(0.0, |i| i.time / last * self.fraction)
    }
}

/// Why a new mesh is not worth a solver run: it starts below `min_sj` (no increment can do better than the
/// undeformed mesh, in practice), or it is a mesh an earlier iteration already ran. None: solve it.
fn not_worth_solving(
    m: &Meshed,
    min_sj: f64,
    seen: &mut Vec<(u64, String)>,
    name: &str,
) -> Option<String> {
    use std::hash::{Hash, Hasher};
    let mut h = std::collections::hash_map::DefaultHasher::new();
    m.answer.quads.hash(&mut h);
    for p in &m.answer.vertices {
        p[0].to_bits().hash(&mut h);
        p[1].to_bits().hash(&mut h);
    }
    let fp = h.finish();
    if let Some((_, other)) = seen.iter().find(|(f, _)| *f == fp) {
        return Some(format!(
            "the mesh for the simulated geometries is {other}'s again: the loop stops"
        ));
    }
    seen.push((fp, name.to_string()));
    let sj0 = judge::min_sj(&m.answer.vertices, &m.answer.quads);
    (sj0 < min_sj).then(|| {
        format!(
            "the mesh for the simulated geometries ({}, {} quads) starts at min SJ {sj0:.3} < {min_sj} before \
             any load: not solved, the loop stops",
            m.answer.diagnostics.algorithm,
            m.answer.quads.len()
        )
    })
}

/// The request's points at every converged increment of this run.
fn simulated(
    m: &Meshed,
    sol: &Solved,
    lists: &[Vec<P2>],
    loops: usize,
    total: f64,
) -> Vec<Geometry2> {
    let refs: Vec<&[P2]> = lists.iter().map(Vec::as_slice).collect();
    let mesh_field = Arc::new(field::MeshField::new(&m.answer.vertices, &m.answer.quads));
    sol.incs
        .iter()
        .take(sol.crossing.unwrap_or(usize::MAX))
        .filter_map(|inc| {
            let d = transfer::point_displacements(
                &refs,
                loops,
                &m.answer.boundary,
                &m.answer.vertices,
                &inc.u,
            )?;
            let points = lists
                .iter()
                .flatten()
                .zip(&d)
                .map(|(p, u)| [p[0] + u[0], p[1] + u[1]])
                .collect();
            Some(Geometry2 {
                fraction: inc.time / total,
                points,
                field: Some((mesh_field.clone(), Arc::new(inc.u.clone()))),
            })
        })
        .collect()
}

/// The load path known so far: the latest run's geometries, then those of earlier runs beyond its reach.
fn load_path(known: &[Vec<Geometry2>]) -> Vec<Geometry2> {
    let Some(latest) = known.last() else {
        return Vec::new();
    };
    let mut path = latest.clone();
    let mut reach = path.last().map_or(0.0, |g| g.fraction);
    for earlier in known.iter().rev().skip(1) {
        let beyond: Vec<_> = earlier
            .iter()
            .filter(|g| g.fraction > reach + 1e-9)
            .cloned()
            .collect();
        if let Some(l) = beyond.last() {
            reach = l.fraction;
            path.extend(beyond);
        }
    }
    path
}

/// An iteration's worst increment: its number (1-based), the deformed vertices and its total time.
struct Worst {
    increment: usize,
    verts: Vec<P2>,
    time: f64,
}

fn worst_svg(m: &Meshed, w: &Worst) -> Vec<u8> {
    let mut a = m.answer.clone();
    a.vertices.clone_from(&w.verts);
    a.steps.clear();
    a.name = Some(format!(
        "{} at increment {} (time {:.3})",
        m.answer.name.as_deref().unwrap_or("mesh"),
        w.increment,
        w.time
    ));
    let sj = scaled_jacobians(&a.vertices, &a.quads);
    let mut chains = m.chains.clone();
    for c in &mut chains {
        c.input.clear();
    }
    let e = Export {
        answer: &a,
        chains,
        corners: m.corners.clone(),
        scaled_jacobian: sj,
        irregular: m.irregular.clone(),
        element: m.element,
    };
    let layers = Layers {
        mesh: true,
        field: None,
        uv: None,
    };
    crate::io::svg::write_svg(&e, &layers).into_bytes()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn g(f: f64) -> Geometry2 {
        Geometry2 {
            fraction: f,
            points: vec![[f, 0.0]],
            field: None,
        }
    }

    #[test]
    fn the_load_path_keeps_what_an_earlier_run_reached_beyond_the_latest() {
        let known = vec![vec![g(0.2), g(0.4), g(0.7)], vec![g(0.1), g(0.5)]];
        let f: Vec<f64> = load_path(&known).iter().map(|g| g.fraction).collect();
        assert_eq!(f, [0.1, 0.5, 0.7]);
    }

    #[test]
    fn the_best_iteration_passed_else_got_furthest_else_kept_the_best_quads() {
        assert!(better((true, 1.0, 0.31), (false, 1.0, 0.9)));
        assert!(better((false, 0.8, -0.5), (false, 0.6, 0.9)));
        assert!(better((false, 1.0, 0.42), (false, 1.0, 0.33)));
        assert!(!better((false, 1.0, 0.30), (false, 1.0, 0.42)));
    }

    #[test]
    fn spread_keeps_the_first_and_the_last_and_at_most_max() {
        let all: Vec<_> = (1..=20).map(|i| g(f64::from(i) / 20.0)).collect();
        let s = spread(&all, 5);
        assert_eq!(s.len(), 5);
        assert!((s[0].fraction - 0.05).abs() < 1e-12 && (s[4].fraction - 1.0).abs() < 1e-12);
        assert_eq!(spread(&all[..3], 5).len(), 3);
    }
}
