//! Synapses as built filters (docs/semantics.md §4): the validation of a [`Synapse`], Nengo's
//! transfer function → state space → zero-order-hold route for `Alpha` and `LinearFilter`, and
//! the step forms Nengo picks for the result.
//!
//! `Lowpass(τ)` keeps its own closed form (`a = e^{−dt/τ}`, `X ← a·X + (1 − a)·u`) and its own
//! code path in the step. Every other synapse becomes, like in Nengo 4.1:
//! 1. normalised by `den[0]`; leading numerator coefficients within 1e-14 of 0 dropped;
//! 2. the controllable canonical state space of the transfer function (SciPy's `tf2ss`):
//!    `A = [−den[1..]; I 0]`, `B = e₀`, `C = num[1..] − num[0]·den[1..]`, `D = num[0]`, with
//!    `num` padded with leading zeros to the length of `den`;
//! 3. if analog, discretised by zero-order hold: the top rows of `expm(dt·[[A, B], [0, 0]])`
//!    are `[A_d, B_d]` (C and D stay);
//! 4. stepped by the form Nengo's `LinearFilter.make_step` picks: no state (`y = D·u`), one state
//!    without passthrough (`X ← a·X + b·u`, `y = X`, `b = C·B`), no passthrough
//!    (`X ← A·X + B·u`, `y = C·X`) or general (`y = C·X + D·u`, then `X ← A·X + B·u`).

use super::expm::{expm, Mat};
use super::validate::invalid;
use crate::error::BuildError;
use crate::network::Synapse;

/// A discrete state-space system of order `order` ≥ 1 with one input and one output, applied to
/// every value of a vector independently.
#[derive(Debug, Clone, PartialEq)]
pub struct StateSpace {
    /// Number of state variables k per filtered value.
    pub order: usize,
    /// State matrix, `k × k` row-major.
    pub a: Vec<f64>,
    /// Input vector (k).
    pub b: Vec<f64>,
    /// Output vector (k).
    pub c: Vec<f64>,
    /// Passthrough (0 for the `NoD` form).
    pub d: f64,
}

/// A built synapse: the discrete-time filter a connection or probe runs each step.
///
/// The step keeps one state buffer per filtered object, `[y | X]`: first the `w` output values
/// that the sinks read in the next step (for `Lowpass`, `NoX` and `OneX` the output is the whole
/// state), then, for `NoD` and `General`, `k` state variables per value (value i's at
/// `w + i·k .. w + (i + 1)·k`).
#[derive(Debug, Clone, PartialEq)]
pub enum Filter {
    /// `synapse=None`: no filter and no delay.
    None,
    /// Lowpass: `y ← a·y + (1 − a)·u`, `a = e^{−dt/τ}` (0 for τ = 0).
    Lowpass {
        /// Decay per step.
        a: f64,
    },
    /// No state (Nengo's `NoX`): `y = d·u`.
    NoX {
        /// Gain.
        d: f64,
    },
    /// One state and no passthrough (Nengo's `OneX`): `y ← a·y + b·u`.
    OneX {
        /// `A_d`.
        a: f64,
        /// `C·B_d`.
        b: f64,
    },
    /// No passthrough (Nengo's `NoD`): `X ← A·X + B·u`, `y = C·X` (the new X).
    NoD(StateSpace),
    /// Nengo's `General`: `y = C·X + D·u` (the old X), then `X ← A·X + B·u`.
    General(StateSpace),
}

impl Filter {
    /// True for `synapse=None`.
    pub fn is_none(&self) -> bool {
        matches!(self, Filter::None)
    }

    /// Length of the state buffer `[y | X]` for `width` filtered values.
    pub fn state_len(&self, width: usize) -> usize {
        match self {
            Filter::None => 0,
            Filter::Lowpass { .. } | Filter::NoX { .. } | Filter::OneX { .. } => width,
            Filter::NoD(s) | Filter::General(s) => width * (1 + s.order),
        }
    }

