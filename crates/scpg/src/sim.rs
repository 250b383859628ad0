//! The closed loop at dt (docs/closed_loop.md §1): CPG step → joint targets Ψ → body step (PD,
//! drag, physics) → sensors → heading controller → drives for the next step. With
//! `body.enabled = false` only the CPG runs (isolated-CPG experiments).
//!
//! Step k (t = k·dt → t + dt):
//! 1. the drives d_k (scheduled drives plus the controller's correction from the sensors after
//!    step k − 1, clamped) are held over the step;
//! 2. the CPG advances to t + dt and gives Ψ(t + dt);
//! 3. the body advances to t + dt; the targets handed in act from the next physics step on (one
//!    step of latency, as in the NRP);
//! 4. the head yaw enters the controller's 0.5 s window.
//!
//! A stop flag (Ctrl-C, SIGTERM) ends the loop cleanly between steps, or a spiking build at
//! once (its decoder solves stop at their next phase); a CPG or body error ends it too. In both cases what was
//! recorded so far is kept and the run is marked incomplete.

use crate::control::HeadingController;
use crate::scenario::{BackendKind, CpgModel, InitialKind, Scenario, ScenarioError};
use cpg::{
    Cpg, CpgInputs, CpgOutput, CpgParams, DriveSchedule, DriveStep, Drives, InitialState,
    Perturbation, Trace,
};
use serde::{Serialize, Serializer};
use std::fmt;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;
use swim::{Body, BodyConfig, InitialPose, Recording, RobotModel, Sensors};
use thiserror::Error;

/// Errors that stop a run before it starts.
#[derive(Debug, Error)]
pub enum SimError {
    /// The scenario is invalid.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// The CPG could not be built.
    #[error("cannot build the CPG ({key}): {message}")]
    CpgBuild {
        /// The scenario key responsible.
        key: String,
        /// Why.
        message: String,
    },
    /// The body could not be built.
    #[error("cannot build the body: {0}")]
    Body(#[from] swim::SwimError),
    /// The stop flag was set during the build (the run then ends as interrupted).
    #[error("interrupted during the build")]
    Cancelled,
}

/// Which part of the closed loop failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LoopPart {
    /// The CPG step.
    Cpg,
    /// The body step (PD, drag, physics).
    Body,
}

impl fmt::Display for LoopPart {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            LoopPart::Cpg => "cpg",
            LoopPart::Body => "body",
        })
    }
}

/// Why a run ended (the closed loop's, or the whole run folder's in the summary). Shown (and
/// written to `summary.json`) as `finished`, `interrupted`, `running`,
/// `stopped` (a live run ended by its user), `error: <part> at step <k> (t = <t> s): <message>`,
/// `error: build: <message>`,
/// `error: writing <file>: <message>` or `error: <sub-run>: <its reason without "error: ">`.
#[derive(Debug, Clone, PartialEq)]
pub enum StopReason {
    /// Every scheduled step ran (and, for a run folder, every sub-run and file is complete).
    Finished,
    /// The stop flag (Ctrl-C, SIGTERM, SIGHUP) ended the loop between steps or the build.
    Interrupted,
    /// A live run (`scpg live`) ended by its user's stop: everything simulated is recorded, and
    /// the run counts as finished (a live run has no scheduled end before `duration_s`).
    Stopped,
    /// The run has started and not ended: the summary a run folder holds while it runs (a
    /// folder left so was killed before it could write its final summary).
    Running,
    /// The brain or the body could not be built.
    BuildFailed {
        /// The build error.
        message: String,
    },
    /// A file of the run folder could not be written (e.g. a full disk); the files listed in
    /// the summary are whole, no temporary file is left.
    WriteFailed {
        /// The file, relative to the run folder.
        file: String,
        /// The error.
        message: String,
    },
    /// A sub-run of the scenario (the unperturbed reference, a sweep point) failed; the main
    /// run's record is kept. (An interrupted sub-run makes the run `Interrupted`.)
    SubRun {
        /// Which sub-run, e.g. `reference run (unperturbed)`.
        run: String,
        /// Why it failed.
        reason: Box<StopReason>,
    },
    /// A step failed; what was recorded before it is kept.
    Error {
        /// The part whose step failed.
        part: LoopPart,
        /// The step that failed (1-based: step k takes t = (k − 1)·dt to k·dt).
        step: u64,
        /// Time at the start of the failed step (s).
        time_s: f64,
        /// The error, as the part reported it.
        message: String,
    },
}

impl fmt::Display for StopReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            StopReason::Finished => f.write_str("finished"),
            StopReason::Interrupted => f.write_str("interrupted"),
            StopReason::Stopped => f.write_str("stopped"),
            StopReason::Running => f.write_str("running"),
            StopReason::BuildFailed { message } => write!(f, "error: build: {message}"),
            StopReason::WriteFailed { file, message } => {
                write!(f, "error: writing {file}: {message}")
            }
            StopReason::SubRun { run, reason } => {
                let inner = reason.to_string();
                let inner = inner.strip_prefix("error: ").unwrap_or(&inner);
                write!(f, "error: {run}: {inner}")
            }
            StopReason::Error {
                part,
                step,
                time_s,
                message,
            } => write!(
                f,
                "error: {part} at step {step} (t = {time_s:.3} s): {message}"
            ),
        }
    }
}

impl StopReason {
    /// True for [`StopReason::Finished`] and a live run's [`StopReason::Stopped`].
    pub fn is_finished(&self) -> bool {
        matches!(self, StopReason::Finished | StopReason::Stopped)
    }
}

impl Serialize for StopReason {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

/// Which implementation computed the CPG: `maths-rk4`, or the spiking network on the
/// simulator `cpg.backend` names (`cpu`, `loihi`, `spinnaker`). Serialises to that name.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CpgBackend {
    /// The ODE integrated with RK4 (`cpg::MathsCpg`).
    MathsRk4,
    /// The spiking network on this simulator.
    Spiking(BackendKind),
}

