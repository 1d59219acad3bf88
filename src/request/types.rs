//! Request and answer types of `POST /quadmesh` (serde + utoipa). Validation into a domain is in `domain`.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use utoipa::ToSchema;

/// A point `[x, y]`.
pub type Pt = [f64; 2];

/// The meshing request.
#[derive(Debug, Clone, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct MeshRequest {
    /// Optional label (part number, case name), echoed in the answer, the logs and output file names.
    #[schema(example = "l_shape")]
    #[serde(default)]
    pub name: Option<String>,
    pub geometry: Geometry,
    /// Positions of the input vertices at each simulation step (polygon: outer, then each hole, then each
    /// feature, in order, closing points not repeated; meshes: the vertices).
    #[serde(default)]
    #[schema(value_type = Option<Vec<Vec<[f64; 2]>>>, example = json!([[[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]]))]
    pub steps: Option<Vec<Vec<Pt>>>,
    #[serde(default)]
    pub options: Option<Options>,
}

/// The input geometry: a polygon with holes and features, a triangle mesh, or a quad mesh.
#[derive(Debug, Clone, Deserialize, Serialize, ToSchema)]
#[serde(tag = "type", rename_all = "lowercase", deny_unknown_fields)]
pub enum Geometry {
    /// A polygon: outer loop, holes, open feature polylines. Loops are implicitly closed.
    Polygon {
        #[schema(value_type = Vec<[f64; 2]>, example = json!([[0.0, 0.0], [100.0, 0.0], [100.0, 50.0], [0.0, 50.0]]))]
        outer: Vec<Pt>,
        #[serde(default)]
        #[schema(value_type = Vec<Vec<[f64; 2]>>, example = json!([[[40.0, 20.0], [40.0, 30.0], [60.0, 30.0], [60.0, 20.0]]]))]
        holes: Vec<Vec<Pt>>,
        #[serde(default)]
        #[schema(value_type = Vec<Vec<[f64; 2]>>, example = json!([]))]
        features: Vec<Vec<Pt>>,
    },
    /// A triangle mesh; `features` are edges `[i, j]` kept as quad-mesh edges.
    Triangles {
        #[schema(value_type = Vec<[f64; 2]>, example = json!([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]))]
        vertices: Vec<Pt>,
        #[schema(example = json!([[0, 1, 2]]))]
        triangles: Vec<[i64; 3]>,
        #[serde(default)]
        #[schema(example = json!([]))]
        features: Vec<[i64; 2]>,
    },
    /// A quad mesh (the re-meshing loop: a previous output); split into triangles first.
    Quads {
        #[schema(value_type = Vec<[f64; 2]>, example = json!([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]))]
        vertices: Vec<Pt>,
        #[schema(example = json!([[0, 1, 2, 3]]))]
        quads: Vec<[i64; 4]>,
        #[serde(default)]
        #[schema(example = json!([]))]
        features: Vec<[i64; 2]>,
    },
}

#[derive(Debug, Clone, Copy, Deserialize, Serialize, ToSchema, PartialEq, Eq, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Algorithm {
    /// Frame-field quad meshing (the quadcover family).
    #[default]
    Quadcover,
    /// Baseline: every triangle split into three quads.
    TriSplit,
}

impl Algorithm {
    pub fn as_str(self) -> &'static str {
        match self {
            Algorithm::Quadcover => "quadcover",
            Algorithm::TriSplit => "tri-split",
        }
    }
}

#[derive(Debug, Clone, Copy, Deserialize, Serialize, ToSchema, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum Format {
    Json,
    Gmsh,
    Vtu,
    Vtk,
    Svg,
}

impl Format {
    pub fn parse(s: &str) -> Option<Format> {
        match s.trim().to_ascii_lowercase().as_str() {
            "json" => Some(Format::Json),
            "gmsh" | "msh" => Some(Format::Gmsh),
            "vtu" => Some(Format::Vtu),
            "vtk" => Some(Format::Vtk),
            "svg" => Some(Format::Svg),
            _ => None,
        }
    }
    pub fn content_type(self) -> &'static str {
        match self {
            Format::Json => "application/json",
            Format::Gmsh => "model/x-gmsh",
            Format::Vtu => "application/vnd.vtk.vtu+xml",
            Format::Vtk => "application/vnd.vtk",
            Format::Svg => "image/svg+xml",
        }
    }
    pub fn extension(self) -> &'static str {
        match self {
            Format::Json => "json",
            Format::Gmsh => "msh",
            Format::Vtu => "vtu",
            Format::Vtk => "vtk",
            Format::Svg => "svg",
        }
    }
}

#[derive(Debug, Clone, Copy, Deserialize, Serialize, ToSchema, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum StepsMode {
    /// Build the mesh for all steps.
    Optimize,
    /// Mesh the initial geometry and only carry it through the steps.
    Evaluate,
}

