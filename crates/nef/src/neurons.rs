//! Neuron models (reference note A.1): spiking LIF with fractional refractory time and spike-time
//! interpolation, and LIFRate. Other models (e.g. Loihi's, SpiNNaker's) implement [`NeuronType`].

use std::fmt::Debug;

/// Per-neuron state of a population, struct-of-arrays. Read it through
/// [`NeuronState::voltage_at`] / [`NeuronState::refractory_time_at`], which know the layout; a
/// neuron model of another crate steps it through [`NeuronState::separate_mut`].
#[derive(Debug, Clone, PartialEq, Default)]
pub struct NeuronState {
    /// Membrane voltage (dimensionless, threshold 1); in [`StateLayout::PackedLif`] the packed
    /// word of each neuron instead (so it is not public: the layout decides what it means).
    pub(crate) voltage: Vec<f64>,
    /// Remaining refractory time in seconds (Nengo lets it run negative; only `dt - r` matters).
    /// Empty in [`StateLayout::PackedLif`].
    pub(crate) refractory_time: Vec<f64>,
    /// How the two quantities are stored.
    pub(crate) layout: StateLayout,
}

/// How a [`NeuronState`] stores voltage and refractory time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum StateLayout {
    /// `voltage` and `refractory_time`, one array each, exactly as Nengo keeps them.
    #[default]
    Separate,
    /// [`Lif`] with `min_voltage` = +0 (Nengo's default), one double per neuron in `voltage`:
    /// `s >= 0` (or −0, or NaN) is the voltage of a neuron whose refractory time r is below dt
    /// (so its next step is a whole one), `s < 0` a neuron with r = −s ≥ dt (its refractory
    /// period may still hold the next step back) and voltage +0. The LIF kernels then read and
    /// write one array instead of two, with the same spikes and voltages, bit for bit, as in
    /// `Separate` (tested). What is lost is only Nengo's r once it is below dt (it no longer has
    /// any effect then: the step is whole either way, at a constant dt):
    /// [`NeuronState::refractory_time_at`] gives 0 there.
    PackedLif,
}

