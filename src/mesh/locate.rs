//! Points of the plane as (triangle, barycentric) in a triangulation, and back: the one place a vertex origin is
//! located and the one place it is evaluated.

use crate::mesh::geom::{self, P2};
use crate::mesh::trimesh::TriMesh;

/// The point with origin (t, b) at per-vertex positions `pos` (the triangulation's own vertices or a step's):
/// Σ b_k pos[tri_k], summed from zero in corner order (every caller gets the same bits).
pub fn interpolate(tm: &TriMesh, (t, b): (u32, [f64; 3]), pos: &[P2]) -> P2 {
    let tri = tm.tris[t as usize];
    let mut x = [0.0, 0.0];
    for k in 0..3 {
        let p = pos[tri[k] as usize];
        x[0] += b[k] * p[0];
        x[1] += b[k] * p[1];
    }
    x
}

/// (triangle, barycentric) of each point in the mesh (the nearest triangle for points on no triangle).
pub fn locate(tm: &TriMesh, pts: &[P2]) -> Vec<(u32, [f64; 3])> {
    Locator::new(tm).locate(pts)
}

/// Point location in a triangulation: a uniform grid of about √T × √T cells, each listing the triangles whose
/// bounding box meets it; built once, asked many times.
pub struct Locator {
    tris: Vec<[P2; 3]>,
    lo: P2,
    cell: (f64, f64),
    n: usize,
    /// The triangles of cell (x, y) = `cells[at[y·n + x]..at[y·n + x + 1]]`, in triangle order.
    at: Vec<u32>,
    cells: Vec<u32>,
}

impl Locator {
    pub fn new(tm: &TriMesh) -> Self {
        let (lo, hi) = geom::bbox(tm.verts.iter().copied());
        let n = (tm.n_tris() as f64).sqrt().ceil().max(1.0) as usize;
        let cw = ((hi[0] - lo[0]) / n as f64).max(1e-300);
        let ch = ((hi[1] - lo[1]) / n as f64).max(1e-300);
        let tris: Vec<[P2; 3]> = tm
            .tris
            .iter()
            .map(|t| t.map(|v| tm.verts[v as usize]))
            .collect();
        let mut l = Locator {
            tris,
            lo,
            cell: (cw, ch),
            n,
            at: vec![0; n * n + 1],
            cells: Vec::new(),
        };
        // each triangle's cell range, counted, then filled in triangle order
        let ranges: Vec<((usize, usize), (usize, usize))> = l
            .tris
            .iter()
            .map(|t| {
                let (a, b) = geom::bbox(t.iter().copied());
                (l.cell_of(a), l.cell_of(b))
            })
            .collect();
        for &((x0, y0), (x1, y1)) in &ranges {
            for y in y0..=y1 {
                for x in x0..=x1 {
                    l.at[y * n + x + 1] += 1;
                }
            }
        }
        for c in 0..n * n {
            l.at[c + 1] += l.at[c];
        }
        let mut fill: Vec<u32> = l.at[..n * n].to_vec();
        l.cells = vec![0; l.at[n * n] as usize];
        for (t, &((x0, y0), (x1, y1))) in ranges.iter().enumerate() {
            for y in y0..=y1 {
                for x in x0..=x1 {
                    let c = &mut fill[y * n + x];
                    l.cells[*c as usize] = t as u32;
                    *c += 1;
                }
            }
        }
        l
    }
    fn cell_of(&self, p: P2) -> (usize, usize) {
        (
            (((p[0] - self.lo[0]) / self.cell.0) as usize).min(self.n - 1),
            (((p[1] - self.lo[1]) / self.cell.1) as usize).min(self.n - 1),
        )
    }
    /// (triangle, barycentric) of each point: the triangle of its cell with the largest smallest barycentric
    /// coordinate (the triangle containing it, or the nearest of its cell's).
    pub fn locate(&self, pts: &[P2]) -> Vec<(u32, [f64; 3])> {
        let bary = |t: usize, p: P2| -> [f64; 3] {
            let [a, b, c] = self.tris[t];
            let d = geom::orient(a, b, c);
            [
                geom::orient(b, c, p) / d,
                geom::orient(c, a, p) / d,
                geom::orient(a, b, p) / d,
            ]
        };
        pts.iter()
            .map(|&p| {
                let mut best = (f64::NEG_INFINITY, 0u32, [1.0, 0.0, 0.0]);
                let (x, y) = self.cell_of(p);
                let c = y * self.n + x;
                for &t in &self.cells[self.at[c] as usize..self.at[c + 1] as usize] {
                    let b = bary(t as usize, p);
                    let m = b[0].min(b[1]).min(b[2]);
                    if m > best.0 {
                        best = (m, t, b);
                    }
                }
                (best.1, best.2)
            })
            .collect()
    }
}
