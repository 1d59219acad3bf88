//! Seamless map (docs/design.md §5): per-corner (u, v); combing over a dual spanning tree; cut graph = edges not
//! crossed by the tree, pruned of dangling branches that end neither at a singularity nor on the boundary; corners
//! merged across tree and pruned edges only (every cut edge keeps its rotation and its own translation); boundary
//! edges are isolines of their triangle's chart (along a ⇒ v equal at both corners, along b ⇒ u equal); one corner
//! pinned at (0, 0). Energy Σ w_t A_t (|∇u − a_t/h|² + |∇v − b_t/h|²) in the reduced variables, one symbolic
//! Cholesky, numeric refactorisation per set of weights.
//!
//! Transition across halfedge h (of t, facing t'): U_t' = R^r U_t + T with r = rot[h] (mod 4), R = [[0,−1],[1,0]].

use super::constraints::{eliminate, Reduction, Relation, UnionFind};
use crate::budget::Budget;
use crate::mesh::geom::{self, P2};
use crate::mesh::linalg::mat2;
use crate::mesh::linalg::SpdSolver;
use crate::mesh::trimesh::gradients;
use crate::mesh::trimesh::{TriMesh, NONE};
use crate::problem::{Problem, Result};
use crate::quadcover::field::topology::Topology;
use crate::quadcover::field::{corner_angle, Fans};
use std::collections::VecDeque;
use std::f64::consts::FRAC_PI_2;

/// R^r as a matrix (r taken mod 4).
pub fn rot_matrix(r: i32) -> [[f64; 2]; 2] {
    match r.rem_euclid(4) {
        0 => [[1.0, 0.0], [0.0, 1.0]],
        1 => [[0.0, -1.0], [1.0, 0.0]],
        2 => [[-1.0, 0.0], [0.0, -1.0]],
        _ => [[0.0, 1.0], [-1.0, 0.0]],
    }
}

pub fn rotate(r: i32, u: P2) -> P2 {
    let m = rot_matrix(r);
    [
        m[0][0] * u[0] + m[0][1] * u[1],
        m[1][0] * u[0] + m[1][1] * u[1],
    ]
}

/// Combing, cut graph and variable structure.
#[derive(Debug, Clone)]
pub struct Layout {
    /// Per triangle: quarter turns added by the combing (θ' = θ + k·π/2).
    pub k: Vec<i32>,
    /// Per triangle: combed angle; the chart's axes are a = (cos θ', sin θ'), b = a turned by +90°.
    pub theta: Vec<f64>,
    /// Per halfedge: combed period jump r = p + k_t − k_t' (0 across the tree and on the boundary).
    pub rot: Vec<i32>,
    /// Per halfedge: crossed by the dual spanning tree.
    pub tree: Vec<bool>,
    /// Per halfedge: on the pruned cut graph (keeps a transition with its own translation).
    pub cut: Vec<bool>,
    /// Per vertex: interior with valence ≠ 4.
    pub singular: Vec<bool>,
    /// Per corner (3t + i): scalar variables of u and v.
    pub corner_var: Vec<[u32; 2]>,
    pub n_vars: usize,
    /// Seam relations (two per cut edge) and the pin.
    pub relations: Vec<Relation>,
    /// Per halfedge: 1 if the constrained edge runs along a (v constant), 0 along b (u constant), −1 otherwise.
    pub along: Vec<i8>,
    /// The corner pinned at (0, 0).
    pub pin_corner: u32,
    /// Per variable: elimination priority (higher stays free): boundary, singular and corner unknowns.
    pub priority: Vec<u8>,
    /// Multi-geometry: per-triangle target model (Topology::target), read by `Integrator::new`.
    pub target: Option<Vec<[[f64; 2]; 2]>>,
    /// Initial weight of the triangles on a boundary or feature edge in the integration (1: uniform; more keeps the
    /// map's spacing along the boundary close to the size, where a turning frame field compresses it).
    pub boundary_weight: f64,
}

impl Layout {
    /// The u variables of triangle t's three corners, then its v variables.
    pub fn tri_vars(&self, t: usize) -> [u32; 6] {
        let c = [3 * t, 3 * t + 1, 3 * t + 2];
        [
            self.corner_var[c[0]][0],
            self.corner_var[c[1]][0],
            self.corner_var[c[2]][0],
            self.corner_var[c[0]][1],
            self.corner_var[c[1]][1],
            self.corner_var[c[2]][1],
        ]
    }
}

