//! Named boundary groups (`geometry.groups`, DXF layers) through the library and the HTTP router: the quad edges
//! of each group on a rectangle with known input edges (coarse and densely sampled loops, a hole, clockwise
//! input), in the JSON answer, the `inp` deck and the MSH file; with order 2, steps and tri-split; every 422 at
//! its field.

mod common;
use common::*;
use quadmesh::budget::Budget;
use quadmesh::pipeline::{self, Limits, Meshed};
use serde_json::{json, Value};
use std::collections::{BTreeMap, BTreeSet};

/// A 40 x 10 plate (input edges 0 bottom, 1 right, 2 top, 3 left) with a 10 x 4 hole (edges 0 bottom ... 3 left).
fn plate(groups: Value, options: Value) -> Value {
    json!({
        "name": "plate_groups",
        "geometry": {
            "type": "polygon",
            "outer": [[0, 0], [40, 0], [40, 10], [0, 10]],
            "holes": [[[15, 3], [25, 3], [25, 7], [15, 7]]],
            "groups": groups
        },
        "options": options
    })
}

fn standard_groups() -> Value {
    json!([
        {"name": "bottom", "loop": 0, "edges": [0]},
        {"name": "top", "loop": 0, "edges": [2]},
        {"name": "ends", "loop": 0, "edges": [1, 3]},
        {"name": "bore_top", "loop": 1, "edges": [2]}
    ])
}

fn mesh(req: &Value) -> Meshed {
    let r = pipeline::parse_request(req.to_string().as_bytes()).expect("parses");
    pipeline::mesh(&r, &Limits::default(), &Budget::unlimited()).expect("meshes")
}

/// The chain edges of closed boundary chain `k` (as vertex pairs) whose both ends satisfy `on`.
fn chain_edges_where(m: &Meshed, k: usize, on: impl Fn([f64; 2]) -> bool) -> BTreeSet<[u32; 2]> {
    let c = &m.answer.boundary[k];
    let v = &m.answer.vertices;
    (0..c.len())
        .map(|i| [c[i], c[(i + 1) % c.len()]])
        .filter(|e| on(v[e[0] as usize]) && on(v[e[1] as usize]))
        .collect()
}

fn group<'m>(m: &'m Meshed, name: &str) -> &'m quadmesh::request::GroupAnswer {
    m.answer
        .groups
        .iter()
        .find(|g| g.name == name)
        .unwrap_or_else(|| panic!("group {name} missing: {:?}", m.answer.groups))
}

fn edge_set(g: &quadmesh::request::GroupAnswer) -> BTreeSet<[u32; 2]> {
    g.edges.iter().copied().collect()
}

const EPS: f64 = 1e-9;

/// Checks the plate's standard groups against the mesh's own boundary chains.
fn check_plate_groups(m: &Meshed) {
    let names: Vec<&str> = m.answer.groups.iter().map(|g| g.name.as_str()).collect();
    assert_eq!(names, ["bottom", "top", "ends", "bore_top"]);
    let bottom = chain_edges_where(m, 0, |p| p[1].abs() < EPS);
    let top = chain_edges_where(m, 0, |p| (p[1] - 10.0).abs() < EPS);
    let ends = &chain_edges_where(m, 0, |p| p[0].abs() < EPS)
        | &chain_edges_where(m, 0, |p| (p[0] - 40.0).abs() < EPS);
    let bore_top = chain_edges_where(m, 1, |p| (p[1] - 7.0).abs() < EPS);
    let h = m.answer.diagnostics.target_edge_length;
    assert!(bottom.len() as f64 >= 0.5 * 40.0 / h, "{}", bottom.len());
    assert_eq!(edge_set(group(m, "bottom")), bottom);
    assert_eq!(edge_set(group(m, "top")), top);
    assert_eq!(edge_set(group(m, "ends")), ends);
    assert_eq!(edge_set(group(m, "bore_top")), bore_top);
    assert_eq!(group(m, "bore_top").loops, [1]);
    // the quad edges of the outer loop are split among its groups without overlap or gap
    let c = &m.answer.boundary[0];
    let total =
        group(m, "bottom").edges.len() + group(m, "top").edges.len() + group(m, "ends").edges.len();
    assert_eq!(total, c.len());
    for g in &m.answer.groups {
        let want: BTreeSet<u32> = g.edges.iter().flatten().copied().collect();
        if m.answer.mid_nodes.is_empty() {
            assert_eq!(g.vertices.iter().copied().collect::<BTreeSet<u32>>(), want);
        }
    }
}

