//! One run of a scenario into its run folder: resolved scenario, summary, time series, plots,
//! animation. Every file is written atomically; `summary.json` is written right after the loop
//! (so even an interrupted or failed run has one) and rewritten at the end with the file list.

use crate::output::write_bytes;
use crate::scenario::{CpgModel, Scenario};
use crate::sim::{self, NoProgress, Progress, RunOutcome};
use crate::stream::TimeseriesStream;
use crate::summary::{self, Summary, SweepEntry};
use anyhow::{Context, Result};
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

/// The files every closed-loop run folder holds (plus `spike_raster.{png,svg}` for spiking runs).
pub const CLOSED_LOOP_FILES: &[&str] = &[
    "scenario.toml",
    "summary.json",
    "timeseries.csv",
    "timeseries.npz",
    "cpg_outputs.png",
    "cpg_outputs.svg",
    "drives_heading.png",
    "drives_heading.svg",
    "joints.png",
    "joints.svg",
    "trajectory.png",
    "trajectory.svg",
    "robot.gif",
    "snapshots.png",
    "snapshots.svg",
];

/// What a finished (or stopped) run left behind.
#[derive(Debug)]
pub struct RunReport {
    /// The run folder.
    pub dir: PathBuf,
    /// The summary as written.
    pub summary: Summary,
    /// The loop's outcome.
    pub outcome: RunOutcome,
}

/// The default run folder: `<root>/<scenario>-<UTC timestamp>` (with `-2`, `-3`… if taken).
pub fn default_run_dir(root: &Path, name: &str) -> PathBuf {
    let stamp = chrono::Utc::now().format("%Y%m%d-%H%M%S").to_string();
    let base = root.join(format!("{name}-{stamp}"));
    let mut dir = base.clone();
    let mut k = 2;
    while dir.exists() {
        dir = PathBuf::from(format!("{}-{k}", base.display()));
        k += 1;
    }
    dir
}

fn write_summary(dir: &Path, s: &Summary) -> Result<()> {
    let text = serde_json::to_string_pretty(s)?;
    write_bytes(&dir.join("summary.json"), text.as_bytes())
}

/// Run the neuron-count sweep: each count as an isolated spiking CPG compared with the maths model.
fn sweep(
    scn: &Scenario,
    file: &str,
    stop: &AtomicBool,
    progress: &mut dyn Progress,
) -> Result<Vec<SweepEntry>> {
    let mut maths = scn.clone();
    maths.cpg.model = CpgModel::Maths;
    maths.body.enabled = false;
    maths.control.enabled = false;
    let reference = sim::run(&maths, file, stop, &mut NoProgress)?;
    let mut out = Vec::new();
    for &n in &scn.sweep.neurons_per_ensemble {
        let mut s = maths.clone();
        s.cpg.model = scn.cpg.model;
        s.cpg.neurons_per_ensemble = n;
        let o = sim::run(&s, file, stop, progress)?;
        let t_a = s.analysis_from_s();
        let r = o.record.trace.range(t_a, f64::INFINITY);
        let mut nrmse = Vec::new();
        let mut hf = Vec::new();
        for j in 0..o.record.trace.psi_rad.len() {
            let n_common = r.end.min(reference.record.trace.len());
            if n_common <= r.start {
                break;
            }
            if let Ok(q) = cpg::metrics::signal_quality(
                &o.record.trace.psi_rad[j][r.start..n_common],
                &reference.record.trace.psi_rad[j][r.start..n_common],
                o.record.dt_s,
            ) {
                nrmse.push(q.nrmse);
                hf.push(q.high_freq_power_fraction);
            }
        }
        let m = |v: &[f64]| (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64);
        out.push(SweepEntry {
            neurons_per_ensemble: n,
            neurons_total: o.neurons_total,
            frequency_hz: cpg::metrics::gait_report(&o.record.trace, t_a, f64::INFINITY)
                .ok()
                .map(|g| g.frequency_hz),
            nrmse: m(&nrmse),
            high_freq_power_fraction: m(&hf),
            build_s: o.build_s,
            run_s: o.run_s,
        });
        if !o.complete {
            break;
        }
    }
    Ok(out)
}

/// Run `scn` (read from `file`) into `dir`: create the folder, simulate, write every output.
/// A run stopped by `stop` or by a simulation error still writes everything it has and reports
/// `complete = false` in its summary; the caller decides the exit status from `outcome`.
pub fn execute(
    scn: &Scenario,
    file: &str,
    dir: &Path,
    stop: &AtomicBool,
    progress: &mut dyn Progress,
) -> Result<RunReport> {
    if dir.exists() && std::fs::read_dir(dir)?.next().is_some() {
        anyhow::bail!("output folder {} exists and is not empty", dir.display());
    }
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let resolved = scn.resolved_toml(file)?;
    write_bytes(
        &dir.join("scenario.toml"),
        format!("# Resolved scenario (every default filled in) from {file}\n{resolved}").as_bytes(),
    )?;
    // The time series go to disk as the loop runs; the record keeps at most
    // RECORD_MAX_SAMPLES samples (docs/scenarios.md, `[output]`).
    let mut series = TimeseriesStream::new(dir, scn.dt_s, scn.output.sample_dt_s);
    let outcome = sim::run_streamed(
        scn,
        file,
        true,
        stop,
        progress,
        Some(&mut series),
        sim::RECORD_MAX_SAMPLES,
    )?;
    let mut summary = summary::summarize(&outcome, scn);
    if !scn.perturbation.is_empty() && outcome.complete {
        let reference = sim::run_with(scn, file, false, stop, &mut NoProgress)?;
        summary.perturbation =
            summary::perturbation_summary(&outcome.record, &reference.record, scn);
    }
    if !scn.sweep.neurons_per_ensemble.is_empty() && outcome.complete {
        summary.sweep = sweep(scn, file, stop, progress)?;
    }
    let mut files = vec!["scenario.toml".to_string(), "summary.json".to_string()];
    summary.files = files.clone();
    write_summary(dir, &summary)?;

    let rec = &outcome.record;
    let steps = 2
        + usize::from(scn.output.plots)
        + 2 * usize::from(scn.output.animation && rec.body.is_some());
    progress.begin("write", steps as u64);
    let mut done = 0;
    series.finish()?;
    files.push("timeseries.csv".into());
    done += 1;
    progress.update(done, None);
    files.push("timeseries.npz".into());
    done += 1;
    progress.update(done, None);
    if scn.output.plots {
        files.extend(crate::plots::write_plots(dir, rec, scn)?);
        done += 1;
        progress.update(done, None);
    }
    if scn.output.animation && rec.body.is_some() {
        crate::anim::write_gif(&dir.join("robot.gif"), rec, scn)?;
        files.push("robot.gif".into());
        done += 1;
        progress.update(done, None);
        files.extend(crate::anim::write_snapshots(dir, rec, scn)?);
        done += 1;
        progress.update(done, None);
    }
    progress.end();
    summary.files = files;
    write_summary(dir, &summary)?;
    Ok(RunReport {
        dir: dir.to_path_buf(),
        summary,
        outcome,
    })
}
