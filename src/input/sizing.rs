//! Local quad size (docs/design.md §6, thin parts): a size field L(x) ≤ h from the boundary, so that quadcover refines
//! where one size h cannot fit the input:
//! - small holes: a loop shorter than SMALL_LOOP·h gets L ≤ perimeter/SMALL_LOOP at its vertices;
//! - short chains: two corners less than h apart along the boundary get L ≤ that length (down to MIN_CHAIN_FRACTION·h);
//! - thickness: a boundary point whose inward normal meets the boundary again at distance t < THIN·h gets
//!   L ≤ t/THIN, so that the part has at least THIN quads across before rounding (and one after); the two sides of
//!   a wedge (an acute corner whose sides both reach WEDGE_MIN_SIDE·h) are not a thin part;
//! - curvature: a polyline vertex on a curve of radius R gets L ≤ √(8·SAGITTA·h·R), so that a quad edge there cuts
//!   the curve by at most SAGITTA·h.
//!
//! - requested sizes (`options.sizes`): a point with a radius, or a curve sampled every half size (each sample a
//!   point source whose radius adds half the spacing, so the whole curve is covered), each with its own grading.
//!
//! The field is graded, L(x) = min_s (L_s + g_s·max(0, |x − x_s| − r_s)) ≤ h (g_s = GRADE and r_s = 0 for the
//! sources above), and bounded below by MIN_FRACTION·h. It is evaluated through a grid of cells of size h, each
//! listing the sources whose influence reaches it.

use crate::budget::Budget;
use crate::mesh::geom::{self, P2};
use crate::problem::{Problem, ProblemKind, Result};
use std::collections::HashMap;

/// An acute corner whose sides both run at least this many h to the next corner is a wedge whose sides are not a
/// thin part (the corner takes one quad, and the field turns across the wedge); a shorter one (a lip between two
/// nearby corners) is a thin part like any other, so its quads shrink towards the tip (corpus seeds 0–999: 968 →
/// 969 on the boundary, 2 won, 1 lost; the 30 shapes' meshes unchanged). Every acute corner as a thin part meshed
/// more of the flip failures but took dart_10deg from 33 ms to 1.6 s and sliver_wedge to 1.32 area/h². A rule on
/// the wedge's width where its shorter side ends (at least h) gave 972, but refined the whole of a 1:128 sliver
/// triangle (tests/hostile.rs): 10 s → 118 s to its fallback.
const WEDGE_MIN_SIDE: f64 = 1.0;
/// Quads across a thin part before rounding.
const THIN: f64 = 1.6;
/// Growth of the size per unit distance.
const GRADE: f64 = 0.3;
/// Smallest size, in h.
pub const MIN_FRACTION: f64 = 0.05;
/// Smallest size at the ends of a short chain, in h: below `MIN_FRACTION`, since the two corners of a chain must be
/// distinct integer points of the grid map. With the 0.05 h floor, corpus sections whose notches clip an edge
/// (chains of 0.016–0.06 h between two corners) kept a flipped triangle at the chain in 18 of 1000; at the chain's
/// own length 8 of them mesh (seeds 0–999: 945 → 952 valid on the boundary).
const MIN_CHAIN_FRACTION: f64 = 0.01;
/// Smallest size of the search's own sources (local refinement around flips, boundary re-runs), in h: below
/// `MIN_FRACTION` like a short chain's, for trouble at a feature far below h (a 0.18 h lip whose tip already sits at
/// the floor kept its flip through every refinement retry, the retries changing nothing). The search keeps its
/// sources at `MIN_FRACTION` until it has found no mesh that way (`pipeline::strategy`, the deep round).
pub const MIN_REFINED_FRACTION: f64 = MIN_CHAIN_FRACTION;
/// Largest sagitta (in h) of a quad edge along a curved boundary, below the 0.05 h a mesh on the boundary keeps.
const SAGITTA: f64 = 0.04;
/// Quads around a small hole.
const SMALL_LOOP: f64 = 6.0;
/// Boundary samples per h for the thickness rays.
const SAMPLES_PER_H: f64 = 3.0;
/// Cell entries the requested sources may make at most (about 80 MB of indices): bounds the memory of sizes whose
/// radius covers the part many times over, which the quad estimate allows when the size is close to h.
const MAX_REQUESTED_CELL_ENTRIES: u64 = 20_000_000;

