//! The maths (RK4 ODE) model against theory, against the Nengo 4.1 measurements of the published
//! script, and the paper's isolated experiments I1, I3, I4.

use cpg::metrics::{
    fit_sine, gait_report, lock_error_for, recovery_time, state_disturbance, time_to_lock,
};
use cpg::{
    run, run_timed, Cpg, CpgError, CpgInputs, CpgParams, DriveSchedule, DriveStep, Drives,
    InitialState, MathsCpg, Perturbation, Trace,
};
use std::f64::consts::{PI, TAU};

const DT: f64 = 0.001;

fn simulate(params: &CpgParams, inputs: &CpgInputs, seconds: f64) -> Trace {
    let mut m = MathsCpg::new(params.clone(), inputs.clone(), DT).unwrap();
    run(&mut m, inputs, seconds).unwrap()
}

fn random(seed: u64) -> InitialState {
    InitialState::Random { seed, radius: 0.5 }
}

/// Frequency = ν(d) within 1 %, amplitude = R(d) within 1 %, lags 2π/8 and π within 2°.
#[test]
fn paper_preset_matches_theory_for_drives_2_3_4() {
    let p = CpgParams::paper();
    for (k, &d) in [2.0, 3.0, 4.0].iter().enumerate() {
        let inputs = CpgInputs::constant(Drives::both(d), random(10 + k as u64));
        let tr = simulate(&p, &inputs, 30.0);
        let rep = gait_report(&tr, 20.0, 30.0).unwrap();
        let nu = p.drive.nu_hz(d);
        let r = p.drive.amplitude(d);
        for f in &rep.frequency_hz_per_joint {
            assert!(((f - nu) / nu).abs() < 0.01, "d {d}: f {f} vs ν {nu}");
        }
        // x̂ = r + x oscillates about R with amplitude R.
        for (a, m) in rep.x_hat_amplitude.iter().zip(&rep.x_hat_mean) {
            assert!(((a - r) / r).abs() < 0.01, "d {d}: amplitude {a} vs R {r}");
            assert!(((m - r) / r).abs() < 0.01, "d {d}: mean {m} vs R {r}");
        }
        // Radius itself on the last sample.
        let i = tr.len() - 1;
        for o in 0..16 {
            let rr = tr.x[o][i].hypot(tr.y[o][i]);
            assert!(((rr - r) / r).abs() < 0.01, "d {d}: r {rr}");
        }
        for l in &rep.neighbour_lag_rad {
            assert!((l - TAU / 8.0).abs() < 2f64.to_radians(), "d {d}: lag {l}");
        }
        assert!(
            rep.antiphase_error_deg < 2.0,
            "d {d}: {}",
            rep.antiphase_error_deg
        );
        for a in &rep.psi_amplitude_rad {
            let expect = 2.0 * p.alpha * r;
            assert!(
                ((a - expect) / expect).abs() < 0.01,
                "d {d}: Ψ amp {a} vs {expect}"
            );
        }
        assert!((rep.wave_number - 1.0).abs() < 0.02);
    }
}

/// α was chosen so that d = 3 gives a joint amplitude of about 0.25 rad.
#[test]
fn paper_joint_amplitude_at_drive_three_is_a_quarter_radian() {
    let p = CpgParams::paper();
    let inputs = CpgInputs::constant(Drives::both(3.0), random(3));
    let tr = simulate(&p, &inputs, 20.0);
    let rep = gait_report(&tr, 10.0, 20.0).unwrap();
    for a in &rep.psi_amplitude_rad {
        assert!((a - 0.25).abs() < 0.0025, "{a}");
    }
}

