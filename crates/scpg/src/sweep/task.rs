//! One task of a sweep: its folder `tasks/<id>` (an ordinary run folder), the lock that keeps two
//! processes from running it at once (`locks/<id>.lock`), and the state read from its folder.

use super::table::TaskStatus;
use super::Task;
use crate::sim::{NoProgress, StopReason};
use anyhow::{Context, Result};
use std::fs::{File, TryLockError};
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

/// The run folder of task `id` in the sweep folder `dir`.
pub fn task_dir(dir: &Path, id: &str) -> PathBuf {
    dir.join("tasks").join(id)
}

fn lock_path(dir: &Path, id: &str) -> PathBuf {
    dir.join("locks").join(format!("{id}.lock"))
}

/// A worker's error that left no summary (the folder could not be made, …): `tasks/<id>.error`.
fn error_path(dir: &Path, id: &str) -> PathBuf {
    dir.join("tasks").join(format!("{id}.error"))
}

/// What a task's folder says.
#[derive(Debug, Clone)]
pub struct TaskState {
    /// Where it stands.
    pub status: TaskStatus,
    /// `summary.json`, when there is one that parses.
    pub summary: Option<serde_json::Value>,
    /// Why it failed or is incomplete.
    pub error: Option<String>,
    /// Its `summary.json` exists but could not be read: the folder must not be removed.
    pub unreadable: bool,
}

/// Whether another process holds the task's lock (it is running the task now).
fn locked_elsewhere(dir: &Path, id: &str) -> bool {
    let Ok(f) = File::open(lock_path(dir, id)) else {
        return false;
    };
    // A shared lock fails only while a worker holds the exclusive one; it is released at once.
    matches!(f.try_lock_shared(), Err(TryLockError::WouldBlock))
}

/// The state of task `id` in the sweep folder `dir`, from its folder and lock.
pub fn state(dir: &Path, id: &str) -> TaskState {
    folder_state(dir, id, locked_elsewhere(dir, id))
}

/// The state from the folder, `running` telling whether a worker holds the lock.
fn folder_state(dir: &Path, id: &str, running: bool) -> TaskState {
    let path = task_dir(dir, id).join("summary.json");
    let summary = match std::fs::read_to_string(&path) {
        Ok(t) => serde_json::from_str::<serde_json::Value>(&t).ok(),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => None,
        // A summary that exists but cannot be read (a network file system's hiccup, a
        // permission) says nothing about the run: the task is reported failed and its folder is
        // never removed for it.
        Err(e) => {
            return TaskState {
                status: TaskStatus::Failed,
                summary: None,
                error: Some(format!("cannot read {}: {e}", path.display())),
                unreadable: true,
            }
        }
    };
    let worker_error = std::fs::read_to_string(error_path(dir, id)).ok();
    let (status, error) = match (&summary, running) {
        (_, true) => (TaskStatus::Running, None),
        (Some(s), false) => {
            let reason = s
                .get("stop_reason")
                .and_then(|r| r.as_str())
                .unwrap_or("")
                .to_string();
            if s.get("complete").and_then(|c| c.as_bool()) == Some(true) {
                (TaskStatus::Done, None)
            } else if reason.starts_with("error") {
                (TaskStatus::Failed, Some(reason))
            } else {
                let why = if reason == "running" {
                    "left running (killed, cancelled or crashed)".to_string()
                } else {
                    reason
                };
                (TaskStatus::Incomplete, Some(why))
            }
        }
        (None, false) => match worker_error {
            Some(e) => (TaskStatus::Failed, Some(e.trim().to_string())),
            None if task_dir(dir, id).exists() => (
                TaskStatus::Incomplete,
                Some("no summary (killed before it started)".into()),
            ),
            None => (TaskStatus::Pending, None),
        },
    };
    TaskState {
        status,
        summary,
        error,
        unreadable: false,
    }
}

/// How [`run`] ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum TaskOutcome {
    /// It had finished before: nothing was run.
    AlreadyDone,
    /// Another process holds its lock: nothing was run.
    RunningElsewhere,
    /// It ran and finished.
    Done,
    /// It was stopped by a signal; the folder says `interrupted` (redone next time).
    Interrupted,
    /// It ran and failed; the reason is in its folder.
    Failed(String),
}

