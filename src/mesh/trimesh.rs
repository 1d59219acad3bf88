//! `TriMesh`: the triangulation every mesher starts from. Counter-clockwise triangles, halfedges
//! h = 3t + i from t[i] to t[(i+1)%3], opposites, constrained (boundary and feature) halfedges, input loops and
//! feature chains as mesh-vertex chains, corners.

use crate::mesh::geom::{self, P2};

pub const NONE: u32 = u32::MAX;

#[derive(Debug, Clone)]
pub struct TriMesh {
    /// Vertex positions (internal coordinates).
    pub verts: Vec<P2>,
    /// Counter-clockwise triangles.
    pub tris: Vec<[u32; 3]>,
    /// Opposite of each halfedge (3t + i), NONE on the boundary.
    pub opp: Vec<u32>,
    /// Halfedges on a boundary or feature edge.
    pub constrained: Vec<bool>,
    /// For each input point (request order), its mesh vertex.
    pub point_vertex: Vec<u32>,
    /// For each input loop (outer, then holes; for mesh input, the boundary loops), the closed chain of mesh
    /// vertices in the user's order, first not repeated.
    pub loops: Vec<Vec<u32>>,
    /// Whether each loop's user order runs against the domain-on-the-left orientation.
    pub loop_reversed: Vec<bool>,
    /// For each feature, the open chain of mesh vertices.
    pub features: Vec<Vec<u32>>,
    /// Per vertex: is it a corner (kept exactly by every mesher)?
    pub corner: Vec<bool>,
    /// Corner vertices in input order.
    pub corners: Vec<u32>,
    /// Target quad edge length, internal units.
    pub h: f64,
    /// Per vertex: the local quad size L ≤ h (`input::sizing`); empty where the size is h everywhere.
    pub size: Vec<f64>,
    /// The size field holds requested sizes (`options.sizes`): the cross field follows the size's conformal
    /// connection (`quadcover::field::cross::size_connection`) so that its singularities carry the size change.
    pub sized: bool,
}

impl TriMesh {
    /// The interior edges once each (h < opp(h)) as (h, t, t', w), with the dual weight w = |e| / |c_t − c_t'|
    /// (edge length over the distance of the two triangles' `centroid`s): the weight of the cross-field energies.
    pub fn dual_edges<'a>(
        &'a self,
        centroid: &'a [P2],
    ) -> impl Iterator<Item = (u32, usize, usize, f64)> + 'a {
        (0..self.opp.len() as u32).filter_map(move |h| {
            let o = self.opp[h as usize];
            if o == NONE || h > o {
                return None;
            }
            let (t, u) = ((h / 3) as usize, (o / 3) as usize);
            let len = geom::dist(
                self.verts[self.from(h) as usize],
                self.verts[self.to(h) as usize],
            );
            Some((
                h,
                t,
                u,
                len / geom::dist(centroid[t], centroid[u]).max(1e-300),
            ))
        })
    }
    /// Per vertex: the (triangle, barycentric) origin of the vertex itself, in the first triangle that has it (None
    /// for a vertex in no triangle). Quad vertices moved onto a triangulation vertex take it as their origin.
    pub fn vertex_origins(&self) -> Vec<Option<(u32, [f64; 3])>> {
        let mut out = vec![None; self.n_verts()];
        for (t, tri) in self.tris.iter().enumerate() {
            for (i, &v) in tri.iter().enumerate() {
                if out[v as usize].is_none() {
                    let mut b = [0.0; 3];
                    b[i] = 1.0;
                    out[v as usize] = Some((t as u32, b));
                }
            }
        }
        out
    }
    /// The local quad size of triangle t (the mean over its corners), h without a size field.
    pub fn tri_size(&self, t: usize) -> f64 {
        if self.size.len() != self.verts.len() {
            return self.h;
        }
        self.tris[t]
            .iter()
            .map(|&v| self.size[v as usize])
            .sum::<f64>()
            / 3.0
    }
    pub fn n_verts(&self) -> usize {
        self.verts.len()
    }
    pub fn n_tris(&self) -> usize {
        self.tris.len()
    }
    #[inline]
    pub fn he_tri(h: u32) -> u32 {
        h / 3
    }
    #[inline]
    pub fn next(h: u32) -> u32 {
        if h % 3 == 2 {
            h - 2
        } else {
            h + 1
        }
    }
    #[inline]
    pub fn prev(h: u32) -> u32 {
        if h % 3 == 0 {
            h + 2
        } else {
            h - 1
        }
    }
    #[inline]
    pub fn from(&self, h: u32) -> u32 {
        self.tris[(h / 3) as usize][(h % 3) as usize]
    }
    #[inline]
    pub fn to(&self, h: u32) -> u32 {
        self.tris[(h / 3) as usize][((h % 3 + 1) % 3) as usize]
    }
    pub fn tri_area(&self, t: usize) -> f64 {
        let [a, b, c] = self.tris[t];
        0.5 * geom::orient(
            self.verts[a as usize],
            self.verts[b as usize],
            self.verts[c as usize],
        )
    }
    pub fn centroid(&self, t: usize) -> P2 {
        let [a, b, c] = self.tris[t].map(|i| self.verts[i as usize]);
        [(a[0] + b[0] + c[0]) / 3.0, (a[1] + b[1] + c[1]) / 3.0]
    }
    /// Builds `opp` from `tris`; Err names a non-manifold or inconsistently oriented edge as (triangle, local edge).
    pub fn build_opp(tris: &[[u32; 3]]) -> Result<Vec<u32>, (usize, usize, &'static str)> {
        // one vertex v at a time over its corners (compressed rows): its outgoing halfedges v→w are stamped by w,
        // and each incoming u→v (the previous corner's edge in the same triangle) finds its opposite v→u there,
        // so the cost is linear in the mesh whatever the vertex degrees
        let nv = tris
            .iter()
            .flatten()
            .map(|&v| v as usize + 1)
            .max()
            .unwrap_or(0);
        let inc = crate::mesh::incidence::Incidence::new(tris, nv);
        let mut stamp = vec![u32::MAX; nv];
        let mut out_to = vec![NONE; nv];
        let mut opp = vec![NONE; tris.len() * 3];
        // the first repeated directed edge in halfedge order, reported at its second occurrence
        let mut repeated: Option<u32> = None;
        for v in 0..nv {
            for &(t, i) in inc.at(v) {
                let w = tris[t as usize][(i as usize + 1) % 3] as usize;
                let h = 3 * t + i as u32;
                if stamp[w] == v as u32 {
                    repeated = Some(repeated.map_or(h, |r| r.min(h)));
                } else {
                    stamp[w] = v as u32;
                    out_to[w] = h;
                }
            }
            for &(t, i) in inc.at(v) {
                let prev = (i as usize + 2) % 3;
                let u = tris[t as usize][prev] as usize;
                if stamp[u] == v as u32 {
                    opp[3 * t as usize + prev] = out_to[u];
                }
            }
        }
        if let Some(h) = repeated {
            return Err((
                h as usize / 3,
                h as usize % 3,
                "the directed edge appears twice: non-manifold edge or inconsistent orientation",
            ));
        }
        Ok(opp)
    }
    /// Checks the invariants every stage relies on; Err says which one failed.
    pub fn check(&self) -> Result<(), String> {
        for (t, tri) in self.tris.iter().enumerate() {
            if tri.iter().any(|&v| v as usize >= self.verts.len()) {
                return Err(format!("triangle {t} has a vertex out of range"));
            }
            if self.tri_area(t) <= 0.0 {
                return Err(format!("triangle {t} is not counter-clockwise"));
            }
        }
        for h in 0..self.opp.len() as u32 {
            let o = self.opp[h as usize];
            if o != NONE {
                if self.opp[o as usize] != h
                    || self.from(o) != self.to(h)
                    || self.to(o) != self.from(h)
                {
                    return Err(format!("halfedge {h} and its opposite disagree"));
                }
            } else if !self.constrained[h as usize] {
                return Err(format!("boundary halfedge {h} is not marked constrained"));
            }
        }
        Ok(())
    }
    /// Total area (internal units).
    pub fn area(&self) -> f64 {
        (0..self.tris.len()).map(|t| self.tri_area(t)).sum()
    }
}

