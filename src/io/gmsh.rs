//! Gmsh MSH 4.1 ASCII writer.
//!
//! Layout (all tags 1-based):
//! - physical groups: dim 2 tag 1 "surface"; dim 1 tag j = chain j ("outer", "hole_1", "feature_1", ...), then
//!   tag C + g per named boundary group g (C chains; `answer.groups`, named as in the request); dim 0 tag i =
//!   corner i ("corner_1", ...);
//! - entities: point i per corner, curve j per chain and per group (a group's curve repeats its loop's edges as
//!   line elements of its own: an element belongs to one entity, and a group is part of a loop), surface 1
//!   bounded by the loops' curves; each carries the physical tag of the same number;
//! - nodes: every vertex, in the surface entity, node tag = vertex index + 1, z = 0;
//! - elements: the quads first (type 3, element tag = quad index + 1), then per chain its edges (type 1, closed
//!   chains with their closing edge), then per group its edges, then per corner a 1-node point (type 15). Order 2: 8-node quads (type 16)
//!   and 3-node lines (type 8), mid-side nodes after the corners (every edge of a chain is a quad edge). Quads come first so that readers
//!   which map `$ElementData` onto the element blocks positionally (meshio) give the scaled Jacobian to the quads;
//! - `$ElementData` "scaled_jacobian" (time 0): each quad's own value, and for each line / point element the
//!   minimum over its adjacent quads, because meshio refuses element data that does not cover every element; one `$NodeData` "displacement" per step k = 1..K
//!   (time k, time-step index k - 1, components dx dy 0): gmsh merges them into one view with K time steps.

use super::{bbox, displacement, push_f64, Export};
use crate::request::{MeshAnswer, Pt};
use std::collections::HashMap;
use std::fmt::Write;

/// A name as a MSH quoted string: no quotes or line breaks inside.
fn quoted(name: &str) -> String {
    let clean: String = name
        .chars()
        .map(|c| if c == '"' || c.is_control() { '_' } else { c })
        .collect();
    format!("\"{clean}\"")
}

fn push_bbox(out: &mut String, b: Option<[f64; 4]>) {
    let b = b.unwrap_or([0.0; 4]);
    for (i, v) in [b[0], b[1], 0.0, b[2], b[3], 0.0].into_iter().enumerate() {
        if i > 0 {
            out.push(' ');
        }
        push_f64(out, v);
    }
}

/// The edges of a chain as vertex pairs (closed chains with the closing edge).
fn chain_edges(vertices: &[u32], closed: bool) -> Vec<[u32; 2]> {
    let n = vertices.len();
    let mut e: Vec<[u32; 2]> = vertices.windows(2).map(|w| [w[0], w[1]]).collect();
    if closed && n >= 3 {
        e.push([vertices[n - 1], vertices[0]]);
    }
    e
}

/// The MSH 4.1 ASCII text of an export.
pub fn write_msh(e: &Export) -> String {
    let a = e.answer;
    let nv = a.vertices.len();
    let mut out = String::with_capacity(64 * nv + 64 * a.quads.len() + 1024);

    out.push_str("$MeshFormat\n4.1 0 8\n$EndMeshFormat\n");
    write_physical_names(&mut out, e);
    write_entities(&mut out, e);
    write_nodes(&mut out, a);
    let elements = write_elements(&mut out, e);
    if !a.quads.is_empty() && e.scaled_jacobian.len() == a.quads.len() {
        write_scaled_jacobian(&mut out, e, &elements);
    }
    write_displacements(&mut out, a);
    out
}

/// Physical names: the corners, the chains, the surface.
fn write_physical_names(out: &mut String, e: &Export) {
    let groups = &e.answer.groups;
    let _ = writeln!(
        out,
        "$PhysicalNames\n{}",
        1 + e.chains.len() + groups.len() + e.corners.len()
    );
    for (i, _) in e.corners.iter().enumerate() {
        let _ = writeln!(out, "0 {} {}", i + 1, quoted(&format!("corner_{}", i + 1)));
    }
    for (j, c) in e.chains.iter().enumerate() {
        let _ = writeln!(out, "1 {} {}", j + 1, quoted(&c.name));
    }
    for (g, group) in groups.iter().enumerate() {
        let _ = writeln!(out, "1 {} {}", e.chains.len() + g + 1, quoted(&group.name));
    }
    let _ = writeln!(out, "2 1 {}", quoted("surface"));
    out.push_str("$EndPhysicalNames\n");
}

