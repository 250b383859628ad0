//! The simulated body: the robot model built into a Rapier 2-D world, stepped in closed loop.
//!
//! One call of [`Body::step`] is one physics step of Δt (default 1 ms):
//! 1. the targets handed in at the *previous* call become active (one step of latency,
//!    docs/body.md §3);
//! 2. PD torques τ_k = −Kp e − Kd ė from the current joint state and the active targets
//!    ([`crate::pd`]), applied as equal and opposite torques on the two segments of each joint;
//! 3. Ekeberg drag on every segment from its velocity relative to the water ([`crate::drag`],
//!    [`crate::water`]), applied at the drag point (default: the CoG); user forces are reset first;
//! 4. one Rapier step (no gravity: the motion is in the horizontal plane);
//! 5. sensors are refreshed and the state is checked: non-finite or out-of-envelope state is an
//!    [`SwimError::Unstable`] naming the segment and the time.
//!
//! The step allocates nothing in this crate's code (all buffers are sized at construction).

use rapier2d_f64::math::{Pose, Vector};
use rapier2d_f64::prelude::*;
use serde::{Deserialize, Serialize};

use crate::drag::DragLaw;
use crate::error::{check_finite2, check_positive, check_range, SwimError};
use crate::model::RobotModel;
use crate::pd::PdBank;
use crate::sensors::Sensors;
use crate::water::WaterField;

/// How the joints are realised in Rapier.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum JointBackend {
    /// Impulse-based joint constraints between free bodies (the default: momentum-conserving to
    /// round-off, anchor gap < 0.5 µm at 4 solver iterations, ~4× faster than multibody).
    #[default]
    Impulse,
    /// Reduced-coordinate multibody joints: the chain cannot come apart, but the centre of mass
    /// drifts by O(Δt) (11 mm in 10 s at 1 ms) when internal torques act.
    Multibody,
}

/// Where the robot starts: straight, at rest.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InitialPose {
    /// Position of the head segment's frame origin (m).
    #[serde(default)]
    pub head_position_m: [f64; 2],
    /// Heading of the head (and of the straight body) about +z, 0 = world +x (rad).
    #[serde(default)]
    pub heading_rad: f64,
}

impl InitialPose {
    /// The published world's start: head module frame at the origin, pointing along world −x
    /// (heading π), body trailing towards +x (docs/body.md §2).
    pub fn published() -> Self {
        InitialPose {
            head_position_m: [0.0, 0.0],
            heading_rad: std::f64::consts::PI,
        }
    }
}

impl Default for InitialPose {
    fn default() -> Self {
        InitialPose {
            head_position_m: [0.0, 0.0],
            heading_rad: 0.0,
        }
    }
}

fn default_max_speed() -> f64 {
    20.0
}
fn default_max_angular_speed() -> f64 {
    1000.0
}
fn default_max_distance() -> f64 {
    1e4
}
fn default_max_joint_gap() -> f64 {
    0.01
}

/// The envelope outside which the state counts as exploded.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StabilityLimits {
    /// Largest allowed speed of any segment's CoG (m/s).
    #[serde(default = "default_max_speed")]
    pub max_speed_mps: f64,
    /// Largest allowed angular speed of any segment (rad/s).
    #[serde(default = "default_max_angular_speed")]
    pub max_angular_speed_rad_s: f64,
    /// Largest allowed distance of any segment from the world origin (m).
    #[serde(default = "default_max_distance")]
    pub max_distance_m: f64,
    /// Largest allowed gap between the two anchors of a joint (m).
    #[serde(default = "default_max_joint_gap")]
    pub max_joint_gap_m: f64,
}

impl Default for StabilityLimits {
    fn default() -> Self {
        StabilityLimits {
            max_speed_mps: default_max_speed(),
            max_angular_speed_rad_s: default_max_angular_speed(),
            max_distance_m: default_max_distance(),
            max_joint_gap_m: default_max_joint_gap(),
        }
    }
}

fn default_dt() -> f64 {
    1e-3
}
fn default_true() -> bool {
    true
}
fn default_iterations() -> usize {
    4
}

/// Numerical and physical settings of a [`Body`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BodyConfig {
    /// Physics step Δt (s); the published world uses 1 ms.
    #[serde(default = "default_dt")]
    pub dt_s: f64,
    /// Whether hydrodynamic drag acts (off: the robot floats in a vacuum plane).
    #[serde(default = "default_true")]
    pub drag_enabled: bool,
    /// How the joints are realised in Rapier.
    #[serde(default)]
    pub joint_backend: JointBackend,
    /// Rapier solver iterations per step (matters for impulse joints only).
    #[serde(default = "default_iterations")]
    pub solver_iterations: usize,
    /// Starting pose.
    #[serde(default)]
    pub initial_pose: InitialPose,
    /// Instability envelope.
    #[serde(default)]
    pub limits: StabilityLimits,
}

