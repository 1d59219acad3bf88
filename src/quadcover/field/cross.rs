//! Per-triangle cross field (docs/design.md §3): z_t = (cos 4θ_t, sin 4θ_t), Σ_edges w_e |z_t − z_t'|² with w_e the
//! dual-edge ratio |e| / |c_t − c_t'|, every triangle with a constrained edge held at that edge's direction; then a
//! few passes "solve with a small pull towards the normalised field" on the same factorisation pattern.
//!
//! With requested sizes (`TriMesh::sized`) the field follows the size's conformal connection: a map whose gradient
//! is (h/L)·R(θ) is integrable only where ∇θ = (φ_y, −φ_x), φ = ln(h/L) (Cauchy–Riemann for ln f′ = φ − iθ), so
//! the rotation expected from t to t′ is ω = φ_y·Δx − φ_x·Δy over the centroid step Δ (∇φ averaged over the two
//! triangles), and the energy is Σ w_e |z_t′ − R(4ω) z_t|². Its holonomy (−∫Δφ) is what the field cannot follow
//! smoothly: singularities gather where the size changes, and the integration then has the strips it needs.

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

/// Per halfedge h, the rotation ω the size field's conformal connection expects from tri(h) to tri(opp h) (module
/// header); None without requested sizes.
pub fn size_connection(tm: &TriMesh) -> Option<Vec<f64>> {
    if !tm.sized || tm.size.len() != tm.verts.len() {
        return None;
    }
    let grad: Vec<geom::P2> = (0..tm.n_tris())
        .map(|t| {
            let [a, b, c] = tm.tris[t].map(|v| tm.verts[v as usize]);
            let f = tm.tris[t].map(|v| (tm.h / tm.size[v as usize]).ln());
            let twice_area = geom::orient(a, b, c);
            let mut g = [0.0, 0.0];
            for (fi, e) in [
                (f[0], geom::sub(c, b)),
                (f[1], geom::sub(a, c)),
                (f[2], geom::sub(b, a)),
            ] {
                // ∇λ_i = J e_i / 2A with e_i the edge opposite vertex i (counter-clockwise)
                g[0] -= fi * e[1] / twice_area;
                g[1] += fi * e[0] / twice_area;
            }
            g
        })
        .collect();
    let mut omega = vec![0.0; tm.opp.len()];
    for (h, &o) in tm.opp.iter().enumerate() {
        if o == crate::mesh::trimesh::NONE {
            continue;
        }
        let (t, u) = (h / 3, (o / 3) as usize);
        let d = geom::sub(tm.centroid(u), tm.centroid(t));
        let g = [
            0.5 * (grad[t][0] + grad[u][0]),
            0.5 * (grad[t][1] + grad[u][1]),
        ];
        omega[h] = g[1] * d[0] - g[0] * d[1];
    }
    Some(omega)
}

pub fn cross_field(tm: &TriMesh, budget: &Budget) -> Result<CrossField> {
    if let Some(omega) = size_connection(tm) {
        return connected_cross_field(tm, &omega, budget);
    }
    let nt = tm.n_tris();
    let Start {
        mut z,
        held,
        free,
        idx,
    } = start(tm);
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
                target[t] = unit(z[t]);
            }
        }
    }
    Ok(field(&z, held))
}

/// The boundary-held directions (z = (cos 4φ, sin 4φ)) and the free triangles with their unknown index.
struct Start {
    z: Vec<[f64; 2]>,
    held: Vec<bool>,
    free: Vec<usize>,
    idx: Vec<usize>,
}

fn start(tm: &TriMesh) -> Start {
    let nt = tm.n_tris();
    let mut z = vec![[0.0f64; 2]; nt];
    let mut held = vec![false; nt];
    for t in 0..nt {
        if let Some(phi) = held_direction(tm, t) {
            held[t] = true;
            z[t] = [(4.0 * phi).cos(), (4.0 * phi).sin()];
        }
    }
    let free: Vec<usize> = (0..nt).filter(|&t| !held[t]).collect();
    let mut idx = vec![usize::MAX; nt];
    for (i, &t) in free.iter().enumerate() {
        idx[t] = i;
    }
    Start { z, held, free, idx }
}

/// z / |z|, or (1, 0) for a vanishing z: the pull target of a pass.
fn unit(z: [f64; 2]) -> [f64; 2] {
    let n = geom::norm(z);
    if n > 1e-12 {
        [z[0] / n, z[1] / n]
    } else {
        [1.0, 0.0]
    }
}

