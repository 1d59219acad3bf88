//! Period jumps and the topology of the cross field (docs/design.md §0, §1, §4).
//!
//! p_h on the interior halfedge h of t facing t' = tri(opp h) is round((θ_t − θ_t')/(π/2)), computed once per edge
//! with p_opp = −p. The counter-clockwise sweep around v = t[i] crosses (t, i+2), the halfedge pointing into v.
//! Interior valence 4 − Σp; boundary (and feature-sector) quad counts n = (α − ρ)/(π/2) with
//! ρ = θ_last − θ_first + (π/2)Σp. +1 on the halfedge a→b raises n_a by one and lowers n_b by one. After the first
//! edit p is authoritative: it is never recomputed from θ.

use super::cross::CrossField;
use super::{corner_angle, Fans};
use crate::budget::Budget;
use crate::mesh::geom::{self, P2};
use crate::mesh::linalg::SpdSolver;
use crate::mesh::trimesh::{TriMesh, NONE};
use crate::problem::{Problem, ProblemKind, Result};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::cmp::Ordering;

/// A boundary edge between two corners shorter than this (× h) is a step (`Topology::straighten_steps`).
const STEP_MAX: f64 = 0.25;
/// Largest net turn (degrees) of the two corners of a step.
const STEP_NET_TURN: f64 = 30.0;
/// Quad corner angles (degrees) the new counts must keep.
const STEP_MAX_QUAD_ANGLE: f64 = 150.0;
const STEP_MIN_QUAD_ANGLE: f64 = 35.0;
use std::collections::BinaryHeap;
use std::f64::consts::FRAC_PI_2;

#[derive(Debug, Clone)]
pub struct Topology {
    /// Period jump per halfedge (0 on boundary halfedges).
    pub p: Vec<i32>,
    /// Cross angle per triangle; with p it determines every rotation δ_h = θ_t' − θ_t + p_h·π/2.
    pub theta: Vec<f64>,
    /// Triangles held at a constrained edge's direction (never moved by re-smoothing).
    pub held: Vec<bool>,
    pub fans: Fans,
    /// Euler characteristic V − E + F of the mesh (1 − holes for a polygon domain).
    pub chi: i32,
    /// Multi-geometry (`multi`): per triangle a target model M_t (any 2×2 matrix with det > 0); the
    /// integration then targets the uv Jacobian with rows ∇u ≈ M_t a_t/h, ∇v ≈ M_t b_t/h instead of a_t/h,
    /// b_t/h (every Jacobian is M_t applied to the frame of θ). It does not depend on the combing nor on p.
    /// None: the identity.
    pub target: Option<Vec<[[f64; 2]; 2]>>,
}

/// A low-angle corner (or feature kink) that was given one more quad by a path edit.
#[derive(Debug, Clone)]
pub struct CornerFix {
    pub vertex: u32,
    /// The interior vertex at the far end of the path.
    pub end: u32,
    /// Whether the end was a valence-5 vertex (now regular) rather than a new valence-3 one.
    pub to_valence5: bool,
    pub path: Vec<u32>,
}

impl Topology {
    /// Period jumps from the field, once per edge.
    pub fn new(tm: &TriMesh, cf: &CrossField) -> Topology {
        let mut p = vec![0i32; tm.opp.len()];
        for h in 0..tm.opp.len() {
            let o = tm.opp[h];
            if o != NONE && (h as u32) < o {
                let (t, u) = (h / 3, (o / 3) as usize);
                let j = ((cf.theta[t] - cf.theta[u]) / FRAC_PI_2).round() as i32;
                p[h] = j;
                p[o as usize] = -j;
            }
        }
        let nb = tm.opp.iter().filter(|&&o| o == NONE).count();
        let (v, f) = (tm.n_verts() as i64, tm.n_tris() as i64);
        let e = (3 * f + nb as i64) / 2;
        Topology {
            p,
            theta: cf.theta.clone(),
            held: cf.held.clone(),
            fans: Fans::new(tm),
            chi: (v - e + f) as i32,
            target: None,
        }
    }

    /// Rotation δ across halfedge h (from tri(h) to tri(opp h)).
    pub fn delta(&self, tm: &TriMesh, h: u32) -> f64 {
        let o = tm.opp[h as usize];
        self.theta[(o / 3) as usize] - self.theta[(h / 3) as usize]
            + self.p[h as usize] as f64 * FRAC_PI_2
    }

    /// Quad count of one sector (outgoing halfedges counter-clockwise), with the residual of the rounding.
    pub fn sector_count(&self, tm: &TriMesh, sector: &[u32], closed: bool) -> (i32, f64) {
        let k = sector.len();
        if closed {
            let s: i32 = sector
                .iter()
                .map(|&h| self.p[TriMesh::prev(h) as usize])
                .sum();
            return (4 - s, 0.0);
        }
        let alpha: f64 = sector.iter().map(|&h| corner_angle(tm, h)).sum();
        let s: i32 = sector[..k - 1]
            .iter()
            .map(|&h| self.p[TriMesh::prev(h) as usize])
            .sum();
        let rho = self.theta[(sector[k - 1] / 3) as usize] - self.theta[(sector[0] / 3) as usize]
            + s as f64 * FRAC_PI_2;
        let n = (alpha - rho) / FRAC_PI_2;
        (n.round() as i32, (n - n.round()).abs())
    }

    /// Per sector of v: (outgoing halfedges, quad count).
    pub fn sector_counts(&self, tm: &TriMesh, v: u32) -> Vec<(Vec<u32>, i32)> {
        let closed = self.fans.closed(v);
        self.fans
            .sectors(tm, v)
            .into_iter()
            .map(|s| {
                let n = self.sector_count(tm, &s, closed).0;
                (s, n)
            })
            .collect()
    }

