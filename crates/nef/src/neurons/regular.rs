//! Nengo's `RegularSpiking` (nengo 4.1 `neurons.py`, `RatesToSpikesNeuronType`): a rate model
//! ([`RateBase`]) turned into a spiking one whose spikes are evenly spaced at the model's rate
//! (docs/semantics.md §1).

use super::neuron_type::NeuronType;
use super::params::{NeuronParams, RateBase, RegularSpiking};
use super::state::{NeuronState, StepOutput};

/// The rate models a [`RateBase`] can be, in words (for messages).
const RATE_MODELS: &str = "a rate model: LIFRate, RectifiedLinear, Sigmoid or Tanh";

impl RateBase {
    /// The base model as a [`NeuronType`] (its rate curve, gain/bias map and checks).
    pub fn neuron_type(&self) -> &dyn NeuronType {
        match self {
            RateBase::LifRate(t) => t,
            RateBase::RectifiedLinear(t) => t,
            RateBase::Sigmoid(t) => t,
            RateBase::Tanh(t) => t,
        }
    }
    /// The base model's parameters as data.
    pub fn params(&self) -> NeuronParams {
        self.neuron_type().params()
    }
}

/// The rate models of [`NeuronParams`]; any other is an error naming it (`base = LIF(…) is
/// invalid (allowed: a rate model: …)`).
impl TryFrom<NeuronParams> for RateBase {
    type Error = String;
    fn try_from(p: NeuronParams) -> Result<RateBase, String> {
        let name = match p {
            NeuronParams::LifRate(t) => return Ok(t.into()),
            NeuronParams::RectifiedLinear(t) => return Ok(t.into()),
            NeuronParams::Sigmoid(t) => return Ok(t.into()),
            NeuronParams::Tanh(t) => return Ok(t.into()),
            NeuronParams::Lif(t) => t.name(),
            NeuronParams::SpikingRectifiedLinear(t) => t.name(),
            NeuronParams::RegularSpiking(t) => t.name(),
            NeuronParams::Custom => "a model nef does not know (Custom)".into(),
        };
        Err(format!(
            "base = {name} is invalid (allowed: {RATE_MODELS}; a spiking model is not one)"
        ))
    }
}

