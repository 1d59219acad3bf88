//! Output writers: JSON (serde), Gmsh MSH 4.1 ASCII, VTK XML (.vtu) and legacy (.vtk), SVG preview.
//! Every writer takes an `Export`: the answer in user coordinates plus the names and per-element data the
//! formats carry.

pub mod gmsh;
pub mod svg;
pub mod vtk;

use crate::request::{MeshAnswer, Pt};

/// One input loop or feature, as the writers name and draw it.
#[derive(Debug, Clone)]
pub struct NamedChain {
    /// "outer", "hole_1", ..., "feature_1", ...
    pub name: String,
    /// Closed loop (outer or hole) or open feature chain.
    pub closed: bool,
    /// Quad-mesh vertex indices along it (answer.vertices), first not repeated for closed loops.
    pub vertices: Vec<u32>,
    /// The input polyline itself (user coordinates), for drawing the input boundary on top.
    pub input: Vec<Pt>,
}

/// Everything a writer needs.
#[derive(Debug, Clone)]
pub struct Export<'a> {
    pub answer: &'a MeshAnswer,
    /// Loops (outer, holes in input order) then features, parallel to `answer.boundary`.
    pub chains: Vec<NamedChain>,
    /// Quad-mesh vertex of each input corner, input order; written as "corner_1", "corner_2", ...
    pub corners: Vec<u32>,
    /// Min scaled Jacobian of each quad (initial geometry).
    pub scaled_jacobian: Vec<f64>,
    /// Irregular vertices (interior valence != 4 or boundary count != ideal), with their valence / count.
    pub irregular: Vec<(u32, u32)>,
}
