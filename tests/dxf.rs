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
