//! Abaqus / CalculiX input deck writer: the mesh part of a deck (no material, section, step or load), so that an
//! analysis deck can `*INCLUDE` it or paste it in.
//!
//! Layout (ids 1-based, the same numbers as the MSH output; numbers at most 20 characters, CalculiX's limit):
//! - `*NODE`: node = vertex index + 1, `id, x, y` (for CAX x is the radius, y the axis); `*NSET, NSET=all,
//!   GENERATE` (all nodes);
//! - `*ELEMENT, TYPE=<CPE4|CPS4|CAX4|CPE8|CPS8|CAX8>, ELSET=all`: element = quad index + 1, corners
//!   counter-clockwise, then (order 2) the mid-side nodes of edges 1-2, 2-3, 3-4, 4-1 (Abaqus 8-node order);
//! - per chain (the MSH physical curves "outer", "hole_k", "feature_k"): `*NSET` of its nodes (with order 2 the
//!   mid-side nodes of its edges too) and `*ELSET` of the elements with an edge on it;
//! - per input corner k: `*NSET, NSET=corner_k` (its node) and `*ELSET, ELSET=corner_k` (the elements at it);
//! - per loop `*SURFACE, NAME=<loop>_surf, TYPE=ELEMENT` (each boundary edge as `element, Sf`, face f joining
//!   the element's nodes f and f+1, so pressure or contact applies directly); per feature two surfaces,
//!   `<feature>_left_surf` and `<feature>_right_surf`: the faces of the elements to the left and right of the
//!   feature's direction (first to last input point). Set names are case-insensitive in both programs;
//! - per named boundary group (`answer.groups`, last): `*NSET` of its edges' nodes (mid-side nodes too),
//!   `*ELSET` of the elements with an edge in it and `*SURFACE, NAME=<group>_surf, TYPE=ELEMENT` of those edges'
//!   faces, numbered as the loops' surfaces.

use super::Export;
use std::collections::HashMap;
use std::fmt::Write;

/// Abaqus allows at most 16 entries on a set data line and CalculiX reads 132 characters of a line: 10 ids of up
/// to 9 digits fit both.
const SET_ENTRIES_PER_LINE: usize = 10;
/// CalculiX reads at most 20 characters of a number (a longer one is cut, not rejected: `8.881784197001252e-16`
/// became 0.888).
const MAX_NUMBER_CHARS: usize = 20;

/// A coordinate in at most `MAX_NUMBER_CHARS` characters: the shortest round-trip form when it fits (almost
/// always), else exponent form with as many digits as fit (at least 13 significant).
fn push_coord(out: &mut String, x: f64) {
    let s = super::fmt_f64(x);
    if s.len() <= MAX_NUMBER_CHARS {
        out.push_str(&s);
        return;
    }
    for p in (0..=16).rev() {
        let t = format!("{x:.p$e}");
        if t.len() <= MAX_NUMBER_CHARS {
            out.push_str(&t);
            return;
        }
    }
    out.push_str(&s);
}

/// A name as an Abaqus label: letters, digits and `_`, starting with a letter.
fn label(name: &str) -> String {
    let mut s: String = name
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .take(70)
        .collect();
    if !s.starts_with(|c: char| c.is_ascii_alphabetic()) {
        s.insert(0, 'S');
    }
    s
}

/// `*NSET` / `*ELSET` data: 1-based ids, sorted, unique, 16 per line.
fn push_ids(out: &mut String, ids: impl IntoIterator<Item = u32>) {
    let mut v: Vec<u32> = ids.into_iter().collect();
    v.sort_unstable();
    v.dedup();
    for line in v.chunks(SET_ENTRIES_PER_LINE) {
        let parts: Vec<String> = line.iter().map(|i| (i + 1).to_string()).collect();
        out.push_str(&parts.join(", "));
        out.push('\n');
    }
}

/// The faces of the quads, by their end vertices (smaller first): (quad, face 0..3).
fn face_map(quads: &[[u32; 4]]) -> HashMap<(u32, u32), Vec<(u32, u8)>> {
    let mut m: HashMap<(u32, u32), Vec<(u32, u8)>> = HashMap::with_capacity(2 * quads.len());
    for (qi, q) in quads.iter().enumerate() {
        for f in 0..4u8 {
            let (u, v) = (q[f as usize], q[(f as usize + 1) % 4]);
            m.entry((u.min(v), u.max(v)))
                .or_default()
                .push((qi as u32, f));
        }
    }
    m
}

