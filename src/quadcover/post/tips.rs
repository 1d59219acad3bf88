//! Tip splits: a quad alone at a sharp boundary corner, split into three. At a corner of angle θ that keeps one quad
//! the seamless map is a power map (z^(π/2θ)), so the first grid line crosses the wedge several h from the tip and
//! the tip quad T-X-I-Y runs along both sides of the wedge with short inner edges: on corpus seeds 0–199 of the three
//! families it was the worst-ratio quad of 18 of the 22 sampled meshes above an edge ratio of 10 (the edge ratio of
//! a quad is its longest edge over its shortest).
//!
//! The split puts M1 on the boundary between T and X and M2 between Y and T (on the polyline, exact origins), a new
//! interior vertex C between them and I, and replaces the quad by T-M1-C-M2, M1-X-I-C and C-I-Y-M2. Its inner edges
//! X-I and I-Y stay, so the neighbours are untouched; the corner keeps its angle and its one quad; C has three quads
//! and I one more. M1 and M2 go at the fractions `ALONG` of their sides (each side on its own) wherever the new
//! boundary edges keep within max(`MUST_FIT`·h, the old edge's deviation); for each pair C starts at the best of
//! `TOWARDS` and a pattern search moves it to the best worst scaled Jacobian, scaled down where the edge ratio passes
//! `RATIO`. Of the pairs whose quads keep a scaled Jacobian of min(`MIN_SJ`, the quad's before) at the initial
//! geometry and every step, the one with the least worst edge ratio is taken when that is at most `GAIN` × the
//! quad's; a new tip quad may split again (`ROUNDS`). The interior smoothing follows, and the quality slides after
//! it may not stretch a quad past an edge ratio of 4 (`boundary_fit`, SLIDE_MAX_RATIO).

use crate::mesh::geom::{self, P2};
use crate::mesh::locate::interpolate;
use crate::mesh::quadmesh::QuadMesh;
use crate::mesh::trimesh::TriMesh;
use crate::quadcover::post::boundary_fit::{loop_point, LoopParam, MUST_FIT};
use crate::quadcover::post::refine::{sj, Context};
use crate::quality::edge_ratio;

/// Edge ratio above which a tip quad is split. A split costs two irregular vertices (C, and I's extra edge), so it is
/// spent at 1.5 × the aim of 4: at 4 the shared shape sawtooth_20deg went from 10 to 30 irregular vertices for a
/// max ratio of 5.75 → 4.67, and on corpus seeds 0–199 of the three families 6 leaves the same 14 meshes above 10.
const RATIO: f64 = 6.0;
/// A split is taken when its worst edge ratio is at most this fraction of the quad's.
const GAIN: f64 = 0.75;
/// Smallest scaled Jacobian the three new quads may have (or the tip quad's before, if lower: a sharp tip's own
/// corner is sin θ in any quad).
const MIN_SJ: f64 = 0.3;
/// How far below the bound the new quads may fall: the tip corner keeps its angle, but M1 and M2 are placed through
/// their triangulation origins, which moves that corner's scaled Jacobian by up to ~1e-7.
const SJ_SLACK: f64 = 1e-6;
/// Where M1 and M2 go: these fractions of the arc length from T to X and, independently, from T to Y (a tip quad
/// is often skewed, one side several times the other).
const ALONG: [f64; 5] = [0.3, 0.4, 0.5, 0.6, 0.7];
/// Where C goes: these fractions of the way from the midpoint of M1 and M2 to I.
const TOWARDS: [f64; 4] = [0.2, 0.35, 0.5, 0.65];
/// Steps of the pattern search for C (each halving the step where no move helps).
const SEARCH_HALVINGS: usize = 16;
/// How many times a tip may split (each new tip quad is half as long).
const ROUNDS: usize = 3;

type Origin = (u32, [f64; 3]);

/// Splits the tip quads of `q` (see the module doc); `steps`: per step, per vertex of `tm`. Returns the number of
/// splits.
pub fn split_tips(q: &mut QuadMesh, tm: &TriMesh, steps: &[Vec<P2>]) -> usize {
    let mut ctx: Option<Context> = None;
    let mut splits = 0;
    for _ in 0..ROUNDS {
        let tips = tip_quads(q);
        if tips.is_empty() {
            break;
        }
        let ctx = ctx.get_or_insert_with(|| Context::new(tm));
        let mut split = 0;
        for tip in tips {
            if q.quads[tip.k] != tip.found {
                continue;
            }
            if let Some(s) = best_split(q, tm, steps, ctx, &tip) {
                commit(q, &tip, s);
                split += 1;
            }
        }
        splits += split;
        if split == 0 {
            break;
        }
    }
    splits
}

