//! The step-by-step interface shared by every CPG model (the maths ODE, and the Direct-mode and
//! spiking `nef` networks), its per-step output, errors, and a convenience [`run`] that records a
//! [`Trace`].
//!
//! # Time convention
//! A model starts at t = 0 s. Each [`Cpg::step`] holds the given drives over [t, t + dt) and
//! advances to t + dt; the returned output is the state at the new time (like Nengo, whose first
//! recorded sample is at t = dt).
//!
//! # Sign convention of Ψ and direction of the wave
//! Every preset locks with θ_{k+1} − θ_k = −2π/n_segments on each side (the tail-side oscillator
//! lags, see [`crate::params`]), so Ψ_{k+1}(t) = Ψ_k(t − T/n_segments): joint 0 (the head joint)
//! leads and the wave travels head to tail. The sign of Ψ itself is the preset's output mode:
//! `paper` Ψ_k = α(x̂_right − x̂_left) (positive when the right side is more active, paper eq. 4),
//! `published` Ψ_k = α(x_left − x_right) (the authors' `linear_gain.py`). Flipping that sign
//! mirrors the body shape but does not change the direction of travel.

use crate::inputs::{check_drives, CpgInputs, Drives, InputError};
use crate::params::{CpgParams, ParamError};
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// What a CPG model gives after each step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CpgOutput {
    /// Time of this output (s).
    pub time_s: f64,
    /// Motoneuron output x̂_i per oscillator (state units; see [`crate::params::OutputMode`]).
    pub x_hat: Vec<f64>,
    /// Joint target Ψ_k per joint (rad), after the preset's output filter if any.
    pub psi_rad: Vec<f64>,
    /// Represented state per oscillator [x, y, ω̄, R] in the preset's units: `paper` ω̄ in rad/s;
    /// `published` the script's `state[2]` = ν/3 + coupling (`w = 3·state[2]`, angular rate w/τ).
    pub state: Vec<[f64; 4]>,
}

impl CpgOutput {
    /// An all-zero output for n oscillators and n_joints joints at t = 0 s.
    pub fn zeros(n: usize, n_joints: usize) -> Self {
        CpgOutput {
            time_s: 0.0,
            x_hat: vec![0.0; n],
            psi_rad: vec![0.0; n_joints],
            state: vec![[0.0; 4]; n],
        }
    }
}

/// A CPG that can be stepped in closed loop.
pub trait Cpg {
    /// Advance one step of dt with these drives held over the step; returns the new output.
    fn step(&mut self, drives: Drives) -> Result<&CpgOutput, CpgError>;
    /// The latest output (at t = 0 s before the first step).
    fn output(&self) -> &CpgOutput;
    /// Current model time (s).
    fn time_s(&self) -> f64;
    /// Step length (s).
    fn dt_s(&self) -> f64;
    /// Number of steps taken so far.
    fn steps_taken(&self) -> u64;
    /// The parameters the model was built from.
    fn params(&self) -> &CpgParams;
}

/// Errors of building or stepping a CPG model.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum CpgError {
    /// Invalid parameters.
    #[error(transparent)]
    Param(#[from] ParamError),
    /// Invalid inputs.
    #[error(transparent)]
    Input(#[from] InputError),
    /// The step length is unusable.
    #[error("dt = {dt_s} s is invalid: expected a finite number in (0, 0.1]")]
    InvalidDt {
        /// The step length given (s).
        dt_s: f64,
    },
    /// The run length is unusable.
    #[error(
        "run length = {seconds} s is invalid: expected a finite number > 0 and at least one step"
    )]
    InvalidDuration {
        /// The length given (s).
        seconds: f64,
    },
    /// An option of a network model is out of range.
    #[error("cpg model option `{field}` = {value} is invalid: expected {allowed}")]
    InvalidOption {
        /// The option name, e.g. `spike_oscillators`.
        field: &'static str,
        /// The offending value, formatted.
        value: String,
        /// The allowed range in words.
        allowed: String,
    },
    /// The `nef` network could not be built (names the object and value).
    #[error("cpg network build: {0}")]
    Network(#[from] nef::BuildError),
    /// The `nef` backend failed while stepping (names the object and time step).
    #[error("cpg network simulation: {0}")]
    Simulation(#[from] nef::SimError),
    /// The integration produced NaN or infinity (unstable: dt too large or extreme inputs).
    #[error("cpg state became non-finite at step {step} (t = {time_s} s): oscillator {oscillator}, component {component}")]
    NonFinite {
        /// Step index (1-based: the step that produced it).
        step: u64,
        /// Time reached by that step (s).
        time_s: f64,
        /// Oscillator (or joint, for the output filter) index.
        oscillator: usize,
        /// Which component: `x`, `y` or `psi_filter`.
        component: &'static str,
    },
}

/// A recorded run: one sample after each step (struct of arrays, `[signal][sample]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Trace {
    /// Step length (s).
    pub dt_s: f64,
    /// Sample times (s), dt, 2·dt, ….
    pub time_s: Vec<f64>,
    /// Drives used over the step that ended at each sample.
    pub drives: Vec<Drives>,
    /// x̂_i per oscillator.
    pub x_hat: Vec<Vec<f64>>,
    /// Ψ_k per joint (rad).
    pub psi_rad: Vec<Vec<f64>>,
    /// Represented x per oscillator.
    pub x: Vec<Vec<f64>>,
    /// Represented y per oscillator.
    pub y: Vec<Vec<f64>>,
}

