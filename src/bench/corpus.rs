//! `quadmesh bench DIR --corpus`: every case of a large corpus (for example `corpus.py DIR --seeds 0 1000`) meshed
//! once with quadcover, on a few worker threads; per-case outcome lines, the summary figures, and the failure
//! taxonomy — for every case that is not a valid quadcover mesh on the boundary, the stage and the cause, and for
//! flipped triangles where they are: at a boundary chain far below h between two corners, at a sharp tip, in a thin
//! part, at stacked singularities or elsewhere.

use crate::budget::Budget;
use crate::mesh::geom::{dist, loop_area as signed_area};
use crate::pipeline::{self, Limits};
use crate::problem::ProblemKind;
use crate::request::diagnostics::FailureCause;
use crate::request::{Algorithm, Geometry, MeshAnswer, MeshRequest, Pt};
use std::collections::BTreeMap;
use std::fmt::Write;
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use super::gates::{CaseFigures, Gates, ON_BOUNDARY};
/// The class of a valid quadcover mesh on the boundary.
const OK: &str = "ok";
/// A flip within this many h of an input corner of less than `SHARP_DEG` is at a sharp tip.
const TIP_RADIUS: f64 = 2.0;
const SHARP_DEG: f64 = 45.0;
/// A flip within `TIP_RADIUS`·h of the ends of a boundary chain shorter than this many h between two corners is at
/// a micro chain: a chain far below h, which both corners make the integer grid map resolve.
const MICRO_CHAIN: f64 = 0.1;
/// A flip where the domain is thinner than this many h is in a thin part.
const THIN: f64 = 2.0;
/// A flip with two singularities within this many h is at stacked singularities.
const STACK_RADIUS: f64 = 1.5;

/// One case's result.
struct Outcome {
    name: String,
    /// The taxonomy class ("ok" for a valid quadcover mesh on the boundary).
    class: String,
    quads: usize,
    sj: f64,
    /// What the sharpest corner allows: min over corners of sin(θ/n), n = max(1, round(θ/90°)).
    cap: f64,
    irregular: usize,
    hd: f64,
    ms: f64,
    quadcover: bool,
    /// The variant and refinement retries of the quadcover mesh ("v0 r1").
    attempt: String,
    /// Quad chords split lengthwise to fit the boundary (`diagnostics.post_processing.chord_splits`).
    splits: usize,
    /// Wall time by stage over every attempt of the request (the answer's `timings_ms`).
    stage_ms: BTreeMap<String, f64>,
    /// What the gates read.
    figures: CaseFigures,
}

/// Meshes every case with `workers` threads (each job's deadline `deadline`), reports (see the module doc) and
/// checks the report against `gates` (the CI corpus smoke: `min_valid`).
pub fn run(
    dir: &Path,
    workers: usize,
    deadline: Duration,
    gates: &Gates,
) -> Result<super::BenchOutcome, String> {
    let files = super::case_files(dir)?;
    let next = AtomicUsize::new(0);
    let results = Mutex::new(Vec::new());
    let started = Instant::now();
    std::thread::scope(|s| {
        for _ in 0..workers.max(1) {
            s.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some(f) = files.get(i) else { break };
                let o = mesh_case(f, deadline);
                if let Ok(mut r) = results.lock() {
                    r.push(o);
                }
            });
        }
    });
    let wall = started.elapsed().as_secs_f64();
    let mut out = results.into_inner().map_err(|e| e.to_string())?;
    out.sort_by(|a, b| a.name.cmp(&b.name));
    let text = report(&out, workers, wall);
    let figures: Vec<CaseFigures> = out.iter().map(|o| o.figures.clone()).collect();
    let failed = gates.check(&figures);
    Ok(super::BenchOutcome { text, failed })
}

