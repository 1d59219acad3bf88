//! Feature curves (`geometry.features`) through the router: through the domain, from the boundary, dangling inside
//! it, straight and bent, one and two, at three sizes. Every answer is a valid quadcover mesh (no fallback, every
//! corner a quad vertex, boundary within 0.05 h), and every vertex of a feature chain in `boundary` lies on its
//! input polyline, with consecutive chain vertices joined by a quad edge: the mesh conforms to the feature.
//!
//! Before the smoothing kept feature vertices in place, 8 of the 12 one-feature cases at h = 8 and 5 fell back to
//! tri-split ("an input corner is not a quad vertex": the smoothing had moved a feature end).

mod common;
use common::*;
use serde_json::{json, Value};
use std::collections::HashSet;

const SQUARE: [[f64; 2]; 4] = [[0.0, 0.0], [100.0, 0.0], [100.0, 100.0], [0.0, 100.0]];

fn cases() -> Vec<(&'static str, Value)> {
    vec![
        ("through", json!([[[0, 50], [100, 50]]])),
        ("through_bent", json!([[[0, 30], [50, 60], [100, 30]]])),
        ("dangling_straight", json!([[[20, 50], [80, 50]]])),
        ("dangling_bent", json!([[[20, 40], [50, 60], [80, 40]]])),
        ("from_boundary", json!([[[0, 50], [60, 50]]])),
        ("from_boundary_bent", json!([[[0, 50], [40, 50], [60, 70]]])),
        (
            "two",
            json!([[[10, 20], [90, 25]], [[10, 70], [50, 80], [90, 70]]]),
        ),
    ]
}

fn dist_to_polyline(p: [f64; 2], pts: &[[f64; 2]]) -> f64 {
    pts.windows(2)
        .map(|w| {
            let (a, b) = (w[0], w[1]);
            let (ex, ey) = (b[0] - a[0], b[1] - a[1]);
            let t =
                (((p[0] - a[0]) * ex + (p[1] - a[1]) * ey) / (ex * ex + ey * ey)).clamp(0.0, 1.0);
            (p[0] - a[0] - t * ex).hypot(p[1] - a[1] - t * ey)
        })
        .fold(f64::INFINITY, f64::min)
}

#[tokio::test]
async fn feature_curves_mesh_with_quadcover_and_the_mesh_follows_them() {
    let app = app();
    for (name, features) in cases() {
        let input: Vec<Vec<[f64; 2]>> = serde_json::from_value(features.clone()).expect("features");
        for h in [8.0, 5.0, 3.3] {
            let req = json!({
                "name": name,
                "geometry": {"type": "polygon", "outer": SQUARE, "features": features},
                "options": {"target_edge_length": h},
            });
            let j = post(&app, "/quadmesh", req.to_string()).await.ok_json();
            let (q, d) = (&j["quality"], &j["diagnostics"]);
            assert_eq!(
                d["algorithm"], "quadcover",
                "{name} h={h}: {}",
                d["fallback_reason"]
            );
            assert_eq!(q["inverted"], 0, "{name} h={h}");
            assert_eq!(q["flat"], 0, "{name} h={h}");
            let hd = q["boundary_hausdorff_rel"].as_f64().unwrap_or(1.0);
            assert!(hd <= 0.05, "{name} h={h}: boundary {hd:.3} h off");
            let verts: Vec<[f64; 2]> = serde_json::from_value(j["vertices"].clone()).expect("v");
            let quads: Vec<Vec<usize>> = serde_json::from_value(j["quads"].clone()).expect("q");
            let edges: HashSet<(usize, usize)> = quads
                .iter()
                .flat_map(|k| {
                    (0..4).map(move |i| (k[i].min(k[(i + 1) % 4]), k[i].max(k[(i + 1) % 4])))
                })
                .collect();
            let chains: Vec<Vec<usize>> = serde_json::from_value(j["boundary"].clone()).expect("b");
            // the outer loop first, then one chain per feature
            assert_eq!(chains.len(), 1 + input.len(), "{name} h={h}");
            for (f, chain) in input.iter().zip(&chains[1..]) {
                let worst = chain
                    .iter()
                    .map(|&v| dist_to_polyline(verts[v], f))
                    .fold(0.0, f64::max);
                assert!(
                    worst <= 1e-9 * 100.0,
                    "{name} h={h}: a feature vertex {worst:.2e} off"
                );
                for w in chain.windows(2) {
                    assert!(
                        edges.contains(&(w[0].min(w[1]), w[0].max(w[1]))),
                        "{name} h={h}: feature chain {}-{} is not a quad edge",
                        w[0],
                        w[1]
                    );
                }
                // the feature's ends are chain ends
                let (first, last) = (verts[chain[0]], verts[chain[chain.len() - 1]]);
                let (a, b) = (f[0], f[f.len() - 1]);
                let d = |p: [f64; 2], q: [f64; 2]| (p[0] - q[0]).hypot(p[1] - q[1]);
                assert!(
                    d(first, a).min(d(first, b)) <= 1e-9 && d(last, a).min(d(last, b)) <= 1e-9,
                    "{name} h={h}: the chain does not end at the feature's ends"
                );
            }
        }
    }
}
