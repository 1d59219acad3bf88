//! VTK writers: XML UnstructuredGrid (.vtu) and legacy ASCII (.vtk), quads only (VTK_QUAD = 9, or
//! VTK_QUADRATIC_QUAD = 23 for order 2), z = 0.
//!
//! Data: CellData "scaled_jacobian"; PointData "displacement_step_k" (dx, dy, 0) for each step k = 1..K, and per
//! named boundary group a PointData mask "group_<name>" (1 on the group's nodes, 0 elsewhere: VTK has no named
//! node sets; ParaView's threshold filter or meshio's point_data select them).
//!
//! Metadata strings ("name", "algorithm", "fallback_reason"):
//! - .vtu: FieldData arrays of type UInt8 holding the UTF-8 bytes followed by one 0 byte (so an absent or empty
//!   value is the single tuple 0). VTK itself would write type="String", but meshio (5.3) refuses the whole
//!   file on a String DataArray ("Illegal data type"), while UInt8 reads everywhere; decode with
//!   `bytes(a[:-1]).decode()`.
//! - .vtk: legacy files have no string array meshio reads (and meshio files a dataset FIELD away where it is not
//!   returned), so there is no FIELD; name and algorithm are in the title line (line 2) instead.

use super::{displacement, push_f64, Export};
use std::fmt::Write;

const VTK_QUAD: u8 = 9;
/// Order 2: 8-node quad, corners then the mids of edges 0-1, 1-2, 2-3, 3-0.
const VTK_QUADRATIC_QUAD: u8 = 23;

/// The cells' node lists and VTK type (order 1 or 2).
fn cells(e: &Export) -> (Vec<Vec<u32>>, u8) {
    let a = e.answer;
    match a.quads8() {
        Some(q8) => (q8.iter().map(|q| q.to_vec()).collect(), VTK_QUADRATIC_QUAD),
        None => (a.quads.iter().map(|q| q.to_vec()).collect(), VTK_QUAD),
    }
}

/// Per group, its name and a 0/1 mask over the vertices.
fn group_masks(e: &Export) -> Vec<(String, Vec<u8>)> {
    let nv = e.answer.vertices.len();
    e.answer
        .groups
        .iter()
        .map(|g| {
            let mut m = vec![0u8; nv];
            for &v in &g.vertices {
                if let Some(x) = m.get_mut(v as usize) {
                    *x = 1;
                }
            }
            (format!("group_{}", g.name), m)
        })
        .collect()
}

fn join(ids: &[u32]) -> String {
    ids.iter()
        .map(|i| i.to_string())
        .collect::<Vec<_>>()
        .join(" ")
}

fn push_point(out: &mut String, p: [f64; 2]) {
    push_f64(out, p[0]);
    out.push(' ');
    push_f64(out, p[1]);
    out.push_str(" 0");
}

