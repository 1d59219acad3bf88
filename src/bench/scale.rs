//! `quadmesh bench DIR --scale`: cost against mesh size. Each case of DIR (default gear and plate_holes) is meshed
//! at h / k for every k (default 1, 2, 4, 8, 10), each run in a child process of this binary (`quadmesh mesh`) so
//! that its peak RSS (`wait4` rusage) is the run's own. Per run: quads, the library call's time and its stages
//! (the answer's `timings_ms`), min scaled Jacobian, irregular vertices, boundary distance, peak RSS, and Gmsh's
//! Frontal-Delaunay-for-quads + subdivision time on the same request (`scripts/gmsh_quad.py`) when gmsh imports,
//! so the ratio is measured in one run.

use std::fmt::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Instant;

/// The cases the scaling table is about when the command names none: a gear (many corners, no irregular
/// vertex) and a plate with holes (many loops).
pub const DEFAULT_CASES: [&str; 2] = ["gear", "plate_holes"];
/// The refinement factors of the table: h / k.
pub const DEFAULT_KS: [f64; 5] = [1.0, 2.0, 4.0, 8.0, 10.0];
/// The stages shown in their own column (the answer's `timings_ms` keys); the rest are summed as "other".
const STAGES: [&str; 7] = [
    "triangulate",
    "field",
    "topology",
    "integration",
    "quantization",
    "extraction",
    "smoothing",
];

/// One run of the table.
struct Row {
    case: String,
    k: f64,
    quads: u64,
    algorithm: String,
    total_ms: f64,
    stage_ms: Vec<f64>,
    other_ms: f64,
    min_sj: f64,
    irregular: u64,
    hd: f64,
    rss_mib: f64,
    wall_ms: f64,
    gmsh: Option<(f64, u64)>,
}

/// A child process's exit status and peak RSS in KiB.
fn run_measured(cmd: &mut Command) -> Result<(bool, i64), String> {
    let child = cmd
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .map_err(|e| format!("spawn: {e}"))?;
    let pid = child.id() as libc::pid_t;
    let mut status: libc::c_int = 0;
    // SAFETY: rusage is plain data filled by the kernel; the pid is our own child, reaped here once.
    let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
    let r = unsafe { libc::wait4(pid, &mut status, 0, &mut ru) };
    if r != pid {
        return Err("wait4 failed".into());
    }
    let ok = libc::WIFEXITED(status) && libc::WEXITSTATUS(status) == 0;
    Ok((ok, ru.ru_maxrss))
}

/// The case's h: its `options.target_edge_length` (a case without one is refused: h/k needs an h).
fn case_h(req: &serde_json::Value) -> Option<f64> {
    req.pointer("/options/target_edge_length")
        .and_then(serde_json::Value::as_f64)
}

fn num(v: &serde_json::Value, p: &str) -> f64 {
    v.pointer(p)
        .and_then(serde_json::Value::as_f64)
        .unwrap_or(f64::NAN)
}

/// Gmsh beside the run: `scripts/gmsh_quad.py` from the working directory, when python3 and gmsh are there.
fn gmsh_run(case: &Path, h: f64) -> Option<(f64, u64)> {
    let script = Path::new("scripts/gmsh_quad.py");
    if !script.exists() {
        return None;
    }
    let out = Command::new("python3")
        .arg(script)
        .arg(case)
        .arg(h.to_string())
        .stderr(Stdio::null())
        .output()
        .ok()?;
    if !out.status.success() {
        return None;
    }
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).ok()?;
    Some((num(&v, "/ms"), v.get("quads")?.as_u64()?))
}

/// Meshes one case at h / k in a child process and reads its answer.
fn one_run(name: &str, req: &serde_json::Value, h: f64, k: f64, tmp: &Path) -> Result<Row, String> {
    let mut r = req.clone();
    r["options"]["target_edge_length"] = serde_json::json!(h / k);
    r["options"]["max_quads"] = serde_json::json!(1_000_000);
    let case = tmp.join(format!("{name}_k{k}.json"));
    let out = tmp.join(format!("{name}_k{k}.out.json"));
    std::fs::write(&case, r.to_string()).map_err(|e| e.to_string())?;
    let exe = std::env::current_exe().map_err(|e| e.to_string())?;
    let t0 = Instant::now();
    let (ok, rss_kib) = run_measured(Command::new(exe).arg("mesh").arg(&case).arg("-o").arg(&out))?;
    let wall_ms = t0.elapsed().as_secs_f64() * 1e3;
    if !ok {
        return Err(format!("{name} k={k}: quadmesh mesh failed"));
    }
    let a: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&out).map_err(|e| e.to_string())?)
            .map_err(|e| e.to_string())?;
    let timings = a.get("timings_ms").and_then(|t| t.as_object());
    let total_ms: f64 = timings.map_or(f64::NAN, |t| t.values().filter_map(|v| v.as_f64()).sum());
    let stage_ms: Vec<f64> = STAGES
        .iter()
        .map(|s| num(&a, &format!("/timings_ms/{s}")).max(0.0))
        .collect();
    let other_ms = total_ms - stage_ms.iter().filter(|v| v.is_finite()).sum::<f64>();
    let irregular = ["/quality/irregular_interior", "/quality/irregular_boundary"]
        .iter()
        .map(|p| a.pointer(p).and_then(|v| v.as_u64()).unwrap_or(0))
        .sum();
    let _ = std::fs::remove_file(&out);
    let gmsh = gmsh_run(&case, h / k);
    Ok(Row {
        case: name.to_string(),
        k,
        quads: a
            .pointer("/quality/quads")
            .and_then(|v| v.as_u64())
            .unwrap_or(0),
        algorithm: a
            .pointer("/diagnostics/algorithm")
            .and_then(|v| v.as_str())
            .unwrap_or("?")
            .to_string(),
        total_ms,
        stage_ms,
        other_ms,
        min_sj: num(&a, "/quality/min_scaled_jacobian"),
        irregular,
        hd: num(&a, "/quality/boundary_hausdorff_rel"),
        rss_mib: rss_kib as f64 / 1024.0,
        wall_ms,
        gmsh,
    })
}