/// Entities: a point per corner, a curve per chain, the surface bounded by the closed chains.
fn write_entities(out: &mut String, e: &Export) {
    let a = e.answer;
    let vert = |v: u32| -> Option<&Pt> { a.vertices.get(v as usize) };
    let groups = &a.groups;
    let _ = writeln!(
        out,
        "$Entities\n{} {} 1 0",
        e.corners.len(),
        e.chains.len() + groups.len()
    );
    for (i, &v) in e.corners.iter().enumerate() {
        let p = vert(v).copied().unwrap_or([0.0, 0.0]);
        let _ = write!(out, "{} ", i + 1);
        push_f64(out, p[0]);
        out.push(' ');
        push_f64(out, p[1]);
        let _ = writeln!(out, " 0 1 {}", i + 1);
    }
    for (j, c) in e.chains.iter().enumerate() {
        let b = bbox(c.vertices.iter().filter_map(|&v| vert(v))).or_else(|| bbox(&c.input));
        let _ = write!(out, "{} ", j + 1);
        push_bbox(out, b);
        let _ = writeln!(out, " 1 {} 0", j + 1);
    }
    for (g, group) in groups.iter().enumerate() {
        let tag = e.chains.len() + g + 1;
        let _ = write!(out, "{tag} ");
        push_bbox(out, bbox(group.vertices.iter().filter_map(|&v| vert(v))));
        let _ = writeln!(out, " 1 {tag} 0");
    }
    out.push_str("1 ");
    push_bbox(out, bbox(&a.vertices));
    let loops: Vec<usize> = (0..e.chains.len())
        .filter(|&j| e.chains[j].closed)
        .collect();
    let _ = write!(out, " 1 1 {}", loops.len());
    for j in loops {
        let _ = write!(out, " {}", j + 1);
    }
    out.push_str("\n$EndEntities\n");
}

/// Nodes: one block, the surface.
fn write_nodes(out: &mut String, a: &MeshAnswer) {
    let nv = a.vertices.len();
    if nv == 0 {
        out.push_str("$Nodes\n0 0 0 0\n$EndNodes\n");
    } else {
        let _ = writeln!(out, "$Nodes\n1 {nv} 1 {nv}\n2 1 0 {nv}");
        for i in 1..=nv {
            let _ = writeln!(out, "{i}");
        }
        for p in &a.vertices {
            push_f64(out, p[0]);
            out.push(' ');
            push_f64(out, p[1]);
            out.push_str(" 0\n");
        }
        out.push_str("$EndNodes\n");
    }
}

/// What the element data refers to: the chains' edges and the number of elements.
struct Elements {
    edges: Vec<Vec<[u32; 2]>>,
    count: usize,
}

