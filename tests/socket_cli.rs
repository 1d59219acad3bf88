//! The service on a bound socket (real TCP, real client) and the CLI on a case file.

mod common;
use common::client;
use std::process::Command;

#[tokio::test]
async fn bound_socket_round_trip() {
    let st = quadmesh::service::AppState::new(quadmesh::service::Config::default());
    let app = quadmesh::service::router(st);
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
        .await
        .expect("bind");
    let addr = listener.local_addr().expect("addr");
    let server = tokio::spawn(async move {
        let _ = axum::serve(listener, app).await;
    });
    let r = client::post_json(addr, "/quadmesh", &common::shape("l_shape"))
        .await
        .expect("send");
    assert_eq!(r.status, 200);
    assert!(r.header("x-request-id").is_some());
    let j: serde_json::Value = r.json().expect("json");
    assert!(j["quads"].as_array().map_or(0, |q| q.len()) > 100);
    let h = client::get(addr, "/healthz").await.expect("healthz");
    assert_eq!(h.status, 200);
    // the health subcommand answers 0 against the running server, 1 against nothing
    let bin = env!("CARGO_BIN_EXE_quadmesh");
    let addr_s = addr.to_string();
    let ok = tokio::task::spawn_blocking(move || {
        Command::new(bin)
            .args(["health", "--listen", &addr_s])
            .status()
            .expect("run")
    })
    .await
    .expect("join");
    assert!(ok.success());
    server.abort();
    let _ = server.await;
    let bad = Command::new(bin)
        .args(["health", "--listen", "127.0.0.1:1"])
        .status()
        .expect("run");
    assert!(!bad.success());
}

#[test]
fn cli_meshes_a_case_file_to_every_format() {
    let bin = env!("CARGO_BIN_EXE_quadmesh");
    let dir = std::env::temp_dir().join(format!("quadmesh-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("tmp");
    let input = format!(
        "{}/tests/data/shapes/plate_holes.json",
        env!("CARGO_MANIFEST_DIR")
    );
    for ext in ["json", "msh", "vtu", "vtk", "svg"] {
        let out = dir.join(format!("plate.{ext}"));
        let o = Command::new(bin)
            .args(["mesh", &input, "-o"])
            .arg(&out)
            .output()
            .expect("run");
        assert!(
            o.status.success(),
            "{ext}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let meta = std::fs::metadata(&out).expect("written");
        assert!(meta.len() > 1000, "{ext} too small");
    }
    let j: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("plate.json")).expect("read"))
            .expect("json");
    assert_eq!(j["name"], "plate_holes");
    assert_eq!(j["quality"]["inverted"], 0);
    // bad input: the problem on stderr, non-zero exit
    let bad = dir.join("bad.json");
    std::fs::write(
        &bad,
        r#"{"geometry":{"type":"polygon","outer":[[0,0],[1,0]]}}"#,
    )
    .expect("write");
    let o = Command::new(bin)
        .args(["mesh"])
        .arg(&bad)
        .output()
        .expect("run");
    assert!(!o.status.success());
    let err: serde_json::Value = serde_json::from_slice(&o.stderr).expect("problem json on stderr");
    assert_eq!(err["status"], 422);
    assert_eq!(err["errors"][0]["pointer"], "/geometry/outer");
    // openapi subcommand prints the checked-in spec
    let o = Command::new(bin).arg("openapi").output().expect("run");
    let disk = std::fs::read(format!(
        "{}/openapi/openapi.json",
        env!("CARGO_MANIFEST_DIR")
    ))
    .expect("spec");
    assert_eq!(o.stdout, disk);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn cli_bench_prints_figures_per_case() {
    let bin = env!("CARGO_BIN_EXE_quadmesh");
    let dir = std::env::temp_dir().join(format!("quadmesh-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("tmp");
    std::fs::copy(
        format!(
            "{}/tests/data/shapes/square.json",
            env!("CARGO_MANIFEST_DIR")
        ),
        dir.join("square.json"),
    )
    .expect("copy");
    let o = Command::new(bin)
        .args(["bench"])
        .arg(&dir)
        .args(["--repeat", "1"])
        .output()
        .expect("run");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8_lossy(&o.stdout);
    let row = text
        .lines()
        .find(|l| l.starts_with("square"))
        .expect("a row for the case");
    assert!(
        row.contains("quadcover") && row.contains("tri-split"),
        "{row}"
    );
    assert!(
        text.contains("| all-quad valid meshes without fallback | 1 / 1 | 1 / 1 |"),
        "{text}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
