//! Foldover-free optimisation (Garanzha, Kaporin, Kudryavtseva, Protais, Ray, Sokolov, "Foldover-free maps in 50
//! lines of code", 2021) in the reduced variables y of x = N·y + c, so every seam and boundary relation keeps
//! holding exactly. Per triangle J maps the per-triangle model (the triangle turned by −θ' and scaled by 1/h) to
//! its uv triangle; F = Σ A_ref ((1 − λ)|J|² + λ(1 + det²)) / χ(det, ε), χ(D, ε) = (D + √(ε² + D²))/2, minimised
//! by projected Newton while ε decreases as in the paper. Only variables of triangles near the flips move.

use super::constraints::Reduction;
use super::integrate::{corner_uv, flipped, Layout};
use crate::budget::Budget;
use crate::mesh::linalg::SpdSolver;
use crate::mesh::trimesh::TriMesh;
use crate::problem::Result;

const LAMBDA: f64 = 1.0 / 128.0;
/// Floor of the ε reduction rate σ (the paper uses 0.1).
const SIGMA_MIN: f64 = 0.5;
/// Smallest regularisation ε.
const EPS_FLOOR: f64 = 1e-9;
/// Outer iterations at the ε floor without a better worst triangle after which the optimiser stops.
const STALL_ITERATIONS: usize = 3;

fn chi(d: f64, eps: f64) -> f64 {
    let s = (eps * eps + d * d).sqrt();
    if d >= 0.0 {
        0.5 * (d + s)
    } else {
        0.5 * eps * eps / (s - d)
    }
}

fn chi_deriv(d: f64, eps: f64) -> f64 {
    0.5 + 0.5 * d / (eps * eps + d * d).sqrt()
}

#[derive(Debug, Clone)]
pub struct Untangled {
    pub x: Vec<f64>,
    pub flipped: usize,
    /// L-BFGS iterations over all ε steps.
    pub iterations: usize,
}

struct Problem2<'a> {
    red: &'a Reduction,
    /// energy triangles: 6 x indices (u0 u1 u2 v0 v1 v2), inverse reference matrix, reference area
    tris: Vec<([u32; 6], [[f64; 2]; 2], f64)>,
    /// the moving y
    free: Vec<u32>,
    pos_of_y: Vec<u32>,
    /// x rows that depend on a moving y, and the x values with y at its start
    x: Vec<f64>,
    dep_x: Vec<u32>,
    y: Vec<f64>,
}

impl Problem2<'_> {
    fn set(&mut self, z: &[f64]) {
        for (k, &j) in self.free.iter().enumerate() {
            self.y[j as usize] = z[k];
        }
        for &i in &self.dep_x {
            let r = &self.red.rows[i as usize];
            self.x[i as usize] = self.red.c[i as usize]
                + r.iter().map(|&(j, a)| a * self.y[j as usize]).sum::<f64>();
        }
    }
    /// Energy, gradient in z, and the smallest det of J.
    fn eval(&mut self, z: &[f64], eps: f64, grad: Option<&mut [f64]>) -> (f64, f64) {
        self.set(z);
        let mut e = 0.0;
        let mut dmin = f64::INFINITY;
        let mut gx: Vec<(u32, f64)> = Vec::new();
        let want = grad.is_some();
        for (xs, mi, area) in &self.tris {
            let u = |k: usize| self.x[xs[k] as usize];
            let ee = [[u(1) - u(0), u(2) - u(0)], [u(4) - u(3), u(5) - u(3)]];
            let mut j = [[0.0; 2]; 2];
            for r in 0..2 {
                for c in 0..2 {
                    j[r][c] = ee[r][0] * mi[0][c] + ee[r][1] * mi[1][c];
                }
            }
            let d = j[0][0] * j[1][1] - j[0][1] * j[1][0];
            dmin = dmin.min(d);
            let ch = chi(d, eps);
            let fro = j[0][0] * j[0][0] + j[0][1] * j[0][1] + j[1][0] * j[1][0] + j[1][1] * j[1][1];
            let s = (1.0 - LAMBDA) * fro + LAMBDA * (1.0 + d * d);
            e += area * s / ch;
            if want {
                let cof = [[j[1][1], -j[1][0]], [-j[0][1], j[0][0]]];
                let k = area * s * chi_deriv(d, eps) / (ch * ch);
                let mut g = [[0.0; 2]; 2];
                for r in 0..2 {
                    for c in 0..2 {
                        g[r][c] = area
                            * (2.0 * (1.0 - LAMBDA) * j[r][c] + 2.0 * LAMBDA * d * cof[r][c])
                            / ch
                            - k * cof[r][c];
                    }
                }
                // dF/dE = G · Minvᵀ
                let mut ge = [[0.0; 2]; 2];
                for r in 0..2 {
                    for c in 0..2 {
                        ge[r][c] = g[r][0] * mi[c][0] + g[r][1] * mi[c][1];
                    }
                }
                for r in 0..2 {
                    gx.push((xs[3 * r + 1], ge[r][0]));
                    gx.push((xs[3 * r + 2], ge[r][1]));
                    gx.push((xs[3 * r], -ge[r][0] - ge[r][1]));
                }
            }
        }
        if let Some(gz) = grad {
            gz.iter_mut().for_each(|g| *g = 0.0);
            for (i, gv) in gx {
                for &(j, a) in &self.red.rows[i as usize] {
                    let p = self.pos_of_y[j as usize];
                    if p != u32::MAX {
                        gz[p as usize] += a * gv;
                    }
                }
            }
        }
        (e, dmin)
    }
}

