//! `quadmesh bench DIR`: every case file in DIR through the library call, with quadcover (the default, falling
//! back to tri-split when it must) and with the tri-split baseline; per-case figures and stage times (median of
//! the repetitions), then the summary table (valid meshes without fallback, median min scaled
//! Jacobian, median irregular vertices, median time).

pub mod corpus;
pub mod gates;
pub mod scale;
pub mod seamless;

use crate::budget::Budget;
use crate::pipeline::{self, Limits};
use crate::request::{Algorithm, MeshRequest};
pub(crate) use gates::median;
use gates::{CaseFigures, Gates, ON_BOUNDARY};
use std::fmt::Write;
use std::path::Path;
use std::time::{Duration, Instant};

/// Meshes `r` `repeat` times: the last answer and the median time in ms, or the first error's detail.
fn mesh_repeated(r: &MeshRequest, repeat: usize) -> Result<(pipeline::Meshed, f64), String> {
    let mut times = Vec::new();
    let mut last = None;
    for _ in 0..repeat.max(1) {
        let t0 = Instant::now();
        let m = pipeline::mesh(
            r,
            &Limits::default(),
            &Budget::new(Duration::from_secs(300)),
        )
        .map_err(|p| p.detail)?;
        times.push(t0.elapsed().as_secs_f64() * 1e3);
        last = Some(m);
    }
    let m = last.ok_or_else(|| "no run".to_string())?;
    Ok((m, median(&mut times)))
}

#[derive(Default)]
struct Column {
    ok: usize,
    sj: Vec<f64>,
    irr: Vec<f64>,
    ms: Vec<f64>,
}

/// A bench run's printed report and the gates it failed (empty: every gate held).
#[derive(Debug, Clone)]
pub struct BenchOutcome {
    pub text: String,
    pub failed: Vec<String>,
}

/// quads / (area / h²), with the area of the answer's quads.
pub(crate) fn density(a: &crate::request::MeshAnswer) -> f64 {
    let h = a.diagnostics.target_edge_length;
    let area: f64 = a
        .quads
        .iter()
        .map(|qq| crate::mesh::geom::loop_area(&qq.map(|i| a.vertices[i as usize])))
        .sum();
    a.quads.len() as f64 / (area / (h * h))
}

/// The gates' view of a quadcover answer (a fallback answer is not valid).
pub(crate) fn case_figures(
    name: &str,
    req: &MeshRequest,
    a: &crate::request::MeshAnswer,
) -> CaseFigures {
    let q = &a.quality;
    CaseFigures {
        name: name.to_string(),
        valid: a.diagnostics.algorithm == Algorithm::Quadcover
            && a.diagnostics.fallback_reason.is_none()
            && q.figures.inverted == 0
            && q.figures.flat == 0
            && q.boundary_hausdorff_rel <= ON_BOUNDARY,
        min_sj: q.figures.min_scaled_jacobian,
        irregular: (q.irregular_interior + q.irregular_boundary) as f64,
        density: density(a),
        graded: req
            .options
            .as_ref()
            .and_then(|o| o.sizes.as_ref())
            .is_some_and(|s| !s.is_empty()),
        max_edge_ratio: q.figures.max_edge_ratio,
        min_edge_rel: q.min_edge_rel,
    }
}

/// The figures of a case that gave no quadcover answer: invalid, and NaN wherever a figure is missing.
pub(crate) fn missing_figures(name: &str) -> CaseFigures {
    CaseFigures {
        name: name.to_string(),
        valid: false,
        min_sj: f64::NAN,
        irregular: f64::NAN,
        density: f64::NAN,
        graded: false,
        max_edge_ratio: f64::NAN,
        min_edge_rel: f64::NAN,
    }
}

pub fn case_files(dir: &Path) -> Result<Vec<std::path::PathBuf>, String> {
    let mut files: Vec<_> = std::fs::read_dir(dir)
        .map_err(|e| format!("{}: {e}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.extension().is_some_and(|x| x == "json")
                && !p.to_string_lossy().ends_with(".meta.json")
        })
        .collect();
    files.sort();
    Ok(files)
}

