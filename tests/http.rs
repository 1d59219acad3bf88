//! HTTP tests on the real router: contract, formats, headers, bad-input table, every shared shape.

mod common;
use axum::body::Body;
use axum::http::{Request, StatusCode};
use common::*;
use serde_json::{json, Value};

fn square_req() -> Value {
    json!({"name": "sq", "geometry": {"type": "polygon", "outer": [[0,0],[10,0],[10,10],[0,10]]}, "options": {"target_edge_length": 1.0}})
}

#[tokio::test]
async fn square_meshes_with_quadcover_by_default() {
    let app = app();
    let a = post(&app, "/quadmesh", square_req().to_string()).await;
    let j = a.ok_json();
    assert_eq!(j["name"], "sq");
    assert_eq!(
        j["diagnostics"]["algorithm"], "quadcover",
        "{}",
        j["diagnostics"]
    );
    assert_eq!(j["diagnostics"]["requested_algorithm"], "quadcover");
    assert!(j["diagnostics"].get("fallback_reason").is_none());
    assert_eq!(
        a.header("x-quadmesh-algorithm").as_deref(),
        Some("quadcover")
    );
    assert!(a.header("x-quadmesh-fallback").is_none());
    assert!(a.header("x-request-id").is_some());
    assert_eq!(
        a.header("content-disposition").as_deref(),
        Some("attachment; filename=\"sq.json\"")
    );
    let q = &j["quality"];
    // a 10 x 10 square at h = 1: the regular 10 x 10 grid
    assert_eq!(q["quads"], 100);
    assert_eq!(q["inverted"], 0);
    assert_eq!(q["flat"], 0);
    assert!(q["min_scaled_jacobian"].as_f64().unwrap_or(-1.0) > 0.999);
    assert_eq!(q["irregular_interior"], 0);
    assert_eq!(q["irregular_boundary"], 0);
    assert_eq!(
        q["quads"].as_u64(),
        Some(j["quads"].as_array().map_or(0, |v| v.len()) as u64)
    );
    assert_eq!(j["boundary"].as_array().map(|v| v.len()), Some(1));
    assert_eq!(j["boundary"][0].as_array().map(|v| v.len()), Some(40));
    assert_eq!(j["steps"].as_array().map(|v| v.len()), Some(0));
    let d = &j["diagnostics"];
    assert_eq!(d["field"]["poincare_hopf"], true);
    assert_eq!(
        d["field"]["boundary_counts"].as_array().map(|b| b.len()),
        Some(4)
    );
    for b in d["field"]["boundary_counts"]
        .as_array()
        .into_iter()
        .flatten()
    {
        assert_eq!(b["quads"], 1);
    }
    assert_eq!(
        d["field"]["singularities"].as_array().map(|s| s.len()),
        Some(0)
    );
    assert_eq!(d["seamless"]["flipped"], 0);
    assert!(d["seamless"]["max_seam_error"].as_f64().unwrap_or(1.0) < 1e-9);
    assert!(d["quantization"]["integer_variables"].as_u64().is_some());
    for k in [
        "triangulate",
        "field",
        "topology",
        "integration",
        "quantization",
        "extraction",
        "quality",
    ] {
        assert!(j["timings_ms"][k].is_number(), "timing {k}");
    }
}

#[tokio::test]
async fn explicit_tri_split_has_no_fallback() {
    let app = app();
    let mut r = square_req();
    r["options"]["algorithm"] = json!("tri-split");
    let a = post(&app, "/quadmesh", r.to_string()).await;
    assert_eq!(a.status, StatusCode::OK);
    assert!(a.json()["diagnostics"].get("fallback_reason").is_none());
    assert!(a.header("x-quadmesh-fallback").is_none());
}

#[tokio::test]
async fn formats_by_query_option_and_accept() {
    let app = app();
    let a = post(&app, "/quadmesh?format=gmsh", square_req().to_string()).await;
    assert_eq!(a.status, StatusCode::OK);
    assert!(String::from_utf8_lossy(&a.body).starts_with("$MeshFormat"));
    assert_eq!(
        a.header("content-disposition").as_deref(),
        Some("attachment; filename=\"sq.msh\"")
    );
    let mut r = square_req();
    r["options"]["format"] = json!("vtu");
    let a = post(&app, "/quadmesh", r.to_string()).await;
    assert!(String::from_utf8_lossy(&a.body).contains("UnstructuredGrid"));
    let req = Request::post("/quadmesh")
        .header("content-type", "application/json")
        .header("accept", "image/svg+xml")
        .body(Body::from(square_req().to_string()))
        .expect("req");
    let a = send(&app, req).await;
    assert_eq!(a.header("content-type").as_deref(), Some("image/svg+xml"));
    assert!(String::from_utf8_lossy(&a.body).contains("<svg"));
    let a = post(&app, "/quadmesh?format=vtk", square_req().to_string()).await;
    assert!(String::from_utf8_lossy(&a.body).starts_with("# vtk DataFile"));
    let a = post(&app, "/quadmesh?format=stl", square_req().to_string()).await;
    assert_eq!(a.status, StatusCode::UNPROCESSABLE_ENTITY);
    let e = &a.json()["errors"][0];
    assert_eq!(e["parameter"], "format", "{}", a.json());
    assert!(e.get("pointer").is_none(), "{}", a.json());
}

