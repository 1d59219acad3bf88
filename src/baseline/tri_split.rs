//! The baseline mesher: every triangle split into three quads through its centroid and edge midpoints.
//! All-quad and valid by construction; the benchmark baseline and quadcover's last-resort fallback.

use crate::mesh::quadmesh::QuadMesh;
use crate::mesh::trimesh::{TriMesh, NONE};

pub fn tri_split(tm: &TriMesh) -> QuadMesh {
    let nv = tm.n_verts();
    let mut verts = tm.verts.clone();
    let mut origin: Vec<(u32, [f64; 3])> = vec![(u32::MAX, [0.0; 3]); nv];
    for (t, tri) in tm.tris.iter().enumerate() {
        for (i, &v) in tri.iter().enumerate() {
            if origin[v as usize].0 == u32::MAX {
                let mut b = [0.0; 3];
                b[i] = 1.0;
                origin[v as usize] = (t as u32, b);
            }
        }
    }
    // one midpoint per undirected edge, keyed by the halfedge with the smaller index
    let mut mid = vec![NONE; tm.opp.len()];
    for h in 0..tm.opp.len() {
        if mid[h] != NONE {
            continue;
        }
        let (a, b) = (
            tm.verts[tm.from(h as u32) as usize],
            tm.verts[tm.to(h as u32) as usize],
        );
        let id = verts.len() as u32;
        verts.push([0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1])]);
        let (t, i) = (h / 3, h % 3);
        let mut bc = [0.0; 3];
        bc[i] = 0.5;
        bc[(i + 1) % 3] = 0.5;
        origin.push((t as u32, bc));
        mid[h] = id;
        if tm.opp[h] != NONE {
            mid[tm.opp[h] as usize] = id;
        }
    }
    let mut quads = Vec::with_capacity(3 * tm.n_tris());
    for (t, tri) in tm.tris.iter().enumerate() {
        let g = verts.len() as u32;
        verts.push(tm.centroid(t));
        origin.push((t as u32, [1.0 / 3.0; 3]));
        let m = [mid[3 * t], mid[3 * t + 1], mid[3 * t + 2]]; // m[i] on edge t[i] -> t[i+1]
        for i in 0..3 {
            quads.push([tri[i], m[i], g, m[(i + 2) % 3]]);
        }
    }
    // chains with the midpoints inserted
    let mut edge_mid = std::collections::HashMap::with_capacity(tm.opp.len());
    for h in 0..tm.opp.len() {
        edge_mid.insert((tm.from(h as u32), tm.to(h as u32)), mid[h]);
    }
    let refine = |chain: &[u32], closed: bool| -> Vec<u32> {
        let mut out = Vec::with_capacity(chain.len() * 2);
        let m = chain.len();
        let edges = if closed { m } else { m.saturating_sub(1) };
        for i in 0..m {
            out.push(chain[i]);
            if i < edges {
                let (a, b) = (chain[i], chain[(i + 1) % m]);
                if let Some(&x) = edge_mid.get(&(a, b)).or_else(|| edge_mid.get(&(b, a))) {
                    out.push(x);
                }
            }
        }
        out
    };
    let loops = tm.loops.iter().map(|c| refine(c, true)).collect();
    let features = tm.features.iter().map(|c| refine(c, false)).collect();
    let mut on_boundary = vec![false; verts.len()];
    for h in 0..tm.opp.len() {
        if tm.opp[h] == NONE {
            on_boundary[tm.from(h as u32) as usize] = true;
            on_boundary[mid[h] as usize] = true;
        }
    }
    QuadMesh {
        verts,
        quads,
        origin,
        loops,
        features,
        corners: tm.corners.clone(),
        on_boundary,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::input::meshinput::from_triangles;
    #[test]
    fn two_triangles_give_six_valid_quads() {
        let v = vec![[0., 0.], [1., 0.], [1., 1.], [0., 1.]];
        let (tm, _, _) =
            from_triangles(&v, &[[0, 1, 2], [0, 2, 3]], &[], 30.0, &[]).expect("valid");
        let q = tri_split(&tm);
        assert_eq!(q.quads.len(), 6);
        q.check().expect("valid quads");
        assert_eq!(q.verts.len(), 4 + 5 + 2);
        assert_eq!(q.loops[0].len(), 8);
        // every vertex reproduces from its barycentric origin
        for (i, &(t, b)) in q.origin.iter().enumerate() {
            let p = crate::mesh::locate::interpolate(&tm, (t, b), &tm.verts);
            assert!((p[0] - q.verts[i][0]).abs() < 1e-15 && (p[1] - q.verts[i][1]).abs() < 1e-15);
        }
    }
}