/// The metadata strings written with the mesh: name, algorithm, fallback reason ("" when absent).
fn metadata(e: &Export) -> [(&'static str, String); 3] {
    let a = e.answer;
    [
        ("name", a.name.clone().unwrap_or_default()),
        ("algorithm", a.diagnostics.algorithm.to_string()),
        (
            "fallback_reason",
            a.diagnostics.fallback_reason.clone().unwrap_or_default(),
        ),
    ]
}

/// The VTK XML UnstructuredGrid (.vtu) text of an export, ASCII data arrays.
pub fn write_vtu(e: &Export) -> String {
    let a = e.answer;
    let (nv, nq) = (a.vertices.len(), a.quads.len());
    let mut out = String::with_capacity(64 * nv * (1 + a.steps.len()) + 64 * nq + 2048);
    out.push_str("<?xml version=\"1.0\"?>\n");
    out.push_str(
        "<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n",
    );
    out.push_str("  <UnstructuredGrid>\n    <FieldData>\n");
    for (key, value) in metadata(e) {
        let bytes = value.as_bytes();
        let _ = write!(
            out,
            "      <DataArray type=\"UInt8\" Name=\"{key}\" NumberOfTuples=\"{}\" format=\"ascii\">\n        ",
            bytes.len() + 1
        );
        for b in bytes {
            let _ = write!(out, "{b} ");
        }
        out.push_str("0\n      </DataArray>\n");
    }
    out.push_str("    </FieldData>\n");
    let _ = writeln!(
        out,
        "    <Piece NumberOfPoints=\"{nv}\" NumberOfCells=\"{nq}\">"
    );

    // Point data.
    if a.steps.is_empty() {
        out.push_str("      <PointData>\n");
    } else {
        out.push_str("      <PointData Vectors=\"displacement_step_1\">\n");
    }
    for k in 1..=a.steps.len() {
        let _ = writeln!(
            out,
            "        <DataArray type=\"Float64\" Name=\"displacement_step_{k}\" NumberOfComponents=\"3\" format=\"ascii\">"
        );
        for i in 0..nv {
            out.push_str("          ");
            push_point(&mut out, displacement(a, k - 1, i));
            out.push('\n');
        }
        out.push_str("        </DataArray>\n");
    }
    for (name, mask) in group_masks(e) {
        let _ = write!(
            out,
            "        <DataArray type=\"UInt8\" Name=\"{name}\" format=\"ascii\">\n          "
        );
        for m in mask {
            let _ = write!(out, "{m} ");
        }
        out.push_str("\n        </DataArray>\n");
    }
    out.push_str("      </PointData>\n");

    // Cell data (only when it covers every quad: readers expect NumberOfCells values).
    if nq > 0 && e.scaled_jacobian.len() == nq {
        out.push_str("      <CellData Scalars=\"scaled_jacobian\">\n");
        out.push_str(
            "        <DataArray type=\"Float64\" Name=\"scaled_jacobian\" format=\"ascii\">\n",
        );
        for &s in &e.scaled_jacobian {
            out.push_str("          ");
            push_f64(&mut out, s);
            out.push('\n');
        }
        out.push_str("        </DataArray>\n      </CellData>\n");
    } else {
        out.push_str("      <CellData>\n      </CellData>\n");
    }

    out.push_str("      <Points>\n        <DataArray type=\"Float64\" Name=\"Points\" NumberOfComponents=\"3\" format=\"ascii\">\n");
    for p in &a.vertices {
        out.push_str("          ");
        push_point(&mut out, *p);
        out.push('\n');
    }
    out.push_str("        </DataArray>\n      </Points>\n");

    out.push_str("      <Cells>\n        <DataArray type=\"Int64\" Name=\"connectivity\" format=\"ascii\">\n");
    let (cells, kind) = cells(e);
    for c in &cells {
        let _ = writeln!(out, "          {}", join(c));
    }
    out.push_str("        </DataArray>\n        <DataArray type=\"Int64\" Name=\"offsets\" format=\"ascii\">\n");
    let per = cells.first().map_or(4, Vec::len);
    for c in 0..nq {
        let _ = writeln!(out, "          {}", per * (c + 1));
    }
    out.push_str("        </DataArray>\n        <DataArray type=\"UInt8\" Name=\"types\" format=\"ascii\">\n");
    for _ in 0..nq {
        let _ = writeln!(out, "          {kind}");
    }
    out.push_str("        </DataArray>\n      </Cells>\n");
    out.push_str("    </Piece>\n  </UnstructuredGrid>\n</VTKFile>\n");
    out
}

/// The legacy title line: printable ASCII, at most 255 bytes.
fn title(e: &Export) -> String {
    let [(_, name), (_, algorithm), _] = metadata(e);
    let raw = format!(
        "quadmesh name={} algorithm={}",
        if name.is_empty() { "-" } else { &name },
        algorithm
    );
    let mut t: String = raw
        .chars()
        .map(|c| {
            if c.is_ascii_graphic() || c == ' ' {
                c
            } else {
                '_'
            }
        })
        .collect();
    t.truncate(255);
    t
}

/// The legacy ASCII VTK (version 4.2) text of an export.
pub fn write_vtk(e: &Export) -> String {
    let a = e.answer;
    let (nv, nq) = (a.vertices.len(), a.quads.len());
    let mut out = String::with_capacity(48 * nv * (1 + a.steps.len()) + 48 * nq + 512);
    let _ = writeln!(
        out,
        "# vtk DataFile Version 4.2\n{}\nASCII\nDATASET UNSTRUCTURED_GRID",
        title(e)
    );
    let _ = writeln!(out, "POINTS {nv} double");
    for p in &a.vertices {
        push_point(&mut out, *p);
        out.push('\n');
    }
    let (cells, kind) = cells(e);
    let per = cells.first().map_or(4, Vec::len);
    let _ = writeln!(out, "CELLS {nq} {}", (per + 1) * nq);
    for c in &cells {
        let _ = writeln!(out, "{per} {}", join(c));
    }
    let _ = writeln!(out, "CELL_TYPES {nq}");
    for _ in 0..nq {
        let _ = writeln!(out, "{kind}");
    }
    if nq > 0 && e.scaled_jacobian.len() == nq {
        let _ = writeln!(
            out,
            "CELL_DATA {nq}\nSCALARS scaled_jacobian double 1\nLOOKUP_TABLE default"
        );
        for &s in &e.scaled_jacobian {
            push_f64(&mut out, s);
            out.push('\n');
        }
    }
    let masks = group_masks(e);
    if nv > 0 && (!a.steps.is_empty() || !masks.is_empty()) {
        let _ = writeln!(out, "POINT_DATA {nv}");
        for k in 1..=a.steps.len() {
            let _ = writeln!(out, "VECTORS displacement_step_{k} double");
            for i in 0..nv {
                push_point(&mut out, displacement(a, k - 1, i));
                out.push('\n');
            }
        }
        for (name, mask) in masks {
            let _ = writeln!(out, "SCALARS {name} unsigned_char 1\nLOOKUP_TABLE default");
            let _ = writeln!(
                out,
                "{}",
                mask.iter().map(u8::to_string).collect::<Vec<_>>().join(" ")
            );
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::testutil::*;

    /// The text of the first element `<tag ...attrs>` whose opening tag contains `key`, and its attributes line.
    fn element<'s>(xml: &'s str, key: &str) -> (&'s str, &'s str) {
        let start = xml.find(key).unwrap_or_else(|| panic!("{key} not found"));
        let open_end = start + xml[start..].find('>').unwrap();
        let close = open_end + xml[open_end..].find("</DataArray>").unwrap();
        (&xml[start..open_end], &xml[open_end + 1..close])
    }

    fn numbers(s: &str) -> Vec<f64> {
        s.split_whitespace().map(|t| t.parse().unwrap()).collect()
    }

    #[test]
    fn vtu_tiny() {
        let a = tiny_answer();
        let e = tiny_export(&a);
        let x = write_vtu(&e);
        assert!(x.starts_with("<?xml version=\"1.0\"?>\n<VTKFile type=\"UnstructuredGrid\""));
        assert!(x.contains("<Piece NumberOfPoints=\"6\" NumberOfCells=\"2\">"));
        assert!(x.ends_with("</VTKFile>\n"));
        // Raw names must not leak into the XML unescaped.
        assert!(!x.contains("a<b"));
        let (_, name) = element(&x, "Name=\"name\"");
        let bytes: Vec<u8> = name
            .split_whitespace()
            .map(|t| t.parse().unwrap())
            .collect();
        assert_eq!(bytes, b"a<b&c \"x\"\0");
        let (attr, fr) = element(&x, "Name=\"fallback_reason\"");
        assert!(attr.contains("NumberOfTuples=\"27\""), "{attr}");
        assert_eq!(fr.split_whitespace().count(), 27);
        let (_, alg) = element(&x, "Name=\"algorithm\"");
        assert_eq!(
            alg.split_whitespace()
                .map(|t| t.parse::<u8>().unwrap())
                .collect::<Vec<_>>(),
            b"tri-split\0"
        );

        let (_, pts) = element(&x, "Name=\"Points\"");
        let p = numbers(pts);
        assert_eq!(p.len(), 18);
        for i in 0..6 {
            assert_eq!(
                p[3 * i..3 * i + 3],
                [a.vertices[i][0], a.vertices[i][1], 0.0]
            );
        }
        assert_eq!(
            numbers(element(&x, "Name=\"connectivity\"").1),
            [0., 1., 4., 3., 1., 2., 5., 4.]
        );
        assert_eq!(numbers(element(&x, "Name=\"offsets\"").1), [4., 8.]);
        assert_eq!(numbers(element(&x, "Name=\"types\"").1), [9., 9.]);
        assert_eq!(
            numbers(element(&x, "Name=\"scaled_jacobian\"").1),
            [1.0, 0.1 + 0.2]
        );
        let d = numbers(element(&x, "Name=\"displacement_step_1\"").1);
        assert_eq!(d.len(), 18);
        for i in 0..6 {
            let want = [
                a.steps[0][i][0] - a.vertices[i][0],
                a.steps[0][i][1] - a.vertices[i][1],
                0.0,
            ];
            assert_eq!(d[3 * i..3 * i + 3], want);
        }
        assert!(!x.contains("displacement_step_2"));
        // Balanced DataArray tags.
        assert_eq!(
            x.matches("<DataArray").count(),
            x.matches("</DataArray>").count()
        );
        assert_eq!(x.matches("<DataArray").count(), 3 + 1 + 1 + 1 + 3);
    }

    #[test]
    fn vtu_without_name_or_steps() {
        let mut a = tiny_answer();
        a.name = None;
        a.diagnostics.fallback_reason = None;
        a.steps.clear();
        let e = tiny_export(&a);
        let x = write_vtu(&e);
        let (attr, body) = element(&x, "Name=\"name\"");
        assert!(attr.contains("NumberOfTuples=\"1\""));
        assert_eq!(body.trim(), "0");
        assert!(x.contains("<PointData>\n      </PointData>"));
    }

    #[test]
    fn vtk_tiny() {
        let a = tiny_answer();
        let e = tiny_export(&a);
        let t = write_vtk(&e);
        let lines: Vec<&str> = t.lines().collect();
        assert_eq!(lines[0], "# vtk DataFile Version 4.2");
        assert_eq!(lines[1], "quadmesh name=a<b&c \"x\" algorithm=tri-split");
        assert_eq!(
            lines[2..5],
            ["ASCII", "DATASET UNSTRUCTURED_GRID", "POINTS 6 double"]
        );
        for i in 0..6 {
            assert_eq!(
                numbers(lines[5 + i]),
                [a.vertices[i][0], a.vertices[i][1], 0.0]
            );
        }
        assert_eq!(lines[11..14], ["CELLS 2 10", "4 0 1 4 3", "4 1 2 5 4"]);
        assert_eq!(lines[14..17], ["CELL_TYPES 2", "9", "9"]);
        assert_eq!(
            lines[17..20],
            [
                "CELL_DATA 2",
                "SCALARS scaled_jacobian double 1",
                "LOOKUP_TABLE default"
            ]
        );
        assert_eq!(numbers(lines[21])[0], 0.1 + 0.2);
        assert_eq!(
            lines[22..24],
            ["POINT_DATA 6", "VECTORS displacement_step_1 double"]
        );
        for i in 0..6 {
            let want = [
                a.steps[0][i][0] - a.vertices[i][0],
                a.steps[0][i][1] - a.vertices[i][1],
                0.0,
            ];
            assert_eq!(numbers(lines[24 + i]), want);
        }
        assert_eq!(lines.len(), 30);
    }

    #[test]
    fn vtk_title_is_one_short_line() {
        let mut a = tiny_answer();
        a.name = Some(format!("long\nname é {}", "x".repeat(400)));
        let e = tiny_export(&a);
        let t = write_vtk(&e);
        let l1 = t.lines().nth(1).unwrap();
        assert!(l1.len() <= 255 && l1.is_ascii());
        assert!(l1.starts_with("quadmesh name=long_name _ xxx"));
        assert_eq!(t.lines().nth(2), Some("ASCII"));
    }

    #[test]
    fn groups_are_point_masks_in_both_files() {
        let mut a = tiny_answer();
        a.groups = vec![bottom_group()];
        let e = tiny_export(&a);
        let x = write_vtu(&e);
        assert!(x.contains("<DataArray type=\"UInt8\" Name=\"group_bottom\""));
        let (_, body) = element(&x, "Name=\"group_bottom\"");
        assert_eq!(
            body.split_whitespace().collect::<Vec<_>>(),
            ["1", "1", "1", "0", "0", "0"]
        );
        let v = write_vtk(&e);
        let at = v
            .find("SCALARS group_bottom unsigned_char 1\nLOOKUP_TABLE default\n")
            .expect("mask");
        let rest = &v[at..];
        assert_eq!(rest.lines().nth(2), Some("1 1 1 0 0 0"));
        // one POINT_DATA section for the steps and the masks
        assert_eq!(v.matches("POINT_DATA").count(), 1);
    }
}