/// `format=inp`: the deck's nodes and elements are the answer's; `order: 2` gives 8-node quads in JSON, MSH and the
/// deck, mid-side nodes after the corners, curved on the hole (a 24-gon), and the quality of the corner mesh.
#[tokio::test]
async fn abaqus_deck_and_second_order() {
    let app = app();
    let hole: Vec<Value> = (0..24)
        .map(|k| {
            let t = -(k as f64) * std::f64::consts::TAU / 24.0;
            json!([5.0 + 2.0 * t.cos(), 5.0 + 2.0 * t.sin()])
        })
        .collect();
    let req = json!({"name": "ring", "geometry": {"type": "polygon", "outer": [[0,0],[10,0],[10,10],[0,10]],
        "holes": [hole]}, "options": {"target_edge_length": 1.5}});
    let j1 = post(&app, "/quadmesh", req.to_string()).await.ok_json();
    let a = post(&app, "/quadmesh?format=inp", req.to_string()).await;
    a.assert_ok();
    assert_eq!(
        a.header("content-type").as_deref(),
        Some("text/x-abaqus-inp")
    );
    let deck = String::from_utf8_lossy(&a.body).to_string();
    let nq = j1["quads"].as_array().map_or(0, Vec::len);
    let nv = j1["vertices"].as_array().map_or(0, Vec::len);
    assert!(deck.contains("*ELEMENT, TYPE=CPE4, ELSET=all\n"));
    for key in [
        "*NSET, NSET=outer",
        "*NSET, NSET=hole_1",
        "*ELSET, ELSET=corner_4",
        "*SURFACE, NAME=hole_1_surf, TYPE=ELEMENT",
    ] {
        assert!(deck.contains(key), "{key}");
    }
    let data_lines = |d: &str, key: &str| -> Vec<String> {
        d.lines()
            .skip_while(|l| !l.starts_with(key))
            .skip(1)
            .take_while(|l| !l.starts_with('*'))
            .map(str::to_string)
            .collect()
    };
    assert_eq!(data_lines(&deck, "*NODE").len(), nv);
    let elems = data_lines(&deck, "*ELEMENT");
    assert_eq!(elems.len(), nq);
    let q0: Vec<u64> = elems[0]
        .split(", ")
        .skip(1)
        .map(|t| t.parse().unwrap())
        .collect();
    let want: Vec<u64> = (0..4)
        .map(|i| j1["quads"][0][i].as_u64().unwrap() + 1)
        .collect();
    assert_eq!(q0, want);

    let mut r2 = req.clone();
    r2["options"]["order"] = json!(2);
    r2["options"]["element"] = json!("plane-stress");
    let j2 = post(&app, "/quadmesh", r2.to_string()).await.ok_json();
    let so = &j2["diagnostics"]["second_order"];
    let mids = so["mid_nodes"].as_u64().unwrap() as usize;
    assert_eq!(j2["vertices"].as_array().unwrap().len(), nv + mids);
    assert_eq!(j2["quality"], j1["quality"], "quality on the corner mesh");
    assert!(so["curved"].as_u64().unwrap() > 0, "{so}");
    assert!(so["min_gauss_jacobian_rel"].as_f64().unwrap() > 0.0, "{so}");
    let q = j2["quads"].as_array().unwrap();
    assert_eq!(q.len(), nq);
    assert!(q.iter().all(|q| q.as_array().unwrap().len() == 8));
    assert_eq!(
        q[0].as_array().unwrap()[..4],
        j1["quads"][0].as_array().unwrap()[..]
    );
    assert!(q.iter().all(|q| q[4].as_u64().unwrap() as usize >= nv));
    // a mid node on the hole lies on the 24-gon (radius between the inscribed and the circumscribed circle)
    let v = |i: u64| {
        let p = &j2["vertices"][i as usize];
        (p[0].as_f64().unwrap() - 5.0).hypot(p[1].as_f64().unwrap() - 5.0)
    };
    let inner = 2.0 * (std::f64::consts::PI / 24.0).cos();
    let on_hole = j2["boundary"][1].as_array().unwrap();
    let (a0, b0) = (on_hole[0].as_u64().unwrap(), on_hole[1].as_u64().unwrap());
    let quad = q
        .iter()
        .find(|q| {
            (0..4).any(|f| {
                let (u, w) = (q[f].as_u64().unwrap(), q[(f + 1) % 4].as_u64().unwrap());
                (u, w) == (a0, b0) || (u, w) == (b0, a0)
            })
        })
        .unwrap();
    let f = (0..4)
        .find(|&f| {
            let (u, w) = (
                quad[f].as_u64().unwrap(),
                quad[(f + 1) % 4].as_u64().unwrap(),
            );
            (u, w) == (a0, b0) || (u, w) == (b0, a0)
        })
        .unwrap();
    let r = v(quad[4 + f].as_u64().unwrap());
    assert!((inner - 1e-9..=2.0 + 1e-9).contains(&r), "{r}");
    let chord_mid = {
        let (p, w) = (&j2["vertices"][a0 as usize], &j2["vertices"][b0 as usize]);
        let m = [
            (p[0].as_f64().unwrap() + w[0].as_f64().unwrap()) / 2.0,
            (p[1].as_f64().unwrap() + w[1].as_f64().unwrap()) / 2.0,
        ];
        (m[0] - 5.0).hypot(m[1] - 5.0)
    };
    assert!(r >= chord_mid - 1e-12, "{r} {chord_mid}");

    let d2 = post(&app, "/quadmesh?format=inp", r2.to_string()).await;
    let deck2 = String::from_utf8_lossy(&d2.body).to_string();
    assert!(deck2.contains("*ELEMENT, TYPE=CPS8, ELSET=all\n"));
    let e2 = data_lines(&deck2, "*ELEMENT");
    assert_eq!(e2[0].split(", ").count(), 9);
    let msh = post(&app, "/quadmesh?format=gmsh", r2.to_string()).await;
    let msh = String::from_utf8_lossy(&msh.body).to_string();
    assert!(
        msh.contains(&format!("\n2 1 16 {nq}\n")),
        "8-node quad block"
    );
}

