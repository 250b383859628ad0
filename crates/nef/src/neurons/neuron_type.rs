//! The neuron-model interface every model implements (Nengo's `NeuronType`), its parameters as
//! data, and the encode step shared by the models.

use super::params::NeuronParams;
use super::state::{NeuronState, StepOutput};
use crate::cpu::CpuFeatures;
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
/// The sum is `bias_i + (((0 + e_i0 u_0) + e_i1 u_1) + …)`, in that order.
pub fn encode(bias: &[f64], enc_t: &[f64], u: &[f64], extra: Option<&[f64]>, out: &mut Vec<f64>) {
    let n = bias.len();
    out.clear();
    out.resize(n, 0.0);
    for (k, &uk) in u.iter().enumerate() {
        for (o, e) in out.iter_mut().zip(&enc_t[k * n..(k + 1) * n]) {
            *o += e * uk;
        }
    }
    for (o, b) in out.iter_mut().zip(bias) {
        *o += b; // IEEE addition commutes: same bits as bias + sum
    }
    if let Some(x) = extra {
        for (o, e) in out.iter_mut().zip(x) {
            *o += e;
        }
    }
}