    /// One step of `width` values: `cur` is the state buffer as of the last step, `next` gets
    /// the new one, `u(i)` is this step's input of value i. The sinks read `next[..width]` in
    /// the next step.
    #[inline]
    pub fn step(&self, width: usize, cur: &[f64], next: &mut [f64], u: impl Fn(usize) -> f64) {
        match self {
            Filter::None => {}
            Filter::Lowpass { a } => {
                let b = 1.0 - a;
                for (i, (n, x)) in next[..width].iter_mut().zip(&cur[..width]).enumerate() {
                    *n = a * *x + b * u(i);
                }
            }
            Filter::NoX { d } => {
                for (i, n) in next[..width].iter_mut().enumerate() {
                    *n = d * u(i);
                }
            }
            Filter::OneX { a, b } => {
                for (i, (n, x)) in next[..width].iter_mut().zip(&cur[..width]).enumerate() {
                    *n = a * *x + b * u(i);
                }
            }
            Filter::NoD(s) | Filter::General(s) => {
                let k = s.order;
                let general = matches!(self, Filter::General(_));
                let (y_next, x_next) = next.split_at_mut(width);
                let x_cur = &cur[width..];
                for i in 0..width {
                    let ui = u(i);
                    let x = &x_cur[i * k..(i + 1) * k];
                    let xn = &mut x_next[i * k..(i + 1) * k];
                    if general {
                        y_next[i] = dot(&s.c, x) + s.d * ui;
                    }
                    for (r, xr) in xn.iter_mut().enumerate() {
                        *xr = dot(&s.a[r * k..(r + 1) * k], x) + s.b[r] * ui;
                    }
                    if !general {
                        y_next[i] = dot(&s.c, xn);
                    }
                }
            }
        }
    }
}

/// `Σ_j a_j x_j`, summed in order.
#[inline]
fn dot(a: &[f64], x: &[f64]) -> f64 {
    let mut acc = a[0] * x[0];
    for (p, q) in a[1..].iter().zip(&x[1..]) {
        acc += p * q;
    }
    acc
}

/// The filter of synapse `s` at time step `dt`, or [`BuildError::InvalidParameter`] naming
/// `object`, the synapse field, its value and the allowed values.
pub(crate) fn build_filter(object: &str, s: &Synapse, dt: f64) -> Result<Filter, BuildError> {
    let check_tau = |tau: f64| {
        if tau.is_finite() && tau >= 0.0 {
            Ok(())
        } else {
            Err(invalid(object, "synapse tau", tau, "finite, >= 0 s"))
        }
    };
    match s {
        Synapse::None => Ok(Filter::None),
        Synapse::Lowpass(tau) => {
            check_tau(*tau)?;
            Ok(Filter::Lowpass {
                a: if *tau == 0.0 { 0.0 } else { (-dt / tau).exp() },
            })
        }
        Synapse::Alpha(tau) => {
            check_tau(*tau)?;
            let tau = *tau;
            // Nengo drops the leading zeros of a denominator: Alpha(0) is `NoX` with d = 1
            // (a pure one-step delay, like Lowpass(0))
            let mut den = vec![tau * tau, 2.0 * tau, 1.0];
            while den[0] == 0.0 && den.len() > 1 {
                den.remove(0);
            }
            linear(object, s, &[1.0], &den, true, dt)
        }
        Synapse::LinearFilter { num, den, analog } => {
            for (field, v) in [("synapse num", num), ("synapse den", den)] {
                if v.is_empty() || v.iter().any(|x| !x.is_finite()) {
                    return Err(invalid(
                        object,
                        field,
                        format!("{v:?}"),
                        "a non-empty list of finite coefficients, highest power first",
                    ));
                }
            }
            if den[0] == 0.0 {
                return Err(invalid(
                    object,
                    "synapse den",
                    format!("{den:?}"),
                    "a leading coefficient den[0] != 0 (write it without leading zeros)",
                ));
            }
            linear(object, s, num, den, *analog, dt)
        }
    }
}

/// The state space of a normalised transfer function (`den[0]` = 1), controllable canonical
/// form: (A k×k row-major, B, C, D) with k = len(den) − 1.
fn tf2ss(num: &[f64], den: &[f64]) -> (Vec<f64>, Vec<f64>, Vec<f64>, f64) {
    let kk = den.len();
    let k = kk - 1;
    let mut padded = vec![0.0; kk - num.len()];
    padded.extend_from_slice(num);
    let d = padded[0];
    let mut a = vec![0.0; k * k];
    for j in 0..k {
        a[j] = -den[1 + j];
    }
    for r in 1..k {
        a[r * k + (r - 1)] = 1.0;
    }
    let mut b = vec![0.0; k];
    if k > 0 {
        b[0] = 1.0;
    }
    let c = (0..k)
        .map(|j| padded[1 + j] - padded[0] * den[1 + j])
        .collect();
    (a, b, c, d)
}

/// Zero-order hold of `x' = A x + B u` over `dt`: `(A_d, B_d)` from `expm(dt·[[A, B], [0, 0]])`,
/// or `None` if that cannot be formed.
fn zoh(a: &[f64], b: &[f64], dt: f64) -> Option<(Vec<f64>, Vec<f64>)> {
    let k = b.len();
    let n = k + 1;
    let mut em = Mat::zeros(n);
    for r in 0..k {
        for j in 0..k {
            em.v[r * n + j] = dt * a[r * k + j];
        }
        em.v[r * n + k] = dt * b[r];
    }
    let ms = expm(&em)?;
    let ad = (0..k * k).map(|i| ms.at(i / k, i % k)).collect();
    let bd = (0..k).map(|r| ms.at(r, k)).collect();
    Some((ad, bd))
}

