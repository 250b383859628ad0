//! One run of a scenario into its run folder: resolved scenario, summary, time series, plots,
//! animation. Every file is written atomically. `summary.json` is written when the run starts
//! (`complete: false`, `stop_reason: "running"`: a folder left so was killed), again after the
//! loop and its sub-runs (still incomplete until every file is written), and at the end with
//! the file list. `complete: true` only when the loop, every sub-run (the unperturbed
//! reference, the sweep's runs) and every file are complete.

use crate::output::{write_bytes, write_csv, write_npz, FileWrite};
use crate::scenario::{CpgModel, Scenario};
use crate::sim::{self, NoProgress, Progress, RunOutcome, StopReason};
use crate::stream::TimeseriesStream;
use crate::summary::{self, MathsReference, Summary, SweepEntry};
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
    "viewer.html",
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

/// The run-level reason of a sub-run that did not finish: interrupted stays interrupted, any
/// other reason is named with the sub-run.
fn sub_run_reason(run: &str, reason: StopReason) -> StopReason {
    match reason {
        StopReason::Interrupted => StopReason::Interrupted,
        reason => StopReason::SubRun {
            run: run.to_string(),
            reason: Box::new(reason),
        },
    }
}

/// A sub-run: its outcome, or the reason it did not start (a build error).
fn sub_run(
    run: &str,
    r: Result<RunOutcome, sim::SimError>,
) -> std::result::Result<RunOutcome, StopReason> {
    r.map_err(|e| {
        sub_run_reason(
            run,
            StopReason::BuildFailed {
                message: e.to_string(),
            },
        )
    })
}

/// The maths model's run for comparisons: the scenario with the maths CPG, no body and no
/// controller (same seed, drives, initial state).
fn maths_twin(scn: &Scenario) -> Scenario {
    let mut maths = scn.clone();
    maths.cpg.model = CpgModel::Maths;
    maths.body.enabled = false;
    maths.control.enabled = false;
    maths
}

/// Ψ of `o` against the maths reference over [`Scenario::analysis_from_s`], end]: the mean over
/// joints of the NRMSE after best alignment and of the high-frequency power fraction.
fn maths_comparison(o: &RunOutcome, reference: &RunOutcome, t_a: f64) -> MathsReference {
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
    MathsReference {
        nrmse: m(&nrmse),
        high_freq_power_fraction: m(&hf),
    }
}

/// Run the neuron-count sweep: each count as an isolated spiking CPG compared with the maths
/// model. Returns the entries of the runs made and, when one of them (or the maths reference)
/// did not finish, why: the sweep then stops there.
fn sweep(
    scn: &Scenario,
    file: &str,
    stop: &AtomicBool,
    progress: &mut dyn Progress,
) -> (Vec<SweepEntry>, Option<StopReason>) {
    let maths = maths_twin(scn);
    let mut out = Vec::new();
    let run = "sweep reference run (maths)";
    let reference = match sub_run(run, sim::run(&maths, file, stop, &mut NoProgress)) {
        Ok(r) if r.complete => r,
        Ok(r) => return (out, Some(sub_run_reason(run, r.stop_reason))),
        Err(reason) => return (out, Some(reason)),
    };
    for &n in &scn.sweep.neurons_per_ensemble {
        let mut s = maths.clone();
        s.cpg.model = scn.cpg.model;
        s.cpg.neurons_per_ensemble = n;
        let run = format!("sweep run at {n} neurons per ensemble");
        let o = match sub_run(&run, sim::run(&s, file, stop, progress)) {
            Ok(o) => o,
            Err(reason) => return (out, Some(reason)),
        };
        if !o.complete {
            // What an unfinished point recorded is not compared: no entry for it.
            return (out, Some(sub_run_reason(&run, o.stop_reason)));
        }
        let t_a = s.analysis_from_s();
        let q = maths_comparison(&o, &reference, t_a);
        out.push(SweepEntry {
            neurons_per_ensemble: n,
            neurons_total: o.neurons_total,
            frequency_hz: cpg::metrics::gait_report(&o.record.trace, t_a, f64::INFINITY)
                .ok()
                .map(|g| g.frequency_hz),
            nrmse: q.nrmse,
            high_freq_power_fraction: q.high_freq_power_fraction,
            build_s: o.build_s,
            run_s: o.run_s,
        });
    }
    (out, None)
}

