//! Boundary fitting of an extracted quad mesh, so that the quad boundary stays within 0.05 h of the polyline. The
//! extraction puts boundary quad vertices where the integer isolines meet the boundary, so a quad edge can cut across
//! a polyline vertex that turns (a chamfer vertex, a coarse fillet): (L/2)·sin(τ/2) away for an edge of length L
//! centred on a vertex turning by τ. Where a boundary quad edge leaves the polyline by more than `TOLERANCE`·h, one
//! of its ends (not a corner) slides along the boundary onto the polyline vertex that is farthest from it — a
//! triangulation vertex, so its (triangle, barycentric) origin stays exact and so do its positions at every step —
//! when that lowers the deviation of both edges at the moved vertex and keeps every quad around it at a scaled
//! Jacobian of at least `MIN_SJ` (or, where it was lower, no lower than before) at the initial geometry and at every
//! step.
//!
//! Quality slides (`slide_for_quality`, after the interior smoothing, which holds boundary vertices): a boundary
//! vertex of a poor quad moves along the polyline, between its loop neighbours, where the worst scaled Jacobian of
//! its quads rises at the initial geometry and every step and its two boundary edges stay within the deviation
//! they had (or `TOLERANCE`·h). The quads at a corner are the usual beneficiaries: the corner stays, its loop
//! neighbours move so that the corner's angle splits evenly between its quads.

use crate::mesh::geom::{self, P2};
use crate::mesh::locate::interpolate;
use crate::mesh::quadmesh::QuadMesh;
use crate::mesh::trimesh::TriMesh;
use crate::quality::{edge_ratio, quad_min_sj};
use std::collections::HashMap;

/// Deviation (in h) above which a boundary edge is refitted.
pub const TOLERANCE: f64 = 0.04;
/// Deviation (in h) past which a boundary edge's chord is split (`post::refine`): the 0.05 h a mesh on the boundary
/// keeps (`Policy::boundary_target`), less a margin for the sampled Hausdorff distance that measures it.
pub const MUST_FIT: f64 = 0.049;
/// Smallest scaled Jacobian a slide may leave in the quads around the moved vertex (or the one before, if lower):
/// a stricter bound refuses slides that a curved boundary needs, a looser one trades quad shape for boundary fit.
const MIN_SJ: f64 = 0.4;
const PASSES: usize = 3;
/// Quality slides: only vertices whose worst quad is below this scaled Jacobian try (a near-square boundary quad
/// gains nothing worth a move).
const SLIDE_BELOW: f64 = 0.9;
/// Quality slides: the fractions of the way to a loop neighbour tried (small first; at most a third, so the
/// vertices keep their order and spacing along the loop).
const SLIDE_FRACTIONS: [f64; 6] = [0.05, -0.05, 0.15, -0.15, 0.3, -0.3];
/// Quality slides: the least rise of the worst scaled Jacobian around the vertex that moves it.
const SLIDE_GAIN: f64 = 1e-3;
/// Quality slides: the worst edge ratio the quads around the vertex may reach (or their worst before, if higher):
/// a slide that opens the corner of a sharp tip's quad stretches it along the wedge.
const SLIDE_MAX_RATIO: f64 = 4.0;

/// Positions along one triangulation boundary loop: a quad vertex's parameter (loop index + fraction along the edge
/// to the next loop vertex) from its (triangle, barycentric) origin, and the loop vertices between two parameters.
pub(crate) struct LoopParam<'a> {
    pub tloop: &'a [u32],
    pub index: HashMap<u32, usize>,
}

impl<'a> LoopParam<'a> {
    pub fn new(tm: &'a TriMesh, li: usize) -> Self {
        let tloop = tm.loops.get(li).map(|l| l.as_slice()).unwrap_or(&[]);
        let index = tloop.iter().enumerate().map(|(i, &v)| (v, i)).collect();
        LoopParam { tloop, index }
    }
    /// The parameter of a point given by its origin, None when it is not on this loop.
    pub fn param(&self, tm: &TriMesh, origin: (u32, [f64; 3])) -> Option<f64> {
        let n = self.tloop.len();
        let tri = tm.tris[origin.0 as usize];
        let on: Vec<(usize, f64)> = (0..3)
            .filter(|&i| origin.1[i] > 1e-12)
            .filter_map(|i| self.index.get(&tri[i]).map(|&j| (j, origin.1[i])))
            .collect();
        match on.as_slice() {
            [(j, _)] => Some(*j as f64),
            [(i, bi), (j, bj)] => {
                if (i + 1) % n == *j {
                    Some(*i as f64 + bj / (bi + bj))
                } else if (j + 1) % n == *i {
                    Some(*j as f64 + bi / (bi + bj))
                } else {
                    None
                }
            }
            _ => None,
        }
    }
    /// The loop vertices strictly between parameters s0 and s1 (in loop order, wrapping around).
    pub fn between(&self, s0: f64, s1: f64) -> Vec<u32> {
        let n = self.tloop.len();
        let mut out = Vec::new();
        if n == 0 {
            return out;
        }
        let span = (s1 - s0).rem_euclid(n as f64);
        let mut j = (s0.floor() as usize + 1) % n;
        for _ in 0..n {
            let dj = (j as f64 - s0).rem_euclid(n as f64);
            if dj <= 0.0 || dj >= span {
                break;
            }
            out.push(self.tloop[j]);
            j = (j + 1) % n;
        }
        out
    }
}

/// Slides boundary quad vertices onto polyline vertices (see the module doc). `steps`: per step, per vertex of `tm`.
/// Returns the number of slides.
pub fn fit_boundary(q: &mut QuadMesh, tm: &TriMesh, steps: &[Vec<P2>]) -> usize {
    let mut fit = Fit::new(q, tm, steps);
    let mut slides = 0;
    for (li, qloop) in q.loops.clone().iter().enumerate() {
        let Some(tloop) = tm.loops.get(li) else {
            continue;
        };
        let n = tloop.len();
        let m = qloop.len();
        if n < 3 || m < 3 {
            continue;
        }
        let lf = LoopFit {
            lp: LoopParam::new(tm, li),
            qloop,
            n,
            m,
        };
        slides += fit.fit_loop(q, &lf);
    }
    slides
}

type Origin = (u32, [f64; 3]);

