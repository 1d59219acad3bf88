//! Exact linear constraints by elimination (docs/design.md §5): union-find for pure equalities (corner merging,
//! boundary isolines), then rank-revealing sparse elimination of the remaining relations to x = N·y + c. Every
//! relation is rewritten in the current free variables before a pivot is chosen (largest |coefficient|, ties to the
//! lowest priority so that important unknowns stay free); a relation that reduces to nothing is redundant (or, if
//! its right-hand side does not vanish, inconsistent: an error).

use crate::problem::{Problem, ProblemKind, Result};

/// Union-find with path halving and union by size.
#[derive(Debug, Clone)]
pub struct UnionFind {
    parent: Vec<u32>,
    size: Vec<u32>,
}

impl UnionFind {
    pub fn new(n: usize) -> Self {
        UnionFind {
            parent: (0..n as u32).collect(),
            size: vec![1; n],
        }
    }
    pub fn find(&mut self, mut x: u32) -> u32 {
        while self.parent[x as usize] != x {
            let g = self.parent[self.parent[x as usize] as usize];
            self.parent[x as usize] = g;
            x = g;
        }
        x
    }
    /// Merges the classes of a and b; false if they were already one.
    pub fn union(&mut self, a: u32, b: u32) -> bool {
        let (mut a, mut b) = (self.find(a), self.find(b));
        if a == b {
            return false;
        }
        if self.size[a as usize] < self.size[b as usize] {
            std::mem::swap(&mut a, &mut b);
        }
        self.parent[b as usize] = a;
        self.size[a as usize] += self.size[b as usize];
        true
    }
    /// Dense class index per element (0..classes, in order of first appearance) and the class count.
    pub fn classes(&mut self) -> (Vec<u32>, usize) {
        let n = self.parent.len();
        let mut id = vec![u32::MAX; n];
        let mut out = vec![0u32; n];
        let mut k = 0u32;
        for x in 0..n as u32 {
            let r = self.find(x) as usize;
            if id[r] == u32::MAX {
                id[r] = k;
                k += 1;
            }
            out[x as usize] = id[r];
        }
        (out, k as usize)
    }
}

/// Σ a_j x_j = rhs.
#[derive(Debug, Clone, PartialEq)]
pub struct Relation {
    pub terms: Vec<(u32, f64)>,
    pub rhs: f64,
}

impl Relation {
    pub fn new(terms: Vec<(u32, f64)>, rhs: f64) -> Self {
        Relation { terms, rhs }
    }
    /// Σ a_j x_j − rhs.
    pub fn residual(&self, x: &[f64]) -> f64 {
        self.terms
            .iter()
            .map(|&(j, a)| a * x[j as usize])
            .sum::<f64>()
            - self.rhs
    }
}

/// x = N·y + c, row by row.
#[derive(Debug, Clone)]
pub struct Reduction {
    pub n_x: usize,
    pub n_y: usize,
    /// Per x: its terms in y.
    pub rows: Vec<Vec<(u32, f64)>>,
    /// Per x: its constant.
    pub c: Vec<f64>,
    /// Per y: the x it is.
    pub x_of_y: Vec<u32>,
    /// Relations found redundant (implied by earlier ones).
    pub redundant: usize,
}

impl Reduction {
    pub fn expand(&self, y: &[f64]) -> Vec<f64> {
        self.rows
            .iter()
            .zip(&self.c)
            .map(|(r, &c)| c + r.iter().map(|&(j, a)| a * y[j as usize]).sum::<f64>())
            .collect()
    }
    /// y from a full x (the free entries).
    pub fn restrict(&self, x: &[f64]) -> Vec<f64> {
        self.x_of_y.iter().map(|&j| x[j as usize]).collect()
    }
}

const DROP: f64 = 1e-12;

/// A linear expression: terms and constant.
type Expr = (Vec<(u32, f64)>, f64);

fn add_term(e: &mut Vec<(u32, f64)>, j: u32, a: f64) {
    if let Some(t) = e.iter_mut().find(|t| t.0 == j) {
        t.1 += a;
    } else {
        e.push((j, a));
    }
}

/// Dense accumulator of one relation's terms in the free variables, with the entries it touched (in order).
struct Accumulator {
    acc: Vec<f64>,
    touched: Vec<u32>,
}

impl Accumulator {
    /// Adds a·x_j to the relation being rewritten.
    fn add(&mut self, j: u32, a: f64) {
        if self.acc[j as usize] == 0.0 {
            self.touched.push(j);
        }
        // an entry that cancels to 0 and is hit again is listed twice: the second visit reads 0
        self.acc[j as usize] += a;
    }
    /// The accumulated terms above DROP in the order first touched; leaves the accumulator empty.
    fn take_terms(&mut self) -> Vec<(u32, f64)> {
        let mut terms: Vec<(u32, f64)> = Vec::new();
        for &j in &self.touched {
            let a = self.acc[j as usize];
            self.acc[j as usize] = 0.0;
            if a.abs() > DROP {
                terms.push((j, a));
            }
        }
        self.touched.clear();
        terms
    }
}

