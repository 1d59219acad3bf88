//! Cooperative deadline and cancellation, checked by the pipeline between stages and inside long loops, and the
//! names of those stages (one enum for the budget, the timers, the metric labels and the fault hook).

use crate::problem::{Problem, ProblemKind};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// A stage of the pipeline, in the order a request meets them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Stage {
    /// The size field of quadcover (local feature size, refinement sources).
    Sizing,
    /// Validation and constrained Delaunay triangulation of the input.
    Triangulate,
    /// Preparation of the triangulation and the boundary-aligned cross field.
    Field,
    /// Period jumps, singularities and their edits.
    Topology,
    /// The seamless map (reweighted integration, dipoles).
    Integration,
    /// The foldover-free optimiser (inside integration and quantization).
    Untangle,
    /// The integer grid map.
    Quantization,
    /// Quads from the integer grid map.
    Extraction,
    /// Boundary fit, chord refinement and smoothing of the extracted quads.
    Smoothing,
    /// The baseline mesher.
    TriSplit,
    /// The checks every returned mesh passes.
    Validate,
    /// The quality figures of the answer.
    Quality,
    /// Writing the answer in its format.
    Render,
}

impl Stage {
    pub const ALL: [Stage; 13] = [
        Stage::Sizing,
        Stage::Triangulate,
        Stage::Field,
        Stage::Topology,
        Stage::Integration,
        Stage::Untangle,
        Stage::Quantization,
        Stage::Extraction,
        Stage::Smoothing,
        Stage::TriSplit,
        Stage::Validate,
        Stage::Quality,
        Stage::Render,
    ];
    /// The name in `timings_ms`, the `stage` label of `quadmesh_stage_seconds` and problem details.
    pub fn as_str(self) -> &'static str {
        match self {
            Stage::Sizing => "sizing",
            Stage::Triangulate => "triangulate",
            Stage::Field => "field",
            Stage::Topology => "topology",
            Stage::Integration => "integration",
            Stage::Untangle => "untangle",
            Stage::Quantization => "quantization",
            Stage::Extraction => "extraction",
            Stage::Smoothing => "smoothing",
            Stage::TriSplit => "tri_split",
            Stage::Validate => "validate",
            Stage::Quality => "quality",
            Stage::Render => "render",
        }
    }
    pub fn parse(s: &str) -> Option<Stage> {
        Stage::ALL.into_iter().find(|st| st.as_str() == s)
    }
}

impl std::fmt::Display for Stage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

#[derive(Debug, Clone)]
pub struct Budget {
    deadline: Instant,
    cancel: Arc<AtomicBool>,
    /// Test-only fault: `check` panics when its stage is this one.
    inject_panic: Option<Stage>,
}

impl Budget {
    pub fn new(limit: Duration) -> Self {
        Budget {
            deadline: Instant::now() + limit,
            cancel: Arc::new(AtomicBool::new(false)),
            inject_panic: None,
        }
    }
    pub fn unlimited() -> Self {
        Self::new(Duration::from_secs(365 * 24 * 3600))
    }
    pub fn with_cancel(limit: Duration, cancel: Arc<AtomicBool>) -> Self {
        Budget {
            deadline: Instant::now() + limit,
            cancel,
            inject_panic: None,
        }
    }
    /// Test-only fault injection: `check(stage)` panics when `stage` matches (the fault tests use it to show
    /// that a panicking stage gives a 500 and frees its worker).
    #[doc(hidden)]
    pub fn with_injected_panic(mut self, stage: Stage) -> Self {
        self.inject_panic = Some(stage);
        self
    }
    /// The same budget (cancel flag included) with its deadline brought forward to `t` if that is earlier.
    pub fn until(&self, t: Instant) -> Budget {
        Budget {
            deadline: self.deadline.min(t),
            ..self.clone()
        }
    }
    pub fn cancel_flag(&self) -> Arc<AtomicBool> {
        self.cancel.clone()
    }
    pub fn deadline(&self) -> Instant {
        self.deadline
    }
    /// Err when the deadline has passed or the job was cancelled; `stage` names where.
    pub fn check(&self, stage: Stage) -> Result<(), Problem> {
        if self.inject_panic == Some(stage) {
            panic!("injected panic in stage '{stage}' (test-only fault hook)");
        }
        if self.cancel.load(Ordering::Relaxed) {
            return Err(Problem::new(
                ProblemKind::Cancelled,
                format!("the job was cancelled during stage '{stage}' (client gone or shutdown)"),
            ));
        }
        if Instant::now() >= self.deadline {
            return Err(Problem::new(
                ProblemKind::DeadlineExceeded,
                format!("the deadline passed during stage '{stage}'"),
            )
            .with_error(
                "/options/deadline_ms",
                format!("deadline reached in stage '{stage}'"),
            ));
        }
        Ok(())
    }
}
