//! From a request's geometry to a triangulation: polygon validation, mesh input, the size field, the constrained
//! Delaunay triangulation, DXF drawings read into polygons (with the exact curves of their loops, `curves`).

pub mod curves;
pub mod domain;
pub mod dxf;
pub mod meshinput;
pub mod sizing;
pub mod steps;
pub mod triangulate;
