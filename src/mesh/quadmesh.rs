//! `QuadMesh`: the output of every mesher, with each vertex's origin in the triangulation so that positions at
//! every simulation step are exact barycentric interpolations.

use crate::mesh::geom::{self, P2};

/// Scaled Jacobian at or below which the quality report counts a quad as flat; quadcover meshes must be above it
/// (a degenerate input meshed by tri-split may not be, and says so).
pub const MIN_CORNER_SJ: f64 = 1e-6;

#[derive(Debug, Clone)]
pub struct QuadMesh {
    /// Vertex positions (internal coordinates).
    pub verts: Vec<P2>,
    /// Counter-clockwise quads.
    pub quads: Vec<[u32; 4]>,
    /// Per vertex: (triangle, barycentric coordinates) in the triangulation it was built on.
    pub origin: Vec<(u32, [f64; 3])>,
    /// For each input loop the closed chain of quad vertices on it (user order, first not repeated).
    pub loops: Vec<Vec<u32>>,
    /// For each feature the open chain of quad vertices.
    pub features: Vec<Vec<u32>>,
    /// Quad vertex of each input corner (input order).
    pub corners: Vec<u32>,
    /// Per quad vertex, whether it lies on the boundary of the domain.
    pub on_boundary: Vec<bool>,
}

impl QuadMesh {
    /// Signed area of quad q (shoelace).
    pub fn quad_area(&self, q: usize) -> f64 {
        let p: Vec<P2> = self.quads[q]
            .iter()
            .map(|&i| self.verts[i as usize])
            .collect();
        geom::loop_area(&p)
    }
    /// `check_with(0.0)`.
    pub fn check(&self) -> Result<(), Defect> {
        self.check_with(0.0)
    }
    /// Checks that the mesh is an all-quad, manifold mesh with every quad strictly convex-cornered and CCW (every
    /// corner's scaled Jacobian above `min_sj`; MIN_CORNER_SJ refuses every quad the quality report calls flat), and
    /// that every quad edge is used at most twice with opposite orientation.
    pub fn check_with(&self, min_sj: f64) -> Result<(), Defect> {
        let mut seen = std::collections::HashSet::with_capacity(self.quads.len() * 4);
        for (q, quad) in self.quads.iter().enumerate() {
            for i in 0..4 {
                if quad[i] as usize >= self.verts.len() {
                    return Err(format!("quad {q} has a vertex out of range").into());
                }
                let (a, b, c) = (quad[(i + 3) % 4], quad[i], quad[(i + 1) % 4]);
                let (pa, pb, pc) = (
                    self.verts[a as usize],
                    self.verts[b as usize],
                    self.verts[c as usize],
                );
                // the corner's scaled Jacobian: above the flat threshold of the quality report (`quality`)
                let cr = geom::orient(pa, pb, pc) / (geom::dist(pa, pb) * geom::dist(pb, pc));
                if cr.is_nan() || cr <= min_sj {
                    return Err(Defect {
                        reason: format!(
                            "quad {q} has a corner that is not strictly convex (scaled Jacobian {cr:.2e})"
                        ),
                        at: Some(self.verts[b as usize]),
                    });
                }
                if !seen.insert((quad[i], quad[(i + 1) % 4])) {
                    return Err(
                        format!("directed edge of quad {q} appears twice (non-manifold)").into(),
                    );
                }
            }
        }
        Ok(())
    }
}

/// Why a quad mesh may not be returned, and where (internal coordinates) when it is a place.
#[derive(Debug, Clone, PartialEq)]
pub struct Defect {
    pub reason: String,
    pub at: Option<P2>,
}

impl From<String> for Defect {
    fn from(reason: String) -> Self {
        Defect { reason, at: None }
    }
}

impl Defect {
    /// The reason with its place, positions through `to_user`.
    pub fn describe(&self, to_user: impl Fn(P2) -> P2) -> String {
        match self.at {
            Some(p) => {
                let u = to_user(p);
                format!("{} at ({:.4}, {:.4})", self.reason, u[0], u[1])
            }
            None => self.reason.clone(),
        }
    }
}

impl std::fmt::Display for Defect {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.describe(|p| p))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn one_quad(top: f64) -> QuadMesh {
        QuadMesh {
            verts: vec![[0.0, 0.0], [1.0, 0.0], [2.0, top], [1.0, 1.0]],
            quads: vec![[0, 1, 2, 3]],
            origin: vec![(0, [1.0, 0.0, 0.0]); 4],
            loops: Vec::new(),
            features: Vec::new(),
            corners: Vec::new(),
            on_boundary: vec![true; 4],
        }
    }

    #[test]
    fn a_corner_at_the_flat_threshold_is_refused_only_by_the_strict_check() {
        // the corner at (1, 0) turns by 1e-9: convex, but a quad the quality report calls flat
        let q = one_quad(1e-9);
        assert!(q.check().is_ok());
        let e = q.check_with(MIN_CORNER_SJ).expect_err("flat corner");
        assert_eq!(e.at, Some([1.0, 0.0]), "{e}");
        assert!(one_quad(0.2).check_with(MIN_CORNER_SJ).is_ok());
        assert!(one_quad(-1e-9).check().is_err());
    }
}
