//! After extraction: boundary quad vertices onto the input polyline (`boundary_fit`), quad chords split where a
//! boundary edge still cuts across the input (`refine`), quality-monotone smoothing (`smooth`), then boundary
//! vertices of poor quads slid along the polyline (`boundary_fit::slide_for_quality`) and the interior smoothed
//! again after them.

pub mod boundary_fit;
pub mod refine;
pub mod smooth;

use crate::budget::Budget;
use crate::mesh::geom::P2;
use crate::mesh::quadmesh::QuadMesh;
use crate::mesh::trimesh::TriMesh;
use crate::problem::Result;
use crate::request::diagnostics::PostDiagnostics;

/// The post-processing steps in order, each judged over the initial geometry and every step (`steps` per
/// vertex of `tm`; none in single geometry).
pub fn post_process(
    q: &mut QuadMesh,
    tm: &TriMesh,
    steps: &[Vec<P2>],
    smoothing_passes: usize,
    budget: &Budget,
) -> Result<PostDiagnostics> {
    let boundary_slides = boundary_fit::fit_boundary(q, tm, steps);
    let chord_splits = refine::refine_chords(q, tm, steps, budget)?;
    let mut smoothing_moves = smooth::smooth(q, tm, steps, smoothing_passes);
    budget.check(crate::budget::Stage::Smoothing)?;
    let quality_slides = boundary_fit::slide_for_quality(q, tm, steps);
    if quality_slides > 0 {
        // the interior follows the boundary vertices that moved
        smoothing_moves += smooth::smooth(q, tm, steps, smoothing_passes);
    }
    Ok(PostDiagnostics {
        boundary_slides,
        chord_splits,
        smoothing_moves,
        quality_slides,
    })
}
