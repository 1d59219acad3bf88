//! Order 2: the validated quad mesh (user coordinates) → 8-node serendipity quads.
//!
//! One mid-side node per unique quad edge, appended after the corner vertices (so corner indices, the quality
//! figures and the boundary chains stay those of the 4-node mesh). An interior edge's node is its chord midpoint.
//! A boundary or feature edge's node goes onto the input boundary: both end vertices are located on the chain's
//! input polyline by arc length (the search starts where the previous vertex was found, so a chain costs about
//! its length). An edge whose ends are further apart along the polyline than `MAX_ARC_OVER_CHORD` times their
//! distance does not follow it there and keeps the chord midpoint. Otherwise:
//! - DXF input (`BoundaryCurves`: per loop the exact curves its polyline was flattened from, with the curve
//!   parameter at each polyline vertex; adjacent arcs of one circle walked in one sense are one piece, so the two
//!   half-circle bulges of a bore are one circle): the piece is the one holding the edge's polyline midpoint
//!   (halfway between the ends in arc length). When both ends lie on it, each end's parameter is interpolated
//!   along its chord and projected onto the curve (a circle's angle, an ellipse's angle in its axes' frame; a
//!   spline keeps the interpolated one), and the node is the curve point at the mean of the two (for an arc, the
//!   angular midpoint on the radius). A full circle, ellipse or closed spline spanning its loop is periodic across
//!   the loop's first vertex. When an end lies elsewhere (the edge spans a join of two entities that is not a mesh
//!   corner: a fillet meeting its line tangentially, two curves meeting at a shallow turn), the node is the point
//!   of that piece's curve nearest the polyline midpoint, inside the piece's parameter range. Either way the node
//!   is on a source curve.
//! - Else (polygon and mesh input, a DXF edge whose polyline midpoint lies on a LINE or a zero-bulge segment) the
//!   node is the polyline point halfway between the ends in arc length (on the chord when both ends lie on one
//!   input segment; on the line itself for DXF).
//!
//! Invariant (checked): every 8-node quad's Jacobian determinant is > 0 at its 2×2 and 3×3 Gauss points. A quad
//! that fails gets its curved mid-side nodes put back on the chord; with straight edges the map is the bilinear
//! one, whose determinant is positive wherever it is at the four corners (the validated mesh's corners have a
//! positive scaled Jacobian), so the check then holds.
//!
//! Steps: a mid-side node at step k is the midpoint of its edge's end nodes at step k plus its initial offset from
//! the chord midpoint rotated and scaled as the edge is (the complex ratio of the edge vectors); exact when the
//! boundary moves rigidly or scales uniformly per edge, the plain midpoint for interior edges.

use super::job::Meshed;
use crate::input::curves::{BoundaryCurves, LoopCurves};
use crate::request::diagnostics::SecondOrderDiagnostics;
use crate::request::Pt;
use std::collections::HashMap;

/// An edge whose ends lie further apart along the input polyline than this multiple of their distance does not
/// follow the polyline (a vertex was located on another part of it): its node stays on the chord.
const MAX_ARC_OVER_CHORD: f64 = 3.0;
/// A vertex within this fraction of h of an input segment is located on it (the search stops there).
pub(super) const ON_POLYLINE_REL: f64 = 1e-6;
/// Offsets below this fraction of the edge length count as straight.
const STRAIGHT_REL: f64 = 1e-12;

/// The Gauss points of 2×2 and 3×3 integration on [-1, 1]² (CPE8R and CPE8 integrate there).
fn gauss_points() -> Vec<[f64; 2]> {
    let g2 = 1.0 / 3f64.sqrt();
    let g3 = 0.6f64.sqrt();
    let mut pts = Vec::with_capacity(13);
    for a in [-g2, g2] {
        for b in [-g2, g2] {
            pts.push([a, b]);
        }
    }
    for a in [-g3, 0.0, g3] {
        for b in [-g3, 0.0, g3] {
            pts.push([a, b]);
        }
    }
    pts
}

