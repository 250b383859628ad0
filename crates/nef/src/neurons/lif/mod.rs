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
use crate::precision::Real;
#[cfg(target_arch = "x86_64")]
use step::X86Compact;
use step::{fused, whole_rn_max_t, Compact, LifFloat, LifStep, PortableCompact};

impl Lif {
    /// A packed state needs `min_voltage` = +0 (a clamp at another value would give refractory
    /// neurons a non-zero voltage): for any other, the state is unpacked first (once).
    #[inline]
    fn check_layout<T: Real>(&self, state: &mut NeuronState<T>) {
        if state.layout == StateLayout::PackedLif && self.min_voltage.to_bits() != 0 {
            state.unpack();
        }
    }

    /// The step's constants in `f64`.
    fn consts(&self, dt: f64) -> LifStep {
        self.consts_t::<f64>(dt)
    }

    /// The step's constants in precision `T`: computed in `f64` and rounded once (exact for
    /// `f64`; for `f32` each within half an ulp of the exact value).
    fn consts_t<T: Real>(&self, dt: f64) -> LifStep<T> {
        let inv_tau_rc = 1.0 / self.tau_rc;
        let t = T::from_f64;
        LifStep {
            dt: t(dt),
            inv_tau_rc: t(inv_tau_rc),
            tau_rc: t(self.tau_rc),
            tau_ref: t(self.tau_ref),
            min_voltage: t(self.min_voltage),
            // in T, as Nengo forms it (the same bits as before for f64)
            k_full: (-(t(dt) / t(self.tau_rc))).exp_m1(),
            whole_rn_max: whole_rn_max_t(t(dt)),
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
        self.step_encoded_impl::<f64, PortableCompact>(
            dt, bias, enc_t, u, extra, current, state, out,
        );
    }
    /// The `f32` kernels: the branch-free block of `LifStep::run` in `f32` (8 lanes on AVX2,
    /// 16 on the AVX-512 build), selected on `cpu` like the `f64` ones.
    fn step_f32(&self, dt: f64, j: &[f32], state: &mut NeuronState<f32>, out: &mut StepOutput) {
        self.step_on_f32(CpuFeatures::detect(), dt, j, state, out);
    }
    fn step_encoded_f32(
        &self,
        cpu: CpuFeatures,
        dt: f64,
        bias: &[f32],
        enc_t: &[f32],
        u: &[f32],
        extra: Option<&[f32]>,
        current: &mut Vec<f32>,
        state: &mut NeuronState<f32>,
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
                unsafe { self.step_encoded_t_avx2(dt, bias, enc_t, u, extra, current, state, out) };
                return;
            }
        }
        let _ = cpu;
        self.step_encoded_impl::<f32, PortableCompact>(
            dt, bias, enc_t, u, extra, current, state, out,
        );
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
        self.step_on_t(cpu, dt, j, state, out)
    }

    /// [`NeuronType::step_f32`] on the kernel that `cpu` selects (all give the same bits).
    pub fn step_on_f32(
        &self,
        cpu: CpuFeatures,
        dt: f64,
        j: &[f32],
        state: &mut NeuronState<f32>,
        out: &mut StepOutput,
    ) {
        self.step_on_t(cpu, dt, j, state, out)
    }

    /// [`Lif::step_on`] in either precision (`T` = `f64` or `f32`); the `f64` AVX2 variant is
    /// the hand-written kernel, the `f32` ones are the branch-free block.
    fn step_on_t<T: KernelFloat>(
        &self,
        cpu: CpuFeatures,
        dt: f64,
        j: &[T],
        state: &mut NeuronState<T>,
        out: &mut StepOutput,
    ) {
        self.check_layout(state);
        #[cfg(target_arch = "x86_64")]
        {
            if cpu.has_avx512() {
                // SAFETY: `cpu` enables AVX-512 F/VL/DQ/BW, FMA and POPCNT only where
                // `CpuFeatures::detect` found them on this CPU.
                unsafe { T::step_avx512(self, dt, j, state, out) };
                return;
            }
            if cpu.has_avx2_fma() {
                // SAFETY: `cpu` enables AVX2, FMA and POPCNT only where `CpuFeatures::detect`
                // found them on this CPU.
                unsafe { T::step_avx2(self, dt, j, state, out) };
                return;
            }
        }
        let _ = cpu;
        self.step_impl_t::<T, PortableCompact>(dt, j, state, out);
    }
}

