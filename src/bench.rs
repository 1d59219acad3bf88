//! `quadmesh bench DIR`: every case file in DIR through the library call, per-case stage times (median of the
//! repetitions) and quad counts, per algorithm.

use crate::budget::Budget;
use crate::pipeline::{self, Limits};
use crate::request::{Algorithm, MeshRequest};
use std::fmt::Write;
use std::path::Path;
use std::time::{Duration, Instant};

fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

pub fn run(dir: &Path, repeat: usize) -> Result<String, String> {
    let mut files: Vec<_> = std::fs::read_dir(dir)
        .map_err(|e| format!("{}: {e}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.extension().is_some_and(|x| x == "json")
                && !p.to_string_lossy().ends_with(".meta.json")
        })
        .collect();
    files.sort();
    let mut out = String::new();
    let _ = writeln!(
        out,
        "# quadmesh bench: {} cases in {}, median of {repeat} runs, this machine ({} cores)",
        files.len(),
        dir.display(),
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
    );
    let _ = writeln!(
        out,
        "{:<22} {:<10} {:>7} {:>7} {:>7} {:>6} {:>7} {:>6} {:>9} {:>9} {:>9}",
        "case",
        "algorithm",
        "tris",
        "quads",
        "q/(A/h2)",
        "minSJ",
        "meanSJ",
        "irreg",
        "tri_ms",
        "mesh_ms",
        "total_ms"
    );
    let mut totals = Vec::new();
    let mut sjs = Vec::new();
    let mut irrs = Vec::new();
    let mut ok = 0;
    for f in &files {
        let body = std::fs::read(f).map_err(|e| format!("{}: {e}", f.display()))?;
        let mut req: MeshRequest = match pipeline::parse_request(&body) {
            Ok(r) => r,
            Err(p) => {
                let _ = writeln!(out, "{:<22} parse error: {}", f.display(), p.detail);
                continue;
            }
        };
        let name = req.name.clone().unwrap_or_else(|| {
            f.file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default()
        });
        let mut o = req.options.clone().unwrap_or_default();
        o.algorithm = Some(Algorithm::TriSplit);
        req.options = Some(o);
        let mut tri = Vec::new();
        let mut meshms = Vec::new();
        let mut total = Vec::new();
        let mut last = None;
        for _ in 0..repeat {
            let t0 = Instant::now();
            match pipeline::mesh(
                &req,
                &Limits::default(),
                &Budget::new(Duration::from_secs(300)),
            ) {
                Ok(m) => {
                    total.push(t0.elapsed().as_secs_f64() * 1e3);
                    tri.push(
                        m.answer
                            .timings_ms
                            .get("triangulate")
                            .copied()
                            .unwrap_or(0.0),
                    );
                    meshms.push(m.answer.timings_ms.get("tri_split").copied().unwrap_or(0.0));
                    last = Some(m);
                }
                Err(p) => {
                    let _ = writeln!(out, "{name:<22} error: {}", p.detail);
                    break;
                }
            }
        }
        let Some(m) = last else { continue };
        ok += 1;
        let a = &m.answer;
        let hq = a.diagnostics.target_edge_length;
        let area: f64 = a
            .quads
            .iter()
            .map(|q| crate::geom::loop_area(&q.map(|i| a.vertices[i as usize])))
            .sum();
        let irr = a.quality.irregular_interior + a.quality.irregular_boundary;
        let tm = median(&mut total);
        totals.push(tm);
        sjs.push(a.quality.figures.min_scaled_jacobian);
        irrs.push(irr as f64);
        let _ = writeln!(
            out,
            "{:<22} {:<10} {:>7} {:>7} {:>7.2} {:>6.3} {:>7.3} {:>6} {:>9.2} {:>9.2} {:>9.2}",
            name,
            a.diagnostics.algorithm,
            a.diagnostics.triangles,
            a.quads.len(),
            a.quads.len() as f64 / (area / (hq * hq)),
            a.quality.figures.min_scaled_jacobian,
            a.quality.figures.mean_scaled_jacobian,
            irr,
            median(&mut tri),
            median(&mut meshms),
            tm
        );
    }
    let _ = writeln!(
        out,
        "# tri-split: {ok}/{} valid all-quad meshes; median min SJ {:.3}; median irregular vertices {:.0}; median time {:.2} ms",
        files.len(),
        median(&mut sjs),
        median(&mut irrs),
        median(&mut totals)
    );
    Ok(out)
}