fn mesh_case(path: &Path, deadline: Duration) -> Outcome {
    let name = path
        .file_stem()
        .map(|s| s.to_string_lossy().to_string())
        .unwrap_or_default();
    let mut o = Outcome {
        figures: super::missing_figures(&name),
        name,
        class: String::new(),
        quads: 0,
        sj: f64::NAN,
        cap: f64::NAN,
        irregular: 0,
        hd: f64::NAN,
        ms: 0.0,
        quadcover: false,
        attempt: String::new(),
        splits: 0,
        stage_ms: BTreeMap::new(),
    };
    let req = match std::fs::read(path)
        .map_err(|e| e.to_string())
        .and_then(|b| pipeline::parse_request(&b).map_err(|p| p.detail))
    {
        Ok(r) => r,
        Err(e) => {
            o.class = format!("unreadable: {e}");
            return o;
        }
    };
    o.cap = corner_cap(&req);
    let t0 = Instant::now();
    let res = pipeline::mesh(&req, &Limits::default(), &Budget::new(deadline));
    o.ms = t0.elapsed().as_secs_f64() * 1e3;
    match res {
        Err(p) => {
            o.class = match p.kind {
                ProblemKind::DeadlineExceeded => "deadline".into(),
                k if p.status() < 500 => format!("refused: {}", k.slug()),
                _ => "internal error".into(),
            };
        }
        Ok(m) => {
            let a = &m.answer;
            let q = &a.quality;
            o.figures = super::case_figures(&o.name, &req, a);
            o.quads = q.quads;
            o.sj = q.figures.min_scaled_jacobian;
            o.irregular = q.irregular_interior + q.irregular_boundary;
            o.hd = q.boundary_hausdorff_rel;
            o.quadcover = a.diagnostics.algorithm == Algorithm::Quadcover;
            o.stage_ms = a.timings_ms.clone();
            if let Some(post) = &a.diagnostics.post_processing {
                o.splits = post.chord_splits;
            }
            if let Some(at) = &a.diagnostics.attempts {
                o.attempt = format!("v{} r{}", at.variant, at.refinement_retries);
            }
            o.class = if o.quadcover {
                if o.hd <= ON_BOUNDARY {
                    OK.into()
                } else {
                    format!("boundary deviation > {ON_BOUNDARY} h")
                }
            } else {
                failure_class(&req, a)
            };
        }
    }
    o
}

/// The class of a fallback answer from `diagnostics.quadcover_failure` and the input geometry.
fn failure_class(req: &MeshRequest, a: &MeshAnswer) -> String {
    let d = &a.diagnostics;
    let Some(f) = d.quadcover_failure.as_ref() else {
        return format!(
            "fallback: {}",
            d.fallback_reason.as_deref().unwrap_or("no reason")
        );
    };
    let h = d.target_edge_length;
    let place = || {
        let sing: Vec<Pt> = d.field.as_ref().map_or(Vec::new(), |fd| {
            fd.singularities.iter().map(|s| s.position).collect()
        });
        place_class(req, &f.at, &sing, h)
    };
    match f.cause {
        FailureCause::GridFlips => format!("quantization: flips {}", place()),
        FailureCause::SeamlessFlips => format!("integration: flips {}", place()),
        FailureCause::Extraction => {
            let r = d.fallback_reason.as_deref().unwrap_or("");
            let what = if r.contains("no face on its left") {
                "an interior edge without a face"
            } else if r.contains("sides, not 4") {
                "a face that is not a quad"
            } else {
                "inconsistent map"
            };
            format!("extraction: {what}")
        }
        FailureCause::Check => {
            let r = d.fallback_reason.as_deref().unwrap_or("");
            let what = if r.contains("not strictly convex") {
                "a flat or inverted corner"
            } else if r.contains("input corner") {
                "an input corner missed"
            } else if r.contains("from the input boundary") {
                "boundary beyond 0.25 h"
            } else {
                "other"
            };
            format!("check: {what}")
        }
        FailureCause::Error => format!("error in {}", f.stage),
    }
}

