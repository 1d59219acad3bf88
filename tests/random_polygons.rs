//! Random star-shaped polygons with random holes: where the polygon is valid (checked here, independently of the
//! library: simple loops, holes strictly inside the outer loop and apart from each other) the answer is a valid
//! all-quad mesh covering the polygon; where it is not, a 422 naming the field (a pointer into `/geometry`).
//! 96 cases drawn from a seeded generator (the same cases every run; a failure names its case number).

use quadmesh::budget::Budget;
use quadmesh::pipeline::{self, Limits};
use quadmesh::problem::ProblemKind;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn star(radii: &[f64], cx: f64, cy: f64, scale: f64) -> Vec<[f64; 2]> {
    let n = radii.len();
    radii
        .iter()
        .enumerate()
        .map(|(i, r)| {
            let a = i as f64 / n as f64 * std::f64::consts::TAU;
            [cx + scale * r * a.cos(), cy + scale * r * a.sin()]
        })
        .collect()
}

fn radii(rng: &mut ChaCha8Rng, lo: f64, n: std::ops::Range<usize>) -> Vec<f64> {
    let k = rng.random_range(n);
    (0..k).map(|_| rng.random_range(lo..1.0)).collect()
}

/// Proper or touching intersection of the closed segments ab and cd.
fn segments_meet(a: [f64; 2], b: [f64; 2], c: [f64; 2], d: [f64; 2]) -> bool {
    let orient = |p: [f64; 2], q: [f64; 2], r: [f64; 2]| {
        let v = (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0]);
        if v > 0.0 {
            1
        } else if v < 0.0 {
            -1
        } else {
            0
        }
    };
    let on = |p: [f64; 2], q: [f64; 2], r: [f64; 2]| {
        r[0] >= p[0].min(q[0])
            && r[0] <= p[0].max(q[0])
            && r[1] >= p[1].min(q[1])
            && r[1] <= p[1].max(q[1])
    };
    let (o1, o2, o3, o4) = (
        orient(a, b, c),
        orient(a, b, d),
        orient(c, d, a),
        orient(c, d, b),
    );
    if o1 != o2 && o3 != o4 && o1 * o2 <= 0 && o3 * o4 <= 0 && (o1 != 0 || o2 != 0) {
        return true;
    }
    (o1 == 0 && on(a, b, c))
        || (o2 == 0 && on(a, b, d))
        || (o3 == 0 && on(c, d, a))
        || (o4 == 0 && on(c, d, b))
}

fn edges(l: &[[f64; 2]]) -> impl Iterator<Item = (usize, [f64; 2], [f64; 2])> + '_ {
    (0..l.len()).map(move |i| (i, l[i], l[(i + 1) % l.len()]))
}

/// A loop without repeated points whose non-adjacent edges do not meet.
fn is_simple(l: &[[f64; 2]]) -> bool {
    let n = l.len();
    n >= 3
        && edges(l).all(|(i, a, b)| {
            a != b
                && edges(l).all(|(j, c, d)| {
                    let adjacent = i == j || (i + 1) % n == j || (j + 1) % n == i;
                    adjacent || !segments_meet(a, b, c, d)
                })
        })
}

/// Do two loops' boundaries meet (touching included)?
fn loops_meet(p: &[[f64; 2]], q: &[[f64; 2]]) -> bool {
    edges(p).any(|(_, a, b)| edges(q).any(|(_, c, d)| segments_meet(a, b, c, d)))
}

/// Even-odd point in polygon (the point is off the boundary when the loops do not meet).
fn inside(p: [f64; 2], l: &[[f64; 2]]) -> bool {
    let mut inn = false;
    for (_, a, b) in edges(l) {
        if (a[1] > p[1]) != (b[1] > p[1]) {
            let x = a[0] + (p[1] - a[1]) / (b[1] - a[1]) * (b[0] - a[0]);
            if x > p[0] {
                inn = !inn;
            }
        }
    }
    inn
}

fn signed_area(l: &[[f64; 2]]) -> f64 {
    edges(l)
        .map(|(_, a, b)| a[0] * b[1] - a[1] * b[0])
        .sum::<f64>()
        / 2.0
}

