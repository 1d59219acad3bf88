//! The one library call the CLI and the service share: request -> validated, meshed, checked answer.

use crate::baseline::tri_split::tri_split;
use crate::budget::Budget;
use crate::input::domain::{self, Transform};
use crate::input::meshinput;
use crate::input::triangulate::triangulate;
use crate::io::{Export, NamedChain};
use crate::mesh::geom::P2;
use crate::mesh::quadmesh::QuadMesh;
use crate::mesh::trimesh::TriMesh;
use crate::problem::{Problem, ProblemKind, Result};
use crate::quality;
use crate::request::{Algorithm, Diagnostics, Geometry, MeshAnswer, MeshRequest, Pt};
use std::collections::BTreeMap;
use std::time::Instant;

/// Triangle size of tri-split relative to h: three quads per triangle of edge ~3h give about area/h² quads.
const TRI_SPLIT_SIZE: f64 = 3.0;

/// Server-side limits applied before any work.
#[derive(Debug, Clone)]
pub struct Limits {
    pub max_vertices: usize,
    pub max_quads: u64,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            max_vertices: 250_000,
            max_quads: 250_000,
        }
    }
}

/// Parses a JSON request body. Syntax errors (including numbers out of range and nesting too deep) are 400;
/// well-formed JSON that does not match the schema is 422 with a pointer to the offending field.
pub fn parse_request(body: &[u8]) -> Result<MeshRequest> {
    let de = &mut serde_json::Deserializer::from_slice(body);
    match serde_path_to_error::deserialize::<_, MeshRequest>(de) {
        Ok(r) => Ok(r),
        Err(e) => {
            let pointer = pointer_of_path(e.path());
            let inner = e.into_inner();
            match inner.classify() {
                serde_json::error::Category::Data => {
                    // internally tagged enums buffer their content and lose the path: find it again
                    if pointer == "/geometry" {
                        if let Some((p, why)) = locate_geometry_error(body) {
                            return Err(Problem::at(ProblemKind::InvalidRequest, p, why));
                        }
                    }
                    Err(Problem::at(
                        ProblemKind::InvalidRequest,
                        pointer,
                        inner.to_string(),
                    ))
                }
                _ => Err(Problem::at(
                    ProblemKind::MalformedJson,
                    pointer,
                    inner.to_string(),
                )),
            }
        }
    }
}

/// Re-reads `/geometry` as the struct its `type` names, to point at the offending field.
fn locate_geometry_error(body: &[u8]) -> Option<(String, String)> {
    #[derive(serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct PolygonG {
        #[serde(rename = "type")]
        t: String,
        outer: Vec<Pt>,
        #[serde(default)]
        holes: Vec<Vec<Pt>>,
        #[serde(default)]
        features: Vec<Vec<Pt>>,
    }
    #[derive(serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct TrianglesG {
        #[serde(rename = "type")]
        t: String,
        vertices: Vec<Pt>,
        triangles: Vec<[i64; 3]>,
        #[serde(default)]
        features: Vec<[i64; 2]>,
    }
    #[derive(serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct QuadsG {
        #[serde(rename = "type")]
        t: String,
        vertices: Vec<Pt>,
        quads: Vec<[i64; 4]>,
        #[serde(default)]
        features: Vec<[i64; 2]>,
    }
    let v: serde_json::Value = serde_json::from_slice(body).ok()?;
    let g = v.get("geometry")?;
    let t = g.get("type").and_then(|t| t.as_str());
    let err = match t {
        Some("polygon") => serde_path_to_error::deserialize::<_, PolygonG>(g).err(),
        Some("triangles") => serde_path_to_error::deserialize::<_, TrianglesG>(g).err(),
        Some("quads") => serde_path_to_error::deserialize::<_, QuadsG>(g).err(),
        Some(other) => {
            return Some((
                "/geometry/type".into(),
                format!("unknown geometry type '{other}' (polygon, triangles, quads)"),
            ))
        }
        None => {
            return Some((
                "/geometry/type".into(),
                "missing geometry type (polygon, triangles, quads)".into(),
            ))
        }
    }?;
    let p = format!("/geometry{}", pointer_of_path(err.path()));
    Some((p, err.into_inner().to_string()))
}

fn pointer_of_path(p: &serde_path_to_error::Path) -> String {
    use serde_path_to_error::Segment;
    let mut s = String::new();
    for seg in p.iter() {
        match seg {
            Segment::Seq { index } => s.push_str(&format!("/{index}")),
            Segment::Map { key } => {
                s.push_str(&format!("/{}", key.replace('~', "~0").replace('/', "~1")))
            }
            Segment::Enum { .. } | Segment::Unknown => {}
        }
    }
    s
}

/// A meshed, validated answer plus what the writers need.
#[derive(Debug, Clone)]
pub struct Meshed {
    pub answer: MeshAnswer,
    /// Cross-field and uv overlays of the quadcover stages (for `?format=svg&layers=field,uv`).
    pub overlays: Option<(crate::io::svg::FieldOverlay, crate::io::svg::UvOverlay)>,
    pub chains: Vec<NamedChain>,
    pub corners: Vec<u32>,
    pub scaled_jacobian: Vec<f64>,
    pub irregular: Vec<(u32, u32)>,
}

impl Meshed {
    pub fn export(&self) -> Export<'_> {
        Export {
            answer: &self.answer,
            chains: self.chains.clone(),
            corners: self.corners.clone(),
            scaled_jacobian: self.scaled_jacobian.clone(),
            irregular: self.irregular.clone(),
        }
    }
}

