//! `expm1` and `log1p` on the small negative arguments the LIF step needs, as fixed polynomials
//! evaluated with fused multiply-adds.
//!
//! Why by hand: the LIF step (docs/semantics.md §1) calls `expm1(−Δ/τ_rc)` for every partially
//! refractory neuron and `log1p(−(v−1)/(J−1))` for every spiking one: about a quarter of all neuron
//! updates at Nengo's usual rates. glibc's general-purpose versions (range reduction, special
//! cases, a call each) made those neurons cost ~10× a plain update. Here both arguments lie in
//! [−1/8, 0] (for dt/τ_rc ≤ 1/8), where a truncated Taylor series is accurate to < 1 ulp and is
//! the same handful of FMAs on every CPU. Outside that range the callers use the standard library.
//!
//! Determinism: only IEEE-754 multiply-add, which is exactly rounded, so results are the same
//! bits on every machine (on a CPU without FMA, `f64::mul_add` falls back to the C library's
//! correctly rounded `fma`).

/// Largest |argument| for which [`expm1_small`] and [`log1p_small`] are accurate (< 1 ulp).
pub const SMALL_ARG_MAX: f64 = 0.125;

/// `expm1(x)` for `x ∈ [−SMALL_ARG_MAX, 0]`: `x + x²·Σ_{n=2}^{11} x^{n−2}/n!`.
/// The first omitted term is below 3e-19 relative.
#[inline(always)]
pub fn expm1_small(x: f64) -> f64 {
    const C: [f64; 10] = [
        1.0 / 2.0,
        1.0 / 6.0,
        1.0 / 24.0,
        1.0 / 120.0,
        1.0 / 720.0,
        1.0 / 5040.0,
        1.0 / 40320.0,
        1.0 / 362880.0,
        1.0 / 3628800.0,
        1.0 / 39916800.0,
    ];
    // Estrin's scheme: a short dependency chain, so neighbouring neurons overlap in the pipeline
    let x2 = x * x;
    let x4 = x2 * x2;
    let x8 = x4 * x4;
    let p01 = C[1].mul_add(x, C[0]);
    let p23 = C[3].mul_add(x, C[2]);
    let p45 = C[5].mul_add(x, C[4]);
    let p67 = C[7].mul_add(x, C[6]);
    let p89 = C[9].mul_add(x, C[8]);
    let p03 = p23.mul_add(x2, p01);
    let p47 = p67.mul_add(x2, p45);
    let p07 = p47.mul_add(x4, p03);
    let q = p89.mul_add(x8, p07);
    x2.mul_add(q, x)
}

/// `log1p(y)` for `y ∈ [−SMALL_ARG_MAX, 0]`: `y + y²·Σ_{n=2}^{18} (−1)^{n+1} y^{n−2}/n`.
/// The first omitted term is below 3e-17 relative.
#[inline(always)]
pub fn log1p_small(y: f64) -> f64 {
    const C: [f64; 17] = [
        -1.0 / 2.0,
        1.0 / 3.0,
        -1.0 / 4.0,
        1.0 / 5.0,
        -1.0 / 6.0,
        1.0 / 7.0,
        -1.0 / 8.0,
        1.0 / 9.0,
        -1.0 / 10.0,
        1.0 / 11.0,
        -1.0 / 12.0,
        1.0 / 13.0,
        -1.0 / 14.0,
        1.0 / 15.0,
        -1.0 / 16.0,
        1.0 / 17.0,
        -1.0 / 18.0,
    ];
    // Estrin's scheme, as in expm1_small
    let y2 = y * y;
    let y4 = y2 * y2;
    let y8 = y4 * y4;
    let y16 = y8 * y8;
    let p: [f64; 8] = std::array::from_fn(|k| C[2 * k + 1].mul_add(y, C[2 * k]));
    let p03 = p[1].mul_add(y2, p[0]);
    let p47 = p[3].mul_add(y2, p[2]);
    let p811 = p[5].mul_add(y2, p[4]);
    let p1215 = p[7].mul_add(y2, p[6]);
    let p07 = p47.mul_add(y4, p03);
    let p815 = p1215.mul_add(y4, p811);
    let p015 = p815.mul_add(y8, p07);
    let q = C[16].mul_add(y16, p015);
    y2.mul_add(q, y)
}

