//! Cooperative deadline and cancellation, checked by the pipeline between stages and inside long loops.

use crate::problem::{Problem, ProblemKind};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

#[derive(Debug, Clone)]
pub struct Budget {
    deadline: Instant,
    cancel: Arc<AtomicBool>,
    /// Test-only fault: `check` panics when its stage is this one.
    inject_panic: Option<Arc<str>>,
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
    pub fn with_injected_panic(mut self, stage: &str) -> Self {
        self.inject_panic = Some(Arc::from(stage));
        self
    }
    pub fn cancel_flag(&self) -> Arc<AtomicBool> {
        self.cancel.clone()
    }
    pub fn deadline(&self) -> Instant {
        self.deadline
    }
    /// Err when the deadline has passed or the job was cancelled; `stage` names where.
    pub fn check(&self, stage: &str) -> Result<(), Problem> {
        if self.inject_panic.as_deref() == Some(stage) {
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
