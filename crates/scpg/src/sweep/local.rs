//! The local engine: a bounded pool of worker processes, each `scpg sweep FILE --task I` (the
//! same command a Slurm array task runs), with one progress bar for the whole sweep.
//!
//! Workers run in process groups of their own, so a Ctrl-C at the terminal reaches the pool
//! only; the pool then stops launching and hands each running worker one SIGTERM, which stops
//! it after its current step with its folder written (`interrupted`, redone by the next run). A
//! second signal kills the workers at once (their folders are left `running`, also redone).

use super::table::TaskStatus;
use super::task;
use super::Plan;
use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// How the pool runs.
#[derive(Debug, Clone)]
pub struct LocalOptions {
    /// The `scpg` executable the workers run.
    pub exe: PathBuf,
    /// Worker processes at once.
    pub jobs: usize,
    /// Threads of each worker (its spiking network's step and decoder solves).
    pub threads: usize,
    /// `--set` overrides given on the command line (passed on to every worker).
    pub cli_set: Vec<String>,
    /// No progress bar.
    pub quiet: bool,
}

/// The default pool on `cores` cores: one worker per core, one thread each, but never more
/// workers than tasks (then the spare cores go to the workers' threads).
pub fn default_jobs_threads(cores: usize, tasks: usize, jobs: Option<usize>) -> (usize, usize) {
    let cores = cores.max(1);
    let jobs = jobs.unwrap_or(cores).clamp(1, tasks.max(1));
    (jobs, (cores / jobs).max(1))
}

/// What a pool run did.
#[derive(Debug, Clone, Default)]
pub struct PoolReport {
    /// Tasks that had finished before (skipped).
    pub skipped: usize,
    /// Tasks another process was running (skipped).
    pub elsewhere: usize,
    /// Tasks run to the end now.
    pub done: usize,
    /// Tasks that failed now.
    pub failed: usize,
    /// Tasks stopped by a signal, or not started because of one.
    pub stopped: usize,
}

/// Running workers, for the signal handler: (task index, pid).
pub type Workers = Arc<Mutex<Vec<(usize, u32)>>>;

fn signal(pid: u32, sig: &str) {
    let _ = Command::new("kill")
        .args([sig, &pid.to_string()])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status();
}

/// Hands each running worker one SIGTERM (the pool's first stop).
pub fn stop_workers(workers: &Workers) {
    for &(_, pid) in workers.lock().unwrap_or_else(|e| e.into_inner()).iter() {
        signal(pid, "-TERM");
    }
}

/// Kills every running worker (the pool's second stop).
pub fn kill_workers(workers: &Workers) {
    for &(_, pid) in workers.lock().unwrap_or_else(|e| e.into_inner()).iter() {
        signal(pid, "-KILL");
    }
}

fn worker(plan: &Plan, dir: &Path, opts: &LocalOptions, index: usize) -> Result<Child> {
    let logs = dir.join("logs");
    std::fs::create_dir_all(&logs).with_context(|| format!("creating {}", logs.display()))?;
    let log_path = logs.join(format!("task-{index}.log"));
    let log = std::fs::File::create(&log_path)
        .with_context(|| format!("creating {}", log_path.display()))?;
    let mut cmd = Command::new(&opts.exe);
    cmd.arg("sweep")
        .arg(&plan.file)
        .arg("--out")
        .arg(dir)
        .arg("--task")
        .arg(index.to_string())
        .arg("--threads")
        .arg(opts.threads.to_string());
    for s in &opts.cli_set {
        cmd.arg("--set").arg(s);
    }
    cmd.env("RAYON_NUM_THREADS", opts.threads.to_string())
        .stdin(Stdio::null())
        .stdout(log.try_clone()?)
        .stderr(log)
        .process_group(0);
    cmd.spawn()
        .with_context(|| format!("starting the worker {}", opts.exe.display()))
}