/// Jacobian determinant of the 8-node serendipity map at (ξ, η); nodes: corners (-1,-1) (1,-1) (1,1) (-1,1),
/// then the mids of edges 0-1, 1-2, 2-3, 3-0.
pub fn det_j(p: &[Pt; 8], xi: f64, eta: f64) -> f64 {
    const C: [[f64; 2]; 4] = [[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]];
    let mut d = [[0.0f64; 2]; 2]; // d[0] = ∂x/∂ξ (x, y), d[1] = ∂x/∂η
    let mut add = |i: usize, dxi: f64, deta: f64| {
        for c in 0..2 {
            d[0][c] += dxi * p[i][c];
            d[1][c] += deta * p[i][c];
        }
    };
    for (i, [a, b]) in C.into_iter().enumerate() {
        add(
            i,
            0.25 * a * (1.0 + eta * b) * (2.0 * xi * a + eta * b),
            0.25 * b * (1.0 + xi * a) * (xi * a + 2.0 * eta * b),
        );
    }
    // mids of edges 0-1 (η = -1), 1-2 (ξ = 1), 2-3 (η = 1), 3-0 (ξ = -1)
    for (i, b) in [(4, -1.0), (6, 1.0)] {
        add(i, -xi * (1.0 + eta * b), 0.5 * (1.0 - xi * xi) * b);
    }
    for (i, a) in [(5, 1.0), (7, -1.0)] {
        add(i, 0.5 * a * (1.0 - eta * eta), -eta * (1.0 + xi * a));
    }
    d[0][0] * d[1][1] - d[0][1] * d[1][0]
}

/// The smallest det J over the Gauss points, relative to the corner quad's area / 4 (1 for a parallelogram).
fn min_rel_det(p: &[Pt; 8]) -> f64 {
    let area = 0.5
        * (0..4)
            .map(|i| p[i][0] * p[(i + 1) % 4][1] - p[(i + 1) % 4][0] * p[i][1])
            .sum::<f64>();
    let min = gauss_points()
        .iter()
        .map(|g| det_j(p, g[0], g[1]))
        .fold(f64::INFINITY, f64::min);
    if area > 0.0 {
        min / (0.25 * area)
    } else {
        min
    }
}

/// An input polyline with its cumulative arc lengths (also the groups' locator, `groups`).
pub(super) struct Polyline<'a> {
    pts: &'a [Pt],
    closed: bool,
    cum: Vec<f64>,
}