/// `quadmesh bench DIR`: the per-case table, then the summary (see the module doc), checked against `gates`.
pub fn run(dir: &Path, repeat: usize, gates: &Gates) -> Result<BenchOutcome, String> {
    let files = case_files(dir)?;
    let mut out = String::new();
    write_header(&mut out, dir, files.len(), repeat);
    let mut qc = Column::default();
    let mut ts = Column::default();
    let mut figures = Vec::new();
    for f in &files {
        let body = std::fs::read(f).map_err(|e| format!("{}: {e}", f.display()))?;
        let req: MeshRequest = match pipeline::parse_request(&body) {
            Ok(r) => r,
            Err(p) => {
                let _ = writeln!(out, "{:<20} parse error: {}", f.display(), p.detail);
                figures.push(missing_figures(&f.display().to_string()));
                continue;
            }
        };
        let name = req.name.clone().unwrap_or_else(|| {
            f.file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default()
        });
        let mut parts = [String::new(), String::new()];
        let mut fallback = String::new();
        for (k, algo) in [Algorithm::Quadcover, Algorithm::TriSplit]
            .into_iter()
            .enumerate()
        {
            let mut r = req.clone();
            let mut o = r.options.clone().unwrap_or_default();
            o.algorithm = Some(algo);
            r.options = Some(o);
            let (last, ms) = match mesh_repeated(&r, repeat) {
                Ok(x) => x,
                Err(detail) => {
                    parts[k] = format!("error: {detail} ");
                    if k == 0 {
                        figures.push(missing_figures(&name));
                    }
                    continue;
                }
            };
            let col = if k == 0 { &mut qc } else { &mut ts };
            let irr = col.add(&last.answer, ms);
            if k == 0 {
                (parts[0], fallback) = quadcover_part(&last.answer, irr, ms);
                figures.push(case_figures(&name, &r, &last.answer));
            } else {
                parts[1] = baseline_part(&last.answer, irr, ms);
            }
        }
        let _ = writeln!(out, "{name:<20} {} | {} | {fallback}", parts[0], parts[1]);
    }
    write_summary(&mut out, files.len(), &mut qc, &mut ts);
    write_quadcover_summary(&mut out, &figures);
    let failed = gates.check(&figures);
    Ok(BenchOutcome { text: out, failed })
}

/// The quadcover figures the gates read: valid meshes on the boundary, density range, edge ratios.
fn write_quadcover_summary(out: &mut String, figures: &[CaseFigures]) {
    let n = figures.len();
    let on = figures.iter().filter(|c| c.valid).count();
    let mut d: Vec<f64> = figures
        .iter()
        .filter(|c| !c.graded && c.density.is_finite())
        .map(|c| c.density)
        .collect();
    let lo = d.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = d.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let med = median(&mut d);
    let _ = writeln!(out);
    let _ = writeln!(
        out,
        "quadcover: {on} / {n} valid quadcover meshes within {ON_BOUNDARY} h of the boundary; quads / (area/h²) {lo:.3}-{hi:.3} (median {med:.3}, {} cases without options.sizes)",
        d.len()
    );
    // the cases that gave a quadcover answer (a missing one is NaN)
    let mut edge: Vec<f64> = figures
        .iter()
        .map(|c| c.max_edge_ratio)
        .filter(|x| !x.is_nan())
        .collect();
    let emax = edge.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let emed = median(&mut edge);
    let smin = figures
        .iter()
        .map(|c| c.min_edge_rel)
        .filter(|x| !x.is_nan())
        .fold(f64::INFINITY, f64::min);
    let _ = writeln!(
        out,
        "quadcover: max edge ratio per mesh: median {emed:.2}, max {emax:.2}; shortest edge / h: min {smin:.3}"
    );
}

/// The title line and the column heads.
fn write_header(out: &mut String, dir: &Path, cases: usize, repeat: usize) {
    let cores = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1);
    let _ = writeln!(
        out,
        "# quadmesh bench: {} cases in {}, median of {repeat} runs, {cores} cores",
        cases,
        dir.display()
    );
    let _ = writeln!(
        out,
        "{:<20} {:<10} {:>6} {:>7} {:>6} {:>6} {:>5} {:>6} {:>8} | {:<9} {:>6} {:>6} {:>5} {:>8} | stage ms (quadcover run) | fallback",
        "case", "algorithm", "quads", "q/A/h2", "minSJ", "meanSJ", "irreg", "hd/h", "ms", "baseline", "quads", "minSJ", "irreg", "ms"
    );
}

impl Column {
    /// Counts an answer meshed in `ms` into the column; its irregular vertices.
    fn add(&mut self, a: &crate::request::MeshAnswer, ms: f64) -> f64 {
        let q = &a.quality;
        let irr = (q.irregular_interior + q.irregular_boundary) as f64;
        let valid = q.figures.inverted == 0
            && q.figures.flat == 0
            && a.diagnostics.fallback_reason.is_none();
        if valid {
            self.ok += 1;
        }
        self.sj.push(q.figures.min_scaled_jacobian);
        self.irr.push(irr);
        self.ms.push(ms);
        irr
    }
}

/// The quadcover columns of a case's row, and its stage times and fallback reason.
fn quadcover_part(a: &crate::request::MeshAnswer, irr: f64, ms: f64) -> (String, String) {
    let q = &a.quality;
    let part = format!(
        "{:<10} {:>6} {:>7.2} {:>6.3} {:>6.3} {:>5} {:>6.3} {:>8.1}",
        a.diagnostics.algorithm,
        a.quads.len(),
        density(a),
        q.figures.min_scaled_jacobian,
        q.figures.mean_scaled_jacobian,
        irr,
        q.boundary_hausdorff_rel,
        ms
    );
    // stage times of the last run, then the fallback reason if any
    let stages: Vec<String> = a
        .timings_ms
        .iter()
        .filter(|(_, &v)| v >= 0.05)
        .map(|(k, v)| format!("{k}={v:.1}"))
        .collect();
    let fallback = format!(
        "{}{}",
        stages.join(" "),
        a.diagnostics
            .fallback_reason
            .as_ref()
            .map(|r| format!(" | fallback: {r}"))
            .unwrap_or_default()
    );
    (part, fallback)
}

