//! Multi-geometry (docs/design.md §8): one quad mesh valid at every step of a simulation. Not a second pipeline:
//! the steps are data the quadcover stages take (`Steps`): the boundary counts come from the steps' angles
//! (`counts`), the integration targets the mean of the per-step models (`models`), the post-processing judges
//! every step (`quadcover::post`), and `steps` carries step positions onto refined triangulations.

pub mod counts;
pub mod models;
pub mod motion;
pub mod steps;

use crate::mesh::geom::P2;

/// What the quadcover stages need of a multi-geometry request (`steps_mode: optimize`).
#[derive(Debug, Clone, Copy)]
pub struct Steps<'a> {
    /// Per step, the position of every vertex of the triangulation the stages start from (internal coordinates).
    pub positions: &'a [Vec<P2>],
    /// What the integration targets.
    pub model: models::StepModel,
}