impl CpgBackend {
    /// The implementation a scenario's `cpg.model` and `cpg.backend` choose.
    pub fn of(scn: &Scenario) -> Self {
        match scn.cpg.model {
            CpgModel::Maths => CpgBackend::MathsRk4,
            CpgModel::Spiking => CpgBackend::Spiking(scn.cpg.backend),
        }
    }

    /// The name used in summaries.
    pub fn name(self) -> &'static str {
        match self {
            CpgBackend::MathsRk4 => "maths-rk4",
            CpgBackend::Spiking(kind) => kind.name(),
        }
    }
}

impl fmt::Display for CpgBackend {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl Serialize for CpgBackend {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.name())
    }
}

/// Receives progress of the long phases (build, simulation, output writing).
pub trait Progress {
    /// A phase starts with `total` units of work (steps, frames, …).
    fn begin(&mut self, phase: &str, total: u64);
    /// `done` of `total` units finished; `sim_time_s` is the simulated time reached (if any).
    fn update(&mut self, done: u64, sim_time_s: Option<f64>);
    /// The phase ended.
    fn end(&mut self);
    /// A thread-safe callback into the current phase, if this sink has one.
    fn sync_callback(&self) -> Option<SyncProgress> {
        None
    }
}

/// Worker threads of the spiking network's step in this process (0: all cores).
static THREADS: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

/// Sets the worker threads of every spiking CPU network built afterwards in this process
/// (`None`: all cores, the default). Results are the same bits for any count; a sweep's workers
/// use it so that the pool fills the machine without oversubscribing it.
pub fn set_threads(threads: Option<usize>) {
    THREADS.store(threads.unwrap_or(0), std::sync::atomic::Ordering::Relaxed);
}

fn threads() -> Option<usize> {
    match THREADS.load(std::sync::atomic::Ordering::Relaxed) {
        0 => None,
        n => Some(n),
    }
}

/// A thread-safe progress callback (done, total), for work that reports from other threads
/// (the decoder solves of the network build).
pub type SyncProgress = std::sync::Arc<dyn Fn(u64, u64) + Send + Sync>;

/// A progress sink that ignores everything.
pub struct NoProgress;

impl Progress for NoProgress {
    fn begin(&mut self, _: &str, _: u64) {}
    fn update(&mut self, _: u64, _: Option<f64>) {}
    fn end(&mut self) {}
}

/// Spikes of one population, recorded for the raster plot.
#[derive(Debug, Clone, Default)]
pub struct SpikeRecord {
    /// Label of the population.
    pub population: String,
    /// Spike times per recorded neuron (s).
    pub times_s: Vec<Vec<f64>>,
}

/// What the body did, per recorded step, and the robot's shape at the output sample rate (or
/// at the record's rate when that is lower).
#[derive(Debug, Clone)]
pub struct BodyRecord {
    /// Sensors the swim metrics need (one sample per recorded step, the first at t = 0 s).
    pub swim: Recording,
    /// Joint targets that acted in each step (rad), sample-major like `swim.joint_angles_rad`.
    pub active_targets_rad: Vec<f64>,
    /// R_z: the head yaw averaged over the controller window, per sample (rad).
    pub averaged_yaw_rad: Vec<f64>,
    /// The robot model (segment outlines for drawing).
    pub model: RobotModel,
    /// Times of the shape samples (s).
    pub shape_time_s: Vec<f64>,
    /// Per shape sample, per segment: [origin x (m), origin y (m), yaw (rad)].
    pub shape: Vec<Vec<[f64; 3]>>,
}

/// The most samples the in-memory record of a run holds ([`RunRecord`]): a run of up to this
/// many steps is recorded at every step (full rate: metrics, plots and animation exactly as
/// computed from every step); a longer one keeps every m-th output sample (m·`output.sample_dt_s`
/// apart, m the smallest integer that fits), so memory does not grow with the duration. The
/// time series on disk are streamed at `output.sample_dt_s` whatever the length.
pub const RECORD_MAX_SAMPLES: usize = 120_000;

/// Steps between two samples of the in-memory record: 1 when `n_steps ≤ max_samples`, else
/// the output stride (`output.sample_dt_s` / dt, at least 1) times the smallest integer that
/// brings the samples to at most `max_samples` (`max_samples ≥ 1`).
pub fn record_every_steps(n_steps: usize, output_every_steps: usize, max_samples: usize) -> usize {
    let max_samples = max_samples.max(1);
    if n_steps <= max_samples {
        return 1;
    }
    let out = output_every_steps.max(1);
    out * n_steps.div_ceil(out * max_samples)
}

/// Receives every step of the loop as it ends (the time series streamed to disk).
pub trait StepSink {
    /// Before the first step: the CPG's size, and the body's model and sensors at t = 0 s
    /// (`None` for the isolated CPG).
    fn start(
        &mut self,
        n_oscillators: usize,
        n_joints: usize,
        body: Option<(&RobotModel, &Sensors)>,
    );
    /// Step `k` (0-based) ended at `out.time_s`: the CPG's output, the commanded and the
    /// scheduled drives held over it, and the body's sensors after it with the controller's
    /// averaged yaw R_z (rad).
    fn step(
        &mut self,
        k: usize,
        out: &CpgOutput,
        drives: Drives,
        scheduled: Drives,
        body: Option<(&Sensors, f64)>,
    );
    /// Forget every step so far: a live run was reset to t = 0 s, and [`StepSink::start`]
    /// follows. Sinks of runs that are never reset need not implement it.
    fn restart(&mut self) {}
}

/// Everything a run produced.
#[derive(Debug, Clone)]
pub struct RunRecord {
    /// Interval between two samples of the record (s): the step dt at full rate, else
    /// `record_every_steps`·dt.
    pub dt_s: f64,
    /// Steps between two samples (1 = full rate; see [`RECORD_MAX_SAMPLES`]).
    pub record_every_steps: usize,
    /// CPG outputs and the commanded drives, one sample per recorded step (the first at
    /// t = `dt_s`).
    pub trace: Trace,
    /// Scheduled (open-loop) drives per recorded step, before the controller.
    pub scheduled: Vec<Drives>,
    /// The body, when it was simulated.
    pub body: Option<BodyRecord>,
    /// Spikes of one oscillator population (spiking model only).
    pub spikes: Option<SpikeRecord>,
    /// The parameters the CPG was built from.
    pub params: CpgParams,
}

