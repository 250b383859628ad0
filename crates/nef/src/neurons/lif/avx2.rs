//! The LIF step of [`crate::neurons::Lif`] written with AVX2 + FMA intrinsics (x86-64).
//!
//! Why by hand: the auto-vectorised kernel (`LifStep::block` in `neurons.rs`) evaluates the
//! partial-step `expm1` polynomial for every neuron, stores a flag per neuron and compacts the
//! flags in a second pass; on AVX2 (16 vector registers) those cost about half of its time. Here
//! one pass per 4 neurons takes the whole-step and frozen paths, and turns the compare masks of
//! "spiked" and "partial step" directly into index lists (`movemask` + a 16-entry lane table).
//! The ~1 neuron in 10 that ends its refractory period inside the step gets the polynomial in a
//! second, gathered pass. Every neuron goes through the same operations as `LifStep::step_one`,
//! in the same order, so the bits are the same (tested against it in `neurons.rs`).
//!
//! In the packed layout ([`crate::neurons::StateLayout::PackedLif`]) one double per neuron holds
//! the voltage (≥ 0) or, negated, the refractory time (< 0): one stream less to read and one less
//! to write, and fewer instructions (a refractory neuron's voltage is 0 by construction).

use super::step::{
    encoded_current, put_scratch, refractory_part, take_scratch, LifScratch, LifStep, BLOCK, LANES4,
};
use crate::neurons::state::{NeuronState, StateLayout, StepOutput};
use std::arch::x86_64::*;

/// Where the input currents come from: a slice, or encoders × input + bias.
pub(crate) trait Currents {
    /// J of neurons `i..i + 4` (`i + 4 <= n`).
    ///
    /// # Safety
    /// AVX is available and `i + 4` is within the ensemble.
    unsafe fn j4(&self, i: usize) -> __m256d;
    /// J of neuron `i`, the same bits as a lane of [`Currents::j4`].
    fn j1(&self, i: usize) -> f64;
}

/// Currents given as a slice.
pub(crate) struct Given<'a>(pub(crate) &'a [f64]);

impl Currents for Given<'_> {
    #[inline(always)]
    unsafe fn j4(&self, i: usize) -> __m256d {
        debug_assert!(i + 4 <= self.0.len());
        // SAFETY: the caller keeps i + 4 within the slice
        unsafe { _mm256_loadu_pd(self.0.as_ptr().add(i)) }
    }
    #[inline(always)]
    fn j1(&self, i: usize) -> f64 {
        self.0[i]
    }
}

/// `bias + (((0 + e_0 u_0) + e_1 u_1) + …)`, as `neurons::encode` forms it.
pub(crate) struct Encoded<'a, const D: usize> {
    pub(crate) bias: &'a [f64],
    pub(crate) cols: [&'a [f64]; D],
    pub(crate) u: [f64; D],
}

impl<const D: usize> Currents for Encoded<'_, D> {
    #[inline(always)]
    unsafe fn j4(&self, i: usize) -> __m256d {
        debug_assert!(i + 4 <= self.bias.len());
        // SAFETY: the caller keeps i + 4 within the ensemble; every column has its length
        unsafe {
            let mut acc = _mm256_setzero_pd();
            for k in 0..D {
                let e = _mm256_loadu_pd(self.cols[k].as_ptr().add(i));
                acc = _mm256_add_pd(acc, _mm256_mul_pd(e, _mm256_set1_pd(self.u[k])));
            }
            _mm256_add_pd(_mm256_loadu_pd(self.bias.as_ptr().add(i)), acc)
        }
    }
    #[inline(always)]
    fn j1(&self, i: usize) -> f64 {
        encoded_current(self.bias, &self.cols, &self.u, i)
    }
}

/// Appends the lanes of the 4-bit `mask` plus the 4 lanes of `base` (all the same index) at
/// `list[*count..]` (always stores 4).
///
/// # Safety
/// AVX2 is available and `*count + 4 <= list.len()`.
#[inline(always)]
unsafe fn push_lanes(list: &mut [u32], count: &mut usize, mask: i32, base: __m128i) {
    debug_assert!(*count + 4 <= list.len());
    // SAFETY: the caller guarantees room for a 4-lane store at *count
    unsafe {
        let lanes = _mm_loadu_si128(LANES4[mask as usize].as_ptr().cast());
        let ids = _mm_add_epi32(lanes, base);
        _mm_storeu_si128(list.as_mut_ptr().add(*count).cast(), ids);
    }
    *count += mask.count_ones() as usize;
}