/// What the slides look up and keep up to date: the quads around each vertex, the vertices that stay, the origins
/// of the triangulation vertices and the quad vertices' positions at every step.
struct Fit<'a> {
    tm: &'a TriMesh,
    steps: &'a [Vec<P2>],
    quads_of: Vec<Vec<u32>>,
    is_corner: Vec<bool>,
    /// The origin of a vertex moved onto a triangulation vertex.
    vertex_origin: Vec<Option<Origin>>,
    /// Per step, the positions of the quad vertices (from their origins).
    pos_steps: Vec<Vec<P2>>,
}

/// One quad loop being fitted, with the triangulation loop it lies on.
struct LoopFit<'l> {
    lp: LoopParam<'l>,
    qloop: &'l [u32],
    /// Vertices of the triangulation loop.
    n: usize,
    /// Vertices of the quad loop.
    m: usize,
}

impl LoopFit<'_> {
    /// The loop parameter of a point given by its origin.
    fn param(&self, tm: &TriMesh, origin: Origin) -> Option<f64> {
        self.lp.param(tm, origin)
    }
}

impl<'a> Fit<'a> {
    /// The lookups for `q` on `tm`, with the step positions of its vertices.
    fn new(q: &QuadMesh, tm: &'a TriMesh, steps: &'a [Vec<P2>]) -> Self {
        let nq = q.verts.len();
        let mut quads_of: Vec<Vec<u32>> = vec![Vec::new(); nq];
        for (k, quad) in q.quads.iter().enumerate() {
            for &v in quad {
                quads_of[v as usize].push(k as u32);
            }
        }
        let is_corner = {
            let mut c = vec![false; nq];
            for &v in &q.corners {
                c[v as usize] = true;
            }
            for f in &q.features {
                for &v in f {
                    c[v as usize] = true; // feature vertices stay on their features
                }
            }
            c
        };
        // per-step positions of the quad vertices, from their origins
        let pos_steps: Vec<Vec<P2>> = steps
            .iter()
            .map(|s| q.origin.iter().map(|&o| interpolate(tm, o, s)).collect())
            .collect();
        // the origin of a vertex moved onto a triangulation vertex
        let vertex_origin = tm.vertex_origins();
        Fit {
            tm,
            steps,
            quads_of,
            is_corner,
            vertex_origin,
            pos_steps,
        }
    }

    /// Worst edge ratio (`quality::edge_ratio`) of the quads around v at the initial geometry.
    fn worst_ratio(&self, q: &QuadMesh, v: usize) -> f64 {
        self.quads_of[v]
            .iter()
            .map(|&k| edge_ratio(q.quads[k as usize].map(|i| q.verts[i as usize])))
            .fold(0.0, f64::max)
    }

    /// Worst scaled Jacobian of the quads around v over the initial geometry and the steps.
    fn worst(&self, q: &QuadMesh, v: usize) -> f64 {
        let mut w = f64::INFINITY;
        for &k in &self.quads_of[v] {
            let quad = q.quads[k as usize];
            w = w.min(quad_min_sj(quad.map(|i| q.verts[i as usize])));
            for ps in &self.pos_steps {
                w = w.min(quad_min_sj(quad.map(|i| ps[i as usize])));
            }
        }
        w
    }

    /// Up to `PASSES` passes over the edges of one loop; the number of slides.
    fn fit_loop(&mut self, q: &mut QuadMesh, lf: &LoopFit) -> usize {
        let mut slides = 0;
        for _ in 0..PASSES {
            let mut moved = false;
            for e in 0..lf.m {
                if self.fit_edge(q, lf, e) {
                    slides += 1;
                    moved = true;
                }
            }
            if !moved {
                break;
            }
        }
        slides
    }

    /// Where loop edge e leaves the polyline by more than `TOLERANCE`·h, slides the better of its ends that helps
    /// onto the farthest polyline vertex; whether one slid.
    fn fit_edge(&mut self, q: &mut QuadMesh, lf: &LoopFit, e: usize) -> bool {
        let (tm, h, m, qloop) = (self.tm, self.tm.h, lf.m, lf.qloop);
        let (a, b) = (qloop[e] as usize, qloop[(e + 1) % m] as usize);
        let (Some(sa), Some(sb)) = (lf.param(tm, q.origin[a]), lf.param(tm, q.origin[b])) else {
            return false;
        };
        let between = lf.lp.between(sa, sb);
        let (pa, pb) = (q.verts[a], q.verts[b]);
        let Some((dev, p)) = between
            .iter()
            .map(|&v| {
                (
                    geom::point_segment_distance(tm.verts[v as usize], pa, pb),
                    v,
                )
            })
            .max_by(|x, y| x.0.total_cmp(&y.0))
        else {
            return false;
        };
        if dev <= TOLERANCE * h {
            return false;
        }
        // try moving a or b onto p; keep the better one that helps
        let mut best: Option<(f64, usize, (u32, [f64; 3]))> = None;
        for v in [a, b] {
            if self.is_corner[v] || !q.on_boundary[v] {
                continue;
            }
            let Some(origin) = self.vertex_origin[p as usize] else {
                continue;
            };
            let Some(score) = self.slide_score(q, lf, v, p, origin) else {
                continue;
            };
            if best.is_none_or(|(bs, _, _)| score < bs) {
                best = Some((score, v, origin));
            }
        }
        let Some((_, v, origin)) = best else {
            return false;
        };
        q.verts[v] = tm.verts[p as usize];
        q.origin[v] = origin;
        for (ps, s) in self.pos_steps.iter_mut().zip(self.steps) {
            ps[v] = s[p as usize];
        }
        true
    }

