//! Sparse SPD solves: a fixed sparsity pattern given once as (row, col) pairs of the lower triangle, faer's
//! symbolic Cholesky (AMD ordering) computed once, numeric refactorisation for every new set of values.

use crate::problem::{Problem, Result};
use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, CholeskySymbolicParams, LltRef, SymbolicCholesky,
    SymmetricOrdering,
};
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::{Argsort, Pair, SparseColMat, SymbolicSparseColMat};
use faer::{Conj, MatMut, Par, Side};

fn solver_error(what: &str, e: impl std::fmt::Debug) -> Problem {
    Problem::internal(format!("sparse solver: {what}: {e:?}"))
}

/// A symmetric positive definite system with a fixed pattern. Entries are given as a list of lower-triangle
/// positions (duplicates are summed); `factor` takes one value per listed position, in the same order.
pub struct SpdSolver {
    n: usize,
    pattern: SymbolicSparseColMat<usize>,
    argsort: Argsort<usize>,
    symbolic: SymbolicCholesky<usize>,
    lval: Vec<f64>,
    mem: MemBuffer,
    factored: bool,
}

/// Above this many flops per factor entry the factorisation is supernodal (dense blocks), below simplicial. faer's
/// default is 40: the pipeline's systems (a Laplacian per component over a triangulation, AMD order) have 10–40
/// from about 15,000 unknowns on, and there the supernodal factorisation is 1.5–2× faster (gear at h/8, 61,000
/// unknowns: 24–36 against 49–61 ms per factorisation, alternating runs); the default requests' systems (under
/// 10,000 unknowns) stay below it and simplicial.
const SUPERNODAL_FLOPS_PER_ENTRY: f64 = 10.0;

/// faer's flops per entry at threshold 1 (its private `CHOLESKY_SUPERNODAL_RATIO_FACTOR`).
const FAER_FLOPS_PER_ENTRY: f64 = 40.0;

impl SpdSolver {
    /// `entries`: (row, col) with row >= col. Every diagonal entry should be present. The elimination order is
    /// AMD's.
    pub fn new(n: usize, entries: &[(usize, usize)]) -> Result<Self> {
        Self::with_order(n, entries, None)
    }