/// Combing over a BFS dual spanning tree from triangle 0: quarter turns per triangle and the halfedges the tree
/// crosses.
fn comb(tm: &TriMesh, topo: &Topology) -> Result<(Vec<i32>, Vec<bool>)> {
    let nt = tm.n_tris();
    let mut k = vec![i32::MIN; nt];
    let mut tree = vec![false; tm.opp.len()];
    let mut q = VecDeque::new();
    k[0] = 0;
    q.push_back(0usize);
    let mut reached = 1;
    while let Some(t) = q.pop_front() {
        for h in 3 * t..3 * t + 3 {
            let o = tm.opp[h];
            if o == NONE {
                continue;
            }
            let u = (o / 3) as usize;
            if k[u] != i32::MIN {
                continue;
            }
            k[u] = k[t] + topo.p[h];
            tree[h] = true;
            tree[o as usize] = true;
            reached += 1;
            q.push_back(u);
        }
    }
    if reached != nt {
        return Err(Problem::internal(format!(
            "the triangulation is not connected ({reached} of {nt} triangles reached)"
        )));
    }
    Ok((k, tree))
}

/// The cut graph: interior edges not crossed by the tree, pruned of dangling branches that end neither at a
/// singularity nor on the boundary.
fn pruned_cut(
    tm: &TriMesh,
    topo: &Topology,
    tree: &[bool],
    rot: &[i32],
    singular: &[bool],
) -> Result<Vec<bool>> {
    let nh = tm.opp.len();
    let nv = tm.n_verts();
    let mut cut: Vec<bool> = (0..nh).map(|h| tm.opp[h] != NONE && !tree[h]).collect();
    let mut deg = vec![0u32; nv];
    for h in 0..nh {
        if cut[h] && (h as u32) < tm.opp[h] {
            deg[tm.from(h as u32) as usize] += 1;
            deg[tm.to(h as u32) as usize] += 1;
        }
    }
    let eligible = |v: usize, deg: &[u32]| deg[v] == 1 && !topo.fans.boundary[v] && !singular[v];
    let mut stack: Vec<u32> = (0..nv as u32)
        .filter(|&v| eligible(v as usize, &deg))
        .collect();
    while let Some(x) = stack.pop() {
        if !eligible(x as usize, &deg) {
            continue;
        }
        let Some(h) = topo.fans.fan(tm, x).into_iter().find(|&h| cut[h as usize]) else {
            return Err(Problem::internal(format!(
                "cut graph degree of vertex {x} is wrong"
            )));
        };
        let o = tm.opp[h as usize];
        if rot[h as usize].rem_euclid(4) != 0 {
            return Err(Problem::internal(format!(
                "a pruned cut edge at vertex {x} has rotation {}",
                rot[h as usize]
            )));
        }
        cut[h as usize] = false;
        cut[o as usize] = false;
        let y = tm.to(h);
        deg[x as usize] -= 1;
        deg[y as usize] -= 1;
        if eligible(y as usize, &deg) {
            stack.push(y);
        }
    }
    Ok(cut)
}

/// The scalar variables: corners merged across tree and pruned edges, then the u (or v) of the two ends of every
/// constrained edge merged along its isoline. Returns (corner_var, n_vars, along).
fn variables(tm: &TriMesh, theta: &[f64], cut: &[bool]) -> (Vec<[u32; 2]>, usize, Vec<i8>) {
    let nh = tm.opp.len();
    // corners merged across tree and pruned edges
    let mut uf = UnionFind::new(nh);
    for h in 0..nh as u32 {
        let o = tm.opp[h as usize];
        if o != NONE && h < o && !cut[h as usize] {
            uf.union(h, TriMesh::next(o));
            uf.union(TriMesh::next(h), o);
        }
    }
    let (cls, ncls) = uf.classes();
    // boundary isolines, edge by edge in each triangle's chart
    let mut suf = UnionFind::new(2 * ncls);
    let mut along = vec![-1i8; nh];
    for h in 0..nh as u32 {
        if !tm.constrained[h as usize] {
            continue;
        }
        let t = (h / 3) as usize;
        let e = geom::sub(tm.verts[tm.to(h) as usize], tm.verts[tm.from(h) as usize]);
        let a = [theta[t].cos(), theta[t].sin()];
        let b = [-a[1], a[0]];
        let is_a = geom::dot(e, a).abs() >= geom::dot(e, b).abs();
        along[h as usize] = is_a as i8;
        let c = if is_a { 1 } else { 0 };
        suf.union(
            2 * cls[h as usize] + c,
            2 * cls[TriMesh::next(h) as usize] + c,
        );
    }
    let (svar, n_vars) = suf.classes();
    let corner_var: Vec<[u32; 2]> = (0..nh)
        .map(|c| [svar[2 * cls[c] as usize], svar[2 * cls[c] as usize + 1]])
        .collect();
    (corner_var, n_vars, along)
}

