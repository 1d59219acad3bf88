//! The first half of the quadcover pipeline: prepared triangulation → cross field → topology (period jumps,
//! low-angle corners, dipoles) → seamless map (design.md §3–§5).

use crate::budget::Budget;
use crate::domain::{validate_polygon, PolygonDomain};
use crate::field::prep::try_prepare;
use crate::problem::{Problem, ProblemKind, Result};
use crate::request::{Geometry, MeshRequest};
use crate::triangulate::triangulate;
use crate::trimesh::TriMesh;
use std::path::Path;

/// Loads a request file (a shared test shape), validates it and triangulates it at h/3 (not yet prepared).
pub fn load_shape(path: &Path) -> Result<(PolygonDomain, TriMesh)> {
    let text = std::fs::read_to_string(path).map_err(|e| {
        Problem::new(
            ProblemKind::InvalidRequest,
            format!("{}: {e}", path.display()),
        )
    })?;
    let req: MeshRequest = serde_json::from_str(&text).map_err(|e| {
        Problem::new(
            ProblemKind::MalformedJson,
            format!("{}: {e}", path.display()),
        )
    })?;
    let Geometry::Polygon {
        outer,
        holes,
        features,
    } = &req.geometry
    else {
        return Err(Problem::new(
            ProblemKind::Unsupported,
            "only polygon shapes are loaded here",
        ));
    };
    let opts = req.options.clone().unwrap_or_default();
    let d = validate_polygon(
        outer,
        holes,
        features,
        opts.corner_angle_deg.unwrap_or(30.0),
    )?;
    let h_user = opts.target_edge_length.ok_or_else(|| {
        Problem::at(
            ProblemKind::InvalidRequest,
            "/options/target_edge_length",
            "the shape needs a target edge length",
        )
    })?;
    let h = h_user / d.transform.scale;
    let tm = triangulate(&d, h / 3.0, h, &Budget::unlimited())?;
    Ok((d, tm))
}

