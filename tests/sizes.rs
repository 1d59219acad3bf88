//! Size control (`options.sizes`, issue #15): local sizes along a curve and around a point, through the router and
//! the CLI. Each meshed case asserts a valid quadcover mesh (no fallback, boundary within 0.05 h), the mean edge
//! length of the quads at the refined place within ±30 % of the size asked for, far away within ±30 % of h, and a
//! graded transition (the edge length ratio of quads sharing an edge bounded).

mod common;
use common::*;
use serde_json::{json, Value};

/// The quads of an answer with their mean edge length and centroid.
struct Quads {
    verts: Vec<[f64; 2]>,
    quads: Vec<[usize; 4]>,
}

impl Quads {
    fn of(j: &Value) -> Quads {
        Quads {
            verts: serde_json::from_value(j["vertices"].clone()).expect("vertices"),
            quads: serde_json::from_value(j["quads"].clone()).expect("quads"),
        }
    }
    fn edge(&self, q: usize) -> f64 {
        let v = |k: usize| self.verts[self.quads[q][k % 4]];
        (0..4)
            .map(|k| (v(k + 1)[0] - v(k)[0]).hypot(v(k + 1)[1] - v(k)[1]))
            .sum::<f64>()
            / 4.0
    }
    fn centroid(&self, q: usize) -> [f64; 2] {
        let mut c = [0.0, 0.0];
        for &v in &self.quads[q] {
            c[0] += self.verts[v][0] / 4.0;
            c[1] += self.verts[v][1] / 4.0;
        }
        c
    }
    /// Mean edge length of the quads `pick` selects, and how many.
    fn mean_edge(&self, pick: impl Fn(usize) -> bool) -> (f64, usize) {
        let sel: Vec<usize> = (0..self.quads.len()).filter(|&q| pick(q)).collect();
        let sum: f64 = sel.iter().map(|&q| self.edge(q)).sum();
        (sum / sel.len().max(1) as f64, sel.len())
    }
    /// The largest ratio of mean edge lengths of two quads sharing an edge.
    fn max_neighbour_ratio(&self) -> f64 {
        let mut by_edge: std::collections::HashMap<(usize, usize), usize> = Default::default();
        let mut worst: f64 = 1.0;
        for (q, quad) in self.quads.iter().enumerate() {
            for k in 0..4 {
                let (a, b) = (quad[k], quad[(k + 1) % 4]);
                if let Some(&o) = by_edge.get(&(b, a)) {
                    let (x, y) = (self.edge(q), self.edge(o));
                    worst = worst.max(x.max(y) / x.min(y));
                }
                by_edge.insert((a, b), q);
            }
        }
        worst
    }
}

fn dist_to_polyline(p: [f64; 2], pts: &[[f64; 2]]) -> f64 {
    (0..pts.len())
        .map(|i| {
            let (a, b) = (pts[i], pts[(i + 1) % pts.len()]);
            let (ex, ey) = (b[0] - a[0], b[1] - a[1]);
            let t =
                (((p[0] - a[0]) * ex + (p[1] - a[1]) * ey) / (ex * ex + ey * ey)).clamp(0.0, 1.0);
            (p[0] - a[0] - t * ex).hypot(p[1] - a[1] - t * ey)
        })
        .fold(f64::INFINITY, f64::min)
}

/// Asserts a quadcover answer without fallback, on the boundary within 0.05 h.
fn assert_valid_quadcover(name: &str, j: &Value) {
    let (q, d) = (&j["quality"], &j["diagnostics"]);
    assert_eq!(
        d["algorithm"], "quadcover",
        "{name}: {}",
        d["fallback_reason"]
    );
    assert!(d.get("fallback_reason").is_none(), "{name}");
    assert_eq!(q["inverted"], 0, "{name}");
    assert_eq!(q["flat"], 0, "{name}");
    let hd = q["boundary_hausdorff_rel"].as_f64().unwrap_or(1.0);
    assert!(hd <= 0.05, "{name}: boundary {hd:.3} h off");
}

fn within(name: &str, what: &str, got: f64, want: f64) {
    eprintln!(
        "{name}: {what} mean edge {got:.4} (asked {want:.4}, ratio {:.2})",
        got / want
    );
    assert!(
        (0.7 * want..=1.3 * want).contains(&got),
        "{name}: {what} mean edge {got:.4}, asked {want:.4}"
    );
}

