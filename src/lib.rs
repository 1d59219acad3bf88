//! quadmesh: all-quad meshes of 2D CAD sections.
pub mod budget;
pub mod domain;
pub mod field;
pub mod geom;
pub mod io;
pub mod linalg;
pub mod param;
pub mod problem;
pub mod quadcover;
pub mod quadmesh;
pub mod request;
pub mod triangulate;
pub mod trimesh;