/// A tip quad: quad k = [t, x, i, y] (counter-clockwise from the tip), whose edges t-x and y-t are consecutive
/// edges of loop `li`.
struct Tip {
    k: usize,
    quad: [u32; 4],
    li: usize,
    /// Quad k as it was found (a split before it in the same round may have replaced it).
    found: [u32; 4],
}

/// The quads alone at a boundary vertex with both its loop edges in them and an edge ratio above `RATIO`.
fn tip_quads(q: &QuadMesh) -> Vec<Tip> {
    let nv = q.verts.len();
    let mut count = vec![0u32; nv];
    let mut quad_of = vec![u32::MAX; nv];
    for (k, quad) in q.quads.iter().enumerate() {
        for &v in quad {
            count[v as usize] += 1;
            quad_of[v as usize] = k as u32;
        }
    }
    let on_feature: std::collections::HashSet<(u32, u32)> = q
        .features
        .iter()
        .flat_map(|f| f.windows(2).map(|w| (w[0].min(w[1]), w[0].max(w[1]))))
        .collect();
    let mut out = Vec::new();
    for (li, l) in q.loops.iter().enumerate() {
        let m = l.len();
        if m < 4 {
            continue;
        }
        for j in 0..m {
            let t = l[j];
            if count[t as usize] != 1 {
                continue;
            }
            let k = quad_of[t as usize] as usize;
            let Some(r) = q.quads[k].iter().position(|&v| v == t) else {
                continue;
            };
            let quad = [0, 1, 2, 3].map(|i| q.quads[k][(r + i) % 4]);
            let (prev, next) = (l[(j + m - 1) % m], l[(j + 1) % m]);
            let loop_edges =
                (quad[1] == next && quad[3] == prev) || (quad[1] == prev && quad[3] == next);
            let feature = [(quad[0], quad[1]), (quad[3], quad[0])]
                .iter()
                .any(|&(a, b)| on_feature.contains(&(a.min(b), a.max(b))));
            if loop_edges && !feature && edge_ratio(quad.map(|v| q.verts[v as usize])) > RATIO {
                out.push(Tip {
                    k,
                    quad,
                    li,
                    found: q.quads[k],
                });
            }
        }
    }
    out
}

/// The new vertices of a split: M1, M2 (on the loop) and C (interior), with their origins.
struct Split {
    verts: [(P2, Origin); 3],
}