impl LifStep {
    /// [`LifStep::run`] for `self.small`, by hand for AVX2 + FMA (see the module docs), in the
    /// state's layout.
    ///
    /// # Safety
    /// The CPU has AVX2, FMA and POPCNT.
    #[target_feature(enable = "avx2,fma,popcnt")]
    pub(crate) unsafe fn run_avx2<S: Currents>(
        &self,
        n: usize,
        src: &S,
        state: &mut NeuronState,
        out: &mut StepOutput,
    ) {
        // SAFETY: the caller guarantees AVX2, FMA and POPCNT
        unsafe {
            if state.layout == StateLayout::PackedLif {
                self.run_avx2_in::<S, true>(n, src, state, out)
            } else {
                self.run_avx2_in::<S, false>(n, src, state, out)
            }
        }
    }

    /// [`LifStep::run_avx2`] for one layout (`PACKED`: [`StateLayout::PackedLif`], which
    /// requires `min_voltage` = +0).
    ///
    /// # Safety
    /// The CPU has AVX2, FMA and POPCNT.
    ///
    /// (One function, ~180 lines, on purpose: it is the hot loop, with its vector constants in
    /// registers across the block loop; split into calls it would reload them per block.)
    #[target_feature(enable = "avx2,fma,popcnt")]
    unsafe fn run_avx2_in<S: Currents, const PACKED: bool>(
        &self,
        n: usize,
        src: &S,
        state: &mut NeuronState,
        out: &mut StepOutput,
    ) {
        debug_assert!(self.small);
        debug_assert!(!PACKED || self.min_voltage.to_bits() == 0);
        let spiked = &mut out.spiked;
        spiked.clear();
        let mut sc = take_scratch::<f64>();
        let LifScratch {
            js,
            idx,
            pidx,
            midx,
            gv,
            gj,
            gr,
            ..
        } = &mut *sc;
        let vs = &mut state.voltage[..n];
        let rs = refractory_part::<_, PACKED>(&mut state.refractory_time, 0..n);
        let dt = _mm256_set1_pd(self.dt);
        let whole_max = _mm256_set1_pd(self.whole_rn_max);
        let k_full = _mm256_set1_pd(self.k_full);
        let neg_zero = _mm256_set1_pd(-0.0);
        let one = _mm256_set1_pd(1.0);
        let min_v = _mm256_set1_pd(self.min_voltage);
        let (zero, neg_dt) = (_mm256_setzero_pd(), _mm256_set1_pd(-self.dt));
        let neg_whole_max = _mm256_set1_pd(-self.whole_rn_max);
        for (b, vb) in vs.chunks_mut(BLOCK).enumerate() {
            let start = b * BLOCK;
            let m = vb.len();
            let rb = refractory_part::<_, PACKED>(rs, start..start + m);
            let m4 = m & !3;
            let (mut count, mut partials) = (0usize, 0usize);
            let mut base = _mm_setzero_si128();
            let mut i = 0;
            // J of the block first, into js (L1): a short, independent chain per group, so the
            // loads of the encoders overlap; the step below then starts from an L1 load
            while i < m4 {
                // SAFETY: i + 4 <= m4 <= m, the block's length (and js's)
                unsafe { _mm256_storeu_pd(js.as_mut_ptr().add(i), src.j4(start + i)) };
                i += 4;
            }
            i = 0;
            while PACKED && i < m4 {
                // SAFETY: as in the loop below (without rb)
                unsafe {
                    let j = _mm256_loadu_pd(js.as_ptr().add(i));
                    let sp = vb.as_mut_ptr().add(i);
                    let mut s = _mm256_loadu_pd(sp);
                    // as below: keeps the blend + store from becoming a masked store
                    std::arch::asm!("/* {0} */", inout(ymm_reg) s, options(pure, nomem, nostack));
                    // s >= 0 (or NaN): the voltage, a whole step (r < dt, see StateLayout);
                    // s < 0: v = +0 and r = −s, so sn = s + dt = −(r − dt) = −rn exactly, and
                    // rn <= whole_rn_max ⟺ sn >= −whole_rn_max (unordered: a NaN voltage takes
                    // the whole step, as it does below), rn >= dt ⟺ sn <= −dt
                    let sn = _mm256_add_pd(s, dt);
                    let whole = _mm256_cmp_pd::<_CMP_NLT_UQ>(sn, neg_whole_max);
                    let frozen = _mm256_cmp_pd::<_CMP_LE_OQ>(sn, neg_dt);
                    let settled = _mm256_or_pd(whole, frozen);
                    // max(0, s): s itself for s >= +0 (−0 and NaN kept), +0 for s < 0
                    let v = _mm256_max_pd(zero, s);
                    let em1 = _mm256_blendv_pd(neg_zero, k_full, whole);
                    let vv = _mm256_sub_pd(v, _mm256_mul_pd(_mm256_sub_pd(j, v), em1));
                    // whole lanes: the clamped voltage (a spike keeps vv for finish_spikes);
                    // frozen lanes: −rn; partial lanes: −rn for the gathered pass. Those two
                    // have v = +0 and em1 = −0, so vv = ±0 and they cannot spike.
                    let s_new = _mm256_blendv_pd(sn, _mm256_max_pd(min_v, vv), whole);
                    _mm256_storeu_pd(sp, s_new);
                    let spike_bits = _mm256_movemask_pd(_mm256_cmp_pd::<_CMP_GT_OQ>(vv, one));
                    push_lanes(idx, &mut count, spike_bits, base);
                    push_lanes(pidx, &mut partials, _mm256_movemask_pd(settled) ^ 0xf, base);
                    base = _mm_add_epi32(base, _mm_set1_epi32(4));
                }
                i += 4;
            }
            while !PACKED && i < m4 {
                // SAFETY: i + 4 <= m4 <= m, the block's length (and js's); count, partials <= i,
                // so the 4-lane index stores end inside idx/pidx (IDX_LEN >= BLOCK + 4).
                unsafe {
                    let j = _mm256_loadu_pd(js.as_ptr().add(i));
                    let vp = vb.as_mut_ptr().add(i);
                    let rp = rb.as_mut_ptr().add(i);
                    let mut v = _mm256_loadu_pd(vp);
                    // hide from LLVM that v is the value at vp: otherwise the blend below plus
                    // the store becomes a masked store (vmaskmovpd), microcoded and slow on AMD
                    std::arch::asm!("/* {0} */", inout(ymm_reg) v, options(pure, nomem, nostack));
                    let rn = _mm256_sub_pd(_mm256_loadu_pd(rp), dt);
                    // step_one's Δ = clamp(dt − rn, 0, dt) is dt exactly when rn <= whole_rn_max
                    // and 0 exactly when rn >= dt (a difference of doubles is 0 only if they are
                    // equal); anything else, NaN included, is a partial step
                    let whole = _mm256_cmp_pd::<_CMP_LE_OQ>(rn, whole_max);
                    let frozen = _mm256_cmp_pd::<_CMP_GE_OQ>(rn, dt);
                    let settled = _mm256_or_pd(whole, frozen);
                    let em1 = _mm256_blendv_pd(neg_zero, k_full, whole);
                    let vv = _mm256_sub_pd(v, _mm256_mul_pd(_mm256_sub_pd(j, v), em1));
                    // max(min_v, vv) is `if vv < min_v { min_v } else { vv }` bit for bit (NaN
                    // and −0 included); a spiking lane keeps vv > 1 > min_voltage for
                    // finish_spikes; a partial lane keeps v for the gathered pass
                    let v_new = _mm256_blendv_pd(v, _mm256_max_pd(min_v, vv), settled);
                    _mm256_storeu_pd(vp, v_new);
                    _mm256_storeu_pd(rp, rn);
                    let settled_bits = _mm256_movemask_pd(settled);
                    let spike_bits =
                        _mm256_movemask_pd(_mm256_cmp_pd::<_CMP_GT_OQ>(vv, one)) & settled_bits;
                    push_lanes(idx, &mut count, spike_bits, base);
                    push_lanes(pidx, &mut partials, settled_bits ^ 0xf, base);
                    base = _mm_add_epi32(base, _mm_set1_epi32(4));
                }
                i += 4;
            }
            // partial steps, gathered: expm1 of the unrefractory part, update, spike test
            for (k, &p) in pidx.iter().take(partials).enumerate() {
                let p = p as usize;
                gv[k] = vb[p];
                gj[k] = js[p];
                if !PACKED {
                    gr[k] = rb[p];
                }
            }
            let mut any_spike = false;
            for k in 0..partials.min(BLOCK) {
                // packed: v = +0 and gv holds −rn, and dt − rn = dt + (−rn) exactly
                let (v, j, d) = if PACKED {
                    (0.0, gj[k], self.dt + gv[k])
                } else {
                    (gv[k], gj[k], self.dt - gr[k])
                };
                let vv = v - (j - v) * crate::fastmath::expm1_small(-d * self.inv_tau_rc);
                let spike = vv > 1.0;
                any_spike |= spike;
                gv[k] = if !spike && vv < self.min_voltage {
                    self.min_voltage
                } else {
                    vv
                };
                gj[k] = if spike { 1.0 } else { 0.0 };
            }
            for (k, &p) in pidx.iter().take(partials).enumerate() {
                vb[p as usize] = gv[k];
            }
            let spikes: &[u32] = if any_spike {
                // a neuron spiking in the step its refractory period ends (common at high
                // rates): merge them into the ascending spike list, branch-free, with u32::MAX
                // sentinels after both lists
                let mut np = 0;
                for k in 0..partials.min(BLOCK) {
                    pidx[np] = pidx[k];
                    np += (gj[k] != 0.0) as usize;
                }
                pidx[np] = u32::MAX;
                idx[count] = u32::MAX;
                let (mut a, mut c) = (0usize, 0usize);
                for slot in midx.iter_mut().take(count + np) {
                    let (x, y) = (idx[a], pidx[c]);
                    let take_a = x < y;
                    *slot = if take_a { x } else { y };
                    a += take_a as usize;
                    c += !take_a as usize;
                }
                count += np;
                &midx[..count]
            } else {
                &idx[..count]
            };
            self.finish_spikes::<PACKED>(spikes, js, vb, rb, gv, gj);
            spiked.extend(spikes.iter().map(|&s| start as u32 + s));
            // the last < 4 neurons of the ensemble
            for i in m4..m {
                let spiked_now = if PACKED {
                    self.step_one_packed(src.j1(start + i), &mut vb[i])
                } else {
                    self.step_one(src.j1(start + i), &mut vb[i], &mut rb[i])
                };
                if spiked_now {
                    spiked.push((start + i) as u32);
                }
            }
        }
        put_scratch(sc);
    }
}

