//! quadmesh CLI: serve | mesh | openapi | health | bench.

use clap::{Parser, Subcommand};
use quadmesh::bench::gates::Gates;
use quadmesh::bench::BenchOutcome;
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

/// The output formats, by the names the API uses (`gmsh` is an alias of `msh`).
const FORMATS: [&str; 6] = ["json", "msh", "vtu", "vtk", "svg", "inp"];

fn parse_density(s: &str) -> Result<(f64, f64), String> {
    quadmesh::bench::gates::parse_range(s)
}

#[derive(clap::Args)]
struct MeshArgs {
    /// The request file (JSON, the POST /quadmesh body) or a .dxf drawing (wrapped into a `dxf` geometry request
    /// named after the file stem; a file that is not UTF-8 is read as Windows-1252).
    input: PathBuf,
    /// Output file. The format follows --format, else the extension (.json .msh .vtu .vtk .svg .inp), else
    /// options.format. Default: JSON on stdout.
    #[arg(short, long)]
    output: Option<PathBuf>,
    /// Output format, overriding the extension: json, msh (alias gmsh), vtu, vtk, svg, inp.
    #[arg(long, value_parser = clap::builder::PossibleValuesParser::new(["json", "msh", "gmsh", "vtu", "vtk", "svg", "inp"]))]
    format: Option<String>,
    /// Target quad edge length h in input units (default: from the area, about 1000 quads).
    #[arg(long)]
    target_edge_length: Option<f64>,
    /// Meshing algorithm [default: quadcover].
    #[arg(long, value_parser = ["quadcover", "tri-split"])]
    algorithm: Option<String>,
    /// Element order: 1 (4-node quads) or 2 (8-node quads) [default: 1].
    #[arg(long, value_parser = clap::value_parser!(u8).range(1..=2))]
    order: Option<u8>,
    /// The element the .inp deck names: plane-strain (CPE4/CPE8), plane-stress (CPS4/CPS8), axisymmetric
    /// (CAX4/CAX8) [default: plane-strain].
    #[arg(long, value_parser = ["plane-strain", "plane-stress", "axisymmetric"])]
    element: Option<String>,
    /// Refuse a request estimated above this many quads [default: 250000]. The CLI has no server cap: any value
    /// goes.
    #[arg(long)]
    max_quads: Option<u64>,
    /// With steps: optimize (one mesh built for every step) or evaluate (the initial mesh carried through)
    /// [default: optimize].
    #[arg(long, value_parser = ["optimize", "evaluate"])]
    steps_mode: Option<String>,
    /// A vertex turning by more than this many degrees is a corner [default: 30].
    #[arg(long)]
    corner_angle: Option<f64>,
    /// Seed of the random choices (singularity dipoles) [default: 0].
    #[arg(long)]
    seed: Option<u64>,
    /// Deadline of the job, milliseconds [default: 300000 for the CLI].
    #[arg(long)]
    deadline_ms: Option<u64>,
    /// .dxf input: mesh only this layer's entities.
    #[arg(long)]
    layer: Option<String>,
    /// .dxf input: the region to mesh when the drawing holds several (0 = the largest).
    #[arg(long)]
    region: Option<u32>,
    /// SVG output: layers, comma-separated: mesh, field, uv.
    #[arg(long, default_value = "mesh")]
    layers: String,
}

/// `quadmesh loop`'s arguments.
#[derive(clap::Args)]
struct LoopArgs {
    /// The request file (a polygon request: the POST /quadmesh body).
    request: PathBuf,
    /// The CalculiX / Abaqus analysis deck: it `*INCLUDE`s mesh.inp and names the mesh's sets.
    #[arg(long)]
    analysis: PathBuf,
    /// Output directory: iter_0, iter_1, ..., report.json, final_worst.svg.
    #[arg(long)]
    out: PathBuf,
    /// Every converged increment must keep its quads' min scaled Jacobian at least this.
    #[arg(long, default_value_t = 0.3, allow_negative_numbers = true)]
    min_sj: f64,
    /// Iterations at most (the first mesh included).
    #[arg(long, default_value_t = 4)]
    max_iterations: usize,
    /// The solver command, run as `CMD -i analysis` in each iteration's directory.
    #[arg(long, default_value = "ccx")]
    solver: String,
    /// A solver run past this many seconds is stopped (a failed iteration).
    #[arg(long, default_value_t = 1800)]
    solver_timeout: u64,
    /// Converged increments handed to the next mesh as steps, at most.
    #[arg(long, default_value_t = 8)]
    max_steps: usize,
}