/// The split of a tip quad with the least worst edge ratio among the candidates that pass (module doc), if it
/// lowers the quad's ratio by `GAIN`.
fn best_split(
    q: &QuadMesh,
    tm: &TriMesh,
    steps: &[Vec<P2>],
    ctx: &Context,
    tip: &Tip,
) -> Option<Split> {
    let lp = LoopParam::new(tm, tip.li);
    let n = lp.tloop.len() as f64;
    if n < 3.0 {
        return None;
    }
    let [t, x, i, y] = tip.quad.map(|v| v as usize);
    let (st, sx, sy) = (
        lp.param(tm, q.origin[t])?,
        lp.param(tm, q.origin[x])?,
        lp.param(tm, q.origin[y])?,
    );
    let old = tip.quad.map(|v| q.verts[v as usize]);
    let ratio_before = edge_ratio(old);
    let sj_before = worst_sj(tm, steps, &[tip.quad.map(|v| q.origin[v as usize])], &[old]);
    let bound = MIN_SJ.min(sj_before) - SJ_SLACK;
    let dev_x = deviation(tm, &lp, old[0], old[1], st, sx);
    let dev_y = deviation(tm, &lp, old[3], old[0], sy, st);
    let mut best: Option<(f64, Split)> = None;
    let limit_x = (MUST_FIT * tm.h).max(dev_x);
    let limit_y = (MUST_FIT * tm.h).max(dev_y);
    // the places of M1 (side t-x) and M2 (side y-t) within the deviation limits
    let mut sides: [Vec<(P2, Origin)>; 2] = [Vec::new(), Vec::new()];
    for f in ALONG {
        let s1 = arc_param(tm, &lp, st, sx, f)?;
        let (m1, o1) = loop_point(tm, &lp, &ctx.vertex_origin, &ctx.tri_on, s1)?;
        if deviation(tm, &lp, old[0], m1, st, s1).max(deviation(tm, &lp, m1, old[1], s1, sx))
            <= limit_x
        {
            sides[0].push((m1, o1));
        }
        let s2 = arc_param(tm, &lp, st, sy, f)?;
        let (m2, o2) = loop_point(tm, &lp, &ctx.vertex_origin, &ctx.tri_on, s2)?;
        if deviation(tm, &lp, m2, old[0], s2, st).max(deviation(tm, &lp, old[3], m2, sy, s2))
            <= limit_y
        {
            sides[1].push((m2, o2));
        }
    }
    for (&(m1, o1), &(m2, o2)) in sides[0]
        .iter()
        .flat_map(|a| sides[1].iter().map(move |b| (a, b)))
    {
        let (pt, px, pi, py) = (old[0], old[1], old[2], old[3]);
        let (ot, ox, oi, oy) = (q.origin[t], q.origin[x], q.origin[i], q.origin[y]);
        // C at c: the worst scaled Jacobian and the worst edge ratio of the three quads, and C's origin
        let eval = |c: P2| -> Option<(f64, f64, Origin)> {
            let oc = *ctx.locator.locate(&[c]).first()?;
            if geom::dist(interpolate(tm, oc, &tm.verts), c) > 1e-9 * tm.h {
                return None;
            }
            let quads = [[pt, m1, c, m2], [m1, px, pi, c], [c, pi, py, m2]];
            let origins = [[ot, o1, oc, o2], [o1, ox, oi, oc], [oc, oi, oy, o2]];
            let ratio = quads.iter().map(|&p| edge_ratio(p)).fold(0.0, f64::max);
            Some((worst_sj(tm, steps, &origins, &quads), ratio, oc))
        };
        let mid = geom::scale(geom::add(m1, m2), 0.5);
        // the search's objective: the worst scaled Jacobian, scaled down where the worst edge ratio passes RATIO
        let score = |(sj, ratio, _): (f64, f64, Origin)| sj * (RATIO / ratio).min(1.0);
        let Some((mut c, mut at)) = TOWARDS
            .iter()
            .map(|&w| geom::lerp(mid, pi, w))
            .filter_map(|c| eval(c).map(|e| (c, e)))
            .max_by(|a, b| score(a.1).total_cmp(&score(b.1)))
        else {
            continue;
        };
        // a pattern search for the C with the best score
        let mut step = 0.25 * geom::dist(mid, pi);
        for _ in 0..SEARCH_HALVINGS {
            let mut moved = false;
            for d in [[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]] {
                let p = geom::add(c, geom::scale(d, step));
                if let Some(e) = eval(p) {
                    if score(e) > score(at) {
                        (c, at, moved) = (p, e, true);
                    }
                }
            }
            if !moved {
                step *= 0.5;
            }
        }
        let (sj, ratio, oc) = at;
        if sj >= bound && best.as_ref().is_none_or(|(r, _)| ratio < *r) {
            best = Some((
                ratio,
                Split {
                    verts: [(m1, o1), (m2, o2), (c, oc)],
                },
            ));
        }
    }
    best.filter(|(r, _)| *r <= GAIN * ratio_before)
        .map(|(_, s)| s)
}

/// The worst scaled Jacobian of quads (positions `at`, origins `origins`) at the initial geometry and every step; a
/// NaN counts as the worst.
fn worst_sj(tm: &TriMesh, steps: &[Vec<P2>], origins: &[[Origin; 4]], at: &[[P2; 4]]) -> f64 {
    let mut w = at.iter().map(|&p| sj(p)).fold(f64::INFINITY, f64::min);
    for s in steps {
        for o in origins {
            w = w.min(sj(o.map(|o| interpolate(tm, o, s))));
        }
    }
    w
}

/// The largest distance of the loop vertices strictly between parameters s0 and s1 from the segment a-b.
fn deviation(tm: &TriMesh, lp: &LoopParam, a: P2, b: P2, s0: f64, s1: f64) -> f64 {
    lp.between(s0, s1)
        .iter()
        .map(|&j| geom::point_segment_distance(tm.verts[j as usize], a, b))
        .fold(0.0, f64::max)
}

/// The loop parameter at fraction f of the polyline's arc length from parameter s0 to s1, walking the shorter way
/// round.
fn arc_param(tm: &TriMesh, lp: &LoopParam, s0: f64, s1: f64, f: f64) -> Option<f64> {
    let n = lp.tloop.len();
    let nf = n as f64;
    let fwd = (s1 - s0).rem_euclid(nf);
    let (from, span, dir) = if fwd <= nf / 2.0 {
        (s0, fwd, 1.0)
    } else {
        (s0, nf - fwd, -1.0)
    };
    if span <= 0.0 {
        return None;
    }
    let at = |s: f64| -> P2 {
        let s = s.rem_euclid(nf);
        let j = (s.floor() as usize) % n;
        let g = s - s.floor();
        let (a, b) = (lp.tloop[j], lp.tloop[(j + 1) % n]);
        geom::lerp(tm.verts[a as usize], tm.verts[b as usize], g)
    };
    // the breakpoints: the two ends and the loop vertices between them, as offsets from `from`
    let mut offs = vec![0.0];
    let first = if dir > 0.0 {
        from.floor() + 1.0 - from
    } else {
        from - from.ceil() + 1.0
    };
    let mut o = if first <= 1e-12 { 1.0 } else { first };
    while o < span {
        offs.push(o);
        o += 1.0;
    }
    offs.push(span);
    let pts: Vec<P2> = offs.iter().map(|&o| at(from + dir * o)).collect();
    let total: f64 = pts.windows(2).map(|w| geom::dist(w[0], w[1])).sum();
    let goal = f * total;
    let mut run = 0.0;
    for (w, o) in pts.windows(2).zip(offs.windows(2)) {
        let d = geom::dist(w[0], w[1]);
        if run + d >= goal && d > 0.0 {
            let g = (goal - run) / d;
            return Some((from + dir * (o[0] + g * (o[1] - o[0]))).rem_euclid(nf));
        }
        run += d;
    }
    None
}