/// Make the run folder: new, or an existing empty folder. Errors name the folder.
fn prepare_dir(dir: &Path) -> Result<()> {
    if dir.exists() {
        if !dir.is_dir() {
            anyhow::bail!("output folder {} exists and is not a folder", dir.display());
        }
        let mut entries = std::fs::read_dir(dir)
            .with_context(|| format!("reading output folder {}", dir.display()))?;
        if entries.next().is_some() {
            anyhow::bail!("output folder {} exists and is not empty", dir.display());
        }
        return Ok(());
    }
    std::fs::create_dir_all(dir)
        .with_context(|| format!("creating output folder {}", dir.display()))
}

/// The reason of a failed write: the file (relative to the run folder) and the cause.
fn write_failure(dir: &Path, e: &anyhow::Error) -> StopReason {
    let file = e.downcast_ref::<FileWrite>().map_or_else(
        || "the run folder".to_string(),
        |f| f.0.strip_prefix(dir).unwrap_or(&f.0).display().to_string(),
    );
    StopReason::WriteFailed {
        file,
        message: e.root_cause().to_string(),
    }
}

/// The data files: time series, plots, animation; `files` grows by each file written.
fn write_data(
    dir: &Path,
    scn: &Scenario,
    rec: &sim::RunRecord,
    summary: &Summary,
    series: TimeseriesStream,
    files: &mut Vec<String>,
    progress: &mut dyn Progress,
) -> Result<()> {
    let steps = 2
        + usize::from(scn.output.plots)
        + usize::from(scn.output.viewer)
        + 2 * usize::from(scn.output.animation && rec.body.is_some());
    progress.begin("write", steps as u64);
    let mut done = 0;
    // streamed during the loop: put in place (and the NPZ assembled) now; a run stopped in its
    // build never started the stream, and its (empty) record gives the header-only files
    if series.started() {
        series.finish()?;
    } else {
        drop(series);
        write_csv(&dir.join("timeseries.csv"), rec, scn.output.sample_dt_s)?;
        write_npz(&dir.join("timeseries.npz"), rec, scn.output.sample_dt_s)?;
    }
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
    if scn.output.viewer {
        crate::viewer::write_viewer(dir, rec, scn, summary)?;
        files.push("viewer.html".into());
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
    Ok(())
}

/// Run `scn` (read from `file`) into `dir`: create the folder, simulate, write every output.
///
/// The summary's `complete` is true only when the loop, every sub-run and every file are
/// complete; otherwise `stop_reason` says why (`interrupted`, a loop or sub-run error, a build
/// error, or `error: writing <file>: …`). A run stopped by `stop`, a simulation error or a
/// failed write still writes what it can and returns the report; the caller decides the exit
/// status from `summary.stop_reason`. Errors are returned when nothing could be run (the
/// folder, the scenario, the build) or the final summary could not be written; the folder
/// then holds the last summary that could be written (`complete: false`).
pub fn execute(
    scn: &Scenario,
    file: &str,
    dir: &Path,
    stop: &AtomicBool,
    progress: &mut dyn Progress,
) -> Result<RunReport> {
    execute_with(scn, file, dir, stop, progress, None)
}

/// A live run (`scpg live`) of `scn` into `dir`: [`execute`] with the loop steered by `driver`
/// ([`sim::run_live`]). It ends at the driver's stop (`stopped`, a complete run), the stop flag,
/// an error, or `duration_s`; the folder then holds what was simulated since the start or the
/// last reset, with the summary's `live` (the pacing and every command applied). The scenario's
/// sub-runs (the unperturbed reference, the maths reference, the neuron-count sweep) are not
/// run: they compare against a run that the user's commands did not steer.
pub fn execute_live(
    scn: &Scenario,
    file: &str,
    dir: &Path,
    stop: &AtomicBool,
    progress: &mut dyn Progress,
    driver: &mut dyn sim::LiveDriver,
) -> Result<RunReport> {
    execute_with(scn, file, dir, stop, progress, Some(driver))
}

fn execute_with(
    scn: &Scenario,
    file: &str,
    dir: &Path,
    stop: &AtomicBool,
    progress: &mut dyn Progress,
    mut live: Option<&mut dyn sim::LiveDriver>,
) -> Result<RunReport> {
    prepare_dir(dir)?;
    let resolved = scn.resolved_toml(file)?;
    write_bytes(
        &dir.join("scenario.toml"),
        format!("# Resolved scenario (every default filled in) from {file}\n{resolved}").as_bytes(),
    )?;
    let mut files = vec!["scenario.toml".to_string(), "summary.json".to_string()];
    let mut running = summary::summarize(&RunOutcome::empty(scn, file, StopReason::Running)?, scn);
    running.files = files.clone();
    write_summary(dir, &running)?;

    // The time series go to disk as the loop runs; the record keeps at most
    // RECORD_MAX_SAMPLES samples (docs/scenarios.md, `[output]`).
    let mut series = TimeseriesStream::new(dir, scn.dt_s, scn.output.sample_dt_s);
    let run = match live.as_deref_mut() {
        Some(driver) => sim::run_live(
            scn,
            file,
            stop,
            progress,
            &mut series,
            driver,
            sim::RECORD_MAX_SAMPLES,
        ),
        None => sim::run_streamed(
            scn,
            file,
            true,
            stop,
            progress,
            Some(&mut series),
            sim::RECORD_MAX_SAMPLES,
        ),
    };
    let outcome = match run {
        Ok(o) => o,
        Err(e) => {
            running.stop_reason = StopReason::BuildFailed {
                message: e.to_string(),
            };
            // Best effort: the build error is what the caller reports.
            let _ = write_summary(dir, &running);
            return Err(e.into());
        }
    };
    let mut summary = summary::summarize(&outcome, scn);
    let mut reason = outcome.stop_reason.clone();
    summary.live = live.as_ref().map(|d| d.live_summary());
    let batch = live.is_none();
    if batch && !scn.perturbation.is_empty() && reason.is_finished() {
        let run = "reference run (unperturbed)";
        match sub_run(run, sim::run_with(scn, file, false, stop, &mut NoProgress)) {
            Ok(reference) if reference.complete => {
                summary.perturbation =
                    summary::perturbation_summary(&outcome.record, &reference.record, scn);
            }
            Ok(reference) => reason = sub_run_reason(run, reference.stop_reason),
            Err(r) => reason = r,
        }
    }
    if batch && scn.analysis.maths_reference && reason.is_finished() {
        let run = "maths reference run";
        match sub_run(run, sim::run(&maths_twin(scn), file, stop, &mut NoProgress)) {
            Ok(reference) if reference.complete => {
                summary.maths_reference = Some(maths_comparison(
                    &outcome,
                    &reference,
                    scn.analysis_from_s(),
                ));
            }
            Ok(reference) => reason = sub_run_reason(run, reference.stop_reason),
            Err(r) => reason = r,
        }
    }
    if batch && !scn.sweep.neurons_per_ensemble.is_empty() && reason.is_finished() {
        let (entries, r) = sweep(scn, file, stop, progress);
        summary.sweep = entries;
        if let Some(r) = r {
            reason = r;
        }
    }
    // Incomplete until every file is written.
    summary.complete = false;
    summary.stop_reason = if reason.is_finished() {
        StopReason::Running
    } else {
        reason.clone()
    };
    summary.files = files.clone();
    // The viewer shows the run as it ends when every file is written.
    let mut shown = summary.clone();
    shown.complete = reason.is_finished();
    shown.stop_reason = reason.clone();
    let written = write_summary(dir, &summary).and_then(|()| {
        write_data(
            dir,
            scn,
            &outcome.record,
            &shown,
            series,
            &mut files,
            progress,
        )
    });
    if let Err(e) = written {
        progress.end();
        reason = write_failure(dir, &e);
    }
    summary.complete = reason.is_finished();
    summary.stop_reason = reason;
    summary.files = files;
    write_summary(dir, &summary).with_context(|| {
        if summary.complete {
            "the run finished".to_string()
        } else {
            format!("run stopped: {}", summary.stop_reason)
        }
    })?;
    Ok(RunReport {
        dir: dir.to_path_buf(),
        summary,
        outcome,
    })
}