/// Where the failure points are, by the first that applies to any of them: at a micro chain, at a sharp tip, in a
/// thin part, at stacked singularities, elsewhere.
fn place_class(req: &MeshRequest, at: &[Pt], singularities: &[Pt], h: f64) -> &'static str {
    let Geometry::Polygon { outer, holes, .. } = &req.geometry else {
        return "(mesh input)";
    };
    let mut rings: Vec<Vec<Pt>> = vec![outer.clone()];
    rings.extend(holes.iter().cloned());
    for (k, r) in rings.iter_mut().enumerate() {
        // domain on the left: the outer loop counter-clockwise, holes clockwise
        let ccw = signed_area(r) > 0.0;
        if (k == 0) != ccw {
            r.reverse();
        }
    }
    let sharp: Vec<Pt> = rings
        .iter()
        .flat_map(|r| {
            (0..r.len()).filter_map(move |i| {
                let a = interior_angle(r, i);
                (a < SHARP_DEG.to_radians()).then_some(r[i])
            })
        })
        .collect();
    let segs: Vec<(Pt, Pt)> = rings
        .iter()
        .flat_map(|r| (0..r.len()).map(move |i| (r[i], r[(i + 1) % r.len()])))
        .collect();
    let micro = micro_chain_ends(&rings, corner_turn(req), h);
    if at
        .iter()
        .any(|p| micro.iter().any(|c| dist(*p, *c) <= TIP_RADIUS * h))
    {
        // the label states MICRO_CHAIN
        return "at a chain under 0.1 h between corners";
    }
    if at
        .iter()
        .any(|p| sharp.iter().any(|c| dist(*p, *c) <= TIP_RADIUS * h))
    {
        return "at a sharp tip";
    }
    if at.iter().any(|&p| thickness(&segs, p) < THIN * h) {
        return "in a thin part";
    }
    if at.iter().any(|p| {
        singularities
            .iter()
            .filter(|s| dist(*p, **s) <= STACK_RADIUS * h)
            .count()
            >= 2
    }) {
        return "at stacked singularities";
    }
    "elsewhere"
}

/// The turning angle (radians) above which a ring vertex is a corner: the request's `corner_angle_deg` or the
/// default.
fn corner_turn(req: &MeshRequest) -> f64 {
    req.options
        .as_ref()
        .and_then(|o| o.corner_angle_deg)
        .unwrap_or(crate::request::settings::DEFAULT_CORNER_ANGLE_DEG)
        .to_radians()
}

/// The end corners of every ring chain (run of segments between consecutive corners) shorter than `MICRO_CHAIN`·h.
fn micro_chain_ends(rings: &[Vec<Pt>], turn: f64, h: f64) -> Vec<Pt> {
    let mut ends = Vec::new();
    for r in rings {
        let n = r.len();
        let corners: Vec<usize> = (0..n)
            .filter(|&i| (interior_angle(r, i) - std::f64::consts::PI).abs() > turn)
            .collect();
        if corners.len() < 2 {
            continue;
        }
        for (k, &i) in corners.iter().enumerate() {
            let j = corners[(k + 1) % corners.len()];
            let (mut len, mut x) = (0.0, i);
            while x != j && len < MICRO_CHAIN * h {
                len += dist(r[x], r[(x + 1) % n]);
                x = (x + 1) % n;
            }
            if len < MICRO_CHAIN * h {
                ends.extend([r[i], r[j]]);
            }
        }
    }
    ends
}

/// The domain-side angle at vertex i of a ring with the domain on its left.
fn interior_angle(r: &[Pt], i: usize) -> f64 {
    let n = r.len();
    let (p, c, q) = (r[(i + n - 1) % n], r[i], r[(i + 1) % n]);
    let (a, b) = ([q[0] - c[0], q[1] - c[1]], [p[0] - c[0], p[1] - c[1]]);
    let ang = (a[0] * b[1] - a[1] * b[0]).atan2(a[0] * b[0] + a[1] * b[1]);
    if ang <= 0.0 {
        ang + std::f64::consts::TAU
    } else {
        ang
    }
}

