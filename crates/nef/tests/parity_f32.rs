//! Parity of the float32 mode ([`Precision::F32`]) with Python Nengo 4.1 run with
//! `nengo.rc["precision"]["bits"] = "32"`, side by side: the Nengo numbers are produced now, by
//! `tests/parity/nengo_ref.py` (its optional `precision` key) in the venv of
//! `scripts/nengo-venv.sh`. The tolerances are those of f32 arithmetic (stated per test); the
//! f64 parity is in `parity.rs`.

mod common;
use common::{channel, matf, nengo, vecf};
use nef::neurons::StepOutput;
use nef::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::json;

/// LIF traces in f32 against Nengo's `LIF.step` on float32 arrays, 150 steps of constant,
/// stepped, near-threshold, negative and random currents, both layouts (min_voltage 0 and
/// −0.5). The whole-step factor is formed as Nengo forms it (`expm1(−dt/τ_rc)` in f32); our
/// partial-step expm1 and the spike-time log1p are polynomials (≤ 1 ulp from the exact value)
/// where NumPy calls float32 libm, and the partial step multiplies by 1/τ_rc where Nengo
/// divides. A spike time then differs by τ_rc·Δv/(J−1) (an ulp of v near threshold is
/// 1.2e-7), which a partial step turns back into a voltage difference J·Δr/τ_rc.
/// Tolerances: the same spikes in every step; every voltage within 1e-6 (≈ 8 ulp at 1) and
/// 99 % within 2.4e-7 (2 ulp); every refractory time within 2e-9 s (≈ 8 ulp at 2.5 ms) and
/// 99 % within 1e-9 s.
#[test]
fn f32_lif_voltage_traces_and_spikes_match_nengo_float32() {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let (n, steps, dt) = (8, 150, 0.001);
    let v0: Vec<f64> = (0..n).map(|_| rng.random::<f32>() as f64).collect();
    let currents: Vec<Vec<f64>> = (0..steps)
        .map(|s| {
            (0..n)
                .map(|i| match i {
                    0 => 10.0,
                    1 => {
                        if s < 40 {
                            0.0
                        } else {
                            3.0
                        }
                    }
                    2 => 1.0 + 1e-6f32 as f64,
                    3 => -2.0,
                    _ => rng.random_range(-1.0f32..25.0) as f64,
                })
                .collect()
        })
        .collect();
    for &min_voltage in &[0.0, -0.5] {
        let r = nengo(
            json!({"cmd": "lif_trace", "currents": currents, "v0": v0, "dt": dt, "tau_rc": 0.02,
                   "tau_ref": 0.002, "min_voltage": min_voltage, "precision": 32}),
        );
        let (vn, rn, sn) = (
            matf(&r["voltage"]),
            matf(&r["refractory_time"]),
            matf(&r["spiked"]),
        );
        // Nengo's values really are float32 numbers
        assert!(vn.iter().flatten().all(|&v| v == v as f32 as f64));
        let lif = Lif {
            min_voltage,
            ..Lif::default()
        };
        let mut st = lif.init_state(v0.clone()).to_precision::<f32>();
        let mut out = StepOutput::default();
        let (mut spikes, mut worst_v, mut worst_r) = (0, 0.0f64, 0.0f64);
        let (mut close_v, mut close_r, mut total_r) = (0usize, 0usize, 0usize);
        for s in 0..steps {
            let j: Vec<f32> = currents[s].iter().map(|&x| x as f32).collect();
            lif.step_f32(dt, &j, &mut st, &mut out);
            for i in 0..n {
                let v = st.voltage_at(i) as f64;
                worst_v = worst_v.max((v - vn[s][i]).abs());
                close_v += ((v - vn[s][i]).abs() <= 2.4e-7) as usize;
                assert!(
                    (v - vn[s][i]).abs() <= 1e-6,
                    "min_voltage {min_voltage}, step {s} neuron {i}: v {v} vs Nengo {}",
                    vn[s][i]
                );
                // the packed layout keeps Nengo's r while it is at least dt, 0 below
                let r_expected = match st.layout() {
                    StateLayout::PackedLif if (rn[s][i] - dt).abs() <= 1e-8 => None,
                    StateLayout::PackedLif if rn[s][i] < dt => Some(0.0),
                    _ => Some(rn[s][i]),
                };
                if let Some(r_expected) = r_expected {
                    let r = st.refractory_time_at(i) as f64;
                    worst_r = worst_r.max((r - r_expected).abs());
                    close_r += ((r - r_expected).abs() <= 1e-9) as usize;
                    total_r += 1;
                    assert!(
                        (r - r_expected).abs() <= 2e-9,
                        "step {s} neuron {i}: r {r} vs {r_expected} (Nengo {})",
                        rn[s][i]
                    );
                }
                let spiked = out.spiked.contains(&(i as u32));
                assert_eq!(spiked, sn[s][i] > 0.5, "step {s} neuron {i}: spike");
                spikes += spiked as usize;
            }
        }
        let frac_v = close_v as f64 / (steps * n) as f64;
        let frac_r = close_r as f64 / total_r as f64;
        eprintln!(
            "min_voltage {min_voltage}: {spikes} spikes, worst |Δv| {worst_v:.2e}, |Δr| \
             {worst_r:.2e}; within 2 ulp: {frac_v:.3} of v, within 1e-9 s: {frac_r:.3} of r"
        );
        assert!(frac_v >= 0.99 && frac_r >= 0.99, "v {frac_v}, r {frac_r}");
        assert!(spikes > 100, "the trace must exercise spiking ({spikes})");
    }
}