/// Symmetric 4×4 eigen-decomposition by cyclic Jacobi rotations: (eigenvalues, eigenvectors as columns).
#[allow(clippy::needless_range_loop)]
fn eig4(mut a: [[f64; 4]; 4]) -> ([f64; 4], [[f64; 4]; 4]) {
    let mut v = [[0.0; 4]; 4];
    for (i, r) in v.iter_mut().enumerate() {
        r[i] = 1.0;
    }
    for _sweep in 0..50 {
        let off: f64 = (0..4)
            .flat_map(|i| (0..4).filter(move |&j| j != i).map(move |j| (i, j)))
            .map(|(i, j)| a[i][j] * a[i][j])
            .sum();
        let norm: f64 = (0..4).map(|i| a[i][i] * a[i][i]).sum::<f64>() + off;
        if off <= 1e-30 * norm.max(1e-300) {
            break;
        }
        for p in 0..3 {
            for q in p + 1..4 {
                if a[p][q].abs() < 1e-300 {
                    continue;
                }
                let th = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
                let t = th.signum() / (th.abs() + (th * th + 1.0).sqrt());
                let t = if th == 0.0 { 1.0 } else { t };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for k in 0..4 {
                    let (akp, akq) = (a[k][p], a[k][q]);
                    a[k][p] = c * akp - s * akq;
                    a[k][q] = s * akp + c * akq;
                }
                for k in 0..4 {
                    let (apk, aqk) = (a[p][k], a[q][k]);
                    a[p][k] = c * apk - s * aqk;
                    a[q][k] = s * apk + c * aqk;
                }
                for r in v.iter_mut() {
                    let (vp, vq) = (r[p], r[q]);
                    r[p] = c * vp - s * vq;
                    r[q] = s * vp + c * vq;
                }
            }
        }
    }
    ([a[0][0], a[1][1], a[2][2], a[3][3]], v)
}

