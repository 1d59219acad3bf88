//! Request → `Prepared`: the input validated, refused early when it would exceed the limits, triangulated at the
//! size its mesher wants, its steps carried to every triangulation vertex, its polylines named.

use super::job::{Job, Limits};
use super::sizes::count_estimate;
use crate::budget::Budget;
use crate::input::domain::{self, PolygonDomain, Transform};
use crate::input::meshinput;
use crate::input::sizing::SizeField;
use crate::input::triangulate::triangulate;
use crate::mesh::geom::{self, P2};
use crate::mesh::trimesh::TriMesh;
use crate::problem::{Problem, ProblemKind, Result};
use crate::request::{Geometry, MeshSettings, Pt};

/// Which mesher the triangulation is for: it sets the triangle size and whether a size field is built.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Purpose {
    /// Boundary triangles of about 0.9 h, graded by the size field (`input::sizing`); interior ones grow on large
    /// meshes (`interior_factor`).
    Quadcover,
    /// Triangles of about 3 h, uniform: three quads per triangle give about area/h² quads.
    TriSplit,
}

impl Purpose {
    /// Triangle size relative to h. Quadcover: about 2.5 triangles per quad, finer where the size field asks
    /// (coarser triangulations leave more meshes off the boundary, finer ones cost time without better quads;
    /// CHANGELOG.md has the figures).
    pub fn tri_size(self) -> f64 {
        match self {
            Purpose::Quadcover => 0.9,
            Purpose::TriSplit => 3.0,
        }
    }
}

/// Up to this many quads (area / h²) the interior triangles are as small as the boundary's (h_tri): what a
/// default request (about 1000 quads) and its first refinements were tuned on.
const FINE_QUADS: f64 = 4000.0;
/// The interior triangles grow with √(quads / FINE_QUADS) up to this multiple of h_tri: the field and the map
/// need the geometry resolved, not h, and the quads inside one triangle are exact affine copies. Measured at h/8:
/// with 3, gear and plate_holes have min SJ 0.879 and 0.825 (0.710 and 0.770 on the fine triangulation); with 4,
/// plate_holes fell to 0.750.
const MAX_INTERIOR_FACTOR: f64 = 3.0;

/// The interior triangle size over h_tri for a domain of `area` meshed at quad size `h`; the boundary split keeps
/// h_tri and the angle limit grades between the two.
fn interior_factor(area: f64, h: f64) -> f64 {
    let q = area / (h * h);
    if q.is_finite() {
        (q / FINE_QUADS).sqrt().clamp(1.0, MAX_INTERIOR_FACTOR)
    } else {
        1.0
    }
}

/// An input polyline as the answer names it.
#[derive(Debug, Clone)]
pub struct InputChain {
    /// "outer", "hole_k" or "feature_k".
    pub name: String,
    /// A loop (closed) or a feature (open).
    pub closed: bool,
    /// Its points in user coordinates, a loop's first point not repeated.
    pub points: Vec<Pt>,
}

/// The prepared input of one mesher run.
pub struct Prepared {
    pub tm: TriMesh,
    pub transform: Transform,
    /// Per step, per vertex of `tm` (internal coordinates).
    pub steps: Vec<Vec<P2>>,
    /// The loops (outer, holes) then the features.
    pub chains: Vec<InputChain>,
    /// The input boundary's segments (internal coordinates).
    pub input_boundary: Vec<(P2, P2)>,
    /// The target edge length h in user units.
    pub h_user: f64,
    /// The target edge length the request asked for (user units), when it was above the part's mean width
    /// (`mean_width`) and `h_user` is a third of that width instead.
    pub h_asked_user: Option<f64>,
    /// How the steps reach the triangulation's interior (polygon input with steps).
    pub steps_motion: Option<String>,
}