/// Run one task in this process into `tasks/<id>` of `dir`, under its lock: skipped when it
/// finished before or another process runs it; a folder left incomplete (or failed) is removed
/// and run again. A failure is recorded in the folder (its summary, or `tasks/<id>.error`) and
/// returned as [`TaskOutcome::Failed`], not as an error; errors are what left no record (the
/// lock or the folder could not be made).
pub fn run(dir: &Path, task: &Task, base_file: &str, stop: &AtomicBool) -> Result<TaskOutcome> {
    for sub in ["tasks", "locks"] {
        let d = dir.join(sub);
        std::fs::create_dir_all(&d).with_context(|| format!("creating {}", d.display()))?;
    }
    let lp = lock_path(dir, &task.id);
    let lock = File::options()
        .create(true)
        .truncate(false)
        .write(true)
        .open(&lp)
        .with_context(|| format!("opening the lock {}", lp.display()))?;
    // A status reader holds a shared lock for an instant: retry briefly before concluding that
    // another worker runs the task.
    let t0 = Instant::now();
    loop {
        match lock.try_lock() {
            Ok(()) => break,
            Err(TryLockError::WouldBlock) if t0.elapsed() < Duration::from_secs(2) => {
                std::thread::sleep(Duration::from_millis(20));
            }
            Err(TryLockError::WouldBlock) => return Ok(TaskOutcome::RunningElsewhere),
            Err(TryLockError::Error(e)) => {
                return Err(e).with_context(|| format!("locking {}", lp.display()))
            }
        }
    }
    let before = folder_state(dir, &task.id, false);
    if before.status == TaskStatus::Done {
        return Ok(TaskOutcome::AlreadyDone);
    }
    if before.unreadable {
        return Ok(TaskOutcome::Failed(
            before.error.unwrap_or_default() + " (the folder is left as it is)",
        ));
    }
    let td = task_dir(dir, &task.id);
    if td.exists() {
        std::fs::remove_dir_all(&td)
            .with_context(|| format!("removing the incomplete task folder {}", td.display()))?;
    }
    let ep = error_path(dir, &task.id);
    let _ = std::fs::remove_file(&ep);
    let outcome = match crate::app::execute(&task.scenario, base_file, &td, stop, &mut NoProgress) {
        Ok(report) => match report.summary.stop_reason {
            StopReason::Finished if report.summary.complete => TaskOutcome::Done,
            StopReason::Interrupted => TaskOutcome::Interrupted,
            reason => TaskOutcome::Failed(reason.to_string()),
        },
        Err(e) => {
            let message = format!("{e:#}");
            // The summary records a build failure; anything else is kept beside the folder.
            if folder_state(dir, &task.id, false).summary.is_none() {
                crate::output::write_bytes(&ep, format!("error: {message}\n").as_bytes())?;
            }
            TaskOutcome::Failed(message)
        }
    };
    drop(lock);
    Ok(outcome)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// While another holder has a task's lock, the task is `running`, a worker leaves it (and its
    /// folder) alone, and once the lock is free it runs.
    #[test]
    fn a_locked_task_is_left_to_its_holder() {
        let tmp = tempfile::tempdir().unwrap();
        let plan = super::super::Plan::from_toml_str(
            "scenario = \"s3_speed_direction\"\nmetrics = [\"frequency_hz\"]\n\
             set = { cpg.model = \"maths\", duration_s = 1.0, analysis.heading_from_s = 0.5, \
             drive.schedule = [], output = { plots = false, animation = false, viewer = false } }\n\
             [axes]\nseed = [1]\n",
            Path::new("t.toml"),
            &[],
        )
        .unwrap();
        let (dir, task) = (tmp.path(), &plan.tasks[0]);
        std::fs::create_dir_all(dir.join("locks")).unwrap();
        std::fs::create_dir_all(task_dir(dir, &task.id)).unwrap();
        std::fs::write(task_dir(dir, &task.id).join("partial"), "x").unwrap();
        let holder = File::create(lock_path(dir, &task.id)).unwrap();
        holder.lock().unwrap();
        assert_eq!(state(dir, &task.id).status, TaskStatus::Running);
        let stop = AtomicBool::new(false);
        assert_eq!(
            run(dir, task, &plan.base_file, &stop).unwrap(),
            TaskOutcome::RunningElsewhere
        );
        assert!(task_dir(dir, &task.id).join("partial").exists());
        drop(holder);
        assert_eq!(state(dir, &task.id).status, TaskStatus::Incomplete);
        assert_eq!(
            run(dir, task, &plan.base_file, &stop).unwrap(),
            TaskOutcome::Done
        );
        assert_eq!(state(dir, &task.id).status, TaskStatus::Done);
        assert!(!task_dir(dir, &task.id).join("partial").exists());
    }
}
