//! Boundary counts from the steps: each plain boundary vertex (one sector) gets the count n ≥ 1 that maximises its
//! worst corner over the initial geometry and the steps, min_k sin(α_k/n), where that beats its current count by
//! `COUNT_GAIN`; the missing quads come from period-jump path edits (as for low-angle corners) and a vertex whose
//! count changes becomes a corner (a chain break). α_k is measured at the scale of one quad: from v to the boundary
//! vertices about h away along the boundary (or the nearer corner), at step k's positions.

use super::steps::extend_steps;
use crate::budget::Budget;
use crate::mesh::boundary::{domain_angle, quad_scale_neighbours};
use crate::mesh::geom::P2;
use crate::mesh::trimesh::TriMesh;
use crate::problem::Result;
use crate::quadcover::field::topology::Topology;

/// Smallest improvement of min_k sin(α_k/n) for which a boundary count is changed.
pub const COUNT_GAIN: f64 = 0.1;

/// Largest count considered.
const MAX_COUNT: i32 = 6;

/// Largest number of path edits from the steps.
const MAX_EDITS: usize = 64;

/// The worst corner of count n over the angles: min_k sin(α_k/n) (α/n > π counts as negative).
pub fn worst_corner(alphas: &[f64], n: i32) -> f64 {
    alphas
        .iter()
        .map(|&a| (a / n as f64).sin())
        .fold(f64::INFINITY, f64::min)
}

/// The best count n ≥ 1 for the angles (the smallest on ties).
pub fn best_count(alphas: &[f64]) -> (i32, f64) {
    let mut best = (1, worst_corner(alphas, 1));
    for n in 2..=MAX_COUNT {
        let w = worst_corner(alphas, n);
        if w > best.1 + 1e-12 {
            best = (n, w);
        }
    }
    best
}

/// The topology hook: raises boundary counts to the best over the steps. `steps` are per vertex of `coarse`.
pub fn count_edits(
    coarse: &TriMesh,
    steps: &[Vec<P2>],
    mesh: &mut TriMesh,
    topo: &mut Topology,
    budget: &Budget,
) -> Result<usize> {
    if steps.is_empty() {
        return Ok(0);
    }
    let pos = extend_steps(coarse, steps, mesh);
    let mut edits = 0;
    for (prev, v, next) in quad_scale_neighbours(mesh) {
        budget.check(crate::budget::Stage::Topology)?;
        let sectors = topo.sector_counts(mesh, v);
        if sectors.len() != 1 || topo.fans.n_constrained[v as usize] != 2 {
            continue;
        }
        let (sector, n_cur) = sectors.into_iter().next().unwrap_or_default();
        if n_cur < 1 {
            continue;
        }
        let mut alphas = vec![domain_angle(&mesh.verts, prev, v, next)];
        alphas.extend(pos.iter().map(|s| domain_angle(s, prev, v, next)));
        let (n_best, w_best) = best_count(&alphas);
        if n_best <= n_cur || w_best < worst_corner(&alphas, n_cur) + COUNT_GAIN {
            continue;
        }
        let mut sector = sector;
        let mut n = n_cur;
        while n < n_best && edits < MAX_EDITS {
            match topo.raise_sector(mesh, v, &sector, n) {
                Ok(_) => edits += 1,
                Err(_) => break,
            }
            let s = topo.sector_counts(mesh, v);
            let Some((s0, n0)) = s.into_iter().next() else {
                break;
            };
            sector = s0;
            n = n0;
        }
        if n != n_cur && !mesh.corner[v as usize] {
            mesh.corner[v as usize] = true;
            mesh.corners.push(v);
        }
    }
    Ok(edits)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn multi_count_opening_corner_gets_two() {
        let d = |x: f64| x.to_radians();
        // 90° opening to 180°: one quad goes flat, two stay at 45°–90°
        let (n, w) = best_count(&[d(90.0), d(135.0), d(180.0)]);
        assert_eq!(n, 2);
        assert!((w - d(45.0).sin()).abs() < 1e-12);
        // a straight boundary keeps 2, a 90° corner 1
        assert_eq!(best_count(&[d(180.0), d(175.0)]).0, 2);
        assert_eq!(best_count(&[d(90.0), d(80.0)]).0, 1);
    }
}
