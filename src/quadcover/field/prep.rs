//! Preparation of a triangulation for the cross field and the seamless map (docs/design.md §2, "Preprocess"):
//! no triangle keeps two constrained edges (the edge opposite the shared corner is split at its midpoint, which
//! splits both triangles on it; a triangle with three constrained edges gets its barycentre) and no interior edge
//! joins two vertices of one boundary or feature chain (split at its midpoint). Only unconstrained edges are split,
//! so loops, features, corners and `point_vertex` keep their vertices; new vertices are appended.

use super::Chains;
use crate::mesh::geom;
use crate::mesh::trimesh::{TriMesh, NONE};
use crate::problem::{Problem, ProblemKind, Result};
use std::collections::HashSet;

fn edge_key(a: u32, b: u32) -> (u32, u32) {
    (a.min(b), a.max(b))
}

/// Splits until no triangle has two constrained edges and no interior edge joins two vertices of one chain.
/// Panics only if the splits broke manifoldness, which they cannot; the pipeline calls `try_prepare`.
pub fn prepare(tm: TriMesh) -> TriMesh {
    match try_prepare(tm) {
        Ok(m) => m,
        Err(p) => panic!("{p}"),
    }
}

/// `prepare` with the (impossible) failure of an invariant as a Problem.
pub fn try_prepare(mut tm: TriMesh) -> Result<TriMesh> {
    let constrained: HashSet<(u32, u32)> = (0..tm.opp.len() as u32)
        .filter(|&h| tm.constrained[h as usize] && tm.opp[h as usize] != NONE)
        .map(|h| edge_key(tm.from(h), tm.to(h)))
        .collect();
    let chains = Chains::new(&tm);
    for _pass in 0..64 {
        // candidate halfedges to split (interior, unconstrained) and triangles to fill with a barycentre
        let mut split: Vec<u32> = Vec::new();
        let mut bary: Vec<usize> = Vec::new();
        for t in 0..tm.n_tris() {
            let hs = [3 * t as u32, 3 * t as u32 + 1, 3 * t as u32 + 2];
            let nc = hs.iter().filter(|&&h| tm.constrained[h as usize]).count();
            if nc == 3 {
                bary.push(t);
            } else if nc == 2 {
                // the unconstrained edge is opposite the corner shared by the two constrained ones
                if let Some(&h) = hs.iter().find(|&&h| !tm.constrained[h as usize]) {
                    split.push(h);
                }
            }
        }
        for h in 0..tm.opp.len() as u32 {
            let o = tm.opp[h as usize];
            if o != NONE
                && h < o
                && !tm.constrained[h as usize]
                && chains.share(tm.from(h), tm.to(h))
            {
                split.push(h);
            }
        }
        if split.is_empty() && bary.is_empty() {
            break;
        }
        let mut touched = vec![false; tm.n_tris()];
        let mut new_tris: Vec<[u32; 3]> = Vec::new();
        for t in bary {
            if touched[t] {
                continue;
            }
            touched[t] = true;
            let [a, b, c] = tm.tris[t];
            let m = tm.verts.len() as u32;
            tm.verts.push(tm.centroid(t));
            if tm.size.len() + 1 == tm.verts.len() {
                let s = [a, b, c].iter().map(|&v| tm.size[v as usize]).sum::<f64>() / 3.0;
                tm.size.push(s);
            }
            tm.tris[t] = [a, b, m];
            new_tris.push([b, c, m]);
            new_tris.push([c, a, m]);
        }
        for h in split {
            let o = tm.opp[h as usize];
            let (t, t2) = (
                (h / 3) as usize,
                if o == NONE {
                    usize::MAX
                } else {
                    (o / 3) as usize
                },
            );
            if touched[t] || (t2 != usize::MAX && touched[t2]) {
                continue;
            }
            let (a, b) = (tm.from(h), tm.to(h));
            let c = tm.from(TriMesh::prev(h));
            let m = tm.verts.len() as u32;
            tm.verts
                .push(geom::lerp(tm.verts[a as usize], tm.verts[b as usize], 0.5));
            if tm.size.len() + 1 == tm.verts.len() {
                let s = 0.5 * (tm.size[a as usize] + tm.size[b as usize]);
                tm.size.push(s);
            }
            touched[t] = true;
            tm.tris[t] = [a, m, c];
            new_tris.push([m, b, c]);
            if t2 != usize::MAX {
                touched[t2] = true;
                let d = tm.from(TriMesh::prev(o));
                tm.tris[t2] = [b, m, d];
                new_tris.push([m, a, d]);
            }
        }
        tm.tris.extend(new_tris);
        rebuild(&mut tm, &constrained)?;
    }
    tm.corner.resize(tm.verts.len(), false);
    tm.check().map_err(|e| {
        Problem::new(
            ProblemKind::Internal,
            format!("prepare broke a mesh invariant: {e}"),
        )
    })?;
    Ok(tm)
}

