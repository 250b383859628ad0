//! `scpg sweep` (part of the binary, not the library): plan, list, run locally or on Slurm,
//! status, collect.

use crate::{install_stop_handler, say, SweepAction, SweepArgs};
use anyhow::{bail, Context, Result};
use scpg::sweep::collect::{self, counts};
use scpg::sweep::local::{self, LocalOptions, Workers};
use scpg::sweep::slurm;
use scpg::sweep::table::TaskStatus;
use scpg::sweep::task::{self, TaskOutcome};
use scpg::sweep::{describe_values, Plan, PlanRecord, SlurmSection};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// `scpg sweep …`; returns the exit status.
pub fn main(a: SweepArgs) -> Result<i32> {
    match a.action {
        Some(SweepAction::Status { dir }) => return status(&dir),
        Some(SweepAction::Collect { dir }) => {
            let c = collect::collect(&dir)?;
            report_collected(&dir, &c);
            return Ok(0);
        }
        None => {}
    }
    let file = a
        .file
        .clone()
        .expect("clap requires FILE without a subcommand");
    let plan = Plan::load(&file, &a.set)?;
    let dir = a
        .out
        .clone()
        .unwrap_or_else(|| Path::new("runs").join(format!("sweep-{}", plan.name)));
    if a.dry_run {
        return dry_run(&plan, &dir);
    }
    if let Some(i) = a.task {
        return run_task(&plan, &dir, i, a.threads);
    }
    // What Slurm is asked for is checked before the folder is made.
    let slurm_opts = (a.engine == "slurm")
        .then(|| -> Result<SlurmSection> {
            let o = slurm_options(&plan, &a);
            slurm::check_options(&o)?;
            Ok(o)
        })
        .transpose()?;
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    plan.record().write(&dir)?;
    match slurm_opts {
        Some(o) => slurm_engine(&plan, &file, &dir, &a, &o),
        None => local_engine(&plan, &dir, &a),
    }
}

/// The sweep file's `[slurm]` with the flags on top.
fn slurm_options(plan: &Plan, a: &SweepArgs) -> SlurmSection {
    SlurmSection {
        time: a.time.clone().unwrap_or_else(|| plan.slurm.time.clone()),
        mem: a.mem.clone().unwrap_or_else(|| plan.slurm.mem.clone()),
        cpus_per_task: a.cpus_per_task.unwrap_or(plan.slurm.cpus_per_task).max(1),
        partition: a
            .partition
            .clone()
            .unwrap_or_else(|| plan.slurm.partition.clone()),
        max_running: a.jobs.unwrap_or(plan.slurm.max_running),
    }
}

fn dry_run(plan: &Plan, dir: &Path) -> Result<i32> {
    say(format_args!(
        "{}: {} tasks ({} of {}), base {}, into {}",
        plan.file,
        plan.tasks.len(),
        match plan.mode {
            scpg::sweep::Mode::Product => "product",
            scpg::sweep::Mode::Zip => "zip",
        },
        plan.axes
            .iter()
            .map(|a| format!("{} ({})", a.key, a.values.len()))
            .collect::<Vec<_>>()
            .join(", "),
        plan.base,
        dir.display()
    ));
    for t in &plan.tasks {
        say(format_args!(
            "{:>5} {} {:<10} {}",
            t.index,
            t.id,
            task::state(dir, &t.id).status.name(),
            describe_values(&plan.axes, &t.values)
        ));
    }
    Ok(0)
}

/// One task in this process (a worker of the pool, or a Slurm array task).
fn run_task(plan: &Plan, dir: &Path, i: usize, threads: Option<usize>) -> Result<i32> {
    let Some(t) = plan.tasks.get(i) else {
        bail!(
            "--task {i} is out of range (allowed: 0..={} for the {} tasks of {})",
            plan.tasks.len().saturating_sub(1),
            plan.tasks.len(),
            plan.file
        );
    };
    // The plan the sweep folder was made with must be this one (the file may have changed
    // since the sweep was submitted).
    if let Ok(rec) = PlanRecord::read(dir) {
        match rec.tasks.get(i) {
            Some(r) if r.id == t.id => {}
            other => bail!(
                "{} has changed since {} was planned: task {i} is now {} ({}), the sweep folder has {}",
                plan.file,
                dir.display(),
                t.id,
                describe_values(&plan.axes, &t.values),
                other.map_or("no such task".to_string(), |r| r.id.clone())
            ),
        }
    }
    scpg::sim::set_threads(threads);
    let stop = Arc::new(AtomicBool::new(false));
    install_stop_handler(stop.clone())?;
    let what = describe_values(&plan.axes, &t.values);
    let code = match task::run(dir, t, &plan.base_file, &stop)? {
        TaskOutcome::AlreadyDone => {
            say(format_args!("task {i} ({what}): finished before, skipped"));
            0
        }
        TaskOutcome::RunningElsewhere => {
            say(format_args!(
                "task {i} ({what}): another process runs it, skipped"
            ));
            0
        }
        TaskOutcome::Done => {
            say(format_args!(
                "task {i} ({what}): done -> {}",
                task::task_dir(dir, &t.id).display()
            ));
            0
        }
        TaskOutcome::Interrupted => {
            eprintln!("task {i} ({what}): interrupted (redone by the next run of the sweep)");
            130
        }
        TaskOutcome::Failed(e) => {
            eprintln!("task {i} ({what}): failed: {e}");
            1
        }
    };
    Ok(code)
}

