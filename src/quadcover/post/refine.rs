//! Chord refinement of an extracted quad mesh, so that the quad boundary stays within 0.05 h of the polyline. Where a
//! boundary quad edge still cuts across a turning polyline vertex after the boundary fit (`post::boundary_fit`) — the
//! integer grid map put too few grid lines along a tight curve, e.g. bracket's round ends around its bolt holes —
//! the quad strip (dual chord) through that edge is split lengthwise in two: every edge of the chord's class (the
//! edges it crosses) gets a new vertex, every quad of the chord becomes two (four where the chord crosses itself).
//! On a boundary edge the new vertex is the polyline vertex (an exact origin) or the polyline's middle that keeps
//! the two new edges closest to the polyline, in the middle half of the edge (ties: the middle); inside, the edge's
//! midpoint.
//!
//! The split adds no irregular vertex (new interior vertices have four quads, new boundary vertices two), keeps every
//! input corner, and adds as many quads as the chord has (three more where it crosses itself). A chord is split only
//! when it crosses no feature, when its new quads have a scaled Jacobian of at least `MIN_SJ` (or the worst of the
//! quads they replace, if lower) at the initial geometry and at every step, and when the quads stay within a room:
//! edges more than `MUST_FIT`·h off — the deviation a mesh on the boundary keeps — while the mesh has at most
//! `MAX_PER_AREA_TO_FIT` · area / h² quads (or `MIN_ADDED` more than before). A split adds a whole strip of quads
//! across the part, halved lengthwise, so it is spent only where the boundary would be missed: an edge between
//! `boundary_fit::TOLERANCE` and `MUST_FIT` is left to the fit (a first tier splitting from `TOLERANCE` on, up to
//! 1.2 area / h², raised the median density on corpus seeds 0–199 of the three families from 1.10 to 1.15 and
//! bought no mesh). A last tier goes on up to
//! `MAX_PER_AREA_LAST` · area / h² where an edge is more than `OFF`·h off, and is kept only if it brings every
//! boundary edge within `MUST_FIT`·h, so that no mesh pays those quads and still misses the boundary. The interior
//! smoothing follows.

use crate::budget::Budget;
use crate::mesh::geom::{self, P2};
use crate::mesh::locate::interpolate;
use crate::mesh::quadmesh::QuadMesh;
use crate::mesh::trimesh::TriMesh;
use crate::problem::Problem;
use crate::quadcover::post::boundary_fit::{
    edge_origin, edge_triangles, EdgeTriangles, LoopParam, MUST_FIT,
};
use crate::quality::quad_min_sj;
use std::collections::{HashMap, HashSet};

/// Smallest scaled Jacobian a split may leave in its new quads (before smoothing), or the worst of the quads it
/// replaces if that is lower.
const MIN_SJ: f64 = 0.3;
/// The same bound for the splits of a mesh that `MIN_SJ` leaves off the boundary (`Splits::Relaxed`): none (every
/// scaled Jacobian is at least -1); the check of the finished mesh judges it. The new boundary vertex goes onto the
/// polyline while its inner neighbours sit at edge midpoints, so the new quads of a split across a tight curve or a
/// tapered lip start poor (-0.2 to 0.3) and the smoothing after it evens them out. On corpus seeds 0–999 this
/// brings all 9 meshes that `MIN_SJ` left 0.06–0.24 h off onto the boundary (a bound of 0 brings 8).
const MIN_SJ_TO_FIT: f64 = -1.0;
/// How far below the bound a split's worst new quad may fall and still pass: a split keeps each old corner's angle,
/// but the new vertices are placed through their triangulation origins, which moves that corner's scaled Jacobian
/// by up to ~1e-7.
const SJ_SLACK: f64 = 1e-6;
/// Most chords split in one mesh (each after a fresh look at the deviating edges).
const MAX_CHORDS: usize = 64;
/// The splits may always add this fraction of the quads (a mesh refined by the size field has more than area / h²).
const MIN_ADDED: f64 = 0.05;
/// Most quads the splits may leave, as a multiple of area / h²: on corpus seeds 0–999, 1.2 left 70 meshes
/// 0.05–0.2 h off the boundary that 1.5 brings onto it.
const MAX_PER_AREA_TO_FIT: f64 = 1.5;

