//! What the integration of a multi-geometry request targets: per triangle a 2×2 model M with ∇u ≈ M a/h,
//! ∇v ≈ M b/h, from the steps' deformation gradients and the per-step cross-field rotations.

use super::steps::extend_steps;
use crate::budget::Budget;
use crate::mesh::geom::{self, P2};
use crate::mesh::linalg::mat2;
use crate::mesh::trimesh::{edge_matrix, inverse_edges, TriMesh};
use crate::problem::Result;
use crate::quadcover::field::topology::Topology;

/// Unit-determinant stretch of a deformation gradient F: S/√det S with S = √(FᵀF) (the polar decomposition
/// F = QS); None where F does not keep the orientation.
pub fn unit_stretch(f: &[[f64; 2]; 2]) -> Option<[[f64; 2]; 2]> {
    let d = mat2::det(f);
    if !(d > 0.0 && d.is_finite()) {
        return None;
    }
    // C = FᵀF, √C = (C + √det C·I)/√(tr C + 2√det C), det √C = det F
    let c = [
        [
            f[0][0] * f[0][0] + f[1][0] * f[1][0],
            f[0][0] * f[0][1] + f[1][0] * f[1][1],
        ],
        [
            f[0][1] * f[0][0] + f[1][1] * f[1][0],
            f[0][1] * f[0][1] + f[1][1] * f[1][1],
        ],
    ];
    let s = (c[0][0] + c[1][1] + 2.0 * d).sqrt();
    let k = 1.0 / (s * d.sqrt());
    Some([
        [(c[0][0] + d) * k, c[0][1] * k],
        [c[1][0] * k, (c[1][1] + d) * k],
    ])
}

/// Per triangle of `mesh`: the mean over the initial geometry and the steps of the unit-determinant stretch of
/// each step's deformation gradient (the per-step models' mean; an SPD mean is always positive). `pos` per step,
/// per vertex of `mesh`.
pub fn mean_stretch(mesh: &TriMesh, pos: &[Vec<P2>]) -> Vec<[[f64; 2]; 2]> {
    (0..mesh.n_tris())
        .map(|t| {
            let d0 = edge_matrix(mesh, &mesh.verts, t);
            let dd = mat2::det(&d0);
            let inv = [
                [d0[1][1] / dd, -d0[0][1] / dd],
                [-d0[1][0] / dd, d0[0][0] / dd],
            ];
            let mut m = [[1.0, 0.0], [0.0, 1.0]];
            let mut n = 1.0;
            for p in pos {
                let f = mat2::mul(&edge_matrix(mesh, p, t), &inv);
                if let Some(s) = unit_stretch(&f) {
                    for i in 0..2 {
                        for j in 0..2 {
                            m[i][j] += s[i][j];
                        }
                    }
                    n += 1.0;
                }
            }
            // the mean, back to unit determinant
            let mut r = m.map(|row| row.map(|x| x / n));
            let sd = mat2::det(&r).max(1e-300).sqrt();
            for row in &mut r {
                for x in row.iter_mut() {
                    *x /= sd;
                }
            }
            r
        })
        .collect()
}

/// What the integration of a multi-geometry request targets (docs/design.md §8).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StepModel {
    /// Boundary counts from the steps only; the integration targets the initial cross field.
    Initial,
    /// The mean over the steps of the unit-determinant stretch of the deformation gradients, applied to the
    /// initial cross field (`mean_stretch`; the method before the per-step fields, kept for comparison).
    MeanStretch,
    /// One cross field per step on the shared topology, per-step models pulled back to the initial geometry,
    /// their mean (`mean_models`); `unit`: each per-step model scaled to unit determinant.
    PerStepField { unit: bool },
}

/// The default of multi-geometry requests (measured on bumper_block, see `mean_models`).
pub const DEFAULT_MODEL: StepModel = StepModel::PerStepField { unit: false };

