//! Output writers: JSON (serde), Gmsh MSH 4.1 ASCII, VTK XML (.vtu) and legacy (.vtk), SVG preview.
//! Every writer takes an `Export`: the answer in user coordinates plus the names and per-element data the
//! formats carry.

pub mod gmsh;
pub mod inp;
pub mod svg;
pub mod vtk;

use crate::request::{Element, MeshAnswer, Pt};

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
    /// The element an Abaqus / CalculiX deck names.
    pub element: Element,
}

/// Appends `x` so that it parses back to exactly the same `f64` (Rust's shortest round-trip digits): plain
/// decimal for moderate magnitudes, exponent notation (`1.5e-7`) otherwise; `nan`, `inf`, `-inf` for the
/// non-finite values (strtod, Python and numpy read those).
pub fn push_f64(out: &mut String, x: f64) {
    use std::fmt::Write;
    if x.is_nan() {
        out.push_str("nan");
    } else if x.is_infinite() {
        out.push_str(if x > 0.0 { "inf" } else { "-inf" });
    } else if x == 0.0 || (1e-5..1e16).contains(&x.abs()) {
        let _ = write!(out, "{x}");
    } else {
        let _ = write!(out, "{x:e}");
    }
}

/// `push_f64` into a new string.
pub fn fmt_f64(x: f64) -> String {
    let mut s = String::new();
    push_f64(&mut s, x);
    s
}

/// Escapes `& < > " '` for XML text and attribute values; drops control characters XML 1.0 forbids.
pub fn xml_escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            '\t' | '\n' | '\r' => out.push(c),
            c if (c as u32) < 0x20 || c == '\u{FFFE}' || c == '\u{FFFF}' => {}
            c => out.push(c),
        }
    }
    out
}

/// Bounding box `[min_x, min_y, max_x, max_y]` of some points; `None` when there are none (or all non-finite).
pub fn bbox<'p>(pts: impl IntoIterator<Item = &'p Pt>) -> Option<[f64; 4]> {
    let mut b: Option<[f64; 4]> = None;
    for p in pts {
        if !(p[0].is_finite() && p[1].is_finite()) {
            continue;
        }
        b = Some(match b {
            None => [p[0], p[1], p[0], p[1]],
            Some(b) => [
                b[0].min(p[0]),
                b[1].min(p[1]),
                b[2].max(p[0]),
                b[3].max(p[1]),
            ],
        });
    }
    b
}

/// Order 2: the mid-side node of each quad edge, by its end vertices (smaller first); empty for order 1.
pub fn edge_mids(a: &MeshAnswer) -> std::collections::HashMap<(u32, u32), u32> {
    let mut m = std::collections::HashMap::new();
    for (q, mids) in a.quads.iter().zip(&a.mid_nodes) {
        for f in 0..4 {
            let (u, v) = (q[f], q[(f + 1) % 4]);
            m.insert((u.min(v), u.max(v)), mids[f]);
        }
    }
    m
}

/// Displacement of vertex `i` at step index `k` (0-based) from its initial position; zero where the step
/// does not have the vertex.
pub fn displacement(a: &MeshAnswer, k: usize, i: usize) -> [f64; 2] {
    match (a.steps.get(k).and_then(|s| s.get(i)), a.vertices.get(i)) {
        (Some(p), Some(v)) => [p[0] - v[0], p[1] - v[1]],
        _ => [0.0, 0.0],
    }
}

#[cfg(test)]
pub(crate) mod testutil {
    use super::*;
    use crate::request::{Diagnostics, Quality};

    pub fn answer(
        name: &str,
        vertices: Vec<Pt>,
        quads: Vec<[u32; 4]>,
        boundary: Vec<Vec<u32>>,
        steps: Vec<Vec<Pt>>,
    ) -> MeshAnswer {
        MeshAnswer {
            name: Some(name.to_string()),
            quality: Quality {
                quads: quads.len(),
                vertices: vertices.len(),
                ..Default::default()
            },
            diagnostics: Diagnostics {
                algorithm: crate::request::Algorithm::TriSplit,
                requested_algorithm: crate::request::Algorithm::Quadcover,
                fallback_reason: Some("field <failed> & fell back".into()),
                ..Default::default()
            },
            vertices,
            quads,
            boundary,
            groups: Vec::new(),
            steps,
            timings_ms: Default::default(),
            mid_nodes: Vec::new(),
        }
    }

    /// Two unit quads side by side (vertices 0 1 2 / 3 4 5), one step (shear), corner at vertex 0, outer loop
    /// and a feature along the middle edge. The name has XML specials.
    pub fn tiny_answer() -> MeshAnswer {
        let vertices: Vec<Pt> = vec![
            [0.0, 0.0],
            [1.0, 0.0],
            [2.0, 0.0],
            [0.0, 1.0],
            [1.0, 1.0],
            [2.0, 1.0],
        ];
        let step: Vec<Pt> = vertices
            .iter()
            .map(|p| [p[0] + 0.1 * p[1], p[1] * 1.0000000000000002])
            .collect();
        answer(
            "a<b&c \"x\"",
            vertices,
            vec![[0, 1, 4, 3], [1, 2, 5, 4]],
            vec![vec![0, 1, 2, 5, 4, 3], vec![1, 4]],
            vec![step],
        )
    }

    /// The tiny answer's bottom edges 0-1 and 1-2 as a named group.
    pub fn bottom_group() -> crate::request::GroupAnswer {
        crate::request::GroupAnswer {
            name: "bottom".into(),
            loops: vec![0],
            edges: vec![[0, 1], [1, 2]],
            vertices: vec![0, 1, 2],
        }
    }

