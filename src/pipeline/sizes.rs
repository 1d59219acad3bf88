//! `options.sizes` → size sources of one prepared input (`input::sizing::Source`, internal units): curve names
//! checked against the input's loops and features (named as the answer's physical groups), sizes checked against the
//! field's floor, and the quad count they add estimated so that the `max_quads` refusal includes them.
//!
//! Estimate: a source of size s, radius r and grading g over a background h adds ∫ (1/L² − 1/h²) dA quads, with
//! L = s within r and s + g·t at distance t beyond, up to t = (h − s)/g. Per unit length of a curve (each side of it
//! that lies in the domain: one for a loop, two for a feature) that is r(1/s² − 1/h²) + (1/s − 1/h)/g − (h − s)/(g h²);
//! around a point (or a feature's two ends together) 2π[(ln(h/s) + s/h − 1)/g² + r(1/s − 1/h)/g] + πr²/s² − π(r + R)²/h².
//! Overlaps are counted twice and sources outside the domain fully, so the estimate errs high; no source counts
//! more than area·(1/s² − 1/h²), the whole domain at its size.

use crate::input::domain::{PolygonDomain, Transform};
use crate::input::sizing::{self, Requested, Source};
use crate::mesh::geom::{self, P2};
use crate::mesh::trimesh::TriMesh;
use crate::problem::{Problem, ProblemKind, Result};
use crate::request::settings::MeshSettings;
use crate::request::sizes::{SizePlace, SizeRequest};

/// An input curve as `options.sizes` names it: name, points (internal units), closed.
pub struct NamedCurve {
    pub name: String,
    pub points: Vec<P2>,
    pub closed: bool,
}

/// The loops ("outer", "hole_k") and features ("feature_k") of a polygon domain, in the user's order.
pub fn domain_curves(d: &PolygonDomain) -> Vec<NamedCurve> {
    let loops = d.loops.iter().enumerate().map(|(k, l)| NamedCurve {
        name: loop_name(k),
        points: l.user_order.iter().map(|&i| d.points[i]).collect(),
        closed: true,
    });
    let features = d.features.iter().enumerate().map(|(k, f)| NamedCurve {
        name: format!("feature_{}", k + 1),
        points: f.points.iter().map(|&i| d.points[i]).collect(),
        closed: false,
    });
    loops.chain(features).collect()
}

/// The boundary loops and features of a mesh input.
pub fn mesh_curves(tm: &TriMesh) -> Vec<NamedCurve> {
    let pts = |l: &[u32]| l.iter().map(|&v| tm.verts[v as usize]).collect();
    let loops = tm.loops.iter().enumerate().map(|(k, l)| NamedCurve {
        name: loop_name(k),
        points: pts(l),
        closed: true,
    });
    let features = tm.features.iter().enumerate().map(|(k, f)| NamedCurve {
        name: format!("feature_{}", k + 1),
        points: pts(f),
        closed: false,
    });
    loops.chain(features).collect()
}

fn loop_name(k: usize) -> String {
    if k == 0 {
        "outer".into()
    } else {
        format!("hole_{k}")
    }
}

/// The sources of `options.sizes` at quad size h (internal units), after checking every curve name and size and
/// the quad estimate (`base_quads`: the input's own estimate; `area`: the domain's, internal) against `max_quads`.
pub fn requested(
    s: &MeshSettings,
    curves: &[NamedCurve],
    transform: &Transform,
    (h, area): (f64, f64),
    base_quads: f64,
) -> Result<Vec<Source>> {
    if s.sizes.is_empty() {
        return Ok(Vec::new());
    }
    let scale = transform.scale;
    let mut extra_quads = 0.0;
    let mut places = Vec::with_capacity(s.sizes.len());
    for (i, e) in s.sizes.iter().enumerate() {
        let size = e.size / scale;
        let floor = sizing::MIN_FRACTION * h;
        if size < floor {
            return Err(Problem::at(
                ProblemKind::InvalidRequest,
                format!("/options/sizes/{i}/size"),
                format!(
                    "below the smallest local size {:.4e} ({} h, h = {:.4e}); raise it or lower target_edge_length",
                    floor * scale,
                    sizing::MIN_FRACTION,
                    h * scale
                ),
            ));
        }
        let place = match &e.place {
            SizePlace::Point(p) => Place::Point(transform.to_internal(*p)),
            SizePlace::Curve(name) => Place::Curve(curve(curves, name, i)?),
        };
        let radius = e
            .radius
            .map_or_else(|| default_radius(&place, h), |r| r / scale);
        // no source adds more than the whole domain refined to its size
        let whole = area * (1.0 / (size * size) - 1.0 / (h * h)).max(0.0);
        extra_quads += estimate(&place, e, size, radius, h).min(whole);
        places.push((place, radius));
    }
    let est = base_quads + extra_quads;
    if est.is_nan() || est > s.max_quads as f64 {
        return Err(Problem::at(
            ProblemKind::TooLarge,
            "/options/sizes",
            format!(
                "the estimated output with the local sizes (≈ {} quads: {} from area/h², {} from options.sizes) exceeds {}; use larger sizes, radii or gradings",
                count_estimate(est),
                count_estimate(base_quads),
                count_estimate(extra_quads),
                s.max_quads_text
            ),
        ));
    }
    let mut out = Vec::new();
    for (e, (place, radius)) in s.sizes.iter().zip(&places) {
        let r = match place {
            Place::Point(p) => Requested::Point(*p),
            Place::Curve(c) => Requested::Curve {
                points: &c.points,
                closed: c.closed,
            },
        };
        out.extend(sizing::requested_sources(
            &r,
            e.size / scale,
            *radius,
            e.grading,
            h,
        ));
    }
    Ok(out)
}

