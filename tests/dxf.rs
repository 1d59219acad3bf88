//! DXF input through the HTTP router: a drawing meshes, a CAD program's file meshes on its chosen layer and
//! region, and the bad-drawing table answers 422 naming the place.

mod common;
use common::*;
use serde_json::{json, Value};

/// A minimal ASCII DXF holding `entities`.
fn dxf(entities: &str) -> String {
    format!("0\nSECTION\n2\nENTITIES\n{entities}0\nENDSEC\n0\nEOF\n")
}

fn line(h: &str, a: [f64; 2], b: [f64; 2]) -> String {
    format!(
        "0\nLINE\n5\n{h}\n8\n0\n10\n{}\n20\n{}\n11\n{}\n21\n{}\n",
        a[0], a[1], b[0], b[1]
    )
}

fn circle(h: &str, c: [f64; 2], r: f64) -> String {
    format!(
        "0\nCIRCLE\n5\n{h}\n8\n0\n10\n{}\n20\n{}\n40\n{r}\n",
        c[0], c[1]
    )
}

fn arc(h: &str, c: [f64; 2], r: f64, a0: f64, a1: f64) -> String {
    format!(
        "0\nARC\n5\n{h}\n8\n0\n10\n{}\n20\n{}\n40\n{r}\n50\n{a0}\n51\n{a1}\n",
        c[0], c[1]
    )
}

/// A closed LWPOLYLINE of (x, y, bulge).
fn lwpolyline(h: &str, v: &[(f64, f64, f64)]) -> String {
    let mut s = format!(
        "0\nLWPOLYLINE\n5\n{h}\n100\nAcDbEntity\n8\n0\n100\nAcDbPolyline\n90\n{}\n70\n1\n",
        v.len()
    );
    for (x, y, b) in v {
        s.push_str(&format!("10\n{x}\n20\n{y}\n42\n{b}\n"));
    }
    s
}

fn square(h: &str, x0: f64, w: f64) -> String {
    let p = [[x0, 0.0], [x0 + w, 0.0], [x0 + w, w], [x0, w]];
    (0..4)
        .map(|i| line(&format!("{h}{i}"), p[i], p[(i + 1) % 4]))
        .collect()
}

fn req(content: String, extra: Value) -> Value {
    let mut r = json!({"name": "part", "geometry": {"type": "dxf", "content": content}});
    if let (Some(g), Some(e)) = (r["geometry"].as_object_mut(), extra.as_object()) {
        for (k, v) in e {
            g.insert(k.clone(), v.clone());
        }
    }
    r
}

fn real_file() -> String {
    std::fs::read_to_string(format!(
        "{}/tests/data/dxf/small_r13.dxf",
        env!("CARGO_MANIFEST_DIR")
    ))
    .expect("tests/data/dxf/small_r13.dxf")
}

#[tokio::test]
async fn a_plate_with_a_circle_hole_meshes_on_the_circle() {
    let content = dxf(&format!(
        "{}{}",
        square("A", 0.0, 20.0),
        circle("C", [10.0, 10.0], 4.0)
    ));
    let mut r = req(content, json!({}));
    r["options"] = json!({"target_edge_length": 1.0});
    let j = post(&app(), "/quadmesh", r.to_string()).await.ok_json();
    assert_eq!(
        j["diagnostics"]["algorithm"], "quadcover",
        "{}",
        j["diagnostics"]
    );
    assert_eq!(j["name"], "part");
    let boundary = j["boundary"].as_array().expect("boundary");
    assert_eq!(boundary.len(), 2, "outer and the hole");
    let v = j["vertices"].as_array().expect("vertices");
    let hole = boundary[1].as_array().expect("hole chain");
    assert!(hole.len() >= 20, "{}", hole.len());
    for i in hole {
        let p = &v[i.as_u64().expect("index") as usize];
        let (x, y) = (p[0].as_f64().unwrap_or(0.0), p[1].as_f64().unwrap_or(0.0));
        let d = ((x - 10.0).hypot(y - 10.0) - 4.0).abs();
        assert!(d <= 0.05, "a hole vertex {d} off the circle");
    }
}

/// A circular arc of a drawing: centre, radius, start angle and counter-clockwise sweep (degrees).
struct TrueArc {
    c: [f64; 2],
    r: f64,
    a0: f64,
    sweep: f64,
}

impl TrueArc {
    /// Is p on the flattened arc: within `band` of the circle (the chords' sagitta) and inside its angles?
    fn holds(&self, p: [f64; 2], band: f64) -> bool {
        let (dx, dy) = (p[0] - self.c[0], p[1] - self.c[1]);
        let off = dx.hypot(dy) - self.r;
        let from_start = (dy.atan2(dx).to_degrees() - self.a0).rem_euclid(360.0);
        off.abs() <= band
            && (self.sweep >= 360.0
                || from_start <= self.sweep + 1e-7
                || from_start >= 360.0 - 1e-7)
    }
}