impl Trace {
    /// An empty trace for n oscillators and n_joints joints with room for `capacity` samples.
    pub fn new(dt_s: f64, n: usize, n_joints: usize, capacity: usize) -> Self {
        let v = |k: usize| (0..k).map(|_| Vec::with_capacity(capacity)).collect();
        Trace {
            dt_s,
            time_s: Vec::with_capacity(capacity),
            drives: Vec::with_capacity(capacity),
            x_hat: v(n),
            psi_rad: v(n_joints),
            x: v(n),
            y: v(n),
        }
    }

    /// Append one output with the drives that produced it.
    pub fn push(&mut self, out: &CpgOutput, drives: Drives) {
        self.time_s.push(out.time_s);
        self.drives.push(drives);
        for (s, v) in self.x_hat.iter_mut().zip(&out.x_hat) {
            s.push(*v);
        }
        for (s, v) in self.psi_rad.iter_mut().zip(&out.psi_rad) {
            s.push(*v);
        }
        for (i, st) in out.state.iter().enumerate() {
            self.x[i].push(st[0]);
            self.y[i].push(st[1]);
        }
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.time_s.len()
    }

    /// True when no sample has been recorded.
    pub fn is_empty(&self) -> bool {
        self.time_s.is_empty()
    }

    /// Index of the first sample with time ≥ t (s).
    pub fn index_at(&self, t_s: f64) -> usize {
        self.time_s.partition_point(|&t| t < t_s - 1e-9 * self.dt_s)
    }

    /// Index range of the samples with t0 ≤ time < t1 (s).
    pub fn range(&self, t0_s: f64, t1_s: f64) -> std::ops::Range<usize> {
        self.index_at(t0_s)..self.index_at(t1_s)
    }
}

/// Run a model for `seconds` with the drives of `inputs` (sampled at the start of each step),
/// recording every step. The model must have been built with the same `inputs` (its
/// perturbations and initial state).
pub fn run<C: Cpg + ?Sized>(
    model: &mut C,
    inputs: &CpgInputs,
    seconds: f64,
) -> Result<Trace, CpgError> {
    run_steps(model, inputs, seconds, None)
}

/// [`run`], also giving the wall-clock time of every step in seconds (the model's step alone,
/// not the recording): benchmarks use its distribution to tell the code's speed from a shared
/// machine's slow spells, which lengthen some steps and not others.
pub fn run_timed<C: Cpg + ?Sized>(
    model: &mut C,
    inputs: &CpgInputs,
    seconds: f64,
) -> Result<(Trace, Vec<f64>), CpgError> {
    let mut step_s = Vec::new();
    let trace = run_steps(model, inputs, seconds, Some(&mut step_s))?;
    Ok((trace, step_s))
}

/// The loop of [`run`] and [`run_timed`]; `step_s` (if any) gets each step's wall time (s).
fn run_steps<C: Cpg + ?Sized>(
    model: &mut C,
    inputs: &CpgInputs,
    seconds: f64,
    mut step_s: Option<&mut Vec<f64>>,
) -> Result<Trace, CpgError> {
    let dt = model.dt_s();
    let n_steps = if seconds.is_finite() && seconds > 0.0 {
        (seconds / dt).round() as usize
    } else {
        0
    };
    if n_steps == 0 {
        return Err(CpgError::InvalidDuration { seconds });
    }
    let p = model.params();
    let mut trace = Trace::new(dt, p.n_oscillators(), p.n_joints(), n_steps);
    if let Some(v) = step_s.as_deref_mut() {
        v.clear();
        v.reserve(n_steps);
    }
    for _ in 0..n_steps {
        let t = model.time_s();
        let d = inputs.drives.at(t);
        check_drives(d, t)?;
        let t0 = step_s.is_some().then(std::time::Instant::now);
        let out = model.step(d)?;
        if let (Some(v), Some(t0)) = (step_s.as_deref_mut(), t0) {
            v.push(t0.elapsed().as_secs_f64());
        }
        trace.push(out, d);
    }
    Ok(trace)
}