/// State of the elimination: the expressions of the eliminated variables and where each free one occurs.
struct Elimination {
    /// expr[j]: for an eliminated x_j, its expression in the currently free variables (terms, constant)
    expr: Vec<Option<Expr>>,
    /// occ[j]: eliminated variables whose expression may mention the free x_j
    occ: Vec<Vec<u32>>,
    acc: Accumulator,
}

impl Elimination {
    /// Relation ri rewritten in the currently free variables: its terms (tiny ones dropped) and right-hand side.
    fn rewrite(&mut self, ri: usize, rel: &Relation) -> Result<Expr> {
        let n_x = self.expr.len();
        let mut rhs = rel.rhs;
        for &(j, a) in &rel.terms {
            if j as usize >= n_x {
                return Err(Problem::new(
                    ProblemKind::Internal,
                    format!("relation {ri} names variable {j} of {n_x}"),
                ));
            }
            match &self.expr[j as usize] {
                Some((terms, c)) => {
                    for &(k, b) in terms {
                        self.acc.add(k, a * b);
                    }
                    rhs -= a * c;
                }
                None => self.acc.add(j, a),
            }
        }
        Ok((self.acc.take_terms(), rhs))
    }

    /// Eliminates x_p = e_terms + e_c: substitutes it into the expressions that mention it, then records it.
    fn substitute(&mut self, p: u32, e_terms: Vec<(u32, f64)>, e_c: f64) {
        let (expr, occ) = (&mut self.expr, &mut self.occ);
        for q in std::mem::take(&mut occ[p as usize]) {
            let Some((qt, qc)) = expr[q as usize].as_mut() else {
                continue;
            };
            let Some(pos) = qt.iter().position(|t| t.0 == p) else {
                continue;
            };
            let b = qt.swap_remove(pos).1;
            for &(j, a) in &e_terms {
                add_term(qt, j, b * a);
            }
            *qc += b * e_c;
            qt.retain(|t| t.1.abs() > DROP);
            for &(j, _) in qt.iter() {
                if e_terms.iter().any(|t| t.0 == j) && !occ[j as usize].contains(&q) {
                    occ[j as usize].push(q);
                }
            }
        }
        for &(j, _) in &e_terms {
            occ[j as usize].push(p);
        }
        expr[p as usize] = Some((e_terms, e_c));
    }
}

/// The pivot of a reduced relation: among the terms within half the largest |coefficient|, the lowest priority,
/// then the largest |coefficient|, then the highest index.
fn pivot(terms: &[(u32, f64)], priority: &[u8]) -> Result<(u32, f64)> {
    let amax = terms.iter().fold(0.0f64, |m, t| m.max(t.1.abs()));
    let &(p, ap) = terms
        .iter()
        .filter(|t| t.1.abs() >= 0.5 * amax)
        .min_by(|x, y| {
            (priority[x.0 as usize], -x.1.abs(), std::cmp::Reverse(x.0))
                .partial_cmp(&(priority[y.0 as usize], -y.1.abs(), std::cmp::Reverse(y.0)))
                .unwrap_or(std::cmp::Ordering::Equal)
        })
        .ok_or_else(|| Problem::new(ProblemKind::Internal, "no pivot in a non-empty relation"))?;
    Ok((p, ap))
}

/// x = N·y + c from the expressions of the eliminated variables (the free ones numbered in order as y).
fn reduction(expr: &[Option<Expr>], redundant: usize) -> Result<Reduction> {
    let n_x = expr.len();
    let mut y_of_x = vec![u32::MAX; n_x];
    let mut x_of_y = Vec::new();
    for j in 0..n_x {
        if expr[j].is_none() {
            y_of_x[j] = x_of_y.len() as u32;
            x_of_y.push(j as u32);
        }
    }
    let mut rows = Vec::with_capacity(n_x);
    let mut c = Vec::with_capacity(n_x);
    for j in 0..n_x {
        match &expr[j] {
            None => {
                rows.push(vec![(y_of_x[j], 1.0)]);
                c.push(0.0);
            }
            Some((t, k)) => {
                let mut r = Vec::with_capacity(t.len());
                for &(i, a) in t {
                    let y = y_of_x[i as usize];
                    if y == u32::MAX {
                        return Err(Problem::new(
                            ProblemKind::Internal,
                            "elimination left a dependent variable in an expression",
                        ));
                    }
                    r.push((y, a));
                }
                rows.push(r);
                c.push(*k);
            }
        }
    }
    Ok(Reduction {
        n_x,
        n_y: x_of_y.len(),
        rows,
        c,
        x_of_y,
        redundant,
    })
}

