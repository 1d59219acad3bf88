//! DXF text → the curves of its model space, each with the entity it came from.
//!
//! The `dxf` crate (ixmilia/dxf-rs) parses the file (ASCII DXF, R12 to R2018). Entities of a section's boundary
//! (LINE, ARC, CIRCLE, LWPOLYLINE, 2D POLYLINE, ELLIPSE, SPLINE) become `Piece`s: one per line, arc or polyline
//! segment. Annotation entities (text, dimensions, leaders, points, construction lines, images, viewports) are
//! skipped; any other entity (block references, 3D objects, ...) is refused by name and handle, since dropping it
//! would mesh a different part than the drawing shows. Paper-space entities are skipped. Curves must lie in the XY
//! plane: extrusion (0, 0, ±1); z is dropped. Object coordinates of extrusion (0, 0, -1) are mirrored at the y
//! axis (the DXF arbitrary-axis rule for that normal).

use super::curve::{ccw_sweep, mirror_angle, Shape};
use crate::mesh::geom::P2;
use dxf::entities::{Entity, EntityType};

/// Extrusion directions within this of ±z count as the XY plane (the normal is stored with about 15 digits).
const PLANAR_TOL: f64 = 1e-9;
/// Highest spline degree taken: CAD programs write 2 to 11; evaluation costs degree² per point.
const MAX_DEGREE: usize = 25;

/// Where a piece came from, for messages.
#[derive(Debug, Clone, PartialEq)]
pub struct Source {
    /// The DXF entity type, e.g. "ARC".
    pub kind: String,
    /// The entity's handle in hex, empty when the file has none (R12 without handles).
    pub handle: String,
    pub layer: String,
    /// Position of the entity in the ENTITIES section (0-based), for files without handles.
    pub index: usize,
}

impl Source {
    /// "ARC handle 2F", or "ARC #3" without a handle.
    pub fn label(&self) -> String {
        if self.handle.is_empty() {
            format!("{} #{}", self.kind, self.index)
        } else {
            format!("{} handle {}", self.kind, self.handle)
        }
    }
}

/// A curve between two entity ends (a full circle or ellipse: both ends at one point).
#[derive(Debug, Clone)]
pub struct Piece {
    pub shape: Shape,
    /// Index into the sources.
    pub source: usize,
}

/// The drawing's pieces and their sources.
#[derive(Debug, Default)]
pub struct Read {
    pub pieces: Vec<Piece>,
    pub sources: Vec<Source>,
    /// Every layer that holds a model-space entity, in first-seen order.
    pub layers: Vec<String>,
}

/// Why an entity cannot be read; `reason` names the entity.
#[derive(Debug, Clone, PartialEq)]
pub struct EntityError {
    pub unsupported: bool,
    pub reason: String,
}

/// The entity type names of the annotations that are skipped.
fn is_annotation(e: &EntityType) -> bool {
    matches!(
        e,
        EntityType::Text(_)
            | EntityType::MText(_)
            | EntityType::RText(_)
            | EntityType::ArcAlignedText(_)
            | EntityType::Attribute(_)
            | EntityType::AttributeDefinition(_)
            | EntityType::RotatedDimension(_)
            | EntityType::RadialDimension(_)
            | EntityType::DiameterDimension(_)
            | EntityType::AngularThreePointDimension(_)
            | EntityType::OrdinateDimension(_)
            | EntityType::Leader(_)
            | EntityType::Tolerance(_)
            | EntityType::ModelPoint(_)
            | EntityType::Ray(_)
            | EntityType::XLine(_)
            | EntityType::Image(_)
            | EntityType::Wipeout(_)
            | EntityType::Light(_)
            | EntityType::OleFrame(_)
            | EntityType::Ole2Frame(_)
    )
}

/// The DXF type name of an entity (the crate keeps its own name table private; the variant name is shown for
/// types this reader does not take).
fn kind_name(e: &EntityType) -> String {
    let s = match e {
        EntityType::Line(_) => "LINE",
        EntityType::Arc(_) => "ARC",
        EntityType::Circle(_) => "CIRCLE",
        EntityType::LwPolyline(_) => "LWPOLYLINE",
        EntityType::Polyline(_) => "POLYLINE",
        EntityType::Ellipse(_) => "ELLIPSE",
        EntityType::Spline(_) => "SPLINE",
        EntityType::Insert(_) => "INSERT",
        EntityType::Solid(_) => "SOLID",
        EntityType::Face3D(_) => "3DFACE",
        EntityType::Solid3D(_) => "3DSOLID",
        EntityType::Region(_) => "REGION",
        EntityType::Body(_) => "BODY",
        EntityType::Helix(_) => "HELIX",
        EntityType::MLine(_) => "MLINE",
        EntityType::Trace(_) => "TRACE",
        EntityType::Shape(_) => "SHAPE",
        other => {
            let d = format!("{other:?}");
            return d
                .split(|c: char| !c.is_ascii_alphanumeric())
                .next()
                .unwrap_or("entity")
                .to_ascii_uppercase();
        }
    };
    s.to_string()
}

