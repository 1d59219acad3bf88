//! After extraction: boundary quad vertices onto the input polyline (`boundary_fit`), the deviation of the edges
//! still off spread along the polyline by where the vertices lie (`boundary_fit::equalize_deviation`), quad chords
//! split where a boundary edge still cuts across the input (`refine`), short boundary edges lengthened
//! (`boundary_fit::lengthen_short_edges`), the quad alone at a sharp tip split into three where it stretches along the
//! wedge (`tips`), quality-monotone smoothing (`smooth`), then boundary
//! vertices of poor quads slid along the polyline (`boundary_fit::slide_for_quality`), the interior smoothed
//! again after them, and last the free vertices of the poor quads polished by a pattern search
//! (`smooth::smooth_and_polish`).

pub mod boundary_fit;
pub mod refine;
pub mod smooth;
pub mod tips;

use crate::budget::Budget;
use crate::mesh::geom::P2;
use crate::mesh::quadmesh::QuadMesh;
use crate::mesh::trimesh::TriMesh;
use crate::problem::Result;
use crate::request::diagnostics::PostDiagnostics;

/// A second post-processing of the same extracted quads, with relaxed chord splits.
#[derive(Debug, Clone)]
pub struct Relaxed {
    pub quads: QuadMesh,
    pub diagnostics: PostDiagnostics,
}

/// The post-processing steps in order, each judged over the initial geometry and every step (`steps` per
/// vertex of `tm`; none in single geometry). When strict chord splits leave the mesh off the boundary, the steps
/// also run again from the boundary fit with splits bound by nothing before smoothing (`refine::Splits::Relaxed`), the smoothing after them being what evens out their new quads; that mesh
/// comes back beside the strict one when it is on the boundary, for the search to answer with only where no strict
/// mesh is (it is on the boundary at some cost in quality).
pub fn post_process(
    q: &mut QuadMesh,
    tm: &TriMesh,
    steps: &[Vec<P2>],
    smoothing_passes: usize,
    budget: &Budget,
) -> Result<(PostDiagnostics, Option<Relaxed>)> {
    let boundary_slides =
        boundary_fit::fit_boundary(q, tm, steps) + boundary_fit::equalize_deviation(q, tm, steps);
    let fitted = q.clone();
    let post = after_fit(
        q,
        tm,
        steps,
        smoothing_passes,
        refine::Splits::Strict,
        budget,
    )?;
    let mut relaxed = None;
    if refine::is_off(q, tm, refine::OFF) {
        let mut quads = fitted;
        let again = after_fit(
            &mut quads,
            tm,
            steps,
            smoothing_passes,
            refine::Splits::Relaxed,
            budget,
        )?;
        if !refine::is_off(&quads, tm, boundary_fit::MUST_FIT) {
            relaxed = Some(Relaxed {
                quads,
                diagnostics: PostDiagnostics {
                    boundary_slides,
                    relaxed_splits: true,
                    ..again
                },
            });
        }
    }
    let post = PostDiagnostics {
        boundary_slides,
        ..post
    };
    Ok((post, relaxed))
}

/// The steps after the boundary fit: chord splits, smoothing, quality slides, the smoothing after them and the
/// polish.
fn after_fit(
    q: &mut QuadMesh,
    tm: &TriMesh,
    steps: &[Vec<P2>],
    smoothing_passes: usize,
    splits: refine::Splits,
    budget: &Budget,
) -> Result<PostDiagnostics> {
    let chord_splits = refine::refine_chords(q, tm, steps, splits, budget)?;
    let short_slides = boundary_fit::lengthen_short_edges(q, tm, steps);
    let tip_splits = tips::split_tips(q, tm, steps);
    let averaged = smooth::smooth(q, tm, steps, smoothing_passes);
    let mut smoothing_moves = averaged.moves;
    budget.check(crate::budget::Stage::Smoothing)?;
    let quality_slides = boundary_fit::slide_for_quality(q, tm, steps);
    // the interior follows the boundary vertices that moved, then the polish
    let again = if quality_slides > 0 {
        smoothing_passes
    } else {
        0
    };
    let last = smooth::smooth_and_polish(q, tm, steps, again, Some(&averaged.resume));
    smoothing_moves += last.moves;
    let (min_sj_before_polish, polish_moves) = (last.min_sj_before_polish, last.polish_moves);
    budget.check(crate::budget::Stage::Smoothing)?;
    Ok(PostDiagnostics {
        boundary_slides: 0,
        chord_splits,
        smoothing_moves,
        quality_slides,
        short_edge_slides: short_slides,
        tip_splits,
        relaxed_splits: false,
        polish_moves,
        min_sj_before_polish,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_mesh_on_the_boundary_has_no_relaxed_post_processing() {
        let (tm, mut q) = boundary_fit::test_support::extracted("bracket", 1.0, true);
        let (post, relaxed) =
            post_process(&mut q, &tm, &[], 20, &Budget::unlimited()).expect("in time");
        assert!(!refine::is_off(&q, &tm, boundary_fit::MUST_FIT));
        assert!(
            post.chord_splits > 0,
            "bracket's round ends need chord splits"
        );
        assert!(!post.relaxed_splits);
        assert!(relaxed.is_none());
    }
}