impl NeuronState {
    /// [`StateLayout::Separate`] state with the given voltages, none refractory.
    pub fn separate(voltage: Vec<f64>) -> NeuronState {
        let n = voltage.len();
        NeuronState {
            voltage,
            refractory_time: vec![0.0; n],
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
    pub fn voltage_at(&self, i: usize) -> f64 {
        let s = self.voltage[i];
        match self.layout {
            StateLayout::Separate => s,
            StateLayout::PackedLif if s < 0.0 => 0.0,
            StateLayout::PackedLif => s,
        }
    }
    /// Remaining refractory time of neuron `i` in seconds: Nengo's value; in
    /// [`StateLayout::PackedLif`] Nengo's value where it is at least dt, 0 where it is below dt.
    pub fn refractory_time_at(&self, i: usize) -> f64 {
        match self.layout {
            StateLayout::Separate => self.refractory_time[i],
            StateLayout::PackedLif if self.voltage[i] < 0.0 => -self.voltage[i],
            StateLayout::PackedLif => 0.0,
        }
    }
    /// How the state is stored.
    pub fn layout(&self) -> StateLayout {
        self.layout
    }
    /// Every neuron's membrane voltage (whatever the layout).
    pub fn voltages(&self) -> Vec<f64> {
        (0..self.len()).map(|i| self.voltage_at(i)).collect()
    }
    /// Voltages and refractory times (s) as two arrays to step in place, exactly as Nengo keeps
    /// them: unpacks a [`StateLayout::PackedLif`] state first (see [`NeuronState::unpack`]).
    pub fn separate_mut(&mut self) -> (&mut [f64], &mut [f64]) {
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
}

/// What a population produced in one step.
#[derive(Debug, Clone, Default)]
pub struct StepOutput {
    /// Indices of the neurons that spiked, ascending (an index may repeat for multi-spike models).
    /// Each entry stands for one spike of height `amplitude / dt`.
    pub spiked: Vec<u32>,
    /// Rates in Hz for non-spiking models (empty for spiking ones).
    pub rates: Vec<f64>,
}

thread_local! {
    /// The LIF kernels' block buffers, one set per thread (kept between calls, not zeroed for
    /// every call): whichever ensemble a thread steps next, they are still in its L1/L2.
    static SCRATCH: std::cell::Cell<Option<Box<LifScratch>>> = const { std::cell::Cell::new(None) };
}

/// This thread's kernel buffers, taken out (or new); give them back with [`put_scratch`].
pub(crate) fn take_scratch() -> Box<LifScratch> {
    SCRATCH.with(|c| c.take()).unwrap_or_else(LifScratch::new)
}

/// Returns the buffers taken with [`take_scratch`] for the next call on this thread.
pub(crate) fn put_scratch(sc: Box<LifScratch>) {
    SCRATCH.with(|c| c.set(Some(sc)));
}

/// Buffers of one block of the branch-free LIF kernels (see [`LifStep::run`]; `pidx`, `midx`
/// and `gr` are the hand-written AVX2 kernel's).
#[derive(Debug, Clone)]
#[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
pub(crate) struct LifScratch {
    pub(crate) flags: [u64; BLOCK],
    pub(crate) js: [f64; BLOCK],
    pub(crate) idx: [u32; IDX_LEN],
    pub(crate) pidx: [u32; IDX_LEN],
    pub(crate) midx: [u32; IDX_LEN],
    pub(crate) gv: [f64; BLOCK],
    pub(crate) gj: [f64; BLOCK],
    pub(crate) gr: [f64; BLOCK],
}

impl LifScratch {
    pub(crate) fn new() -> Box<LifScratch> {
        Box::new(LifScratch {
            flags: [0; BLOCK],
            js: [0.0; BLOCK],
            idx: [0; IDX_LEN],
            pidx: [0; IDX_LEN],
            midx: [0; IDX_LEN],
            gv: [0.0; BLOCK],
            gj: [0.0; BLOCK],
            gr: [0.0; BLOCK],
        })
    }
}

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
    /// A model `nef` does not know.
    Custom,
}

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
    /// neurons is contiguous. The default builds J with [`encode`] and calls [`NeuronType::step`].
    #[allow(clippy::too_many_arguments)]
    fn step_encoded(
        &self,
        dt: f64,
        bias: &[f64],
        enc_t: &[f64],
        u: &[f64],
        extra: Option<&[f64]>,
        current: &mut Vec<f64>,
        state: &mut NeuronState,
        out: &mut StepOutput,
    ) {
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

/// LIF rate curve: `1 / (τ_ref + τ_rc·log1p(1/(J−1)))` for J > 1, else 0 (note A.1).
#[inline]
pub fn lif_rate(j: f64, tau_rc: f64, tau_ref: f64) -> f64 {
    if j > 1.0 {
        1.0 / (tau_ref + tau_rc * (1.0 / (j - 1.0)).ln_1p())
    } else {
        0.0
    }
}

/// The LIF family's parameter ranges (shared by [`Lif`], [`LifRate`] and other LIF variants):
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

/// Nengo's analytic LIF gain/bias (note A.1): `z = 1/(1 − exp((τ_ref − 1/m)/τ_rc))`,
/// `gain = (1 − z)/(c − 1)`, `bias = 1 − gain·c`.
pub fn lif_gain_bias(max_rate_hz: f64, intercept: f64, tau_rc: f64, tau_ref: f64) -> (f64, f64) {
    let z = 1.0 / (1.0 - ((tau_ref - 1.0 / max_rate_hz) / tau_rc).exp());
    let gain = (1.0 - z) / (intercept - 1.0);
    let bias = 1.0 - gain * intercept;
    (gain, bias)
}

/// Inverse LIF map (note A.1): `c = (1 − bias)/gain`, `m = 1/(τ_ref − τ_rc·log1p(1/(gain(c − 1) − 1)))`.
pub fn lif_max_rate_intercept(gain: f64, bias: f64, tau_rc: f64, tau_ref: f64) -> (f64, f64) {
    let c = (1.0 - bias) / gain;
    let m = 1.0 / (tau_ref - tau_rc * (1.0 / (gain * (c - 1.0) - 1.0)).ln_1p());
    (m, c)
}

/// Spiking leaky integrate-and-fire neuron, exactly Nengo 4.1's `LIF` (note A.1).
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

/// Constants of one LIF step, computed once per call.
#[derive(Clone, Copy)]
pub(crate) struct LifStep {
    pub(crate) dt: f64,
    /// `1/τ_rc` in 1/s: the step uses `−Δ·(1/τ_rc)` where Nengo divides (≤ 1 ulp apart).
    pub(crate) inv_tau_rc: f64,
    pub(crate) tau_rc: f64,
    pub(crate) tau_ref: f64,
    pub(crate) min_voltage: f64,
    /// `expm1(−dt/τ_rc)`: the factor of a whole, non-refractory step.
    pub(crate) k_full: f64,
    /// The largest `rn` (refractory time after subtracting dt, s) with `dt − rn >= dt` in
    /// doubles: the step is whole exactly when `rn <= whole_rn_max` (used by the AVX2 kernel).
    #[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
    pub(crate) whole_rn_max: f64,
    /// True when `dt/τ_rc ≤ SMALL_ARG_MAX`, so every partial-step argument is in the polynomial's
    /// range and the branch-free kernel applies.
    pub(crate) small: bool,
}

impl Lif {
    /// A packed state needs `min_voltage` = +0 (a clamp at another value would give refractory
    /// neurons a non-zero voltage): for any other, the state is unpacked first (once).
    #[inline]
    fn check_layout(&self, state: &mut NeuronState) {
        if state.layout == StateLayout::PackedLif && self.min_voltage.to_bits() != 0 {
            state.unpack();
        }
    }

    fn consts(&self, dt: f64) -> LifStep {
        let inv_tau_rc = 1.0 / self.tau_rc;
        LifStep {
            dt,
            inv_tau_rc,
            tau_rc: self.tau_rc,
            tau_ref: self.tau_ref,
            min_voltage: self.min_voltage,
            k_full: (-dt / self.tau_rc).exp_m1(),
            whole_rn_max: whole_rn_max(dt),
            small: dt * inv_tau_rc <= crate::fastmath::SMALL_ARG_MAX,
        }
    }
}

/// The largest double `x` with `dt − x >= dt` (rounded to nearest), for finite `dt > 0`.
///
/// With `g = dt − pred(dt)` (exact) the difference rounds back to `dt` for `x < g/2`, the tie
/// `x = g/2` goes to the even neighbour, and anything above rounds down; so the answer is `g/2` or
/// the double just below it. (The test `whole_and_frozen_tests_on_rn_match_the_clamped_step`
/// checks it against a bisection.)
pub(crate) fn whole_rn_max(dt: f64) -> f64 {
    let half_gap = (dt - dt.next_down()) / 2.0;
    if dt - half_gap >= dt {
        half_gap
    } else {
        half_gap.next_down()
    }
}

impl LifStep {
    /// The LIF update of one neuron; returns true if it spiked. The operations of `nengo.LIF.step`
    /// in the same order, with `expm1`/`log1p` from [`crate::fastmath`] (< 1 ulp from the exact
    /// value on the arguments that occur, the C library outside them). The reference for the
    /// branch-free [`LifStep::block`], which gives the same bits.
    #[inline(always)]
    pub(crate) fn step_one(&self, j: f64, v: &mut f64, r: &mut f64) -> bool {
        let dt = self.dt;
        let rr = *r - dt;
        let delta = (dt - rr).clamp(0.0, dt);
        // v -= (J - v) * expm1(-Δ/τ_rc); the full-step factor is precomputed
        let em1 = if delta == dt {
            self.k_full
        } else if delta == 0.0 {
            -0.0 // = expm1(-0/τ_rc): fully refractory, the voltage stays
        } else {
            crate::fastmath::expm1(-delta * self.inv_tau_rc)
        };
        let mut vv = *v - (j - *v) * em1;
        *r = rr;
        if vv > 1.0 {
            let t_spike = dt + self.tau_rc * crate::fastmath::log1p(-(vv - 1.0) / (j - 1.0));
            *r = self.tau_ref + t_spike;
            vv = 0.0;
            *v = vv;
            return true;
        }
        if vv < self.min_voltage {
            vv = self.min_voltage;
        }
        *v = vv;
        false
    }

    /// [`LifStep::step_one`] on one packed word `s` ([`StateLayout::PackedLif`]; requires
    /// `min_voltage` = +0): unpacked, stepped, packed again.
    #[inline(always)]
    pub(crate) fn step_one_packed(&self, j: f64, s: &mut f64) -> bool {
        debug_assert!(self.min_voltage.to_bits() == 0);
        let dt = self.dt;
        // r = 0 stands for any r < dt: the step is whole either way
        let (mut v, mut r) = if *s < 0.0 { (0.0, -*s) } else { (*s, 0.0) };
        let spike = self.step_one(j, &mut v, &mut r);
        *s = if r >= dt { -r } else { v };
        spike
    }

    /// One block of at most [`BLOCK`] neurons, branch-free so the compiler vectorises it: every
    /// neuron takes every path (whole step, frozen, partial step with the `expm1` polynomial)
    /// and selects its own. Requires `self.small`. A spiking neuron is flagged (all bits set)
    /// and left with its pre-reset voltage, its current in `js`, for [`LifStep::finish_spikes`];
    /// its refractory time is overwritten there.
    #[inline(always)]
    fn block<const PACKED: bool>(
        &self,
        j_at: impl Fn(usize) -> f64,
        vs: &mut [f64],
        rs: &mut [f64],
        js: &mut [f64; BLOCK],
        flags: &mut [u64; BLOCK],
    ) {
        use crate::fastmath::expm1_small;
        let m = vs.len().min(BLOCK);
        let vs = &mut vs[..m];
        let rs = refractory_part::<PACKED>(rs, 0..m);
        let dt = self.dt;
        for i in 0..m {
            let j = j_at(i);
            let s = vs[i];
            // packed (see StateLayout): s < 0 is r = −s with v = +0, and −(s + dt) = r − dt
            // exactly; s >= 0 a voltage with r < dt, for which any rn <= 0 gives the whole step
            let (v, rn) = if !PACKED {
                (s, rs[i] - dt)
            } else if s < 0.0 {
                (0.0, -(s + dt))
            } else {
                (s, -dt)
            };
            let d = dt - rn; // step_one's Δ = clamp(d, 0, dt)
            let whole = d >= dt;
            let frozen = d <= 0.0;
            let partial = expm1_small(-d * self.inv_tau_rc);
            let em1 = if whole {
                self.k_full
            } else if frozen {
                -0.0
            } else {
                partial
            };
            let vv = v - (j - v) * em1;
            let spike = vv > 1.0;
            // all ones when spiking: the compare mask itself, stored without packing
            flags[i] = (spike as u64).wrapping_neg();
            js[i] = j;
            vs[i] = if PACKED && frozen {
                -rn
            } else if !spike && vv < self.min_voltage {
                self.min_voltage
            } else {
                vv
            };
            if !PACKED {
                rs[i] = rn;
            }
        }
    }

    /// The spike half of [`LifStep::step_one`] (spike time, refractory time, reset) for the
    /// neurons `idx` of a block, left by [`LifStep::block`] with their pre-reset voltages and
    /// currents. Vectorised: their voltages and currents are gathered into `gv`/`gj`, the spike
    /// times computed side by side (the polynomial `log1p` for all, the standard library's
    /// redone for the rare argument outside its range), then scattered back. The same operations
    /// per neuron, so the same bits.
    #[inline(always)]
    pub(crate) fn finish_spikes<const PACKED: bool>(
        &self,
        idx: &[u32],
        js: &[f64; BLOCK],
        vb: &mut [f64],
        rb: &mut [f64],
        gv: &mut [f64; BLOCK],
        gj: &mut [f64; BLOCK],
    ) {
        use crate::fastmath::{log1p_small, SMALL_ARG_MAX};
        let count = idx.len().min(BLOCK);
        for (k, &i) in idx.iter().take(count).enumerate() {
            gv[k] = vb[i as usize];
            gj[k] = js[i as usize];
        }
        // gv[k] ← refractory time after the spike; gj[k] ← log1p's argument
        let mut outside = false;
        for k in 0..count {
            let y = -(gv[k] - 1.0) / (gj[k] - 1.0);
            let inside = (-SMALL_ARG_MAX..=0.0).contains(&y);
            outside |= !inside;
            gj[k] = y;
            gv[k] = self.tau_ref + (self.dt + self.tau_rc * log1p_small(y));
        }
        if outside {
            for k in 0..count {
                let y = gj[k];
                if !(-SMALL_ARG_MAX..=0.0).contains(&y) {
                    gv[k] = self.tau_ref + (self.dt + self.tau_rc * y.ln_1p());
                }
            }
        }
        if PACKED {
            // r >= dt (it may hold the next step back): stored as −r; below dt the next step is
            // whole and only the reset voltage +0 matters
            for (k, &i) in idx.iter().take(count).enumerate() {
                let r = gv[k];
                vb[i as usize] = if r >= self.dt { -r } else { 0.0 };
            }
        } else {
            for (k, &i) in idx.iter().take(count).enumerate() {
                rb[i as usize] = gv[k];
                vb[i as usize] = 0.0;
            }
        }
    }

    /// Steps `n` neurons whose input current is `j_at(i)`: [`LifStep::block`] per block, a
    /// branch-free compaction of its spikes, then [`LifStep::finish_spikes`] on them (only ~1
    /// neuron in 8 spikes per step, so the division and `log1p` are not paid by all).
    /// Without `self.small`, `step_one` on every neuron.
    #[inline(always)]
    fn run<C: Compact>(
        &self,
        n: usize,
        j_at: impl Fn(usize) -> f64,
        state: &mut NeuronState,
        out: &mut StepOutput,
    ) {
        if state.layout == StateLayout::PackedLif {
            self.run_in::<C, true>(n, j_at, state, out)
        } else {
            self.run_in::<C, false>(n, j_at, state, out)
        }
    }

    /// [`LifStep::run`] for one layout (`PACKED`: [`StateLayout::PackedLif`], which requires
    /// `min_voltage` = +0).
    #[inline(always)]
    fn run_in<C: Compact, const PACKED: bool>(
        &self,
        n: usize,
        j_at: impl Fn(usize) -> f64,
        state: &mut NeuronState,
        out: &mut StepOutput,
    ) {
        debug_assert!(!PACKED || self.min_voltage.to_bits() == 0);
        out.spiked.clear();
        let vs = &mut state.voltage[..n];
        let rs = refractory_part::<PACKED>(&mut state.refractory_time, 0..n);
        if !self.small {
            for i in 0..n {
                let spiked = if PACKED {
                    self.step_one_packed(j_at(i), &mut vs[i])
                } else {
                    self.step_one(j_at(i), &mut vs[i], &mut rs[i])
                };
                if spiked {
                    out.spiked.push(i as u32);
                }
            }
            return;
        }
        let mut sc = take_scratch();
        let LifScratch {
            flags,
            js,
            idx,
            gv,
            gj,
            ..
        } = &mut *sc;
        for (b, vb) in vs.chunks_mut(BLOCK).enumerate() {
            let start = b * BLOCK;
            let m = vb.len();
            let rb = refractory_part::<PACKED>(rs, start..start + m);
            self.block::<PACKED>(|i| j_at(start + i), vb, rb, js, flags);
            let count = C::compact(&flags[..m], idx);
            self.finish_spikes::<PACKED>(&idx[..count], js, vb, rb, gv, gj);
            out.spiked
                .extend(idx[..count].iter().map(|&i| start as u32 + i));
        }
        put_scratch(sc);
    }
}

/// The refractory times `range` of `rs`, or nothing in the packed layout (which has none).
#[inline(always)]
pub(crate) fn refractory_part<const PACKED: bool>(
    rs: &mut [f64],
    range: std::ops::Range<usize>,
) -> &mut [f64] {
    if PACKED {
        &mut []
    } else {
        &mut rs[range]
    }
}

/// Length of the spike-index buffer of a block: [`BLOCK`] plus room for one full vector store.
pub(crate) const IDX_LEN: usize = BLOCK + 16;

/// Compaction of a block's spike flags (0 or all bits set) into the ascending indices of the set
/// ones; returns their number. Branch-free: spikes are too frequent and irregular for a
/// predicted branch per neuron.
trait Compact {
    fn compact(flags: &[u64], idx: &mut [u32; IDX_LEN]) -> usize;
}

/// Portable compaction: always store, advance by the flag.
struct PortableCompact;

impl Compact for PortableCompact {
    #[inline(always)]
    fn compact(flags: &[u64], idx: &mut [u32; IDX_LEN]) -> usize {
        let mut count = 0;
        for (i, &f) in flags.iter().take(BLOCK).enumerate() {
            idx[count] = i as u32;
            count += (f != 0) as usize;
        }
        count
    }
}

/// x86 compaction (AVX2): four flags → a 4-bit mask (their sign bits) → the lane indices of the
/// set ones from a 16-entry table, stored four at a time. Used by the AVX2 and AVX-512 builds.
#[cfg(target_arch = "x86_64")]
struct X86Compact;

#[cfg(target_arch = "x86_64")]
impl Compact for X86Compact {
    #[inline(always)]
    fn compact(flags: &[u64], idx: &mut [u32; IDX_LEN]) -> usize {
        // SAFETY: only the AVX2 and AVX-512 kernel variants use this type, and they are selected
        // after `avx2_fma()` / `avx512()` confirmed the CPU features (both include AVX2 and
        // POPCNT).
        unsafe { compact_avx2(flags, idx) }
    }
}

/// For each 4-bit mask, the ascending lanes of its set bits (the rest: don't care).
#[cfg(target_arch = "x86_64")]
pub(crate) static LANES4: [[u32; 4]; 16] = {
    let mut t = [[0u32; 4]; 16];
    let mut m = 0;
    while m < 16 {
        let mut k = 0;
        let mut lane = 0;
        while lane < 4 {
            if m & (1 << lane) != 0 {
                t[m][k] = lane as u32;
                k += 1;
            }
            lane += 1;
        }
        m += 1;
    }
    t
};

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,popcnt")]
unsafe fn compact_avx2(flags: &[u64], idx: &mut [u32; IDX_LEN]) -> usize {
    use std::arch::x86_64::*;
    let m = flags.len().min(BLOCK);
    let mut count = 0;
    let mut base = 0;
    while base + 4 <= m {
        // SAFETY: base + 4 <= m <= flags.len(); count <= base <= BLOCK - 4, so the 4-lane store
        // ends inside idx (IDX_LEN >= BLOCK + 4).
        unsafe {
            let f = _mm256_loadu_pd(flags.as_ptr().add(base).cast());
            let mask = _mm256_movemask_pd(f) as usize; // sign bits: set for a spike
            let lanes = _mm_loadu_si128(LANES4[mask].as_ptr().cast());
            let ids = _mm_add_epi32(lanes, _mm_set1_epi32(base as i32));
            _mm_storeu_si128(idx.as_mut_ptr().add(count).cast(), ids);
            count += mask.count_ones() as usize;
        }
        base += 4;
    }
    for (i, &f) in flags.iter().enumerate().take(m).skip(base) {
        idx[count] = i as u32;
        count += (f != 0) as usize;
    }
    count
}

/// Neurons per block of the branch-free LIF kernels (their buffers: [`LifScratch`]).
pub(crate) const BLOCK: usize = 256;

impl NeuronType for Lif {
    fn name(&self) -> String {
        format!(
            "LIF(tau_rc={}, tau_ref={}, min_voltage={}, amplitude={})",
            self.tau_rc, self.tau_ref, self.min_voltage, self.amplitude
        )
    }
    fn cache_key(&self) -> String {
        bits_key(
            "LIF",
            &[self.tau_rc, self.tau_ref, self.min_voltage, self.amplitude],
        )
    }
    fn params(&self) -> NeuronParams {
        NeuronParams::Lif(*self)
    }
    fn check_parameters(&self) -> Result<(), (&'static str, f64, &'static str)> {
        check_lif_parameters(self.tau_rc, self.tau_ref, self.amplitude)?;
        // at or above the threshold the clamp would hold every neuron spiking (and the AVX2
        // kernel relies on min_voltage < 1)
        if !(self.min_voltage.is_finite() && self.min_voltage < 1.0) {
            return Err(("min_voltage", self.min_voltage, "finite, < 1"));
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
        self.amplitude * lif_rate(j, self.tau_rc, self.tau_ref)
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
    /// [`StateLayout::PackedLif`] when `min_voltage` is +0 (Nengo's default) and no initial
    /// voltage is below 0 (the layout's sign bit marks refractory neurons), else `Separate`.
    fn init_state(&self, voltage: Vec<f64>) -> NeuronState {
        if self.min_voltage.to_bits() == 0 && !voltage.iter().any(|&v| v < 0.0) {
            NeuronState {
                voltage,
                refractory_time: Vec::new(),
                layout: StateLayout::PackedLif,
            }
        } else {
            NeuronState::separate(voltage)
        }
    }
    fn step(&self, dt: f64, j: &[f64], state: &mut NeuronState, out: &mut StepOutput) {
        self.check_layout(state);
        #[cfg(target_arch = "x86_64")]
        {
            if avx512() {
                // SAFETY: the CPU supports AVX-512 F/VL/DQ/BW, FMA and POPCNT (checked just above).
                unsafe { self.step_avx512(dt, j, state, out) };
                return;
            }
            if avx2_fma() {
                // SAFETY: the CPU supports AVX2, FMA and POPCNT (checked just above).
                unsafe { self.step_avx2(dt, j, state, out) };
                return;
            }
        }
        self.step_impl::<PortableCompact>(dt, j, state, out);
    }
    fn rates_in_place(&self, j: &mut [f64]) {
        for x in j.iter_mut() {
            *x = self.amplitude * lif_rate(*x, self.tau_rc, self.tau_ref);
        }
    }
    fn step_encoded(
        &self,
        dt: f64,
        bias: &[f64],
        enc_t: &[f64],
        u: &[f64],
        extra: Option<&[f64]>,
        current: &mut Vec<f64>,
        state: &mut NeuronState,
        out: &mut StepOutput,
    ) {
        self.check_layout(state);
        #[cfg(target_arch = "x86_64")]
        {
            if avx512() {
                // SAFETY: the CPU supports AVX-512 F/VL/DQ/BW, FMA and POPCNT (checked just above).
                unsafe { self.step_encoded_avx512(dt, bias, enc_t, u, extra, current, state, out) };
                return;
            }
            if avx2_fma() {
                // SAFETY: the CPU supports AVX2, FMA and POPCNT (checked just above).
                unsafe { self.step_encoded_avx2(dt, bias, enc_t, u, extra, current, state, out) };
                return;
            }
        }
        self.step_encoded_impl::<PortableCompact>(dt, bias, enc_t, u, extra, current, state, out);
    }
}

/// True when the CPU has AVX2, FMA and POPCNT (cached by the standard library after the first
/// call).
#[cfg(target_arch = "x86_64")]
#[inline]
fn avx2_fma() -> bool {
    std::arch::is_x86_feature_detected!("avx2")
        && std::arch::is_x86_feature_detected!("fma")
        && std::arch::is_x86_feature_detected!("popcnt")
}

/// True when the CPU has the AVX-512 subsets the LIF kernel is compiled for (and FMA).
#[cfg(target_arch = "x86_64")]
#[inline]
fn avx512() -> bool {
    std::arch::is_x86_feature_detected!("avx512f")
        && std::arch::is_x86_feature_detected!("avx512vl")
        && std::arch::is_x86_feature_detected!("avx512dq")
        && std::arch::is_x86_feature_detected!("avx512bw")
        && std::arch::is_x86_feature_detected!("fma")
        && std::arch::is_x86_feature_detected!("popcnt")
}

impl Lif {
    /// [`Lif::step_impl`] compiled for AVX-512 (same bits, see [`Lif::step_avx2`]).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx512vl,avx512dq,avx512bw,avx2,fma,popcnt")]
    unsafe fn step_avx512(
        &self,
        dt: f64,
        j: &[f64],
        state: &mut NeuronState,
        out: &mut StepOutput,
    ) {
        self.step_impl::<X86Compact>(dt, j, state, out)
    }

    /// [`Lif::step_encoded_impl`] compiled for AVX-512 (same bits, see [`Lif::step_avx2`]).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx512vl,avx512dq,avx512bw,avx2,fma,popcnt")]
    #[allow(clippy::too_many_arguments)]
    unsafe fn step_encoded_avx512(
        &self,
        dt: f64,
        bias: &[f64],
        enc_t: &[f64],
        u: &[f64],
        extra: Option<&[f64]>,
        current: &mut Vec<f64>,
        state: &mut NeuronState,
        out: &mut StepOutput,
    ) {
        self.step_encoded_impl::<X86Compact>(dt, bias, enc_t, u, extra, current, state, out)
    }

    /// [`Lif::step_impl`] compiled for AVX2 + FMA. Same operations, so the same bits: Rust never
    /// fuses multiply-adds on its own, and the explicit `mul_add`s of [`crate::fastmath`] are
    /// exactly rounded with or without the instruction.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma,popcnt")]
    unsafe fn step_avx2(&self, dt: f64, j: &[f64], state: &mut NeuronState, out: &mut StepOutput) {
        let c = self.consts(dt);
        if c.small {
            // SAFETY: this function's caller guarantees AVX2, FMA and POPCNT
            unsafe { c.run_avx2(j.len(), &crate::lif_avx2::Given(j), state, out) }
        } else {
            c.run::<X86Compact>(j.len(), |i| j[i], state, out)
        }
    }

    /// The plain step with given currents.
    #[inline(always)]
    fn step_impl<C: Compact>(
        &self,
        dt: f64,
        j: &[f64],
        state: &mut NeuronState,
        out: &mut StepOutput,
    ) {
        let n = j.len();
        self.consts(dt).run::<C>(n, |i| j[i], state, out);
    }

    /// [`Lif::step_encoded_impl`] compiled for AVX2 + FMA (same bits, see [`Lif::step_avx2`]).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma,popcnt")]
    #[allow(clippy::too_many_arguments)]
    unsafe fn step_encoded_avx2(
        &self,
        dt: f64,
        bias: &[f64],
        enc_t: &[f64],
        u: &[f64],
        extra: Option<&[f64]>,
        current: &mut Vec<f64>,
        state: &mut NeuronState,
        out: &mut StepOutput,
    ) {
        use crate::lif_avx2::Encoded;
        let c = self.consts(dt);
        let n = bias.len();
        macro_rules! fused_avx2 {
            ($d:literal) => {{
                let src = Encoded::<$d> {
                    bias,
                    cols: std::array::from_fn(|k| &enc_t[k * n..(k + 1) * n]),
                    u: u.try_into().expect("input of size D"),
                };
                // SAFETY: this function's caller guarantees AVX2, FMA and POPCNT
                unsafe { c.run_avx2(n, &src, state, out) }
            }};
        }
        match (c.small, u.len(), extra) {
            (true, 0, None) => fused_avx2!(0),
            (true, 1, None) => fused_avx2!(1),
            (true, 2, None) => fused_avx2!(2),
            (true, 3, None) => fused_avx2!(3),
            (true, 4, None) => fused_avx2!(4),
            _ => {
                self.step_encoded_impl::<X86Compact>(dt, bias, enc_t, u, extra, current, state, out)
            }
        }
    }

    /// Encode + step in one pass for up to 4 dimensions, with J formed exactly as [`encode`]
    /// forms it (`bias + (((0 + e_0 u_0) + e_1 u_1) + …) (+ extra)`), so the result has the same
    /// bits as [`encode`] followed by [`NeuronType::step`].
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn step_encoded_impl<C: Compact>(
        &self,
        dt: f64,
        bias: &[f64],
        enc_t: &[f64],
        u: &[f64],
        extra: Option<&[f64]>,
        current: &mut Vec<f64>,
        state: &mut NeuronState,
        out: &mut StepOutput,
    ) {
        let c = self.consts(dt);
        match (u.len(), extra) {
            (0, None) => fused::<C, 0>(&c, bias, enc_t, u, state, out),
            (1, None) => fused::<C, 1>(&c, bias, enc_t, u, state, out),
            (2, None) => fused::<C, 2>(&c, bias, enc_t, u, state, out),
            (3, None) => fused::<C, 3>(&c, bias, enc_t, u, state, out),
            (4, None) => fused::<C, 4>(&c, bias, enc_t, u, state, out),
            _ => {
                encode(bias, enc_t, u, extra, current);
                let n = current.len();
                c.run::<C>(n, |i| current[i], state, out);
            }
        }
    }
}

/// J of neuron `i`: `bias + (((0 + e_0 u_0) + e_1 u_1) + …)`, the order of [`encode`] (every
/// fused kernel forms J through this, so they give the same bits).
#[inline(always)]
pub(crate) fn encoded_current<const D: usize>(
    bias: &[f64],
    cols: &[&[f64]; D],
    u: &[f64; D],
    i: usize,
) -> f64 {
    let mut acc = 0.0;
    for k in 0..D {
        acc += cols[k][i] * u[k];
    }
    bias[i] + acc
}

/// The fused kernel for D dimensions: J = bias + Σ_k e_k u_k in the order of [`encode`].
#[inline(always)]
fn fused<C: Compact, const D: usize>(
    c: &LifStep,
    bias: &[f64],
    enc_t: &[f64],
    u: &[f64],
    state: &mut NeuronState,
    out: &mut StepOutput,
) {
    let n = bias.len();
    let uu: [f64; D] = u.try_into().expect("input of size D");
    let cols: [&[f64]; D] = std::array::from_fn(|k| &enc_t[k * n..(k + 1) * n]);
    c.run::<C>(n, |i| encoded_current(bias, &cols, &uu, i), state, out);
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
        self.amplitude * lif_rate(j, self.tau_rc, self.tau_ref)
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

#[cfg(test)]
mod tests {
    use super::*;

    /// The verified single-neuron trace of note A.1 (v = 0.22944 after step 1, J = 0 at step 2,
    /// J = 10 from step 3): 0.21825, 0.69531, spike (t_spike 0.666 ms), 0, 0.16567, 0.6453, spike.
    #[test]
    fn lif_trace_matches_reference_note() {
        let lif = Lif::default();
        let dt = 0.001;
        let mut st = lif.init_state(vec![0.22944]);
        let mut out = StepOutput::default();
        let js = [0.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0];
        let expect_v = [0.21825, 0.69531, 0.0, 0.0, 0.16567, 0.6453, 0.0];
        let expect_spike = [false, false, true, false, false, false, true];
        for (k, &j) in js.iter().enumerate() {
            lif.step(dt, &[j], &mut st, &mut out);
            assert!(
                (st.voltage_at(0) - expect_v[k]).abs() < 5e-5,
                "step {k}: v = {}",
                st.voltage_at(0)
            );
            assert_eq!(!out.spiked.is_empty(), expect_spike[k], "step {k}");
            if k == 2 {
                // pre-reset v = 1.1489 -> t_spike = 0.000666 s -> r = tau_ref + t_spike
                assert!(
                    (st.refractory_time_at(0) - 0.002666).abs() < 1e-6,
                    "{}",
                    st.refractory_time_at(0)
                );
            }
        }
        // by hand: step 2 is 0.22944·e^{-0.05} exactly
        let mut st = lif.init_state(vec![0.22944]);
        lif.step(dt, &[0.0], &mut st, &mut out);
        assert!((st.voltage_at(0) - 0.22944 * (-0.05f64).exp()).abs() < 1e-15);
    }

    #[test]
    fn fused_step_is_bit_identical_to_plain_step() {
        // min_voltage −0.3: the separate layout; +0: the packed one
        for (min_voltage, layout) in [(-0.3, StateLayout::Separate), (0.0, StateLayout::PackedLif)]
        {
            let lif = Lif {
                min_voltage,
                ..Lif::default()
            };
            assert_eq!(lif.init_state(vec![0.5]).layout, layout);
            fused_matches_plain(&lif);
        }
    }

    fn fused_matches_plain(lif: &Lif) {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let n = 1001; // a tail after the last full vector
        for d in 0..=4 {
            let bias: Vec<f64> = (0..n).map(|_| rng.random_range(-2.0..3.0)).collect();
            let enc: Vec<f64> = (0..n * d).map(|_| rng.random_range(-8.0..8.0)).collect();
            let v0: Vec<f64> = (0..n).map(|_| rng.random()).collect();
            let (mut a, mut b) = (lif.init_state(v0.clone()), lif.init_state(v0));
            let (mut oa, mut ob) = (StepOutput::default(), StepOutput::default());
            let mut cur = Vec::new();
            let mut total = 0;
            for step in 0..500 {
                let u: Vec<f64> = (0..d)
                    .map(|k| ((step * (k + 1)) as f64 * 0.01).sin())
                    .collect();
                lif.step_encoded(0.001, &bias, &enc, &u, None, &mut cur, &mut a, &mut oa);
                let mut j = Vec::new();
                encode(&bias, &enc, &u, None, &mut j);
                lif.step(0.001, &j, &mut b, &mut ob);
                assert_eq!(oa.spiked, ob.spiked, "d = {d}, step {step}");
                total += oa.spiked.len();
            }
            assert!(total > 1000, "d = {d}: {total} spikes");
            let bits = |x: &[f64]| x.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&a.voltage), bits(&b.voltage), "d = {d}");
            assert_eq!(
                bits(&a.refractory_time),
                bits(&b.refractory_time),
                "d = {d}"
            );
        }
    }

    /// The branch-free kernel (in each compiled variant this CPU can run) against `step_one`
    /// neuron by neuron, bit for bit: partially refractory neurons, spikes, min_voltage clamps,
    /// and voltages starting above threshold (the polynomial's out-of-range fallback).
    #[test]
    fn every_kernel_variant_matches_the_scalar_reference_bit_for_bit() {
        use rand::{Rng, SeedableRng};
        let lif = Lif {
            min_voltage: -0.3,
            ..Lif::default()
        };
        let dt = 0.001;
        let c = lif.consts(dt);
        assert!(c.small);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let n = 777; // not a multiple of the block or vector width
        let v0: Vec<f64> = (0..n)
            .map(|i| {
                if i % 97 == 0 {
                    1.7
                } else {
                    rng.random_range(-0.3..1.0)
                }
            })
            .collect();
        let mut r0: Vec<f64> = (0..n).map(|_| rng.random_range(-0.001..0.003)).collect();
        // refractory times whose first `r − dt` lands on or just beside the edges of the whole
        // (rn = 0) and frozen (rn = dt) tests, and a voltage exactly at min_voltage
        let edges = [dt, 2.0 * dt];
        for (k, &e) in edges.iter().enumerate() {
            for (m, r) in [e.next_down(), e, e.next_up()].into_iter().enumerate() {
                r0[5 + 11 * (3 * k + m)] = r;
            }
        }
        let mut v0 = v0;
        v0[3] = lif.min_voltage;
        let currents: Vec<Vec<f64>> = (0..300)
            .map(|_| (0..n).map(|_| rng.random_range(-3.0..40.0)).collect())
            .collect();
        // reference: step_one on every neuron
        let mut reference = NeuronState {
            voltage: v0.clone(),
            refractory_time: r0.clone(),
            layout: StateLayout::Separate,
        };
        let ref_spikes = reference_steps(&c, &mut reference, &currents);
        for (name, f) in kernel_variants() {
            let mut st = NeuronState {
                voltage: v0.clone(),
                refractory_time: r0.clone(),
                layout: StateLayout::Separate,
            };
            let mut out = StepOutput::default();
            for (k, j) in currents.iter().enumerate() {
                f(&lif, dt, j, &mut st, &mut out);
                assert_eq!(out.spiked, ref_spikes[k], "{name}: spikes at step {k}");
            }
            let bits = |x: &[f64]| x.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
            assert_eq!(
                bits(&st.voltage),
                bits(&reference.voltage),
                "{name}: voltage"
            );
            assert_eq!(
                bits(&st.refractory_time),
                bits(&reference.refractory_time),
                "{name}: refractory time"
            );
        }
        assert!(ref_spikes.iter().map(Vec::len).sum::<usize>() > 10_000);
    }

    /// `step_one` on every neuron of the separate-layout `st`, for each step's currents; the
    /// spikes of each step.
    fn reference_steps(c: &LifStep, st: &mut NeuronState, currents: &[Vec<f64>]) -> Vec<Vec<u32>> {
        currents
            .iter()
            .map(|j| {
                let cells = st.voltage.iter_mut().zip(st.refractory_time.iter_mut());
                (0u32..)
                    .zip(cells.zip(j))
                    .filter_map(|(i, ((v, r), &ji))| c.step_one(ji, v, r).then_some(i))
                    .collect()
            })
            .collect()
    }

    type Variant = fn(&Lif, f64, &[f64], &mut NeuronState, &mut StepOutput);

    /// Every compiled variant of the LIF step this CPU can run.
    fn kernel_variants() -> Vec<(&'static str, Variant)> {
        let mut variants: Vec<(&str, Variant)> = vec![("portable", |l, dt, j, st, o| {
            l.step_impl::<PortableCompact>(dt, j, st, o)
        })];
        #[cfg(target_arch = "x86_64")]
        {
            if avx2_fma() {
                // SAFETY: guarded by the feature check
                variants.push(("avx2", |l, dt, j, st, o| unsafe {
                    l.step_avx2(dt, j, st, o)
                }));
                // the auto-vectorised block with the x86 compaction (what the AVX-512 build runs)
                variants.push(("x86 compaction", |l, dt, j, st, o| {
                    l.step_impl::<X86Compact>(dt, j, st, o)
                }));
            }
            if avx512() {
                // SAFETY: guarded by the feature check
                variants.push(("avx512", |l, dt, j, st, o| unsafe {
                    l.step_avx512(dt, j, st, o)
                }));
            }
        }
        variants
    }

    /// The packed layout against `step_one` on the separate one, in every kernel variant, bit for
    /// bit: the same spikes every step, the same voltages, and Nengo's refractory time wherever it
    /// is at least dt (0 elsewhere). Refractory times on and beside the whole / frozen edges, a
    /// τ_ref below dt (a spike leaving r < dt), and dt/τ_rc beyond the polynomials (`step_one`).
    #[test]
    fn packed_layout_matches_the_separate_one_bit_for_bit() {
        use rand::{Rng, SeedableRng};
        let dt = 0.001;
        let cases = [
            (Lif::default(), true),
            (
                Lif {
                    tau_ref: 0.0004,
                    ..Lif::default()
                },
                true,
            ),
            (
                Lif {
                    tau_rc: 0.005,
                    ..Lif::default()
                },
                false,
            ),
        ];
        for (case, (lif, small)) in cases.into_iter().enumerate() {
            let c = lif.consts(dt);
            assert_eq!(c.small, small);
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5 + case as u64);
            let n = 777;
            let mut r0: Vec<f64> = (0..n).map(|_| rng.random_range(-0.001..0.004)).collect();
            for (k, e) in [dt, 2.0 * dt].into_iter().enumerate() {
                for (m, r) in [e.next_down(), e, e.next_up()].into_iter().enumerate() {
                    r0[5 + 11 * (3 * k + m)] = r;
                }
            }
            // a neuron held back (r >= dt) has voltage 0, as after a spike
            let v0: Vec<f64> = (0..n)
                .map(|i| match i {
                    _ if r0[i] >= dt => 0.0,
                    _ if i % 97 == 0 => 1.7,
                    _ if i % 89 == 0 => -0.0,
                    _ => rng.random_range(0.0..1.0),
                })
                .collect();
            let currents: Vec<Vec<f64>> = (0..300)
                .map(|_| (0..n).map(|_| rng.random_range(-3.0..40.0)).collect())
                .collect();
            let mut reference = NeuronState {
                voltage: v0.clone(),
                refractory_time: r0.clone(),
                layout: StateLayout::Separate,
            };
            let packed0 = NeuronState {
                voltage: (0..n)
                    .map(|i| if r0[i] >= dt { -r0[i] } else { v0[i] })
                    .collect(),
                refractory_time: Vec::new(),
                layout: StateLayout::PackedLif,
            };
            let ref_spikes = reference_steps(&c, &mut reference, &currents);
            let bits = |x: &[f64]| x.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
            let expect_r: Vec<f64> = reference
                .refractory_time
                .iter()
                .map(|&r| if r >= dt { r } else { 0.0 })
                .collect();
            assert!(expect_r.iter().any(|&r| r > 0.0));
            for (name, f) in kernel_variants() {
                let mut st = packed0.clone();
                let mut out = StepOutput::default();
                for (k, j) in currents.iter().enumerate() {
                    f(&lif, dt, j, &mut st, &mut out);
                    assert_eq!(out.spiked, ref_spikes[k], "{name}, case {case}: step {k}");
                }
                assert_eq!(st.layout, StateLayout::PackedLif);
                let v: Vec<f64> = (0..n).map(|i| st.voltage_at(i)).collect();
                let r: Vec<f64> = (0..n).map(|i| st.refractory_time_at(i)).collect();
                assert_eq!(bits(&v), bits(&reference.voltage), "{name}, case {case}");
                assert_eq!(bits(&r), bits(&expect_r), "{name}, case {case}");
                // and unpacked, the separate layout carries on from it with the same bits
                let mut sep = st.clone();
                sep.unpack();
                assert_eq!(sep.layout, StateLayout::Separate);
                assert_eq!(bits(&sep.voltage), bits(&v));
                assert_eq!(bits(&sep.refractory_time), bits(&r));
            }
            assert!(ref_spikes.iter().map(Vec::len).sum::<usize>() > 10_000);
        }
    }

    /// A packed state given to a LIF whose `min_voltage` is not +0 is unpacked first; an initial
    /// voltage below 0 keeps the separate layout.
    #[test]
    fn packed_layout_only_where_it_is_exact() {
        let lif = Lif::default();
        assert_eq!(
            lif.init_state(vec![0.2, 0.0]).layout,
            StateLayout::PackedLif
        );
        assert_eq!(
            lif.init_state(vec![0.2, -0.1]).layout,
            StateLayout::Separate
        );
        let mut st = lif.init_state(vec![0.2, 0.9]);
        let mut out = StepOutput::default();
        for _ in 0..3 {
            lif.step(0.001, &[0.0, 60.0], &mut st, &mut out);
        }
        let held = st.refractory_time_at(1);
        assert!(
            held >= 0.001,
            "neuron 1 spiked and is refractory: r = {held}"
        );
        let other = Lif {
            min_voltage: -0.5,
            ..Lif::default()
        };
        other.step(0.001, &[-40.0, 60.0], &mut st, &mut out);
        assert_eq!(st.layout, StateLayout::Separate);
        assert_eq!(st.refractory_time.len(), 2);
        assert_eq!(st.refractory_time[1], held - 0.001);
        assert!(
            st.voltage[0] < 0.0,
            "clamped at −0.5, not 0: {}",
            st.voltage[0]
        );
    }

    /// The kernels' whole / frozen tests on `rn` (`rn <= whole_rn_max`, `rn >= dt`) are
    /// `step_one`'s `clamp(dt − rn, 0, dt) == dt` / `== 0` for every double, edges included.
    #[test]
    fn whole_and_frozen_tests_on_rn_match_the_clamped_step() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        for dt in [0.001, 0.0005, 1.0 / 1024.0, 0.01, 1e-4, 0.1, 3.0e-3] {
            let h = whole_rn_max(dt);
            // the closed form against a bisection over the bit patterns of [0, dt]
            let (mut lo, mut hi) = (0u64, dt.to_bits());
            while hi - lo > 1 {
                let mid = lo + (hi - lo) / 2;
                if dt - f64::from_bits(mid) >= dt {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            assert_eq!(h.to_bits(), lo, "dt = {dt}");
            let mut xs = vec![
                0.0,
                -0.0,
                f64::NAN,
                f64::INFINITY,
                f64::NEG_INFINITY,
                f64::MIN_POSITIVE,
                5e-324,
                -5e-324,
                dt,
                -dt,
                2.0 * dt,
            ];
            for x in [h, dt] {
                let (mut up, mut down) = (x, x);
                for _ in 0..4 {
                    up = up.next_up();
                    down = down.next_down();
                    xs.extend([up, down]);
                }
            }
            xs.extend((0..20_000).map(|_| rng.random_range(-2.0 * dt..3.0 * dt)));
            for rn in xs {
                let delta = (dt - rn).clamp(0.0, dt);
                assert_eq!(rn <= h, delta == dt, "whole, dt {dt}, rn {rn:e}");
                assert_eq!(rn >= dt, delta == 0.0, "frozen, dt {dt}, rn {rn:e}");
            }
        }
    }

    /// With dt/τ_rc beyond the polynomials' range every neuron takes `step_one` (the C library's
    /// expm1/log1p), and the spike rate still follows the rate curve.
    #[test]
    fn large_dt_over_tau_uses_the_general_path() {
        let lif = Lif {
            tau_rc: 0.005,
            ..Lif::default()
        };
        assert!(!lif.consts(0.001).small);
        let js = [1.5, 3.0, 10.0];
        let mut st = lif.init_state(vec![0.0; 3]);
        let mut out = StepOutput::default();
        let mut counts = [0usize; 3];
        for _ in 0..20_000 {
            lif.step(0.001, &js, &mut st, &mut out);
            for &i in &out.spiked {
                counts[i as usize] += 1;
            }
        }
        for (k, &j) in js.iter().enumerate() {
            let measured = counts[k] as f64 / 20.0;
            assert!((measured - lif.rate(j)).abs() < 0.1 + 0.002 * lif.rate(j));
        }
    }

    #[test]
    fn gain_bias_round_trip_and_threshold() {
        let lif = Lif::default();
        for &(m, c) in &[(200.0, -0.5), (400.0, 0.89), (100.0, 0.0), (300.0, -0.99)] {
            let (g, b) = lif.gain_bias(m, c);
            // J(c) = 1 (threshold), rate at x = 1 is m
            assert!((g * c + b - 1.0).abs() < 1e-12);
            assert!((lif.rate(g + b) - m).abs() < 1e-9 * m);
            let (m2, c2) = lif.max_rate_intercept(g, b);
            assert!((m2 - m).abs() < 1e-9 * m && (c2 - c).abs() < 1e-12);
        }
    }

    #[test]
    fn lif_rate_hand_values() {
        // J = 2: 1/(0.002 + 0.02 ln 2) = 63.04 Hz; J = 10: 243.47 Hz (note B.1 table)
        assert!((lif_rate(2.0, 0.02, 0.002) - 63.04).abs() < 0.01);
        assert!((lif_rate(10.0, 0.02, 0.002) - 243.47).abs() < 0.01);
        assert_eq!(lif_rate(1.0, 0.02, 0.002), 0.0);
    }

    #[test]
    fn spiking_lif_mean_rate_matches_rate_curve() {
        let lif = Lif::default();
        let dt = 0.001;
        let js = [1.5, 3.0, 10.0, 20.0];
        let mut st = lif.init_state(vec![0.0; 4]);
        let mut out = StepOutput::default();
        let mut counts = [0usize; 4];
        let steps = 20_000;
        for _ in 0..steps {
            lif.step(dt, &js, &mut st, &mut out);
            for &i in &out.spiked {
                counts[i as usize] += 1;
            }
        }
        for (k, &j) in js.iter().enumerate() {
            let measured = counts[k] as f64 / (steps as f64 * dt);
            assert!(
                (measured - lif.rate(j)).abs() < 0.1 + 0.002 * lif.rate(j),
                "J={j}: {measured} vs {}",
                lif.rate(j)
            );
        }
    }
}