/// Largest ratio of mean edge lengths of two quads sharing an edge in a refined mesh below, per case: the measured
/// figure and a margin of about 0.05. Measured: plate_holes 1.85 (1.74 without sizes), the seal lip 1.78 (1.43
/// without); a grading of 0.6 instead of the default 0.3 gives 3.92 and 1.95, so a transition twice as steep fails
/// both bounds (the unrefined meshes' own largest ratios come from their irregular vertices, not from a size
/// change, and sit below the bounds).
const MAX_NEIGHBOUR_RATIO_PLATE: f64 = 1.9;
const MAX_NEIGHBOUR_RATIO_SEAL: f64 = 1.85;

/// One refined case: the request without and with its sizes, the refined place, the size asked for.
struct Case {
    name: &'static str,
    /// The largest neighbour edge ratio the refined mesh may have.
    max_ratio: f64,
    request: Value,
    sizes: Value,
    size: f64,
    /// Whether a quad is at the refined place (given the answer and the quad).
    near: fn(&Value, &Quads, usize) -> bool,
    /// Whether a quad is far from it (beyond its graded ring).
    far: fn(&Value, &Quads, usize) -> bool,
}

/// Meshes a case with and without its sizes; returns (near mean edge without, near with, far with, h, neighbour
/// ratio with), after asserting valid quadcover answers.
async fn measure(c: &Case) -> (f64, f64, f64, f64, f64) {
    let app = app();
    let h = c.request["options"]["target_edge_length"]
        .as_f64()
        .expect("h");
    let plain = post(&app, "/quadmesh", c.request.to_string())
        .await
        .ok_json();
    let mut r = c.request.clone();
    r["options"]["sizes"] = c.sizes.clone();
    let j = post(&app, "/quadmesh", r.to_string()).await.ok_json();
    assert_valid_quadcover(c.name, &plain);
    assert_valid_quadcover(c.name, &j);
    let (q0, q) = (Quads::of(&plain), Quads::of(&j));
    let (near0, _) = q0.mean_edge(|k| (c.near)(&plain, &q0, k));
    let (near, n_near) = q.mean_edge(|k| (c.near)(&j, &q, k));
    let (far, n_far) = q.mean_edge(|k| (c.far)(&j, &q, k));
    let (ratio, ratio0) = (q.max_neighbour_ratio(), q0.max_neighbour_ratio());
    eprintln!(
        "{}: asked {:.4} (h {h}): near {near:.4} over {n_near} quads (without sizes {near0:.4}, ratio to asked {:.2}), far {far:.4} over {n_far} quads (ratio to h {:.2}), largest neighbour edge ratio {ratio:.2} (without sizes {ratio0:.2}), quads {} -> {}",
        c.name,
        c.size,
        near / c.size,
        far / h,
        q0.quads.len(),
        q.quads.len()
    );
    (near0, near, far, h, ratio)
}

/// plate_holes with its first hole (r = 12 at (30, 30)) refined to h/4 (`radius`: None for the default, h along a
/// curve): quads on the hole's boundary chain.
fn plate_holes_case(radius: Option<f64>) -> Case {
    let request: Value = serde_json::from_str(&shape("plate_holes")).expect("json");
    let h = request["options"]["target_edge_length"]
        .as_f64()
        .expect("h");
    fn near(j: &Value, q: &Quads, k: usize) -> bool {
        let chain: Vec<usize> = serde_json::from_value(j["boundary"][1].clone()).expect("chain");
        q.quads[k].iter().any(|v| chain.contains(v))
    }
    fn far(_: &Value, q: &Quads, k: usize) -> bool {
        let r: Value = serde_json::from_str(&shape("plate_holes")).expect("json");
        let holes: Vec<Vec<[f64; 2]>> =
            serde_json::from_value(r["geometry"]["holes"].clone()).expect("holes");
        let (h, c) = (3.0, q.centroid(k));
        // beyond the radius (at most h), the graded ring (h − s)/0.3 and one h more, 2 h from the other holes' own
        // refinement
        dist_to_polyline(c, &holes[0]) > h + (h - h / 4.0) / 0.3 + h
            && holes[1..].iter().all(|o| dist_to_polyline(c, o) > 2.0 * h)
    }
    Case {
        name: "plate_holes",
        max_ratio: MAX_NEIGHBOUR_RATIO_PLATE,
        request,
        sizes: match radius {
            None => json!([{"curve": "hole_1", "size": h / 4.0}]),
            Some(r) => json!([{"curve": "hole_1", "size": h / 4.0, "radius": r}]),
        },
        size: h / 4.0,
        near,
        far,
    }
}

const LIP_TIP: [f64; 2] = [9.55, 0.52];
const LIP_RADIUS: f64 = 0.3;

