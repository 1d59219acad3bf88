//! The data every stage shares: points and small geometry, sparse linear algebra, the triangulation and the quad
//! mesh.

pub mod geom;
pub mod linalg;
pub mod quadmesh;
pub mod trimesh;
