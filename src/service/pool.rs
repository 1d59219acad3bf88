//! A bounded CPU pool: N worker threads, a bounded queue, back-pressure (503 + Retry-After when full), a
//! queue timeout, a deadline per job counted from when it starts, cancellation, panic isolation, draining.
//!
//! The queue timeout is kept while the job waits: inside a tokio runtime a timer answers 503 at the timeout and
//! the job is skipped when a worker reaches it; the worker also refuses a job that waited too long.

use crate::budget::Budget;
use crate::problem::{Problem, ProblemKind};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicU8, AtomicUsize, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender, TrySendError};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::sync::oneshot;

type Task = Box<dyn FnOnce(Option<Problem>) + Send>;

/// A job's life: waiting in the queue, taken by a worker, or answered 503 by its queue timer.
const QUEUED: u8 = 0;
const STARTED: u8 = 1;
const EXPIRED: u8 = 2;

struct Job {
    task: Task,
    enqueued: Instant,
}

#[derive(Debug, Clone)]
pub struct PoolConfig {
    pub workers: usize,
    pub queue: usize,
    pub queue_timeout: Duration,
}

struct Shared {
    queued: AtomicUsize,
    running: AtomicUsize,
    /// Exponential moving average of job run time, microseconds.
    avg_us: AtomicU64,
    draining: AtomicBool,
    cfg: PoolConfig,
}

/// Cheap to clone; all clones share the workers.
#[derive(Clone)]
pub struct Pool {
    tx: SyncSender<Job>,
    shared: Arc<Shared>,
}

impl Pool {
    pub fn new(cfg: PoolConfig) -> Pool {
        tune_allocator();
        let workers = cfg.workers.max(1);
        let (tx, rx) = sync_channel::<Job>(cfg.queue.max(1));
        let rx = Arc::new(Mutex::new(rx));
        let shared = Arc::new(Shared {
            queued: AtomicUsize::new(0),
            running: AtomicUsize::new(0),
            avg_us: AtomicU64::new(200_000),
            draining: AtomicBool::new(false),
            cfg: PoolConfig { workers, ..cfg },
        });
        for i in 0..workers {
            let rx = rx.clone();
            let sh = shared.clone();
            let spawned = std::thread::Builder::new()
                .name(format!("quadmesh-worker-{i}"))
                .spawn(move || worker(rx, sh));
            if let Err(e) = spawned {
                tracing::error!(error = %e, "could not start a worker thread");
            }
        }
        Pool { tx, shared }
    }

    pub fn queued(&self) -> usize {
        self.shared.queued.load(Ordering::Relaxed)
    }
    pub fn running(&self) -> usize {
        self.shared.running.load(Ordering::Relaxed)
    }
    pub fn workers(&self) -> usize {
        self.shared.cfg.workers
    }
    pub fn is_draining(&self) -> bool {
        self.shared.draining.load(Ordering::Relaxed)
    }
    /// Stop accepting jobs: queued ones are answered 503, running ones finish.
    pub fn drain(&self) {
        self.shared.draining.store(true, Ordering::Relaxed);
    }

    fn retry_after(&self) -> u64 {
        let avg = self.shared.avg_us.load(Ordering::Relaxed) as f64 / 1e6;
        let ahead = (self.queued() + self.running()) as f64;
        ((ahead * avg / self.workers() as f64).ceil() as u64).max(1)
    }

