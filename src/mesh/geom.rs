//! Small exact-sign geometry: orientation, segment contact, point in polygon, areas.

pub type P2 = [f64; 2];

/// Twice the signed area of (a, b, c), exact sign (adaptive precision).
pub fn orient(a: P2, b: P2, c: P2) -> f64 {
    robust::orient2d(
        robust::Coord { x: a[0], y: a[1] },
        robust::Coord { x: b[0], y: b[1] },
        robust::Coord { x: c[0], y: c[1] },
    )
}

pub fn sub(a: P2, b: P2) -> P2 {
    [a[0] - b[0], a[1] - b[1]]
}
pub fn add(a: P2, b: P2) -> P2 {
    [a[0] + b[0], a[1] + b[1]]
}
pub fn scale(a: P2, s: f64) -> P2 {
    [a[0] * s, a[1] * s]
}
pub fn dot(a: P2, b: P2) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}
pub fn cross(a: P2, b: P2) -> f64 {
    a[0] * b[1] - a[1] * b[0]
}
/// The length of a: √(x² + y²) where the squares neither overflow nor underflow (every length inside the
/// pipeline's normalised frame), `hypot` elsewhere (raw input coordinates up to f64's range). `hypot` everywhere
/// took 5–6 % of a typical request's time.
pub fn norm(a: P2) -> f64 {
    let s = a[0] * a[0] + a[1] * a[1];
    if s.is_finite() && s >= f64::MIN_POSITIVE {
        s.sqrt()
    } else {
        a[0].hypot(a[1])
    }
}
pub fn dist(a: P2, b: P2) -> f64 {
    norm(sub(a, b))
}
pub fn lerp(a: P2, b: P2, t: f64) -> P2 {
    [a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t]
}

/// Signed area of a closed loop (positive when counter-clockwise).
pub fn loop_area(pts: &[P2]) -> f64 {
    let n = pts.len();
    let mut s = 0.0;
    for i in 0..n {
        let a = pts[i];
        let b = pts[(i + 1) % n];
        s += a[0] * b[1] - a[1] * b[0];
    }
    0.5 * s
}

/// Even-odd point-in-polygon test against one closed loop.
pub fn point_in_loop(p: P2, pts: &[P2]) -> bool {
    let n = pts.len();
    let mut inside = false;
    let mut j = n - 1;
    for i in 0..n {
        let (a, b) = (pts[i], pts[j]);
        if (a[1] > p[1]) != (b[1] > p[1]) {
            let x = a[0] + (p[1] - a[1]) * (b[0] - a[0]) / (b[1] - a[1]);
            if p[0] < x {
                inside = !inside;
            }
        }
        j = i;
    }
    inside
}

/// Distance from p to segment ab.
pub fn point_segment_distance(p: P2, a: P2, b: P2) -> f64 {
    let ab = sub(b, a);
    let l2 = dot(ab, ab);
    if l2 == 0.0 {
        return dist(p, a);
    }
    let t = (dot(sub(p, a), ab) / l2).clamp(0.0, 1.0);
    dist(p, lerp(a, b, t))
}

/// How two closed segments meet.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Contact {
    None,
    /// Interiors cross at one point.
    Proper,
    /// They share exactly one point, an endpoint of at least one of them.
    Touch,
    /// Collinear and sharing more than one point.
    Overlap,
}

fn on_segment(a: P2, b: P2, p: P2) -> bool {
    // p collinear with ab assumed
    p[0] >= a[0].min(b[0])
        && p[0] <= a[0].max(b[0])
        && p[1] >= a[1].min(b[1])
        && p[1] <= a[1].max(b[1])
}

pub fn segment_contact(a: P2, b: P2, c: P2, d: P2) -> Contact {
    let o1 = orient(a, b, c);
    let o2 = orient(a, b, d);
    let o3 = orient(c, d, a);
    let o4 = orient(c, d, b);
    if o1 == 0.0 && o2 == 0.0 {
        // collinear: project on the dominant axis
        let ax = if (b[0] - a[0]).abs() >= (b[1] - a[1]).abs() {
            0
        } else {
            1
        };
        let (s0, s1) = (a[ax].min(b[ax]), a[ax].max(b[ax]));
        let (t0, t1) = (c[ax].min(d[ax]), c[ax].max(d[ax]));
        let lo = s0.max(t0);
        let hi = s1.min(t1);
        return if lo < hi {
            Contact::Overlap
        } else if lo == hi {
            Contact::Touch
        } else {
            Contact::None
        };
    }
    if ((o1 > 0.0 && o2 < 0.0) || (o1 < 0.0 && o2 > 0.0))
        && ((o3 > 0.0 && o4 < 0.0) || (o3 < 0.0 && o4 > 0.0))
    {
        return Contact::Proper;
    }
    if (o1 == 0.0 && on_segment(a, b, c))
        || (o2 == 0.0 && on_segment(a, b, d))
        || (o3 == 0.0 && on_segment(c, d, a))
        || (o4 == 0.0 && on_segment(c, d, b))
    {
        return Contact::Touch;
    }
    Contact::None
}

