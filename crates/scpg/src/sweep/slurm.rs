//! The Slurm engine: one `sbatch --array` script in the sweep folder (`sweep.sbatch`), one
//! array task per unfinished task of the sweep, each running `scpg sweep FILE --task
//! $SLURM_ARRAY_TASK_ID` (the worker the local pool runs too); `squeue` for what is queued.

use super::Plan;
use anyhow::{bail, Context, Result};
use std::path::Path;
use std::process::Command;

/// What the array tasks ask for (the sweep file's `[slurm]`, with flags on top).
#[derive(Debug, Clone)]
pub struct SlurmOptions {
    /// `--time` per task.
    pub time: String,
    /// `--mem` per task.
    pub mem: String,
    /// `--cpus-per-task` (the task's threads).
    pub cpus_per_task: usize,
    /// `--partition`; empty: the default.
    pub partition: String,
    /// Most array tasks at once (`%N`); 0: no limit.
    pub max_running: usize,
}

/// Quote `s` for a POSIX shell.
pub fn shell_quote(s: &str) -> String {
    if !s.is_empty()
        && s.bytes()
            .all(|b| b.is_ascii_alphanumeric() || b"_-./=:,+%@".contains(&b))
    {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', "'\\''"))
    }
}

/// Slurm's `--array` list of `indices` (sorted, distinct): ranges `a-b` joined by commas.
pub fn array_spec(indices: &[usize]) -> String {
    let mut parts = Vec::new();
    let mut i = 0;
    while i < indices.len() {
        let mut j = i;
        while j + 1 < indices.len() && indices[j + 1] == indices[j] + 1 {
            j += 1;
        }
        parts.push(if i == j {
            indices[i].to_string()
        } else {
            format!("{}-{}", indices[i], indices[j])
        });
        i = j + 1;
    }
    parts.join(",")
}

/// Checks a `--time` value: `M`, `M:S`, `H:M:S`, `D-H`, `D-H:M`, `D-H:M:S` (Slurm's forms).
fn check_time(t: &str) -> Result<()> {
    let (days, rest) = match t.split_once('-') {
        Some((d, r)) => (Some(d), r),
        None => (None, t),
    };
    let parts: Vec<&str> = rest.split(':').collect();
    let ok = days.is_none_or(|d| !d.is_empty() && d.bytes().all(|b| b.is_ascii_digit()))
        && (1..=3).contains(&parts.len())
        && parts
            .iter()
            .all(|p| !p.is_empty() && p.bytes().all(|b| b.is_ascii_digit()));
    if !ok {
        bail!("slurm time `{t}` is not a Slurm time limit (allowed: M, M:S, H:M:S, D-H, D-H:M, D-H:M:S, e.g. 00:30:00)");
    }
    Ok(())
}

/// Checks a `--mem` value: a whole number with an optional unit K, M, G, T.
fn check_mem(m: &str) -> Result<()> {
    let digits = m.trim_end_matches(['K', 'M', 'G', 'T', 'k', 'm', 'g', 't']);
    if digits.is_empty()
        || !digits.bytes().all(|b| b.is_ascii_digit())
        || m.len() > digits.len() + 1
    {
        bail!("slurm mem `{m}` is not a Slurm memory size (allowed: a whole number with an optional unit K, M, G or T, e.g. 2G)");
    }
    Ok(())
}

