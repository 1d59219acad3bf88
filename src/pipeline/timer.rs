//! Wall time per stage of one request: the answer's `timings_ms` and the `quadmesh_stage_seconds` histogram.

use crate::budget::Stage;
use std::collections::BTreeMap;
use std::time::Instant;

#[derive(Debug, Clone)]
pub struct Timer {
    ms: BTreeMap<Stage, f64>,
    since: Instant,
}

impl Timer {
    pub fn new() -> Self {
        Timer {
            ms: BTreeMap::new(),
            since: Instant::now(),
        }
    }
    /// Books the time since the last lap to `stage`.
    pub fn lap(&mut self, stage: Stage) {
        let ms = self.since.elapsed().as_secs_f64() * 1e3;
        self.add(stage, ms);
        self.since = Instant::now();
    }
    /// Books times a stage measured itself, and restarts the lap clock after them.
    pub fn add_measured(&mut self, times: &[(Stage, f64)]) {
        for &(stage, ms) in times {
            self.add(stage, ms);
        }
        self.since = Instant::now();
    }
    fn add(&mut self, stage: Stage, ms: f64) {
        metrics::histogram!("quadmesh_stage_seconds", "stage" => stage.as_str()).record(ms / 1e3);
        *self.ms.entry(stage).or_insert(0.0) += ms;
    }
    /// Milliseconds by stage name.
    pub fn into_map(self) -> BTreeMap<String, f64> {
        self.ms
            .into_iter()
            .map(|(k, v)| (k.as_str().to_string(), v))
            .collect()
    }
}

impl Default for Timer {
    fn default() -> Self {
        Self::new()
    }
}
