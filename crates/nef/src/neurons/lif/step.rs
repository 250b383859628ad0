//! The LIF step's constants, the scalar reference update (`LifStep::step_one`) and the portable
//! branch-free block kernel with its spike compaction; the per-thread block buffers.

use crate::neurons::state::{NeuronState, StateLayout, StepOutput};
use crate::precision::Real;

type ScratchCell<T> = std::cell::Cell<Option<Box<LifScratch<T>>>>;

thread_local! {
    /// The LIF kernels' block buffers, one set per thread and precision (kept between calls,
    /// not zeroed for every call): whichever ensemble a thread steps next, they are still in
    /// its L1/L2.
    static SCRATCH: ScratchCell<f64> = const { std::cell::Cell::new(None) };
    static SCRATCH32: ScratchCell<f32> = const { std::cell::Cell::new(None) };
}

/// A float with its own per-thread LIF block buffers.
pub(crate) trait LifFloat: Real {
    /// This thread's buffer slot for this precision.
    fn scratch() -> &'static std::thread::LocalKey<ScratchCell<Self>>;
}

impl LifFloat for f64 {
    fn scratch() -> &'static std::thread::LocalKey<ScratchCell<f64>> {
        &SCRATCH
    }
}

impl LifFloat for f32 {
    fn scratch() -> &'static std::thread::LocalKey<ScratchCell<f32>> {
        &SCRATCH32
    }
}

/// This thread's kernel buffers, taken out (or new); give them back with [`put_scratch`].
pub(crate) fn take_scratch<T: LifFloat>() -> Box<LifScratch<T>> {
    T::scratch()
        .with(|c| c.take())
        .unwrap_or_else(LifScratch::new)
}

/// Returns the buffers taken with [`take_scratch`] for the next call on this thread.
pub(crate) fn put_scratch<T: LifFloat>(sc: Box<LifScratch<T>>) {
    T::scratch().with(|c| c.set(Some(sc)));
}

/// Buffers of one block of the branch-free LIF kernels (see [`LifStep::run`]; `pidx`, `midx`
/// and `gr` are the hand-written AVX2 kernel's).
#[derive(Debug, Clone)]
#[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
pub(crate) struct LifScratch<T: Real = f64> {
    pub(crate) flags: [T::Mask; BLOCK],
    pub(crate) js: [T; BLOCK],
    pub(crate) idx: [u32; IDX_LEN],
    pub(crate) pidx: [u32; IDX_LEN],
    pub(crate) midx: [u32; IDX_LEN],
    pub(crate) gv: [T; BLOCK],
    pub(crate) gj: [T; BLOCK],
    pub(crate) gr: [T; BLOCK],
}

impl<T: Real> LifScratch<T> {
    pub(crate) fn new() -> Box<LifScratch<T>> {
        Box::new(LifScratch {
            flags: [T::FALSE; BLOCK],
            js: [T::ZERO; BLOCK],
            idx: [0; IDX_LEN],
            pidx: [0; IDX_LEN],
            midx: [0; IDX_LEN],
            gv: [T::ZERO; BLOCK],
            gj: [T::ZERO; BLOCK],
            gr: [T::ZERO; BLOCK],
        })
    }
}

/// Constants of one LIF step, computed once per call, in the precision `T` of the kernel
/// (computed in `f64` and rounded once for `f32`).
#[derive(Clone, Copy)]
pub(crate) struct LifStep<T: Real = f64> {
    pub(crate) dt: T,
    /// `1/τ_rc` in 1/s: the step uses `−Δ·(1/τ_rc)` where Nengo divides (≤ 1 ulp apart).
    pub(crate) inv_tau_rc: T,
    pub(crate) tau_rc: T,
    pub(crate) tau_ref: T,
    pub(crate) min_voltage: T,
    /// `expm1(−dt/τ_rc)`: the factor of a whole, non-refractory step.
    pub(crate) k_full: T,
    /// The largest `rn` (refractory time after subtracting dt, s) with `dt − rn >= dt` in
    /// doubles: the step is whole exactly when `rn <= whole_rn_max` (used by the AVX2 kernel).
    #[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
    pub(crate) whole_rn_max: T,
    /// True when `dt/τ_rc ≤ SMALL_ARG_MAX`, so every partial-step argument is in the polynomial's
    /// range and the branch-free kernel applies.
    pub(crate) small: bool,
}