    /// Interior vertex: valence; boundary vertex: quad count n_v (sum over its sectors).
    pub fn count(&self, tm: &TriMesh, v: u32) -> i32 {
        let closed = self.fans.closed(v);
        if closed {
            // 4 − Σp over the closed fan, without building it
            let h0 = self.fans.out[v as usize];
            if h0 == NONE {
                return 0;
            }
            let (mut h, mut s, mut k) = (h0, 0, 0);
            loop {
                s += self.p[TriMesh::prev(h) as usize];
                h = Fans::ccw(tm, h);
                k += 1;
                if h == h0 || h == NONE || k > tm.opp.len() {
                    break;
                }
            }
            return 4 - s;
        }
        self.fans
            .sectors(tm, v)
            .iter()
            .map(|s| self.sector_count(tm, s, closed).0)
            .sum()
    }

    /// Largest rounding residual of any open sector count (0 for an exactly held field).
    pub fn max_count_residual(&self, tm: &TriMesh) -> f64 {
        let mut r: f64 = 0.0;
        for v in 0..tm.n_verts() as u32 {
            if !self.fans.closed(v) {
                for s in self.fans.sectors(tm, v) {
                    r = r.max(self.sector_count(tm, &s, false).1);
                }
            }
        }
        r
    }

    /// Σ_interior (4 − d_v) + Σ_boundary (2 − n_v) = 4χ.
    pub fn poincare_hopf(&self, tm: &TriMesh) -> bool {
        let mut s = 0i64;
        for v in 0..tm.n_verts() as u32 {
            let n = self.count(tm, v) as i64;
            s += if self.fans.boundary[v as usize] {
                2 - n
            } else {
                4 - n
            };
        }
        s == 4 * self.chi as i64
    }

    /// Interior vertices with valence ≠ 4: (vertex, valence).
    pub fn singularities(&self, tm: &TriMesh) -> Vec<(u32, i32)> {
        (0..tm.n_verts() as u32)
            .filter(|&v| !self.fans.boundary[v as usize])
            .map(|v| (v, self.count(tm, v)))
            .filter(|&(_, d)| d != 4)
            .collect()
    }

    /// Adds `delta` to p along a halfedge path (and −delta on the opposites): the first vertex's count rises by
    /// delta, the last one's falls by delta, the inner ones keep theirs.
    pub fn edit_path(&mut self, tm: &TriMesh, path: &[u32], delta: i32) {
        for &h in path {
            let o = tm.opp[h as usize];
            debug_assert!(o != NONE);
            self.p[h as usize] += delta;
            self.p[o as usize] -= delta;
        }
    }

    fn pass_through(&self, tm: &TriMesh, x: u32) -> bool {
        let (b, c) = (
            self.fans.boundary[x as usize],
            self.fans.n_constrained[x as usize],
        );
        if tm.corner[x as usize] {
            return false;
        }
        if b {
            c == 2
        } else {
            c == 0 && self.count(tm, x) == 4
        }
    }

    /// Per vertex: the length of the shortest edge path to the boundary (an upper bound of the distance).
    pub fn boundary_depth(&self, tm: &TriMesh) -> Vec<f64> {
        use std::cmp::Reverse;
        use std::collections::BinaryHeap;
        let mut d = vec![f64::INFINITY; tm.n_verts()];
        let mut heap = BinaryHeap::new();
        for v in 0..tm.n_verts() {
            if self.fans.boundary[v] {
                d[v] = 0.0;
                heap.push(Reverse((OrdF(0.0), v as u32)));
            }
        }
        while let Some(Reverse((OrdF(dv), v))) = heap.pop() {
            if dv > d[v as usize] {
                continue;
            }
            for h in self.fans.fan(tm, v) {
                let w = tm.to(h);
                let nd = dv + geom::dist(tm.verts[v as usize], tm.verts[w as usize]);
                if nd < d[w as usize] {
                    d[w as usize] = nd;
                    heap.push(Reverse((OrdF(nd), w)));
                }
            }
        }
        d
    }

    fn interior_free(&self, x: u32) -> bool {
        !self.fans.boundary[x as usize] && self.fans.n_constrained[x as usize] == 0
    }

