//! SeamlessMap -> IntegerGridMap (design.md §6): integer unknowns (boundary and feature chain constants, both
//! coordinates of singular vertices and corners, cut translations), an independent subset found by a rank test in
//! the reduced variables (priority order), greedy rounding in batches with a re-solve after each batch, then the
//! final solve with every integer held and reweighting against flips.

use crate::budget::Budget;
use crate::param::constraints::Relation;
use crate::param::seamless::{corner_uv, flipped, integrate, rot_matrix, uv_det, Integrator};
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
    /// Factor applied to the seamless map so that its uv area is area/h².
    pub scale: f64,
}

pub struct Quantized {
    pub uv: Vec<[f64; 2]>,
    pub flipped: usize,
    pub diag: QuantDiagnostics,
}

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
    let base = Integrator::new(tm, lay, &[])?;
    let mut rank = RankTest::new();
    let mut free: Vec<usize> = Vec::new();
    for (i, f) in cands.iter().enumerate() {
        if i % 256 == 0 {
            budget.check("quantization")?;
        }
        if rank.add(f, &base.red.rows) {
            free.push(i);
        }
    }
    drop(base);
    diag.integer_variables = free.len();
    // scale: least squares on a frame field that turns (curved boundaries, singularities) shrinks the map; every
    // constraint is homogeneous, so scaling x keeps it seamless and sets the uv area to area/h² (the quad count)
    let uv_area: f64 = (0..tm.n_tris()).map(|t| 0.5 * uv_det(&so.uv, t)).sum();
    let target = tm.area() / (tm.h * tm.h);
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
    let mut fixed: Vec<Relation> = Vec::new();
    let mut x: Vec<f64> = so.x.iter().map(|v| v * scale).collect();
    let mut todo: Vec<usize> = free.clone();
    // the seamless stage's weights already keep the unrounded map positive
    let w = &so.weights;
    let count_flips = |fixed: &[Relation]| -> Result<(usize, Vec<f64>)> {
        let mut integ = Integrator::new(tm, lay, fixed)?;
        let x = integ.solve(w)?;
        Ok((flipped(&corner_uv(lay, &x)).len(), x))
    };
    let mut flips_now = flipped(&corner_uv(lay, &x)).len();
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
        let mut sum = 0.0;
        let mut batch = Vec::new();
        for &(e, i, v) in &errs {
            if !batch.is_empty() && sum + e > 0.5 {
                break;
            }
            sum += e;
            batch.push((i, v));
        }
        diag.rounding_batches += 1;
        let n0 = fixed.len();
        for &(i, v) in &batch {
            fixed.push(Relation::new(cands[i].terms.clone(), v.round()));
        }
        let (f, xn) = count_flips(&fixed)?;
        let mut done: Vec<usize> = batch.iter().map(|b| b.0).collect();
        if f <= flips_now {
            flips_now = f;
            x = xn;
        } else {
            // undo the batch; round its best element alone, the other way round too when that is close enough
            diag.undone_batches += 1;
            fixed.truncate(n0);
            let (i, v) = batch[0];
            let near = v.round();
            let far = if v > near { near + 1.0 } else { near - 1.0 };
            fixed.push(Relation::new(cands[i].terms.clone(), near));
            let (f1, x1) = count_flips(&fixed)?;
            let mut keep = (f1, x1, near);
            if f1 > flips_now && (v - far).abs() < 0.75 {
                fixed.pop();
                fixed.push(Relation::new(cands[i].terms.clone(), far));
                let (f2, x2) = count_flips(&fixed)?;
                if f2 < f1 {
                    keep = (f2, x2, far);
                } else {
                    fixed.pop();
                    fixed.push(Relation::new(cands[i].terms.clone(), near));
                }
            }
            flips_now = keep.0;
            x = keep.1;
            done = vec![i];
        }
        todo.retain(|i| !done.contains(i));
    }
    // final solve with every integer held, reweighting against flips
    let mut integ = Integrator::new(tm, lay, &fixed)?;
    diag.flips_after_rounding = flips_now;
    let res = integrate(tm, lay, &mut integ, budget)?;
    diag.flips_repaired = diag.flips_after_rounding.saturating_sub(res.flipped);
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
    Ok(Quantized {
        uv,
        flipped: res.flipped,
        diag,
    })
}