/// The tri-split baseline columns of a case's row.
fn baseline_part(a: &crate::request::MeshAnswer, irr: f64, ms: f64) -> String {
    let q = &a.quality;
    format!(
        "{:<9} {:>6} {:>6.3} {:>5} {:>8.1}",
        "tri-split",
        a.quads.len(),
        q.figures.min_scaled_jacobian,
        irr,
        ms
    )
}

/// The summary table over `n` cases.
fn write_summary(out: &mut String, n: usize, qc: &mut Column, ts: &mut Column) {
    let _ = writeln!(out);
    let _ = writeln!(
        out,
        "| | quadcover (default, with fallback) | tri-split baseline |"
    );
    let _ = writeln!(out, "|---|---|---|");
    let _ = writeln!(
        out,
        "| all-quad valid meshes without fallback | {} / {n} | {} / {n} |",
        qc.ok, ts.ok
    );
    let _ = writeln!(
        out,
        "| median of per-shape min scaled Jacobian | {:.3} | {:.3} |",
        median(&mut qc.sj),
        median(&mut ts.sj)
    );
    let _ = writeln!(
        out,
        "| median irregular vertices per shape | {:.0} | {:.0} |",
        median(&mut qc.irr),
        median(&mut ts.irr)
    );
    let _ = writeln!(
        out,
        "| median meshing time (library call) | {:.1} ms | {:.1} ms |",
        median(&mut qc.ms),
        median(&mut ts.ms)
    );
}

/// `quadmesh bench --deform DIR`: every case with steps, single-geometry (`steps_mode` evaluate) beside
/// multi-geometry (optimize): quads, worst min scaled Jacobian over the steps and its step, first flat or inverted
/// step, time (median of `repeat` runs).
pub fn run_deform(dir: &Path, repeat: usize) -> Result<String, String> {
    use crate::request::StepsMode;
    let files = case_files(dir)?;
    let mut out = String::new();
    let _ = writeln!(
        out,
        "# quadmesh bench --deform: {} cases in {}, median of {repeat} runs",
        files.len(),
        dir.display()
    );
    let _ = writeln!(
        out,
        "{:<16} {:<9} {:<10} {:>6} {:>8} {:>5} {:>6} {:>8}",
        "case", "mode", "algorithm", "quads", "worstSJ", "step", "flat@", "ms"
    );
    for f in &files {
        let body = std::fs::read(f).map_err(|e| format!("{}: {e}", f.display()))?;
        let req: MeshRequest = match pipeline::parse_request(&body) {
            Ok(r) => r,
            Err(p) => {
                let _ = writeln!(out, "{:<16} parse error: {}", f.display(), p.detail);
                continue;
            }
        };
        let name = req.name.clone().unwrap_or_else(|| {
            f.file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default()
        });
        for mode in [StepsMode::Evaluate, StepsMode::Optimize] {
            let mut r = req.clone();
            let mut o = r.options.clone().unwrap_or_default();
            o.steps_mode = Some(mode);
            r.options = Some(o);
            let label = if mode == StepsMode::Evaluate {
                "evaluate"
            } else {
                "optimize"
            };
            let (m, ms) = match mesh_repeated(&r, repeat) {
                Ok(x) => x,
                Err(detail) => {
                    let _ = writeln!(out, "{name:<16} {label:<9} error: {detail}");
                    continue;
                }
            };
            let a = &m.answer;
            let per = a.quality.per_step.clone().unwrap_or_default();
            // the quality report names the worst step
            let worst = per
                .iter()
                .find(|s| Some(s.step) == a.quality.worst_step)
                .map(|s| (s.figures.min_scaled_jacobian, s.step));
            let flat = per
                .iter()
                .find(|s| s.figures.flat > 0 || s.figures.inverted > 0)
                .map_or("-".to_string(), |s| s.step.to_string());
            let (w, ws) = worst.unwrap_or((f64::NAN, 0));
            let _ = writeln!(
                out,
                "{name:<16} {label:<9} {:<10} {:>6} {:>8.4} {:>5} {:>6} {:>8.0}{}",
                a.diagnostics.algorithm,
                a.quads.len(),
                w,
                ws,
                flat,
                ms,
                a.diagnostics
                    .fallback_reason
                    .as_ref()
                    .map_or(String::new(), |r| format!("  fallback: {r}"))
            );
        }
    }
    Ok(out)
}