/// Elimination priority per variable: 3 at corners and singular vertices, 2 on the boundary and features, else 0.
fn priorities(
    tm: &TriMesh,
    topo: &Topology,
    singular: &[bool],
    corner_var: &[[u32; 2]],
    n_vars: usize,
) -> Vec<u8> {
    let mut priority = vec![0u8; n_vars];
    for c in 0..tm.opp.len() as u32 {
        let v = tm.from(c) as usize;
        let pr = if tm.corner[v] || singular[v] {
            3
        } else if topo.fans.boundary[v] || topo.fans.n_constrained[v] > 0 {
            2
        } else {
            0
        };
        for s in corner_var[c as usize] {
            priority[s as usize] = priority[s as usize].max(pr);
        }
    }
    priority
}

/// Seam relations: U'(B) − U'(A) = R^r (U(B) − U(A)) on every cut edge, two per edge.
fn seam_relations(
    tm: &TriMesh,
    rot: &[i32],
    cut: &[bool],
    corner_var: &[[u32; 2]],
) -> Vec<Relation> {
    let mut relations = Vec::new();
    for h in 0..tm.opp.len() as u32 {
        let o = tm.opp[h as usize];
        if o == NONE || h > o || !cut[h as usize] {
            continue;
        }
        let m = rot_matrix(rot[h as usize]);
        let (ca, cb, da, db) = (h, TriMesh::next(h), TriMesh::next(o), o);
        for row in 0..2 {
            let mut terms = vec![
                (corner_var[db as usize][row], 1.0),
                (corner_var[da as usize][row], -1.0),
            ];
            for (col, &r) in m[row].iter().enumerate() {
                if r != 0.0 {
                    terms.push((corner_var[cb as usize][col], -r));
                    terms.push((corner_var[ca as usize][col], r));
                }
            }
            relations.push(Relation::new(terms, 0.0));
        }
    }
    relations
}

/// The corner pinned at (0, 0): the outgoing corner of the first corner vertex, else of the first boundary vertex.
fn pinned_corner(tm: &TriMesh, topo: &Topology) -> Result<u32> {
    let pin_vertex = tm
        .corners
        .first()
        .copied()
        .or_else(|| (0..tm.n_verts() as u32).find(|&v| topo.fans.boundary[v as usize]))
        .ok_or_else(|| Problem::internal("no boundary vertex to pin"))?;
    Ok(topo.fans.out[pin_vertex as usize])
}

pub fn layout(tm: &TriMesh, topo: &Topology) -> Result<Layout> {
    let nt = tm.n_tris();
    let nh = tm.opp.len();
    // combing over a BFS dual spanning tree
    let (k, tree) = comb(tm, topo)?;
    let mut rot = vec![0i32; nh];
    for h in 0..nh {
        let o = tm.opp[h];
        if o != NONE {
            rot[h] = topo.p[h] + k[h / 3] - k[(o / 3) as usize];
        }
    }
    let theta: Vec<f64> = (0..nt)
        .map(|t| topo.theta[t] + k[t] as f64 * FRAC_PI_2)
        .collect();
    // cut graph, pruned
    let nv = tm.n_verts();
    let singular: Vec<bool> = (0..nv as u32)
        .map(|v| !topo.fans.boundary[v as usize] && topo.count(tm, v) != 4)
        .collect();
    let cut = pruned_cut(tm, topo, &tree, &rot, &singular)?;
    let (corner_var, n_vars, along) = variables(tm, &theta, &cut);
    let priority = priorities(tm, topo, &singular, &corner_var, n_vars);
    let mut relations = seam_relations(tm, &rot, &cut, &corner_var);
    let pin_corner = pinned_corner(tm, topo)?;
    for s in corner_var[pin_corner as usize] {
        relations.push(Relation::new(vec![(s, 1.0)], 0.0));
    }
    Ok(Layout {
        k,
        theta,
        rot,
        tree,
        cut,
        singular,
        corner_var,
        n_vars,
        relations,
        along,
        pin_corner,
        priority,
        target: topo.target.clone(),
        boundary_weight: SeamlessParams::default().boundary_weight,
    })
}

/// The seamless stage's choices.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SeamlessParams {
    /// Seed of the random choices (dipoles). Default 0.
    pub seed: u64,
    /// `Layout::boundary_weight`. Default 1 (uniform).
    pub boundary_weight: f64,
}

impl Default for SeamlessParams {
    fn default() -> Self {
        SeamlessParams {
            seed: 0,
            boundary_weight: 1.0,
        }
    }
}

/// The unknowns y of `red` in the order of their variables' `rank` (ties by y).
fn order_by_rank(red: &Reduction, rank: &[u32]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..red.n_y).collect();
    order.sort_by_key(|&y| {
        (
            rank.get(red.x_of_y[y] as usize)
                .copied()
                .unwrap_or(u32::MAX),
            y,
        )
    });
    order
}

