//! Joint PD control with Gazebo `common::PID` semantics (docs/body.md §3).
//!
//! ```text
//!     e_k  = q_k − q_target,k                       (rad)
//!     ė_k  = (e_k − e_{k−1}) / Δt,   e_{−1} = 0      (rad/s; the derivative is taken on the error)
//!     τ_k  = clamp(−Kp e_k − Kd ė_k, ±τ_max)         (N·m)
//! ```
//!
//! Ki = 0 (the published gains), so there is no integral term. Because the derivative acts on the
//! error, a jump of the target gives a one-step derivative kick, exactly as in Gazebo.

use crate::model::Joint;

/// PD state of all joints of a robot (struct of arrays, no allocation after construction).
#[derive(Clone, Debug)]
pub struct PdBank {
    kp: Vec<f64>,
    kd: Vec<f64>,
    effort: Vec<f64>,
    last_error: Vec<f64>,
}

impl PdBank {
    /// A bank with the gains Kp (N·m/rad), Kd (N·m·s/rad) and effort limits (N·m) of `joints`.
    pub fn from_joints(joints: &[Joint]) -> Self {
        PdBank::new(
            joints.iter().map(|j| j.kp_nm_per_rad).collect(),
            joints.iter().map(|j| j.kd_nms_per_rad).collect(),
            joints.iter().map(|j| j.effort_limit_nm).collect(),
        )
    }

    fn new(kp: Vec<f64>, kd: Vec<f64>, effort: Vec<f64>) -> Self {
        let n = kp.len();
        PdBank {
            kp,
            kd,
            effort,
            last_error: vec![0.0; n],
        }
    }

    /// Number of joints.
    pub fn len(&self) -> usize {
        self.kp.len()
    }

    /// Whether the bank has no joints.
    pub fn is_empty(&self) -> bool {
        self.kp.is_empty()
    }

    /// Forgets the previous error (the next derivative uses e_{k−1} = 0, as on Gazebo's first step).
    pub fn reset(&mut self) {
        self.last_error.iter_mut().for_each(|e| *e = 0.0);
    }

    /// Computes the torques (N·m) into `tau` from joint angles `q` and targets `target` (rad) for a
    /// step of `dt` seconds, and remembers the errors for the next derivative.
    #[inline]
    /// All three slices must hold [`PdBank::len`] values; extra entries are ignored.
    pub fn update(&mut self, q: &[f64], target: &[f64], dt: f64, tau: &mut [f64]) {
        let inv_dt = 1.0 / dt;
        let n = self.kp.len().min(q.len()).min(target.len()).min(tau.len());
        for i in 0..n {
            let e = q[i] - target[i];
            let de = (e - self.last_error[i]) * inv_dt;
            self.last_error[i] = e;
            let t = -self.kp[i] * e - self.kd[i] * de;
            tau[i] = t.clamp(-self.effort[i], self.effort[i]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gazebo_semantics_first_step_and_derivative_on_error() {
        let mut pd = PdBank::new(vec![10.0], vec![0.05], vec![1e10]);
        let mut tau = [0.0];
        // First step: e = 0.1 − 0 = 0.1, e_last = 0 → τ = −10·0.1 − 0.05·0.1/0.001 = −1 − 5 = −6.
        pd.update(&[0.1], &[0.0], 1e-3, &mut tau);
        assert!((tau[0] + 6.0).abs() < 1e-12, "{tau:?}");
        // Same error again: derivative zero → τ = −1.
        pd.update(&[0.1], &[0.0], 1e-3, &mut tau);
        assert!((tau[0] + 1.0).abs() < 1e-12, "{tau:?}");
        // Target moves by +0.01 with q fixed: e drops by 0.01 → ė = −10 rad/s → τ = −0.9 + 0.5.
        pd.update(&[0.1], &[0.01], 1e-3, &mut tau);
        assert!((tau[0] - (-0.9 + 0.5)).abs() < 1e-12, "{tau:?}");
    }

    #[test]
    fn effort_limit_clamps() {
        let mut pd = PdBank::new(vec![10.0], vec![0.0], vec![0.5]);
        let mut tau = [0.0];
        pd.update(&[1.0], &[0.0], 1e-3, &mut tau);
        assert_eq!(tau[0], -0.5);
    }
}
