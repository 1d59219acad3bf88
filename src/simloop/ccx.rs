//! Running the solver on an iteration's directory and reading what it converged.
//!
//! The solver is CalculiX (`ccx -i JOB`, or any command taking the same arguments). Its exit status and its
//! "Job finished" line are recorded but decide nothing alone: CalculiX can finish through inverted elements,
//! so the loop judges the increments itself. What it reads:
//! - the `.dat` file: one `displacements (vx,vy,vz) for set ALL and time T` block per converged increment (the
//!   deck's `*NODE PRINT, NSET=all` / `U`, `deck::prepare` adds it); T is the total time over the steps. A
//!   block printed twice at one time (the user's deck printed U of `all` as well) is kept once;
//! - the log's `*ERROR` lines, the reason a run stopped early.

use std::io::Read;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// One converged increment: its total time and the displacement of every mesh node (node id - 1).
#[derive(Debug, Clone)]
pub struct Increment {
    pub time: f64,
    pub u: Vec<[f64; 2]>,
}

/// What a solver run left.
#[derive(Debug, Clone)]
pub struct SolverRun {
    /// Exit status 0 and "Job finished" in its output.
    pub finished: bool,
    /// Why it stopped when it did not finish: its first `*ERROR` line, a time-out, or the exit status.
    pub message: Option<String>,
    pub seconds: f64,
}

/// How often a running solver is polled for its end or its time-out.
const POLL: Duration = Duration::from_millis(50);

/// Runs `cmd` (a program and its arguments, split at white space) with `-i job` in `dir`; its output goes to
/// `dir/solver.log`. Killed after `timeout`.
pub fn run(cmd: &str, dir: &Path, job: &str, timeout: Duration) -> std::io::Result<SolverRun> {
    let mut words = cmd.split_whitespace();
    let program = words
        .next()
        .ok_or_else(|| std::io::Error::other("--solver is empty"))?;
    let log = std::fs::File::create(dir.join("solver.log"))?;
    let t0 = Instant::now();
    let mut child = Command::new(program)
        .args(words)
        .arg("-i")
        .arg(job)
        .current_dir(dir)
        .stdin(Stdio::null())
        .stdout(log.try_clone()?)
        .stderr(log)
        .spawn()
        .map_err(|e| {
            std::io::Error::new(e.kind(), format!("cannot run the solver `{program}`: {e}"))
        })?;
    let status = loop {
        if let Some(s) = child.try_wait()? {
            break Some(s);
        }
        if t0.elapsed() > timeout {
            let _ = child.kill();
            let _ = child.wait();
            break None;
        }
        std::thread::sleep(POLL);
    };
    let seconds = t0.elapsed().as_secs_f64();
    let mut text = String::new();
    std::fs::File::open(dir.join("solver.log"))?.read_to_string(&mut text)?;
    let error = text
        .lines()
        .find(|l| l.contains("*ERROR"))
        .map(|l| l.trim().to_string());
    let Some(status) = status else {
        return Ok(SolverRun {
            finished: false,
            message: Some(format!(
                "the solver ran past its time-out of {} s and was stopped",
                timeout.as_secs()
            )),
            seconds,
        });
    };
    let finished = status.success() && text.contains("Job finished") && error.is_none();
    let message =
        if finished {
            None
        } else {
            Some(error.unwrap_or_else(|| {
                format!("the solver exited with {status} without \"Job finished\"")
            }))
        };
    Ok(SolverRun {
        finished,
        message,
        seconds,
    })
}

/// The header of a displacement block of set ALL: its time.
fn block_time(line: &str) -> Option<f64> {
    let l = line.trim();
    let rest = l.strip_prefix("displacements (vx,vy,vz) for set ALL and time")?;
    rest.trim().parse().ok()
}

/// Every converged increment of a `.dat` file for a mesh of `nodes` nodes. A block with a missing or unreadable
/// row ends the reading (a run killed while writing): the increments before it are kept.
pub fn increments(dat: &str, nodes: usize) -> Vec<Increment> {
    let mut out: Vec<Increment> = Vec::new();
    let mut lines = dat.lines();
    while let Some(line) = lines.next() {
        let Some(time) = block_time(line) else {
            continue;
        };
        let mut u = vec![[f64::NAN; 2]; nodes];
        let mut seen = 0;
        for row in lines.by_ref() {
            let f: Vec<&str> = row.split_whitespace().collect();
            if f.is_empty() {
                if seen > 0 {
                    break;
                }
                continue;
            }
            let (Some(id), Some(x), Some(y)) = (
                f[0].parse::<usize>().ok(),
                f.get(1).and_then(|v| v.parse::<f64>().ok()),
                f.get(2).and_then(|v| v.parse::<f64>().ok()),
            ) else {
                break;
            };
            if (1..=nodes).contains(&id) {
                u[id - 1] = [x, y];
                seen += 1;
            }
        }
        if seen != nodes || u.iter().any(|p| !p[0].is_finite() || !p[1].is_finite()) {
            break;
        }
        if out
            .last()
            .is_some_and(|l| (l.time - time).abs() <= 1e-12 * time.abs().max(1.0))
        {
            continue;
        }
        out.push(Increment { time, u });
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    const DAT: &str = "\n displacements (vx,vy,vz) for set ALL and time  0.2500000E+00\n\n\
        \x20        1  1.000000E-01  0.000000E+00  0.000000E+00\n\
        \x20        2  0.000000E+00 -2.000000E-01  0.000000E+00\n\n\
        \x20displacements (vx,vy,vz) for set ALL and time  0.2500000E+00\n\n\
        \x20        1  1.000000E-01  0.000000E+00  0.000000E+00\n\
        \x20        2  0.000000E+00 -2.000000E-01  0.000000E+00\n\n\
        \x20forces (fx,fy,fz) for set TOP and time  0.5000000E+00\n\n\
        \x20        2  1.0  2.0  0.0\n\n\
        \x20displacements (vx,vy,vz) for set ALL and time  0.5000000E+00\n\n\
        \x20        1  2.000000E-01  0.000000E+00  0.000000E+00\n\
        \x20        2  0.000000E+00 -4.000000E-01  0.000000E+00\n\n\
        \x20displacements (vx,vy,vz) for set ALL and time  0.7500000E+00\n\n\
        \x20        1  3.000000E-01  0.000000E+00  0.000000E+00\n";

    #[test]
    fn blocks_are_read_once_per_time_and_a_truncated_block_ends_the_reading() {
        let inc = increments(DAT, 2);
        assert_eq!(inc.len(), 2, "{inc:?}");
        assert!((inc[0].time - 0.25).abs() < 1e-12 && (inc[1].time - 0.5).abs() < 1e-12);
        assert_eq!(inc[1].u, vec![[0.2, 0.0], [0.0, -0.4]]);
        // a block of another set is not a displacement block; a different node count reads nothing
        assert!(increments(DAT, 3).is_empty());
    }
}
