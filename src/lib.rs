//! quadmesh: all-quad meshes of 2D CAD sections.
#![allow(clippy::needless_range_loop)]
pub mod api;
pub mod bench;
pub mod boundary_fit;
pub mod budget;
pub mod domain;
pub mod extract;
pub mod field;
pub mod geom;
pub mod io;
pub mod linalg;
pub mod meshinput;
pub mod multi;
pub mod param;
pub mod pipeline;
pub mod problem;
pub mod quadcover;
pub mod quadmesh;
pub mod quality;
pub mod quantize;
pub mod refine;
pub mod request;
pub mod sizing;
pub mod smooth;
pub mod tri_split;
pub mod triangulate;
pub mod trimesh;
