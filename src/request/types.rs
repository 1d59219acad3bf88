//! What a client sends to `POST /quadmesh`: the request, its geometry and its options.

use serde::{Deserialize, Serialize};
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

/// The input geometry: a polygon with holes and features, a triangle mesh, a quad mesh, or a DXF drawing.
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
        /// Named boundary groups: sets of input edges of one loop each, written as node, element and surface sets.
        #[serde(default)]
        #[schema(example = json!([{"name": "top", "loop": 0, "edges": [2]}, {"name": "bore", "loop": 1, "edges": [0, 1, 2, 3]}]))]
        groups: Vec<BoundaryGroup>,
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
    /// A DXF drawing (ASCII, R12 to R2018): the closed loops of its LINE, ARC, CIRCLE, LWPOLYLINE, POLYLINE,
    /// ELLIPSE and SPLINE entities; a loop's enclosed loops are its holes. Curves are flattened for the mesh size h
    /// (chords at most h/2 long, within 0.01 h of the curve). Not with `steps`.
    Dxf {
        /// The DXF file's text.
        #[schema(
            example = "0\nSECTION\n2\nENTITIES\n0\nCIRCLE\n8\n0\n10\n0\n20\n0\n40\n5\n0\nENDSEC\n0\nEOF\n"
        )]
        content: String,
        /// Only the entities of this layer (case-insensitive).
        #[serde(default)]
        #[schema(example = json!(null))]
        layer: Option<String>,
        /// When the drawing holds several disjoint regions: which one, by area, 0 = the largest.
        #[serde(default)]
        #[schema(example = json!(null))]
        region: Option<u32>,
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
    /// Gmsh MSH 4.1 (`gmsh` is accepted as an alias).
    #[serde(rename = "msh", alias = "gmsh")]
    Gmsh,
    Vtu,
    Vtk,
    Svg,
    /// Abaqus / CalculiX input deck (`*NODE`, `*ELEMENT`, `*NSET`, `*ELSET`, `*SURFACE`).
    Inp,
}

impl Format {
    pub fn parse(s: &str) -> Option<Format> {
        match s.trim().to_ascii_lowercase().as_str() {
            "json" => Some(Format::Json),
            "gmsh" | "msh" => Some(Format::Gmsh),
            "vtu" => Some(Format::Vtu),
            "vtk" => Some(Format::Vtk),
            "svg" => Some(Format::Svg),
            "inp" | "abaqus" | "calculix" => Some(Format::Inp),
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
            Format::Inp => "text/x-abaqus-inp",
        }
    }
    pub fn extension(self) -> &'static str {
        match self {
            Format::Json => "json",
            Format::Gmsh => "msh",
            Format::Vtu => "vtu",
            Format::Vtk => "vtk",
            Format::Svg => "svg",
            Format::Inp => "inp",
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
    /// The finite element the `inp` deck names (CPE4 / CPS4 / CAX4, CPE8 / CPS8 / CAX8 with order 2). Default
    /// plane-strain.
    pub element: Option<Element>,
    /// Element order: 1 (4-node quads, default) or 2 (8-node serendipity quads in every format).
    #[schema(example = 1, minimum = 1, maximum = 2)]
    pub order: Option<u8>,
    /// Local sizes (quadcover): at points or along named curves, graded into the size field.
    #[serde(default)]
    pub sizes: Option<Vec<LocalSize>>,
}

/// The 2D solid element of an Abaqus / CalculiX deck.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, ToSchema, PartialEq, Eq, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Element {
    /// CPE4 / CPE8.
    #[default]
    PlaneStrain,
    /// CPS4 / CPS8.
    PlaneStress,
    /// CAX4 / CAX8: x is the radius (must not be negative), y the axis.
    Axisymmetric,
}

impl Element {
    /// The Abaqus element type name for an element order (1 or 2).
    pub fn abaqus_type(self, order: u8) -> &'static str {
        match (self, order >= 2) {
            (Element::PlaneStrain, false) => "CPE4",
            (Element::PlaneStrain, true) => "CPE8",
            (Element::PlaneStress, false) => "CPS4",
            (Element::PlaneStress, true) => "CPS8",
            (Element::Axisymmetric, false) => "CAX4",
            (Element::Axisymmetric, true) => "CAX8",
        }
    }
}

/// A named boundary group: input edges of one loop. Edge e joins vertex e to vertex e + 1 (the last one to vertex
/// 0) of the loop as the request lists it (a repeated closing point dropped). The mesh edges on those input edges
/// become the node set, element set and surface `<name>_surf` of the `inp` deck, a physical curve of the MSH file
/// and an entry of the answer's `groups`.
#[derive(Debug, Clone, Deserialize, Serialize, ToSchema, PartialEq, Eq)]
#[serde(deny_unknown_fields)]
pub struct BoundaryGroup {
    /// An Abaqus set name: a letter, then letters, digits or `_`, at most 70 characters; not `all`, `surface`,
    /// `outer`, `outer_surf`, `hole_<n>…`, `feature_<n>…` or `corner_<n>…`; unique without regard to case, and not
    /// another group's name followed by `_surf`.
    #[schema(example = "top")]
    pub name: String,
    /// 0: the outer loop; k: hole k (holes in request order).
    #[serde(rename = "loop")]
    #[schema(example = 0)]
    pub loop_index: usize,
    /// The loop's input edges in the group (at least one).
    #[schema(example = json!([2]))]
    pub edges: Vec<usize>,
}

/// A local size: within `radius` of a point (`at`) or of an input curve (`curve`, named as in the answer's
/// physical groups: `outer`, `hole_k`, `feature_k`), quads of about `size`; farther away the size grows by
/// `grading` per unit distance up to h. Exactly one of `at` and `curve`.
#[derive(Debug, Clone, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct LocalSize {
    /// A point `[x, y]` (it may lie outside the domain: the size still grades inside).
    #[schema(value_type = Option<[f64; 2]>, example = json!([30.0, 30.0]))]
    #[serde(default)]
    pub at: Option<Pt>,
    /// An input loop or feature: `outer`, `hole_1`, …, `feature_1`, ….
    #[schema(example = "hole_1")]
    #[serde(default)]
    pub curve: Option<String>,
    /// The quad edge length asked for, in input units (> 0; sizes ≥ h change nothing).
    #[schema(example = 0.75)]
    pub size: f64,
    /// Distance from the point or curve within which the size holds. Default 0 at a point, h along a curve.
    #[schema(example = 0.0)]
    #[serde(default)]
    pub radius: Option<f64>,
    /// Growth of the size per unit distance beyond `radius`, in [0.1, 1]. Default 0.3 (the size field's own).
    #[schema(example = 0.3)]
    #[serde(default)]
    pub grading: Option<f64>,
}

impl std::fmt::Display for Algorithm {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}
