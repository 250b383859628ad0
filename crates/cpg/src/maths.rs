//! The CPG as maths: the ODE of docs/cpg.md §2–3 integrated with classic fourth-order Runge–Kutta
//! at dt.
//!
//! `paper` dynamics (paper eqs. 5–7), oscillator i with drive d of its side:
//!
//! ```text
//! ẋ_i = a(R² − r_i²)x_i − ω̄_i y_i + p_x        ẏ_i = a(R² − r_i²)y_i + ω̄_i x_i + p_y
//! ω̄_i = 2πν(d) + p_ω + Σ_j (w_ij / r_i)[(x_i y_j − x_j y_i) cos Φ_ij − (x_i x_j + y_i y_j) sin Φ_ij]
//! R = R(d) + p_R
//! ```
//!
//! `published` dynamics (the authors' `ijspeert_CPG.py` run in Nengo's Direct mode, written as an
//! ODE): the recurrent synapse output s_i obeys τṡ_i = −s_i + f(v_i), with the ensemble value
//! v_i = s_i + p_i (perturbations and the start-up kick), and
//!
//! ```text
//! f(v) = [γ(μ − r²)x − w y, γ(μ − r²)y + w x]   (x replaced by 0.01 when exactly 0)
//! μ = 2·state3, w = 3·state2, state3 = R(d) + p_R,
//! state2 = ν(d)/3 + p_ω + Σ_j 0.33 (w_c / max(r_i, 1e-5))[(x_i y_j − x_j y_i) cos Φ_ij − (x_i x_j + y_i y_j) sin Φ_ij]
//! ```
//!
//! with every x, y taken from the values v. The limit cycle has r* = √(2R − 1/γ) and, with all
//! coupling terms zero, angular rate ν/τ (rad/s). The optional output low-pass on Ψ (published:
//! 20 ms) is integrated as part of the same RK4 state.
//!
//! Not modelled (deliberately, this is the ODE): Nengo's 5 ms synapses on the drive and coupling
//! paths and its one step of delay per filtered hop. They change transients only; the locked
//! state of this ODE has no delay dependence because both ends of each coupling term are delayed
//! alike (see the crate README for the measured comparison).

use crate::inputs::{check_drives, CpgInputs, Drives, Perturbation};
use crate::model::{Cpg, CpgError, CpgOutput};
use crate::params::{CpgParams, Dynamics, OutputMode};
use std::f64::consts::TAU;

/// Floor on r_i in the paper's coupling term 1/r_i (state units).
const PAPER_R_FLOOR: f64 = 1e-5;

/// One directed coupling edge, precomputed for the inner loop.
#[derive(Debug, Clone, Copy)]
struct Edge {
    sender: usize,
    cos_phi: f64,
    sin_phi: f64,
    weight: f64,
}

/// The Hopf double-chain ODE integrated with RK4 (see the module doc).
#[derive(Debug, Clone)]
pub struct MathsCpg {
    params: CpgParams,
    inputs: CpgInputs,
    dt_s: f64,
    steps: u64,
    /// Edges grouped by receiver: edges[offsets[i]..offsets[i + 1]] feed oscillator i.
    edges: Vec<Edge>,
    offsets: Vec<usize>,
    /// RK4 state: [x_0, y_0, x_1, y_1, …, ψ_0, …] (ψ only with an output filter).
    state: Vec<f64>,
    k: [Vec<f64>; 4],
    tmp: Vec<f64>,
    pert: Vec<[f64; 4]>,
    values: Vec<[f64; 2]>,
    output: CpgOutput,
}