    /// The deviation of the two boundary edges at v after sliding v onto loop vertex p (origin `origin`), when the
    /// slide lowers it and keeps the quads around v at `MIN_SJ` (or their worst before, if lower); `q` is left as it
    /// was.
    fn slide_score(
        &mut self,
        q: &mut QuadMesh,
        lf: &LoopFit,
        v: usize,
        p: u32,
        origin: Origin,
    ) -> Option<f64> {
        let (tm, m, n, qloop) = (self.tm, lf.m, lf.n, lf.qloop);
        let index = &lf.lp.index;
        // the deviation of the two boundary edges at v, before and after
        let k = qloop.iter().position(|&x| x as usize == v).unwrap_or(0);
        let (u, w) = (qloop[(k + m - 1) % m] as usize, qloop[(k + 1) % m] as usize);
        let sv = lf.param(tm, q.origin[v])?;
        let before = edges_deviation(tm, lf, q, [u, v, w], q.verts[v], sv);
        // p must stay between v's neighbours along the loop
        let (Some(su), Some(sw)) = (lf.param(tm, q.origin[u]), lf.param(tm, q.origin[w])) else {
            return None;
        };
        let sp = index[&p] as f64;
        let inside = {
            let a = (sp - su).rem_euclid(n as f64);
            let b = (sw - su).rem_euclid(n as f64);
            a > 0.0 && a < b
        };
        if !inside {
            return None;
        }
        let old = (q.verts[v], q.origin[v]);
        let sj_before = self.worst(q, v);
        q.verts[v] = tm.verts[p as usize];
        q.origin[v] = origin;
        let old_steps: Vec<P2> = self.pos_steps.iter().map(|ps| ps[v]).collect();
        for (ps, s) in self.pos_steps.iter_mut().zip(self.steps) {
            ps[v] = s[p as usize];
        }
        let sj_after = self.worst(q, v);
        let after = edges_deviation(tm, lf, q, [u, v, w], q.verts[v], index[&p] as f64);
        // undo (the choice is made by the caller)
        q.verts[v] = old.0;
        q.origin[v] = old.1;
        for (ps, s) in self.pos_steps.iter_mut().zip(&old_steps) {
            ps[v] = *s;
        }
        (after < before && sj_after >= MIN_SJ.min(sj_before)).then_some(after)
    }
}

/// Equalizing slides: how many edges on each side of a boundary edge still off by more than `TOLERANCE`·h after
/// the vertex fit take part in spreading its deviation (the window's end vertices stay where they are).
const EQUALIZE_WINDOW: usize = 3;
/// Equalizing slides: Gauss-Seidel passes over a window at most.
const EQUALIZE_PASSES: usize = 8;
/// Equalizing slides: a boundary edge may grow to this many local sizes where that brings its neighbours within
/// `TOLERANCE`·h.
const EQUALIZE_LENGTH: f64 = 1.5;
/// Equalizing slides: no edge of the window becomes shorter than this many local sizes.
const EQUALIZE_MIN_EDGE: f64 = 0.3;
/// Equalizing slides: the least drop of a vertex's badness (below) that moves it.
const EQUALIZE_GAIN: f64 = 1e-3;

/// Equalizing slides: bisection steps for a position along the polyline (2^-40 of the span between two vertices).
const BISECTIONS: usize = 40;

/// A boundary vertex v that may slide, its loop neighbours u (before) and w (after), and their loop parameters.
struct Slider {
    u: usize,
    v: usize,
    w: usize,
    su: f64,
    sv: f64,
    sw: f64,
}

/// One position tried for an equalizing slide: the point and its origin, then for the vertex's edges to its loop
/// neighbour before and after it, their deviations and badness, and the shorter edge in local sizes.
struct Trial {
    p: P2,
    origin: Origin,
    dev: [f64; 2],
    badness: [f64; 2],
    shortest: f64,
}

/// Equalizing slides (after `fit_boundary`): where a boundary edge is still more than `TOLERANCE`·h off the
/// polyline, the free vertices within `EQUALIZE_WINDOW` edges of it slide along the polyline so that the badness
/// max(deviation / (`TOLERANCE`·h), length / (`EQUALIZE_LENGTH`·L)) of their two edges is equal (L the local size):
/// a Gauss-Seidel pass of one-dimensional bisections, which moves the deviation of a tight curve onto the straighter
/// edges beside it (the minimax placement of the window's vertices when it converges). A vertex moves only when its
/// badness is above 1 and drops, the edge that grows stays within `MUST_FIT`·h if it was (so a slide never
/// gives the chord splits an edge more), no edge falls below `EQUALIZE_MIN_EDGE`·L, and its quads keep a scaled
/// Jacobian of `MIN_SJ` (or their worst before) at the initial geometry and every step. This fits the boundary by where the
/// vertices lie, before `post::refine` splits chords for what placement cannot do (a curve with too few vertices).
/// Loops whose edges all fit are left as they are. Returns the number of slides.
pub fn equalize_deviation(q: &mut QuadMesh, tm: &TriMesh, steps: &[Vec<P2>]) -> usize {
    let window = |fit: &Fit, q: &QuadMesh, lf: &LoopFit| -> Vec<usize> {
        let m = lf.m;
        let mut window = vec![false; m];
        for e in 0..m {
            let (a, b) = (lf.qloop[e] as usize, lf.qloop[(e + 1) % m] as usize);
            let off = fit
                .edge_badness(q, lf, a, b, q.verts[a], q.verts[b], None)
                .is_some_and(|(dev, _)| dev > TOLERANCE * tm.h);
            if off {
                // vertices e - WINDOW + 1 ..= e + WINDOW
                for d in 0..2 * EQUALIZE_WINDOW {
                    window[(e + m + d + 1 - EQUALIZE_WINDOW) % m] = true;
                }
            }
        }
        (0..m).filter(|&k| window[k]).collect()
    };
    slide_loops(q, tm, steps, EQUALIZE_PASSES, window, Fit::equalize_vertex)
}