    /// `new` with the elimination order given (`order[k]`: the unknown eliminated k-th, a permutation of 0..n)
    /// instead of computing AMD's: for a system whose graph is (nearly) that of one already analysed, which a
    /// restriction of that system's order serves as well at a fraction of the cost.
    pub fn with_order(
        n: usize,
        entries: &[(usize, usize)],
        order: Option<&[usize]>,
    ) -> Result<Self> {
        let pairs: Vec<Pair<usize, usize>> = entries
            .iter()
            .map(|&(r, c)| {
                debug_assert!(r >= c && r < n);
                Pair::new(r, c)
            })
            .collect();
        let (pattern, argsort) = SymbolicSparseColMat::try_new_from_indices(n, n, &pairs)
            .map_err(|e| solver_error("pattern", e))?;
        let inverse: Vec<usize> = match order {
            Some(o) => {
                let mut inv = vec![usize::MAX; n];
                for (k, &v) in o.iter().enumerate() {
                    if v >= n || inv[v] != usize::MAX {
                        return Err(solver_error("order", "not a permutation"));
                    }
                    inv[v] = k;
                }
                if o.len() != n {
                    return Err(solver_error("order", "not a permutation"));
                }
                inv
            }
            None => Vec::new(),
        };
        let ordering = match order {
            Some(o) => SymmetricOrdering::Custom(faer::perm::PermRef::new_checked(o, &inverse, n)),
            None => SymmetricOrdering::Amd,
        };
        let symbolic = factorize_symbolic_cholesky(
            pattern.as_ref(),
            Side::Lower,
            ordering,
            CholeskySymbolicParams {
                supernodal_flop_ratio_threshold: SupernodalThreshold(
                    SUPERNODAL_FLOPS_PER_ENTRY / FAER_FLOPS_PER_ENTRY,
                ),
                ..Default::default()
            },
        )
        .map_err(|e| solver_error("symbolic factorisation", e))?;
        let lval = vec![0.0; symbolic.len_val()];
        let par = Par::Seq;
        let req = StackReq::any_of(&[
            symbolic.factorize_numeric_llt_scratch::<f64>(par, Default::default()),
            symbolic.solve_in_place_scratch::<f64>(2, par),
        ]);
        let mem = MemBuffer::try_new(req).map_err(|e| solver_error("workspace", e))?;
        Ok(SpdSolver {
            n,
            pattern,
            argsort,
            symbolic,
            lval,
            mem,
            factored: false,
        })
    }
    /// Entries of the factor (supernodal blocks count whole).
    pub fn factor_entries(&self) -> usize {
        self.symbolic.len_val()
    }
    /// The elimination order (`order[k]`: the unknown eliminated k-th).
    pub fn order(&self) -> Vec<usize> {
        match self.symbolic.perm() {
            Some(p) => p.arrays().0.to_vec(),
            None => (0..self.n).collect(),
        }
    }
    pub fn n(&self) -> usize {
        self.n
    }
    /// Numeric factorisation with new values (one per entry given to `new`).
    pub fn factor(&mut self, values: &[f64]) -> Result<()> {
        self.factored = false;
        let a = SparseColMat::new_from_argsort(self.pattern.clone(), &self.argsort, values)
            .map_err(|e| solver_error("values", e))?;
        self.symbolic
            .factorize_numeric_llt::<f64>(
                &mut self.lval,
                a.as_ref(),
                Side::Lower,
                Default::default(),
                Par::Seq,
                MemStack::new(&mut self.mem),
                Default::default(),
            )
            .map_err(|e| solver_error("the matrix is not positive definite", e))?;
        self.factored = true;
        Ok(())
    }
    /// Solves in place (after `factor`).
    pub fn solve(&mut self, rhs: &mut [f64]) -> Result<()> {
        self.solve_cols(rhs, 1)
    }
    /// Solves for `k` ≤ 2 right-hand sides stored one after the other.
    pub fn solve_cols(&mut self, rhs: &mut [f64], k: usize) -> Result<()> {
        if k > 2 {
            return Err(solver_error("solve", "more than 2 columns: use solve_many"));
        }
        self.solve_in(rhs, k, None)
    }
    /// Solves for any number `k` of right-hand sides stored one after the other, in one sweep over the factor
    /// (with its own workspace).
    pub fn solve_many(&mut self, rhs: &mut [f64], k: usize) -> Result<()> {
        if k <= 2 {
            return self.solve_in(rhs, k, None);
        }
        let req = self.symbolic.solve_in_place_scratch::<f64>(k, Par::Seq);
        let mut mem = MemBuffer::try_new(req).map_err(|e| solver_error("workspace", e))?;
        self.solve_in(rhs, k, Some(&mut mem))
    }
    fn solve_in(&mut self, rhs: &mut [f64], k: usize, mem: Option<&mut MemBuffer>) -> Result<()> {
        if !self.factored || rhs.len() != k * self.n {
            return Err(solver_error(
                "solve",
                "called before a successful factorisation or with a wrong length",
            ));
        }
        let llt = LltRef::<'_, usize, f64>::new(&self.symbolic, &self.lval);
        let mem = match mem {
            Some(m) => m,
            None => &mut self.mem,
        };
        llt.solve_in_place_with_conj(
            Conj::No,
            MatMut::from_column_major_slice_mut(rhs, self.n, k),
            Par::Seq,
            MemStack::new(mem),
        );
        Ok(())
    }
}

/// 2×2 matrices as rows, `[[a, b], [c, d]]`.
pub mod mat2 {
    use crate::mesh::geom::P2;

    pub type M2 = [[f64; 2]; 2];

    pub fn mul(a: &M2, b: &M2) -> M2 {
        let mut c = [[0.0; 2]; 2];
        for i in 0..2 {
            for j in 0..2 {
                c[i][j] = a[i][0] * b[0][j] + a[i][1] * b[1][j];
            }
        }
        c
    }

    pub fn det(a: &M2) -> f64 {
        a[0][0] * a[1][1] - a[0][1] * a[1][0]
    }

    /// m·v.
    pub fn vec(m: &M2, v: P2) -> P2 {
        [
            m[0][0] * v[0] + m[0][1] * v[1],
            m[1][0] * v[0] + m[1][1] * v[1],
        ]
    }
}

