//! Per-triangle cross field (docs/design.md §3): z_t = (cos 4θ_t, sin 4θ_t), Σ_edges w_e |z_t − z_t'|² with w_e the
//! dual-edge ratio |e| / |c_t − c_t'|, every triangle with a constrained edge held at that edge's direction; then a
//! few passes "solve with a small pull towards the normalised field" on the same factorisation pattern.

use crate::budget::Budget;
use crate::mesh::geom;
use crate::mesh::linalg::SpdSolver;
use crate::mesh::trimesh::TriMesh;
use crate::problem::Result;

#[derive(Debug, Clone)]
pub struct CrossField {
    /// θ_t per triangle (radians; from the solve in (−π/4, π/4]).
    pub theta: Vec<f64>,
    /// Triangles held at the direction of one of their constrained edges.
    pub held: Vec<bool>,
}

/// Direction (radians) of the first constrained edge of t, if any.
pub fn held_direction(tm: &TriMesh, t: usize) -> Option<f64> {
    (0..3)
        .map(|i| (3 * t + i) as u32)
        .find(|&h| tm.constrained[h as usize])
        .map(|h| {
            let d = geom::sub(tm.verts[tm.to(h) as usize], tm.verts[tm.from(h) as usize]);
            d[1].atan2(d[0])
        })
}

/// Strength of the pull towards the normalised field, relative to a unit dual-edge weight, per unit of mean area.
const PULL: f64 = 0.1;
const PULL_PASSES: usize = 3;

pub fn cross_field(tm: &TriMesh, budget: &Budget) -> Result<CrossField> {
    let nt = tm.n_tris();
    let mut z = vec![[0.0f64; 2]; nt];
    let mut held = vec![false; nt];
    for t in 0..nt {
        if let Some(phi) = held_direction(tm, t) {
            held[t] = true;
            z[t] = [(4.0 * phi).cos(), (4.0 * phi).sin()];
        }
    }
    let mut idx = vec![usize::MAX; nt];
    let mut free = Vec::new();
    for t in 0..nt {
        if !held[t] {
            idx[t] = free.len();
            free.push(t);
        }
    }
    let nf = free.len();
    if nf > 0 {
        let centroid: Vec<geom::P2> = (0..nt).map(|t| tm.centroid(t)).collect();
        let area: Vec<f64> = (0..nt).map(|t| tm.tri_area(t)).collect();
        let mean_area = area.iter().sum::<f64>() / nt as f64;
        // edges: (t, t', w)
        let mut edges = Vec::new();
        for (_, t, u, w) in tm.dual_edges(&centroid) {
            if held[t] && held[u] {
                continue;
            }
            edges.push((t, u, w));
        }
        let mut pattern: Vec<(usize, usize)> = (0..nf).map(|i| (i, i)).collect();
        for &(t, u, _) in &edges {
            if !held[t] && !held[u] {
                pattern.push((idx[t].max(idx[u]), idx[t].min(idx[u])));
            }
        }
        let mut solver = SpdSolver::new(nf, &pattern)?;
        let assemble = |pull: f64| -> Vec<f64> {
            let mut vals = vec![0.0; pattern.len()];
            for (i, &t) in free.iter().enumerate() {
                vals[i] = pull * area[t] / mean_area;
            }
            let mut k = nf;
            for &(t, u, w) in &edges {
                if !held[t] {
                    vals[idx[t]] += w;
                }
                if !held[u] {
                    vals[idx[u]] += w;
                }
                if !held[t] && !held[u] {
                    vals[k] = -w;
                    k += 1;
                }
            }
            vals
        };
        // the first pass without pull (harmonic), then the same pattern refactored once with the pull
        let mut target = vec![[0.0f64; 2]; nt];
        for pass in 0..=PULL_PASSES {
            let pull = if pass == 0 { 0.0 } else { PULL };
            if pass <= 1 {
                solver.factor(&assemble(pull))?;
            }
            budget.check(crate::budget::Stage::Field)?;
            let mut rhs = vec![0.0; 2 * nf];
            for c in 0..2 {
                let r = &mut rhs[c * nf..(c + 1) * nf];
                for (i, &t) in free.iter().enumerate() {
                    r[i] = pull * area[t] / mean_area * target[t][c];
                }
                for &(t, u, w) in &edges {
                    if !held[t] && held[u] {
                        r[idx[t]] += w * z[u][c];
                    }
                    if held[t] && !held[u] {
                        r[idx[u]] += w * z[t][c];
                    }
                }
            }
            solver.solve_cols(&mut rhs, 2)?;
            for c in 0..2 {
                for (i, &t) in free.iter().enumerate() {
                    z[t][c] = rhs[c * nf + i];
                }
            }
            for &t in &free {
                let n = geom::norm(z[t]);
                target[t] = if n > 1e-12 {
                    [z[t][0] / n, z[t][1] / n]
                } else {
                    [1.0, 0.0]
                };
            }
        }
    }
    let theta = z.iter().map(|z| z[1].atan2(z[0]) / 4.0).collect();
    Ok(CrossField { theta, held })
}