    /// Dijkstra from v over unconstrained interior edges, starting along `first` (outgoing halfedges of v), passing
    /// only through regular interior vertices and plain boundary vertices (each boundary vertex costs an extra
    /// `h`). Returns (distance, parent halfedge) per vertex reached within `radius`.
    pub(crate) fn dijkstra(
        &self,
        tm: &TriMesh,
        v: u32,
        first: &[u32],
        radius: f64,
    ) -> (Vec<f64>, Vec<u32>) {
        #[derive(PartialEq)]
        struct Item(f64, u32);
        impl Eq for Item {}
        impl PartialOrd for Item {
            fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
                Some(self.cmp(o))
            }
        }
        impl Ord for Item {
            fn cmp(&self, o: &Self) -> Ordering {
                o.0.partial_cmp(&self.0).unwrap_or(Ordering::Equal)
            }
        }
        let nv = tm.n_verts();
        let mut dist = vec![f64::INFINITY; nv];
        let mut par = vec![NONE; nv];
        let mut heap = BinaryHeap::new();
        let len = |h: u32| geom::dist(tm.verts[tm.from(h) as usize], tm.verts[tm.to(h) as usize]);
        dist[v as usize] = 0.0;
        let relax = |h: u32,
                     d0: f64,
                     dist: &mut Vec<f64>,
                     par: &mut Vec<u32>,
                     heap: &mut BinaryHeap<Item>| {
            if tm.constrained[h as usize] || tm.opp[h as usize] == NONE {
                return;
            }
            let b = tm.to(h);
            let d = d0
                + len(h)
                + if self.fans.boundary[b as usize] {
                    tm.h
                } else {
                    0.0
                };
            if d < dist[b as usize] && d <= radius {
                dist[b as usize] = d;
                par[b as usize] = h;
                heap.push(Item(d, b));
            }
        };
        for &h in first {
            relax(h, 0.0, &mut dist, &mut par, &mut heap);
        }
        while let Some(Item(d, x)) = heap.pop() {
            if d > dist[x as usize] || !self.pass_through(tm, x) {
                continue;
            }
            for h in self.fans.fan(tm, x) {
                if tm.to(h) != v {
                    relax(h, d, &mut dist, &mut par, &mut heap);
                }
            }
        }
        (dist, par)
    }

    pub(crate) fn path_to(tm: &TriMesh, par: &[u32], v: u32, w: u32) -> Vec<u32> {
        let mut path = Vec::new();
        let mut x = w;
        while x != v {
            let h = par[x as usize];
            path.push(h);
            x = tm.from(h);
        }
        path.reverse();
        path
    }

    /// Gives every boundary vertex and feature-kink sector with n ≤ 0 its missing quads by path edits into the
    /// domain along the sector's bisector: to a valence-5 vertex within 3h (it becomes regular), else to a regular
    /// interior vertex 1–2 h inside (it becomes valence 3).
    pub fn fix_low_corners(&mut self, tm: &TriMesh, budget: &Budget) -> Result<Vec<CornerFix>> {
        let mut fixes = Vec::new();
        for v in 0..tm.n_verts() as u32 {
            if self.fans.closed(v) {
                continue;
            }
            for _round in 0..4 {
                budget.check(crate::budget::Stage::Topology)?;
                let Some((sector, n)) =
                    self.sector_counts(tm, v).into_iter().find(|(_, n)| *n <= 0)
                else {
                    break;
                };
                fixes.push(self.raise_sector(tm, v, &sector, n)?);
            }
        }
        Ok(fixes)
    }

    /// One more quad in the sector `sector` of boundary vertex v (current count n) by a path edit into the domain
    /// along the sector's bisector: to a valence-5 vertex within 3h (it becomes regular), else to a regular interior
    /// vertex about 1.5 h inside with room for its quads at the local size, `END_DEPTH` (it becomes valence 3).
    pub fn raise_sector(
        &mut self,
        tm: &TriMesh,
        v: u32,
        sector: &[u32],
        n: i32,
    ) -> Result<CornerFix> {
        let h = tm.h;
        let first: Vec<u32> = sector[1..].to_vec();
        if first.is_empty() {
            return Err(Problem::new(
                ProblemKind::Internal,
                format!("corner vertex {v} has a single-triangle sector with {n} quads: preparation missed it"),
            ));
        }
        // bisector of the sector
        let alpha: f64 = sector.iter().map(|&hh| corner_angle(tm, hh)).sum();
        let pv = tm.verts[v as usize];
        let d0 = geom::sub(tm.verts[tm.to(sector[0]) as usize], pv);
        let a0 = d0[1].atan2(d0[0]) + 0.5 * alpha;
        let dir = [a0.cos(), a0.sin()];
        let perp = |x: P2| -> f64 {
            let r = geom::sub(x, pv);
            let s = geom::dot(r, dir);
            if s <= 0.0 {
                geom::norm(r)
            } else {
                geom::cross(dir, r).abs()
            }
        };
        let sing: Vec<P2> = self
            .singularities(tm)
            .iter()
            .map(|&(s, _)| tm.verts[s as usize])
            .collect();
        let depth = self.boundary_depth(tm);
        let local_size = |x: u32| tm.size.get(x as usize).copied().unwrap_or(h);
        let mut choice: Option<(u32, bool)> = None;
        let mut radius = 10.0 * h;
        let mut par = Vec::new();
        for _ in 0..40 {
            let (dist, p) = self.dijkstra(tm, v, &first, radius);
            par = p;
            // valence-5 end within 3h
            let mut best5: Option<(f64, u32)> = None;
            let mut best4: Option<(f64, u32)> = None;
            // the best regular end with room for the valence-3 vertex it becomes
            let mut best4_deep: Option<(f64, u32)> = None;
            for x in 0..tm.n_verts() as u32 {
                let d = dist[x as usize];
                if !d.is_finite() || x == v || !self.interior_free(x) {
                    continue;
                }
                let val = self.count(tm, x);
                let px = tm.verts[x as usize];
                // geometric distance for the choice, the path cost only for reachability
                let d = geom::dist(px, pv);
                if val == 5 && d <= 3.0 * h && best5.is_none_or(|(bd, _)| d < bd) {
                    best5 = Some((d, x));
                }
                if val == 4 {
                    let near_bnd = self
                        .fans
                        .fan(tm, x)
                        .iter()
                        .any(|&hh| self.fans.boundary[tm.to(hh) as usize]);
                    let near_sing = sing.iter().any(|&s| geom::dist(s, px) < h);
                    let score = (d - 1.5 * h).abs()
                        + 2.0 * perp(px)
                        + if near_bnd { 0.5 * h } else { 0.0 }
                        + if near_sing { h } else { 0.0 };
                    if best4.is_none_or(|(bs, _)| score < bs) {
                        best4 = Some((score, x));
                    }
                    if depth[x as usize] >= END_DEPTH * local_size(x)
                        && best4_deep.is_none_or(|(bs, _)| score < bs)
                    {
                        best4_deep = Some((score, x));
                    }
                }
            }
            choice = best5
                .map(|(_, x)| (x, true))
                .or(best4_deep.map(|(_, x)| (x, false)));
            // a shallow end only when no end with room is within DEEP_SEARCH·h
            if choice.is_none() && radius >= DEEP_SEARCH * h {
                choice = best4.map(|(_, x)| (x, false));
            }
            if choice.is_some() || radius > 1e3 {
                break;
            }
            radius *= 2.0;
        }
        let Some((w, to5)) = choice else {
            return Err(Problem::new(
                ProblemKind::Internal,
                format!(
                    "no interior vertex reachable from the low-angle corner at {:?}",
                    tm.verts[v as usize]
                ),
            ));
        };
        let path = Self::path_to(tm, &par, v, w);
        tracing::debug!(
            corner = ?tm.verts[v as usize],
            end = ?tm.verts[w as usize],
            distance_h = geom::dist(tm.verts[w as usize], pv) / h,
            depth_h = depth[w as usize] / h,
            local_size_h = local_size(w) / h,
            to_valence5 = to5,
            "low-angle corner fix"
        );
        #[cfg(debug_assertions)]
        let (nv0, nw0) = (self.count(tm, v), self.count(tm, w));
        self.edit_path(tm, &path, 1);
        #[cfg(debug_assertions)]
        {
            debug_assert_eq!(self.count(tm, v), nv0 + 1);
            debug_assert_eq!(self.count(tm, w), nw0 - 1);
        }
        debug_assert!(
            self.poincare_hopf(tm),
            "Poincaré–Hopf broken by a corner fix"
        );
        Ok(CornerFix {
            vertex: v,
            end: w,
            to_valence5: to5,
            path,
        })
    }

    /// Tiny steps: a boundary edge shorter than STEP_MAX·h between a reflex and a convex corner whose turns nearly
    /// cancel (a notch, as seal_door_bulb's 0.034 mm steps at h = 0.39) gets the counts of a straight boundary: the
    /// reflex corner one quad fewer, the convex one one more (272° / 92° as 2 + 2 quads, corners of 136° and 46°,
    /// instead of 3 + 1), by a path edit between them around the step. Then the step lies on the boundary's isoline
    /// and the quads it needs cross the part locally, instead of a strip one step wide along the whole boundary
    /// beside it. Returns the number of edits.
    pub fn straighten_steps(&mut self, tm: &TriMesh) -> usize {
        use std::f64::consts::PI;
        let mut edits = 0;
        // consecutive corners along each loop, less than STEP_MAX·h apart along it (refinement splits the edge)
        let mut steps: Vec<(u32, u32, f64)> = Vec::new();
        for l in &tm.loops {
            let n = l.len();
            let Some(start) = (0..n).find(|&i| tm.corner[l[i] as usize]) else {
                continue;
            };
            let mut len = 0.0;
            let mut from = l[start];
            for k in 1..=n {
                let (p, q) = (l[(start + k - 1) % n], l[(start + k) % n]);
                len += geom::dist(tm.verts[p as usize], tm.verts[q as usize]);
                if tm.corner[q as usize] {
                    if len <= STEP_MAX * tm.h && from != q {
                        steps.push((from, q, len));
                    }
                    from = q;
                    len = 0.0;
                }
            }
        }
        for (a, b, len) in steps {
            let (sa, sb) = (self.sector_counts(tm, a), self.sector_counts(tm, b));
            if sa.len() != 1 || sb.len() != 1 {
                continue;
            }
            let angle = |s: &[u32]| -> f64 { s.iter().map(|&x| corner_angle(tm, x)).sum() };
            let (aa, ab) = (angle(&sa[0].0), angle(&sb[0].0));
            // lo: the reflex corner (loses a quad), hi: the convex one (gains it)
            let ((lo, alo, nlo), (hi, ahi, nhi, shi)) = if aa > PI && ab < PI {
                ((a, aa, sa[0].1), (b, ab, sb[0].1, &sb[0].0))
            } else if ab > PI && aa < PI {
                ((b, ab, sb[0].1), (a, aa, sa[0].1, &sa[0].0))
            } else {
                continue;
            };
            if (alo + ahi - 2.0 * PI).abs() > STEP_NET_TURN.to_radians()
                || nlo < 2
                || alo / f64::from(nlo - 1) > STEP_MAX_QUAD_ANGLE.to_radians()
                || ahi / f64::from(nhi + 1) < STEP_MIN_QUAD_ANGLE.to_radians()
            {
                continue;
            }
            let first: Vec<u32> = shi[1..].to_vec();
            if first.is_empty() {
                continue;
            }
            let (dist, par) = self.dijkstra(tm, hi, &first, 4.0 * tm.h + 4.0 * len);
            if !dist[lo as usize].is_finite() {
                continue;
            }
            let path = Self::path_to(tm, &par, hi, lo);
            self.edit_path(tm, &path, 1);
            debug_assert!(
                self.poincare_hopf(tm),
                "Poincaré–Hopf broken by a step edit"
            );
            edits += 1;
        }
        edits
    }

    /// Splits interior singularities with |4 − valence| ≥ 2 into unit ones by path edits to a regular vertex about
    /// h/2 away. Returns the number of edits.
    pub fn split_high_index(&mut self, tm: &TriMesh) -> Result<usize> {
        let mut edits = 0;
        for _ in 0..64 {
            let Some((s, d)) = self
                .singularities(tm)
                .into_iter()
                .find(|&(_, d)| (4 - d).abs() >= 2)
            else {
                break;
            };
            let fan = self.fans.fan(tm, s);
            let (dist, par) = self.dijkstra(tm, s, &fan, 3.0 * tm.h);
            let w = (0..tm.n_verts() as u32)
                .filter(|&x| {
                    x != s
                        && dist[x as usize].is_finite()
                        && self.interior_free(x)
                        && self.count(tm, x) == 4
                })
                .min_by(|&a, &b| {
                    let (da, db) = (
                        (dist[a as usize] - 0.5 * tm.h).abs(),
                        (dist[b as usize] - 0.5 * tm.h).abs(),
                    );
                    da.partial_cmp(&db).unwrap_or(Ordering::Equal)
                })
                .ok_or_else(|| {
                    Problem::new(
                        ProblemKind::Internal,
                        format!("cannot split the valence-{d} vertex {s}"),
                    )
                })?;
            let path = Self::path_to(tm, &par, s, w);
            // valence below 4 (Σp ≥ 2) needs +1 on s (n_s rises); above 4 needs −1
            self.edit_path(tm, &path, if d < 4 { 1 } else { -1 });
            debug_assert!(self.poincare_hopf(tm));
            edits += 1;
        }
        Ok(edits)
    }

    /// A dipole: a short path (1–3 edges) between two regular interior vertices near the given triangles, chosen
    /// by the RNG with a random sign. Returns (the new valence-5 vertex, the new valence-3 vertex).
    pub fn insert_dipole(
        &mut self,
        tm: &TriMesh,
        near: &[usize],
        rng: &mut ChaCha8Rng,
    ) -> Option<(u32, u32)> {
        let ok = |t: &Topology, x: u32| -> bool {
            t.interior_free(x)
                && t.count(tm, x) == 4
                && t.fans.fan(tm, x).iter().all(|&h| {
                    let y = tm.to(h);
                    t.fans.boundary[y as usize]
                        || t.fans.n_constrained[y as usize] > 0
                        || t.count(tm, y) == 4
                })
        };
        let mut cands: Vec<u32> = Vec::new();
        for &t in near {
            for &x in &tm.tris[t] {
                if !cands.contains(&x) && ok(self, x) {
                    cands.push(x);
                }
            }
        }
        if cands.is_empty() {
            // widen: vertices within about h of the region
            let centre = near.first().map(|&t| tm.centroid(t))?;
            cands = (0..tm.n_verts() as u32)
                .filter(|&x| geom::dist(tm.verts[x as usize], centre) < 2.0 * tm.h && ok(self, x))
                .collect();
        }
        for _attempt in 0..32 {
            if cands.is_empty() {
                return None;
            }
            let a = cands[rng.random_range(0..cands.len())];
            let len = rng.random_range(1..=3usize);
            let mut path = Vec::new();
            let mut x = a;
            let mut seen = vec![a];
            for _ in 0..len {
                let nexts: Vec<u32> = self
                    .fans
                    .fan(tm, x)
                    .into_iter()
                    .filter(|&h| {
                        !tm.constrained[h as usize]
                            && !seen.contains(&tm.to(h))
                            && self.pass_through(tm, tm.to(h))
                    })
                    .collect();
                if nexts.is_empty() {
                    break;
                }
                let h = nexts[rng.random_range(0..nexts.len())];
                path.push(h);
                x = tm.to(h);
                seen.push(x);
            }
            if path.is_empty() || !ok(self, x) {
                continue;
            }
            let sign = if rng.random_range(0..2u32) == 0 {
                1
            } else {
                -1
            };
            self.edit_path(tm, &path, sign);
            debug_assert!(self.poincare_hopf(tm), "Poincaré–Hopf broken by a dipole");
            return Some(if sign > 0 { (a, x) } else { (x, a) });
        }
        None
    }

    /// Re-smooths θ with p fixed: minimises Σ_edges w_e (θ_t' − θ_t + p_h π/2)² with held triangles fixed.
    pub fn resmooth(&mut self, tm: &TriMesh, budget: &Budget) -> Result<()> {
        budget.check(crate::budget::Stage::Topology)?;
        let Some(mut sys) = ThetaSystem::new(tm, &self.held)? else {
            return Ok(());
        };
        let mut rhs = sys.rhs(&self.held, &self.theta, Some(&self.p));
        sys.solver.solve(&mut rhs)?;
        for (i, &t) in sys.free.iter().enumerate() {
            self.theta[t] = rhs[i];
        }
        Ok(())
    }

    /// Multi-geometry (docs/design.md §8): the rotation δ_k of every triangle's cross at each step k, the same linear
    /// re-smoothing as `resmooth` with p fixed and the held triangles at `held_delta[k]` (their edge's rotation
    /// from the initial geometry to step k; other entries are ignored). The equations are linear and p enters
    /// their right-hand side only, so the step-k field on the shared topology is θ_k = θ + δ_k for any p, and δ_k
    /// is the harmonic extension of the held rotations (one factorisation for all steps; the dual-edge weights
    /// are the initial geometry's).
    pub fn step_rotations(
        &self,
        tm: &TriMesh,
        held_delta: &[Vec<f64>],
        budget: &Budget,
    ) -> Result<Vec<Vec<f64>>> {
        budget.check(crate::budget::Stage::Topology)?;
        let nt = tm.n_tris();
        let mut out: Vec<Vec<f64>> = held_delta
            .iter()
            .map(|d| {
                (0..nt)
                    .map(|t| {
                        if self.held[t] {
                            d.get(t).copied().unwrap_or(0.0)
                        } else {
                            0.0
                        }
                    })
                    .collect()
            })
            .collect();
        let Some(mut sys) = ThetaSystem::new(tm, &self.held)? else {
            return Ok(out);
        };
        // every step's right-hand side, one solve over all of them
        let nf = sys.free.len();
        let mut rhs = Vec::with_capacity(nf * out.len());
        for d in &out {
            rhs.extend(sys.rhs(&self.held, d, None));
        }
        budget.check(crate::budget::Stage::Topology)?;
        sys.solver.solve_many(&mut rhs, out.len())?;
        for (k, d) in out.iter_mut().enumerate() {
            for (i, &t) in sys.free.iter().enumerate() {
                d[t] = rhs[k * nf + i];
            }
        }
        Ok(out)
    }
}