/// Per step (`pos`, per vertex of `mesh`), per triangle: the rotation of the held triangles' cross from the
/// initial geometry, i.e. of their first constrained edge (the one `cross::held_direction` holds them at), each
/// step unwrapped from the previous one so that it moves continuously; 0 for the other triangles.
pub fn held_rotations(mesh: &TriMesh, held: &[bool], pos: &[Vec<P2>]) -> Vec<Vec<f64>> {
    use std::f64::consts::PI;
    let nt = mesh.n_tris();
    let edge: Vec<Option<(usize, usize)>> = (0..nt)
        .map(|t| {
            if !held.get(t).copied().unwrap_or(false) {
                return None;
            }
            (0..3)
                .map(|i| (3 * t + i) as u32)
                .find(|&h| mesh.constrained[h as usize])
                .map(|h| (mesh.from(h) as usize, mesh.to(h) as usize))
        })
        .collect();
    let angle = |p: &[P2], (a, b): (usize, usize)| -> f64 {
        let d = geom::sub(p[b], p[a]);
        d[1].atan2(d[0])
    };
    let mut prev: Vec<f64> = (0..nt)
        .map(|t| edge[t].map_or(0.0, |e| angle(&mesh.verts, e)))
        .collect();
    let mut acc = vec![0.0; nt];
    pos.iter()
        .map(|p| {
            for t in 0..nt {
                if let Some(e) = edge[t] {
                    let phi = angle(p, e);
                    // the step's change, in (−π, π]
                    let mut d = (phi - prev[t]).rem_euclid(2.0 * PI);
                    if d > PI {
                        d -= 2.0 * PI;
                    }
                    acc[t] += d;
                    prev[t] = phi;
                }
            }
            acc.clone()
        })
        .collect()
}

/// The per-step model of a triangle: with F its deformation gradient from the initial geometry to step k and δ
/// the rotation of its cross at that step, the step-k targets ∇ₓu = a_k/h, ∇ₓv = b_k/h (a_k = R(δ) a_0) pulled
/// back to the initial geometry are ∇u = Fᵀ a_k/h = M a_0/h, ∇v = M b_0/h with M = Fᵀ R(δ). A rigid motion whose
/// rotation the field follows gives M = I.
pub fn step_model(f: &[[f64; 2]; 2], delta: f64) -> [[f64; 2]; 2] {
    let (s, c) = delta.sin_cos();
    let ft = [[f[0][0], f[1][0]], [f[0][1], f[1][1]]];
    mat2::mul(&ft, &[[c, -s], [s, c]])
}

/// A mean model is accepted when its determinant is at least this fraction of the mean of the per-step ones.
const MIN_MEAN_DET: f64 = 0.05;

/// Weights of the most distorted steps tried, in turn, where the plain mean is not positive enough.
const DISTORTION_WEIGHTS: [f64; 5] = [4.0, 16.0, 64.0, 256.0, 1024.0];