/// Rebuilds `opp` and `constrained` after splits (the constrained edge set is unchanged by them).
fn rebuild(tm: &mut TriMesh, constrained: &HashSet<(u32, u32)>) -> Result<()> {
    // the splits keep the mesh manifold and consistently oriented, so this cannot fail
    tm.opp = TriMesh::build_opp(&tm.tris).map_err(|(t, _, why)| {
        Problem::new(
            ProblemKind::Internal,
            format!("prepare: triangle {t}: {why}"),
        )
    })?;
    tm.constrained = (0..tm.opp.len() as u32)
        .map(|h| {
            tm.opp[h as usize] == NONE || constrained.contains(&edge_key(tm.from(h), tm.to(h)))
        })
        .collect();
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::budget::Budget;
    use crate::input::domain::validate_polygon;

    pub(crate) fn check_prepared(tm: &TriMesh) {
        tm.check().expect("invariants");
        let chains = Chains::new(tm);
        for t in 0..tm.n_tris() {
            let nc = (0..3).filter(|&i| tm.constrained[3 * t + i]).count();
            assert!(nc <= 1, "triangle {t} keeps {nc} constrained edges");
        }
        for h in 0..tm.opp.len() as u32 {
            if tm.opp[h as usize] != NONE && !tm.constrained[h as usize] {
                assert!(
                    !chains.share(tm.from(h), tm.to(h)),
                    "edge {h} joins two vertices of one chain"
                );
            }
        }
    }

    #[test]
    fn wedge_tip_is_split() {
        let outer = vec![[0., 0.], [100., 0.], [100., 8.75]];
        let d = validate_polygon(&outer, &[], &[], 30.0).expect("valid");
        let h = 1.4 / d.transform.scale;
        let tm =
            crate::input::triangulate::triangulate_uniform(&d, h / 3.0, h, &Budget::unlimited())
                .expect("tri");
        let area = tm.area();
        let nv = tm.n_verts();
        let p = prepare(tm.clone());
        check_prepared(&p);
        assert!(p.n_verts() > nv);
        assert!((p.area() - area).abs() < 1e-12);
        assert_eq!(p.loops, tm.loops);
        assert_eq!(p.corners, tm.corners);
        assert_eq!(p.point_vertex, tm.point_vertex);
        assert_eq!(p.corner.len(), p.n_verts());
    }

    #[test]
    fn single_triangle_gets_barycentre() {
        let outer = vec![[0., 0.], [1., 0.], [0., 1.]];
        let d = validate_polygon(&outer, &[], &[], 30.0).expect("valid");
        let tm =
            crate::input::triangulate::triangulate_uniform(&d, 10.0, 10.0, &Budget::unlimited())
                .expect("tri");
        assert_eq!(tm.n_tris(), 1);
        let p = prepare(tm);
        check_prepared(&p);
    }
}
