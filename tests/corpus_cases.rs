//! Sections of the random CAD-like generator (`tests/tools/corpus.py`, family `mixed`, the seed in the file name)
//! that once fell back to tri-split, each kept for the mechanism that made it mesh. Every one must now be a valid
//! quadcover mesh: no fallback, every corner a quad vertex (the check the answer passed), the boundary within
//! 0.05 h, all quads positive.
//!
//! - `mixed_806`: a chamfer 0.036 h long between two corners. Under the size field's old 0.05 h floor the grid
//!   map kept a flip at it after every refinement; the short-chain rule now goes down to the chain's length
//!   (`input::sizing`, MIN_CHAIN_FRACTION).
//! - `mixed_747`: fillets and bolt holes whose chord splits ran out of room at 1.5 area / h² with boundary edges
//!   still 0.05–0.07 h off; the last tier of the chord refinement (up to 2 area / h², kept only when every edge
//!   then fits, `post::refine`) brings it within 0.05 h.
//! - `mixed_408`: a seal lip with a sharp tip, thinner than 0.5 h along its whole length. Its low-angle corner fix
//!   found no end 0.5 h deep, so it ended on a shallow vertex next to the tip, and the valence-3 vertex there kept
//!   a flip after every refinement; the end's room is now measured against the local size
//!   (`quadcover::field::topology`, END_DEPTH).
//! - `mixed_935`: a sharp seal lip whose sides reach the next corner within h. The size field took it for a wedge
//!   and gave its sides no thickness refinement, so its corner fix found no room and kept a flip at the tip; only
//!   an acute corner with both sides at least h long is a wedge now (`input::sizing`, WEDGE_MIN_SIDE).
//! - `mixed_500`: a rounded plate whose fillet edges stayed 0.12 h off: every chord split across them left a new
//!   quad under the 0.3 scaled Jacobian a split must keep before smoothing. A mesh that strict splits leave off the
//!   boundary is post-processed again with splits bound by nothing before smoothing, and answered with that when no
//!   strict mesh is on the boundary (`quadcover::post`, `refine::Splits::Relaxed`).
//! - `mixed_37`: a 0.04 h chain between two corners whose flip stayed through every refinement: the sources
//!   there were held at the 0.05 h size floor, so each retry prepared the same triangulation. A search that finds
//!   no mesh runs a deep round with sources down to 0.01 h (`pipeline::strategy`, `Search::deepen`).

mod common;
use common::*;

#[tokio::test]
async fn kept_corpus_sections_mesh_with_quadcover_on_the_boundary() {
    let app = app();
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/corpus");
    let mut names: Vec<_> = std::fs::read_dir(&dir)
        .expect("tests/data/corpus")
        .map(|e| e.expect("entry").path())
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .collect();
    names.sort();
    assert!(!names.is_empty());
    for path in names {
        let body = std::fs::read_to_string(&path).expect("case");
        let j = post(&app, "/quadmesh", body).await.ok_json();
        let (q, d) = (&j["quality"], &j["diagnostics"]);
        let name = path.display();
        assert_eq!(
            d["algorithm"], "quadcover",
            "{name}: {}",
            d["fallback_reason"]
        );
        let hd = q["boundary_hausdorff_rel"].as_f64().expect("hausdorff");
        assert!(hd <= 0.05, "{name}: boundary {hd:.3} h");
        assert!(
            q["min_scaled_jacobian"].as_f64().expect("sj") > 0.0,
            "{name}"
        );
        assert_eq!(q["inverted"], 0, "{name}");
    }
}