/// Most quads a last tier may leave, as a multiple of area / h², kept only when it brings every boundary edge within
/// `MUST_FIT`: on corpus seeds 0–999 it brings 9 more meshes onto the boundary (952 → 961; kept regardless, 7 more
/// with 55 meshes over 1.5 area / h²), and where it cannot, the quads it would spend are given back.
const MAX_PER_AREA_LAST: f64 = 2.0;
/// Deviation (in h) past which the last tier runs: a mesh off the boundary (`Policy::boundary_target`), not one a
/// hair over `MUST_FIT` (corpus meshes over 1.5 area / h²: 51 with `MUST_FIT` as the trigger, 47 with this, the same
/// 961 on the boundary).
pub const OFF: f64 = 0.05;

/// The most quads the splits may leave in q at `per_area` (and `MIN_ADDED`).
fn quad_limit(q: &QuadMesh, h: f64, per_area: f64) -> usize {
    let area: f64 = (0..q.quads.len()).map(|k| q.quad_area(k)).sum();
    let n = q.quads.len();
    let by_area = (per_area * area / (h * h)).floor() as usize;
    by_area.max(n + (MIN_ADDED * n as f64).ceil() as usize)
}

type Origin = (u32, [f64; 3]);

/// Where a new vertex goes: on the boundary at a loop vertex or on a loop edge, or in the interior at a point.
enum Place {
    LoopVertex(u32),
    LoopEdge(u32, u32, f64),
    Interior(P2),
}

fn ekey(a: u32, b: u32) -> (u32, u32) {
    (a.min(b), a.max(b))
}

/// Splits the chords through boundary edges off the polyline, in the two tiers of the module doc. `steps`: per step,
/// per vertex of `tm` (empty for a single geometry). Returns the number of chords split; the budget is checked
/// before each.
pub fn refine_chords(
    q: &mut QuadMesh,
    tm: &TriMesh,
    steps: &[Vec<P2>],
    splits: Splits,
    budget: &Budget,
) -> Result<usize, Problem> {
    let mut split = 0;
    let min_sj = match splits {
        Splits::Strict => MIN_SJ,
        Splits::Relaxed => MIN_SJ_TO_FIT,
    };
    let mut ctx: Option<Context> = None;
    let tier = (MUST_FIT, quad_limit(q, tm.h, MAX_PER_AREA_TO_FIT), min_sj);
    split += refine_tier(q, tm, steps, tier, split, &mut ctx, budget)?;
    if split < MAX_CHORDS && is_off(q, tm, OFF) {
        let before = (q.clone(), split);
        let tier = (MUST_FIT, quad_limit(q, tm.h, MAX_PER_AREA_LAST), min_sj);
        split += refine_tier(q, tm, steps, tier, split, &mut ctx, budget)?;
        if is_off(q, tm, MUST_FIT) {
            (*q, split) = before;
        }
    }
    Ok(split)
}

/// How strict a chord split is about the quads it leaves before smoothing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Splits {
    /// New quads at a scaled Jacobian of at least `MIN_SJ` (or the worst they replace).
    Strict,
    /// No bound on the new quads before smoothing (`MIN_SJ_TO_FIT`): for a mesh that strict splits leave off the
    /// boundary.
    Relaxed,
}

/// Whether a boundary edge of q is more than `tolerance`·h off the polyline.
pub fn is_off(q: &QuadMesh, tm: &TriMesh, tolerance: f64) -> bool {
    loop_edges(q, tm).values().any(|e| e.dev > tolerance * tm.h)
}

/// The chord splits of one tier (tolerance in h, most quads, the splits' quality bound), after `done` splits
/// before it; how many.
fn refine_tier(
    q: &mut QuadMesh,
    tm: &TriMesh,
    steps: &[Vec<P2>],
    (tolerance, limit, min_sj): (f64, usize, f64),
    done: usize,
    ctx: &mut Option<Context>,
    budget: &Budget,
) -> Result<usize, Problem> {
    // seeds (boundary edges) whose chord was refused in this tier: not tried again
    let mut refused: HashSet<(u32, u32)> = HashSet::new();
    let mut split = 0;
    while done + split < MAX_CHORDS {
        budget.check(crate::budget::Stage::Smoothing)?;
        let tier = Tier {
            tolerance,
            room: limit.saturating_sub(q.quads.len()),
            min_sj,
        };
        if !refine_round(q, tm, steps, tier, ctx, &mut refused, budget)? {
            break;
        }
        split += 1;
    }
    Ok(split)
}