/// `options.order` must be 1 or 2; axisymmetric elements need x >= 0.
#[tokio::test]
async fn fem_options_are_checked() {
    let app = app();
    let req = square_req();
    let mut bad = req.clone();
    bad["options"]["order"] = json!(3);
    let a = post(&app, "/quadmesh", bad.to_string()).await;
    assert_eq!(a.status, StatusCode::UNPROCESSABLE_ENTITY);
    assert_eq!(a.json()["errors"][0]["pointer"], "/options/order");
    let mut axi = req.clone();
    axi["options"]["element"] = json!("axisymmetric");
    axi["geometry"]["outer"] = json!([[-1, 0], [10, 0], [10, 10], [-1, 10]]);
    let a = post(&app, "/quadmesh?format=inp", axi.to_string()).await;
    assert_eq!(a.status, StatusCode::UNPROCESSABLE_ENTITY);
    assert_eq!(a.json()["errors"][0]["pointer"], "/options/element");
}

#[tokio::test]
async fn reversed_loop_keeps_user_order_in_boundary() {
    let app = app();
    let r = json!({"geometry": {"type": "polygon", "outer": [[0,0],[0,10],[10,10],[10,0]]}, "options": {"target_edge_length": 2.0}});
    let a = post(&app, "/quadmesh", r.to_string()).await;
    assert_eq!(a.status, StatusCode::OK);
    let j = a.json();
    let b: Vec<u64> = j["boundary"][0]
        .as_array()
        .expect("chain")
        .iter()
        .filter_map(|v| v.as_u64())
        .collect();
    let v = |i: u64| {
        (
            j["vertices"][i as usize][0].as_f64().unwrap_or(f64::NAN),
            j["vertices"][i as usize][1].as_f64().unwrap_or(f64::NAN),
        )
    };
    assert_eq!(v(b[0]), (0.0, 0.0));
    // user order goes up the y axis first
    assert!(v(b[1]).0.abs() < 1e-12 && v(b[1]).1 > 0.0);
}

#[tokio::test]
async fn triangle_input_with_steps_is_carried_exactly() {
    let app = app();
    let verts = json!([[0, 0], [1, 0], [1, 1], [0, 1]]);
    let step = json!([[0, 0], [2, 0], [2, 1], [0, 1]]);
    let r = json!({"geometry": {"type": "triangles", "vertices": verts, "triangles": [[0,1,2],[0,2,3]]}, "steps": [step], "options": {"algorithm": "tri-split"}});
    let a = post(&app, "/quadmesh", r.to_string()).await;
    let j = a.ok_json();
    let n = j["vertices"].as_array().map_or(0, |v| v.len());
    assert_eq!(j["steps"].as_array().map(|s| s.len()), Some(1));
    assert_eq!(j["steps"][0].as_array().map(|s| s.len()), Some(n));
    // a stretch by 2 in x: every vertex maps exactly
    for i in 0..n {
        let x = j["vertices"][i][0].as_f64().unwrap_or(f64::NAN);
        let sx = j["steps"][0][i][0].as_f64().unwrap_or(f64::NAN);
        assert!((sx - 2.0 * x).abs() < 1e-12, "{x} -> {sx}");
    }
    assert_eq!(
        j["quality"]["per_step"].as_array().map(|s| s.len()),
        Some(1)
    );
    assert_eq!(j["quality"]["worst_step"], 1);
}