/// The edges of a chain (closed chains with their closing edge).
fn chain_edges(vertices: &[u32], closed: bool) -> Vec<(u32, u32)> {
    let mut e: Vec<(u32, u32)> = vertices.windows(2).map(|w| (w[0], w[1])).collect();
    if closed && vertices.len() >= 3 {
        e.push((vertices[vertices.len() - 1], vertices[0]));
    }
    e
}

/// The Abaqus / CalculiX deck text of an export.
pub fn write_inp(e: &Export) -> String {
    let a = e.answer;
    let quads8 = a.quads8();
    let order = if quads8.is_some() { 2 } else { 1 };
    let mut out = String::with_capacity(48 * a.vertices.len() + 64 * a.quads.len() + 4096);
    let name: String = a
        .name
        .as_deref()
        .unwrap_or("-")
        .chars()
        .map(|c| {
            if c.is_ascii_graphic() || c == ' ' {
                c
            } else {
                '_'
            }
        })
        .take(200)
        .collect();
    let _ = writeln!(
        out,
        "** quadmesh mesh deck: name={name} algorithm={} order={order}\n** nodes, elements, sets and surfaces only: *INCLUDE it in an analysis deck",
        a.diagnostics.algorithm
    );
    out.push_str("*NODE\n");
    for (i, p) in a.vertices.iter().enumerate() {
        let _ = write!(out, "{}, ", i + 1);
        push_coord(&mut out, p[0]);
        out.push_str(", ");
        push_coord(&mut out, p[1]);
        out.push('\n');
    }
    if !a.quads.is_empty() {
        let _ = writeln!(
            out,
            "*ELEMENT, TYPE={}, ELSET=all",
            e.element.abaqus_type(order)
        );
        for (qi, q) in a.quads.iter().enumerate() {
            let nodes: Vec<u32> = match &quads8 {
                Some(q8) => q8[qi].to_vec(),
                None => q.to_vec(),
            };
            let ids: Vec<String> = nodes.iter().map(|v| (v + 1).to_string()).collect();
            let _ = writeln!(out, "{}, {}", qi + 1, ids.join(", "));
        }
    }
    // the node set as its own keyword: readers such as meshio do not take NSET= of *NODE
    let _ = writeln!(out, "*NSET, NSET=all, GENERATE\n1, {}, 1", a.vertices.len());
    write_sets_and_surfaces(&mut out, e);
    out
}

/// The chains' and corners' sets, the loops' and features' surfaces.
fn write_sets_and_surfaces(out: &mut String, e: &Export) {
    let a = e.answer;
    let faces = face_map(&a.quads);
    let none = Vec::new();
    let at = |u: u32, v: u32| faces.get(&(u.min(v), u.max(v))).unwrap_or(&none);
    for c in &e.chains {
        let name = label(&c.name);
        let edges = chain_edges(&c.vertices, c.closed);
        let mut nodes: Vec<u32> = c.vertices.clone();
        // (element, face, element on the left of the chain's direction)
        let mut sides: Vec<(u32, u8, bool)> = Vec::new();
        for &(u, v) in &edges {
            for &(qi, f) in at(u, v) {
                sides.push((qi, f, a.quads[qi as usize][f as usize] == u));
                if let Some(m) = a.mid_nodes.get(qi as usize) {
                    nodes.push(m[f as usize]);
                }
            }
        }
        let _ = writeln!(out, "*NSET, NSET={name}");
        push_ids(out, nodes);
        let _ = writeln!(out, "*ELSET, ELSET={name}");
        push_ids(out, sides.iter().map(|s| s.0));
        let surfaces: Vec<(String, Option<bool>)> = if c.closed {
            vec![(format!("{name}_surf"), None)]
        } else {
            vec![
                (format!("{name}_left_surf"), Some(true)),
                (format!("{name}_right_surf"), Some(false)),
            ]
        };
        for (sname, left) in surfaces {
            let mut lines: Vec<(u32, u8)> = sides
                .iter()
                .filter(|s| left.is_none_or(|l| s.2 == l))
                .map(|s| (s.0, s.1))
                .collect();
            lines.sort_unstable();
            lines.dedup();
            if lines.is_empty() {
                continue;
            }
            let _ = writeln!(out, "*SURFACE, NAME={sname}, TYPE=ELEMENT");
            for (qi, f) in lines {
                let _ = writeln!(out, "{}, S{}", qi + 1, f + 1);
            }
        }
    }
    let mut at_vertex: HashMap<u32, Vec<u32>> = HashMap::new();
    for &c in &e.corners {
        at_vertex.entry(c).or_default();
    }
    for (qi, q) in a.quads.iter().enumerate() {
        for v in q {
            if let Some(l) = at_vertex.get_mut(v) {
                l.push(qi as u32);
            }
        }
    }
    for (k, &c) in e.corners.iter().enumerate() {
        let _ = writeln!(out, "*NSET, NSET=corner_{}", k + 1);
        push_ids(out, [c]);
        let _ = writeln!(out, "*ELSET, ELSET=corner_{}", k + 1);
        push_ids(out, at_vertex.get(&c).cloned().unwrap_or_default());
    }
    write_groups(out, e, &faces);
}