/// Which chords a round may split: through edges more than `tolerance`·h off, adding at most `room` quads.
#[derive(Clone, Copy)]
struct Tier {
    tolerance: f64,
    room: usize,
    /// The least scaled Jacobian of a split's new quads (or the worst they replace).
    min_sj: f64,
}

/// What the splits (and the tip splits, `post::tips`) look up in the triangulation, built on the first split tried.
pub(crate) struct Context {
    pub locator: crate::mesh::locate::Locator,
    /// The origin of each triangulation vertex itself (TriMesh::vertex_origins).
    pub vertex_origin: Vec<Option<Origin>>,
    /// A triangle on each triangulation edge (`boundary_fit::edge_triangles`).
    pub tri_on: EdgeTriangles,
}

impl Context {
    pub fn new(tm: &TriMesh) -> Self {
        Context {
            locator: crate::mesh::locate::Locator::new(tm),
            vertex_origin: tm.vertex_origins(),
            tri_on: edge_triangles(tm),
        }
    }
    /// An origin at triangulation vertex t.
    fn vertex_origin(&self, t: u32) -> Option<Origin> {
        self.vertex_origin.get(t as usize).copied().flatten()
    }
    /// An origin at fraction f from x to y on the triangulation edge (x, y).
    fn edge_origin(&self, x: u32, y: u32, f: f64) -> Option<Origin> {
        edge_origin(&self.tri_on, x, y, f)
    }
}

/// Per boundary quad edge (a, b): its loop and the largest distance of the polyline vertices between a and b from it.
struct LoopEdge {
    li: usize,
    dev: f64,
}

fn loop_edges(q: &QuadMesh, tm: &TriMesh) -> HashMap<(u32, u32), LoopEdge> {
    let mut out = HashMap::new();
    for (li, qloop) in q.loops.iter().enumerate() {
        let lp = LoopParam::new(tm, li);
        let m = qloop.len();
        for e in 0..m {
            let (a, b) = (qloop[e], qloop[(e + 1) % m]);
            let (Some(sa), Some(sb)) = (
                lp.param(tm, q.origin[a as usize]),
                lp.param(tm, q.origin[b as usize]),
            ) else {
                continue;
            };
            let between = lp.between(sa, sb);
            let (pa, pb) = (q.verts[a as usize], q.verts[b as usize]);
            let dev = between
                .iter()
                .map(|&v| geom::point_segment_distance(tm.verts[v as usize], pa, pb))
                .fold(0.0, f64::max);
            out.insert((a, b), LoopEdge { li, dev });
        }
    }
    out
}