/// The integration energy in the reduced variables y: per triangle its corners' variables, stiffness and load, and
/// per entry of its normal equations' lower triangle (one per triangle contribution, in assembly order) the
/// triangle and the value at weight 1.
struct Energy {
    red: Reduction,
    tri_x: Vec<[u32; 6]>,
    kloc: Vec<[[f64; 3]; 3]>,
    bloc: Vec<[[f64; 3]; 2]>,
    entry_tri: Vec<u32>,
    entry_base: Vec<f64>,
}

/// Least-squares integration in the reduced variables with a fixed pattern.
pub struct Integrator {
    energy: Energy,
    solver: SpdSolver,
}

impl Integrator {
    pub fn new(tm: &TriMesh, lay: &Layout, extra: &[Relation]) -> Result<Integrator> {
        Self::ranked(tm, lay, extra, None)
    }

    /// `new` with the extra relations' system ordered by `rank` (`var_rank` of an integrator on the same layout)
    /// instead of its own AMD analysis. Quantization's relations merge or fix about 1–3 % of the variables, and the
    /// restriction of the first order keeps the fill within 10 % of AMD's (0–9 % more on the 30 shapes and the
    /// scale cases; gear h/8 the same to 0.01 %), while AMD at 60,000 unknowns costs 60–100 ms a system. Holding
    /// many more variables (every 13th) left it 24 % above AMD's.
    pub fn ranked(
        tm: &TriMesh,
        lay: &Layout,
        extra: &[Relation],
        rank: Option<&[u32]>,
    ) -> Result<Integrator> {
        let (energy, entries) = Energy::new(tm, lay, extra)?;
        let order = rank.map(|r| order_by_rank(&energy.red, r));
        let solver = SpdSolver::with_order(energy.red.n_y, &entries, order.as_deref())?;
        Ok(Integrator { energy, solver })
    }

    /// The reduction x = N·y + c the system is in.
    pub fn red(&self) -> &Reduction {
        &self.energy.red
    }

    /// Entries of the Cholesky factor (its fill).
    pub fn factor_entries(&self) -> usize {
        self.solver.factor_entries()
    }

    /// Per variable x, its place in this system's elimination order (through its first term in y; u32::MAX for a
    /// constant): what `ranked` orders a related system by.
    pub fn var_rank(&self) -> Vec<u32> {
        let red = &self.energy.red;
        let mut rank_y = vec![0u32; red.n_y];
        for (k, y) in self.solver.order().into_iter().enumerate() {
            rank_y[y] = k as u32;
        }
        red.rows
            .iter()
            .map(|r| r.first().map_or(u32::MAX, |&(y, _)| rank_y[y as usize]))
            .collect()
    }

    /// Minimises the weighted energy; returns the full x.
    pub fn solve(&mut self, w: &[f64]) -> Result<Vec<f64>> {
        self.solver.factor(&self.energy.values(w))?;
        let mut rhs = self.energy.rhs(w);
        self.solver.solve(&mut rhs)?;
        Ok(self.energy.red.expand(&rhs))
    }
}

impl Energy {
    /// The energy of the layout's relations plus `extra`, and its lower-triangle entries (row, col) in y.
    fn new(
        tm: &TriMesh,
        lay: &Layout,
        extra: &[Relation],
    ) -> Result<(Energy, Vec<(usize, usize)>)> {
        let mut rels = lay.relations.clone();
        rels.extend_from_slice(extra);
        let red = eliminate(lay.n_vars, &rels, &lay.priority, 1e-9)?;
        let nt = tm.n_tris();
        let mut tri_x = Vec::with_capacity(nt);
        let mut kloc = Vec::with_capacity(nt);
        let mut bloc = Vec::with_capacity(nt);
        let mut entries = Vec::new();
        let mut entry_tri = Vec::new();
        let mut entry_base = Vec::new();
        let mut diag = vec![false; red.n_y];
        for t in 0..nt {
            let (g, area) = gradients(tm, t);
            let a0 = [lay.theta[t].cos() / tm.h, lay.theta[t].sin() / tm.h];
            let b0 = [-a0[1], a0[0]];
            // multi-geometry: target Jacobian rows M_t a_t/h, M_t b_t/h (`multi`)
            let (a, b) = match lay.target.as_ref().and_then(|s| s.get(t)) {
                Some(m) => (mat2::vec(m, a0), mat2::vec(m, b0)),
                None => (a0, b0),
            };
            let mut kl = [[0.0; 3]; 3];
            let mut bl = [[0.0; 3]; 2];
            for i in 0..3 {
                for j in 0..3 {
                    kl[i][j] = 2.0 * area * geom::dot(g[i], g[j]);
                }
                bl[0][i] = 2.0 * area * geom::dot(g[i], a);
                bl[1][i] = 2.0 * area * geom::dot(g[i], b);
            }
            let xs = lay.tri_vars(t);
            for comp in 0..2 {
                for i in 0..3 {
                    for j in 0..3 {
                        for &(yi, ci) in &red.rows[xs[3 * comp + i] as usize] {
                            for &(yj, cj) in &red.rows[xs[3 * comp + j] as usize] {
                                if yi >= yj {
                                    entries.push((yi as usize, yj as usize));
                                    entry_tri.push(t as u32);
                                    entry_base.push(ci * cj * kl[i][j]);
                                    if yi == yj {
                                        diag[yi as usize] = true;
                                    }
                                }
                            }
                        }
                    }
                }
            }
            tri_x.push(xs);
            kloc.push(kl);
            bloc.push(bl);
        }
        if let Some(y) = diag.iter().position(|&d| !d) {
            return Err(Problem::internal(format!(
                "reduced variable {y} appears in no triangle"
            )));
        }
        let energy = Energy {
            red,
            tri_x,
            kloc,
            bloc,
            entry_tri,
            entry_base,
        };
        Ok((energy, entries))
    }

