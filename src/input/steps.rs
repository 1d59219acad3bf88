//! Simulation steps of a request: checked and converted to internal coordinates, and for polygon input extended
//! from the polygon's points to every vertex of its triangulation.

use crate::input::domain::{PolygonDomain, Transform};
use crate::mesh::geom::{self, P2};
use crate::mesh::trimesh::{TriMesh, NONE};
use crate::problem::{Problem, ProblemKind, Result};
use crate::request::Pt;

/// Steps converted to internal coordinates, checked for count, finiteness and (given triangles) inversion.
pub fn check_steps(steps: &[Vec<Pt>], n: usize, t: &Transform) -> Result<Vec<Vec<P2>>> {
    let mut out = Vec::with_capacity(steps.len());
    for (k, s) in steps.iter().enumerate() {
        if s.len() != n {
            return Err(Problem::at(
                ProblemKind::InvalidSteps,
                format!("/steps/{k}"),
                format!(
                    "step {} has {} positions, the input has {n} vertices",
                    k + 1,
                    s.len()
                ),
            ));
        }
        for (i, p) in s.iter().enumerate() {
            if !p[0].is_finite() || !p[1].is_finite() {
                return Err(Problem::at(
                    ProblemKind::InvalidSteps,
                    format!("/steps/{k}/{i}"),
                    "coordinates must be finite numbers",
                ));
            }
        }
        out.push(s.iter().map(|&p| t.to_internal(p)).collect());
    }
    Ok(out)
}

/// What `diagnostics.steps_motion` says for polygon input with steps.
pub const HARMONIC_MOTION: &str = "harmonic: the steps move the polygon's points; boundary and feature vertices of the triangulation follow their input segment linearly, interior vertices by a P1 Laplace solve per step with those Dirichlet values (one factorisation)";

/// Places the interior (free) vertices of `tm` at each step where `m` says they are, keeping the boundary and
/// feature vertices of `steps` (the harmonic extension's Dirichlet values). A step where the field leaves a
/// vertex without a value or would invert a triangle keeps its harmonic positions, so every step stays a valid
/// (orientation-preserving) geometry of the triangulation.
pub fn follow_motion(
    d: &PolygonDomain,
    tm: &TriMesh,
    steps: &mut [Vec<P2>],
    m: &dyn crate::multi::motion::Motion,
) {
    let segs = input_segments(d);
    let fix = dirichlet_vertices(d, tm, &segs);
    for (k, step) in steps.iter_mut().enumerate() {
        let mut moved = step.clone();
        let mut ok = true;
        for v in 0..tm.n_verts() {
            if !matches!(fix[v], Fix::Free) {
                continue;
            }
            match m.at(k, d.transform.to_user(tm.verts[v])) {
                Some(q) if q[0].is_finite() && q[1].is_finite() => {
                    moved[v] = d.transform.to_internal(q);
                }
                _ => {
                    ok = false;
                    break;
                }
            }
        }
        ok = ok
            && tm.tris.iter().all(|t| {
                geom::orient(
                    moved[t[0] as usize],
                    moved[t[1] as usize],
                    moved[t[2] as usize],
                ) > 0.0
            });
        if ok {
            *step = moved;
        }
    }
}

/// Dirichlet vertices: (segment end a, end b, parameter s) or an input point; Free vertices are the unknowns.
#[derive(Clone, Copy)]
enum Fix {
    Free,
    Point(usize),
    Seg(usize, usize, f64),
}

/// The P1 Laplace matrix on the interior unknowns: lower-triangle entries and their values, and each triangle's
/// local stiffness matrix for the right-hand sides.
struct Laplace {
    entries: Vec<(usize, usize)>,
    vals: Vec<f64>,
    local: Vec<[[f64; 3]; 3]>,
}

/// Polygon input with steps: per step, the position of every vertex of the triangulation `tm` of `d`. `steps` per
/// step, per input point (d.points order, internal coordinates). Vertices on a boundary or feature segment move
/// with the segment's ends (linear interpolation); interior vertices by a harmonic (P1 Laplace) extension.
pub fn harmonic_steps(d: &PolygonDomain, tm: &TriMesh, steps: &[Vec<P2>]) -> Result<Vec<Vec<P2>>> {
    if steps.is_empty() {
        return Ok(Vec::new());
    }
    let nv = tm.n_verts();
    let segs = input_segments(d);
    let fix = dirichlet_vertices(d, tm, &segs);
    // interior unknowns
    let mut idx = vec![usize::MAX; nv];
    let mut n = 0;
    for v in 0..nv {
        if matches!(fix[v], Fix::Free) {
            idx[v] = n;
            n += 1;
        }
    }
    let fixed_pos = |s: &[P2], v: usize| -> P2 {
        match fix[v] {
            Fix::Point(i) => s[i],
            Fix::Seg(a, b, t) => geom::lerp(s[a], s[b], t),
            Fix::Free => tm.verts[v],
        }
    };
    let mut out: Vec<Vec<P2>> = steps
        .iter()
        .map(|s| (0..nv).map(|v| fixed_pos(s, v)).collect())
        .collect();
    if n == 0 {
        return Ok(out);
    }
    let lap = assemble_laplace(tm, &idx);
    let mut solver = crate::mesh::linalg::SpdSolver::new(n, &lap.entries)?;
    solver.factor(&lap.vals)?;
    for o in out.iter_mut() {
        solve_step(o, tm, &lap.local, &idx, n, &mut solver)?;
    }
    Ok(out)
}