impl Default for BodyConfig {
    fn default() -> Self {
        BodyConfig {
            dt_s: default_dt(),
            drag_enabled: true,
            joint_backend: JointBackend::default(),
            solver_iterations: default_iterations(),
            initial_pose: InitialPose::default(),
            limits: StabilityLimits::default(),
        }
    }
}

impl BodyConfig {
    /// Checks every value, naming the field that is wrong.
    pub fn validate(&self) -> Result<(), SwimError> {
        check_range("body.dt_s", self.dt_s, 1e-6, 0.01)?;
        if self.solver_iterations == 0 || self.solver_iterations > 1000 {
            return Err(SwimError::invalid(
                "body.solver_iterations",
                self.solver_iterations,
                "1 to 1000",
            ));
        }
        check_finite2(
            "body.initial_pose.head_position_m",
            self.initial_pose.head_position_m,
        )?;
        check_range(
            "body.initial_pose.heading_rad",
            self.initial_pose.heading_rad,
            -1e3,
            1e3,
        )?;
        check_positive("body.limits.max_speed_mps", self.limits.max_speed_mps)?;
        check_positive(
            "body.limits.max_angular_speed_rad_s",
            self.limits.max_angular_speed_rad_s,
        )?;
        check_positive("body.limits.max_distance_m", self.limits.max_distance_m)?;
        check_positive("body.limits.max_joint_gap_m", self.limits.max_joint_gap_m)?;
        Ok(())
    }
}

/// Per-segment constants for the hot loop.
#[derive(Clone, Copy, Debug)]
struct SegmentConst {
    handle: RigidBodyHandle,
    mass: f64,
    cog: [f64; 2],
    drag: DragLaw,
    drag_point: [f64; 2],
}

/// Per-joint constants for the hot loop.
#[derive(Clone, Copy, Debug)]
struct JointConst {
    sign: f64,
    anchor_parent: [f64; 2],
    anchor_child: [f64; 2],
}

/// The swimming robot in its water, ready to be stepped.
pub struct Body {
    model: RobotModel,
    water: WaterField,
    config: BodyConfig,
    world: PhysicsWorld,
    segs: Vec<SegmentConst>,
    joints: Vec<JointConst>,
    pd: PdBank,
    active_targets: Vec<f64>,
    pending_targets: Vec<f64>,
    tau: Vec<f64>,
    total_mass: f64,
    sensors: Sensors,
}

impl std::fmt::Debug for Body {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Body")
            .field("model", &self.model.name)
            .field("segments", &self.segs.len())
            .field("time_s", &self.sensors.time_s)
            .field("step", &self.sensors.step)
            .field("config", &self.config)
            .finish_non_exhaustive()
    }
}

#[inline]
fn rot(yaw: f64, v: [f64; 2]) -> [f64; 2] {
    let (s, c) = yaw.sin_cos();
    [c * v[0] - s * v[1], s * v[0] + c * v[1]]
}

#[inline]
fn wrap_pi(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    a - t * ((a + std::f64::consts::PI) / t).floor()
}

