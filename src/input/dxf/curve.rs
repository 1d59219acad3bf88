//! The exact curves of a drawing (segments, circular arcs, elliptic arcs, NURBS) and their flattening to chords.
//!
//! Flattening keeps every curve's two ends, so the polyline of a loop has a vertex wherever two entities meet and
//! the pipeline's corner rule sees the real turn there. Inside a curve a chord is accepted when it is at most
//! `Tol::chord` long, its curve stays within `Tol::sagitta` of it and the curve turns by at most `Tol::turn`
//! along it: circular arcs are cut into equal chords (their points on the arc), elliptic arcs and splines are
//! bisected adaptively in their parameter, a spline always keeps its knots (where a repeated knot makes a kink, the
//! kink is a vertex). Straight segments are never cut: the triangulation samples them itself.
//! `flatten_with_params` also gives each point's curve parameter, and `project` maps a point near the curve back
//! to a parameter, so that later stages can place points on the exact curve (`input::curves`).

use crate::mesh::geom::{self, P2};
use std::f64::consts::{FRAC_PI_2, PI, TAU};

/// Deepest parameter bisection: 2^-40 of a span is below any sensible tolerance of a drawing in f64.
const MAX_DEPTH: u32 = 40;

/// A curve's exact definition in drawing (world) coordinates, z dropped.
#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    Line {
        a: P2,
        b: P2,
    },
    /// Circular arc: centre, radius, start angle, signed sweep (radians, + counter-clockwise).
    Arc {
        c: P2,
        r: f64,
        a0: f64,
        sweep: f64,
    },
    /// Elliptic arc c + cos t·u + sin t·v for t from t0 to t0 + sweep (u, v conjugate half-axes).
    Ellipse {
        c: P2,
        u: P2,
        v: P2,
        t0: f64,
        sweep: f64,
    },
    /// A (rational) B-spline: degree, knots, control points, weights (all 1 when not rational).
    Spline {
        degree: usize,
        knots: Vec<f64>,
        ctrl: Vec<P2>,
        weights: Vec<f64>,
    },
}

/// Chord acceptance limits of one flattening.
#[derive(Debug, Clone, Copy)]
pub struct Tol {
    /// Longest chord along a curve.
    pub chord: f64,
    /// Largest distance of the curve from its chord.
    pub sagitta: f64,
    /// Largest turn of the curve along one chord, radians.
    pub turn: f64,
}

/// A flattened curve: its points from start to end and the curve parameter of each.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Flat {
    pub points: Vec<P2>,
    pub params: Vec<f64>,
}

impl Flat {
    fn push(&mut self, p: P2, t: f64) {
        self.points.push(p);
        self.params.push(t);
    }
}

/// Out of point budget while flattening (the caller turns it into a size problem).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct OverBudget;

impl Shape {
    /// The circular arc of a polyline segment from `p` to `q` with DXF bulge `b` (tan of a quarter of the included
    /// angle, + counter-clockwise); a zero bulge is the straight segment.
    pub fn from_bulge(p: P2, q: P2, b: f64) -> Shape {
        let d = geom::dist(p, q);
        if b == 0.0 || !b.is_finite() || d == 0.0 {
            return Shape::Line { a: p, b: q };
        }
        let m = geom::lerp(p, q, 0.5);
        let dir = geom::scale(geom::sub(q, p), 1.0 / d);
        let left = [-dir[1], dir[0]];
        // the centre lies left of p→q for a minor counter-clockwise arc, right of it for a major one
        let c = geom::add(m, geom::scale(left, 0.5 * d * (1.0 - b * b) / (2.0 * b)));
        let r = 0.25 * d * (1.0 + b * b) / b.abs();
        let a0 = (p[1] - c[1]).atan2(p[0] - c[0]);
        Shape::Arc {
            c,
            r,
            a0,
            sweep: 4.0 * b.atan(),
        }
    }