#[tokio::test]
async fn quad_input_is_split_and_meshed() {
    let app = app();
    let r = json!({"geometry": {"type": "quads", "vertices": [[0,0],[1,0],[2,0],[0,1],[1,1],[2,1]], "quads": [[0,1,4,3],[1,2,5,4]]}, "options": {"algorithm": "tri-split"}});
    let a = post(&app, "/quadmesh", r.to_string()).await;
    a.assert_ok();
    assert_eq!(a.json()["diagnostics"]["triangles"], 4);
}

#[tokio::test]
async fn service_endpoints() {
    let app = app();
    let get = |p: &str| Request::get(p).body(Body::empty()).expect("req");
    assert_eq!(send(&app, get("/healthz")).await.status, StatusCode::OK);
    assert_eq!(send(&app, get("/readyz")).await.status, StatusCode::OK);
    let _ = post(&app, "/quadmesh", square_req().to_string()).await;
    let m = send(&app, get("/metrics")).await;
    let text = String::from_utf8_lossy(&m.body).to_string();
    assert!(text.contains("quadmesh_requests_total"), "{text}");
    assert!(text.contains("quadmesh_stage_seconds"), "{text}");
    assert!(text.contains("quadmesh_queue_depth"));
    assert!(text.contains("quadmesh_jobs_in_flight"));
    let o = send(&app, get("/openapi.json")).await;
    assert_eq!(o.status, StatusCode::OK);
    assert_eq!(
        o.json()["openapi"].as_str().map(|s| s.starts_with("3.1")),
        Some(true)
    );
    let d = send(&app, get("/docs/")).await;
    assert_eq!(d.status, StatusCode::OK);
    assert!(String::from_utf8_lossy(&d.body).contains("swagger"));
}

#[test]
fn openapi_spec_is_current() {
    let spec = quadmesh::service::openapi_json();
    let path = format!("{}/openapi/openapi.json", env!("CARGO_MANIFEST_DIR"));
    if std::env::var("UPDATE_OPENAPI").is_ok() {
        std::fs::write(&path, &spec).expect("write spec");
    }
    let disk = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(disk == spec, "openapi/openapi.json is stale: run `UPDATE_OPENAPI=1 cargo test --test http openapi` (or `quadmesh openapi --out openapi/openapi.json`)");
}

fn poly(outer: Value) -> Value {
    json!({"geometry": {"type": "polygon", "outer": outer}})
}