impl Body {
    /// Builds the robot `model` (straight, at rest, at `config.initial_pose`) in the water `water`.
    pub fn new(
        model: &RobotModel,
        water: WaterField,
        config: BodyConfig,
    ) -> Result<Body, SwimError> {
        model.validate()?;
        water.validate()?;
        config.validate()?;

        let mut world = PhysicsWorld::new();
        world.gravity = Vector::ZERO;
        world.integration_parameters.dt = config.dt_s;
        world.integration_parameters.num_solver_iterations = config.solver_iterations;

        let n = model.segments.len();
        let psi = config.initial_pose.heading_rad;
        let mut origin = config.initial_pose.head_position_m;
        let mut segs = Vec::with_capacity(n);
        for (i, s) in model.segments.iter().enumerate() {
            if i > 0 {
                let j = &model.joints[i - 1];
                let d = [
                    j.parent_anchor_m[0] - j.child_anchor_m[0],
                    j.parent_anchor_m[1] - j.child_anchor_m[1],
                ];
                let d = rot(psi, d);
                origin = [origin[0] + d[0], origin[1] + d[1]];
            }
            let rb = RigidBodyBuilder::dynamic()
                .pose(Pose::new(Vector::new(origin[0], origin[1]), psi))
                .additional_mass_properties(MassProperties::new(
                    Vector::new(s.cog_m[0], s.cog_m[1]),
                    s.mass_kg,
                    s.inertia_kg_m2,
                ))
                .can_sleep(false)
                .build();
            let handle = world.bodies.insert(rb);
            let f = |k: &str| format!("segments[{i}].drag.{k}");
            let drag = if config.drag_enabled {
                DragLaw {
                    lambda_parallel: s.drag.parallel.resolve(&f("parallel"))?,
                    lambda_perpendicular: s.drag.perpendicular.resolve(&f("perpendicular"))?,
                }
            } else {
                DragLaw {
                    lambda_parallel: 0.0,
                    lambda_perpendicular: 0.0,
                }
            };
            segs.push(SegmentConst {
                handle,
                mass: s.mass_kg,
                cog: s.cog_m,
                drag,
                drag_point: s.drag.point_m.unwrap_or(s.cog_m),
            });
        }

        let mut joints = Vec::with_capacity(n - 1);
        for (k, j) in model.joints.iter().enumerate() {
            let sign = j.axis_sign();
            let mut b = RevoluteJointBuilder::new()
                .local_anchor1(Vector::new(j.parent_anchor_m[0], j.parent_anchor_m[1]))
                .local_anchor2(Vector::new(j.child_anchor_m[0], j.child_anchor_m[1]))
                .contacts_enabled(false);
            let pi = std::f64::consts::PI;
            if j.limits_rad[0] > -pi || j.limits_rad[1] < pi {
                // Rapier's angle is yaw_child − yaw_parent; q = sign · that.
                let lim = if sign > 0.0 {
                    j.limits_rad
                } else {
                    [-j.limits_rad[1], -j.limits_rad[0]]
                };
                b = b.limits(lim);
            }
            let (h1, h2) = (segs[k].handle, segs[k + 1].handle);
            match config.joint_backend {
                JointBackend::Multibody => {
                    world
                        .multibody_joints
                        .insert(h1, h2, b.build(), true)
                        .ok_or_else(|| {
                            SwimError::invalid(
                                format!("joints[{k}]"),
                                &j.name,
                                "a joint that Rapier accepts into the multibody chain",
                            )
                        })?;
                }
                JointBackend::Impulse => {
                    world.impulse_joints.insert(h1, h2, b.build(), true);
                }
            }
            joints.push(JointConst {
                sign,
                anchor_parent: j.parent_anchor_m,
                anchor_child: j.child_anchor_m,
            });
        }

        if config.joint_backend == JointBackend::Multibody {
            // Rapier gives every angular multibody DOF (the root's free rotation included) a
            // default viscous damping of 0.1 N·m·s/rad — twice the published Kd, and a torque
            // against the world that breaks momentum conservation. The published joints have none.
            if let Some((mb, _)) = world
                .multibody_joints
                .get_mut(MultibodyJointHandle(segs[n - 1].handle.0))
            {
                mb.damping_mut().fill(0.0);
            }
        }

        let nj = model.joints.len();
        let mut body = Body {
            model: model.clone(),
            water,
            config,
            world,
            segs,
            joints,
            pd: PdBank::from_joints(&model.joints),
            active_targets: vec![0.0; nj],
            pending_targets: vec![0.0; nj],
            tau: vec![0.0; nj],
            total_mass: model.total_mass_kg(),
            sensors: Sensors::zeros(n),
        };
        body.refresh_sensors();
        Ok(body)
    }