/// The angle from a to b about c (radians, in (-π, π]).
fn turn(c: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (ua, ub) = ([a[0] - c[0], a[1] - c[1]], [b[0] - c[0], b[1] - c[1]]);
    (ua[0] * ub[1] - ua[1] * ub[0]).atan2(ua[0] * ub[0] + ua[1] * ub[1])
}

/// A straight side: (coordinate fixed: 0 x, 1 y; its value; the other coordinate's range).
type Side = (usize, f64, f64, f64);

/// A 30 x 20 plate of LINEs with corners rounded by ARCs (r 3), a CIRCLE hole, an LWPOLYLINE slot with
/// half-circle bulges and a round bore drawn as an LWPOLYLINE of two half-circle bulges: the DXF text, its true arcs
/// and its straight sides.
fn rounded_plate() -> (String, Vec<TrueArc>, Vec<Side>) {
    let (w, hgt, r) = (30.0, 20.0, 3.0);
    let arc_at = |c: [f64; 2], r: f64, a0: f64, sweep: f64| TrueArc { c, r, a0, sweep };
    let mut ents = String::new();
    ents += &line("B0", [r, 0.0], [w - r, 0.0]);
    ents += &arc("A0", [w - r, r], r, 270.0, 360.0);
    ents += &line("B1", [w, r], [w, hgt - r]);
    ents += &arc("A1", [w - r, hgt - r], r, 0.0, 90.0);
    ents += &line("B2", [w - r, hgt], [r, hgt]);
    ents += &arc("A2", [r, hgt - r], r, 90.0, 180.0);
    ents += &line("B3", [0.0, hgt - r], [0.0, r]);
    ents += &arc("A3", [r, r], r, 180.0, 270.0);
    ents += &circle("C0", [8.0, 10.0], 4.0);
    let slot = [
        (18.0, 8.0, 0.0),
        (24.0, 8.0, 1.0),
        (24.0, 12.0, 0.0),
        (18.0, 12.0, 1.0),
    ];
    ents += &lwpolyline("5A", &slot);
    ents += &lwpolyline("5B", &[(18.5, 16.0, 1.0), (21.5, 16.0, 1.0)]);
    let arcs = vec![
        arc_at([w - r, r], r, 270.0, 90.0),
        arc_at([w - r, hgt - r], r, 0.0, 90.0),
        arc_at([r, hgt - r], r, 90.0, 90.0),
        arc_at([r, r], r, 180.0, 90.0),
        arc_at([8.0, 10.0], 4.0, 0.0, 360.0),
        arc_at([24.0, 10.0], 2.0, -90.0, 180.0),
        arc_at([18.0, 10.0], 2.0, 90.0, 180.0),
        arc_at([20.0, 16.0], 1.5, 0.0, 360.0),
    ];
    let sides = vec![
        (1, 0.0, r, w - r),
        (1, hgt, r, w - r),
        (0, 0.0, r, hgt - r),
        (0, w, r, hgt - r),
        (1, 8.0, 18.0, 24.0),
        (1, 12.0, 18.0, 24.0),
    ];
    (dxf(&ents), arcs, sides)
}

/// The boundary edges of an order-2 answer as (end, end, mid-side node) positions.
fn boundary_edges_with_mids(j: &Value) -> Vec<[[f64; 2]; 3]> {
    let pt = |v: &Value| {
        [
            v[0].as_f64().unwrap_or(f64::NAN),
            v[1].as_f64().unwrap_or(f64::NAN),
        ]
    };
    let verts: Vec<[f64; 2]> = j["vertices"]
        .as_array()
        .expect("vertices")
        .iter()
        .map(pt)
        .collect();
    let idx = |v: &Value| v.as_u64().expect("an index") as usize;
    let mut on_boundary = std::collections::HashSet::new();
    for chain in j["boundary"].as_array().expect("boundary") {
        let c: Vec<usize> = chain.as_array().expect("a chain").iter().map(idx).collect();
        for k in 0..c.len() {
            let (a, b) = (c[k], c[(k + 1) % c.len()]);
            on_boundary.insert((a.min(b), a.max(b)));
        }
    }
    let mut out = Vec::new();
    for q in j["quads"].as_array().expect("quads") {
        let q: Vec<usize> = q.as_array().expect("a quad").iter().map(idx).collect();
        assert_eq!(q.len(), 8, "order 2: 8 nodes per quad");
        for f in 0..4 {
            let (a, b, m) = (q[f], q[(f + 1) % 4], q[4 + f]);
            if on_boundary.contains(&(a.min(b), a.max(b))) {
                out.push([verts[a], verts[b], verts[m]]);
            }
        }
    }
    out
}