/// The largest double `x` with `dt − x >= dt` (rounded to nearest), for finite `dt > 0`.
///
/// With `g = dt − pred(dt)` (exact) the difference rounds back to `dt` for `x < g/2`, the tie
/// `x = g/2` goes to the even neighbour, and anything above rounds down; so the answer is `g/2` or
/// the double just below it. (The test `whole_and_frozen_tests_on_rn_match_the_clamped_step`
/// checks it against a bisection.)
#[cfg(test)]
pub(crate) fn whole_rn_max(dt: f64) -> f64 {
    whole_rn_max_t(dt)
}

/// [`whole_rn_max`] in precision `T`.
pub(crate) fn whole_rn_max_t<T: Real>(dt: T) -> T {
    let half_gap = (dt - dt.next_down()) / T::from_f64(2.0);
    if dt - half_gap >= dt {
        half_gap
    } else {
        half_gap.next_down()
    }
}

/// `expm1(x)`: the polynomial on [−1/8, 0], the standard library outside (and for NaN).
#[inline(always)]
fn expm1_t<T: Real>(x: T) -> T {
    let lim = T::from_f64(crate::fastmath::SMALL_ARG_MAX);
    if x >= -lim && x <= T::ZERO {
        x.expm1_small()
    } else {
        x.exp_m1()
    }
}

/// `log1p(y)`: the polynomial on [−1/8, 0], the standard library outside (and for NaN).
#[inline(always)]
fn log1p_t<T: Real>(y: T) -> T {
    let lim = T::from_f64(crate::fastmath::SMALL_ARG_MAX);
    if y >= -lim && y <= T::ZERO {
        y.log1p_small()
    } else {
        y.ln_1p()
    }
}

