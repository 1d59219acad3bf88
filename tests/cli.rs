//! The command line: `mesh` option flags over a request file's options, output formats by flag and extension,
//! exit codes, and `bench` gates that fail a run whose figures fall short.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_quadmesh"))
}

fn shape(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("tests/data/shapes/{name}.json"))
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("quadmesh-cli-{}", std::process::id()));
    std::fs::create_dir_all(&d).expect("temp dir");
    d.join(name)
}

fn run(args: &[&str]) -> Output {
    bin().args(args).output().expect("run quadmesh")
}

fn answer(path: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(path).expect("answer file")).expect("answer JSON")
}

#[test]
fn option_flags_override_the_request_file() {
    let src = shape("l_shape");
    let req: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&src).expect("shape")).expect("json");
    let h0 = req["options"]["target_edge_length"]
        .as_f64()
        .expect("l_shape sets h");
    let out = tmp("l_half.json");
    let h = h0 / 2.0;
    let o = run(&[
        "mesh",
        src.to_str().expect("path"),
        "--target-edge-length",
        &h.to_string(),
        "--algorithm",
        "tri-split",
        "--order",
        "2",
        "-o",
        out.to_str().expect("path"),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let a = answer(&out);
    assert_eq!(a["diagnostics"]["target_edge_length"].as_f64(), Some(h));
    assert_eq!(a["diagnostics"]["algorithm"], "tri-split");
    assert_eq!(a["diagnostics"]["requested_algorithm"], "tri-split");
    assert!(
        a["diagnostics"]["second_order"]["mid_nodes"]
            .as_u64()
            .is_some_and(|n| n > 0),
        "order 2 adds mid-side nodes: {}",
        a["diagnostics"]
    );
}

#[test]
fn format_flag_beats_the_extension_and_gmsh_is_an_alias() {
    let src = shape("square");
    for (flag, head) in [
        ("msh", "$MeshFormat"),
        ("gmsh", "$MeshFormat"),
        ("inp", "*"),
    ] {
        let out = tmp(&format!("square_{flag}.txt"));
        let o = run(&[
            "mesh",
            src.to_str().expect("path"),
            "--format",
            flag,
            "-o",
            out.to_str().expect("path"),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let text = std::fs::read_to_string(&out).expect("output");
        assert!(text.starts_with(head), "--format {flag}: {}", &text[..40]);
    }
    let o = run(&[
        "mesh",
        src.to_str().expect("path"),
        "-o",
        tmp("square.xyz").to_str().expect("path"),
    ]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("json, msh, vtu, vtk, svg, inp"),
        "the error lists the formats: {err}"
    );
}

#[test]
fn a_bad_flag_value_is_the_libraries_422_at_its_field() {
    let src = shape("square");
    let o = run(&["mesh", src.to_str().expect("path"), "--corner-angle", "200"]);
    assert_eq!(o.status.code(), Some(2));
    let p: serde_json::Value = serde_json::from_slice(&o.stderr).expect("problem JSON on stderr");
    assert_eq!(p["status"], 422);
    assert_eq!(p["errors"][0]["pointer"], "/options/corner_angle_deg");
}

#[test]
fn a_quad_cap_refusal_says_who_set_the_cap() {
    let src = shape("square");
    let o = run(&["mesh", src.to_str().expect("path"), "--max-quads", "10"]);
    assert_eq!(o.status.code(), Some(2));
    let p: serde_json::Value = serde_json::from_slice(&o.stderr).expect("problem JSON");
    let reason = p["errors"][0]["reason"].as_str().expect("reason");
    assert!(
        reason.contains("max_quads = 10 (options.max_quads)"),
        "{reason}"
    );
    // above the service's default cap: the CLI has no server, so the flag raises the cap itself
    let out = tmp("square_fine.json");
    let o = run(&[
        "mesh",
        src.to_str().expect("path"),
        "--max-quads",
        "400000",
        "--target-edge-length",
        "0.19",
        "--algorithm",
        "tri-split",
        "-o",
        out.to_str().expect("path"),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let quads = answer(&out)["quads"].as_array().map_or(0, Vec::len);
    assert!(quads > 250_000, "{quads} quads");
}

#[test]
fn bench_gates_fail_the_run_and_name_the_figure() {
    let dir = tmp("bench");
    std::fs::create_dir_all(&dir).expect("dir");
    for s in ["square", "l_shape"] {
        std::fs::copy(shape(s), dir.join(format!("{s}.json"))).expect("copy");
    }
    let d = dir.to_str().expect("path");
    let ok = run(&[
        "bench",
        d,
        "--repeat",
        "1",
        "--min-valid",
        "2",
        "--min-median-sj",
        "0.5",
        "--density",
        "0.75..1.3",
    ]);
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    let text = String::from_utf8_lossy(&ok.stdout);
    assert!(
        text.contains("2 / 2 valid quadcover meshes within 0.05 h"),
        "{text}"
    );
    for (gate, value, says) in [
        ("--min-valid", "3", "--min-valid 3: 2 / 2"),
        ("--min-median-sj", "1.01", "--min-median-sj 1.01"),
        ("--max-median-irregular", "-1", "--max-median-irregular -1"),
        ("--density", "0.1..0.2", "--density 0.1..0.2: 2 of 2"),
    ] {
        let o = run(&["bench", d, "--repeat", "1", &format!("{gate}={value}")]);
        assert_eq!(o.status.code(), Some(1), "{gate} {value} fails the run");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(says), "{gate}: {err}");
    }
}
