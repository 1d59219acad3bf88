//! SeamlessMap -> IntegerGridMap (design.md §6): integer unknowns (boundary and feature chain constants, both
//! coordinates of singular vertices and corners, cut translations), an independent subset found by a rank test in
//! the reduced variables (priority order), greedy rounding in batches with a re-solve after each batch, then the
//! final solve with every integer held and reweighting against flips.

use crate::budget::Budget;
use crate::param::constraints::Relation;
use crate::param::seamless::{
    corner_uv, flipped, integrate, rot_matrix, uv_det, Integrator, PenalizedIntegrator,
};
use crate::problem::{Problem, ProblemKind, Result};
use crate::quadcover::SeamlessOutcome;
use crate::trimesh::{TriMesh, NONE};
use serde::Serialize;
use std::collections::{BTreeMap, HashMap, HashSet};

/// A linear form Σ a_j x_j that must be an integer.
#[derive(Debug, Clone)]
struct Form {
    terms: Vec<(u32, f64)>,
    #[allow(dead_code)]
    kind: u8,
}

impl Form {
    fn eval(&self, x: &[f64]) -> f64 {
        self.terms.iter().map(|&(j, a)| a * x[j as usize]).sum()
    }
}

#[derive(Debug, Clone, Default, Serialize)]
pub struct QuantDiagnostics {
    /// Integer candidates (before the rank test).
    pub candidates: usize,
    /// Independent integer variables that were rounded.
    pub integer_variables: usize,
    pub rounding_batches: usize,
    pub undone_batches: usize,
    /// Triangles flipped after rounding, before the final repair.
    pub flips_after_rounding: usize,
    /// Flips removed by the final repair (reweighting with every integer held).
    pub flips_repaired: usize,
    /// Largest distance of any candidate from an integer at the end (dependent ones included).
    pub max_integer_error: f64,
    /// Σ uv area (= the quad count of a valid integer grid map).
    pub uv_area: f64,
    /// Newton iterations of the foldover-free backstop.
    pub untangle_iterations: usize,
    /// Factor applied to the seamless map so that its uv area is area/h².
    pub scale: f64,
}

pub struct Quantized {
    pub uv: Vec<[f64; 2]>,
    pub flipped: usize,
    /// Centroids (internal coordinates) of the triangles still flipped.
    pub flipped_at: Vec<[f64; 2]>,
    pub diag: QuantDiagnostics,
}

/// Stiffness of a rounded integer in the intermediate solves (the energy's entries are O(1)).
const PENALTY: f64 = 1e7;

/// Largest sum of rounding errors in one batch before it is tried (halved while it adds flips).
const BATCH_ERROR: f64 = 1.0;

fn internal(m: impl Into<String>) -> Problem {
    Problem::new(ProblemKind::Internal, m)
}

/// The integer candidates, in priority order (chains, singular vertices, corners, cut translations), deduplicated.
fn candidates(tm: &TriMesh, so: &SeamlessOutcome) -> Vec<Form> {
    let lay = &so.layout;
    let mut out = Vec::new();
    let mut seen_var: HashSet<u32> = HashSet::new();
    // chain constants
    for h in 0..tm.opp.len() {
        if lay.along[h] >= 0 {
            let var = lay.corner_var[h][lay.along[h] as usize];
            if seen_var.insert(var) {
                out.push(Form {
                    terms: vec![(var, 1.0)],
                    kind: 0,
                });
            }
        }
    }
    // singular vertices and corners: both coordinates of one corner
    let mut first_corner = vec![u32::MAX; tm.n_verts()];
    for c in 0..tm.opp.len() {
        let v = tm.from(c as u32) as usize;
        if first_corner[v] == u32::MAX {
            first_corner[v] = c as u32;
        }
    }
    for (kind, pick) in [(1u8, true), (2u8, false)] {
        for v in 0..tm.n_verts() {
            let want = if pick { lay.singular[v] } else { tm.corner[v] };
            if !want || first_corner[v] == u32::MAX {
                continue;
            }
            for comp in 0..2 {
                let var = lay.corner_var[first_corner[v] as usize][comp];
                if seen_var.insert(var) {
                    out.push(Form {
                        terms: vec![(var, 1.0)],
                        kind,
                    });
                }
            }
        }
    }
    // cut translations: T = U'(A) − R^r U(A)
    for h in 0..tm.opp.len() as u32 {
        let o = tm.opp[h as usize];
        if o == NONE || h > o || !lay.cut[h as usize] {
            continue;
        }
        let m = rot_matrix(lay.rot[h as usize]);
        let da = TriMesh::next(o);
        for row in 0..2 {
            let mut terms = vec![(lay.corner_var[da as usize][row], 1.0)];
            for (col, &r) in m[row].iter().enumerate() {
                if r != 0.0 {
                    terms.push((lay.corner_var[h as usize][col], -r));
                }
            }
            out.push(Form { terms, kind: 3 });
        }
    }
    out
}