/// The bad-input table: (name, content type, body, expected status, expected pointer prefix).
#[tokio::test]
async fn bad_input_table() {
    let sq = json!([[0, 0], [10, 0], [10, 10], [0, 10]]);
    let tri_mesh = |tris: Value| json!({"geometry": {"type": "triangles", "vertices": [[0,0],[1,0],[1,1],[0,1],[0.5,-1]], "triangles": tris}});
    let big_hole = json!([[1, 1], [2, 1], [2, 2], [1, 2]]);
    let rows: Vec<(&str, &str, String, u16, &str)> = vec![
        ("malformed json", "application/json", "{\"geometry\": ".into(), 400, ""),
        ("wrong content type", "text/plain", square_req().to_string(), 415, ""),
        ("number too large", "application/json", "{\"geometry\":{\"type\":\"polygon\",\"outer\":[[0,0],[1e400,0],[1,1]]}}".into(), 400, ""),
        ("fewer than 3 points", "application/json", poly(json!([[0,0],[1,0]])).to_string(), 422, "/geometry/outer"),
        ("repeated points only", "application/json", poly(json!([[1,1],[1,1],[1,1],[1,1]])).to_string(), 422, "/geometry/outer"),
        ("zero area", "application/json", poly(json!([[0,0],[1,1],[2,2],[3,3]])).to_string(), 422, "/geometry/outer"),
        ("self-intersecting outer", "application/json", poly(json!([[0,0],[10,10],[10,0],[0,10]])).to_string(), 422, "/geometry/outer/"),
        ("hole outside", "application/json", json!({"geometry": {"type":"polygon","outer": sq, "holes": [[[20,20],[21,20],[21,21]]]}}).to_string(), 422, "/geometry/holes/0"),
        ("hole crossing outer", "application/json", json!({"geometry": {"type":"polygon","outer": sq, "holes": [[[5,5],[15,5],[15,6],[5,6]]]}}).to_string(), 422, "/geometry/"),
        ("two holes overlapping", "application/json", json!({"geometry": {"type":"polygon","outer": sq, "holes": [big_hole, [[1.5,1.5],[3,1.5],[3,3],[1.5,3]]]}}).to_string(), 422, "/geometry/holes/"),
        ("feature outside", "application/json", json!({"geometry": {"type":"polygon","outer": sq, "features": [[[12,1],[13,2]]]}}).to_string(), 422, "/geometry/features/0"),
        ("features crossing", "application/json", json!({"geometry": {"type":"polygon","outer": sq, "features": [[[2,2],[8,8]],[[2,8],[8,2]]]}}).to_string(), 422, "/geometry/features/"),
        ("triangle index out of range", "application/json", tri_mesh(json!([[0,1,2],[0,2,9]])).to_string(), 422, "/geometry/triangles/1/2"),
        ("non-manifold triangle mesh", "application/json", tri_mesh(json!([[0,1,2],[0,2,3],[0,4,1],[1,0,3]])).to_string(), 422, "/geometry/triangles/"),
        ("steps wrong vertex count", "application/json", json!({"geometry": {"type":"triangles","vertices": [[0,0],[1,0],[0,1]], "triangles": [[0,1,2]]}, "steps": [[[0,0],[1,0]]]}).to_string(), 422, "/steps/0"),
        ("step with inverted triangle", "application/json", json!({"geometry": {"type":"triangles","vertices": [[0,0],[1,0],[0,1]], "triangles": [[0,1,2]]}, "steps": [[[0,0],[1,0],[0,1]], [[0,0],[1,0],[2,-1]]]}).to_string(), 422, "/steps/1"),
        ("target_edge_length <= 0", "application/json", json!({"geometry": {"type":"polygon","outer": sq}, "options": {"target_edge_length": 0}}).to_string(), 422, "/options/target_edge_length"),
        ("negative target_edge_length", "application/json", json!({"geometry": {"type":"polygon","outer": sq}, "options": {"target_edge_length": -1}}).to_string(), 422, "/options/target_edge_length"),
        ("NaN-like string", "application/json", "{\"geometry\":{\"type\":\"polygon\",\"outer\":[[0,0],[\"NaN\",0],[1,1]]}}".into(), 422, "/geometry/outer/1"),
        ("Infinity literal", "application/json", "{\"geometry\":{\"type\":\"polygon\",\"outer\":[[0,0],[Infinity,0],[1,1]]}}".into(), 400, ""),
        ("output above max_quads", "application/json", json!({"geometry": {"type":"polygon","outer": sq}, "options": {"target_edge_length": 0.001}}).to_string(), 422, "/options/target_edge_length"),
        ("unknown option", "application/json", json!({"geometry": {"type":"polygon","outer": sq}, "options": {"target_edge_lenght": 1}}).to_string(), 422, "/options"),
        ("unknown top-level field", "application/json", json!({"geometry": {"type":"polygon","outer": sq}, "stepz": []}).to_string(), 422, ""),
        ("unknown geometry type", "application/json", json!({"geometry": {"type":"circle","r": 1}}).to_string(), 422, "/geometry"),
        ("polygon steps wrong point count", "application/json", json!({"geometry": {"type":"polygon","outer": sq}, "steps": [[[0,0],[10,0],[10,10]]]}).to_string(), 422, "/steps/0"),
        ("corner angle out of range", "application/json", json!({"geometry": {"type":"polygon","outer": sq}, "options": {"corner_angle_deg": 200}}).to_string(), 422, "/options/corner_angle_deg"),
    ];
    let small = app_with(quadmesh::service::Config {
        max_body_bytes: 4096,
        ..Default::default()
    });
    let app = app();
    let mut failures = Vec::new();
    for (name, ct, body, status, ptr) in &rows {
        let req = Request::post("/quadmesh")
            .header("content-type", *ct)
            .body(Body::from(body.clone()))
            .expect("req");
        let a = send(&app, req).await;
        let j = a.json();
        let ok_status = a.status.as_u16() == *status;
        let ok_type = a.header("content-type").as_deref() == Some("application/problem+json");
        let pointer = j["errors"][0]["pointer"].as_str().unwrap_or("").to_string();
        let ok_ptr = pointer.starts_with(ptr);
        let ok_shape = j["type"].is_string()
            && j["title"].is_string()
            && j["status"] == *status
            && j["detail"].is_string();
        if !(ok_status && ok_type && ok_ptr && ok_shape) {
            failures.push(format!(
                "{name}: got {} {} pointer '{pointer}' body {}",
                a.status,
                a.header("content-type").unwrap_or_default(),
                j
            ));
        }
    }
    // body too large (a 4 KiB limit)
    let big = json!({"geometry": {"type":"polygon","outer": (0..400).map(|i| { let a = i as f64 * 0.0157; json!([a.cos(), a.sin()]) }).collect::<Vec<_>>()}}).to_string();
    let a = post(&small, "/quadmesh", big).await;
    if a.status != StatusCode::PAYLOAD_TOO_LARGE
        || a.header("content-type").as_deref() != Some("application/problem+json")
    {
        failures.push(format!("body too large: got {}", a.status));
    }
    assert!(
        failures.is_empty(),
        "bad-input rows failed:\n{}",
        failures.join("\n")
    );
}

