//! Validation of a polygon request into a `PolygonDomain`: normalised coordinates, loops oriented with the domain on
//! their left, feature ends attached to the boundary, corners. Every failure names the field (JSON pointer).

use crate::mesh::geom::{self, Contact, P2};
use crate::problem::{Problem, ProblemKind, Result};
use crate::request::Pt;

/// Maps input coordinates to an internal frame centred on the input with unit half-extent, so that inputs near
/// 1e-300 or 1e300 are computed without underflow or overflow.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transform {
    pub center: P2,
    pub scale: f64,
}

impl Transform {
    pub fn identity() -> Self {
        Transform {
            center: [0.0, 0.0],
            scale: 1.0,
        }
    }
    /// Builds the transform of a set of finite points; Err names the reason when the extent is degenerate.
    pub fn fit(pts: &[P2]) -> std::result::Result<Self, String> {
        let (lo, hi) = geom::bbox(pts.iter().copied());
        let center = [0.5 * lo[0] + 0.5 * hi[0], 0.5 * lo[1] + 0.5 * hi[1]];
        let ext = (0.5 * hi[0] - 0.5 * lo[0]).max(0.5 * hi[1] - 0.5 * lo[1]);
        if !(ext.is_finite()) || ext <= 0.0 {
            return Err("the points have no extent".into());
        }
        let mag = center[0].abs().max(center[1].abs());
        if ext < mag * 1e-12 {
            return Err(format!(
                "the extent ({ext:e}) is below 1e-12 of the coordinates' magnitude ({mag:e}): not representable"
            ));
        }
        Ok(Transform { center, scale: ext })
    }
    pub fn to_internal(&self, p: Pt) -> P2 {
        [
            (p[0] - self.center[0]) / self.scale,
            (p[1] - self.center[1]) / self.scale,
        ]
    }
    pub fn to_user(&self, p: P2) -> Pt {
        [
            p[0] * self.scale + self.center[0],
            p[1] * self.scale + self.center[1],
        ]
    }
}

/// One input loop: point indices in the user's order, and whether that order was reversed to put the domain on
/// the left (outer counter-clockwise, holes clockwise).
#[derive(Debug, Clone)]
pub struct LoopInfo {
    /// JSON pointer of the loop in the request, e.g. `/geometry/holes/1`.
    pub pointer: String,
    /// Point indices (into `PolygonDomain::points`), in the user's order, closing point not repeated.
    pub user_order: Vec<usize>,
    pub reversed: bool,
}

#[derive(Debug, Clone)]
pub struct FeatureInfo {
    pub pointer: String,
    pub points: Vec<usize>,
}

/// A validated polygon domain in internal coordinates.
#[derive(Debug, Clone)]
pub struct PolygonDomain {
    pub transform: Transform,
    /// All input points in `steps` order: outer, holes, features.
    pub points: Vec<P2>,
    /// Outer loop first, then holes.
    pub loops: Vec<LoopInfo>,
    pub features: Vec<FeatureInfo>,
    /// For each loop, the ring with the domain on the left, including feature ends that lie on its segments
    /// (point indices).
    pub rings: Vec<Vec<usize>>,
    /// A point that coincides with an earlier one (a feature end on a boundary vertex) names it here.
    pub same_as: Vec<Option<usize>>,
    /// Per point: is it a corner (turning angle over the threshold, feature end or kink)?
    pub corner: Vec<bool>,
    /// Domain-side angle at each boundary point (radians), NaN for feature points off the boundary.
    pub angle: Vec<f64>,
    pub area: f64,
}

impl PolygonDomain {
    /// The representative point of a point index (after merging coincident points).
    pub fn rep(&self, i: usize) -> usize {
        self.same_as[i].unwrap_or(i)
    }
    /// Corner point indices in input order (each representative once).
    pub fn corner_points(&self) -> Vec<usize> {
        let mut out = Vec::new();
        let mut seen = vec![false; self.points.len()];
        for i in 0..self.points.len() {
            let r = self.rep(i);
            if self.corner[i] && !seen[r] {
                seen[r] = true;
                out.push(r);
            }
        }
        out
    }
}