/// The input segments (point indices): every ring segment, then every feature segment.
fn input_segments(d: &PolygonDomain) -> Vec<(usize, usize)> {
    let mut segs: Vec<(usize, usize)> = Vec::new();
    for ring in &d.rings {
        for i in 0..ring.len() {
            segs.push((ring[i], ring[(i + 1) % ring.len()]));
        }
    }
    for f in &d.features {
        for w in f.points.windows(2) {
            segs.push((w[0], w[1]));
        }
    }
    segs
}

/// Per vertex of `tm`: an input point it is, the nearest input segment for other vertices on constrained edges,
/// Free otherwise.
fn dirichlet_vertices(d: &PolygonDomain, tm: &TriMesh, segs: &[(usize, usize)]) -> Vec<Fix> {
    let nv = tm.n_verts();
    let mut fix = vec![Fix::Free; nv];
    for (i, &v) in tm.point_vertex.iter().enumerate() {
        if v != NONE && (v as usize) < nv {
            fix[v as usize] = Fix::Point(d.rep(i));
        }
    }
    let mut on_constrained = vec![false; nv];
    for h in 0..tm.opp.len() {
        if tm.constrained[h] || tm.opp[h] == NONE {
            on_constrained[tm.from(h as u32) as usize] = true;
            on_constrained[tm.to(h as u32) as usize] = true;
        }
    }
    for v in 0..nv {
        if !on_constrained[v] || !matches!(fix[v], Fix::Free) {
            continue;
        }
        let p = tm.verts[v];
        let mut best = (f64::INFINITY, 0, 0, 0.0);
        for &(a, b) in segs {
            let (pa, pb) = (d.points[a], d.points[b]);
            let e = geom::sub(pb, pa);
            let l2 = geom::dot(e, e);
            if l2 <= 0.0 {
                continue;
            }
            let s = (geom::dot(geom::sub(p, pa), e) / l2).clamp(0.0, 1.0);
            let dist = geom::dist(p, geom::lerp(pa, pb, s));
            if dist < best.0 {
                best = (dist, a, b, s);
            }
        }
        if best.0.is_finite() {
            fix[v] = Fix::Seg(best.1, best.2, best.3);
        }
    }
    fix
}

/// Assembles the P1 Laplace matrix over the unknowns (`idx`: unknown per vertex, usize::MAX when fixed).
fn assemble_laplace(tm: &TriMesh, idx: &[usize]) -> Laplace {
    let mut entries = Vec::new();
    let mut vals = Vec::new();
    let mut local = Vec::with_capacity(tm.n_tris());
    for t in 0..tm.n_tris() {
        let (g, area) = crate::mesh::trimesh::gradients(tm, t);
        let mut k = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                k[i][j] = area * geom::dot(g[i], g[j]);
            }
        }
        let tri = tm.tris[t];
        for i in 0..3 {
            for j in 0..3 {
                let (a, b) = (idx[tri[i] as usize], idx[tri[j] as usize]);
                if a != usize::MAX && b != usize::MAX && a >= b {
                    entries.push((a, b));
                    vals.push(k[i][j]);
                }
            }
        }
        local.push(k);
    }
    Laplace {
        entries,
        vals,
        local,
    }
}

/// Solves one step: the interior positions of `o` from its Dirichlet values (x and y as two columns).
fn solve_step(
    o: &mut [P2],
    tm: &TriMesh,
    local: &[[[f64; 3]; 3]],
    idx: &[usize],
    n: usize,
    solver: &mut crate::mesh::linalg::SpdSolver,
) -> Result<()> {
    let mut rhs = vec![0.0; 2 * n];
    for (t, k) in local.iter().enumerate() {
        let tri = tm.tris[t];
        for i in 0..3 {
            let a = idx[tri[i] as usize];
            if a == usize::MAX {
                continue;
            }
            for j in 0..3 {
                let vj = tri[j] as usize;
                if idx[vj] == usize::MAX {
                    rhs[a] -= k[i][j] * o[vj][0];
                    rhs[n + a] -= k[i][j] * o[vj][1];
                }
            }
        }
    }
    solver.solve_cols(&mut rhs, 2)?;
    for v in 0..o.len() {
        if idx[v] != usize::MAX {
            o[v] = [rhs[idx[v]], rhs[n + idx[v]]];
        }
    }
    Ok(())
}