/// Axis-aligned bounding box of points: (min, max).
pub fn bbox(pts: impl IntoIterator<Item = P2>) -> (P2, P2) {
    let mut lo = [f64::INFINITY; 2];
    let mut hi = [f64::NEG_INFINITY; 2];
    for p in pts {
        for k in 0..2 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    (lo, hi)
}

/// Candidate pairs of segments whose bounding boxes share a cell of a uniform grid (each pair once).
/// Segments are given as endpoint pairs. Expected near-linear for CAD-like inputs.
pub fn candidate_pairs(segs: &[(P2, P2)], mut visit: impl FnMut(usize, usize) -> bool) {
    let n = segs.len();
    if n < 2 {
        return;
    }
    let (lo, hi) = bbox(segs.iter().flat_map(|s| [s.0, s.1]));
    let w = (hi[0] - lo[0]).max(1e-300);
    let hgt = (hi[1] - lo[1]).max(1e-300);
    let mean_len = segs.iter().map(|s| dist(s.0, s.1)).sum::<f64>() / n as f64;
    let cell = mean_len
        .max((w * hgt / (4.0 * n as f64)).sqrt())
        .max(w.max(hgt) / 4096.0);
    let nx = ((w / cell).ceil() as usize).clamp(1, 4096);
    let ny = ((hgt / cell).ceil() as usize).clamp(1, 4096);
    let cell_of = |x: f64, k: usize, m: usize| -> usize {
        let f = ((x - lo[k]) / if k == 0 { w } else { hgt } * m as f64).floor();
        (f.max(0.0) as usize).min(m - 1)
    };
    let mut buckets: std::collections::HashMap<usize, Vec<u32>> = std::collections::HashMap::new();
    for (i, s) in segs.iter().enumerate() {
        let (x0, x1) = (
            cell_of(s.0[0].min(s.1[0]), 0, nx),
            cell_of(s.0[0].max(s.1[0]), 0, nx),
        );
        let (y0, y1) = (
            cell_of(s.0[1].min(s.1[1]), 1, ny),
            cell_of(s.0[1].max(s.1[1]), 1, ny),
        );
        for cx in x0..=x1 {
            for cy in y0..=y1 {
                buckets.entry(cy * nx + cx).or_default().push(i as u32);
            }
        }
    }
    let mut seen = std::collections::HashSet::new();
    let mut keys: Vec<usize> = buckets.keys().copied().collect();
    keys.sort_unstable();
    for key in keys {
        let b = &buckets[&key];
        for x in 0..b.len() {
            for y in x + 1..b.len() {
                let (i, j) = (b[x].min(b[y]) as usize, b[x].max(b[y]) as usize);
                let (si, sj) = (segs[i], segs[j]);
                let (bi, bj) = (bbox([si.0, si.1]), bbox([sj.0, sj.1]));
                if bi.1[0] < bj.0[0] || bj.1[0] < bi.0[0] || bi.1[1] < bj.0[1] || bj.1[1] < bi.0[1]
                {
                    continue;
                }
                if seen.insert((i, j)) && !visit(i, j) {
                    return;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn contacts() {
        assert_eq!(
            segment_contact([0., 0.], [2., 2.], [0., 2.], [2., 0.]),
            Contact::Proper
        );
        assert_eq!(
            segment_contact([0., 0.], [2., 0.], [1., 0.], [1., 1.]),
            Contact::Touch
        );
        assert_eq!(
            segment_contact([0., 0.], [2., 0.], [1., 0.], [3., 0.]),
            Contact::Overlap
        );
        assert_eq!(
            segment_contact([0., 0.], [1., 0.], [1., 0.], [3., 0.]),
            Contact::Touch
        );
        assert_eq!(
            segment_contact([0., 0.], [1., 0.], [2., 1.], [3., 0.]),
            Contact::None
        );
    }
    #[test]
    fn pip_and_area() {
        let sq = [[0., 0.], [1., 0.], [1., 1.], [0., 1.]];
        assert!((loop_area(&sq) - 1.0).abs() < 1e-15);
        assert!(point_in_loop([0.5, 0.5], &sq));
        assert!(!point_in_loop([1.5, 0.5], &sq));
    }
    #[test]
    fn grid_finds_crossing() {
        let segs = vec![
            ([0., 0.], [1., 1.]),
            ([0., 1.], [1., 0.]),
            ([5., 5.], [6., 6.]),
        ];
        let mut found = vec![];
        candidate_pairs(&segs, |i, j| {
            found.push((i, j));
            true
        });
        assert!(found.contains(&(0, 1)));
        assert!(!found.contains(&(0, 2)));
    }
}