/// Why a polygon with holes is invalid, or None: simple loops, each hole strictly inside the outer loop, the
/// holes disjoint (no hole meets or holds another).
fn invalid(outer: &[[f64; 2]], holes: &[Vec<[f64; 2]>]) -> Option<String> {
    if !is_simple(outer) {
        return Some("the outer loop is not simple".into());
    }
    for (k, h) in holes.iter().enumerate() {
        if !is_simple(h) {
            return Some(format!("hole {k} is not simple"));
        }
        if loops_meet(h, outer) || !inside(h[0], outer) {
            return Some(format!("hole {k} is not strictly inside the outer loop"));
        }
        for (m, o) in holes.iter().enumerate().take(k) {
            if loops_meet(h, o) || inside(h[0], o) || inside(o[0], h) {
                return Some(format!("holes {m} and {k} meet or nest"));
            }
        }
    }
    None
}

/// The answer checked from its own vertices and quads: every quad strictly convex and counter-clockwise (each
/// corner's scaled Jacobian above the flat threshold 1e-6), and the quads' area that of the polygon (they cover
/// it without overlap) within `area_tol`; the library's own figures agree (no inverted, no flat quad).
fn assert_valid_mesh(case: &str, m: &pipeline::Meshed, area: f64, area_tol: f64) {
    let a = &m.answer;
    assert!(!a.quads.is_empty(), "{case}: no quads");
    let mut min_sj = f64::INFINITY;
    let mut sum = 0.0;
    for q in &a.quads {
        let p: Vec<[f64; 2]> = q.iter().map(|&v| a.vertices[v as usize]).collect();
        for i in 0..4 {
            let (c, n, b) = (p[i], p[(i + 1) % 4], p[(i + 3) % 4]);
            let (u, w) = ([n[0] - c[0], n[1] - c[1]], [b[0] - c[0], b[1] - c[1]]);
            let sj = (u[0] * w[1] - u[1] * w[0]) / (u[0].hypot(u[1]) * w[0].hypot(w[1]));
            min_sj = min_sj.min(sj);
        }
        sum += signed_area(&p);
    }
    assert!(
        min_sj > 1e-6,
        "{case}: a quad with scaled Jacobian {min_sj}"
    );
    let f = &a.quality.figures;
    assert_eq!(f.inverted, 0, "{case}");
    assert_eq!(f.flat, 0, "{case}");
    assert!(
        (f.min_scaled_jacobian - min_sj).abs() < 1e-9,
        "{case}: reported min SJ {} against {min_sj}",
        f.min_scaled_jacobian
    );
    assert!(
        (sum - area).abs() <= area_tol * area,
        "{case}: quads cover {sum}, the polygon {area}"
    );
}

/// Quads' area against the polygon's, relative: quadcover keeps the corners and puts the boundary within 0.05 h
/// of the loops (it may cut the loop vertices that are no corners), tri-split keeps every loop vertex (measured:
/// at most 1.41e-3 over the 31 valid cases).
const AREA_TOL: f64 = 3e-3;

/// Cases of the 96 whose polygon is invalid by `invalid` (measured: 65, almost all a hole crossing the outer loop
/// or another hole; the 31 others mesh, 11 of them with holes). Each case's answer is checked against `invalid`;
/// this pins the mix, so that a change to the generator or the seed that leaves few meshes to check shows.
const INVALID_CASES: usize = 65;

