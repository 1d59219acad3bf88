//! Random star-shaped polygons with random holes either mesh into a valid all-quad mesh or get a 4xx; never a panic.
//! 96 cases drawn from a seeded generator (the same cases every run; a failure names its case number).

use quadmesh::budget::Budget;
use quadmesh::pipeline::{self, Limits};
use quadmesh::problem::ProblemKind;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn star(radii: &[f64], cx: f64, cy: f64, scale: f64) -> Vec<[f64; 2]> {
    let n = radii.len();
    radii
        .iter()
        .enumerate()
        .map(|(i, r)| {
            let a = i as f64 / n as f64 * std::f64::consts::TAU;
            [cx + scale * r * a.cos(), cy + scale * r * a.sin()]
        })
        .collect()
}

fn radii(rng: &mut ChaCha8Rng, lo: f64, n: std::ops::Range<usize>) -> Vec<f64> {
    let k = rng.random_range(n);
    (0..k).map(|_| rng.random_range(lo..1.0)).collect()
}

#[test]
fn star_polygons_mesh_or_refuse() {
    let mut rng = ChaCha8Rng::seed_from_u64(20261216);
    for case in 0..96 {
        let mut outer = star(&radii(&mut rng, 0.3, 3..40), 0.0, 0.0, 1.0);
        let holes: Vec<Vec<[f64; 2]>> = (0..rng.random_range(0..4usize))
            .map(|_| {
                let r = radii(&mut rng, 0.5, 3..10);
                let (x, y) = (rng.random_range(-0.6..0.6), rng.random_range(-0.6..0.6));
                star(&r, x, y, rng.random_range(0.02..0.4))
            })
            .collect();
        let h: f64 = rng.random_range(0.02..0.3);
        if rng.random_bool(0.5) {
            outer.reverse();
        }
        let algo = if rng.random_bool(0.5) {
            "tri-split"
        } else {
            "quadcover"
        };
        let req = serde_json::json!({"geometry": {"type": "polygon", "outer": outer, "holes": holes}, "options": {"target_edge_length": h, "algorithm": algo}});
        mesh_or_refuse(&format!("case {case}"), &req);
    }
}

/// A star that once failed (proptest's shrunk case): kept as a fixed regression.
#[test]
fn the_star_that_once_failed_meshes_or_refuses() {
    let r = [
        0.3,
        0.3,
        0.7210302864912362,
        0.4328794652429429,
        0.5426339777046503,
        0.7598218644909798,
        0.867993139986582,
        0.3763493596588339,
        0.8335987865334703,
        0.803494919690008,
        0.3978416308829949,
        0.3,
        0.3,
        0.6019963918762609,
        0.4843203829089577,
        0.33786675075877154,
        0.3,
        0.3,
        0.5079521261732326,
        0.3,
        0.8831630787117575,
        0.748318522155642,
        0.3,
        0.3,
    ];
    let req = serde_json::json!({"geometry": {"type": "polygon", "outer": star(&r, 0.0, 0.0, 1.0)}, "options": {"target_edge_length": 0.249003167357724, "algorithm": "quadcover"}});
    mesh_or_refuse("regression", &req);
}

fn mesh_or_refuse(case: &str, req: &serde_json::Value) {
    let parsed = pipeline::parse_request(req.to_string().as_bytes());
    let Ok(parsed) = parsed else {
        panic!("{case}: a generated request did not parse: {req}");
    };
    match pipeline::mesh(&parsed, &Limits::default(), &Budget::unlimited()) {
        Ok(m) => {
            let f = &m.answer.quality.figures;
            assert_eq!(f.inverted, 0, "{case}: {req}");
            assert_eq!(f.flat, 0, "{case}: {req}");
            assert!(f.min_scaled_jacobian > 0.0, "{case}: {req}");
        }
        Err(p) => {
            assert!(
                p.status() >= 400 && p.status() < 500,
                "{case}: {:?}: {}",
                p.kind,
                p.detail
            );
            assert!(p.kind != ProblemKind::Internal, "{case}");
        }
    }
}
