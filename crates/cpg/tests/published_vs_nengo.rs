//! The `published` maths model and the Direct-mode `nef` model against live Nengo 4.1 Direct-mode
//! runs of the authors' network (`scripts/nengo_direct_published.py DL DR 12 -`, Ψ every 10 ms),
//! produced at test time (Python with nengo 4.1: `SCPG_NENGO_PYTHON`, else the repo's
//! `.venv-nengo`; ≈ 15 s of CPU per run).

use cpg::metrics::{gait_report, nrmse_best_alignment};
use cpg::{run, CpgInputs, CpgParams, Drives, InitialState, MathsCpg, SpikingCpg};
use serde::Deserialize;
use std::sync::OnceLock;

#[derive(Deserialize)]
#[allow(dead_code)]
struct Stats {
    frequency_hz: f64,
    amplitude_rad: f64,
    mean_rad: f64,
    phase_rad: f64,
    first_upcrossing_s: f64,
}

#[derive(Deserialize)]
#[allow(dead_code)]
struct Fixture {
    nengo: String,
    drives: [f64; 2],
    dt_s: f64,
    sample_every_s: f64,
    t_s: Vec<f64>,
    psi_rad: Vec<Vec<f64>>,
    stats_after_6s: Vec<Stats>,
}

/// Runs the Nengo replica at drives (dl, dr) for 12 s and parses its JSON.
fn nengo_run(dl: &str, dr: &str) -> Fixture {
    let script = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/scripts/nengo_direct_published.py"
    );
    let out = std::process::Command::new(nengo_python())
        .args([script, dl, dr, "12", "-"])
        .output()
        .expect("start the Nengo replica");
    assert!(
        out.status.success(),
        "nengo_direct_published.py failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("JSON from the replica")
}

/// The live Nengo run at drives (3, 3), shared by the tests of this file (run once).
fn fixture() -> &'static Fixture {
    static RUN: OnceLock<Fixture> = OnceLock::new();
    RUN.get_or_init(|| nengo_run("3", "3"))
}

#[test]
fn published_maths_matches_nengo_direct_trace() {
    let fx = fixture();
    assert_eq!(fx.nengo, "4.1.0");
    eprintln!(
        "Nengo {} Direct at (3, 3): {:?}",
        fx.nengo,
        fx.stats_after_6s
            .iter()
            .map(|s| (s.frequency_hz, s.amplitude_rad))
            .collect::<Vec<_>>()
    );
    let p = CpgParams::published();
    let inputs = CpgInputs::constant(Drives::new(fx.drives[0], fx.drives[1]), InitialState::Zero);
    let mut m = MathsCpg::new(p.clone(), inputs.clone(), fx.dt_s).unwrap();
    let tr = run(&mut m, &inputs, 12.0).unwrap();
    let rep = gait_report(&tr, 6.0, 12.0).unwrap();

    // Nengo's Lowpass(τ) is discretised by zero-order hold: per step it moves (1 − e^{−dt/τ}) of
    // the way, not dt/τ, so every rate of the 0.3 s recurrence runs (1 − e^{−dt/τ})/(dt/τ) =
    // 0.99834 times the ODE's. That alone predicts Nengo's frequency from ours.
    let x = fx.dt_s / p.published.tau_s;
    let zoh = (1.0 - (-x).exp()) / x;
    for (k, s) in fx.stats_after_6s.iter().enumerate() {
        let f_ode = rep.frequency_hz_per_joint[k];
        assert!(((f_ode - s.frequency_hz) / s.frequency_hz).abs() < 0.005);
        let predicted = f_ode * zoh;
        assert!(
            ((predicted - s.frequency_hz) / s.frequency_hz).abs() < 1e-4,
            "joint {k}: ODE {f_ode} × ZOH = {predicted} vs Nengo {}",
            s.frequency_hz
        );
        let a = rep.psi_amplitude_rad[k];
        assert!(
            ((a - s.amplitude_rad) / s.amplitude_rad).abs() < 0.002,
            "joint {k}: {a} vs {}",
            s.amplitude_rad
        );
        assert!((rep.psi_mean_rad[k] - s.mean_rad).abs() < 1e-3);
    }
    // Neighbour lags from Nengo's fitted phases (same frequency for all joints).
    for k in 1..8 {
        let nengo_lag = cpg::metrics::wrap_pi(
            fx.stats_after_6s[k - 1].phase_rad - fx.stats_after_6s[k].phase_rad,
        );
        assert!(
            (rep.neighbour_lag_rad[k - 1] - nengo_lag).abs() < 0.2f64.to_radians(),
            "joint {k}: {} vs {nengo_lag}",
            rep.neighbour_lag_rad[k - 1]
        );
    }
    // Whole waveform over 6–12 s: after the best time shift the traces agree within 3 % NRMSE
    // (what is left is the 0.17 % frequency difference accumulating phase).
    let step = (fx.sample_every_s / fx.dt_s).round() as usize;
    let i0 = fx.t_s.iter().position(|&t| t >= 6.0 - 1e-9).unwrap();
    for k in 0..8 {
        let ours: Vec<f64> = (i0..fx.t_s.len())
            .map(|j| tr.psi_rad[k][(j + 1) * step - 1])
            .collect();
        for (j, t) in (i0..fx.t_s.len()).zip(&fx.t_s[i0..]) {
            assert!((tr.time_s[(j + 1) * step - 1] - t).abs() < 1e-9);
        }
        let (e, shift) =
            nrmse_best_alignment(&ours, &fx.psi_rad[k][i0..], fx.sample_every_s, 0.3).unwrap();
        eprintln!("joint {k}: NRMSE vs Nengo Direct {e:.4} at shift {shift:.3} s");
        assert!(e < 0.03, "joint {k}: NRMSE {e} (shift {shift} s)");
    }
}

