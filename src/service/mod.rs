//! The HTTP layer: thin handlers over `pipeline::mesh`, problem+json errors, content negotiation, OpenAPI,
//! metrics, the bounded worker pool.

pub mod pool;

use crate::io::svg::Layers;
use crate::pipeline::{self, Limits, Meshed};
use crate::problem::{Problem, ProblemBody, ProblemKind};
use crate::request::{Format, MeshAnswer, MeshRequest};
use axum::body::{Body, Bytes};
use axum::extract::rejection::BytesRejection;
use axum::extract::{DefaultBodyLimit, MatchedPath, Query, Request, State};
use axum::http::{header, HeaderMap, HeaderValue, StatusCode};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use axum::Router;
use metrics_exporter_prometheus::{Matcher, PrometheusBuilder, PrometheusHandle};
use pool::{Pool, PoolConfig};
use serde::Deserialize;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, OnceLock};
use std::time::{Duration, Instant};
use tower_http::request_id::{MakeRequestUuid, PropagateRequestIdLayer, SetRequestIdLayer};
use utoipa::OpenApi;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;
use utoipa_swagger_ui::SwaggerUi;

/// Service settings (CLI flags with env twins).
#[derive(Debug, Clone)]
pub struct Config {
    pub workers: usize,
    pub queue: usize,
    pub queue_timeout: Duration,
    pub default_deadline: Duration,
    pub max_deadline: Duration,
    pub max_body_bytes: usize,
    pub limits: Limits,
    /// Test-only fault hook: every job's budget panics at this stage's check (see `Budget::with_injected_panic`).
    #[doc(hidden)]
    pub inject_panic_stage: Option<crate::budget::Stage>,
}

impl Default for Config {
    fn default() -> Self {
        let workers = std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(2);
        Config {
            workers,
            queue: 4 * workers,
            queue_timeout: Duration::from_secs(30),
            default_deadline: Duration::from_secs(60),
            max_deadline: Duration::from_secs(300),
            max_body_bytes: 32 * 1024 * 1024,
            limits: Limits::default(),
            inject_panic_stage: None,
        }
    }
}

#[derive(Clone)]
pub struct AppState {
    pub cfg: Arc<Config>,
    pub pool: Pool,
    pub metrics: PrometheusHandle,
}

static METRICS: OnceLock<PrometheusHandle> = OnceLock::new();

/// The process-wide Prometheus recorder (installed once).
pub fn metrics_handle() -> PrometheusHandle {
    METRICS
        .get_or_init(|| {
            let buckets = [
                0.001, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0, 60.0,
                300.0,
            ];
            let builder = PrometheusBuilder::new()
                .set_buckets_for_metric(Matcher::Suffix("_seconds".into()), &buckets)
                .unwrap_or_else(|_| PrometheusBuilder::new());
            let recorder = builder.build_recorder();
            let handle = recorder.handle();
            let _ = metrics::set_global_recorder(recorder);
            handle
        })
        .clone()
}

impl AppState {
    pub fn new(cfg: Config) -> AppState {
        let pool = Pool::new(PoolConfig {
            workers: cfg.workers,
            queue: cfg.queue,
            queue_timeout: cfg.queue_timeout,
        });
        AppState {
            cfg: Arc::new(cfg),
            pool,
            metrics: metrics_handle(),
        }
    }
}

#[derive(OpenApi)]
#[openapi(
    info(
        title = "quadmesh",
        description = "All-quad meshes of 2D CAD sections (polygons with holes and features, or triangle/quad meshes), valid under large deformation."
    ),
    components(schemas(ProblemBody, MeshAnswer, MeshRequest))
)]
pub struct ApiDoc;

fn api_router() -> OpenApiRouter<AppState> {
    OpenApiRouter::with_openapi(ApiDoc::openapi())
        .routes(routes!(post_quadmesh))
        .routes(routes!(healthz))
        .routes(routes!(readyz))
        .routes(routes!(metrics_route))
}

/// Builds the router and the OpenAPI document.
pub fn router_and_spec(st: AppState) -> (Router, utoipa::openapi::OpenApi) {
    let (router, api) = api_router().with_state(st.clone()).split_for_parts();
    let spec = api.clone();
    let router = router
        .route(
            "/openapi.json",
            get(move || {
                let s = spec.clone();
                async move { axum::Json(s) }
            }),
        )
        .merge(SwaggerUi::new("/docs").url("/openapi-ui.json", api.clone()))
        .fallback(not_found)
        .method_not_allowed_fallback(method_not_allowed)
        .layer(DefaultBodyLimit::max(st.cfg.max_body_bytes))
        .layer(middleware::from_fn(count_requests))
        .layer(PropagateRequestIdLayer::x_request_id())
        .layer(SetRequestIdLayer::x_request_id(MakeRequestUuid));
    (router, api)
}