/// The text of `sweep.sbatch` for the array tasks `indices` of `plan`; `exe` is the `scpg`
/// executable, `file` the sweep file and `dir` the sweep folder (absolute paths: the tasks start
/// in Slurm's working directory).
pub fn script(
    plan: &Plan,
    indices: &[usize],
    exe: &Path,
    file: &Path,
    dir: &Path,
    cli_set: &[String],
    o: &SlurmOptions,
) -> Result<String> {
    check_time(&o.time)?;
    check_mem(&o.mem)?;
    if indices.is_empty() {
        bail!("no task to submit");
    }
    let mut array = array_spec(indices);
    if o.max_running > 0 {
        array.push_str(&format!("%{}", o.max_running));
    }
    let q = |p: &Path| shell_quote(&p.display().to_string());
    let mut s = String::new();
    s.push_str("#!/bin/bash\n");
    s.push_str(&format!(
        "# Written by `scpg sweep --engine slurm`: sweep {} ({} of its {} tasks), one array task each.\n",
        plan.name,
        indices.len(),
        plan.tasks.len()
    ));
    s.push_str("# Submitting the sweep again submits only the tasks that have not finished.\n");
    s.push_str(&format!("#SBATCH --job-name=scpg-{}\n", plan.name));
    s.push_str(&format!("#SBATCH --array={array}\n"));
    s.push_str(&format!("#SBATCH --time={}\n", o.time));
    s.push_str(&format!("#SBATCH --mem={}\n", o.mem));
    s.push_str(&format!("#SBATCH --cpus-per-task={}\n", o.cpus_per_task));
    if !o.partition.is_empty() {
        s.push_str(&format!("#SBATCH --partition={}\n", o.partition));
    }
    s.push_str(&format!(
        "#SBATCH --output={}\n",
        dir.join("logs").join("slurm-%A_%a.log").display()
    ));
    s.push_str("set -eu\n");
    s.push_str("export RAYON_NUM_THREADS=\"${SLURM_CPUS_PER_TASK:-1}\"\n");
    let mut cmd = format!(
        "exec {} sweep {} --out {} --task \"$SLURM_ARRAY_TASK_ID\" --threads \"${{SLURM_CPUS_PER_TASK:-1}}\"",
        q(exe),
        q(file),
        q(dir)
    );
    for set in cli_set {
        cmd.push_str(&format!(" --set {}", shell_quote(set)));
    }
    s.push_str(&cmd);
    s.push('\n');
    Ok(s)
}

/// Submit `script_path` with `sbatch --parsable`; returns the job id.
pub fn submit(script_path: &Path) -> Result<String> {
    let out = Command::new("sbatch")
        .arg("--parsable")
        .arg(script_path)
        .output()
        .context("running sbatch (is Slurm installed and on PATH?)")?;
    if !out.status.success() {
        bail!(
            "sbatch {} failed ({}): {}",
            script_path.display(),
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    let text = String::from_utf8_lossy(&out.stdout);
    let id = text.trim().split(';').next().unwrap_or("").to_string();
    if id.is_empty() || !id.bytes().all(|b| b.is_ascii_digit()) {
        bail!("sbatch printed `{}`, not a job id", text.trim());
    }
    Ok(id)
}

/// The array elements of `jobs` still known to `squeue`: (job id `A_I`, state).
pub fn queued(jobs: &[String]) -> Result<Vec<(String, String)>> {
    if jobs.is_empty() {
        return Ok(Vec::new());
    }
    let out = Command::new("squeue")
        .args(["-h", "-r", "-o", "%i %T", "-j", &jobs.join(",")])
        .output()
        .context("running squeue")?;
    let stderr = String::from_utf8_lossy(&out.stderr);
    if !out.status.success() {
        // A job that has left the queue entirely is an "invalid job id" to squeue.
        if stderr.contains("Invalid job id") {
            return Ok(Vec::new());
        }
        bail!("squeue failed ({}): {}", out.status, stderr.trim());
    }
    Ok(String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| {
            let (id, st) = l.trim().split_once(' ')?;
            Some((id.to_string(), st.to_string()))
        })
        .collect())
}

/// The job ids submitted for the sweep folder `dir` (`slurm_jobs.txt`, one per line).
pub fn jobs(dir: &Path) -> Vec<String> {
    std::fs::read_to_string(dir.join("slurm_jobs.txt"))
        .map(|t| {
            t.lines()
                .map(|l| l.trim().to_string())
                .filter(|l| !l.is_empty())
                .collect()
        })
        .unwrap_or_default()
}

/// Record a submitted job id in `slurm_jobs.txt` (rewritten atomically).
pub fn record_job(dir: &Path, id: &str) -> Result<()> {
    let mut all = jobs(dir);
    all.push(id.to_string());
    crate::output::write_bytes(
        &dir.join("slurm_jobs.txt"),
        (all.join("\n") + "\n").as_bytes(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn array_specs_and_quoting() {
        assert_eq!(array_spec(&[0, 1, 2, 5, 7, 8]), "0-2,5,7-8");
        assert_eq!(array_spec(&[3]), "3");
        assert_eq!(shell_quote("drive.left=2.5"), "drive.left=2.5");
        assert_eq!(shell_quote("cpg.model=\"maths\""), "'cpg.model=\"maths\"'");
        assert_eq!(shell_quote("it's"), "'it'\\''s'");
        assert!(check_time("00:30:00").is_ok());
        assert!(check_time("1-12").is_ok());
        assert!(check_time("30").is_ok());
        assert!(check_time("half an hour").is_err());
        assert!(check_mem("2G").is_ok());
        assert!(check_mem("500").is_ok());
        assert!(check_mem("2GB").is_err());
        assert!(check_mem("lots").is_err());
    }
}
