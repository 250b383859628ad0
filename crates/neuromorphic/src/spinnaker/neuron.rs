//! nengo_spinnaker's fixed-point LIF neuron (`docs/semantics.md` §12): parameters in S16.15 and one
//! step.

use crate::fixed::S1615;
use std::ops::{Add, Mul, Sub};

/// Fixed-point LIF parameters of one ensemble (`docs/semantics.md` §12).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LifFix {
    /// `k = (1 − e^{−dt/τ_rc})·(1 − 2^{−11})`.
    pub k: S1615,
    /// Refractory steps `⌊τ_ref/dt⌋` (uint8).
    pub t_ref: u8,
}

impl LifFix {
    /// Parameters for τ_rc, τ_ref (s) at time step `dt` (s).
    pub fn new(tau_rc: f64, tau_ref: f64, dt: f64) -> Self {
        let k = -(-dt / tau_rc).exp_m1() * (1.0 - 2f64.powi(-11));
        LifFix {
            k: S1615::from_f64(k),
            t_ref: (tau_ref / dt).floor().clamp(0.0, 255.0) as u8,
        }
    }
}

/// One nengo_spinnaker LIF step of one neuron with input current `j`; returns true on a spike.
#[inline(always)]
pub fn lif_step(p: &LifFix, j: S1615, v: &mut S1615, refr: &mut u8) -> bool {
    if *refr > 0 {
        *refr -= 1;
        return false;
    }
    let dv = j.sub(*v).mul(p.k);
    let mut vv = v.add(dv);
    if vv.0 < 0 {
        vv = S1615::ZERO;
    }
    if vv.0 <= S1615::ONE.0 {
        *v = vv;
        return false;
    }
    vv = vv.sub(S1615::ONE);
    let mut t = p.t_ref;
    if vv.0 > 2 * S1615::ONE.0 {
        // a very large overshoot: refractory one step shorter, and the last increment undone
        t = t.saturating_sub(1);
        vv = vv.sub(dv);
    }
    *v = vv;
    *refr = t;
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lif_step_follows_note_c() {
        let p = LifFix::new(0.02, 0.002, 0.001);
        // k = (1 − e^{−0.05})(1 − 2^{−11}) ≈ 0.0487479 → S16.15 raw round(k·32768)
        let k = -(-0.05f64).exp_m1() * (1.0 - 1.0 / 2048.0);
        assert_eq!(p.k.0, (k * 32768.0).round() as i32);
        assert_eq!(p.t_ref, 2);
        // sub-threshold: v1 = v0 + (J − v0)·k in fixed point
        let (mut v, mut r) = (S1615::ZERO, 0u8);
        let j = S1615::from_f64(0.5);
        assert!(!lif_step(&p, j, &mut v, &mut r));
        assert_eq!(v.0, ((j.0 as i64 * p.k.0 as i64) >> 15) as i32);
        // negative input clips at 0
        let mut v2 = S1615::ZERO;
        lif_step(&p, S1615::from_f64(-3.0), &mut v2, &mut r);
        assert_eq!(v2, S1615::ZERO);
        // spike: overshoot kept (v − 1), refractory for 2 steps, then integration resumes
        let mut v3 = S1615::from_f64(0.99);
        let j3 = S1615::from_f64(10.0);
        let expect = v3.add(j3.sub(v3).mul(p.k)).sub(S1615::ONE);
        assert!(lif_step(&p, j3, &mut v3, &mut r));
        assert_eq!(v3, expect);
        assert_eq!(r, 2);
        let held = v3;
        assert!(!lif_step(&p, j3, &mut v3, &mut r));
        assert!(!lif_step(&p, j3, &mut v3, &mut r));
        assert_eq!(v3, held);
        assert_eq!(r, 0);
        lif_step(&p, j3, &mut v3, &mut r);
        assert!(v3 > held);
    }

    #[test]
    fn constant_current_rate_is_close_to_lif() {
        // J = 2 (LIF rate 63.04 Hz); nengo_spinnaker's fudge keeps it within ~5 Hz
        let p = LifFix::new(0.02, 0.002, 0.001);
        let (mut v, mut r) = (S1615::ZERO, 0u8);
        let j = S1615::from_f64(2.0);
        let spikes = (0..10_000)
            .filter(|_| lif_step(&p, j, &mut v, &mut r))
            .count();
        let rate = spikes as f64 / 10.0;
        assert!((rate - 63.04).abs() < 5.0, "rate {rate}");
    }
}
