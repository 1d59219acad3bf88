//! The first half of the quadcover pipeline: prepared triangulation → cross field → topology (period jumps,
//! low-angle corners, dipoles) → seamless map (design.md §3–§5).

use crate::budget::Budget;
use crate::domain::{validate_polygon, PolygonDomain};
use crate::field::prep::try_prepare;
use crate::problem::{Problem, ProblemKind, Result};
use crate::request::{Geometry, MeshRequest};
use crate::triangulate::triangulate;
use crate::trimesh::TriMesh;
use std::path::Path;

/// Loads a request file (a shared test shape), validates it and triangulates it at h/3, prepared.
pub fn load_shape(path: &Path) -> Result<(PolygonDomain, TriMesh)> {
    let text = std::fs::read_to_string(path).map_err(|e| {
        Problem::new(
            ProblemKind::InvalidRequest,
            format!("{}: {e}", path.display()),
        )
    })?;
    let req: MeshRequest = serde_json::from_str(&text).map_err(|e| {
        Problem::new(
            ProblemKind::MalformedJson,
            format!("{}: {e}", path.display()),
        )
    })?;
    let Geometry::Polygon {
        outer,
        holes,
        features,
    } = &req.geometry
    else {
        return Err(Problem::new(
            ProblemKind::Unsupported,
            "only polygon shapes are loaded here",
        ));
    };
    let opts = req.options.clone().unwrap_or_default();
    let d = validate_polygon(
        outer,
        holes,
        features,
        opts.corner_angle_deg.unwrap_or(30.0),
    )?;
    let h_user = opts.target_edge_length.ok_or_else(|| {
        Problem::at(
            ProblemKind::InvalidRequest,
            "/options/target_edge_length",
            "the shape needs a target edge length",
        )
    })?;
    let h = h_user / d.transform.scale;
    let tm = triangulate(&d, h / 3.0, h, &Budget::unlimited())?;
    Ok((d, try_prepare(tm)?))
}