/// Per triangle of `mesh`: the mean of the per-step models (`step_model`) over the initial geometry (M = I) and
/// the steps (`pos` per step, per vertex of `mesh`; `delta` per step, per triangle, from
/// `Topology::step_rotations`). `unit`: each model divided by √det F. Steps that invert the triangle are left
/// out. Where the mean's determinant is not positive enough (below `MIN_MEAN_DET` of the per-step mean), the
/// steps are weighted by 1 + c·d_k/max d (d_k = |FᵀF − I|, the step's deviation from a rotation) for growing c,
/// and at worst the most distorted step's model alone is used, so every triangle's target is positive.
/// Returns the models and the number of triangles that needed the weighting.
pub fn mean_models(
    mesh: &TriMesh,
    pos: &[Vec<P2>],
    delta: &[Vec<f64>],
    unit: bool,
) -> (Vec<[[f64; 2]; 2]>, usize) {
    let mut reweighted = 0;
    let mut models: Vec<([[f64; 2]; 2], f64)> = Vec::with_capacity(pos.len() + 1);
    let out = (0..mesh.n_tris())
        .map(|t| {
            models.clear();
            models.push(([[1.0, 0.0], [0.0, 1.0]], 0.0));
            let inv = inverse_edges(mesh, &mesh.verts, t);
            for (p, d) in pos.iter().zip(delta) {
                let mut f = mat2::mul(&edge_matrix(mesh, p, t), &inv);
                let df = mat2::det(&f);
                if !(df > 0.0 && df.is_finite()) {
                    continue;
                }
                if unit {
                    let k = 1.0 / df.sqrt();
                    f = f.map(|row| row.map(|x| x * k));
                }
                let c = mat2::mul(&[[f[0][0], f[1][0]], [f[0][1], f[1][1]]], &f);
                let dist =
                    ((c[0][0] - 1.0).powi(2) + 2.0 * c[0][1].powi(2) + (c[1][1] - 1.0).powi(2))
                        .sqrt();
                models.push((step_model(&f, d.get(t).copied().unwrap_or(0.0)), dist));
            }
            let mean_det =
                models.iter().map(|(m, _)| mat2::det(m)).sum::<f64>() / models.len() as f64;
            let dmax = models.iter().map(|m| m.1).fold(0.0, f64::max);
            let weighted = |c: f64| -> [[f64; 2]; 2] {
                let mut s = [[0.0; 2]; 2];
                let mut wsum = 0.0;
                for (m, d) in &models {
                    let w = if dmax > 0.0 { 1.0 + c * d / dmax } else { 1.0 };
                    for i in 0..2 {
                        for j in 0..2 {
                            s[i][j] += w * m[i][j];
                        }
                    }
                    wsum += w;
                }
                s.map(|row| row.map(|x| x / wsum))
            };
            let ok = |m: &[[f64; 2]; 2]| mat2::det(m) >= MIN_MEAN_DET * mean_det;
            let m = weighted(0.0);
            if ok(&m) {
                return m;
            }
            reweighted += 1;
            for c in DISTORTION_WEIGHTS {
                let m = weighted(c);
                if ok(&m) {
                    return m;
                }
            }
            models
                .iter()
                .max_by(|a, b| a.1.total_cmp(&b.1))
                .map_or([[1.0, 0.0], [0.0, 1.0]], |m| m.0)
        })
        .collect();
    (out, reweighted)
}