/// Where the `f32` input currents come from (the [`crate::Precision::F32`] kernel).
pub(crate) trait Currents32 {
    /// J of neurons `i..i + 8` (`i + 8 <= n`).
    ///
    /// # Safety
    /// AVX is available and `i + 8` is within the ensemble.
    unsafe fn j8(&self, i: usize) -> __m256;
    /// J of neuron `i`, the same bits as a lane of [`Currents32::j8`].
    fn j1(&self, i: usize) -> f32;
}

/// `f32` currents given as a slice.
pub(crate) struct Given32<'a>(pub(crate) &'a [f32]);

impl Currents32 for Given32<'_> {
    #[inline(always)]
    unsafe fn j8(&self, i: usize) -> __m256 {
        debug_assert!(i + 8 <= self.0.len());
        // SAFETY: the caller keeps i + 8 within the slice
        unsafe { _mm256_loadu_ps(self.0.as_ptr().add(i)) }
    }
    #[inline(always)]
    fn j1(&self, i: usize) -> f32 {
        self.0[i]
    }
}

/// `bias + (((0 + e_0 u_0) + e_1 u_1) + …)` in `f32`, as `neurons::encode` forms it.
pub(crate) struct Encoded32<'a, const D: usize> {
    pub(crate) bias: &'a [f32],
    pub(crate) cols: [&'a [f32]; D],
    pub(crate) u: [f32; D],
}