/// `expm1(x)`: the polynomial inside its range, the standard library outside (and for NaN).
#[inline(always)]
pub fn expm1(x: f64) -> f64 {
    if (-SMALL_ARG_MAX..=0.0).contains(&x) {
        expm1_small(x)
    } else {
        x.exp_m1()
    }
}

/// `log1p(y)`: the polynomial inside its range, the standard library outside (and for NaN).
#[inline(always)]
pub fn log1p(y: f64) -> f64 {
    if (-SMALL_ARG_MAX..=0.0).contains(&y) {
        log1p_small(y)
    } else {
        y.ln_1p()
    }
}

/// `expm1(x)` in `f32` for x in [−1/8, 0] (the LIF step's partial-step factor in the
/// [`crate::Precision::F32`] kernels): the Taylor series to x⁶ (truncation < 5e-11, far below
/// an f32 ulp), Estrin's scheme in f32 multiply-adds.
#[inline(always)]
pub fn expm1_small_f32(x: f32) -> f32 {
    const C: [f32; 5] = [1.0 / 2.0, 1.0 / 6.0, 1.0 / 24.0, 1.0 / 120.0, 1.0 / 720.0];
    let x2 = x * x;
    let x4 = x2 * x2;
    let p01 = C[1].mul_add(x, C[0]);
    let p23 = C[3].mul_add(x, C[2]);
    let p03 = p23.mul_add(x2, p01);
    let q = C[4].mul_add(x4, p03);
    x2.mul_add(q, x)
}