/// Eliminates the relations over n_x variables. `priority[j]`: higher keeps x_j free when pivots tie.
/// `tol`: relations whose reduced form has no coefficient above 1e-12 are redundant if |rhs| ≤ tol.
pub fn eliminate(
    n_x: usize,
    relations: &[Relation],
    priority: &[u8],
    tol: f64,
) -> Result<Reduction> {
    let mut el = Elimination {
        expr: vec![None; n_x],
        occ: vec![Vec::new(); n_x],
        acc: Accumulator {
            acc: vec![0.0f64; n_x],
            touched: Vec::new(),
        },
    };
    let mut redundant = 0;
    for (ri, rel) in relations.iter().enumerate() {
        // the relation in the currently free variables
        let (terms, rhs) = el.rewrite(ri, rel)?;
        if terms.is_empty() {
            if rhs.abs() <= tol {
                redundant += 1;
                continue;
            }
            return Err(Problem::new(
                ProblemKind::Internal,
                format!("inconsistent constraints: relation {ri} reduces to 0 = {rhs:e}"),
            ));
        }
        let (p, ap) = pivot(&terms, priority)?;
        let e_terms: Vec<(u32, f64)> = terms
            .iter()
            .filter(|t| t.0 != p)
            .map(|&(j, a)| (j, -a / ap))
            .collect();
        let e_c = rhs / ap;
        // substitute x_p into the expressions that mention it
        el.substitute(p, e_terms, e_c);
    }
    reduction(&el.expr, redundant)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chain_with_redundant_cycle() {
        // x0 - x1 = 1, x1 - x2 = 1, x2 - x0 = -2 (redundant), x3 = 5
        let rels = vec![
            Relation::new(vec![(0, 1.0), (1, -1.0)], 1.0),
            Relation::new(vec![(1, 1.0), (2, -1.0)], 1.0),
            Relation::new(vec![(2, 1.0), (0, -1.0)], -2.0),
            Relation::new(vec![(3, 1.0)], 5.0),
        ];
        let r = eliminate(4, &rels, &[0; 4], 1e-9).expect("ok");
        assert_eq!(r.redundant, 1);
        assert_eq!(r.n_y, 1);
        let x = r.expand(&[0.7]);
        for rel in &rels {
            assert!(rel.residual(&x).abs() < 1e-14);
        }
        let bad = vec![
            Relation::new(vec![(0, 1.0), (1, -1.0)], 1.0),
            Relation::new(vec![(1, 1.0), (0, -1.0)], 0.0),
        ];
        assert!(eliminate(2, &bad, &[0; 2], 1e-9).is_err());
    }

    #[test]
    fn priority_keeps_variables_free() {
        let rels = vec![Relation::new(vec![(0, 1.0), (1, -1.0)], 0.0)];
        let r = eliminate(2, &rels, &[5, 0], 1e-9).expect("ok");
        assert_eq!(r.x_of_y, vec![0]);
    }

    #[test]
    fn random_integer_relations_hold() {
        // every (n, m) of the range, with a seed per pair
        for (seed, (n, m)) in (3usize..12)
            .flat_map(|n| (1usize..10).map(move |m| (n, m)))
            .enumerate()
        {
            let seed = seed as u64 * 7 + 3;
            // relations with small integer coefficients; the rhs comes from a known solution so they are consistent
            let mut s = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let mut next = || {
                s = s
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                (s >> 33) as i64
            };
            let x0: Vec<f64> = (0..n).map(|_| (next() % 7 - 3) as f64).collect();
            let mut rels = Vec::new();
            for _ in 0..m {
                let k = 1 + (next() % 3) as usize;
                let terms: Vec<(u32, f64)> = (0..k)
                    .map(|_| ((next() % n as i64) as u32, (next() % 3 - 1) as f64))
                    .collect();
                let rhs = terms.iter().map(|&(j, a)| a * x0[j as usize]).sum();
                rels.push(Relation::new(terms, rhs));
            }
            let r = eliminate(n, &rels, &vec![0; n], 1e-9).expect("consistent");
            let y: Vec<f64> = (0..r.n_y).map(|i| 0.3 * i as f64 - 1.0).collect();
            let x = r.expand(&y);
            for rel in &rels {
                assert!(rel.residual(&x).abs() < 1e-9, "seed {seed}, n {n}, m {m}");
            }
        }
    }
}
