//! A simulated mesh's displacement field, sampled anywhere in the section: the `Motion` the next mesh's interior
//! follows (`multi::motion`).
//!
//! Each quad is split along its 0–2 diagonal and the displacement is interpolated linearly in the triangle
//! holding the point (exact for a linear field; for the solver's bilinear quads a second-order error within each
//! element). Triangles are found through a uniform grid of their bounding boxes (about two per cell). A point
//! outside every triangle (the boundary is kept to 1e-9 h, so only rounding puts one there) takes the triangle
//! of the nearest cell neighbourhood that it is least outside of, its barycentrics clamped.

use crate::mesh::geom::P2;
use crate::multi::motion::Motion;
use std::sync::Arc;

/// Triangles per grid cell aimed at.
const PER_CELL: f64 = 2.0;

/// A quad mesh's triangles in the initial geometry, with a grid to find the one holding a point.
#[derive(Debug)]
pub struct MeshField {
    verts: Vec<P2>,
    tris: Vec<[u32; 3]>,
    origin: P2,
    cell: f64,
    nx: usize,
    ny: usize,
    cells: Vec<Vec<u32>>,
}

fn barycentric(p: P2, a: P2, b: P2, c: P2) -> Option<[f64; 3]> {
    let det = (b[0] - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (b[1] - a[1]);
    if det.abs() <= f64::MIN_POSITIVE {
        return None;
    }
    let l1 = ((p[0] - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (p[1] - a[1])) / det;
    let l2 = ((b[0] - a[0]) * (p[1] - a[1]) - (p[0] - a[0]) * (b[1] - a[1])) / det;
    Some([1.0 - l1 - l2, l1, l2])
}

impl MeshField {
    pub fn new(verts: &[P2], quads: &[[u32; 4]]) -> Self {
        let tris: Vec<[u32; 3]> = quads
            .iter()
            .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
            .collect();
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for p in verts {
            for i in 0..2 {
                lo[i] = lo[i].min(p[i]);
                hi[i] = hi[i].max(p[i]);
            }
        }
        let (w, h) = ((hi[0] - lo[0]).max(0.0), (hi[1] - lo[1]).max(0.0));
        let cell = ((w * h).max(f64::MIN_POSITIVE) * PER_CELL / tris.len().max(1) as f64)
            .sqrt()
            .max(w.max(h) * 1e-6)
            .max(f64::MIN_POSITIVE);
        let nx = ((w / cell) as usize + 1).min(4096);
        let ny = ((h / cell) as usize + 1).min(4096);
        let mut f = MeshField {
            verts: verts.to_vec(),
            tris,
            origin: lo,
            cell,
            nx,
            ny,
            cells: vec![Vec::new(); nx * ny],
        };
        for (t, tri) in f.tris.iter().enumerate() {
            let ps = tri.map(|v| f.verts[v as usize]);
            let (i0, j0) = f.cell_of([
                ps[0][0].min(ps[1][0]).min(ps[2][0]),
                ps[0][1].min(ps[1][1]).min(ps[2][1]),
            ]);
            let (i1, j1) = f.cell_of([
                ps[0][0].max(ps[1][0]).max(ps[2][0]),
                ps[0][1].max(ps[1][1]).max(ps[2][1]),
            ]);
            for j in j0..=j1 {
                for i in i0..=i1 {
                    f.cells[j * nx + i].push(t as u32);
                }
            }
        }
        f
    }

    fn cell_of(&self, p: P2) -> (usize, usize) {
        let i = ((p[0] - self.origin[0]) / self.cell).floor().max(0.0) as usize;
        let j = ((p[1] - self.origin[1]) / self.cell).floor().max(0.0) as usize;
        (i.min(self.nx - 1), j.min(self.ny - 1))
    }

    /// The triangle holding `p` (or the one it is least outside of, nearby) and `p`'s barycentrics in it.
    pub fn locate(&self, p: P2) -> Option<(usize, [f64; 3])> {
        let (i, j) = self.cell_of(p);
        let mut best: Option<(f64, usize, [f64; 3])> = None;
        for ring in 0..=1usize {
            for jj in j.saturating_sub(ring)..=(j + ring).min(self.ny - 1) {
                for ii in i.saturating_sub(ring)..=(i + ring).min(self.nx - 1) {
                    for &t in &self.cells[jj * self.nx + ii] {
                        let tri = self.tris[t as usize].map(|v| self.verts[v as usize]);
                        let Some(l) = barycentric(p, tri[0], tri[1], tri[2]) else {
                            continue;
                        };
                        let inside = l[0].min(l[1]).min(l[2]);
                        if best.is_none_or(|b| inside > b.0) {
                            best = Some((inside, t as usize, l));
                        }
                    }
                }
            }
            if best.is_some_and(|b| b.0 >= -1e-9) {
                break;
            }
        }
        best.map(|(inside, t, l)| {
            if inside >= 0.0 {
                return (t, l);
            }
            let c = l.map(|x| x.max(0.0));
            let s = c[0] + c[1] + c[2];
            (t, c.map(|x| x / s))
        })
    }

    /// The field `u` (one value per vertex) at a located point.
    pub fn interpolate(&self, (t, l): (usize, [f64; 3]), u: &[P2]) -> P2 {
        let tri = self.tris[t];
        let mut out = [0.0; 2];
        for k in 0..3 {
            let d = u[tri[k] as usize];
            out[0] += l[k] * d[0];
            out[1] += l[k] * d[1];
        }
        out
    }
}

/// Per step, a simulated mesh and its displacement at that step (steps may come from different meshes: the
/// load path of several iterations).
pub struct SimulatedMotion {
    pub steps: Vec<(Arc<MeshField>, Vec<P2>)>,
}

impl Motion for SimulatedMotion {
    fn steps(&self) -> usize {
        self.steps.len()
    }

    fn at(&self, k: usize, p: P2) -> Option<P2> {
        let (f, u) = self.steps.get(k)?;
        let loc = f.locate(p)?;
        let d = f.interpolate(loc, u);
        Some([p[0] + d[0], p[1] + d[1]])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_linear_field_is_reproduced_anywhere_inside_and_just_outside() {
        // a 3 x 2 grid of unit quads
        let mut verts = Vec::new();
        for j in 0..3 {
            for i in 0..4 {
                verts.push([f64::from(i), f64::from(j)]);
            }
        }
        let q = |i: u32, j: u32| {
            [
                j * 4 + i,
                j * 4 + i + 1,
                (j + 1) * 4 + i + 1,
                (j + 1) * 4 + i,
            ]
        };
        let quads: Vec<[u32; 4]> = (0..2).flat_map(|j| (0..3).map(move |i| q(i, j))).collect();
        let f = MeshField::new(&verts, &quads);
        let lin = |p: P2| [0.3 * p[0] - 0.2 * p[1] + 1.0, 0.5 * p[1]];
        let u: Vec<P2> = verts.iter().map(|&p| lin(p)).collect();
        let m = SimulatedMotion {
            steps: vec![(Arc::new(f), u)],
        };
        for p in [
            [0.5, 0.5],
            [2.9, 1.99],
            [1.0, 1.0],
            [0.0, 0.0],
            [3.0, 2.0],
            [1.7, 0.2],
        ] {
            let got = m.at(0, p).expect("inside");
            let want = [p[0] + lin(p)[0], p[1] + lin(p)[1]];
            assert!(
                (got[0] - want[0]).abs() < 1e-12 && (got[1] - want[1]).abs() < 1e-12,
                "{p:?}: {got:?}"
            );
        }
        // just outside (rounding at the boundary): the nearest triangle, clamped
        let got = m.at(0, [3.0 + 1e-12, 1.0]).expect("clamped");
        assert!((got[0] - (3.0 + lin([3.0, 1.0])[0])).abs() < 1e-9);
        assert!(m.at(1, [0.5, 0.5]).is_none());
    }
}