/// Per triangle: energy, gradient and projected (PSD) Hessian with respect to J = [J00, J01, J10, J11].
fn local(j: [[f64; 2]; 2], eps: f64, area: f64) -> (f64, [f64; 4], [[f64; 4]; 4]) {
    let jv = [j[0][0], j[0][1], j[1][0], j[1][1]];
    let d = jv[0] * jv[3] - jv[1] * jv[2];
    let c = [jv[3], -jv[2], -jv[1], jv[0]];
    let (k1, k2) = (1.0 - LAMBDA, LAMBDA);
    let s = k1 * jv.iter().map(|x| x * x).sum::<f64>() + k2 * (1.0 + d * d);
    let gs: Vec<f64> = (0..4)
        .map(|i| 2.0 * k1 * jv[i] + 2.0 * k2 * d * c[i])
        .collect();
    let ch = chi(d, eps);
    let r = (eps * eps + d * d).sqrt();
    let ch1 = 0.5 + 0.5 * d / r;
    let ch2 = 0.5 * eps * eps / (r * r * r);
    // Hessian of D: d²D/dJ00dJ11 = 1, d²D/dJ01dJ10 = −1
    let mut hd = [[0.0; 4]; 4];
    hd[0][3] = 1.0;
    hd[3][0] = 1.0;
    hd[1][2] = -1.0;
    hd[2][1] = -1.0;
    let mut g = [0.0; 4];
    let mut h = [[0.0; 4]; 4];
    for a in 0..4 {
        g[a] = area * (gs[a] / ch - s * ch1 * c[a] / (ch * ch));
        for b in 0..4 {
            let hs = if a == b { 2.0 * k1 } else { 0.0 } + 2.0 * k2 * (c[a] * c[b] + d * hd[a][b]);
            h[a][b] = area
                * (hs / ch
                    - (gs[a] * c[b] + c[a] * gs[b]) * ch1 / (ch * ch)
                    - s * (ch2 * c[a] * c[b] + ch1 * hd[a][b]) / (ch * ch)
                    + 2.0 * s * ch1 * ch1 * c[a] * c[b] / (ch * ch * ch));
        }
    }
    let (lam, v) = eig4(h);
    let mut hp = [[0.0; 4]; 4];
    for k in 0..4 {
        let l = lam[k].max(0.0);
        if l > 0.0 {
            for a in 0..4 {
                for b in 0..4 {
                    hp[a][b] += l * v[a][k] * v[b][k];
                }
            }
        }
    }
    (area * s / ch, g, hp)
}

impl Problem2<'_> {
    /// The 6 local x derivatives of J: dJ[rc]/dx[3r + i] = m[i][c].
    fn jac_coeffs(mi: &[[f64; 2]; 2]) -> [[f64; 2]; 3] {
        [
            [-mi[0][0] - mi[1][0], -mi[0][1] - mi[1][1]],
            [mi[0][0], mi[0][1]],
            [mi[1][0], mi[1][1]],
        ]
    }
    /// Energy, gradient in z and the projected Hessian values for `pattern` (see `hessian_pattern`).
    #[allow(clippy::needless_range_loop)]
    fn eval_newton(&mut self, z: &[f64], eps: f64, gz: &mut [f64], hv: &mut [f64]) -> f64 {
        self.set(z);
        gz.iter_mut().for_each(|g| *g = 0.0);
        hv.iter_mut().for_each(|g| *g = 0.0);
        let mut e = 0.0;
        let mut k = 0;
        for (xs, mi, area) in &self.tris {
            let u = |q: usize| self.x[xs[q] as usize];
            let ee = [[u(1) - u(0), u(2) - u(0)], [u(4) - u(3), u(5) - u(3)]];
            let mut j = [[0.0; 2]; 2];
            for r in 0..2 {
                for c in 0..2 {
                    j[r][c] = ee[r][0] * mi[0][c] + ee[r][1] * mi[1][c];
                }
            }
            let (f, g4, h4) = local(j, eps, *area);
            e += f;
            let m = Self::jac_coeffs(mi);
            // B: 4 × 6, row (r, c) = 2r + c, column 3r + i
            let mut b = [[0.0; 6]; 4];
            for r in 0..2 {
                for c in 0..2 {
                    for i in 0..3 {
                        b[2 * r + c][3 * r + i] = m[i][c];
                    }
                }
            }
            let mut g6 = [0.0; 6];
            let mut h6 = [[0.0; 6]; 6];
            for p in 0..6 {
                g6[p] = (0..4).map(|a| b[a][p] * g4[a]).sum();
                for q in 0..6 {
                    let mut s = 0.0;
                    for a in 0..4 {
                        if b[a][p] != 0.0 {
                            for bb in 0..4 {
                                s += b[a][p] * h4[a][bb] * b[bb][q];
                            }
                        }
                    }
                    h6[p][q] = s;
                }
            }
            for p in 0..6 {
                for &(yj, a) in &self.red.rows[xs[p] as usize] {
                    let pj = self.pos_of_y[yj as usize];
                    if pj != u32::MAX {
                        gz[pj as usize] += a * g6[p];
                    }
                }
            }
            for p in 0..6 {
                for &(yi, ci) in &self.red.rows[xs[p] as usize] {
                    let pi = self.pos_of_y[yi as usize];
                    if pi == u32::MAX {
                        continue;
                    }
                    for q in 0..6 {
                        for &(yj, cj) in &self.red.rows[xs[q] as usize] {
                            let pj = self.pos_of_y[yj as usize];
                            if pj != u32::MAX && pi >= pj {
                                hv[k] += ci * cj * h6[p][q];
                                k += 1;
                            }
                        }
                    }
                }
            }
        }
        e
    }
    #[allow(clippy::needless_range_loop)]
    /// Lower-triangle positions in z of every Hessian contribution, in `eval_newton`'s order, with the diagonal
    /// listed first (for the damping term).
    fn hessian_pattern(&self, nz: usize) -> Vec<(usize, usize)> {
        let mut pat = Vec::new();
        for (xs, _, _) in &self.tris {
            for p in 0..6 {
                for &(yi, _) in &self.red.rows[xs[p] as usize] {
                    let pi = self.pos_of_y[yi as usize];
                    if pi == u32::MAX {
                        continue;
                    }
                    for q in 0..6 {
                        for &(yj, _) in &self.red.rows[xs[q] as usize] {
                            let pj = self.pos_of_y[yj as usize];
                            if pj != u32::MAX && pi >= pj {
                                pat.push((pi as usize, pj as usize));
                            }
                        }
                    }
                }
            }
        }
        pat.extend((0..nz).map(|i| (i, i)));
        pat
    }
}

