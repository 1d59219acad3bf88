#![allow(dead_code)]
pub mod client;
use axum::body::Body;
use axum::http::{Request, StatusCode};
use axum::Router;
use http_body_util::BodyExt;
use quadmesh::service::{self, AppState, Config};
use tower::ServiceExt;

pub fn app() -> Router {
    service::router(AppState::new(Config::default()))
}

pub fn app_with(cfg: Config) -> Router {
    service::router(AppState::new(cfg))
}

pub struct Answer {
    pub status: StatusCode,
    pub headers: axum::http::HeaderMap,
    pub body: Vec<u8>,
}

impl Answer {
    /// Asserts a 200 answer (showing the body otherwise).
    pub fn assert_ok(&self) {
        assert_eq!(
            self.status,
            StatusCode::OK,
            "{}",
            String::from_utf8_lossy(&self.body)
        );
    }
    /// The JSON of a 200 answer.
    pub fn ok_json(&self) -> serde_json::Value {
        self.assert_ok();
        self.json()
    }
    pub fn json(&self) -> serde_json::Value {
        serde_json::from_slice(&self.body).unwrap_or(serde_json::Value::Null)
    }
    pub fn header(&self, k: &str) -> Option<String> {
        self.headers
            .get(k)
            .and_then(|v| v.to_str().ok())
            .map(|s| s.to_string())
    }
}

pub async fn send(app: &Router, req: Request<Body>) -> Answer {
    let resp = app.clone().oneshot(req).await.expect("router answers");
    let status = resp.status();
    let headers = resp.headers().clone();
    let body = resp
        .into_body()
        .collect()
        .await
        .expect("body")
        .to_bytes()
        .to_vec();
    Answer {
        status,
        headers,
        body,
    }
}

pub async fn post(app: &Router, uri: &str, body: impl Into<Body>) -> Answer {
    let req = Request::post(uri)
        .header("content-type", "application/json")
        .body(body.into())
        .expect("request");
    send(app, req).await
}

pub fn shape(name: &str) -> String {
    std::fs::read_to_string(format!(
        "{}/tests/data/shapes/{name}.json",
        env!("CARGO_MANIFEST_DIR")
    ))
    .expect("shape file")
}

pub fn shape_names() -> Vec<String> {
    let mut v: Vec<String> =
        std::fs::read_dir(format!("{}/tests/data/shapes", env!("CARGO_MANIFEST_DIR")))
            .expect("dir")
            .filter_map(|e| e.ok())
            .map(|e| e.path())
            .filter(|p| p.extension().is_some_and(|x| x == "json"))
            .filter_map(|p| p.file_stem().map(|s| s.to_string_lossy().into_owned()))
            .collect();
    v.sort();
    v
}