pub fn router(st: AppState) -> Router {
    router_and_spec(st).0
}

/// The spec as checked in at openapi/openapi.json.
pub fn openapi_json() -> String {
    let (_, api) = api_router().split_for_parts();
    api.to_pretty_json().unwrap_or_else(|_| "{}".into()) + "\n"
}

async fn count_requests(req: Request, next: Next) -> Response {
    let route = req
        .extensions()
        .get::<MatchedPath>()
        .map(|m| m.as_str().to_string())
        .unwrap_or_else(|| "unmatched".into());
    let method = req.method().to_string();
    let start = Instant::now();
    let resp = next.run(req).await;
    let status = resp.status().as_u16().to_string();
    metrics::counter!("quadmesh_requests_total", "route" => route.clone(), "method" => method, "status" => status).increment(1);
    metrics::histogram!("quadmesh_request_duration_seconds", "route" => route)
        .record(start.elapsed().as_secs_f64());
    resp
}

/// A problem as an HTTP answer: `application/problem+json`, and `Retry-After` on every 503.
impl IntoResponse for Problem {
    fn into_response(self) -> Response {
        problem_response(&self)
    }
}

fn problem_response(p: &Problem) -> Response {
    let status = StatusCode::from_u16(p.status()).unwrap_or(StatusCode::INTERNAL_SERVER_ERROR);
    let body = serde_json::to_vec(&p.body()).unwrap_or_default();
    let mut r = (status, body).into_response();
    r.headers_mut().insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static("application/problem+json"),
    );
    // every 503 (overloaded, deadline, cancelled, draining) says when to come back
    let retry = p
        .retry_after
        .or((status == StatusCode::SERVICE_UNAVAILABLE).then_some(1));
    if let Some(s) = retry {
        if let Ok(v) = HeaderValue::from_str(&s.to_string()) {
            r.headers_mut().insert(header::RETRY_AFTER, v);
        }
    }
    r
}

#[derive(Debug, Deserialize, utoipa::IntoParams)]
pub struct MeshQuery {
    /// Output format: json, msh (alias gmsh), vtu, vtk, svg or inp (overrides options.format and Accept).
    format: Option<String>,
    /// SVG layers, comma-separated: mesh (default), field, uv.
    layers: Option<String>,
}

fn format_from_accept(h: &HeaderMap) -> Option<Format> {
    let acc = h.get(header::ACCEPT)?.to_str().ok()?;
    for part in acc.split(',') {
        let mt = part
            .split(';')
            .next()
            .unwrap_or("")
            .trim()
            .to_ascii_lowercase();
        let f = match mt.as_str() {
            "application/json" => Some(Format::Json),
            "model/x-gmsh" | "text/x-gmsh" | "application/x-gmsh" => Some(Format::Gmsh),
            "application/vnd.vtk.vtu+xml" | "model/vnd.vtu" | "application/x-vtu" => {
                Some(Format::Vtu)
            }
            "application/vnd.vtk" | "application/x-vtk" => Some(Format::Vtk),
            "image/svg+xml" => Some(Format::Svg),
            "text/x-abaqus-inp" | "application/x-abaqus-inp" => Some(Format::Inp),
            _ => None,
        };
        if f.is_some() {
            return f;
        }
    }
    None
}

fn is_json_content_type(h: &HeaderMap) -> bool {
    let Some(ct) = h.get(header::CONTENT_TYPE).and_then(|v| v.to_str().ok()) else {
        return false;
    };
    let mt = ct
        .split(';')
        .next()
        .unwrap_or("")
        .trim()
        .to_ascii_lowercase();
    mt == "application/json" || (mt.starts_with("application/") && mt.ends_with("+json"))
}

/// Content-Disposition file name from the request name: letters, digits, `-`, `_`, `.`; others become `_`.
pub fn file_name(name: Option<&str>, ext: &str) -> String {
    let base: String = name
        .unwrap_or("quadmesh")
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' || c == '.' {
                c
            } else {
                '_'
            }
        })
        .take(100)
        .collect();
    let base = if base.trim_matches('.').is_empty() {
        "quadmesh".to_string()
    } else {
        base
    };
    format!("{base}.{ext}")
}