/// The outcome of a run: the record, timings and whether it ran to the end.
#[derive(Debug, Clone)]
pub struct RunOutcome {
    /// What was recorded.
    pub record: RunRecord,
    /// Wall time of building the CPG and body (s).
    pub build_s: f64,
    /// Wall time of the closed loop (s).
    pub run_s: f64,
    /// Steps taken.
    pub steps: u64,
    /// Total neurons of the brain (0 for the maths model).
    pub neurons_total: usize,
    /// Which implementation computed the CPG.
    pub backend: CpgBackend,
    /// Backend-specific figures at the end of the run (chip models: runtime, energy).
    pub backend_report: Option<nef::BackendReport>,
    /// True when every scheduled step ran.
    pub complete: bool,
    /// Why the loop ended.
    pub stop_reason: StopReason,
}

impl RunOutcome {
    /// The outcome of a run that recorded nothing (not started yet, or stopped during the
    /// build), ending for `stop_reason`: an empty record, no body, zero timings.
    pub fn empty(scn: &Scenario, file: &str, stop_reason: StopReason) -> Result<Self, SimError> {
        let params = scn.cpg_params(file)?;
        Ok(RunOutcome {
            record: RunRecord {
                dt_s: scn.dt_s,
                record_every_steps: 1,
                trace: Trace::new(scn.dt_s, params.n_oscillators(), params.n_joints(), 0),
                scheduled: Vec::new(),
                body: None,
                spikes: None,
                params,
            },
            build_s: 0.0,
            run_s: 0.0,
            steps: 0,
            neurons_total: 0,
            backend: CpgBackend::of(scn),
            backend_report: None,
            complete: false,
            stop_reason,
        })
    }
}

/// The CPG inputs of a scenario: schedule, perturbations, initial state.
pub fn cpg_inputs(scn: &Scenario, with_perturbations: bool) -> Result<CpgInputs, SimError> {
    let mut steps = vec![DriveStep {
        t_s: 0.0,
        drives: Drives::new(scn.drive.left, scn.drive.right),
    }];
    steps.extend(scn.drive.schedule.iter().map(|c| DriveStep {
        t_s: c.t_s,
        drives: Drives::new(c.left, c.right),
    }));
    let drives = DriveSchedule::from_steps(steps).map_err(|e| SimError::CpgBuild {
        key: "drive.schedule".into(),
        message: e.to_string(),
    })?;
    let perturbations = if with_perturbations {
        scn.perturbation
            .iter()
            .map(|p| Perturbation {
                oscillator: p.oscillator,
                start_s: p.start_s,
                end_s: p.end_s,
                value: p.value,
            })
            .collect()
    } else {
        Vec::new()
    };
    let initial = match scn.cpg.initial {
        InitialKind::Random => InitialState::Random {
            seed: scn.seed,
            radius: scn.cpg.initial_radius,
        },
        InitialKind::Zero => InitialState::Zero,
    };
    Ok(CpgInputs {
        drives,
        perturbations,
        initial,
    })
}

/// A CPG as the app drives it: the `cpg::Cpg` step interface plus access to recorded spikes
/// (`Send`: a spiking brain is built on a thread of its own, so that a stop need not wait).
pub trait Brain: Cpg + Send {
    /// Spikes recorded since the last call: per step, per recorded population, the indices of
    /// the neurons that spiked; `None` for models without spikes.
    fn take_spike_steps(&mut self) -> Option<Vec<Vec<Vec<u32>>>> {
        None
    }
    /// Backend-specific figures (chip models: runtime breakdown, modelled energy).
    fn backend_report(&self) -> Option<nef::BackendReport> {
        None
    }
}

impl Brain for cpg::MathsCpg {}

impl Brain for cpg::SpikingCpg {
    fn take_spike_steps(&mut self) -> Option<Vec<Vec<Vec<u32>>>> {
        Some(self.take_spikes())
    }
    fn backend_report(&self) -> Option<nef::BackendReport> {
        self.backend().report()
    }
}

/// A built brain: the model, its neuron count and backend name.
pub struct BuiltCpg {
    /// The model.
    pub model: Box<dyn Brain>,
    /// Total neurons (0 for the maths model).
    pub neurons_total: usize,
    /// Which implementation computes the CPG.
    pub backend: CpgBackend,
}

/// Build the CPG that `cpg.model` names.
///
/// A spiking build is cancelled (between and inside its decoder solves) when `cancel` is set:
/// it then fails with [`SimError::Cancelled`].
pub fn build_cpg(
    scn: &Scenario,
    params: &CpgParams,
    inputs: CpgInputs,
    progress: &mut dyn Progress,
    cancel: Option<std::sync::Arc<AtomicBool>>,
) -> Result<BuiltCpg, SimError> {
    match scn.cpg.model {
        CpgModel::Maths => {
            let m = cpg::MathsCpg::new(params.clone(), inputs, scn.dt_s).map_err(|e| {
                SimError::CpgBuild {
                    key: "cpg".into(),
                    message: e.to_string(),
                }
            })?;
            Ok(BuiltCpg {
                model: Box::new(m),
                neurons_total: 0,
                backend: CpgBackend::MathsRk4,
            })
        }
        CpgModel::Spiking => {
            let solved: Option<nef::builder::ProgressFn> = progress.sync_callback().map(|cb| {
                let f: nef::builder::ProgressFn =
                    std::sync::Arc::new(move |done: usize, total: usize| {
                        cb(done as u64, total as u64)
                    });
                f
            });
            let build = nef::BuildOptions {
                cache: nef::CachePolicy::FromEnv,
                progress: solved,
                cancel,
                precision: scn.precision(),
            };
            let backend = match scn.cpg.backend {
                BackendKind::Cpu => cpg::BackendChoice::Cpu(nef::SimOptions {
                    threads: threads(),
                    build,
                }),
                BackendKind::Loihi => cpg::BackendChoice::Custom(neuromorphic::loihi_backend(
                    neuromorphic::LoihiOptions {
                        build,
                        ..Default::default()
                    },
                )),
                BackendKind::Spinnaker => cpg::BackendChoice::Custom(
                    neuromorphic::spinnaker_backend(neuromorphic::SpinnakerOptions {
                        build,
                        ..Default::default()
                    }),
                ),
            };
            // The ensemble size is params.network.neurons_per_ensemble (Scenario::cpg_params
            // writes cpg.neurons_per_ensemble there).
            let opts = cpg::SpikingOptions {
                seed: scn.seed,
                spike_oscillators: vec![scn.output.raster_oscillator],
                backend,
                ..Default::default()
            };
            let m =
                cpg::SpikingCpg::new(params.clone(), inputs, scn.dt_s, opts).map_err(
                    |e| match e {
                        cpg::CpgError::Network(nef::BuildError::Cancelled) => SimError::Cancelled,
                        e => SimError::CpgBuild {
                            key: "cpg (model = spiking)".into(),
                            message: e.to_string(),
                        },
                    },
                )?;
            let neurons_total = m.neurons_total();
            let backend = CpgBackend::Spiking(scn.cpg.backend);
            debug_assert_eq!(m.backend().name(), backend.name());
            Ok(BuiltCpg {
                model: Box::new(m),
                neurons_total,
                backend,
            })
        }
    }
}

