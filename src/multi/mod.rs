//! Multi-geometry (design.md §8): one quad mesh for every step of a simulation.
//!
//! Boundary counts from the steps: each plain boundary vertex (one sector) gets the count n ≥ 1 that maximises its
//! worst corner over the initial geometry and the steps, min_k sin(α_k/n), where that beats its current count by
//! `COUNT_GAIN`; the missing quads come from period-jump path edits (as for low-angle corners) and a vertex whose
//! count changes becomes a corner (a chain break). α_k is measured at the scale of one quad: from v to the boundary
//! vertices about h away along the boundary (or the nearer corner), at step k's positions.

use crate::budget::Budget;
use crate::mesh::geom::{self, P2};
use crate::mesh::trimesh::TriMesh;
use crate::problem::Result;
use crate::quadcover::field::topology::Topology;
use crate::quadcover::seamless::{seamless_stage_with, SeamlessOutcome};

/// Smallest improvement of min_k sin(α_k/n) for which a boundary count is changed.
pub const COUNT_GAIN: f64 = 0.1;
/// Largest count considered.
const MAX_COUNT: i32 = 6;
/// Largest number of path edits from the steps.
const MAX_EDITS: usize = 64;

/// Steps of the vertices of `fine` (a refinement of `coarse` whose first vertices are coarse's), by locating the
/// added vertices in the coarse triangles.
pub fn extend_steps(coarse: &TriMesh, steps: &[Vec<P2>], fine: &TriMesh) -> Vec<Vec<P2>> {
    if steps.is_empty() {
        return Vec::new();
    }
    let n0 = coarse.n_verts();
    let extra: Vec<P2> = fine.verts[n0..].to_vec();
    let loc = crate::pipeline::locate(coarse, &extra);
    steps
        .iter()
        .map(|s| {
            let mut out = s[..n0].to_vec();
            for &(t, b) in &loc {
                let tri = coarse.tris[t as usize];
                let mut x = [0.0, 0.0];
                for k in 0..3 {
                    x[0] += b[k] * s[tri[k] as usize][0];
                    x[1] += b[k] * s[tri[k] as usize][1];
                }
                out.push(x);
            }
            out
        })
        .collect()
}

/// Domain-side angle at v between the boundary neighbours `prev` and `next` (domain on the left of prev → v → next).
pub(crate) fn domain_angle(pos: &[P2], prev: u32, v: u32, next: u32) -> f64 {
    let c = pos[v as usize];
    let a = geom::sub(pos[next as usize], c);
    let b = geom::sub(pos[prev as usize], c);
    let ang = geom::cross(a, b).atan2(geom::dot(a, b));
    if ang <= 0.0 {
        ang + 2.0 * std::f64::consts::PI
    } else {
        ang
    }
}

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

