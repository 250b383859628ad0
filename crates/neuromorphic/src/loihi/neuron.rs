//! `LoihiLIF` (nengo-loihi 1.1 `neurons.py`, `docs/semantics.md` §8): the LIF model with Loihi's
//! discretised time constants and integer-step firing periods, as a [`nef::NeuronType`] so that
//! `nef::build` solves decoders on the Loihi rate curve (`loihi_rates`).

use nef::neurons::{lif_gain_bias, lif_max_rate_intercept, NeuronState, StepOutput};
use nef::NeuronType;

/// `discretize_tau_rc`: `−dt / log1p(−round(4095·(1 − e^{−dt/τ_rc}))/4095)` in s.
pub fn discretize_tau_rc(tau_rc: f64, dt: f64) -> f64 {
    let d = (4095.0 * -(-dt / tau_rc).exp_m1()).round_ties_even() / 4095.0;
    -dt / (-d).ln_1p()
}

/// `discretize_tau_ref`: `dt·round(τ_ref/dt)` in s.
pub fn discretize_tau_ref(tau_ref: f64, dt: f64) -> f64 {
    dt * (tau_ref / dt).round_ties_even()
}

/// Loihi LIF neuron: Nengo's LIF gain/bias, Loihi's rates `(amp/dt)/ceil(period/dt)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoihiLif {
    /// Nominal membrane time constant τ_rc in s (as given to Nengo).
    pub tau_rc: f64,
    /// Nominal refractory period τ_ref in s.
    pub tau_ref: f64,
    /// Spike amplitude.
    pub amplitude: f64,
    /// Simulator time step in s (the rates alias onto 1/(k·dt)).
    pub dt: f64,
}

impl LoihiLif {
    /// LoihiLIF with the given LIF parameters at time step `dt` (s).
    pub fn new(tau_rc: f64, tau_ref: f64, amplitude: f64, dt: f64) -> Self {
        LoihiLif {
            tau_rc,
            tau_ref,
            amplitude,
            dt,
        }
    }
}

impl NeuronType for LoihiLif {
    fn name(&self) -> String {
        format!(
            "LoihiLIF(tau_rc={}, tau_ref={}, amplitude={}, dt={})",
            self.tau_rc, self.tau_ref, self.amplitude, self.dt
        )
    }
    fn cache_key(&self) -> String {
        nef::neurons::bits_key(
            "LoihiLIF",
            &[self.tau_rc, self.tau_ref, self.amplitude, self.dt],
        )
    }
    /// A LIF with these parameters (`min_voltage` 0): Loihi's discretisation is this model's
    /// own rate curve.
    fn params(&self) -> nef::NeuronParams {
        nef::NeuronParams::Lif(nef::Lif {
            tau_rc: self.tau_rc,
            tau_ref: self.tau_ref,
            min_voltage: 0.0,
            amplitude: self.amplitude,
        })
    }
    fn check_parameters(&self) -> Result<(), (&'static str, f64, &'static str)> {
        nef::neurons::check_lif_parameters(self.tau_rc, self.tau_ref, self.amplitude)?;
        if !(self.dt.is_finite() && self.dt > 0.0) {
            return Err(("dt", self.dt, "finite, > 0 s"));
        }
        Ok(())
    }
    fn is_spiking(&self) -> bool {
        true
    }
    fn amplitude(&self) -> f64 {
        self.amplitude
    }
    fn rate(&self, j: f64) -> f64 {
        let jm = j - 1.0;
        if jm > 0.0 {
            let tr = discretize_tau_ref(self.tau_ref, self.dt);
            let tc = discretize_tau_rc(self.tau_rc, self.dt);
            let period = tr + tc * (1.0 / jm).ln_1p();
            (self.amplitude / self.dt) / (period / self.dt).ceil()
        } else {
            0.0
        }
    }
    fn rates_in_place(&self, j: &mut [f64]) {
        let tr = discretize_tau_ref(self.tau_ref, self.dt);
        let tc = discretize_tau_rc(self.tau_rc, self.dt);
        let h = self.amplitude / self.dt;
        for x in j.iter_mut() {
            let jm = *x - 1.0;
            *x = if jm > 0.0 {
                h / ((tr + tc * (1.0 / jm).ln_1p()) / self.dt).ceil()
            } else {
                0.0
            };
        }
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
    /// Float LoihiLIF step (`LoihiLIF.step`): LIF with τ_rc', no spike-time interpolation,
    /// refractory `τ_ref' + dt` after a spike. (The backend itself runs the integer emulator.)
    fn step(&self, dt: f64, j: &[f64], state: &mut NeuronState, out: &mut StepOutput) {
        out.spiked.clear();
        let tc = discretize_tau_rc(self.tau_rc, dt);
        let tr = discretize_tau_ref(self.tau_ref, dt);
        let k = (-dt / tc).exp_m1();
        let (voltage, refractory_time) = state.separate_mut();
        for (i, ((&ji, v), r)) in j
            .iter()
            .zip(voltage.iter_mut())
            .zip(refractory_time.iter_mut())
            .enumerate()
        {
            *r -= dt;
            let delta = (dt - *r).clamp(0.0, dt);
            let kk = if delta == dt {
                k
            } else {
                (-delta / tc).exp_m1()
            };
            let mut vv = *v - (ji - *v) * kk;
            if vv < 0.0 {
                vv = 0.0;
            }
            if vv > 1.0 {
                vv = 0.0;
                *r = tr + dt;
                out.spiked.push(i as u32);
            }
            *v = vv;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rate_table_of_reference_note() {
        // docs/semantics.md §8 table: J → LoihiLIF rate (Hz)
        let n = LoihiLif::new(0.02, 0.002, 1.0, 0.001);
        for (j, want) in [
            (1.01, 10.53),
            (1.5, 41.67),
            (2.0, 62.50),
            (3.0, 90.91),
            (5.0, 142.86),
            (10.0, 200.0),
            (20.0, 250.0),
        ] {
            assert!((n.rate(j) - want).abs() < 0.01, "J = {j}: {}", n.rate(j));
        }
        assert!((discretize_tau_rc(0.02, 0.001) - 0.0199708).abs() < 1e-7);
        assert_eq!(n.rate(1.0), 0.0);
    }
}
