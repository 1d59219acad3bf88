//! `quadmesh bench DIR --scale`: cost against mesh size. Each case of DIR (default gear and plate_holes) is meshed
//! at h / k for every k (default 1, 2, 4, 8, 10), each run in a child process of this binary (`quadmesh mesh`) so
//! that its peak RSS (`wait4` rusage) is the run's own. Per run: quads, the library call's time and its stages
//! (the answer's `timings_ms`), min scaled Jacobian, irregular vertices, boundary distance, peak RSS, and Gmsh's
//! Frontal-Delaunay-for-quads + subdivision time on the same request (`scripts/gmsh_quad.py`) when gmsh imports,
//! so the ratio is measured in one run.
//!
//! With `--repeat N` every (case, k) runs N times in N rounds (each round all k of a case, Gmsh beside each run),
//! and a row shows the fastest round of each: on a shared machine the other tenants only ever add time, so the
//! minimum is the closest reading of an idle machine, and the rounds interleave so that every k meets the same
//! load. The growth line gives the best-of-N ratio and each round's own (paired) ratio.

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

/// The parts of an answer the table reads (the vertices and quads are skipped unread); a missing part reads as
/// NaN or "?" in its columns.
#[derive(serde::Deserialize)]
struct AnswerFigures {
    #[serde(default)]
    timings_ms: serde_json::Map<String, serde_json::Value>,
    #[serde(default)]
    quality: serde_json::Value,
    #[serde(default)]
    diagnostics: AlgorithmOnly,
}

#[derive(serde::Deserialize)]
struct AlgorithmOnly {
    algorithm: String,
}

impl Default for AlgorithmOnly {
    fn default() -> Self {
        AlgorithmOnly {
            algorithm: "?".into(),
        }
    }
}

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
    // only the small parts of the answer: parsing the whole of a 200k-quad answer would raise this process's peak
    // RSS, which the next child inherits at its spawn (wait4 reports the larger of the two)
    let a: AnswerFigures = serde_json::from_reader(std::io::BufReader::new(
        std::fs::File::open(&out).map_err(|e| e.to_string())?,
    ))
    .map_err(|e| e.to_string())?;
    let total_ms: f64 = if a.timings_ms.is_empty() {
        f64::NAN
    } else {
        a.timings_ms.values().filter_map(|v| v.as_f64()).sum()
    };
    let stage_ms: Vec<f64> = STAGES
        .iter()
        .map(|s| {
            a.timings_ms
                .get(*s)
                .and_then(|v| v.as_f64())
                .unwrap_or(f64::NAN)
                .max(0.0)
        })
        .collect();
    let other_ms = total_ms - stage_ms.iter().filter(|v| v.is_finite()).sum::<f64>();
    let q = |key: &str| a.quality.get(key);
    let irregular = ["irregular_interior", "irregular_boundary"]
        .iter()
        .map(|key| q(key).and_then(|v| v.as_u64()).unwrap_or(0))
        .sum();
    let figure = |key: &str| q(key).and_then(|v| v.as_f64()).unwrap_or(f64::NAN);
    let _ = std::fs::remove_file(&out);
    let gmsh = gmsh_run(&case, h / k);
    Ok(Row {
        case: name.to_string(),
        k,
        quads: q("quads").and_then(|v| v.as_u64()).unwrap_or(0),
        algorithm: a.diagnostics.algorithm.clone(),
        total_ms,
        stage_ms,
        other_ms,
        min_sj: figure("min_scaled_jacobian"),
        irregular,
        hd: figure("boundary_hausdorff_rel"),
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
/// The growth of time between two k of one case: (best-of-rounds time ratio, quads ratio, each round's time
/// ratio), when both ran.
fn growth(rounds: &[Vec<Row>], case: &str, k0: f64, k1: f64) -> Option<(f64, f64, Vec<f64>)> {
    let find = |rows: &[Row], k: f64| rows.iter().position(|r| r.case == case && r.k == k);
    let first = rounds.first()?;
    let (i0, i1) = (find(first, k0)?, find(first, k1)?);
    let best = |i: usize| {
        rounds
            .iter()
            .map(|r| r[i].total_ms)
            .fold(f64::INFINITY, f64::min)
    };
    let paired = rounds
        .iter()
        .map(|r| r[i1].total_ms / r[i0].total_ms)
        .collect();
    Some((
        best(i1) / best(i0),
        first[i1].quads as f64 / first[i0].quads.max(1) as f64,
        paired,
    ))
}

/// The row shown for one (case, k): the fastest round's times and stages (its mesh is every round's: the
/// pipeline is deterministic), the highest peak RSS, and the fastest Gmsh run.
fn best_of(runs: Vec<Row>) -> Option<Row> {
    let rss = runs.iter().map(|r| r.rss_mib).fold(0.0, f64::max);
    let gmsh = runs
        .iter()
        .filter_map(|r| r.gmsh)
        .min_by(|a, b| a.0.total_cmp(&b.0));
    let mut best = runs
        .into_iter()
        .min_by(|a, b| a.total_ms.total_cmp(&b.total_ms))?;
    best.rss_mib = rss;
    best.gmsh = gmsh;
    Some(best)
}

/// `quadmesh bench DIR --scale`: the table (markdown) and the growth lines; empty `cases` or `ks` mean the defaults;
/// `repeat` rounds (at least 1).
pub fn run(dir: &Path, cases: &[String], ks: &[f64], repeat: usize) -> Result<String, String> {
    let repeat = repeat.max(1);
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
         (scripts/gmsh_quad.py) in the same run; the fastest of {repeat} interleaved rounds per row\n",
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
    let mut requests = Vec::new();
    for name in cases {
        let path = dir.join(format!("{name}.json"));
        let req: serde_json::Value = serde_json::from_slice(
            &std::fs::read(&path).map_err(|e| format!("{}: {e}", path.display()))?,
        )
        .map_err(|e| format!("{}: {e}", path.display()))?;
        let h = case_h(&req).ok_or_else(|| format!("{name}: no options.target_edge_length"))?;
        requests.push((name, req, h));
    }
    // rounds[r]: every (case, k) once, in table order
    let mut rounds: Vec<Vec<Row>> = Vec::new();
    for _ in 0..repeat {
        let mut rows = Vec::new();
        for (name, req, h) in &requests {
            for &k in ks {
                rows.push(one_run(name, req, *h, k, &tmp)?);
            }
        }
        rounds.push(rows);
    }
    let n_rows = rounds.first().map_or(0, Vec::len);
    let mut by_row: Vec<Vec<Row>> = (0..n_rows).map(|_| Vec::new()).collect();
    let growths: Vec<_> = cases
        .iter()
        .map(|name| growth(&rounds, name, 4.0, 8.0))
        .collect();
    for rows in rounds {
        for (i, r) in rows.into_iter().enumerate() {
            by_row[i].push(r);
        }
    }
    for runs in by_row {
        if let Some(row) = best_of(runs) {
            write_row(&mut out, &row);
        }
    }
    for (name, g) in cases.iter().zip(growths) {
        if let Some((t, q, paired)) = g {
            let per_round: Vec<String> = paired.iter().map(|p| format!("{p:.2}")).collect();
            let _ = writeln!(
                out,
                "\n{name}: k 4 → 8: {q:.2}× the quads, {t:.2}× the time (fastest rounds; round by round {})",
                per_round.join(", ")
            );
        }
    }
    let _ = std::fs::remove_dir_all(&tmp);
    Ok(out)
}