/// Solves the dense symmetric positive definite system a·x = b of order m (row-major, overwritten by its Cholesky
/// factor); `None` when a pivot is not positive relative to the diagonal (a singular or indefinite system).
pub fn dense_spd_solve(a: &mut [f64], b: &[f64], m: usize) -> Option<Vec<f64>> {
    debug_assert!(a.len() == m * m && b.len() == m);
    let scale = (0..m).map(|i| a[i * m + i].abs()).fold(0.0, f64::max);
    for j in 0..m {
        let mut d = a[j * m + j];
        for k in 0..j {
            d -= a[j * m + k] * a[j * m + k];
        }
        // NaN fails too
        if d.is_nan() || d <= 1e-12 * scale {
            return None;
        }
        let d = d.sqrt();
        a[j * m + j] = d;
        for i in j + 1..m {
            let mut s = a[i * m + j];
            for k in 0..j {
                s -= a[i * m + k] * a[j * m + k];
            }
            a[i * m + j] = s / d;
        }
    }
    let mut x = b.to_vec();
    for i in 0..m {
        for k in 0..i {
            x[i] -= a[i * m + k] * x[k];
        }
        x[i] /= a[i * m + i];
    }
    for i in (0..m).rev() {
        for k in i + 1..m {
            x[i] -= a[k * m + i] * x[k];
        }
        x[i] /= a[i * m + i];
    }
    Some(x)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dense_cholesky_solves_and_refuses_a_singular_system() {
        let a0 = [4.0, 2.0, 0.6, 2.0, 5.0, 1.0, 0.6, 1.0, 3.0];
        let b = [1.0, -2.0, 0.5];
        let x = dense_spd_solve(&mut a0.clone(), &b, 3).expect("positive definite");
        for i in 0..3 {
            let r: f64 = (0..3).map(|j| a0[i * 3 + j] * x[j]).sum();
            assert!((r - b[i]).abs() < 1e-12, "row {i}: {r}");
        }
        let mut singular = [1.0, 2.0, 2.0, 4.0];
        assert!(dense_spd_solve(&mut singular, &[1.0, 1.0], 2).is_none());
    }
    #[test]
    fn laplacian_1d_refactor() {
        // tridiagonal 2,-1 plus sigma on the diagonal, solved twice with different sigma on one pattern
        let n = 50;
        let mut e = Vec::new();
        for i in 0..n {
            e.push((i, i));
            if i + 1 < n {
                e.push((i + 1, i));
            }
        }
        let mut s = SpdSolver::new(n, &e).expect("pattern");
        for sigma in [1.0, 1e-3] {
            let vals: Vec<f64> = e
                .iter()
                .map(|&(r, c)| if r == c { 2.0 + sigma } else { -1.0 })
                .collect();
            s.factor(&vals).expect("spd");
            let x0: Vec<f64> = (0..n).map(|i| (i as f64).sin()).collect();
            let mut b = vec![0.0; n];
            for i in 0..n {
                b[i] = (2.0 + sigma) * x0[i]
                    - if i > 0 { x0[i - 1] } else { 0.0 }
                    - if i + 1 < n { x0[i + 1] } else { 0.0 };
            }
            s.solve(&mut b).expect("solve");
            let err = b
                .iter()
                .zip(&x0)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            assert!(err < 1e-9, "err {err}");
        }
    }
}

#[cfg(test)]
mod bench {
    use super::*;
    #[test]
    #[ignore]
    fn grid_laplacian_timing() {
        for m in [100usize, 150] {
            let n = m * m;
            let mut e = Vec::new();
            let mut v = Vec::new();
            for i in 0..m {
                for j in 0..m {
                    let k = i * m + j;
                    e.push((k, k));
                    v.push(4.01);
                    if j + 1 < m {
                        e.push((k + 1, k));
                        v.push(-1.0);
                    }
                    if i + 1 < m {
                        e.push((k + m, k));
                        v.push(-1.0);
                    }
                }
            }
            let t = std::time::Instant::now();
            let mut s = SpdSolver::new(n, &e).expect("p");
            let a = t.elapsed().as_secs_f64() * 1e3;
            let t = std::time::Instant::now();
            s.factor(&v).expect("f");
            let b = t.elapsed().as_secs_f64() * 1e3;
            let t = std::time::Instant::now();
            let mut r = vec![1.0; n];
            s.solve(&mut r).expect("s");
            let c = t.elapsed().as_secs_f64() * 1e3;
            eprintln!(
                "n {n}: symbolic {a:.1} ms, numeric {b:.1} ms, solve {c:.1} ms, L {}",
                s.symbolic.len_val()
            );
        }
    }
}