/// seal_radial_lip with its sealing edge — the rounded lip tip on the shaft, a part of the outer loop — refined to
/// h/4 by a point size whose radius covers the tip (a curve size would refine the whole outer loop, which is all of
/// this thin seal's boundary); far: the seal's body (y > 5), away from the lip.
fn seal_case() -> Case {
    let request: Value = serde_json::from_str(&shape("seal_radial_lip")).expect("json");
    let h = request["options"]["target_edge_length"]
        .as_f64()
        .expect("h");
    fn near(_: &Value, q: &Quads, k: usize) -> bool {
        let c = q.centroid(k);
        (c[0] - LIP_TIP[0]).hypot(c[1] - LIP_TIP[1]) <= LIP_RADIUS
    }
    fn far(_: &Value, q: &Quads, k: usize) -> bool {
        q.centroid(k)[1] > 5.0
    }
    Case {
        name: "seal_radial_lip",
        max_ratio: MAX_NEIGHBOUR_RATIO_SEAL,
        request,
        sizes: json!([{"at": LIP_TIP, "size": h / 4.0, "radius": LIP_RADIUS}]),
        size: h / 4.0,
        near,
        far,
    }
}

/// plate_holes at h/4 on hole_1 (the default radius h), and the seal lip at h/4 within 0.3 of its tip: valid quadcover meshes on
/// the boundary, the quads at the refined place within ±30 % of the size asked for, far away within ±30 % of h,
/// neighbours graded.
#[tokio::test]
async fn refined_curve_and_point_follow_the_size_asked() {
    for c in [plate_holes_case(None), seal_case()] {
        let (near0, near, far, h, ratio) = measure(&c).await;
        assert!(
            near < near0,
            "{}: near {near:.4}, without sizes {near0:.4}",
            c.name
        );
        within(c.name, "near", near, c.size);
        within(c.name, "far away", far, h);
        assert!(
            ratio <= c.max_ratio,
            "{}: neighbour ratio {ratio:.2}, above {}",
            c.name,
            c.max_ratio
        );
    }
}

/// Known gap: a curve size with an explicit radius 0 on a boundary loop is spread out on the loop itself
/// (plate_holes at h/4 on hole_1: 1.21 instead of 0.75; hence the default radius h along curves). The size grows
/// right from the loop, so the connection's holonomy (the singularities the size change needs) falls on the held
/// boundary triangles instead of inside the domain.
#[tokio::test]
#[ignore = "known gap: a curve size with radius 0 is followed at about 1.6 times the size asked"]
async fn a_boundary_curve_size_with_radius_0_is_within_30_percent() {
    let c = plate_holes_case(Some(0.0));
    let (_, near, _, _, _) = measure(&c).await;
    within(c.name, "near", near, c.size);
}

fn square(sizes: Value) -> Value {
    json!({
        "geometry": {"type": "polygon", "outer": [[0, 0], [10, 0], [10, 10], [0, 10]]},
        "options": {"target_edge_length": 1.0, "sizes": sizes}
    })
}

/// Bad entries are 422 with the pointer of the entry's field; an unknown curve names the curves that exist; sizes
/// the quad limit cannot hold are `output-too-large` at `/options/sizes` (the estimate counts them).
#[tokio::test]
async fn bad_sizes_are_named() {
    let app = app();
    for (sizes, pointer, kind, says) in [
        (
            json!([{"curve": "hole_3", "size": 0.5}]),
            "/options/sizes/0/curve",
            "invalid-request",
            "outer",
        ),
        (
            json!([{"at": [5, 5], "size": 0.01}]),
            "/options/sizes/0/size",
            "invalid-request",
            "smallest",
        ),
        (
            json!([{"at": [5, 5], "size": -1}]),
            "/options/sizes/0/size",
            "invalid-request",
            "positive",
        ),
        (
            json!([{"at": [5, 5], "size": 0.5, "bogus": 1}]),
            "/options/sizes/0/bogus",
            "invalid-request",
            "bogus",
        ),
        (
            json!([{"at": [5, 5], "size": 0.5}, {"at": [5, 5], "size": 0.1, "radius": 3}]),
            "/options/sizes",
            "output-too-large",
            "max_quads",
        ),
    ] {
        // max_quads 1000: the square alone is 100 quads, the second point about 3000 more
        let mut r = square(sizes.clone());
        r["options"]["max_quads"] = json!(1000);
        let a = post(&app, "/quadmesh", r.to_string()).await;
        assert_eq!(a.status.as_u16(), 422, "{sizes}");
        let p = a.json();
        assert_eq!(p["type"], format!("/problems/{kind}"), "{sizes}: {p}");
        assert_eq!(p["errors"][0]["pointer"], pointer, "{sizes}: {p}");
        assert!(
            p["detail"].as_str().is_some_and(|d| d.contains(says)),
            "{sizes}: {p}"
        );
    }
}