impl<'a> Polyline<'a> {
    pub(super) fn new(pts: &'a [Pt], closed: bool) -> Self {
        let n = pts.len();
        let segs = if closed { n } else { n.saturating_sub(1) };
        let mut cum = vec![0.0];
        for i in 0..segs {
            let (a, b) = (pts[i], pts[(i + 1) % n]);
            cum.push(cum[i] + (b[0] - a[0]).hypot(b[1] - a[1]));
        }
        Polyline { pts, closed, cum }
    }
    fn segments(&self) -> usize {
        self.cum.len() - 1
    }
    pub(super) fn length(&self) -> f64 {
        self.cum.last().copied().unwrap_or(0.0)
    }
    /// Distance from p to segment i and the arc length of the nearest point.
    fn project_on(&self, i: usize, p: Pt) -> (f64, f64) {
        let n = self.pts.len();
        let (a, b) = (self.pts[i], self.pts[(i + 1) % n]);
        let ab = [b[0] - a[0], b[1] - a[1]];
        let l2 = ab[0] * ab[0] + ab[1] * ab[1];
        let t = if l2 > 0.0 {
            (((p[0] - a[0]) * ab[0] + (p[1] - a[1]) * ab[1]) / l2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let q = [a[0] + t * ab[0], a[1] + t * ab[1]];
        (
            (p[0] - q[0]).hypot(p[1] - q[1]),
            self.cum[i] + t * (self.cum[i + 1] - self.cum[i]),
        )
    }
    /// Arc length of p's nearest point, searching outwards from segment `hint`; stops at the first segment
    /// within `tol`. Returns (arc length, segment).
    pub(super) fn locate(&self, p: Pt, hint: usize, tol: f64) -> Option<(f64, usize)> {
        let m = self.segments();
        if m == 0 {
            return None;
        }
        let mut best: Option<(f64, f64, usize)> = None;
        for k in 0..m {
            // hint, hint + 1, hint - 1, hint + 2, ...
            let off = k.div_ceil(2);
            let i = if k % 2 == 1 {
                (hint + off) % m
            } else {
                (hint + m - off % m) % m
            };
            let (d, s) = self.project_on(i, p);
            if best.is_none_or(|b| d < b.0) {
                best = Some((d, s, i));
            }
            if d <= tol {
                break;
            }
        }
        best.map(|(_, s, i)| (s, i))
    }
    /// The arc length s wrapped into the polyline (closed) or clamped to it (open).
    fn wrap(&self, s: f64) -> f64 {
        let len = self.length();
        if self.closed && len > 0.0 {
            s.rem_euclid(len)
        } else {
            s.clamp(0.0, len)
        }
    }
    /// The segment holding arc length s (wrapped) and the fraction along it.
    pub(super) fn position(&self, s: f64) -> (usize, f64) {
        self.position_in(self.wrap(s), 0, self.segments())
    }
    /// The segment among `first..last` holding arc length s (not wrapped: s is clamped to those segments) and
    /// the fraction along it.
    fn position_in(&self, s: f64, first: usize, last: usize) -> (usize, f64) {
        let i = self
            .cum
            .partition_point(|&c| c <= s)
            .saturating_sub(1)
            .clamp(first, last.max(first + 1) - 1);
        let l = self.cum[i + 1] - self.cum[i];
        let t = if l > 0.0 {
            ((s - self.cum[i]) / l).clamp(0.0, 1.0)
        } else {
            0.0
        };
        (i, t)
    }
    /// The point at arc length s (wrapped for closed polylines).
    fn at(&self, s: f64) -> Pt {
        let (i, t) = self.position(s);
        let (a, b) = (self.pts[i], self.pts[(i + 1) % self.pts.len()]);
        [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])]
    }
}

/// The mid-side node on the exact source curve of a boundary edge (None: the edge's polyline midpoint lies on a
/// straight run, where the polyline's node is exact). `s0 <= s1` are the ends' unwrapped arc lengths along the
/// loop's polyline, `p0`, `p1` the ends themselves, `tol` the location tolerance. The piece is the one holding the
/// polyline midpoint (halfway between the ends in arc length). When both ends lie on it, each end's parameter is
/// interpolated along its chord and projected onto the curve (`CurvePiece::project`) and the node is the curve
/// point at the mean of the two parameters; a piece spanning the whole loop (a full circle) is periodic: an edge
/// across the loop's first vertex continues its parameter by the piece's span. When an end lies on another piece
/// or a straight run (the edge spans a join that is not a mesh corner), the node is the piece's curve point
/// nearest the polyline midpoint, inside the piece's parameter range (`CurvePiece::nearest`).
fn curve_mid(
    poly: &Polyline<'_>,
    lc: &LoopCurves,
    (s0, s1): (f64, f64),
    (p0, p1): (Pt, Pt),
    tol: f64,
) -> Option<Pt> {
    let len = poly.length();
    let mid = poly.wrap(0.5 * (s0 + s1));
    let piece = lc.piece_of_segment(poly.position(mid).0)?;
    let last = piece.first + piece.segments();
    let whole = piece.first == 0 && last == poly.segments();
    let (a, b) = (poly.cum[piece.first], *poly.cum.get(last)?);
    // the ends relative to the midpoint's turn of the loop
    let half = 0.5 * (s1 - s0);
    let (e0, e1) = (mid - half, mid + half);
    // the parameter at arc length s of the piece (s beyond the loop's ends: the next or previous turn)
    let param = |s: f64| {
        let turns = if whole && len > 0.0 {
            (s / len).floor()
        } else {
            0.0
        };
        let (g, f) = poly.position_in(s - turns * len, piece.first, last);
        turns * piece.span() + piece.param_on_segment(g - piece.first, f)
    };
    if !whole && (e0 < a - tol || e1 > b + tol) {
        return Some(piece.eval(piece.nearest(poly.at(mid), param(mid))));
    }
    let t0 = piece.project(p0, param(e0));
    let t1 = piece.project(p1, param(e1));
    Some(piece.eval(0.5 * (t0 + t1)))
}

