//! `options.sizes` checked: each entry's place (a point or a curve name), size, radius and grading. The size field
//! (`input::sizing`) takes them as sources; curve names are checked against the geometry there (`pipeline::prepare`).

use super::types::{LocalSize, Pt};
use crate::problem::{Problem, ProblemKind, Result};

/// Growth of a local size per unit distance when `options.sizes[i].grading` is not given: the size field's own
/// (`input::sizing`), so that one grading law holds for every source.
pub const DEFAULT_SIZE_GRADING: f64 = 0.3;
/// Range of `grading`: below 0.1 one source reaches farther than 9 h (cost), above 1 neighbouring quads differ by
/// more than a factor 2.
pub const SIZE_GRADING_RANGE: (f64, f64) = (0.1, 1.0);

/// One checked entry of `options.sizes`.
#[derive(Debug, Clone, PartialEq)]
pub struct SizeRequest {
    pub place: SizePlace,
    pub size: f64,
    /// None: the default (`pipeline::sizes::default_radius`: 0 at a point, h along a curve).
    pub radius: Option<f64>,
    pub grading: f64,
}

/// Where a local size applies.
#[derive(Debug, Clone, PartialEq)]
pub enum SizePlace {
    Point(Pt),
    /// An input curve by its answer name (`outer`, `hole_k`, `feature_k`).
    Curve(String),
}

/// Checks `options.sizes[i]`: one of `at` and `curve`, finite positive size, radius ≥ 0, grading in range.
pub(super) fn size_request(i: usize, e: &LocalSize) -> Result<SizeRequest> {
    let bad = |field: &str, why: &str| {
        Err(Problem::at(
            ProblemKind::InvalidRequest,
            format!("/options/sizes/{i}{field}"),
            why,
        ))
    };
    let place = match (&e.at, &e.curve) {
        (Some(p), None) if p.iter().all(|x| x.is_finite()) => SizePlace::Point(*p),
        (Some(_), None) => return bad("/at", "must be a finite point [x, y]"),
        (None, Some(c)) => SizePlace::Curve(c.clone()),
        _ => {
            return bad(
                "",
                "needs exactly one of `at` (a point) and `curve` (a curve name)",
            )
        }
    };
    if !(e.size.is_finite() && e.size > 0.0) {
        return bad("/size", "must be a positive number");
    }
    let radius = e.radius;
    if radius.is_some_and(|r| !(r.is_finite() && r >= 0.0)) {
        return bad("/radius", "must be a finite number ≥ 0");
    }
    let grading = e.grading.unwrap_or(DEFAULT_SIZE_GRADING);
    let (lo, hi) = SIZE_GRADING_RANGE;
    if !(lo..=hi).contains(&grading) {
        return bad("/grading", "must lie between 0.1 and 1");
    }
    Ok(SizeRequest {
        place,
        size: e.size,
        radius,
        grading,
    })
}