/// Meshing options; every one is optional.
#[derive(Debug, Clone, Deserialize, Serialize, ToSchema, Default)]
#[serde(deny_unknown_fields)]
pub struct Options {
    /// Target quad edge length h (default: from the area, about 1000 quads).
    #[schema(example = 3.1)]
    pub target_edge_length: Option<f64>,
    /// A vertex whose turning angle exceeds this (degrees, + 1e-3) is a corner. Default 30.
    #[schema(example = 30.0)]
    pub corner_angle_deg: Option<f64>,
    /// Seed of the random choices (dipoles). Default 0.
    #[schema(example = 0)]
    pub seed: Option<u64>,
    /// Meshing algorithm. Default quadcover.
    pub algorithm: Option<Algorithm>,
    /// Output format. Default json (also `?format=` or the Accept header).
    pub format: Option<Format>,
    /// Deadline of the job in milliseconds, counted from when it starts running (capped by the server).
    #[schema(example = 60000)]
    pub deadline_ms: Option<u64>,
    /// Refuse requests whose estimated quad count exceeds this (capped by the server).
    #[schema(example = 250000)]
    pub max_quads: Option<u64>,
    /// With steps: `optimize` (default) or `evaluate`.
    pub steps_mode: Option<StepsMode>,
}

/// Shape figures of a set of quads (design.md §9).
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema, Default, PartialEq)]
pub struct ShapeFigures {
    #[schema(example = 0.71)]
    pub min_scaled_jacobian: f64,
    #[schema(example = 0.95)]
    pub mean_scaled_jacobian: f64,
    #[schema(example = 0.8)]
    pub p5_scaled_jacobian: f64,
    #[schema(example = 0.0)]
    pub fraction_below_0_3: f64,
    #[schema(example = 0.7)]
    pub min_shape: f64,
    #[schema(example = 45.0)]
    pub min_angle_deg: f64,
    #[schema(example = 135.0)]
    pub max_angle_deg: f64,
    #[schema(example = 2.0)]
    pub max_edge_ratio: f64,
    /// Quads whose min scaled Jacobian < -1e-6.
    #[schema(example = 0)]
    pub inverted: usize,
    /// Quads with |min scaled Jacobian| <= 1e-6.
    #[schema(example = 0)]
    pub flat: usize,
}

/// Quality of one step k = 1..K.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema, PartialEq)]
pub struct StepQuality {
    #[schema(example = 1)]
    pub step: usize,
    #[serde(flatten)]
    pub figures: ShapeFigures,
}

/// Mesh quality (design.md §9).
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema, Default, PartialEq)]
pub struct Quality {
    #[schema(example = 1000)]
    pub quads: usize,
    #[schema(example = 1061)]
    pub vertices: usize,
    #[serde(flatten)]
    pub figures: ShapeFigures,
    /// Interior vertices with valence != 4.
    #[schema(example = 8)]
    pub irregular_interior: usize,
    /// Boundary vertices whose quad count differs from max(1, round(angle / 90°)).
    #[schema(example = 0)]
    pub irregular_boundary: usize,
    /// Hausdorff distance between the quad boundary and the input boundary, divided by h.
    #[schema(example = 0.0)]
    pub boundary_hausdorff_rel: f64,
    /// One entry per request step (k = 1..K); absent without steps.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub per_step: Option<Vec<StepQuality>>,
    /// The step with the lowest min scaled Jacobian; absent without steps.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub worst_step: Option<usize>,
}

/// What the pipeline did.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema, Default)]
pub struct Diagnostics {
    /// The algorithm that actually produced the mesh.
    #[schema(example = "tri-split")]
    pub algorithm: String,
    /// The algorithm the request asked for.
    #[schema(example = "quadcover")]
    pub requested_algorithm: String,
    /// Why the requested algorithm was not the one used, if it was not.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fallback_reason: Option<String>,
    /// Triangles of the triangulation the quads were built from.
    #[schema(example = 1200)]
    pub triangles: usize,
    /// The target edge length used (input units).
    #[schema(example = 3.1)]
    pub target_edge_length: f64,
    /// Input corners (mesh vertices that every quad mesh keeps).
    #[schema(example = 4)]
    pub corners: usize,
    /// How the interior motion of polygon steps was obtained, when it applies.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub steps_motion: Option<String>,
    /// Cross-field figures (quadcover).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<Object>)]
    pub field: Option<serde_json::Value>,
    /// Seamless-map figures (quadcover).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<Object>)]
    pub seamless: Option<serde_json::Value>,
    /// Quantization figures (quadcover).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<Object>)]
    pub quantization: Option<serde_json::Value>,
}

/// The meshing answer (JSON format).
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct MeshAnswer {
    #[schema(example = "l_shape")]
    pub name: Option<String>,
    #[schema(value_type = Vec<[f64; 2]>, example = json!([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]))]
    pub vertices: Vec<Pt>,
    /// Quads as counter-clockwise vertex indices.
    #[schema(example = json!([[0, 1, 2, 3]]))]
    pub quads: Vec<[u32; 4]>,
    /// For each input loop (outer, then holes, in input order) the closed chain of quad-mesh vertices on it (first
    /// vertex not repeated), then for each feature the open chain.
    #[schema(example = json!([[0, 1, 2, 3]]))]
    pub boundary: Vec<Vec<u32>>,
    /// One entry per request step: every quad vertex's position at that step.
    #[schema(value_type = Vec<Vec<[f64; 2]>>, example = json!([]))]
    pub steps: Vec<Vec<Pt>>,
    pub quality: Quality,
    pub diagnostics: Diagnostics,
    /// Wall time per stage, milliseconds.
    #[schema(example = json!({"triangulate": 2.1, "tri_split": 0.3, "quality": 0.2}))]
    pub timings_ms: BTreeMap<String, f64>,
}
