//! `quadmesh loop` with a stand-in solver (tests/data/loop/fake_solver.sh writes a ccx-like `.dat` from a fixed
//! displacement field), so the plumbing is tested without CalculiX: iteration directories, the prepared deck,
//! reading the increments, judging them, the steps handed to the next mesh, report.json and the exit codes.
//! CI runs the loop with CalculiX itself on tests/data/loop's seal cases.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const REQUEST: &str = r#"{"name": "strip", "geometry": {"type": "polygon",
    "outer": [[0, 0], [10, 0], [10, 5], [0, 5]]}, "options": {"target_edge_length": 1.0}}"#;
const DECK: &str =
    "*INCLUDE, INPUT=mesh.inp\n*MATERIAL, NAME=rubber\n*HYPERELASTIC, NEO HOOKE\n0.862, 0.12\n\
    *SOLID SECTION, ELSET=all, MATERIAL=rubber\n1.\n*STEP, NLGEOM\n*STATIC\n0.25, 1.\n*END STEP\n";

fn work(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("quadmesh-loop-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    std::fs::write(d.join("request.json"), REQUEST).expect("request");
    std::fs::write(d.join("deck.inp"), DECK).expect("deck");
    d
}

fn solver(mode: &str) -> String {
    let s = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/loop/fake_solver.sh");
    format!("sh {} {mode}", s.display())
}

fn run_loop(d: &Path, mode: &str, extra: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_quadmesh"))
        .arg("loop")
        .arg(d.join("request.json"))
        .arg("--analysis")
        .arg(d.join("deck.inp"))
        .arg("--out")
        .arg(d.join("out"))
        .arg("--solver")
        .arg(solver(mode))
        .args(extra)
        .output()
        .expect("run quadmesh loop")
}

fn json(p: &Path) -> Value {
    serde_json::from_slice(&std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display())))
        .expect("JSON")
}

#[test]
fn a_gentle_load_passes_at_the_first_mesh() {
    let d = work("gentle");
    let o = run_loop(&d, "gentle", &[]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(0), "{err}");
    assert!(err.contains("iter_0:") && err.contains("PASS"), "{err}");
    let r = json(&d.join("out/report.json"));
    assert_eq!(r["completed"], true, "{r}");
    assert_eq!(r["final"], "iter_0");
    let it = &r["iterations"][0];
    assert_eq!(r["iterations"].as_array().map(Vec::len), Some(1));
    assert_eq!(it["increments"], 4);
    assert_eq!(it["fraction"], 1.0);
    assert_eq!(it["solver_finished"], true);
    assert_eq!(it["mesh_steps"], 0);
    assert!(it["worst_sj"].as_f64().is_some_and(|w| w >= 0.3), "{it}");
    assert!(it["quads"].as_u64().is_some_and(|q| q > 20), "{it}");
    // the deck the solver ran: the user's, with the displacement print before *END STEP
    let deck = std::fs::read_to_string(d.join("out/iter_0/analysis.inp")).expect("deck");
    assert!(
        deck.contains("*NODE PRINT, NSET=all\nU\n*END STEP"),
        "{deck}"
    );
    for f in [
        "iter_0/mesh.inp",
        "iter_0/mesh.json",
        "iter_0/analysis.dat",
        "final_worst.svg",
    ] {
        assert!(d.join("out").join(f).is_file(), "{f} missing");
    }
    assert_eq!(r["svg"], "final_worst.svg");
}

/// The stand-in solver writes 7 significant digits (ccx's `.dat` format), displacements up to 20 here.
const DAT_TOL: f64 = 2e-5;