    /// Submits `f`, run on a worker with a budget of `deadline` counted from its start and the given cancel flag.
    /// Err at once (503) when the queue is full or the pool drains.
    pub fn submit<R, F>(
        &self,
        deadline: Duration,
        cancel: Arc<AtomicBool>,
        f: F,
    ) -> Result<oneshot::Receiver<Result<R, Problem>>, Problem>
    where
        R: Send + 'static,
        F: FnOnce(&Budget) -> Result<R, Problem> + Send + 'static,
    {
        if self.is_draining() {
            return Err(shutting_down());
        }
        let (otx, orx) = oneshot::channel();
        let otx = Arc::new(Mutex::new(Some(otx)));
        let state = Arc::new(AtomicU8::new(QUEUED));
        let sh = self.shared.clone();
        let (task_tx, task_state) = (otx.clone(), state.clone());
        let enqueued = Instant::now();
        let task: Task = Box::new(move |refused: Option<Problem>| {
            if task_state
                .compare_exchange(QUEUED, STARTED, Ordering::AcqRel, Ordering::Acquire)
                .is_err()
            {
                return; // answered by the queue timer already
            }
            let Some(otx) = task_tx.lock().ok().and_then(|mut t| t.take()) else {
                return;
            };
            if let Some(p) = refused {
                let _ = otx.send(Err(p));
                return;
            }
            // the queue wait of every job that runs (the load test checks it stays below the queue timeout)
            metrics::histogram!("quadmesh_queue_wait_seconds")
                .record(enqueued.elapsed().as_secs_f64());
            if cancel.load(Ordering::Relaxed) {
                let _ = otx.send(Err(Problem::new(
                    ProblemKind::Cancelled,
                    "the client went away before the job started",
                )));
                return;
            }
            let budget = Budget::with_cancel(deadline, cancel);
            let start = Instant::now();
            let out = catch_unwind(AssertUnwindSafe(|| f(&budget)));
            let us = start.elapsed().as_micros() as u64;
            let old = sh.avg_us.load(Ordering::Relaxed);
            sh.avg_us.store((old * 7 + us) / 8, Ordering::Relaxed);
            let res = match out {
                Ok(r) => r,
                Err(payload) => {
                    let msg = payload
                        .downcast_ref::<&str>()
                        .map(|s| s.to_string())
                        .or_else(|| payload.downcast_ref::<String>().cloned())
                        .unwrap_or_else(|| "unknown panic".into());
                    tracing::error!(panic = %msg, "a meshing job panicked; the worker keeps serving");
                    Err(Problem::new(
                        ProblemKind::Internal,
                        "the meshing job failed unexpectedly (a bug); it has been logged",
                    ))
                }
            };
            let _ = otx.send(res);
        });
        self.shared.queued.fetch_add(1, Ordering::Relaxed);
        match self.tx.try_send(Job {
            task,
            enqueued: Instant::now(),
        }) {
            Ok(()) => {
                metrics::gauge!("quadmesh_queue_depth").set(self.queued() as f64);
                if let Ok(rt) = tokio::runtime::Handle::try_current() {
                    let timeout = self.shared.cfg.queue_timeout;
                    rt.spawn(async move {
                        tokio::time::sleep(timeout).await;
                        if state
                            .compare_exchange(QUEUED, EXPIRED, Ordering::AcqRel, Ordering::Acquire)
                            .is_ok()
                        {
                            if let Some(tx) = otx.lock().ok().and_then(|mut t| t.take()) {
                                let _ = tx.send(Err(queue_timed_out(timeout, timeout)));
                            }
                        }
                    });
                }
                Ok(orx)
            }
            Err(TrySendError::Full(_)) | Err(TrySendError::Disconnected(_)) => {
                self.shared.queued.fetch_sub(1, Ordering::Relaxed);
                let mut p = Problem::new(
                    ProblemKind::Overloaded,
                    format!(
                        "all {} workers are busy and the queue of {} is full; retry later",
                        self.workers(),
                        self.shared.cfg.queue
                    ),
                );
                p.retry_after = Some(self.retry_after());
                Err(p)
            }
        }
    }
}

fn queue_timed_out(waited: Duration, timeout: Duration) -> Problem {
    let mut p = Problem::new(
        ProblemKind::Overloaded,
        format!(
            "the job waited {} ms in the queue, past the queue timeout of {} ms",
            waited.as_millis(),
            timeout.as_millis()
        ),
    );
    p.retry_after = Some(1);
    p
}

/// glibc's allocator settings for a long-running service, applied once before the first job (with a thread that
/// returns free pages to the OS every 5 s): a fixed mmap
/// threshold (glibc otherwise raises it to the largest block freed, up to 32 MiB, so the solver's big matrices
/// land in the heaps and fragment them) and at most two arenas per core (instead of eight) so that freed memory
/// is shared by the worker threads rather than kept per thread.
pub fn tune_allocator() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        #[cfg(all(target_os = "linux", target_env = "gnu"))]
        // SAFETY: mallopt only changes allocator parameters; it takes no pointers.
        unsafe {
            libc::mallopt(libc::M_MMAP_THRESHOLD, 256 * 1024);
            let cores = std::thread::available_parallelism().map_or(2, |n| n.get());
            libc::mallopt(libc::M_ARENA_MAX, (2 * cores).min(64) as libc::c_int);
        }
        // the HTTP threads free memory between jobs too (answers, refused requests): trim every few seconds
        #[cfg(all(target_os = "linux", target_env = "gnu"))]
        let _ = std::thread::Builder::new()
            .name("quadmesh-trim".into())
            .spawn(|| loop {
                std::thread::sleep(std::time::Duration::from_secs(5));
                release_memory();
            });
    });
}

/// Hands the freed memory of a finished job back to the OS. glibc keeps the peak of each thread's arena
/// otherwise, so RSS climbs with the largest concurrent jobs seen (measured: 292 → 379 MiB over three load runs of
/// the default path) even though nothing leaks.
fn release_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: malloc_trim only returns free pages of the allocator's heaps to the OS; it takes no pointers.
    unsafe {
        libc::malloc_trim(0);
    }
}

fn shutting_down() -> Problem {
    let mut p = Problem::new(
        ProblemKind::ShuttingDown,
        "the service is shutting down and takes no new jobs",
    );
    p.retry_after = Some(1);
    p
}