/// Elements: the quads, then the chains' edges, then the corner points.
fn write_elements(out: &mut String, e: &Export) -> Elements {
    let a = e.answer;
    // the chains' curves, then the named groups' (their edges again, on curves of their own)
    let edges: Vec<Vec<[u32; 2]>> = e
        .chains
        .iter()
        .map(|c| chain_edges(&c.vertices, c.closed))
        .chain(a.groups.iter().map(|g| g.edges.clone()))
        .collect();
    let mut blocks = 0usize;
    let mut count = 0usize;
    if !a.quads.is_empty() {
        blocks += 1;
        count += a.quads.len();
    }
    for ed in &edges {
        if !ed.is_empty() {
            blocks += 1;
            count += ed.len();
        }
    }
    blocks += e.corners.len();
    count += e.corners.len();
    let _ = writeln!(out, "$Elements\n{blocks} {count} {} {count}", count.min(1));
    let mut tag = 0usize;
    // order 2: 8-node quads (type 16) and 3-node lines (type 8), the mid-side node after the corners
    let quads8 = a.quads8();
    let mids = super::edge_mids(a);
    if !a.quads.is_empty() {
        let kind = if quads8.is_some() { 16 } else { 3 };
        let _ = writeln!(out, "2 1 {kind} {}", a.quads.len());
        for (qi, q) in a.quads.iter().enumerate() {
            tag += 1;
            let nodes = match &quads8 {
                Some(q8) => &q8[qi][..],
                None => &q[..],
            };
            let _ = write!(out, "{tag}");
            for v in nodes {
                let _ = write!(out, " {}", v + 1);
            }
            out.push('\n');
        }
    }
    for (j, ed) in edges.iter().enumerate() {
        if ed.is_empty() {
            continue;
        }
        let kind = if quads8.is_some() { 8 } else { 1 };
        let _ = writeln!(out, "1 {} {kind} {}", j + 1, ed.len());
        for [u, v] in ed {
            tag += 1;
            match mids.get(&((*u).min(*v), (*u).max(*v))) {
                Some(m) if quads8.is_some() => {
                    let _ = writeln!(out, "{tag} {} {} {}", u + 1, v + 1, m + 1);
                }
                _ => {
                    let _ = writeln!(out, "{tag} {} {}", u + 1, v + 1);
                }
            }
        }
    }
    for (i, &v) in e.corners.iter().enumerate() {
        tag += 1;
        let _ = writeln!(out, "0 {} 15 1\n{tag} {}", i + 1, v + 1);
    }
    out.push_str("$EndElements\n");
    Elements { edges, count }
}

/// Scaled Jacobian: the quads' own, then for every line and point element the minimum over its adjacent
/// quads (meshio refuses an $ElementData that does not cover every element).
fn write_scaled_jacobian(out: &mut String, e: &Export, elements: &Elements) {
    let a = e.answer;
    let nv = a.vertices.len();
    let (edges, count) = (&elements.edges, elements.count);
    let mut at_vertex = vec![f64::INFINITY; nv];
    let mut at_edge: HashMap<(u32, u32), f64> = HashMap::new();
    for (q, &s) in a.quads.iter().zip(&e.scaled_jacobian) {
        for i in 0..4 {
            let (u, v) = (q[i], q[(i + 1) % 4]);
            if let Some(m) = at_vertex.get_mut(u as usize) {
                *m = m.min(s);
            }
            let m = at_edge.entry((u.min(v), u.max(v))).or_insert(f64::INFINITY);
            *m = m.min(s);
        }
    }
    let vertex_value = |v: u32| match at_vertex.get(v as usize) {
        Some(&m) if m.is_finite() => m,
        _ => f64::NAN,
    };
    let _ = writeln!(
        out,
        "$ElementData\n1\n{}\n1\n0\n3\n0\n1\n{count}",
        quoted("scaled_jacobian")
    );
    let mut tag = 0usize;
    let mut push = |out: &mut String, s: f64| {
        tag += 1;
        let _ = write!(out, "{tag} ");
        push_f64(out, s);
        out.push('\n');
    };
    for &s in &e.scaled_jacobian {
        push(out, s);
    }
    for ed in edges {
        for &[u, v] in ed {
            let s = match at_edge.get(&(u.min(v), u.max(v))) {
                Some(&m) if m.is_finite() => m,
                _ => vertex_value(u).min(vertex_value(v)),
            };
            push(out, s);
        }
    }
    for &v in &e.corners {
        push(out, vertex_value(v));
    }
    out.push_str("$EndElementData\n");
}

