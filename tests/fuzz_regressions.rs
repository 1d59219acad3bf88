//! Replays fuzz/regressions/*.json (inputs that once crashed, hung or answered wrongly) through the fuzz targets'
//! path: parse_request + mesh with the fuzz limits. None may panic or take longer than 10 s.

use quadmesh::budget::Budget;
use quadmesh::pipeline::{self, Limits};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::time::{Duration, Instant};

#[test]
fn fuzz_regressions_neither_panic_nor_hang() {
    let dir = format!("{}/fuzz/regressions", env!("CARGO_MANIFEST_DIR"));
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .expect("fuzz/regressions")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .collect();
    files.sort();
    assert!(!files.is_empty(), "no regression inputs in {dir}");
    for f in files {
        let body = std::fs::read(&f).expect("read");
        let t = Instant::now();
        let out = catch_unwind(AssertUnwindSafe(|| {
            let req = pipeline::parse_request(&body)?;
            #[allow(clippy::needless_update)] // robust to new limit fields
            let limits = Limits {
                max_vertices: 5_000,
                max_quads: 5_000,
                ..Limits::default()
            };
            pipeline::mesh(&req, &limits, &Budget::new(Duration::from_millis(500))).map(|_| ())
        }));
        let took = t.elapsed();
        assert!(out.is_ok(), "{}: panicked", f.display());
        if let Ok(Err(p)) = &out {
            assert!(p.status() != 500, "{}: {p}", f.display());
        }
        assert!(
            took < Duration::from_secs(10),
            "{}: took {took:?}",
            f.display()
        );
    }
}