fn worker(rx: Arc<Mutex<Receiver<Job>>>, sh: Arc<Shared>) {
    loop {
        let job = {
            let Ok(guard) = rx.lock() else { return };
            match guard.recv() {
                Ok(j) => j,
                Err(_) => return,
            }
        };
        sh.queued.fetch_sub(1, Ordering::Relaxed);
        metrics::gauge!("quadmesh_queue_depth").set(sh.queued.load(Ordering::Relaxed) as f64);
        if sh.draining.load(Ordering::Relaxed) {
            (job.task)(Some(shutting_down()));
            continue;
        }
        let waited = job.enqueued.elapsed();
        if waited > sh.cfg.queue_timeout {
            (job.task)(Some(queue_timed_out(waited, sh.cfg.queue_timeout)));
            continue;
        }
        sh.running.fetch_add(1, Ordering::Relaxed);
        metrics::gauge!("quadmesh_jobs_in_flight").set(sh.running.load(Ordering::Relaxed) as f64);
        (job.task)(None);
        release_memory();
        sh.running.fetch_sub(1, Ordering::Relaxed);
        metrics::gauge!("quadmesh_jobs_in_flight").set(sh.running.load(Ordering::Relaxed) as f64);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    fn cfg(w: usize, q: usize) -> PoolConfig {
        PoolConfig {
            workers: w,
            queue: q,
            queue_timeout: Duration::from_secs(30),
        }
    }
    #[tokio::test]
    async fn full_queue_is_refused_with_retry_after() {
        let pool = Pool::new(cfg(1, 1));
        let gate = Arc::new(AtomicBool::new(false));
        let mut rxs = Vec::new();
        let mut refused = 0;
        for _ in 0..4 {
            let g = gate.clone();
            match pool.submit(
                Duration::from_secs(5),
                Arc::new(AtomicBool::new(false)),
                move |_| {
                    while !g.load(Ordering::Relaxed) {
                        std::thread::sleep(Duration::from_millis(2));
                    }
                    Ok(1)
                },
            ) {
                Ok(rx) => rxs.push(rx),
                Err(p) => {
                    assert_eq!(p.kind, ProblemKind::Overloaded);
                    assert!(p.retry_after.unwrap_or(0) >= 1);
                    refused += 1;
                }
            }
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        assert_eq!(refused, 2);
        gate.store(true, Ordering::Relaxed);
        for rx in rxs {
            assert_eq!(rx.await.ok().and_then(|r| r.ok()), Some(1));
        }
    }
    #[tokio::test]
    async fn queue_timeout_answers_while_the_job_waits_and_the_job_never_runs() {
        let pool = Pool::new(PoolConfig {
            workers: 1,
            queue: 4,
            queue_timeout: Duration::from_millis(100),
        });
        let gate = Arc::new(AtomicBool::new(false));
        let g = gate.clone();
        let first = pool
            .submit(
                Duration::from_secs(5),
                Arc::new(AtomicBool::new(false)),
                move |_| {
                    while !g.load(Ordering::Relaxed) {
                        std::thread::sleep(Duration::from_millis(2));
                    }
                    Ok(())
                },
            )
            .expect("queued");
        tokio::time::sleep(Duration::from_millis(20)).await;
        let ran = Arc::new(AtomicBool::new(false));
        let r = ran.clone();
        let t = Instant::now();
        let second = pool
            .submit(
                Duration::from_secs(5),
                Arc::new(AtomicBool::new(false)),
                move |_| {
                    r.store(true, Ordering::Relaxed);
                    Ok(())
                },
            )
            .expect("queued");
        let got = second.await.expect("answered");
        let waited = t.elapsed();
        assert_eq!(got.err().map(|p| p.kind), Some(ProblemKind::Overloaded));
        assert!(
            waited >= Duration::from_millis(100) && waited < Duration::from_millis(600),
            "{waited:?}"
        );
        gate.store(true, Ordering::Relaxed);
        assert!(first.await.expect("answered").is_ok());
        // the worker skips the expired job and takes the next one
        let third = pool
            .submit(
                Duration::from_secs(5),
                Arc::new(AtomicBool::new(false)),
                |_| Ok(()),
            )
            .expect("queued");
        assert!(third.await.expect("answered").is_ok());
        assert!(!ran.load(Ordering::Relaxed), "the expired job ran");
    }
    #[tokio::test]
    async fn panic_is_contained() {
        let pool = Pool::new(cfg(1, 4));
        let rx = pool.submit(
            Duration::from_secs(5),
            Arc::new(AtomicBool::new(false)),
            |_| -> Result<u32, Problem> { panic!("boom") },
        );
        let r = rx.expect("queued").await.expect("answered");
        assert_eq!(r.err().map(|p| p.kind), Some(ProblemKind::Internal));
        let rx = pool.submit(
            Duration::from_secs(5),
            Arc::new(AtomicBool::new(false)),
            |_| Ok(7u32),
        );
        assert_eq!(rx.expect("queued").await.ok().and_then(|r| r.ok()), Some(7));
    }
    #[tokio::test]
    async fn deadline_is_cooperative() {
        let pool = Pool::new(cfg(1, 4));
        let rx = pool.submit(
            Duration::from_millis(50),
            Arc::new(AtomicBool::new(false)),
            |b| -> Result<(), Problem> {
                loop {
                    b.check(crate::budget::Stage::Render)?;
                    std::thread::sleep(Duration::from_millis(1));
                }
            },
        );
        let r = rx.expect("queued").await.expect("answered");
        assert_eq!(r.err().map(|p| p.kind), Some(ProblemKind::DeadlineExceeded));
    }
}