fn pointer_of_point(loops: &[LoopInfo], feats: &[FeatureInfo], i: usize) -> String {
    for l in loops {
        if let Some(k) = l.user_order.iter().position(|&x| x == i) {
            return format!("{}/{k}", l.pointer);
        }
    }
    for f in feats {
        if let Some(k) = f.points.iter().position(|&x| x == i) {
            return format!("{}/{k}", f.pointer);
        }
    }
    "/geometry".into()
}

fn geo(kind_ptr: &str, reason: String) -> Problem {
    Problem::at(ProblemKind::InvalidGeometry, kind_ptr, reason)
}

/// Drops a repeated closing point of a closed loop.
fn strip_closing(pts: &[Pt]) -> &[Pt] {
    if pts.len() >= 2 && pts[0] == pts[pts.len() - 1] {
        &pts[..pts.len() - 1]
    } else {
        pts
    }
}

/// Turning angle at b (radians, signed, positive for a left turn).
fn turning(a: P2, b: P2, c: P2) -> f64 {
    let u = geom::sub(b, a);
    let v = geom::sub(c, b);
    geom::cross(u, v).atan2(geom::dot(u, v))
}

/// Number of input vertices of a polygon geometry after closing points are dropped.
pub fn polygon_point_count(outer: &[Pt], holes: &[Vec<Pt>], features: &[Vec<Pt>]) -> usize {
    strip_closing(outer).len()
        + holes.iter().map(|h| strip_closing(h).len()).sum::<usize>()
        + features.iter().map(|f| f.len()).sum::<usize>()
}

/// Loops and features as read from the request: every point in request order (outer, holes, features) and the
/// indices of each loop's and each feature's points.
struct Parsed {
    raw: Vec<Pt>,
    loops: Vec<LoopInfo>,
    feats: Vec<FeatureInfo>,
}

/// Where the feature ends stand after they are attached to the boundary.
struct Attachment {
    /// For each loop, the ring with the domain on the left, feature ends on its segments inserted.
    rings: Vec<Vec<usize>>,
    /// A feature end that coincides with an earlier point names it here.
    same_as: Vec<Option<usize>>,
    /// Per point: is it a feature end snapped onto the boundary?
    on_boundary: Vec<bool>,
}

/// A feature end to insert into a ring: (ring, position in ring after which the point is inserted, point).
type Insert = (usize, usize, usize);

/// A ring or feature segment between two point indices.
#[derive(Clone, Copy)]
struct Seg {
    a: usize,
    b: usize,
    owner: usize, // ring index, or rings.len() + feature index
}

/// What the contact checks between segments read: the snapped points, the input's loops and features, and the
/// attachment of the feature ends.
struct Layout<'a> {
    points: &'a [P2],
    loops: &'a [LoopInfo],
    feats: &'a [FeatureInfo],
    att: &'a Attachment,
}

/// Validates a polygon request (outer loop, holes, feature polylines) into a `PolygonDomain`; every failure names
/// the offending field.
pub fn validate_polygon(
    outer: &[Pt],
    holes: &[Vec<Pt>],
    features: &[Vec<Pt>],
    corner_angle_deg: f64,
) -> Result<PolygonDomain> {
    let Parsed {
        raw,
        mut loops,
        feats,
    } = read_input(outer, holes, features)?;
    let transform = Transform::fit(&raw).map_err(|r| geo("/geometry/outer", r))?;
    let mut points: Vec<P2> = raw.iter().map(|&p| transform.to_internal(p)).collect();
    check_repeats(&points, &loops, &feats)?;
    let (area, reversed) = orient_loops(&points, &loops)?;
    let att = attach_feature_ends(&mut points, &loops, &reversed, &feats);
    check_contacts(&Layout {
        points: &points,
        loops: &loops,
        feats: &feats,
        att: &att,
    })?;
    check_nesting(&points, &loops, &feats, &att.rings)?;
    let (corner, angle) = corners_and_angles(&points, &feats, &att, corner_angle_deg);

    for (l, r) in loops.iter_mut().zip(reversed) {
        l.reversed = r;
    }
    let Attachment { rings, same_as, .. } = att;
    Ok(PolygonDomain {
        transform,
        points,
        loops,
        features: feats,
        rings,
        same_as,
        corner,
        angle,
        area,
    })
}

