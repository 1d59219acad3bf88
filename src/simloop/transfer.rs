//! From a simulated mesh back to the section: the displacement of each of the request's points.
//!
//! Every point of a polygon request lies on the mesh's chain for its loop or feature (the mesh keeps the input
//! boundary to 1e-9 h, and every input corner is a mesh vertex), so its displacement is the linear interpolation
//! of the displacements at the ends of the nearest chain edge, at the point's projection onto that edge. The
//! section's interior is not transferred: the service extends the points' motion harmonically.

use crate::mesh::geom::P2;

/// The chain edge nearest to `p`: its two vertices and the parameter of the projection (0 at the first).
fn nearest_edge(p: P2, chain: &[u32], closed: bool, verts: &[P2]) -> Option<(usize, usize, f64)> {
    let n = chain.len();
    let edges = if closed { n } else { n.saturating_sub(1) };
    let mut best: Option<(f64, usize, usize, f64)> = None;
    for k in 0..edges {
        let (a, b) = (chain[k] as usize, chain[(k + 1) % n] as usize);
        let (pa, pb) = (verts[a], verts[b]);
        let d = [pb[0] - pa[0], pb[1] - pa[1]];
        let len2 = d[0] * d[0] + d[1] * d[1];
        let t = if len2 > 0.0 {
            (((p[0] - pa[0]) * d[0] + (p[1] - pa[1]) * d[1]) / len2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let q = [pa[0] + t * d[0], pa[1] + t * d[1]];
        let dist2 = (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2);
        if best.is_none_or(|b| dist2 < b.0) {
            best = Some((dist2, a, b, t));
        }
    }
    best.map(|(_, a, b, t)| (a, b, t))
}

/// The displacement of each point of `lists` (the request's outer loop, holes, then features, in order), given
/// the mesh's `verts`, its `chains` (answer.boundary: loops then features, parallel to `lists`) and the
/// displacement `u` of every mesh vertex. `loops` is how many of the lists are closed loops.
pub fn point_displacements(
    lists: &[&[P2]],
    loops: usize,
    chains: &[Vec<u32>],
    verts: &[P2],
    u: &[P2],
) -> Option<Vec<P2>> {
    if lists.len() != chains.len() {
        return None;
    }
    let mut out = Vec::with_capacity(lists.iter().map(|l| l.len()).sum());
    for (k, (pts, chain)) in lists.iter().zip(chains).enumerate() {
        for &p in *pts {
            let (a, b, t) = nearest_edge(p, chain, k < loops, verts)?;
            out.push([
                u[a][0] + t * (u[b][0] - u[a][0]),
                u[a][1] + t * (u[b][1] - u[a][1]),
            ]);
        }
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_point_between_two_chain_vertices_moves_by_the_interpolated_displacement() {
        // a unit square chain; the input has a point at a quarter of the bottom edge and one at a corner
        let verts = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];
        let u = [[0.0, 0.0], [0.4, 0.0], [0.4, -0.2], [0.0, -0.2]];
        let outer: Vec<P2> = vec![[0.25, 0.0], [1.0, 1.0], [0.0, 0.5]];
        let got =
            point_displacements(&[&outer], 1, &[vec![0, 1, 2, 3]], &verts, &u).expect("transfer");
        let want = [[0.1, 0.0], [0.4, -0.2], [0.0, -0.1]];
        for (g, w) in got.iter().zip(want) {
            assert!(
                (g[0] - w[0]).abs() < 1e-12 && (g[1] - w[1]).abs() < 1e-12,
                "{got:?}"
            );
        }
        // the lists must match the chains one to one
        assert!(
            point_displacements(&[&outer, &outer], 1, &[vec![0, 1, 2, 3]], &verts, &u).is_none()
        );
    }
}
