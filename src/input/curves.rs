//! The exact curves a polygon's loops were flattened from (DXF input), for placing points on them later (order 2's
//! mid-side nodes).
//!
//! Per loop (outer, then the holes in the polygon's order), one `CurvePiece` per curved entity or bulge segment of
//! the loop: the run of polyline segments it was flattened into (from vertex `first`, `params.len() - 1` segments,
//! the last one of a loop closing at vertex 0) and its curve parameter at each of the run's vertices, in the loop's
//! direction (decreasing for a curve the loop walks backwards). Straight entities have no piece: the polyline is
//! exact there. Coordinates are the drawing's, which are the polygon's user coordinates.
//!
//! Adjacent circular arcs of one circle walked in the same sense (the two half-circle bulges of a bore, a circle
//! drawn as several ARCs) are one piece (`LoopCurves::merge_cocircular`), its parameter continued across the
//! joins, so an edge across such a join is an edge on one curve.
//!
//! Invariants (set by the flattening, `input::dxf`): `shape.eval(params[k])` is polyline vertex `first + k`
//! (mod the loop's vertex count; within the merge tolerance for a merged piece's later arcs); pieces are in loop
//! order, `first` increasing, and do not overlap; a piece spans the whole loop only when it is the loop's one curve
//! (a full circle or ellipse, a closed spline, or co-circular arcs making up the whole loop). A piece never wraps
//! across the loop's vertex 0 otherwise: co-circular arcs meeting there stay two pieces.

use super::dxf::curve::Shape;
use crate::mesh::geom::{self, P2};
use std::f64::consts::TAU;

/// The curves of a section's loops; `loops[0]` the outer loop, then the holes.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct BoundaryCurves {
    pub loops: Vec<LoopCurves>,
}

/// The curved pieces of one closed loop.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LoopCurves {
    /// The loop's polyline vertex count (a consumer checks it meets the same polyline).
    pub points: usize,
    pub pieces: Vec<CurvePiece>,
}

/// One curve and the polyline segments flattened from it.
#[derive(Debug, Clone, PartialEq)]
pub struct CurvePiece {
    /// The polyline vertex where the piece starts.
    pub first: usize,
    /// The curve parameter at each of the piece's vertices, `first` to `first + segments` (at least two).
    pub params: Vec<f64>,
    pub shape: Shape,
}

impl CurvePiece {
    /// Polyline segments of the piece.
    pub fn segments(&self) -> usize {
        self.params.len().saturating_sub(1)
    }

    /// The parameter at fraction `f` (0..1) along the piece's `k`-th segment, linear between its vertices'.
    pub fn param_on_segment(&self, k: usize, f: f64) -> f64 {
        let (Some(&a), Some(&b)) = (self.params.get(k), self.params.get(k + 1)) else {
            return self.params.last().copied().unwrap_or(0.0);
        };
        a + f.clamp(0.0, 1.0) * (b - a)
    }

    /// The parameter change along the whole piece (negative for a curve walked backwards).
    pub fn span(&self) -> f64 {
        match (self.params.first(), self.params.last()) {
            (Some(a), Some(b)) => b - a,
            _ => 0.0,
        }
    }

    /// The curve point at parameter t.
    pub fn eval(&self, t: f64) -> P2 {
        self.shape.eval(t)
    }

    /// The parameter of p (a point on or near the curve) near the parameter `near` (`Shape::project`).
    pub fn project(&self, p: P2, near: f64) -> f64 {
        self.shape.project(p, near)
    }

    /// The parameter of the piece's curve point nearest p (a point near the curve), inside the piece's parameter
    /// range, starting from the parameter `near`: a circle's angle of p (exact), else `project` refined by
    /// Gauss-Newton steps on the squared distance (an ellipse's affine angle, a spline's interpolated parameter
    /// are close to the nearest point, not at it).
    pub fn nearest(&self, p: P2, near: f64) -> f64 {
        let (a, b) = match (self.params.first(), self.params.last()) {
            (Some(&a), Some(&b)) => (a.min(b), a.max(b)),
            _ => return near,
        };
        let mut t = self.project(p, near).clamp(a, b);
        if matches!(self.shape, Shape::Arc { .. } | Shape::Line { .. }) {
            return t;
        }
        let dt = 1e-7 * (b - a);
        for _ in 0..NEAREST_STEPS {
            let d = geom::scale(geom::sub(self.eval(t + dt), self.eval(t - dt)), 0.5 / dt);
            let dd = geom::dot(d, d);
            if dd.is_nan() || dd <= 0.0 {
                break;
            }
            let next = (t - geom::dot(geom::sub(self.eval(t), p), d) / dd).clamp(a, b);
            let done = (next - t).abs() <= 1e-14 * (b - a);
            t = next;
            if done {
                break;
            }
        }
        t
    }

    /// The circle (centre, radius) of a circular arc piece and the sense it is walked in along the loop.
    fn circle(&self) -> Option<(P2, f64, f64)> {
        match self.shape {
            Shape::Arc { c, r, .. } => Some((c, r, self.span().signum())),
            _ => None,
        }
    }

    /// Appends `next` (the piece starting where this one ends, on the same circle in the same sense): its
    /// parameters shifted by whole turns to continue this piece's, the arc's start and sweep those of the union.
    fn absorb(&mut self, next: &CurvePiece) {
        let Some(&end) = self.params.last() else {
            return;
        };
        let Some(&start) = next.params.first() else {
            return;
        };
        let shift = TAU * ((end - start) / TAU).round();
        self.params
            .extend(next.params.iter().skip(1).map(|t| t + shift));
        if let Shape::Arc { a0, sweep, .. } = &mut self.shape {
            let (first, last) = (self.params[0], self.params[self.params.len() - 1]);
            (*a0, *sweep) = (first.min(last), (last - first).abs());
        }
    }
}

