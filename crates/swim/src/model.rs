//! The robot as data: rigid segments joined in a chain by yaw joints (docs/body.md §2).
//!
//! # Frames and signs
//! * World: x, y in the swimming plane, z up (out of the plane, towards the viewer of a top view).
//!   Yaw angles are counter-clockwise about +z.
//! * Segment frame: origin at the segment's *front* joint (for the head, at the published
//!   `body_module_0` link origin), **+x pointing towards the head** (forward), +y to the robot's
//!   left. A straight robot with heading ψ has every segment at yaw ψ.
//! * Joint k joins segment k (parent, head side) and segment k + 1 (child, tail side). Its angle is
//!   q_k = s_k (yaw_{k+1} − yaw_k), s_k = +1 for axis (0, 0, 1) and −1 for (0, 0, −1). With the
//!   default axis +z a **positive joint angle rotates the tail-side segment counter-clockwise**,
//!   i.e. swings the tail to the robot's right (−y for a robot heading +x).
//! * The published model lays the robot out along +x with the head at low x (it swims towards −x)
//!   and link frames pointing tail-wards. This crate's frames are the published ones rotated by π
//!   about z, which keeps every joint angle and its sign unchanged (Gazebo's q = child − parent
//!   about +z): a target that drives the published robot drives this one the same way. The
//!   published link yaw of a segment is this crate's yaw − π; so the published heading sensor
//!   (quaternion z of `body_module_0`) is sin((ψ_head − π)/2), ≈ 0 for a robot started with
//!   [`crate::InitialPose::published`].

use serde::{Deserialize, Serialize};

use crate::drag::SegmentDrag;
use crate::error::{check_finite2, check_non_negative, check_positive, check_range, SwimError};

/// One rigid segment of the body.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Segment {
    /// Name used in errors and outputs.
    pub name: String,
    /// Mass (kg).
    pub mass_kg: f64,
    /// Centre of gravity in the segment frame (m).
    pub cog_m: [f64; 2],
    /// Moment of inertia about the vertical axis through the CoG (kg·m²).
    pub inertia_kg_m2: f64,
    /// Length along the body axis (m); the segment is drawn from x = 0 back to x = −length.
    pub length_m: f64,
    /// Width across the body axis (m), for drawing.
    pub width_m: f64,
    /// Hydrodynamic drag of this segment (default: the published λ∥ = 1, λ⊥ = 250 N·s²/m²).
    #[serde(default)]
    pub drag: SegmentDrag,
}

impl Segment {
    /// Corners of the drawn rectangle in the segment frame (m): x from 0 back to −length, y ±width/2.
    pub fn outline_m(&self) -> [[f64; 2]; 4] {
        let (l, w) = (self.length_m, 0.5 * self.width_m);
        [[0.0, w], [0.0, -w], [-l, -w], [-l, w]]
    }
}

fn default_axis() -> [f64; 3] {
    [0.0, 0.0, 1.0]
}
fn default_limits() -> [f64; 2] {
    [-std::f64::consts::PI, std::f64::consts::PI]
}
fn default_effort() -> f64 {
    1e10
}

/// One revolute (yaw) joint between segment k (parent) and k + 1 (child).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Joint {
    /// Name used in errors and outputs.
    pub name: String,
    /// Joint position in the parent (head-side) segment frame (m).
    pub parent_anchor_m: [f64; 2],
    /// Joint position in the child (tail-side) segment frame (m).
    pub child_anchor_m: [f64; 2],
    /// Rotation axis; the motion is planar so it must be (0, 0, 1) or (0, 0, −1) (sets the sign of q).
    #[serde(default = "default_axis")]
    pub axis: [f64; 3],
    /// Proportional gain Kp of the PD law (N·m/rad).
    pub kp_nm_per_rad: f64,
    /// Derivative gain Kd of the PD law (N·m·s/rad).
    pub kd_nms_per_rad: f64,
    /// Lower and upper joint-angle limits (rad); [−π, π] (the published value) means none.
    #[serde(default = "default_limits")]
    pub limits_rad: [f64; 2],
    /// Largest torque magnitude the joint can apply (N·m); the published effort limit is 1e10.
    #[serde(default = "default_effort")]
    pub effort_limit_nm: f64,
}