/// Up to `passes` Gauss-Seidel passes of `slide` (one try at the k-th vertex of a loop: whether it moved) over
/// the vertices `pick` chooses in each boundary loop, until a pass moves none; the number of slides.
fn slide_loops<'t>(
    q: &mut QuadMesh,
    tm: &'t TriMesh,
    steps: &'t [Vec<P2>],
    passes: usize,
    pick: impl Fn(&Fit<'t>, &QuadMesh, &LoopFit) -> Vec<usize>,
    mut slide: impl FnMut(&mut Fit<'t>, &mut QuadMesh, &LoopFit, &EdgeTriangles, usize) -> bool,
) -> usize {
    let mut fit = Fit::new(q, tm, steps);
    let tri_on = edge_triangles(tm);
    let mut slides = 0;
    for (li, qloop) in q.loops.clone().iter().enumerate() {
        let Some(tloop) = tm.loops.get(li) else {
            continue;
        };
        let (n, m) = (tloop.len(), qloop.len());
        if n < 3 || m < 3 {
            continue;
        }
        let lf = LoopFit {
            lp: LoopParam::new(tm, li),
            qloop,
            n,
            m,
        };
        let ks = pick(&fit, q, &lf);
        for _ in 0..passes {
            let mut moved = false;
            for &k in &ks {
                if slide(&mut fit, q, &lf, &tri_on, k) {
                    slides += 1;
                    moved = true;
                }
            }
            if !moved {
                break;
            }
        }
    }
    slides
}

/// Short-edge slides: a boundary edge shorter than this many local sizes has its free ends slide away from each
/// other (an edge far below the size ruins the conditioning of its element; the bound is 0.1 h).
const SHORT_EDGE: f64 = 0.25;
/// Short-edge slides: the least growth of the shorter edge at the vertex, in local sizes, that moves it.
const SHORT_GAIN: f64 = 0.01;

/// Short-edge slides (after the chord splits, before the smoothing): a free boundary vertex one of whose two
/// boundary edges is shorter than `SHORT_EDGE` local sizes slides along the polyline towards the point where its
/// two edges are equally long, as far as each edge stays within max(`TOLERANCE`·h, its deviation before) and its
/// quads keep a scaled Jacobian of `MIN_SJ` (or their worst before) at the initial geometry and every step. The
/// boundary fit, the equalizing slides and the chord splits all put vertices where the polyline or the fit asks,
/// and two of them can end up a sliver apart; corners and feature vertices stay. Returns the number of slides.
pub fn lengthen_short_edges(q: &mut QuadMesh, tm: &TriMesh, steps: &[Vec<P2>]) -> usize {
    let every = |_: &Fit, _: &QuadMesh, lf: &LoopFit| (0..lf.m).collect();
    slide_loops(q, tm, steps, PASSES, every, Fit::lengthen_at)
}

/// Slides of boundary quad vertices along the polyline for quality (see the module doc): a vertex (not a corner,
/// not on a feature) whose worst quad is below `SLIDE_BELOW` tries `SLIDE_FRACTIONS` of the way towards either
/// loop neighbour and takes the position with the best worst scaled Jacobian over the initial geometry and every
/// step, when that rises by at least `SLIDE_GAIN` and each of its two boundary edges stays within
/// max(`TOLERANCE`·h, its deviation before). The vertex stays on the polyline, between its neighbours, with an exact origin on a
/// triangulation boundary edge. Returns the number of slides.
pub fn slide_for_quality(q: &mut QuadMesh, tm: &TriMesh, steps: &[Vec<P2>]) -> usize {
    let every = |_: &Fit, _: &QuadMesh, lf: &LoopFit| (0..lf.m).collect();
    slide_loops(q, tm, steps, PASSES, every, Fit::slide_for_quality)
}

/// A triangle on each triangulation edge (by sorted vertex pair), with the corners of the pair's vertices.
pub(crate) type EdgeTriangles = HashMap<(u32, u32), (u32, usize, usize)>;

pub(crate) fn edge_triangles(tm: &TriMesh) -> EdgeTriangles {
    let mut out = HashMap::new();
    for (t, tri) in tm.tris.iter().enumerate() {
        for i in 0..3 {
            let (a, b) = (tri[i], tri[(i + 1) % 3]);
            let key = if a < b { (a, b) } else { (b, a) };
            let corners = if a < b {
                (i, (i + 1) % 3)
            } else {
                ((i + 1) % 3, i)
            };
            out.entry(key).or_insert((t as u32, corners.0, corners.1));
        }
    }
    out
}

/// The origin at fraction f from x to y on the triangulation edge (x, y).
pub(crate) fn edge_origin(tri_on: &EdgeTriangles, x: u32, y: u32, f: f64) -> Option<Origin> {
    let &(t, ia, ib) = tri_on.get(&(x.min(y), x.max(y)))?;
    let (ix, iy) = if x < y { (ia, ib) } else { (ib, ia) };
    let mut b = [0.0; 3];
    b[ix] = 1.0 - f;
    b[iy] = f;
    Some((t, b))
}

/// The point and exact origin at parameter s of the loop `lp` (loop vertex j + fraction along the edge to j + 1);
/// `vertex_origin` is `TriMesh::vertex_origins`.
pub(crate) fn loop_point(
    tm: &TriMesh,
    lp: &LoopParam,
    vertex_origin: &[Option<Origin>],
    tri_on: &EdgeTriangles,
    s: f64,
) -> Option<(P2, Origin)> {
    let n = lp.tloop.len();
    if n == 0 || !s.is_finite() {
        return None;
    }
    let j = (s.floor() as usize) % n;
    let f = s - s.floor();
    let (a, b) = (lp.tloop[j], lp.tloop[(j + 1) % n]);
    if f <= 1e-12 {
        return Some((tm.verts[a as usize], (*vertex_origin.get(a as usize)?)?));
    }
    let p = geom::lerp(tm.verts[a as usize], tm.verts[b as usize], f);
    Some((p, edge_origin(tri_on, a, b, f)?))
}

impl Fit<'_> {
    /// The point and exact origin at loop parameter s (loop vertex j + fraction along the edge to j + 1).
    fn loop_point(&self, lf: &LoopFit, tri_on: &EdgeTriangles, s: f64) -> Option<(P2, Origin)> {
        loop_point(self.tm, &lf.lp, &self.vertex_origin, tri_on, s)
    }

    /// Puts quad vertex v at `p` (origin `origin`), at the initial geometry and every step.
    fn place(&mut self, q: &mut QuadMesh, v: usize, p: P2, origin: Origin) {
        q.verts[v] = p;
        q.origin[v] = origin;
        for (ps, s) in self.pos_steps.iter_mut().zip(self.steps) {
            ps[v] = interpolate(self.tm, origin, s);
        }
    }

    /// The local size at loop parameter s (the size field at the loop vertex before it, h without one).
    fn size_at(&self, lf: &LoopFit, s: f64) -> f64 {
        let tm = self.tm;
        let j = (s.floor() as usize) % lf.n;
        match tm.size.get(lf.lp.tloop[j] as usize) {
            Some(&l) if tm.size.len() == tm.verts.len() => l,
            _ => tm.h,
        }
    }

    /// The boundary edge (a, b) with a at `pa` and b at `pb`: its deviation from the polyline and its badness
    /// (see `equalize_deviation`), a's and b's loop parameters given by `params` or read from their origins.
    #[allow(clippy::too_many_arguments)]
    fn edge_badness(
        &self,
        q: &QuadMesh,
        lf: &LoopFit,
        a: usize,
        b: usize,
        pa: P2,
        pb: P2,
        params: Option<(f64, f64)>,
    ) -> Option<(f64, f64)> {
        let tm = self.tm;
        let (sa, sb) = match params {
            Some(p) => p,
            None => (lf.param(tm, q.origin[a])?, lf.param(tm, q.origin[b])?),
        };
        let dev = lf
            .lp
            .between(sa, sb)
            .iter()
            .map(|&j| geom::point_segment_distance(tm.verts[j as usize], pa, pb))
            .fold(0.0, f64::max);
        let mid = (sa + 0.5 * (sb - sa).rem_euclid(lf.n as f64)).rem_euclid(lf.n as f64);
        let size = self.size_at(lf, mid);
        let badness = (dev / (TOLERANCE * tm.h)).max(geom::dist(pa, pb) / (EQUALIZE_LENGTH * size));
        Some((dev, badness))
    }

    /// The k-th vertex of a loop if it may slide (on the boundary, not a corner or feature vertex), with its loop
    /// neighbours and the loop parameters of the three.
    fn slider(&self, q: &QuadMesh, lf: &LoopFit, k: usize) -> Option<Slider> {
        let m = lf.m;
        let v = lf.qloop[k] as usize;
        if self.is_corner[v] || !q.on_boundary[v] {
            return None;
        }
        let (u, w) = (
            lf.qloop[(k + m - 1) % m] as usize,
            lf.qloop[(k + 1) % m] as usize,
        );
        Some(Slider {
            u,
            v,
            w,
            su: lf.param(self.tm, q.origin[u])?,
            sv: lf.param(self.tm, q.origin[v])?,
            sw: lf.param(self.tm, q.origin[w])?,
        })
    }

    /// `slider`, with the loop span from u to w and v's place in it, when v lies strictly between them.
    fn slider_between(&self, q: &QuadMesh, lf: &LoopFit, k: usize) -> Option<(Slider, f64, f64)> {
        let sl = self.slider(q, lf, k)?;
        let n = lf.n as f64;
        let span = (sl.sw - sl.su).rem_euclid(n);
        let tv = (sl.sv - sl.su).rem_euclid(n);
        (span > 0.0 && tv > 0.0 && tv < span).then_some((sl, span, tv))
    }

    /// One equalizing slide of the k-th vertex of a loop (see `equalize_deviation`); whether it moved.
    fn equalize_vertex(
        &mut self,
        q: &mut QuadMesh,
        lf: &LoopFit,
        tri_on: &EdgeTriangles,
        k: usize,
    ) -> bool {
        let (tm, n) = (self.tm, lf.n as f64);
        let Some((sl, span, tv)) = self.slider_between(q, lf, k) else {
            return false;
        };
        let Slider {
            u, v, w, su, sw, ..
        } = sl;
        let (pu, pw) = (q.verts[u], q.verts[w]);
        // v at fraction t of the way from u to w along the polyline
        let at = |fit: &Self, q: &QuadMesh, t: f64| -> Option<Trial> {
            let s = (su + t * span).rem_euclid(n);
            let (p, origin) = fit.loop_point(lf, tri_on, s)?;
            let (dev_u, gu) = fit.edge_badness(q, lf, u, v, pu, p, Some((su, s)))?;
            let (dev_w, gw) = fit.edge_badness(q, lf, v, w, p, pw, Some((s, sw)))?;
            let local = fit
                .size_at(lf, s)
                .min(fit.size_at(lf, su))
                .min(fit.size_at(lf, sw));
            Some(Trial {
                p,
                origin,
                dev: [dev_u, dev_w],
                badness: [gu, gw],
                shortest: geom::dist(pu, p).min(geom::dist(p, pw)) / local,
            })
        };
        let t0 = tv / span;
        let Some(now) = at(self, q, t0) else {
            return false;
        };
        let before = now.badness[0].max(now.badness[1]);
        if before <= 1.0 {
            // both edges fit and neither is too long: a move here changes no edge that needs it (a worse edge
            // beside them pulls this vertex once one of its own edges has taken on part of the deviation)
            return false;
        }
        // bisection for the fraction where the two edges are equally bad: the edge from u only grows with t, the
        // edge to w only shrinks
        let (mut lo, mut hi) = (0.0f64, 1.0f64);
        for _ in 0..BISECTIONS {
            let mid = 0.5 * (lo + hi);
            let Some(tr) = at(self, q, mid) else {
                return false;
            };
            if tr.badness[0] < tr.badness[1] {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        let mut t = 0.5 * (lo + hi);
        // the edge that grows stays within MUST_FIT if it was: a move never adds an edge for the splits
        let grows = usize::from(t < t0);
        let must = MUST_FIT * tm.h;
        if now.dev[grows] <= must && at(self, q, t).is_some_and(|tr| tr.dev[grows] > must) {
            let (mut inside, mut outside) = (t0, t);
            for _ in 0..BISECTIONS {
                let mid = 0.5 * (inside + outside);
                match at(self, q, mid) {
                    Some(tr) if tr.dev[grows] <= must => inside = mid,
                    _ => outside = mid,
                }
            }
            t = inside;
        }
        let sj_before = self.worst(q, v);
        let old = (q.verts[v], q.origin[v]);
        // that point, then halfway back towards v's position, twice, where the quads refuse it
        for _ in 0..3 {
            if let Some(tr) = at(self, q, t) {
                let after = tr.badness[0].max(tr.badness[1]);
                if after < before - EQUALIZE_GAIN && tr.shortest >= EQUALIZE_MIN_EDGE {
                    self.place(q, v, tr.p, tr.origin);
                    if self.worst(q, v) >= MIN_SJ.min(sj_before) {
                        return true;
                    }
                    self.place(q, v, old.0, old.1);
                }
            }
            t = 0.5 * (t + t0);
        }
        false
    }

    /// One short-edge slide of the k-th vertex of a loop (see `lengthen_short_edges`); whether it moved.
    fn lengthen_at(
        &mut self,
        q: &mut QuadMesh,
        lf: &LoopFit,
        tri_on: &EdgeTriangles,
        k: usize,
    ) -> bool {
        let (tm, n) = (self.tm, lf.n as f64);
        let Some((sl, span, tv)) = self.slider_between(q, lf, k) else {
            return false;
        };
        let Slider {
            u,
            v,
            w,
            su,
            sv,
            sw,
        } = sl;
        let (pu, pv, pw) = (q.verts[u], q.verts[v], q.verts[w]);
        let local = self
            .size_at(lf, su)
            .min(self.size_at(lf, sv))
            .min(self.size_at(lf, sw));
        let shorter = |p: P2| geom::dist(pu, p).min(geom::dist(p, pw)) / local;
        let now = shorter(pv);
        if now >= SHORT_EDGE {
            return false;
        }
        let limits = [
            (TOLERANCE * tm.h).max(edges_deviation(tm, lf, q, [u, v, v], pv, sv)),
            (TOLERANCE * tm.h).max(edges_deviation(tm, lf, q, [v, v, w], pv, sv)),
        ];
        // v at fraction t from u to w: its point, origin, and whether both edges stay within their limits
        let at = |fit: &Self, q: &QuadMesh, t: f64| -> Option<(P2, Origin, bool)> {
            let s = (su + t * span).rem_euclid(n);
            let (p, origin) = fit.loop_point(lf, tri_on, s)?;
            let within = edges_deviation(tm, lf, q, [u, v, v], p, s) <= limits[0]
                && edges_deviation(tm, lf, q, [v, v, w], p, s) <= limits[1];
            Some((p, origin, within))
        };
        // bisection for the fraction where the two edges are equally long
        let (mut lo, mut hi) = (0.0f64, 1.0f64);
        for _ in 0..BISECTIONS {
            let mid = 0.5 * (lo + hi);
            let Some((p, _, _)) = at(self, q, mid) else {
                return false;
            };
            if geom::dist(pu, p) < geom::dist(p, pw) {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        let t0 = tv / span;
        let mut t = 0.5 * (lo + hi);
        // as far towards it as the deviation limits allow (v's own position is within them)
        if !at(self, q, t).is_some_and(|(_, _, within)| within) {
            let (mut inside, mut outside) = (t0, t);
            for _ in 0..BISECTIONS {
                let mid = 0.5 * (inside + outside);
                match at(self, q, mid) {
                    Some((_, _, true)) => inside = mid,
                    _ => outside = mid,
                }
            }
            t = inside;
        }
        let sj_before = self.worst(q, v);
        let old = (q.verts[v], q.origin[v]);
        // that point, then halfway back towards v's position, twice, where the quads refuse it
        for _ in 0..3 {
            if let Some((p, origin, true)) = at(self, q, t) {
                if shorter(p) >= now + SHORT_GAIN {
                    self.place(q, v, p, origin);
                    if self.worst(q, v) >= MIN_SJ.min(sj_before) {
                        return true;
                    }
                    self.place(q, v, old.0, old.1);
                }
            }
            t = 0.5 * (t + t0);
        }
        false
    }

    /// One quality slide of the k-th vertex of a loop (see `slide_for_quality`); whether it moved.
    fn slide_for_quality(
        &mut self,
        q: &mut QuadMesh,
        lf: &LoopFit,
        tri_on: &EdgeTriangles,
        k: usize,
    ) -> bool {
        let (tm, n) = (self.tm, lf.n as f64);
        let Some(Slider {
            u,
            v,
            w,
            su,
            sv,
            sw,
        }) = self.slider(q, lf, k)
        else {
            return false;
        };
        let before = self.worst(q, v);
        if before.is_nan() || before >= SLIDE_BELOW {
            return false;
        }
        let (du, dw) = ((sv - su).rem_euclid(n), (sw - sv).rem_euclid(n));
        if du <= 0.0 || dw <= 0.0 || du + dw >= n {
            return false;
        }
        // each of the two edges stays within TOLERANCE·h, or within its own deviation if that was more
        let pv = q.verts[v];
        let limits = [
            (TOLERANCE * tm.h).max(edges_deviation(tm, lf, q, [u, v, v], pv, sv)),
            (TOLERANCE * tm.h).max(edges_deviation(tm, lf, q, [v, v, w], pv, sv)),
        ];
        let old = (q.verts[v], q.origin[v]);
        let ratio_limit = self.worst_ratio(q, v).max(SLIDE_MAX_RATIO);
        let mut best: Option<(f64, P2, Origin)> = None;
        for t in SLIDE_FRACTIONS {
            let s = (sv + if t > 0.0 { t * dw } else { t * du }).rem_euclid(n);
            let Some((p, origin)) = self.loop_point(lf, tri_on, s) else {
                continue;
            };
            self.place(q, v, p, origin);
            let sj = self.worst(q, v);
            let within = edges_deviation(tm, lf, q, [u, v, v], p, s) <= limits[0]
                && edges_deviation(tm, lf, q, [v, v, w], p, s) <= limits[1];
            if sj >= before + SLIDE_GAIN
                && within
                && best.is_none_or(|b| sj > b.0)
                && self.worst_ratio(q, v) <= ratio_limit
            {
                best = Some((sj, p, origin));
            }
        }
        match best {
            Some((_, p, origin)) => {
                self.place(q, v, p, origin);
                true
            }
            None => {
                self.place(q, v, old.0, old.1);
                false
            }
        }
    }
}

/// The largest distance of the polyline vertices from the two boundary edges (u, v) and (v, w), v at `v_pos` with
/// loop parameter `v_param` ([u, v, v] or [v, v, w]: one edge alone).
fn edges_deviation(
    tm: &TriMesh,
    lf: &LoopFit,
    q: &QuadMesh,
    [u, v, w]: [usize; 3],
    v_pos: P2,
    v_param: f64,
) -> f64 {
    let mut d = 0.0f64;
    for (x, y) in [(u, v), (v, w)] {
        let (px, py) = (
            if x == v { v_pos } else { q.verts[x] },
            if y == v { v_pos } else { q.verts[y] },
        );
        let (Some(s0), Some(s1)) = (
            lf.param(tm, q.origin[x]).or(Some(0.0)),
            lf.param(tm, q.origin[y]).or(Some(0.0)),
        ) else {
            continue;
        };
        let s0 = if x == v { v_param } else { s0 };
        let s1 = if y == v { v_param } else { s1 };
        for j in lf.lp.between(s0, s1) {
            d = d.max(geom::point_segment_distance(tm.verts[j as usize], px, py));
        }
    }
    d
}

/// Test support shared with `post::refine`: the quads of a shared shape straight from extraction, and their
/// deviation from the polyline.
#[cfg(test)]
pub(crate) mod test_support {
    use super::*;
    use crate::budget::Budget;

    /// Largest distance of the triangulation's boundary vertices from the quad boundary chains, in h.
    pub fn deviation(q: &QuadMesh, tm: &TriMesh) -> f64 {
        let mut segs = Vec::new();
        for l in &q.loops {
            for i in 0..l.len() {
                segs.push((
                    q.verts[l[i] as usize],
                    q.verts[l[(i + 1) % l.len()] as usize],
                ));
            }
        }
        tm.loops
            .iter()
            .flatten()
            .map(|&v| {
                segs.iter()
                    .map(|&(a, b)| geom::point_segment_distance(tm.verts[v as usize], a, b))
                    .fold(f64::INFINITY, f64::min)
            })
            .fold(0.0, f64::max)
            / tm.h
    }

    /// Asserts that every quad vertex sits exactly (1e-9 h) on its (triangle, barycentric) origin.
    pub fn assert_on_origins(q: &QuadMesh, tm: &TriMesh) {
        for (v, &(t, bary)) in q.origin.iter().enumerate() {
            let tri = tm.tris[t as usize];
            let p = (0..3).fold([0.0, 0.0], |acc, i| {
                geom::add(acc, geom::scale(tm.verts[tri[i] as usize], bary[i]))
            });
            assert!(
                geom::dist(p, q.verts[v]) < 1e-9 * tm.h,
                "vertex {v} off its origin"
            );
        }
    }

    /// The extracted quads of shared shape `name` (uniform triangulation, the given boundary weight and soft
    /// integers), with the triangulation they lie on.
    pub fn extracted(name: &str, boundary_weight: f64, soft: bool) -> (TriMesh, QuadMesh) {
        let path =
            crate::quadcover::field::topology::tests::shapes_dir().join(format!("{name}.json"));
        let (_, tm) = crate::bench::seamless::load_shape(&path).expect("shape");
        let params = crate::quadcover::seamless::SeamlessParams {
            seed: 0,
            boundary_weight,
        };
        let b = Budget::unlimited();
        let so =
            crate::quadcover::seamless::seamless_stage(&tm, None, params, &b).expect("seamless");
        let qz = crate::quadcover::quantize::quantize(&so, &b, soft).expect("quantize");
        assert_eq!(qz.flipped, 0);
        let ex = crate::quadcover::extract::extract(&crate::quadcover::extract::IntegerGridMap {
            tm: &so.mesh,
            uv: qz.uv,
        })
        .expect("extract");
        (so.mesh, ex.quads)
    }
}

#[cfg(test)]
mod tests {
    use super::test_support::{assert_on_origins, deviation, extracted};
    use super::*;

    /// seal_ucup's chamfered corners (30° polyline vertices, not corners) are cut by the extracted quad edges; the
    /// fit slides quad vertices onto them, lowers the deviation, and keeps every quad counter-clockwise and convex.
    #[test]
    fn slides_lower_the_deviation_and_keep_the_quads_valid() {
        let (mesh, mut q) = extracted("seal_ucup", 1.0, false);
        let before = deviation(&q, &mesh);
        let slides = fit_boundary(&mut q, &mesh, &[]);
        let after = deviation(&q, &mesh);
        assert!(slides > 0, "nothing slid (deviation {before:.3} h)");
        assert!(after < before, "deviation {before:.3} -> {after:.3} h");
        for (k, quad) in q.quads.iter().enumerate() {
            let sj = quad_min_sj(quad.map(|i| q.verts[i as usize]));
            assert!(sj > 0.0, "quad {k} has SJ {sj}");
        }
        // the moved vertices sit exactly on their origins
        assert_on_origins(&q, &mesh);
    }

    /// The loop edges of q more than 0.05 h (`refine::OFF`) off the polyline, and the largest deviation, in h.
    fn edges_off(q: &QuadMesh, tm: &TriMesh) -> (usize, f64) {
        let (mut off, mut worst) = (0, 0.0f64);
        for (li, l) in q.loops.iter().enumerate() {
            let lp = LoopParam::new(tm, li);
            for i in 0..l.len() {
                let (a, b) = (l[i] as usize, l[(i + 1) % l.len()] as usize);
                let (Some(sa), Some(sb)) = (lp.param(tm, q.origin[a]), lp.param(tm, q.origin[b]))
                else {
                    continue;
                };
                let d = lp
                    .between(sa, sb)
                    .iter()
                    .map(|&j| {
                        geom::point_segment_distance(tm.verts[j as usize], q.verts[a], q.verts[b])
                    })
                    .fold(0.0, f64::max)
                    / tm.h;
                worst = worst.max(d);
                off += usize::from(d > 0.05);
            }
        }
        (off, worst)
    }

    /// bracket's round ends (soft boundary, the first variant) keep edges off the polyline after the vertex fit:
    /// the equalizing slides lower the worst deviation and bring some of the edges off by more than the 0.05 h a
    /// mesh on the boundary keeps within it, by moving their neighbours along the curve, with the corners in place,
    /// every vertex on its exact origin, the loops in order and every quad valid.
    #[test]
    fn equalizing_slides_spread_the_deviation_of_a_curve_onto_its_neighbours() {
        let (mesh, mut q) = extracted("bracket", 1.0, true);
        fit_boundary(&mut q, &mesh, &[]);
        let (off0, worst0) = edges_off(&q, &mesh);
        assert!(
            off0 > 0,
            "bracket's fit leaves no edge off (worst {worst0:.3} h)"
        );
        let corners: Vec<P2> = q.corners.iter().map(|&c| q.verts[c as usize]).collect();
        let slides = equalize_deviation(&mut q, &mesh, &[]);
        let (off1, worst1) = edges_off(&q, &mesh);
        assert!(slides > 0);
        assert!(
            off1 < off0 && worst1 < worst0,
            "edges off {off0} -> {off1}, worst {worst0:.3} -> {worst1:.3} h after {slides} slides"
        );
        for (&c, p) in q.corners.iter().zip(&corners) {
            assert_eq!(q.verts[c as usize], *p, "a corner moved");
        }
        assert_on_origins(&q, &mesh);
        for (k, quad) in q.quads.iter().enumerate() {
            let sj = quad_min_sj(quad.map(|i| q.verts[i as usize]));
            assert!(sj > 0.0, "quad {k} has SJ {sj}");
        }
        for (li, l) in q.loops.iter().enumerate() {
            let lp = LoopParam::new(&mesh, li);
            let n = lp.tloop.len() as f64;
            let params: Vec<f64> = l
                .iter()
                .filter_map(|&v| lp.param(&mesh, q.origin[v as usize]))
                .collect();
            assert_eq!(params.len(), l.len(), "loop {li}: a vertex left its loop");
            let turns: f64 = (0..params.len())
                .map(|i| (params[(i + 1) % params.len()] - params[i]).rem_euclid(n))
                .sum();
            assert!((turns - n).abs() < 1e-6, "loop {li} out of order");
        }
    }

    /// A free boundary vertex of bracket's outer loop moved to 3 % of the way from its loop neighbour (a sliver
    /// edge): the short-edge slide moves it back along the polyline until its shorter edge is at least the bound,
    /// on an exact origin, with the loop in order and its quads valid.
    #[test]
    fn a_short_boundary_edge_is_lengthened_along_the_polyline() {
        let (mesh, mut q) = extracted("bracket", 1.0, true);
        fit_boundary(&mut q, &mesh, &[]);
        let lf_loop = q.loops[0].clone();
        let m = lf_loop.len();
        let mut fit = Fit::new(&q, &mesh, &[]);
        let tri_on = edge_triangles(&mesh);
        let lp = LoopParam::new(&mesh, 0);
        let n = lp.tloop.len() as f64;
        // a free vertex whose quads stay valid with it next to its neighbour
        let moved = (0..m).find_map(|k| {
            let (u, v) = (lf_loop[(k + m - 1) % m] as usize, lf_loop[k] as usize);
            if fit.is_corner[v] {
                return None;
            }
            let (su, sv) = (lp.param(&mesh, q.origin[u])?, lp.param(&mesh, q.origin[v])?);
            let s = (su + 0.03 * (sv - su).rem_euclid(n)).rem_euclid(n);
            let lf = LoopFit {
                lp: LoopParam::new(&mesh, 0),
                qloop: &lf_loop,
                n: lp.tloop.len(),
                m,
            };
            let (p, origin) = fit.loop_point(&lf, &tri_on, s)?;
            let old = (q.verts[v], q.origin[v]);
            fit.place(&mut q, v, p, origin);
            if fit.worst(&q, v) > 0.0 {
                Some((u, v))
            } else {
                fit.place(&mut q, v, old.0, old.1);
                None
            }
        });
        let (u, v) = moved.expect("a free vertex that can sit next to its neighbour");
        let before = geom::dist(q.verts[u], q.verts[v]) / mesh.h;
        assert!(before < 0.1, "edge {before:.3} h");
        let slides = lengthen_short_edges(&mut q, &mesh, &[]);
        let after = geom::dist(q.verts[u], q.verts[v]) / mesh.h;
        assert!(slides > 0);
        assert!(
            after >= SHORT_EDGE - 1e-9,
            "edge {before:.3} -> {after:.3} h after {slides} slides"
        );
        assert_on_origins(&q, &mesh);
        for (k, quad) in q.quads.iter().enumerate() {
            let sj = quad_min_sj(quad.map(|i| q.verts[i as usize]));
            assert!(sj > 0.0, "quad {k} has SJ {sj}");
        }
        let params: Vec<f64> = q.loops[0]
            .iter()
            .filter_map(|&x| lp.param(&mesh, q.origin[x as usize]))
            .collect();
        let turns: f64 = (0..params.len())
            .map(|i| (params[(i + 1) % params.len()] - params[i]).rem_euclid(n))
            .sum();
        assert!((turns - n).abs() < 1e-6, "loop out of order");
    }

    /// slotted_plate (boundary weight 50, soft integers) after the fit and the smoothing: the quality slides raise
    /// its worst quad (through the pipeline 0.641 → 0.722) with the corners in place, every boundary vertex on the
    /// polyline at an exact origin, the loops in order and the deviation within max(TOLERANCE, before).
    #[test]
    fn quality_slides_raise_the_worst_quad_and_keep_the_boundary() {
        let (mesh, mut q) = extracted("slotted_plate", 50.0, true);
        fit_boundary(&mut q, &mesh, &[]);
        crate::quadcover::post::smooth::smooth(&mut q, &mesh, &[], 20);
        let worst = |q: &QuadMesh| {
            q.quads
                .iter()
                .map(|quad| quad_min_sj(quad.map(|i| q.verts[i as usize])))
                .fold(f64::INFINITY, f64::min)
        };
        let (sj0, dev0) = (worst(&q), deviation(&q, &mesh));
        let corners: Vec<P2> = q.corners.iter().map(|&c| q.verts[c as usize]).collect();
        let slides = slide_for_quality(&mut q, &mesh, &[]);
        let (sj1, dev1) = (worst(&q), deviation(&q, &mesh));
        assert!(slides > 0);
        assert!(
            sj1 > sj0 + 0.01,
            "worst quad {sj0:.3} -> {sj1:.3} after {slides} slides"
        );
        assert!(
            dev1 <= dev0.max(TOLERANCE) + 1e-9,
            "deviation {dev0:.3} -> {dev1:.3} h"
        );
        for (&c, p) in q.corners.iter().zip(&corners) {
            assert_eq!(q.verts[c as usize], *p, "a corner moved");
        }
        assert_on_origins(&q, &mesh);
        // each loop still runs forward along its polyline
        for (li, l) in q.loops.iter().enumerate() {
            let lp = LoopParam::new(&mesh, li);
            let n = lp.tloop.len() as f64;
            let params: Vec<f64> = l
                .iter()
                .filter_map(|&v| lp.param(&mesh, q.origin[v as usize]))
                .collect();
            assert_eq!(params.len(), l.len(), "loop {li}: a vertex left its loop");
            let turns: f64 = (0..params.len())
                .map(|i| (params[(i + 1) % params.len()] - params[i]).rem_euclid(n))
                .sum();
            assert!((turns - n).abs() < 1e-6, "loop {li} out of order");
        }
    }
}
