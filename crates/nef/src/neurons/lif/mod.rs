//! Nengo's spiking LIF (docs/semantics.md §1): the model, its kernel dispatch (portable,
//! AVX2 + FMA by hand, AVX-512 build) on the CPU features stored with the model.

#[cfg(target_arch = "x86_64")]
mod avx2;
mod step;
#[cfg(test)]
mod tests;

use crate::cpu::CpuFeatures;
use crate::neurons::lif_rate::{
    check_lif_parameters, lif_gain_bias, lif_max_rate_intercept, lif_rate_scaled,
};
use crate::neurons::neuron_type::{bits_key, encode, NeuronType};
use crate::neurons::params::{Lif, NeuronParams};
use crate::neurons::state::{NeuronState, StateLayout, StepOutput};
#[cfg(target_arch = "x86_64")]
use step::X86Compact;
use step::{fused, whole_rn_max, Compact, LifStep, PortableCompact};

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
        if self.min_voltage.is_nan() || self.min_voltage >= 1.0 {
            return Err((
                "min_voltage",
                self.min_voltage,
                "< 1 (-inf: no lower bound)",
            ));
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
        self.step_on(CpuFeatures::detect(), dt, j, state, out);
    }
    fn rates_in_place(&self, j: &mut [f64]) {
        for x in j.iter_mut() {
            *x = lif_rate_scaled(*x, self.tau_rc, self.tau_ref, self.amplitude);
        }
    }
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
        self.check_layout(state);
        #[cfg(target_arch = "x86_64")]
        {
            if cpu.has_avx512() {
                // SAFETY: `cpu` enables AVX-512 F/VL/DQ/BW, FMA and POPCNT only where
                // `CpuFeatures::detect` found them on this CPU.
                unsafe { self.step_encoded_avx512(dt, bias, enc_t, u, extra, current, state, out) };
                return;
            }
            if cpu.has_avx2_fma() {
                // SAFETY: `cpu` enables AVX2, FMA and POPCNT only where `CpuFeatures::detect`
                // found them on this CPU.
                unsafe { self.step_encoded_avx2(dt, bias, enc_t, u, extra, current, state, out) };
                return;
            }
        }
        let _ = cpu;
        self.step_encoded_impl::<PortableCompact>(dt, bias, enc_t, u, extra, current, state, out);
    }
}

impl Lif {
    /// [`NeuronType::step`] on the kernel that `cpu` selects (all give the same bits).
    pub fn step_on(
        &self,
        cpu: CpuFeatures,
        dt: f64,
        j: &[f64],
        state: &mut NeuronState,
        out: &mut StepOutput,
    ) {
        self.check_layout(state);
        #[cfg(target_arch = "x86_64")]
        {
            if cpu.has_avx512() {
                // SAFETY: `cpu` enables AVX-512 F/VL/DQ/BW, FMA and POPCNT only where
                // `CpuFeatures::detect` found them on this CPU.
                unsafe { self.step_avx512(dt, j, state, out) };
                return;
            }
            if cpu.has_avx2_fma() {
                // SAFETY: `cpu` enables AVX2, FMA and POPCNT only where `CpuFeatures::detect`
                // found them on this CPU.
                unsafe { self.step_avx2(dt, j, state, out) };
                return;
            }
        }
        let _ = cpu;
        self.step_impl::<PortableCompact>(dt, j, state, out);
    }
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
            unsafe { c.run_avx2(j.len(), &avx2::Given(j), state, out) }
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
        use avx2::Encoded;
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