    /// Is this a closed curve by definition (full circle, full ellipse)? Its two ends then coincide.
    pub fn is_full_turn(&self) -> bool {
        match self {
            Shape::Arc { sweep, .. } | Shape::Ellipse { sweep, .. } => sweep.abs() >= TAU,
            _ => false,
        }
    }

    /// The parameter range.
    fn range(&self) -> (f64, f64) {
        match self {
            Shape::Line { .. } => (0.0, 1.0),
            Shape::Arc { a0, sweep, .. } | Shape::Ellipse { t0: a0, sweep, .. } => {
                (*a0, a0 + sweep)
            }
            Shape::Spline {
                degree,
                knots,
                ctrl,
                ..
            } => (knots[*degree], knots[ctrl.len()]),
        }
    }

    /// The point at parameter t.
    pub fn eval(&self, t: f64) -> P2 {
        match self {
            Shape::Line { a, b } => geom::lerp(*a, *b, t),
            Shape::Arc { c, r, .. } => [c[0] + r * t.cos(), c[1] + r * t.sin()],
            Shape::Ellipse { c, u, v, .. } => {
                let (s, co) = t.sin_cos();
                [c[0] + co * u[0] + s * v[0], c[1] + co * u[1] + s * v[1]]
            }
            Shape::Spline {
                degree,
                knots,
                ctrl,
                weights,
            } => de_boor(*degree, knots, ctrl, weights, t),
        }
    }

    pub fn start(&self) -> P2 {
        match self {
            Shape::Line { a, .. } => *a,
            _ => self.eval(self.range().0),
        }
    }

    pub fn end(&self) -> P2 {
        match self {
            Shape::Line { b, .. } => *b,
            _ => self.eval(self.range().1),
        }
    }

    /// Points for the drawing's extent and for telling a degenerate piece: 17 points evenly spaced in the
    /// parameter, and a spline's control points (its convex hull holds the curve).
    pub fn samples(&self) -> Vec<P2> {
        let (t0, t1) = self.range();
        let mut v: Vec<P2> = (0..=16)
            .map(|k| self.eval(t0 + (t1 - t0) * k as f64 / 16.0))
            .collect();
        if let Shape::Spline { ctrl, .. } = self {
            v.extend_from_slice(ctrl);
        }
        v
    }

    /// Points from the start to the end, both included, under `tol`; `budget` counts down the points left.
    pub fn flatten(&self, tol: &Tol, budget: &mut usize) -> Result<Vec<P2>, OverBudget> {
        self.flatten_with_params(tol, budget).map(|f| f.points)
    }

    /// `flatten`, with the curve parameter of every point (`eval` of it is the point: a flattened point lies on
    /// the curve).
    pub fn flatten_with_params(&self, tol: &Tol, budget: &mut usize) -> Result<Flat, OverBudget> {
        let (t_start, t_end) = self.range();
        let mut out = Flat {
            points: vec![self.start()],
            params: vec![t_start],
        };
        match self {
            Shape::Line { b, .. } => out.push(*b, t_end),
            Shape::Arc { c, r, a0, sweep } => {
                let n = arc_pieces(*r, sweep.abs(), tol);
                take(budget, n)?;
                for k in 1..n {
                    let t = a0 + sweep * k as f64 / n as f64;
                    out.push([c[0] + r * t.cos(), c[1] + r * t.sin()], t);
                }
                out.push(self.end(), t_end);
            }
            Shape::Ellipse { t0, sweep, .. } => {
                // quarter turns of the parameter start the bisection: a chord then never spans a half ellipse
                let n = ((sweep.abs() / FRAC_PI_2).ceil() as usize).max(1);
                let ts: Vec<f64> = (0..=n).map(|k| t0 + sweep * k as f64 / n as f64).collect();
                self.bisect_between(&ts, tol, budget, &mut out)?;
            }
            Shape::Spline {
                degree,
                knots,
                ctrl,
                ..
            } => {
                let mut ts: Vec<f64> = knots[*degree..=ctrl.len()].to_vec();
                ts.dedup();
                // one span of a spline can hold an S or a loop of its control polygon: split it by the degree
                let per = (*degree).max(2);
                let mut fine = Vec::with_capacity(ts.len() * per);
                for w in ts.windows(2) {
                    for k in 0..per {
                        fine.push(w[0] + (w[1] - w[0]) * k as f64 / per as f64);
                    }
                }
                fine.push(ts[ts.len() - 1]);
                self.bisect_between(&fine, tol, budget, &mut out)?;
            }
        }
        Ok(out)
    }

