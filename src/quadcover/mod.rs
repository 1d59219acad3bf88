//! The quadcover pipeline (docs/design.md §3–§7) as one chain of typed stages:
//!
//! ```text
//! Input (TriMesh, steps)  --seamless::field_stage----->  FieldStage        (cross field, topology)
//!                         --seamless::integrate_stage->  SeamlessOutcome   (seamless map)
//!                         --quantize::quantize-------->  Quantized         (integer grid map)
//!                         --extract::extract---------->  Extracted         (quads, exact)
//!                         --post (fit, refine, smooth)->  Run               (quads on the input boundary)
//! ```
//!
//! `run` is that chain after the field stage for one set of choices (seed, soft vertices, boundary weight); which
//! choices to try, and when to give up, is the driver's (`pipeline::strategy`). A run either gives quads, which the
//! driver still validates, or a `Failed` that says which stage stopped, why, where (positions as data) and what the
//! stages reached reported.

pub mod extract;
pub mod field;
pub mod post;
pub mod quantize;
pub mod seamless;

use crate::budget::{Budget, Stage};
use crate::mesh::geom::P2;
use crate::mesh::quadmesh::QuadMesh;
use crate::mesh::trimesh::TriMesh;
use crate::multi::Steps;
use crate::problem::{Problem, ProblemKind};
use crate::request::diagnostics::{
    ExtractionDiagnostics, FailureCause, FieldDiagnostics, PostDiagnostics, QuantDiagnostics,
    SeamlessDiagnostics,
};
use std::time::Instant;

/// Smoothing sweeps over the extracted quads (each vertex moves only when its quads improve, so more sweeps only
/// cost time once nothing moves).
const SMOOTHING_PASSES: usize = 20;

/// What one quadcover run takes.
#[derive(Debug, Clone, Copy)]
pub struct Input<'a> {
    /// The triangulation, with its size field.
    pub tm: &'a TriMesh,
    /// Its cross field and topology (`seamless::field_stage` of `tm` and `steps`), shared by the runs of one
    /// triangulation; their time is the caller's to report.
    pub field: &'a seamless::FieldStage,
    /// Multi-geometry (`steps_mode: optimize`): the steps per vertex of `tm` and the model; None otherwise.
    pub steps: Option<Steps<'a>>,
    /// Seed of the dipoles and the boundary triangles' weight in the integration.
    pub seamless: seamless::SeamlessParams,
    /// Whether polyline vertices that turn are asked to be quad vertices (`quantize`).
    pub soft_vertices: bool,
    /// Whether to keep the pictures of the field and of the map (`Overlay`) for an SVG preview.
    pub overlay: bool,
}

/// What the stages reached report: complete for a run that gave quads, partial for one that failed.
#[derive(Debug, Clone, Default)]
pub struct Report {
    /// Positions in internal coordinates.
    pub field: Option<FieldDiagnostics>,
    pub seamless: Option<SeamlessDiagnostics>,
    pub quantization: Option<QuantDiagnostics>,
    pub extraction: Option<ExtractionDiagnostics>,
    pub post_processing: Option<PostDiagnostics>,
    /// Wall time per stage, milliseconds.
    pub timings: Vec<(Stage, f64)>,
}

/// The field and the map as pictures, internal coordinates.
#[derive(Debug, Clone, Default)]
pub struct Overlay {
    /// The prepared triangulation.
    pub triangles: Vec<[P2; 3]>,
    /// (centroid, cross angle) of every few triangles.
    pub crosses: Vec<(P2, f64)>,
    /// (position, valence) of the interior singularities.
    pub singularities: Vec<(P2, i32)>,
    /// (position, quads) of the corners.
    pub boundary_counts: Vec<(P2, i32)>,
    /// Integer isolines of the last map (the integer grid map once quantization ran): (from, to, family).
    pub isolines: Vec<(P2, P2, u8)>,
}

