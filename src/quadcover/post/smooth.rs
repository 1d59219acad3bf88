//! Quality-monotone smoothing of the interior vertices of an extracted quad mesh: each vertex tries the
//! parallelogram-rule average of its quads (and shorter steps towards it) and moves only when the worst scaled
//! Jacobian of its quads improves. Boundary vertices stay where extraction put them (on the input boundary).
//! Moved vertices get a new (triangle, barycentric) origin so that step positions stay exact interpolations.

use crate::mesh::quadmesh::QuadMesh;
use crate::mesh::trimesh::TriMesh;

/// Returns the number of vertex moves made. The single-geometry case of `multi::smooth_steps` (no steps).
pub fn smooth(q: &mut QuadMesh, tm: &TriMesh, passes: usize) -> usize {
    crate::multi::smooth_steps(q, tm, &[], passes)
}