/// Splits the chord of the most deviating boundary edge (more than `seeds.tolerance`·h off, not in `refused`) that
/// can be split with at most `seeds.room` quads added; whether one was. A seed whose chord is refused joins
/// `refused`.
fn refine_round(
    q: &mut QuadMesh,
    tm: &TriMesh,
    steps: &[Vec<P2>],
    tier: Tier,
    ctx: &mut Option<Context>,
    refused: &mut HashSet<(u32, u32)>,
    budget: &Budget,
) -> Result<bool, Problem> {
    let h = tm.h;
    let ledges = loop_edges(q, tm);
    let mut seeds: Vec<(&(u32, u32), &LoopEdge)> = ledges
        .iter()
        .filter(|(k, e)| e.dev > tier.tolerance * h && !refused.contains(*k))
        .collect();
    if seeds.is_empty() {
        return Ok(false);
    }
    seeds.sort_by(|x, y| y.1.dev.total_cmp(&x.1.dev).then(x.0.cmp(y.0)));
    // undirected edge -> (quad, local index of the edge's first vertex)
    let mut edge_quads: HashMap<(u32, u32), Vec<(usize, usize)>> = HashMap::new();
    for (k, quad) in q.quads.iter().enumerate() {
        for i in 0..4 {
            edge_quads
                .entry(ekey(quad[i], quad[(i + 1) % 4]))
                .or_default()
                .push((k, i));
        }
    }
    let feature_edges: HashSet<(u32, u32)> = q
        .features
        .iter()
        .flat_map(|f| f.windows(2).map(|w| ekey(w[0], w[1])))
        .collect();
    // directed loop edge by undirected key
    let loop_dir: HashMap<(u32, u32), (u32, u32)> =
        ledges.keys().map(|&(a, b)| (ekey(a, b), (a, b))).collect();
    let loop_edge_keys: HashSet<(u32, u32)> = q
        .loops
        .iter()
        .flat_map(|l| (0..l.len()).map(|i| ekey(l[i], l[(i + 1) % l.len()])))
        .collect();
    for (&(a, b), _) in seeds {
        budget.check(crate::budget::Stage::Smoothing)?;
        // the chord's edge class
        let mut class: Vec<(u32, u32)> = vec![ekey(a, b)];
        let mut in_class: HashSet<(u32, u32)> = class.iter().copied().collect();
        let mut quads: HashSet<usize> = HashSet::new();
        let mut i = 0;
        let mut why: Option<&str> = None;
        while i < class.len() {
            let e = class[i];
            i += 1;
            // a feature edge, a boundary edge whose place on the polyline is unknown, or an edge that is neither
            // interior (two quads) nor on a loop (one quad)
            let around = edge_quads.get(&e).map_or(0, |v| v.len());
            let on_loop = loop_dir.contains_key(&e);
            if feature_edges.contains(&e) {
                why = Some("crosses a feature");
                break;
            }
            let strip = if on_loop {
                around == 1
            } else {
                around == 2 && !loop_edge_keys.contains(&e)
            };
            if !strip {
                why = Some("not a strip of quads");
                break;
            }
            for &(k, j) in edge_quads.get(&e).into_iter().flatten() {
                quads.insert(k);
                let quad = q.quads[k];
                let o = ekey(quad[(j + 2) % 4], quad[(j + 3) % 4]);
                if in_class.insert(o) {
                    class.push(o);
                }
            }
            if quads.len() > tier.room {
                why = Some("longer than the room left");
                break;
            }
        }
        if why.is_some() || quads.is_empty() {
            tracing::debug!(
                dev = ledges[&(a, b)].dev / h,
                quads = quads.len(),
                room = tier.room,
                why = why.unwrap_or("no quads"),
                "chord not split"
            );
            refused.insert((a, b));
            continue;
        }
        let ctx = ctx.get_or_insert_with(|| Context::new(tm));
        let chord = Chord {
            class: &class,
            quads: &quads,
            room: tier.room,
            min_sj: tier.min_sj,
        };
        if split_chord(q, tm, steps, ctx, &chord, &ledges, &loop_dir) {
            tracing::debug!(
                dev = ledges[&(a, b)].dev / h,
                quads = quads.len(),
                "chord split"
            );
            return Ok(true);
        }
        refused.insert((a, b));
    }
    Ok(false)
}

/// A chord to split: its edge class, its quads, and the most quads its split may add.
struct Chord<'a> {
    class: &'a [(u32, u32)],
    quads: &'a HashSet<usize>,
    room: usize,
    min_sj: f64,
}

/// Splits every edge of the chord's class and every quad of it; keeps the split when it adds at most `room` quads
/// (a quad where the chord crosses itself becomes four) and the new quads pass the quality bound, otherwise leaves
/// `q` as it was. Returns whether it split.
fn split_chord(
    q: &mut QuadMesh,
    tm: &TriMesh,
    steps: &[Vec<P2>],
    ctx: &Context,
    chord: &Chord,
    ledges: &HashMap<(u32, u32), LoopEdge>,
    loop_dir: &HashMap<(u32, u32), (u32, u32)>,
) -> bool {
    let Some(places) = new_places(q, tm, chord.class, ledges, loop_dir) else {
        return false;
    };
    let Some(split) = new_quads(q, chord) else {
        return false;
    };
    if split.quads.len() - split.replaced.len() > chord.room {
        return false;
    }
    let Some(new_verts) = new_vertices(tm, ctx, &places, &split.centres) else {
        return false;
    };
    let at_steps = Positions {
        q,
        tm,
        steps,
        base: split.base,
        new_verts: &new_verts,
    };
    let before = at_steps.worst(&mut split.replaced.iter().map(|&k| q.quads[k]));
    let after = at_steps.worst(&mut split.quads.iter().copied());
    if after < chord.min_sj.min(before) - SJ_SLACK {
        tracing::debug!(
            before,
            after,
            quads = chord.quads.len(),
            "chord not split: quality"
        );
        return false;
    }
    commit(q, chord.quads, new_verts, split);
    true
}