/// Run a scenario in closed loop (or the isolated CPG), honouring the stop flag.
pub fn run(
    scn: &Scenario,
    file: &str,
    stop: &AtomicBool,
    progress: &mut dyn Progress,
) -> Result<RunOutcome, SimError> {
    run_with(scn, file, true, stop, progress)
}

/// [`run`], optionally without the scenario's perturbations (the unperturbed reference of I3).
///
/// Phases: build the brain and the body (`build_run`), then the loop (`ClosedLoop::step`) until
/// the last step, the stop flag or an error, collecting spikes every 1000 steps. The stop flag
/// also stops a spiking build within about 20 ms (`build_cpg_stoppable`): the outcome is then
/// [`RunOutcome::empty`] with [`StopReason::Interrupted`].
pub fn run_with(
    scn: &Scenario,
    file: &str,
    with_perturbations: bool,
    stop: &AtomicBool,
    progress: &mut dyn Progress,
) -> Result<RunOutcome, SimError> {
    run_streamed(
        scn,
        file,
        with_perturbations,
        stop,
        progress,
        None,
        RECORD_MAX_SAMPLES,
    )
}

/// [`run_with`], handing every step to `sink` as it ends (the streamed time series) and
/// keeping at most `max_record_samples` samples in the record ([`record_every_steps`]).
///
/// Phases: build the brain and the body (`build_run`), then the loop (`ClosedLoop::step`) until
/// the last step, the stop flag or an error, collecting spikes every 1000 steps.
pub fn run_streamed(
    scn: &Scenario,
    file: &str,
    with_perturbations: bool,
    stop: &AtomicBool,
    progress: &mut dyn Progress,
    sink: Option<&mut dyn StepSink>,
    max_record_samples: usize,
) -> Result<RunOutcome, SimError> {
    let (built, build_s) = match build_or_stopped(scn, file, with_perturbations, stop, progress)? {
        Build::Built(b, s) => (*b, s),
        Build::Stopped(out) => return Ok(*out),
    };
    let n_steps = scn.n_steps();
    let mut sink = sink;
    // A reborrow of the sink for one call (the trait object's lifetime shortened to it).
    macro_rules! sink {
        () => {
            sink.as_mut().map(|s| &mut **s as &mut dyn StepSink)
        };
    }
    let mut lp = ClosedLoop::new(scn, built, n_steps, sink!(), max_record_samples);

    progress.begin("simulate", n_steps as u64);
    let t_run = Instant::now();
    let mut stop_reason = StopReason::Finished;
    let mut steps = 0u64;
    let report_every = 50usize;
    let mut spikes = SpikeCollector::new(scn, lp.record_every);
    for k in 0..n_steps {
        if stop.load(Ordering::Relaxed) {
            stop_reason = StopReason::Interrupted;
            break;
        }
        if let Err(reason) = lp.step(k, sink!()) {
            stop_reason = reason;
            break;
        }
        steps += 1;
        if (k + 1) % report_every == 0 {
            progress.update(steps, Some(steps as f64 * scn.dt_s));
        }
        if (k + 1) % 1000 == 0 {
            spikes.collect(lp.brain.as_mut(), steps);
        }
    }
    spikes.collect(lp.brain.as_mut(), steps);
    progress.update(steps, Some(steps as f64 * scn.dt_s));
    progress.end();
    let run_s = t_run.elapsed().as_secs_f64();
    Ok(lp.outcome(spikes, build_s, run_s, steps, stop_reason))
}

/// What a live driver ([`LiveDriver`]) asks of the loop before a step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Steering {
    /// Take the step.
    Continue,
    /// End the run here ([`StopReason::Stopped`]).
    Stop,
    /// Back to t = 0 s: the brain and the body are built anew from the scenario (same seed),
    /// the record and the sinks start over ([`StepSink::restart`]).
    Reset,
}

/// The loop's settings a live driver may change between two steps ([`LiveDriver::before_step`]).
/// A run that no driver steers keeps the scenario's: the drive schedule, `control.enabled`,
/// `control.target_heading_deg`, `water`.
pub struct LiveControls<'l, 'a> {
    lp: &'l mut ClosedLoop<'a>,
    /// Steps taken since the (re)start.
    steps: usize,
}