/// The domain's thickness at p: from the nearest boundary point through p to where the boundary is met again.
fn thickness(segs: &[(Pt, Pt)], p: Pt) -> f64 {
    let nearest = |p: Pt| {
        segs.iter()
            .map(|&(a, b)| {
                let e = [b[0] - a[0], b[1] - a[1]];
                let l2 = e[0] * e[0] + e[1] * e[1];
                let t = if l2 > 0.0 {
                    (((p[0] - a[0]) * e[0] + (p[1] - a[1]) * e[1]) / l2).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                let q = [a[0] + t * e[0], a[1] + t * e[1]];
                (dist(p, q), q, [-e[1], e[0]])
            })
            .min_by(|x, y| x.0.total_cmp(&y.0))
    };
    let Some((d, q, normal)) = nearest(p) else {
        return f64::INFINITY;
    };
    // the direction into the domain: towards p, or the segment's left normal when p is on it
    let dir = if d > 1e-12 {
        [(p[0] - q[0]) / d, (p[1] - q[1]) / d]
    } else {
        let l = normal[0].hypot(normal[1]).max(1e-300);
        [normal[0] / l, normal[1] / l]
    };
    let mut best = f64::INFINITY;
    for &(a, b) in segs {
        // q + s·dir = a + t·(b − a), s > 0, t ∈ [0, 1]
        let e = [b[0] - a[0], b[1] - a[1]];
        let den = dir[0] * (-e[1]) - dir[1] * (-e[0]);
        if den.abs() < 1e-300 {
            continue;
        }
        let w = [a[0] - q[0], a[1] - q[1]];
        let s = (w[0] * (-e[1]) - w[1] * (-e[0])) / den;
        let t = (dir[0] * w[1] - dir[1] * w[0]) / den;
        if s > 1e-9 * (1.0 + d) && (0.0..=1.0).contains(&t) {
            best = best.min(s);
        }
    }
    best
}

/// What the sharpest corner of a polygon request allows (see `Outcome::cap`); 1 without corners.
fn corner_cap(req: &MeshRequest) -> f64 {
    let Geometry::Polygon { outer, holes, .. } = &req.geometry else {
        return f64::NAN;
    };
    let turn = corner_turn(req);
    let mut cap: f64 = 1.0;
    for (k, ring) in std::iter::once(outer).chain(holes.iter()).enumerate() {
        let mut r = ring.clone();
        if (k == 0) != (signed_area(&r) > 0.0) {
            r.reverse();
        }
        for i in 0..r.len() {
            let a = interior_angle(&r, i);
            if (a - std::f64::consts::PI).abs() > turn {
                let n = (a / std::f64::consts::FRAC_PI_2).round().max(1.0);
                cap = cap.min((a / n).sin());
            }
        }
    }
    cap
}

fn percentile(v: &[f64], p: f64) -> f64 {
    let mut v: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let k = ((v.len() - 1) as f64 * p).round() as usize;
    v[k.min(v.len() - 1)]
}

/// One line per case: class, figures, time and the attempt that answered.
fn case_lines(out: &[Outcome]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:<18} {:<44} {:>7} {:>6} {:>6} {:>4} {:>7} {:>6} {:>8} {:>7} {:>6} {:>8} {:>6}",
        "case",
        "class",
        "quads",
        "minSJ",
        "cap",
        "irr",
        "hd/h",
        "dens",
        "ratio",
        "minE/h",
        "splits",
        "ms",
        "run"
    );
    for o in out {
        let f = &o.figures;
        let _ = writeln!(
            s,
            "{:<18} {:<44} {:>7} {:>6.3} {:>6.3} {:>4} {:>7.3} {:>6.3} {:>8.2} {:>7.4} {:>6} {:>8.0} {:>6}",
            o.name,
            o.class,
            o.quads,
            o.sj,
            o.cap,
            o.irregular,
            o.hd,
            f.density,
            f.max_edge_ratio,
            f.min_edge_rel,
            o.splits,
            o.ms,
            o.attempt
        );
    }
    s
}