    pub fn tiny_export(a: &MeshAnswer) -> Export<'_> {
        Export {
            answer: a,
            chains: vec![
                NamedChain {
                    name: "outer".into(),
                    closed: true,
                    vertices: a.boundary[0].clone(),
                    input: vec![[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [0.0, 1.0]],
                },
                NamedChain {
                    name: "feature_1".into(),
                    closed: false,
                    vertices: a.boundary[1].clone(),
                    input: vec![[1.0, 0.0], [1.0, 1.0]],
                },
            ],
            corners: vec![0],
            scaled_jacobian: vec![1.0, 0.1 + 0.2],
            irregular: vec![(1, 3)],
            element: Element::PlaneStrain,
        }
    }

    /// An n×n grid of quads on [0, n]², each step k = 1..steps a stretch and a sway; corners at the 4 box corners.
    pub fn grid_answer(n: u32, steps: usize) -> MeshAnswer {
        let w = n + 1;
        let id = |i: u32, j: u32| j * w + i;
        let mut vertices = Vec::new();
        for j in 0..w {
            for i in 0..w {
                vertices.push([i as f64 + 0.1, j as f64 / 3.0]);
            }
        }
        let mut quads = Vec::new();
        for j in 0..n {
            for i in 0..n {
                quads.push([id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1)]);
            }
        }
        let mut outer = Vec::new();
        outer.extend((0..n).map(|i| id(i, 0)));
        outer.extend((0..n).map(|j| id(n, j)));
        outer.extend((0..n).map(|i| id(n - i, n)));
        outer.extend((0..n).map(|j| id(0, n - j)));
        let feature: Vec<u32> = (0..w).map(|j| id(1, j)).collect();
        let steps = (1..=steps)
            .map(|k| {
                let t = k as f64 / 7.0;
                vertices
                    .iter()
                    .map(|p: &Pt| [p[0] * (1.0 + t) + t * p[1] * p[1], p[1] - t * p[0].sin()])
                    .collect()
            })
            .collect();
        answer("grid", vertices, quads, vec![outer, feature], steps)
    }

    pub fn grid_export(a: &MeshAnswer, n: u32) -> Export<'_> {
        let w = n + 1;
        let input = |c: &[u32]| {
            c.iter()
                .map(|&v| a.vertices[v as usize])
                .collect::<Vec<Pt>>()
        };
        let corners = vec![0, n, w * n + n, w * n];
        Export {
            answer: a,
            chains: vec![
                NamedChain {
                    name: "outer".into(),
                    closed: true,
                    vertices: a.boundary[0].clone(),
                    input: corners.iter().map(|&v| a.vertices[v as usize]).collect(),
                },
                NamedChain {
                    name: "feature_1".into(),
                    closed: false,
                    vertices: a.boundary[1].clone(),
                    input: input(&a.boundary[1]),
                },
            ],
            corners,
            scaled_jacobian: (0..a.quads.len())
                .map(|q| 1.0 - q as f64 / a.quads.len() as f64)
                .collect(),
            irregular: vec![(w + 1, 3), (2 * w + 2, 5)],
            element: Element::PlaneStrain,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::testutil::*;

    /// Writes the 3×3-grid sample (2 steps) in every format. With QUADMESH_WRITE_SAMPLES=DIR the files go to DIR
    /// as sample.{msh,vtu,vtk,svg} plus sample.json (the JSON answer with "expect_corners") for
    /// tests/clients/check_formats.py; without it the texts are only checked to be non-empty.
    #[test]
    fn samples_for_external_readers() {
        let a = grid_answer(3, 2);
        let e = grid_export(&a, 3);
        let mut json = serde_json::to_value(&a).unwrap();
        json["expect_corners"] = serde_json::json!(e.corners.len());
        let files = [
            ("msh", super::gmsh::write_msh(&e)),
            ("vtu", super::vtk::write_vtu(&e)),
            ("vtk", super::vtk::write_vtk(&e)),
            (
                "svg",
                super::svg::write_svg(&e, &super::svg::Layers::mesh_only()),
            ),
            ("json", serde_json::to_string_pretty(&json).unwrap()),
        ];
        for (ext, text) in &files {
            assert!(!text.trim().is_empty(), "{ext}");
        }
        if let Some(dir) = std::env::var_os("QUADMESH_WRITE_SAMPLES") {
            let dir = std::path::PathBuf::from(dir);
            std::fs::create_dir_all(&dir).unwrap();
            for (ext, text) in &files {
                std::fs::write(dir.join(format!("sample.{ext}")), text).unwrap();
            }
            // A 20k-quad picture, to look at the SVG styling at scale.
            let big = grid_answer(141, 0);
            let e = grid_export(&big, 141);
            std::fs::write(
                dir.join("sample_big.svg"),
                super::svg::write_svg(&e, &super::svg::Layers::mesh_only()),
            )
            .unwrap();
        }
    }

    #[test]
    fn helpers() {
        assert_eq!(
            super::xml_escape("a<b&'c\"\u{1}>"),
            "a&lt;b&amp;&apos;c&quot;&gt;"
        );
        assert_eq!(
            super::bbox(&[[1.0, 5.0], [f64::NAN, 0.0], [-1.0, 2.0]]),
            Some([-1.0, 2.0, 1.0, 5.0])
        );
        assert_eq!(super::fmt_f64(0.5), "0.5");
        assert_eq!(super::fmt_f64(1e-7), "1e-7");
        assert_eq!(super::fmt_f64(f64::NAN), "nan");
    }
}