/// Reproducibility: the same request with the same seed gives the same mesh, vertex for vertex (shapes that go
/// through the variants, boundary re-runs, chord splits and a seeded dipole search).
#[tokio::test]
async fn the_same_request_and_seed_give_the_same_mesh() {
    let app = app();
    for name in ["bracket", "seal_glazing", "plate_holes", "star5_tip20"] {
        let mut req: Value = serde_json::from_str(&shape(name)).expect("json");
        req["options"]["seed"] = json!(7);
        let mesh = |a: &common::Answer| {
            let j = a.json();
            (
                j["vertices"].clone(),
                j["quads"].clone(),
                j["diagnostics"]["algorithm"].clone(),
            )
        };
        let first = post(&app, "/quadmesh", req.to_string()).await;
        let second = post(&app, "/quadmesh", req.to_string()).await;
        assert_eq!(first.status, StatusCode::OK, "{name}");
        assert_eq!(second.status, StatusCode::OK, "{name}");
        let (a, b) = (mesh(&first), mesh(&second));
        assert!(
            a.1.as_array().is_some_and(|q| !q.is_empty()),
            "{name}: no quads"
        );
        assert_eq!(a.2, "quadcover", "{name}");
        assert!(a == b, "{name}: two answers to the same request differ");
    }
}

#[tokio::test]
async fn every_shared_shape_meshes_with_tri_split() {
    let app = app();
    for name in shape_names() {
        let mut req: Value = serde_json::from_str(&shape(&name)).expect("json");
        req["options"]["algorithm"] = json!("tri-split");
        let a = post(&app, "/quadmesh", req.to_string()).await;
        assert_eq!(
            a.status,
            StatusCode::OK,
            "{name}: {}",
            String::from_utf8_lossy(&a.body)
        );
        let j = a.json();
        let q = &j["quality"];
        assert_eq!(q["inverted"], 0, "{name}");
        assert_eq!(q["flat"], 0, "{name}");
        assert!(
            q["min_scaled_jacobian"].as_f64().unwrap_or(-1.0) > 0.0,
            "{name}"
        );
        assert!(
            q["boundary_hausdorff_rel"].as_f64().unwrap_or(1.0) < 1e-9,
            "{name}: {}",
            q["boundary_hausdorff_rel"]
        );
        // every input vertex of a loop (all corners among them) is a quad vertex: tri-split keeps them all
        let verts: Vec<(f64, f64)> = j["vertices"]
            .as_array()
            .expect("v")
            .iter()
            .map(|p| {
                (
                    p[0].as_f64().unwrap_or(f64::NAN),
                    p[1].as_f64().unwrap_or(f64::NAN),
                )
            })
            .collect();
        let g = &req["geometry"];
        let mut loops = vec![g["outer"].clone()];
        loops.extend(g["holes"].as_array().cloned().unwrap_or_default());
        let nl = loops.len();
        for (k, l) in loops.iter().enumerate() {
            let chain: Vec<usize> = j["boundary"][k]
                .as_array()
                .expect("chain")
                .iter()
                .filter_map(|v| v.as_u64())
                .map(|v| v as usize)
                .collect();
            let on_chain: std::collections::HashSet<(u64, u64)> = chain
                .iter()
                .map(|&i| (verts[i].0.to_bits(), verts[i].1.to_bits()))
                .collect();
            for p in l.as_array().expect("loop") {
                let key = (
                    p[0].as_f64().unwrap_or(f64::NAN).to_bits(),
                    p[1].as_f64().unwrap_or(f64::NAN).to_bits(),
                );
                let near = on_chain.contains(&key)
                    || chain.iter().any(|&i| {
                        (verts[i].0 - p[0].as_f64().unwrap_or(0.0)).abs()
                            < 1e-9 * (1.0 + verts[i].0.abs())
                            && (verts[i].1 - p[1].as_f64().unwrap_or(0.0)).abs()
                                < 1e-9 * (1.0 + verts[i].1.abs())
                    });
                assert!(
                    near,
                    "{name}: input vertex {p} of loop {k} is not on the quad boundary chain"
                );
            }
        }
        assert_eq!(
            j["boundary"].as_array().map(|b| b.len()),
            Some(nl + g["features"].as_array().map_or(0, |f| f.len())),
            "{name}"
        );
    }
}

