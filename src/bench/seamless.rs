//! `quadmesh bench --seamless`: the first half of quadcover (cross field, topology, seamless map) on every shape of
//! a directory, and the shape loader the stage tests share.

use crate::budget::Budget;
use crate::input::domain::{validate_polygon, PolygonDomain};
use crate::mesh::trimesh::TriMesh;
use crate::problem::{Problem, ProblemKind, Result};
use crate::quadcover::seamless::seamless_stage;
use crate::request::{Geometry, MeshRequest};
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
        ..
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
    let tm = crate::input::triangulate::triangulate_uniform(&d, h / 3.0, h, &Budget::unlimited())?;
    Ok((d, tm))
}

/// Runs the seamless stage on every shape of a directory (seed 0); one line per shape and the medians.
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
        "{:<22} {:>6} {:>5} {:>5} {:>4} {:>4} {:>5} {:>9} {:>8} {:>8} {:>8} {:>8} {:>8}",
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
        "total",
        "cpu"
    );
    let (mut tf, mut tt, mut ti, mut tot, mut tcpu) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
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
        let cpu0 = thread_cpu_ms();
        match seamless_stage(&tm, None, Default::default(), &Budget::unlimited()) {
            Ok(o) => {
                let cpu = thread_cpu_ms() - cpu0;
                let t = &o.timings;
                let total = t.field_ms + t.topology_ms + t.integration_ms;
                let _ = writeln!(
                    out,
                    "{:<22} {:>6} {:>5} {:>5} {:>4} {:>4} {:>5} {:>9.1e} {:>8.1} {:>8.1} {:>8.1} {:>8.1} {:>8.1}",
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
                    total,
                    cpu
                );
                tcpu.push(cpu);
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
        "{:<22} {:>6} {:>5} {:>5} {:>4} {:>4} {:>5} {:>9} {:>8.1} {:>8.1} {:>8.1} {:>8.1} {:>8.1}",
        "median",
        "",
        "",
        "",
        "",
        "",
        "",
        "",
        super::median(&mut tf),
        super::median(&mut tt),
        super::median(&mut ti),
        super::median(&mut tot),
        super::median(&mut tcpu)
    );
    let _ = writeln!(
        out,
        "columns: triangles (prepared), interior singularities, low-angle corner fixes, dipoles, solves of the kept \
         integration, flipped triangles, max seam error / uv diagonal; wall ms of field, topology, integration, total; \
         thread CPU ms of the whole stage (less sensitive to a loaded machine)"
    );
    out
}

/// CPU time of the calling thread, ms.
fn thread_cpu_ms() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime only writes the timespec it is given
    let r = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    if r != 0 {
        return f64::NAN;
    }
    ts.tv_sec as f64 * 1e3 + ts.tv_nsec as f64 * 1e-6
}
