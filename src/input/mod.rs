//! From a request's geometry to a triangulation: polygon validation, mesh input, the size field, the constrained
//! Delaunay triangulation, DXF drawings read into polygons.

pub mod curves;
pub mod domain;
pub mod dxf;
pub mod meshinput;
pub mod sizing;
pub mod steps;
pub mod triangulate;
