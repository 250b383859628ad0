//! The LIF rate curve and its gain/bias map (docs/semantics.md §1), and Nengo's `LIFRate`.

use super::neuron_type::bits_key;
use super::neuron_type::NeuronType;
use super::params::{LifRate, NeuronParams};
use super::state::{NeuronState, StepOutput};

/// LIF rate curve: `1 / (τ_ref + τ_rc·log1p(1/(J−1)))` for J > 1, else 0 (docs/semantics.md §1).
#[inline]
pub fn lif_rate(j: f64, tau_rc: f64, tau_ref: f64) -> f64 {
    if j > 1.0 {
        1.0 / (tau_ref + tau_rc * (1.0 / (j - 1.0)).ln_1p())
    } else {
        0.0
    }
}

/// The LIF rate scaled by `amplitude` exactly as Nengo's `LIFRate.step` computes it:
/// `amplitude / (τ_ref + τ_rc·log1p(1/(J−1)))` for J > 1, else 0 (a division by the period, not
/// a product with [`lif_rate`], which can differ by an ulp when amplitude ≠ 1).
#[inline]
pub fn lif_rate_scaled(j: f64, tau_rc: f64, tau_ref: f64, amplitude: f64) -> f64 {
    if j > 1.0 {
        amplitude / (tau_ref + tau_rc * (1.0 / (j - 1.0)).ln_1p())
    } else {
        0.0
    }
}

/// The LIF family's parameter ranges (shared by [`Lif`](crate::Lif), [`LifRate`](crate::LifRate) and other LIF variants):
/// τ_rc finite > 0 s, τ_ref finite >= 0 s, amplitude finite > 0.
pub fn check_lif_parameters(
    tau_rc: f64,
    tau_ref: f64,
    amplitude: f64,
) -> Result<(), (&'static str, f64, &'static str)> {
    if !(tau_rc.is_finite() && tau_rc > 0.0) {
        return Err(("tau_rc", tau_rc, "finite, > 0 s"));
    }
    if !(tau_ref.is_finite() && tau_ref >= 0.0) {
        return Err(("tau_ref", tau_ref, "finite, >= 0 s"));
    }
    if !(amplitude.is_finite() && amplitude > 0.0) {
        return Err(("amplitude", amplitude, "finite, > 0"));
    }
    Ok(())
}

/// Nengo's analytic LIF gain/bias (docs/semantics.md §1): `z = 1/(1 − exp((τ_ref − 1/m)/τ_rc))`,
/// `gain = (1 − z)/(c − 1)`, `bias = 1 − gain·c`.
pub fn lif_gain_bias(max_rate_hz: f64, intercept: f64, tau_rc: f64, tau_ref: f64) -> (f64, f64) {
    let z = 1.0 / (1.0 - ((tau_ref - 1.0 / max_rate_hz) / tau_rc).exp());
    let gain = (1.0 - z) / (intercept - 1.0);
    let bias = 1.0 - gain * intercept;
    (gain, bias)
}

/// Inverse LIF map (docs/semantics.md §1): `c = (1 − bias)/gain`,
/// `m = 1/(τ_ref − τ_rc·log1p(1/(gain(c − 1) − 1)))`.
pub fn lif_max_rate_intercept(gain: f64, bias: f64, tau_rc: f64, tau_ref: f64) -> (f64, f64) {
    let c = (1.0 - bias) / gain;
    let m = 1.0 / (tau_ref - tau_rc * (1.0 / (gain * (c - 1.0) - 1.0)).ln_1p());
    (m, c)
}

impl NeuronType for LifRate {
    fn name(&self) -> String {
        format!(
            "LIFRate(tau_rc={}, tau_ref={}, amplitude={})",
            self.tau_rc, self.tau_ref, self.amplitude
        )
    }
    fn cache_key(&self) -> String {
        bits_key("LIFRate", &[self.tau_rc, self.tau_ref, self.amplitude])
    }
    fn params(&self) -> NeuronParams {
        NeuronParams::LifRate(*self)
    }
    fn check_parameters(&self) -> Result<(), (&'static str, f64, &'static str)> {
        check_lif_parameters(self.tau_rc, self.tau_ref, self.amplitude)
    }
    fn is_spiking(&self) -> bool {
        false
    }
    fn amplitude(&self) -> f64 {
        self.amplitude
    }
    fn rate(&self, j: f64) -> f64 {
        lif_rate_scaled(j, self.tau_rc, self.tau_ref, self.amplitude)
    }
    fn max_rate_limit_hz(&self) -> Option<f64> {
        Some(1.0 / self.tau_ref)
    }
    fn gain_bias(&self, max_rate_hz: f64, intercept: f64) -> (f64, f64) {
        lif_gain_bias(max_rate_hz, intercept, self.tau_rc, self.tau_ref)
    }
    fn max_rate_intercept(&self, gain: f64, bias: f64) -> (f64, f64) {
        lif_max_rate_intercept(gain, bias, self.tau_rc, self.tau_ref)
    }
    fn step(&self, _dt: f64, j: &[f64], _state: &mut NeuronState, out: &mut StepOutput) {
        out.spiked.clear();
        out.rates.clear();
        out.rates.extend(j.iter().map(|&x| self.rate(x)));
    }
}