    /// Advances one physics step. `targets_rad[k]` is the target of joint k (rad), head joint first;
    /// it acts in the *next* step (one step of latency). Returns the fresh sensors.
    pub fn step(&mut self, targets_rad: &[f64]) -> Result<&Sensors, SwimError> {
        let nj = self.joints.len();
        let step = self.sensors.step;
        let time_s = self.sensors.time_s;
        if targets_rad.len() != nj {
            return Err(SwimError::TargetCount {
                step,
                time_s,
                got: targets_rad.len(),
                expected: nj,
            });
        }
        if let Some(k) = targets_rad.iter().position(|t| !t.is_finite()) {
            return Err(SwimError::NonFiniteTarget {
                step,
                time_s,
                joint: self.model.joints[k].name.clone(),
                value: targets_rad[k],
            });
        }
        // 1. Latency: last call's targets act now; this call's targets wait for the next step.
        std::mem::swap(&mut self.active_targets, &mut self.pending_targets);
        self.pending_targets.copy_from_slice(targets_rad);

        // 2. PD torques from the current joint state.
        self.pd.update(
            &self.sensors.joint_angles_rad,
            &self.active_targets,
            self.config.dt_s,
            &mut self.tau,
        );

        // 3. Reset user forces, then drag and joint torques.
        for seg in &self.segs {
            let rb = &mut self.world.bodies[seg.handle];
            rb.reset_forces(false);
            rb.reset_torques(false);
            if self.config.drag_enabled {
                let pose = rb.position();
                let axis = [pose.rotation.cos(), pose.rotation.sin()];
                let lp = seg.drag_point;
                let p = [
                    pose.translation.x + axis[0] * lp[0] - axis[1] * lp[1],
                    pose.translation.y + axis[1] * lp[0] + axis[0] * lp[1],
                ];
                // CoG and lever arm from the pose itself (Rapier's cached world CoG is refreshed
                // only inside its step): v_p = v_cog + ω × (p − cog), τ = (p − cog) × F.
                let lc = seg.cog;
                let c = [
                    pose.translation.x + axis[0] * lc[0] - axis[1] * lc[1],
                    pose.translation.y + axis[1] * lc[0] + axis[0] * lc[1],
                ];
                let r = [p[0] - c[0], p[1] - c[1]];
                let (lv, om) = (rb.linvel(), rb.angvel());
                let v = [lv.x - om * r[1], lv.y + om * r[0]];
                let w = self.water.velocity_at(p);
                let f = seg.drag.force_with_axis(axis, [v[0] - w[0], v[1] - w[1]]);
                rb.add_force(Vector::new(f[0], f[1]), false);
                rb.add_torque(r[0] * f[1] - r[1] * f[0], false);
            }
        }
        for (k, j) in self.joints.iter().enumerate() {
            let t = j.sign * self.tau[k];
            self.world.bodies[self.segs[k + 1].handle].add_torque(t, false);
            self.world.bodies[self.segs[k].handle].add_torque(-t, false);
        }

        // 4. Physics.
        self.world.step();

        // 5. Sensors and stability.
        self.sensors.step += 1;
        self.sensors.time_s = self.sensors.step as f64 * self.config.dt_s;
        self.refresh_sensors();
        self.check_stability()?;
        Ok(&self.sensors)
    }

    fn refresh_sensors(&mut self) {
        let s = &mut self.sensors;
        let first = s.step == 0;
        let mut com = [0.0; 2];
        let mut vcom = [0.0; 2];
        for (i, seg) in self.segs.iter().enumerate() {
            let rb = &self.world.bodies[seg.handle];
            let pose = rb.position();
            let wrapped = pose.rotation.angle();
            let st = &mut s.segments[i];
            st.yaw_rad = if first {
                wrapped
            } else {
                st.yaw_rad + wrap_pi(wrapped - st.yaw_rad)
            };
            st.origin_m = [pose.translation.x, pose.translation.y];
            // CoG from the pose (Rapier's world CoG is only refreshed inside its step).
            let c = rot(wrapped, seg.cog);
            let c = Vector::new(pose.translation.x + c[0], pose.translation.y + c[1]);
            st.cog_m = [c.x, c.y];
            let v = rb.linvel();
            st.velocity_mps = [v.x, v.y];
            st.angular_velocity_rad_s = rb.angvel();
            com[0] += seg.mass * c.x;
            com[1] += seg.mass * c.y;
            vcom[0] += seg.mass * v.x;
            vcom[1] += seg.mass * v.y;
        }
        s.com_position_m = [com[0] / self.total_mass, com[1] / self.total_mass];
        s.com_velocity_mps = [vcom[0] / self.total_mass, vcom[1] / self.total_mass];
        s.head_position_m = s.segments[0].cog_m;
        s.head_yaw_rad = s.segments[0].yaw_rad;
        let mut power = 0.0;
        let mut gap: f64 = 0.0;
        for (k, j) in self.joints.iter().enumerate() {
            let (p, c) = (&s.segments[k], &s.segments[k + 1]);
            let q = j.sign * (c.yaw_rad - p.yaw_rad);
            let qd = j.sign * (c.angular_velocity_rad_s - p.angular_velocity_rad_s);
            s.joint_angles_rad[k] = q;
            s.joint_velocities_rad_s[k] = qd;
            s.joint_torques_nm[k] = self.tau[k];
            s.joint_targets_rad[k] = self.active_targets[k];
            power += self.tau[k] * qd;
            let a = rot(p.yaw_rad, j.anchor_parent);
            let b = rot(c.yaw_rad, j.anchor_child);
            let dx = p.origin_m[0] + a[0] - c.origin_m[0] - b[0];
            let dy = p.origin_m[1] + a[1] - c.origin_m[1] - b[1];
            gap = gap.max(dx.hypot(dy));
        }
        s.mechanical_power_w = power;
        s.max_joint_gap_m = gap;
    }