/// Displacements, one time step per request step.
fn write_displacements(out: &mut String, a: &MeshAnswer) {
    let nv = a.vertices.len();
    if nv > 0 {
        for k in 1..=a.steps.len() {
            let _ = writeln!(
                out,
                "$NodeData\n1\n{}\n1\n{k}\n3\n{}\n3\n{nv}",
                quoted("displacement"),
                k - 1
            );
            for i in 0..nv {
                let d = displacement(a, k - 1, i);
                let _ = write!(out, "{} ", i + 1);
                push_f64(out, d[0]);
                out.push(' ');
                push_f64(out, d[1]);
                out.push_str(" 0\n");
            }
            out.push_str("$EndNodeData\n");
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::testutil::*;

    /// The lines between `$name` and `$Endname`, for every occurrence.
    fn sections<'s>(text: &'s str, name: &str) -> Vec<Vec<&'s str>> {
        let (open, close) = (format!("${name}"), format!("$End{name}"));
        let mut res = Vec::new();
        let mut cur: Option<Vec<&str>> = None;
        for l in text.lines() {
            if l == open {
                assert!(cur.is_none(), "nested {open}");
                cur = Some(Vec::new());
            } else if l == close {
                res.push(cur.take().expect("unopened section"));
            } else if let Some(c) = cur.as_mut() {
                c.push(l);
            }
        }
        assert!(cur.is_none(), "unclosed {open}");
        res
    }

    #[test]
    fn tiny_structure() {
        let a = tiny_answer();
        let e = tiny_export(&a);
        let t = write_msh(&e);
        assert!(t.starts_with("$MeshFormat\n4.1 0 8\n$EndMeshFormat\n"));
        for s in [
            "MeshFormat",
            "PhysicalNames",
            "Entities",
            "Nodes",
            "Elements",
            "ElementData",
            "NodeData",
        ] {
            assert_eq!(sections(&t, s).len(), 1, "{s}");
        }
        let names = &sections(&t, "PhysicalNames")[0];
        assert_eq!(
            names,
            &vec![
                "4",
                "0 1 \"corner_1\"",
                "1 1 \"outer\"",
                "1 2 \"feature_1\"",
                "2 1 \"surface\""
            ]
        );
        let ent = &sections(&t, "Entities")[0];
        assert_eq!(ent[0], "1 2 1 0");
        assert_eq!(ent[1], "1 0 0 0 1 1");
        assert_eq!(ent[2], "1 0 0 0 2 1 0 1 1 0");
        assert_eq!(ent[3], "2 1 0 0 1 1 0 1 2 0");
        assert_eq!(ent[4], "1 0 0 0 2 1 0 1 1 1 1");

        let nodes = &sections(&t, "Nodes")[0];
        assert_eq!(nodes[0], "1 6 1 6");
        assert_eq!(nodes[1], "2 1 0 6");
        for i in 0..6 {
            assert_eq!(nodes[2 + i], (i + 1).to_string());
            let xyz: Vec<f64> = nodes[8 + i]
                .split(' ')
                .map(|s| s.parse().unwrap())
                .collect();
            assert_eq!(xyz, vec![a.vertices[i][0], a.vertices[i][1], 0.0]);
        }

        let el = &sections(&t, "Elements")[0];
        // 2 quads + 6 outer edges + 1 feature edge + 1 point.
        assert_eq!(el[0], "4 10 1 10");
        assert_eq!(el[1], "2 1 3 2");
        assert_eq!(el[2], "1 1 2 5 4");
        assert_eq!(el[3], "2 2 3 6 5");
        assert_eq!(el[4], "1 1 1 6");
        assert_eq!(
            el[5..11],
            ["3 1 2", "4 2 3", "5 3 6", "6 6 5", "7 5 4", "8 4 1"]
        );
        assert_eq!(el[11..13], ["1 2 1 1", "9 2 5"]);
        assert_eq!(el[13..15], ["0 1 15 1", "10 1"]);
        assert_eq!(el.len(), 15);

        let ed = &sections(&t, "ElementData")[0];
        assert_eq!(
            ed[..9],
            [
                "1",
                "\"scaled_jacobian\"",
                "1",
                "0",
                "3",
                "0",
                "1",
                "10",
                "1 1"
            ]
        );
        let sj = |i: usize| -> (&str, f64) {
            let (tag, v) = ed[8 + i].split_once(' ').unwrap();
            (tag, v.parse::<f64>().unwrap())
        };
        let third = 0.1 + 0.2;
        assert_eq!(sj(1), ("2", third));
        // Outer edges: 0-1 (quad 0), 1-2 (quad 1), 2-5, 5-4 (quad 1), 4-3, 3-0 (quad 0); feature 1-4 (both); corner 0.
        let want = [1.0, third, third, third, 1.0, 1.0, third, 1.0];
        for (i, w) in want.into_iter().enumerate() {
            assert_eq!(sj(2 + i), (format!("{}", 3 + i).as_str(), w));
        }
        assert_eq!(ed.len(), 8 + 10);

        let nd = &sections(&t, "NodeData")[0];
        assert_eq!(
            nd[..8],
            ["1", "\"displacement\"", "1", "1", "3", "0", "3", "6"]
        );
        assert_eq!(nd.len(), 8 + 6);
        for i in 0..6 {
            let f: Vec<&str> = nd[8 + i].split(' ').collect();
            assert_eq!(f[0], (i + 1).to_string());
            let d = [f[1].parse::<f64>().unwrap(), f[2].parse::<f64>().unwrap()];
            assert_eq!(
                d,
                [
                    a.steps[0][i][0] - a.vertices[i][0],
                    a.steps[0][i][1] - a.vertices[i][1]
                ]
            );
            assert_eq!(f[3], "0");
        }
    }

    #[test]
    fn groups_are_physical_curves_of_their_own() {
        let mut a = tiny_answer();
        a.groups = vec![bottom_group()];
        let t = write_msh(&tiny_export(&a));
        let names = &sections(&t, "PhysicalNames")[0];
        assert_eq!(names[0], "5");
        assert_eq!(names[4], "1 3 \"bottom\"");
        let ent = &sections(&t, "Entities")[0];
        assert_eq!(ent[0], "1 3 1 0");
        assert_eq!(ent[4], "3 0 0 0 2 0 0 1 3 0");
        // the surface is bounded by the outer loop only
        assert_eq!(ent[5], "1 0 0 0 2 1 0 1 1 1 1");
        let el = &sections(&t, "Elements")[0];
        // 2 quads + 6 outer + 1 feature + 2 group edges + 1 point
        assert_eq!(el[0], "5 12 1 12");
        assert_eq!(el[13..16], ["1 3 1 2", "10 1 2", "11 2 3"]);
        assert_eq!(el[16..18], ["0 1 15 1", "12 1"]);
        // the group's lines have scaled Jacobians too (meshio needs every element covered)
        let ed = &sections(&t, "ElementData")[0];
        assert_eq!(ed[7], "12");
        assert_eq!(ed.len(), 8 + 12);
    }

    #[test]
    fn floats_round_trip() {
        for x in [
            0.1,
            -0.0,
            1e-300,
            123456.789e200,
            5e-324,
            f64::MAX,
            1.0 / 3.0,
            1e-5,
            9.99e15,
            1e16,
        ] {
            let s = crate::io::fmt_f64(x);
            assert_eq!(s.parse::<f64>().unwrap().to_bits(), x.to_bits(), "{s}");
            assert!(s.len() <= 24, "{s}");
        }
    }

    #[test]
    fn names_are_quoted_safely() {
        let a = tiny_answer();
        let mut e = tiny_export(&a);
        e.chains[1].name = "odd \"name\"\n".into();
        let t = write_msh(&e);
        assert!(t.contains("1 2 \"odd _name__\"\n"));
    }

    #[test]
    fn steps_become_time_steps() {
        let a = grid_answer(3, 2);
        let e = grid_export(&a, 3);
        let t = write_msh(&e);
        let nd = sections(&t, "NodeData");
        assert_eq!(nd.len(), 2);
        assert_eq!(
            nd[1][..8],
            ["1", "\"displacement\"", "1", "2", "3", "1", "3", "16"]
        );
        let el = &sections(&t, "Elements")[0];
        // 9 quads, 12 outer edges, 3 feature edges, 4 corners.
        assert_eq!(el[0], "7 28 1 28");
    }
}
