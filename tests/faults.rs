//! Fault tests on a real socket (127.0.0.1 only): a client that disconnects mid-request, a job past its deadline,
//! a panic injected into a stage, SIGTERM under load on the built binary.
//!
//! The slow job is the largest the default limits accept: a 100 x 100 square at h = 0.2 (≈ 250,000 quads), tri-split.
//! The tests run one at a time (they measure times on a 2-core machine).

mod common;
use common::client;
use quadmesh::service::{self, AppState, Config};
use serde_json::{json, Value};
use std::net::SocketAddr;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio::io::AsyncWriteExt;

static SERIAL: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());

fn big_req(deadline_ms: Option<u64>) -> Value {
    let mut r = json!({"name": "big", "geometry": {"type": "polygon", "outer": [[0,0],[100,0],[100,100],[0,100]]},
        "options": {"target_edge_length": 0.2, "algorithm": "tri-split"}});
    if let Some(d) = deadline_ms {
        r["options"]["deadline_ms"] = json!(d);
    }
    r
}

fn small_req() -> Value {
    json!({"geometry": {"type": "polygon", "outer": [[0,0],[10,0],[10,10],[0,10]]}, "options": {"target_edge_length": 1.0, "algorithm": "tri-split"}})
}

async fn start(cfg: Config) -> (SocketAddr, AppState, tokio::task::JoinHandle<()>) {
    let st = AppState::new(cfg);
    let app = service::router(st.clone());
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
        .await
        .expect("bind");
    let addr = listener.local_addr().expect("addr");
    let h = tokio::spawn(async move {
        let _ = axum::serve(listener, app).await;
    });
    (addr, st, h)
}

fn one_worker() -> Config {
    Config {
        workers: 1,
        queue: 4,
        ..Default::default()
    }
}