/// Step 1: finite numbers and counts; collects the loops' points, then the features' points.
fn read_input(outer: &[Pt], holes: &[Vec<Pt>], features: &[Vec<Pt>]) -> Result<Parsed> {
    let mut raw: Vec<Pt> = Vec::new();
    let loops = read_loops(outer, holes, &mut raw)?;
    let feats = read_features(features, &mut raw)?;
    Ok(Parsed { raw, loops, feats })
}

/// Refuses a non-finite coordinate, naming the point under `ptr`.
fn check_finite(ptr: &str, pts: &[Pt]) -> Result<()> {
    for (i, p) in pts.iter().enumerate() {
        if !p[0].is_finite() || !p[1].is_finite() {
            return Err(geo(
                &format!("{ptr}/{i}"),
                "coordinates must be finite numbers".into(),
            ));
        }
    }
    Ok(())
}

/// The outer loop and the holes (closing points dropped), each with at least 3 distinct finite points, appended
/// to `raw`.
fn read_loops(outer: &[Pt], holes: &[Vec<Pt>], raw: &mut Vec<Pt>) -> Result<Vec<LoopInfo>> {
    let mut loops = Vec::new();
    let mut loop_src: Vec<(String, &[Pt])> =
        vec![("/geometry/outer".to_string(), strip_closing(outer))];
    for (k, h) in holes.iter().enumerate() {
        loop_src.push((format!("/geometry/holes/{k}"), strip_closing(h)));
    }
    for (ptr, pts) in &loop_src {
        check_finite(ptr, pts)?;
        let mut distinct: Vec<Pt> = pts.to_vec();
        distinct.sort_by(|a, b| a.partial_cmp(b).unwrap_or(std::cmp::Ordering::Equal));
        distinct.dedup();
        if distinct.len() < 3 {
            return Err(geo(
                ptr,
                format!(
                    "a loop needs at least 3 distinct points, it has {}",
                    distinct.len()
                ),
            ));
        }
        let start = raw.len();
        raw.extend_from_slice(pts);
        loops.push(LoopInfo {
            pointer: ptr.clone(),
            user_order: (start..raw.len()).collect(),
            reversed: false,
        });
    }
    Ok(loops)
}

/// The feature polylines, each with at least 2 finite points, appended to `raw`.
fn read_features(features: &[Vec<Pt>], raw: &mut Vec<Pt>) -> Result<Vec<FeatureInfo>> {
    let mut feats = Vec::new();
    for (k, f) in features.iter().enumerate() {
        let ptr = format!("/geometry/features/{k}");
        check_finite(&ptr, f)?;
        if f.len() < 2 {
            return Err(geo(
                &ptr,
                format!(
                    "a feature polyline needs at least 2 points, it has {}",
                    f.len()
                ),
            ));
        }
        let start = raw.len();
        raw.extend_from_slice(f);
        feats.push(FeatureInfo {
            pointer: ptr,
            points: (start..raw.len()).collect(),
        });
    }
    Ok(feats)
}

/// Step 2: refuses a point repeated within a loop, and a zero-length feature segment.
fn check_repeats(points: &[P2], loops: &[LoopInfo], feats: &[FeatureInfo]) -> Result<()> {
    for l in loops {
        let mut idx: Vec<usize> = l.user_order.clone();
        idx.sort_by(|&a, &b| {
            points[a]
                .partial_cmp(&points[b])
                .unwrap_or(std::cmp::Ordering::Equal)
        });
        for w in idx.windows(2) {
            if points[w[0]] == points[w[1]] {
                let (a, b) = (w[0].min(w[1]), w[0].max(w[1]));
                return Err(geo(
                    &pointer_of_point(loops, feats, b),
                    format!(
                        "repeats the point {} of the same loop",
                        pointer_of_point(loops, feats, a)
                    ),
                ));
            }
        }
    }
    for f in feats {
        for w in f.points.windows(2) {
            if points[w[0]] == points[w[1]] {
                return Err(geo(
                    &pointer_of_point(loops, feats, w[1]),
                    "repeats the previous point (zero-length segment)".into(),
                ));
            }
        }
    }
    Ok(())
}

