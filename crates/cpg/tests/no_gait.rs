//! A CPG that does not oscillate has no gait: `gait_report` says so (`MetricsError::NoGait`)
//! instead of reporting the frequency of a decaying transient or of noise (docs/cpg.md §8).

use cpg::metrics::{gait_report, MetricsError, MIN_GAIT_AMPLITUDE_RAD};
use cpg::{run, CpgInputs, CpgParams, Drives, InitialState, MathsCpg, Trace};

fn simulate(params: &CpgParams, drive: f64, seconds: f64) -> Trace {
    let inputs = CpgInputs::constant(
        Drives::both(drive),
        InitialState::Random {
            seed: 1,
            radius: 0.1,
        },
    );
    let mut m = MathsCpg::new(params.clone(), inputs.clone(), 0.001).unwrap();
    run(&mut m, &inputs, seconds).unwrap()
}

#[test]
fn a_cpg_below_threshold_drive_has_no_gait_and_no_frequency() {
    // Drives 0/0 (below d_low = 1): the random start decays; before, this reported 0.11 Hz.
    for p in [CpgParams::paper(), CpgParams::published()] {
        let tr = simulate(&p, 0.0, 10.0);
        match gait_report(&tr, 5.0, 10.0) {
            Err(MetricsError::NoGait {
                amplitude_rad,
                threshold_rad,
                ..
            }) => {
                assert!(amplitude_rad < threshold_rad, "{amplitude_rad}");
                assert_eq!(threshold_rad, MIN_GAIT_AMPLITUDE_RAD);
            }
            Err(e) if e.to_string().contains("does not oscillate") => {}
            other => panic!("expected no gait, got {other:?}"),
        }
    }
    let e = gait_report(&simulate(&CpgParams::paper(), 0.0, 10.0), 5.0, 10.0).unwrap_err();
    assert!(e.to_string().contains("the CPG does not oscillate"), "{e}");
}

#[test]
fn the_smallest_real_gait_is_well_above_the_threshold() {
    // The lowest oscillating drive (d_low = 1) of both presets is a gait, with margin.
    for p in [CpgParams::paper(), CpgParams::published()] {
        let tr = simulate(&p, 1.0, 12.0);
        let rep = gait_report(&tr, 6.0, 12.0).unwrap();
        let a = rep.psi_amplitude_rad.iter().copied().fold(0.0, f64::max);
        assert!(a > 5.0 * MIN_GAIT_AMPLITUDE_RAD, "{a}");
        assert!(rep.frequency_hz > 0.3 && rep.frequency_hz < 1.0);
    }
}

#[test]
fn noise_is_not_a_gait_even_when_its_best_sinusoid_is_large() {
    // 0.2 s of white noise of 0.1 rad on every joint target: its best sinusoid fits a few
    // hundredths of a radian at some high frequency, but explains little of the variance.
    let mut tr = simulate(&CpgParams::paper(), 0.0, 0.2);
    let mut state = 12345u64;
    for psi in tr.psi_rad.iter_mut() {
        for v in psi.iter_mut() {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            *v = 0.1 * ((state >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 3.46;
        }
    }
    let e = gait_report(&tr, 0.0, 0.2).unwrap_err();
    assert!(matches!(e, MetricsError::NoGait { .. }), "{e}");
}