#[test]
fn star_polygons_mesh_where_valid_and_are_refused_where_not() {
    let mut rng = ChaCha8Rng::seed_from_u64(20261216);
    let (mut meshed, mut refused, mut with_holes) = (0, 0, 0);
    let mut worst_area: f64 = 0.0;
    for case in 0..96 {
        let mut outer = star(&radii(&mut rng, 0.3, 3..40), 0.0, 0.0, 1.0);
        let holes: Vec<Vec<[f64; 2]>> = (0..rng.random_range(0..4usize))
            .map(|_| {
                let r = radii(&mut rng, 0.5, 3..10);
                let (x, y) = (rng.random_range(-0.6..0.6), rng.random_range(-0.6..0.6));
                star(&r, x, y, rng.random_range(0.02..0.4))
            })
            .collect();
        let h: f64 = rng.random_range(0.02..0.3);
        if rng.random_bool(0.5) {
            outer.reverse();
        }
        let algo = if rng.random_bool(0.5) {
            "tri-split"
        } else {
            "quadcover"
        };
        let req = serde_json::json!({"geometry": {"type": "polygon", "outer": outer, "holes": holes}, "options": {"target_edge_length": h, "algorithm": algo}});
        let what = format!("case {case} ({algo}, {} holes, h {h:.3})", holes.len());
        let why = invalid(&outer, &holes);
        let out = run(&what, &req);
        eprintln!(
            "{what}: {} -> {}",
            why.as_deref().unwrap_or("valid"),
            match &out {
                Ok(_) => "meshed".to_string(),
                Err(p) => format!("{} {:?}: {}", p.status(), p.kind, p.detail),
            }
        );
        match (why, out) {
            (None, Ok(m)) => {
                let area = signed_area(&outer).abs()
                    - holes.iter().map(|l| signed_area(l).abs()).sum::<f64>();
                worst_area = worst_area.max((quads_area(&m) - area).abs() / area);
                assert_valid_mesh(&what, &m, area, AREA_TOL);
                meshed += 1;
                with_holes += usize::from(!holes.is_empty());
            }
            (None, Err(p)) => panic!("{what}: a valid polygon refused: {p}: {req}"),
            (Some(why), Ok(_)) => panic!("{what}: invalid ({why}) but meshed: {req}"),
            (Some(_), Err(p)) => {
                assert_refused_at_geometry(&what, &p);
                refused += 1;
            }
        }
    }
    eprintln!(
        "{meshed} meshed ({with_holes} with holes), {refused} refused; quads' area off the polygon's by at most \
         {worst_area:.2e}"
    );
    assert_eq!(refused, INVALID_CASES, "refusals");
    assert_eq!(meshed + refused, 96);
    assert!(with_holes >= 11, "{with_holes} meshed cases with holes");
}

fn quads_area(m: &pipeline::Meshed) -> f64 {
    let a = &m.answer;
    a.quads
        .iter()
        .map(|q| signed_area(&q.map(|v| a.vertices[v as usize])))
        .sum()
}

/// A 422 naming the field: an invalid-geometry problem whose first error points into `/geometry`.
fn assert_refused_at_geometry(case: &str, p: &quadmesh::problem::Problem) {
    assert_eq!(p.status(), 422, "{case}: {p}");
    assert_eq!(p.kind, ProblemKind::InvalidGeometry, "{case}: {p}");
    let ptr = p.errors.first().map_or("", |e| e.pointer.as_str());
    assert!(
        ptr.starts_with("/geometry/"),
        "{case}: pointer '{ptr}': {p}"
    );
}

/// A star that once failed (proptest's shrunk case): kept as a fixed regression. Its outer loop is simple: it
/// meshes.
#[test]
fn the_star_that_once_failed_meshes() {
    let r = [
        0.3,
        0.3,
        0.7210302864912362,
        0.4328794652429429,
        0.5426339777046503,
        0.7598218644909798,
        0.867993139986582,
        0.3763493596588339,
        0.8335987865334703,
        0.803494919690008,
        0.3978416308829949,
        0.3,
        0.3,
        0.6019963918762609,
        0.4843203829089577,
        0.33786675075877154,
        0.3,
        0.3,
        0.5079521261732326,
        0.3,
        0.8831630787117575,
        0.748318522155642,
        0.3,
        0.3,
    ];
    let outer = star(&r, 0.0, 0.0, 1.0);
    assert!(invalid(&outer, &[]).is_none());
    let req = serde_json::json!({"geometry": {"type": "polygon", "outer": outer}, "options": {"target_edge_length": 0.249003167357724, "algorithm": "quadcover"}});
    match run("regression", &req) {
        Ok(m) => assert_valid_mesh("regression", &m, signed_area(&outer).abs(), AREA_TOL),
        Err(p) => panic!("regression: refused: {p}"),
    }
}

fn run(
    case: &str,
    req: &serde_json::Value,
) -> Result<pipeline::Meshed, quadmesh::problem::Problem> {
    let parsed = pipeline::parse_request(req.to_string().as_bytes());
    let Ok(parsed) = parsed else {
        panic!("{case}: a generated request did not parse: {req}");
    };
    pipeline::mesh(&parsed, &Limits::default(), &Budget::unlimited())
}