/// Every shared shape with the default algorithm: a valid all-quad mesh, corners kept, the algorithm reported
/// honestly (a tri-split answer always carries its fallback reason); every shape meshes with quadcover without
/// fallback, with its boundary within 0.05 h and (but for slit_plate and seal_door_bulb, whose thin parts need
/// smaller quads) a quad count within ±25 % of area / h².
#[tokio::test]
async fn every_shared_shape_meshes_with_the_default_algorithm() {
    let app = app();
    let mut quadcover = Vec::new();
    let mut fallback = Vec::new();
    let mut off = Vec::new();
    for name in shape_names() {
        let a = post(&app, "/quadmesh", shape(&name)).await;
        assert_eq!(
            a.status,
            StatusCode::OK,
            "{name}: {}",
            String::from_utf8_lossy(&a.body)
        );
        let j = a.json();
        let q = &j["quality"];
        let d = &j["diagnostics"];
        assert_eq!(q["inverted"], 0, "{name}");
        assert_eq!(q["flat"], 0, "{name}");
        assert!(
            q["min_scaled_jacobian"].as_f64().unwrap_or(-1.0) > 0.0,
            "{name}"
        );
        assert_eq!(d["requested_algorithm"], "quadcover");
        assert_eq!(
            a.header("x-quadmesh-algorithm").as_deref(),
            d["algorithm"].as_str()
        );
        match d["algorithm"].as_str() {
            Some("quadcover") => {
                assert!(d.get("fallback_reason").is_none(), "{name}");
                assert_eq!(d["field"]["poincare_hopf"], true, "{name}");
                let hd = q["boundary_hausdorff_rel"].as_f64().unwrap_or(1.0);
                assert!(hd <= 0.25, "{name}");
                if hd > 0.05 {
                    off.push(format!("{name} {hd:.3}"));
                }
                let req: serde_json::Value = serde_json::from_str(&shape(&name)).expect("json");
                let ratio = quads_per_area(&j, &req);
                if name != "slit_plate" && name != "seal_door_bulb" {
                    assert!(
                        (0.75..=1.25).contains(&ratio),
                        "{name}: {ratio:.2} quads per area / h²"
                    );
                }
                quadcover.push(name.clone());
            }
            Some("tri-split") => {
                assert!(
                    d["fallback_reason"].as_str().is_some_and(|r| !r.is_empty()),
                    "{name}"
                );
                assert!(a.header("x-quadmesh-fallback").is_some(), "{name}");
                fallback.push(format!("{name}: {}", d["fallback_reason"]));
            }
            other => panic!("{name}: algorithm {other:?}"),
        }
        // every input corner (found here from the request's loops) is a quad vertex on its loop's boundary
        // chain, and diagnostics.corners counts exactly those
        let req: Value = serde_json::from_str(&shape(&name)).expect("json");
        let corners = loop_corners(&req);
        assert_eq!(
            d["corners"].as_u64(),
            Some(corners.iter().map(|c| c.len() as u64).sum()),
            "{name}: diagnostics.corners against the request's corners {corners:?}"
        );
        let verts = answer_vertices(&j);
        let in_quads: std::collections::HashSet<u64> = j["quads"]
            .as_array()
            .into_iter()
            .flatten()
            .flat_map(|q| q.as_array().cloned().unwrap_or_default())
            .filter_map(|v| v.as_u64())
            .collect();
        let tol = 1e-9 * extent(&req);
        for (k, loop_corners) in corners.iter().enumerate() {
            let chain: Vec<u64> = j["boundary"][k]
                .as_array()
                .into_iter()
                .flatten()
                .filter_map(|v| v.as_u64())
                .collect();
            for c in loop_corners {
                let hit = chain.iter().any(|&v| {
                    let p = verts[v as usize];
                    in_quads.contains(&v) && (p[0] - c[0]).hypot(p[1] - c[1]) <= tol
                });
                assert!(
                    hit,
                    "{name}: the corner {c:?} of loop {k} is no quad vertex of its boundary chain"
                );
            }
        }
    }
    eprintln!(
        "quadcover: {} / {}; fallbacks:\n{}",
        quadcover.len(),
        quadcover.len() + fallback.len(),
        fallback.join("\n")
    );
    assert!(fallback.is_empty(), "fallbacks: {fallback:?}");
    assert!(off.is_empty(), "boundary more than 0.05 h off: {off:?}");
}

/// Per loop of a polygon request (outer, then holes), its corners: the points where the loop turns by more than
/// `corner_angle_deg` (default 30°) + 1e-3°, as the README defines them (the shared shapes have no features).
fn loop_corners(request: &Value) -> Vec<Vec<[f64; 2]>> {
    let thr = (request["options"]["corner_angle_deg"]
        .as_f64()
        .unwrap_or(30.0)
        + 1e-3)
        .to_radians();
    let g = &request["geometry"];
    let mut loops = vec![g["outer"].clone()];
    loops.extend(g["holes"].as_array().cloned().unwrap_or_default());
    loops
        .iter()
        .map(|l| {
            let p: Vec<[f64; 2]> = serde_json::from_value(l.clone()).expect("loop");
            let m = p.len();
            (0..m)
                .filter(|&i| {
                    let (a, b, c) = (p[(i + m - 1) % m], p[i], p[(i + 1) % m]);
                    let (u, w) = ([b[0] - a[0], b[1] - a[1]], [c[0] - b[0], c[1] - b[1]]);
                    let turn = (u[0] * w[1] - u[1] * w[0]).atan2(u[0] * w[0] + u[1] * w[1]);
                    turn.abs() > thr
                })
                .map(|i| p[i])
                .collect()
        })
        .collect()
}

