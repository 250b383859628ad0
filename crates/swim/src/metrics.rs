//! Recording of per-step sensors and swim metrics over a time window (docs/body.md §8).
//!
//! Definitions, over the samples with `from_s ≤ t ≤ to_s` (ψ = unwrapped head yaw, c = centre of
//! mass, h = head CoG, ψ₀ and c₀ = the first recorded sample, normally the initial pose):
//! * heading ψ̄ = mean of ψ over the window; ê = (cos ψ̄, sin ψ̄), n̂ = (−sin ψ̄, cos ψ̄);
//! * forward speed = (c(to) − c(from))·ê / (to − from) (m/s), and divided by the body length (BL/s);
//! * turn rate = least-squares slope of ψ(t) (deg/s); path curvature = turn rate / forward speed (1/m);
//! * heading drift = (ψ̄ − ψ₀) / (t̄ − t₀), t̄ the window's mid time: mean rate at which the heading has
//!   left the initial one (deg/s);
//! * lateral drift = (c(to) − c₀)·n̂₀, n̂₀ the normal of ψ₀: how far the robot is off its initial
//!   course line (m, positive to the left);
//! * lateral head amplitude = peak-to-peak of (h − c)·n̂, the head's sideways excursion about the
//!   centre of mass across the mean heading (m);
//! * mean power = mean of Σ τ q̇ (W); mean positive power = mean of Σ max(τ q̇, 0) per joint (W);
//! * cost of transport = mean power / (m g v), g = 9.81 m/s², v = forward speed (dimensionless;
//!   `None` when v ≤ 0);
//! * joint amplitude = (max − min)/2 of each joint angle, joint mean = its mean (rad).

use serde::{Deserialize, Serialize};

use crate::error::SwimError;
use crate::model::RobotModel;
use crate::sensors::Sensors;

/// Standard gravity used by the cost of transport (m/s²).
pub const GRAVITY_MPS2: f64 = 9.81;

/// Time series of the sensors that the metrics need, one sample per [`Recording::record`] call.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Recording {
    /// Number of joints per sample.
    pub n_joints: usize,
    /// Robot mass (kg).
    pub total_mass_kg: f64,
    /// Robot body length (m).
    pub body_length_m: f64,
    /// Sample times (s).
    pub time_s: Vec<f64>,
    /// Head CoG positions (m).
    pub head_position_m: Vec<[f64; 2]>,
    /// Unwrapped head yaw (rad).
    pub head_yaw_rad: Vec<f64>,
    /// Centre-of-mass positions (m).
    pub com_position_m: Vec<[f64; 2]>,
    /// Joint angles, `n_joints` per sample, sample-major (rad).
    pub joint_angles_rad: Vec<f64>,
    /// Joint torques, `n_joints` per sample, sample-major (N·m).
    pub joint_torques_nm: Vec<f64>,
    /// Joint velocities, `n_joints` per sample, sample-major (rad/s).
    pub joint_velocities_rad_s: Vec<f64>,
    /// Σ τ q̇ per sample (W).
    pub mechanical_power_w: Vec<f64>,
}