    /// The entries' values at the weights w.
    fn values(&self, w: &[f64]) -> Vec<f64> {
        self.entry_base
            .iter()
            .zip(&self.entry_tri)
            .map(|(b, &t)| b * w[t as usize])
            .collect()
    }

    /// The right-hand side of the weighted normal equations in y.
    fn rhs(&self, w: &[f64]) -> Vec<f64> {
        let mut rhs = vec![0.0; self.red.n_y];
        for (t, xs) in self.tri_x.iter().enumerate() {
            for comp in 0..2 {
                for i in 0..3 {
                    let mut r = self.bloc[t][comp][i];
                    for j in 0..3 {
                        r -= self.kloc[t][i][j] * self.red.c[xs[3 * comp + j] as usize];
                    }
                    r *= w[t];
                    for &(y, c) in &self.red.rows[xs[3 * comp + i] as usize] {
                        rhs[y as usize] += c * r;
                    }
                }
            }
        }
        rhs
    }
}

/// (u, v) of every corner from the variables.
pub fn corner_uv(lay: &Layout, x: &[f64]) -> Vec<P2> {
    lay.corner_var
        .iter()
        .map(|v| [x[v[0] as usize], x[v[1] as usize]])
        .collect()
}

/// Twice the signed uv area of t.
pub fn uv_det(uv: &[P2], t: usize) -> f64 {
    let (a, b, c) = (uv[3 * t], uv[3 * t + 1], uv[3 * t + 2]);
    geom::cross(geom::sub(b, a), geom::sub(c, a))
}

pub fn flipped(uv: &[P2]) -> Vec<usize> {
    (0..uv.len() / 3)
        .filter(|&t| uv_det(uv, t) <= 0.0)
        .collect()
}

/// Largest mismatch of a seam relation (every interior edge) or boundary isoline, over the uv bbox diagonal.
pub fn max_seam_error(tm: &TriMesh, lay: &Layout, uv: &[P2]) -> f64 {
    let mut err: f64 = 0.0;
    for h in 0..tm.opp.len() as u32 {
        let o = tm.opp[h as usize];
        if o != NONE && h < o {
            let (ca, cb, da, db) = (h, TriMesh::next(h), TriMesh::next(o), o);
            let d = geom::sub(uv[db as usize], uv[da as usize]);
            let e = rotate(
                lay.rot[h as usize],
                geom::sub(uv[cb as usize], uv[ca as usize]),
            );
            err = err.max((d[0] - e[0]).abs()).max((d[1] - e[1]).abs());
        }
        if lay.along[h as usize] >= 0 {
            let k = lay.along[h as usize] as usize;
            err = err.max((uv[h as usize][k] - uv[TriMesh::next(h) as usize][k]).abs());
        }
    }
    let (lo, hi) = geom::bbox(uv.iter().copied());
    err / geom::dist(lo, hi).max(1e-300)
}

/// Translation of every interior halfedge's transition: T = U'(A) − R^r U(A) at its origin A (0 elsewhere).
pub fn translations(tm: &TriMesh, lay: &Layout, uv: &[P2]) -> Vec<P2> {
    (0..tm.opp.len() as u32)
        .map(|h| {
            let o = tm.opp[h as usize];
            if o == NONE {
                [0.0, 0.0]
            } else {
                geom::sub(
                    uv[TriMesh::next(o) as usize],
                    rotate(lay.rot[h as usize], uv[h as usize]),
                )
            }
        })
        .collect()
}

/// Result of one integration with reweighting.
#[derive(Debug, Clone)]
pub struct Integration {
    pub x: Vec<f64>,
    pub uv: Vec<P2>,
    pub weights: Vec<f64>,
    pub flipped: usize,
    /// Solves done up to the kept one (1 = no reweighting needed).
    pub iterations: usize,
}

