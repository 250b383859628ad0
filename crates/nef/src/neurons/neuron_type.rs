//! The neuron-model interface every model implements (Nengo's `NeuronType`), its parameters as
//! data, and the encode step shared by the models.

use super::params::NeuronParams;
use super::state::{NeuronState, StepOutput};
use crate::cpu::CpuFeatures;
use crate::precision::Real;
use std::fmt::Debug;

/// A neuron model: its rate curve (used for decoder solving), its gain/bias map and its step.
pub trait NeuronType: Send + Sync + Debug {
    /// Display name with parameters, e.g. `LIF(tau_rc=0.02, tau_ref=0.002, …)`, for messages.
    fn name(&self) -> String;
    /// A string that identifies the model and every parameter that changes its rate curve
    /// exactly (bit patterns, not rounded decimals): part of the decoder-cache key. Two models
    /// with the same key must give the same activities.
    fn cache_key(&self) -> String;
    /// The model's parameters as data ([`NeuronParams::Custom`] for a model `nef` does not know).
    fn params(&self) -> NeuronParams {
        NeuronParams::Custom
    }
    /// True when the model emits spikes (decoding is event-driven), false for rate models.
    fn is_spiking(&self) -> bool;
    /// Output scale: a spike has height `amplitude / dt`; a rate is multiplied by it.
    fn amplitude(&self) -> f64 {
        1.0
    }
    /// Steady-state firing rate in Hz for input current `j` (dimensionless).
    fn rate(&self, j: f64) -> f64;
    /// Replaces each current in `j` by its rate in Hz (used to build activity matrices).
    fn rates_in_place(&self, j: &mut [f64]) {
        for x in j.iter_mut() {
            *x = self.rate(*x);
        }
    }
    /// Checks the model's own parameters: `Err((field, value, allowed range))` for the first bad
    /// one. The builder reports it with the ensemble's name.
    fn check_parameters(&self) -> Result<(), (&'static str, f64, &'static str)> {
        Ok(())
    }
    /// Exclusive upper bound on `max_rates` in Hz, if any (LIF: 1/τ_ref).
    fn max_rate_limit_hz(&self) -> Option<f64> {
        None
    }
    /// Gain and bias giving rate `max_rate_hz` at x = 1 and threshold at x = `intercept`.
    fn gain_bias(&self, max_rate_hz: f64, intercept: f64) -> (f64, f64);
    /// Inverse of [`NeuronType::gain_bias`]: (max rate in Hz, intercept).
    fn max_rate_intercept(&self, gain: f64, bias: f64) -> (f64, f64);
    /// Initial state for `n` neurons given initial voltages.
    fn init_state(&self, voltage: Vec<f64>) -> NeuronState {
        NeuronState::separate(voltage)
    }
    /// Advances the population by `dt` seconds with constant input currents `j`.
    fn step(&self, dt: f64, j: &[f64], state: &mut NeuronState, out: &mut StepOutput);
    /// Encodes and steps in one pass: `J_i = bias_i + Σ_k enc_t[k·n + i]·u[k] + extra_i`, with the
    /// scaled encoders stored dimension-major (`d × n`, see [`transpose_encoders`]) so the loop over
    /// neurons is contiguous, on the kernel that `cpu` (the model's [`crate::Model::cpu`])
    /// selects. The default builds J with [`encode`] and calls [`NeuronType::step`].
    #[allow(clippy::too_many_arguments)]
    fn step_encoded(
        &self,
        cpu: CpuFeatures,
        dt: f64,
        bias: &[f64],
        enc_t: &[f64],
        u: &[f64],
        extra: Option<&[f64]>,
        current: &mut Vec<f64>,
        state: &mut NeuronState,
        out: &mut StepOutput,
    ) {
        let _ = cpu;
        encode(bias, enc_t, u, extra, current);
        self.step(dt, current, state, out);
    }
    /// [`NeuronType::step`] in [`crate::Precision::F32`]: `f32` currents and state. The default
    /// widens both to `f64` (exact), runs [`NeuronType::step`] and rounds the state back once:
    /// the state is stored in `f32`, the model's arithmetic stays `f64` (LIF overrides it with
    /// its `f32` kernels).
    fn step_f32(&self, dt: f64, j: &[f32], state: &mut NeuronState<f32>, out: &mut StepOutput) {
        let j64: Vec<f64> = j.iter().map(|&x| x as f64).collect();
        let mut s64 = state.to_precision::<f64>();
        self.step(dt, &j64, &mut s64, out);
        *state = s64.to_precision::<f32>();
    }
    /// [`NeuronType::step_encoded`] in [`crate::Precision::F32`]: `J` formed in `f32` by
    /// [`encode`], then [`NeuronType::step_f32`] (LIF fuses the two in its `f32` kernels).
    #[allow(clippy::too_many_arguments)]
    fn step_encoded_f32(
        &self,
        cpu: CpuFeatures,
        dt: f64,
        bias: &[f32],
        enc_t: &[f32],
        u: &[f32],
        extra: Option<&[f32]>,
        current: &mut Vec<f32>,
        state: &mut NeuronState<f32>,
        out: &mut StepOutput,
    ) {
        let _ = cpu;
        encode(bias, enc_t, u, extra, current);
        self.step_f32(dt, current, state, out);
    }
}

/// A cache key of a model: its kind and the exact bit pattern of each parameter, e.g.
/// `LIF/3f947ae147ae147b/…` (for [`NeuronType::cache_key`]).
pub fn bits_key(kind: &str, params: &[f64]) -> String {
    let mut key = kind.to_string();
    for p in params {
        key.push_str(&format!("/{:016x}", p.to_bits()));
    }
    key
}

/// Row-major `n × d` scaled encoders to the dimension-major `d × n` layout of [`encode`].
pub fn transpose_encoders(enc: &[f64], n: usize, d: usize) -> Vec<f64> {
    let mut t = vec![0.0; n * d];
    for i in 0..n {
        for k in 0..d {
            t[k * n + i] = enc[i * d + k];
        }
    }
    t
}

/// `J = bias + E·u (+ extra)`, with `E` stored dimension-major (`enc_t[k·n + i]`, `d × n`).
/// The sum is `bias_i + (((0 + e_i0 u_0) + e_i1 u_1) + …)`, in that order, in the precision
/// `T` of the arrays (`f64`, or `f32` for [`crate::Precision::F32`]).
pub fn encode<T: Real>(bias: &[T], enc_t: &[T], u: &[T], extra: Option<&[T]>, out: &mut Vec<T>) {
    let n = bias.len();
    out.clear();
    out.resize(n, T::ZERO);
    for (k, &uk) in u.iter().enumerate() {
        for (o, &e) in out.iter_mut().zip(&enc_t[k * n..(k + 1) * n]) {
            *o += e * uk;
        }
    }
    for (o, &b) in out.iter_mut().zip(bias) {
        *o += b; // IEEE addition commutes: same bits as bias + sum
    }
    if let Some(x) = extra {
        for (o, &e) in out.iter_mut().zip(x) {
            *o += e;
        }
    }
}
