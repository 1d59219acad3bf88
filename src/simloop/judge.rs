//! Judging a simulated increment: the deformed quads' min scaled Jacobian, and whether the deformed section
//! still is a section (its boundary does not cross itself).
//!
//! A deck without self-contact lets a folding lip or a closing hole pass through the rubber: every quad can stay
//! well shaped while the body overlaps itself. Such an increment is not a result, and its boundary is not a
//! polygon the next mesh could be built for, so the loop stops trusting the run there.

use crate::mesh::geom::{segment_contact, Contact, P2};
use crate::quality::scaled_jacobians;

/// `verts` moved by `u`.
pub fn deformed(verts: &[P2], u: &[P2]) -> Vec<P2> {
    verts
        .iter()
        .zip(u)
        .map(|(p, d)| [p[0] + d[0], p[1] + d[1]])
        .collect()
}

/// The lowest min scaled Jacobian of `quads` at positions `v`.
pub fn min_sj(v: &[P2], quads: &[[u32; 4]]) -> f64 {
    scaled_jacobians(v, quads)
        .into_iter()
        .fold(f64::INFINITY, f64::min)
}

/// Whether the closed `loops` (vertex indices into `v`) cross themselves or each other at positions `v`. Edges
/// sharing a vertex are not compared; bounding boxes, sorted by their lower x, prune the rest.
pub fn loops_cross(v: &[P2], loops: &[Vec<u32>]) -> bool {
    let mut edges: Vec<(u32, u32)> = Vec::new();
    for l in loops {
        for k in 0..l.len() {
            edges.push((l[k], l[(k + 1) % l.len()]));
        }
    }
    let bbox = |e: &(u32, u32)| {
        let (p, q) = (v[e.0 as usize], v[e.1 as usize]);
        [
            p[0].min(q[0]),
            p[0].max(q[0]),
            p[1].min(q[1]),
            p[1].max(q[1]),
        ]
    };
    let mut order: Vec<(usize, [f64; 4])> = edges
        .iter()
        .enumerate()
        .map(|(i, e)| (i, bbox(e)))
        .collect();
    order.sort_by(|a, b| a.1[0].total_cmp(&b.1[0]));
    for (k, &(i, bi)) in order.iter().enumerate() {
        for &(j, bj) in &order[k + 1..] {
            if bj[0] > bi[1] {
                break;
            }
            if bj[3] < bi[2] || bj[2] > bi[3] {
                continue;
            }
            let (e, f) = (edges[i], edges[j]);
            if e.0 == f.0 || e.0 == f.1 || e.1 == f.0 || e.1 == f.1 {
                continue;
            }
            let (a, b) = (v[e.0 as usize], v[e.1 as usize]);
            if segment_contact(a, b, v[f.0 as usize], v[f.1 as usize]) != Contact::None {
                return true;
            }
        }
    }
    false
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_folded_loop_crosses_and_a_plain_one_does_not() {
        let square = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];
        assert!(!loops_cross(&square, &[vec![0, 1, 2, 3]]));
        // the top right corner pushed through the bottom edge
        let folded = [[0.0, 0.0], [1.0, 0.0], [0.5, -0.5], [0.0, 1.0]];
        assert!(loops_cross(&folded, &[vec![0, 1, 2, 3]]));
        // a hole pushed out through the outer loop
        let v = [
            [0.0, 0.0],
            [4.0, 0.0],
            [4.0, 4.0],
            [0.0, 4.0],
            [1.0, 1.0],
            [1.0, 3.0],
            [5.0, 3.0],
            [3.0, 1.0],
        ];
        assert!(loops_cross(&v, &[vec![0, 1, 2, 3], vec![4, 5, 6, 7]]));
        let mut inside = v;
        inside[6] = [3.0, 3.0];
        assert!(!loops_cross(&inside, &[vec![0, 1, 2, 3], vec![4, 5, 6, 7]]));
    }
}