/// Damped projected-Newton minimisation at fixed ε; returns the iterations.
fn newton(
    pb: &mut Problem2,
    z: &mut [f64],
    eps: f64,
    solver: &mut SpdSolver,
    npat: usize,
    max_iter: usize,
    budget: &Budget,
) -> Result<usize> {
    let n = z.len();
    let mut g = vec![0.0; n];
    let mut hv = vec![0.0; npat + n];
    let mut it = 0;
    while it < max_iter {
        budget.check(crate::budget::Stage::Untangle)?;
        it += 1;
        let f = pb.eval_newton(z, eps, &mut g, &mut hv[..npat]);
        let dmax = (0..npat).fold(0.0f64, |m, k| m.max(hv[k].abs()));
        let mut damp = 1e-9 * dmax.max(1e-300);
        let mut d = vec![0.0; n];
        loop {
            hv[npat..].iter_mut().for_each(|x| *x = damp);
            if solver.factor(&hv).is_ok() {
                d.iter_mut().zip(&g).for_each(|(x, gi)| *x = -gi);
                solver.solve(&mut d)?;
                break;
            }
            damp *= 100.0;
            if damp > 1e6 * dmax.max(1e-300) {
                return Ok(it);
            }
        }
        let slope: f64 = d.iter().zip(&g).map(|(a, b)| a * b).sum();
        if slope >= 0.0 {
            break;
        }
        let mut step = 1.0;
        let mut zn = vec![0.0; n];
        let mut accepted = false;
        for _ in 0..40 {
            for k in 0..n {
                zn[k] = z[k] + step * d[k];
            }
            let fnew = pb.eval(&zn, eps, None).0;
            if fnew <= f + 1e-4 * step * slope {
                accepted = fnew < f;
                break;
            }
            step *= 0.5;
        }
        if !accepted {
            break;
        }
        z.copy_from_slice(&zn);
        if -slope < 1e-6 * f.abs() {
            break;
        }
    }
    Ok(it)
}

/// Triangles within `k` vertex rings of the flipped ones `fl` (every triangle with `rings` None).
fn region(tm: &TriMesh, fl: &[usize], rings: Option<usize>) -> Vec<bool> {
    let mut in_region = vec![rings.is_none(); tm.n_tris()];
    if let Some(k) = rings {
        let vt = super::integrate::vertex_triangles(tm);
        let mut front = fl.to_vec();
        for &t in &front {
            in_region[t] = true;
        }
        for _ in 0..k {
            let ring = super::integrate::vertex_ring(tm, &vt, &front);
            front = ring.into_iter().filter(|&t| !in_region[t]).collect();
            for &t in &front {
                in_region[t] = true;
            }
        }
    }
    in_region
}

/// The y the region's triangles depend on, in order of first use: (position in z per y or u32::MAX, the y).
fn moving_y(lay: &Layout, red: &Reduction, in_region: &[bool]) -> (Vec<u32>, Vec<u32>) {
    let mut pos_of_y = vec![u32::MAX; red.n_y];
    let mut free = Vec::new();
    for t in (0..in_region.len()).filter(|&t| in_region[t]) {
        for x in lay.tri_vars(t) {
            for &(j, _) in &red.rows[x as usize] {
                if pos_of_y[j as usize] == u32::MAX {
                    pos_of_y[j as usize] = free.len() as u32;
                    free.push(j);
                }
            }
        }
    }
    (pos_of_y, free)
}