#[derive(Clone)]
struct Timer(BTreeMap<String, f64>, Instant);
impl Timer {
    fn new() -> Self {
        Timer(BTreeMap::new(), Instant::now())
    }
    fn lap(&mut self, stage: &str) {
        let ms = self.1.elapsed().as_secs_f64() * 1e3;
        metrics::histogram!("quadmesh_stage_seconds", "stage" => stage.to_string())
            .record(ms / 1e3);
        *self.0.entry(stage.to_string()).or_insert(0.0) += ms;
        self.1 = Instant::now();
    }
}

/// The prepared input: a triangulation, its transform, steps in internal coordinates, input polylines.
struct Prepared {
    tm: TriMesh,
    transform: Transform,
    steps: Vec<Vec<P2>>, // per step, per TriMesh vertex
    chains_input: Vec<(String, bool, Vec<Pt>)>,
    input_boundary: Vec<(P2, P2)>,
    h_user: f64,
    /// How the steps reach the triangulation's interior (polygon input with steps).
    steps_motion: Option<String>,
}

fn check_options(req: &MeshRequest) -> Result<(Option<f64>, f64)> {
    let o = req.options.clone().unwrap_or_default();
    if let Some(h) = o.target_edge_length {
        if !(h.is_finite() && h > 0.0) {
            return Err(Problem::at(
                ProblemKind::InvalidRequest,
                "/options/target_edge_length",
                "must be a positive number",
            ));
        }
    }
    let ca = o.corner_angle_deg.unwrap_or(30.0);
    if !(ca.is_finite() && ca > 0.0 && ca < 180.0) {
        return Err(Problem::at(
            ProblemKind::InvalidRequest,
            "/options/corner_angle_deg",
            "must lie strictly between 0 and 180 degrees",
        ));
    }
    if o.deadline_ms == Some(0) {
        return Err(Problem::at(
            ProblemKind::InvalidRequest,
            "/options/deadline_ms",
            "must be at least 1",
        ));
    }
    if o.max_quads == Some(0) {
        return Err(Problem::at(
            ProblemKind::InvalidRequest,
            "/options/max_quads",
            "must be at least 1",
        ));
    }
    Ok((o.target_edge_length, ca))
}

/// Refuses when area/h² (both internal) exceeds max_quads; `scale` turns the smallest h back to user units.
fn too_large(area: f64, h: f64, scale: f64, max_quads: u64) -> Result<()> {
    let est = area / (h * h);
    if est.is_nan() || est > max_quads as f64 {
        let hmin = (area / max_quads as f64).sqrt() * scale;
        return Err(Problem::at(
            ProblemKind::TooLarge,
            "/options/target_edge_length",
            format!("the estimated output (area/h² ≈ {est:.0} quads) exceeds max_quads = {max_quads}; use target_edge_length ≥ {hmin:.4e}"),
        ));
    }
    Ok(())
}

/// Refuses, before triangulating, a boundary that would be split into more segments than max_quads allows
/// (each boundary segment carries at least one quad): a sliver's area says little about its output.
fn boundary_too_long(
    d: &domain::PolygonDomain,
    h: f64,
    tri_size_factor: f64,
    scale: f64,
    max_quads: u64,
) -> Result<()> {
    let h_tri = h * tri_size_factor;
    let mut length = 0.0;
    let mut segments = 0.0;
    let mut add = |a: usize, b: usize| {
        let l = crate::mesh::geom::dist(d.points[a], d.points[b]);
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
            format!("the boundary and features need about {segments:.0} segments at target_edge_length {:.4e}, above max_quads = {max_quads} (a domain very thin for its length, such as a sliver); use target_edge_length ≥ {hmin:.4e}", h * scale),
        ));
    }
    Ok(())
}