/// Published preset at drives (3, 3), started as the authors' script starts (zero + kick), vs the
/// Nengo 4.1 Direct-mode measurements of docs/cpg.md §9.
#[test]
fn published_preset_matches_nengo_direct_measurement() {
    let p = CpgParams::published();
    let inputs = CpgInputs::constant(Drives::both(3.0), InitialState::Zero);
    let tr = simulate(&p, &inputs, 12.0);
    let rep = gait_report(&tr, 6.0, 12.0).unwrap();
    // Measured 0.722 Hz in Nengo Direct mode.
    assert!(
        ((rep.frequency_hz - 0.722) / 0.722).abs() < 0.01,
        "{}",
        rep.frequency_hz
    );
    // Analytic locked state: r* = √(2R − 1/γ); the lateral lags −π and π + 0.01 disagree by
    // 0.01 rad, so both sides lock 0.005 rad off and each gets 0.33·w_c·3·r*·sin(−0.005) in w.
    let r_star = (2.0 * p.drive.amplitude(3.0) - 1.0 / p.convergence).sqrt();
    let w = p.drive.nu_hz(3.0) - 3.0 * 0.33 * 10.0 * r_star * 0.005f64.sin();
    let f_theory = w / (p.published.tau_s * TAU);
    assert!(
        ((rep.frequency_hz - f_theory) / f_theory).abs() < 1e-4,
        "{} vs {f_theory}",
        rep.frequency_hz
    );
    // Oscillator amplitude: measured 0.760 (after the 20 ms sink), theory 0.763.
    for a in &rep.x_hat_amplitude {
        assert!((a - r_star).abs() < 1e-3, "{a} vs {r_star}");
    }
    // Ψ = 0.15 (x_L − x_R) through the 20 ms low-pass: 2·0.15·r*·|H(f)|.
    let h = 1.0 / (1.0 + (TAU * rep.frequency_hz * 0.02).powi(2)).sqrt();
    let psi_theory = 2.0 * 0.15 * r_star * h;
    for a in &rep.psi_amplitude_rad {
        assert!(
            ((a - psi_theory) / psi_theory).abs() < 0.002,
            "{a} vs {psi_theory}"
        );
        // docs/cpg.md §9 records 0.233–0.242 rad; our own Nengo 4.1 Direct replica of the
        // script gives 0.2281 rad, like this ODE (README). Hold it within 3 % of that band.
        assert!(*a > 0.97 * 0.233 && *a < 0.242, "{a}");
    }
    // Lag of neighbouring joints ≈ π/4, head to tail (joint 0 leads), joint 4 in antiphase.
    for l in &rep.neighbour_lag_rad {
        assert!((l - PI / 4.0).abs() < 0.5f64.to_radians(), "{l}");
    }
    let lag_s = rep.joint_lag_s[1];
    assert!((lag_s - 0.167).abs() / 0.167 < 0.05, "{lag_s}");
    assert!((rep.joint_lag_rad[4] - PI).abs() < 0.01);
    // No DC offset: the published Ψ has no r offset.
    for m in &rep.psi_mean_rad {
        assert!(m.abs() < 1e-3, "{m}");
    }
    assert!(rep.antiphase_error_deg < 0.5);
}

/// Published preset at the other drive pairs of docs/cpg.md §9 (frequency within 1 %).
#[test]
fn published_preset_other_drives_match_nengo_frequencies() {
    let p = CpgParams::published();
    for (dl, dr, f_nengo) in [(2.5, 2.5, 0.670), (4.0, 3.0, 0.776), (3.0, 2.0, 0.673)] {
        let inputs = CpgInputs::constant(Drives::new(dl, dr), InitialState::Zero);
        let tr = simulate(&p, &inputs, 12.0);
        let rep = gait_report(&tr, 6.0, 12.0).unwrap();
        assert!(
            ((rep.frequency_hz - f_nengo) / f_nengo).abs() < 0.01,
            "({dl}, {dr}): {} vs {f_nengo}",
            rep.frequency_hz
        );
    }
}