#[derive(Debug, Clone)]
pub struct SizeField {
    h: f64,
    sources: Vec<Source>,
    cells: HashMap<(i64, i64), Vec<u32>>,
    /// Whether requested sizes are among the sources (the triangulation then refines its interior to the field).
    requested: bool,
}

/// A size source: L = size within `radius` of `at`, growing by `grade` per unit distance beyond.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Source {
    pub at: P2,
    pub size: f64,
    pub radius: f64,
    pub grade: f64,
}

impl Source {
    /// A point source of the field's own rules (radius 0, GRADE).
    fn auto((at, size): (P2, f64)) -> Source {
        Source {
            at,
            size,
            radius: 0.0,
            grade: GRADE,
        }
    }

    fn at(&self, p: P2) -> f64 {
        self.size + self.grade * (geom::dist(p, self.at) - self.radius).max(0.0)
    }
}

/// A requested size in internal units: a point (with its radius) or a polyline (closed when a loop).
pub enum Requested<'a> {
    Point(P2),
    Curve { points: &'a [P2], closed: bool },
}

/// The point sources of requested sizes (internal units), `size` clamped to [MIN_FRACTION·h, h]: a curve is
/// sampled every half size, each sample covering half the spacing more than the radius.
pub fn requested_sources(
    place: &Requested<'_>,
    size: f64,
    radius: f64,
    grade: f64,
    h: f64,
) -> Vec<Source> {
    let size = clamp(size, h);
    let src = |at: P2, radius: f64| Source {
        at,
        size,
        radius,
        grade,
    };
    match *place {
        Requested::Point(p) => vec![src(p, radius)],
        Requested::Curve { points, closed } => {
            let spacing = 0.5 * size;
            let n = points.len();
            let segs = if closed { n } else { n.saturating_sub(1) };
            let mut out = Vec::new();
            if n == 1 || segs == 0 {
                out.extend(points.iter().map(|&p| src(p, radius)));
            }
            for i in 0..segs {
                let (a, b) = (points[i], points[(i + 1) % n]);
                let k = ((geom::dist(a, b) / spacing).ceil() as usize).max(1);
                let last = if !closed && i + 1 == segs { k } else { k - 1 };
                for j in 0..=last {
                    out.push(src(
                        geom::lerp(a, b, j as f64 / k as f64),
                        radius + 0.5 * spacing,
                    ));
                }
            }
            out
        }
    }
}

/// One closed boundary loop: its points in order and which of them are corners.
pub struct Ring<'a> {
    pub points: &'a [P2],
    pub corner: &'a [bool],
}

impl Ring<'_> {
    /// Length along the ring from corner i to the next corner forwards (or backwards).
    fn side_to_corner(&self, i: usize, forwards: bool) -> f64 {
        let n = self.points.len();
        let mut len = 0.0;
        let mut j = i;
        for _ in 0..n {
            let k = if forwards {
                (j + 1) % n
            } else {
                (j + n - 1) % n
            };
            len += geom::dist(self.points[j], self.points[k]);
            j = k;
            if self.corner[j] {
                break;
            }
        }
        len
    }

    /// Point i and the signed angle the ring turns by there (left turns positive).
    fn turn(&self, i: usize) -> (P2, f64) {
        let n = self.points.len();
        let (a, b, c) = (
            self.points[(i + n - 1) % n],
            self.points[i],
            self.points[(i + 1) % n],
        );
        let (u, v) = (geom::sub(b, a), geom::sub(c, b));
        (b, geom::cross(u, v).atan2(geom::dot(u, v)))
    }
}

impl SizeField {
    /// The uniform field L = h.
    pub fn uniform(h: f64) -> SizeField {
        SizeField {
            h,
            sources: Vec::new(),
            cells: HashMap::new(),
            requested: false,
        }
    }