/// Reads the model-space entities of `drawing`, those of `layer` only when given (compared without case, as CAD
/// programs do). Errors: one per entity that cannot be read.
pub fn read_entities(
    drawing: &dxf::Drawing,
    layer: Option<&str>,
) -> std::result::Result<Read, Vec<EntityError>> {
    let mut out = Read::default();
    let mut errors = Vec::new();
    for (index, e) in drawing.entities().enumerate() {
        if e.common.is_in_paper_space {
            continue;
        }
        if !out.layers.iter().any(|l| l == &e.common.layer) {
            out.layers.push(e.common.layer.clone());
        }
        if layer.is_some_and(|l| !l.eq_ignore_ascii_case(&e.common.layer)) {
            continue;
        }
        if is_annotation(&e.specific) {
            continue;
        }
        let source = Source {
            kind: kind_name(&e.specific),
            handle: if e.common.handle.0 == 0 {
                String::new()
            } else {
                format!("{:X}", e.common.handle.0)
            },
            layer: e.common.layer.clone(),
            index,
        };
        match shapes_of(e) {
            Ok(shapes) => {
                let s = out.sources.len();
                out.sources.push(source);
                out.pieces
                    .extend(shapes.into_iter().map(|shape| Piece { shape, source: s }));
            }
            Err((unsupported, why)) => errors.push(EntityError {
                unsupported,
                reason: format!("{} (layer {}): {why}", source.label(), source.layer),
            }),
        }
    }
    if errors.is_empty() {
        Ok(out)
    } else {
        Err(errors)
    }
}

/// (x, y) of a finite point.
fn xy(x: f64, y: f64) -> Result<P2, (bool, String)> {
    if x.is_finite() && y.is_finite() {
        Ok([x, y])
    } else {
        Err((false, "a coordinate is not a finite number".into()))
    }
}

/// The sign of z of a unit normal in the XY plane: +1 or -1 (the object coordinates are then mirrored).
fn plane_sign(n: &dxf::Vector) -> Result<f64, (bool, String)> {
    let len = (n.x * n.x + n.y * n.y + n.z * n.z).sqrt();
    if len.is_finite()
        && len > 0.0
        && (n.x / len).abs() <= PLANAR_TOL
        && (n.y / len).abs() <= PLANAR_TOL
    {
        Ok(n.z.signum())
    } else {
        Err((
            true,
            format!(
                "lies outside the XY plane (extrusion ({}, {}, {})); only 2D sections are meshed",
                n.x, n.y, n.z
            ),
        ))
    }
}

fn finite_positive(v: f64, what: &str) -> Result<f64, (bool, String)> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err((false, format!("{what} must be a positive number, not {v}")))
    }
}

/// A circle or arc in object coordinates of normal sign `zs`, angles in degrees.
fn arc(cx: f64, cy: f64, r: f64, a0: f64, a1: f64, zs: f64) -> Result<Shape, (bool, String)> {
    let r = finite_positive(r, "the radius")?;
    if !(a0.is_finite() && a1.is_finite()) {
        return Err((false, "an angle is not a finite number".into()));
    }
    let c = xy(cx, cy)?;
    let (a0, a1) = (a0.to_radians(), a1.to_radians());
    let sweep = ccw_sweep(a0, a1);
    Ok(if zs < 0.0 {
        Shape::Arc {
            c: [-c[0], c[1]],
            r,
            a0: mirror_angle(a0),
            sweep: -sweep,
        }
    } else {
        Shape::Arc { c, r, a0, sweep }
    })
}

/// The segments of a polyline (x, y, bulge per vertex), mirrored for a negative normal.
fn polyline(v: &[(f64, f64, f64)], closed: bool, zs: f64) -> Result<Vec<Shape>, (bool, String)> {
    let mut pts = Vec::with_capacity(v.len());
    for &(x, y, b) in v {
        let p = xy(zs * x, y)?;
        if !b.is_finite() {
            return Err((false, "a bulge is not a finite number".into()));
        }
        pts.push((p, zs * b));
    }
    let n = pts.len();
    let segs = if closed { n } else { n.saturating_sub(1) };
    Ok((0..segs)
        .map(|i| {
            let (p, b) = pts[i];
            Shape::from_bulge(p, pts[(i + 1) % n].0, b)
        })
        .collect())
}