/// I1: oscillation and a head-to-tail travelling wave from random initial states.
#[test]
fn i1_locks_from_random_initial_state() {
    let p = CpgParams::paper();
    for seed in 0..4 {
        let inputs = CpgInputs::constant(Drives::both(3.0), random(seed));
        let tr = simulate(&p, &inputs, 15.0);
        let lock = time_to_lock(&tr, &p, 2f64.to_radians()).unwrap();
        let lock = lock.unwrap_or_else(|| panic!("seed {seed} did not lock"));
        assert!(lock < 8.0, "seed {seed}: lock at {lock} s");
        let rep = gait_report(&tr, 10.0, 15.0).unwrap();
        for l in &rep.joint_lag_s[1..] {
            assert!(*l > 0.0, "seed {seed}: wave must travel head to tail");
        }
    }
    // Published preset from a random start locks too.
    let q = CpgParams::published();
    let inputs = CpgInputs::constant(
        Drives::both(3.0),
        InitialState::Random {
            seed: 5,
            radius: 1.0,
        },
    );
    let tr = simulate(&q, &inputs, 15.0);
    assert!(time_to_lock(&tr, &q, 2f64.to_radians()).unwrap().unwrap() < 8.0);
}

fn i3(params: &CpgParams, value: [f64; 4]) -> (Vec<f64>, Option<f64>, f64, f64) {
    let base = CpgInputs::constant(Drives::both(3.0), random(21));
    let pert = base.clone().with_perturbation(Perturbation {
        oscillator: 4,
        start_s: 4.8,
        end_s: 5.0,
        value,
    });
    let tr0 = simulate(params, &base, 8.0);
    let tr1 = simulate(params, &pert, 8.0);
    let window = tr1.range(4.8, 5.5);
    let dist: Vec<f64> = (0..16)
        .map(|i| state_disturbance(&tr1, &tr0, i, window.clone()).unwrap())
        .collect();
    let err = lock_error_for(&tr1, params).unwrap();
    let before = err[tr1.index_at(4.79)];
    let worst = err[window].iter().cloned().fold(0.0, f64::max);
    (
        dist,
        recovery_time(&tr1, params, 5.0, 2f64.to_radians()).unwrap(),
        before,
        worst,
    )
}

fn top3_neighbours(dist: &[f64]) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..dist.len()).filter(|&i| i != 4).collect();
    idx.sort_by(|a, b| dist[*b].partial_cmp(&dist[*a]).unwrap());
    let mut top: Vec<usize> = idx[..3].to_vec();
    top.sort();
    top
}

/// I3: perturbing oscillator 4 from 4.8 to 5.0 s disturbs 2, 5, 6 most; all re-lock within 1.5 s.
#[test]
fn i3_perturbation_is_local_and_recovers() {
    for (params, value) in [
        // paper: a rate input of 5 /s on ẏ for 0.2 s (R = 0.39): ≈ 40° of lock error
        (CpgParams::paper(), [0.0, 5.0, 0.0, 0.0]),
        // published: a value input of 1.0 on x (amplitude 0.76): ≈ 54° of lock error
        (CpgParams::published(), [1.0, 0.0, 0.0, 0.0]),
    ] {
        let (dist, rec, before, worst) = i3(&params, value);
        assert!(
            worst > 20f64.to_radians(),
            "{:?}: too weak, {worst} rad",
            params.dynamics
        );
        assert!(
            before < 2f64.to_radians(),
            "{:?}: locked before",
            params.dynamics
        );
        assert!(
            dist[4]
                > dist
                    .iter()
                    .enumerate()
                    .filter(|(i, _)| *i != 4)
                    .map(|(_, d)| *d)
                    .fold(0.0, f64::max)
        );
        assert_eq!(
            top3_neighbours(&dist),
            vec![2, 5, 6],
            "{:?}: {dist:?}",
            params.dynamics
        );
        let rec = rec.unwrap_or_else(|| panic!("{:?}: never re-locked", params.dynamics));
        eprintln!(
            "I3 {:?}: recovery {rec:.3} s, disturbance {dist:.4?}",
            params.dynamics
        );
        assert!(rec < 1.5, "{:?}: recovery {rec} s", params.dynamics);
        assert!(
            rec > 0.0,
            "{:?}: the perturbation must disturb the lock",
            params.dynamics
        );
    }
}