impl MathsCpg {
    /// Build the model: validates parameters, inputs and dt (s), sets the initial state.
    pub fn new(params: CpgParams, inputs: CpgInputs, dt_s: f64) -> Result<Self, CpgError> {
        params.validate()?;
        inputs.validate(&params)?;
        if !dt_s.is_finite() || dt_s <= 0.0 || dt_s > 0.1 {
            return Err(CpgError::InvalidDt { dt_s });
        }
        let n = params.n_oscillators();
        let mut all = params.coupling_edges();
        all.sort_by_key(|e| (e.receiver, e.sender));
        let mut offsets = vec![0usize; n + 1];
        for e in &all {
            offsets[e.receiver + 1] += 1;
        }
        for i in 0..n {
            offsets[i + 1] += offsets[i];
        }
        let edges = all
            .iter()
            .map(|e| Edge {
                sender: e.sender,
                cos_phi: e.phase_rad.cos(),
                sin_phi: e.phase_rad.sin(),
                weight: e.weight,
            })
            .collect();
        let n_filter = if params.output_filter_tau_s.is_some() {
            params.n_joints()
        } else {
            0
        };
        let len = 2 * n + n_filter;
        let init = inputs.initial.resolve(n)?;
        let mut state = vec![0.0; len];
        for (i, s) in init.iter().enumerate() {
            state[2 * i] = s[0];
            state[2 * i + 1] = s[1];
        }
        let mut m = MathsCpg {
            output: CpgOutput::zeros(n, params.n_joints()),
            params,
            inputs,
            dt_s,
            steps: 0,
            edges,
            offsets,
            state,
            k: std::array::from_fn(|_| vec![0.0; len]),
            tmp: vec![0.0; len],
            pert: vec![[0.0; 4]; n],
            values: vec![[0.0; 2]; n],
        };
        let d0 = m.inputs.drives.at(0.0);
        check_drives(d0, 0.0)?;
        // The filter starts from the unfiltered Ψ of the initial state (zero for a zero start).
        if n_filter > 0 {
            let st = m.state.clone();
            m.load_values(0.0, &st);
            for k in 0..n_filter {
                m.state[2 * n + k] = m.psi_raw_joint(k);
            }
        }
        m.refresh_output(d0);
        Ok(m)
    }

    /// The inputs the model was built with.
    pub fn inputs(&self) -> &CpgInputs {
        &self.inputs
    }

    /// Add a perturbation during a run (validated like those given at construction).
    pub fn add_perturbation(&mut self, p: Perturbation) -> Result<(), CpgError> {
        let mut next = self.inputs.clone();
        next.perturbations.push(p);
        next.validate(&self.params)?;
        self.inputs = next;
        Ok(())
    }

    /// Motoneuron output x̂ of one oscillator from its represented (x, y).
    fn x_hat_of(&self, x: f64, y: f64) -> f64 {
        match self.params.output_mode {
            OutputMode::PaperMotoneuron => x.hypot(y) + x,
            OutputMode::PublishedCartesian => x,
        }
    }

    /// Raw (unfiltered) Ψ of joint k from the loaded values (rad).
    fn psi_raw_joint(&self, k: usize) -> f64 {
        let [xl, yl] = self.values[2 * k];
        let [xr, yr] = self.values[2 * k + 1];
        let (l, r) = (self.x_hat_of(xl, yl), self.x_hat_of(xr, yr));
        match self.params.output_mode {
            OutputMode::PaperMotoneuron => self.params.alpha * (r - l),
            OutputMode::PublishedCartesian => self.params.alpha * (l - r),
        }
    }

    /// Fill perturbations at t and the represented values v from state s.
    fn load_values(&mut self, t_s: f64, s: &[f64]) {
        let n = self.params.n_oscillators();
        self.inputs
            .perturbation_at(&self.params, t_s, &mut self.pert);
        for i in 0..n {
            let (x, y) = (s[2 * i], s[2 * i + 1]);
            self.values[i] = match self.params.dynamics {
                Dynamics::Paper => [x, y],
                Dynamics::Published => [x + self.pert[i][0], y + self.pert[i][1]],
            };
        }
    }

    /// Coupling sum Σ_j (w_ij / max(r_i, floor))[(x_i y_j − x_j y_i) cos Φ − (x_i x_j + y_i y_j) sin Φ].
    fn coupling(&self, i: usize, floor: f64) -> f64 {
        let [xi, yi] = self.values[i];
        let ri = xi.hypot(yi).max(floor);
        let mut acc = 0.0;
        for e in &self.edges[self.offsets[i]..self.offsets[i + 1]] {
            let [xj, yj] = self.values[e.sender];
            acc += e.weight * ((xi * yj - xj * yi) * e.cos_phi - (xi * xj + yi * yj) * e.sin_phi);
        }
        acc / ri
    }

    /// [ω̄-like, R] per oscillator (state[2], state[3] in the preset's units) from current values.
    fn frequency_and_amplitude(&self, i: usize, drives: Drives) -> (f64, f64) {
        // even indices are the left side
        let d = match i % 2 {
            0 => drives.left,
            _ => drives.right,
        };
        let p = &self.params;
        let pert = self.pert[i];
        match p.dynamics {
            Dynamics::Paper => (
                TAU * p.drive.nu_hz(d) + pert[2] + self.coupling(i, PAPER_R_FLOOR),
                p.drive.amplitude(d) + pert[3],
            ),
            Dynamics::Published => (
                p.drive.nu_hz(d) / p.published.omega_gain
                    + pert[2]
                    + self.coupling(i, p.published.r_floor),
                p.drive.amplitude(d) + pert[3],
            ),
        }
    }