/// Radius of an entry without one: 0 at a point; h along a curve, so that the size changes inside the domain: the
/// curve's triangles are held to its direction, and a size growing right from the curve puts the holonomy of the
/// size connection (`quadcover::field::cross`) on them instead of into singularities (plate_holes at h/4 on hole_1:
/// 1.61 × the size with radius 0, 1.18 × with h).
fn default_radius(place: &Place<'_>, h: f64) -> f64 {
    match place {
        Place::Point(_) => 0.0,
        Place::Curve(_) => h,
    }
}

enum Place<'a> {
    Point(P2),
    Curve(&'a NamedCurve),
}

/// The curve `name`, or a 422 at `/options/sizes/i/curve` listing the names that exist.
fn curve<'a>(curves: &'a [NamedCurve], name: &str, i: usize) -> Result<&'a NamedCurve> {
    curves.iter().find(|c| c.name == name).ok_or_else(|| {
        let names: Vec<&str> = curves.iter().map(|c| c.name.as_str()).collect();
        Problem::at(
            ProblemKind::InvalidRequest,
            format!("/options/sizes/{i}/curve"),
            format!(
                "no curve named '{name}' in this geometry (it has: {})",
                names.join(", ")
            ),
        )
    })
}

/// Quads a source adds to area/h² (module header), all lengths internal.
fn estimate(place: &Place<'_>, e: &SizeRequest, size: f64, r: f64, h: f64) -> f64 {
    let (s, g) = (size.min(h), e.grading);
    if s >= h {
        return 0.0;
    }
    let reach = (h - s) / g;
    let point = 2.0
        * std::f64::consts::PI
        * (((h / s).ln() + s / h - 1.0) / (g * g) + r * (1.0 / s - 1.0 / h) / g)
        + std::f64::consts::PI * (r * r / (s * s) - (r + reach).powi(2) / (h * h));
    match place {
        Place::Point(_) => point,
        Place::Curve(c) => {
            let n = c.points.len();
            let segs = if c.closed { n } else { n.saturating_sub(1) };
            let length: f64 = (0..segs)
                .map(|k| geom::dist(c.points[k], c.points[(k + 1) % n]))
                .sum();
            let per_side =
                r * (1.0 / (s * s) - 1.0 / (h * h)) + (1.0 / s - 1.0 / h) / g - reach / (h * h);
            let (sides, ends) = if c.closed { (1.0, 0.0) } else { (2.0, 1.0) };
            sides * per_side * length + ends * point
        }
    }
}

/// An estimate as a whole number for messages (`1e20`, not `99999999999999983616`).
pub(super) fn count_estimate(x: f64) -> String {
    if x.is_finite() && x < 1e15 {
        format!("{x:.0}")
    } else {
        format!("{x:.1e}")
    }
}

#[cfg(test)]
mod tests {
    use super::count_estimate;

    #[test]
    fn estimates_print_as_counts_or_in_exponent_form() {
        assert_eq!(count_estimate(1234.4), "1234");
        assert_eq!(count_estimate(99999999999999983616.0), "1.0e20");
        assert_eq!(count_estimate(f64::INFINITY), "inf");
    }
}
