//! Nengo's saturating rate neurons (nengo 4.1 `neurons.py`): [`Sigmoid`] and [`Tanh`], whose
//! rates tend to 1/τ_ref (docs/semantics.md §1).

use super::neuron_type::{bits_key, NeuronType};
use super::params::{NeuronParams, Sigmoid, Tanh};
use super::state::{NeuronState, StepOutput};

/// The saturating models' one parameter: τ_ref finite, > 0 s (Nengo's `tau_ref` range).
fn check_tau_ref(tau_ref: f64) -> Result<(), (&'static str, f64, &'static str)> {
    if tau_ref.is_finite() && tau_ref > 0.0 {
        Ok(())
    } else {
        Err(("tau_ref", tau_ref, "finite, > 0 s"))
    }
}

/// Nengo's `Sigmoid` rate: `(1/τ_ref) / (1 + exp(−J))` Hz.
#[inline]
pub fn sigmoid_rate(j: f64, tau_ref: f64) -> f64 {
    (1.0 / tau_ref) / (1.0 + (-j).exp())
}

/// Nengo's `Sigmoid.gain_bias`: the rate is `max_rate_hz` at x = 1 and half of 1/τ_ref at
/// x = `intercept`: `inverse = −ln((1/τ_ref)/max_rate − 1)`, `gain = inverse / (1 − intercept)`,
/// `bias = inverse − gain`. The gain is positive only for `1/(2τ_ref) < max_rate < 1/τ_ref`
/// (and intercept < 1).
pub fn sigmoid_gain_bias(max_rate_hz: f64, intercept: f64, tau_ref: f64) -> (f64, f64) {
    let inv_tau_ref = 1.0 / tau_ref;
    let inverse = -(inv_tau_ref / max_rate_hz - 1.0).ln();
    let gain = inverse / (1.0 - intercept);
    (gain, inverse - gain)
}

/// Inverse of [`sigmoid_gain_bias`] (Nengo's `Sigmoid.max_rates_intercepts`):
/// `inverse = gain + bias`, `intercept = 1 − inverse/gain`,
/// `max_rate = (1/τ_ref) / (1 + exp(−inverse))`.
pub fn sigmoid_max_rate_intercept(gain: f64, bias: f64, tau_ref: f64) -> (f64, f64) {
    let inverse = gain + bias;
    let intercept = 1.0 - inverse / gain;
    ((1.0 / tau_ref) / (1.0 + (-inverse).exp()), intercept)
}

/// Nengo's `Tanh` rate: `(1/τ_ref) · tanh(J)` Hz.
#[inline]
pub fn tanh_rate(j: f64, tau_ref: f64) -> f64 {
    (1.0 / tau_ref) * j.tanh()
}

/// Nengo's `Tanh.gain_bias`: rate `max_rate_hz` at x = 1, zero at x = `intercept`:
/// `inverse = atanh(max_rate·τ_ref)`, `gain = inverse / (1 − intercept)`,
/// `bias = −gain·intercept`.
pub fn tanh_gain_bias(max_rate_hz: f64, intercept: f64, tau_ref: f64) -> (f64, f64) {
    let inverse = (max_rate_hz * tau_ref).atanh();
    let gain = inverse / (1.0 - intercept);
    (gain, -gain * intercept)
}

/// Inverse of [`tanh_gain_bias`] (Nengo's `Tanh.max_rates_intercepts`):
/// `intercept = −bias/gain`, `max_rate = (1/τ_ref) · tanh(gain + bias)`.
pub fn tanh_max_rate_intercept(gain: f64, bias: f64, tau_ref: f64) -> (f64, f64) {
    let intercept = -bias / gain;
    ((1.0 / tau_ref) * (gain + bias).tanh(), intercept)
}

impl NeuronType for Sigmoid {
    fn name(&self) -> String {
        format!("Sigmoid(tau_ref={})", self.tau_ref)
    }
    fn cache_key(&self) -> String {
        bits_key("Sigmoid", &[self.tau_ref])
    }
    fn params(&self) -> NeuronParams {
        NeuronParams::Sigmoid(*self)
    }
    fn check_parameters(&self) -> Result<(), (&'static str, f64, &'static str)> {
        check_tau_ref(self.tau_ref)
    }
    fn is_spiking(&self) -> bool {
        false
    }
    fn rate(&self, j: f64) -> f64 {
        sigmoid_rate(j, self.tau_ref)
    }
    fn max_rate_limit_hz(&self) -> Option<f64> {
        Some(1.0 / self.tau_ref)
    }
    fn gain_bias(&self, max_rate_hz: f64, intercept: f64) -> (f64, f64) {
        sigmoid_gain_bias(max_rate_hz, intercept, self.tau_ref)
    }
    fn max_rate_intercept(&self, gain: f64, bias: f64) -> (f64, f64) {
        sigmoid_max_rate_intercept(gain, bias, self.tau_ref)
    }
    fn step(&self, _dt: f64, j: &[f64], _state: &mut NeuronState, out: &mut StepOutput) {
        out.spiked.clear();
        out.rates.clear();
        out.rates.extend(j.iter().map(|&x| self.rate(x)));
    }
}

impl NeuronType for Tanh {
    fn name(&self) -> String {
        format!("Tanh(tau_ref={})", self.tau_ref)
    }
    fn cache_key(&self) -> String {
        bits_key("Tanh", &[self.tau_ref])
    }
    fn params(&self) -> NeuronParams {
        NeuronParams::Tanh(*self)
    }
    fn check_parameters(&self) -> Result<(), (&'static str, f64, &'static str)> {
        check_tau_ref(self.tau_ref)
    }
    fn is_spiking(&self) -> bool {
        false
    }
    fn rate(&self, j: f64) -> f64 {
        tanh_rate(j, self.tau_ref)
    }
    fn max_rate_limit_hz(&self) -> Option<f64> {
        Some(1.0 / self.tau_ref)
    }
    fn gain_bias(&self, max_rate_hz: f64, intercept: f64) -> (f64, f64) {
        tanh_gain_bias(max_rate_hz, intercept, self.tau_ref)
    }
    fn max_rate_intercept(&self, gain: f64, bias: f64) -> (f64, f64) {
        tanh_max_rate_intercept(gain, bias, self.tau_ref)
    }
    fn step(&self, _dt: f64, j: &[f64], _state: &mut NeuronState, out: &mut StepOutput) {
        out.spiked.clear();
        out.rates.clear();
        out.rates.extend(j.iter().map(|&x| self.rate(x)));
    }
}