/// Order 2 on `rounded_plate`: every mid-side node of a boundary edge whose ends lie on one arc is on that exact
/// circle, at the angle halfway between its ends (the flattened polyline's midpoint is off by the chord's
/// sagitta), the bore's edges across the join of its two bulges too; on a straight side it is the edge's midpoint;
/// and every boundary mid-side node, those of edges across a fillet's tangent join with its line included, lies
/// on an arc or a side of the drawing.
#[tokio::test]
async fn order_2_boundary_nodes_lie_on_the_drawings_arcs() {
    let (content, arcs, sides) = rounded_plate();
    let (h, extent) = (1.0, 30.0);
    let mut rq = req(content, json!({}));
    rq["options"] = json!({"target_edge_length": h, "order": 2});
    let j = post(&app(), "/quadmesh", rq.to_string()).await.ok_json();
    let so = &j["diagnostics"]["second_order"];
    assert_eq!(so["straightened"], 0, "{so}");
    // the chords stay within 0.01 h of their curve (input::dxf::SAGITTA_REL)
    let band = 0.02 * h;
    let (mut checked, mut worst_radius, mut worst_split) = (0, 0.0f64, 0.0f64);
    let (mut straight_edges, mut across, mut edges) = (0, 0, 0);
    let straight = |p: [f64; 2], &(k, v, lo, hi): &Side| {
        (p[k] - v).abs() < 1e-9 && (lo..=hi).contains(&p[1 - k])
    };
    for [pa, pb, pm] in boundary_edges_with_mids(&j) {
        edges += 1;
        assert!(
            sides.iter().any(|s| straight(pm, s))
                || arcs.iter().any(|t| t.holds(pm, 1e-9 * extent)),
            "the node {pm:?} of the edge {pa:?} {pb:?} on no entity"
        );
        if sides.iter().any(|s| straight(pa, s) && straight(pb, s)) {
            let mid = [0.5 * (pa[0] + pb[0]), 0.5 * (pa[1] + pb[1])];
            let off = (pm[0] - mid[0]).hypot(pm[1] - mid[1]);
            assert!(off < 1e-12 * extent, "{pm:?} vs {mid:?}");
            straight_edges += 1;
            continue;
        }
        let Some(arc) = arcs.iter().find(|t| t.holds(pa, band) && t.holds(pb, band)) else {
            across += 1;
            continue;
        };
        checked += 1;
        let off = ((pm[0] - arc.c[0]).hypot(pm[1] - arc.c[1]) - arc.r).abs();
        worst_radius = worst_radius.max(off);
        // the node between the ends, halfway in angle
        let (da, db) = (turn(arc.c, pa, pm), turn(arc.c, pm, pb));
        assert!(
            da * db > 0.0,
            "{pm:?} not between {pa:?} and {pb:?}: {da} {db}"
        );
        worst_split = worst_split.max((da - db).abs());
    }
    eprintln!(
        "{checked} boundary mid-side nodes on arcs: farthest {worst_radius:e} from the circle, {worst_split:e} rad \
         from the angular midpoint; {straight_edges} on straight sides; {across} of {edges} edges across a join, \
         every node on an entity"
    );
    assert!(
        across >= 1,
        "no edge across a join: the drawing tests nothing there"
    );
    assert!(checked >= 60, "{checked} boundary edges on the arcs");
    assert!(straight_edges >= 40, "{straight_edges} on the lines");
    assert!(
        worst_radius <= 1e-9 * extent,
        "a node {worst_radius:e} off its circle"
    );
    assert!(
        worst_split <= 1e-9,
        "a node {worst_split:e} rad off the angular midpoint"
    );
}

#[tokio::test]
async fn a_cad_programs_file_meshes_on_its_layer_and_region() {
    let app = app();
    let r = req(real_file(), json!({"layer": "FOOT_PRINT", "region": 0}));
    let j = post(&app, "/quadmesh", r.to_string()).await.ok_json();
    assert_eq!(
        j["diagnostics"]["algorithm"], "quadcover",
        "{}",
        j["diagnostics"]
    );
    assert!(j["quads"].as_array().is_some_and(|q| q.len() > 100));
    // the largest pad: 0.34 x 0.92 from (0.455, 1.669)
    let v = j["vertices"].as_array().expect("vertices");
    assert!(v.iter().all(|p| {
        let (x, y) = (p[0].as_f64().unwrap_or(0.0), p[1].as_f64().unwrap_or(0.0));
        (0.454..=0.796).contains(&x) && (1.668..=2.59).contains(&y)
    }));
    // the body and leads layer: leads end on the body's edge, not at its corners
    let a = post(
        &app,
        "/quadmesh",
        req(real_file(), json!({"layer": "3usmm_pkg"})).to_string(),
    )
    .await;
    assert_eq!(a.status.as_u16(), 422);
    let j = a.json();
    assert_eq!(j["errors"].as_array().map(Vec::len), Some(6), "{j}");
    assert_eq!(
        j["errors"][0]["reason"],
        "open loop: free end at (0.475014, 1.68916) (POLYLINE handle 33)"
    );
}