impl LiveControls<'_, '_> {
    /// Simulated time at the start of the next step (s).
    pub fn time_s(&self) -> f64 {
        self.steps as f64 * self.lp.scn.dt_s
    }
    /// Steps taken since the (re)start.
    pub fn steps(&self) -> usize {
        self.steps
    }
    /// Total neurons of the brain (0 for the maths model).
    pub fn neurons_total(&self) -> usize {
        self.lp.neurons_total
    }
    /// The parameters the CPG was built from.
    pub fn params(&self) -> &CpgParams {
        &self.lp.params
    }
    /// The drives that replace the schedule's, `None` while the schedule is followed.
    pub fn drives_override(&self) -> Option<Drives> {
        self.lp.drives_override
    }
    /// Replace the schedule's drives by `d` from the next step on (`None`: follow the schedule
    /// again). The controller still corrects them when it is on. The caller bounds them
    /// ([`LiveControls::drive_range`]).
    pub fn set_drives_override(&mut self, d: Option<Drives>) {
        self.lp.drives_override = d;
    }
    /// The drive range of the CPG's drive map [d_low, d_high] (the controller's clamp).
    pub fn drive_range(&self) -> (f64, f64) {
        (self.lp.params.drive.d_low, self.lp.params.drive.d_high)
    }
    /// Whether the heading controller corrects the drives.
    pub fn controller_enabled(&self) -> bool {
        self.lp.controller_enabled
    }
    /// Switch the heading controller on or off (its yaw window keeps filling either way).
    pub fn set_controller_enabled(&mut self, on: bool) {
        self.lp.controller_enabled = on;
    }
    /// The controller's target heading (rad).
    pub fn target_heading_rad(&self) -> f64 {
        self.lp.ctl.target_rad()
    }
    /// Set the controller's target heading (rad).
    pub fn set_target_heading_rad(&mut self, target_rad: f64) {
        self.lp.ctl.set_target_rad(target_rad);
    }
    /// R_z: the head yaw averaged over the controller's window (rad).
    pub fn averaged_yaw_rad(&self) -> f64 {
        self.lp.ctl.averaged_yaw_rad()
    }
    /// The water the body swims in (`None` for the isolated CPG).
    pub fn water(&self) -> Option<&swim::WaterField> {
        self.lp.body.as_ref().map(|b| b.water())
    }
    /// Replace the water field from the next step on; an invalid field (or a run without a
    /// body) is refused, saying why, and the water stays as it was.
    pub fn set_water(&mut self, water: swim::WaterField) -> Result<(), String> {
        match self.lp.body.as_mut() {
            Some(b) => b.set_water(water).map_err(|e| e.to_string()),
            None => Err("the isolated CPG (body.enabled = false) has no water".into()),
        }
    }
}

/// A command of a live run as the loop applied it (`summary.live.commands`).
#[derive(Debug, Clone, Serialize)]
pub struct LiveCommand {
    /// Simulated time from which it acted (s).
    pub t_s: f64,
    /// The command with the values as applied (after bounding), as the page sent it
    /// otherwise (docs/viewer.md, "Live").
    pub command: serde_json::Value,
}

/// What made a run live (`scpg live`): the pacing and every command of its user, so that the
/// drives, controller and water of the run can be told from the scenario's.
#[derive(Debug, Clone, Serialize)]
pub struct LiveSummary {
    /// The pacing asked for when the run started (simulated s per wall s).
    pub speed: f64,
    /// The commands since the start or the last reset, in order.
    pub commands: Vec<LiveCommand>,
    /// The water at the end (the zones as the commands left them; null without a body). The
    /// folder's plots, animation and viewer draw the scenario's `water`.
    pub final_water: Option<swim::WaterField>,
    /// The heading controller at the end: on or off.
    pub final_controller: bool,
    /// The controller's target at the end (deg). The heading metrics and plots of the folder
    /// are against the scenario's `control.target_heading_deg`.
    pub final_target_heading_deg: f64,
}

/// Steers a live run ([`run_live`]): sees every step (as a [`StepSink`]), changes the loop's
/// settings before each step, paces the loop to the wall clock, and ends or resets it.
pub trait LiveDriver: StepSink {
    /// Before each step: apply what the user asked, wait as long as the pacing (or a pause)
    /// requires, and say whether to go on.
    fn before_step(&mut self, controls: &mut LiveControls<'_, '_>) -> Steering;
    /// Spikes of the raster population (`output.raster_oscillator`, its first
    /// `output.raster_neurons` neurons) since the last call: (neuron, time (s)).
    fn spikes(&mut self, _spikes: &[(u32, f64)]) {}
    /// The pacing and the commands applied since the start or the last reset (the summary's
    /// `live`).
    fn live_summary(&self) -> LiveSummary;
}

/// Both sinks of a live run, in turn: the run folder's stream and the driver.
struct Tee<'x> {
    series: &'x mut dyn StepSink,
    driver: &'x mut dyn LiveDriver,
}

impl StepSink for Tee<'_> {
    fn start(&mut self, n_osc: usize, n_joints: usize, body: Option<(&RobotModel, &Sensors)>) {
        self.series.start(n_osc, n_joints, body);
        self.driver.start(n_osc, n_joints, body);
    }
    fn step(
        &mut self,
        k: usize,
        out: &CpgOutput,
        drives: Drives,
        scheduled: Drives,
        body: Option<(&Sensors, f64)>,
    ) {
        self.series.step(k, out, drives, scheduled, body);
        self.driver.step(k, out, drives, scheduled, body);
    }
    fn restart(&mut self) {
        self.series.restart();
        self.driver.restart();
    }
}

/// Steps between two spike collections of a live run (the raster streams at 50 Hz of
/// simulated time at dt = 1 ms).
const LIVE_SPIKE_EVERY_STEPS: usize = 20;