impl Joint {
    /// Sign s of the joint angle: +1 for axis +z, −1 for axis −z.
    pub fn axis_sign(&self) -> f64 {
        if self.axis[2] < 0.0 {
            -1.0
        } else {
            1.0
        }
    }
}

/// The whole robot: segments head to tail and the joints between them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotModel {
    /// Model name.
    pub name: String,
    /// Segments from head (index 0) to tail.
    pub segments: Vec<Segment>,
    /// Joints from head (index 0, between segments 0 and 1) to tail; `segments.len() − 1` of them.
    pub joints: Vec<Joint>,
}

impl Default for RobotModel {
    fn default() -> Self {
        RobotModel::published()
    }
}

/// Raw link data of the published `amphibot8_joints.sdf` (docs/body.md §2), planar part.
pub mod published {
    /// Spacing of modules and joints along the body (m).
    pub const PITCH_M: f64 = 0.0975;
    /// `body_module_i` mass (kg).
    pub const MODULE_MASS_KG: f64 = 0.214;
    /// `body_module_i` CoG in its link frame, x tail-wards (m).
    pub const MODULE_COG_M: [f64; 2] = [0.029596198, 3.2923e-5];
    /// `body_module_i` izz about its CoG (kg·m²).
    pub const MODULE_IZZ: f64 = 2.27506e-4;
    /// `body_connector_i` mass (kg).
    pub const CONNECTOR_MASS_KG: f64 = 0.02;
    /// `body_connector_i` CoG in its link frame (same origin as module i) (m).
    pub const CONNECTOR_COG_M: [f64; 2] = [0.0870838, 9.8547e-6];
    /// `body_connector_i` izz about its CoG (kg·m²).
    pub const CONNECTOR_IZZ: f64 = 2.13334e-6;
    /// `tail` mass (kg).
    pub const TAIL_MASS_KG: f64 = 0.018;
    /// `tail` link origin relative to `body_module_8` (m).
    pub const TAIL_ORIGIN_M: f64 = 0.0975;
    /// `tail` CoG in its link frame (m).
    pub const TAIL_COG_M: [f64; 2] = [0.0270421, -0.00186525];
    /// `tail` izz about its CoG (kg·m²).
    pub const TAIL_IZZ: f64 = 1.34154e-5;
    /// `eyes` mass (kg).
    pub const EYES_MASS_KG: f64 = 0.01;
    /// `eyes` link origin relative to `body_module_0` (m).
    pub const EYES_ORIGIN_M: f64 = 0.0975;
    /// `eyes` CoG in its link frame (m).
    pub const EYES_COG_M: [f64; 2] = [-0.0973152, 3.3231e-5];
    /// `eyes` izz about its CoG (kg·m²).
    pub const EYES_IZZ: f64 = 2.13655e-6;
    /// Module width from the mesh (m).
    pub const MODULE_WIDTH_M: f64 = 0.048;
    /// Length given to the tail segment (module + tail fin, estimated from the tail CoG; m).
    pub const TAIL_SEGMENT_LENGTH_M: f64 = 0.15;
    /// PD proportional gain of joint 0, the head joint (N·m/rad).
    pub const KP_HEAD: f64 = 5.0;
    /// PD proportional gain of joints 1–7 (N·m/rad).
    pub const KP: f64 = 10.0;
    /// PD derivative gain of every joint (N·m·s/rad).
    pub const KD: f64 = 0.05;
}

/// Merges point-like links (mass kg, CoG m in the published link frame, izz kg·m²) into one rigid
/// segment; returns (mass, CoG, izz about the merged CoG) by the parallel-axis theorem.
fn merge(links: &[(f64, [f64; 2], f64)]) -> (f64, [f64; 2], f64) {
    let m: f64 = links.iter().map(|l| l.0).sum();
    let cx = links.iter().map(|l| l.0 * l.1[0]).sum::<f64>() / m;
    let cy = links.iter().map(|l| l.0 * l.1[1]).sum::<f64>() / m;
    let izz = links
        .iter()
        .map(|&(mi, [x, y], i)| i + mi * ((x - cx).powi(2) + (y - cy).powi(2)))
        .sum();
    (m, [cx, cy], izz)
}

