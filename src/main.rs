//! quadmesh CLI: serve | mesh | openapi | health | bench.

use clap::{Parser, Subcommand};
use quadmesh::budget::Budget;
use quadmesh::pipeline::{self, Limits};
use quadmesh::request::Format;
use quadmesh::service::{self, AppState, Config};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

#[derive(Parser)]
#[command(
    name = "quadmesh",
    version,
    about = "All-quad meshes of 2D CAD sections: HTTP service and CLI"
)]
struct Cli {
    /// Log format: text or json.
    #[arg(
        long,
        global = true,
        env = "QUADMESH_LOG_FORMAT",
        default_value = "text"
    )]
    log_format: String,
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Run the HTTP service.
    Serve {
        #[arg(long, env = "QUADMESH_LISTEN", default_value = "127.0.0.1:8080")]
        listen: String,
        /// Worker threads for meshing jobs (default: available cores).
        #[arg(long, env = "QUADMESH_WORKERS")]
        workers: Option<usize>,
        /// Queue length (default: 4 x workers).
        #[arg(long, env = "QUADMESH_QUEUE")]
        queue: Option<usize>,
        /// Queue timeout, milliseconds.
        #[arg(long, env = "QUADMESH_QUEUE_TIMEOUT_MS", default_value_t = 30_000)]
        queue_timeout_ms: u64,
        /// Default job deadline, milliseconds.
        #[arg(long, env = "QUADMESH_DEADLINE_MS", default_value_t = 60_000)]
        deadline_ms: u64,
        /// Largest deadline a request may ask for, milliseconds.
        #[arg(long, env = "QUADMESH_MAX_DEADLINE_MS", default_value_t = 300_000)]
        max_deadline_ms: u64,
        /// Request body limit, bytes.
        #[arg(long, env = "QUADMESH_MAX_BODY_BYTES", default_value_t = 32 * 1024 * 1024)]
        max_body_bytes: usize,
        /// Input vertex limit.
        #[arg(long, env = "QUADMESH_MAX_VERTICES", default_value_t = 250_000)]
        max_vertices: usize,
        /// Output quad limit (server cap of options.max_quads).
        #[arg(long, env = "QUADMESH_MAX_QUADS", default_value_t = 250_000)]
        max_quads: u64,
    },
    /// Mesh a request file (the POST /quadmesh body) or a .dxf drawing with the same library call as the service.
    Mesh {
        input: PathBuf,
        /// .dxf input: mesh only this layer's entities.
        #[arg(long)]
        layer: Option<String>,
        /// .dxf input: the region to mesh when the drawing holds several (0 = the largest).
        #[arg(long)]
        region: Option<u32>,
        /// .dxf input: the target edge length h (default: from the area, about 1000 quads).
        #[arg(long)]
        target_edge_length: Option<f64>,
        /// Output file; the format follows the extension (.json .msh .vtu .vtk .svg). Default: JSON on stdout.
        #[arg(short, long)]
        output: Option<PathBuf>,
        /// SVG layers, comma-separated: mesh, field, uv.
        #[arg(long, default_value = "mesh")]
        layers: String,
    },
    /// Print the OpenAPI spec.
    Openapi {
        /// Write to this file instead of stdout.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Exit 0 when a running service answers /healthz.
    Health {
        #[arg(long, env = "QUADMESH_LISTEN", default_value = "127.0.0.1:8080")]
        listen: String,
    },
    /// Mesh every case file in a directory and print per-case stage times and quad counts.
    Bench {
        dir: PathBuf,
        /// Repetitions per case (the median is reported; with --scale, interleaved rounds and the fastest).
        #[arg(long, default_value_t = 3)]
        repeat: usize,
        /// Only the first half of quadcover (cross field, topology, seamless map): per-shape figures and times.
        #[arg(long)]
        seamless: bool,
        /// Cases with steps: single-geometry (evaluate) beside multi-geometry (optimize) per case.
        #[arg(long)]
        deform: bool,
        /// A large corpus: each case once with quadcover, the summary and the failure taxonomy.
        #[arg(long)]
        corpus: bool,
        /// Corpus: worker threads (default: the available cores).
        #[arg(long)]
        jobs: Option<usize>,
        /// Corpus: each case's deadline in milliseconds (the service's default).
        #[arg(long, default_value_t = 60_000)]
        deadline_ms: u64,
        /// Corpus: exit with failure when fewer cases than this are valid quadcover meshes on the boundary.
        #[arg(long)]
        min_valid: Option<usize>,
        /// Cost against size: cases (--cases) meshed at h/k for each --ks, with stage times, peak RSS and Gmsh.
        #[arg(long)]
        scale: bool,
        /// Scale: the case names in DIR (default gear,plate_holes).
        #[arg(long, value_delimiter = ',')]
        cases: Vec<String>,
        /// Scale: the refinement factors k (default 1,2,4,8,10).
        #[arg(long, value_delimiter = ',')]
        ks: Vec<f64>,
    },
}