/// `log1p(y)` in `f32` for y in [−1/8, 0] (the spike time of the [`crate::Precision::F32`]
/// kernels): the series to y⁸ (truncation < 1e-9, below an f32 ulp of the result), Estrin's
/// scheme in f32 multiply-adds.
#[inline(always)]
pub fn log1p_small_f32(y: f32) -> f32 {
    const C: [f32; 7] = [
        -1.0 / 2.0,
        1.0 / 3.0,
        -1.0 / 4.0,
        1.0 / 5.0,
        -1.0 / 6.0,
        1.0 / 7.0,
        -1.0 / 8.0,
    ];
    let y2 = y * y;
    let y4 = y2 * y2;
    let p01 = C[1].mul_add(y, C[0]);
    let p23 = C[3].mul_add(y, C[2]);
    let p45 = C[5].mul_add(y, C[4]);
    let p03 = p23.mul_add(y2, p01);
    let p46 = C[6].mul_add(y2, p45);
    let q = p46.mul_add(y4, p03);
    y2.mul_add(q, y)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Distance in units in the last place between two finite doubles of the same sign.
    fn ulps(a: f64, b: f64) -> u64 {
        (a.to_bits() as i64 - b.to_bits() as i64).unsigned_abs()
    }

    /// Reference values in extended precision: the Taylor series summed in f64 pairs
    /// (double-double), independent of both the polynomial above and the C library.
    fn expm1_dd(x: f64) -> f64 {
        // x^n/n! by recurrence in double-double
        let (mut t_hi, mut t_lo) = (x, 0.0);
        let (mut s_hi, mut s_lo) = (x, 0.0);
        for n in 2..40 {
            (t_hi, t_lo) = dd_mul(t_hi, t_lo, x, 0.0);
            (t_hi, t_lo) = dd_div_f(t_hi, t_lo, n as f64);
            (s_hi, s_lo) = dd_add(s_hi, s_lo, t_hi, t_lo);
        }
        s_hi + s_lo
    }

    fn log1p_dd(y: f64) -> f64 {
        let (mut p_hi, mut p_lo) = (y, 0.0); // y^n
        let (mut s_hi, mut s_lo) = (y, 0.0);
        for n in 2..80 {
            (p_hi, p_lo) = dd_mul(p_hi, p_lo, y, 0.0);
            let sign = if n % 2 == 0 { -1.0 } else { 1.0 };
            let (q_hi, q_lo) = dd_div_f(p_hi, p_lo, sign * n as f64);
            (s_hi, s_lo) = dd_add(s_hi, s_lo, q_hi, q_lo);
        }
        s_hi + s_lo
    }

    fn two_sum(a: f64, b: f64) -> (f64, f64) {
        let s = a + b;
        let bb = s - a;
        (s, (a - (s - bb)) + (b - bb))
    }
    fn dd_add(ah: f64, al: f64, bh: f64, bl: f64) -> (f64, f64) {
        let (s, e) = two_sum(ah, bh);
        let e = e + al + bl;
        two_sum(s, e)
    }
    fn dd_mul(ah: f64, al: f64, bh: f64, bl: f64) -> (f64, f64) {
        let p = ah * bh;
        let e = ah.mul_add(bh, -p) + ah * bl + al * bh;
        two_sum(p, e)
    }
    fn dd_div_f(ah: f64, al: f64, b: f64) -> (f64, f64) {
        let q = ah / b;
        let r = (-q).mul_add(b, ah) + al; // remainder
        two_sum(q, r / b)
    }

    #[test]
    fn polynomials_are_within_one_ulp_of_extended_precision_and_libm() {
        let n = 200_000;
        let (mut worst_e, mut worst_l) = (0, 0);
        let (mut libm_e, mut libm_l) = (0, 0);
        for i in 1..=n {
            let x = -SMALL_ARG_MAX * i as f64 / n as f64;
            let e = expm1_small(x);
            let l = log1p_small(x);
            worst_e = worst_e.max(ulps(e, expm1_dd(x)));
            worst_l = worst_l.max(ulps(l, log1p_dd(x)));
            libm_e = libm_e.max(ulps(e, x.exp_m1()));
            libm_l = libm_l.max(ulps(l, x.ln_1p()));
        }
        assert!(
            worst_e <= 1,
            "expm1: {worst_e} ulp from the double-double series"
        );
        assert!(
            worst_l <= 1,
            "log1p: {worst_l} ulp from the double-double series"
        );
        assert!(
            libm_e <= 2 && libm_l <= 2,
            "vs libm: {libm_e}, {libm_l} ulp"
        );
        // tiny arguments and the end points
        for &x in &[-1e-300, -5e-324, -1e-17, -1e-9, -SMALL_ARG_MAX] {
            assert!(ulps(expm1_small(x), x.exp_m1()) <= 1, "expm1({x})");
            assert!(ulps(log1p_small(x), x.ln_1p()) <= 1, "log1p({x})");
        }
        assert_eq!(expm1_small(0.0), 0.0);
        assert_eq!(log1p_small(0.0), 0.0);
    }

    #[test]
    fn outside_the_range_the_standard_library_answers() {
        for &x in &[-0.2, 0.1, -0.9, 3.0, f64::NAN, -1.0, -2.0] {
            assert_eq!(expm1(x).to_bits(), x.exp_m1().to_bits(), "expm1({x})");
            assert_eq!(log1p(x).to_bits(), x.ln_1p().to_bits(), "log1p({x})");
        }
        assert_eq!(expm1(-0.05).to_bits(), expm1_small(-0.05).to_bits());
    }

    fn ulps32(a: f32, b: f32) -> u32 {
        (a.to_bits() as i32 - b.to_bits() as i32).unsigned_abs()
    }

    #[test]
    fn f32_polynomials_are_within_one_ulp_of_the_rounded_extended_result() {
        // every f32 in [-1/8, 0) is too many; 400 000 evenly spaced ones and the tiny ones
        let n = 400_000;
        let (mut worst_e, mut worst_l) = (0, 0);
        let mut points: Vec<f32> = (1..=n)
            .map(|i| (-SMALL_ARG_MAX * i as f64 / n as f64) as f32)
            .collect();
        points.extend([-1e-30f32, -1e-45, -1e-8, -1e-4, -0.125]);
        for x in points {
            let e = expm1_small_f32(x);
            let l = log1p_small_f32(x);
            // reference: the double-double series of the f32 argument, rounded to f32 once
            worst_e = worst_e.max(ulps32(e, expm1_dd(x as f64) as f32));
            worst_l = worst_l.max(ulps32(l, log1p_dd(x as f64) as f32));
        }
        assert!(worst_e <= 1, "expm1 f32: {worst_e} ulp");
        assert!(worst_l <= 1, "log1p f32: {worst_l} ulp");
        assert_eq!(expm1_small_f32(0.0), 0.0);
        assert_eq!(log1p_small_f32(0.0), 0.0);
    }
}