/// The named boundary groups (`answer.groups`): node set (the group's `vertices`, mid-side nodes included),
/// element set and element-face surface `<name>_surf`, faces numbered as the loops' surfaces are. A group without
/// edges (none the request can make) writes no surface: an empty `*SURFACE` is an error in CalculiX.
fn write_groups(out: &mut String, e: &Export, faces: &HashMap<(u32, u32), Vec<(u32, u8)>>) {
    for g in &e.answer.groups {
        let name = label(&g.name);
        let mut sides: Vec<(u32, u8)> = g
            .edges
            .iter()
            .filter_map(|&[u, v]| faces.get(&(u.min(v), u.max(v))))
            .flatten()
            .copied()
            .collect();
        sides.sort_unstable();
        sides.dedup();
        let _ = writeln!(out, "*NSET, NSET={name}");
        push_ids(out, g.vertices.iter().copied());
        let _ = writeln!(out, "*ELSET, ELSET={name}");
        push_ids(out, sides.iter().map(|s| s.0));
        if !sides.is_empty() {
            let _ = writeln!(out, "*SURFACE, NAME={name}_surf, TYPE=ELEMENT");
            for (qi, f) in sides {
                let _ = writeln!(out, "{}, S{}", qi + 1, f + 1);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::testutil::*;

    /// The data lines after the keyword line `key` (up to the next keyword).
    fn block<'s>(t: &'s str, key: &str) -> Vec<&'s str> {
        let mut lines = t.lines().skip_while(|l| *l != key);
        assert!(lines.next().is_some(), "{key} missing");
        lines.take_while(|l| !l.starts_with('*')).collect()
    }

    #[test]
    fn tiny_deck() {
        let a = tiny_answer();
        let e = tiny_export(&a);
        let t = write_inp(&e);
        assert!(
            t.starts_with("** quadmesh mesh deck: name=a<b&c \"x\" algorithm=tri-split order=1\n")
        );
        let nodes = block(&t, "*NODE");
        assert_eq!(nodes.len(), 6);
        assert_eq!(nodes[4], "5, 1, 1");
        assert_eq!(block(&t, "*NSET, NSET=all, GENERATE"), ["1, 6, 1"]);
        assert_eq!(
            block(&t, "*ELEMENT, TYPE=CPE4, ELSET=all"),
            ["1, 1, 2, 5, 4", "2, 2, 3, 6, 5"]
        );
        assert_eq!(block(&t, "*NSET, NSET=outer"), ["1, 2, 3, 4, 5, 6"]);
        assert_eq!(block(&t, "*ELSET, ELSET=outer"), ["1, 2"]);
        // Outer loop 0-1-2-5-4-3: element 1 faces S1 (0-1), S3 (4-3), S4 (3-0); element 2 S1, S2, S3.
        assert_eq!(
            block(&t, "*SURFACE, NAME=outer_surf, TYPE=ELEMENT"),
            ["1, S1", "1, S3", "1, S4", "2, S1", "2, S2", "2, S3"]
        );
        // Feature 1 -> 4 (upwards): element 2 has 4 -> 1 (its face S4) so lies to the right; element 1 has 1 -> 4.
        assert_eq!(block(&t, "*NSET, NSET=feature_1"), ["2, 5"]);
        assert_eq!(
            block(&t, "*SURFACE, NAME=feature_1_left_surf, TYPE=ELEMENT"),
            ["1, S2"]
        );
        assert_eq!(
            block(&t, "*SURFACE, NAME=feature_1_right_surf, TYPE=ELEMENT"),
            ["2, S4"]
        );
        assert_eq!(block(&t, "*NSET, NSET=corner_1"), ["1"]);
        assert_eq!(block(&t, "*ELSET, ELSET=corner_1"), ["1"]);
    }

    #[test]
    fn order_two_and_element_types() {
        let mut a = tiny_answer();
        // mid-side nodes 6.. appended: edges 0-1, 1-4, 4-3, 3-0 | 1-2, 2-5, 5-4, 4-1
        a.vertices
            .extend([[0.5, 0.0], [1.0, 0.5], [0.5, 1.0], [0.0, 0.5]]);
        a.vertices.extend([[1.5, 0.0], [2.0, 0.5], [1.5, 1.0]]);
        a.mid_nodes = vec![[6, 7, 8, 9], [10, 11, 12, 7]];
        let mut e = tiny_export(&a);
        e.element = crate::request::Element::Axisymmetric;
        let t = write_inp(&e);
        assert_eq!(
            block(&t, "*ELEMENT, TYPE=CAX8, ELSET=all"),
            ["1, 1, 2, 5, 4, 7, 8, 9, 10", "2, 2, 3, 6, 5, 11, 12, 13, 8"]
        );
        assert_eq!(block(&t, "*NSET, NSET=feature_1"), ["2, 5, 8"]);
        assert_eq!(
            block(&t, "*NSET, NSET=outer"),
            ["1, 2, 3, 4, 5, 6, 7, 9, 10, 11", "12, 13"]
        );
        let big = grid_answer(20, 0);
        let t = write_inp(&grid_export(&big, 20));
        let outer = block(&t, "*NSET, NSET=outer");
        assert_eq!(outer.len(), 8);
        assert!(outer.iter().all(|l| l.split(", ").count() <= 10));
    }

    #[test]
    fn groups_are_sets_and_surfaces() {
        let mut a = tiny_answer();
        // outer loop 0-1-2-5-4-3: the bottom edges 0-1 (element 1, S1) and 1-2 (element 2, S1), the top 5-4 (2, S3)
        a.groups = vec![
            bottom_group(),
            crate::request::GroupAnswer {
                name: "Top_right".into(),
                loops: vec![0],
                edges: vec![[5, 4]],
                vertices: vec![4, 5],
            },
        ];
        let t = write_inp(&tiny_export(&a));
        assert_eq!(block(&t, "*NSET, NSET=bottom"), ["1, 2, 3"]);
        assert_eq!(block(&t, "*ELSET, ELSET=bottom"), ["1, 2"]);
        assert_eq!(
            block(&t, "*SURFACE, NAME=bottom_surf, TYPE=ELEMENT"),
            ["1, S1", "2, S1"]
        );
        assert_eq!(block(&t, "*NSET, NSET=Top_right"), ["5, 6"]);
        assert_eq!(block(&t, "*ELSET, ELSET=Top_right"), ["2"]);
        assert_eq!(
            block(&t, "*SURFACE, NAME=Top_right_surf, TYPE=ELEMENT"),
            ["2, S3"]
        );
    }

    #[test]
    fn coordinates_fit_calculix_fields() {
        for x in [
            8.881784197001252e-16,
            -8.881784197001252e-16,
            0.1,
            -1.2345678901234567e-300,
            5.0694946993531165,
        ] {
            let mut s = String::new();
            push_coord(&mut s, x);
            assert!(s.len() <= MAX_NUMBER_CHARS, "{s}");
            let y: f64 = s.parse().unwrap();
            assert!((y - x).abs() <= 1e-12 * x.abs(), "{s}");
        }
        let mut s = String::new();
        push_coord(&mut s, 5.0694946993531165);
        assert_eq!(s, "5.0694946993531165");
    }

    #[test]
    fn labels() {
        assert_eq!(label("hole_1"), "hole_1");
        assert_eq!(label("1 odd,name"), "S1_odd_name");
    }
}