/// The harsh field is affine: the harmonic extension of the transferred boundary motion reproduces it exactly,
/// and so does the simulated field the interior follows: the second mesh's steps are its vertices moved by
/// t (4 y, 0) at t = 0.25 ... 1, which checks the transfer from the solution to the next mesh end to end.
#[test]
fn a_failed_iteration_hands_its_increments_to_the_next_mesh_as_steps() {
    let d = work("harsh");
    let o = run_loop(&d, "harsh", &["--max-iterations", "2"]);
    let err = String::from_utf8_lossy(&o.stderr);
    let r = json(&d.join("out/report.json"));
    let its = r["iterations"].as_array().expect("iterations");
    assert_eq!(its.len(), 2, "{r}");
    assert_eq!(its[0]["passed"], false);
    assert!(its[0]["worst_sj"].as_f64().is_some_and(|w| w < 0.3), "{r}");
    assert!(
        its[0]["message"].as_str().unwrap_or("").contains("min SJ"),
        "{r}"
    );
    assert_eq!(its[1]["mesh_steps"], 4);
    // the final mesh is the better of the two, not the last
    let w = |i: usize| its[i]["worst_sj"].as_f64().unwrap_or(f64::NAN);
    assert_eq!(
        r["final"],
        if w(1) > w(0) { "iter_1" } else { "iter_0" },
        "{r}"
    );
    // the exit code follows the report
    let completed = r["completed"] == true;
    assert_eq!(completed, its[1]["passed"] == true);
    assert_eq!(
        o.status.code(),
        Some(if completed { 0 } else { 1 }),
        "{err}"
    );
    let m = json(&d.join("out/iter_1/mesh.json"));
    let verts = m["vertices"].as_array().expect("vertices");
    let steps = m["steps"].as_array().expect("steps");
    assert_eq!(steps.len(), 4);
    for (k, step) in steps.iter().enumerate() {
        let t = (k + 1) as f64 / 4.0;
        for (v, s) in verts.iter().zip(step.as_array().expect("step")) {
            let (x, y) = (
                v[0].as_f64().unwrap_or(f64::NAN),
                v[1].as_f64().unwrap_or(f64::NAN),
            );
            let (sx, sy) = (
                s[0].as_f64().unwrap_or(f64::NAN),
                s[1].as_f64().unwrap_or(f64::NAN),
            );
            assert!(
                (sx - (x + t * 4.0 * y)).abs() < DAT_TOL && (sy - y).abs() < DAT_TOL,
                "step {k}: ({x}, {y}) -> ({sx}, {sy})"
            );
        }
    }
}