/// Swim metrics over one time window; see the module docs for the definitions.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SwimMetrics {
    /// Window start (s).
    pub from_s: f64,
    /// Window end (s).
    pub to_s: f64,
    /// Forward speed along the mean heading (m/s).
    pub forward_speed_mps: f64,
    /// Forward speed in body lengths per second (BL/s).
    pub forward_speed_bl_s: f64,
    /// Body length used for BL/s (m).
    pub body_length_m: f64,
    /// Mean heading over the window (deg, 0 = world +x, counter-clockwise positive).
    pub heading_deg: f64,
    /// Mean rate at which the heading left the initial heading (deg/s).
    pub heading_drift_deg_s: f64,
    /// Least-squares rate of change of the heading over the window (deg/s).
    pub turn_rate_deg_s: f64,
    /// Path curvature = turn rate / forward speed (1/m); `None` when the speed is ~0.
    pub path_curvature_per_m: Option<f64>,
    /// Offset of the centre of mass from the initial course line at the window end (m, + = left).
    pub lateral_drift_m: f64,
    /// Peak-to-peak sideways excursion of the head about the centre of mass (m).
    pub lateral_head_amp_m: f64,
    /// Mean mechanical power Σ τ q̇ (W).
    pub mean_power_w: f64,
    /// Mean of the positive part of each joint's power (W).
    pub mean_positive_power_w: f64,
    /// Mean power / (m g v) (dimensionless); `None` when v ≤ 0.
    pub cost_of_transport: Option<f64>,
    /// Half the peak-to-peak excursion of each joint angle (rad).
    pub joint_amplitude_rad: Vec<f64>,
    /// Mean of each joint angle (rad).
    pub joint_mean_rad: Vec<f64>,
}

/// Least-squares slope of y against t.
fn slope(t: &[f64], y: impl Iterator<Item = f64> + Clone) -> f64 {
    let n = t.len() as f64;
    let tm = t.iter().sum::<f64>() / n;
    let ym = y.clone().sum::<f64>() / n;
    let mut num = 0.0;
    let mut den = 0.0;
    for (ti, yi) in t.iter().zip(y) {
        num += (ti - tm) * (yi - ym);
        den += (ti - tm) * (ti - tm);
    }
    if den > 0.0 {
        num / den
    } else {
        0.0
    }
}

impl Recording {
    /// An empty recording for `model`, with room for `capacity` samples (no reallocation below it).
    pub fn new(model: &RobotModel, capacity: usize) -> Self {
        let nj = model.n_joints();
        Recording {
            n_joints: nj,
            total_mass_kg: model.total_mass_kg(),
            body_length_m: model.body_length_m(),
            time_s: Vec::with_capacity(capacity),
            head_position_m: Vec::with_capacity(capacity),
            head_yaw_rad: Vec::with_capacity(capacity),
            com_position_m: Vec::with_capacity(capacity),
            joint_angles_rad: Vec::with_capacity(capacity * nj),
            joint_torques_nm: Vec::with_capacity(capacity * nj),
            joint_velocities_rad_s: Vec::with_capacity(capacity * nj),
            mechanical_power_w: Vec::with_capacity(capacity),
        }
    }

    /// Appends one sample. Record the sensors of the freshly built body first, so that the
    /// initial heading and position are known to the metrics.
    pub fn record(&mut self, s: &Sensors) {
        self.time_s.push(s.time_s);
        self.head_position_m.push(s.head_position_m);
        self.head_yaw_rad.push(s.head_yaw_rad);
        self.com_position_m.push(s.com_position_m);
        self.joint_angles_rad
            .extend_from_slice(&s.joint_angles_rad[..self.n_joints]);
        self.joint_torques_nm
            .extend_from_slice(&s.joint_torques_nm[..self.n_joints]);
        self.joint_velocities_rad_s
            .extend_from_slice(&s.joint_velocities_rad_s[..self.n_joints]);
        self.mechanical_power_w.push(s.mechanical_power_w);
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.time_s.len()
    }

    /// Whether nothing has been recorded.
    pub fn is_empty(&self) -> bool {
        self.time_s.is_empty()
    }

    /// Joint angles of sample `i` (rad).
    pub fn joint_angles(&self, i: usize) -> &[f64] {
        &self.joint_angles_rad[i * self.n_joints..(i + 1) * self.n_joints]
    }

