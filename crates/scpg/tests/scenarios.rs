//! End-to-end checks of each scenario's qualitative outcome (docs/closed_loop.md §4), with the
//! maths CPG so the suite stays short. Thresholds come from the issue and from analytic values of
//! the paper preset.

use scpg::scenario::{CpgModel, Scenario};
use scpg::sim::{self, NoProgress};
use scpg::summary::{self, Summary};
use std::sync::atomic::AtomicBool;

fn scenario(name: &str, extra: &[&str]) -> Scenario {
    let text = scpg::builtin::get(name).expect("built-in scenario");
    let mut set: Vec<String> = vec!["cpg.model=maths".into()];
    set.extend(extra.iter().map(|s| s.to_string()));
    Scenario::from_toml_str(text, &format!("scenarios/{name}.toml"), &set).expect("valid scenario")
}

fn run(scn: &Scenario) -> (sim::RunOutcome, Summary) {
    let stop = AtomicBool::new(false);
    let out = sim::run(scn, "test", &stop, &mut NoProgress).expect("run");
    assert!(out.complete, "{}", out.stop_reason);
    let s = summary::summarize(&out, scn);
    (out, s)
}

#[test]
fn s2_swims_straight_head_first() {
    let scn = scenario("s2_straight", &[]);
    assert_eq!(scn.cpg.model, CpgModel::Maths);
    let (out, s) = run(&scn);
    let v = s.forward_speed_mps.unwrap();
    assert!(v > 0.2, "forward speed {v} m/s");
    // Head first: the centre of mass moved along the head's direction (+x), not backwards.
    let b = out.record.body.as_ref().unwrap();
    let (c0, c1) = (
        b.swim.com_position_m[0],
        *b.swim.com_position_m.last().unwrap(),
    );
    assert!(
        c1[0] - c0[0] > 0.2 * scn.duration_s * 0.5,
        "moved {:?} -> {:?}",
        c0,
        c1
    );
    assert!(
        s.max_heading_error_deg.unwrap() < 10.0,
        "{:?}",
        s.max_heading_error_deg
    );
    assert!(
        s.lateral_drift_m.unwrap().abs() < b.swim.body_length_m,
        "{:?}",
        s.lateral_drift_m
    );
    // The gait is the CPG's: ν(3) = 0.2·3 + 0.3 = 0.9 Hz with one wave along the body, head to tail.
    let g = s.gait.as_ref().unwrap();
    assert!(
        (s.frequency_hz.unwrap() - 0.9).abs() < 0.01,
        "{:?}",
        s.frequency_hz
    );
    assert!(
        g.joint_lag_s[7] > 0.0 && (g.wave_number - 1.0).abs() < 0.15,
        "{g:?}"
    );
}

#[test]
fn s3_drive_sets_speed_and_direction() {
    let scn = scenario("s3_speed_direction", &[]);
    let (_, s) = run(&scn);
    assert_eq!(s.phases.len(), 4, "{:?}", s.phases);
    let p = &s.phases;
    let speed = |i: usize| p[i].forward_speed_mps.unwrap();
    let turn = |i: usize| p[i].turn_rate_deg_s.unwrap();
    // Higher drive on both sides: faster (2/2 -> 4/4).
    assert!(
        speed(1) > 1.2 * speed(0),
        "speeds {} {}",
        speed(0),
        speed(1)
    );
    // Right drive higher: clockwise (negative turn rate); left higher: anticlockwise.
    assert!(turn(2) < -5.0, "right > left turn rate {} deg/s", turn(2));
    assert!(turn(3) > 5.0, "left > right turn rate {} deg/s", turn(3));
    // Symmetric drives hardly turn.
    assert!(
        turn(1).abs() < 0.3 * turn(2).abs(),
        "{} vs {}",
        turn(1),
        turn(2)
    );
}