impl<const D: usize> Currents32 for Encoded32<'_, D> {
    #[inline(always)]
    unsafe fn j8(&self, i: usize) -> __m256 {
        debug_assert!(i + 8 <= self.bias.len());
        // SAFETY: the caller keeps i + 8 within the ensemble; every column has its length
        unsafe {
            let mut acc = _mm256_setzero_ps();
            for k in 0..D {
                let e = _mm256_loadu_ps(self.cols[k].as_ptr().add(i));
                acc = _mm256_add_ps(acc, _mm256_mul_ps(e, _mm256_set1_ps(self.u[k])));
            }
            _mm256_add_ps(_mm256_loadu_ps(self.bias.as_ptr().add(i)), acc)
        }
    }
    #[inline(always)]
    fn j1(&self, i: usize) -> f32 {
        encoded_current(self.bias, &self.cols, &self.u, i)
    }
}

/// For each 8-bit mask, the ascending lanes of its set bits (the rest: don't care); 8 KiB.
static LANES8: [[u32; 8]; 256] = {
    let mut t = [[0u32; 8]; 256];
    let mut m = 0;
    while m < 256 {
        let mut k = 0;
        let mut lane = 0;
        while lane < 8 {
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

/// Appends the lanes of the 8-bit `mask` plus `base` (the index of lane 0, in every lane) at
/// `list[*count..]` (always stores 8).
///
/// # Safety
/// AVX2 is available and `*count + 8 <= list.len()`.
#[inline(always)]
unsafe fn push_lanes8(list: &mut [u32], count: &mut usize, mask: i32, base: __m256i) {
    debug_assert!(*count + 8 <= list.len());
    // SAFETY: the caller guarantees room for an 8-lane store at *count; mask < 256
    unsafe {
        let lanes = _mm256_loadu_si256(LANES8[mask as usize & 0xff].as_ptr().cast());
        let ids = _mm256_add_epi32(lanes, base);
        _mm256_storeu_si256(list.as_mut_ptr().add(*count).cast(), ids);
    }
    *count += (mask as u32 & 0xff).count_ones() as usize;
}

impl LifStep<f32> {
    /// The [`crate::Precision::F32`] LIF step for `self.small` in the packed layout, by hand
    /// for AVX2 + FMA with 8 lanes: the same design as the `f64` kernel above (whole and frozen
    /// paths in one pass, the compare masks straight into spike and partial-step index lists,
    /// the partial steps gathered, the spikes finished side by side), the same operations per
    /// neuron as `LifStep::<f32>::step_one_packed`, so the same bits (tested).
    ///
    /// # Safety
    /// The CPU has AVX2, FMA and POPCNT; `state` is packed and `self.min_voltage` is +0.
    #[target_feature(enable = "avx2,fma,popcnt")]
    pub(crate) unsafe fn run_avx2_packed<S: Currents32>(
        &self,
        n: usize,
        src: &S,
        state: &mut NeuronState<f32>,
        out: &mut StepOutput,
    ) {
        debug_assert!(self.small);
        debug_assert!(state.layout == StateLayout::PackedLif);
        debug_assert!(self.min_voltage.to_bits() == 0);
        let spiked = &mut out.spiked;
        spiked.clear();
        let mut sc = take_scratch::<f32>();
        let LifScratch {
            js,
            idx,
            pidx,
            midx,
            gv,
            gj,
            ..
        } = &mut *sc;
        let vs = &mut state.voltage[..n];
        let dt = _mm256_set1_ps(self.dt);
        let k_full = _mm256_set1_ps(self.k_full);
        let neg_zero = _mm256_set1_ps(-0.0);
        let one = _mm256_set1_ps(1.0);
        let (zero, neg_dt) = (_mm256_setzero_ps(), _mm256_set1_ps(-self.dt));
        let neg_whole_max = _mm256_set1_ps(-self.whole_rn_max);
        for (b, vb) in vs.chunks_mut(BLOCK).enumerate() {
            let start = b * BLOCK;
            let m = vb.len();
            let m8 = m & !7;
            let (mut count, mut partials) = (0usize, 0usize);
            let mut base = _mm256_setzero_si256();
            let mut i = 0;
            while i < m8 {
                // SAFETY: i + 8 <= m8 <= m, the block's length (and js's)
                unsafe { _mm256_storeu_ps(js.as_mut_ptr().add(i), src.j8(start + i)) };
                i += 8;
            }
            i = 0;
            while i < m8 {
                // SAFETY: i + 8 <= m8 <= m; count, partials <= i, so the 8-lane index stores
                // end inside idx/pidx (IDX_LEN >= BLOCK + 8)
                unsafe {
                    let j = _mm256_loadu_ps(js.as_ptr().add(i));
                    let sp = vb.as_mut_ptr().add(i);
                    let mut s = _mm256_loadu_ps(sp);
                    // keeps the blend + store from becoming a masked store (see the f64 kernel)
                    std::arch::asm!("/* {0} */", inout(ymm_reg) s, options(pure, nomem, nostack));
                    // the f64 kernel's tests, in f32: sn = s + dt = −rn exactly for s < 0
                    let sn = _mm256_add_ps(s, dt);
                    let whole = _mm256_cmp_ps::<_CMP_NLT_UQ>(sn, neg_whole_max);
                    let frozen = _mm256_cmp_ps::<_CMP_LE_OQ>(sn, neg_dt);
                    let settled = _mm256_or_ps(whole, frozen);
                    let v = _mm256_max_ps(zero, s);
                    let em1 = _mm256_blendv_ps(neg_zero, k_full, whole);
                    let vv = _mm256_sub_ps(v, _mm256_mul_ps(_mm256_sub_ps(j, v), em1));
                    // min_voltage = +0: max(+0, vv) is the clamp
                    let s_new = _mm256_blendv_ps(sn, _mm256_max_ps(zero, vv), whole);
                    _mm256_storeu_ps(sp, s_new);
                    let spike_bits = _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_GT_OQ>(vv, one));
                    push_lanes8(idx, &mut count, spike_bits, base);
                    push_lanes8(
                        pidx,
                        &mut partials,
                        _mm256_movemask_ps(settled) ^ 0xff,
                        base,
                    );
                    base = _mm256_add_epi32(base, _mm256_set1_epi32(8));
                }
                i += 8;
            }
            // partial steps, gathered (v = +0 and the word holds −rn)
            for (k, &p) in pidx.iter().take(partials).enumerate() {
                let p = p as usize;
                gv[k] = vb[p];
                gj[k] = js[p];
            }
            let mut any_spike = false;
            for k in 0..partials.min(BLOCK) {
                let (v, j, d) = (0.0f32, gj[k], self.dt + gv[k]);
                let vv = v - (j - v) * crate::fastmath::expm1_small_f32(-d * self.inv_tau_rc);
                let spike = vv > 1.0;
                any_spike |= spike;
                gv[k] = if !spike && vv < 0.0 { 0.0 } else { vv };
                gj[k] = if spike { 1.0 } else { 0.0 };
            }
            for (k, &p) in pidx.iter().take(partials).enumerate() {
                vb[p as usize] = gv[k];
            }
            let spikes: &[u32] = if any_spike {
                // merge into the ascending spike list, branch-free (as in the f64 kernel)
                let mut np = 0;
                for k in 0..partials.min(BLOCK) {
                    pidx[np] = pidx[k];
                    np += (gj[k] != 0.0) as usize;
                }
                pidx[np] = u32::MAX;
                idx[count] = u32::MAX;
                let (mut a, mut c) = (0usize, 0usize);
                for slot in midx.iter_mut().take(count + np) {
                    let (x, y) = (idx[a], pidx[c]);
                    let take_a = x < y;
                    *slot = if take_a { x } else { y };
                    a += take_a as usize;
                    c += !take_a as usize;
                }
                count += np;
                &midx[..count]
            } else {
                &idx[..count]
            };
            self.finish_spikes::<true>(spikes, js, vb, &mut [], gv, gj);
            spiked.extend(spikes.iter().map(|&s| start as u32 + s));
            for (i, s) in vb.iter_mut().enumerate().skip(m8) {
                if self.step_one_packed(src.j1(start + i), s) {
                    spiked.push((start + i) as u32);
                }
            }
        }
        put_scratch(sc);
    }
}