/// Puts a split into `q`: M1, M2 and C, the three quads in place of the tip quad, M1 and M2 into the loop chain.
fn commit(q: &mut QuadMesh, tip: &Tip, s: Split) {
    let base = q.verts.len() as u32;
    let (m1, m2, c) = (base, base + 1, base + 2);
    for (k, (p, o)) in s.verts.into_iter().enumerate() {
        q.verts.push(p);
        q.origin.push(o);
        q.on_boundary.push(k < 2);
    }
    let [t, x, i, y] = tip.quad;
    q.quads[tip.k] = [t, m1, c, m2];
    q.quads.push([m1, x, i, c]);
    q.quads.push([c, i, y, m2]);
    if let Some(l) = q.loops.get_mut(tip.li) {
        let m = l.len();
        let mut nl = Vec::with_capacity(m + 2);
        for j in 0..m {
            let (a, b) = (l[j], l[(j + 1) % m]);
            nl.push(a);
            if (a, b) == (t, x) || (a, b) == (x, t) {
                nl.push(m1);
            } else if (a, b) == (t, y) || (a, b) == (y, t) {
                nl.push(m2);
            }
        }
        *l = nl;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::quadcover::post::boundary_fit::{self, test_support};
    use crate::quality::quad_min_sj;

    fn worst_ratio(q: &QuadMesh) -> f64 {
        q.quads
            .iter()
            .map(|quad| edge_ratio(quad.map(|i| q.verts[i as usize])))
            .fold(0.0, f64::max)
    }

    #[test]
    fn tip_quads_of_sharp_corners_split_into_three_and_the_mesh_stays_valid() {
        for name in [
            "dart_10deg",
            "star5_tip20",
            "sawtooth_20deg",
            "airfoil_naca0012",
        ] {
            let (tm, mut q) = test_support::extracted(name, 1.0, true);
            boundary_fit::fit_boundary(&mut q, &tm, &[]);
            let before = (
                q.quads.len(),
                q.verts.len(),
                worst_ratio(&q),
                q.corners.clone(),
            );
            let inverted = |q: &QuadMesh| {
                q.quads
                    .iter()
                    .filter(|quad| quad_min_sj(quad.map(|i| q.verts[i as usize])) <= 0.0)
                    .count()
            };
            let inverted_before = inverted(&q);
            let tips = tip_quads(&q).len();
            assert!(tips > 0, "{name}: a tip quad above ratio {RATIO}");
            let splits = split_tips(&mut q, &tm, &[]);
            assert!(splits > 0, "{name}: no tip split");
            assert_eq!(q.quads.len(), before.0 + 2 * splits);
            assert_eq!(q.verts.len(), before.1 + 3 * splits);
            assert!(
                worst_ratio(&q) < before.2,
                "{name}: the worst ratio did not fall"
            );
            assert_eq!(q.corners, before.3, "{name}: the corners stay");
            // the raw extraction has inverted quads that the smoothing later fixes; a split adds none
            assert!(
                inverted(&q) <= inverted_before,
                "{name}: a split inverted a quad"
            );
            test_support::assert_on_origins(&q, &tm);
            // every loop chain is a closed chain of boundary quad edges
            let mut edges = std::collections::HashSet::new();
            for quad in &q.quads {
                for i in 0..4 {
                    edges.insert((
                        quad[i].min(quad[(i + 1) % 4]),
                        quad[i].max(quad[(i + 1) % 4]),
                    ));
                }
            }
            for l in &q.loops {
                for i in 0..l.len() {
                    let (a, b) = (l[i], l[(i + 1) % l.len()]);
                    assert!(
                        edges.contains(&(a.min(b), a.max(b))),
                        "{name}: loop edge {a}-{b}"
                    );
                    assert!(q.on_boundary[a as usize]);
                }
            }
            assert!(
                test_support::deviation(&q, &tm) < 0.05,
                "{name}: off the boundary"
            );
        }
    }
}