fn local_engine(plan: &Plan, dir: &Path, a: &SweepArgs) -> Result<i32> {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    // Sized to what is left to run, so a resumed sweep of few tasks gives them the cores.
    let pending = local::todo(plan, dir);
    let (jobs, threads) = local::default_jobs_threads(cores, pending.0.len(), a.jobs);
    let threads = a.threads.unwrap_or(threads);
    let opts = LocalOptions {
        exe: std::env::current_exe().context("finding the scpg executable")?,
        jobs,
        threads,
        cli_set: a.set.clone(),
        quiet: a.quiet,
    };
    let stop = Arc::new(AtomicBool::new(false));
    let workers: Workers = Arc::new(Mutex::new(Vec::new()));
    {
        let (stop, workers) = (stop.clone(), workers.clone());
        ctrlc::set_handler(move || {
            if stop.swap(true, Ordering::SeqCst) {
                local::kill_workers(&workers);
                eprintln!("\nsecond interrupt: workers killed (their tasks are redone next time)");
                std::process::exit(130);
            }
            eprintln!("\ninterrupt: no new tasks; the running ones stop after their step (again to kill them)");
            local::stop_workers(&workers);
        })
        .context("installing the handler of SIGINT, SIGTERM and SIGHUP")?;
    }
    eprintln!(
        "sweep {}: {} tasks, {jobs} workers × {threads} threads, into {}",
        plan.name,
        plan.tasks.len(),
        dir.display()
    );
    let r = local::run_pool(plan, dir, pending, &opts, &stop, &workers)?;
    let c = collect::collect(dir)?;
    say(format_args!(
        "sweep {}: {} done now, {} finished before, {} failed, {} stopped, {} run elsewhere",
        plan.name, r.done, r.skipped, r.failed, r.stopped, r.elsewhere
    ));
    report_collected(dir, &c);
    Ok(if r.stopped > 0 {
        130
    } else if counts(&c.table)[1] > 0 {
        1
    } else {
        0
    })
}

fn absolute(p: &Path) -> Result<PathBuf> {
    std::path::absolute(p).with_context(|| format!("making {} absolute", p.display()))
}