#[derive(Subcommand)]
enum Cmd {
    /// Run the HTTP service (POST /quadmesh, GET /openapi.json, /healthz, /readyz, /metrics).
    Serve {
        /// Address and port to listen on (use 0.0.0.0:8080 in a container).
        #[arg(long, env = "QUADMESH_LISTEN", default_value = "127.0.0.1:8080")]
        listen: String,
        /// Meshing jobs that run at once, each on one thread (default: the available cores).
        #[arg(long, env = "QUADMESH_WORKERS")]
        workers: Option<usize>,
        /// Jobs that may wait for a worker; a request beyond them gets 503 with Retry-After (default: 4 x workers).
        #[arg(long, env = "QUADMESH_QUEUE")]
        queue: Option<usize>,
        /// How long a queued job may wait for a worker before it gets 503, milliseconds.
        #[arg(long, env = "QUADMESH_QUEUE_TIMEOUT_MS", default_value_t = 30_000)]
        queue_timeout_ms: u64,
        /// Deadline of a job that sets no options.deadline_ms, from when it starts running, milliseconds.
        #[arg(long, env = "QUADMESH_DEADLINE_MS", default_value_t = 60_000)]
        deadline_ms: u64,
        /// Largest deadline a request's options.deadline_ms may ask for, milliseconds.
        #[arg(long, env = "QUADMESH_MAX_DEADLINE_MS", default_value_t = 300_000)]
        max_deadline_ms: u64,
        /// Largest request body; a larger one gets 413, bytes.
        #[arg(long, env = "QUADMESH_MAX_BODY_BYTES", default_value_t = 32 * 1024 * 1024)]
        max_body_bytes: usize,
        /// Most input vertices (polygon points, mesh vertices, flattened DXF points) a request may hold.
        #[arg(long, env = "QUADMESH_MAX_VERTICES", default_value_t = 250_000)]
        max_vertices: usize,
        /// Most quads a request may produce (estimated before meshing); options.max_quads can only lower it.
        #[arg(long, env = "QUADMESH_MAX_QUADS", default_value_t = 250_000)]
        max_quads: u64,
    },
    /// Mesh a request file (the POST /quadmesh body) or a .dxf drawing with the same library call as the service.
    ///
    /// Every option flag overrides the request file's `options` field of the same name. Exit code 0 on success,
    /// 2 on bad input (the problem JSON on stderr), 1 on any other failure.
    Mesh(MeshArgs),
    /// The simulation loop: mesh, run the solver on the analysis deck, re-mesh from the converged increments'
    /// geometries until every increment keeps min SJ >= --min-sj (DIR/iter_k/, DIR/report.json).
    ///
    /// Exit code 0 when an iteration passed, 1 when none did (or the machine failed), 2 on bad input.
    Loop(LoopArgs),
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
    /// Mesh every case file in a directory and print per-case figures and stage times, then the summary.
    ///
    /// The gates (--min-valid, --min-median-sj, --max-median-irregular, --density) make the run exit 1, with one
    /// line per failed gate on stderr, when a figure falls short.
    Bench {
        /// Directory of request files (*.json; *.meta.json skipped).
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
        /// Gate: at least this many cases are valid quadcover meshes within 0.05 h of the boundary.
        #[arg(long)]
        min_valid: Option<usize>,
        /// Gate: the median over cases of the per-mesh min scaled Jacobian is at least this.
        #[arg(long)]
        min_median_sj: Option<f64>,
        /// Gate: the median over cases of the irregular vertices is at most this.
        #[arg(long)]
        max_median_irregular: Option<f64>,
        /// Gate: every case without options.sizes has quads / (area/h²) in LO..HI (for example 0.75..1.3).
        #[arg(long, value_parser = parse_density)]
        density: Option<(f64, f64)>,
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
                ..Limits::default()
            };
            match serve(&listen, cfg) {
                Ok(()) => ExitCode::SUCCESS,
                Err(e) => {
                    eprintln!("quadmesh serve: {e}");
                    ExitCode::FAILURE
                }
            }
        }
        Cmd::Mesh(args) => mesh_file(&args),
        Cmd::Loop(args) => sim_loop(&args),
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
            min_median_sj,
            max_median_irregular,
            density,
            scale,
            cases,
            ks,
        } => {
            let gates = Gates {
                min_valid,
                min_median_sj,
                max_median_irregular,
                density,
            };
            bench(
                &dir,
                repeat,
                (seamless, deform, corpus, scale),
                jobs,
                deadline_ms,
                &gates,
                &cases,
                &ks,
            )
        }
    }
}