/// One row of the bad-drawing table: name, request, status, pointer, words the first reason holds.
type Row = (
    &'static str,
    Value,
    u16,
    &'static str,
    &'static [&'static str],
);

fn bad_drawings() -> Vec<Row> {
    let open = {
        let mut s = square("A", 0.0, 10.0);
        s.truncate(s.rfind("0\nLINE").unwrap_or(0));
        s
    };
    let crossing = format!(
        "{}{}",
        circle("C1", [0.0, 0.0], 5.0),
        circle("C2", [8.0, 0.0], 5.0)
    );
    let two = format!("{}{}", square("A", 0.0, 10.0), square("B", 20.0, 5.0));
    let insert = format!(
        "{}0\nINSERT\n5\n2A\n8\n0\n2\nBOLT\n10\n1\n20\n1\n",
        square("A", 0.0, 10.0)
    );
    let sq = dxf(&square("A", 0.0, 10.0));
    vec![
        (
            "open loop",
            req(dxf(&open), json!({})),
            422,
            "/geometry/content",
            &["open loop: free end at (0, 0) (LINE handle A0)"],
        ),
        (
            "crossing loops",
            req(dxf(&crossing), json!({})),
            422,
            "/geometry/content",
            &[
                "two loops cross or touch at (4.0",
                "CIRCLE handle C1 and CIRCLE handle C2",
            ],
        ),
        (
            "several regions",
            req(dxf(&two), json!({})),
            422,
            "/geometry/content",
            &["2 disjoint regions", "geometry.region"],
        ),
        (
            "region out of range",
            req(dxf(&two), json!({"region": 5})),
            422,
            "/geometry/region",
            &["0 to 1"],
        ),
        (
            "empty layer",
            req(sq.clone(), json!({"layer": "NOPE"})),
            422,
            "/geometry/layer",
            &["layer 'NOPE'", "layers: 0"],
        ),
        (
            "unsupported entity",
            req(dxf(&insert), json!({})),
            422,
            "/geometry/content",
            &["INSERT handle 2A", "not supported"],
        ),
        (
            "not a DXF file",
            req("hello".into(), json!({})),
            422,
            "/geometry/content",
            &["not a readable DXF file"],
        ),
        (
            "no curves",
            req(dxf(""), json!({})),
            422,
            "/geometry/content",
            &["no LINE, ARC"],
        ),
        (
            "steps with a drawing",
            {
                let mut r = req(sq.clone(), json!({}));
                r["steps"] = json!([[[0, 0]]]);
                r
            },
            422,
            "/steps",
            &["vertex order"],
        ),
        (
            "unknown field",
            req(sq.clone(), json!({"layers": "0"})),
            422,
            "/geometry/layers",
            &["unknown field"],
        ),
        (
            "content not a string",
            req(sq.clone(), json!({"content": 7})),
            422,
            "/geometry/content",
            &["expected a string"],
        ),
        (
            "flattening above the vertex limit",
            {
                let mut r = req(dxf(&circle("C", [0.0, 0.0], 1.0)), json!({}));
                r["options"] = json!({"target_edge_length": 1e-7});
                r
            },
            422,
            "/geometry/content",
            &["vertex limit"],
        ),
    ]
}

/// The bad-drawing table: each row answers its status, naming the place.
#[tokio::test]
async fn bad_drawing_table() {
    let rows = bad_drawings();
    let app = app();
    let mut failures = Vec::new();
    for (name, body, status, pointer, words) in &rows {
        let a = post(&app, "/quadmesh", body.to_string()).await;
        let j = a.json();
        let reason = j["errors"][0]["reason"].as_str().unwrap_or("").to_string();
        let ok = a.status.as_u16() == *status
            && a.header("content-type").as_deref() == Some("application/problem+json")
            && j["errors"][0]["pointer"] == *pointer
            && words.iter().all(|w| reason.contains(w));
        if !ok {
            failures.push(format!("{name}: got {} {j}", a.status));
        }
    }
    assert!(
        failures.is_empty(),
        "bad-drawing rows failed:\n{}",
        failures.join("\n")
    );
}