#[test]
fn a_solver_that_stops_early_is_a_failed_iteration_with_its_converged_increments() {
    let d = work("stop");
    let o = run_loop(&d, "stop", &["--max-iterations", "2"]);
    assert_eq!(
        o.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let r = json(&d.join("out/report.json"));
    assert_eq!(r["completed"], false);
    for it in r["iterations"].as_array().expect("iterations") {
        assert_eq!(it["solver_finished"], false, "{it}");
        assert_eq!(it["fraction"], 0.5, "{it}");
        assert_eq!(it["increments"], 2);
        let msg = it["message"].as_str().unwrap_or("");
        assert!(
            msg.contains("too many cutbacks") && msg.contains("load fraction 0.500"),
            "{msg}"
        );
    }
    assert_eq!(r["iterations"][1]["mesh_steps"], 2);
}

#[test]
fn bad_input_exits_2_and_says_why() {
    let d = work("bad");
    let cases: [(&str, &str, &str); 4] = [
        (
            REQUEST,
            "*STEP\n*STATIC\n*END STEP\n",
            "*INCLUDE, INPUT=mesh.inp",
        ),
        (
            REQUEST,
            &DECK.replace("*MATERIAL", "*NODE\n7, 0., 0.\n*MATERIAL"),
            "node 7 is below 1000001",
        ),
        (
            r#"{"geometry": {"type": "triangles", "vertices": [[0,0],[1,0],[0,1]], "triangles": [[0,1,2]]}}"#,
            DECK,
            "polygon or DXF request",
        ),
        (
            r#"{"geometry": {"type": "polygon", "outer": [[0,0],[1,0]]}}"#,
            DECK,
            "/geometry/outer",
        ),
    ];
    for (req, deck, want) in cases {
        std::fs::write(d.join("request.json"), req).expect("request");
        std::fs::write(d.join("deck.inp"), deck).expect("deck");
        let o = run_loop(&d, "gentle", &[]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{want}: {err}");
        assert!(err.contains(want), "want {want:?} in {err}");
    }
}

/// A DXF request: the loop meshes its region's polygon (its layers as groups) at every iteration.
#[test]
fn a_dxf_request_loops_on_its_flattened_polygon() {
    let d = work("dxf");
    let dxf = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/dxf/small_r13.dxf"),
    )
    .expect("dxf fixture");
    let req = serde_json::json!({"name": "pad", "geometry": {"type": "dxf", "content": dxf, "layer": "FOOT_PRINT",
        "region": 0}});
    std::fs::write(d.join("request.json"), req.to_string()).expect("request");
    let o = run_loop(&d, "harsh", &["--max-iterations", "2"]);
    let err = String::from_utf8_lossy(&o.stderr);
    let r = json(&d.join("out/report.json"));
    assert_eq!(r["iterations"].as_array().map(Vec::len), Some(2), "{err}");
    assert_eq!(r["iterations"][1]["mesh_steps"], 4, "{r}");
    // the harsh shear's mesh need not be worth solving; its files are written either way
    let m0 = json(&d.join("out/iter_0/mesh.json"));
    let m1 = json(&d.join("out/iter_1/mesh.json"));
    assert!(
        m0["groups"].as_array().is_some_and(|g| !g.is_empty()),
        "the layer groups: {}",
        m0["groups"]
    );
    assert_eq!(m0["groups"][0]["name"], m1["groups"][0]["name"]);
    assert_eq!(m1["steps"].as_array().map(Vec::len), Some(4));
}

/// A run whose section passes through itself (a deck without self-contact) is not a pass, whatever its quads.
#[test]
fn an_increment_whose_boundary_crosses_itself_fails_the_iteration() {
    let d = work("fold");
    let o = run_loop(&d, "fold", &["--max-iterations", "1", "--min-sj", "-0.99"]);
    assert_eq!(
        o.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let r = json(&d.join("out/report.json"));
    let it = &r["iterations"][0];
    assert_eq!(it["self_crossing_increment"], 2, "{it}");
    assert_eq!(it["passed"], false);
    assert!(
        it["message"]
            .as_str()
            .unwrap_or("")
            .contains("crosses itself from increment 2"),
        "{it}"
    );
    // the gentle field never folds the strip
    let g = work("nofold");
    let _ = run_loop(&g, "gentle", &[]);
    assert!(json(&g.join("out/report.json"))["iterations"][0]["self_crossing_increment"].is_null());
}

/// A re-mesh that starts below --min-sj before any load cannot pass: it is written but not solved.
#[test]
fn a_new_mesh_below_the_bar_before_any_load_is_not_solved() {
    let d = work("bar");
    let o = run_loop(&d, "harsh", &["--max-iterations", "3", "--min-sj", "0.95"]);
    assert_eq!(o.status.code(), Some(1));
    let r = json(&d.join("out/report.json"));
    let its = r["iterations"].as_array().expect("iterations");
    // the first mesh (a grid, min SJ 1.0) is solved; the one built for the sheared steps starts at about 0.36
    assert_eq!(its[0]["increments"], 4, "{r}");
    assert_eq!(its.len(), 2, "{r}");
    assert_eq!(its[1]["increments"], 0);
    assert!(
        its[1]["message"]
            .as_str()
            .unwrap_or("")
            .contains("before any load: not solved"),
        "{r}"
    );
    assert!(
        d.join("out/iter_1/mesh.json").is_file() && !d.join("out/iter_1/analysis.dat").exists()
    );
}