#[test]
fn s4_barrier_pushes_it_off_course() {
    let scn = scenario("s4_barrier", &[]);
    let (out, s) = run(&scn);
    let bl = out.record.body.as_ref().unwrap().swim.body_length_m;
    let h = s.max_heading_error_deg.unwrap();
    let d = s.lateral_drift_m.unwrap().abs();
    assert!(h > 20.0 || d >= bl, "heading error {h} deg, drift {d} m");
    assert!(s.zones[0].entered_s.is_some());
}

#[test]
fn s5_controller_holds_the_heading_and_swims_past() {
    let scn = scenario("s5_barrier_adaptive", &[]);
    let (out, s) = run(&scn);
    let z = &s.zones[0];
    assert!(z.passed, "{z:?}");
    assert!(z.max_heading_error_after_entry_deg.unwrap() < 10.0, "{z:?}");
    // The same barrier without control is worse on both counts (S4 vs S5).
    let s4 = run(&scenario("s4_barrier", &[])).1;
    assert!(s4.max_heading_error_deg.unwrap() > 2.0 * s.max_heading_error_deg.unwrap());
    assert!(s4.lateral_drift_m.unwrap().abs() > s.lateral_drift_m.unwrap().abs());
    // The controller really acted: commanded drives left the baseline 3/3.
    let tr = &out.record.trace;
    assert!(tr.drives.iter().any(|d| d.left > 3.5) && tr.drives.iter().any(|d| d.right > 3.5));
}

#[test]
fn controller_steers_towards_a_turned_target() {
    // Straight swimming with a target 30° anticlockwise of the start: it must turn to it.
    let scn = scenario(
        "s2_straight",
        &[
            "control.enabled=true",
            "control.target_heading_deg=30",
            "duration_s=25",
        ],
    );
    let (_, s) = run(&scn);
    assert!(
        s.final_heading_error_deg.unwrap() < 5.0,
        "{:?}",
        s.final_heading_error_deg
    );
    let scn = scenario(
        "s2_straight",
        &[
            "control.enabled=true",
            "control.target_heading_deg=-30",
            "duration_s=25",
        ],
    );
    let (_, s) = run(&scn);
    assert!(
        s.final_heading_error_deg.unwrap() < 5.0,
        "{:?}",
        s.final_heading_error_deg
    );
}

#[test]
fn i1_limit_cycle_from_a_random_start() {
    let (_, s) = run(&scenario("i1_limit_cycle", &[]));
    let g = s.gait.unwrap();
    assert!((g.frequency_hz - 0.9).abs() < 0.005, "{}", g.frequency_hz);
    // Joint amplitude 2αR(3) = 2·0.32·0.391 = 0.250 rad at lock.
    for a in &g.psi_amplitude_rad {
        assert!((a - 0.2502).abs() < 0.01, "{a}");
    }
    assert!(g.antiphase_error_deg < 2.0 && (g.wave_number - 1.0).abs() < 0.05);
    assert!(s.forward_speed_mps.is_none() && s.max_heading_error_deg.is_none());
}

#[test]
fn i3_perturbation_is_local_and_recovers() {
    let scn = scenario("i3_perturbation", &[]);
    let stop = AtomicBool::new(false);
    let out = sim::run(&scn, "t", &stop, &mut NoProgress).unwrap();
    let reference = sim::run_with(&scn, "t", false, &stop, &mut NoProgress).unwrap();
    let p = summary::perturbation_summary(&out.record, &reference.record, &scn).unwrap();
    let d = &p.disturbance;
    let far = [12usize, 13, 14, 15]
        .iter()
        .map(|&i| d[i])
        .fold(0.0, f64::max);
    for i in [2usize, 5, 6] {
        assert!(
            d[i] > 2.0 * far,
            "neighbour {i}: {} vs far {far}; {d:?}",
            d[i]
        );
    }
    assert!(d[4] > d[2] && d[4] > d[5] && d[4] > d[6], "{d:?}");
    let r = p.recovery_s.expect("recovers");
    assert!(r < 3.0, "recovery {r} s");
}