impl RobotModel {
    /// The published 9-segment, 8-joint AmphiBot-like robot (docs/body.md §2): fixed links
    /// merged into segments (head = module 0 + connector 0 + eyes, 0.244 kg; 1–7 = module +
    /// connector, 0.234 kg; tail = module 8 + tail, 0.232 kg), joints 0.0975 m apart, Kp 5 (head
    /// joint) / 10, Kd 0.05, drag λ∥ = 1, λ⊥ = 250 at each segment's CoG.
    pub fn published() -> Self {
        use published::*;
        let n = 9;
        let mut segments = Vec::with_capacity(n);
        for i in 0..n {
            let mut links = vec![(MODULE_MASS_KG, MODULE_COG_M, MODULE_IZZ)];
            if i < n - 1 {
                links.push((CONNECTOR_MASS_KG, CONNECTOR_COG_M, CONNECTOR_IZZ));
            }
            if i == 0 {
                links.push((
                    EYES_MASS_KG,
                    [EYES_ORIGIN_M + EYES_COG_M[0], EYES_COG_M[1]],
                    EYES_IZZ,
                ));
            }
            if i == n - 1 {
                links.push((
                    TAIL_MASS_KG,
                    [TAIL_ORIGIN_M + TAIL_COG_M[0], TAIL_COG_M[1]],
                    TAIL_IZZ,
                ));
            }
            let (m, c, izz) = merge(&links);
            segments.push(Segment {
                name: if i == 0 {
                    "head".to_string()
                } else if i == n - 1 {
                    "tail".to_string()
                } else {
                    format!("segment_{i}")
                },
                mass_kg: m,
                // Published link frame (x tail-wards) rotated by π: (x, y) → (−x, −y).
                cog_m: [-c[0], -c[1]],
                inertia_kg_m2: izz,
                length_m: if i == n - 1 {
                    TAIL_SEGMENT_LENGTH_M
                } else {
                    PITCH_M
                },
                width_m: MODULE_WIDTH_M,
                drag: SegmentDrag::default(),
            });
        }
        let joints = (0..n - 1)
            .map(|k| Joint {
                name: format!("joint_{k}"),
                parent_anchor_m: [-PITCH_M, 0.0],
                child_anchor_m: [0.0, 0.0],
                axis: default_axis(),
                kp_nm_per_rad: if k == 0 { KP_HEAD } else { KP },
                kd_nms_per_rad: KD,
                limits_rad: default_limits(),
                effort_limit_nm: default_effort(),
            })
            .collect();
        RobotModel {
            name: "amphibot8_joints".to_string(),
            segments,
            joints,
        }
    }

    /// Total mass (kg).
    pub fn total_mass_kg(&self) -> f64 {
        self.segments.iter().map(|s| s.mass_kg).sum()
    }

    /// Body length, the sum of the segment lengths (m).
    pub fn body_length_m(&self) -> f64 {
        self.segments.iter().map(|s| s.length_m).sum()
    }

    /// Number of joints.
    pub fn n_joints(&self) -> usize {
        self.joints.len()
    }