/// `extra`: size sources (internal point, size) added to the size field (quadcover's refinement retries).
pub fn prepare(
    job: &Job<'_>,
    budget: &Budget,
    purpose: Purpose,
    extra: &[(P2, f64)],
) -> Result<Prepared> {
    let (s, limits) = (job.settings, job.limits);
    match job.geometry {
        Geometry::Polygon {
            outer,
            holes,
            features,
            ..
        } => {
            let n = domain::polygon_point_count(outer, holes, features);
            check_vertex_count(n, limits, "/geometry")?;
            let d = domain::validate_polygon(outer, holes, features, s.corner_angle_deg)?;
            let p = prepare_polygon(&d, job, budget, purpose, extra)?;
            Ok(Prepared {
                chains: polygon_chains(outer, holes, features),
                ..p
            })
        }
        Geometry::Triangles { vertices, .. } | Geometry::Quads { vertices, .. } => {
            check_vertex_count(vertices.len(), limits, "/geometry/vertices")?;
            prepare_mesh(job, budget, purpose, extra)
        }
        Geometry::Dxf { .. } => Err(Problem::internal(
            "a DXF drawing reached the preparation unconverted",
        )),
    }
}

fn check_vertex_count(n: usize, limits: &Limits, pointer: &str) -> Result<()> {
    if n > limits.max_vertices {
        return Err(Problem::at(
            ProblemKind::TooLarge,
            pointer,
            format!(
                "{n} input vertices exceed the limit of {}",
                limits.max_vertices
            ),
        ));
    }
    Ok(())
}

fn prepare_polygon(
    d: &PolygonDomain,
    job: &Job<'_>,
    budget: &Budget,
    purpose: Purpose,
    extra: &[(P2, f64)],
) -> Result<Prepared> {
    let (steps_in, s) = (job.steps, job.settings);
    // polygon steps: positions of the input points per step (multi-geometry)
    let steps_pts = crate::input::steps::check_steps(steps_in, d.points.len(), &d.transform)?;
    // sizes in internal units: area_user = area·s² overflows near 1e300 and underflows near 1e-300
    let scale = d.transform.scale;
    let h_asked = s.target_edge_length.map_or(
        (d.area / crate::request::settings::DEFAULT_QUADS).sqrt(),
        |hu| hu / scale,
    );
    // quadcover clamps an h far above the part, where the mesh at the limit stays within the size limits;
    // tri-split meshes at any h
    let width = mean_width(d);
    let clamped = width / MIN_QUADS_ACROSS;
    let h = match purpose {
        Purpose::Quadcover
            if h_asked > width
                && too_large(d.area, clamped, scale, s).is_ok()
                && boundary_too_long(d, clamped, purpose.tri_size(), scale, s).is_ok() =>
        {
            clamped
        }
        _ => h_asked,
    };
    let h_asked_user = (h < h_asked).then_some(h_asked * scale);
    too_large(d.area, h, scale, s)?;
    boundary_too_long(d, h, purpose.tri_size(), scale, s)?;
    let curves = super::sizes::domain_curves(d);
    let requested =
        super::sizes::requested(s, &curves, &d.transform, (h, d.area), d.area / (h * h))?;
    // quadcover refines where one size h cannot follow the boundary or the request asks (input::sizing);
    // tri-split keeps h
    let size = match purpose {
        Purpose::Quadcover => SizeField::for_domain(d, h, extra, &requested, budget)?,
        Purpose::TriSplit => SizeField::uniform(h),
    };
    let h_tri = h * purpose.tri_size();
    let h_interior = match purpose {
        Purpose::Quadcover => h_tri * interior_factor(d.area, h),
        Purpose::TriSplit => h_tri,
    };
    let tm = triangulate(d, h_tri, h_interior, h, &size, true, budget)?;
    let mut steps = crate::input::steps::harmonic_steps(d, &tm, &steps_pts)?;
    let mut steps_motion =
        (!steps.is_empty()).then(|| crate::input::steps::HARMONIC_MOTION.to_string());
    if let Some(m) = job.motion.filter(|m| m.steps() == steps.len()) {
        crate::input::steps::follow_motion(d, &tm, &mut steps, m);
        steps_motion = Some(crate::multi::motion::FIELD_MOTION.to_string());
    }
    let mut input_boundary = Vec::new();
    for ring in &d.rings {
        for i in 0..ring.len() {
            input_boundary.push((d.points[ring[i]], d.points[ring[(i + 1) % ring.len()]]));
        }
    }
    Ok(Prepared {
        tm,
        transform: d.transform,
        steps,
        chains: Vec::new(),
        input_boundary,
        h_user: h * scale,
        h_asked_user,
        steps_motion,
    })
}