fn i4_trace(params: &CpgParams) -> Trace {
    let steps = vec![
        DriveStep {
            t_s: 0.0,
            drives: Drives::both(3.0),
        },
        DriveStep {
            t_s: 5.0,
            drives: Drives::new(2.0, 4.0),
        },
    ];
    let inputs = CpgInputs {
        drives: DriveSchedule::from_steps(steps).unwrap(),
        perturbations: vec![],
        initial: random(4),
    };
    simulate(params, &inputs, 12.0)
}

/// I4 on the paper preset: right amplitudes grow, left shrink, every Ψ mean shifts the same way
/// by α(R(4) − R(2)).
#[test]
fn i4_asymmetric_drive_paper() {
    let p = CpgParams::paper();
    let tr = i4_trace(&p);
    let before = gait_report(&tr, 2.5, 5.0).unwrap();
    let after = gait_report(&tr, 8.0, 12.0).unwrap();
    for i in 0..16 {
        let (a0, a1) = (before.x_hat_amplitude[i], after.x_hat_amplitude[i]);
        if i % 2 == 1 {
            assert!(a1 > 1.1 * a0, "right {i}: {a0} -> {a1}");
            assert!((a1 - p.drive.amplitude(4.0)).abs() < 0.01 * a1);
        } else {
            assert!(a1 < 0.9 * a0, "left {i}: {a0} -> {a1}");
            assert!((a1 - p.drive.amplitude(2.0)).abs() < 0.01 * a1);
        }
    }
    let expect = p.alpha * (p.drive.amplitude(4.0) - p.drive.amplitude(2.0));
    for k in 0..8 {
        let shift = after.psi_mean_rad[k] - before.psi_mean_rad[k];
        assert!(shift > 0.0, "joint {k}: shift {shift}");
        assert!(
            (shift - expect).abs() < 0.1 * expect,
            "joint {k}: {shift} vs {expect}"
        );
    }
    // Still a locked travelling wave, at one common frequency between ν(2) and ν(4).
    assert!(after.frequency_hz > p.drive.nu_hz(2.0) && after.frequency_hz < p.drive.nu_hz(4.0));
    for l in &after.neighbour_lag_rad {
        assert!(*l > 0.0);
    }
}

/// I4 on the published preset: amplitudes move, but (as measured in docs/cpg.md §9) the
/// zero-mean Cartesian output gives almost no Ψ offset.
#[test]
fn i4_asymmetric_drive_published_has_no_offset() {
    let p = CpgParams::published();
    let tr = i4_trace(&p);
    let before = gait_report(&tr, 2.5, 5.0).unwrap();
    let after = gait_report(&tr, 8.0, 12.0).unwrap();
    for i in 0..16 {
        let (a0, a1) = (before.x_hat_amplitude[i], after.x_hat_amplitude[i]);
        if i % 2 == 1 {
            assert!(a1 > a0, "right {i}: {a0} -> {a1}");
        } else {
            assert!(a1 < a0, "left {i}: {a0} -> {a1}");
        }
    }
    for m in &after.psi_mean_rad {
        assert!(m.abs() < 0.01, "{m}");
    }
}