#[test]
fn plate_groups_are_the_edges_on_their_input_edges() {
    let m = mesh(&plate(
        standard_groups(),
        json!({"target_edge_length": 1.25}),
    ));
    assert_eq!(m.answer.diagnostics.algorithm.as_str(), "quadcover");
    check_plate_groups(&m);
}

#[test]
fn groups_with_tri_split_and_with_steps() {
    let m = mesh(&plate(
        standard_groups(),
        json!({"target_edge_length": 1.25, "algorithm": "tri-split"}),
    ));
    assert_eq!(m.answer.diagnostics.algorithm.as_str(), "tri-split");
    check_plate_groups(&m);
    // steps: the plate sheared (every input point listed: outer, then the hole)
    let mut r = plate(standard_groups(), json!({"target_edge_length": 2.0}));
    let pts = [
        [0.0, 0.0],
        [40.0, 0.0],
        [40.0, 10.0],
        [0.0, 10.0],
        [15.0, 3.0],
        [25.0, 3.0],
        [25.0, 7.0],
        [15.0, 7.0],
    ];
    let step = |t: f64| -> Vec<[f64; 2]> { pts.iter().map(|p| [p[0] + t * p[1], p[1]]).collect() };
    r["steps"] = json!([step(0.1), step(0.2)]);
    let m = mesh(&r);
    assert_eq!(m.answer.steps.len(), 2);
    check_plate_groups(&m);
}

#[test]
fn clockwise_input_numbers_edges_as_listed() {
    // listed clockwise from (0, 0): edge 0 is the left side, edge 1 the top
    let r = json!({
        "geometry": {"type": "polygon", "outer": [[0, 0], [0, 10], [40, 10], [40, 0], [0, 0]],
                     "groups": [{"name": "left", "loop": 0, "edges": [0]}, {"name": "top", "loop": 0, "edges": [1]}]},
        "options": {"target_edge_length": 2.5}
    });
    let m = mesh(&r);
    assert_eq!(
        edge_set(group(&m, "left")),
        chain_edges_where(&m, 0, |p| p[0].abs() < EPS)
    );
    assert_eq!(
        edge_set(group(&m, "top")),
        chain_edges_where(&m, 0, |p| (p[1] - 10.0).abs() < EPS)
    );
    assert!(!group(&m, "left").edges.is_empty());
}

#[test]
fn densely_sampled_loop_groups_by_edge_middles() {
    // the bottom sampled every 0.1 (400 input edges, many per quad edge); "left_half" = input edges 0..199
    // (x from 0 to 20), "bottom" = all 400
    let mut outer: Vec<[f64; 2]> = (0..400).map(|i| [i as f64 * 0.1, 0.0]).collect();
    outer.extend([[40.0, 0.0], [40.0, 10.0], [0.0, 10.0]]);
    let r = json!({
        "geometry": {"type": "polygon", "outer": outer,
                     "groups": [{"name": "left_half", "loop": 0, "edges": (0..200).collect::<Vec<_>>()},
                                {"name": "bottom", "loop": 0, "edges": (0..400).collect::<Vec<_>>()},
                                {"name": "tiny", "loop": 0, "edges": [123]}]},
        "options": {"target_edge_length": 1.7}
    });
    let m = mesh(&r);
    let v = &m.answer.vertices;
    let bottom = chain_edges_where(&m, 0, |p| p[1].abs() < EPS);
    assert_eq!(edge_set(group(&m, "bottom")), bottom);
    let mid_x = |e: &[u32; 2]| 0.5 * (v[e[0] as usize][0] + v[e[1] as usize][0]);
    let left: BTreeSet<[u32; 2]> = bottom.iter().filter(|e| mid_x(e) < 20.0).copied().collect();
    assert_eq!(edge_set(group(&m, "left_half")), left);
    assert!(!left.is_empty() && left.len() < bottom.len());
    // an input edge of 0.1 holds no quad edge's middle: the quad edge over it (x = 12.35) is the group
    let tiny = &group(&m, "tiny").edges;
    assert_eq!(tiny.len(), 1);
    let (a, b) = (v[tiny[0][0] as usize][0], v[tiny[0][1] as usize][0]);
    assert!(a.min(b) <= 12.35 && 12.35 <= a.max(b), "{a} {b}");
}