/// `extra`: size sources (internal point, size) added to the size field (quadcover's refinement retries).
fn prepare(
    req: &MeshRequest,
    limits: &Limits,
    budget: &Budget,
    tri_size_factor: f64,
    extra: &[(P2, f64)],
) -> Result<Prepared> {
    let (h_opt, corner_deg) = check_options(req)?;
    let max_quads = req
        .options
        .as_ref()
        .and_then(|o| o.max_quads)
        .map_or(limits.max_quads, |m| m.min(limits.max_quads));
    let steps_in: &[Vec<Pt>] = req.steps.as_deref().unwrap_or(&[]);
    match &req.geometry {
        Geometry::Polygon {
            outer,
            holes,
            features,
        } => {
            let n = domain::polygon_point_count(outer, holes, features);
            if n > limits.max_vertices {
                return Err(Problem::at(
                    ProblemKind::TooLarge,
                    "/geometry",
                    format!(
                        "{n} input vertices exceed the limit of {}",
                        limits.max_vertices
                    ),
                ));
            }
            let d = domain::validate_polygon(outer, holes, features, corner_deg)?;
            // polygon steps: positions of the input points per step (multi-geometry, src/multi.rs)
            let steps_pts =
                crate::input::steps::check_steps(steps_in, d.points.len(), &d.transform)?;
            // sizes in internal units: area_user = area·s² overflows near 1e300 and underflows near 1e-300
            let s = d.transform.scale;
            let h = h_opt.map_or((d.area / 1000.0).sqrt(), |hu| hu / s);
            let h_user = h * s;
            too_large(d.area, h, s, max_quads)?;
            boundary_too_long(&d, h, tri_size_factor, s, max_quads)?;
            // quadcover refines where one size h cannot follow the boundary (src/sizing.rs); tri-split keeps h
            let size = if tri_size_factor == QUADCOVER_TRI_SIZE {
                crate::input::sizing::SizeField::for_domain(&d, h, extra, budget)?
            } else {
                crate::input::sizing::SizeField::uniform(h)
            };
            let tm = triangulate(&d, h * tri_size_factor, h, &size, budget)?;
            let steps = crate::input::steps::harmonic_steps(&d, &tm, &steps_pts)?;
            let steps_motion =
                (!steps.is_empty()).then(|| crate::input::steps::HARMONIC_MOTION.to_string());
            let mut chains_input = Vec::new();
            let strip = |p: &Vec<Pt>| -> Vec<Pt> {
                if p.len() >= 2 && p[0] == p[p.len() - 1] {
                    p[..p.len() - 1].to_vec()
                } else {
                    p.clone()
                }
            };
            chains_input.push(("outer".to_string(), true, strip(outer)));
            for (k, hl) in holes.iter().enumerate() {
                chains_input.push((format!("hole_{}", k + 1), true, strip(hl)));
            }
            for (k, f) in features.iter().enumerate() {
                chains_input.push((format!("feature_{}", k + 1), false, f.clone()));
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
                chains_input,
                input_boundary,
                h_user,
                steps_motion,
            })
        }
        g => {
            let n = match g {
                Geometry::Triangles { vertices, .. } | Geometry::Quads { vertices, .. } => {
                    vertices.len()
                }
                Geometry::Polygon { .. } => 0,
            };
            if n > limits.max_vertices {
                return Err(Problem::at(
                    ProblemKind::TooLarge,
                    "/geometry/vertices",
                    format!(
                        "{n} input vertices exceed the limit of {}",
                        limits.max_vertices
                    ),
                ));
            }
            let (mut tm, transform, steps_int) = match g {
                Geometry::Triangles {
                    vertices,
                    triangles,
                    features,
                } => {
                    meshinput::from_triangles(vertices, triangles, features, corner_deg, steps_in)?
                }
                Geometry::Quads {
                    vertices,
                    quads,
                    features,
                } => meshinput::from_quads(vertices, quads, features, corner_deg, steps_in)?,
                Geometry::Polygon { .. } => {
                    return Err(Problem::new(
                        ProblemKind::Internal,
                        "unreachable geometry branch",
                    ))
                }
            };
            let s = transform.scale;
            let area_user = tm.area() * s * s;
            // h: given, or the mean boundary edge length of the input mesh
            let mut blen = 0.0;
            let mut bcount = 0usize;
            for l in &tm.loops {
                for i in 0..l.len() {
                    blen += crate::mesh::geom::dist(
                        tm.verts[l[i] as usize],
                        tm.verts[l[(i + 1) % l.len()] as usize],
                    );
                    bcount += 1;
                }
            }
            let h_user = h_opt.unwrap_or(blen / bcount.max(1) as f64 * s);
            let est_quads = tm.n_tris() as u64 * 3;
            if est_quads > max_quads {
                return Err(Problem::at(
                    ProblemKind::TooLarge,
                    "/geometry",
                    format!(
                        "the mesh gives about {est_quads} quads, above max_quads = {max_quads}"
                    ),
                ));
            }
            let _ = area_user;
            tm.h = h_user / s;
            if tri_size_factor == QUADCOVER_TRI_SIZE {
                tm.size = crate::input::sizing::SizeField::for_mesh(&tm, extra, budget)?;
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
                .map(|s| inv.iter().map(|&i| s[i as usize]).collect())
                .collect();
            let mut chains_input = Vec::new();
            let mut input_boundary = Vec::new();
            for (k, l) in tm.loops.iter().enumerate() {
                let name = if k == 0 {
                    "outer".to_string()
                } else {
                    format!("hole_{k}")
                };
                chains_input.push((
                    name,
                    true,
                    l.iter()
                        .map(|&v| transform.to_user(tm.verts[v as usize]))
                        .collect(),
                ));
                for i in 0..l.len() {
                    input_boundary.push((
                        tm.verts[l[i] as usize],
                        tm.verts[l[(i + 1) % l.len()] as usize],
                    ));
                }
            }
            for (k, f) in tm.features.iter().enumerate() {
                chains_input.push((
                    format!("feature_{}", k + 1),
                    false,
                    f.iter()
                        .map(|&v| transform.to_user(tm.verts[v as usize]))
                        .collect(),
                ));
            }
            Ok(Prepared {
                tm,
                transform,
                steps,
                chains_input,
                input_boundary,
                h_user,
                steps_motion: None,
            })
        }
    }
}

/// Checks a quad mesh before it may be returned: Ok(Err(reason)) when it fails, Err(problem) when the budget ran out.
pub fn validate_quads(
    q: &QuadMesh,
    tm: &TriMesh,
    input_boundary: &[(P2, P2)],
    hausdorff_rel_max: f64,
    min_sj: f64,
    budget: &Budget,
) -> Result<std::result::Result<f64, String>> {
    if let Err(e) = q.check_with(min_sj) {
        return Ok(Err(e));
    }
    budget.check("validate")?;
    let topo = quality::topology(q.verts.len(), &q.quads);
    if q.corners.len() != tm.corners.len() {
        return Ok(Err(format!(
            "{} of {} input corners are quad vertices",
            q.corners.len(),
            tm.corners.len()
        )));
    }
    for (&qc, &tc) in q.corners.iter().zip(&tm.corners) {
        let ok = (qc as usize) < q.verts.len()
            && topo.incident[qc as usize] > 0
            && crate::mesh::geom::dist(q.verts[qc as usize], tm.verts[tc as usize]) <= 1e-12;
        if !ok {
            let u = tm.verts[tc as usize];
            return Ok(Err(format!(
                "the input corner at internal ({:.4}, {:.4}) is not a quad vertex",
                u[0], u[1]
            )));
        }
    }
    let mesh_b: Vec<(P2, P2)> = topo
        .boundary_edges
        .iter()
        .map(|&(a, b)| (q.verts[a as usize], q.verts[b as usize]))
        .collect();
    let hd = quality::hausdorff(&mesh_b, input_boundary, tm.h / 20.0, budget)? / tm.h;
    if hd > hausdorff_rel_max {
        return Ok(Err(format!(
            "the quad boundary is {hd:.3} h from the input boundary"
        )));
    }
    Ok(Ok(hd))
}