/// Polls `cond` every 5 ms up to `limit`; the time it took, or None.
async fn wait_for(limit: Duration, mut cond: impl FnMut() -> bool) -> Option<Duration> {
    let t0 = Instant::now();
    while t0.elapsed() < limit {
        if cond() {
            return Some(t0.elapsed());
        }
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    None
}

async fn post(
    addr: SocketAddr,
    body: &Value,
) -> (u16, std::collections::BTreeMap<String, String>, Value) {
    let r = client::post_json(addr, "/quadmesh", &body.to_string())
        .await
        .expect("send");
    let j = r.json().unwrap_or(Value::Null);
    (r.status, r.headers, j)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn client_disconnect_cancels_the_job_and_frees_the_slot() {
    let _serial = SERIAL.lock().await;
    let (addr, st, srv) = start(one_worker()).await;
    let body = big_req(None).to_string();
    let mut s = tokio::net::TcpStream::connect(addr).await.expect("connect");
    let head = format!(
        "POST /quadmesh HTTP/1.1\r\nHost: {addr}\r\nContent-Type: application/json\r\nContent-Length: {}\r\n\r\n",
        body.len()
    );
    s.write_all(head.as_bytes()).await.expect("write");
    s.write_all(body.as_bytes()).await.expect("write");
    let pool = st.pool.clone();
    assert!(
        wait_for(Duration::from_secs(10), || pool.running() == 1)
            .await
            .is_some(),
        "the job never started"
    );
    tokio::time::sleep(Duration::from_millis(50)).await;
    drop(s); // the client goes away mid-job
    let freed = wait_for(Duration::from_secs(20), || pool.running() == 0)
        .await
        .expect("the slot was never freed");
    eprintln!("disconnect -> slot free in {freed:?}");
    assert!(
        freed < Duration::from_secs(1),
        "the cancelled job held its slot {freed:?} after the client left"
    );
    // the one worker takes the next job at once
    let t = Instant::now();
    let (status, _, _) = post(addr, &small_req()).await;
    assert_eq!(status, 200);
    assert!(t.elapsed() < Duration::from_secs(2), "{:?}", t.elapsed());
    srv.abort();
}

/// The largest job with a 20 ms deadline: it runs for seconds without one, so the deadline must fire. The answer is
/// the README's: 503 `deadline-exceeded` with `Retry-After`, the detail naming the stage reached and the error
/// pointing at `/options/deadline_ms`, at most deadline + 1 s after the request; the worker then takes the next job.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_tiny_deadline_on_the_largest_job_fires() {
    let _serial = SERIAL.lock().await;
    let (addr, st, srv) = start(one_worker()).await;
    let deadline_ms = 20;
    let t0 = Instant::now();
    let (status, headers, j) = post(addr, &big_req(Some(deadline_ms))).await;
    let took = t0.elapsed();
    eprintln!("deadline {deadline_ms} ms on the largest job -> {status} after {took:?}: {j}");
    assert_eq!(status, 503, "{j}");
    assert_eq!(j["type"], "/problems/deadline-exceeded", "{j}");
    assert_eq!(j["status"], 503, "{j}");
    assert_eq!(j["errors"][0]["pointer"], "/options/deadline_ms", "{j}");
    assert!(
        j["detail"]
            .as_str()
            .is_some_and(|d| d.starts_with("the deadline passed during stage '")),
        "{j}"
    );
    assert_eq!(
        headers.get("content-type").map(String::as_str),
        Some("application/problem+json")
    );
    assert!(
        headers
            .get("retry-after")
            .is_some_and(|v| v.parse::<u64>().is_ok_and(|s| s >= 1)),
        "{headers:?}"
    );
    assert!(
        took <= Duration::from_millis(deadline_ms) + Duration::from_secs(1),
        "the 503 came {took:?} after the request"
    );
    let pool = st.pool.clone();
    assert!(
        wait_for(Duration::from_secs(1), || pool.running() == 0)
            .await
            .is_some(),
        "the slot is not free a second after the 503"
    );
    let (status, _, _) = post(addr, &small_req()).await;
    assert_eq!(status, 200);
    srv.abort();
}

/// Deadlines in the middle of each stage of a 160,000-quad job: each must fire (503 `deadline-exceeded` with
/// `Retry-After`, the detail naming the stage reached) and free the slot within deadline + 1 s. Each
/// deadline lies at least `MARGIN` of the job's time before its end (from the faster of two full runs, asserted
/// before the deadline runs). A 200 fails unless its own stage times show it ended before its deadline (a quicker
/// run on a shared machine); then the deadline moves earlier and the job runs again.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_job_past_its_deadline_frees_its_slot_within_a_second() {
    const STAGES: [&str; 5] = ["triangulate", "tri_split", "validate", "quality", "render"];
    const MARGIN: f64 = 0.15;
    let _serial = SERIAL.lock().await;
    let (addr, st, srv) = start(one_worker()).await;
    // h = 0.25 (about 160,000 quads): in the test profile its longest stretch without a deadline check lasts about
    // as long as the longest one of the largest job (h = 0.2, 250,000 quads) in a release build
    let mut job = big_req(None);
    job["options"]["target_edge_length"] = json!(0.25);
    // two full runs (the first warms up); the faster gives the stage times; then one deadline in the middle of
    // each stage but the last
    let mut full = Value::Null;
    let mut total = Duration::MAX;
    for _ in 0..2 {
        let t = Instant::now();
        let (status, _, j) = post(addr, &job).await;
        assert_eq!(status, 200, "{j}");
        if t.elapsed() < total {
            (total, full) = (t.elapsed(), j);
        }
    }
    let mut deadlines = Vec::new();
    let mut at = 0.0;
    for stage in &STAGES[..4] {
        let ms = full["timings_ms"][stage].as_f64().unwrap_or(0.0);
        deadlines.push((*stage, (at + ms / 2.0).max(1.0) as u64));
        at += ms;
    }
    eprintln!("full job: {total:?}, {}", full["timings_ms"]);
    for (stage, deadline_ms) in &deadlines {
        let left = 1.0 - *deadline_ms as f64 / total.as_secs_f64() / 1000.0;
        assert!(
            left >= MARGIN,
            "the deadline {deadline_ms} ms in {stage} leaves only {left:.2} of the job's {total:?}"
        );
    }
    for (stage, first_deadline_ms) in deadlines {
        // A 200 is a failure when the job's own stage times reach its deadline (the deadline passed and did not
        // fire). A 200 whose stages all ended before the deadline means this run was quicker than the full run (a
        // shared machine varies): the deadline moves to the middle of the stage in that run's times and the job is
        // sent again, up to ATTEMPTS times; every attempt that gets a 503 is checked in full.
        const ATTEMPTS: usize = 4;
        let mut deadline_ms = first_deadline_ms;
        let mut fired = false;
        for attempt in 0..ATTEMPTS {
            let pool = st.pool.clone();
            let t0 = Instant::now();
            let mut req = job.clone();
            req["options"]["deadline_ms"] = json!(deadline_ms);
            let client = tokio::spawn(async move { post(addr, &req).await });
            assert!(
                wait_for(Duration::from_secs(10), || pool.running() == 1)
                    .await
                    .is_some(),
                "the job never started"
            );
            wait_for(Duration::from_secs(30), || pool.running() == 0)
                .await
                .expect("the slot was never freed");
            let held = t0.elapsed();
            let (status, headers, j) = client.await.expect("join");
            eprintln!(
                "deadline {deadline_ms} ms (in {stage}, attempt {attempt}) -> slot free {held:?} after the request \
                 ({status} {})",
                j["detail"]
            );
            // the deadline counts from the job's start, after the request was sent: this bound is conservative
            assert!(
                held <= Duration::from_millis(deadline_ms) + Duration::from_secs(1),
                "deadline {deadline_ms} ms in {stage}: the slot was free only {held:?} after the request"
            );
            if status == 200 {
                let timings = j["timings_ms"].as_object().expect("timings_ms");
                let spent: f64 = timings.values().filter_map(Value::as_f64).sum();
                assert!(
                    spent < deadline_ms as f64,
                    "deadline {deadline_ms} ms in {stage}: a 200 after {spent:.0} ms of stages: {}",
                    j["timings_ms"]
                );
                let before: f64 = STAGES
                    .iter()
                    .take_while(|s| **s != stage)
                    .filter_map(|s| j["timings_ms"][s].as_f64())
                    .sum();
                let own = j["timings_ms"][stage].as_f64().unwrap_or(0.0);
                deadline_ms = ((before + own / 2.0).min(deadline_ms as f64 * 0.8)).max(1.0) as u64;
                continue;
            }
            assert_eq!(status, 503, "deadline {deadline_ms} ms in {stage}: {j}");
            assert_eq!(j["type"], "/problems/deadline-exceeded", "{j}");
            assert!(headers.contains_key("retry-after"));
            // the detail names the stage reached (this run's stages need not last as long as the full run's: it
            // may be an earlier or a later one than the deadline's)
            let detail = j["detail"].as_str().unwrap_or("");
            assert!(
                STAGES
                    .iter()
                    .any(|s| detail == format!("the deadline passed during stage '{s}'")),
                "deadline in {stage}: {detail}"
            );
            fired = true;
            break;
        }
        assert!(
            fired,
            "a deadline in {stage} never fired in {ATTEMPTS} attempts: each run was quicker than its deadline"
        );
    }
    let (status, _, _) = post(addr, &small_req()).await;
    assert_eq!(status, 200);
    srv.abort();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_panic_in_a_stage_is_a_500_and_the_service_keeps_serving() {
    let _serial = SERIAL.lock().await;
    use quadmesh::budget::Stage;
    for stage in [Stage::TriSplit, Stage::Quality, Stage::Render] {
        let (addr, st, srv) = start(Config {
            inject_panic_stage: Some(stage),
            ..one_worker()
        })
        .await;
        // three in a row on one worker: the worker thread survives each panic
        for _ in 0..3 {
            let (status, headers, j) = post(addr, &small_req()).await;
            assert_eq!(status, 500, "{stage}: {j}");
            assert_eq!(
                headers.get("content-type").map(String::as_str),
                Some("application/problem+json")
            );
            assert_eq!(j["type"], "/problems/internal", "{j}");
            assert_eq!(j["status"], 500);
            assert!(
                !j["detail"].as_str().unwrap_or("").contains("injected"),
                "the panic message leaks: {j}"
            );
        }
        // the worker answers, then marks its slot free: give it a moment
        let pool = st.pool.clone();
        assert!(
            wait_for(Duration::from_secs(1), || pool.running() == 0)
                .await
                .is_some(),
            "{stage}: the slot is not free"
        );
        // the same worker runs an ordinary job next
        let rx = st
            .pool
            .submit(
                Duration::from_secs(5),
                Arc::new(AtomicBool::new(false)),
                |_| Ok(7u32),
            )
            .expect("queued");
        let got = tokio::time::timeout(Duration::from_secs(5), rx)
            .await
            .expect("the worker answers");
        assert_eq!(got.ok().and_then(|r| r.ok()), Some(7));
        let h = client::get(addr, "/healthz").await.expect("healthz");
        assert_eq!(h.status, 200);
        // a request that stops at validation does not reach the hook
        let (status, _, _) = post(
            addr,
            &json!({"geometry": {"type": "polygon", "outer": [[0,0],[1,0]]}}),
        )
        .await;
        assert_eq!(status, 422);
        srv.abort();
    }
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("port")
}

async fn gauge(addr: SocketAddr, name: &str) -> Option<f64> {
    let text = client::get(addr, "/metrics").await.ok()?.text();
    text.lines()
        .find(|l| l.starts_with(name) && l[name.len()..].starts_with(' '))
        .and_then(|l| l[name.len()..].trim().parse().ok())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sigterm_under_load_finishes_running_jobs_refuses_new_ones_and_exits_0() {
    let _serial = SERIAL.lock().await;
    let port = free_port();
    let addr: SocketAddr = format!("127.0.0.1:{port}").parse().expect("addr");
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_quadmesh"))
        .args([
            "serve",
            "--listen",
            &addr.to_string(),
            "--workers",
            "2",
            "--queue",
            "8",
        ])
        .env("RUST_LOG", "warn")
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("spawn quadmesh serve");
    let up = async {
        for _ in 0..500 {
            if let Ok(r) = client::get(addr, "/healthz").await {
                if r.status == 200 {
                    return true;
                }
            }
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        false
    };
    assert!(up.await, "the service did not come up");
    // load: 2 jobs running, 4 queued
    let mut jobs = Vec::new();
    for _ in 0..6 {
        let req = big_req(None);
        jobs.push(tokio::spawn(async move {
            let r = client::post_json(addr, "/quadmesh", &req.to_string()).await;
            match r {
                Ok(r) => {
                    let s = r.status;
                    let ra = r.header("retry-after").is_some();
                    let j: Value = r.json().unwrap_or(Value::Null);
                    Ok((s, ra, j["type"].as_str().unwrap_or("").to_string()))
                }
                Err(e) => Err(e.to_string()),
            }
        }));
    }
    let mut loaded = false;
    for _ in 0..500 {
        let run = gauge(addr, "quadmesh_jobs_in_flight").await;
        let q = gauge(addr, "quadmesh_queue_depth").await;
        if run == Some(2.0) && q == Some(4.0) {
            loaded = true;
            break;
        }
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    assert!(loaded, "the service never had 2 running and 4 queued jobs");
    let t_sig = Instant::now();
    let rc = unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGTERM) };
    assert_eq!(rc, 0);
    // new connections are refused while the running jobs finish
    tokio::time::sleep(Duration::from_millis(300)).await;
    let refused = tokio::net::TcpStream::connect(addr).await.is_err();
    let mut statuses = Vec::new();
    for j in jobs {
        statuses.push(j.await.expect("join"));
    }
    let status = tokio::task::spawn_blocking(move || {
        let t = Instant::now();
        loop {
            if let Ok(Some(s)) = child.try_wait() {
                return Some(s);
            }
            if t.elapsed() > Duration::from_secs(30) {
                let _ = child.kill();
                return None;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    })
    .await
    .expect("join")
    .expect("the service did not exit within 30 s of SIGTERM");
    eprintln!(
        "SIGTERM -> exit {:?} after {:?}; answers {statuses:?}",
        status.code(),
        t_sig.elapsed()
    );
    assert!(
        refused,
        "a new connection was accepted after SIGTERM while jobs ran"
    );
    assert_eq!(status.code(), Some(0), "exit status {status:?}");
    let ok = statuses
        .iter()
        .filter(|s| matches!(s, Ok((200, _, _))))
        .count();
    let drained = statuses
        .iter()
        .filter(|s| matches!(s, Ok((503, true, t)) if t == "/problems/shutting-down"))
        .count();
    assert_eq!(
        ok, 2,
        "the two running jobs must finish with 200: {statuses:?}"
    );
    assert_eq!(
        drained, 4,
        "the four queued jobs must get 503 shutting-down with Retry-After: {statuses:?}"
    );
}