/// The mid-side node positions of a chain's edges on its input polyline, or on its exact curves when given:
/// (edge ends, position).
fn chain_mids(
    verts: &[Pt],
    chain: &crate::io::NamedChain,
    curves: Option<&LoopCurves>,
    h: f64,
) -> Vec<((u32, u32), Pt)> {
    let poly = Polyline::new(&chain.input, chain.closed);
    // the curves of a closed chain whose polyline they were flattened into
    let curves = curves.filter(|c| chain.closed && c.points == chain.input.len());
    let tol = ON_POLYLINE_REL * h;
    let mut hint = 0;
    let mut located: Vec<Option<f64>> = Vec::with_capacity(chain.vertices.len());
    for &v in &chain.vertices {
        let r = verts
            .get(v as usize)
            .and_then(|&p| poly.locate(p, hint, tol));
        if let Some((_, i)) = r {
            hint = i;
        }
        located.push(r.map(|r| r.0));
    }
    let n = chain.vertices.len();
    let edges = if chain.closed && n >= 3 {
        n
    } else {
        n.saturating_sub(1)
    };
    let len = poly.length();
    let mut out = Vec::with_capacity(edges);
    for i in 0..edges {
        let j = (i + 1) % n;
        let (u, v) = (chain.vertices[i], chain.vertices[j]);
        let (Some(su), Some(sv), Some(&pu), Some(&pv)) = (
            located[i],
            located[j],
            verts.get(u as usize),
            verts.get(v as usize),
        ) else {
            continue;
        };
        let mut d = sv - su;
        if chain.closed && len > 0.0 {
            d = (d + 0.5 * len).rem_euclid(len) - 0.5 * len;
        }
        let chord = (pv[0] - pu[0]).hypot(pv[1] - pu[1]);
        if d.abs() > MAX_ARC_OVER_CHORD * chord {
            continue;
        }
        let ends = if d >= 0.0 {
            ((su, su + d), (pu, pv))
        } else {
            ((su + d, su), (pv, pu))
        };
        let on_curve = curves.and_then(|c| curve_mid(&poly, c, ends.0, ends.1, tol));
        out.push(((u, v), on_curve.unwrap_or_else(|| poly.at(su + 0.5 * d))));
    }
    out
}