/// Step 3: refuses a loop of zero area; returns the domain's area and, per loop, whether its order must be
/// reversed to put the domain on its left (outer counter-clockwise, holes clockwise).
fn orient_loops(points: &[P2], loops: &[LoopInfo]) -> Result<(f64, Vec<bool>)> {
    let loop_pts = |l: &LoopInfo| -> Vec<P2> { l.user_order.iter().map(|&i| points[i]).collect() };
    let mut area = 0.0;
    let mut reversed = vec![false; loops.len()];
    for (k, l) in loops.iter().enumerate() {
        let lp = loop_pts(l);
        let a = geom::loop_area(&lp);
        // zero area: every fan triangle is flat (a bow tie has zero signed area but crosses itself:
        // check_contacts)
        let fan: f64 = (1..lp.len() - 1)
            .map(|i| geom::orient(lp[0], lp[i], lp[i + 1]).abs())
            .sum();
        if fan <= 1e-14 {
            return Err(geo(&l.pointer, "the loop encloses zero area".into()));
        }
        // outer counter-clockwise, holes clockwise: domain on the left
        reversed[k] = if k == 0 { a < 0.0 } else { a > 0.0 };
        area += if k == 0 { a.abs() } else { -a.abs() };
    }
    Ok((area, reversed))
}

/// Step 4: feature ends on the boundary snapped onto it (within a small tolerance) and inserted into the rings;
/// feature ends that coincide with a boundary vertex or another feature end are merged into it.
fn attach_feature_ends(
    points: &mut [P2],
    loops: &[LoopInfo],
    reversed: &[bool],
    feats: &[FeatureInfo],
) -> Attachment {
    let n = points.len();
    let mut att = Attachment {
        rings: oriented_rings(loops, reversed),
        same_as: vec![None; n],
        on_boundary: vec![false; n],
    };
    let inserts = snap_feature_ends(points, feats, &mut att);
    merge_feature_ends(points, feats, &mut att.same_as);
    insert_into_rings(points, &mut att.rings, inserts);
    att
}

/// Each loop's points in the order that puts the domain on the left.
fn oriented_rings(loops: &[LoopInfo], reversed: &[bool]) -> Vec<Vec<usize>> {
    loops
        .iter()
        .enumerate()
        .map(|(k, l)| {
            let mut r = l.user_order.clone();
            if reversed[k] {
                r.reverse();
            }
            r
        })
        .collect()
}

/// The ring segment nearest to p: (distance, ring, segment's position in the ring).
fn nearest_ring_segment(points: &[P2], rings: &[Vec<usize>], p: P2) -> Option<(f64, usize, usize)> {
    let mut best: Option<(f64, usize, usize)> = None;
    for (r, ring) in rings.iter().enumerate() {
        for s in 0..ring.len() {
            let (a, b) = (points[ring[s]], points[ring[(s + 1) % ring.len()]]);
            let d = geom::point_segment_distance(p, a, b);
            if best.is_none_or(|bst| d < bst.0) {
                best = Some((d, r, s));
            }
        }
    }
    best
}

/// Moves each feature end within the tolerance of the boundary onto it: onto a ring vertex (merged with it) or
/// exactly onto a segment (returned as an insertion into that ring).
fn snap_feature_ends(
    points: &mut [P2],
    feats: &[FeatureInfo],
    att: &mut Attachment,
) -> Vec<Insert> {
    let tol = 1e-9;
    let mut inserts: Vec<Insert> = Vec::new();
    for f in feats {
        for &e in [f.points[0], f.points[f.points.len() - 1]].iter() {
            let best = nearest_ring_segment(points, &att.rings, points[e]);
            if let Some((d, r, s)) = best {
                if d <= tol {
                    let ring = &att.rings[r];
                    let (ia, ib) = (ring[s], ring[(s + 1) % ring.len()]);
                    if geom::dist(points[e], points[ia]) <= tol {
                        att.same_as[e] = Some(ia);
                        points[e] = points[ia];
                    } else if geom::dist(points[e], points[ib]) <= tol {
                        att.same_as[e] = Some(ib);
                        points[e] = points[ib];
                    } else {
                        // project exactly onto the segment
                        let (a, b) = (points[ia], points[ib]);
                        let ab = geom::sub(b, a);
                        let t = geom::dot(geom::sub(points[e], a), ab) / geom::dot(ab, ab);
                        points[e] = geom::lerp(a, b, t);
                        inserts.push((r, s, e));
                    }
                    att.on_boundary[e] = true;
                }
            }
        }
    }
    inserts
}