/// RK4 is fourth order: halving dt cuts the error about 16×; dt = 1 ms is well converged.
#[test]
fn rk4_converges_at_fourth_order() {
    let p = CpgParams::paper();
    let inputs = CpgInputs::constant(Drives::both(3.0), random(9));
    let end = |dt: f64| {
        let mut m = MathsCpg::new(p.clone(), inputs.clone(), dt).unwrap();
        let tr = run(&mut m, &inputs, 2.0).unwrap();
        let i = tr.len() - 1;
        (0..16)
            .map(|o| [tr.x[o][i], tr.y[o][i]])
            .collect::<Vec<_>>()
    };
    let (a, b, c) = (end(0.004), end(0.002), end(0.001));
    let err = |u: &Vec<[f64; 2]>, v: &Vec<[f64; 2]>| {
        u.iter()
            .zip(v)
            .map(|(p, q)| (p[0] - q[0]).abs().max((p[1] - q[1]).abs()))
            .fold(0.0, f64::max)
    };
    let (e1, e2) = (err(&a, &b), err(&b, &c));
    let ratio = e1 / e2;
    assert!(ratio > 12.0 && ratio < 20.0, "ratio {ratio} ({e1}, {e2})");
    assert!(e2 < 1e-7, "{e2}");
}

/// Same seed, same bits; stepping by hand with the drives of the schedule equals `run`, and a
/// closed-loop override replaces the schedule.
#[test]
fn deterministic_and_step_interface_matches_run() {
    let p = CpgParams::paper();
    let inputs = CpgInputs::constant(Drives::both(3.0), random(77));
    let a = simulate(&p, &inputs, 2.0);
    let b = simulate(&p, &inputs, 2.0);
    assert_eq!(a, b);
    let mut m = MathsCpg::new(p.clone(), inputs.clone(), DT).unwrap();
    for k in 0..a.len() {
        let out = m.step(Drives::both(3.0)).unwrap();
        assert_eq!(out.psi_rad[3], a.psi_rad[3][k]);
        assert_eq!(out.time_s, a.time_s[k]);
    }
    assert_eq!(m.steps_taken(), 2000);
    assert!((m.time_s() - 2.0).abs() < 1e-12);
    let mut over = inputs.clone();
    over.drives.set_override(Some(Drives::both(0.0)));
    let mut m2 = MathsCpg::new(p.clone(), over.clone(), DT).unwrap();
    let tr = run(&mut m2, &over, 3.0).unwrap();
    // Drive 0 is outside [1, 5]: R = 0, the oscillators decay.
    let i = tr.len() - 1;
    assert!(tr.x[0][i].hypot(tr.y[0][i]) < 0.1);
    assert_eq!(tr.drives[10], Drives::both(0.0));
}

/// `run_timed` records what `run` does and one wall time per step; a bad duration is the same
/// error.
#[test]
fn run_timed_matches_run_and_times_every_step() {
    let p = CpgParams::paper();
    let inputs = CpgInputs::constant(Drives::both(3.0), random(78));
    let a = simulate(&p, &inputs, 1.5);
    let mut m = MathsCpg::new(p.clone(), inputs.clone(), DT).unwrap();
    let (b, step_s) = run_timed(&mut m, &inputs, 1.5).unwrap();
    assert_eq!(a, b);
    assert_eq!(step_s.len(), 1500);
    assert!(step_s.iter().all(|t| t.is_finite() && *t >= 0.0));
    assert!(step_s.iter().sum::<f64>() > 0.0);
    let mut m = MathsCpg::new(p, inputs.clone(), DT).unwrap();
    assert!(matches!(
        run_timed(&mut m, &inputs, 0.0),
        Err(CpgError::InvalidDuration { .. })
    ));
}

/// A perturbation added during a run acts like one given at construction.
#[test]
fn perturbation_added_mid_run_equals_given_one() {
    let p = CpgParams::paper();
    let pert = Perturbation {
        oscillator: 3,
        start_s: 1.0,
        end_s: 1.2,
        value: [0.0, 4.0, 0.0, 0.0],
    };
    let base = CpgInputs::constant(Drives::both(3.0), random(6));
    let given = base.clone().with_perturbation(pert);
    let a = simulate(&p, &given, 2.0);
    let mut m = MathsCpg::new(p.clone(), base.clone(), DT).unwrap();
    let mut last = Vec::new();
    for k in 0..2000 {
        if k == 500 {
            m.add_perturbation(pert).unwrap();
        }
        last = m.step(Drives::both(3.0)).unwrap().x_hat.clone();
    }
    let i = a.len() - 1;
    for (o, v) in last.iter().enumerate() {
        assert_eq!(*v, a.x_hat[o][i]);
    }
    let unperturbed = simulate(&p, &base, 2.0);
    assert_ne!(unperturbed.x_hat[3][i], a.x_hat[3][i]);
}

