//! # swim — the swimming lamprey robot of scpg (docs/body.md, paper §2.4)
//!
//! A 9-segment, 8-joint AmphiBot-like robot ([`RobotModel::published`]) simulated with
//! [Rapier](https://rapier.rs) in the plane, driven by PD joints with Gazebo semantics, pushed by
//! Ekeberg drag ([`drag`]) in a water velocity field ([`water`]), reporting sensors ([`Sensors`])
//! and swim metrics ([`Recording`], [`SwimMetrics`]). It knows nothing of CPGs: it takes joint
//! targets and returns sensors.
//!
//! ```
//! use swim::{Body, BodyConfig, RobotModel, TravellingWave, WaterField};
//! let model = RobotModel::published();
//! let mut body = Body::new(&model, WaterField::still(), BodyConfig::default())?;
//! let wave = TravellingWave::reference();
//! let mut targets = vec![0.0; model.n_joints()];
//! for k in 0..1000 {
//!     wave.targets(k as f64 * 1e-3, &mut targets); // rad, head joint first
//!     let s = body.step(&targets)?; // one 1 ms step; targets act from the next step on
//!     let _ = (s.head_position_m, s.head_yaw_rad, &s.joint_angles_rad);
//! }
//! # Ok::<(), swim::SwimError>(())
//! ```
//!
//! ## Conventions
//! * World x, y in the swimming plane, z up; yaw counter-clockwise about +z. The robot starts
//!   straight and at rest with the head segment's frame at [`InitialPose::head_position_m`]
//!   (default the origin) pointing along [`InitialPose::heading_rad`] (default 0 = **+x**); the body
//!   trails towards −x. **Forward = the head direction.** (The published world has the head at −x
//!   pointing −x; this is that layout rotated by π, which leaves every joint angle unchanged.)
//! * Joint k (0 = head joint) joins segment k and k + 1; q_k = yaw_{k+1} − yaw_k. A **positive**
//!   q swings the tail side to the robot's right. Measured: a constant offset of **+0.05 rad** on
//!   the reference wave turns the robot **clockwise** (−10.0 °/s), −0.05 rad anticlockwise
//!   (+9.0 °/s). A wave q_k = A sin(2πft − kφ) with **φ > 0 runs head to tail** and swims head
//!   first; φ < 0 swims tail first.
//! * Sensors' head position is the head segment's CoG; yaw angles are unwrapped (continuous).
//!
//! ## Design decisions
//! * **rapier2d (f64)**, not rapier3d: the published robot is ~2.6× buoyant and swims pressed
//!   against a frictionless ceiling with only yaw joints and no gravity in the plane
//!   (docs/body.md §1), so its motion is planar. 2-D drops the vertical constraint
//!   altogether, is exact for that case and is cheaper. The segments' small z CoG offsets and
//!   their ixx/iyy play no role in planar motion and are dropped; izz is merged per segment with
//!   the parallel-axis theorem from the published link table ([`model::published`]).
//! * **Impulse joints by default** ([`JointBackend`]), measured with the reference wave
//!   (`cargo run --release -p swim --example joint_backends`, 2-core dev machine):
//!
//!   | backend | COM drift, drag off, 10 s | joint anchor gap | speed (20 s, drag on) | steps/s |
//!   |---|---|---|---|---|
//!   | impulse, 4 solver iterations | 1.1e-14 m | ≤ 4.8e-7 m after 1 s (3.3e-5 m peak at the start-up kick) | 0.3157 m/s | 92k–151k |
//!   | multibody | 1.6e-2 m (O(Δt)) | 1e-16 m | 0.3157 m/s | 26k–33k |
//!
//!   Impulse joints conserve momentum to round-off (the issue asks ≤ 1e-6 m) and run ≥ 90× real
//!   time; the multibody chain cannot come apart but its centre of mass wanders by O(Δt) under
//!   internal torques and it is ~4× slower. Rapier gives every multibody angular DOF a default
//!   damping of 0.1 N·m·s/rad (twice the published Kd); this crate sets it to zero, after which the
//!   two backends agree on the swimming speed to 0.03 %.
//! * **Drag** is the published lumped λ∥ = 1, λ⊥ = 250 N·s²/m² on every segment at its CoG (the
//!   published plugin drags the 9 modules, which are exactly this crate's 9 merged segments; it
//!   acts at the module link's CoG, 5 mm ahead of the merged CoG — settable per segment with
//!   [`SegmentDrag::point_m`]). No angular drag, as published. Explicit, as in Gazebo.
//! * **PD** is Gazebo's `common::PID` with Ki = 0: derivative of the finite-difference *error*,
//!   e_last = 0 on the first step, no output clamp (effort limit 1e10), one step of target
//!   latency ([`pd`]).
//! * **Instability is an error**: non-finite state, a segment faster than 20 m/s or 1000 rad/s,
//!   farther than 10 km, or a joint gap over 1 cm stops the run with [`SwimError::Unstable`]
//!   naming the segment and the time ([`StabilityLimits`]).
//! * **No allocation per step** in this crate (tests/alloc.rs counts them: `Body::step` makes the
//!   same 5 small allocations per step as a bare Rapier 0.36 world step, none of its own).
//! * Determinism: no randomness; same inputs give the same bits (single-threaded Rapier).
//!
//! ## Reference gait (A = 0.25 rad, f = 0.72 Hz, φ = π/4, 20 s, statistics over 10–20 s)
//! `cargo run --release -p swim --example reference_gait -- --seconds 20`: forward speed
//! 0.3157 m/s = 0.339 BL/s (body length 0.93 m), lateral head amplitude 0.050 m peak to peak,
//! mean power 0.544 W, cost of transport 0.083, joint amplitudes 0.233–0.270 rad; 108–150× real time (3 runs).

#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod body;
pub mod drag;
pub mod error;
pub mod gait;
pub mod metrics;
pub mod model;
pub mod pd;
pub mod sensors;
pub mod water;

pub use body::{Body, BodyConfig, InitialPose, JointBackend, StabilityLimits};
pub use drag::{DragCoefficient, DragLaw, SegmentDrag};
pub use error::SwimError;
pub use gait::TravellingWave;
pub use metrics::{Recording, SwimMetrics};
pub use model::{Joint, RobotModel, Segment};
pub use sensors::{SegmentState, Sensors};
pub use water::{WaterField, WaterZone};