/// Adds the mid-side nodes to a meshed answer (see the module header) and reports what it did.
pub fn elevate(m: &mut Meshed, curves: Option<&BoundaryCurves>) {
    let a = &mut m.answer;
    let nv = a.vertices.len();
    let mut index: HashMap<(u32, u32), u32> = HashMap::with_capacity(2 * a.quads.len());
    let mut ends: Vec<(u32, u32)> = Vec::new();
    let mut mid_nodes = Vec::with_capacity(a.quads.len());
    for q in &a.quads {
        let mut m4 = [0u32; 4];
        for (f, slot) in m4.iter_mut().enumerate() {
            let (u, v) = (q[f], q[(f + 1) % 4]);
            *slot = *index.entry((u.min(v), u.max(v))).or_insert_with(|| {
                ends.push((u, v));
                (nv + ends.len() - 1) as u32
            });
        }
        mid_nodes.push(m4);
    }
    let vert = |v: u32| a.vertices.get(v as usize).copied().unwrap_or([0.0, 0.0]);
    // offset of each mid node from its chord midpoint
    let mut offset: Vec<Pt> = vec![[0.0, 0.0]; ends.len()];
    let h = a.diagnostics.target_edge_length;
    for (ci, c) in m.chains.iter().enumerate() {
        // the chains start with the loops, outer then holes, as the curves do
        let lc = curves.and_then(|b| b.loops.get(ci));
        for ((u, v), p) in chain_mids(&a.vertices, c, lc, h) {
            let Some(&k) = index.get(&(u.min(v), u.max(v))) else {
                continue;
            };
            let (pu, pv) = (vert(u), vert(v));
            let o = [p[0] - 0.5 * (pu[0] + pv[0]), p[1] - 0.5 * (pu[1] + pv[1])];
            let chord = (pv[0] - pu[0]).hypot(pv[1] - pu[1]);
            if o[0].hypot(o[1]) > STRAIGHT_REL * chord {
                offset[k as usize - nv] = o;
            }
        }
    }
    let curved = offset.iter().filter(|o| o[0] != 0.0 || o[1] != 0.0).count();
    let position = |k: usize, offset: &[Pt]| {
        let (pu, pv) = (vert(ends[k].0), vert(ends[k].1));
        let o = offset[k];
        [0.5 * (pu[0] + pv[0]) + o[0], 0.5 * (pu[1] + pv[1]) + o[1]]
    };
    let element = |qi: usize, offset: &[Pt]| -> [Pt; 8] {
        let q = a.quads[qi];
        let mm = mid_nodes[qi];
        let mut p = [[0.0; 2]; 8];
        for f in 0..4 {
            p[f] = vert(q[f]);
            p[4 + f] = position(mm[f] as usize - nv, offset);
        }
        p
    };
    let mut straightened = 0;
    for qi in 0..a.quads.len() {
        if min_rel_det(&element(qi, &offset)) <= 0.0 {
            for &k in &mid_nodes[qi] {
                let o = &mut offset[k as usize - nv];
                if o[0] != 0.0 || o[1] != 0.0 {
                    *o = [0.0, 0.0];
                    straightened += 1;
                }
            }
        }
    }
    let min_rel = (0..a.quads.len())
        .map(|qi| min_rel_det(&element(qi, &offset)))
        .fold(f64::INFINITY, f64::min);
    let mids: Vec<Pt> = (0..ends.len()).map(|k| position(k, &offset)).collect();
    let steps: Vec<Vec<Pt>> = a
        .steps
        .iter()
        .map(|s| step_mids(s, &a.vertices, &ends, &offset))
        .collect();
    a.vertices.extend(mids);
    for (s, extra) in a.steps.iter_mut().zip(steps) {
        s.extend(extra);
    }
    a.mid_nodes = mid_nodes;
    a.diagnostics.second_order = Some(SecondOrderDiagnostics {
        mid_nodes: ends.len(),
        curved,
        straightened,
        min_gauss_jacobian_rel: if min_rel.is_finite() { min_rel } else { 1.0 },
    });
}