/// `*KEYWORD` blocks of a deck: the keyword line → its data lines.
fn deck_blocks(t: &str) -> BTreeMap<String, Vec<String>> {
    let mut out: BTreeMap<String, Vec<String>> = BTreeMap::new();
    let mut cur: Option<String> = None;
    for l in t.lines() {
        if l.starts_with("**") {
            continue;
        }
        if l.starts_with('*') {
            cur = Some(l.to_string());
            out.entry(l.to_string()).or_default();
        } else if let Some(c) = &cur {
            out.entry(c.clone()).or_default().push(l.to_string());
        }
    }
    out
}

fn ids(lines: &[String]) -> BTreeSet<u32> {
    lines
        .iter()
        .flat_map(|l| l.split(',').map(|s| s.trim().parse::<u32>().expect("id")))
        .collect()
}

/// The deck's sets and surface of every group match the answer's group (nodes, elements, faces).
fn check_deck(m: &Meshed, deck: &str) {
    let b = deck_blocks(deck);
    let q = &m.answer.quads;
    for g in &m.answer.groups {
        let nodes = ids(&b[&format!("*NSET, NSET={}", g.name)]);
        assert_eq!(
            nodes,
            g.vertices.iter().map(|v| v + 1).collect(),
            "{}",
            g.name
        );
        let mut faces = BTreeSet::new();
        let mut elems = BTreeSet::new();
        for l in &b[&format!("*SURFACE, NAME={}_surf, TYPE=ELEMENT", g.name)] {
            let (e, s) = l.split_once(", S").expect("face line");
            let (e, f): (usize, usize) = (e.parse().expect("element"), s.parse().expect("face"));
            let quad = q[e - 1];
            let (u, v) = (quad[f - 1], quad[f % 4]);
            faces.insert([u.min(v), u.max(v)]);
            elems.insert(e as u32);
        }
        let want: BTreeSet<[u32; 2]> = g
            .edges
            .iter()
            .map(|e| [e[0].min(e[1]), e[0].max(e[1])])
            .collect();
        assert_eq!(faces, want, "{}", g.name);
        assert_eq!(
            ids(&b[&format!("*ELSET, ELSET={}", g.name)]),
            elems,
            "{}",
            g.name
        );
    }
}

/// The MSH file's physical curve of each group holds exactly its edges.
fn check_msh(m: &Meshed, msh: &str) {
    let lines: Vec<&str> = msh.lines().collect();
    let names_at = lines
        .iter()
        .position(|l| *l == "$PhysicalNames")
        .expect("names");
    let n: usize = lines[names_at + 1].parse().expect("count");
    let mut tag_of = BTreeMap::new();
    for l in &lines[names_at + 2..names_at + 2 + n] {
        let f: Vec<&str> = l.splitn(3, ' ').collect();
        if f[0] == "1" {
            tag_of.insert(f[2].trim_matches('"').to_string(), f[1].to_string());
        }
    }
    let el = lines
        .iter()
        .position(|l| *l == "$Elements")
        .expect("elements");
    let mut i = el + 2;
    let mut curves: BTreeMap<String, BTreeSet<[u32; 2]>> = BTreeMap::new();
    while lines[i] != "$EndElements" {
        let h: Vec<&str> = lines[i].split(' ').collect();
        let count: usize = h[3].parse().expect("block size");
        for l in &lines[i + 1..i + 1 + count] {
            if h[0] == "1" {
                let f: Vec<u32> = l.split(' ').map(|s| s.parse().expect("node")).collect();
                curves
                    .entry(h[1].to_string())
                    .or_default()
                    .insert([f[1].min(f[2]) - 1, f[1].max(f[2]) - 1]);
            }
        }
        i += count + 1;
    }
    for g in &m.answer.groups {
        let tag = &tag_of[&g.name];
        let want: BTreeSet<[u32; 2]> = g
            .edges
            .iter()
            .map(|e| [e[0].min(e[1]), e[0].max(e[1])])
            .collect();
        assert_eq!(curves[tag], want, "{}", g.name);
    }
}