    /// The parameter of the curve point nearest p, or of a point close to it, near the parameter `near`: a
    /// circle's angle of p about the centre and an ellipse's angle of p in its axes' frame (exact for a point on
    /// the curve; a point on a chord maps into the chord's parameter interval), each the turn closest to `near`;
    /// a line's projection; a spline keeps `near` (its caller interpolated it between flattened points).
    pub fn project(&self, p: P2, near: f64) -> f64 {
        let nearest_turn = |a: f64| near + (a - near + PI).rem_euclid(TAU) - PI;
        match self {
            Shape::Line { a, b } => {
                let ab = geom::sub(*b, *a);
                let l2 = geom::dot(ab, ab);
                if l2 > 0.0 {
                    geom::dot(geom::sub(p, *a), ab) / l2
                } else {
                    near
                }
            }
            Shape::Arc { c, .. } => {
                let q = geom::sub(p, *c);
                if q == [0.0, 0.0] {
                    near
                } else {
                    nearest_turn(q[1].atan2(q[0]))
                }
            }
            Shape::Ellipse { c, u, v, .. } => {
                // p - c = cos t·u + sin t·v, solved for (cos t, sin t) up to their common length
                let q = geom::sub(p, *c);
                let (co, si) = (geom::cross(q, *v), geom::cross(*u, q));
                if geom::cross(*u, *v) == 0.0 || (co == 0.0 && si == 0.0) {
                    near
                } else {
                    let s = geom::cross(*u, *v).signum();
                    nearest_turn((s * si).atan2(s * co))
                }
            }
            Shape::Spline { .. } => near,
        }
    }

    fn bisect_between(
        &self,
        ts: &[f64],
        tol: &Tol,
        budget: &mut usize,
        out: &mut Flat,
    ) -> Result<(), OverBudget> {
        for w in ts.windows(2) {
            let (pa, pb) = (self.eval(w[0]), self.eval(w[1]));
            self.bisect(w[0], w[1], pa, pb, tol, budget, out, 0)?;
        }
        Ok(())
    }

    /// Appends the points after `pa` up to `pb` (included) of the curve between parameters ta and tb.
    #[allow(clippy::too_many_arguments)]
    fn bisect(
        &self,
        ta: f64,
        tb: f64,
        pa: P2,
        pb: P2,
        tol: &Tol,
        budget: &mut usize,
        out: &mut Flat,
        depth: u32,
    ) -> Result<(), OverBudget> {
        let tm = 0.5 * (ta + tb);
        let pm = self.eval(tm);
        if depth >= MAX_DEPTH || self.chord_ok(ta, tb, pa, pb, pm, tol) {
            take(budget, 1)?;
            out.push(pb, tb);
            return Ok(());
        }
        self.bisect(ta, tm, pa, pm, tol, budget, out, depth + 1)?;
        self.bisect(tm, tb, pm, pb, tol, budget, out, depth + 1)
    }