/// The mid-side nodes at one step: the step's edge midpoint plus the initial offset turned and scaled with the
/// edge.
fn step_mids(step: &[Pt], initial: &[Pt], ends: &[(u32, u32)], offset: &[Pt]) -> Vec<Pt> {
    let at = |pts: &[Pt], v: u32| pts.get(v as usize).copied().unwrap_or([0.0, 0.0]);
    ends.iter()
        .zip(offset)
        .map(|(&(u, v), o)| {
            let (su, sv) = (at(step, u), at(step, v));
            let mid = [0.5 * (su[0] + sv[0]), 0.5 * (su[1] + sv[1])];
            let (iu, iv) = (at(initial, u), at(initial, v));
            let e0 = [iv[0] - iu[0], iv[1] - iu[1]];
            let e1 = [sv[0] - su[0], sv[1] - su[1]];
            let l2 = e0[0] * e0[0] + e0[1] * e0[1];
            if l2 == 0.0 {
                return [mid[0] + o[0], mid[1] + o[1]];
            }
            // r = e1 / e0 as complex numbers; offset · r
            let r = [
                (e1[0] * e0[0] + e1[1] * e0[1]) / l2,
                (e1[1] * e0[0] - e1[0] * e0[1]) / l2,
            ];
            [
                mid[0] + o[0] * r[0] - o[1] * r[1],
                mid[1] + o[0] * r[1] + o[1] * r[0],
            ]
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::NamedChain;

    fn square8(mid_bottom: Pt) -> [Pt; 8] {
        [
            [0.0, 0.0],
            [2.0, 0.0],
            [2.0, 2.0],
            [0.0, 2.0],
            mid_bottom,
            [2.0, 1.0],
            [1.0, 2.0],
            [0.0, 1.0],
        ]
    }

    #[test]
    fn jacobian_of_straight_and_bent_quads() {
        for g in gauss_points() {
            assert!((det_j(&square8([1.0, 0.0]), g[0], g[1]) - 1.0).abs() < 1e-12);
        }
        assert!((min_rel_det(&square8([1.0, 0.0])) - 1.0).abs() < 1e-12);
        // a mid node pushed far inwards folds the element
        assert!(min_rel_det(&square8([1.0, 2.5])) <= 0.0);
        assert!((min_rel_det(&square8([1.0, 1.6])) - 0.2).abs() < 1e-12);
        assert!(min_rel_det(&square8([1.0, -0.3])) > 0.0);
    }

    #[test]
    fn polyline_search_and_arc_midpoint() {
        let pts = vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];
        let p = Polyline::new(&pts, true);
        assert_eq!(p.length(), 4.0);
        assert_eq!(p.locate([1.0, 0.5], 0, 1e-9).map(|r| r.0), Some(1.5));
        assert_eq!(p.at(3.5), [0.0, 0.5]);
        assert_eq!(p.at(-0.5), [0.0, 0.5]);
        // an edge cutting the corner (1, 0): its node goes onto the corner
        let chain = NamedChain {
            name: "outer".into(),
            closed: true,
            vertices: vec![0, 1, 2],
            input: pts.clone(),
        };
        let verts = vec![[0.5, 0.0], [1.0, 0.5], [0.0, 1.0]];
        let mids = chain_mids(&verts, &chain, None, 1.0);
        assert_eq!(mids[0], ((0, 1), [1.0, 0.0]));
        // the closing edge 2 -> 0 wraps around the start of the loop
        assert_eq!(mids[2], ((2, 0), [0.0, 0.25]));
    }

    /// One unit quad whose outer polyline bends below the bottom edge (kept) or far above it (folds the quad:
    /// straightened), with one step (a translation).
    fn unit_quad(bend: Pt) -> Meshed {
        let vertices = vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];
        let step = vertices.iter().map(|p| [p[0] + 2.0, p[1]]).collect();
        let mut answer = crate::io::testutil::answer(
            "q",
            vertices,
            vec![[0, 1, 2, 3]],
            vec![vec![0, 1, 2, 3]],
            vec![step],
        );
        answer.diagnostics.target_edge_length = 1.0;
        Meshed {
            answer,
            overlays: None,
            chains: vec![NamedChain {
                name: "outer".into(),
                closed: true,
                vertices: vec![0, 1, 2, 3],
                input: vec![[0.0, 0.0], bend, [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]],
            }],
            corners: vec![0, 1, 2, 3],
            scaled_jacobian: vec![1.0],
            irregular: vec![],
            element: Default::default(),
        }
    }

    #[test]
    fn boundary_mids_follow_the_polyline_unless_the_quad_folds() {
        let mut m = unit_quad([0.5, -0.2]);
        elevate(&mut m, None);
        let a = &m.answer;
        assert_eq!(a.mid_nodes, vec![[4, 5, 6, 7]]);
        assert_eq!(a.vertices.len(), 8);
        assert_eq!(a.vertices[4], [0.5, -0.2]);
        assert_eq!(a.vertices[5], [1.0, 0.5]);
        assert_eq!(a.steps[0][4], [2.5, -0.2]);
        let d = a.diagnostics.second_order.clone().unwrap();
        assert_eq!((d.mid_nodes, d.curved, d.straightened), (4, 1, 0));
        assert!(d.min_gauss_jacobian_rel > 0.0);
        assert_eq!(a.quads8(), Some(vec![[0, 1, 2, 3, 4, 5, 6, 7]]));

        let mut m = unit_quad([0.5, 1.25]);
        elevate(&mut m, None);
        let d = m.answer.diagnostics.second_order.clone().unwrap();
        assert_eq!((d.curved, d.straightened), (1, 1));
        assert_eq!(m.answer.vertices[4], [0.5, 0.0]);
        assert!((d.min_gauss_jacobian_rel - 1.0).abs() < 1e-12);
    }

    /// A unit circle flattened into 8 chords (one full-turn piece), meshed by one quad on its vertices at 0°, 45°,
    /// 180° and 270°: every mid-side node goes onto the circle at its edge's angular midpoint, the edge from 270°
    /// to 0° across the loop's first vertex too; without the curves the 0°–45° node is the chord's midpoint.
    #[test]
    fn boundary_mids_go_onto_the_source_circle() {
        use crate::input::curves::CurvePiece;
        use crate::input::dxf::curve::Shape;
        use std::f64::consts::{FRAC_PI_4, PI, TAU};
        let at = |a: f64| [a.cos(), a.sin()];
        let input: Vec<Pt> = (0..8).map(|k| at(k as f64 * FRAC_PI_4)).collect();
        let corners = [0, 1, 4, 6];
        let vertices: Vec<Pt> = corners.iter().map(|&k| input[k]).collect();
        let mut answer = crate::io::testutil::answer(
            "disc",
            vertices,
            vec![[0, 1, 2, 3]],
            vec![vec![0, 1, 2, 3]],
            vec![],
        );
        answer.diagnostics.target_edge_length = 1.0;
        let mesh = Meshed {
            answer,
            overlays: None,
            chains: vec![NamedChain {
                name: "outer".into(),
                closed: true,
                vertices: vec![0, 1, 2, 3],
                input,
            }],
            corners: vec![],
            scaled_jacobian: vec![1.0],
            irregular: vec![],
            element: Default::default(),
        };
        let curves = BoundaryCurves {
            loops: vec![LoopCurves {
                points: 8,
                pieces: vec![CurvePiece {
                    first: 0,
                    params: (0..=8).map(|k| k as f64 * FRAC_PI_4).collect(),
                    shape: Shape::Arc {
                        c: [0.0, 0.0],
                        r: 1.0,
                        a0: 0.0,
                        sweep: TAU,
                    },
                }],
            }],
        };
        let mut m = mesh.clone();
        elevate(&mut m, Some(&curves));
        let expect = [PI / 8.0, 0.5 * (FRAC_PI_4 + PI), 1.25 * PI, 1.75 * PI];
        for (f, a) in expect.into_iter().enumerate() {
            let p = m.answer.vertices[4 + f];
            assert!(
                (p[0] - a.cos()).abs() < 1e-12 && (p[1] - a.sin()).abs() < 1e-12,
                "{f}: {p:?}"
            );
        }
        let d = m.answer.diagnostics.second_order.clone().unwrap();
        assert_eq!((d.curved, d.straightened), (4, 0));
        // a loop of another vertex count is not the one the curves were flattened into: the polyline's node
        let mut other = curves.clone();
        other.loops[0].points = 9;
        let chord_mid = [0.5 * (1.0 + 0.5f64.sqrt()), 0.5 * 0.5f64.sqrt()];
        for c in [None, Some(&other)] {
            let mut m = mesh.clone();
            elevate(&mut m, c);
            let p = m.answer.vertices[4];
            assert!(
                (p[0] - chord_mid[0]).abs() < 1e-12 && (p[1] - chord_mid[1]).abs() < 1e-12,
                "{p:?}"
            );
        }
    }

    /// A fillet (a quarter of the unit circle about (1, 1), 4 chords) meeting its line tangentially at (1, 0): the
    /// node of an edge from the line onto the fillet, whose polyline midpoint lies on the fillet's first chord, is
    /// the fillet's point nearest that midpoint (on the circle); the edge's other nodes are on the fillet at the
    /// angular midpoint or on the lines.
    #[test]
    fn an_edge_across_a_tangent_join_has_its_node_on_the_curve() {
        use crate::input::curves::CurvePiece;
        use crate::input::dxf::curve::Shape;
        use std::f64::consts::{FRAC_PI_2, FRAC_PI_8, PI};
        let c = [1.0, 1.0];
        let at = |a: f64| [c[0] + a.cos(), c[1] + a.sin()];
        let params: Vec<f64> = (0..=4).map(|k| -FRAC_PI_2 + k as f64 * FRAC_PI_8).collect();
        let mut input: Vec<Pt> = vec![[0.5, 0.0]];
        input.extend(params.iter().map(|&a| at(a)));
        input.push([0.5, 1.0]);
        // corners: (0.5, 0), the fillet at -45°, its end (2, 1), and (0.5, 1)
        let vertices: Vec<Pt> = [0, 3, 5, 6].iter().map(|&k| input[k]).collect();
        let mut answer = crate::io::testutil::answer(
            "fillet",
            vertices.clone(),
            vec![[0, 1, 2, 3]],
            vec![vec![0, 1, 2, 3]],
            vec![],
        );
        answer.diagnostics.target_edge_length = 1.0;
        let mut m = Meshed {
            answer,
            overlays: None,
            chains: vec![NamedChain {
                name: "outer".into(),
                closed: true,
                vertices: vec![0, 1, 2, 3],
                input: input.clone(),
            }],
            corners: vec![0, 2, 3],
            scaled_jacobian: vec![1.0],
            irregular: vec![],
            element: Default::default(),
        };
        let curves = BoundaryCurves {
            loops: vec![LoopCurves {
                points: input.len(),
                pieces: vec![CurvePiece {
                    first: 1,
                    params,
                    shape: Shape::Arc {
                        c,
                        r: 1.0,
                        a0: -FRAC_PI_2,
                        sweep: FRAC_PI_2,
                    },
                }],
            }],
        };
        // the polyline midpoint of the edge (0.5, 0) -> fillet at -45°: 0.5 along the line, two chords on the arc
        let chord = 2.0 * (FRAC_PI_8 / 2.0).sin();
        let s = 0.5 * (0.5 + 2.0 * chord) - 0.5;
        let pm = geom_lerp(input[1], input[2], s / chord);
        let q = [pm[0] - c[0], pm[1] - c[1]];
        let l = q[0].hypot(q[1]);
        let expect = [c[0] + q[0] / l, c[1] + q[1] / l];
        elevate(&mut m, Some(&curves));
        let p = m.answer.vertices[4];
        assert!(
            (p[0] - expect[0]).abs() < 1e-12 && (p[1] - expect[1]).abs() < 1e-12,
            "{p:?} vs {expect:?}"
        );
        assert!(
            l < 1.0 - 1e-4,
            "the polyline midpoint {pm:?} is inside the circle"
        );
        // on the fillet: the angular midpoint of -45° and 0°; the lines: their midpoints
        let a = -PI / 8.0;
        let p = m.answer.vertices[5];
        assert!((p[0] - at(a)[0]).abs() < 1e-12 && (p[1] - at(a)[1]).abs() < 1e-12);
        assert_eq!(m.answer.vertices[6], [1.25, 1.0]);
        assert_eq!(m.answer.vertices[7], [0.5, 0.5]);
        let d = m.answer.diagnostics.second_order.clone().unwrap();
        assert_eq!((d.curved, d.straightened), (2, 0));
    }

    fn geom_lerp(a: Pt, b: Pt, t: f64) -> Pt {
        [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])]
    }

    #[test]
    fn step_offsets_turn_with_the_edge() {
        let initial = vec![[0.0, 0.0], [2.0, 0.0]];
        // the edge turned by 90° and doubled
        let step = vec![[0.0, 0.0], [0.0, 4.0]];
        let m = step_mids(&step, &initial, &[(0, 1)], &[[0.0, -0.5]]);
        assert_eq!(m, vec![[1.0, 2.0]]);
    }
}