    fn check_stability(&self) -> Result<(), SwimError> {
        let s = &self.sensors;
        let lim = &self.config.limits;
        let bad = |i: usize, what: String| SwimError::Unstable {
            step: s.step,
            time_s: s.time_s,
            segment: self.model.segments[i].name.clone(),
            what,
        };
        for (i, st) in s.segments.iter().enumerate() {
            let finite = st
                .origin_m
                .iter()
                .chain(&st.velocity_mps)
                .all(|v| v.is_finite())
                && st.yaw_rad.is_finite()
                && st.angular_velocity_rad_s.is_finite();
            if !finite {
                return Err(bad(i, format!("non-finite state {st:?}")));
            }
            let speed = st.velocity_mps[0].hypot(st.velocity_mps[1]);
            if speed > lim.max_speed_mps {
                return Err(bad(
                    i,
                    format!(
                        "speed {speed:.4e} m/s exceeds limits.max_speed_mps = {}",
                        lim.max_speed_mps
                    ),
                ));
            }
            if st.angular_velocity_rad_s.abs() > lim.max_angular_speed_rad_s {
                return Err(bad(
                    i,
                    format!(
                        "angular speed {:.4e} rad/s exceeds limits.max_angular_speed_rad_s = {}",
                        st.angular_velocity_rad_s, lim.max_angular_speed_rad_s
                    ),
                ));
            }
            let dist = st.origin_m[0].hypot(st.origin_m[1]);
            if dist > lim.max_distance_m {
                return Err(bad(
                    i,
                    format!(
                        "distance {dist:.4e} m exceeds limits.max_distance_m = {}",
                        lim.max_distance_m
                    ),
                ));
            }
        }
        if s.max_joint_gap_m > lim.max_joint_gap_m {
            let k = self
                .joints
                .iter()
                .enumerate()
                .map(|(k, _)| k)
                .max_by(|&a, &b| self.joint_gap(a).total_cmp(&self.joint_gap(b)))
                .unwrap_or(0);
            return Err(bad(
                k + 1,
                format!(
                    "joint `{}` came apart by {:.4e} m (limits.max_joint_gap_m = {})",
                    self.model.joints[k].name, s.max_joint_gap_m, lim.max_joint_gap_m
                ),
            ));
        }
        Ok(())
    }

    fn joint_gap(&self, k: usize) -> f64 {
        let s = &self.sensors;
        let j = &self.joints[k];
        let (p, c) = (&s.segments[k], &s.segments[k + 1]);
        let a = rot(p.yaw_rad, j.anchor_parent);
        let b = rot(c.yaw_rad, j.anchor_child);
        (p.origin_m[0] + a[0] - c.origin_m[0] - b[0])
            .hypot(p.origin_m[1] + a[1] - c.origin_m[1] - b[1])
    }

    /// The latest sensor readings.
    pub fn sensors(&self) -> &Sensors {
        &self.sensors
    }

    /// The robot model this body was built from.
    pub fn model(&self) -> &RobotModel {
        &self.model
    }

    /// The settings this body was built with.
    pub fn config(&self) -> &BodyConfig {
        &self.config
    }

    /// The water velocity field.
    pub fn water(&self) -> &WaterField {
        &self.water
    }

    /// Replaces the water velocity field (e.g. to switch a speed barrier on at some time).
    pub fn set_water(&mut self, water: WaterField) -> Result<(), SwimError> {
        water.validate()?;
        self.water = water;
        Ok(())
    }

    /// Simulated time (s).
    pub fn time_s(&self) -> f64 {
        self.sensors.time_s
    }

    /// Total mass of the robot (kg).
    pub fn total_mass_kg(&self) -> f64 {
        self.total_mass
    }

    /// Total linear momentum Σ m v (kg·m/s).
    pub fn linear_momentum(&self) -> [f64; 2] {
        let v = self.sensors.com_velocity_mps;
        [self.total_mass * v[0], self.total_mass * v[1]]
    }

    /// Total kinetic energy, translational plus rotational (J).
    pub fn kinetic_energy_j(&self) -> f64 {
        self.segs
            .iter()
            .map(|s| self.world.bodies[s.handle].kinetic_energy())
            .sum()
    }
}
