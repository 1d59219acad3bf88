//! Multi-geometry (issue #5): the public deform case through the router, optimize against evaluate.

mod common;
use common::*;
use serde_json::Value;

fn bumper(mode: &str) -> Value {
    let text = std::fs::read_to_string(format!(
        "{}/tests/data/deform/bumper_block.json",
        env!("CARGO_MANIFEST_DIR")
    ))
    .expect("case file");
    let mut r: Value = serde_json::from_str(&text).expect("json");
    r["options"]["steps_mode"] = Value::from(mode);
    r
}

/// Min scaled Jacobian of every quad at positions `p` (design.md §9).
fn min_sj(p: &[[f64; 2]], quads: &[[usize; 4]]) -> f64 {
    let mut m = f64::INFINITY;
    for q in quads {
        for i in 0..4 {
            let c = p[q[i]];
            let a = [p[q[(i + 1) % 4]][0] - c[0], p[q[(i + 1) % 4]][1] - c[1]];
            let b = [p[q[(i + 3) % 4]][0] - c[0], p[q[(i + 3) % 4]][1] - c[1]];
            let s = (a[0] * b[1] - a[1] * b[0]) / (a[0].hypot(a[1]) * b[0].hypot(b[1]));
            m = m.min(s);
        }
    }
    m
}

/// Quads whose min scaled Jacobian at positions `p` is below -1e-6 (inverted) and within 1e-6 of 0 (flat): the
/// README's thresholds, counted here from the answer's own step positions.
fn bad_quads(p: &[[f64; 2]], quads: &[[usize; 4]]) -> (u64, u64) {
    let (mut inverted, mut flat) = (0, 0);
    for q in quads {
        let s = min_sj(p, std::slice::from_ref(q));
        if s < -1e-6 {
            inverted += 1;
        } else if s.abs() <= 1e-6 {
            flat += 1;
        }
    }
    (inverted, flat)
}

struct Run {
    quads: usize,
    algorithm: String,
    worst: f64,
    worst_step: u64,
    /// Steps with an inverted or flat quad (as counted from the positions, which the report must match).
    bad_steps: Vec<u64>,
}

async fn run(mode: &str) -> Run {
    let app = app();
    let a = post(&app, "/quadmesh", bumper(mode).to_string()).await;
    let j = a.ok_json();
    let quads: Vec<[usize; 4]> = serde_json::from_value(j["quads"].clone()).expect("quads");
    let steps: Vec<Vec<[f64; 2]>> = serde_json::from_value(j["steps"].clone()).expect("steps");
    let per = j["quality"]["per_step"]
        .as_array()
        .cloned()
        .unwrap_or_default();
    assert_eq!(per.len(), 30);
    assert_eq!(steps.len(), 30);
    let mut worst = f64::INFINITY;
    let mut worst_at = 0;
    let mut bad_steps = Vec::new();
    for (k, s) in per.iter().enumerate() {
        // quality.per_step agrees with the figures recomputed from the answer's own steps: min SJ, and the counts
        // of inverted and flat quads
        let own = min_sj(&steps[k], &quads);
        let rep = s["min_scaled_jacobian"].as_f64().unwrap_or(f64::NAN);
        assert!((own - rep).abs() < 1e-6, "step {}: {own} vs {rep}", k + 1);
        let (inverted, flat) = bad_quads(&steps[k], &quads);
        assert_eq!(s["inverted"].as_u64(), Some(inverted), "step {}", k + 1);
        assert_eq!(s["flat"].as_u64(), Some(flat), "step {}", k + 1);
        if rep < worst {
            (worst, worst_at) = (rep, k as u64 + 1);
        }
        if inverted + flat > 0 {
            bad_steps.push(k as u64 + 1);
        }
    }
    // the worst step reported is the first with the lowest min SJ reported (each within 1e-6 of the recomputed
    // one: where the mesh goes flat, steps tie to rounding)
    assert_eq!(
        j["quality"]["worst_step"].as_u64(),
        Some(worst_at),
        "worst step"
    );
    let r = Run {
        quads: quads.len(),
        algorithm: j["diagnostics"]["algorithm"]
            .as_str()
            .unwrap_or("")
            .to_string(),
        worst,
        worst_step: worst_at,
        bad_steps,
    };
    assert!(j["diagnostics"].get("fallback_reason").is_none());
    eprintln!(
        "bumper_block {mode}: {} quads, worst min SJ {:.4} at step {}, steps with inverted or flat quads {:?}",
        r.quads, r.worst, r.worst_step, r.bad_steps
    );
    r
}

