//! What a client gets back: the mesh, its quality figures, what the pipeline did, and stage times.

use super::diagnostics::{
    AttemptDiagnostics, ExtractionDiagnostics, FailureDiagnostics, FieldDiagnostics,
    PostDiagnostics, QuantDiagnostics, SeamlessDiagnostics, SecondOrderDiagnostics,
};
use super::types::{Algorithm, Pt};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use utoipa::ToSchema;

/// Shape figures of a set of quads (docs/design.md §9).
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

/// Mesh quality (docs/design.md §9).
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
    /// The shortest quad edge divided by h (a collapsed edge shows here while min SJ may stay high).
    #[schema(example = 0.62)]
    pub min_edge_rel: f64,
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
    pub algorithm: Algorithm,
    /// The algorithm the request asked for.
    pub requested_algorithm: Algorithm,
    /// Why the requested algorithm was not the one used, if it was not.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fallback_reason: Option<String>,
    /// Triangles of the triangulation the quads were built from.
    #[schema(example = 1200)]
    pub triangles: usize,
    /// The target edge length used (input units).
    #[schema(example = 3.1)]
    pub target_edge_length: f64,
    /// The target edge length the request asked for, when quadcover could not take it: above the part's mean
    /// width (2·area / perimeter), it meshed at a third of that width (`target_edge_length`) instead.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target_edge_length_asked: Option<f64>,
    /// Input corners (mesh vertices that every quad mesh keeps).
    #[schema(example = 4)]
    pub corners: usize,
    /// How the interior motion of polygon steps was obtained, when it applies.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub steps_motion: Option<String>,
    /// Cross-field and topology figures (quadcover), positions in input units.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub field: Option<FieldDiagnostics>,
    /// Seamless-map figures (quadcover).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seamless: Option<SeamlessDiagnostics>,
    /// Integer-grid-map figures (quadcover).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub quantization: Option<QuantDiagnostics>,
    /// Quad-extraction figures (quadcover).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub extraction: Option<ExtractionDiagnostics>,
    /// What the post-processing of the extracted quads changed (quadcover).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub post_processing: Option<PostDiagnostics>,
    /// Which quadcover run produced the mesh (quadcover).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub attempts: Option<AttemptDiagnostics>,
    /// Why quadcover gave no mesh (a fallback answer).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub quadcover_failure: Option<FailureDiagnostics>,
    /// The mid-side nodes of an order-2 mesh.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub second_order: Option<SecondOrderDiagnostics>,
}

/// A named boundary group of the mesh: the quad edges on its input edges.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema, PartialEq, Eq)]
pub struct GroupAnswer {
    /// The group's name (a DXF layer's as sanitised, see docs/api.md).
    #[schema(example = "top")]
    pub name: String,
    /// The loops its edges lie on (0: outer, k: hole k); one for a request's group, any for a DXF layer.
    #[schema(example = json!([0]))]
    pub loops: Vec<usize>,
    /// Its quad edges as vertex pairs `[a, b]` in the direction of the loop's `boundary` chain, in chain order.
    #[schema(value_type = Vec<[u32; 2]>, example = json!([[2, 3]]))]
    pub edges: Vec<[u32; 2]>,
    /// The vertices of those edges, ascending; with order 2 also their mid-side nodes (the `inp` node set).
    #[schema(example = json!([2, 3]))]
    pub vertices: Vec<u32>,
}

/// The meshing answer (JSON format).
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct MeshAnswer {
    #[schema(example = "l_shape")]
    pub name: Option<String>,
    #[schema(value_type = Vec<[f64; 2]>, example = json!([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]))]
    pub vertices: Vec<Pt>,
    /// Quads as counter-clockwise vertex indices: the 4 corners, and with `options.order` 2 then the 4 mid-side
    /// nodes of the edges 0-1, 1-2, 2-3, 3-0 (8 indices, the MSH / VTK / Abaqus 8-node order).
    #[schema(value_type = Vec<Vec<u32>>, example = json!([[0, 1, 2, 3]]))]
    pub quads: Vec<[u32; 4]>,
    /// For each input loop (outer, then holes, in input order) the closed chain of quad-mesh vertices on it (first
    /// vertex not repeated), then for each feature the open chain.
    #[schema(example = json!([[0, 1, 2, 3]]))]
    pub boundary: Vec<Vec<u32>>,
    /// The named boundary groups (`geometry.groups`, or a DXF drawing's layers), in request order (DXF: by layer
    /// name); empty without groups.
    #[serde(default)]
    pub groups: Vec<GroupAnswer>,
    /// One entry per request step: every quad vertex's position at that step.
    #[schema(value_type = Vec<Vec<[f64; 2]>>, example = json!([]))]
    pub steps: Vec<Vec<Pt>>,
    pub quality: Quality,
    pub diagnostics: Diagnostics,
    /// Wall time per stage, milliseconds.
    #[schema(example = json!({"triangulate": 2.1, "tri_split": 0.3, "quality": 0.2}))]
    pub timings_ms: BTreeMap<String, f64>,
    /// Order 2: each quad's mid-side nodes (edges 0-1, 1-2, 2-3, 3-0), indices into `vertices`; empty for
    /// order 1. `quads` keeps the corners (the quality figures' view); `to_json` writes the 8 indices.
    #[serde(skip)]
    pub mid_nodes: Vec<[u32; 4]>,
}

impl MeshAnswer {
    /// The quads with their mid-side nodes (corners, then the mids of edges 0-1, 1-2, 2-3, 3-0); None for order 1.
    pub fn quads8(&self) -> Option<Vec<[u32; 8]>> {
        if self.mid_nodes.len() != self.quads.len() || self.quads.is_empty() {
            return None;
        }
        Some(
            self.quads
                .iter()
                .zip(&self.mid_nodes)
                .map(|(q, m)| [q[0], q[1], q[2], q[3], m[0], m[1], m[2], m[3]])
                .collect(),
        )
    }

    /// The JSON answer: `quads` with 8 indices each for an order-2 mesh.
    pub fn to_json(&self) -> serde_json::Result<Vec<u8>> {
        match self.quads8() {
            None => serde_json::to_vec(self),
            Some(q8) => {
                let mut v = serde_json::to_value(self)?;
                v["quads"] = serde_json::to_value(q8)?;
                serde_json::to_vec(&v)
            }
        }
    }
}