/// The factored system of the θ re-smoothing (free triangles, dual edges with their weights).
struct ThetaSystem {
    free: Vec<usize>,
    idx: Vec<usize>,
    /// (halfedge, t, u, w) per dual edge with at least one free side
    edges: Vec<(u32, usize, usize, f64)>,
    solver: SpdSolver,
    /// Per halfedge, the rotation the size connection expects (`cross::size_connection`), with requested sizes.
    omega: Option<Vec<f64>>,
}

impl ThetaSystem {
    /// None when every triangle is held.
    fn new(tm: &TriMesh, held: &[bool]) -> Result<Option<ThetaSystem>> {
        let nt = tm.n_tris();
        let mut idx = vec![usize::MAX; nt];
        let free: Vec<usize> = (0..nt).filter(|&t| !held[t]).collect();
        for (i, &t) in free.iter().enumerate() {
            idx[t] = i;
        }
        if free.is_empty() {
            return Ok(None);
        }
        let cen: Vec<P2> = (0..nt).map(|t| tm.centroid(t)).collect();
        let mut pattern: Vec<(usize, usize)> = (0..free.len()).map(|i| (i, i)).collect();
        let mut vals = vec![0.0; free.len()];
        let mut edges = Vec::new();
        for (h, t, u, w) in tm.dual_edges(&cen) {
            if held[t] && held[u] {
                continue;
            }
            if !held[t] {
                vals[idx[t]] += w;
            }
            if !held[u] {
                vals[idx[u]] += w;
            }
            if !held[t] && !held[u] {
                pattern.push((idx[t].max(idx[u]), idx[t].min(idx[u])));
                vals.push(-w);
            }
            edges.push((h, t, u, w));
        }
        let mut solver = SpdSolver::new(free.len(), &pattern)?;
        solver.factor(&vals)?;
        Ok(Some(ThetaSystem {
            free,
            idx,
            edges,
            solver,
            omega: crate::quadcover::field::cross::size_connection(tm),
        }))
    }