    /// Time derivative of the RK4 state s at time t (s) with drives held.
    fn derivative(&mut self, t_s: f64, s: &[f64], drives: Drives, ds: &mut [f64]) {
        let n = self.params.n_oscillators();
        self.load_values(t_s, s);
        let a = self.params.convergence;
        let pc = self.params.published;
        for i in 0..n {
            let (w_bar, r_target) = self.frequency_and_amplitude(i, drives);
            let [vx, vy] = self.values[i];
            match self.params.dynamics {
                Dynamics::Paper => {
                    let g = a * (r_target * r_target - (vx * vx + vy * vy));
                    ds[2 * i] = g * vx - w_bar * vy + self.pert[i][0];
                    ds[2 * i + 1] = g * vy + w_bar * vx + self.pert[i][1];
                }
                Dynamics::Published => {
                    let fx_in = if vx == 0.0 { pc.zero_x_substitute } else { vx };
                    let mu = pc.mu_gain * r_target;
                    let w = pc.omega_gain * w_bar;
                    let g = a * (mu - (fx_in * fx_in + vy * vy));
                    let fx = g * fx_in - w * vy;
                    let fy = g * vy + w * fx_in;
                    ds[2 * i] = (fx - s[2 * i]) / pc.tau_s;
                    ds[2 * i + 1] = (fy - s[2 * i + 1]) / pc.tau_s;
                }
            }
        }
        if let Some(tau_f) = self.params.output_filter_tau_s {
            for k in 0..self.params.n_joints() {
                let j = 2 * n + k;
                ds[j] = (self.psi_raw_joint(k) - s[j]) / tau_f;
            }
        }
    }

    /// Recompute the output at the current time from the state (no allocation).
    fn refresh_output(&mut self, drives: Drives) {
        let n = self.params.n_oscillators();
        let t = self.time_s();
        let st = std::mem::take(&mut self.state);
        self.load_values(t, &st);
        self.state = st;
        for i in 0..n {
            let (w_bar, r) = self.frequency_and_amplitude(i, drives);
            let [x, y] = self.values[i];
            self.output.state[i] = [x, y, w_bar, r];
            self.output.x_hat[i] = self.x_hat_of(x, y);
        }
        let filtered = self.params.output_filter_tau_s.is_some();
        for k in 0..self.params.n_joints() {
            self.output.psi_rad[k] = if filtered {
                self.state[2 * n + k]
            } else {
                self.psi_raw_joint(k)
            };
        }
        self.output.time_s = t;
    }
}

impl Cpg for MathsCpg {
    fn step(&mut self, drives: Drives) -> Result<&CpgOutput, CpgError> {
        let t = self.time_s();
        check_drives(drives, t)?;
        let h = self.dt_s;
        let len = self.state.len();
        let mut k = std::mem::take(&mut self.k);
        let mut tmp = std::mem::take(&mut self.tmp);
        let s0 = std::mem::take(&mut self.state);
        self.derivative(t, &s0, drives, &mut k[0]);
        for j in 0..len {
            tmp[j] = s0[j] + 0.5 * h * k[0][j];
        }
        self.derivative(t + 0.5 * h, &tmp, drives, &mut k[1]);
        for j in 0..len {
            tmp[j] = s0[j] + 0.5 * h * k[1][j];
        }
        self.derivative(t + 0.5 * h, &tmp, drives, &mut k[2]);
        for j in 0..len {
            tmp[j] = s0[j] + h * k[2][j];
        }
        self.derivative(t + h, &tmp, drives, &mut k[3]);
        let mut s1 = s0;
        for j in 0..len {
            s1[j] += h / 6.0 * (k[0][j] + 2.0 * k[1][j] + 2.0 * k[2][j] + k[3][j]);
        }
        self.k = k;
        self.tmp = tmp;
        self.steps += 1;
        let n = self.params.n_oscillators();
        if let Some(j) = s1.iter().position(|v| !v.is_finite()) {
            let (oscillator, component) = if j < 2 * n {
                (j / 2, if j % 2 == 0 { "x" } else { "y" })
            } else {
                (j - 2 * n, "psi_filter")
            };
            self.state = s1;
            return Err(CpgError::NonFinite {
                step: self.steps,
                time_s: self.time_s(),
                oscillator,
                component,
            });
        }
        self.state = s1;
        self.refresh_output(drives);
        Ok(&self.output)
    }

    fn output(&self) -> &CpgOutput {
        &self.output
    }

    fn time_s(&self) -> f64 {
        self.steps as f64 * self.dt_s
    }

    fn dt_s(&self) -> f64 {
        self.dt_s
    }

    fn steps_taken(&self) -> u64 {
        self.steps
    }

    fn params(&self) -> &CpgParams {
        &self.params
    }
}