fn init_logs(format: &str) {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    // colour codes only on a terminal: a log file or a collector gets plain text
    use std::io::IsTerminal;
    let b = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_ansi(std::io::stderr().is_terminal())
        .with_writer(std::io::stderr);
    if format == "json" {
        b.json().init();
    } else {
        b.init();
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    init_logs(&cli.log_format);
    match cli.cmd {
        Cmd::Serve {
            listen,
            workers,
            queue,
            queue_timeout_ms,
            deadline_ms,
            max_deadline_ms,
            max_body_bytes,
            max_vertices,
            max_quads,
        } => {
            let mut cfg = Config::default();
            if let Some(w) = workers {
                cfg.workers = w.max(1);
                cfg.queue = 4 * cfg.workers;
            }
            if let Some(q) = queue {
                cfg.queue = q.max(1);
            }
            cfg.queue_timeout = Duration::from_millis(queue_timeout_ms);
            cfg.default_deadline = Duration::from_millis(deadline_ms);
            cfg.max_deadline = Duration::from_millis(max_deadline_ms);
            cfg.max_body_bytes = max_body_bytes;
            cfg.limits = Limits {
                max_vertices,
                max_quads,
            };
            match serve(&listen, cfg) {
                Ok(()) => ExitCode::SUCCESS,
                Err(e) => {
                    eprintln!("quadmesh serve: {e}");
                    ExitCode::FAILURE
                }
            }
        }
        Cmd::Mesh {
            input,
            layer,
            region,
            target_edge_length,
            output,
            layers,
        } => {
            let dxf = DxfFlags {
                layer,
                region,
                target_edge_length,
            };
            mesh_file(&input, &dxf, output.as_deref(), &layers)
        }
        Cmd::Openapi { out } => {
            let s = service::openapi_json();
            match out {
                Some(p) => match std::fs::write(&p, s) {
                    Ok(()) => ExitCode::SUCCESS,
                    Err(e) => {
                        eprintln!("quadmesh openapi: {}: {e}", p.display());
                        ExitCode::FAILURE
                    }
                },
                None => {
                    print!("{s}");
                    ExitCode::SUCCESS
                }
            }
        }
        Cmd::Health { listen } => health(&listen),
        Cmd::Bench {
            dir,
            repeat,
            seamless,
            deform,
            corpus,
            jobs,
            deadline_ms,
            min_valid,
            scale,
            cases,
            ks,
        } => match if scale {
            quadmesh::bench::scale::run(&dir, &cases, &ks, repeat)
        } else if seamless {
            Ok(quadmesh::bench::seamless::bench_seamless(&dir))
        } else if corpus {
            let workers =
                jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(2, |n| n.get()));
            quadmesh::bench::corpus::run(
                &dir,
                workers,
                Duration::from_millis(deadline_ms),
                min_valid,
            )
        } else if deform {
            quadmesh::bench::run_deform(&dir, repeat.max(1))
        } else {
            quadmesh::bench::run(&dir, repeat.max(1))
        } {
            Ok(s) => {
                print!("{s}");
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("quadmesh bench: {e}");
                ExitCode::FAILURE
            }
        },
    }
}

fn serve(listen: &str, cfg: Config) -> anyhow::Result<()> {
    service::pool::tune_allocator();
    let rt = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?;
    rt.block_on(async move {
        let st = AppState::new(cfg);
        let app = service::router(st.clone());
        let listener = tokio::net::TcpListener::bind(listen).await?;
        tracing::info!(listen = %listener.local_addr()?, workers = st.pool.workers(), "quadmesh serving");
        let pool = st.pool.clone();
        axum::serve(listener, app)
            .with_graceful_shutdown(async move {
                shutdown_signal().await;
                tracing::info!("shutdown signal: draining (running jobs finish, queued jobs get 503)");
                pool.drain();
            })
            .await?;
        tracing::info!("stopped");
        Ok(())
    })
}

async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! { _ = ctrl_c => {}, _ = term => {} }
}

/// The `mesh` flags that turn a .dxf file into a request.
struct DxfFlags {
    layer: Option<String>,
    region: Option<u32>,
    target_edge_length: Option<f64>,
}