/// Where each new vertex of the chord's class goes (in class order); None when a boundary edge has no place.
fn new_places(
    q: &QuadMesh,
    tm: &TriMesh,
    class: &[(u32, u32)],
    ledges: &HashMap<(u32, u32), LoopEdge>,
    loop_dir: &HashMap<(u32, u32), (u32, u32)>,
) -> Option<Vec<Place>> {
    let mut places: Vec<Place> = Vec::with_capacity(class.len());
    for &e in class {
        let place = match loop_dir
            .get(&e)
            .and_then(|d| ledges.get(d).map(|le| (d, le)))
        {
            Some((&(a, b), le)) => boundary_place(q, tm, a, b, le.li)?,
            None => {
                let (pa, pb) = (q.verts[e.0 as usize], q.verts[e.1 as usize]);
                Place::Interior(geom::scale(geom::add(pa, pb), 0.5))
            }
        };
        places.push(place);
    }
    Some(places)
}

/// The split of a chord's quads: the new quads and the vertices they add.
struct Split {
    /// The first new vertex: class edge i gets vertex base + i, then come the centres.
    base: u32,
    /// The new vertex of each class edge.
    mid: HashMap<(u32, u32), u32>,
    /// The centres of the quads where the chord crosses itself.
    centres: Vec<P2>,
    /// The quads that replace the chord's.
    quads: Vec<[u32; 4]>,
    /// The chord's quads, in index order.
    replaced: Vec<usize>,
}

/// The quads that replace the chord's (two per quad, four where the chord crosses itself); None when a quad of
/// the chord does not have opposite edges in the class.
fn new_quads(q: &QuadMesh, chord: &Chord) -> Option<Split> {
    let (class, quads) = (chord.class, chord.quads);
    let in_class: HashSet<(u32, u32)> = class.iter().copied().collect();
    let base = q.verts.len() as u32;
    let mid: HashMap<(u32, u32), u32> = class
        .iter()
        .enumerate()
        .map(|(i, &e)| (e, base + i as u32))
        .collect();
    let mut centres: Vec<P2> = Vec::new();
    let mut new_quads: Vec<[u32; 4]> = Vec::new();
    let mut sorted: Vec<usize> = quads.iter().copied().collect();
    sorted.sort_unstable();
    for &k in &sorted {
        let v = q.quads[k];
        let m = |i: usize| mid.get(&ekey(v[i], v[(i + 1) % 4])).copied();
        let split = |i: usize| in_class.contains(&ekey(v[i], v[(i + 1) % 4]));
        match (split(0) && split(2), split(1) && split(3)) {
            (true, true) => {
                let c = base + class.len() as u32 + centres.len() as u32;
                let p = v.map(|i| q.verts[i as usize]);
                centres.push(geom::scale(
                    geom::add(geom::add(p[0], p[1]), geom::add(p[2], p[3])),
                    0.25,
                ));
                let (Some(m0), Some(m1), Some(m2), Some(m3)) = (m(0), m(1), m(2), m(3)) else {
                    return None;
                };
                new_quads.push([v[0], m0, c, m3]);
                new_quads.push([m0, v[1], m1, c]);
                new_quads.push([c, m1, v[2], m2]);
                new_quads.push([m3, c, m2, v[3]]);
            }
            (true, false) | (false, true) => {
                let r = if split(0) { 0 } else { 1 };
                let (Some(ma), Some(mb)) = (m(r), m(r + 2)) else {
                    return None;
                };
                let w = |i: usize| v[(r + i) % 4];
                new_quads.push([w(0), ma, mb, w(3)]);
                new_quads.push([ma, w(1), w(2), mb]);
            }
            // a quad of the chord has its opposite edges in the class by construction
            (false, false) => return None,
        }
    }
    Some(Split {
        base,
        mid,
        centres,
        quads: new_quads,
        replaced: sorted,
    })
}

