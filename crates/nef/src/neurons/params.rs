//! The neuron models' parameters as plain data: Nengo's `LIF`, `LIFRate`, `RectifiedLinear`,
//! `SpikingRectifiedLinear`, `Sigmoid`, `Tanh` and `RegularSpiking` (each model *is* its
//! parameters; their behaviour is in `lif/`, `lif_rate.rs`, `relu.rs`, `saturating.rs` and
//! `regular.rs`) and [`NeuronParams`], the enumeration backends and exporters dispatch on.

/// A neuron model's parameters as data, so that backends and exporters dispatch on the model
/// without parsing its display name. Models defined outside `nef` report [`NeuronParams::Custom`]
/// unless they are one of these with the same parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum NeuronParams {
    /// Nengo's spiking `LIF` (also reported by LIF variants that keep its four parameters and
    /// differ only in how a chip discretises them, e.g. the Loihi model's `LoihiLif`).
    Lif(Lif),
    /// Nengo's `LIFRate`.
    LifRate(LifRate),
    /// Nengo's `RectifiedLinear` (a rate model).
    RectifiedLinear(RectifiedLinear),
    /// Nengo's `SpikingRectifiedLinear`.
    SpikingRectifiedLinear(SpikingRectifiedLinear),
    /// Nengo's `Sigmoid` (a rate model).
    Sigmoid(Sigmoid),
    /// Nengo's `Tanh` (a rate model).
    Tanh(Tanh),
    /// Nengo's `RegularSpiking`: a rate model turned into a spiking one.
    RegularSpiking(RegularSpiking),
    /// A model `nef` does not know.
    Custom,
}

/// Spiking leaky integrate-and-fire neuron, exactly Nengo 4.1's `LIF` (docs/semantics.md §1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lif {
    /// Membrane time constant τ_rc in seconds.
    pub tau_rc: f64,
    /// Absolute refractory period τ_ref in seconds.
    pub tau_ref: f64,
    /// Lower bound on the membrane voltage.
    pub min_voltage: f64,
    /// Spike amplitude (a spike has height amplitude/dt).
    pub amplitude: f64,
}

impl Default for Lif {
    fn default() -> Self {
        Lif {
            tau_rc: 0.02,
            tau_ref: 0.002,
            min_voltage: 0.0,
            amplitude: 1.0,
        }
    }
}

/// Non-spiking LIF rate neuron (Nengo's `LIFRate`): output = rate(J) in Hz.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LifRate {
    /// Membrane time constant τ_rc in seconds.
    pub tau_rc: f64,
    /// Refractory period τ_ref in seconds.
    pub tau_ref: f64,
    /// Output scale.
    pub amplitude: f64,
}

impl Default for LifRate {
    fn default() -> Self {
        LifRate {
            tau_rc: 0.02,
            tau_ref: 0.002,
            amplitude: 1.0,
        }
    }
}

/// Nengo's `RectifiedLinear`: a rate neuron, rate = amplitude · max(J, 0) Hz.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RectifiedLinear {
    /// Output scale (a rate is multiplied by it).
    pub amplitude: f64,
}

impl Default for RectifiedLinear {
    fn default() -> Self {
        RectifiedLinear { amplitude: 1.0 }
    }
}

/// Nengo's `SpikingRectifiedLinear`: integrates max(J, 0) into its voltage each step and emits
/// ⌊voltage⌋ spikes of height amplitude/dt, keeping the remainder (no leak, no refractory time);
/// its rate curve is [`RectifiedLinear`]'s.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpikingRectifiedLinear {
    /// Spike amplitude (a spike has height amplitude/dt).
    pub amplitude: f64,
}

impl Default for SpikingRectifiedLinear {
    fn default() -> Self {
        SpikingRectifiedLinear { amplitude: 1.0 }
    }
}

/// Nengo's `Sigmoid`: a rate neuron, rate = (1/τ_ref) / (1 + e^(−J)) Hz, always positive; its
/// intercept is the input where the rate is half its maximum 1/τ_ref.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sigmoid {
    /// Refractory period τ_ref in seconds: the rate tends to 1/τ_ref for large J.
    pub tau_ref: f64,
}

impl Default for Sigmoid {
    fn default() -> Self {
        Sigmoid { tau_ref: 0.0025 }
    }
}

/// Nengo's `Tanh`: a rate neuron, rate = (1/τ_ref) · tanh(J) Hz (negative for J < 0).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tanh {
    /// Refractory period τ_ref in seconds: the rate tends to ±1/τ_ref for large |J|.
    pub tau_ref: f64,
}

impl Default for Tanh {
    fn default() -> Self {
        Tanh { tau_ref: 0.0025 }
    }
}

/// The rate model that a [`RegularSpiking`] neuron spikes at: one of `nef`'s rate models (a
/// spiking model cannot be one; [`RateBase::try_from`] a [`NeuronParams`] says which it got).
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum RateBase {
    /// [`LifRate`].
    LifRate(LifRate),
    /// [`RectifiedLinear`].
    RectifiedLinear(RectifiedLinear),
    /// [`Sigmoid`].
    Sigmoid(Sigmoid),
    /// [`Tanh`] (its negative rates give negative spikes).
    Tanh(Tanh),
}

impl From<LifRate> for RateBase {
    fn from(t: LifRate) -> Self {
        RateBase::LifRate(t)
    }
}

impl From<RectifiedLinear> for RateBase {
    fn from(t: RectifiedLinear) -> Self {
        RateBase::RectifiedLinear(t)
    }
}

impl From<Sigmoid> for RateBase {
    fn from(t: Sigmoid) -> Self {
        RateBase::Sigmoid(t)
    }
}

impl From<Tanh> for RateBase {
    fn from(t: Tanh) -> Self {
        RateBase::Tanh(t)
    }
}

/// Nengo's `RegularSpiking(base_type, amplitude)`: each neuron integrates its base model's rate
/// into a voltage (`voltage += rate·dt`) and emits ⌊voltage⌋ spikes of height amplitude/dt,
/// keeping the remainder, so its spikes are evenly spaced at the base rate (several in one step
/// where rate·dt > 1; negative spikes where the rate is negative, as with a [`Tanh`] base). Its
/// rate curve, gain/bias map and max-rate limit are the base model's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RegularSpiking {
    /// The rate model whose rate the neuron spikes at.
    pub base: RateBase,
    /// Spike amplitude (a spike has height amplitude/dt); the base's rate is not scaled by it.
    pub amplitude: f64,
}

impl RegularSpiking {
    /// Regular spiking at the rate of `base`, amplitude 1 (Nengo's default).
    pub fn new(base: impl Into<RateBase>) -> RegularSpiking {
        RegularSpiking {
            base: base.into(),
            amplitude: 1.0,
        }
    }
    /// The same with spike amplitude `amplitude`.
    pub fn with_amplitude(self, amplitude: f64) -> RegularSpiking {
        RegularSpiking { amplitude, ..self }
    }
}