/// Meshes a request: validation, triangulation, meshing, checks, quality, answer in user coordinates.
pub fn mesh(req: &MeshRequest, limits: &Limits, budget: &Budget) -> Result<Meshed> {
    let mut timer = Timer::new();
    let requested = req
        .options
        .as_ref()
        .and_then(|o| o.algorithm)
        .unwrap_or_default();
    let seed = req.options.as_ref().and_then(|o| o.seed).unwrap_or(0);
    let mut fallback_reason = None;
    let mut qc_diag: Option<(serde_json::Value, serde_json::Value, serde_json::Value)> = None;
    let mut overlays = None;
    // quadcover; where the integer grid map keeps flipped triangles, the size is halved around them and quadcover
    // runs again (at most QUADCOVER_REFINE_RETRIES times); a valid mesh whose boundary is more than
    // QUADCOVER_BOUNDARY_TARGET·h off the input runs again with the size reduced where it is off (at most
    // QUADCOVER_BOUNDARY_RUNS times), then it or a failed run moves on to the next of QUADCOVER_VARIANTS while
    // time is left (the second variant also for a first mesh on the boundary but below QUADCOVER_QUALITY_RERUN_SJ);
    // the best valid mesh (Best::better_than) is answered
    let mut extra: Vec<(P2, f64)> = Vec::new();
    let mut retries = 0usize;
    let mut variant = 0usize;
    let mut best: Option<Best> = None;
    let mut boundary_runs = 0usize;
    // the current run is the second variant's, only for quality (no local refinement, nothing after it)
    let mut quality_run = false;
    while requested == Algorithm::Quadcover && variant < QUADCOVER_VARIANTS.len() {
        let attempt_start = Instant::now();
        let tuning = QUADCOVER_VARIANTS[variant];
        let mut p = prepare(req, limits, budget, QUADCOVER_TRI_SIZE, &extra)?;
        p.tm.boundary_weight = tuning.boundary_weight;
        timer.lap("triangulate");
        let mut partial: [Option<serde_json::Value>; 3] = [None, None, None];
        // multi-geometry (src/multi.rs): steps_mode optimize, the default when steps are given
        let optimize = !p.steps.is_empty()
            && req.options.as_ref().and_then(|o| o.steps_mode)
                != Some(crate::request::StepsMode::Evaluate);
        // the best min scaled Jacobian the sharpest corner allows: no second variant for quality beyond it
        let cap = crate::quality::corner_sj_cap(
            &p.tm.verts,
            &p.tm.loops,
            &p.tm.loop_reversed,
            &p.tm.corner,
        );
        let mut trouble = Vec::new();
        let res = quadcover_mesh(
            &p,
            seed,
            budget,
            &mut timer,
            &mut partial,
            &mut overlays,
            optimize,
            tuning.soft_vertices,
            &mut trouble,
        );
        tracing::debug!(
            variant,
            retries,
            triangles = p.tm.n_tris(),
            ms = attempt_start.elapsed().as_secs_f64() * 1e3,
            error = res.as_ref().err().map(|e| e.detail.as_str()).unwrap_or(""),
            "quadcover attempt"
        );
        let stop = matches!(&res, Err(e) if matches!(e.kind, ProblemKind::DeadlineExceeded | ProblemKind::Cancelled));
        // another run only while three more runs like this one fit before the deadline
        let time_for_more = budget
            .deadline()
            .checked_duration_since(Instant::now())
            .is_some_and(|left| left > 3 * attempt_start.elapsed());
        // refinement only for local trouble
        if res.is_err()
            && !stop
            && !trouble.is_empty()
            && trouble.len() <= QUADCOVER_REFINE_MAX_SPOTS
            && time_for_more
            && retries < QUADCOVER_REFINE_RETRIES
            && !quality_run
        {
            for &x in &trouble {
                extra.push((x, 0.5 * local_size(&p.tm, x)));
            }
            retries += 1;
            continue;
        }
        // the variants in order (after the boundary re-runs of the best mesh, below)
        let mut next = !stop && time_for_more && variant + 1 < QUADCOVER_VARIANTS.len();
        let res = res.map(|mut qc| {
            if let Some(o) = qc.quantization.as_object_mut() {
                o.insert("refinement_retries".into(), serde_json::json!(retries));
                o.insert("variant".into(), serde_json::json!(variant));
            }
            qc
        });
        if res.is_err() {
            let [f, s, q] = partial;
            qc_diag = Some((
                f.unwrap_or_default(),
                s.unwrap_or_default(),
                q.unwrap_or_default(),
            ));
        }
        match res {
            Ok(qc) => {
                let check = validate_quads(
                    &qc.quads,
                    &qc.mesh,
                    &p.input_boundary,
                    QUADCOVER_MAX_HAUSDORFF,
                    crate::mesh::quadmesh::MIN_CORNER_SJ,
                    budget,
                )?;
                timer.lap("validate");
                match check {
                    Ok(hd) => {
                        tracing::debug!(variant, hd, "quadcover valid mesh");
                        let diag = Diagnostics {
                            requested_algorithm: requested.as_str().to_string(),
                            algorithm: Algorithm::Quadcover.as_str().to_string(),
                            triangles: qc.mesh.n_tris(),
                            target_edge_length: p.h_user,
                            corners: p.tm.corners.len(),
                            field: Some(qc.field),
                            seamless: Some(qc.seamless),
                            quantization: Some(qc.quantization),
                            steps_motion: p.steps_motion.clone(),
                            ..Default::default()
                        };
                        let steps = crate::multi::steps::extend_steps(&p.tm, &p.steps, &qc.mesh);
                        let off = if hd > QUADCOVER_BOUNDARY_TARGET {
                            deviating_points(
                                &qc.quads,
                                &p.input_boundary,
                                QUADCOVER_BOUNDARY_TARGET * p.tm.h,
                            )
                        } else {
                            Vec::new()
                        };
                        let mut m = finish(
                            req,
                            &p,
                            &qc.mesh,
                            steps,
                            qc.quads,
                            diag,
                            timer.clone(),
                            budget,
                        )?;
                        m.overlays = overlays.take();
                        let run = Best {
                            hd,
                            sj: m.answer.quality.figures.min_scaled_jacobian,
                            answer: m,
                            variant,
                            off,
                        };
                        if best.as_ref().is_none_or(|b| run.better_than(b)) {
                            best = Some(run);
                        }
                        // on while the boundary is off; the second variant also for the quality of a mesh on the
                        // boundary (single geometry: a multi-geometry mesh is judged over its steps)
                        next &= best.as_ref().is_some_and(|b| {
                            b.hd > QUADCOVER_BOUNDARY_TARGET
                                || (variant == 0
                                    && !optimize
                                    && b.sj < QUADCOVER_QUALITY_RERUN_SJ.min(cap - 0.02))
                        });
                    }
                    Err(e) => {
                        tracing::debug!(variant, error = %e, "quadcover mesh failed its check");
                        fallback_reason =
                            Some(format!("the quadcover mesh failed its check ({e})"));
                        qc_diag = Some((qc.field, qc.seamless, qc.quantization));
                    }
                }
            }
            Err(e)
                if matches!(
                    e.kind,
                    ProblemKind::DeadlineExceeded | ProblemKind::Cancelled
                ) =>
            {
                return match best {
                    Some(b) if e.kind == ProblemKind::DeadlineExceeded => Ok(b.answer),
                    _ => Err(e),
                };
            }
            Err(e) => {
                fallback_reason = Some(format!(
                    "quadcover failed{}: {}",
                    if retries > 0 {
                        format!(" after {retries} local refinements")
                    } else {
                        String::new()
                    },
                    e.detail
                ));
            }
        }
        // the best mesh off the boundary: first its variant again with the size reduced where it is off
        if let Some(b) = best.as_ref().filter(|_| !quality_run) {
            if let Some(v) = boundary_rerun(b, &mut boundary_runs, time_for_more && !stop) {
                extra.extend(
                    b.off
                        .iter()
                        .map(|&x| (x, QUADCOVER_BOUNDARY_SIZE * local_size(&p.tm, x))),
                );
                variant = v;
                continue;
            }
        }
        // a failed variant or a mesh still off the boundary: the next variant; a run only for quality is the last
        if next && !quality_run {
            quality_run = best
                .as_ref()
                .is_some_and(|b| b.hd <= QUADCOVER_BOUNDARY_TARGET);
            variant += 1;
            continue;
        }
        if let Some(b) = best.take() {
            return Ok(b.answer);
        }
        break;
    }
    let p = prepare(req, limits, budget, TRI_SPLIT_SIZE, &[])?;
    timer.lap("triangulate");
    budget.check("tri_split")?;
    let mut diag = Diagnostics {
        requested_algorithm: requested.as_str().to_string(),
        algorithm: Algorithm::TriSplit.as_str().to_string(),
        triangles: p.tm.n_tris(),
        target_edge_length: p.h_user,
        corners: p.tm.corners.len(),
        fallback_reason,
        steps_motion: p.steps_motion.clone(),
        ..Default::default()
    };
    if let Some((f, s, q)) = qc_diag {
        diag.field = Some(f).filter(|v| !v.is_null());
        diag.seamless = Some(s).filter(|v| !v.is_null());
        diag.quantization = Some(q).filter(|v| !v.is_null());
    }
    let q = tri_split(&p.tm);
    timer.lap("tri_split");
    budget.check("validate")?;
    validate_quads(&q, &p.tm, &p.input_boundary, 1e-9, 0.0, budget)?.map_err(|e| {
        Problem::new(
            ProblemKind::Internal,
            format!("the tri-split mesh failed its check: {e}"),
        )
    })?;
    timer.lap("validate");
    let steps = p.steps.clone();
    let mut m = finish(req, &p, &p.tm, steps, q, diag, timer, budget)?;
    m.overlays = overlays;
    Ok(m)
}