/// Merges feature ends that share a point with an earlier feature end.
fn merge_feature_ends(points: &[P2], feats: &[FeatureInfo], same_as: &mut [Option<usize>]) {
    for f in feats {
        for &e in [f.points[0], f.points[f.points.len() - 1]].iter() {
            if same_as[e].is_some() {
                continue;
            }
            for g in feats {
                for &o in [g.points[0], g.points[g.points.len() - 1]].iter() {
                    if o < e && points[o] == points[e] {
                        same_as[e] = Some(same_as[o].unwrap_or(o));
                    }
                }
            }
        }
    }
}

/// Inserts feature ends into the rings, several on one segment sorted along it.
fn insert_into_rings(points: &[P2], rings: &mut [Vec<usize>], mut inserts: Vec<Insert>) {
    inserts.sort_by(|x, y| {
        (x.0, x.1).cmp(&(y.0, y.1)).then_with(|| {
            let a = points[rings[x.0][x.1]];
            geom::dist(points[x.2], a)
                .partial_cmp(&geom::dist(points[y.2], a))
                .unwrap_or(std::cmp::Ordering::Equal)
        })
    });
    for r in 0..rings.len() {
        let mine: Vec<&Insert> = inserts.iter().filter(|x| x.0 == r).collect();
        if mine.is_empty() {
            continue;
        }
        let old = rings[r].clone();
        let mut ring = Vec::with_capacity(old.len() + mine.len());
        let mut m = 0;
        for (s, &p) in old.iter().enumerate() {
            ring.push(p);
            while m < mine.len() && mine[m].1 == s {
                ring.push(mine[m].2);
                m += 1;
            }
        }
        rings[r] = ring;
    }
}

/// Every ring segment, then every feature segment.
fn segments(rings: &[Vec<usize>], feats: &[FeatureInfo]) -> Vec<Seg> {
    let nr = rings.len();
    let mut segs: Vec<Seg> = Vec::new();
    for (r, ring) in rings.iter().enumerate() {
        for s in 0..ring.len() {
            segs.push(Seg {
                a: ring[s],
                b: ring[(s + 1) % ring.len()],
                owner: r,
            });
        }
    }
    for (k, f) in feats.iter().enumerate() {
        for w in f.points.windows(2) {
            segs.push(Seg {
                a: w[0],
                b: w[1],
                owner: nr + k,
            });
        }
    }
    segs
}

/// Step 5: checks every contact between ring and feature segments; the first forbidden one is refused.
fn check_contacts(layout: &Layout) -> Result<()> {
    let segs = segments(&layout.att.rings, layout.feats);
    let points = layout.points;
    let seg_pts: Vec<(P2, P2)> = segs.iter().map(|s| (points[s.a], points[s.b])).collect();
    let mut err: Option<Problem> = None;
    geom::candidate_pairs(&seg_pts, |i, j| {
        match layout.contact_problem(segs[i], segs[j]) {
            Some(p) => {
                err = Some(p);
                false
            }
            None => true,
        }
    });
    if let Some(e) = err {
        return Err(e);
    }
    Ok(())
}

/// How a contact reads in a message.
fn contact_verb(c: Contact) -> &'static str {
    match c {
        Contact::Proper => "crosses",
        Contact::Overlap => "overlaps",
        _ => "touches",
    }
}