/// The largest absolute coordinate of a polygon request's outer loop (at least 1).
fn extent(request: &Value) -> f64 {
    let p: Vec<[f64; 2]> =
        serde_json::from_value(request["geometry"]["outer"].clone()).expect("outer");
    p.iter().flatten().fold(1.0, |m: f64, x| m.max(x.abs()))
}

fn answer_vertices(answer: &Value) -> Vec<[f64; 2]> {
    serde_json::from_value(answer["vertices"].clone()).expect("vertices")
}

/// Quad count over area / h² of an answer (area: the quads' own, h: the request's target edge length).
fn quads_per_area(answer: &serde_json::Value, request: &serde_json::Value) -> f64 {
    let h = request["options"]["target_edge_length"]
        .as_f64()
        .unwrap_or(f64::NAN);
    let v: Vec<[f64; 2]> = answer["vertices"]
        .as_array()
        .map(|a| {
            a.iter()
                .map(|p| [p[0].as_f64().unwrap_or(0.0), p[1].as_f64().unwrap_or(0.0)])
                .collect()
        })
        .unwrap_or_default();
    let quads = answer["quads"].as_array().cloned().unwrap_or_default();
    let area: f64 = quads
        .iter()
        .map(|q| {
            let i: Vec<usize> = (0..4)
                .map(|k| q[k].as_u64().unwrap_or(0) as usize)
                .collect();
            (0..4)
                .map(|k| {
                    let (a, b) = (v[i[k]], v[i[(k + 1) % 4]]);
                    a[0] * b[1] - a[1] * b[0]
                })
                .sum::<f64>()
                / 2.0
        })
        .sum();
    quads.len() as f64 / (area / (h * h))
}

#[tokio::test]
async fn svg_layers_field_and_uv() {
    let app = app();
    let a = post(
        &app,
        "/quadmesh?format=svg&layers=mesh,field,uv",
        shape("l_shape"),
    )
    .await;
    assert_eq!(a.status, StatusCode::OK);
    let svg = String::from_utf8_lossy(&a.body).to_string();
    for id in [
        "id=\"quads\"",
        "id=\"crosses\"",
        "id=\"triangulation\"",
        "id=\"singularities\"",
        "id=\"uv-u\"",
        "id=\"uv-v\"",
    ] {
        assert!(svg.contains(id), "missing {id}");
    }
    let a = post(&app, "/quadmesh?format=svg&layers=bogus", shape("l_shape")).await;
    assert_eq!(a.status, StatusCode::UNPROCESSABLE_ENTITY);
    let j = a.json();
    assert_eq!(j["errors"][0]["parameter"], "layers", "{j}");
    assert!(j["errors"][0].get("pointer").is_none(), "{j}");
    assert!(
        j["detail"]
            .as_str()
            .is_some_and(|d| d.starts_with("?layers=: unknown layer 'bogus'")),
        "{j}"
    );
}

#[tokio::test]
async fn unknown_routes_and_methods_answer_problem_json() {
    let app = app();
    let a = send(
        &app,
        Request::get("/nowhere").body(Body::empty()).expect("req"),
    )
    .await;
    assert_eq!(a.status, StatusCode::NOT_FOUND);
    assert_eq!(
        a.header("content-type").as_deref(),
        Some("application/problem+json")
    );
    assert_eq!(a.json()["type"], "/problems/not-found");
    assert_eq!(a.json()["status"], 404);
    let a = send(
        &app,
        Request::get("/quadmesh").body(Body::empty()).expect("req"),
    )
    .await;
    assert_eq!(a.status, StatusCode::METHOD_NOT_ALLOWED);
    assert_eq!(
        a.header("content-type").as_deref(),
        Some("application/problem+json")
    );
    assert_eq!(a.json()["type"], "/problems/method-not-allowed");
    assert!(
        a.header("allow").is_some_and(|v| v.contains("POST")),
        "{:?}",
        a.headers
    );
    let a = send(
        &app,
        Request::delete("/healthz")
            .body(Body::empty())
            .expect("req"),
    )
    .await;
    assert_eq!(a.status, StatusCode::METHOD_NOT_ALLOWED);
    assert_eq!(a.json()["type"], "/problems/method-not-allowed");
}

#[tokio::test]
async fn a_whole_body_problem_has_no_empty_pointer_in_its_detail() {
    let app = app();
    let req = Request::post("/quadmesh")
        .header("content-type", "text/plain")
        .body(Body::from(square_req().to_string()))
        .expect("req");
    let a = send(&app, req).await;
    assert_eq!(a.status, StatusCode::UNSUPPORTED_MEDIA_TYPE);
    assert_eq!(
        a.json()["detail"],
        "the Content-Type must be application/json"
    );
}