/// Inverse reference matrix and reference area of triangle t: the triangle turned by −θ', through the target
/// model, scaled by 1/h.
fn reference(tm: &TriMesh, lay: &Layout, t: usize) -> ([[f64; 2]; 2], f64) {
    let th = lay.theta[t];
    let (c, s) = (th.cos(), th.sin());
    let p = tm.tris[t].map(|v| tm.verts[v as usize]);
    // the integration's target: ∇u = M a/h, ∇v = M b/h (target model M: local size, multi-geometry), so the
    // reference of an edge d is (a·Mᵀd, b·Mᵀd)/h
    let m = lay.target.as_ref().and_then(|m| m.get(t)).copied();
    let r = |q: [f64; 2]| -> [f64; 2] {
        let d0 = [q[0] - p[0][0], q[1] - p[0][1]];
        let d = match m {
            Some(m) => [
                m[0][0] * d0[0] + m[1][0] * d0[1],
                m[0][1] * d0[0] + m[1][1] * d0[1],
            ],
            None => d0,
        };
        [(c * d[0] + s * d[1]) / tm.h, (-s * d[0] + c * d[1]) / tm.h]
    };
    let (r1, r2) = (r(p[1]), r(p[2]));
    let det = r1[0] * r2[1] - r2[0] * r1[1];
    // M = [r1 r2] (columns); its inverse
    let mi = [[r2[1] / det, -r2[0] / det], [-r1[1] / det, r1[0] / det]];
    (mi, 0.5 * det)
}

/// The energy of the moving y: every triangle touched by one, and the x rows that depend on one.
fn energy_problem<'a>(
    tm: &TriMesh,
    lay: &Layout,
    red: &'a Reduction,
    x0: &[f64],
    in_region: &[bool],
) -> Problem2<'a> {
    let (pos_of_y, free) = moving_y(lay, red, in_region);
    // energy triangles: every triangle touched by a moving y
    let mut dep = vec![false; red.n_x];
    let mut dep_x = Vec::new();
    for (i, r) in red.rows.iter().enumerate() {
        if r.iter().any(|&(j, _)| pos_of_y[j as usize] != u32::MAX) {
            dep[i] = true;
            dep_x.push(i as u32);
        }
    }
    let mut tris = Vec::new();
    for t in 0..tm.n_tris() {
        let xs = lay.tri_vars(t);
        if !xs.iter().any(|&x| dep[x as usize]) {
            continue;
        }
        let (mi, area) = reference(tm, lay, t);
        tris.push((xs, mi, area));
    }
    let y0 = red.restrict(x0);
    Problem2 {
        red,
        tris,
        free,
        pos_of_y,
        x: x0.to_vec(),
        dep_x,
        y: y0,
    }
}

/// The paper's ε schedule around damped Newton from z, until the map is positive and the energy settles or the
/// worst triangle stalls at the ε floor; returns the Newton iterations.
fn eps_schedule(pb: &mut Problem2, z: &mut [f64], budget: &Budget) -> Result<usize> {
    let pattern = pb.hessian_pattern(z.len());
    let npat = pattern.len() - z.len();
    let mut solver = SpdSolver::new(z.len(), &pattern)?;
    let (_, dmin0) = pb.eval(z, 1.0, None);
    let mut eps = (1e-10 + 0.04 * dmin0.min(0.0).powi(2)).sqrt();
    let mut iterations = 0;
    let (mut best_dmin, mut stalled) = (f64::NEG_INFINITY, 0);
    for _outer in 0..60 {
        let e_prev = pb.eval(z, eps, None).0;
        iterations += newton(pb, z, eps, &mut solver, npat, 12, budget)?;
        let (e, dmin) = pb.eval(z, eps, None);
        let sigma = (1.0 - e / e_prev).max(SIGMA_MIN);
        let mu = (1.0 - sigma) * chi(dmin, eps);
        eps = if dmin < mu {
            (2.0 * (mu * (mu - dmin)).sqrt()).max(EPS_FLOOR)
        } else {
            EPS_FLOOR
        };
        let done = dmin > 0.0 && ((e_prev - e) / e).abs() < 1e-5;
        // stalled: eps at its floor and the worst triangle no longer improving (a triangle the held integers
        // leave degenerate); the remaining outer iterations would not change the answer
        if eps <= EPS_FLOOR && dmin <= 0.0 && dmin <= best_dmin + 1e-3 * best_dmin.abs() {
            stalled += 1;
        } else {
            stalled = 0;
        }
        best_dmin = best_dmin.max(dmin);
        if stalled >= STALL_ITERATIONS {
            break;
        }

        if done {
            break;
        }
    }
    Ok(iterations)
}