impl Layout<'_> {
    /// The representative point of a point index.
    fn rep(&self, i: usize) -> usize {
        self.att.same_as[i].unwrap_or(i)
    }

    /// Names the segment by its first user point in the user's order.
    fn seg_pointer(&self, s: &Seg) -> String {
        let (a, b) = (s.a, s.b);
        if s.owner < self.att.rings.len() {
            let l = &self.loops[s.owner];
            let ia = l.user_order.iter().position(|&x| x == a);
            let ib = l.user_order.iter().position(|&x| x == b);
            match (ia, ib) {
                (Some(x), Some(y)) => {
                    let len = l.user_order.len();
                    let first = if (x + 1) % len == y { x } else { y };
                    format!("{}/{first}", l.pointer)
                }
                (Some(x), None) | (None, Some(x)) => format!("{}/{x}", l.pointer),
                _ => l.pointer.clone(),
            }
        } else {
            pointer_of_point(self.loops, self.feats, a.min(b))
        }
    }

    /// The problem with the contact of segments s and t, None when they do not meet or meet as allowed.
    fn contact_problem(&self, s: Seg, t: Seg) -> Option<Problem> {
        let (points, nr, on_boundary) = (self.points, self.att.rings.len(), &self.att.on_boundary);
        let c = geom::segment_contact(points[s.a], points[s.b], points[t.a], points[t.b]);
        if c == Contact::None {
            return None;
        }
        let shared: Vec<usize> = [self.rep(s.a), self.rep(s.b)]
            .into_iter()
            .filter(|&x| x == self.rep(t.a) || x == self.rep(t.b))
            .collect();
        let (ps, pt) = (self.seg_pointer(&s), self.seg_pointer(&t));
        if c == Contact::Touch && shared.len() == 1 {
            // contact at a shared vertex: adjacent segments of one polyline, or a feature end on the boundary
            // or on another feature's end; a contact at any other shared point is impossible for a touch
            let v = shared[0];
            let is_feature_end = |x: usize| {
                self.feats.iter().any(|f| {
                    self.rep(f.points[0]) == x || self.rep(f.points[f.points.len() - 1]) == x
                })
            };
            let same_owner = s.owner == t.owner;
            if same_owner || is_feature_end(v) || on_boundary[v] {
                // two different loops may not share a vertex
                if s.owner < nr && t.owner < nr && s.owner != t.owner {
                    return Some(geo(&ps, format!("loop touches {} at a shared point", pt)));
                }
                return None;
            }
        }
        if c == Contact::Touch && shared.is_empty() {
            // a feature end lying on a boundary segment it was attached to is allowed (inserted into the ring)
            let attached = |f: &Seg, g: &Seg| {
                f.owner >= nr && g.owner < nr && (on_boundary[f.a] || on_boundary[f.b]) && {
                    let e = if on_boundary[f.a] { f.a } else { f.b };
                    geom::point_segment_distance(points[e], points[g.a], points[g.b]) == 0.0
                }
            };
            if attached(&s, &t) || attached(&t, &s) {
                return None;
            }
        }
        let kind = if s.owner < nr && t.owner < nr {
            if s.owner == t.owner {
                "the loop is self-intersecting"
            } else {
                "loops may not cross or touch"
            }
        } else if s.owner >= nr && t.owner >= nr {
            "features may not cross each other"
        } else {
            "a feature may meet the boundary only at its end points"
        };
        Some(
            geo(&ps, format!("{kind}: segment {} {}", contact_verb(c), pt))
                .with_error(pt.clone(), format!("{} segment {ps}", contact_verb(c))),
        )
    }
}

/// Step 6: nesting: holes inside the outer loop and outside each other; features inside the domain.
fn check_nesting(
    points: &[P2],
    loops: &[LoopInfo],
    feats: &[FeatureInfo],
    rings: &[Vec<usize>],
) -> Result<()> {
    let nr = rings.len();
    let ring_pts: Vec<Vec<P2>> = rings
        .iter()
        .map(|r| r.iter().map(|&i| points[i]).collect())
        .collect();
    for k in 1..nr {
        let p = points[loops[k].user_order[0]];
        if !geom::point_in_loop(p, &ring_pts[0]) {
            return Err(geo(
                &loops[k].pointer,
                "the hole lies outside the outer loop".into(),
            ));
        }
        for m in 1..nr {
            if m != k && geom::point_in_loop(p, &ring_pts[m]) {
                return Err(geo(
                    &loops[k].pointer,
                    format!("the hole lies inside {}", loops[m].pointer),
                ));
            }
        }
    }
    let inside_domain = |p: P2| -> bool {
        geom::point_in_loop(p, &ring_pts[0])
            && !(1..nr).any(|m| geom::point_in_loop(p, &ring_pts[m]))
    };
    for f in feats {
        for w in f.points.windows(2) {
            let mid = geom::lerp(points[w[0]], points[w[1]], 0.5);
            if !inside_domain(mid) {
                return Err(geo(
                    &pointer_of_point(loops, feats, w[0]),
                    "the feature leaves the domain (outside the outer loop or inside a hole)"
                        .into(),
                ));
            }
        }
    }
    Ok(())
}

