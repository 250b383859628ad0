//! Nengo's rectified-linear neurons (nengo 4.1 `neurons.py`): [`RectifiedLinear`], a rate, and
//! [`SpikingRectifiedLinear`], an integrator that spikes each time its voltage passes a whole
//! number (docs/semantics.md §1 for the LIF models they sit beside).

use super::neuron_type::{bits_key, NeuronType};
use super::params::{NeuronParams, RectifiedLinear, SpikingRectifiedLinear};
use super::state::{NeuronState, StepOutput};

/// Nengo's rectified-linear gain and bias: rate `max_rate_hz` at x = 1, threshold at
/// x = `intercept` (< 1): `gain = max_rate / (1 − intercept)`, `bias = −intercept·gain`.
pub fn relu_gain_bias(max_rate_hz: f64, intercept: f64) -> (f64, f64) {
    let gain = max_rate_hz / (1.0 - intercept);
    (gain, -intercept * gain)
}

/// Inverse of [`relu_gain_bias`]: `intercept = −bias/gain`, `max_rate = gain·(1 − intercept)`.
pub fn relu_max_rate_intercept(gain: f64, bias: f64) -> (f64, f64) {
    let intercept = -bias / gain;
    (gain * (1.0 - intercept), intercept)
}

fn check_amplitude(amplitude: f64) -> Result<(), (&'static str, f64, &'static str)> {
    if amplitude.is_finite() && amplitude > 0.0 {
        Ok(())
    } else {
        Err(("amplitude", amplitude, "finite, > 0"))
    }
}

impl NeuronType for RectifiedLinear {
    fn name(&self) -> String {
        format!("RectifiedLinear(amplitude={})", self.amplitude)
    }
    fn cache_key(&self) -> String {
        bits_key("RectifiedLinear", &[self.amplitude])
    }
    fn params(&self) -> NeuronParams {
        NeuronParams::RectifiedLinear(*self)
    }
    fn check_parameters(&self) -> Result<(), (&'static str, f64, &'static str)> {
        check_amplitude(self.amplitude)
    }
    fn is_spiking(&self) -> bool {
        false
    }
    fn amplitude(&self) -> f64 {
        self.amplitude
    }
    fn rate(&self, j: f64) -> f64 {
        self.amplitude * j.max(0.0)
    }
    fn gain_bias(&self, max_rate_hz: f64, intercept: f64) -> (f64, f64) {
        relu_gain_bias(max_rate_hz, intercept)
    }
    fn max_rate_intercept(&self, gain: f64, bias: f64) -> (f64, f64) {
        relu_max_rate_intercept(gain, bias)
    }
    fn step(&self, _dt: f64, j: &[f64], _state: &mut NeuronState, out: &mut StepOutput) {
        out.spiked.clear();
        out.rates.clear();
        out.rates.extend(j.iter().map(|&x| self.rate(x)));
    }
}

impl NeuronType for SpikingRectifiedLinear {
    fn name(&self) -> String {
        format!("SpikingRectifiedLinear(amplitude={})", self.amplitude)
    }
    fn cache_key(&self) -> String {
        bits_key("SpikingRectifiedLinear", &[self.amplitude])
    }
    fn params(&self) -> NeuronParams {
        NeuronParams::SpikingRectifiedLinear(*self)
    }
    fn check_parameters(&self) -> Result<(), (&'static str, f64, &'static str)> {
        check_amplitude(self.amplitude)
    }
    fn is_spiking(&self) -> bool {
        true
    }
    fn amplitude(&self) -> f64 {
        self.amplitude
    }
    fn rate(&self, j: f64) -> f64 {
        self.amplitude * j.max(0.0)
    }
    fn gain_bias(&self, max_rate_hz: f64, intercept: f64) -> (f64, f64) {
        relu_gain_bias(max_rate_hz, intercept)
    }
    fn max_rate_intercept(&self, gain: f64, bias: f64) -> (f64, f64) {
        relu_max_rate_intercept(gain, bias)
    }
    /// `voltage += max(J, 0)·dt`, then ⌊voltage⌋ spikes (the neuron's index that many times in
    /// `out.spiked`) and `voltage −= ⌊voltage⌋`: Nengo's operations in its order.
    fn step(&self, dt: f64, j: &[f64], state: &mut NeuronState, out: &mut StepOutput) {
        out.spiked.clear();
        out.rates.clear();
        let (voltage, _) = state.separate_mut();
        for (i, (v, &ji)) in voltage.iter_mut().zip(j).enumerate() {
            *v += ji.max(0.0) * dt;
            let n_spikes = v.floor();
            *v -= n_spikes;
            // a neuron may spike more than once in a step (J·dt > 1)
            for _ in 0..(n_spikes as u64) {
                out.spiked.push(i as u32);
            }
        }
    }
}