fn field_overlay(
    p: &Prepared,
    so: &crate::quadcover::seamless::SeamlessOutcome,
) -> crate::io::svg::FieldOverlay {
    let t = &p.transform;
    let tm = &so.mesh;
    crate::io::svg::FieldOverlay {
        triangles: tm
            .tris
            .iter()
            .map(|tri| tri.map(|v| t.to_user(tm.verts[v as usize])))
            .collect(),
        // at most about 2500 crosses: every k-th triangle
        crosses: (0..tm.n_tris())
            .step_by(tm.n_tris().div_ceil(2500).max(1))
            .map(|k| (t.to_user(tm.centroid(k)), so.layout.theta[k]))
            .collect(),
        singularities: so
            .field
            .singularities
            .iter()
            .map(|s| (t.to_user(s.position), s.valence))
            .collect(),
        boundary_counts: so
            .field
            .boundary_counts
            .iter()
            .map(|b| (t.to_user(b.position), b.quads))
            .collect(),
        size: 0.3 * p.h_user,
    }
}

/// Integer isolines of a per-corner uv map, as segments in user coordinates.
fn uv_overlay(t: &Transform, tm: &TriMesh, uv: &[[f64; 2]]) -> crate::io::svg::UvOverlay {
    let mut segments = Vec::new();
    for (k, tri) in tm.tris.iter().enumerate() {
        let x = tri.map(|v| tm.verts[v as usize]);
        for fam in 0..2usize {
            let f = [uv[3 * k][fam], uv[3 * k + 1][fam], uv[3 * k + 2][fam]];
            let (lo, hi) = (f[0].min(f[1]).min(f[2]), f[0].max(f[1]).max(f[2]));
            if !(lo.is_finite() && hi.is_finite()) || hi - lo > 1e4 {
                continue;
            }
            let mut level = lo.ceil();
            while level <= hi {
                let mut pts = Vec::new();
                for i in 0..3 {
                    let (a, b) = (f[i], f[(i + 1) % 3]);
                    if (a - level) * (b - level) < 0.0 || (a == level && b != level) {
                        let s = (level - a) / (b - a);
                        pts.push(crate::mesh::geom::lerp(x[i], x[(i + 1) % 3], s));
                    }
                }
                if pts.len() >= 2 {
                    segments.push((t.to_user(pts[0]), t.to_user(pts[1]), fam as u8));
                }
                level += 1.0;
            }
        }
    }
    crate::io::svg::UvOverlay { segments }
}