impl<T: LifFloat> LifStep<T> {
    /// The LIF update of one neuron; returns true if it spiked. The operations of `nengo.LIF.step`
    /// in the same order, with `expm1`/`log1p` from [`crate::fastmath`] (< 1 ulp from the exact
    /// value on the arguments that occur, the C library outside them). The reference for the
    /// branch-free [`LifStep::block`], which gives the same bits.
    #[inline(always)]
    pub(crate) fn step_one(&self, j: T, v: &mut T, r: &mut T) -> bool {
        let dt = self.dt;
        let rr = *r - dt;
        // clamp(d, 0, dt), NaN kept (f64::clamp's semantics)
        let d = dt - rr;
        let delta = if d < T::ZERO {
            T::ZERO
        } else if d > dt {
            dt
        } else {
            d
        };
        // v -= (J - v) * expm1(-Δ/τ_rc); the full-step factor is precomputed
        let em1 = if delta == dt {
            self.k_full
        } else if delta == T::ZERO {
            T::NEG_ZERO // = expm1(-0/τ_rc): fully refractory, the voltage stays
        } else {
            expm1_t(-delta * self.inv_tau_rc)
        };
        let mut vv = *v - (j - *v) * em1;
        *r = rr;
        if vv > T::ONE {
            let t_spike = dt + self.tau_rc * log1p_t(-(vv - T::ONE) / (j - T::ONE));
            *r = self.tau_ref + t_spike;
            vv = T::ZERO;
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
    pub(crate) fn step_one_packed(&self, j: T, s: &mut T) -> bool {
        debug_assert!(self.min_voltage.is_positive_zero());
        let dt = self.dt;
        // r = 0 stands for any r < dt: the step is whole either way
        let (mut v, mut r) = if *s < T::ZERO {
            (T::ZERO, -*s)
        } else {
            (*s, T::ZERO)
        };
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
    pub(crate) fn block<const PACKED: bool>(
        &self,
        j_at: impl Fn(usize) -> T,
        vs: &mut [T],
        rs: &mut [T],
        js: &mut [T; BLOCK],
        flags: &mut [T::Mask; BLOCK],
    ) {
        let m = vs.len().min(BLOCK);
        let vs = &mut vs[..m];
        let rs = refractory_part::<_, PACKED>(rs, 0..m);
        let dt = self.dt;
        for i in 0..m {
            let j = j_at(i);
            let s = vs[i];
            // packed (see StateLayout): s < 0 is r = −s with v = +0, and −(s + dt) = r − dt
            // exactly; s >= 0 a voltage with r < dt, for which any rn <= 0 gives the whole step
            let (v, rn) = if !PACKED {
                (s, rs[i] - dt)
            } else if s < T::ZERO {
                (T::ZERO, -(s + dt))
            } else {
                (s, -dt)
            };
            let d = dt - rn; // step_one's Δ = clamp(d, 0, dt)
            let whole = d >= dt;
            let frozen = d <= T::ZERO;
            let partial = (-d * self.inv_tau_rc).expm1_small();
            let em1 = if whole {
                self.k_full
            } else if frozen {
                T::NEG_ZERO
            } else {
                partial
            };
            let vv = v - (j - v) * em1;
            let spike = vv > T::ONE;
            // all ones when spiking: the compare mask itself, stored without packing
            flags[i] = T::mask(spike);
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
        js: &[T; BLOCK],
        vb: &mut [T],
        rb: &mut [T],
        gv: &mut [T; BLOCK],
        gj: &mut [T; BLOCK],
    ) {
        let lim = T::from_f64(crate::fastmath::SMALL_ARG_MAX);
        let inside = |y: T| y >= -lim && y <= T::ZERO;
        let count = idx.len().min(BLOCK);
        for (k, &i) in idx.iter().take(count).enumerate() {
            gv[k] = vb[i as usize];
            gj[k] = js[i as usize];
        }
        // gv[k] ← refractory time after the spike; gj[k] ← log1p's argument
        let mut outside = false;
        for k in 0..count {
            let y = -(gv[k] - T::ONE) / (gj[k] - T::ONE);
            outside |= !inside(y);
            gj[k] = y;
            gv[k] = self.tau_ref + (self.dt + self.tau_rc * y.log1p_small());
        }
        if outside {
            for k in 0..count {
                let y = gj[k];
                if !inside(y) {
                    gv[k] = self.tau_ref + (self.dt + self.tau_rc * y.ln_1p());
                }
            }
        }
        if PACKED {
            // r >= dt (it may hold the next step back): stored as −r; below dt the next step is
            // whole and only the reset voltage +0 matters
            for (k, &i) in idx.iter().take(count).enumerate() {
                let r = gv[k];
                vb[i as usize] = if r >= self.dt { -r } else { T::ZERO };
            }
        } else {
            for (k, &i) in idx.iter().take(count).enumerate() {
                rb[i as usize] = gv[k];
                vb[i as usize] = T::ZERO;
            }
        }
    }

    /// Steps `n` neurons whose input current is `j_at(i)`: [`LifStep::block`] per block, a
    /// branch-free compaction of its spikes, then [`LifStep::finish_spikes`] on them (only ~1
    /// neuron in 8 spikes per step, so the division and `log1p` are not paid by all).
    /// Without `self.small`, `step_one` on every neuron.
    #[inline(always)]
    pub(crate) fn run<C: Compact<T::Mask>>(
        &self,
        n: usize,
        j_at: impl Fn(usize) -> T,
        state: &mut NeuronState<T>,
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
    pub(crate) fn run_in<C: Compact<T::Mask>, const PACKED: bool>(
        &self,
        n: usize,
        j_at: impl Fn(usize) -> T,
        state: &mut NeuronState<T>,
        out: &mut StepOutput,
    ) {
        debug_assert!(!PACKED || self.min_voltage.is_positive_zero());
        out.spiked.clear();
        let vs = &mut state.voltage[..n];
        let rs = refractory_part::<_, PACKED>(&mut state.refractory_time, 0..n);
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
        let mut sc = take_scratch::<T>();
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
            let rb = refractory_part::<_, PACKED>(rs, start..start + m);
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
pub(crate) fn refractory_part<T, const PACKED: bool>(
    rs: &mut [T],
    range: std::ops::Range<usize>,
) -> &mut [T] {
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
/// `M` is the mask type of the kernel's float (`u64` for `f64`, `u32` for `f32`).
pub(crate) trait Compact<M> {
    fn compact(flags: &[M], idx: &mut [u32; IDX_LEN]) -> usize;
}

/// Portable compaction: always store, advance by the flag.
pub(crate) struct PortableCompact;

impl<M: Copy + PartialEq + Default> Compact<M> for PortableCompact {
    #[inline(always)]
    fn compact(flags: &[M], idx: &mut [u32; IDX_LEN]) -> usize {
        let mut count = 0;
        for (i, &f) in flags.iter().take(BLOCK).enumerate() {
            idx[count] = i as u32;
            count += (f != M::default()) as usize;
        }
        count
    }
}

/// x86 compaction (AVX2): four flags → a 4-bit mask (their sign bits) → the lane indices of the
/// set ones from a 16-entry table, stored four at a time. Used by the AVX2 and AVX-512 builds.
#[cfg(target_arch = "x86_64")]
pub(crate) struct X86Compact;

#[cfg(target_arch = "x86_64")]
impl Compact<u64> for X86Compact {
    #[inline(always)]
    fn compact(flags: &[u64], idx: &mut [u32; IDX_LEN]) -> usize {
        // SAFETY: only the AVX2 and AVX-512 kernel variants use this type, and they are selected
        // after `avx2_fma()` / `avx512()` confirmed the CPU features (both include AVX2 and
        // POPCNT).
        unsafe { compact_avx2(flags, idx) }
    }
}

/// The `f32` kernels' masks (`u32`): four at a time through the same lane table.
#[cfg(target_arch = "x86_64")]
impl Compact<u32> for X86Compact {
    #[inline(always)]
    fn compact(flags: &[u32], idx: &mut [u32; IDX_LEN]) -> usize {
        // SAFETY: as for `Compact<u64>`: only the AVX2 and AVX-512 variants, selected after the
        // CPU features (AVX2 and POPCNT included) were confirmed, use this type.
        unsafe { compact32_avx2(flags, idx) }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,popcnt")]
unsafe fn compact32_avx2(flags: &[u32], idx: &mut [u32; IDX_LEN]) -> usize {
    use std::arch::x86_64::*;
    let m = flags.len().min(BLOCK);
    let mut count = 0;
    let mut base = 0;
    while base + 4 <= m {
        // SAFETY: base + 4 <= m <= flags.len(); count <= base <= BLOCK - 4, so the 4-lane store
        // ends inside idx (IDX_LEN >= BLOCK + 4).
        unsafe {
            let f = _mm_loadu_ps(flags.as_ptr().add(base).cast());
            let mask = _mm_movemask_ps(f) as usize; // sign bits: set for a spike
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

/// J of neuron `i`: `bias + (((0 + e_0 u_0) + e_1 u_1) + …)`, the order of [`encode`] (every
/// fused kernel forms J through this, so they give the same bits).
#[inline(always)]
pub(crate) fn encoded_current<T: Real, const D: usize>(
    bias: &[T],
    cols: &[&[T]; D],
    u: &[T; D],
    i: usize,
) -> T {
    let mut acc = T::ZERO;
    for k in 0..D {
        acc += cols[k][i] * u[k];
    }
    bias[i] + acc
}

/// The fused kernel for D dimensions: J = bias + Σ_k e_k u_k in the order of [`encode`].
#[inline(always)]
pub(crate) fn fused<T: LifFloat, C: Compact<T::Mask>, const D: usize>(
    c: &LifStep<T>,
    bias: &[T],
    enc_t: &[T],
    u: &[T],
    state: &mut NeuronState<T>,
    out: &mut StepOutput,
) {
    let n = bias.len();
    let uu: [T; D] = u.try_into().expect("input of size D");
    let cols: [&[T]; D] = std::array::from_fn(|k| &enc_t[k * n..(k + 1) * n]);
    c.run::<C>(n, |i| encoded_current(bias, &cols, &uu, i), state, out);
}