/// Per boundary vertex of each loop (domain on the left): the loop neighbours about h away (stopping at corners).
pub(crate) fn quad_scale_neighbours(tm: &TriMesh) -> Vec<(u32, u32, u32)> {
    let mut out = Vec::new();
    for (li, l) in tm.loops.iter().enumerate() {
        let mut l = l.clone();
        if tm.loop_reversed.get(li).copied().unwrap_or(false) {
            l.reverse();
        }
        let m = l.len();
        if m < 3 {
            continue;
        }
        for i in 0..m {
            let v = l[i];
            let walk = |dir: isize| -> u32 {
                let mut len = 0.0;
                let mut j = i as isize;
                let mut last = v;
                for _ in 0..m - 1 {
                    j = (j + dir).rem_euclid(m as isize);
                    let w = l[j as usize];
                    len += geom::dist(tm.verts[last as usize], tm.verts[w as usize]);
                    last = w;
                    if len >= tm.h || tm.corner[w as usize] {
                        break;
                    }
                }
                last
            };
            out.push((walk(-1), v, walk(1)));
        }
    }
    out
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
        budget.check("topology")?;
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

/// Edge matrix [x1 − x0, x2 − x0] of triangle t at positions `pos`.
fn edge_matrix(tm: &TriMesh, pos: &[P2], t: usize) -> [[f64; 2]; 2] {
    let [i, j, k] = tm.tris[t].map(|v| pos[v as usize]);
    let (e1, e2) = (geom::sub(j, i), geom::sub(k, i));
    [[e1[0], e2[0]], [e1[1], e2[1]]]
}

fn mul(a: &[[f64; 2]; 2], b: &[[f64; 2]; 2]) -> [[f64; 2]; 2] {
    let mut c = [[0.0; 2]; 2];
    for i in 0..2 {
        for j in 0..2 {
            c[i][j] = a[i][0] * b[0][j] + a[i][1] * b[1][j];
        }
    }
    c
}

fn det(a: &[[f64; 2]; 2]) -> f64 {
    a[0][0] * a[1][1] - a[0][1] * a[1][0]
}

/// Unit-determinant stretch of a deformation gradient F: S/√det S with S = √(FᵀF) (the polar decomposition
/// F = QS); None where F does not keep the orientation.
pub fn unit_stretch(f: &[[f64; 2]; 2]) -> Option<[[f64; 2]; 2]> {
    let d = det(f);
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
            let dd = det(&d0);
            let inv = [
                [d0[1][1] / dd, -d0[0][1] / dd],
                [-d0[1][0] / dd, d0[0][0] / dd],
            ];
            let mut m = [[1.0, 0.0], [0.0, 1.0]];
            let mut n = 1.0;
            for p in pos {
                let f = mul(&edge_matrix(mesh, p, t), &inv);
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
            let sd = det(&r).max(1e-300).sqrt();
            for row in &mut r {
                for x in row.iter_mut() {
                    *x /= sd;
                }
            }
            r
        })
        .collect()
}

/// What the integration of a multi-geometry request targets (design.md §8).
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
    mul(&ft, &[[c, -s], [s, c]])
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
                let mut f = mul(&edge_matrix(mesh, p, t), &inv);
                let df = det(&f);
                if !(df > 0.0 && df.is_finite()) {
                    continue;
                }
                if unit {
                    let k = 1.0 / df.sqrt();
                    f = f.map(|row| row.map(|x| x * k));
                }
                let c = mul(&[[f[0][0], f[1][0]], [f[0][1], f[1][1]]], &f);
                let dist =
                    ((c[0][0] - 1.0).powi(2) + 2.0 * c[0][1].powi(2) + (c[1][1] - 1.0).powi(2))
                        .sqrt();
                models.push((step_model(&f, d.get(t).copied().unwrap_or(0.0)), dist));
            }
            let mean_det = models.iter().map(|(m, _)| det(m)).sum::<f64>() / models.len() as f64;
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
            let ok = |m: &[[f64; 2]; 2]| det(m) >= MIN_MEAN_DET * mean_det;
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

/// The seamless stage with boundary counts from the steps (`steps` per vertex of `tm`, internal coordinates) and
/// integration towards `model`.
pub fn seamless_stage_steps(
    tm: &TriMesh,
    steps: &[Vec<P2>],
    seed: u64,
    budget: &Budget,
    model: StepModel,
) -> Result<SeamlessOutcome> {
    let hook = |mesh: &mut TriMesh, topo: &mut Topology, b: &Budget| -> Result<usize> {
        let n = count_edits(tm, steps, mesh, topo, b)?;
        if steps.is_empty() {
            return Ok(n);
        }
        match model {
            StepModel::Initial => {}
            StepModel::MeanStretch => {
                let pos = extend_steps(tm, steps, mesh);
                topo.target = Some(mean_stretch(mesh, &pos));
            }
            StepModel::PerStepField { unit } => {
                let pos = extend_steps(tm, steps, mesh);
                let held = held_rotations(mesh, &topo.held, &pos);
                let delta = topo.step_rotations(mesh, &held, b)?;
                topo.target = Some(mean_models(mesh, &pos, &delta, unit).0);
            }
        }
        Ok(n)
    };
    seamless_stage_with(tm, seed, budget, &hook)
}

/// The inverse of triangle t's edge matrix at `from` (the identity for a degenerate triangle).
fn inverse_edges(tm: &TriMesh, from: &[P2], t: usize) -> [[f64; 2]; 2] {
    let d0 = edge_matrix(tm, from, t);
    let dd = det(&d0);
    if dd == 0.0 {
        return [[1.0, 0.0], [0.0, 1.0]];
    }
    [
        [d0[1][1] / dd, -d0[0][1] / dd],
        [-d0[1][0] / dd, d0[0][0] / dd],
    ]
}