use crate::field::corner_angle;
use crate::field::cross::cross_field;
use crate::field::topology::{rng, Topology};
use crate::param::seamless::{self, flipped, integrate, layout, Integration, Integrator, Layout};
use serde::Serialize;
use std::time::Instant;

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Singularity {
    /// Internal coordinates (the caller converts to user units).
    pub position: [f64; 2],
    pub valence: i32,
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct BoundaryCount {
    pub position: [f64; 2],
    /// Domain-side angle at the corner.
    pub angle_deg: f64,
    /// Quads meeting at the corner (n_v).
    pub quads: i32,
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Dipole {
    /// The valence-5 end.
    pub from: [f64; 2],
    /// The valence-3 end.
    pub to: [f64; 2],
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct FieldDiagnostics {
    pub singularities: Vec<Singularity>,
    pub boundary_counts: Vec<BoundaryCount>,
    /// Path edits that gave a low-angle corner its missing quad.
    pub corners_fixed: usize,
    /// Of those, edits that ended on an existing valence-5 vertex (which became regular).
    pub corners_fixed_to_valence5: usize,
    pub dipoles: Vec<Dipole>,
    pub poincare_hopf: bool,
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct SeamlessDiagnostics {
    /// Triangles with det ≤ 0 in (u, v) at the end.
    pub flipped: usize,
    /// Solves of the kept attempt (1 = no reweighting needed).
    pub iterations: usize,
    /// Largest seam or boundary-isoline mismatch over the uv bbox diagonal.
    pub max_seam_error: f64,
    /// Flips left by reweighting that the foldover-free optimiser removed.
    pub untangled: usize,
    pub cut_edges: usize,
    pub variables: usize,
    pub free_variables: usize,
    pub redundant_relations: usize,
}

#[derive(Debug, Clone, Serialize, PartialEq, Default)]
pub struct StageTimings {
    pub field_ms: f64,
    pub topology_ms: f64,
    pub integration_ms: f64,
}

/// What the first half of the pipeline hands to quantization and extraction.
#[derive(Debug, Clone)]
pub struct SeamlessOutcome {
    /// The prepared triangulation every per-triangle, per-corner and per-halfedge array below refers to.
    pub mesh: TriMesh,
    /// Topology: θ per triangle (uncombed, consistent with p), p per halfedge (authoritative), fans.
    pub topology: Topology,
    /// Combing, cut graph, rotations per halfedge, corner variables, seam relations and pin.
    pub layout: Layout,
    /// The variables x (layout.corner_var indexes them).
    pub x: Vec<f64>,
    /// (u, v) per triangle corner 3t + i, in quad units (1 = one quad edge).
    pub uv: Vec<[f64; 2]>,
    /// Per halfedge h (of t facing t'): T with U_t' = R^rot[h] U_t + T (≈ 0 off the cut graph).
    pub translation: Vec<[f64; 2]>,
    /// Final per-triangle weights of the integration energy.
    pub weights: Vec<f64>,
    pub field: FieldDiagnostics,
    pub seamless: SeamlessDiagnostics,
    pub timings: StageTimings,
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

fn internal(msg: impl Into<String>) -> Problem {
    Problem::new(ProblemKind::Internal, msg)
}

fn check_ph(tm: &TriMesh, topo: &Topology, when: &str) -> Result<()> {
    let ok = topo.poincare_hopf(tm);
    debug_assert!(ok, "Poincaré–Hopf fails {when}");
    if ok {
        Ok(())
    } else {
        Err(internal(format!("Poincaré–Hopf fails {when}")))
    }
}

/// One integration attempt on a topology: layout, reweighted solve.
fn attempt(
    tm: &TriMesh,
    topo: &Topology,
    budget: &Budget,
) -> Result<(Layout, Integrator, Integration)> {
    let lay = layout(tm, topo)?;
    let mut integ = Integrator::new(tm, &lay, &[])?;
    let res = integrate(tm, &lay, &mut integ, budget)?;
    Ok((lay, integ, res))
}

pub const MAX_DIPOLES: usize = 3;

/// Prepared mesh → cross field → topology → seamless map, with diagnostics and timings.
pub fn seamless_stage(tm: &TriMesh, seed: u64, budget: &Budget) -> Result<SeamlessOutcome> {
    let t0 = Instant::now();
    budget.check("field")?;
    let mesh = try_prepare(tm.clone())?;
    let cf = cross_field(&mesh, budget)?;
    let field_ms = ms(t0);

    let t1 = Instant::now();
    let mut topo = Topology::new(&mesh, &cf);
    check_ph(&mesh, &topo, "after the cross field")?;
    let mut edited = topo.split_high_index(&mesh)? > 0;
    let fixes = topo.fix_low_corners(&mesh, budget)?;
    edited |= !fixes.is_empty();
    if edited {
        topo.resmooth(&mesh, budget)?;
    }
    check_ph(&mesh, &topo, "after the corner fixes")?;
    let topology_ms = ms(t1);

    let t2 = Instant::now();
    let mut rng = rng(seed);
    let (mut lay, mut integ, mut best) = attempt(&mesh, &topo, budget)?;
    let mut dipoles = Vec::new();
    for _ in 0..MAX_DIPOLES {
        if best.flipped == 0 {
            break;
        }
        let fl = flipped(&best.uv);
        let mut t2 = topo.clone();
        let Some((a, b)) = t2.insert_dipole(&mesh, &fl, &mut rng) else {
            break;
        };
        t2.resmooth(&mesh, budget)?;
        check_ph(&mesh, &t2, "after a dipole")?;
        let (l2, i2, r2) = attempt(&mesh, &t2, budget)?;
        if r2.flipped < best.flipped {
            topo = t2;
            lay = l2;
            integ = i2;
            best = r2;
            dipoles.push(Dipole {
                from: mesh.verts[a as usize],
                to: mesh.verts[b as usize],
            });
        }
    }
    let untangled = 0;
    let _ = &mut integ;
    let integration_ms = ms(t2);

    let uv = best.uv.clone();
    let max_seam_error = seamless::max_seam_error(&mesh, &lay, &uv);
    let translation = seamless::translations(&mesh, &lay, &uv);
    let singularities = topo
        .singularities(&mesh)
        .into_iter()
        .map(|(v, d)| Singularity {
            position: mesh.verts[v as usize],
            valence: d,
        })
        .collect();
    let boundary_counts = mesh
        .corners
        .iter()
        .map(|&c| BoundaryCount {
            position: mesh.verts[c as usize],
            angle_deg: topo
                .fans
                .sectors(&mesh, c)
                .iter()
                .flatten()
                .map(|&h| corner_angle(&mesh, h))
                .sum::<f64>()
                .to_degrees(),
            quads: topo.count(&mesh, c),
        })
        .collect();
    let field = FieldDiagnostics {
        singularities,
        boundary_counts,
        corners_fixed: fixes.len(),
        corners_fixed_to_valence5: fixes.iter().filter(|f| f.to_valence5).count(),
        dipoles,
        poincare_hopf: topo.poincare_hopf(&mesh),
    };
    let seamless = SeamlessDiagnostics {
        flipped: best.flipped,
        iterations: best.iterations,
        max_seam_error,
        untangled,
        cut_edges: lay.cut.iter().filter(|&&c| c).count() / 2,
        variables: lay.n_vars,
        free_variables: integ.red.n_y,
        redundant_relations: integ.red.redundant,
    };
    Ok(SeamlessOutcome {
        mesh,
        topology: topo,
        layout: lay,
        x: best.x,
        uv,
        translation,
        weights: best.weights,
        field,
        seamless,
        timings: StageTimings {
            field_ms,
            topology_ms,
            integration_ms,
        },
    })
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(|a, b| a.partial_cmp(b).unwrap_or(std::cmp::Ordering::Equal));
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Runs the seamless stage on every shape of a directory; one line per shape and the medians.
pub fn bench_seamless(shapes_dir: &Path) -> String {
    use std::fmt::Write;
    let mut out = String::new();
    let mut paths: Vec<_> = match std::fs::read_dir(shapes_dir) {
        Ok(rd) => rd
            .filter_map(|e| e.ok())
            .map(|e| e.path())
            .filter(|p| p.extension().is_some_and(|x| x == "json"))
            .collect(),
        Err(e) => return format!("cannot read {}: {e}\n", shapes_dir.display()),
    };
    paths.sort();
    let _ = writeln!(
        out,
        "{:<22} {:>6} {:>5} {:>5} {:>4} {:>4} {:>5} {:>9} {:>8} {:>8} {:>8} {:>8}",
        "shape",
        "tris",
        "sing",
        "cfix",
        "dip",
        "it",
        "flip",
        "seam_err",
        "field",
        "topo",
        "integr",
        "total"
    );
    let (mut tf, mut tt, mut ti, mut tot) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for p in paths {
        let name = p
            .file_stem()
            .map(|s| s.to_string_lossy().to_string())
            .unwrap_or_default();
        let tm = match load_shape(&p) {
            Ok((_, tm)) => tm,
            Err(e) => {
                let _ = writeln!(out, "{name:<22} load failed: {e}");
                continue;
            }
        };
        match seamless_stage(&tm, 0, &Budget::unlimited()) {
            Ok(o) => {
                let t = &o.timings;
                let total = t.field_ms + t.topology_ms + t.integration_ms;
                let _ = writeln!(
                    out,
                    "{:<22} {:>6} {:>5} {:>5} {:>4} {:>4} {:>5} {:>9.1e} {:>8.1} {:>8.1} {:>8.1} {:>8.1}",
                    name,
                    o.mesh.n_tris(),
                    o.field.singularities.len(),
                    o.field.corners_fixed,
                    o.field.dipoles.len(),
                    o.seamless.iterations,
                    o.seamless.flipped,
                    o.seamless.max_seam_error,
                    t.field_ms,
                    t.topology_ms,
                    t.integration_ms,
                    total
                );
                tf.push(t.field_ms);
                tt.push(t.topology_ms);
                ti.push(t.integration_ms);
                tot.push(total);
            }
            Err(e) => {
                let _ = writeln!(out, "{name:<22} failed: {e}");
            }
        }
    }
    let _ = writeln!(
        out,
        "{:<22} {:>6} {:>5} {:>5} {:>4} {:>4} {:>5} {:>9} {:>8.1} {:>8.1} {:>8.1} {:>8.1}",
        "median",
        "",
        "",
        "",
        "",
        "",
        "",
        "",
        median(tf),
        median(tt),
        median(ti),
        median(tot)
    );
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    #[ignore]
    fn bench_print() {
        let dir = crate::field::topology::tests::shapes_dir();
        eprintln!("{}", bench_seamless(&dir));
    }
}

#[cfg(test)]
mod debug {
    use super::*;
    use crate::field::prep::prepare;

    /// Reweighting variants on the hard shapes.
    #[test]
    #[ignore]
    fn flips_report() {
        for name in [
            "dart_10deg",
            "star5_tip20",
            "star8_tip30",
            "keyhole",
            "seal_glazing",
        ] {
            let tm = prepare(
                load_shape(
                    &crate::field::topology::tests::shapes_dir().join(format!("{name}.json")),
                )
                .expect("load")
                .1,
            );
            let cf = cross_field(&tm, &Budget::unlimited()).expect("field");
            let mut topo = Topology::new(&tm, &cf);
            topo.fix_low_corners(&tm, &Budget::unlimited())
                .expect("fix");
            topo.resmooth(&tm, &Budget::unlimited()).expect("re");
            let lay = layout(&tm, &topo).expect("layout");
            let mut integ = Integrator::new(&tm, &lay, &[]).expect("integ");
            let vt = seamless::vertex_triangles(&tm);
            for (ring, fac) in [
                (false, 2.0),
                (true, 1.1),
                (true, 1.25),
                (true, 1.5),
                (false, 1.5),
            ] {
                let mut w = vec![1.0; tm.n_tris()];
                let mut line = String::new();
                for _ in 0..25 {
                    let x = integ.solve(&w).expect("solve");
                    let uv = seamless::corner_uv(&lay, &x);
                    let fl = flipped(&uv);
                    line += &format!(" {}", fl.len());
                    if fl.is_empty() {
                        break;
                    }
                    if ring {
                        for t in seamless::vertex_ring(&tm, &vt, &fl) {
                            w[t] = (w[t] * fac).min(1e4);
                        }
                    }
                    for &t in &fl {
                        w[t] = (w[t] * 2.0).min(1e4);
                    }
                }
                eprintln!("{name} ring {ring} x{fac}:{line}");
            }
        }
    }
}

#[cfg(test)]
#[allow(dead_code)]
pub(crate) mod svg_debug {
    use super::*;
    use std::fmt::Write;

    /// Mesh-space picture: boundary, crosses every few triangles, singularities, flipped triangles, cut graph.
    pub fn field_svg(
        tm: &TriMesh,
        topo: &Topology,
        lay: Option<&Layout>,
        flips: &[usize],
        path: &str,
    ) {
        let (lo, hi) = crate::geom::bbox(tm.verts.iter().copied());
        let s = 1000.0 / (hi[0] - lo[0]).max(hi[1] - lo[1]);
        let tx = |p: [f64; 2]| ((p[0] - lo[0]) * s + 10.0, (hi[1] - p[1]) * s + 10.0);
        let mut o = String::new();
        let _ = writeln!(o, "<svg xmlns='http://www.w3.org/2000/svg' width='1020' height='1020'><rect width='100%' height='100%' fill='white'/>");
        for h in 0..tm.opp.len() as u32 {
            if tm.constrained[h as usize] {
                let (a, b) = (
                    tx(tm.verts[tm.from(h) as usize]),
                    tx(tm.verts[tm.to(h) as usize]),
                );
                let _ = writeln!(o, "<line x1='{:.1}' y1='{:.1}' x2='{:.1}' y2='{:.1}' stroke='black' stroke-width='1.5'/>", a.0, a.1, b.0, b.1);
            }
            if let Some(l) = lay {
                if l.cut[h as usize] && h < tm.opp[h as usize] {
                    let (a, b) = (
                        tx(tm.verts[tm.from(h) as usize]),
                        tx(tm.verts[tm.to(h) as usize]),
                    );
                    let _ = writeln!(o, "<line x1='{:.1}' y1='{:.1}' x2='{:.1}' y2='{:.1}' stroke='orange' stroke-width='1'/>", a.0, a.1, b.0, b.1);
                }
            }
        }
        let step = (tm.n_tris() / 3000).max(1);
        let r = 0.35 * tm.h;
        for t in (0..tm.n_tris()).step_by(step) {
            let c = tm.centroid(t);
            let th = topo.theta[t];
            for k in 0..2 {
                let a = th + k as f64 * std::f64::consts::FRAC_PI_2;
                let d = [r * a.cos(), r * a.sin()];
                let (p, q) = (tx(crate::geom::sub(c, d)), tx(crate::geom::add(c, d)));
                let _ = writeln!(o, "<line x1='{:.1}' y1='{:.1}' x2='{:.1}' y2='{:.1}' stroke='#88a' stroke-width='0.5'/>", p.0, p.1, q.0, q.1);
            }
        }
        for &t in flips {
            let pts: Vec<String> = tm.tris[t]
                .iter()
                .map(|&v| {
                    let p = tx(tm.verts[v as usize]);
                    format!("{:.1},{:.1}", p.0, p.1)
                })
                .collect();
            let _ = writeln!(o, "<polygon points='{}' fill='red'/>", pts.join(" "));
        }
        for (v, d) in topo.singularities(tm) {
            let p = tx(tm.verts[v as usize]);
            let col = if d < 4 { "blue" } else { "green" };
            let _ = writeln!(
                o,
                "<circle cx='{:.1}' cy='{:.1}' r='4' fill='{col}'/>",
                p.0, p.1
            );
        }
        let _ = writeln!(o, "</svg>");
        let _ = std::fs::write(path, o);
    }

    /// uv picture: every triangle, flipped ones red.
    pub fn uv_svg(tm: &TriMesh, uv: &[[f64; 2]], path: &str) {
        let (lo, hi) = crate::geom::bbox(uv.iter().copied());
        let s = 1000.0 / (hi[0] - lo[0]).max(hi[1] - lo[1]);
        let tx = |p: [f64; 2]| ((p[0] - lo[0]) * s + 10.0, (hi[1] - p[1]) * s + 10.0);
        let mut o = String::new();
        let _ = writeln!(o, "<svg xmlns='http://www.w3.org/2000/svg' width='1020' height='1020'><rect width='100%' height='100%' fill='white'/>");
        for t in 0..tm.n_tris() {
            let pts: Vec<String> = (0..3)
                .map(|i| {
                    let p = tx(uv[3 * t + i]);
                    format!("{:.1},{:.1}", p.0, p.1)
                })
                .collect();
            let fl = seamless::uv_det(uv, t) <= 0.0;
            let _ = writeln!(
                o,
                "<polygon points='{}' fill='{}' stroke='#999' stroke-width='0.2'/>",
                pts.join(" "),
                if fl { "red" } else { "none" }
            );
        }
        let _ = writeln!(o, "</svg>");
        let _ = std::fs::write(path, o);
    }
}