/// Python with nengo 4.1 (`SCPG_NENGO_PYTHON`, else the repo's `.venv-nengo`).
fn nengo_python() -> std::path::PathBuf {
    if let Some(p) = std::env::var_os("SCPG_NENGO_PYTHON") {
        return p.into();
    }
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../.venv-nengo/bin/python");
    assert!(
        p.exists(),
        "this parity test needs Python with nengo 4.1: run `bash scripts/nengo-venv.sh` (the \
         README test command does) or set SCPG_NENGO_PYTHON"
    );
    p
}

/// Live run of the Nengo replica at asymmetric drives (4, 3) (about 15 s of CPU): the ODE's
/// frequency times the zero-order-hold factor, its amplitudes and its lags match Nengo's.
#[test]
fn published_maths_matches_live_nengo_direct_asymmetric() {
    let fx = nengo_run("4", "3");
    let p = CpgParams::published();
    let inputs = CpgInputs::constant(Drives::new(4.0, 3.0), InitialState::Zero);
    let mut m = MathsCpg::new(p.clone(), inputs.clone(), fx.dt_s).unwrap();
    let tr = run(&mut m, &inputs, 12.0).unwrap();
    let rep = gait_report(&tr, 6.0, 12.0).unwrap();
    let x = fx.dt_s / p.published.tau_s;
    let zoh = (1.0 - (-x).exp()) / x;
    for (k, s) in fx.stats_after_6s.iter().enumerate() {
        let predicted = rep.frequency_hz_per_joint[k] * zoh;
        eprintln!(
            "(4, 3) joint {k}: Nengo {:.5} Hz {:.4} rad, ODE {:.5} Hz (x ZOH {predicted:.5}) {:.4} rad",
            s.frequency_hz, s.amplitude_rad, rep.frequency_hz_per_joint[k], rep.psi_amplitude_rad[k]
        );
        assert!(
            ((predicted - s.frequency_hz) / s.frequency_hz).abs() < 2e-4,
            "joint {k}: {predicted} vs {}",
            s.frequency_hz
        );
        let a = rep.psi_amplitude_rad[k];
        assert!(
            ((a - s.amplitude_rad) / s.amplitude_rad).abs() < 0.005,
            "joint {k}: {a}"
        );
    }
    for k in 1..8 {
        let nengo_lag = cpg::metrics::wrap_pi(
            fx.stats_after_6s[k - 1].phase_rad - fx.stats_after_6s[k].phase_rad,
        );
        assert!((rep.neighbour_lag_rad[k - 1] - nengo_lag).abs() < 0.5f64.to_radians());
    }
    // The Nengo 4.1 Direct run of docs/cpg.md §9 gave 0.776 Hz and 0.249 rad at (4, 3).
    assert!((rep.frequency_hz - 0.776).abs() / 0.776 < 0.01);
}

/// The Direct-mode `nef` network (same schedule as Nengo: ZOH synapses, one step of delay per
/// filtered hop, the kick Node evaluated at each step's time) reproduces the live Nengo Direct
/// run of the same network: Ψ of every joint within 1e-3 rad at every 10 ms sample.
#[test]
fn published_direct_mode_matches_nengo_direct_trace() {
    let fx = fixture();
    let p = CpgParams::published();
    let inputs = CpgInputs::constant(Drives::new(fx.drives[0], fx.drives[1]), InitialState::Zero);
    let mut m = SpikingCpg::direct(p, inputs.clone(), fx.dt_s).unwrap();
    let tr = run(&mut m, &inputs, 12.0).unwrap();
    let step = (fx.sample_every_s / fx.dt_s).round() as usize;
    let mut worst: f64 = 0.0;
    for k in 0..8 {
        for (j, t) in fx.t_s.iter().enumerate() {
            let i = (j + 1) * step - 1;
            assert!((tr.time_s[i] - t).abs() < 1e-9);
            worst = worst.max((tr.psi_rad[k][i] - fx.psi_rad[k][j]).abs());
        }
    }
    eprintln!("Direct-mode nef vs Nengo Direct at (3, 3): max |ΔΨ| = {worst:.3e} rad over 12 s");
    assert!(worst < 1e-3, "max |ΔΨ| = {worst} rad");
    let rep = gait_report(&tr, 6.0, 12.0).unwrap();
    for (k, s) in fx.stats_after_6s.iter().enumerate() {
        assert!(
            ((rep.frequency_hz_per_joint[k] - s.frequency_hz) / s.frequency_hz).abs() < 1e-4,
            "joint {k}: {} vs {}",
            rep.frequency_hz_per_joint[k],
            s.frequency_hz
        );
    }
}