/// Positions and origins of the new vertices (class edges, then centres), with whether each is on the boundary;
/// None when one cannot be placed exactly on the triangulation.
fn new_vertices(
    tm: &TriMesh,
    ctx: &Context,
    places: &[Place],
    centres: &[P2],
) -> Option<Vec<(P2, Origin, bool)>> {
    let mut interior_pts: Vec<P2> = Vec::new();
    for p in places {
        if let Place::Interior(x) = p {
            interior_pts.push(*x);
        }
    }
    interior_pts.extend_from_slice(centres);
    let located = ctx.locator.locate(&interior_pts);
    // a located point must be where it was asked for (inside the triangulation)
    if located
        .iter()
        .zip(&interior_pts)
        .any(|(&o, &p)| geom::dist(at(tm, o), p) > 1e-9 * tm.h)
    {
        return None;
    }
    let mut located = located.into_iter();
    let mut new_verts: Vec<(P2, Origin, bool)> = Vec::new();
    for p in places {
        let v = match *p {
            Place::LoopVertex(t) => {
                let o = ctx.vertex_origin(t)?;
                (tm.verts[t as usize], o, true)
            }
            Place::LoopEdge(x, y, s) => {
                let o = ctx.edge_origin(x, y, s)?;
                (at(tm, o), o, true)
            }
            Place::Interior(_) => {
                let o = located.next()?;
                (at(tm, o), o, false)
            }
        };
        new_verts.push(v);
    }
    for _ in centres {
        let o = located.next()?;
        new_verts.push((at(tm, o), o, false));
    }
    Some(new_verts)
}

/// Positions of the quad vertices and of the new ones, at the initial geometry and every step.
struct Positions<'a> {
    q: &'a QuadMesh,
    tm: &'a TriMesh,
    steps: &'a [Vec<P2>],
    base: u32,
    new_verts: &'a [(P2, Origin, bool)],
}

impl Positions<'_> {
    /// The position of vertex i at the initial geometry (None) or at step k.
    fn pos(&self, i: u32, k: Option<usize>) -> P2 {
        let (x, o) = if (i as usize) < self.q.verts.len() {
            (self.q.verts[i as usize], self.q.origin[i as usize])
        } else {
            let nv = &self.new_verts[(i - self.base) as usize];
            (nv.0, nv.1)
        };
        match k {
            None => x,
            Some(k) => interpolate(self.tm, o, &self.steps[k]),
        }
    }

    /// The worst scaled Jacobian of some quads over the initial geometry and every step.
    fn worst(&self, qs: &mut dyn Iterator<Item = [u32; 4]>) -> f64 {
        let mut w = f64::INFINITY;
        for quad in qs {
            w = w.min(sj(quad.map(|i| self.pos(i, None))));
            for k in 0..self.steps.len() {
                w = w.min(sj(quad.map(|i| self.pos(i, Some(k)))));
            }
        }
        w
    }
}

/// The scaled Jacobian of a quad, a NaN one (a degenerate quad) counting as the worst.
pub(crate) fn sj(p: [P2; 4]) -> f64 {
    let s = quad_min_sj(p);
    if s.is_nan() {
        f64::NEG_INFINITY
    } else {
        s
    }
}

/// Puts the split into `q`: the new vertices, the new quads in place of the chord's, the new boundary vertices
/// into the loop chains.
fn commit(
    q: &mut QuadMesh,
    quads: &HashSet<usize>,
    new_verts: Vec<(P2, Origin, bool)>,
    split: Split,
) {
    for (x, o, b) in new_verts {
        q.verts.push(x);
        q.origin.push(o);
        q.on_boundary.push(b);
    }
    let mut out: Vec<[u32; 4]> = Vec::with_capacity(q.quads.len() + split.quads.len());
    for (k, quad) in q.quads.iter().enumerate() {
        if !quads.contains(&k) {
            out.push(*quad);
        }
    }
    out.extend(split.quads);
    q.quads = out;
    for l in q.loops.iter_mut() {
        let m = l.len();
        let mut nl = Vec::with_capacity(m + 2);
        for i in 0..m {
            nl.push(l[i]);
            if let Some(&x) = split.mid.get(&ekey(l[i], l[(i + 1) % m])) {
                nl.push(x);
            }
        }
        *l = nl;
    }
}