#[test]
fn i4_asymmetric_drive_shifts_amplitudes_and_mean() {
    let (_, s) = run(&scenario("i4_asymmetric_drive", &[]));
    let (a, b) = (&s.phases[0], &s.phases[1]);
    // x̂ = r(1 + cos θ) swings with amplitude r = R(d) at lock: the ratios are R(4)/R(3) = 1.166
    // on the right and R(2)/R(3) = 0.834 on the left.
    let right = b.x_hat_amplitude_right.unwrap() / a.x_hat_amplitude_right.unwrap();
    let left = b.x_hat_amplitude_left.unwrap() / a.x_hat_amplitude_left.unwrap();
    assert!((right - 0.456 / 0.391).abs() < 0.03, "{right}");
    assert!((left - 0.326 / 0.391).abs() < 0.03, "{left}");
    // Mean of Ψ = α(x̂_R − x̂_L) at lock: α(R(4) − R(2)) = 0.32·0.065·2 = 0.0416 rad.
    let shift = b.psi_mean_rad.unwrap() - a.psi_mean_rad.unwrap();
    assert!((shift - 0.0416).abs() < 0.2 * 0.0416, "{shift}");
}

#[test]
fn same_seed_same_bits() {
    let scn = scenario("s5_barrier_adaptive", &["duration_s=3"]);
    let (a, _) = run(&scn);
    let (b, _) = run(&scn);
    assert_eq!(a.record.trace, b.record.trace);
    assert_eq!(a.record.body.unwrap().swim, b.record.body.unwrap().swim);
    let other = scenario("s5_barrier_adaptive", &["duration_s=3", "seed=2"]);
    let (c, _) = run(&other);
    assert_ne!(a.record.trace.x, c.record.trace.x);
}

#[test]
fn spiking_cpg_swims_head_first_in_closed_loop() {
    // 1000 neurons per ensemble (S4/S5's count; S2's file has 2000) and 8 s keep it short.
    let scn = Scenario::from_toml_str(
        scpg::builtin::get("s2_straight").unwrap(),
        "scenarios/s2_straight.toml",
        &[
            "duration_s=8".into(),
            "output.raster_neurons=20".into(),
            "cpg.neurons_per_ensemble=1000".into(),
        ],
    )
    .unwrap();
    assert_eq!(scn.cpg.model, CpgModel::Spiking);
    let (out, s) = run(&scn);
    assert_eq!(out.neurons_total, 38 * 1000);
    assert!(
        s.forward_speed_mps.unwrap() > 0.2,
        "{:?}",
        s.forward_speed_mps
    );
    assert!(
        (s.frequency_hz.unwrap() - 0.9).abs() < 0.1,
        "{:?}",
        s.frequency_hz
    );
    assert!(
        s.gait.as_ref().unwrap().joint_lag_s[7] > 0.0,
        "head to tail"
    );
    let sp = out.record.spikes.as_ref().expect("spikes recorded");
    assert_eq!(sp.times_s.len(), 20);
    assert!(sp.times_s.iter().map(|t| t.len()).sum::<usize>() > 100);
}

#[test]
fn an_unstable_simulation_stops_with_an_error_naming_the_time_and_keeps_the_record() {
    // Joint targets of tens of radians (α = 50) whip the segments past the speed envelope.
    let scn = scenario("s2_straight", &["cpg.params.alpha=50", "duration_s=5"]);
    let stop = AtomicBool::new(false);
    let out = sim::run(&scn, "t", &stop, &mut NoProgress).expect("the run starts");
    assert!(!out.complete);
    let reason = out.stop_reason.to_string();
    assert!(
        matches!(
            out.stop_reason,
            scpg::StopReason::Error {
                part: scpg::sim::LoopPart::Body,
                ..
            }
        ),
        "{reason}"
    );
    assert!(
        reason.starts_with("error: body at step") && reason.contains("t = "),
        "{reason}"
    );
    assert_eq!(out.record.trace.len() as u64, out.steps);
    let s = summary::summarize(&out, &scn);
    assert!(!s.complete && s.stop_reason == out.stop_reason);
}