    /// Checks every value; the error names the field (`segments[3].mass_kg`, …) and allowed range.
    pub fn validate(&self) -> Result<(), SwimError> {
        if self.segments.len() < 2 || self.segments.len() > 256 {
            return Err(SwimError::invalid(
                "segments",
                format!("{} segments", self.segments.len()),
                "2 to 256 segments",
            ));
        }
        if self.joints.len() + 1 != self.segments.len() {
            return Err(SwimError::invalid(
                "joints",
                format!("{} joints", self.joints.len()),
                format!(
                    "exactly segments.len() − 1 = {} joints (a head-to-tail chain)",
                    self.segments.len() - 1
                ),
            ));
        }
        for (i, s) in self.segments.iter().enumerate() {
            let f = |k: &str| format!("segments[{i}].{k}");
            check_range(&f("mass_kg"), s.mass_kg, 1e-6, 1e4)?;
            check_finite2(&f("cog_m"), s.cog_m)?;
            check_range(&f("inertia_kg_m2"), s.inertia_kg_m2, 1e-12, 1e4)?;
            check_positive(&f("length_m"), s.length_m)?;
            check_non_negative(&f("width_m"), s.width_m)?;
            s.drag.parallel.resolve(&f("drag.parallel"))?;
            s.drag.perpendicular.resolve(&f("drag.perpendicular"))?;
            if let Some(p) = s.drag.point_m {
                check_finite2(&f("drag.point_m"), p)?;
            }
        }
        for (k, j) in self.joints.iter().enumerate() {
            let f = |x: &str| format!("joints[{k}].{x}");
            check_finite2(&f("parent_anchor_m"), j.parent_anchor_m)?;
            check_finite2(&f("child_anchor_m"), j.child_anchor_m)?;
            let a = j.axis;
            if !(a[0] == 0.0 && a[1] == 0.0 && (a[2] == 1.0 || a[2] == -1.0)) {
                return Err(SwimError::invalid(
                    f("axis"),
                    format!("{a:?}"),
                    "[0, 0, 1] or [0, 0, -1] (the motion is planar: yaw joints only)",
                ));
            }
            check_range(&f("kp_nm_per_rad"), j.kp_nm_per_rad, 0.0, 1e6)?;
            check_range(&f("kd_nms_per_rad"), j.kd_nms_per_rad, 0.0, 1e6)?;
            let pi = std::f64::consts::PI;
            check_range(&f("limits_rad[0]"), j.limits_rad[0], -pi, 0.0)?;
            check_range(&f("limits_rad[1]"), j.limits_rad[1], 0.0, pi)?;
            check_positive(&f("effort_limit_nm"), j.effort_limit_nm)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn published_masses_match_the_reference_note() {
        let m = RobotModel::published();
        m.validate().unwrap();
        let masses: Vec<f64> = m.segments.iter().map(|s| s.mass_kg).collect();
        assert!((masses[0] - 0.244).abs() < 1e-12);
        for &mi in &masses[1..8] {
            assert!((mi - 0.234).abs() < 1e-12);
        }
        assert!((masses[8] - 0.232).abs() < 1e-12);
        assert!((m.total_mass_kg() - 2.114).abs() < 1e-12);
        assert_eq!(m.n_joints(), 8);
        assert_eq!(m.joints[0].kp_nm_per_rad, 5.0);
        assert_eq!(m.joints[7].kp_nm_per_rad, 10.0);
    }

    #[test]
    fn merged_cog_and_inertia_follow_the_parallel_axis_theorem() {
        // Segment 1: module 0.214 kg at x = 0.029596, connector 0.02 kg at x = 0.0870838 (tail-wards).
        let m = RobotModel::published();
        let s = &m.segments[1];
        let cx = (0.214 * 0.029596198 + 0.02 * 0.0870838) / 0.234;
        assert!((s.cog_m[0] + cx).abs() < 1e-12, "{:?}", s.cog_m);
        let izz = 2.27506e-4
            + 2.13334e-6
            + 0.214 * (0.029596198 - cx).powi(2)
            + 0.02 * (0.0870838 - cx).powi(2);
        // y offsets are ~1e-5 m and add < 1e-10 kg·m².
        assert!(
            (s.inertia_kg_m2 - izz).abs() < 1e-9,
            "{} vs {izz}",
            s.inertia_kg_m2
        );
    }

    #[test]
    fn validation_names_the_field_and_range() {
        let mut m = RobotModel::published();
        m.segments[3].mass_kg = -1.0;
        let e = m.validate().unwrap_err().to_string();
        assert!(
            e.contains("segments[3].mass_kg") && e.contains("[0.000001, 10000]"),
            "{e}"
        );

        let mut m = RobotModel::published();
        m.joints[2].axis = [1.0, 0.0, 0.0];
        let e = m.validate().unwrap_err().to_string();
        assert!(e.contains("joints[2].axis"), "{e}");

        let mut m = RobotModel::published();
        m.joints.pop();
        let e = m.validate().unwrap_err().to_string();
        assert!(e.contains("joints") && e.contains("8 joints"), "{e}");

        let mut m = RobotModel::published();
        m.joints[0].kd_nms_per_rad = f64::NAN;
        assert!(m
            .validate()
            .unwrap_err()
            .to_string()
            .contains("joints[0].kd_nms_per_rad"));
    }
}
