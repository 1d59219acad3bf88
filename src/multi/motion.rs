//! A motion known inside the section: what a simulation computed, as a field the steps can sample.
//!
//! A polygon request's steps move only its points; the interior follows a harmonic extension
//! (`input::steps::harmonic_steps`), which is what a client knows. The simulation loop knows more: the solver's
//! displacement at every node of the mesh it simulated. Given as a `Motion`, that field places the interior
//! vertices of the new triangulation at every step, so the multi-geometry stages judge and smooth the new mesh
//! against the deformation the solver found, not an idealised one. Boundary and feature vertices keep the
//! steps' own (linear along the input segments) positions, so the steps stay exact on the section's boundary.

use crate::mesh::geom::P2;

/// Positions inside the section at each step, in user coordinates of the initial geometry.
pub trait Motion: Sync {
    /// Steps the field covers (the request's step count).
    fn steps(&self) -> usize;
    /// Where the point `p` of the initial geometry is at step `k`; None where the field has no value.
    fn at(&self, k: usize, p: P2) -> Option<P2>;
}

/// What `diagnostics.steps_motion` says when a `Motion` placed the interior.
pub const FIELD_MOTION: &str = "simulated: the steps move the polygon's points; boundary and feature vertices of the triangulation follow their input segment linearly, interior vertices follow the simulation's displacement field (quadmesh loop); a step where that field would invert a triangle keeps the harmonic extension";