pub const MAX_REWEIGHT: usize = 20;
/// Weight factor of a flipped triangle per pass (on top of the ring factor).
pub const REWEIGHT_FLIPPED: f64 = 2.0;
/// Weight factor of every triangle sharing a vertex with a flipped one: a strong ring factor spreads the flips
/// into the ring instead of removing them; a mild one lets the flipped triangle's own factor do the work.
pub const REWEIGHT_RING: f64 = 1.25;
pub const WEIGHT_CAP: f64 = 1e4;

/// Triangles sharing a vertex with one of `tris`.
pub fn vertex_ring(tm: &TriMesh, vert_tris: &[Vec<u32>], tris: &[usize]) -> Vec<usize> {
    let mut mark = vec![false; tm.n_tris()];
    let mut out = Vec::new();
    for &t in tris {
        for &v in &tm.tris[t] {
            for &s in &vert_tris[v as usize] {
                if !mark[s as usize] {
                    mark[s as usize] = true;
                    out.push(s as usize);
                }
            }
        }
    }
    out
}

pub fn vertex_triangles(tm: &TriMesh) -> Vec<Vec<u32>> {
    let mut vt = vec![Vec::new(); tm.n_verts()];
    for (t, tri) in tm.tris.iter().enumerate() {
        for &v in tri {
            vt[v as usize].push(t as u32);
        }
    }
    vt
}

/// Solves (at `initial_weights`), then raises the weights of flipped triangles and their
/// vertex ring (`REWEIGHT_FLIPPED`, `REWEIGHT_RING`, capped) for up to `max_reweight` passes, until none is
/// flipped; keeps the solve with fewest flips.
pub fn integrate(
    tm: &TriMesh,
    lay: &Layout,
    integ: &mut Integrator,
    max_reweight: usize,
    budget: &Budget,
) -> Result<Integration> {
    let vt = vertex_triangles(tm);
    let mut w = initial_weights(tm, lay.boundary_weight, &vt);
    let mut best: Option<Integration> = None;
    for it in 0..=max_reweight {
        budget.check(crate::budget::Stage::Integration)?;
        let x = integ.solve(&w)?;
        let uv = corner_uv(lay, &x);
        let fl = flipped(&uv);
        let n = fl.len();
        if best.as_ref().is_none_or(|b| n < b.flipped) {
            best = Some(Integration {
                x,
                uv,
                weights: w.clone(),
                flipped: n,
                iterations: it + 1,
            });
        }
        if n == 0 {
            break;
        }
        for t in vertex_ring(tm, &vt, &fl) {
            w[t] = (w[t] * REWEIGHT_RING).min(WEIGHT_CAP);
        }
        for &t in &fl {
            w[t] = (w[t] * REWEIGHT_FLIPPED).min(WEIGHT_CAP);
        }
    }
    best.ok_or_else(|| Problem::internal("no integration"))
}

/// Initial weight of the boundary triangles near a reflex corner (`REFLEX_ANGLE`, `REFLEX_RADIUS`), where the
/// boundary is softer: the stiff variants' boundary weight.
pub const REFLEX_WEIGHT: f64 = 50.0;
/// A corner's sector (the angle between two constrained edges at a corner vertex) over this many π is reflex:
/// polyline joints of a convex or straight boundary stay under it.
pub const REFLEX_ANGLE: f64 = 1.1;
/// Boundary triangles whose centroid is within this many local sizes of a reflex corner get `REFLEX_WEIGHT`: the
/// first row of quads around it.
pub const REFLEX_RADIUS: f64 = 1.0;

/// The integration's initial weights: the triangles on a boundary or feature edge at `boundary_weight`, and
/// those near a reflex corner at least at `REFLEX_WEIGHT`, the others 1. Around a sector of angle α > π the map
/// that fits the field grows like r^(π/α − 1) towards the corner; with a soft boundary its spacing along the
/// boundary edges is compressed there, the more the finer the triangulation resolves it (gear at h/8: the keyway's
/// corners' boundary quads a quarter of the size, min SJ 0.68 before the polish; the stiff corners give 0.84).
fn initial_weights(tm: &TriMesh, boundary_weight: f64, vt: &[Vec<u32>]) -> Vec<f64> {
    let on_boundary = |t: usize| (0..3).any(|i| tm.constrained[3 * t + i]);
    let mut w: Vec<f64> = (0..tm.n_tris())
        .map(|t| if on_boundary(t) { boundary_weight } else { 1.0 })
        .collect();
    if boundary_weight >= REFLEX_WEIGHT || tm.corners.is_empty() {
        return w;
    }
    let fans = Fans::new(tm);
    let mut seen = vec![false; tm.n_tris()];
    let mut stack = Vec::new();
    for &c in tm.corners.iter().filter(|&&c| reflex(tm, &fans, c)) {
        let x = tm.verts[c as usize];
        let reach = REFLEX_RADIUS * tm.size.get(c as usize).copied().unwrap_or(tm.h);
        stack.extend(vt[c as usize].iter().copied());
        let mut visited = Vec::new();
        while let Some(t) = stack.pop() {
            let t = t as usize;
            if seen[t] || geom::dist(tm.centroid(t), x) > reach {
                continue;
            }
            seen[t] = true;
            visited.push(t);
            if on_boundary(t) {
                w[t] = w[t].max(REFLEX_WEIGHT);
            }
            for &v in &tm.tris[t] {
                stack.extend(vt[v as usize].iter().copied());
            }
        }
        for t in visited {
            seen[t] = false;
        }
    }
    w
}