/// Quads across the part's mean width (`mean_width`) that quadcover meshes an h above that width at: at h = width / 3
/// all 30 shared shapes mesh with quadcover, at width / 2 gear and dart_10deg fall back (their teeth and tip get one
/// quad). Only an h above the whole width is clamped: plate_holes (its holes' perimeters lower its mean width to 30)
/// meshes at h = 12 with quadcover, and worse at the 10.0 of width / 3.
const MIN_QUADS_ACROSS: f64 = 3.0;

/// A polygon's mean width: 2·area / perimeter (a strip's width, an annulus's ring). An h above it leaves the field
/// and the grid map too few triangles across the part (on the shared shapes at h = 10⁴, every one fell back to
/// tri-split).
fn mean_width(d: &PolygonDomain) -> f64 {
    let perimeter: f64 = d
        .rings
        .iter()
        .map(|r| {
            (0..r.len())
                .map(|i| geom::dist(d.points[r[i]], d.points[r[(i + 1) % r.len()]]))
                .sum::<f64>()
        })
        .sum();
    if perimeter > 0.0 {
        2.0 * d.area / perimeter
    } else {
        f64::INFINITY
    }
}

/// The loops then the features of a polygon request, a repeated closing point dropped.
fn polygon_chains(outer: &[Pt], holes: &[Vec<Pt>], features: &[Vec<Pt>]) -> Vec<InputChain> {
    let strip = |p: &[Pt]| -> Vec<Pt> {
        if p.len() >= 2 && p[0] == p[p.len() - 1] {
            p[..p.len() - 1].to_vec()
        } else {
            p.to_vec()
        }
    };
    let chain = |name: String, closed: bool, points: Vec<Pt>| InputChain {
        name,
        closed,
        points,
    };
    let mut chains = vec![chain("outer".into(), true, strip(outer))];
    for (k, hl) in holes.iter().enumerate() {
        chains.push(chain(format!("hole_{}", k + 1), true, strip(hl)));
    }
    for (k, f) in features.iter().enumerate() {
        chains.push(chain(format!("feature_{}", k + 1), false, f.clone()));
    }
    chains
}

fn prepare_mesh(
    job: &Job<'_>,
    budget: &Budget,
    purpose: Purpose,
    extra: &[(P2, f64)],
) -> Result<Prepared> {
    let (g, steps_in, s) = (job.geometry, job.steps, job.settings);
    let corner_deg = s.corner_angle_deg;
    let (mut tm, transform, steps_int) = match g {
        Geometry::Triangles {
            vertices,
            triangles,
            features,
        } => meshinput::from_triangles(vertices, triangles, features, corner_deg, steps_in)?,
        Geometry::Quads {
            vertices,
            quads,
            features,
        } => meshinput::from_quads(vertices, quads, features, corner_deg, steps_in)?,
        Geometry::Polygon { .. } | Geometry::Dxf { .. } => {
            return Err(Problem::new(
                ProblemKind::Internal,
                "a polygon reached the mesh-input preparation",
            ))
        }
    };
    let scale = transform.scale;
    // h: given, or the mean boundary edge length of the input mesh
    let (mut blen, mut bcount) = (0.0, 0usize);
    for l in &tm.loops {
        for i in 0..l.len() {
            blen += geom::dist(
                tm.verts[l[i] as usize],
                tm.verts[l[(i + 1) % l.len()] as usize],
            );
            bcount += 1;
        }
    }
    let h_user = s
        .target_edge_length
        .unwrap_or(blen / bcount.max(1) as f64 * scale);
    let est_quads = tm.n_tris() as u64 * 3;
    if est_quads > s.max_quads {
        return Err(Problem::at(
            ProblemKind::TooLarge,
            "/geometry",
            format!(
                "the mesh gives about {est_quads} quads, above {}",
                s.max_quads_text
            ),
        ));
    }
    tm.h = h_user / scale;
    let curves = super::sizes::mesh_curves(&tm);
    let requested =
        super::sizes::requested(s, &curves, &transform, (tm.h, tm.area()), est_quads as f64)?;
    if purpose == Purpose::Quadcover {
        tm.size = SizeField::for_mesh(&tm, extra, &requested, budget)?;
        tm.sized = requested.iter().any(|r| r.size < tm.h) && !tm.size.is_empty();
    }
    // steps per TriMesh vertex
    let mut inv = vec![u32::MAX; tm.n_verts()];
    for (i, &v) in tm.point_vertex.iter().enumerate() {
        if v != u32::MAX {
            inv[v as usize] = i as u32;
        }
    }
    let steps: Vec<Vec<P2>> = steps_int
        .iter()
        .map(|st| inv.iter().map(|&i| st[i as usize]).collect())
        .collect();
    let (chains, input_boundary) = mesh_chains(&tm, &transform);
    Ok(Prepared {
        tm,
        transform,
        steps,
        chains,
        input_boundary,
        h_user,
        h_asked_user: None,
        steps_motion: None,
    })
}

