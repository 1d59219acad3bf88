//! Step positions carried from a triangulation to one refined from it.

use crate::mesh::geom::P2;
use crate::mesh::locate::{interpolate, locate};
use crate::mesh::trimesh::TriMesh;

/// Steps of the vertices of `fine` (a refinement of `coarse` whose first vertices are coarse's), by locating the
/// added vertices in the coarse triangles.
pub fn extend_steps(coarse: &TriMesh, steps: &[Vec<P2>], fine: &TriMesh) -> Vec<Vec<P2>> {
    if steps.is_empty() {
        return Vec::new();
    }
    let n0 = coarse.n_verts();
    let extra: Vec<P2> = fine.verts[n0..].to_vec();
    let loc = locate(coarse, &extra);
    steps
        .iter()
        .map(|s| {
            let mut out = s[..n0].to_vec();
            out.extend(loc.iter().map(|&o| interpolate(coarse, o, s)));
            out
        })
        .collect()
}
