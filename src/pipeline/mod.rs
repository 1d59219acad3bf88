//! The one library call the CLI and the service share: request → validated, meshed, checked answer.
//!
//! `mesh` resolves the options once (`MeshSettings`), reads a DXF drawing into the polygon of its chosen region
//! (`input::dxf`, flattened for the h the mesh will use; its exact curves ride along in the `Job` for order 2's
//! boundary nodes, `second_order`), runs the quadcover search (`strategy`) when quadcover is
//! asked for, and otherwise — or when the search found no valid mesh — the tri-split baseline, whose answer says
//! why (`diagnostics.fallback_reason`). Every returned mesh has passed `finish::validate_quads`. Named boundary
//! groups (`geometry.groups`, checked before any meshing; a drawing's layers) are mapped onto the final mesh's
//! boundary edges last (`groups`), so they never change a mesh.

pub mod finish;
pub mod groups;
pub mod job;
pub mod prepare;
pub mod second_order;
pub mod sizes;
pub mod strategy;
pub mod timer;

pub use crate::request::parse_request;
pub use crate::request::settings::SERVER_QUAD_CAP;
pub use job::{Job, Limits, Meshed};

use crate::baseline::tri_split::tri_split;
use crate::budget::{Budget, Stage};
use crate::input::curves::BoundaryCurves;
use crate::input::dxf;
use crate::problem::{Problem, ProblemKind, Result};
use crate::request::{Algorithm, Element, Geometry, MeshRequest, MeshSettings};
use finish::{Origin, Provenance};
use prepare::{prepare, Purpose};
use strategy::Ending;
use timer::Timer;

/// Meshes a request: validation, triangulation, meshing, checks, quality, answer in user coordinates.
pub fn mesh(req: &MeshRequest, limits: &Limits, budget: &Budget) -> Result<Meshed> {
    mesh_with(req, limits, budget, false)
}

/// `mesh`, keeping the quadcover stages' field and uv pictures when `overlays` (an SVG with those layers).
pub fn mesh_with(
    req: &MeshRequest,
    limits: &Limits,
    budget: &Budget,
    overlays: bool,
) -> Result<Meshed> {
    mesh_job(req, limits, budget, overlays, None)
}

/// `mesh` for a polygon request whose steps' interior motion is known (`multi::motion`): the simulation loop.
pub fn mesh_moving(
    req: &MeshRequest,
    limits: &Limits,
    budget: &Budget,
    motion: &dyn crate::multi::motion::Motion,
) -> Result<Meshed> {
    mesh_job(req, limits, budget, false, Some(motion))
}

fn mesh_job(
    req: &MeshRequest,
    limits: &Limits,
    budget: &Budget,
    overlays: bool,
    motion: Option<&dyn crate::multi::motion::Motion>,
) -> Result<Meshed> {
    let settings = MeshSettings::resolve_capped(req, limits.max_quads, limits.max_quads_origin)?;
    if let Geometry::Polygon {
        outer,
        holes,
        groups,
        ..
    } = &req.geometry
    {
        crate::request::groups::check_polygon_groups(groups, outer, holes)?;
    }
    let drawing = from_dxf(req, &settings, limits)?;
    let job = Job {
        name: req.name.clone(),
        geometry: drawing.as_ref().map_or(&req.geometry, |d| &d.1),
        steps: req.steps.as_deref().unwrap_or(&[]),
        settings: &settings,
        limits,
        overlays,
        curves: drawing.as_ref().map(|d| &d.0.curves),
        motion,
    };
    // the polygon's problems point into fields a DXF request does not have
    run(&job, budget).map_err(|p| match &drawing {
        Some((s, _)) => dxf::relocate(p, s),
        None => p,
    })
}

/// The quadcover search when asked for, the baseline when asked for or when the search found no valid mesh.
fn run(job: &Job<'_>, budget: &Budget) -> Result<Meshed> {
    let mut timer = Timer::new();
    let ending = match job.settings.algorithm {
        Algorithm::Quadcover => strategy::run(job, budget, &mut timer)?,
        Algorithm::TriSplit => Ending::Fallback(Box::default()),
    };
    let mut m = match ending {
        Ending::Answer(m) => *m,
        Ending::Fallback(f) => baseline(job, *f, timer, budget)?,
    };
    fem_extras(&mut m, job.settings, job.curves)?;
    // after order 2: the groups list their edges' mid-side nodes
    if let Geometry::Polygon { groups, .. } = job.geometry {
        groups::attach(&mut m, groups);
    }
    Ok(m)
}