fn slurm_engine(
    plan: &Plan,
    file: &Path,
    dir: &Path,
    a: &SweepArgs,
    o: &SlurmSection,
) -> Result<i32> {
    let (todo, done, elsewhere) = local::todo(plan, dir);
    if todo.is_empty() {
        say(format_args!(
            "sweep {}: nothing to submit ({done} finished, {elsewhere} running elsewhere)",
            plan.name
        ));
    } else {
        std::fs::create_dir_all(dir.join("logs"))
            .with_context(|| format!("creating {}", dir.display()))?;
        let exe = std::env::current_exe().context("finding the scpg executable")?;
        let (file, adir) = (absolute(file)?, absolute(dir)?);
        // One array holds at most MaxArraySize tasks: more are submitted as several arrays,
        // `sweep.sbatch`, `sweep-1.sbatch`, …
        let chunk = slurm::max_array_size().max(1);
        for (k, part) in todo.chunks(chunk).enumerate() {
            let text = slurm::script(plan, part, &exe, &file, &adir, &a.set, o)?;
            let script = dir.join(if k == 0 {
                "sweep.sbatch".to_string()
            } else {
                format!("sweep-{k}.sbatch")
            });
            scpg::output::write_bytes(&script, text.as_bytes())?;
            let id = slurm::submit(&script)?;
            slurm::record_job(dir, &id)?;
            say(format_args!(
                "sweep {}: submitted array job {id} ({} tasks; {done} finished before) -> scpg sweep status {}",
                plan.name,
                part.len(),
                dir.display()
            ));
        }
    }
    if !a.wait {
        return Ok(0);
    }
    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = stop.clone();
        ctrlc::set_handler(move || {
            stop.store(true, Ordering::SeqCst);
        })
        .context("installing the handler of SIGINT, SIGTERM and SIGHUP")?;
    }
    let jobs = slurm::jobs(dir);
    let bar = if a.quiet {
        indicatif::ProgressBar::hidden()
    } else {
        indicatif::ProgressBar::with_draw_target(
            Some(plan.tasks.len() as u64),
            indicatif::ProgressDrawTarget::stderr(),
        )
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{prefix} [{bar:30.cyan/blue}] {pos}/{len} {msg} elapsed {elapsed}",
        )
        .expect("static template")
        .progress_chars("=> "),
    );
    bar.set_prefix(format!("sweep {} (slurm)", plan.name));
    let rec = plan.record();
    loop {
        let q = slurm::queued(&jobs)?;
        let c = counts(&collect::table(dir, &rec));
        bar.set_position((c[0] + c[1]) as u64);
        let running = q.iter().filter(|(_, s)| s == "RUNNING").count();
        bar.set_message(format!(
            "done {} failed {} running {running} queued {}",
            c[0],
            c[1],
            q.len() - running
        ));
        if q.is_empty() {
            break;
        }
        if stop.load(Ordering::SeqCst) {
            bar.finish_and_clear();
            eprintln!(
                "stopped waiting; the jobs go on: scpg sweep status {}",
                dir.display()
            );
            return Ok(130);
        }
        std::thread::sleep(Duration::from_millis(1000));
    }
    bar.finish_and_clear();
    let c = collect::collect(dir)?;
    report_collected(dir, &c);
    let n = counts(&c.table);
    Ok(if n[1] + n[3] + n[4] > 0 { 1 } else { 0 })
}

fn report_collected(dir: &Path, c: &collect::Collected) {
    let n = counts(&c.table);
    say(format_args!(
        "{}: {} tasks: {} done, {} failed, {} running, {} incomplete, {} pending; wrote {} files ({}, {}, {} plots)",
        dir.display(),
        c.table.rows.len(),
        n[0],
        n[1],
        n[2],
        n[3],
        n[4],
        c.files.len(),
        "results.csv",
        "results.jsonl",
        c.files.iter().filter(|f| f.starts_with("plots/")).count()
    ));
    for r in c
        .table
        .rows
        .iter()
        .filter(|r| r.status == TaskStatus::Failed)
        .take(10)
    {
        say(format_args!(
            "  failed: task {} ({}): {}",
            r.index,
            r.id,
            r.error.as_deref().unwrap_or("?")
        ));
    }
}

fn status(dir: &Path) -> Result<i32> {
    let rec = PlanRecord::read(dir)?;
    let t = collect::table(dir, &rec);
    let n = counts(&t);
    say(format_args!(
        "sweep {} ({}): {} tasks: {} done, {} failed, {} running, {} incomplete, {} pending",
        rec.name,
        dir.display(),
        t.rows.len(),
        n[0],
        n[1],
        n[2],
        n[3],
        n[4]
    ));
    for r in t
        .rows
        .iter()
        .filter(|r| matches!(r.status, TaskStatus::Failed | TaskStatus::Incomplete))
        .take(20)
    {
        say(format_args!(
            "  {}: task {} ({}): {}",
            r.status.name(),
            r.index,
            r.id,
            r.error.as_deref().unwrap_or("")
        ));
    }
    let jobs = slurm::jobs(dir);
    if !jobs.is_empty() {
        match slurm::queued(&jobs) {
            Ok(q) => {
                let mut states: std::collections::BTreeMap<&str, usize> = Default::default();
                for (_, s) in &q {
                    *states.entry(s.as_str()).or_default() += 1;
                }
                say(format_args!(
                    "slurm jobs {}: {} array tasks in the queue{}",
                    jobs.join(", "),
                    q.len(),
                    if states.is_empty() {
                        String::new()
                    } else {
                        format!(
                            " ({})",
                            states
                                .iter()
                                .map(|(s, k)| format!("{k} {}", s.to_lowercase()))
                                .collect::<Vec<_>>()
                                .join(", ")
                        )
                    }
                ));
            }
            Err(e) => say(format_args!("slurm jobs {}: {e:#}", jobs.join(", "))),
        }
    }
    Ok(0)
}