/// Largest boundary deviation (relative to h) a quadcover mesh may have and still be returned: boundary quad vertices
/// lie on the input boundary exactly, their straight edges cut curves by the sagitta h²/8R (reported as
/// `quality.boundary_hausdorff_rel`; the target is 0.05).
const QUADCOVER_MAX_HAUSDORFF: f64 = 0.25;

/// Quadcover runs again with the size halved around the triangles a failed integer grid map kept flipped, at most
/// this many times.
const QUADCOVER_REFINE_RETRIES: usize = 4;
/// Refinement retries only for local trouble: at most this many flipped triangles (thousands of flips, as on a
/// 1:128 sliver, are not a thin spot, and refining around each of them multiplies the triangulation).
const QUADCOVER_REFINE_MAX_SPOTS: usize = 64;

/// Boundary deviation (in h) above which quadcover runs again with the next variant.
const QUADCOVER_BOUNDARY_TARGET: f64 = 0.05;

/// One way of running quadcover: the boundary triangles' weight in the integration (src/param/seamless.rs) and
/// whether the polyline vertices that turn are asked to be quad vertices (src/quantize.rs).
#[derive(Debug, Clone, Copy)]
struct Tuning {
    boundary_weight: f64,
    soft_vertices: bool,
}

/// Tried in this order while the boundary is more than QUADCOVER_BOUNDARY_TARGET·h off or a run fails; the second
/// also when the first is on the boundary but its min scaled Jacobian is below QUADCOVER_QUALITY_RERUN_SJ. Measured
/// alone on the 30 shapes (with the chord refinement, src/refine.rs): {1, soft} 30 / 30 within 0.05 h, median min SJ
/// 0.700, median 45 ms; {50, soft} 30 / 30, 0.715, 58 ms; {50, none} 29 / 30; {1, none} 28 / 30. The two soft ones
/// differ per shape (bracket 0.67 / 0.47, flange 0.69 / 0.52, seal_door_bulb 0.23 / 0.42).
const QUADCOVER_VARIANTS: [Tuning; 4] = [
    Tuning {
        boundary_weight: 1.0,
        soft_vertices: true,
    },
    Tuning {
        boundary_weight: 50.0,
        soft_vertices: true,
    },
    Tuning {
        boundary_weight: 50.0,
        soft_vertices: false,
    },
    Tuning {
        boundary_weight: 1.0,
        soft_vertices: false,
    },
];

/// Min scaled Jacobian below which a mesh on the boundary from the first variant is compared with the second's
/// (unless the sharpest corner caps it lower: quality::corner_sj_cap).
const QUADCOVER_QUALITY_RERUN_SJ: f64 = 0.7;

/// While the best mesh is off the boundary, quadcover runs at most this many times more with its variant and the
/// size reduced (×QUADCOVER_BOUNDARY_SIZE) at the input points its boundary is farthest from, before the next
/// variant is tried.
const QUADCOVER_BOUNDARY_RUNS: usize = 3;
const QUADCOVER_BOUNDARY_SIZE: f64 = 0.6;

/// The best valid quadcover mesh so far (`better_than`).
struct Best {
    /// Its boundary deviation / h.
    hd: f64,
    /// Its min scaled Jacobian (initial geometry).
    sj: f64,
    answer: Meshed,
    /// The index in QUADCOVER_VARIANTS that produced it.
    variant: usize,
    /// The input points its boundary is more than QUADCOVER_BOUNDARY_TARGET·h from.
    off: Vec<P2>,
}

impl Best {
    /// On the boundary (within QUADCOVER_BOUNDARY_TARGET·h) beats off it; of two on it, the higher min scaled
    /// Jacobian; of two off it, the closer.
    fn better_than(&self, other: &Best) -> bool {
        let (on, other_on) = (
            self.hd <= QUADCOVER_BOUNDARY_TARGET,
            other.hd <= QUADCOVER_BOUNDARY_TARGET,
        );
        match (on, other_on) {
            (true, true) => self.sj > other.sj,
            (false, false) => self.hd < other.hd,
            (on, _) => on,
        }
    }
}

/// The variant to run once more for the boundary, if the best mesh is off and runs and time are left.
fn boundary_rerun(best: &Best, runs: &mut usize, time_for_more: bool) -> Option<usize> {
    if best.hd <= QUADCOVER_BOUNDARY_TARGET
        || best.off.is_empty()
        || !time_for_more
        || *runs >= QUADCOVER_BOUNDARY_RUNS
    {
        return None;
    }
    *runs += 1;
    Some(best.variant)
}