/// Where the split of boundary quad edge (a, b) on loop `li` goes: of the polyline vertices between a and b that cut
/// the polyline from a to b into parts of 25–75 % of its length, and the polyline's middle, the one whose two new
/// edges stay closest to the polyline (ties: the middle, then the vertex nearest it).
fn boundary_place(q: &QuadMesh, tm: &TriMesh, a: u32, b: u32, li: usize) -> Option<Place> {
    let lp = LoopParam::new(tm, li);
    let n = lp.tloop.len();
    if n < 3 {
        return None;
    }
    let sa = lp.param(tm, q.origin[a as usize])?;
    let sb = lp.param(tm, q.origin[b as usize])?;
    let span = (sb - sa).rem_euclid(n as f64);
    // a quad edge along more than half its loop is not one this split understands
    if span <= 0.0 || span > n as f64 / 2.0 {
        return None;
    }
    // the polyline from a to b: (unwrapped parameter, point)
    let (pa, pb) = (q.verts[a as usize], q.verts[b as usize]);
    let mut path: Vec<(f64, P2)> = vec![(sa, pa)];
    for v in lp.between(sa, sb) {
        let j = lp.index[&v] as f64;
        path.push((sa + (j - sa).rem_euclid(n as f64), tm.verts[v as usize]));
    }
    path.push((sa + span, pb));
    let mut cum = vec![0.0];
    for w in path.windows(2) {
        cum.push(cum[cum.len() - 1] + geom::dist(w[0].1, w[1].1));
    }
    let total = cum[cum.len() - 1];
    if total <= 0.0 {
        return None;
    }
    // the point at half the length (a parameter on one loop edge)
    let half = total / 2.0;
    let i = (1..path.len())
        .find(|&i| cum[i] >= half)
        .unwrap_or(path.len() - 1);
    let g = if cum[i] > cum[i - 1] {
        (half - cum[i - 1]) / (cum[i] - cum[i - 1])
    } else {
        0.5
    };
    let s_mid = path[i - 1].0 + g * (path[i].0 - path[i - 1].0);
    let p_mid = geom::add(
        path[i - 1].1,
        geom::scale(geom::sub(path[i].1, path[i - 1].1), g),
    );
    // deviation of the two halves when the split is at path point k (or at the middle for None)
    let dev = |split: P2, below: &dyn Fn(usize) -> bool| -> f64 {
        let mut d = 0.0f64;
        for k in 1..path.len() - 1 {
            let (x, y) = if below(k) { (pa, split) } else { (split, pb) };
            d = d.max(geom::point_segment_distance(path[k].1, x, y));
        }
        d
    };
    let mut best: (f64, f64, Place) = (
        dev(p_mid, &|k| path[k].0 < s_mid),
        0.0, // the middle wins a tie
        {
            let s = s_mid.rem_euclid(n as f64);
            let j = (s.floor() as usize).min(n - 1);
            Place::LoopEdge(lp.tloop[j], lp.tloop[(j + 1) % n], s - j as f64)
        },
    );
    for k in 1..path.len() - 1 {
        let t = cum[k] / total;
        if !(0.25..=0.75).contains(&t) {
            continue;
        }
        let d = dev(path[k].1, &|x| x < k);
        let off = (t - 0.5).abs();
        if d < best.0 - 1e-9 * tm.h || (d <= best.0 + 1e-9 * tm.h && off < best.1) {
            let j = path[k].0.rem_euclid(n as f64).round() as usize % n;
            best = (d, off, Place::LoopVertex(lp.tloop[j]));
        }
    }
    Some(best.2)
}

