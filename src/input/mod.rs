//! From a request's geometry to a triangulation: polygon validation, mesh input, the size field, the constrained
//! Delaunay triangulation.

pub mod domain;
pub mod meshinput;
pub mod sizing;
pub mod steps;
pub mod triangulate;