/// A base model's parameter error with its field named as the base's (`base.tau_ref`).
fn base_field(field: &'static str) -> &'static str {
    match field {
        "tau_rc" => "base.tau_rc",
        "tau_ref" => "base.tau_ref",
        "amplitude" => "base.amplitude",
        _ => "base",
    }
}

impl NeuronType for RegularSpiking {
    fn name(&self) -> String {
        format!(
            "RegularSpiking({}, amplitude={})",
            self.base.neuron_type().name(),
            self.amplitude
        )
    }
    fn cache_key(&self) -> String {
        format!(
            "RegularSpiking/{:016x}/{}",
            self.amplitude.to_bits(),
            self.base.neuron_type().cache_key()
        )
    }
    fn params(&self) -> NeuronParams {
        NeuronParams::RegularSpiking(*self)
    }
    fn check_parameters(&self) -> Result<(), (&'static str, f64, &'static str)> {
        if !(self.amplitude.is_finite() && self.amplitude > 0.0) {
            return Err(("amplitude", self.amplitude, "finite, > 0"));
        }
        self.base
            .neuron_type()
            .check_parameters()
            .map_err(|(field, value, allowed)| (base_field(field), value, allowed))
    }
    fn is_spiking(&self) -> bool {
        true
    }
    fn amplitude(&self) -> f64 {
        self.amplitude
    }
    /// The base model's rate (Nengo's `RatesToSpikesNeuronType.rates`): the spike train's mean
    /// is `amplitude` times it.
    fn rate(&self, j: f64) -> f64 {
        self.base.neuron_type().rate(j)
    }
    fn rates_in_place(&self, j: &mut [f64]) {
        self.base.neuron_type().rates_in_place(j);
    }
    fn max_rate_limit_hz(&self) -> Option<f64> {
        self.base.neuron_type().max_rate_limit_hz()
    }
    fn gain_bias(&self, max_rate_hz: f64, intercept: f64) -> (f64, f64) {
        self.base.neuron_type().gain_bias(max_rate_hz, intercept)
    }
    fn max_rate_intercept(&self, gain: f64, bias: f64) -> (f64, f64) {
        self.base.neuron_type().max_rate_intercept(gain, bias)
    }
    /// Nengo's two operators in its order: the base model's rates `r`, then per neuron
    /// `voltage += dt·r`, `n = ⌊voltage⌋`, `voltage −= n`; the neuron is listed n times in
    /// `out.spiked` (n > 0) or −n times in `out.spiked_negative` (n < 0, a negative rate).
    fn step(&self, dt: f64, j: &[f64], state: &mut NeuronState, out: &mut StepOutput) {
        let StepOutput {
            spiked,
            spiked_negative,
            rates,
        } = out;
        spiked.clear();
        spiked_negative.clear();
        // the base's rates, in the output's rate buffer (emptied again below: a spiking model)
        rates.clear();
        rates.extend_from_slice(j);
        self.base.neuron_type().rates_in_place(rates);
        let (voltage, _) = state.separate_mut();
        for (i, (v, &r)) in voltage.iter_mut().zip(rates.iter()).enumerate() {
            *v += dt * r;
            let n_spikes = v.floor();
            *v -= n_spikes;
            // several spikes in a step where r·dt > 1, negative ones where r < 0
            if n_spikes > 0.0 {
                for _ in 0..(n_spikes as u64) {
                    spiked.push(i as u32);
                }
            } else if n_spikes < 0.0 {
                for _ in 0..((-n_spikes) as u64) {
                    spiked_negative.push(i as u32);
                }
            }
        }
        rates.clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::neurons::params::{LifRate, RectifiedLinear, Sigmoid, Tanh};

    #[test]
    fn cache_keys_tell_the_models_and_their_bits_apart() {
        let models: Vec<Box<dyn NeuronType>> = vec![
            Box::new(Sigmoid { tau_ref: 0.002 }),
            Box::new(Tanh { tau_ref: 0.002 }),
            Box::new(LifRate::default()),
            Box::new(RegularSpiking::new(Sigmoid { tau_ref: 0.002 })),
            Box::new(RegularSpiking::new(Tanh { tau_ref: 0.002 })),
            Box::new(RegularSpiking::new(Tanh { tau_ref: 0.002 }).with_amplitude(2.0)),
            Box::new(RegularSpiking::new(Tanh {
                tau_ref: f64::from_bits(0.002f64.to_bits() + 1),
            })),
            Box::new(RegularSpiking::new(LifRate::default())),
            Box::new(RegularSpiking::new(RectifiedLinear::default())),
        ];
        let keys: Vec<String> = models.iter().map(|m| m.cache_key()).collect();
        for i in 0..keys.len() {
            for j in 0..i {
                assert_ne!(
                    keys[i],
                    keys[j],
                    "{} vs {}",
                    models[i].name(),
                    models[j].name()
                );
            }
        }
        assert_eq!(
            RegularSpiking::new(Sigmoid::default()).name(),
            "RegularSpiking(Sigmoid(tau_ref=0.0025), amplitude=1)"
        );
    }

    #[test]
    fn several_spikes_a_step_and_the_remainder_kept() {
        // rate 2500 Hz at dt 1 ms: 2.5 per step; from v = 0.25: 2, 3, 2, 3, … spikes
        let m = RegularSpiking::new(RectifiedLinear::default());
        let mut st = m.init_state(vec![0.25]);
        let mut out = StepOutput::default();
        let mut counts = vec![];
        for _ in 0..4 {
            m.step(0.001, &[2500.0], &mut st, &mut out);
            assert!(out.rates.is_empty() && out.spiked_negative.is_empty());
            counts.push(out.spiked.len());
        }
        assert_eq!(counts, [2, 3, 2, 3]);
        assert_eq!(st.voltage_at(0), 0.25);
    }
}