/// Whether a corner vertex has a sector (`Fans::sectors`) over `REFLEX_ANGLE`·π.
fn reflex(tm: &TriMesh, fans: &Fans, c: u32) -> bool {
    fans.sectors(tm, c).iter().any(|sector| {
        sector.iter().map(|&h| corner_angle(tm, h)).sum::<f64>()
            > REFLEX_ANGLE * std::f64::consts::PI
    })
}

/// Memory for the cached columns of `PenalizedIntegrator::solve_held` (64 MB: 800 columns at 10,000 unknowns).
const COLUMN_BYTES: usize = 64 << 20;

/// Soft integer targets for the greedy rounding of quantization: the same integration with penalty terms
/// μ_k (g_k·y + c_k − target_k)² on linear forms of x, in one fixed sparsity pattern (explicit zeros while a
/// form is not yet targeted), so that a rounding batch costs a numeric refactorisation, not a new elimination
/// and symbolic analysis, or less: a few more forms on top of the last factorisation (`solve_held`). The exact
/// map is solved afterwards with the integers as relations.
pub struct PenalizedIntegrator {
    base: Energy,
    /// per form: its gradient in y and constant
    forms: Vec<(Vec<(u32, f64)>, f64)>,
    /// per penalty entry: (form, i, j) with the product g_i g_j
    pen_entry: Vec<(u32, f64)>,
    solver: SpdSolver,
    /// y of the last factorisation's solve, and the columns K⁻¹ g_k computed with that factor (`solve_held`).
    last_y: Option<Vec<f64>>,
    columns: std::collections::HashMap<usize, Vec<f64>>,
}

impl PenalizedIntegrator {
    /// `rank`: as for `Integrator::ranked` (the factor had the same entries in that order as in AMD's on
    /// plate_holes at h/4, flange and seal_door_bulb, the cases that take the greedy rounding).
    pub fn new(
        tm: &TriMesh,
        lay: &Layout,
        forms: &[Vec<(u32, f64)>],
        rank: Option<&[u32]>,
    ) -> Result<PenalizedIntegrator> {
        let (base, mut entries) = Energy::new(tm, lay, &[])?;
        let mut fy = Vec::with_capacity(forms.len());
        let mut pen_entry = Vec::new();
        for (k, f) in forms.iter().enumerate() {
            let mut g: std::collections::BTreeMap<u32, f64> = std::collections::BTreeMap::new();
            let mut c0 = 0.0;
            for &(xj, a) in f {
                c0 += a * base.red.c[xj as usize];
                for &(y, c) in &base.red.rows[xj as usize] {
                    *g.entry(y).or_insert(0.0) += a * c;
                }
            }
            let g: Vec<(u32, f64)> = g.into_iter().filter(|e| e.1.abs() > 1e-14).collect();
            for &(yi, ci) in &g {
                for &(yj, cj) in &g {
                    if yi >= yj {
                        entries.push((yi as usize, yj as usize));
                        pen_entry.push((k as u32, ci * cj));
                    }
                }
            }
            fy.push((g, c0));
        }
        let order = rank.map(|r| order_by_rank(&base.red, r));
        let solver = SpdSolver::with_order(base.red.n_y, &entries, order.as_deref())?;
        Ok(PenalizedIntegrator {
            base,
            forms: fy,
            pen_entry,
            solver,
            last_y: None,
            columns: std::collections::HashMap::new(),
        })
    }

    /// Minimises the weighted energy plus μ_k (form_k − target_k)² for the forms with μ_k > 0; returns x.
    pub fn solve(&mut self, w: &[f64], mu: &[f64], target: &[f64]) -> Result<Vec<f64>> {
        let b = &self.base;
        let mut vals = b.values(w);
        vals.extend(self.pen_entry.iter().map(|&(k, gg)| mu[k as usize] * gg));
        self.last_y = None;
        self.columns.clear();
        self.solver.factor(&vals)?;
        let mut rhs = b.rhs(w);
        for (k, (g, c0)) in self.forms.iter().enumerate() {
            if mu[k] > 0.0 {
                for &(y, c) in g {
                    rhs[y as usize] += mu[k] * (target[k] - c0) * c;
                }
            }
        }
        self.solver.solve(&mut rhs)?;
        let x = b.red.expand(&rhs);
        self.last_y = Some(rhs);
        Ok(x)
    }

