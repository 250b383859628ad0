//! The closed loop with the spiking CPG in nef's float32 mode (`cpg.precision = 32`) against the
//! same scenario in float64: S2 (straight, 2000 neurons) and S5 (barrier with the heading
//! controller, 1000 neurons) must have the same outcome, with the bounds of the maths-brain
//! tests in `scenarios.rs` (heading error < 10°, drift < a body length, the zone passed).

use scpg::scenario::{CpgModel, Scenario};
use scpg::sim::{self, NoProgress};
use scpg::summary::{self, Summary};
use std::sync::atomic::AtomicBool;

fn run(name: &str, bits: u32) -> (sim::RunOutcome, Summary) {
    let text = scpg::builtin::get(name).expect("built-in scenario");
    let set = vec![format!("cpg.precision={bits}")];
    let scn = Scenario::from_toml_str(text, &format!("scenarios/{name}.toml"), &set).unwrap();
    assert_eq!(scn.cpg.model, CpgModel::Spiking);
    let stop = AtomicBool::new(false);
    let out = sim::run(&scn, "test", &stop, &mut NoProgress).expect("run");
    assert!(out.complete, "{}", out.stop_reason);
    let s = summary::summarize(&out, &scn);
    assert_eq!(s.precision, Some(bits));
    (out, s)
}

#[test]
fn s2_straight_in_f32_swims_as_in_f64() {
    let mut freq = Vec::new();
    for bits in [64, 32] {
        let (out, s) = run("s2_straight", bits);
        let bl = out.record.body.as_ref().unwrap().swim.body_length_m;
        let (v, h, d) = (
            s.forward_speed_mps.unwrap(),
            s.max_heading_error_deg.unwrap(),
            s.lateral_drift_m.unwrap(),
        );
        eprintln!(
            "S2 {bits} bits: speed {v:.4} m/s, max heading error {h:.2}°, drift {d:.4} m, \
             f {:?} Hz, realtime {:.1}×",
            s.frequency_hz, s.realtime_factor
        );
        assert!(v > 0.2, "{bits} bits: forward speed {v} m/s");
        assert!(h < 10.0, "{bits} bits: max heading error {h}°");
        assert!(d.abs() < bl, "{bits} bits: lateral drift {d} m");
        freq.push(s.frequency_hz.unwrap());
    }
    assert!(
        ((freq[1] - freq[0]) / freq[0]).abs() <= 0.01,
        "frequency f32 {} vs f64 {}",
        freq[1],
        freq[0]
    );
}

#[test]
fn s5_barrier_adaptive_in_f32_holds_the_heading_as_in_f64() {
    for bits in [64, 32] {
        let (_, s) = run("s5_barrier_adaptive", bits);
        let z = &s.zones[0];
        eprintln!(
            "S5 {bits} bits: passed {}, max heading error after entry {:?}°, realtime {:.1}×",
            z.passed, z.max_heading_error_after_entry_deg, s.realtime_factor
        );
        assert!(z.passed, "{bits} bits: {z:?}");
        assert!(
            z.max_heading_error_after_entry_deg.unwrap() < 10.0,
            "{bits} bits: {z:?}"
        );
    }
}