/// Decoders for identical activities (a nef-built ensemble's, sent to Nengo) with Nengo's
/// precision 32: float32 targets, the float64 Cholesky solve, float32 decoders. Ours: the
/// decoders an F32 simulator steps with (two connections solved with each `reg`, the f64 solve
/// rounded once to f32 at assembly, read back by `Simulator::connection_decoders`). Tolerance:
/// 1e-6 of the largest decoder (the f64 parity's bound; the two roundings to f32 add ≤ 1 ulp,
/// 6e-8 relative).
#[test]
fn f32_decoders_match_nengo_float32_for_identical_activities() {
    let mut net = Network::new();
    let e = net.add_ensemble(Ensemble::new(60, 2).n_eval_points(400));
    net.probe(Probe::decoded(e));
    // the decoders compared are those the F32 simulator steps with (assembled, rounded)
    let post = net.add_ensemble(Ensemble::new(10, 2));
    let conns: Vec<ConnectionId> = [0.1, 0.01]
        .iter()
        .map(|&reg| {
            net.connect(
                e,
                post,
                Connection::new()
                    .function(2, |x| vec![x[0] * x[1], (3.0 * x[1]).sin()])
                    .solver(Solver::LstsqL2 { reg }),
            )
        })
        .collect();
    let opts = BuildOptions {
        cache: CachePolicy::Disabled,
        precision: Precision::F32,
        ..Default::default()
    };
    let model = build(&net, 0.001, 4, &opts).unwrap();
    assert_eq!(model.precision, Precision::F32);
    let ens = &model.ensembles[0];
    let a = nef::builder::activities(ens);
    let (m, n) = (a.nrows(), a.ncols());
    let rows: Vec<Vec<f64>> = (0..m)
        .map(|i| (0..n).map(|j| a[(i, j)]).collect())
        .collect();
    let ep = &ens.eval_points;
    let y: Vec<f64> = (0..m)
        .flat_map(|i| [ep[2 * i] * ep[2 * i + 1], (3.0 * ep[2 * i + 1]).sin()])
        .collect();
    let yrows: Vec<Vec<f64>> = y.chunks(2).map(|c| c.to_vec()).collect();
    let sim = Simulator::from_model(std::sync::Arc::new(model.clone()), Some(1)).unwrap();
    for (&reg, &conn) in [0.1, 0.01].iter().zip(&conns) {
        let r = nengo(
            json!({"cmd": "decoders", "activities": rows, "targets": yrows, "reg": reg, "precision": 32}),
        );
        let want = matf(&r["decoders"]);
        assert!(want.iter().flatten().all(|&w| w == w as f32 as f64));
        let dec = sim.connection_decoders(conn).unwrap();
        assert_eq!(dec.len(), n * 2);
        assert!(
            dec.iter().all(|&d| d == d as f32 as f64),
            "not f32 decoders"
        );
        let scale = want.iter().flatten().fold(0.0f64, |s, v| s.max(v.abs()));
        let mut worst = 0.0f64;
        for j in 0..n {
            for k in 0..2 {
                let diff = (dec[j * 2 + k] as f64 - want[j][k]).abs();
                worst = worst.max(diff / scale);
                assert!(
                    diff <= 1e-6 * scale,
                    "reg {reg} decoder [{j}][{k}]: {diff:e}"
                );
            }
        }
        eprintln!("reg {reg}: worst decoder difference {worst:.2e} of the largest");
        assert!(vecf(&r["rmses"])[0] > 0.0);
    }
}

/// The decoded channel's RMSE against the ideal (Direct) channel, 10 seeds, 100 neurons, 2 s:
/// nef in f32 against Nengo with precision 32, means within 10 % (the f64 parity's bound:
/// different random streams give different neurons; docs/semantics.md §6).
#[test]
fn f32_channel_rmse_statistically_matches_nengo_float32() {
    let seeds: Vec<u64> = (0..10).collect();
    for (func, square) in [("identity", false), ("square", true)] {
        let r = nengo(
            json!({"cmd": "channel_rmse", "n_neurons": 100, "function": func, "seeds": seeds,
                   "seconds": 2.0, "dt": 0.001, "t_skip": 0.1, "precision": 32}),
        );
        let nengo_mean = r["mean"].as_f64().unwrap();
        let ours: Vec<f64> = seeds.iter().map(|&s| channel_rmse_f32(square, s)).collect();
        let mean = ours.iter().sum::<f64>() / ours.len() as f64;
        eprintln!("f32 channel {func}: nef mean RMSE {mean:.5}, nengo (float32) {nengo_mean:.5}");
        assert!(
            (mean - nengo_mean).abs() <= 0.10 * nengo_mean,
            "{func}: nef {mean} vs nengo {nengo_mean}"
        );
    }
}

/// RMSE of the F32 spiking channel (100 neurons, 2 s, from 0.1 s) against the Direct channel.
fn channel_rmse_f32(square: bool, seed: u64) -> f64 {
    let run = |direct: bool, precision: Precision| {
        let (net, p) = channel(100, square, direct);
        let mut o = common::opts(1);
        o.build.precision = precision;
        let mut sim = Simulator::with_options(&net, 0.001, seed, o).unwrap();
        sim.run(2.0).unwrap();
        sim.data(p).clone()
    };
    let (s, d) = (run(false, Precision::F32), run(true, Precision::F64));
    let (mut acc, mut k) = (0.0, 0);
    for i in 0..s.rows() {
        if s.times[i] >= 0.1 - 1e-12 {
            acc += (s.row(i)[0] - d.row(i)[0]).powi(2);
            k += 1;
        }
    }
    (acc / k as f64).sqrt()
}
