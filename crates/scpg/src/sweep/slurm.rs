//! The Slurm engine: one `sbatch --array` script in the sweep folder (`sweep.sbatch`), one
//! array task per unfinished task of the sweep, each running `scpg sweep FILE --task
//! $SLURM_ARRAY_TASK_ID` (the worker the local pool runs too); `squeue` for what is queued.

use super::{Plan, SlurmSection};
use anyhow::{bail, Context, Result};
use std::path::Path;
use std::process::Command;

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

/// Checks what the array tasks ask for: the time limit, the memory and the partition name
/// (errors name the value and the allowed forms).
pub fn check_options(o: &SlurmSection) -> Result<()> {
    check_time(&o.time)?;
    check_mem(&o.mem)?;
    if !o
        .partition
        .bytes()
        .all(|b| b.is_ascii_alphanumeric() || b"_-.,".contains(&b))
    {
        bail!(
            "slurm partition `{}` is not a partition name (allowed: letters, digits, _ - . and , for a list)",
            o.partition
        );
    }
    Ok(())
}

/// Checks a `--time` value: `M`, `M:S`, `H:M:S`, `D-H`, `D-H:M`, `D-H:M:S` (Slurm's forms).
pub fn check_time(t: &str) -> Result<()> {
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
pub fn check_mem(m: &str) -> Result<()> {
    let digits = m.trim_end_matches(['K', 'M', 'G', 'T', 'k', 'm', 'g', 't']);
    if digits.is_empty()
        || !digits.bytes().all(|b| b.is_ascii_digit())
        || m.len() > digits.len() + 1
    {
        bail!("slurm mem `{m}` is not a Slurm memory size (allowed: a whole number with an optional unit K, M, G or T, e.g. 2G)");
    }
    Ok(())
}

/// The text of an array script for the tasks `indices` of `plan`: array index k runs task
/// `indices[k]` (a bash array in the script), so the array is `0-(n-1)` whatever the task
/// indices, and no index exceeds Slurm's `MaxArraySize` unless n does. `exe` is the `scpg`
/// executable, `file` the sweep file and `dir` the sweep folder (absolute paths: the tasks start
/// in Slurm's working directory).
pub fn script(
    plan: &Plan,
    indices: &[usize],
    exe: &Path,
    file: &Path,
    dir: &Path,
    cli_set: &[String],
    o: &SlurmSection,
) -> Result<String> {
    check_options(o)?;
    if indices.is_empty() {
        bail!("no task to submit");
    }
    let log_dir = dir.join("logs");
    let logs = log_dir.display().to_string();
    if logs.contains(|c: char| c.is_whitespace() || c == '%') {
        bail!(
            "the sweep folder {} has a space or % in its path, which `#SBATCH --output` cannot hold: choose another --out",
            dir.display()
        );
    }
    let mut array = format!("0-{}", indices.len() - 1);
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
    s.push_str(&format!("#SBATCH --output={logs}/slurm-%A_%a.log\n"));
    s.push_str("set -eu\n");
    s.push_str("# The sweep's task index of each array index.\n");
    s.push_str("TASKS=(");
    for (k, i) in indices.iter().enumerate() {
        if k > 0 {
            s.push(if k % 20 == 0 { '\n' } else { ' ' });
        }
        s.push_str(&i.to_string());
    }
    s.push_str(")\n");
    s.push_str("export RAYON_NUM_THREADS=\"${SLURM_CPUS_PER_TASK:-1}\"\n");
    let mut cmd = format!(
        "exec {} sweep {} --out {} --task \"${{TASKS[$SLURM_ARRAY_TASK_ID]}}\" --threads \"${{SLURM_CPUS_PER_TASK:-1}}\"",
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

/// Slurm's `MaxArraySize` (`scontrol show config`; 1001, Slurm's default, when it cannot be
/// read): an array holds at most this many tasks (indices 0 to MaxArraySize − 1).
pub fn max_array_size() -> usize {
    Command::new("scontrol")
        .args(["show", "config"])
        .output()
        .ok()
        .and_then(|o| {
            String::from_utf8_lossy(&o.stdout)
                .lines()
                .find(|l| l.trim_start().starts_with("MaxArraySize"))
                .and_then(|l| l.split('=').nth(1))
                .and_then(|v| v.trim().parse().ok())
        })
        .unwrap_or(1001)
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