#[test]
fn groups_reach_the_deck_and_the_msh() {
    let m = mesh(&plate(
        standard_groups(),
        json!({"target_edge_length": 1.25}),
    ));
    let e = m.export();
    check_deck(&m, &quadmesh::io::inp::write_inp(&e));
    check_msh(&m, &quadmesh::io::gmsh::write_msh(&e));
}

#[test]
fn order_2_groups_hold_their_mid_side_nodes() {
    let m = mesh(&plate(
        standard_groups(),
        json!({"target_edge_length": 1.25, "order": 2}),
    ));
    check_plate_groups(&m);
    let mids = quadmesh::io::edge_mids(&m.answer);
    for g in &m.answer.groups {
        let mut want: BTreeSet<u32> = g.edges.iter().flatten().copied().collect();
        for e in &g.edges {
            want.insert(mids[&(e[0].min(e[1]), e[0].max(e[1]))]);
        }
        assert_eq!(
            g.vertices.iter().copied().collect::<BTreeSet<u32>>(),
            want,
            "{}",
            g.name
        );
    }
    // the bottom is one open run: 2n + 1 nodes for n edges
    let b = group(&m, "bottom");
    assert_eq!(b.vertices.len(), 2 * b.edges.len() + 1);
    let e = m.export();
    check_deck(&m, &quadmesh::io::inp::write_inp(&e));
    check_msh(&m, &quadmesh::io::gmsh::write_msh(&e));
}

#[tokio::test]
async fn http_answers_groups_in_json_inp_and_msh() {
    let app = app();
    let body = plate(standard_groups(), json!({"target_edge_length": 1.25})).to_string();
    let j = post(&app, "/quadmesh", body.clone()).await.ok_json();
    let groups = j["groups"].as_array().expect("groups");
    assert_eq!(groups.len(), 4);
    assert_eq!(groups[0]["name"], "bottom");
    assert_eq!(groups[0]["loops"], json!([0]));
    let m = mesh(&plate(
        standard_groups(),
        json!({"target_edge_length": 1.25}),
    ));
    assert_eq!(
        j["groups"],
        serde_json::to_value(&m.answer.groups).expect("json")
    );
    let inp = post(&app, "/quadmesh?format=inp", body.clone()).await;
    inp.assert_ok();
    let deck = String::from_utf8(inp.body).expect("utf-8");
    assert!(deck.contains("*SURFACE, NAME=bore_top_surf, TYPE=ELEMENT\n"));
    check_deck(&m, &deck);
    let msh = post(&app, "/quadmesh?format=msh", body).await;
    msh.assert_ok();
    check_msh(&m, &String::from_utf8(msh.body).expect("utf-8"));
    // without groups the answer lists none
    let j = post(&app, "/quadmesh", shape("square")).await.ok_json();
    assert_eq!(j["groups"], json!([]));
}