/// The finite-element options: the element an `inp` deck names (axisymmetric needs x >= 0: x is the radius) and
/// order 2's mid-side nodes (on the drawing's curves for DXF input).
fn fem_extras(
    m: &mut Meshed,
    settings: &MeshSettings,
    curves: Option<&BoundaryCurves>,
) -> Result<()> {
    m.element = settings.element;
    if settings.element == Element::Axisymmetric {
        let min_x = m
            .answer
            .vertices
            .iter()
            .map(|p| p[0])
            .fold(f64::INFINITY, f64::min);
        // the tolerance: rounding of a vertex that lies on the axis
        if min_x < -1e-9 * m.answer.diagnostics.target_edge_length {
            return Err(Problem::at(
                ProblemKind::InvalidGeometry,
                "/options/element",
                format!("axisymmetric elements need x >= 0 (x is the radius); the mesh reaches x = {min_x}"),
            ));
        }
    }
    if settings.order == 2 {
        second_order::elevate(m, curves);
    }
    Ok(())
}

/// A DXF drawing as the polygon of its chosen region, flattened for the h the mesh will use (None: not DXF).
/// The request with a DXF drawing replaced by the polygon of its chosen region (flattened for the request's h,
/// its layers as groups); any other request as it is. The simulation loop meshes that polygon at every
/// iteration, so that its steps (positions of the polygon's points) keep one vertex order.
pub fn as_polygon(req: &MeshRequest, limits: &Limits) -> Result<MeshRequest> {
    let settings = MeshSettings::resolve_capped(req, limits.max_quads, limits.max_quads_origin)?;
    let mut r = req.clone();
    if let Some((_, g)) = from_dxf(req, &settings, limits)? {
        r.geometry = g;
    }
    Ok(r)
}

fn from_dxf(
    req: &MeshRequest,
    settings: &MeshSettings,
    limits: &Limits,
) -> Result<Option<(dxf::DxfSection, Geometry)>> {
    let Geometry::Dxf {
        content,
        layer,
        region,
    } = &req.geometry
    else {
        return Ok(None);
    };
    if req.steps.as_ref().is_some_and(|s| !s.is_empty()) {
        return Err(Problem::at(
            ProblemKind::InvalidSteps,
            "/steps",
            "steps need a fixed vertex order, and a DXF drawing's flattened vertices depend on h: send the \
             polygon (geometry type polygon) with steps instead",
        ));
    }
    let s = dxf::section(
        content,
        &dxf::Choice {
            layer: layer.as_deref(),
            region: *region,
            target_edge_length: settings.target_edge_length,
            corner_angle_deg: settings.corner_angle_deg,
            max_points: limits.max_vertices,
        },
    )?;
    let g = Geometry::Polygon {
        outer: s.outer.clone(),
        holes: s.holes.clone(),
        features: Vec::new(),
        groups: s.groups.clone(),
    };
    Ok(Some((s, g)))
}

/// The tri-split baseline (asked for, or the last resort after the quadcover search).
fn baseline(
    job: &Job<'_>,
    fallback: strategy::Fallback,
    mut timer: Timer,
    budget: &Budget,
) -> Result<Meshed> {
    let p = prepare(job, budget, Purpose::TriSplit, &[])?;
    timer.lap(Stage::Triangulate);
    budget.check(Stage::TriSplit)?;
    let diag = finish::diagnostics(
        &p,
        Provenance {
            requested: job.settings.algorithm,
            algorithm: Algorithm::TriSplit,
            triangles: p.tm.n_tris(),
            fallback_reason: fallback.reason,
            report: fallback.report.as_ref(),
            attempts: None,
            failure: fallback.failure,
        },
    );
    let q = tri_split(&p.tm);
    timer.lap(Stage::TriSplit);
    budget.check(Stage::Validate)?;
    finish::validate_quads(&q, &p.tm, &p.input_boundary, 1e-9, 0.0, budget)?.map_err(|e| {
        Problem::new(
            ProblemKind::Internal,
            format!(
                "the tri-split mesh failed its check: {}",
                e.describe(|x| p.transform.to_user(x))
            ),
        )
    })?;
    timer.lap(Stage::Validate);
    let origin = Origin {
        mesh: &p.tm,
        steps: &p.steps,
    };
    let mut m = finish::finish(job.name.clone(), &p, origin, q, diag, timer, budget)?;
    m.overlays = fallback
        .overlay
        .map(|o| finish::overlays(&p.transform, &o, p.h_user));
    Ok(m)
}
