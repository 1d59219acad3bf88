//! Degenerate quads that min SJ does not see: the mesh's worst edge ratio (longest edge over shortest, per quad) on
//! the shared shapes with sharp tips, where the quad alone at the tip once ran along both sides of the wedge
//! (`quadcover::post::tips`).

mod common;
use common::*;

#[tokio::test]
async fn the_quad_at_a_sharp_tip_is_split_so_no_quad_stretches_along_the_wedge() {
    let app = app();
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/shapes");
    // before the tip splits: max edge ratio 15.7 and 7.0
    for name in ["sliver_wedge", "dart_10deg"] {
        let body = std::fs::read_to_string(dir.join(format!("{name}.json"))).expect("shape");
        let j = post(&app, "/quadmesh", body).await.ok_json();
        let (q, d) = (&j["quality"], &j["diagnostics"]);
        assert_eq!(d["algorithm"], "quadcover", "{name}");
        let splits = d["post_processing"]["tip_splits"]
            .as_u64()
            .expect("tip_splits");
        assert!(splits >= 1, "{name}: no tip split");
        let ratio = q["max_edge_ratio"].as_f64().expect("ratio");
        assert!(ratio <= 6.0, "{name}: max edge ratio {ratio:.2}");
        assert!(
            q["min_scaled_jacobian"].as_f64().expect("sj") > 0.0,
            "{name}"
        );
    }
}