fn shapes_of(e: &Entity) -> Result<Vec<Shape>, (bool, String)> {
    match &e.specific {
        EntityType::Line(l) => Ok(vec![Shape::Line {
            a: xy(l.p1.x, l.p1.y)?,
            b: xy(l.p2.x, l.p2.y)?,
        }]),
        EntityType::Arc(a) => {
            let zs = plane_sign(&a.normal)?;
            let (x, y) = (a.center.x, a.center.y);
            Ok(vec![arc(x, y, a.radius, a.start_angle, a.end_angle, zs)?])
        }
        EntityType::Circle(c) => {
            let zs = plane_sign(&c.normal)?;
            Ok(vec![arc(c.center.x, c.center.y, c.radius, 0.0, 360.0, zs)?])
        }
        EntityType::LwPolyline(p) => {
            let zs = plane_sign(&p.extrusion_direction)?;
            let v: Vec<_> = p.vertices.iter().map(|v| (v.x, v.y, v.bulge)).collect();
            polyline(&v, p.is_closed(), zs)
        }
        EntityType::Polyline(p) => {
            if p.is_3d_polyline() || p.is_3d_polygon_mesh() || p.is_polyface_mesh() {
                return Err((true, "a 3D polyline or mesh is not a 2D section".into()));
            }
            let zs = plane_sign(&p.normal)?;
            // a spline-fit polyline lists its frame (control) vertices beside the fitted ones: the fitted ones
            // are the curve
            let v: Vec<_> = p
                .vertices()
                .filter(|v| !v.is_spline_frame_control_point())
                .map(|v| (v.location.x, v.location.y, v.bulge))
                .collect();
            polyline(&v, p.is_closed(), zs)
        }
        EntityType::Ellipse(el) => Ok(vec![ellipse(el)?]),
        EntityType::Spline(s) => Ok(vec![spline(s)?]),
        _ => Err((
            true,
            "is not supported (LINE, ARC, CIRCLE, LWPOLYLINE, POLYLINE, ELLIPSE, SPLINE are; explode blocks and \
             regions before export)"
                .into(),
        )),
    }
}

fn ellipse(el: &dxf::entities::Ellipse) -> Result<Shape, (bool, String)> {
    let zs = plane_sign(&el.normal)?;
    let c = xy(el.center.x, el.center.y)?;
    let u = xy(el.major_axis.x, el.major_axis.y)?;
    let ratio = finite_positive(el.minor_axis_ratio, "the axis ratio")?;
    if u == [0.0, 0.0] {
        return Err((false, "the major axis has zero length".into()));
    }
    let (t0, t1) = (el.start_parameter, el.end_parameter);
    if !(t0.is_finite() && t1.is_finite()) {
        return Err((false, "a parameter is not a finite number".into()));
    }
    // minor axis: ratio · (normal × major axis)
    let v = [-zs * ratio * u[1], zs * ratio * u[0]];
    Ok(Shape::Ellipse {
        c,
        u,
        v,
        t0,
        sweep: ccw_sweep(t0, t1),
    })
}

fn spline(s: &dxf::entities::Spline) -> Result<Shape, (bool, String)> {
    if s.control_points.is_empty() {
        return Err((
            true,
            "is defined by fit points only; save it with its control points (e.g. as a NURBS spline)".into(),
        ));
    }
    let degree = usize::try_from(s.degree_of_curve)
        .ok()
        .filter(|&d| (1..=MAX_DEGREE).contains(&d))
        .ok_or((false, format!("has degree {}", s.degree_of_curve)))?;
    let n = s.control_points.len();
    let ctrl = s
        .control_points
        .iter()
        .map(|p| xy(p.x, p.y))
        .collect::<Result<Vec<_>, _>>()?;
    let knots = s.knot_values.clone();
    if n <= degree || knots.len() != n + degree + 1 {
        return Err((
            false,
            format!(
                "has {n} control points and {} knots for degree {degree} (needs at least {} control points and \
                 control points + degree + 1 knots)",
                knots.len(),
                degree + 1
            ),
        ));
    }
    if knots.iter().any(|k| !k.is_finite()) || knots.windows(2).any(|w| w[1] < w[0]) {
        return Err((
            false,
            "its knots are not a non-decreasing sequence of numbers".into(),
        ));
    }
    if knots[n] <= knots[degree] {
        return Err((false, "its knots leave an empty parameter range".into()));
    }
    let weights = if s.weight_values.is_empty() || s.weight_values.iter().all(|&w| w == 1.0) {
        Vec::new()
    } else if s.weight_values.len() == n
        && s.weight_values.iter().all(|w| w.is_finite() && *w > 0.0)
    {
        s.weight_values.clone()
    } else {
        return Err((
            false,
            format!(
                "has {} weights for {n} control points, or a weight that is not positive",
                s.weight_values.len()
            ),
        ));
    };
    Ok(Shape::Spline {
        degree,
        knots,
        ctrl,
        weights,
    })
}