/// `quadmesh bench`: the mode's report on stdout, each failed gate on stderr (exit 1).
#[allow(clippy::too_many_arguments)]
fn bench(
    dir: &std::path::Path,
    repeat: usize,
    (seamless, deform, corpus, scale): (bool, bool, bool, bool),
    jobs: Option<usize>,
    deadline_ms: u64,
    gates: &Gates,
    cases: &[String],
    ks: &[f64],
) -> ExitCode {
    let plain = |r: Result<String, String>| {
        r.map(|text| BenchOutcome {
            text,
            failed: Vec::new(),
        })
    };
    if (scale || seamless || deform) && !gates.is_empty() {
        eprintln!("quadmesh bench: the gates are for the shapes run and --corpus");
        return ExitCode::from(2);
    }
    let res = if scale {
        plain(quadmesh::bench::scale::run(dir, cases, ks, repeat))
    } else if seamless {
        plain(Ok(quadmesh::bench::seamless::bench_seamless(dir)))
    } else if corpus {
        let workers =
            jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(2, |n| n.get()));
        quadmesh::bench::corpus::run(dir, workers, Duration::from_millis(deadline_ms), gates)
    } else if deform {
        plain(quadmesh::bench::run_deform(dir, repeat.max(1)))
    } else {
        quadmesh::bench::run(dir, repeat.max(1), gates)
    };
    match res {
        Ok(o) => {
            print!("{}", o.text);
            if o.failed.is_empty() {
                ExitCode::SUCCESS
            } else {
                for f in &o.failed {
                    eprintln!("quadmesh bench: gate failed: {f}");
                }
                ExitCode::FAILURE
            }
        }
        Err(e) => {
            eprintln!("quadmesh bench: {e}");
            ExitCode::FAILURE
        }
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

/// A .dxf file as the request body the service would get: its text as `geometry.content` (a file that is not
/// UTF-8 is read as Windows-1252, the code page of older CAD programs), the file stem as the name.
fn dxf_request(input: &std::path::Path, bytes: &[u8], a: &MeshArgs) -> serde_json::Value {
    let content = match std::str::from_utf8(bytes) {
        Ok(s) => s.to_string(),
        Err(_) => encoding_rs::WINDOWS_1252.decode(bytes).0.into_owned(),
    };
    serde_json::json!({
        "name": input.file_stem().map(|s| s.to_string_lossy().into_owned()),
        "geometry": {"type": "dxf", "content": content, "layer": a.layer, "region": a.region},
    })
}

/// The option flags that were given, by the request's option names.
fn option_overrides(a: &MeshArgs) -> serde_json::Map<String, serde_json::Value> {
    use serde_json::json;
    let mut m = serde_json::Map::new();
    let mut set = |k: &str, v: Option<serde_json::Value>| {
        if let Some(v) = v {
            m.insert(k.to_string(), v);
        }
    };
    set("target_edge_length", a.target_edge_length.map(|v| json!(v)));
    set("algorithm", a.algorithm.as_ref().map(|v| json!(v)));
    set("order", a.order.map(|v| json!(v)));
    set("element", a.element.as_ref().map(|v| json!(v)));
    set("max_quads", a.max_quads.map(|v| json!(v)));
    set("steps_mode", a.steps_mode.as_ref().map(|v| json!(v)));
    set("corner_angle_deg", a.corner_angle.map(|v| json!(v)));
    set("seed", a.seed.map(|v| json!(v)));
    set("deadline_ms", a.deadline_ms.map(|v| json!(v)));
    m
}

/// The request the CLI meshes: the file (or the wrapped drawing) with the option flags written over its
/// `options`, so the library checks them exactly as it checks a request's (a bad value is a 422 at its field).
fn cli_request(a: &MeshArgs, bytes: &[u8]) -> Result<Vec<u8>, String> {
    let is_dxf = a
        .input
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("dxf"));
    let overrides = option_overrides(a);
    if !is_dxf && (a.layer.is_some() || a.region.is_some()) {
        return Err(
            "--layer and --region are for .dxf input (a request file's geometry has its own)"
                .into(),
        );
    }
    if !is_dxf && overrides.is_empty() {
        // the file as it is: its parse errors are the service's
        return Ok(bytes.to_vec());
    }
    let mut req = if is_dxf {
        dxf_request(&a.input, bytes, a)
    } else {
        match serde_json::from_slice::<serde_json::Value>(bytes) {
            Ok(v @ serde_json::Value::Object(_)) => v,
            // not an object: the library's own parse error says why
            _ => return Ok(bytes.to_vec()),
        }
    };
    if let Some(o) = req.as_object_mut() {
        match o.entry("options").or_insert_with(|| serde_json::json!({})) {
            serde_json::Value::Object(opts) => opts.extend(overrides),
            v @ serde_json::Value::Null => *v = serde_json::Value::Object(overrides),
            // a non-object `options`: the library names it
            _ => {}
        }
    }
    serde_json::to_vec(&req).map_err(|e| e.to_string())
}