/// The input boundary points (segment ends) farther than `limit` from the quad mesh's boundary.
fn deviating_points(q: &QuadMesh, input_boundary: &[(P2, P2)], limit: f64) -> Vec<P2> {
    // loops are closed chains, features open ones
    let chains = q
        .loops
        .iter()
        .map(|l| (l, l.len()))
        .chain(q.features.iter().map(|f| (f, f.len().saturating_sub(1))));
    let edges: Vec<(P2, P2)> = chains
        .flat_map(|(l, m)| (0..m).map(move |i| (l[i], l[(i + 1) % l.len()])))
        .map(|(a, b)| (q.verts[a as usize], q.verts[b as usize]))
        .collect();
    let mut out: Vec<P2> = Vec::new();
    for &(a, _) in input_boundary {
        let d = edges
            .iter()
            .map(|&(u, v)| crate::mesh::geom::point_segment_distance(a, u, v))
            .fold(f64::INFINITY, f64::min);
        if d > limit && !out.contains(&a) {
            out.push(a);
        }
    }
    out
}

/// The local size of a triangulation at x: its nearest vertex's (h without a size field).
fn local_size(tm: &TriMesh, x: P2) -> f64 {
    if tm.size.len() != tm.verts.len() {
        return tm.h;
    }
    tm.verts
        .iter()
        .zip(&tm.size)
        .min_by(|a, b| {
            crate::mesh::geom::dist(*a.0, x).total_cmp(&crate::mesh::geom::dist(*b.0, x))
        })
        .map_or(tm.h, |(_, &s)| s)
}

/// Triangle size of the quadcover stages relative to h (about 2.5 triangles per quad; finer where the size field
/// asks). Measured on the 30 shared shapes (`quadmesh bench`, release): h/3 gave 28 / 30 without fallback, median
/// min SJ 0.768, 15 / 28 within 0.05 h, median 388 ms; 0.5 h 28, 0.754, 17, 156 ms; 0.75 h 28, 0.778, 16, 62 ms;
/// 0.9 h 29, 0.759, 17 / 29, 44 ms; 1.0 h 27, 0.760, 17, 36 ms.
const QUADCOVER_TRI_SIZE: f64 = 0.9;

struct QuadcoverResult {
    mesh: TriMesh,
    quads: QuadMesh,
    field: serde_json::Value,
    seamless: serde_json::Value,
    quantization: serde_json::Value,
}

fn user_pt(t: &Transform, p: [f64; 2]) -> serde_json::Value {
    let u = t.to_user(p);
    serde_json::json!([u[0], u[1]])
}

/// The quadcover pipeline on a prepared triangulation: seamless map, integer grid map, extraction.
/// An extraction message with its "internal (x, y) …" points in user coordinates.
fn user_points(t: &Transform, msg: &str) -> String {
    let Some((head, tail)) = msg.split_once("at internal ") else {
        return msg.to_string();
    };
    let pts: Vec<String> = tail
        .split(") (")
        .filter_map(|s| {
            let s = s.trim_matches(|c| c == '(' || c == ')' || c == ' ');
            let (a, b) = s.split_once(", ")?;
            let u = t.to_user([a.parse().ok()?, b.parse().ok()?]);
            Some(format!("({:.4}, {:.4})", u[0], u[1]))
        })
        .collect();
    format!("{head}at {}", pts.join(" "))
}

