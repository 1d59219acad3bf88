//! A request body to a `MeshRequest`: JSON syntax errors are 400, schema errors 422 with a JSON pointer to the
//! offending field.

use super::types::{BoundaryGroup, MeshRequest, Pt};
use crate::problem::{Problem, ProblemKind, Result};

/// Parses a JSON request body. Syntax errors (including numbers out of range and nesting too deep) are 400;
/// well-formed JSON that does not match the schema is 422 with a pointer to the offending field.
pub fn parse_request(body: &[u8]) -> Result<MeshRequest> {
    let de = &mut serde_json::Deserializer::from_slice(body);
    match serde_path_to_error::deserialize::<_, MeshRequest>(de) {
        Ok(r) => Ok(r),
        Err(e) => {
            let pointer = pointer_of_path(e.path());
            let inner = e.into_inner();
            match inner.classify() {
                serde_json::error::Category::Data => {
                    // internally tagged enums buffer their content and lose the path: find it again
                    if pointer == "/geometry" {
                        if let Some((p, why)) = locate_geometry_error(body) {
                            return Err(Problem::at(ProblemKind::InvalidRequest, p, why));
                        }
                    }
                    Err(Problem::at(
                        ProblemKind::InvalidRequest,
                        pointer,
                        inner.to_string(),
                    ))
                }
                _ => Err(Problem::at(
                    ProblemKind::MalformedJson,
                    pointer,
                    inner.to_string(),
                )),
            }
        }
    }
}

/// Re-reads `/geometry` as the struct its `type` names, to point at the offending field.
fn locate_geometry_error(body: &[u8]) -> Option<(String, String)> {
    #[derive(serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct PolygonG {
        #[serde(rename = "type")]
        t: String,
        outer: Vec<Pt>,
        #[serde(default)]
        holes: Vec<Vec<Pt>>,
        #[serde(default)]
        features: Vec<Vec<Pt>>,
        #[serde(default)]
        groups: Vec<BoundaryGroup>,
    }
    #[derive(serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct TrianglesG {
        #[serde(rename = "type")]
        t: String,
        vertices: Vec<Pt>,
        triangles: Vec<[i64; 3]>,
        #[serde(default)]
        features: Vec<[i64; 2]>,
    }
    #[derive(serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct QuadsG {
        #[serde(rename = "type")]
        t: String,
        vertices: Vec<Pt>,
        quads: Vec<[i64; 4]>,
        #[serde(default)]
        features: Vec<[i64; 2]>,
    }
    #[derive(serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct DxfG {
        #[serde(rename = "type")]
        t: String,
        content: String,
        #[serde(default)]
        layer: Option<String>,
        #[serde(default)]
        region: Option<u32>,
    }
    let v: serde_json::Value = serde_json::from_slice(body).ok()?;
    let g = v.get("geometry")?;
    let t = g.get("type").and_then(|t| t.as_str());
    let err = match t {
        Some("polygon") => serde_path_to_error::deserialize::<_, PolygonG>(g).err(),
        Some("triangles") => serde_path_to_error::deserialize::<_, TrianglesG>(g).err(),
        Some("quads") => serde_path_to_error::deserialize::<_, QuadsG>(g).err(),
        Some("dxf") => serde_path_to_error::deserialize::<_, DxfG>(g).err(),
        Some(other) => {
            return Some((
                "/geometry/type".into(),
                format!("unknown geometry type '{other}' (polygon, triangles, quads, dxf)"),
            ))
        }
        None => {
            return Some((
                "/geometry/type".into(),
                "missing geometry type (polygon, triangles, quads, dxf)".into(),
            ))
        }
    }?;
    let p = format!("/geometry{}", pointer_of_path(err.path()));
    Some((p, err.into_inner().to_string()))
}

fn pointer_of_path(p: &serde_path_to_error::Path) -> String {
    use serde_path_to_error::Segment;
    let mut s = String::new();
    for seg in p.iter() {
        match seg {
            Segment::Seq { index } => s.push_str(&format!("/{index}")),
            Segment::Map { key } => {
                s.push_str(&format!("/{}", key.replace('~', "~0").replace('/', "~1")))
            }
            Segment::Enum { .. } | Segment::Unknown => {}
        }
    }
    s
}