/// A live run (`scpg live`): the closed loop of [`run_streamed`], steered step by step by
/// `driver` (drives, controller, water, pacing, pause), until the driver stops it
/// ([`StopReason::Stopped`]), the stop flag ([`StopReason::Interrupted`]), an error, or
/// `duration_s` ([`StopReason::Finished`]). A [`Steering::Reset`] builds the brain and the body
/// anew and starts the record and both sinks over: the outcome is of the run since the last
/// reset.
pub fn run_live(
    scn: &Scenario,
    file: &str,
    stop: &AtomicBool,
    progress: &mut dyn Progress,
    series: &mut dyn StepSink,
    driver: &mut dyn LiveDriver,
    max_record_samples: usize,
) -> Result<RunOutcome, SimError> {
    let n_steps = scn.n_steps();
    loop {
        let (built, build_s) = match build_or_stopped(scn, file, true, stop, progress)? {
            Build::Built(b, s) => (*b, s),
            Build::Stopped(out) => return Ok(*out),
        };
        let mut tee = Tee {
            series: &mut *series,
            driver: &mut *driver,
        };
        let mut lp = ClosedLoop::new(scn, built, n_steps, Some(&mut tee), max_record_samples);
        let mut spikes = SpikeCollector::new(scn, lp.record_every);
        let t_run = Instant::now();
        let mut stop_reason = StopReason::Finished;
        let mut steps = 0usize;
        let mut reset = false;
        while steps < n_steps {
            if stop.load(Ordering::Relaxed) {
                stop_reason = StopReason::Interrupted;
                break;
            }
            let mut controls = LiveControls { lp: &mut lp, steps };
            match tee.driver.before_step(&mut controls) {
                Steering::Continue => {}
                Steering::Stop => {
                    stop_reason = StopReason::Stopped;
                    break;
                }
                Steering::Reset => {
                    reset = true;
                    break;
                }
            }
            if stop.load(Ordering::Relaxed) {
                stop_reason = StopReason::Interrupted;
                break;
            }
            if let Err(reason) = lp.step(steps, Some(&mut tee)) {
                stop_reason = reason;
                break;
            }
            steps += 1;
            if steps.is_multiple_of(LIVE_SPIKE_EVERY_STEPS) {
                let new = spikes.collect(lp.brain.as_mut(), steps as u64);
                tee.driver.spikes(&new);
            }
        }
        if reset {
            tee.restart();
            continue;
        }
        let new = spikes.collect(lp.brain.as_mut(), steps as u64);
        tee.driver.spikes(&new);
        let run_s = t_run.elapsed().as_secs_f64();
        let mut out = lp.outcome(spikes, build_s, run_s, steps as u64, stop_reason);
        // Ended by its user, the run is complete: there was no other end to reach.
        out.complete = out.stop_reason.is_finished();
        return Ok(out);
    }
}

/// What [`build_run`] prepares: the parameters, the drive schedule, the brain and the body.
struct BuiltRun {
    params: CpgParams,
    schedule: DriveSchedule,
    brain: Box<dyn Brain>,
    neurons_total: usize,
    backend: CpgBackend,
    model: RobotModel,
    body: Option<Body>,
}

/// Build phase of a run: parameters and inputs of the scenario, the CPG, the body (if enabled).
fn build_run(
    scn: &Scenario,
    file: &str,
    with_perturbations: bool,
    stop: &AtomicBool,
    progress: &mut dyn Progress,
) -> Result<BuiltRun, SimError> {
    let params = scn.cpg_params(file)?;
    let inputs = cpg_inputs(scn, with_perturbations)?;
    let schedule = inputs.drives.clone();
    // Decoder solves: one unit per ensemble, reported by the network build (spiking model).
    progress.begin("build", 1);
    let built = build_cpg_stoppable(scn, &params, inputs, stop, progress)?;
    let model = RobotModel::published();
    let body = if scn.body.enabled {
        let cfg = BodyConfig {
            dt_s: scn.dt_s,
            drag_enabled: scn.body.drag_enabled,
            joint_backend: scn.body.joint_backend,
            solver_iterations: scn.body.solver_iterations,
            initial_pose: InitialPose {
                head_position_m: scn.body.initial_position_m,
                heading_rad: scn.body.initial_heading_deg.to_radians(),
            },
            ..BodyConfig::default()
        };
        Some(Body::new(&model, scn.water.clone(), cfg)?)
    } else {
        None
    };
    progress.update(1, None);
    progress.end();
    Ok(BuiltRun {
        params,
        schedule,
        brain: built.model,
        neurons_total: built.neurons_total,
        backend: built.backend,
        model,
        body,
    })
}

/// What [`build_or_stopped`] gives.
enum Build {
    /// The built run and the wall time of its build (s).
    Built(Box<BuiltRun>, f64),
    /// The stop flag cancelled the build: the outcome of a run that recorded nothing
    /// ([`StopReason::Interrupted`]).
    Stopped(Box<RunOutcome>),
}

/// [`build_run`], or, when the stop flag cancels it, the outcome of a run stopped in its build.
fn build_or_stopped(
    scn: &Scenario,
    file: &str,
    with_perturbations: bool,
    stop: &AtomicBool,
    progress: &mut dyn Progress,
) -> Result<Build, SimError> {
    let t_build = Instant::now();
    match build_run(scn, file, with_perturbations, stop, progress) {
        Err(SimError::Cancelled) => {
            progress.end();
            let mut out = RunOutcome::empty(scn, file, StopReason::Interrupted)?;
            out.build_s = t_build.elapsed().as_secs_f64();
            Ok(Build::Stopped(Box::new(out)))
        }
        r => Ok(Build::Built(Box::new(r?), t_build.elapsed().as_secs_f64())),
    }
}

/// A progress sink that only hands on a thread-safe callback (for the build thread).
struct SyncOnly(Option<SyncProgress>);

impl Progress for SyncOnly {
    fn begin(&mut self, _: &str, _: u64) {}
    fn update(&mut self, _: u64, _: Option<f64>) {}
    fn end(&mut self) {}
    fn sync_callback(&self) -> Option<SyncProgress> {
        self.0.clone()
    }
}