/// A .dxf file as the request body the service would get: its text as `geometry.content` (a file that is not
/// UTF-8 is read as Windows-1252, the code page of older CAD programs), the file stem as the name.
fn dxf_request(input: &std::path::Path, bytes: &[u8], f: &DxfFlags) -> Vec<u8> {
    let content = match std::str::from_utf8(bytes) {
        Ok(s) => s.to_string(),
        Err(_) => encoding_rs::WINDOWS_1252.decode(bytes).0.into_owned(),
    };
    let mut req = serde_json::json!({
        "name": input.file_stem().map(|s| s.to_string_lossy().into_owned()),
        "geometry": {"type": "dxf", "content": content, "layer": f.layer, "region": f.region},
    });
    if let Some(h) = f.target_edge_length {
        req["options"] = serde_json::json!({ "target_edge_length": h });
    }
    serde_json::to_vec(&req).unwrap_or_default()
}

fn mesh_file(
    input: &std::path::Path,
    dxf: &DxfFlags,
    output: Option<&std::path::Path>,
    layers: &str,
) -> ExitCode {
    let layers = match service::parse_layers(layers) {
        Ok(l) => l,
        Err(e) => {
            eprintln!("quadmesh mesh: --layers: {e}");
            return ExitCode::FAILURE;
        }
    };
    let body = match std::fs::read(input) {
        Ok(b) => b,
        Err(e) => {
            eprintln!("quadmesh mesh: {}: {e}", input.display());
            return ExitCode::FAILURE;
        }
    };
    let is_dxf = input
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("dxf"));
    let body = if is_dxf {
        dxf_request(input, &body, dxf)
    } else if dxf.layer.is_some() || dxf.region.is_some() || dxf.target_edge_length.is_some() {
        eprintln!("quadmesh mesh: --layer, --region and --target-edge-length are for .dxf input (a request file has options)");
        return ExitCode::FAILURE;
    } else {
        body
    };
    let fmt = match output.and_then(|p| p.extension()).and_then(|e| e.to_str()) {
        None => Format::Json,
        Some(ext) => match Format::parse(ext) {
            Some(f) => f,
            None => {
                eprintln!("quadmesh mesh: unknown output extension '.{ext}' (json, msh, vtu, vtk, svg, inp)");
                return ExitCode::FAILURE;
            }
        },
    };
    let res = pipeline::parse_request(&body).and_then(|req| {
        let deadline = req
            .options
            .as_ref()
            .and_then(|o| o.deadline_ms)
            .unwrap_or(300_000);
        pipeline::mesh_with(
            &req,
            &Limits::default(),
            &Budget::new(Duration::from_millis(deadline)),
            fmt == Format::Svg && layers.wants_overlays(),
        )
    });
    match res {
        Ok(m) => {
            let (_, bytes) = service::render(&m, fmt, &layers);
            let written = match output {
                Some(p) => std::fs::write(p, &bytes).map_err(|e| format!("{}: {e}", p.display())),
                None => {
                    use std::io::Write;
                    std::io::stdout()
                        .write_all(&bytes)
                        .map_err(|e| e.to_string())
                }
            };
            match written {
                Ok(()) => {
                    let d = &m.answer.diagnostics;
                    eprintln!(
                        "{}: {} quads, algorithm {}{}",
                        m.answer.name.as_deref().unwrap_or("mesh"),
                        m.answer.quads.len(),
                        d.algorithm,
                        d.fallback_reason
                            .as_ref()
                            .map(|r| format!(" (fallback: {r})"))
                            .unwrap_or_default()
                    );
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("quadmesh mesh: {e}");
                    ExitCode::FAILURE
                }
            }
        }
        Err(p) => {
            eprintln!(
                "{}",
                serde_json::to_string_pretty(&p.body()).unwrap_or_else(|_| p.to_string())
            );
            ExitCode::from(2)
        }
    }
}

fn health(listen: &str) -> ExitCode {
    use std::io::{Read, Write};
    let addr = listen.replace("0.0.0.0", "127.0.0.1");
    let Ok(mut s) = std::net::TcpStream::connect(&addr) else {
        eprintln!("quadmesh health: cannot connect to {addr}");
        return ExitCode::FAILURE;
    };
    let _ = s.set_read_timeout(Some(Duration::from_secs(5)));
    if s.write_all(
        format!("GET /healthz HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n").as_bytes(),
    )
    .is_err()
    {
        return ExitCode::FAILURE;
    }
    let mut buf = String::new();
    let _ = s.read_to_string(&mut buf);
    if buf.starts_with("HTTP/1.1 200") {
        ExitCode::SUCCESS
    } else {
        eprintln!(
            "quadmesh health: {}",
            buf.lines().next().unwrap_or("no answer")
        );
        ExitCode::FAILURE
    }
}