    /// The field of closed boundary rings (domain on the left of each), with `extra` sources (point, size) and the
    /// `requested` sources (`requested_sources`).
    pub fn from_rings(
        rings: &[Ring<'_>],
        h: f64,
        extra: &[(P2, f64)],
        requested: &[Source],
        budget: &Budget,
    ) -> Result<SizeField> {
        let mut sources: Vec<(P2, f64)> = extra
            .iter()
            .map(|&(p, l)| (p, l.clamp(MIN_REFINED_FRACTION * h, h)))
            .collect();
        small_loop_sources(rings, h, &mut sources);
        short_chain_sources(rings, h, &mut sources);
        thickness_sources(rings, h, budget, &mut sources)?;
        curvature_sources(rings, h, &mut sources);
        let mut sources: Vec<Source> = sources.into_iter().map(Source::auto).collect();
        let n_auto = sources.len();
        sources.extend(requested.iter().filter(|s| s.size < h).copied());
        let mut f = SizeField {
            h,
            requested: requested.iter().any(|s| s.size < h),
            sources,
            cells: HashMap::new(),
        };
        // cells outside the rings' box (one cell of margin) are never asked for: a requested source far away or
        // with a large radius lists only the cells it can matter in (the automatic sources stay as they were)
        let (blo, bhi) = geom::bbox(rings.iter().flat_map(|r| r.points.iter().copied()));
        let (blo, bhi) = (f.cell(blo), f.cell(bhi));
        let mut ranges = Vec::with_capacity(f.sources.len());
        let mut requested_entries = 0u64;
        for (i, s) in f.sources.iter().enumerate() {
            let (p, l) = (s.at, s.size);
            let reach = (h - l) / s.grade + s.radius;
            let (mut lo, mut hi) = (
                f.cell([p[0] - reach, p[1] - reach]),
                f.cell([p[0] + reach, p[1] + reach]),
            );
            if i >= n_auto {
                if blo.0 <= bhi.0 {
                    lo = (lo.0.max(blo.0 - 1), lo.1.max(blo.1 - 1));
                    hi = (hi.0.min(bhi.0 + 1), hi.1.min(bhi.1 + 1));
                }
                let n = ((hi.0 - lo.0 + 1).max(0) as u64)
                    .saturating_mul((hi.1 - lo.1 + 1).max(0) as u64);
                requested_entries = requested_entries.saturating_add(n);
            }
            ranges.push((lo, hi));
        }
        if requested_entries > MAX_REQUESTED_CELL_ENTRIES {
            return Err(Problem::at(
                ProblemKind::TooLarge,
                "/options/sizes",
                "the local sizes reach too far for their count (radii or gradings that cover the part many times over); use fewer entries, smaller radii or sizes further below h",
            ));
        }
        for (i, &(lo, hi)) in ranges.iter().enumerate() {
            for cx in lo.0..=hi.0 {
                for cy in lo.1..=hi.1 {
                    f.cells.entry((cx, cy)).or_default().push(i as u32);
                }
            }
        }
        Ok(f)
    }

    fn cell(&self, p: P2) -> (i64, i64) {
        (
            (p[0] / self.h).floor() as i64,
            (p[1] / self.h).floor() as i64,
        )
    }

    /// L(x), in (MIN_FRACTION·h, h].
    pub fn at(&self, p: P2) -> f64 {
        let mut l = self.h;
        if let Some(list) = self.cells.get(&self.cell(p)) {
            for &i in list {
                l = l.min(self.sources[i as usize].at(p));
            }
        }
        l
    }

    /// Whether the field is smaller than h anywhere.
    pub fn is_uniform(&self) -> bool {
        self.sources.is_empty()
    }

    pub fn n_sources(&self) -> usize {
        self.sources.len()
    }

    /// Whether requested sizes (`options.sizes`) shape the field.
    pub fn has_requested(&self) -> bool {
        self.requested
    }

    /// The quad size h the field is bounded by.
    pub fn h(&self) -> f64 {
        self.h
    }

    /// `from_rings` of (points, corner flags) pairs.
    fn from_owned_rings(
        rings: &[(Vec<P2>, Vec<bool>)],
        h: f64,
        extra: &[(P2, f64)],
        requested: &[Source],
        budget: &Budget,
    ) -> Result<SizeField> {
        let rs: Vec<Ring<'_>> = rings
            .iter()
            .map(|(p, c)| Ring {
                points: p,
                corner: c,
            })
            .collect();
        SizeField::from_rings(&rs, h, extra, requested, budget)
    }

    /// The field of a polygon domain's rings (corners as the domain defines them).
    pub fn for_domain(
        d: &crate::input::domain::PolygonDomain,
        h: f64,
        extra: &[(P2, f64)],
        requested: &[Source],
        budget: &Budget,
    ) -> Result<SizeField> {
        let rings: Vec<(Vec<P2>, Vec<bool>)> = d
            .rings
            .iter()
            .map(|r| {
                (
                    r.iter().map(|&i| d.points[i]).collect(),
                    r.iter()
                        .map(|&i| d.corner[d.rep(i)] || d.corner[i])
                        .collect(),
                )
            })
            .collect();
        SizeField::from_owned_rings(&rings, h, extra, requested, budget)
    }

    /// The field of a mesh's boundary loops, as per-vertex sizes (empty when uniform).
    pub fn for_mesh(
        tm: &crate::mesh::trimesh::TriMesh,
        extra: &[(P2, f64)],
        requested: &[Source],
        budget: &Budget,
    ) -> Result<Vec<f64>> {
        let rings: Vec<(Vec<P2>, Vec<bool>)> = tm
            .loops
            .iter()
            .enumerate()
            .map(|(li, l)| {
                let mut l = l.clone();
                if tm.loop_reversed.get(li).copied().unwrap_or(false) {
                    l.reverse();
                }
                (
                    l.iter().map(|&v| tm.verts[v as usize]).collect(),
                    l.iter().map(|&v| tm.corner[v as usize]).collect(),
                )
            })
            .collect();
        let f = SizeField::from_owned_rings(&rings, tm.h, extra, requested, budget)?;
        Ok(if f.is_uniform() {
            Vec::new()
        } else {
            tm.verts.iter().map(|&p| f.at(p)).collect()
        })
    }
}

/// Curved boundaries: a polyline vertex (not a corner) that turns by φ between segments of mean length l lies on
/// a curve of radius R ≈ l/φ; a quad edge of length L there cuts the curve by its sagitta L²/(8R), so L ≤
/// √(8·SAGITTA·h·R) keeps it within SAGITTA·h of the input.
fn curvature_sources(rings: &[Ring<'_>], h: f64, out: &mut Vec<(P2, f64)>) {
    for r in rings {
        let n = r.points.len();
        for i in 0..n {
            if r.corner[i] {
                continue;
            }
            let (b, turn) = r.turn(i);
            let phi = turn.abs();
            if phi <= 1e-9 {
                continue;
            }
            let (a, c) = (r.points[(i + n - 1) % n], r.points[(i + 1) % n]);
            let radius = 0.5 * (geom::dist(a, b) + geom::dist(b, c)) / phi;
            let l = (8.0 * SAGITTA * h * radius).sqrt();
            if l < h {
                out.push((b, clamp(l, h)));
            }
        }
    }
}

fn clamp(l: f64, h: f64) -> f64 {
    l.clamp(MIN_FRACTION * h, h)
}

/// A loop shorter than SMALL_LOOP·h (a small hole) needs at least SMALL_LOOP quads around it: L ≤ perimeter/SMALL_LOOP
/// at its vertices.
fn small_loop_sources(rings: &[Ring<'_>], h: f64, out: &mut Vec<(P2, f64)>) {
    for r in rings {
        let n = r.points.len();
        let per: f64 = (0..n)
            .map(|i| geom::dist(r.points[i], r.points[(i + 1) % n]))
            .sum();
        if n >= 3 && per < SMALL_LOOP * h {
            for &p in r.points {
                out.push((p, clamp(per / SMALL_LOOP, h)));
            }
        }
    }
}

/// Two corners closer than h along a ring (a step, a notch, a short chamfer) are both quad vertices: L ≤ the chain
/// length between them, at both.
fn short_chain_sources(rings: &[Ring<'_>], h: f64, out: &mut Vec<(P2, f64)>) {
    for r in rings {
        let n = r.points.len();
        let corners: Vec<usize> = (0..n).filter(|&i| r.corner[i]).collect();
        if n < 3 || corners.len() < 2 {
            continue;
        }
        for (k, &i) in corners.iter().enumerate() {
            let j = corners[(k + 1) % corners.len()];
            let mut len = 0.0;
            let mut x = i;
            while x != j && len < h {
                let y = (x + 1) % n;
                len += geom::dist(r.points[x], r.points[y]);
                x = y;
            }
            if len < h {
                let l = len.clamp(MIN_CHAIN_FRACTION * h, h);
                out.push((r.points[i], l));
                out.push((r.points[j], l));
            }
        }
    }
}

/// Sources where the inward normal of a boundary point meets the boundary again within THIN·h.
fn thickness_sources(
    rings: &[Ring<'_>],
    h: f64,
    budget: &Budget,
    out: &mut Vec<(P2, f64)>,
) -> Result<()> {
    // segments in a grid of cells of size h
    let mut segs: Vec<(P2, P2)> = Vec::new();
    // per segment: (ring, index in the ring)
    let mut seg_at: Vec<(usize, usize)> = Vec::new();
    for (ri, r) in rings.iter().enumerate() {
        let n = r.points.len();
        for i in 0..n {
            segs.push((r.points[i], r.points[(i + 1) % n]));
            seg_at.push((ri, i));
        }
    }
    let key = |p: P2| ((p[0] / h).floor() as i64, (p[1] / h).floor() as i64);
    let mut grid: HashMap<(i64, i64), Vec<u32>> = HashMap::new();
    for (k, &(a, b)) in segs.iter().enumerate() {
        let (lo, hi) = (
            key([a[0].min(b[0]), a[1].min(b[1])]),
            key([a[0].max(b[0]), a[1].max(b[1])]),
        );
        if (hi.0 - lo.0 + 1) * (hi.1 - lo.1 + 1) > 1_000_000 {
            continue; // a segment far longer than h: its own samples still find the others
        }
        for cx in lo.0..=hi.0 {
            for cy in lo.1..=hi.1 {
                grid.entry((cx, cy)).or_default().push(k as u32);
            }
        }
    }
    // acute corners (domain angle β < 90°) with both sides at least WEDGE_MIN_SIDE·h long: the sides of a wedge
    // are not a thin part (the corner takes one quad)
    let mut wedges: Vec<(usize, usize, P2, f64)> = Vec::new();
    for (ri, r) in rings.iter().enumerate() {
        let n = r.points.len();
        for i in 0..n {
            if !r.corner[i] || n < 3 {
                continue;
            }
            let (b, turn) = r.turn(i);
            let beta = std::f64::consts::PI - turn;
            if beta < std::f64::consts::FRAC_PI_2
                && r.side_to_corner(i, true).min(r.side_to_corner(i, false)) >= WEDGE_MIN_SIDE * h
            {
                wedges.push((ri, i, b, (0.5 * beta).sin()));
            }
        }
    }
    // a ray from one side of a wedge to the other: both segments within WEDGE_SIDE segments of its corner, along
    // its ring, and the width consistent with the opening
    const WEDGE_SIDE: usize = 4;
    let in_wedge = |k: usize, s: usize, p: P2, t: f64| {
        let near = |seg: usize, ri: usize, ci: usize| {
            let (r, i) = seg_at[seg];
            let n = rings[ri].points.len();
            // segment i joins points i and i + 1: its distance from corner ci in segments
            r == ri && {
                let fwd = (ci + n - i) % n; // corner after the segment
                let back = (i + n - ci) % n; // corner before the segment
                fwd <= WEDGE_SIDE || back <= WEDGE_SIDE
            }
        };
        wedges.iter().any(|&(ri, ci, c, sn)| {
            near(k, ri, ci) && near(s, ri, ci) && geom::dist(p, c) * 2.0 * sn <= 1.5 * t
        })
    };
    let reach = THIN * h;
    let cells = (reach / h).ceil() as i64;
    let mut count = 0usize;
    for (k, &(a, b)) in segs.iter().enumerate() {
        let len = geom::dist(a, b);
        if len <= 0.0 {
            continue;
        }
        let d = [(b[0] - a[0]) / len, (b[1] - a[1]) / len];
        let normal = [-d[1], d[0]]; // domain on the left
        let m = ((len * SAMPLES_PER_H / h).ceil() as usize).max(1);
        for j in 0..m {
            count += 1;
            if count % 4096 == 0 {
                budget.check(crate::budget::Stage::Sizing)?;
            }
            let p = geom::lerp(a, b, (j as f64 + 0.5) / m as f64);
            let c = key(p);
            let mut best = f64::INFINITY;
            let mut best_seg = usize::MAX;
            for cx in c.0 - cells..=c.0 + cells {
                for cy in c.1 - cells..=c.1 + cells {
                    let Some(list) = grid.get(&(cx, cy)) else {
                        continue;
                    };
                    for &s in list {
                        if s as usize == k {
                            continue;
                        }
                        let (q0, q1) = segs[s as usize];
                        if let Some(t) = ray_hit(p, normal, q0, q1) {
                            // the far side of a thin part faces back: its direction runs against this one
                            let e = geom::sub(q1, q0);
                            if geom::dot(e, d) < 0.0 && t < best {
                                best = t;
                                best_seg = s as usize;
                            }
                        }
                    }
                }
            }
            if best < reach && !in_wedge(k, best_seg, p, best) {
                // at the wall and across the part (its middle)
                let l = clamp(best / THIN, h);
                out.push((p, l));
                out.push((geom::add(p, geom::scale(normal, 0.5 * best)), l));
            }
        }
    }
    Ok(())
}

/// Distance t > 0 along the ray p + t·dir to the segment [a, b], if it meets it.
fn ray_hit(p: P2, dir: P2, a: P2, b: P2) -> Option<f64> {
    let e = geom::sub(b, a);
    let den = geom::cross(dir, e);
    if den.abs() < 1e-300 {
        return None;
    }
    let ap = geom::sub(a, p);
    let t = geom::cross(ap, e) / den;
    let s = geom::cross(ap, dir) / den;
    (t > 1e-12 && (0.0..=1.0).contains(&s)).then_some(t)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ring(points: &[P2]) -> (Vec<P2>, Vec<bool>) {
        (points.to_vec(), vec![true; points.len()])
    }

    /// The field of rings (points, corner flags) at h = 1.
    fn field(rings: &[(&[P2], &[bool])]) -> SizeField {
        let rs: Vec<Ring<'_>> = rings
            .iter()
            .map(|&(points, corner)| Ring { points, corner })
            .collect();
        SizeField::from_rings(&rs, 1.0, &[], &[], &Budget::unlimited()).expect("field")
    }

    /// A 0.02 h chain between two corners (a step clipping the top edge) gets its own length at both corners,
    /// below the 0.05 h floor of the other rules; its grading reaches h within (1 − 0.02)/GRADE.
    #[test]
    fn a_chain_shorter_than_the_floor_gets_its_own_length() {
        let (p, c) = ring(&[
            [0.0, 0.0],
            [10.0, 0.0],
            [10.0, 10.0],
            [5.0, 10.0],
            [5.0, 10.02],
            [0.0, 10.02],
        ]);
        let f = field(&[(&p, &c)]);
        for corner in [[5.0, 10.0], [5.0, 10.02]] {
            let l = f.at(corner);
            assert!((l - 0.02).abs() < 1e-9, "size {l} at {corner:?}");
        }
        assert!((f.at([5.0, 9.0]) - (0.02 + GRADE)).abs() < 1e-9);
        assert_eq!(f.at([5.0, 5.0]), 1.0);
    }

    #[test]
    fn a_wide_square_is_uniform_and_a_thin_strip_is_refined() {
        let (p, c) = ring(&[[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]]);
        let f = field(&[(&p, &c)]);
        assert!(f.is_uniform());
        assert_eq!(f.at([5.0, 5.0]), 1.0);
        // a 10 x 0.5 strip at h = 1: 0.5 / THIN across
        let (p, c) = ring(&[[0.0, 0.0], [10.0, 0.0], [10.0, 0.5], [0.0, 0.5]]);
        let f = field(&[(&p, &c)]);
        // sources every h/SAMPLES_PER_H along the walls and the middle
        let l = f.at([5.0, 0.25]);
        let want = 0.5 / THIN;
        assert!(
            l >= want - 1e-9 && l <= want + GRADE * 0.5 / SAMPLES_PER_H + 1e-9,
            "size in the strip {l}"
        );
    }

    #[test]
    fn a_requested_curve_holds_its_size_along_it_and_grades_by_its_rate() {
        let (o, oc) = ring(&[[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]]);
        let rs = [Ring {
            points: &o,
            corner: &oc,
        }];
        let line = [[2.0, 5.0], [8.0, 5.0]];
        let curve = Requested::Curve {
            points: &line,
            closed: false,
        };
        let req = requested_sources(&curve, 0.2, 0.5, 0.4, 1.0);
        let f = SizeField::from_rings(&rs, 1.0, &[], &req, &Budget::unlimited()).expect("field");
        assert!(f.has_requested());
        // anywhere on the curve and within the radius: the size asked for
        for x in [2.0, 3.33, 5.0, 7.9] {
            assert!((f.at([x, 5.0]) - 0.2).abs() < 1e-12, "on the curve at {x}");
            assert!(
                (f.at([x, 5.5]) - 0.2).abs() < 1e-12,
                "within the radius at {x}"
            );
        }
        // beyond: s + g·(d − r), at most a quarter of the sample spacing less
        let l = f.at([5.0, 6.5]);
        let want = 0.2 + 0.4 * 1.0;
        assert!(
            l <= want + 1e-12 && l >= want - 0.4 * 0.25 * 0.2,
            "graded {l}"
        );
        assert_eq!(f.at([5.0, 9.9]), 1.0);
        // a point source outside the rings reaches inside
        let p = requested_sources(&Requested::Point([-1.0, 5.0]), 0.2, 0.0, 0.3, 1.0);
        let f = SizeField::from_rings(&rs, 1.0, &[], &p, &Budget::unlimited()).expect("field");
        assert!((f.at([0.5, 5.0]) - (0.2 + 0.3 * 1.5)).abs() < 1e-12);
    }

    #[test]
    fn requested_sizes_covering_the_part_many_times_over_are_refused() {
        let (o, oc) = ring(&[[0.0, 0.0], [200.0, 0.0], [200.0, 200.0], [0.0, 200.0]]);
        let rs = [Ring {
            points: &o,
            corner: &oc,
        }];
        let curve = Requested::Curve {
            points: &o,
            closed: true,
        };
        // 3200 samples, each listing the 40,000 cells of the part
        let req = requested_sources(&curve, 0.5, 1e9, 0.3, 1.0);
        let e =
            SizeField::from_rings(&rs, 1.0, &[], &req, &Budget::unlimited()).expect_err("refused");
        assert_eq!(e.errors[0].pointer, "/options/sizes");
        // one point with the same radius lists each cell once
        let p = requested_sources(&Requested::Point([1e6, 0.0]), 0.5, 1e9, 0.3, 1.0);
        let f = SizeField::from_rings(&rs, 1.0, &[], &p, &Budget::unlimited()).expect("field");
        assert_eq!(f.at([100.0, 100.0]), 0.5);
    }

    #[test]
    fn a_small_hole_is_refined_and_the_field_grades() {
        let (o, oc) = ring(&[[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]]);
        // a hole of perimeter 1.2 at h = 1 (clockwise: domain on the left)
        let (p, c) = ring(&[[5.0, 5.0], [5.0, 5.3], [5.3, 5.3], [5.3, 5.0]]);
        let f = field(&[(&o, &oc), (&p, &c)]);
        let l = f.at([5.0, 5.0]);
        assert!((l - 1.2 / SMALL_LOOP).abs() < 1e-12, "size at the hole {l}");
        // graded: at distance d the size is at most L + GRADE d, and h far away
        assert!(f.at([5.0, 4.0]) <= l + GRADE + 1e-12);
        assert_eq!(f.at([0.5, 9.5]), 1.0);
    }
}