// the out-parameters (partial diagnostics, overlays, trouble spots) survive a failed run for the fallback answer
#[allow(clippy::too_many_arguments)]
fn quadcover_mesh(
    p: &Prepared,
    seed: u64,
    budget: &Budget,
    timer: &mut Timer,
    partial: &mut [Option<serde_json::Value>; 3],
    overlays: &mut Option<(crate::io::svg::FieldOverlay, crate::io::svg::UvOverlay)>,
    optimize: bool,
    soft_vertices: bool,
    trouble: &mut Vec<P2>,
) -> Result<QuadcoverResult> {
    let so = if optimize {
        let steps = crate::multi::Steps {
            positions: &p.steps,
            model: crate::multi::models::DEFAULT_MODEL,
        };
        crate::quadcover::seamless::seamless_stage(&p.tm, Some(steps), seed, budget)?
    } else {
        crate::quadcover::seamless::seamless_stage(&p.tm, None, seed, budget)?
    };
    *overlays = Some((
        field_overlay(p, &so),
        uv_overlay(&p.transform, &so.mesh, &so.uv),
    ));
    timer.0.insert("field".into(), so.timings.field_ms);
    timer.0.insert("topology".into(), so.timings.topology_ms);
    timer
        .0
        .insert("integration".into(), so.timings.integration_ms);
    // field, topology and integration were timed inside the stage: restart the lap clock without a "seamless" entry
    // (timings_ms sums to the total)
    for (k, v) in [
        ("field", so.timings.field_ms),
        ("topology", so.timings.topology_ms),
        ("integration", so.timings.integration_ms),
    ] {
        metrics::histogram!("quadmesh_stage_seconds", "stage" => k).record(v / 1e3);
    }
    timer.1 = Instant::now();
    let t = &p.transform;
    let f = &so.field;
    let field = serde_json::json!({
        "singularities": f.singularities.iter().map(|s| serde_json::json!({"position": user_pt(t, s.position), "valence": s.valence})).collect::<Vec<_>>(),
        "boundary_counts": f.boundary_counts.iter().map(|b| serde_json::json!({"position": user_pt(t, b.position), "angle_deg": b.angle_deg, "quads": b.quads})).collect::<Vec<_>>(),
        "corners_fixed": f.corners_fixed,
        "corners_fixed_to_valence5": f.corners_fixed_to_valence5,
        "dipoles": f.dipoles.iter().map(|d| serde_json::json!({"from": user_pt(t, d.from), "to": user_pt(t, d.to)})).collect::<Vec<_>>(),
        "poincare_hopf": f.poincare_hopf,
        "steps_count_edits": f.steps_count_edits,
        "singularities_pushed_inwards": f.pushed,
        "singularities_snapped": f.snapped.iter().map(|&(pos, quads, valence)| serde_json::json!({"position": user_pt(t, pos), "quads": quads, "valence": valence})).collect::<Vec<_>>(),
    });
    let seamless = serde_json::to_value(&so.seamless).unwrap_or_default();
    partial[0] = Some(field.clone());
    partial[1] = Some(seamless.clone());
    if so.seamless.flipped > 0 {
        return Err(Problem::new(
            ProblemKind::Internal,
            format!(
                "the seamless map keeps {} flipped triangles",
                so.seamless.flipped
            ),
        ));
    }
    budget.check("quantization")?;
    let qz = crate::quadcover::quantize::quantize(&so, budget, soft_vertices)?;
    timer.lap("quantization");
    // the uv layer shows the integer grid map from here on (also when it is refused below)
    if let Some(o) = overlays.as_mut() {
        o.1 = uv_overlay(&p.transform, &so.mesh, &qz.uv);
    }
    let quantization = serde_json::to_value(&qz.diag).unwrap_or_default();
    partial[2] = Some(quantization.clone());
    if qz.flipped > 0 {
        trouble.extend_from_slice(&qz.flipped_at);
        return Err(Problem::new(
            ProblemKind::Internal,
            format!(
                "the integer grid map keeps {} flipped triangles (near {})",
                qz.flipped,
                qz.flipped_at
                    .iter()
                    .take(3)
                    .map(|&c| {
                        let u = p.transform.to_user(c);
                        format!("({:.4}, {:.4})", u[0], u[1])
                    })
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        ));
    }
    budget.check("extraction")?;
    let ex = crate::quadcover::extract::extract(&crate::quadcover::extract::IntegerGridMap {
        tm: &so.mesh,
        uv: qz.uv,
    })
    .map_err(|e| {
        Problem::new(
            ProblemKind::Internal,
            format!("extraction: {}", user_points(&p.transform, &e)),
        )
    })?;
    timer.lap("extraction");
    let mut quads = ex.quads;
    // boundary quad vertices onto the polyline vertices their edges cut across, then interior smoothing; both judged
    // over every step in multi-geometry (src/boundary_fit.rs, src/multi.rs)
    let (slides, chords, moves) = if optimize {
        let steps = crate::multi::steps::extend_steps(&p.tm, &p.steps, &so.mesh);
        let slides =
            crate::quadcover::post::boundary_fit::fit_boundary(&mut quads, &so.mesh, &steps);
        let chords =
            crate::quadcover::post::refine::refine_chords(&mut quads, &so.mesh, &steps, budget)?;
        (
            slides,
            chords,
            crate::quadcover::post::smooth::smooth(&mut quads, &so.mesh, &steps, 20),
        )
    } else {
        let slides = crate::quadcover::post::boundary_fit::fit_boundary(&mut quads, &so.mesh, &[]);
        let chords =
            crate::quadcover::post::refine::refine_chords(&mut quads, &so.mesh, &[], budget)?;
        (
            slides,
            chords,
            crate::quadcover::post::smooth::smooth(&mut quads, &so.mesh, &[], 20),
        )
    };
    timer.lap("smoothing");
    let mut quantization = quantization;
    if let Some(o) = quantization.as_object_mut() {
        o.insert("smoothing_moves".into(), serde_json::json!(moves));
        o.insert("boundary_slides".into(), serde_json::json!(slides));
        o.insert("chord_splits".into(), serde_json::json!(chords));
        o.insert(
            "grid_points".into(),
            serde_json::json!(ex.stats.grid_points),
        );
    }
    Ok(QuadcoverResult {
        mesh: so.mesh,
        quads,
        field,
        seamless,
        quantization,
    })
}

#[allow(clippy::too_many_arguments)]
fn finish(
    req: &MeshRequest,
    p: &Prepared,
    origin_mesh: &TriMesh,
    origin_steps: Vec<Vec<P2>>,
    q: QuadMesh,
    diag: Diagnostics,
    mut timer: Timer,
    budget: &Budget,
) -> Result<Meshed> {
    // positions of every quad vertex at every step (barycentric in the triangulation)
    let steps: Vec<Vec<P2>> = origin_steps
        .iter()
        .map(|s| {
            q.origin
                .iter()
                .map(|&o| crate::mesh::locate::interpolate(origin_mesh, o, s))
                .collect()
        })
        .collect();
    budget.check("quality")?;
    let (mut qual, irregular) =
        quality::quality(&q.verts, &q.quads, &p.input_boundary, p.tm.h, budget)?;
    if !steps.is_empty() {
        let (per, worst) = quality::per_step(&steps, &q.quads);
        qual.per_step = Some(per);
        qual.worst_step = worst;
    }
    let sj = quality::scaled_jacobians(&q.verts, &q.quads);
    timer.lap("quality");
    let t = p.transform;
    let mut boundary: Vec<Vec<u32>> = q.loops.clone();
    boundary.extend(q.features.iter().cloned());
    let chains = p
        .chains_input
        .iter()
        .zip(boundary.iter())
        .map(|((name, closed, input), verts)| NamedChain {
            name: name.clone(),
            closed: *closed,
            vertices: verts.clone(),
            input: input.clone(),
        })
        .collect();
    let answer = MeshAnswer {
        name: req.name.clone(),
        vertices: q.verts.iter().map(|&v| t.to_user(v)).collect(),
        quads: q.quads.clone(),
        boundary,
        steps: steps
            .iter()
            .map(|s| s.iter().map(|&v| t.to_user(v)).collect())
            .collect(),
        quality: qual,
        diagnostics: diag,
        timings_ms: timer.0,
    };
    Ok(Meshed {
        overlays: None,
        answer,
        chains,
        corners: q.corners.clone(),
        scaled_jacobian: sj,
        irregular,
    })
}