    /// Swim metrics over the samples with `from_s ≤ t ≤ to_s`.
    pub fn metrics(&self, from_s: f64, to_s: f64) -> Result<SwimMetrics, SwimError> {
        let lo = self.time_s.partition_point(|&t| t < from_s);
        let hi = self.time_s.partition_point(|&t| t <= to_s);
        let count = hi.saturating_sub(lo);
        if count < 3 || !(from_s.is_finite() && to_s.is_finite()) {
            return Err(SwimError::EmptyWindow {
                from_s,
                to_s,
                samples: count,
                needed: 3,
            });
        }
        let t = &self.time_s[lo..hi];
        let (t0w, t1w) = (t[0], t[count - 1]);
        let dur = t1w - t0w;
        let yaw = &self.head_yaw_rad[lo..hi];
        let heading = yaw.iter().sum::<f64>() / count as f64;
        let (hs, hc) = heading.sin_cos();
        let c0 = self.com_position_m[lo];
        let c1 = self.com_position_m[hi - 1];
        let forward = ((c1[0] - c0[0]) * hc + (c1[1] - c0[1]) * hs) / dur;
        let turn = slope(t, yaw.iter().copied());
        let t_mid = 0.5 * (t0w + t1w);
        let psi0 = self.head_yaw_rad[0];
        let drift = if t_mid > self.time_s[0] {
            (heading - psi0) / (t_mid - self.time_s[0])
        } else {
            0.0
        };
        let (s0, c0h) = psi0.sin_cos();
        let cstart = self.com_position_m[0];
        let lateral_drift = -(c1[0] - cstart[0]) * s0 + (c1[1] - cstart[1]) * c0h;
        let (mut dmin, mut dmax) = (f64::INFINITY, f64::NEG_INFINITY);
        for (h, c) in self.head_position_m[lo..hi]
            .iter()
            .zip(&self.com_position_m[lo..hi])
        {
            let d = -(h[0] - c[0]) * hs + (h[1] - c[1]) * hc;
            dmin = dmin.min(d);
            dmax = dmax.max(d);
        }
        let power = &self.mechanical_power_w[lo..hi];
        let mean_power = power.iter().sum::<f64>() / count as f64;
        let nj = self.n_joints;
        let mut pos_power = 0.0;
        for i in lo..hi {
            for j in 0..nj {
                let p = self.joint_torques_nm[i * nj + j] * self.joint_velocities_rad_s[i * nj + j];
                pos_power += p.max(0.0);
            }
        }
        let mean_pos_power = pos_power / count as f64;
        let mut amp = vec![0.0; nj];
        let mut mean = vec![0.0; nj];
        for j in 0..nj {
            let (mut mn, mut mx, mut sm) = (f64::INFINITY, f64::NEG_INFINITY, 0.0);
            for i in lo..hi {
                let q = self.joint_angles_rad[i * nj + j];
                mn = mn.min(q);
                mx = mx.max(q);
                sm += q;
            }
            amp[j] = 0.5 * (mx - mn);
            mean[j] = sm / count as f64;
        }
        let deg = 180.0 / std::f64::consts::PI;
        Ok(SwimMetrics {
            from_s: t0w,
            to_s: t1w,
            forward_speed_mps: forward,
            forward_speed_bl_s: forward / self.body_length_m,
            body_length_m: self.body_length_m,
            heading_deg: heading * deg,
            heading_drift_deg_s: drift * deg,
            turn_rate_deg_s: turn * deg,
            path_curvature_per_m: (forward.abs() > 1e-9).then(|| turn / forward),
            lateral_drift_m: lateral_drift,
            lateral_head_amp_m: dmax - dmin,
            mean_power_w: mean_power,
            mean_positive_power_w: mean_pos_power,
            cost_of_transport: (forward > 0.0)
                .then(|| mean_power / (self.total_mass_kg * GRAVITY_MPS2 * forward)),
            joint_amplitude_rad: amp,
            joint_mean_rad: mean,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A synthetic recording: COM moving at 0.3 m/s along heading 30°, head swaying ±0.05 m
    /// laterally at 1 Hz, heading turning at 2°/s, joints ±0.2 rad about 0.1 rad, power 1 + sin.
    #[test]
    fn metrics_of_a_synthetic_track_match_their_definitions() {
        let model = RobotModel::published();
        let mut rec = Recording::new(&model, 10_001);
        let psi0 = 30f64.to_radians();
        let rate = 2f64.to_radians();
        let mut s = Sensors::zeros(9);
        for i in 0..=10_000 {
            let t = i as f64 * 1e-3;
            // Heading oscillates ±5° at 1 Hz on top of the slow turn; the course stays along psi0.
            let psi = psi0 + rate * t + 5f64.to_radians() * (std::f64::consts::TAU * t).sin();
            let (sn, cs) = psi0.sin_cos();
            let along = 0.3 * t;
            let sway = 0.05 * (std::f64::consts::TAU * t).sin();
            s.time_s = t;
            s.head_yaw_rad = psi;
            s.com_position_m = [along * cs, along * sn];
            s.head_position_m = [along * cs - sway * sn, along * sn + sway * cs];
            for j in 0..8 {
                s.joint_angles_rad[j] = 0.1 + 0.2 * (std::f64::consts::TAU * t - j as f64).sin();
                s.joint_torques_nm[j] = 1.0;
                s.joint_velocities_rad_s[j] = if j == 0 { 1.0 + (7.0 * t).sin() } else { 0.0 };
            }
            s.mechanical_power_w = 1.0 + (7.0 * t).sin();
            rec.record(&s);
        }
        let m = rec.metrics(5.0, 10.0).unwrap();
        // Mean heading = ψ0 + rate·7.5 s (the ±5° wobble averages out over whole periods).
        let hd = 30.0 + 2.0 * 7.5;
        assert!((m.heading_deg - hd).abs() < 0.01, "{}", m.heading_deg);
        // LS slope of 5° sin(2πt) over [5, 10] s: 5·∫(t−7.5) sin(2πt) dt / ∫(t−7.5)² dt
        // = 5·(−5/2π)/(125/12) deg/s.
        let wobble = 5.0 * (-5.0 / std::f64::consts::TAU) / (125.0 / 12.0);
        assert!(
            (m.turn_rate_deg_s - (2.0 + wobble)).abs() < 0.01,
            "{}",
            m.turn_rate_deg_s
        );
        assert!((m.heading_drift_deg_s - (hd - 30.0) / 7.5).abs() < 0.01);
        // Course is along ψ0, the mean heading is 15° off it: projected speed 0.3 cos 15°.
        let v = 0.3 * 15f64.to_radians().cos();
        assert!(
            (m.forward_speed_mps - v).abs() < 1e-6,
            "{}",
            m.forward_speed_mps
        );
        assert!((m.forward_speed_bl_s - v / model.body_length_m()).abs() < 1e-6);
        assert!(m.lateral_drift_m.abs() < 1e-9, "{}", m.lateral_drift_m);
        // Lateral sway ±0.05 m about the COM seen across a 15° tilted axis: peak-to-peak 0.1 cos 15°.
        let amp = 0.1 * 15f64.to_radians().cos();
        assert!(
            (m.lateral_head_amp_m - amp).abs() < 1e-3,
            "{}",
            m.lateral_head_amp_m
        );
        // Mean of 1 + sin 7t over [5, 10] s = 1 + (cos 35 − cos 70)/35; joint 0 carries all of it
        // and it is never negative, so the positive power equals it.
        let p = 1.0 + (35f64.cos() - 70f64.cos()) / 35.0;
        assert!((m.mean_power_w - p).abs() < 1e-3, "{}", m.mean_power_w);
        assert!((m.mean_positive_power_w - p).abs() < 1e-3);
        for j in 0..8 {
            assert!((m.joint_amplitude_rad[j] - 0.2).abs() < 1e-4);
            assert!((m.joint_mean_rad[j] - 0.1).abs() < 1e-3);
        }
        let cot = m.mean_power_w / (model.total_mass_kg() * GRAVITY_MPS2 * v);
        assert!((m.cost_of_transport.unwrap() - cot).abs() < 1e-9);
        assert!(rec.metrics(20.0, 30.0).is_err());
    }
}
