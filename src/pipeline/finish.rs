//! A mesher's quads → the answer: the checks every returned mesh passes, step positions, quality, user
//! coordinates, the typed diagnostics and the writers' extras.

use super::job::Meshed;
use super::prepare::Prepared;
use super::timer::Timer;
use crate::budget::{Budget, Stage};
use crate::input::domain::Transform;
use crate::io::NamedChain;
use crate::mesh::geom::P2;
use crate::mesh::quadmesh::{Defect, QuadMesh};
use crate::mesh::trimesh::TriMesh;
use crate::problem::Result;
use crate::quadcover::{Overlay, Report};
use crate::quality;
use crate::request::diagnostics::{AttemptDiagnostics, FailureDiagnostics};
use crate::request::{Algorithm, Diagnostics, MeshAnswer};

/// A feature vertex further than this fraction of h from its input feature is off it: the chains' vertices are
/// interpolated on the feature's own edges, so only rounding separates them.
const ON_FEATURE_REL: f64 = 1e-9;

/// The first feature defect: a feature whose chain is missing, or a chain vertex off its input feature.
fn feature_defect(q: &QuadMesh, tm: &TriMesh) -> Option<Defect> {
    if q.features.len() != tm.features.len() {
        return Some(
            format!(
                "{} of {} features are quad chains",
                q.features.len(),
                tm.features.len()
            )
            .into(),
        );
    }
    for (chain, feature) in q.features.iter().zip(&tm.features) {
        for &v in chain {
            let Some(&p) = q.verts.get(v as usize) else {
                return Some(
                    String::from("a feature chain names a vertex the mesh does not have").into(),
                );
            };
            let off = feature
                .windows(2)
                .map(|w| {
                    crate::mesh::geom::point_segment_distance(
                        p,
                        tm.verts[w[0] as usize],
                        tm.verts[w[1] as usize],
                    )
                })
                .fold(f64::INFINITY, f64::min);
            if off.is_nan() || off > ON_FEATURE_REL * tm.h {
                return Some(Defect {
                    reason: "a feature vertex is off its feature".into(),
                    at: Some(p),
                });
            }
        }
    }
    None
}

/// Checks a quad mesh before it may be returned: Ok(Err(reason)) when it fails, Err(problem) when the budget ran
/// out. Ok(Ok(hd)): valid, its boundary `hd`·h from the input boundary.
pub fn validate_quads(
    q: &QuadMesh,
    tm: &TriMesh,
    input_boundary: &[(P2, P2)],
    hausdorff_rel_max: f64,
    min_sj: f64,
    budget: &Budget,
) -> Result<std::result::Result<f64, Defect>> {
    if let Err(e) = q.check_with(min_sj) {
        return Ok(Err(e));
    }
    budget.check(Stage::Validate)?;
    let topo = quality::topology(q.verts.len(), &q.quads);
    if q.corners.len() != tm.corners.len() {
        return Ok(Err(format!(
            "{} of {} input corners are quad vertices",
            q.corners.len(),
            tm.corners.len()
        )
        .into()));
    }
    for (&qc, &tc) in q.corners.iter().zip(&tm.corners) {
        let ok = (qc as usize) < q.verts.len()
            && topo.incident[qc as usize] > 0
            && crate::mesh::geom::dist(q.verts[qc as usize], tm.verts[tc as usize]) <= 1e-12;
        if !ok {
            return Ok(Err(Defect {
                reason: "an input corner is not a quad vertex".into(),
                at: Some(tm.verts[tc as usize]),
            }));
        }
    }
    if let Some(defect) = feature_defect(q, tm) {
        return Ok(Err(defect));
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
        )
        .into()));
    }
    Ok(Ok(hd))
}

/// What produced a mesh, for its `diagnostics`.
pub struct Provenance<'a> {
    pub requested: Algorithm,
    pub algorithm: Algorithm,
    /// The triangulation the quads were built from.
    pub triangles: usize,
    pub fallback_reason: Option<String>,
    /// The quadcover stages' report (complete, or partial for a fallback).
    pub report: Option<&'a Report>,
    pub attempts: Option<AttemptDiagnostics>,
    pub failure: Option<FailureDiagnostics>,
}