/// `Alpha` and `LinearFilter` (checked: finite, non-empty, `den[0] ≠ 0`): normalise, check that
/// the filter is proper, build the state space, discretise if analog, pick the step form.
fn linear(
    object: &str,
    s: &Synapse,
    num: &[f64],
    den: &[f64],
    analog: bool,
    dt: f64,
) -> Result<Filter, BuildError> {
    let shown = || format!("{s:?}");
    let den0 = den[0];
    // NumPy's `b * 1.0 / a[0]`: the product by 1 is exact
    let mut num: Vec<f64> = num.iter().map(|x| x / den0).collect();
    let den: Vec<f64> = den.iter().map(|x| x / den0).collect();
    if num.iter().chain(&den).any(|x| !x.is_finite()) {
        return Err(invalid(
            object,
            "synapse",
            shown(),
            "coefficients whose ratios to den[0] are finite",
        ));
    }
    // NumPy's allclose(0, x, atol=1e-14): |x| <= 1e-14 + 1e-5·|x|
    while num.len() > 1 && num[0].abs() <= 1e-14 + 1e-5 * num[0].abs() {
        num.remove(0);
    }
    if num.len() > den.len() {
        return Err(invalid(
            object,
            "synapse",
            shown(),
            "a proper transfer function: num (without leading zeros) at most as long as den",
        ));
    }
    let (mut a, mut b, c, d) = tf2ss(&num, &den);
    let k = c.len();
    if k == 0 {
        return Ok(Filter::NoX { d });
    }
    if analog {
        let not_finite = || {
            invalid(
                object,
                "synapse",
                shown(),
                &format!("a filter whose zero-order hold over dt = {dt} s is finite"),
            )
        };
        (a, b) = zoh(&a, &b, dt).ok_or_else(not_finite)?;
        if a.iter().chain(&b).any(|x| !x.is_finite()) {
            return Err(not_finite());
        }
    }
    if c.iter().any(|x| !x.is_finite()) {
        return Err(invalid(
            object,
            "synapse",
            shown(),
            "finite state-space matrices",
        ));
    }
    Ok(if d == 0.0 {
        if k == 1 {
            Filter::OneX {
                a: a[0],
                b: c[0] * b[0],
            }
        } else {
            Filter::NoD(StateSpace {
                order: k,
                a,
                b,
                c,
                d,
            })
        }
    } else {
        Filter::General(StateSpace {
            order: k,
            a,
            b,
            c,
            d,
        })
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lf(num: &[f64], den: &[f64], analog: bool) -> Synapse {
        Synapse::LinearFilter {
            num: num.to_vec(),
            den: den.to_vec(),
            analog,
        }
    }

    fn build(s: &Synapse) -> Result<Filter, BuildError> {
        build_filter("connection 0", s, 0.001)
    }

    /// Runs a filter over a scalar input sequence, returning the output read after each step.
    fn filt(f: &Filter, u: &[f64]) -> Vec<f64> {
        let n = f.state_len(1);
        let (mut cur, mut next) = (vec![0.0; n], vec![0.0; n]);
        u.iter()
            .map(|&x| {
                f.step(1, &cur, &mut next, |_| x);
                std::mem::swap(&mut cur, &mut next);
                cur[0]
            })
            .collect()
    }

    #[test]
    fn lowpass_keeps_its_closed_form() {
        assert_eq!(
            build(&Synapse::Lowpass(0.005)).unwrap(),
            Filter::Lowpass {
                a: (-0.001f64 / 0.005).exp()
            }
        );
        assert_eq!(
            build(&Synapse::Lowpass(0.0)).unwrap(),
            Filter::Lowpass { a: 0.0 }
        );
        assert_eq!(build(&Synapse::None).unwrap(), Filter::None);
    }

    #[test]
    fn forms_are_picked_like_nengo() {
        assert_eq!(build(&Synapse::Alpha(0.0)).unwrap(), Filter::NoX { d: 1.0 });
        assert_eq!(
            build(&lf(&[2.0], &[4.0], true)).unwrap(),
            Filter::NoX { d: 0.5 }
        );
        assert!(matches!(
            build(&lf(&[1.0], &[0.02, 1.0], true)).unwrap(),
            Filter::OneX { .. }
        ));
        assert!(matches!(
            build(&Synapse::Alpha(0.01)).unwrap(),
            Filter::NoD(StateSpace { order: 2, .. })
        ));
        assert!(matches!(
            build(&lf(&[1.0, 0.5], &[0.01, 1.0], true)).unwrap(),
            Filter::General(StateSpace { order: 1, .. })
        ));
        // a leading numerator zero is dropped, so this is proper and has no passthrough
        assert!(matches!(
            build(&lf(&[0.0, 0.0, 1.0], &[0.1, 1.0], true)).unwrap(),
            Filter::OneX { .. }
        ));
        // digital coefficients are used as given: y[n] = 0.9 y[n−1] + 0.1 u[n]
        assert_eq!(
            build(&lf(&[0.1], &[1.0, -0.9], false)).unwrap(),
            Filter::OneX { a: 0.9, b: 0.1 }
        );
    }

    #[test]
    fn analog_first_order_is_the_lowpass_zoh() {
        // LinearFilter([1], [τ, 1]) is Lowpass(τ) through expm: a = e^{−dt/τ} and b = 1 − a,
        // here without the cancellation of 1 − a (Nengo's b for τ = 0.1 is
        // 0.009950166250831947, 1 − a is 0.009950166250832004)
        for &tau in &[0.0005, 0.005, 0.1, 3.0] {
            let Filter::OneX { a, b } = build(&lf(&[1.0], &[tau, 1.0], true)).unwrap() else {
                panic!("OneX")
            };
            let want = (-0.001f64 / tau).exp();
            assert!((a - want).abs() <= 4e-16, "τ {tau}: a {a} vs {want}");
            let want_b = -(-0.001f64 / tau).exp_m1();
            assert!(
                (b - want_b).abs() <= 4e-16 * want_b,
                "τ {tau}: b {b} vs {want_b}"
            );
        }
        let Filter::OneX { b, .. } = build(&lf(&[1.0], &[0.1, 1.0], true)).unwrap() else {
            panic!("OneX")
        };
        assert_eq!(b, 0.009950166250831947);
    }

    #[test]
    fn alpha_impulse_response_is_sampled_t_over_tau2_exp() {
        // ZOH of the alpha filter: the step response is 1 − (1 + t/τ) e^{−t/τ} at t = n·dt
        let (tau, dt) = (0.01, 0.001);
        let f = build_filter("p", &Synapse::Alpha(tau), dt).unwrap();
        let y = filt(&f, &[1.0; 50]);
        for (n, yn) in y.iter().enumerate() {
            let t = (n + 1) as f64 * dt;
            let want = 1.0 - (1.0 + t / tau) * (-t / tau).exp();
            assert!((yn - want).abs() <= 1e-14, "step {n}: {yn} vs {want}");
        }
    }

    #[test]
    fn general_form_passes_the_input_through() {
        // (s·0.5 + 1)/(0.01 s + 1) = 50 − 49/(0.01 s + 1): y = 50 u − 49 · lowpass(u) with the
        // lowpass output taken before this step's update
        let f = build(&lf(&[0.5, 1.0], &[0.01, 1.0], true)).unwrap();
        let y = filt(&f, &[1.0; 20]);
        let a = (-0.1f64).exp();
        let mut lp = 0.0;
        for (n, yn) in y.iter().enumerate() {
            let want = 50.0 - 49.0 * lp;
            lp = a * lp + (1.0 - a);
            assert!((yn - want).abs() <= 1e-12, "step {n}: {yn} vs {want}");
        }
    }

    #[test]
    fn bad_synapses_are_errors_naming_the_field() {
        let msg = |s: Synapse| build(&s).unwrap_err().to_string();
        for tau in [-0.1, f64::NAN, f64::INFINITY] {
            let e = msg(Synapse::Alpha(tau));
            assert!(e.contains("connection 0: synapse tau"), "{e}");
        }
        let e = msg(lf(&[], &[1.0], true));
        assert!(
            e.contains("synapse num = []") && e.contains("non-empty"),
            "{e}"
        );
        let e = msg(lf(&[1.0], &[1.0, f64::NAN], true));
        assert!(e.contains("synapse den = [1.0, NaN]"), "{e}");
        let e = msg(lf(&[1.0], &[0.0, 1.0], true));
        assert!(
            e.contains("synapse den = [0.0, 1.0]") && e.contains("den[0]"),
            "{e}"
        );
        let e = msg(lf(&[1.0, 2.0, 3.0], &[1.0, 1.0], true));
        assert!(
            e.contains("synapse = LinearFilter") && e.contains("proper"),
            "{e}"
        );
        let e = msg(lf(&[1.0], &[1e-310, 1.0], true));
        assert!(e.contains("finite"), "{e}");
        // an unstable filter so fast that its zero-order hold overflows
        let e = msg(lf(&[1.0], &[1.0, -1e6], true));
        assert!(e.contains("zero-order hold"), "{e}");
        // τ < dt/1421: Nengo's expm gives NaN here (0·∞ in its triangular squaring); nef refuses
        let e = msg(lf(&[1.0], &[5e-7, 1.0], true));
        assert!(
            e.contains("zero-order hold over dt = 0.001 s is finite"),
            "{e}"
        );
    }
}