/// Incremental rank test of forms in the reduced variables y (x = N y + c).
struct RankTest {
    pivots: HashMap<u32, BTreeMap<u32, f64>>,
}

impl RankTest {
    fn new() -> Self {
        RankTest {
            pivots: HashMap::new(),
        }
    }
    /// True (and recorded) when the form is independent of those before.
    fn add(&mut self, form: &Form, rows: &[Vec<(u32, f64)>]) -> bool {
        let mut v: BTreeMap<u32, f64> = BTreeMap::new();
        for &(j, a) in &form.terms {
            for &(y, c) in &rows[j as usize] {
                *v.entry(y).or_insert(0.0) += a * c;
            }
        }
        v.retain(|_, c| c.abs() > 1e-12);
        for _ in 0..10_000 {
            let Some(&y) = v.keys().find(|y| self.pivots.contains_key(y)) else {
                break;
            };
            let c = v[&y];
            let row = &self.pivots[&y];
            for (&k, &a) in row {
                *v.entry(k).or_insert(0.0) -= c * a;
            }
            v.retain(|_, c| c.abs() > 1e-9);
        }
        let Some((&p, &cp)) = v.iter().max_by(|a, b| a.1.abs().total_cmp(&b.1.abs())) else {
            return false;
        };
        if cp.abs() < 1e-6 {
            return false;
        }
        let row: BTreeMap<u32, f64> = v.iter().map(|(&k, &a)| (k, a / cp)).collect();
        self.pivots.insert(p, row);
        true
    }
}