/// The cross field of the solved z (θ = arg z / 4).
fn field(z: &[[f64; 2]], held: Vec<bool>) -> CrossField {
    let theta = z.iter().map(|z| z[1].atan2(z[0]) / 4.0).collect();
    CrossField { theta, held }
}

/// `cross_field` with the size connection `omega` (per halfedge): one 2×2 block per free triangle, the coupling of
/// a dual edge t–u is −w·R(4ω)ᵀ in row t, column u (the energy Σ w |z_u − R(4ω) z_t|²), held triangles on the right.
fn connected_cross_field(tm: &TriMesh, omega: &[f64], budget: &Budget) -> Result<CrossField> {
    let nt = tm.n_tris();
    let Start {
        mut z,
        held,
        free,
        idx,
    } = start(tm);
    let nf = free.len();
    if nf == 0 {
        return Ok(field(&z, held));
    }
    let centroid: Vec<geom::P2> = (0..nt).map(|t| tm.centroid(t)).collect();
    let area: Vec<f64> = (0..nt).map(|t| tm.tri_area(t)).collect();
    let mean_area = area.iter().sum::<f64>() / nt as f64;
    // edges (t, u, w, rotation R(4ω) from t to u as (cos, sin))
    let edges: Vec<(usize, usize, f64, [f64; 2])> = tm
        .dual_edges(&centroid)
        .filter(|&(_, t, u, _)| !(held[t] && held[u]))
        .map(|(h, t, u, w)| {
            let a = 4.0 * omega[h as usize];
            (t, u, w, [a.cos(), a.sin()])
        })
        .collect();
    // lower-triangle entries: the two diagonals of each block, then four per free–free edge
    let mut pattern: Vec<(usize, usize)> = (0..2 * nf).map(|i| (i, i)).collect();
    for &(t, u, _, _) in &edges {
        if !held[t] && !held[u] {
            let (r, c) = (idx[t].max(idx[u]), idx[t].min(idx[u]));
            for (i, j) in [(0, 0), (0, 1), (1, 0), (1, 1)] {
                pattern.push((2 * r + i, 2 * c + j));
            }
        }
    }
    let mut solver = SpdSolver::new(2 * nf, &pattern)?;
    let assemble = |pull: f64| -> Vec<f64> {
        let mut vals = vec![0.0; pattern.len()];
        for (i, &t) in free.iter().enumerate() {
            vals[2 * i] = pull * area[t] / mean_area;
            vals[2 * i + 1] = pull * area[t] / mean_area;
        }
        let mut k = 2 * nf;
        for &(t, u, w, [c, s]) in &edges {
            for x in [t, u] {
                if !held[x] {
                    vals[2 * idx[x]] += w;
                    vals[2 * idx[x] + 1] += w;
                }
            }
            if !held[t] && !held[u] {
                // block (row t, column u) = −w Qᵀ, (row u, column t) = −w Q, Q = [[c, −s], [s, c]]
                let block = if idx[t] > idx[u] {
                    [[c, s], [-s, c]]
                } else {
                    [[c, -s], [s, c]]
                };
                for row in block {
                    for q in row {
                        vals[k] = -w * q;
                        k += 1;
                    }
                }
            }
        }
        vals
    };
    let mut target = vec![[0.0f64; 2]; nt];
    for pass in 0..=PULL_PASSES {
        let pull = if pass == 0 { 0.0 } else { PULL };
        if pass <= 1 {
            solver.factor(&assemble(pull))?;
        }
        budget.check(crate::budget::Stage::Field)?;
        let mut rhs = vec![0.0; 2 * nf];
        for (i, &t) in free.iter().enumerate() {
            for c in 0..2 {
                rhs[2 * i + c] = pull * area[t] / mean_area * target[t][c];
            }
        }
        for &(t, u, w, [c, s]) in &edges {
            if !held[t] && held[u] {
                // stationarity in z_t: z_t − Qᵀ z_u
                let zu = z[u];
                rhs[2 * idx[t]] += w * (c * zu[0] + s * zu[1]);
                rhs[2 * idx[t] + 1] += w * (-s * zu[0] + c * zu[1]);
            }
            if held[t] && !held[u] {
                // in z_u: z_u − Q z_t
                let zt = z[t];
                rhs[2 * idx[u]] += w * (c * zt[0] - s * zt[1]);
                rhs[2 * idx[u] + 1] += w * (s * zt[0] + c * zt[1]);
            }
        }
        solver.solve(&mut rhs)?;
        for (i, &t) in free.iter().enumerate() {
            z[t] = [rhs[2 * i], rhs[2 * i + 1]];
            target[t] = unit(z[t]);
        }
    }
    Ok(field(&z, held))
}
