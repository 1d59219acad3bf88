//! The exact curves a polygon's loops were flattened from (DXF input), for placing points on them later (order 2's
//! mid-side nodes).
//!
//! Per loop (outer, then the holes in the polygon's order), one `CurvePiece` per curved entity or bulge segment of
//! the loop: the run of polyline segments it was flattened into (from vertex `first`, `params.len() - 1` segments,
//! the last one of a loop closing at vertex 0) and its curve parameter at each of the run's vertices, in the loop's
//! direction (decreasing for a curve the loop walks backwards). Straight entities have no piece: the polyline is
//! exact there. Coordinates are the drawing's, which are the polygon's user coordinates.
//!
//! Invariants (set by the flattening, `input::dxf`): `shape.eval(params[k])` is polyline vertex `first + k`
//! (mod the loop's vertex count); pieces are in loop order, `first` increasing, and do not overlap; a piece
//! spans the whole loop only when it is the loop's one curve (a full circle or ellipse, a closed spline).

use super::dxf::curve::Shape;
use crate::mesh::geom::P2;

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
}

impl LoopCurves {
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