/// The loops (outer, then holes) and features of a triangulated input, and its boundary segments.
fn mesh_chains(tm: &TriMesh, transform: &Transform) -> (Vec<InputChain>, Vec<(P2, P2)>) {
    let user = |l: &[u32]| -> Vec<Pt> {
        l.iter()
            .map(|&v| transform.to_user(tm.verts[v as usize]))
            .collect()
    };
    let mut chains = Vec::new();
    let mut input_boundary = Vec::new();
    for (k, l) in tm.loops.iter().enumerate() {
        let name = if k == 0 {
            "outer".to_string()
        } else {
            format!("hole_{k}")
        };
        chains.push(InputChain {
            name,
            closed: true,
            points: user(l),
        });
        for i in 0..l.len() {
            input_boundary.push((
                tm.verts[l[i] as usize],
                tm.verts[l[(i + 1) % l.len()] as usize],
            ));
        }
    }
    for (k, f) in tm.features.iter().enumerate() {
        chains.push(InputChain {
            name: format!("feature_{}", k + 1),
            closed: false,
            points: user(f),
        });
    }
    (chains, input_boundary)
}

/// Refuses when area/h² (both internal) exceeds max_quads; `scale` turns the smallest h back to user units.
fn too_large(area: f64, h: f64, scale: f64, s: &MeshSettings) -> Result<()> {
    let max_quads = s.max_quads;
    let est = area / (h * h);
    if est.is_nan() || est > max_quads as f64 {
        let hmin = (area / max_quads as f64).sqrt() * scale;
        return Err(Problem::at(
            ProblemKind::TooLarge,
            "/options/target_edge_length",
            format!(
                "the estimated output (area/h² ≈ {} quads) exceeds {}; use target_edge_length ≥ {hmin:.4e}",
                count_estimate(est),
                s.max_quads_text
            ),
        ));
    }
    Ok(())
}

/// Refuses, before triangulating, a boundary that would be split into more segments than max_quads allows
/// (each boundary segment carries at least one quad): a sliver's area says little about its output.
fn boundary_too_long(
    d: &PolygonDomain,
    h: f64,
    tri_size_factor: f64,
    scale: f64,
    s: &MeshSettings,
) -> Result<()> {
    let max_quads = s.max_quads;
    let h_tri = h * tri_size_factor;
    let mut length = 0.0;
    let mut segments = 0.0;
    let mut add = |a: usize, b: usize| {
        let l = geom::dist(d.points[a], d.points[b]);
        length += l;
        segments += (l / h_tri).ceil().max(1.0);
    };
    for ring in &d.rings {
        for i in 0..ring.len() {
            add(ring[i], ring[(i + 1) % ring.len()]);
        }
    }
    for f in &d.features {
        for w in f.points.windows(2) {
            add(w[0], w[1]);
        }
    }
    if segments.is_nan() || segments > max_quads as f64 {
        let hmin = length / (max_quads as f64 * tri_size_factor) * scale;
        return Err(Problem::at(
            ProblemKind::TooLarge,
            "/options/target_edge_length",
            format!("the boundary and features need about {} segments at target_edge_length {:.4e}, above {} (a domain very thin for its length, such as a sliver); use target_edge_length ≥ {hmin:.4e}", count_estimate(segments), h * scale, s.max_quads_text),
        ));
    }
    Ok(())
}