/// Per triangle: gradients of the barycentric coordinates and the area.
pub fn gradients(tm: &TriMesh, t: usize) -> ([P2; 3], f64) {
    let p = tm.tris[t].map(|v| tm.verts[v as usize]);
    let a2 = crate::mesh::geom::cross(geom::sub(p[1], p[0]), crate::mesh::geom::sub(p[2], p[0]));
    let g = |i: usize| {
        let e = geom::sub(p[(i + 2) % 3], p[(i + 1) % 3]);
        [-e[1] / a2, e[0] / a2]
    };
    ([g(0), g(1), g(2)], 0.5 * a2)
}

/// Edge matrix [x1 − x0, x2 − x0] of triangle t at positions `pos`.
pub fn edge_matrix(tm: &TriMesh, pos: &[P2], t: usize) -> [[f64; 2]; 2] {
    let [i, j, k] = tm.tris[t].map(|v| pos[v as usize]);
    let (e1, e2) = (geom::sub(j, i), crate::mesh::geom::sub(k, i));
    [[e1[0], e2[0]], [e1[1], e2[1]]]
}

/// The inverse of triangle t's edge matrix at `from` (the identity for a degenerate triangle).
pub fn inverse_edges(tm: &TriMesh, from: &[P2], t: usize) -> [[f64; 2]; 2] {
    let d0 = edge_matrix(tm, from, t);
    let dd = crate::mesh::linalg::mat2::det(&d0);
    if dd == 0.0 {
        return [[1.0, 0.0], [0.0, 1.0]];
    }
    [
        [d0[1][1] / dd, -d0[0][1] / dd],
        [-d0[1][0] / dd, d0[0][0] / dd],
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The opposites of a fan around one hub (the high-degree case) and of a strip agree with a map of directed
    /// edges; a repeated directed edge is reported at its second occurrence.
    #[test]
    fn opposites_match_a_map_of_directed_edges_and_a_repeat_is_named_at_its_second_occurrence() {
        let n = 200u32;
        let mut tris: Vec<[u32; 3]> = (0..n).map(|k| [0, 1 + k, 1 + (k + 1) % n]).collect();
        tris.extend((0..50u32).map(|k| [n + 1 + k, n + 2 + k, 1 + k]));
        let opp = TriMesh::build_opp(&tris).expect("manifold");
        let mut map = std::collections::HashMap::new();
        for (t, tri) in tris.iter().enumerate() {
            for i in 0..3 {
                map.insert((tri[i], tri[(i + 1) % 3]), (3 * t + i) as u32);
            }
        }
        for (t, tri) in tris.iter().enumerate() {
            for i in 0..3 {
                let want = map
                    .get(&(tri[(i + 1) % 3], tri[i]))
                    .copied()
                    .unwrap_or(NONE);
                assert_eq!(opp[3 * t + i], want, "halfedge {t}.{i}");
            }
        }
        let bad = [[0, 1, 2], [0, 2, 3], [0, 4, 1], [1, 0, 3]];
        let err = TriMesh::build_opp(&bad).expect_err("1→0 twice");
        assert_eq!((err.0, err.1), (3, 0));
    }
}