fn report(out: &[Outcome], workers: usize, wall: f64) -> String {
    let mut s = case_lines(out);
    let n = out.len();
    let valid: Vec<&Outcome> = out.iter().filter(|o| o.quadcover).collect();
    let on = valid.iter().filter(|o| o.hd <= ON_BOUNDARY).count();
    let sj: Vec<f64> = valid.iter().map(|o| o.sj).collect();
    let ratio: Vec<f64> = valid
        .iter()
        .filter(|o| o.cap > 0.0)
        .map(|o| o.sj / o.cap)
        .collect();
    let irr: Vec<f64> = valid.iter().map(|o| o.irregular as f64).collect();
    let dens: Vec<f64> = valid
        .iter()
        .filter(|o| !o.figures.graded)
        .map(|o| o.figures.density)
        .collect();
    let edge: Vec<f64> = valid.iter().map(|o| o.figures.max_edge_ratio).collect();
    let short: Vec<f64> = valid.iter().map(|o| o.figures.min_edge_rel).collect();
    let ms: Vec<f64> = out.iter().map(|o| o.ms).collect();
    let fb_ms: Vec<f64> = out
        .iter()
        .filter(|o| !o.quadcover && o.quads > 0)
        .map(|o| o.ms)
        .collect();
    let _ = writeln!(s, "\n{n} cases, {workers} worker threads, {wall:.0} s wall");
    let _ = writeln!(
        s,
        "valid quadcover: {} / {n} ({:.1} %), of which on the boundary (≤ {ON_BOUNDARY} h): {on}",
        valid.len(),
        100.0 * valid.len() as f64 / n.max(1) as f64
    );
    let _ = writeln!(
        s,
        "valid meshes: min SJ median {:.3} (p10 {:.3}), min SJ / corner cap median {:.3} (p10 {:.3}), irregular vertices median {:.0}",
        percentile(&sj, 0.5),
        percentile(&sj, 0.1),
        percentile(&ratio, 0.5),
        percentile(&ratio, 0.1),
        percentile(&irr, 0.5)
    );
    let _ = writeln!(
        s,
        "valid meshes: quads / (area/h²) median {:.3}, p95 {:.3}, max {:.3}; max edge ratio per mesh median {:.2}, p95 {:.2}, max {:.2}; shortest edge / h median {:.3}, p5 {:.4}, min {:.2e}",
        percentile(&dens, 0.5),
        percentile(&dens, 0.95),
        percentile(&dens, 1.0),
        percentile(&edge, 0.5),
        percentile(&edge, 0.95),
        percentile(&edge, 1.0),
        percentile(&short, 0.5),
        percentile(&short, 0.05),
        percentile(&short, 0.0)
    );
    let _ = writeln!(
        s,
        "time per case: median {:.0} ms, p95 {:.0} ms, max {:.0} ms; fallback answers: {} (median {:.0} ms, max {:.0} ms)",
        percentile(&ms, 0.5),
        percentile(&ms, 0.95),
        percentile(&ms, 1.0),
        fb_ms.len(),
        percentile(&fb_ms, 0.5),
        percentile(&fb_ms, 1.0)
    );
    let mut by_stage: BTreeMap<&str, f64> = BTreeMap::new();
    for o in out {
        for (k, v) in &o.stage_ms {
            *by_stage.entry(k).or_insert(0.0) += v;
        }
    }
    let total: f64 = by_stage.values().sum();
    let mut stages: Vec<(&str, f64)> = by_stage.into_iter().collect();
    stages.sort_by(|a, b| b.1.total_cmp(&a.1));
    let shares: Vec<String> = stages
        .iter()
        .map(|(k, v)| format!("{k} {:.0} %", 100.0 * v / total.max(1e-9)))
        .collect();
    let _ = writeln!(
        s,
        "time by stage (sum over cases, every attempt): {:.1} s; {}",
        total / 1e3,
        shares.join(", ")
    );
    let mut classes: BTreeMap<&str, Vec<&str>> = BTreeMap::new();
    for o in out.iter().filter(|o| o.class != OK) {
        classes.entry(&o.class).or_default().push(&o.name);
    }
    let mut rows: Vec<(&str, Vec<&str>)> = classes.into_iter().collect();
    rows.sort_by(|a, b| b.1.len().cmp(&a.1.len()).then(a.0.cmp(b.0)));
    let _ = writeln!(
        s,
        "\nfailure taxonomy (not a valid quadcover mesh on the boundary):"
    );
    let _ = writeln!(s, "{:>5}  {:<44} examples", "cases", "stage: cause");
    for (class, names) in rows {
        let _ = writeln!(
            s,
            "{:>5}  {:<44} {}",
            names.len(),
            class,
            names.iter().take(4).copied().collect::<Vec<_>>().join(" ")
        );
    }
    s
}