/// Step 7: per point, whether it is a corner (turning over the threshold, feature end, feature end on the
/// boundary) and its domain-side angle on the boundary (NaN elsewhere).
fn corners_and_angles(
    points: &[P2],
    feats: &[FeatureInfo],
    att: &Attachment,
    corner_angle_deg: f64,
) -> (Vec<bool>, Vec<f64>) {
    let n = points.len();
    let thr = (corner_angle_deg + 1e-3).to_radians();
    let mut corner = vec![false; n];
    let mut angle = vec![f64::NAN; n];
    for ring in &att.rings {
        let m = ring.len();
        for s in 0..m {
            let (a, b, c) = (
                points[ring[(s + m - 1) % m]],
                points[ring[s]],
                points[ring[(s + 1) % m]],
            );
            let t = turning(a, b, c);
            angle[ring[s]] = std::f64::consts::PI - t;
            if t.abs() > thr {
                corner[ring[s]] = true;
            }
        }
    }
    for f in feats {
        let m = f.points.len();
        corner[f.points[0]] = true;
        corner[f.points[m - 1]] = true;
        for s in 1..m - 1 {
            let t = turning(
                points[f.points[s - 1]],
                points[f.points[s]],
                points[f.points[s + 1]],
            );
            if t.abs() > thr {
                corner[f.points[s]] = true;
            }
        }
    }
    for i in 0..n {
        if let Some(r) = att.same_as[i] {
            if corner[i] {
                corner[r] = true;
            }
        }
    }
    for ring in &att.rings {
        for &i in ring {
            if att.on_boundary[i] {
                corner[i] = true;
            }
        }
    }
    (corner, angle)
}

#[cfg(test)]
mod tests {
    use super::*;
    fn sq() -> Vec<Pt> {
        vec![[0., 0.], [10., 0.], [10., 10.], [0., 10.]]
    }
    #[test]
    fn square_has_four_corners() {
        let d = validate_polygon(&sq(), &[], &[], 30.0).expect("valid");
        assert_eq!(d.corner_points().len(), 4);
        assert!((d.area * d.transform.scale.powi(2) - 100.0).abs() < 1e-9);
    }
    #[test]
    fn reversed_outer_is_fixed() {
        let mut o = sq();
        o.reverse();
        let d = validate_polygon(&o, &[], &[], 30.0).expect("valid");
        assert!(d.loops[0].reversed);
        assert!(
            geom::loop_area(&d.rings[0].iter().map(|&i| d.points[i]).collect::<Vec<_>>()) > 0.0
        );
    }
    #[test]
    fn bowtie_is_refused_with_pointer() {
        let o = vec![[0., 0.], [10., 10.], [10., 0.], [0., 10.]];
        let e = validate_polygon(&o, &[], &[], 30.0).unwrap_err();
        assert_eq!(e.kind, ProblemKind::InvalidGeometry);
        assert!(e.errors[0].pointer.starts_with("/geometry/outer/"));
    }
    #[test]
    fn feature_end_on_boundary_is_inserted() {
        let f = vec![vec![[5., 0.], [5., 5.]]];
        let d = validate_polygon(&sq(), &[], &f, 30.0).expect("valid");
        assert_eq!(d.rings[0].len(), 5);
        assert!(d.corner[4] && d.corner[5]);
    }
    #[test]
    fn hole_outside_and_crossing() {
        let h = vec![vec![[20., 20.], [21., 20.], [21., 21.]]];
        let e = validate_polygon(&sq(), &h, &[], 30.0).unwrap_err();
        assert_eq!(e.errors[0].pointer, "/geometry/holes/0");
        let h = vec![vec![[5., 5.], [15., 5.], [15., 6.]]];
        let e = validate_polygon(&sq(), &h, &[], 30.0).unwrap_err();
        assert!(e.detail.contains("cross"), "{}", e.detail);
    }
    #[test]
    fn arc_steps_of_30_deg_are_not_corners() {
        let pts: Vec<Pt> = (0..12)
            .map(|k| {
                let a = (k as f64) * std::f64::consts::PI / 6.0;
                [a.cos(), a.sin()]
            })
            .collect();
        let d = validate_polygon(&pts, &[], &[], 30.0).expect("valid");
        assert_eq!(d.corner_points().len(), 0);
    }
}