/// A point outside the domain still refines the part of its graded ring inside; without sizes the answer is the
/// same as with an empty list.
#[tokio::test]
async fn a_point_outside_grades_inside_and_an_empty_list_changes_nothing() {
    let app = app();
    let j = post(
        &app,
        "/quadmesh",
        square(json!([{"at": [-1, 5], "size": 0.25, "radius": 1.5}])).to_string(),
    )
    .await
    .ok_json();
    assert_valid_quadcover("square", &j);
    let q = Quads::of(&j);
    let (near, _) = q.mean_edge(|k| q.centroid(k)[0] < 0.5);
    let (far, _) = q.mean_edge(|k| q.centroid(k)[0] > 5.0);
    assert!(
        near < 0.75 * far && far > 0.7,
        "near {near:.3}, far {far:.3}"
    );
    let plain = post(&app, "/quadmesh", square(Value::Null).to_string())
        .await
        .ok_json();
    let empty = post(&app, "/quadmesh", square(json!([])).to_string())
        .await
        .ok_json();
    assert_eq!(plain["vertices"], empty["vertices"]);
    assert_eq!(plain["quads"], empty["quads"]);
}

/// The CLI reads the same request: a size entry meshes, an unknown curve is the problem JSON on stderr, exit 2.
#[test]
fn cli_reads_sizes() {
    let bin = env!("CARGO_BIN_EXE_quadmesh");
    let dir = std::env::temp_dir().join(format!("quadmesh-sizes-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let good = dir.join("good.json");
    let bad = dir.join("bad.json");
    std::fs::write(
        &good,
        square(json!([{"at": [5, 5], "size": 0.4, "radius": 1}])).to_string(),
    )
    .expect("write");
    std::fs::write(
        &bad,
        square(json!([{"curve": "feature_1", "size": 0.4}])).to_string(),
    )
    .expect("write");
    let o = std::process::Command::new(bin)
        .arg("mesh")
        .arg(&good)
        .output()
        .expect("run");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let j: Value = serde_json::from_slice(&o.stdout).expect("answer");
    assert_valid_quadcover("cli square", &j);
    let o = std::process::Command::new(bin)
        .arg("mesh")
        .arg(&bad)
        .output()
        .expect("run");
    assert_eq!(o.status.code(), Some(2));
    let p: Value = serde_json::from_slice(&o.stderr).expect("problem json");
    assert_eq!(p["errors"][0]["pointer"], "/options/sizes/0/curve");
    let _ = std::fs::remove_dir_all(&dir);
}

#[tokio::test]
async fn a_target_edge_length_far_above_the_part_is_clamped_to_what_it_allows() {
    let app = app();
    // the L-shape's mean width is 2·area / perimeter = 2·7500 / 400 = 37.5: a third of it is 12.5
    let body = json!({
        "geometry": {"type": "polygon",
                     "outer": [[0, 0], [100, 0], [100, 50], [50, 50], [50, 100], [0, 100]]},
        "options": {"target_edge_length": 10000.0}
    });
    let j = post(&app, "/quadmesh", body.to_string()).await.ok_json();
    let d = &j["diagnostics"];
    assert_eq!(d["algorithm"], "quadcover", "{}", d["fallback_reason"]);
    assert_eq!(d["target_edge_length_asked"], 10000.0);
    let h = d["target_edge_length"].as_f64().expect("h");
    assert!((h - 12.5).abs() < 1e-9, "clamped to {h}");
    let quads = j["quads"].as_array().expect("quads").len() as f64;
    let density = quads / (7500.0 / (h * h));
    assert!(
        (0.75..=1.3).contains(&density),
        "{quads} quads: {density:.2} area/h²"
    );
    // an h the part allows is kept, and the answer does not mention a clamp
    let body = json!({
        "geometry": {"type": "polygon",
                     "outer": [[0, 0], [100, 0], [100, 50], [50, 50], [50, 100], [0, 100]]},
        "options": {"target_edge_length": 10.0}
    });
    let j = post(&app, "/quadmesh", body.to_string()).await.ok_json();
    assert_eq!(j["diagnostics"]["target_edge_length"], 10.0);
    assert!(j["diagnostics"].get("target_edge_length_asked").is_none());
}