fn write_row(out: &mut String, r: &Row) {
    let _ = write!(
        out,
        "| {} | {} | {} | {} | {:.2} |",
        r.case,
        r.k,
        r.quads,
        r.algorithm,
        r.total_ms / 1e3
    );
    for s in &r.stage_ms {
        let _ = write!(out, " {:.0} |", s);
    }
    let _ = write!(
        out,
        " {:.0} | {:.3} | {} | {:.3} | {:.0} | {:.2} |",
        r.other_ms,
        r.min_sj,
        r.irregular,
        r.hd,
        r.rss_mib,
        r.wall_ms / 1e3
    );
    match r.gmsh {
        Some((ms, q)) => {
            let _ = writeln!(out, " {:.2} | {} | {:.2} |", ms / 1e3, q, r.total_ms / ms);
        }
        None => out.push_str(" - | - | - |\n"),
    }
}

/// The growth of wall time between two k of one case (the k = 4 → 8 figure), when both ran.
fn growth(rows: &[Row], case: &str, k0: f64, k1: f64) -> Option<(f64, f64)> {
    let find = |k: f64| rows.iter().find(|r| r.case == case && r.k == k);
    let (a, b) = (find(k0)?, find(k1)?);
    Some((
        b.total_ms / a.total_ms,
        b.quads as f64 / a.quads.max(1) as f64,
    ))
}

/// `quadmesh bench DIR --scale`: the table (markdown) and the growth lines; empty `cases` or `ks` mean the defaults.
pub fn run(dir: &Path, cases: &[String], ks: &[f64]) -> Result<String, String> {
    let default_cases: Vec<String> = DEFAULT_CASES.map(String::from).to_vec();
    let cases = if cases.is_empty() {
        &default_cases
    } else {
        cases
    };
    let ks = if ks.is_empty() { &DEFAULT_KS[..] } else { ks };
    let tmp: PathBuf = std::env::temp_dir().join(format!("quadmesh-scale-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).map_err(|e| e.to_string())?;
    let mut out = String::new();
    let _ = writeln!(
        out,
        "# quadmesh bench --scale: {} at h/k, k = {:?}; each run a child `quadmesh mesh` (time: library call, stages \
         from timings_ms; RSS: the child's peak); gmsh: Frontal-Delaunay quads + recombination + subdivision \
         (scripts/gmsh_quad.py) in the same run\n",
        cases.join(", "),
        ks
    );
    out.push_str("| case | k | quads | algorithm | time s |");
    for s in STAGES {
        let _ = write!(out, " {s} ms |");
    }
    out.push_str(" other ms | min SJ | irregular | hd/h | peak RSS MiB | process s | gmsh s | gmsh quads | ratio |\n");
    out.push_str(&"|---".repeat(5 + STAGES.len() + 9));
    out.push_str("|\n");
    let mut rows = Vec::new();
    for name in cases {
        let path = dir.join(format!("{name}.json"));
        let req: serde_json::Value = serde_json::from_slice(
            &std::fs::read(&path).map_err(|e| format!("{}: {e}", path.display()))?,
        )
        .map_err(|e| format!("{}: {e}", path.display()))?;
        let h = case_h(&req).ok_or_else(|| format!("{name}: no options.target_edge_length"))?;
        for &k in ks {
            let row = one_run(name, &req, h, k, &tmp)?;
            write_row(&mut out, &row);
            rows.push(row);
        }
    }
    for name in cases {
        if let Some((t, q)) = growth(&rows, name, 4.0, 8.0) {
            let _ = writeln!(
                out,
                "\n{name}: k 4 → 8: {q:.2}× the quads, {t:.2}× the time"
            );
        }
    }
    let _ = std::fs::remove_dir_all(&tmp);
    Ok(out)
}