/// Worst min SJ over the 30 steps in optimize mode: the measured 0.5703 (705 quads, at step 30) less 0.02.
const OPTIMIZE_WORST_MIN_SJ: f64 = 0.55;

#[tokio::test]
async fn bumper_block_optimize_stays_valid_at_every_step() {
    let r = run("optimize").await;
    assert_eq!(r.algorithm, "quadcover");
    assert!((555..=925).contains(&r.quads), "{} quads", r.quads);
    assert!(
        r.worst >= OPTIMIZE_WORST_MIN_SJ,
        "worst min SJ {} (at least {OPTIMIZE_WORST_MIN_SJ})",
        r.worst
    );
    assert!(r.bad_steps.is_empty(), "{:?}", r.bad_steps);
    assert!((1..=30).contains(&r.worst_step));
}

/// Evaluate mode carries the one mesh through the steps and reports what happens to it: the per-step figures, the
/// counts of inverted and flat quads and the worst step are those of the answer's own positions (`run`), whatever
/// they are.
#[tokio::test]
async fn bumper_block_evaluate_reports_its_steps_honestly() {
    let r = run("evaluate").await;
    assert_eq!(r.algorithm, "quadcover");
    assert!((1..=30).contains(&r.worst_step));
    // a step with a flat or inverted quad has a min SJ at most 1e-6, and the worst is no better than it
    if !r.bad_steps.is_empty() {
        assert!(r.worst <= 1e-6, "{:?} but worst {}", r.bad_steps, r.worst);
    }
}

#[tokio::test]
async fn polygon_input_with_steps_is_extended_harmonically() {
    // a 10 x 4 strip with a hole, sheared by 20 % at the last step: the interior follows a harmonic extension
    let outer = serde_json::json!([[0, 0], [10, 0], [10, 4], [0, 4]]);
    let hole = serde_json::json!([[4, 1.5], [6, 1.5], [6, 2.5], [4, 2.5]]);
    let pts: Vec<[f64; 2]> = serde_json::from_value::<Vec<[f64; 2]>>(outer.clone())
        .expect("pts")
        .into_iter()
        .chain(serde_json::from_value::<Vec<[f64; 2]>>(hole.clone()).expect("pts"))
        .collect();
    let steps: Vec<Vec<[f64; 2]>> = (1..=3)
        .map(|k| {
            let s = 0.2 * k as f64 / 3.0;
            pts.iter().map(|p| [p[0] + s * p[1], p[1]]).collect()
        })
        .collect();
    let r = serde_json::json!({"geometry": {"type": "polygon", "outer": outer, "holes": [hole]},
        "steps": steps, "options": {"target_edge_length": 0.5}});
    let app = app();
    let a = post(&app, "/quadmesh", r.to_string()).await;
    let j = a.ok_json();
    assert_eq!(
        j["diagnostics"]["algorithm"], "quadcover",
        "{}",
        j["diagnostics"]
    );
    assert!(j["diagnostics"]["steps_motion"]
        .as_str()
        .is_some_and(|s| s.starts_with("harmonic")));
    assert_eq!(
        j["quality"]["per_step"].as_array().map(|s| s.len()),
        Some(3)
    );
    // an affine motion is reproduced exactly by the P1 harmonic extension
    let v: Vec<[f64; 2]> = serde_json::from_value(j["vertices"].clone()).expect("verts");
    let last: Vec<[f64; 2]> = serde_json::from_value(j["steps"][2].clone()).expect("steps");
    for (p, q) in v.iter().zip(&last) {
        assert!((q[0] - (p[0] + 0.2 * p[1])).abs() < 1e-9 && (q[1] - p[1]).abs() < 1e-9);
    }
    for s in j["quality"]["per_step"].as_array().into_iter().flatten() {
        assert_eq!(s["inverted"], 0);
        assert_eq!(s["flat"], 0);
    }
}
