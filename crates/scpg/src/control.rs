//! The heading controller (docs/closed_loop.md §3, paper §2.4.1 eqs. 14–15).
//!
//! R_z is the head yaw averaged over the last `window_s` (the published plugin's 501-sample deque,
//! docs/closed_loop.md §3, but on the yaw angle in radians instead of the quaternion z). With
//! the heading error e = R_z − R_z,target (rad):
//!
//! ```text
//! d_right = d_right0 + CF·|e|   if e ≥ 0 (turned counter-clockwise, i.e. to its left), else d_right0
//! d_left  = d_left0  + CF·|e|   if e ≤ 0 (turned clockwise, to its right),             else d_left0
//! ```
//!
//! then both are clamped to [d_low, d_high] (outside it the oscillators stop).
//!
//! # Sign convention (measured, see the tests and `tests/scenarios.rs`)
//! With the `paper` preset a higher right drive makes Ψ's mean positive (Ψ = α(x̂_R − x̂_L)), and
//! a positive joint offset turns the `swim` robot **clockwise** (yaw decreasing). So raising the
//! right drive steers clockwise, towards a target that lies clockwise of the heading. This is the
//! paper's prose ("when the robot turns left … the right drive increases"); the paper's printed
//! inequalities have the opposite sign because its R_z is measured in Gazebo's frame, in which the
//! published robot swims towards −x. Yaw is unwrapped, so the error is not wrapped either: a robot
//! that has turned a full circle is 360° off.

use cpg::{DriveMap, Drives};
use std::collections::VecDeque;

/// Heading controller state: the yaw window and its running sum.
#[derive(Debug, Clone)]
pub struct HeadingController {
    cf_per_rad: f64,
    target_rad: f64,
    window_len: usize,
    start_s: f64,
    yaws: VecDeque<f64>,
    sum: f64,
    d_low: f64,
    d_high: f64,
}

impl HeadingController {
    /// A controller with correction factor `cf_per_rad` (1/rad), target heading (rad), averaging
    /// window (s) at step dt (s), acting from `start_s` (s), clamping to the drive map's range.
    pub fn new(
        cf_per_rad: f64,
        target_rad: f64,
        window_s: f64,
        dt_s: f64,
        start_s: f64,
        drive: &DriveMap,
    ) -> Self {
        let window_len = ((window_s / dt_s).round() as usize).max(1);
        HeadingController {
            cf_per_rad,
            target_rad,
            window_len,
            start_s,
            yaws: VecDeque::with_capacity(window_len + 1),
            sum: 0.0,
            d_low: drive.d_low,
            d_high: drive.d_high,
        }
    }

    /// Push the head yaw (rad) measured after a step.
    pub fn observe(&mut self, head_yaw_rad: f64) {
        self.yaws.push_back(head_yaw_rad);
        self.sum += head_yaw_rad;
        if self.yaws.len() > self.window_len {
            let old = self.yaws.pop_front().unwrap_or(0.0);
            self.sum -= old;
        }
    }

    /// R_z: the yaw averaged over the window (rad); the target when nothing was observed yet.
    pub fn averaged_yaw_rad(&self) -> f64 {
        if self.yaws.is_empty() {
            self.target_rad
        } else {
            self.sum / self.yaws.len() as f64
        }
    }

    /// e = R_z − R_z,target (rad).
    pub fn heading_error_rad(&self) -> f64 {
        self.averaged_yaw_rad() - self.target_rad
    }

    /// The target heading (rad).
    pub fn target_rad(&self) -> f64 {
        self.target_rad
    }

    /// Set the target heading (rad) from the next command on (a live run's dial).
    pub fn set_target_rad(&mut self, target_rad: f64) {
        self.target_rad = target_rad;
    }

    /// Drives to command at time t (s) given the baseline (scheduled) drives, eqs. 14–15 + clamp.
    /// Before `start_s` the baseline passes through (clamped only if `enabled`).
    pub fn command(&self, baseline: Drives, t_s: f64, enabled: bool) -> Drives {
        if !enabled {
            return baseline;
        }
        let mut d = baseline;
        if t_s >= self.start_s {
            let e = self.heading_error_rad();
            let c = self.cf_per_rad * e.abs();
            if e >= 0.0 {
                d.right += c;
            }
            if e <= 0.0 {
                d.left += c;
            }
        }
        Drives::new(
            d.left.clamp(self.d_low, self.d_high),
            d.right.clamp(self.d_low, self.d_high),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ctl() -> HeadingController {
        HeadingController::new(10.0, 0.0, 0.5, 0.001, 0.0, &DriveMap::default())
    }

    #[test]
    fn window_is_a_moving_average_of_the_last_half_second() {
        let mut c = ctl();
        for _ in 0..500 {
            c.observe(1.0);
        }
        assert!((c.averaged_yaw_rad() - 1.0).abs() < 1e-12);
        for _ in 0..250 {
            c.observe(0.0);
        }
        assert!((c.averaged_yaw_rad() - 0.5).abs() < 1e-12);
        for _ in 0..250 {
            c.observe(0.0);
        }
        assert!(c.averaged_yaw_rad().abs() < 1e-12);
    }

    #[test]
    fn raises_the_side_that_turns_back_and_clamps() {
        let mut c = ctl();
        for _ in 0..500 {
            c.observe(0.05); // turned counter-clockwise by 0.05 rad
        }
        let d = c.command(Drives::both(3.0), 1.0, true);
        assert!((d.right - 3.5).abs() < 1e-9 && d.left == 3.0, "{d:?}");
        let mut c = ctl();
        for _ in 0..500 {
            c.observe(-0.5);
        }
        let d = c.command(Drives::both(3.0), 1.0, true);
        assert_eq!(d, Drives::new(5.0, 3.0)); // 3 + 5 clamped to d_high = 5
        assert_eq!(c.command(Drives::both(0.5), 1.0, false), Drives::both(0.5));
        let c = HeadingController::new(10.0, 0.0, 0.5, 0.001, 2.0, &DriveMap::default());
        assert_eq!(
            c.command(Drives::new(0.2, 7.0), 1.0, true),
            Drives::new(1.0, 5.0)
        );
    }
}