pub fn quantize(so: &SeamlessOutcome, budget: &Budget) -> Result<Quantized> {
    let tm = &so.mesh;
    let lay = &so.layout;
    let cands = candidates(tm, so);
    let mut diag = QuantDiagnostics {
        candidates: cands.len(),
        ..Default::default()
    };
    // independent subset, in priority order
    // the rank test needs only the elimination, not a factorisation
    let base =
        crate::param::constraints::eliminate(lay.n_vars, &lay.relations, &lay.priority, 1e-9)?;
    let mut rank = RankTest::new();
    let mut free: Vec<usize> = Vec::new();
    for (i, f) in cands.iter().enumerate() {
        if i % 256 == 0 {
            budget.check("quantization")?;
        }
        if rank.add(f, &base.rows) {
            free.push(i);
        }
    }
    drop(base);
    diag.integer_variables = free.len();
    // scale: least squares on a frame field that turns (curved boundaries, singularities) shrinks the map; every
    // constraint is homogeneous, so scaling x keeps it seamless and sets the uv area to area/h² (the quad count)
    let uv_area: f64 = (0..tm.n_tris()).map(|t| 0.5 * uv_det(&so.uv, t)).sum();
    // the quad count aimed at: Σ A_t det(M_t)/h² with the local size and the target model (src/sizing.rs, src/multi.rs)
    let target = match lay.target.as_ref() {
        Some(m) => (0..tm.n_tris())
            .map(|t| {
                let d = m[t][0][0] * m[t][1][1] - m[t][0][1] * m[t][1][0];
                tm.tri_area(t) * d
            })
            .sum::<f64>(),
        None => tm.area(),
    } / (tm.h * tm.h);
    let scale = if uv_area > 0.0 {
        (target / uv_area).sqrt()
    } else {
        1.0
    };
    diag.scale = scale;
    // the integration target follows the scale: gradients a·scale/h
    let mut scaled = tm.clone();
    scaled.h = tm.h / scale;
    let tm = &scaled;
    // greedy rounding in batches
    let mut x: Vec<f64> = so.x.iter().map(|v| v * scale).collect();
    let mut todo: Vec<usize> = free.clone();
    // the seamless stage's weights already keep the unrounded map positive; intermediate solves hold the rounded
    // integers by stiff penalties in one fixed pattern (numeric refactorisation only)
    let w = &so.weights;
    let slot: HashMap<usize, usize> = free.iter().enumerate().map(|(k, &i)| (i, k)).collect();
    let free_forms: Vec<Vec<(u32, f64)>> = free.iter().map(|&i| cands[i].terms.clone()).collect();
    let mut pint = PenalizedIntegrator::new(tm, lay, &free_forms)?;
    let mut mu = vec![0.0; free.len()];
    let mut target = vec![0.0; free.len()];
    let mut solve = |mu: &[f64], target: &[f64]| -> Result<(usize, Vec<f64>)> {
        let x = pint.solve(w, mu, target)?;
        Ok((flipped(&corner_uv(lay, &x)).len(), x))
    };
    let mut flips_now = flipped(&corner_uv(lay, &x)).len();
    // first everything at once; if that flips triangles, free the integers near the flips and round only those
    // greedily (the trouble is local: a thin part, a tight corner)
    {
        let m_all = vec![PENALTY; free.len()];
        let t_all: Vec<f64> = free.iter().map(|&i| cands[i].eval(&x).round()).collect();
        let (f, xa) = solve(&m_all, &t_all)?;
        diag.rounding_batches += 1;
        if f <= flips_now {
            flips_now = f;
            x = xa;
            mu = m_all;
            target = t_all;
            todo.clear();
        } else {
            let uv = corner_uv(lay, &xa);
            let bad: Vec<[f64; 2]> = flipped(&uv).iter().map(|&t| tm.centroid(t)).collect();
            let mut var_pos: HashMap<u32, [f64; 2]> = HashMap::new();
            for c in 0..tm.opp.len() {
                for comp in 0..2 {
                    var_pos
                        .entry(lay.corner_var[c][comp])
                        .or_insert(tm.verts[tm.from(c as u32) as usize]);
                }
            }
            let radius = 3.0 * tm.h;
            let near: Vec<bool> = free
                .iter()
                .map(|&i| {
                    cands[i].terms.iter().any(|&(v, _)| {
                        var_pos.get(&v).is_some_and(|p| {
                            bad.iter().any(|b| crate::geom::dist(*b, *p) <= radius)
                        })
                    })
                })
                .collect();
            let m2: Vec<f64> = near
                .iter()
                .map(|&n| if n { 0.0 } else { PENALTY })
                .collect();
            let (f2, x2) = solve(&m2, &t_all)?;
            diag.rounding_batches += 1;
            if f2 <= flips_now {
                flips_now = f2;
                x = x2;
                mu = m2;
                target = t_all;
                todo = free
                    .iter()
                    .zip(&near)
                    .filter(|(_, &n)| n)
                    .map(|(&i, _)| i)
                    .collect();
            } else {
                diag.undone_batches += 1;
            }
        }
    }
    while !todo.is_empty() {
        budget.check("quantization")?;
        let mut errs: Vec<(f64, usize, f64)> = todo
            .iter()
            .map(|&i| {
                let v = cands[i].eval(&x);
                ((v - v.round()).abs(), i, v)
            })
            .collect();
        errs.sort_by(|a, b| a.0.total_cmp(&b.0));
        // a batch: the smallest rounding errors, their sum at most BATCH_ERROR; halved while it adds flips
        let mut sum = 0.0;
        let mut batch = Vec::new();
        for &(e, i, v) in &errs {
            if !batch.is_empty() && sum + e > BATCH_ERROR {
                break;
            }
            sum += e;
            batch.push((i, v));
        }
        diag.rounding_batches += 1;
        let mut size = batch.len();
        let done: Vec<usize>;
        loop {
            let (mut m2, mut t2) = (mu.clone(), target.clone());
            for &(i, v) in &batch[..size] {
                m2[slot[&i]] = PENALTY;
                t2[slot[&i]] = v.round();
            }
            let (f, xn) = solve(&m2, &t2)?;
            if f <= flips_now || (size == 1 && batch.len() == 1 && f == flips_now) {
                flips_now = f;
                x = xn;
                mu = m2;
                target = t2;
                done = batch[..size].iter().map(|b| b.0).collect();
                break;
            }
            diag.undone_batches += 1;
            if size > 1 {
                size /= 2;
                continue;
            }
            // one element that adds flips: the other way round when that is close enough and better
            let (i, v) = batch[0];
            let far = if v > v.round() {
                v.round() + 1.0
            } else {
                v.round() - 1.0
            };
            let mut keep = (f, xn, v.round());
            if (v - far).abs() < 0.75 {
                t2[slot[&i]] = far;
                let (f2, x2) = solve(&m2, &t2)?;
                if f2 < f {
                    keep = (f2, x2, far);
                }
            }
            mu[slot[&i]] = PENALTY;
            target[slot[&i]] = keep.2;
            flips_now = keep.0;
            x = keep.1;
            done = vec![i];
            break;
        }
        todo.retain(|i| !done.contains(i));
    }
    let fixed: Vec<Relation> = free
        .iter()
        .enumerate()
        .map(|(k, &i)| Relation::new(cands[i].terms.clone(), target[k]))
        .collect();
    // final solve with every integer held, reweighting against flips
    let mut integ = Integrator::new(tm, lay, &fixed)?;
    diag.flips_after_rounding = flips_now;
    let res = integrate(tm, lay, &mut integ, budget)?;
    let (mut xf, mut nflip) = (res.x, res.flipped);
    // backstop: the foldover-free optimiser with every integer held, on 3 then 8 vertex rings around the flips
    // (the whole mesh is too slow for a request: 50 s on seal_ucup in the dev profile)
    for rings in [Some(3), Some(8)] {
        if nflip == 0 {
            break;
        }
        budget.check("quantization untangle")?;
        let u = crate::param::untangle::untangle(tm, lay, &integ.red, &xf, rings, budget)?;
        diag.untangle_iterations += u.iterations;
        if u.flipped < nflip {
            xf = u.x;
            nflip = u.flipped;
        }
    }
    diag.flips_repaired = diag.flips_after_rounding.saturating_sub(nflip);
    let res = crate::param::seamless::Integration {
        x: xf,
        flipped: nflip,
        ..res
    };
    let uv = corner_uv(lay, &res.x);
    diag.max_integer_error = cands
        .iter()
        .map(|f| {
            let v = f.eval(&res.x);
            (v - v.round()).abs()
        })
        .fold(0.0, f64::max);
    diag.uv_area = (0..tm.n_tris()).map(|t| 0.5 * uv_det(&uv, t)).sum();
    if !diag.uv_area.is_finite() {
        return Err(internal("quantization produced a non-finite map"));
    }
    let flipped_at = flipped(&uv).iter().map(|&t| tm.centroid(t)).collect();
    Ok(Quantized {
        uv,
        flipped: res.flipped,
        flipped_at,
        diag,
    })
}