    /// Columns K⁻¹ g_k kept at most (`COLUMN_BYTES` of them, whatever the mesh size): more held forms than this
    /// are refactorised instead.
    pub fn max_columns(&self) -> usize {
        (COLUMN_BYTES / (8 * self.base.red.n_y.max(1))).max(1)
    }

    /// The map of the last `solve` with, on top, the forms of `held` penalised by `mu` towards their targets
    /// ((form, target) pairs, none among the forms that solve penalised), the same map as `solve` with them added
    /// but by the Woodbury identity: y = y₀ + Z λ with Z = K⁻¹ G and (I/μ + Gᵀ Z) λ = t − c − Gᵀ y₀, so that
    /// holding a few more integers costs one sparse solve per new form (cached until the next factorisation) and a
    /// small dense system instead of a refactorisation. `None` when there is no factorisation to build on or the
    /// small system is not positive definite.
    pub fn solve_held(&mut self, held: &[(usize, f64)], mu: f64) -> Result<Option<Vec<f64>>> {
        let Some(y0) = self.last_y.as_ref() else {
            return Ok(None);
        };
        let n = y0.len();
        if held.len() > self.max_columns() {
            return Ok(None);
        }
        let missing: Vec<usize> = held
            .iter()
            .map(|h| h.0)
            .filter(|k| !self.columns.contains_key(k))
            .collect();
        if self.columns.len() + missing.len() > self.max_columns() {
            self.columns.retain(|k, _| held.iter().any(|h| h.0 == *k));
        }
        if !missing.is_empty() {
            let mut rhs = vec![0.0; n * missing.len()];
            for (c, &k) in missing.iter().enumerate() {
                for &(y, a) in &self.forms[k].0 {
                    rhs[c * n + y as usize] += a;
                }
            }
            self.solver.solve_many(&mut rhs, missing.len())?;
            for (c, &k) in missing.iter().enumerate() {
                self.columns.insert(k, rhs[c * n..(c + 1) * n].to_vec());
            }
        }
        let m = held.len();
        let dot = |k: usize, v: &[f64]| -> f64 {
            self.forms[k]
                .0
                .iter()
                .map(|&(y, a)| a * v[y as usize])
                .sum()
        };
        let mut a = vec![0.0; m * m];
        let mut r = vec![0.0; m];
        for (i, &(ki, ti)) in held.iter().enumerate() {
            r[i] = ti - self.forms[ki].1 - dot(ki, y0);
            for (j, &(kj, _)) in held.iter().enumerate() {
                a[i * m + j] = dot(ki, &self.columns[&kj]);
            }
            a[i * m + i] += 1.0 / mu;
        }
        let Some(lambda) = crate::mesh::linalg::dense_spd_solve(&mut a, &r, m) else {
            return Ok(None);
        };
        let mut y = y0.clone();
        for (&(k, _), l) in held.iter().zip(&lambda) {
            for (yi, zi) in y.iter_mut().zip(&self.columns[&k]) {
                *yi += l * zi;
            }
        }
        Ok(Some(self.base.red.expand(&y)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bench::seamless::load_shape;
    use crate::quadcover::field::prep::prepare;

    /// On l_shape (one reflex corner, five convex ones) the soft variant's weights are 1 but on the boundary
    /// triangles within one size of the reflex corner; the stiff variant's are its boundary weight on every boundary
    /// triangle.
    #[test]
    fn the_boundary_is_stiff_around_the_reflex_corner_only() {
        let path = crate::quadcover::field::topology::tests::shapes_dir().join("l_shape.json");
        let tm = prepare(load_shape(&path).expect("load").1);
        let vt = vertex_triangles(&tm);
        let fans = Fans::new(&tm);
        let reflex_corners: Vec<u32> = tm
            .corners
            .iter()
            .copied()
            .filter(|&c| reflex(&tm, &fans, c))
            .collect();
        assert_eq!(reflex_corners.len(), 1, "l_shape has one reflex corner");
        let x = tm.verts[reflex_corners[0] as usize];
        let on_boundary = |t: usize| (0..3).any(|i| tm.constrained[3 * t + i]);
        let w = initial_weights(&tm, 1.0, &vt);
        let stiff: Vec<usize> = (0..tm.n_tris()).filter(|&t| w[t] > 1.0).collect();
        assert!(stiff.len() >= 2, "both edges at the corner are stiff");
        for &t in &stiff {
            assert_eq!(w[t], REFLEX_WEIGHT);
            assert!(on_boundary(t));
            assert!(geom::dist(tm.centroid(t), x) <= REFLEX_RADIUS * tm.h);
        }
        let w = initial_weights(&tm, 50.0, &vt);
        for t in 0..tm.n_tris() {
            assert_eq!(w[t], if on_boundary(t) { 50.0 } else { 1.0 });
        }
    }
}
