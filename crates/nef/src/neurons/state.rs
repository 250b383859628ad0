//! The per-neuron state of a population and what one step produces.

use crate::precision::Real;

/// Per-neuron state of a population, struct-of-arrays. Read it through
/// [`NeuronState::voltage_at`] / [`NeuronState::refractory_time_at`], which know the layout; a
/// neuron model of another crate steps it through [`NeuronState::separate_mut`].
///
/// `T` is the precision of the state (`f64`, the default, or `f32` for
/// [`crate::Precision::F32`]).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct NeuronState<T = f64> {
    /// Membrane voltage (dimensionless, threshold 1); in [`StateLayout::PackedLif`] the packed
    /// word of each neuron instead (so it is not public: the layout decides what it means).
    pub(crate) voltage: Vec<T>,
    /// Remaining refractory time in seconds (Nengo lets it run negative; only `dt - r` matters).
    /// Empty in [`StateLayout::PackedLif`].
    pub(crate) refractory_time: Vec<T>,
    /// How the two quantities are stored.
    pub(crate) layout: StateLayout,
}

/// How a [`NeuronState`] stores voltage and refractory time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum StateLayout {
    /// `voltage` and `refractory_time`, one array each, exactly as Nengo keeps them.
    #[default]
    Separate,
    /// [`Lif`](crate::Lif) with `min_voltage` = +0 (Nengo's default), one double per neuron in `voltage`:
    /// `s >= 0` (or −0, or NaN) is the voltage of a neuron whose refractory time r is below dt
    /// (so its next step is a whole one), `s < 0` a neuron with r = −s ≥ dt (its refractory
    /// period may still hold the next step back) and voltage +0. The LIF kernels then read and
    /// write one array instead of two, with the same spikes and voltages, bit for bit, as in
    /// `Separate` (tested). What is lost is only Nengo's r once it is below dt (it no longer has
    /// any effect then: the step is whole either way, at a constant dt):
    /// [`NeuronState::refractory_time_at`] gives 0 there.
    PackedLif,
}

impl<T: Real> NeuronState<T> {
    /// [`StateLayout::Separate`] state with the given voltages, none refractory.
    pub fn separate(voltage: Vec<T>) -> NeuronState<T> {
        let n = voltage.len();
        NeuronState {
            voltage,
            refractory_time: vec![T::ZERO; n],
            layout: StateLayout::Separate,
        }
    }
    /// Number of neurons.
    pub fn len(&self) -> usize {
        self.voltage.len()
    }
    /// True for a population of no neurons.
    pub fn is_empty(&self) -> bool {
        self.voltage.is_empty()
    }
    /// Membrane voltage of neuron `i`.
    pub fn voltage_at(&self, i: usize) -> T {
        let s = self.voltage[i];
        match self.layout {
            StateLayout::Separate => s,
            StateLayout::PackedLif if s < T::ZERO => T::ZERO,
            StateLayout::PackedLif => s,
        }
    }
    /// Remaining refractory time of neuron `i` in seconds: Nengo's value; in
    /// [`StateLayout::PackedLif`] Nengo's value where it is at least dt, 0 where it is below dt.
    pub fn refractory_time_at(&self, i: usize) -> T {
        match self.layout {
            StateLayout::Separate => self.refractory_time[i],
            StateLayout::PackedLif if self.voltage[i] < T::ZERO => -self.voltage[i],
            StateLayout::PackedLif => T::ZERO,
        }
    }
    /// How the state is stored.
    pub fn layout(&self) -> StateLayout {
        self.layout
    }
    /// Every neuron's membrane voltage (whatever the layout).
    pub fn voltages(&self) -> Vec<T> {
        (0..self.len()).map(|i| self.voltage_at(i)).collect()
    }
    /// Voltages and refractory times (s) as two arrays to step in place, exactly as Nengo keeps
    /// them: unpacks a [`StateLayout::PackedLif`] state first (see [`NeuronState::unpack`]).
    pub fn separate_mut(&mut self) -> (&mut [T], &mut [T]) {
        self.unpack();
        (&mut self.voltage, &mut self.refractory_time)
    }
    /// Converts to [`StateLayout::Separate`] (refractory times below dt become 0).
    pub fn unpack(&mut self) {
        if self.layout == StateLayout::PackedLif {
            let n = self.len();
            self.refractory_time = (0..n).map(|i| self.refractory_time_at(i)).collect();
            self.voltage = (0..n).map(|i| self.voltage_at(i)).collect();
            self.layout = StateLayout::Separate;
        }
    }
    /// The same state in precision `U`, same layout (each value rounded to `U`; exact when
    /// widening). A packed word keeps its sign, so the layout stays valid.
    pub fn to_precision<U: Real>(&self) -> NeuronState<U> {
        let conv = |v: &[T]| v.iter().map(|&x| U::from_f64(x.to_f64())).collect();
        NeuronState {
            voltage: conv(&self.voltage),
            refractory_time: conv(&self.refractory_time),
            layout: self.layout,
        }
    }
}

/// What a population produced in one step.
#[derive(Debug, Clone, Default)]
pub struct StepOutput {
    /// Indices of the neurons that spiked, ascending (an index may repeat for multi-spike models).
    /// Each entry stands for one spike of height `amplitude / dt`.
    pub spiked: Vec<u32>,
    /// Indices of the neurons that emitted a negative spike, ascending and repeating like
    /// [`StepOutput::spiked`]; each entry stands for one spike of height `−amplitude / dt`. Only
    /// models whose rate can be negative fill it ([`RegularSpiking`](crate::RegularSpiking) of
    /// [`Tanh`](crate::Tanh)); empty for all others.
    pub spiked_negative: Vec<u32>,
    /// Rates in Hz for non-spiking models (empty for spiking ones).
    pub rates: Vec<f64>,
}