/// Renders a meshed answer in a format: (content type, body).
pub fn render(m: &Meshed, fmt: Format, layers: &Layers) -> (String, Vec<u8>) {
    let e = m.export();
    let body = match fmt {
        Format::Json => m.answer.to_json().unwrap_or_default(),
        Format::Inp => crate::io::inp::write_inp(&e).into_bytes(),
        Format::Gmsh => crate::io::gmsh::write_msh(&e).into_bytes(),
        Format::Vtu => crate::io::vtk::write_vtu(&e).into_bytes(),
        Format::Vtk => crate::io::vtk::write_vtk(&e).into_bytes(),
        Format::Svg => {
            // the requested overlays come from the quadcover stages (absent for tri-split: not drawn)
            let mut l = layers.clone();
            let (f, u) = m.overlays.clone().unzip();
            l.field = l.field.and(f);
            l.uv = l.uv.and(u);
            crate::io::svg::write_svg(&e, &l).into_bytes()
        }
    };
    (fmt.content_type().to_string(), body)
}

/// Parses `?layers=`: a comma-separated list of mesh, field, uv.
pub fn parse_layers(s: &str) -> Result<Layers, String> {
    let mut l = Layers {
        mesh: false,
        field: None,
        uv: None,
    };
    for part in s.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        match part {
            "mesh" => l.mesh = true,
            "field" => l.field = Some(Default::default()),
            "uv" => l.uv = Some(Default::default()),
            other => return Err(format!("unknown layer '{other}' (mesh, field, uv)")),
        }
    }
    if !l.mesh && l.field.is_none() && l.uv.is_none() {
        l.mesh = true;
    }
    Ok(l)
}

/// Sets the cancel flag when the request future is dropped (client gone) before the job answered.
struct CancelOnDrop(Arc<AtomicBool>, bool);
impl Drop for CancelOnDrop {
    fn drop(&mut self) {
        if !self.1 {
            self.0.store(true, Ordering::Relaxed);
        }
    }
}

/// Mesh a 2D geometry into an all-quad mesh.
#[utoipa::path(
    post,
    path = "/quadmesh",
    request_body(content = MeshRequest, content_type = "application/json"),
    params(MeshQuery),
    responses(
        (status = 200, description = "A validated all-quad mesh. JSON by default; Gmsh MSH 4.1, VTK (.vtu XML, legacy .vtk), SVG or an Abaqus / CalculiX deck (inp) by `?format=`, `options.format` or Accept.",
            body = MeshAnswer,
            headers(("X-Quadmesh-Algorithm" = String, description = "The algorithm that produced the mesh"),
                    ("X-Quadmesh-Fallback" = String, description = "Why the requested algorithm was not used, when it was not"),
                    ("X-Request-Id" = String, description = "Request id"))),
        (status = 400, description = "Malformed JSON", body = ProblemBody, content_type = "application/problem+json"),
        (status = 413, description = "Body too large", body = ProblemBody, content_type = "application/problem+json"),
        (status = 415, description = "Not application/json", body = ProblemBody, content_type = "application/problem+json"),
        (status = 422, description = "Invalid request, geometry, mesh, steps or limits", body = ProblemBody, content_type = "application/problem+json"),
        (status = 500, description = "Internal error (a bug)", body = ProblemBody, content_type = "application/problem+json"),
        (status = 503, description = "Overloaded, deadline exceeded or shutting down (with Retry-After)", body = ProblemBody, content_type = "application/problem+json",
            headers(("Retry-After" = u64, description = "Seconds to wait"))),
    )
)]
async fn post_quadmesh(
    State(st): State<AppState>,
    Query(q): Query<MeshQuery>,
    headers: HeaderMap,
    body: Result<Bytes, BytesRejection>,
) -> Response {
    match mesh_request(st, q, headers, body).await {
        Ok(r) => r,
        Err(p) => {
            if p.status() >= 500 {
                tracing::warn!(kind = p.kind.slug(), detail = %p.detail, "request failed");
            } else {
                tracing::info!(kind = p.kind.slug(), detail = %p.detail, "request refused");
            }
            p.into_response()
        }
    }
}