/// Sets the integration target of the topology from the steps (`steps` per vertex of `coarse`; `mesh` is the
/// prepared triangulation the topology lives on).
pub fn set_target(
    model: StepModel,
    coarse: &TriMesh,
    steps: &[Vec<P2>],
    mesh: &TriMesh,
    topo: &mut Topology,
    budget: &Budget,
) -> Result<()> {
    if steps.is_empty() {
        return Ok(());
    }
    match model {
        StepModel::Initial => {}
        StepModel::MeanStretch => {
            let pos = extend_steps(coarse, steps, mesh);
            topo.target = Some(mean_stretch(mesh, &pos));
        }
        StepModel::PerStepField { unit } => {
            let pos = extend_steps(coarse, steps, mesh);
            let held = held_rotations(mesh, &topo.held, &pos);
            let delta = topo.step_rotations(mesh, &held, budget)?;
            topo.target = Some(mean_models(mesh, &pos, &delta, unit).0);
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn multi_unit_stretch_drops_rotation_and_volume() {
        // F = R(30°)·diag(4, 1): S/√det S = diag(2, 0.5)
        let (c, s) = (30f64.to_radians().cos(), 30f64.to_radians().sin());
        let f = [[4.0 * c, -s], [4.0 * s, c]];
        let m = unit_stretch(&f).expect("orientation kept");
        assert!((m[0][0] - 2.0).abs() < 1e-12 && (m[1][1] - 0.5).abs() < 1e-12);
        assert!(m[0][1].abs() < 1e-12 && m[1][0].abs() < 1e-12);
        assert!(unit_stretch(&[[1.0, 0.0], [0.0, -1.0]]).is_none());
    }

    fn square() -> (TriMesh, Topology) {
        let tm = crate::quadcover::field::topology::tests::mesh(
            &[[0., 0.], [10., 0.], [10., 6.], [0., 6.]],
            &[],
            1.0,
        );
        let cf =
            crate::quadcover::field::cross::cross_field(&tm, &Budget::unlimited()).expect("field");
        let topo = Topology::new(&tm, &cf);
        (tm, topo)
    }

    #[test]
    fn multi_rigid_step_field_follows_the_rotation() {
        use std::f64::consts::FRAC_PI_2;
        let (tm, topo) = square();
        // five steps of a rigid motion turning by 0.4 rad each (2 rad in all: the held angles are unwrapped past
        // π/2 and π), with a translation
        let phis: Vec<f64> = (1..=5).map(|k| 0.4 * k as f64).collect();
        let pos: Vec<Vec<P2>> = phis
            .iter()
            .map(|&a| {
                let (s, c) = a.sin_cos();
                tm.verts
                    .iter()
                    .map(|p| [c * p[0] - s * p[1] + 3.0, s * p[0] + c * p[1] - 1.0])
                    .collect()
            })
            .collect();
        let held = held_rotations(&tm, &topo.held, &pos);
        let delta = topo
            .step_rotations(&tm, &held, &Budget::unlimited())
            .expect("step fields");
        for (k, &phi) in phis.iter().enumerate() {
            for t in 0..tm.n_tris() {
                if topo.held[t] {
                    assert!((held[k][t] - phi).abs() < 1e-12, "held {t}: {}", held[k][t]);
                }
                assert!((delta[k][t] - phi).abs() < 1e-9, "step {k} tri {t}");
            }
            // θ_k = θ + δ_k is the re-smoothing with p fixed on step k's positions, held at step k's edges
            let mut moved = tm.clone();
            moved.verts = pos[k].clone();
            let mut tk = topo.clone();
            for t in 0..tm.n_tris() {
                if tk.held[t] {
                    tk.theta[t] += held[k][t];
                    let phi_e =
                        crate::quadcover::field::cross::held_direction(&moved, t).expect("edge");
                    let r = (tk.theta[t] - phi_e) / FRAC_PI_2;
                    assert!((r - r.round()).abs() < 1e-9, "held {t} off its step edge");
                }
            }
            tk.resmooth(&moved, &Budget::unlimited()).expect("resmooth");
            assert_eq!(tk.p, topo.p);
            for t in 0..tm.n_tris() {
                let th = topo.theta[t] + delta[k][t];
                assert!((tk.theta[t] - th).abs() < 1e-9, "step {k} tri {t}");
            }
        }
        // the per-step models of a rigid motion followed by the field are the initial one: J_k = J_0
        for unit in [false, true] {
            let (m, reweighted) = mean_models(&tm, &pos, &delta, unit);
            assert_eq!(reweighted, 0);
            for mt in &m {
                for i in 0..2 {
                    for j in 0..2 {
                        let want = if i == j { 1.0 } else { 0.0 };
                        assert!((mt[i][j] - want).abs() < 1e-9, "{mt:?}");
                    }
                }
            }
        }
    }

    #[test]
    fn multi_mean_model_weights_up_the_distorted_step() {
        // one step stretching by diag(2, 1/2) while the field turns by π: M_1 = −diag(2, 1/2) and the plain mean
        // (I + M_1)/2 = diag(−1/2, 1/4) is inverted; weighting the distorted step makes every target positive
        let (tm, _) = square();
        let pos = vec![tm
            .verts
            .iter()
            .map(|p| [2.0 * p[0], 0.5 * p[1]])
            .collect::<Vec<P2>>()];
        let delta = vec![vec![std::f64::consts::PI; tm.n_tris()]];
        let (m, reweighted) = mean_models(&tm, &pos, &delta, false);
        assert_eq!(reweighted, tm.n_tris());
        for mt in &m {
            assert!(mat2::det(mt) >= MIN_MEAN_DET, "{mt:?}");
            assert!(mt[0][0] < 0.0 && mt[1][1] < 0.0);
        }
    }
}