/// Bad input is a typed error naming the culprit, never a panic or a silent NaN.
#[test]
fn bad_inputs_are_errors() {
    let p = CpgParams::paper();
    let inputs = CpgInputs::constant(Drives::both(3.0), random(1));
    let mut m = MathsCpg::new(p.clone(), inputs.clone(), DT).unwrap();
    let e = m.step(Drives::new(3.0, f64::NAN)).unwrap_err();
    assert!(e.to_string().contains("right"), "{e}");
    assert!(matches!(
        MathsCpg::new(p.clone(), inputs.clone(), 0.0),
        Err(CpgError::InvalidDt { .. })
    ));
    assert!(matches!(
        run(&mut m, &inputs, f64::NAN),
        Err(CpgError::InvalidDuration { .. })
    ));
    let huge = CpgInputs::constant(Drives::both(3.0), InitialState::Given(vec![[1e6, 0.0]; 16]));
    let mut m = MathsCpg::new(p.clone(), huge.clone(), DT).unwrap();
    let e = run(&mut m, &huge, 1.0).unwrap_err();
    assert!(matches!(e, CpgError::NonFinite { step: 1, .. }), "{e}");
    let mut m = MathsCpg::new(p.clone(), inputs.clone(), DT).unwrap();
    let e = m
        .add_perturbation(Perturbation {
            oscillator: 99,
            start_s: 1.0,
            end_s: 2.0,
            value: [1.0, 0.0, 0.0, 0.0],
        })
        .unwrap_err();
    assert!(e.to_string().contains("oscillator 99"), "{e}");
    let mut q = p.clone();
    q.coupling_weight = -1.0;
    let e = MathsCpg::new(q, inputs, DT).unwrap_err();
    assert!(e.to_string().contains("coupling_weight"), "{e}");
}

/// Parameters round-trip through JSON; unknown keys are rejected; missing keys take defaults.
#[test]
fn params_serde() {
    for p in [CpgParams::paper(), CpgParams::published()] {
        let s = serde_json::to_string(&p).unwrap();
        let q: CpgParams = serde_json::from_str(&s).unwrap();
        assert_eq!(p, q);
    }
    let e = serde_json::from_str::<CpgParams>(r#"{"n_segmentz": 8}"#).unwrap_err();
    assert!(e.to_string().contains("n_segmentz"), "{e}");
    let q: CpgParams = serde_json::from_str(r#"{"alpha": 0.2}"#).unwrap();
    assert_eq!(q.alpha, 0.2);
    assert_eq!(q.n_segments, 8);
}

/// The fitted phase of x_4 relative to x_0 is the lock: θ_4 − θ_0 = −2·2π/8 (wave head to tail).
#[test]
fn oscillator_phases_follow_index_convention() {
    let p = CpgParams::paper();
    let inputs = CpgInputs::constant(Drives::both(3.0), random(2));
    let tr = simulate(&p, &inputs, 20.0);
    let r = tr.range(15.0, 20.0);
    let f = p.drive.nu_hz(3.0);
    let fit = |i: usize| fit_sine(&tr.x[i][r.clone()], DT, tr.time_s[r.start], f).unwrap();
    let d = cpg::metrics::wrap_pi(fit(4).phase_rad - fit(0).phase_rad);
    assert!((d + PI / 2.0).abs() < 2f64.to_radians(), "{d}");
    let lr = cpg::metrics::wrap_pi(fit(1).phase_rad - fit(0).phase_rad);
    assert!((lr.abs() - PI).abs() < 2f64.to_radians(), "{lr}");
}