fn at(tm: &TriMesh, o: Origin) -> P2 {
    interpolate(tm, o, &tm.verts)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::quadmesh::MIN_CORNER_SJ;
    use crate::quadcover::post::boundary_fit::test_support::{deviation, extracted};

    /// Interior vertices with other than four quads, boundary ones with other than two (corners excluded).
    fn irregular(q: &QuadMesh) -> usize {
        let mut n = vec![0usize; q.verts.len()];
        for quad in &q.quads {
            for &v in quad {
                n[v as usize] += 1;
            }
        }
        let corner: HashSet<u32> = q.corners.iter().copied().collect();
        (0..q.verts.len())
            .filter(|&v| !corner.contains(&(v as u32)))
            .filter(|&v| n[v] != if q.on_boundary[v] { 2 } else { 4 })
            .count()
    }

    /// bracket with boundary weight 50 and soft integers on a uniform triangulation leaves its round ends 0.121 h
    /// off; splitting the chords through the deviating edges brings the boundary to 0.053 h in both tiers, up to
    /// 1.5 area / h² (through the pipeline, with its size field, bracket ends within 0.05 h: tests/http.rs) with no
    /// new irregular vertex, valid quads, loop chains that are quad edges, and every vertex on its origin.
    #[test]
    fn chord_splits_bring_bracket_closer_to_its_boundary() {
        let (mesh, mut q) = extracted("bracket", 50.0, true);
        let b = Budget::unlimited();
        crate::quadcover::post::boundary_fit::fit_boundary(&mut q, &mesh, &[]);
        let (before, irr, nq) = (deviation(&q, &mesh), irregular(&q), q.quads.len());
        assert!(before > 0.05, "nothing to refine: {before:.3} h");
        let chords = refine_chords(&mut q, &mesh, &[], Splits::Strict, &b).expect("in time");
        let after = deviation(&q, &mesh);
        assert!(chords > 0);
        assert!(
            after <= before - 0.05,
            "deviation {before:.3} -> {after:.3} h after {chords} chords, {nq} -> {} quads",
            q.quads.len()
        );
        assert_eq!(irregular(&q), irr, "irregular vertices");
        let area: f64 = (0..q.quads.len()).map(|k| q.quad_area(k)).sum();
        let per_area = q.quads.len() as f64 / (area / (mesh.h * mesh.h));
        assert!(
            q.quads.len() > nq && per_area <= MAX_PER_AREA_TO_FIT,
            "{nq} -> {} quads, {per_area:.2} area / h²",
            q.quads.len()
        );
        q.check_with(MIN_CORNER_SJ).expect("valid quads");
        let edges: HashSet<(u32, u32)> = q
            .quads
            .iter()
            .flat_map(|quad| (0..4).map(move |i| (quad[i], quad[(i + 1) % 4])))
            .collect();
        for l in &q.loops {
            for i in 0..l.len() {
                let (a, b) = (l[i], l[(i + 1) % l.len()]);
                assert!(
                    edges.contains(&(a, b)) || edges.contains(&(b, a)),
                    "loop edge {a}-{b}"
                );
                assert!(q.on_boundary[a as usize]);
            }
        }
        for (v, &o) in q.origin.iter().enumerate() {
            assert!(
                geom::dist(at(&mesh, o), q.verts[v]) < 1e-9 * mesh.h,
                "vertex {v}"
            );
        }
    }

    /// One quad over a pentagon whose bottom polyline dips to (1, −0.2): the chord through the bottom edge is the
    /// quad itself; the split lands on the dip vertex and on the middle of the straight top edge.
    #[test]
    fn a_split_lands_on_the_polyline_vertex_and_on_the_middle_of_a_straight_edge() {
        let path =
            std::env::temp_dir().join(format!("quadmesh_refine_{}.json", std::process::id()));
        std::fs::write(
            &path,
            r#"{"geometry": {"type": "polygon", "outer": [[0, 0], [1, -0.2], [2, 0], [2, 1], [0, 1]]},
                "options": {"target_edge_length": 2.0}}"#,
        )
        .expect("write");
        let (d, tm) = crate::bench::seamless::load_shape(&path).expect("shape");
        let _ = std::fs::remove_file(&path);
        let pv = |i: usize| tm.point_vertex[i];
        let test_ctx = Context::new(&tm);
        let ids = [pv(0), pv(2), pv(3), pv(4)];
        let mut q = QuadMesh {
            verts: ids.iter().map(|&v| tm.verts[v as usize]).collect(),
            quads: vec![[0, 1, 2, 3]],
            origin: ids
                .iter()
                .map(|&v| test_ctx.vertex_origin(v).expect("origin"))
                .collect(),
            loops: vec![vec![0, 1, 2, 3]],
            features: Vec::new(),
            corners: vec![0, 1, 2, 3],
            on_boundary: vec![true; 4],
        };
        assert!(
            deviation(&q, &tm) > crate::quadcover::post::boundary_fit::TOLERANCE,
            "the dip is off the quad edge"
        );
        assert_eq!(
            refine_chords(&mut q, &tm, &[], Splits::Strict, &Budget::unlimited()).expect("in time"),
            1
        );
        assert_eq!(q.quads.len(), 2);
        assert_eq!(q.loops[0].len(), 6);
        let user = |v: u32| d.transform.to_user(q.verts[v as usize]);
        let (m, n) = (q.loops[0][1], q.loops[0][4]);
        let (pm, pn) = (user(m), user(n));
        assert!(geom::dist(pm, [1.0, -0.2]) < 1e-9, "{pm:?}");
        assert!(geom::dist(pn, [1.0, 1.0]) < 1e-9, "{pn:?}");
        assert!(deviation(&q, &tm) < 1e-9);
        q.check_with(MIN_CORNER_SJ).expect("valid quads");
    }
}
