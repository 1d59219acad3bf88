//! Replays fuzz/regressions/*.json (inputs that once crashed, hung or answered wrongly) through the fuzz targets'
//! path: parse_request + mesh with the fuzz limits. None may panic or take longer than 10 s, and each answer is
//! the right one: a valid mesh (checked here from its vertices and quads: every quad strictly convex and
//! counter-clockwise, no inverted or flat quad reported) or a 4xx problem naming the field it is about, as
//! recorded per input in `EXPECTED`. A new input needs its line there.

use quadmesh::budget::Budget;
use quadmesh::pipeline::{self, Limits, Meshed};
use quadmesh::problem::Problem;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::time::{Duration, Instant};

/// The answer an input must get.
enum Want {
    /// A valid mesh with at least this many quads.
    Mesh { min_quads: usize },
    /// A 422 of this problem type whose first error points at this field.
    Refused {
        kind: &'static str,
        pointer: &'static str,
    },
}

/// Per input file, the answer the README promises for it (README "Hostile input": a 1 × 1e-12 sliver at the
/// default size is refused by the segment estimate at `/options/target_edge_length`; squares at 1e-300 and 1e300
/// mesh in internal coordinates); the mutated u_channel meshes.
const EXPECTED: &[(&str, Want)] = &[
    (
        "sliver_1e-12_default_size.json",
        Want::Refused {
            kind: "output-too-large",
            pointer: "/options/target_edge_length",
        },
    ),
    ("square_1e-300.json", Want::Mesh { min_quads: 50 }),
    ("square_1e300.json", Want::Mesh { min_quads: 50 }),
    (
        "u_channel_spade_hull_check.json",
        Want::Mesh { min_quads: 50 },
    ),
];

/// The fuzz targets' limits. The deadline is the hang bound (10 s) rather than the targets' 500 ms: the answer is
/// checked, so the job must be allowed to reach it in a debug build too.
fn limits() -> Limits {
    #[allow(clippy::needless_update)] // robust to new limit fields
    Limits {
        max_vertices: 5_000,
        max_quads: 5_000,
        ..Limits::default()
    }
}

/// Every quad strictly convex and counter-clockwise from the answer's own coordinates (each corner's scaled
/// Jacobian above the flat threshold 1e-6), and the library's figures say the same.
fn assert_valid_mesh(what: &str, m: &Meshed, min_quads: usize) {
    let a = &m.answer;
    assert!(
        a.quads.len() >= min_quads,
        "{what}: {} quads, want at least {min_quads}",
        a.quads.len()
    );
    for (k, q) in a.quads.iter().enumerate() {
        let p: Vec<[f64; 2]> = q.iter().map(|&v| a.vertices[v as usize]).collect();
        for i in 0..4 {
            let (c, n, b) = (p[i], p[(i + 1) % 4], p[(i + 3) % 4]);
            let (u, w) = ([n[0] - c[0], n[1] - c[1]], [b[0] - c[0], b[1] - c[1]]);
            // normalise first: the coordinates may be near 1e±300, where the products under- or overflow
            let (lu, lw) = (u[0].hypot(u[1]), w[0].hypot(w[1]));
            let sj = (u[0] / lu) * (w[1] / lw) - (u[1] / lu) * (w[0] / lw);
            assert!(
                sj.is_finite() && sj > 1e-6,
                "{what}: quad {k} corner {i} has scaled Jacobian {sj}"
            );
        }
    }
    let f = &a.quality.figures;
    assert_eq!(f.inverted, 0, "{what}");
    assert_eq!(f.flat, 0, "{what}");
    assert!(f.min_scaled_jacobian > 1e-6, "{what}");
}

fn assert_refused(what: &str, p: &Problem, kind: &str, pointer: &str) {
    assert_eq!(p.status(), 422, "{what}: {p}");
    assert_eq!(p.kind.slug(), kind, "{what}: {p}");
    let first = p.errors.first().map_or("", |e| e.pointer.as_str());
    assert_eq!(first, pointer, "{what}: {p}");
    assert!(!p.detail.is_empty(), "{what}");
}

#[test]
fn fuzz_regressions_get_the_right_answer_without_panic_or_hang() {
    let dir = format!("{}/fuzz/regressions", env!("CARGO_MANIFEST_DIR"));
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .expect("fuzz/regressions")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .collect();
    files.sort();
    assert!(!files.is_empty(), "no regression inputs in {dir}");
    let names: Vec<String> = files
        .iter()
        .filter_map(|f| f.file_name().map(|n| n.to_string_lossy().into_owned()))
        .collect();
    for (name, _) in EXPECTED {
        assert!(
            names.iter().any(|n| n == name),
            "{name} is in EXPECTED but not in {dir}"
        );
    }
    for (f, name) in files.iter().zip(&names) {
        let want = EXPECTED
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, w)| w)
            .unwrap_or_else(|| panic!("{name}: record the answer it must get in EXPECTED"));
        let body = std::fs::read(f).expect("read");
        let t = Instant::now();
        let out = catch_unwind(AssertUnwindSafe(|| {
            let req = pipeline::parse_request(&body)?;
            pipeline::mesh(&req, &limits(), &Budget::new(Duration::from_secs(10)))
        }));
        let took = t.elapsed();
        eprintln!(
            "{name}: {took:?}, {}",
            match &out {
                Ok(Ok(m)) => format!("{} quads", m.answer.quads.len()),
                Ok(Err(p)) => p.to_string(),
                Err(_) => "panicked".into(),
            }
        );
        let Ok(out) = out else {
            panic!("{name}: panicked");
        };
        assert!(took < Duration::from_secs(10), "{name}: took {took:?}");
        match (want, &out) {
            (Want::Mesh { min_quads }, Ok(m)) => assert_valid_mesh(name, m, *min_quads),
            (Want::Refused { kind, pointer }, Err(p)) => assert_refused(name, p, kind, pointer),
            (Want::Mesh { .. }, Err(p)) => panic!("{name}: must mesh, refused: {p}"),
            (Want::Refused { kind, .. }, Ok(m)) => panic!(
                "{name}: must be refused ({kind}), meshed {} quads",
                m.answer.quads.len()
            ),
        }
    }
}
