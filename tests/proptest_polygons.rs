//! Random star-shaped polygons with random holes either mesh into a valid all-quad mesh or get a 4xx; never a panic.

use proptest::prelude::*;
use quadmesh::budget::Budget;
use quadmesh::pipeline::{self, Limits};
use quadmesh::problem::ProblemKind;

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

proptest! {
    #![proptest_config(ProptestConfig { cases: 96, .. ProptestConfig::default() })]
    #[test]
    fn star_polygons_mesh_or_refuse(
        radii in prop::collection::vec(0.3f64..1.0, 3..40),
        holes in prop::collection::vec((prop::collection::vec(0.5f64..1.0, 3..10), -0.6f64..0.6, -0.6f64..0.6, 0.02f64..0.4), 0..4),
        h in 0.02f64..0.3,
        reverse in any::<bool>(),
        algo in prop::sample::select(vec!["tri-split", "quadcover"]),
    ) {
        let mut outer = star(&radii, 0.0, 0.0, 1.0);
        if reverse { outer.reverse(); }
        let hs: Vec<Vec<[f64; 2]>> = holes.iter().map(|(r, x, y, s)| star(r, *x, *y, *s)).collect();
        let req = serde_json::json!({"geometry": {"type": "polygon", "outer": outer, "holes": hs}, "options": {"target_edge_length": h, "algorithm": algo}});
        let parsed = pipeline::parse_request(req.to_string().as_bytes());
        prop_assert!(parsed.is_ok());
        let Ok(parsed) = parsed else { return Ok(()) };
        match pipeline::mesh(&parsed, &Limits::default(), &Budget::unlimited()) {
            Ok(m) => {
                prop_assert_eq!(m.answer.quality.figures.inverted, 0);
                prop_assert_eq!(m.answer.quality.figures.flat, 0);
                prop_assert!(m.answer.quality.figures.min_scaled_jacobian > 0.0);
            }
            Err(p) => {
                prop_assert!(p.status() >= 400 && p.status() < 500, "{:?}: {}", p.kind, p.detail);
                prop_assert!(p.kind != ProblemKind::Internal);
            }
        }
    }
}