/// Gauss-Newton steps of `CurvePiece::nearest` at most (it starts within a chord's sagitta of the answer).
const NEAREST_STEPS: usize = 20;

impl LoopCurves {
    /// Merges each run of adjacent circular arc pieces (the next starting at the vertex where the previous ends)
    /// whose centres and radii agree within `tol` and that the loop walks in the same sense into one piece (see the
    /// module header). A merged piece keeps the first arc's centre and radius.
    pub fn merge_cocircular(&mut self, tol: f64) {
        let mut out: Vec<CurvePiece> = Vec::with_capacity(self.pieces.len());
        for p in self.pieces.drain(..) {
            if let Some(prev) = out.last_mut() {
                let same = match (prev.circle(), p.circle()) {
                    (Some((c0, r0, s0)), Some((c1, r1, s1))) => {
                        s0 == s1 && geom::dist(c0, c1) <= tol && (r0 - r1).abs() <= tol
                    }
                    _ => false,
                };
                if same && prev.first + prev.segments() == p.first {
                    prev.absorb(&p);
                    continue;
                }
            }
            out.push(p);
        }
        self.pieces = out;
    }

    /// The piece holding polyline segment `g` (segment g runs from vertex g to g + 1), None on a straight run.
    pub fn piece_of_segment(&self, g: usize) -> Option<&CurvePiece> {
        let i = self
            .pieces
            .partition_point(|p| p.first <= g)
            .checked_sub(1)?;
        let p = &self.pieces[i];
        (g < p.first + p.segments()).then_some(p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, PI};

    /// An arc piece of the unit circle about c from vertex `first`, its parameters from a0 in `n` steps of `step`.
    fn arc(first: usize, c: P2, r: f64, a0: f64, step: f64, n: usize) -> CurvePiece {
        CurvePiece {
            first,
            params: (0..=n).map(|k| a0 + step * k as f64).collect(),
            shape: Shape::Arc {
                c,
                r,
                a0,
                sweep: step * n as f64,
            },
        }
    }

    /// Two half-circle bulges of one circle (the second's angles a turn lower, as atan2 gives them) are one piece
    /// spanning the loop, its parameter continued across the join; a third arc of another radius, an arc walked
    /// the other way and an arc after a straight run stay separate.
    #[test]
    fn cocircular_arcs_merge_into_one_piece() {
        let o = [0.0, 0.0];
        let mut bore = LoopCurves {
            points: 8,
            pieces: vec![
                arc(0, o, 1.0, 0.0, FRAC_PI_2 / 2.0, 4),
                arc(4, o, 1.0, -PI, FRAC_PI_2 / 2.0, 4),
            ],
        };
        bore.merge_cocircular(1e-12);
        assert_eq!(bore.pieces.len(), 1);
        let p = &bore.pieces[0];
        assert_eq!((p.first, p.segments()), (0, 8));
        assert!((p.span() - 2.0 * PI).abs() < 1e-12);
        for (k, &t) in p.params.iter().enumerate() {
            assert!((t - k as f64 * FRAC_PI_2 / 2.0).abs() < 1e-12, "{k}: {t}");
        }
        assert_eq!(bore.piece_of_segment(5).map(|p| p.first), Some(0));

        let mut mixed = LoopCurves {
            points: 20,
            pieces: vec![
                arc(0, o, 1.0, 0.0, 0.5, 2),
                arc(2, o, 1.0 + 1e-6, 1.0, 0.5, 2),
                arc(4, o, 1.0 + 1e-6, 2.0, -0.5, 2),
                arc(6, o, 1.0 + 1e-6, 1.0, -0.5, 2),
                arc(10, o, 1.0 + 1e-6, 0.0, -0.5, 2),
            ],
        };
        mixed.merge_cocircular(1e-9);
        let runs: Vec<(usize, usize)> = mixed
            .pieces
            .iter()
            .map(|p| (p.first, p.segments()))
            .collect();
        assert_eq!(runs, vec![(0, 2), (2, 2), (4, 4), (10, 2)]);
    }

    /// The nearest point of an elliptic arc piece to a point off it, inside the piece's range, and clamped to the
    /// range's end for a point beyond it.
    #[test]
    fn nearest_point_of_a_piece() {
        let e = CurvePiece {
            first: 0,
            params: vec![0.0, 0.5, 1.0],
            shape: Shape::Ellipse {
                c: [0.0, 0.0],
                u: [2.0, 0.0],
                v: [0.0, 1.0],
                t0: 0.0,
                sweep: 1.0,
            },
        };
        let t = 0.7f64;
        let q = e.eval(t);
        // the outward normal of the ellipse at t
        let n = [t.cos() / 2.0, t.sin()];
        let p = [q[0] + 0.01 * n[0], q[1] + 0.01 * n[1]];
        assert!((e.nearest(p, 0.6) - t).abs() < 1e-9);
        assert_eq!(e.nearest([2.0, -0.5], 0.1), 0.0);
        let c = arc(0, [0.0, 0.0], 1.0, 0.0, 0.25, 2);
        assert_eq!(c.nearest([2.0, 2.0], 0.3), 0.5);
        assert!((c.nearest([1.0, 0.3], 0.0) - 0.3f64.atan()).abs() < 1e-15);
    }
}
