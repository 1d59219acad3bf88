//! The data every stage shares: points and small geometry, sparse linear algebra, the triangulation and the quad
//! mesh.

pub mod boundary;
pub mod geom;
pub mod incidence;
pub mod linalg;
pub mod locate;
pub mod quadmesh;
pub mod trimesh;

/// A hash map for mesh-sized integer keys: foldhash's fixed-seed hasher (SipHash, the std default, is built
/// against hash flooding, which integer mesh keys do not need, and was a tenth of the time at 100k quads).
pub type FastMap<K, V> = std::collections::HashMap<K, V, foldhash::fast::FixedState>;