/// The answer's diagnostics, positions in user units.
pub fn diagnostics(p: &Prepared, prov: Provenance<'_>) -> Diagnostics {
    let t = p.transform;
    let r = prov.report;
    Diagnostics {
        algorithm: prov.algorithm,
        requested_algorithm: prov.requested,
        fallback_reason: prov.fallback_reason,
        triangles: prov.triangles,
        target_edge_length: p.h_user,
        target_edge_length_asked: p.h_asked_user,
        corners: p.tm.corners.len(),
        steps_motion: p.steps_motion.clone(),
        field: r.and_then(|r| r.field.clone()).map(|mut f| {
            f.to_user(|x| t.to_user(x));
            f
        }),
        seamless: r.and_then(|r| r.seamless.clone()),
        quantization: r.and_then(|r| r.quantization.clone()),
        extraction: r.and_then(|r| r.extraction.clone()),
        post_processing: r.and_then(|r| r.post_processing.clone()),
        attempts: prov.attempts,
        quadcover_failure: prov.failure,
        second_order: None,
    }
}

/// The field and uv pictures in user coordinates.
pub fn overlays(
    t: &Transform,
    o: &Overlay,
    h_user: f64,
) -> (crate::io::svg::FieldOverlay, crate::io::svg::UvOverlay) {
    let u = |x: P2| t.to_user(x);
    (
        crate::io::svg::FieldOverlay {
            triangles: o.triangles.iter().map(|tri| tri.map(u)).collect(),
            crosses: o.crosses.iter().map(|&(x, a)| (u(x), a)).collect(),
            singularities: o.singularities.iter().map(|&(x, v)| (u(x), v)).collect(),
            boundary_counts: o.boundary_counts.iter().map(|&(x, n)| (u(x), n)).collect(),
            size: 0.3 * h_user,
        },
        crate::io::svg::UvOverlay {
            segments: o
                .isolines
                .iter()
                .map(|&(a, b, f)| (u(a), u(b), f))
                .collect(),
        },
    )
}

/// The triangulation the quads' origins refer to, and its vertices' positions at every step.
pub struct Origin<'a> {
    pub mesh: &'a TriMesh,
    pub steps: &'a [Vec<P2>],
}

/// The validated quads as an answer: step positions (exact interpolations in the origin triangulation), quality
/// over the initial geometry and every step, user coordinates.
pub fn finish(
    name: Option<String>,
    p: &Prepared,
    origin: Origin<'_>,
    q: QuadMesh,
    diagnostics: Diagnostics,
    mut timer: Timer,
    budget: &Budget,
) -> Result<Meshed> {
    let steps: Vec<Vec<P2>> = origin
        .steps
        .iter()
        .map(|s| {
            q.origin
                .iter()
                .map(|&o| crate::mesh::locate::interpolate(origin.mesh, o, s))
                .collect()
        })
        .collect();
    budget.check(Stage::Quality)?;
    let (mut qual, irregular) =
        quality::quality(&q.verts, &q.quads, &p.input_boundary, p.tm.h, budget)?;
    if !steps.is_empty() {
        let (per, worst) = quality::per_step(&steps, &q.quads);
        qual.per_step = Some(per);
        qual.worst_step = worst;
    }
    let sj = quality::scaled_jacobians(&q.verts, &q.quads);
    timer.lap(Stage::Quality);
    let t = p.transform;
    let mut boundary: Vec<Vec<u32>> = q.loops.clone();
    boundary.extend(q.features.iter().cloned());
    let chains = p
        .chains
        .iter()
        .zip(boundary.iter())
        .map(|(c, verts)| NamedChain {
            name: c.name.clone(),
            closed: c.closed,
            vertices: verts.clone(),
            input: c.points.clone(),
        })
        .collect();
    let answer = MeshAnswer {
        name,
        vertices: q.verts.iter().map(|&v| t.to_user(v)).collect(),
        quads: q.quads.clone(),
        boundary,
        // filled in by the driver once the mesh is final (`groups::attach`, after order 2's mid-side nodes)
        groups: Vec::new(),
        steps: steps
            .iter()
            .map(|s| s.iter().map(|&v| t.to_user(v)).collect())
            .collect(),
        quality: qual,
        diagnostics,
        timings_ms: timer.into_map(),
        mid_nodes: Vec::new(),
    };
    Ok(Meshed {
        overlays: None,
        answer,
        chains,
        // the input corners, in input order (the writers' corner_k); the quad mesh's further corners are the
        // boundary points quadcover snapped a singularity onto, which no user asked for
        corners: q.corners[..p.tm.corners.len().min(q.corners.len())].to_vec(),
        scaled_jacobian: sj,
        irregular,
        element: Default::default(),
    })
}