/// Moves the variables of the triangles within `rings` vertex rings of the flipped ones (every variable with
/// `rings` None) to remove the flips, with every relation kept. Projected Newton (per-triangle Hessians made
/// positive semi-definite, one symbolic factorisation) inside the paper's ε schedule.
pub fn untangle(
    tm: &TriMesh,
    lay: &Layout,
    red: &Reduction,
    x0: &[f64],
    rings: Option<usize>,
    budget: &Budget,
) -> Result<Untangled> {
    let uv0 = corner_uv(lay, x0);
    let fl = flipped(&uv0);
    if fl.is_empty() {
        return Ok(Untangled {
            x: x0.to_vec(),
            flipped: 0,
            iterations: 0,
        });
    }
    // region: vertex rings around the flips
    let in_region = region(tm, &fl, rings);
    // moving y: those of region triangles
    let mut pb = energy_problem(tm, lay, red, x0, &in_region);
    let mut z: Vec<f64> = pb.free.iter().map(|&j| pb.y[j as usize]).collect();
    let iterations = eps_schedule(&mut pb, &mut z, budget)?;
    pb.set(&z);
    let x = pb.x.clone();
    let n = flipped(&corner_uv(lay, &x)).len();
    Ok(Untangled {
        x,
        flipped: n,
        iterations,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::quadcover::field::cross::cross_field;
    use crate::quadcover::field::topology::tests::mesh;
    use crate::quadcover::field::topology::Topology;
    use crate::quadcover::seamless::integrate::{layout, Integrator};

    #[test]
    fn gradient_matches_finite_differences() {
        let tm = mesh(&[[0., 0.], [4., 0.], [4., 3.], [0., 3.]], &[], 1.0);
        let cf = cross_field(&tm, &Budget::unlimited()).expect("field");
        let topo = Topology::new(&tm, &cf);
        let lay = layout(&tm, &topo).expect("layout");
        let mut integ = Integrator::new(&tm, &lay, &[]).expect("integ");
        let x = integ.solve(&vec![1.0; tm.n_tris()]).expect("solve");
        let red = integ.red();
        let mut y = red.restrict(&x);
        for (i, v) in y.iter_mut().enumerate() {
            *v += 0.3 * ((i * 7919 % 13) as f64 / 13.0 - 0.5);
        }
        let x = red.expand(&y);
        let xs_all = |t: usize| lay.tri_vars(t);
        let mut tris = Vec::new();
        for t in 0..tm.n_tris() {
            tris.push((xs_all(t), [[1.3, 0.2], [-0.1, 0.9]], 0.5));
        }
        let free: Vec<u32> = (0..red.n_y as u32).collect();
        let mut pb = Problem2 {
            red,
            tris,
            free: free.clone(),
            pos_of_y: free.clone(),
            x: x.clone(),
            dep_x: (0..red.n_x as u32).collect(),
            y: y.clone(),
        };
        for eps in [1.0, 0.05] {
            let mut g = vec![0.0; y.len()];
            pb.eval(&y, eps, Some(&mut g));
            for k in [0, y.len() / 3, y.len() / 2, y.len() - 1] {
                let mut yp = y.clone();
                let mut ym = y.clone();
                yp[k] += 1e-6;
                ym[k] -= 1e-6;
                let fd = (pb.eval(&yp, eps, None).0 - pb.eval(&ym, eps, None).0) / 2e-6;
                assert!(
                    (fd - g[k]).abs() < 1e-5 * (1.0 + fd.abs()),
                    "eps {eps} k {k}: fd {fd} grad {}",
                    g[k]
                );
            }
        }
    }
}