async fn mesh_request(
    st: AppState,
    q: MeshQuery,
    headers: HeaderMap,
    body: Result<Bytes, BytesRejection>,
) -> Result<Response, Problem> {
    let body = body.map_err(|e| {
        if e.status() == StatusCode::PAYLOAD_TOO_LARGE {
            Problem::new(
                ProblemKind::PayloadTooLarge,
                format!(
                    "the body exceeds the limit of {} bytes",
                    st.cfg.max_body_bytes
                ),
            )
        } else {
            Problem::new(
                ProblemKind::MalformedJson,
                format!("the body could not be read: {e}"),
            )
        }
    })?;
    if !is_json_content_type(&headers) {
        return Err(Problem::at(
            ProblemKind::UnsupportedMediaType,
            "",
            "the Content-Type must be application/json",
        ));
    }
    let req = pipeline::parse_request(&body)?;
    let fmt = match q.format.as_deref() {
        Some(s) => Format::parse(s).ok_or_else(|| {
            Problem::in_query(
                ProblemKind::InvalidRequest,
                "format",
                format!(
                    "unknown format '{s}' (json, msh, vtu, vtk, svg, inp; gmsh is an alias of msh)"
                ),
            )
        })?,
        None => req
            .options
            .as_ref()
            .and_then(|o| o.format)
            .or_else(|| format_from_accept(&headers))
            .unwrap_or(Format::Json),
    };
    let layers = parse_layers(q.layers.as_deref().unwrap_or("mesh"))
        .map_err(|r| Problem::in_query(ProblemKind::InvalidRequest, "layers", r))?;
    let deadline = req
        .options
        .as_ref()
        .and_then(|o| o.deadline_ms)
        .map(Duration::from_millis)
        .unwrap_or(st.cfg.default_deadline)
        .min(st.cfg.max_deadline);
    let name = req.name.clone();
    tracing::info!(
        name = name.as_deref().unwrap_or(""),
        "meshing request accepted"
    );
    let cancel = Arc::new(AtomicBool::new(false));
    let mut guard = CancelOnDrop(cancel.clone(), false);
    let limits = st.cfg.limits.clone();
    let inject = st.cfg.inject_panic_stage;
    let rx = st.pool.submit(deadline, cancel, move |budget| {
        let faulty;
        let budget = match inject {
            Some(stage) => {
                faulty = budget.clone().with_injected_panic(stage);
                &faulty
            }
            None => budget,
        };
        let overlays = fmt == Format::Svg && layers.wants_overlays();
        let m = pipeline::mesh_with(&req, &limits, budget, overlays)?;
        budget.check(crate::budget::Stage::Render)?;
        let (ct, bytes) = render(&m, fmt, &layers);
        Ok((m.answer.diagnostics.clone(), ct, bytes))
    })?;
    let res = rx
        .await
        .map_err(|_| Problem::new(ProblemKind::Internal, "the worker dropped the job"))?;
    guard.1 = true;
    let (diag, ct, bytes) = res?;
    let mut r = Response::new(Body::from(bytes));
    let h = r.headers_mut();
    if let Ok(v) = HeaderValue::from_str(&ct) {
        h.insert(header::CONTENT_TYPE, v);
    }
    if let Ok(v) = HeaderValue::from_str(diag.algorithm.as_str()) {
        h.insert("x-quadmesh-algorithm", v);
    }
    if let Some(f) = &diag.fallback_reason {
        if let Ok(v) = HeaderValue::from_str(
            &f.chars()
                .filter(|c| c.is_ascii() && !c.is_ascii_control())
                .collect::<String>(),
        ) {
            h.insert("x-quadmesh-fallback", v);
        }
    }
    let fname = file_name(name.as_deref(), fmt.extension());
    if let Ok(v) = HeaderValue::from_str(&format!("attachment; filename=\"{fname}\"")) {
        h.insert(header::CONTENT_DISPOSITION, v);
    }
    tracing::info!(name = name.as_deref().unwrap_or(""), algorithm = %diag.algorithm, "meshed");
    Ok(r)
}

async fn not_found(req: Request) -> Problem {
    Problem::new(
        ProblemKind::NotFound,
        format!("no route {} (see /openapi.json)", req.uri().path()),
    )
}

async fn method_not_allowed(req: Request) -> Problem {
    Problem::new(
        ProblemKind::MethodNotAllowed,
        format!("{} does not take {}", req.uri().path(), req.method()),
    )
}

/// Liveness: 200 while the process serves.
#[utoipa::path(get, path = "/healthz", responses((status = 200, description = "Alive", body = String)))]
async fn healthz() -> &'static str {
    "ok"
}

/// Readiness: 200 while jobs are accepted, 503 while draining.
#[utoipa::path(get, path = "/readyz", responses((status = 200, description = "Accepting jobs", body = String), (status = 503, description = "Draining", body = ProblemBody, content_type = "application/problem+json")))]
async fn readyz(State(st): State<AppState>) -> Response {
    if st.pool.is_draining() {
        Problem::new(ProblemKind::ShuttingDown, "the service is draining").into_response()
    } else {
        "ready".into_response()
    }
}

/// Prometheus metrics: requests by route and status, stage durations, queue depth, in-flight jobs.
#[utoipa::path(get, path = "/metrics", responses((status = 200, description = "Prometheus text format", body = String, content_type = "text/plain")))]
async fn metrics_route(State(st): State<AppState>) -> Response {
    metrics::gauge!("quadmesh_queue_depth").set(st.pool.queued() as f64);
    metrics::gauge!("quadmesh_jobs_in_flight").set(st.pool.running() as f64);
    let mut r = st.metrics.render().into_response();
    r.headers_mut().insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static("text/plain; version=0.0.4"),
    );
    r
}