/// Quality-monotone smoothing over every step (the multi-geometry form of `smooth::smooth`): an interior quad
/// vertex moves (parallelogram-rule average in the initial geometry, and shorter steps towards it) only when the
/// worst scaled Jacobian of its quads over the initial geometry and all steps improves. A trial position's step
/// positions follow its origin triangle's deformation gradient; moved vertices are relocated at the end, so step
/// positions stay exact interpolations. `steps` per step, per vertex of `tm`. Returns the number of moves.
///
/// The cost is that of the trials over every step, so: each quad's worst over the steps and its step are kept
/// (the "before" of its vertices), a trial looks first at each quad's worst step and stops at the first quad and
/// step not above, edge lengths are kept per quad and step (a trial recomputes the two edges at the vertex), the
/// deformation gradients per vertex, and a vertex is tried again only when a vertex of its quads (or itself)
/// moved since its last trial. None of this changes a decision: the result is bit for bit that of the plain loop.
pub fn smooth_steps(
    q: &mut crate::mesh::quadmesh::QuadMesh,
    tm: &TriMesh,
    steps: &[Vec<P2>],
    passes: usize,
) -> usize {
    use crate::quality::{quad_edges, quad_min_sj_of};
    let n = q.verts.len();
    let nq = q.quads.len();
    let ns = steps.len() + 1;
    let interp = |s: &[P2], (t, b): (u32, [f64; 3])| -> P2 {
        let tri = tm.tris[t as usize];
        let mut x = [0.0, 0.0];
        for k in 0..3 {
            x = geom::add(x, geom::scale(s[tri[k] as usize], b[k]));
        }
        x
    };
    // x[k][v]: position of quad vertex v at step k (k = 0: initial)
    let mut x: Vec<Vec<P2>> = Vec::with_capacity(ns);
    x.push(q.verts.clone());
    for s in steps {
        x.push(q.origin.iter().map(|&o| interp(s, o)).collect());
    }
    // incident[v]: (quad, position of v in it)
    let mut incident: Vec<Vec<(u32, u8)>> = vec![Vec::new(); n];
    for (k, quad) in q.quads.iter().enumerate() {
        for (i, &v) in quad.iter().enumerate() {
            incident[v as usize].push((k as u32, i as u8));
        }
    }
    // star[v]: the vertices of v's quads (v included)
    let star: Vec<Vec<u32>> = incident
        .iter()
        .map(|qs| {
            let mut s: Vec<u32> = qs.iter().flat_map(|&(k, _)| q.quads[k as usize]).collect();
            s.sort_unstable();
            s.dedup();
            s
        })
        .collect();
    let topo = crate::quality::topology(n, &q.quads);
    // len[(qk·ns + k)·4 + j]: length of edge j of quad qk at step k; qmin[qk]: its worst over the steps
    let mut len = vec![0.0; nq * ns * 4];
    let mut qmin = vec![f64::INFINITY; nq];
    let mut qarg = vec![0u32; nq];
    for (qk, quad) in q.quads.iter().enumerate() {
        for (k, xk) in x.iter().enumerate() {
            let e = quad_edges(quad.map(|i| xk[i as usize]));
            let l = e.map(geom::norm);
            len[(qk * ns + k) * 4..(qk * ns + k) * 4 + 4].copy_from_slice(&l);
            let s = quad_min_sj_of(&e, &l);
            if s < qmin[qk] {
                (qmin[qk], qarg[qk]) = (s, k as u32);
            }
        }
    }
    // Are all quads of v, v displaced by f[k]·d at step k, above `bar` at every step? On success `out` holds each
    // incident quad's new worst over the steps and `out_len` the new lengths of its two edges at v, per step.
    // (A NaN figure is skipped, as f64::min skips it.)
    let above = |x: &[Vec<P2>],
                 len: &[f64],
                 f: &[[[f64; 2]; 2]],
                 v: usize,
                 d: P2,
                 bar: f64,
                 qarg: &[u32],
                 out: &mut Vec<(f64, u32)>,
                 out_len: &mut Vec<[f64; 2]>| {
        let m = incident[v].len();
        let sj_at = |k: usize, qk: u32, i: u8, pv: P2| -> ([P2; 4], [f64; 4]) {
            let xk = &x[k];
            let quad = q.quads[qk as usize];
            let i = i as usize;
            let (ip, io) = ((i + 3) % 4, (i + 2) % 4);
            let mut p = [pv; 4];
            p[(i + 1) % 4] = xk[quad[(i + 1) % 4] as usize];
            p[io] = xk[quad[io] as usize];
            p[ip] = xk[quad[ip] as usize];
            let e = quad_edges(p);
            let base = (qk as usize * ns + k) * 4;
            let mut l = [len[base], len[base + 1], len[base + 2], len[base + 3]];
            l[i] = geom::norm(e[i]);
            l[ip] = geom::norm(e[ip]);
            (e, l)
        };
        // first each quad at its current worst step, where a trial that fails mostly fails
        for &(qk, i) in &incident[v] {
            let k = qarg[qk as usize] as usize;
            let (e, l) = sj_at(k, qk, i, geom::add(x[k][v], mat_vec2(&f[k], d)));
            if quad_min_sj_of(&e, &l) <= bar {
                return false;
            }
        }
        out.clear();
        out.resize(m, (f64::INFINITY, 0));
        out_len.resize(m * ns, [0.0; 2]);
        for k in 0..ns {
            let xk = &x[k];
            let pv = geom::add(xk[v], mat_vec2(&f[k], d));
            for (j, &(qk, i)) in incident[v].iter().enumerate() {
                let (e, l) = sj_at(k, qk, i, pv);
                let s = quad_min_sj_of(&e, &l);
                if s <= bar {
                    return false;
                }
                if s < out[j].0 {
                    out[j] = (s, k as u32);
                }
                let (i, ip) = (i as usize, (i as usize + 3) % 4);
                out_len[j * ns + k] = [l[i], l[ip]];
            }
        }
        true
    };
    let mut moved = vec![false; n];
    let mut moves = 0;
    // clock: number of moves so far; moved_at[v]: clock after v's last move; tried_at[v]: clock at v's last trial
    let mut clock = 0u64;
    let mut moved_at = vec![0u64; n];
    let mut tried_at: Vec<Option<u64>> = vec![None; n];
    // per vertex: the deformation gradient of its origin triangle at every step (k = 0: the identity)
    let mut grads: Vec<Vec<[[f64; 2]; 2]>> = vec![Vec::new(); n];
    let mut fresh: Vec<(f64, u32)> = Vec::new();
    let mut fresh_len: Vec<[f64; 2]> = Vec::new();
    for _ in 0..passes {
        let mut changed = 0;
        for v in 0..n {
            if topo.on_boundary[v] || incident[v].is_empty() {
                continue;
            }
            if let Some(t0) = tried_at[v] {
                if star[v].iter().all(|&w| moved_at[w as usize] <= t0) {
                    continue; // nothing it depends on has moved: the same trial would fail again
                }
            }
            tried_at[v] = Some(clock);
            if grads[v].is_empty() {
                let t = q.origin[v].0 as usize;
                let f = &mut grads[v];
                f.push([[1.0, 0.0], [0.0, 1.0]]);
                if det(&edge_matrix(tm, &tm.verts, t)) == 0.0 {
                    f.extend(steps.iter().map(|_| [[1.0, 0.0], [0.0, 1.0]]));
                } else {
                    let inv = inverse_edges(tm, &tm.verts, t);
                    f.extend(steps.iter().map(|s| mul(&edge_matrix(tm, s, t), &inv)));
                }
            }
            let f = &grads[v];
            let old = x[0][v];
            let before = incident[v]
                .iter()
                .map(|&(k, _)| qmin[k as usize])
                .fold(f64::INFINITY, f64::min);
            let mut target = [0.0, 0.0];
            for &(k, i) in &incident[v] {
                let quad = q.quads[k as usize];
                let i = i as usize;
                let (a, b, c) = (
                    x[0][quad[(i + 1) % 4] as usize],
                    x[0][quad[(i + 2) % 4] as usize],
                    x[0][quad[(i + 3) % 4] as usize],
                );
                target = geom::add(target, geom::sub(geom::add(a, c), b));
            }
            target = geom::scale(target, 1.0 / incident[v].len() as f64);
            // the parallelogram average, then shorter steps towards it; for a vertex of a bad quad also steps in
            // eight directions, a fraction of its shortest edge long (untangles a corner the extraction left
            // folded, as beside a tiny step)
            let mut trials: Vec<P2> = [1.0, 0.5, 0.25]
                .iter()
                .map(|&s| geom::scale(geom::sub(target, old), s))
                .collect();
            if before < BAD_QUAD {
                let rmin = incident[v]
                    .iter()
                    .map(|&(qk, i)| {
                        let base = qk as usize * ns * 4;
                        let (i, ip) = (i as usize, (i as usize + 3) % 4);
                        len[base + i].min(len[base + ip])
                    })
                    .fold(f64::INFINITY, f64::min);
                for r in [0.5, 0.25, 0.1] {
                    for j in 0..8 {
                        let a = j as f64 * std::f64::consts::FRAC_PI_4;
                        trials.push([r * rmin * a.cos(), r * rmin * a.sin()]);
                    }
                }
            }
            let best = trials.into_iter().find(|&d| {
                above(
                    &x,
                    &len,
                    f,
                    v,
                    d,
                    before + 1e-9,
                    &qarg,
                    &mut fresh,
                    &mut fresh_len,
                )
            });
            if let Some(d) = best {
                for k in 0..ns {
                    x[k][v] = geom::add(x[k][v], mat_vec2(&f[k], d));
                }
                for (j, &(qk, i)) in incident[v].iter().enumerate() {
                    (qmin[qk as usize], qarg[qk as usize]) = fresh[j];
                    let (i, ip) = (i as usize, (i as usize + 3) % 4);
                    for k in 0..ns {
                        let base = (qk as usize * ns + k) * 4;
                        len[base + i] = fresh_len[j * ns + k][0];
                        len[base + ip] = fresh_len[j * ns + k][1];
                    }
                }
                clock += 1;
                moved_at[v] = clock;
                moved[v] = true;
                changed += 1;
            }
        }
        moves += changed;
        if changed == 0 {
            break;
        }
    }
    let idx: Vec<usize> = (0..n).filter(|&v| moved[v]).collect();
    if !idx.is_empty() {
        let pts: Vec<P2> = idx.iter().map(|&v| x[0][v]).collect();
        let loc = crate::pipeline::locate(tm, &pts);
        for (&v, &(t, b)) in idx.iter().zip(&loc) {
            if b.iter().all(|&y| y >= -1e-9) {
                q.origin[v] = (t, b);
                q.verts[v] = x[0][v];
            }
        }
    }
    moves
}