/// [`build_cpg`], stopped by `stop`. A spiking network is built on a thread of its own while
/// this one watches `stop` (every 20 ms); when it is set, the build's cancel flag is set too
/// and [`SimError::Cancelled`] is returned at once. The build thread then ends by itself at the
/// next boundary of its decoder solves (`nef::BuildOptions::cancel`), its result unused: a
/// large ensemble's Gram matrix can take many seconds, and a stop should not wait for it.
fn build_cpg_stoppable(
    scn: &Scenario,
    params: &CpgParams,
    inputs: CpgInputs,
    stop: &AtomicBool,
    progress: &mut dyn Progress,
) -> Result<BuiltCpg, SimError> {
    if stop.load(Ordering::Relaxed) {
        return Err(SimError::Cancelled);
    }
    if scn.cpg.model == CpgModel::Maths {
        return build_cpg(scn, params, inputs, progress, None);
    }
    let cancel = std::sync::Arc::new(AtomicBool::new(false));
    let (tx, rx) = std::sync::mpsc::channel();
    let job = {
        let (scn, params, cancel) = (scn.clone(), params.clone(), cancel.clone());
        let mut sink = SyncOnly(progress.sync_callback());
        move || {
            // The receiver is gone when the run was stopped: nothing to hand the result to.
            let _ = tx.send(build_cpg(&scn, &params, inputs, &mut sink, Some(cancel)));
        }
    };
    let failed = |message: String| SimError::CpgBuild {
        key: "cpg (model = spiking)".into(),
        message,
    };
    std::thread::Builder::new()
        .name("cpg-build".into())
        .spawn(job)
        .map_err(|e| failed(format!("cannot start the build thread: {e}")))?;
    loop {
        match rx.recv_timeout(std::time::Duration::from_millis(20)) {
            Ok(r) => return r,
            Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => {
                return Err(failed("the build thread ended without a result".into()))
            }
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {
                if stop.load(Ordering::Relaxed) {
                    cancel.store(true, Ordering::Relaxed);
                    return Err(SimError::Cancelled);
                }
            }
        }
    }
}

/// The segments' [origin x, origin y, yaw] of one sensor reading.
pub(crate) fn shape_of(s: &Sensors) -> Vec<[f64; 3]> {
    s.segments
        .iter()
        .map(|g| [g.origin_m[0], g.origin_m[1], g.yaw_rad])
        .collect()
}

impl BodyRecord {
    /// The record of a body before its first step (the t = 0 sample), sized for `n_steps`
    /// more samples.
    fn start(model: &RobotModel, body: &Body, n_steps: usize) -> Self {
        let nj = model.n_joints();
        let s = body.sensors();
        let mut swim = Recording::new(model, n_steps + 1);
        swim.record(s);
        let mut active_targets_rad = Vec::with_capacity((n_steps + 1) * nj);
        active_targets_rad.extend_from_slice(&s.joint_targets_rad);
        let mut averaged_yaw_rad = Vec::with_capacity(n_steps + 1);
        averaged_yaw_rad.push(s.head_yaw_rad);
        BodyRecord {
            swim,
            active_targets_rad,
            averaged_yaw_rad,
            model: model.clone(),
            shape_time_s: vec![0.0],
            shape: vec![shape_of(s)],
        }
    }
}

/// The loop's state: brain, body, controller, and what they have recorded.
struct ClosedLoop<'a> {
    scn: &'a Scenario,
    params: CpgParams,
    schedule: DriveSchedule,
    /// Drives that replace the schedule's (a live run's sliders); `None` in a batch run.
    drives_override: Option<Drives>,
    /// Whether the controller corrects the drives: `control.enabled`, or a live run's switch.
    controller_enabled: bool,
    brain: Box<dyn Brain>,
    neurons_total: usize,
    backend: CpgBackend,
    body: Option<Body>,
    ctl: HeadingController,
    /// Record a shape sample every this many steps.
    shape_every: usize,
    /// Record a sample every this many steps ([`record_every_steps`]).
    record_every: usize,
    trace: Trace,
    scheduled: Vec<Drives>,
    body_rec: Option<BodyRecord>,
}

impl<'a> ClosedLoop<'a> {
    /// The loop of `built`, sized for `n_steps`; `sink` gets its start (the t = 0 state).
    fn new(
        scn: &'a Scenario,
        built: BuiltRun,
        n_steps: usize,
        sink: Option<&mut dyn StepSink>,
        max_record_samples: usize,
    ) -> Self {
        let params = built.params;
        let output_every = ((scn.output.sample_dt_s / scn.dt_s).round() as usize).max(1);
        let record_every = record_every_steps(n_steps, output_every, max_record_samples);
        let samples = n_steps / record_every;
        let trace = Trace::new(
            scn.dt_s * record_every as f64,
            params.n_oscillators(),
            params.n_joints(),
            samples,
        );
        let body_rec = built
            .body
            .as_ref()
            .map(|b| BodyRecord::start(&built.model, b, samples));
        if let Some(s) = sink {
            s.start(
                params.n_oscillators(),
                params.n_joints(),
                built.body.as_ref().map(|b| (&built.model, b.sensors())),
            );
        }
        let mut ctl = HeadingController::new(
            scn.control.cf_per_rad,
            scn.control.target_heading_deg.to_radians(),
            scn.control.window_s,
            scn.dt_s,
            scn.control.start_s,
            &params.drive,
        );
        if let Some(b) = &built.body {
            ctl.observe(b.sensors().head_yaw_rad);
        }
        ClosedLoop {
            scn,
            params,
            schedule: built.schedule,
            drives_override: None,
            controller_enabled: scn.control.enabled,
            brain: built.brain,
            neurons_total: built.neurons_total,
            backend: built.backend,
            body: built.body,
            ctl,
            // A multiple of the output stride when the record is thinned.
            shape_every: output_every.max(record_every),
            record_every,
            trace,
            scheduled: Vec::with_capacity(samples),
            body_rec,
        }
    }

    /// The outcome of the loop after `steps` steps, ending for `stop_reason`.
    fn outcome(
        self,
        spikes: SpikeCollector,
        build_s: f64,
        run_s: f64,
        steps: u64,
        stop_reason: StopReason,
    ) -> RunOutcome {
        let n_steps = self.scn.n_steps();
        RunOutcome {
            backend_report: self.brain.backend_report(),
            neurons_total: self.neurons_total,
            backend: self.backend,
            record: RunRecord {
                dt_s: self.scn.dt_s * self.record_every as f64,
                record_every_steps: self.record_every,
                trace: self.trace,
                scheduled: self.scheduled,
                body: self.body_rec,
                spikes: spikes.record,
                params: self.params,
            },
            build_s,
            run_s,
            steps,
            complete: steps as usize == n_steps,
            stop_reason,
        }
    }