/// A float the LIF kernels are built for (`f64`, `f32`): the generic kernel plus, per
/// precision, its AVX2 variant.
pub(crate) trait KernelFloat: LifFloat {
    /// The AVX-512 build of [`Lif::step_on`].
    ///
    /// # Safety
    /// The CPU has AVX-512 F/VL/DQ/BW, FMA and POPCNT.
    #[cfg(target_arch = "x86_64")]
    unsafe fn step_avx512(
        lif: &Lif,
        dt: f64,
        j: &[Self],
        state: &mut NeuronState<Self>,
        out: &mut StepOutput,
    );
    /// The AVX2 + FMA variant of [`Lif::step_on`] (f64: the hand-written kernel; f32: the
    /// block compiled for AVX2).
    ///
    /// # Safety
    /// The CPU has AVX2, FMA and POPCNT.
    #[cfg(target_arch = "x86_64")]
    unsafe fn step_avx2(
        lif: &Lif,
        dt: f64,
        j: &[Self],
        state: &mut NeuronState<Self>,
        out: &mut StepOutput,
    );
}

impl KernelFloat for f64 {
    #[cfg(target_arch = "x86_64")]
    unsafe fn step_avx512(
        lif: &Lif,
        dt: f64,
        j: &[f64],
        state: &mut NeuronState,
        out: &mut StepOutput,
    ) {
        // SAFETY: this function's caller guarantees the AVX-512 features
        unsafe { lif.step_avx512(dt, j, state, out) }
    }
    #[cfg(target_arch = "x86_64")]
    unsafe fn step_avx2(
        lif: &Lif,
        dt: f64,
        j: &[f64],
        state: &mut NeuronState,
        out: &mut StepOutput,
    ) {
        // SAFETY: this function's caller guarantees AVX2, FMA and POPCNT
        unsafe { lif.step_avx2(dt, j, state, out) }
    }
}

impl KernelFloat for f32 {
    #[cfg(target_arch = "x86_64")]
    unsafe fn step_avx512(
        lif: &Lif,
        dt: f64,
        j: &[f32],
        state: &mut NeuronState<f32>,
        out: &mut StepOutput,
    ) {
        // SAFETY: this function's caller guarantees the AVX-512 features
        unsafe { lif.step_avx512(dt, j, state, out) }
    }
    #[cfg(target_arch = "x86_64")]
    unsafe fn step_avx2(
        lif: &Lif,
        dt: f64,
        j: &[f32],
        state: &mut NeuronState<f32>,
        out: &mut StepOutput,
    ) {
        // SAFETY: this function's caller guarantees AVX2, FMA and POPCNT
        unsafe { lif.step_t_avx2(dt, j, state, out) }
    }
}

impl Lif {
    /// [`Lif::step_impl`] compiled for AVX-512 (same bits, see [`Lif::step_avx2`]).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx512vl,avx512dq,avx512bw,avx2,fma,popcnt")]
    unsafe fn step_avx512<T: LifFloat>(
        &self,
        dt: f64,
        j: &[T],
        state: &mut NeuronState<T>,
        out: &mut StepOutput,
    ) where
        X86Compact: Compact<T::Mask>,
    {
        self.step_impl_t::<T, X86Compact>(dt, j, state, out)
    }

    /// [`Lif::step_impl`] in `f32` compiled for AVX2 + FMA (8 lanes).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma,popcnt")]
    unsafe fn step_t_avx2(
        &self,
        dt: f64,
        j: &[f32],
        state: &mut NeuronState<f32>,
        out: &mut StepOutput,
    ) {
        let c = self.consts_t::<f32>(dt);
        if c.small && state.layout == StateLayout::PackedLif {
            // SAFETY: this function's caller guarantees AVX2, FMA and POPCNT; the state is
            // packed, so min_voltage is +0 (`check_layout`)
            unsafe { c.run_avx2_packed(j.len(), &avx2::Given32(j), state, out) }
        } else {
            c.run::<X86Compact>(j.len(), |i| j[i], state, out)
        }
    }