/// Worst scaled Jacobian below which a vertex the parallelogram average cannot improve tries directional steps.
const BAD_QUAD: f64 = 0.2;

fn mat_vec2(m: &[[f64; 2]; 2], v: P2) -> P2 {
    [
        m[0][0] * v[0] + m[0][1] * v[1],
        m[1][0] * v[0] + m[1][1] * v[1],
    ]
}

/// What `diagnostics.steps_motion` says for polygon input with steps.
pub const HARMONIC_MOTION: &str = "harmonic: the steps move the polygon's points; boundary and feature vertices of the triangulation follow their input segment linearly, interior vertices by a P1 Laplace solve per step with those Dirichlet values (one factorisation)";

/// Polygon input with steps: per step, the position of every vertex of the triangulation `tm` of `d`. `steps` per
/// step, per input point (d.points order, internal coordinates). Vertices on a boundary or feature segment move
/// with the segment's ends (linear interpolation); interior vertices by a harmonic (P1 Laplace) extension.
pub fn harmonic_steps(
    d: &crate::input::domain::PolygonDomain,
    tm: &TriMesh,
    steps: &[Vec<P2>],
) -> Result<Vec<Vec<P2>>> {
    use crate::mesh::trimesh::NONE;
    if steps.is_empty() {
        return Ok(Vec::new());
    }
    let nv = tm.n_verts();
    // input segments (point indices)
    let mut segs: Vec<(usize, usize)> = Vec::new();
    for ring in &d.rings {
        for i in 0..ring.len() {
            segs.push((ring[i], ring[(i + 1) % ring.len()]));
        }
    }
    for f in &d.features {
        for w in f.points.windows(2) {
            segs.push((w[0], w[1]));
        }
    }
    // Dirichlet vertices: (segment end a, end b, parameter s) or an input point
    #[derive(Clone, Copy)]
    enum Fix {
        Free,
        Point(usize),
        Seg(usize, usize, f64),
    }
    let mut fix = vec![Fix::Free; nv];
    for (i, &v) in tm.point_vertex.iter().enumerate() {
        if v != NONE && (v as usize) < nv {
            fix[v as usize] = Fix::Point(d.rep(i));
        }
    }
    let mut on_constrained = vec![false; nv];
    for h in 0..tm.opp.len() {
        if tm.constrained[h] || tm.opp[h] == NONE {
            on_constrained[tm.from(h as u32) as usize] = true;
            on_constrained[tm.to(h as u32) as usize] = true;
        }
    }
    for v in 0..nv {
        if !on_constrained[v] || !matches!(fix[v], Fix::Free) {
            continue;
        }
        let p = tm.verts[v];
        let mut best = (f64::INFINITY, 0, 0, 0.0);
        for &(a, b) in &segs {
            let (pa, pb) = (d.points[a], d.points[b]);
            let e = geom::sub(pb, pa);
            let l2 = geom::dot(e, e);
            if l2 <= 0.0 {
                continue;
            }
            let s = (geom::dot(geom::sub(p, pa), e) / l2).clamp(0.0, 1.0);
            let dist = geom::dist(p, geom::lerp(pa, pb, s));
            if dist < best.0 {
                best = (dist, a, b, s);
            }
        }
        if best.0.is_finite() {
            fix[v] = Fix::Seg(best.1, best.2, best.3);
        }
    }
    // interior unknowns
    let mut idx = vec![usize::MAX; nv];
    let mut n = 0;
    for v in 0..nv {
        if matches!(fix[v], Fix::Free) {
            idx[v] = n;
            n += 1;
        }
    }
    let fixed_pos = |s: &[P2], v: usize| -> P2 {
        match fix[v] {
            Fix::Point(i) => s[i],
            Fix::Seg(a, b, t) => geom::lerp(s[a], s[b], t),
            Fix::Free => tm.verts[v],
        }
    };
    let mut out: Vec<Vec<P2>> = steps
        .iter()
        .map(|s| (0..nv).map(|v| fixed_pos(s, v)).collect())
        .collect();
    if n == 0 {
        return Ok(out);
    }
    let mut entries = Vec::new();
    let mut vals = Vec::new();
    let mut local = Vec::with_capacity(tm.n_tris());
    for t in 0..tm.n_tris() {
        let (g, area) = crate::quadcover::seamless::integrate::gradients(tm, t);
        let mut k = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                k[i][j] = area * geom::dot(g[i], g[j]);
            }
        }
        let tri = tm.tris[t];
        for i in 0..3 {
            for j in 0..3 {
                let (a, b) = (idx[tri[i] as usize], idx[tri[j] as usize]);
                if a != usize::MAX && b != usize::MAX && a >= b {
                    entries.push((a, b));
                    vals.push(k[i][j]);
                }
            }
        }
        local.push(k);
    }
    let mut solver = crate::mesh::linalg::SpdSolver::new(n, &entries)?;
    solver.factor(&vals)?;
    for o in out.iter_mut() {
        let mut rhs = vec![0.0; 2 * n];
        for (t, k) in local.iter().enumerate() {
            let tri = tm.tris[t];
            for i in 0..3 {
                let a = idx[tri[i] as usize];
                if a == usize::MAX {
                    continue;
                }
                for j in 0..3 {
                    let vj = tri[j] as usize;
                    if idx[vj] == usize::MAX {
                        rhs[a] -= k[i][j] * o[vj][0];
                        rhs[n + a] -= k[i][j] * o[vj][1];
                    }
                }
            }
        }
        solver.solve_cols(&mut rhs, 2)?;
        for v in 0..nv {
            if idx[v] != usize::MAX {
                o[v] = [rhs[idx[v]], rhs[n + idx[v]]];
            }
        }
    }
    Ok(out)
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
            assert!(det(mt) >= MIN_MEAN_DET, "{mt:?}");
            assert!(mt[0][0] < 0.0 && mt[1][1] < 0.0);
        }
    }
}
