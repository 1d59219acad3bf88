//! The data every stage shares: points and small geometry, sparse linear algebra, the triangulation and the quad
//! mesh.

pub mod boundary;
pub mod geom;
pub mod linalg;
pub mod locate;
pub mod quadmesh;
pub mod trimesh;