/// A run that gave quads.
#[derive(Debug, Clone)]
pub struct Run {
    /// The prepared triangulation the quads' origins refer to.
    pub mesh: TriMesh,
    pub quads: QuadMesh,
    pub report: Report,
    pub overlay: Option<Overlay>,
    /// The same quads post-processed with relaxed chord splits, when only those bring them onto the boundary.
    pub relaxed: Option<post::Relaxed>,
}

/// Why a run gave no quads.
#[derive(Debug, Clone)]
pub enum Failure {
    /// The seamless map keeps `count` flipped triangles; `near`: their centroids.
    SeamlessFlips { count: usize, near: Vec<P2> },
    /// The integer grid map keeps `count` flipped triangles; `near`: their centroids.
    GridFlips { count: usize, near: Vec<P2> },
    /// Extraction found the integer grid map inconsistent.
    Extraction(extract::ExtractError),
    /// A stage stopped with a problem: the deadline, a cancellation, or an internal error.
    Stopped(Problem),
}

impl Failure {
    /// The places a finer size could mend: the integer grid map's flipped triangles, and where extraction found
    /// the grid inconsistent (a grid point or isoline on a sliver of the map, which a finer triangulation there
    /// moves off it).
    pub fn trouble(&self) -> &[P2] {
        match self {
            Failure::GridFlips { near, .. } => near,
            Failure::Extraction(e) => &e.at,
            _ => &[],
        }
    }
    /// The stage that stopped the run and the kind of trouble.
    pub fn cause(&self) -> (Stage, FailureCause) {
        match self {
            Failure::SeamlessFlips { .. } => (Stage::Integration, FailureCause::SeamlessFlips),
            Failure::GridFlips { .. } => (Stage::Quantization, FailureCause::GridFlips),
            Failure::Extraction(_) => (Stage::Extraction, FailureCause::Extraction),
            Failure::Stopped(_) => (Stage::Integration, FailureCause::Error),
        }
    }
    /// Where, internal coordinates.
    pub fn places(&self) -> &[P2] {
        match self {
            Failure::SeamlessFlips { near, .. } | Failure::GridFlips { near, .. } => near,
            Failure::Extraction(e) => &e.at,
            Failure::Stopped(_) => &[],
        }
    }
    /// The deadline passed or the job was cancelled: no further run may start.
    pub fn ends_the_job(&self) -> bool {
        matches!(self, Failure::Stopped(p) if matches!(p.kind, ProblemKind::DeadlineExceeded | ProblemKind::Cancelled))
    }
    /// The reason in words, positions in input units (`to_user`).
    pub fn describe(&self, to_user: impl Fn(P2) -> P2) -> String {
        let at = |p: P2| {
            let u = to_user(p);
            format!("({:.4}, {:.4})", u[0], u[1])
        };
        match self {
            Failure::SeamlessFlips { count, .. } => {
                format!("the seamless map keeps {count} flipped triangles")
            }
            Failure::GridFlips { count, near } => format!(
                "the integer grid map keeps {count} flipped triangles (near {})",
                near.iter()
                    .take(3)
                    .map(|&p| at(p))
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
            Failure::Extraction(e) if e.at.is_empty() => format!("extraction: {}", e.reason),
            Failure::Extraction(e) => format!(
                "extraction: {} at {}",
                e.reason,
                e.at.iter().map(|&p| at(p)).collect::<Vec<_>>().join(" ")
            ),
            Failure::Stopped(p) => p.detail.clone(),
        }
    }
}

/// A run that gave no quads: why, what the stages reached reported, the pictures so far.
#[derive(Debug, Clone)]
pub struct Failed {
    pub failure: Failure,
    pub report: Report,
    pub overlay: Option<Overlay>,
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// One quadcover run from a field stage: seamless map, integer grid map, extraction, post-processing.
pub fn run(input: &Input<'_>, budget: &Budget) -> Result<Run, Box<Failed>> {
    let mut report = Report::default();
    let mut overlay = None;
    let fail = |failure, report: &Report, overlay: &Option<Overlay>| {
        Box::new(Failed {
            failure,
            report: report.clone(),
            overlay: overlay.clone(),
        })
    };
    let so = seamless::integrate_stage(input.field, input.seamless, budget)
        .map_err(|p| fail(Failure::Stopped(p), &report, &overlay))?;
    report
        .timings
        .push((Stage::Integration, so.timings.integration_ms));
    if input.overlay {
        overlay = Some(Overlay {
            isolines: isolines(&so.mesh, &so.uv),
            ..field_overlay(&so)
        });
    }
    report.field = Some(so.field.clone());
    report.seamless = Some(so.seamless.clone());
    if so.seamless.flipped > 0 {
        let failure = Failure::SeamlessFlips {
            count: so.seamless.flipped,
            near: seamless::integrate::flipped(&so.uv)
                .iter()
                .map(|&t| so.mesh.centroid(t))
                .collect(),
        };
        return Err(fail(failure, &report, &overlay));
    }
    let t = Instant::now();
    let qz = budget
        .check(Stage::Quantization)
        .and_then(|()| quantize::quantize(&so, budget, input.soft_vertices))
        .map_err(|p| fail(Failure::Stopped(p), &report, &overlay))?;
    report.timings.push((Stage::Quantization, ms(t)));
    if let Some(o) = overlay.as_mut() {
        o.isolines = isolines(&so.mesh, &qz.uv);
    }
    report.quantization = Some(qz.diag.clone());
    if qz.flipped > 0 {
        let failure = Failure::GridFlips {
            count: qz.flipped,
            near: qz.flipped_at.clone(),
        };
        return Err(fail(failure, &report, &overlay));
    }
    let t = Instant::now();
    budget
        .check(Stage::Extraction)
        .map_err(|p| fail(Failure::Stopped(p), &report, &overlay))?;
    let ex = extract::extract(&extract::IntegerGridMap {
        tm: &so.mesh,
        uv: qz.uv,
    })
    .map_err(|e| fail(Failure::Extraction(e), &report, &overlay))?;
    report.timings.push((Stage::Extraction, ms(t)));
    report.extraction = Some(ExtractionDiagnostics {
        grid_points: ex.stats.grid_points,
    });
    let t = Instant::now();
    let mut quads = ex.quads;
    let steps = input
        .steps
        .map(|s| crate::multi::steps::extend_steps(input.tm, s.positions, &so.mesh))
        .unwrap_or_default();
    let (post, relaxed) =
        post::post_process(&mut quads, &so.mesh, &steps, SMOOTHING_PASSES, budget)
            .map_err(|p| fail(Failure::Stopped(p), &report, &overlay))?;
    report.timings.push((Stage::Smoothing, ms(t)));
    report.post_processing = Some(post);
    Ok(Run {
        mesh: so.mesh,
        quads,
        report,
        overlay,
        relaxed,
    })
}

/// At most this many crosses in a field picture (every k-th triangle).
const OVERLAY_CROSSES: usize = 2500;

fn field_overlay(so: &seamless::SeamlessOutcome) -> Overlay {
    let tm = &so.mesh;
    Overlay {
        triangles: tm
            .tris
            .iter()
            .map(|tri| tri.map(|v| tm.verts[v as usize]))
            .collect(),
        crosses: (0..tm.n_tris())
            .step_by(tm.n_tris().div_ceil(OVERLAY_CROSSES).max(1))
            .map(|k| (tm.centroid(k), so.layout.theta[k]))
            .collect(),
        singularities: so
            .field
            .singularities
            .iter()
            .map(|s| (s.position, s.valence))
            .collect(),
        boundary_counts: so
            .field
            .boundary_counts
            .iter()
            .map(|b| (b.position, b.quads))
            .collect(),
        isolines: Vec::new(),
    }
}

/// Integer isolines of a per-corner uv map, as segments.
fn isolines(tm: &TriMesh, uv: &[[f64; 2]]) -> Vec<(P2, P2, u8)> {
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
                    segments.push((pts[0], pts[1], fam as u8));
                }
                level += 1.0;
            }
        }
    }
    segments
}