    /// Does the chord pa–pb represent the curve between ta and tb (pm: the point at the middle parameter)?
    fn chord_ok(&self, ta: f64, tb: f64, pa: P2, pb: P2, pm: P2, tol: &Tol) -> bool {
        if geom::dist(pa, pb) > tol.chord {
            return false;
        }
        // the curve's distance to the chord at the quarter points too: an S-shaped piece has its middle on the
        // chord
        for f in [0.25, 0.5, 0.75] {
            let p = if f == 0.5 {
                pm
            } else {
                self.eval(ta + (tb - ta) * f)
            };
            if geom::point_segment_distance(p, pa, pb) > tol.sagitta {
                return false;
            }
        }
        // the turn of the curve from one end of the piece to the other, by one-sided differences inside it
        let dt = (tb - ta) * 1e-4;
        let da = geom::sub(self.eval(ta + dt), pa);
        let db = geom::sub(pb, self.eval(tb - dt));
        let turn = geom::cross(da, db).atan2(geom::dot(da, db)).abs();
        turn <= tol.turn
    }
}

/// Equal pieces of an arc of radius r and sweep s (radians) under `tol`.
fn arc_pieces(r: f64, s: f64, tol: &Tol) -> usize {
    let mut step = tol.turn;
    if tol.sagitta < r {
        step = step.min(2.0 * (1.0 - tol.sagitta / r).acos());
    }
    if tol.chord < 2.0 * r {
        step = step.min(2.0 * (tol.chord / (2.0 * r)).asin());
    }
    let n = (s / step).ceil();
    if n.is_finite() {
        // a huge count stops at the budget check instead of overflowing
        n.clamp(1.0, usize::MAX as f64 / 2.0) as usize
    } else {
        // a tolerance below the arc's rounding (step 0): more points than any budget
        usize::MAX
    }
}

fn take(budget: &mut usize, n: usize) -> Result<(), OverBudget> {
    if n > *budget {
        return Err(OverBudget);
    }
    *budget -= n;
    Ok(())
}

/// The knot span of t: knots[k] ≤ t < knots[k+1] with degree ≤ k < n, the last span for the end parameter.
fn span(degree: usize, knots: &[f64], n: usize, t: f64) -> usize {
    let (mut lo, mut hi) = (degree, n - 1);
    if t >= knots[hi] {
        // the end parameter: the last span of non-zero length
        while hi > degree && knots[hi] == knots[hi + 1] {
            hi -= 1;
        }
        return hi;
    }
    while lo < hi {
        let mid = (lo + hi).div_ceil(2);
        if knots[mid] <= t {
            lo = mid;
        } else {
            hi = mid - 1;
        }
    }
    lo
}

/// De Boor's algorithm in homogeneous coordinates (the spline was checked: knots = n + degree + 1, non-decreasing,
/// weights positive).
fn de_boor(degree: usize, knots: &[f64], ctrl: &[P2], weights: &[f64], t: f64) -> P2 {
    let n = ctrl.len();
    let k = span(degree, knots, n, t);
    let w = |i: usize| weights.get(i).copied().unwrap_or(1.0);
    let mut d: Vec<[f64; 3]> = (0..=degree)
        .map(|j| {
            let i = j + k - degree;
            [ctrl[i][0] * w(i), ctrl[i][1] * w(i), w(i)]
        })
        .collect();
    for r in 1..=degree {
        for j in (r..=degree).rev() {
            let i = j + k - degree;
            let den = knots[i + degree + 1 - r] - knots[i];
            let a = if den > 0.0 { (t - knots[i]) / den } else { 0.0 };
            for c in 0..3 {
                d[j][c] = (1.0 - a) * d[j - 1][c] + a * d[j][c];
            }
        }
    }
    let p = d[degree];
    [p[0] / p[2], p[1] / p[2]]
}

/// Normalises an angle sweep from DXF start/end angles (radians, counter-clockwise): (0, 2π], equal ends a full
/// turn.
pub fn ccw_sweep(start: f64, end: f64) -> f64 {
    let s = (end - start).rem_euclid(TAU);
    if s <= 1e-12 {
        TAU
    } else {
        s
    }
}

/// Mirrors an angle at the y axis (the object coordinate system of extrusion (0, 0, -1)).
pub fn mirror_angle(a: f64) -> f64 {
    PI - a
}