    /// Right-hand side with the held triangles at `theta` and the period jumps `p` (None: all 0, and no size
    /// connection: the step rotations are differences of fields that both follow it).
    fn rhs(&self, held: &[bool], theta: &[f64], p: Option<&[i32]>) -> Vec<f64> {
        let idx = &self.idx;
        let mut rhs = vec![0.0; self.free.len()];
        for &(h, t, u, w) in &self.edges {
            let mut q = p.map_or(0.0, |p| p[h as usize] as f64 * FRAC_PI_2);
            if let (Some(om), Some(_)) = (&self.omega, p) {
                // θ_u − θ_t + p π/2 ≈ ω
                q -= om[h as usize];
            }
            // stationarity in θ_t: w(θ_t − θ_u) = w q; in θ_u: w(θ_u − θ_t) = −w q
            if !held[t] {
                rhs[idx[t]] += w * q;
                if held[u] {
                    rhs[idx[t]] += w * theta[u];
                }
            }
            if !held[u] {
                rhs[idx[u]] -= w * q;
                if held[t] {
                    rhs[idx[u]] += w * theta[t];
                }
            }
        }
        rhs
    }
}

/// A low-angle corner fix ends on a regular vertex at least this many local sizes (`TriMesh::size`) from the
/// boundary when one is reachable: the valence-3 vertex it becomes needs room for its quads, which a thin part (a
/// seal lip near its tip) does not have at the size h, so the path runs along the thin part to where it has. The
/// size field shrinks the quads of a thin part to its thickness, so a lip thinner than h everywhere still has room
/// at its own size; measured in h, its fix took a shallow end next to the tip and kept a flip there (corpus seeds
/// 0–999: on the boundary 961 → 968, sharp-tip flips 16 → 12).
const END_DEPTH: f64 = 0.5;
/// How far (path length, in h) a corner fix looks for an end with room before it takes a shallow one.
const DEEP_SEARCH: f64 = 40.0;