/// One bad-groups case: the groups, the problem type, the pointer and words of the first reason.
type Case = (Value, &'static str, &'static str, &'static str);

fn bad_group_cases() -> Vec<Case> {
    let long = "a".repeat(71);
    vec![
        (
            json!([{"name": "a", "loop": 0, "edges": [0]}, {"name": "b", "loop": 0, "edges": [1]},
                {"name": "c", "loop": 1, "edges": [0]}, {"name": "d", "loop": 2, "edges": [0]}]),
            "invalid-groups",
            "/geometry/groups/3/loop",
            "loop 2 does not exist",
        ),
        (
            json!([{"name": "a", "loop": 0, "edges": [0, 4]}]),
            "invalid-groups",
            "/geometry/groups/0/edges/1",
            "edge 4 is out of range: loop 0 has 4 edges",
        ),
        (
            json!([{"name": "a", "loop": 1, "edges": [3, 7]}]),
            "invalid-groups",
            "/geometry/groups/0/edges/1",
            "loop 1 has 4 edges",
        ),
        (
            json!([{"name": "a", "loop": 0, "edges": []}]),
            "invalid-groups",
            "/geometry/groups/0/edges",
            "at least one edge",
        ),
        (
            json!([{"name": "top", "loop": 0, "edges": [2]}, {"name": "Top", "loop": 1, "edges": [2]}]),
            "invalid-groups",
            "/geometry/groups/1/name",
            "clashes with the name 'top' of group 0",
        ),
        (
            json!([{"name": "top", "loop": 0, "edges": [2]}, {"name": "top_surf", "loop": 0, "edges": [0]}]),
            "invalid-groups",
            "/geometry/groups/1/name",
            "clashes",
        ),
        (
            json!([{"name": "outer", "loop": 0, "edges": [2]}]),
            "invalid-groups",
            "/geometry/groups/0/name",
            "writers use themselves",
        ),
        (
            json!([{"name": "ALL", "loop": 0, "edges": [2]}]),
            "invalid-groups",
            "/geometry/groups/0/name",
            "writers use themselves",
        ),
        (
            json!([{"name": "hole_1", "loop": 1, "edges": [2]}]),
            "invalid-groups",
            "/geometry/groups/0/name",
            "writers use themselves",
        ),
        (
            json!([{"name": "feature_2_left", "loop": 0, "edges": [2]}]),
            "invalid-groups",
            "/geometry/groups/0/name",
            "writers use themselves",
        ),
        (
            json!([{"name": "corner_1", "loop": 0, "edges": [2]}]),
            "invalid-groups",
            "/geometry/groups/0/name",
            "writers use themselves",
        ),
        (
            json!([{"name": "surface", "loop": 0, "edges": [2]}]),
            "invalid-groups",
            "/geometry/groups/0/name",
            "writers use themselves",
        ),
        (
            json!([{"name": "2nd", "loop": 0, "edges": [2]}]),
            "invalid-groups",
            "/geometry/groups/0/name",
            "does not start with a letter",
        ),
        (
            json!([{"name": "top edge", "loop": 0, "edges": [2]}]),
            "invalid-groups",
            "/geometry/groups/0/name",
            "letters, digits or '_'",
        ),
        (
            json!([{"name": long, "loop": 0, "edges": [2]}]),
            "invalid-groups",
            "/geometry/groups/0/name",
            "at most 70 characters",
        ),
        (
            json!([{"name": "", "loop": 0, "edges": [2]}]),
            "invalid-groups",
            "/geometry/groups/0/name",
            "empty",
        ),
        (
            json!([{"name": "a", "loop": 0, "edges": [2], "colour": "red"}]),
            "invalid-request",
            "/geometry/groups/0/colour",
            "unknown field",
        ),
        (
            json!([{"name": "a", "loop": -1, "edges": [2]}]),
            "invalid-request",
            "/geometry/groups/0/loop",
            "",
        ),
        (
            json!([{"name": "a", "edges": [2]}]),
            "invalid-request",
            "/geometry/groups/0",
            "loop",
        ),
    ]
}

#[tokio::test]
async fn bad_groups_are_422_at_their_field() {
    let app = app();
    for (groups, kind, pointer, words) in bad_group_cases() {
        let a = post(
            &app,
            "/quadmesh",
            plate(groups.clone(), json!({})).to_string(),
        )
        .await;
        assert_eq!(
            a.status.as_u16(),
            422,
            "{groups}: {}",
            String::from_utf8_lossy(&a.body)
        );
        assert_eq!(
            a.header("content-type").as_deref(),
            Some("application/problem+json")
        );
        let j = a.json();
        assert_eq!(j["type"], format!("/problems/{kind}"), "{groups}: {j}");
        assert_eq!(j["errors"][0]["pointer"], pointer, "{groups}: {j}");
        let reason = j["errors"][0]["reason"].as_str().unwrap_or("");
        assert!(reason.contains(words), "{groups}: {reason}");
    }
    // every problem is listed, each at its field
    let a = post(
        &app,
        "/quadmesh",
        plate(
            json!([{"name": "x y", "loop": 5, "edges": []}, {"name": "ok", "loop": 0, "edges": [9]}]),
            json!({}),
        )
        .to_string(),
    )
    .await;
    let j = a.json();
    let pointers: Vec<&str> = j["errors"]
        .as_array()
        .map(|e| e.iter().filter_map(|e| e["pointer"].as_str()).collect())
        .unwrap_or_default();
    assert_eq!(
        pointers,
        [
            "/geometry/groups/0/name",
            "/geometry/groups/0/loop",
            "/geometry/groups/1/edges/0"
        ]
    );
}

/// A DXF drawing: a 40 x 10 plate whose bottom line is on layer BASE, the other sides on `Outline-2` (right,
/// top) and `outline 2` (left: sanitised to the same name, so it becomes `outline_2_2`), and a circle hole on
/// layer 0.
fn layered_dxf() -> String {
    let line = |h: &str, layer: &str, a: [f64; 2], b: [f64; 2]| {
        format!(
            "0\nLINE\n5\n{h}\n8\n{layer}\n10\n{}\n20\n{}\n11\n{}\n21\n{}\n",
            a[0], a[1], b[0], b[1]
        )
    };
    let mut e = String::new();
    e += &line("A1", "BASE", [0.0, 0.0], [40.0, 0.0]);
    e += &line("A2", "Outline-2", [40.0, 0.0], [40.0, 10.0]);
    e += &line("A3", "Outline-2", [40.0, 10.0], [0.0, 10.0]);
    e += &line("A4", "outline 2", [0.0, 10.0], [0.0, 0.0]);
    e += "0\nCIRCLE\n5\nC1\n8\n0\n10\n20\n20\n5\n40\n2\n";
    format!("0\nSECTION\n2\nENTITIES\n{e}0\nENDSEC\n0\nEOF\n")
}

#[tokio::test]
async fn dxf_layers_become_groups() {
    let r = json!({"name": "layered", "geometry": {"type": "dxf", "content": layered_dxf()},
                   "options": {"target_edge_length": 1.5}});
    let m = mesh(&r);
    let names: Vec<&str> = m.answer.groups.iter().map(|g| g.name.as_str()).collect();
    // by layer name in byte order: "0", "BASE", "Outline-2", "outline 2"
    assert_eq!(names, ["L_0", "BASE", "Outline_2", "outline_2_2"]);
    assert_eq!(group(&m, "L_0").loops, [1]);
    assert_eq!(group(&m, "BASE").loops, [0]);
    assert_eq!(
        edge_set(group(&m, "BASE")),
        chain_edges_where(&m, 0, |p| p[1].abs() < EPS)
    );
    let right_top = &chain_edges_where(&m, 0, |p| (p[0] - 40.0).abs() < EPS)
        | &chain_edges_where(&m, 0, |p| (p[1] - 10.0).abs() < EPS);
    assert_eq!(edge_set(group(&m, "Outline_2")), right_top);
    assert_eq!(
        edge_set(group(&m, "outline_2_2")),
        chain_edges_where(&m, 0, |p| p[0].abs() < EPS)
    );
    // the hole: every edge of its chain
    let c = &m.answer.boundary[1];
    assert_eq!(group(&m, "L_0").edges.len(), c.len());
    let e = m.export();
    check_deck(&m, &quadmesh::io::inp::write_inp(&e));
    check_msh(&m, &quadmesh::io::gmsh::write_msh(&e));
    // through HTTP, and a layer filter keeps one layer: one group
    let app = app();
    let j = post(&app, "/quadmesh", r.to_string()).await.ok_json();
    assert_eq!(j["groups"].as_array().map(Vec::len), Some(4));
    let one = json!({"geometry": {"type": "dxf", "content": "0\nSECTION\n2\nENTITIES\n0\nCIRCLE\n5\nC1\n8\nRING\n10\n0\n20\n0\n40\n5\n0\nENDSEC\n0\nEOF\n", "layer": "ring"}});
    let j = post(&app, "/quadmesh", one.to_string()).await.ok_json();
    assert_eq!(j["groups"][0]["name"], "RING");
    assert_eq!(
        j["groups"][0]["edges"].as_array().map(Vec::len),
        j["boundary"][0].as_array().map(Vec::len)
    );
}
