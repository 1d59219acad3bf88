//! Quality-monotone smoothing of the interior vertices of an extracted quad mesh: each vertex tries the
//! parallelogram-rule average of its quads (and shorter steps towards it) and moves only when the worst scaled
//! Jacobian of its quads improves. Boundary vertices stay where extraction put them (on the input boundary).
//! Moved vertices get a new (triangle, barycentric) origin so that step positions stay exact interpolations.

use crate::geom::{self, P2};
use crate::quadmesh::QuadMesh;
use crate::quality::quad_figures;
use crate::trimesh::TriMesh;

fn worst(q: &QuadMesh, quads: &[u32], v: u32, p: P2) -> f64 {
    let mut w = f64::INFINITY;
    for &k in quads {
        let pts = q.quads[k as usize].map(|i| if i == v { p } else { q.verts[i as usize] });
        w = w.min(quad_figures(pts).0);
    }
    w
}

/// Returns the number of vertex moves made.
pub fn smooth(q: &mut QuadMesh, tm: &TriMesh, passes: usize) -> usize {
    let n = q.verts.len();
    let mut incident: Vec<Vec<u32>> = vec![Vec::new(); n];
    for (k, quad) in q.quads.iter().enumerate() {
        for &v in quad {
            incident[v as usize].push(k as u32);
        }
    }
    let topo = crate::quality::topology(n, &q.quads);
    let mut moved = vec![false; n];
    let mut moves = 0;
    for _ in 0..passes {
        let mut changed = 0;
        for v in 0..n {
            if topo.on_boundary[v] || incident[v].is_empty() {
                continue;
            }
            let old = q.verts[v];
            let before = worst(q, &incident[v], v as u32, old);
            // parallelogram rule: in quad (v, a, b, c), v ≈ a + c − b
            let mut target = [0.0, 0.0];
            for &k in &incident[v] {
                let quad = q.quads[k as usize];
                let i = quad.iter().position(|&x| x == v as u32).unwrap_or(0);
                let (a, b, c) = (
                    q.verts[quad[(i + 1) % 4] as usize],
                    q.verts[quad[(i + 2) % 4] as usize],
                    q.verts[quad[(i + 3) % 4] as usize],
                );
                target = geom::add(target, geom::sub(geom::add(a, c), b));
            }
            target = geom::scale(target, 1.0 / incident[v].len() as f64);
            let mut best = (before, old);
            for t in [1.0, 0.5, 0.25] {
                let p = geom::lerp(old, target, t);
                let w = worst(q, &incident[v], v as u32, p);
                if w > best.0 + 1e-9 {
                    best = (w, p);
                    break;
                }
            }
            if best.1 != old {
                q.verts[v] = best.1;
                moved[v] = true;
                changed += 1;
            }
        }
        moves += changed;
        if changed == 0 {
            break;
        }
    }
    // new origins of the moved vertices
    let idx: Vec<usize> = (0..n).filter(|&v| moved[v]).collect();
    if !idx.is_empty() {
        let pts: Vec<P2> = idx.iter().map(|&v| q.verts[v]).collect();
        let loc = crate::pipeline::locate(tm, &pts);
        for (&v, &(t, b)) in idx.iter().zip(&loc) {
            if b.iter().all(|&x| x >= -1e-9) {
                q.origin[v] = (t, b);
            } else {
                // outside the triangulation (a chord across a concave curve): keep the old position
                let (t0, b0) = q.origin[v];
                let tri = tm.tris[t0 as usize];
                let mut x = [0.0, 0.0];
                for k in 0..3 {
                    x = geom::add(x, geom::scale(tm.verts[tri[k] as usize], b0[k]));
                }
                q.verts[v] = x;
            }
        }
    }
    moves
}