    /// Step k (t = k·dt → t + dt), the module doc's steps 1–4, handing it to `sink`; on an
    /// error nothing of the step is recorded.
    fn step(&mut self, k: usize, sink: Option<&mut dyn StepSink>) -> Result<(), StopReason> {
        let scn = self.scn;
        let t = k as f64 * scn.dt_s;
        let failed = |part, e: &dyn std::fmt::Display| StopReason::Error {
            part,
            step: k as u64 + 1,
            time_s: t,
            message: e.to_string(),
        };
        let base = self.drives_override.unwrap_or_else(|| self.schedule.at(t));
        let drives = self.ctl.command(base, t, self.controller_enabled);
        let out = self
            .brain
            .step(drives)
            .map_err(|e| failed(LoopPart::Cpg, &e))?;
        let recorded = (k + 1).is_multiple_of(self.record_every);
        let mut sensors = None;
        if let (Some(b), Some(rec)) = (self.body.as_mut(), self.body_rec.as_mut()) {
            let s = b
                .step(&out.psi_rad)
                .map_err(|e| failed(LoopPart::Body, &e))?;
            self.ctl.observe(s.head_yaw_rad);
            if recorded {
                rec.swim.record(s);
                rec.active_targets_rad
                    .extend_from_slice(&s.joint_targets_rad);
                rec.averaged_yaw_rad.push(self.ctl.averaged_yaw_rad());
            }
            if (k + 1).is_multiple_of(self.shape_every) {
                rec.shape_time_s.push(s.time_s);
                rec.shape.push(shape_of(s));
            }
            sensors = Some((s, self.ctl.averaged_yaw_rad()));
        }
        if let Some(sink) = sink {
            sink.step(k, out, drives, base, sensors);
        }
        if recorded {
            self.trace.push(out, drives);
            self.scheduled.push(base);
        }
        Ok(())
    }
}

/// Collects the raster's spikes from the brain (the first `output.raster_neurons` neurons of
/// `output.raster_oscillator`), a batch of steps at a time.
struct SpikeCollector {
    dt_s: f64,
    oscillator: usize,
    neurons: usize,
    /// Spikes older than this before the latest step are dropped: the raster shows only the
    /// last `output.raster_window_s` (plus one record interval, the record's end may be that
    /// much before the last step).
    keep_s: f64,
    /// Steps already collected.
    collected_to: u64,
    record: Option<SpikeRecord>,
}

impl SpikeCollector {
    fn new(scn: &Scenario, record_every: usize) -> Self {
        SpikeCollector {
            dt_s: scn.dt_s,
            oscillator: scn.output.raster_oscillator,
            neurons: scn.output.raster_neurons,
            keep_s: scn.output.raster_window_s + (record_every + 1) as f64 * scn.dt_s,
            collected_to: 0,
            record: None,
        }
    }

    /// Take the spikes of the steps since the last call (`steps` steps taken so far); returns
    /// the new ones of the raster's neurons, (neuron, time (s)).
    fn collect(&mut self, brain: &mut dyn Brain, steps: u64) -> Vec<(u32, f64)> {
        let first_step = self.collected_to;
        self.collected_to = steps;
        let Some(batch) = brain.take_spike_steps() else {
            return Vec::new();
        };
        let mut new = Vec::new();
        let (n, osc) = (self.neurons, self.oscillator);
        let rec = self.record.get_or_insert_with(|| SpikeRecord {
            population: format!("oscillator {osc} (first {n} neurons)"),
            times_s: vec![Vec::new(); n],
        });
        for (j, row) in batch.iter().enumerate() {
            let t = (first_step + j as u64 + 1) as f64 * self.dt_s;
            if let Some(pop) = row.first() {
                for &i in pop {
                    if (i as usize) < n {
                        rec.times_s[i as usize].push(t);
                        new.push((i, t));
                    }
                }
            }
        }
        let oldest_s = steps as f64 * self.dt_s - self.keep_s;
        for ts in &mut rec.times_s {
            let old = ts.partition_point(|&t| t < oldest_s);
            ts.drain(..old);
        }
        new
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn json<T: Serialize>(v: &T) -> String {
        serde_json::to_string(v).unwrap()
    }

    #[test]
    fn stop_reason_and_backend_serialise_to_the_summary_strings() {
        assert_eq!(json(&StopReason::Finished), "\"finished\"");
        assert_eq!(json(&StopReason::Interrupted), "\"interrupted\"");
        assert_eq!(json(&StopReason::Running), "\"running\"");
        let b = StopReason::BuildFailed {
            message: "cannot build the body: x".into(),
        };
        assert_eq!(json(&b), "\"error: build: cannot build the body: x\"");
        let w = StopReason::WriteFailed {
            file: "timeseries.npz".into(),
            message: "disk full".into(),
        };
        assert_eq!(json(&w), "\"error: writing timeseries.npz: disk full\"");
        let sub = StopReason::SubRun {
            run: "sweep run at 100 neurons per ensemble".into(),
            reason: Box::new(b),
        };
        assert_eq!(
            sub.to_string(),
            "error: sweep run at 100 neurons per ensemble: build: cannot build the body: x"
        );
        let e = StopReason::Error {
            part: LoopPart::Body,
            step: 2,
            time_s: 0.001,
            message: "unstable simulation".into(),
        };
        assert_eq!(
            e.to_string(),
            "error: body at step 2 (t = 0.001 s): unstable simulation"
        );
        assert_eq!(json(&e), format!("\"{e}\""));
        assert_eq!(json(&CpgBackend::MathsRk4), "\"maths-rk4\"");
        for (kind, name) in [
            (BackendKind::Cpu, "cpu"),
            (BackendKind::Loihi, "loihi"),
            (BackendKind::Spinnaker, "spinnaker"),
        ] {
            assert_eq!(json(&CpgBackend::Spiking(kind)), format!("\"{name}\""));
        }
    }
}