    /// [`Lif::step_encoded_impl`] in `f32` compiled for AVX2 + FMA (8 lanes).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma,popcnt")]
    #[allow(clippy::too_many_arguments)]
    unsafe fn step_encoded_t_avx2(
        &self,
        dt: f64,
        bias: &[f32],
        enc_t: &[f32],
        u: &[f32],
        extra: Option<&[f32]>,
        current: &mut Vec<f32>,
        state: &mut NeuronState<f32>,
        out: &mut StepOutput,
    ) {
        use avx2::Encoded32;
        let c = self.consts_t::<f32>(dt);
        let n = bias.len();
        macro_rules! fused_avx2 {
            ($d:literal) => {{
                let src = Encoded32::<$d> {
                    bias,
                    cols: std::array::from_fn(|k| &enc_t[k * n..(k + 1) * n]),
                    u: u.try_into().expect("input of size D"),
                };
                // SAFETY: this function's caller guarantees AVX2, FMA and POPCNT; the state
                // is packed, so min_voltage is +0 (`check_layout`)
                unsafe { c.run_avx2_packed(n, &src, state, out) }
            }};
        }
        let packed = state.layout == StateLayout::PackedLif;
        match (c.small && packed, u.len(), extra) {
            (true, 0, None) => fused_avx2!(0),
            (true, 1, None) => fused_avx2!(1),
            (true, 2, None) => fused_avx2!(2),
            (true, 3, None) => fused_avx2!(3),
            (true, 4, None) => fused_avx2!(4),
            _ => self.step_encoded_impl::<f32, X86Compact>(
                dt, bias, enc_t, u, extra, current, state, out,
            ),
        }
    }

    /// [`Lif::step_encoded_impl`] compiled for AVX-512 (same bits, see [`Lif::step_avx2`]; f64
    /// 8 lanes, f32 16 lanes).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx512vl,avx512dq,avx512bw,avx2,fma,popcnt")]
    #[allow(clippy::too_many_arguments)]
    unsafe fn step_encoded_avx512<T: LifFloat>(
        &self,
        dt: f64,
        bias: &[T],
        enc_t: &[T],
        u: &[T],
        extra: Option<&[T]>,
        current: &mut Vec<T>,
        state: &mut NeuronState<T>,
        out: &mut StepOutput,
    ) where
        X86Compact: Compact<T::Mask>,
    {
        self.step_encoded_impl::<T, X86Compact>(dt, bias, enc_t, u, extra, current, state, out)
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

    /// The plain step with given currents, in `f64` (the tests' entry to each variant).
    #[cfg(test)]
    #[inline(always)]
    fn step_impl<C: Compact<u64>>(
        &self,
        dt: f64,
        j: &[f64],
        state: &mut NeuronState,
        out: &mut StepOutput,
    ) {
        self.step_impl_t::<f64, C>(dt, j, state, out)
    }

    /// The plain step with given currents, in precision `T`.
    #[inline(always)]
    fn step_impl_t<T: LifFloat, C: Compact<T::Mask>>(
        &self,
        dt: f64,
        j: &[T],
        state: &mut NeuronState<T>,
        out: &mut StepOutput,
    ) {
        let n = j.len();
        self.consts_t::<T>(dt).run::<C>(n, |i| j[i], state, out);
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
            _ => self.step_encoded_impl::<f64, X86Compact>(
                dt, bias, enc_t, u, extra, current, state, out,
            ),
        }
    }

    /// Encode + step in one pass for up to 4 dimensions, with J formed exactly as [`encode`]
    /// forms it (`bias + (((0 + e_0 u_0) + e_1 u_1) + …) (+ extra)`), so the result has the same
    /// bits as [`encode`] followed by [`NeuronType::step`].
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn step_encoded_impl<T: LifFloat, C: Compact<T::Mask>>(
        &self,
        dt: f64,
        bias: &[T],
        enc_t: &[T],
        u: &[T],
        extra: Option<&[T]>,
        current: &mut Vec<T>,
        state: &mut NeuronState<T>,
        out: &mut StepOutput,
    ) {
        let c = self.consts_t::<T>(dt);
        match (u.len(), extra) {
            (0, None) => fused::<T, C, 0>(&c, bias, enc_t, u, state, out),
            (1, None) => fused::<T, C, 1>(&c, bias, enc_t, u, state, out),
            (2, None) => fused::<T, C, 2>(&c, bias, enc_t, u, state, out),
            (3, None) => fused::<T, C, 3>(&c, bias, enc_t, u, state, out),
            (4, None) => fused::<T, C, 4>(&c, bias, enc_t, u, state, out),
            _ => {
                encode(bias, enc_t, u, extra, current);
                let n = current.len();
                c.run::<C>(n, |i| current[i], state, out);
            }
        }
    }
}