/// The tasks of `plan` to run now in the sweep folder `dir` (not done, not running elsewhere),
/// and how many are done and running elsewhere.
pub fn todo(plan: &Plan, dir: &Path) -> (Vec<usize>, usize, usize) {
    let (mut todo, mut done, mut elsewhere) = (Vec::new(), 0, 0);
    for t in &plan.tasks {
        match task::state(dir, &t.id).status {
            TaskStatus::Done => done += 1,
            TaskStatus::Running => elsewhere += 1,
            _ => todo.push(t.index),
        }
    }
    (todo, done, elsewhere)
}

/// Run the tasks `pending` = [`todo()`]`(plan, dir)` (to run, done, running elsewhere) of `plan`
/// into the sweep folder `dir` with a pool of `opts.jobs` workers. `stop` (set by the caller's
/// signal handler) stops launching; the handler itself forwards the signal to `workers`
/// ([`stop_workers`]).
pub fn run_pool(
    plan: &Plan,
    dir: &Path,
    pending: (Vec<usize>, usize, usize),
    opts: &LocalOptions,
    stop: &AtomicBool,
    workers: &Workers,
) -> Result<PoolReport> {
    let (todo, skipped, elsewhere) = pending;
    let mut report = PoolReport {
        skipped,
        elsewhere,
        ..Default::default()
    };
    let bar = if opts.quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::with_draw_target(Some(todo.len() as u64), ProgressDrawTarget::stderr())
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{prefix} [{bar:30.cyan/blue}] {pos}/{len} {msg} elapsed {elapsed} ETA {eta}",
        )
        .expect("static template")
        .progress_chars("=> "),
    );
    bar.set_prefix(format!("sweep {}", plan.name));
    bar.enable_steady_tick(Duration::from_millis(250));
    let mut queue = todo.into_iter();
    // Each worker has a thread that waits for it and reports its exit: the pool wakes the moment
    // a worker ends (no polling gap between tasks), and at least every 250 ms for the bar.
    let (tx, rx) = std::sync::mpsc::channel::<(usize, std::io::Result<std::process::ExitStatus>)>();
    let mut running = 0usize;
    let message =
        |r: &PoolReport, n: usize| format!("done {} failed {} running {n}", r.done, r.failed);
    loop {
        while running < opts.jobs && !stop.load(Ordering::SeqCst) {
            let Some(i) = queue.next() else { break };
            let mut child = match worker(plan, dir, opts, i) {
                Ok(c) => c,
                Err(e) => {
                    // Nothing more starts; the running workers are stopped and waited for.
                    stop_workers(workers);
                    for _ in 0..running {
                        let _ = rx.recv();
                    }
                    return Err(e);
                }
            };
            workers
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .push((i, child.id()));
            // A signal between the check above and the push has not reached this worker.
            if stop.load(Ordering::SeqCst) {
                signal(child.id(), "-TERM");
            }
            let tx = tx.clone();
            std::thread::spawn(move || {
                let _ = tx.send((i, child.wait()));
            });
            running += 1;
        }
        bar.set_message(message(&report, running));
        if running == 0 {
            break;
        }
        let (i, status) = match rx.recv_timeout(Duration::from_millis(250)) {
            Ok(v) => v,
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => continue,
            Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => {
                anyhow::bail!("lost track of the workers")
            }
        };
        running -= 1;
        let status = status.context("waiting for a worker")?;
        workers
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .retain(|&(j, _)| j != i);
        match task::state(dir, &plan.tasks[i].id).status {
            TaskStatus::Done => report.done += 1,
            // Another process took the task between the plan and the worker's lock.
            TaskStatus::Running => report.elsewhere += 1,
            _ if stop.load(Ordering::SeqCst) => report.stopped += 1,
            _ => {
                report.failed += 1;
                bar.suspend(|| {
                    eprintln!(
                        "task {i} failed (exit status {}): see {}",
                        status.code().map_or("signal".into(), |c| c.to_string()),
                        dir.join("logs").join(format!("task-{i}.log")).display()
                    )
                });
            }
        }
        bar.inc(1);
    }
    report.stopped += queue.count();
    bar.finish_and_clear();
    Ok(report)
}