/// The output format: --format, else the output's extension, else (None) the request's options.format or JSON.
fn output_format(a: &MeshArgs) -> Result<Option<Format>, String> {
    if let Some(f) = &a.format {
        return Format::parse(f)
            .map(Some)
            .ok_or_else(|| format!("--format {f}: one of {}", FORMATS.join(", ")));
    }
    match a
        .output
        .as_ref()
        .and_then(|p| p.extension())
        .and_then(|e| e.to_str())
    {
        None => Ok(None),
        Some(ext) => Format::parse(ext).map(Some).ok_or_else(|| {
            format!(
                "unknown output extension '.{ext}' ({}; or set --format)",
                FORMATS.join(", ")
            )
        }),
    }
}

/// The CLI's quad cap: what the request (or --max-quads) asks for, else the service's default. There is no
/// server here whose cap it would exceed.
fn cli_limits(o: Option<&quadmesh::request::Options>) -> Limits {
    Limits {
        max_quads: o
            .and_then(|o| o.max_quads)
            .unwrap_or(Limits::default().max_quads),
        max_quads_origin: "the CLI's default cap (`quadmesh mesh --max-quads` raises it)",
        ..Limits::default()
    }
}

fn mesh_file(a: &MeshArgs) -> ExitCode {
    let layers = match service::parse_layers(&a.layers) {
        Ok(l) => l,
        Err(e) => {
            eprintln!("quadmesh mesh: --layers: {e}");
            return ExitCode::from(2);
        }
    };
    let bytes = match std::fs::read(&a.input) {
        Ok(b) => b,
        Err(e) => {
            eprintln!("quadmesh mesh: {}: {e}", a.input.display());
            return ExitCode::FAILURE;
        }
    };
    let (body, fmt) = match (cli_request(a, &bytes), output_format(a)) {
        (Ok(b), Ok(f)) => (b, f),
        (Err(e), _) | (_, Err(e)) => {
            eprintln!("quadmesh mesh: {e}");
            return ExitCode::from(2);
        }
    };
    let mut chosen = fmt.unwrap_or(Format::Json);
    let res = pipeline::parse_request(&body).and_then(|req| {
        let o = req.options.as_ref();
        if fmt.is_none() {
            chosen = o.and_then(|o| o.format).unwrap_or(Format::Json);
        }
        let deadline = o.and_then(|o| o.deadline_ms).unwrap_or(300_000);
        pipeline::mesh_with(
            &req,
            &cli_limits(o),
            &Budget::new(Duration::from_millis(deadline)),
            chosen == Format::Svg && layers.wants_overlays(),
        )
    });
    let m = match res {
        Ok(m) => m,
        Err(p) => {
            eprintln!(
                "{}",
                serde_json::to_string_pretty(&p.body()).unwrap_or_else(|_| p.to_string())
            );
            return ExitCode::from(2);
        }
    };
    let (_, out) = service::render(&m, chosen, &layers);
    let written = match &a.output {
        Some(p) => std::fs::write(p, &out).map_err(|e| format!("{}: {e}", p.display())),
        None => {
            use std::io::Write;
            std::io::stdout().write_all(&out).map_err(|e| e.to_string())
        }
    };
    if let Err(e) = written {
        eprintln!("quadmesh mesh: {e}");
        return ExitCode::FAILURE;
    }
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

/// `quadmesh loop`: the library's loop, a progress line per iteration on stderr.
fn sim_loop(a: &LoopArgs) -> ExitCode {
    use quadmesh::simloop::{self, LoopError, LoopSettings};
    let read = |p: &std::path::Path| std::fs::read(p).map_err(|e| format!("{}: {e}", p.display()));
    let (req, deck) = match (read(&a.request), read(&a.analysis)) {
        (Ok(r), Ok(d)) => (r, d),
        (Err(e), _) | (_, Err(e)) => {
            eprintln!("quadmesh loop: {e}");
            return ExitCode::from(2);
        }
    };
    let req = match pipeline::parse_request(&req) {
        Ok(r) => r,
        Err(p) => {
            eprintln!(
                "{}",
                serde_json::to_string_pretty(&p.body()).unwrap_or_else(|_| p.to_string())
            );
            return ExitCode::from(2);
        }
    };
    let deck = String::from_utf8_lossy(&deck);
    let deck_dir = a
        .analysis
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .map_or_else(|| PathBuf::from("."), std::path::Path::to_path_buf);
    let deck_dir = std::fs::canonicalize(&deck_dir).unwrap_or(deck_dir);
    let s = LoopSettings {
        min_sj: a.min_sj,
        max_iterations: a.max_iterations,
        solver: a.solver.clone(),
        solver_timeout: Duration::from_secs(a.solver_timeout),
        max_steps: a.max_steps,
        ..LoopSettings::default()
    };
    let mut progress = |it: &simloop::IterationReport| {
        eprintln!(
            "{}: {} quads ({}), {} steps; solver {}, load {:.3}, {} increments, worst min SJ {} at {}; {} ({:.1} s)",
            it.dir,
            it.quads,
            it.algorithm,
            it.mesh_steps,
            if it.solver_finished { "finished" } else { "stopped" },
            it.fraction,
            it.increments,
            it.worst_sj.map_or("-".into(), |w| format!("{w:.3}")),
            it.worst_increment.map_or("-".into(), |i| i.to_string()),
            if it.passed { "PASS" } else { "fail" },
            it.seconds
        );
    };
    match simloop::run(&req, &deck, &deck_dir, &a.out, &s, &mut progress) {
        Ok(r) => {
            eprintln!(
                "quadmesh loop: {} after {} iteration(s), {:.1} s; {}",
                if r.completed {
                    "completed"
                } else {
                    "not completed"
                },
                r.iterations.len(),
                r.seconds,
                a.out.join("report.json").display()
            );
            if r.completed {
                ExitCode::SUCCESS
            } else {
                ExitCode::FAILURE
            }
        }
        Err(LoopError::Input(e)) => {
            eprintln!("quadmesh loop: {e}");
            ExitCode::from(2)
        }
        Err(LoopError::Io(e)) => {
            eprintln!("quadmesh loop: {e}");
            ExitCode::FAILURE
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