/// Seeded RNG of the random topology choices.
pub fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

#[derive(PartialEq, Clone, Copy)]
struct OrdF(f64);
impl Eq for OrdF {}
impl PartialOrd for OrdF {
    fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for OrdF {
    fn cmp(&self, o: &Self) -> std::cmp::Ordering {
        self.0.total_cmp(&o.0)
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::input::domain::validate_polygon;
    use crate::quadcover::field::cross::{cross_field, held_direction};
    use crate::quadcover::field::prep::prepare;
    use std::path::PathBuf;

    pub fn mesh(outer: &[[f64; 2]], holes: &[Vec<[f64; 2]>], h_user: f64) -> TriMesh {
        let d = validate_polygon(outer, holes, &[], 30.0).expect("valid");
        let h = h_user / d.transform.scale;
        prepare(
            crate::input::triangulate::triangulate_uniform(&d, h / 3.0, h, &Budget::unlimited())
                .expect("tri"),
        )
    }

    pub fn shapes_dir() -> PathBuf {
        PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/shapes"))
    }

    /// Loads a shared shape and triangulates it at h/3 (prepared).
    pub fn shape(name: &str) -> TriMesh {
        prepare(
            crate::bench::seamless::load_shape(&shapes_dir().join(format!("{name}.json")))
                .expect("shape")
                .1,
        )
    }

    fn field_from(tm: &TriMesh, f: impl Fn(P2) -> f64) -> CrossField {
        let mut theta = Vec::new();
        let mut held = Vec::new();
        for t in 0..tm.n_tris() {
            match held_direction(tm, t) {
                Some(phi) => {
                    theta.push((4.0 * phi).sin().atan2((4.0 * phi).cos()) / 4.0);
                    held.push(true);
                }
                None => {
                    let th = f(tm.centroid(t));
                    theta.push((4.0 * th).sin().atan2((4.0 * th).cos()) / 4.0);
                    held.push(false);
                }
            }
        }
        CrossField { theta, held }
    }

    fn nearest_vertex(tm: &TriMesh, p: P2) -> u32 {
        (0..tm.n_verts() as u32)
            .min_by(|&a, &b| {
                geom::dist(tm.verts[a as usize], p)
                    .partial_cmp(&geom::dist(tm.verts[b as usize], p))
                    .unwrap_or(Ordering::Equal)
            })
            .expect("vertices")
    }

    #[test]
    fn quarter_winding_gives_valence_3_and_5() {
        let tm = mesh(&[[-1., -1.], [1., -1.], [1., 1.], [-1., 1.]], &[], 0.6);
        let c = nearest_vertex(&tm, [0.05, 0.03]);
        let pc = tm.verts[c as usize];
        for (s, want) in [(0.25, 3), (-0.25, 5)] {
            let cf = field_from(&tm, |x| s * (x[1] - pc[1]).atan2(x[0] - pc[0]));
            let topo = Topology::new(&tm, &cf);
            assert_eq!(topo.count(&tm, c), want, "winding {s}");
        }
    }

    #[test]
    fn square_corners_have_one_quad() {
        let tm = mesh(&[[0., 0.], [10., 0.], [10., 10.], [0., 10.]], &[], 1.0);
        let cf = cross_field(&tm, &Budget::unlimited()).expect("field");
        let topo = Topology::new(&tm, &cf);
        assert!(topo.poincare_hopf(&tm));
        assert!(topo.max_count_residual(&tm) < 1e-9);
        for &c in &tm.corners {
            assert_eq!(topo.count(&tm, c), 1);
        }
        assert!(topo.singularities(&tm).is_empty());
        for v in 0..tm.n_verts() as u32 {
            if topo.fans.boundary[v as usize] && !tm.corner[v as usize] {
                assert_eq!(topo.count(&tm, v), 2);
            }
        }
    }

    #[test]
    fn a_tiny_step_gets_the_counts_of_a_straight_boundary() {
        // a 0.05 step in the top edge at h = 0.5: reflex (270°) and convex (90°) corners 0.1 h apart
        let outer = [
            [0., 0.],
            [4., 0.],
            [4., 1.],
            [2., 1.],
            [2., 1.05],
            [0., 1.05],
        ];
        let tm = mesh(&outer, &[], 0.5);
        let cf = cross_field(&tm, &Budget::unlimited()).expect("field");
        let mut topo = Topology::new(&tm, &cf);
        let d = validate_polygon(&outer, &[], &[], 30.0).expect("valid");
        let step: Vec<u32> = [[2., 1.], [2., 1.05]]
            .iter()
            .map(|&p| nearest_vertex(&tm, d.transform.to_internal(p)))
            .collect();
        assert!(step.iter().all(|&v| tm.corner[v as usize]));
        assert_eq!((topo.count(&tm, step[0]), topo.count(&tm, step[1])), (3, 1));
        assert_eq!(topo.straighten_steps(&tm), 1);
        assert_eq!((topo.count(&tm, step[0]), topo.count(&tm, step[1])), (2, 2));
        assert!(topo.poincare_hopf(&tm));
        // the other corners keep one quad; a step of h is left alone
        for &c in &tm.corners {
            if !step.contains(&c) {
                assert_eq!(topo.count(&tm, c), 1);
            }
        }
        let wide = mesh(
            &[[0., 0.], [4., 0.], [4., 1.], [2., 1.], [2., 1.5], [0., 1.5]],
            &[],
            0.5,
        );
        let cf = cross_field(&wide, &Budget::unlimited()).expect("field");
        assert_eq!(Topology::new(&wide, &cf).straighten_steps(&wide), 0);
    }

    #[test]
    fn annulus_circular_field_has_no_singularity_and_winds_four() {
        let n = 48;
        let circle = |r: f64, rev: bool| -> Vec<[f64; 2]> {
            let mut c: Vec<[f64; 2]> = (0..n)
                .map(|i| {
                    let a = 2.0 * std::f64::consts::PI * i as f64 / n as f64;
                    [r * a.cos(), r * a.sin()]
                })
                .collect();
            if rev {
                c.reverse();
            }
            c
        };
        let tm = mesh(&circle(1.0, false), &[circle(0.4, true)], 0.15);
        let cf = field_from(&tm, |x| x[1].atan2(x[0]));
        let topo = Topology::new(&tm, &cf);
        assert_eq!(topo.chi, 0);
        assert!(topo.singularities(&tm).is_empty());
        assert!(topo.poincare_hopf(&tm));
        let hole = &tm.loops[1];
        let s: i32 = hole
            .iter()
            .map(|&v| {
                let f = topo.fans.fan(&tm, v);
                f[..f.len() - 1]
                    .iter()
                    .map(|&h| topo.p[TriMesh::prev(h) as usize])
                    .sum::<i32>()
            })
            .sum();
        assert_eq!(s.abs(), 4, "Σp around the hole");
    }

    #[test]
    fn edit_sign_on_a_small_fan() {
        // +1 on a→b raises n_a by one and lowers n_b by one
        let tm = mesh(&[[0., 0.], [10., 0.], [10., 10.], [0., 10.]], &[], 2.0);
        let cf = cross_field(&tm, &Budget::unlimited()).expect("field");
        let mut topo = Topology::new(&tm, &cf);
        // a boundary vertex a (not a corner) and an interior neighbour b
        let (a, h) = (0..tm.opp.len() as u32)
            .filter(|&h| !tm.constrained[h as usize])
            .map(|h| (tm.from(h), h))
            .find(|&(a, h)| {
                topo.fans.boundary[a as usize]
                    && !tm.corner[a as usize]
                    && !topo.fans.boundary[tm.to(h) as usize]
            })
            .expect("edge");
        let b = tm.to(h);
        let (na, nb) = (topo.count(&tm, a), topo.count(&tm, b));
        assert_eq!((na, nb), (2, 4));
        topo.edit_path(&tm, &[h], 1);
        assert_eq!(topo.count(&tm, a), na + 1);
        assert_eq!(topo.count(&tm, b), nb - 1);
        assert!(topo.poincare_hopf(&tm));
        // two interior vertices along a path: only the ends change
        let mut t2 = Topology::new(&tm, &cf);
        let (h1, h2) = (0..tm.opp.len() as u32)
            .filter(|&h| {
                !tm.constrained[h as usize]
                    && !t2.fans.boundary[tm.from(h) as usize]
                    && !t2.fans.boundary[tm.to(h) as usize]
            })
            .find_map(|h1| {
                let m = tm.to(h1);
                t2.fans
                    .fan(&tm, m)
                    .into_iter()
                    .find(|&h2| tm.to(h2) != tm.from(h1) && !t2.fans.boundary[tm.to(h2) as usize])
                    .map(|h2| (h1, h2))
            })
            .expect("path");
        let (x, m, y) = (tm.from(h1), tm.to(h1), tm.to(h2));
        t2.edit_path(&tm, &[h1, h2], 1);
        assert_eq!(
            (t2.count(&tm, x), t2.count(&tm, m), t2.count(&tm, y)),
            (5, 4, 3)
        );
        assert!(t2.poincare_hopf(&tm));
    }

    fn all_shapes() -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(shapes_dir())
            .expect("shapes dir")
            .filter_map(|e| e.ok())
            .map(|e| e.path())
            .filter(|p| p.extension().is_some_and(|x| x == "json"))
            .filter_map(|p| p.file_stem().map(|s| s.to_string_lossy().to_string()))
            .collect();
        v.sort();
        v
    }

    #[test]
    fn poincare_hopf_on_every_shape() {
        for name in all_shapes() {
            let tm = shape(&name);
            let cf = cross_field(&tm, &Budget::unlimited()).expect("field");
            let topo = Topology::new(&tm, &cf);
            assert!(
                topo.max_count_residual(&tm) < 1e-6,
                "{name}: residual {}",
                topo.max_count_residual(&tm)
            );
            assert!(topo.poincare_hopf(&tm), "{name}: Poincaré–Hopf");
        }
    }

    #[test]
    fn sharp_corners_are_fixed() {
        for name in [
            "dart_10deg",
            "star5_tip20",
            "star8_tip30",
            "sawtooth_20deg",
            "sliver_wedge",
            "airfoil_naca0012",
        ] {
            let tm = shape(name);
            let cf = cross_field(&tm, &Budget::unlimited()).expect("field");
            let mut topo = Topology::new(&tm, &cf);
            let low0 = tm
                .corners
                .iter()
                .filter(|&&c| topo.count(&tm, c) <= 0)
                .count();
            let fixes = topo
                .fix_low_corners(&tm, &Budget::unlimited())
                .expect("fix");
            assert!(
                low0 > 0 && fixes.len() >= low0,
                "{name}: {low0} low corners, {} fixes",
                fixes.len()
            );
            assert!(topo.poincare_hopf(&tm), "{name}");
            topo.resmooth(&tm, &Budget::unlimited()).expect("resmooth");
            assert!(topo.poincare_hopf(&tm), "{name} after re-smoothing");
            for &c in &tm.corners {
                assert!(
                    topo.count(&tm, c) >= 1,
                    "{name}: corner {c} has n = {}",
                    topo.count(&tm, c)
                );
            }
            for v in 0..tm.n_verts() as u32 {
                if topo.fans.boundary[v as usize] {
                    assert!(topo.count(&tm, v) >= 1, "{name}: boundary vertex {v}");
                }
            }
        }
    }

    #[test]
    fn fix_prefers_a_near_valence5() {
        // a 20° wedge with a valence-5 vertex placed (by an edit) about 1.5h inside along the bisector
        let tm = mesh(&[[0., 0.], [40., -7.0], [40., 7.0]], &[], 2.0);
        let cf = cross_field(&tm, &Budget::unlimited()).expect("field");
        let mut topo = Topology::new(&tm, &cf);
        let tip = tm.corners[0];
        assert_eq!(topo.count(&tm, tip), 0);
        // make a 5/3 pair: the 5 near the tip, the 3 far away
        let target = nearest_vertex(&tm, geom::add(tm.verts[tip as usize], [1.5 * tm.h, 0.0]));
        let far = nearest_vertex(&tm, geom::add(tm.verts[tip as usize], [7.0 * tm.h, 0.0]));
        let fan = topo.fans.fan(&tm, target);
        let (_, par) = topo.dijkstra(&tm, target, &fan, f64::INFINITY);
        let path = Topology::path_to(&tm, &par, target, far);
        topo.edit_path(&tm, &path, 1);
        assert_eq!(topo.count(&tm, target), 5);
        let fixes = topo
            .fix_low_corners(&tm, &Budget::unlimited())
            .expect("fix");
        let f = fixes.iter().find(|f| f.vertex == tip).expect("tip fixed");
        assert!(f.to_valence5 && f.end == target);
        assert_eq!(topo.count(&tm, target), 4);
        assert_eq!(topo.count(&tm, tip), 1);
    }
}
