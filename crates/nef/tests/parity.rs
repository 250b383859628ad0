//! Parity with Python Nengo 4.1, side by side: the numbers on the Nengo side are produced now, by
//! `tests/parity/nengo_ref.py` in the venv the test command creates (`scripts/nengo-venv.sh`).

mod common;
use common::{channel_rmse, matf, nengo, opts, run_case, vecf};
use nef::neurons::{lif_max_rate_intercept, lif_rate, StepOutput};
use nef::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::json;

fn rel_close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * a.abs().max(b.abs()).max(1.0)
}

#[test]
fn gain_bias_and_rates_match_nengo() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let n = 200;
    let max_rates: Vec<f64> = (0..n).map(|_| rng.random_range(10.0..490.0)).collect();
    let intercepts: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..0.95)).collect();
    let (tau_rc, tau_ref) = (0.02, 0.002);
    let r = nengo(
        json!({"cmd": "gain_bias", "max_rates": max_rates, "intercepts": intercepts, "tau_rc": tau_rc, "tau_ref": tau_ref}),
    );
    let (g, b) = (vecf(&r["gain"]), vecf(&r["bias"]));
    let lif = Lif::default();
    for i in 0..n {
        let (gi, bi) = lif.gain_bias(max_rates[i], intercepts[i]);
        assert!(
            rel_close(gi, g[i], 1e-9) && rel_close(bi, b[i], 1e-9),
            "neuron {i}: ({gi}, {bi}) vs ({}, {})",
            g[i],
            b[i]
        );
    }
    let r = nengo(
        json!({"cmd": "max_rates_intercepts", "gain": g, "bias": b, "tau_rc": tau_rc, "tau_ref": tau_ref}),
    );
    let (m, c) = (vecf(&r["max_rates"]), vecf(&r["intercepts"]));
    for i in 0..n {
        let (mi, ci) = lif_max_rate_intercept(g[i], b[i], tau_rc, tau_ref);
        assert!(
            rel_close(mi, m[i], 1e-9) && rel_close(ci, c[i], 1e-9),
            "neuron {i}"
        );
    }
    let j: Vec<f64> = (0..300)
        .map(|k| 0.5 + k as f64 * 0.07)
        .chain([1.0, 1.0 + 1e-9, 1.01])
        .collect();
    let r = nengo(json!({"cmd": "lif_rates", "j": j, "tau_rc": tau_rc, "tau_ref": tau_ref}));
    for (x, want) in j.iter().zip(vecf(&r["rates"])) {
        assert!(
            rel_close(lif_rate(*x, tau_rc, tau_ref), want, 1e-9),
            "J = {x}"
        );
    }
}

#[test]
fn lif_voltage_traces_match_nengo() {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let (n, steps, dt) = (8, 150, 0.001);
    let v0: Vec<f64> = (0..n).map(|_| rng.random::<f64>()).collect();
    // constant, stepped and noisy currents around and above threshold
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
                    2 => 1.0 + 1e-6,
                    3 => -2.0,
                    _ => rng.random_range(-1.0..25.0),
                })
                .collect()
        })
        .collect();
    for &min_voltage in &[0.0, -0.5] {
        let r = nengo(
            json!({"cmd": "lif_trace", "currents": currents, "v0": v0, "dt": dt, "tau_rc": 0.02, "tau_ref": 0.002, "min_voltage": min_voltage}),
        );
        let (vn, rn, sn) = (
            matf(&r["voltage"]),
            matf(&r["refractory_time"]),
            matf(&r["spiked"]),
        );
        let lif = Lif {
            min_voltage,
            ..Lif::default()
        };
        let mut st = lif.init_state(v0.clone());
        let packed = if min_voltage == 0.0 {
            StateLayout::PackedLif
        } else {
            StateLayout::Separate
        };
        assert_eq!(st.layout(), packed);
        let mut out = StepOutput::default();
        let mut spikes = 0;
        for s in 0..steps {
            lif.step(dt, &currents[s], &mut st, &mut out);
            for i in 0..n {
                assert!(
                    (st.voltage_at(i) - vn[s][i]).abs() <= 1e-9,
                    "step {s} neuron {i}: v {} vs {}",
                    st.voltage_at(i),
                    vn[s][i]
                );
                // the packed layout (min_voltage 0) keeps Nengo's r while it is at least dt,
                // 0 below (where it no longer affects the next step)
                let r_expected = match st.layout() {
                    StateLayout::PackedLif if (rn[s][i] - dt).abs() <= 1e-9 => None,
                    StateLayout::PackedLif if rn[s][i] < dt => Some(0.0),
                    _ => Some(rn[s][i]),
                };
                if let Some(r_expected) = r_expected {
                    assert!(
                        (st.refractory_time_at(i) - r_expected).abs() <= 1e-9,
                        "step {s} neuron {i}: r {} vs {} (Nengo {})",
                        st.refractory_time_at(i),
                        r_expected,
                        rn[s][i]
                    );
                }
                let spiked = out.spiked.contains(&(i as u32));
                assert_eq!(spiked, sn[s][i] > 0.5, "step {s} neuron {i}: spike");
                spikes += spiked as usize;
            }
        }
        assert!(
            spikes > 100,
            "the trace must exercise spiking ({spikes} spikes)"
        );
    }
}

/// LstsqL2nz: per-neuron noise from the fraction of eval points where each neuron is active;
/// an ensemble with narrow tuning (high intercepts) so the fractions differ a lot.
#[test]
fn lstsq_l2nz_decoders_match_nengo() {
    let mut net = Network::new();
    let e = net.add_ensemble(
        Ensemble::new(50, 1)
            .n_eval_points(300)
            .intercepts(Dist::uniform(0.3, 0.95))
            .eval_points(Dist::uniform(-0.8, 0.8)),
    );
    net.probe(Probe::decoded(e));
    let opts = BuildOptions {
        cache: CachePolicy::Disabled,
        progress: None,
        cancel: None,
        ..Default::default()
    };
    let model = build(&net, 0.001, 9, &opts).unwrap();
    let ens = &model.ensembles[0];
    let a = nef::builder::activities(ens);
    let (m, n) = (a.nrows(), a.ncols());
    let rows: Vec<Vec<f64>> = (0..m)
        .map(|i| (0..n).map(|j| a[(i, j)]).collect())
        .collect();
    let y: Vec<f64> = ens.eval_points.iter().map(|x| x * x).collect();
    let yrows: Vec<Vec<f64>> = y.iter().map(|v| vec![*v]).collect();
    let zero_cols = (0..n).filter(|&j| (0..m).all(|i| a[(i, j)] == 0.0)).count();
    assert!(zero_cols > 0, "the test wants some never-active neurons");
    for &reg in &[0.1, 0.02] {
        let r = nengo(
            json!({"cmd": "decoders", "activities": rows, "targets": yrows,
                             "reg": reg, "solver": "LstsqL2nz"}),
        );
        let want = matf(&r["decoders"]);
        let got = nef::builder::lstsq_l2nz(a.as_ref(), &[&y], &[1], reg).unwrap();
        let plain = nef::builder::lstsq_l2(a.as_ref(), &[&y], &[1], reg).unwrap();
        let scale = want.iter().flatten().fold(0.0f64, |s, v| s.max(v.abs()));
        let mut differs = 0.0f64;
        for (j, w) in want.iter().enumerate() {
            assert!(
                (got[0].0[j] - w[0]).abs() <= 1e-7 * scale,
                "reg {reg} decoder {j}: {} vs Nengo {}",
                got[0].0[j],
                w[0]
            );
            differs = differs.max((plain[0].0[j] - w[0]).abs());
        }
        assert!(
            differs > 1e-4 * scale,
            "LstsqL2 would pass too: the test cannot tell"
        );
        assert!(rel_close(got[0].1[0], vecf(&r["rmses"])[0], 1e-6));
    }
}

#[test]
fn decoders_match_nengo_for_identical_activities() {
    // activities and eval points from a nef-built ensemble, targets from two functions
    let mut net = Network::new();
    let e = net.add_ensemble(Ensemble::new(60, 2).n_eval_points(400));
    net.probe(Probe::decoded(e));
    let model = build(
        &net,
        0.001,
        4,
        &BuildOptions {
            cache: CachePolicy::Disabled,
            progress: None,
            cancel: None,
            ..Default::default()
        },
    )
    .unwrap();
    let ens = &model.ensembles[0];
    let a = nef::builder::activities(ens);
    let (m, n) = (a.nrows(), a.ncols());
    let rows: Vec<Vec<f64>> = (0..m)
        .map(|i| (0..n).map(|j| a[(i, j)]).collect())
        .collect();
    let ep = &ens.eval_points;
    let y: Vec<f64> = (0..m)
        .flat_map(|i| {
            [
                ep[2 * i] * ep[2 * i + 1],
                ep[2 * i].powi(2),
                (3.0 * ep[2 * i + 1]).sin(),
            ]
        })
        .collect();
    let yrows: Vec<Vec<f64>> = y.chunks(3).map(|c| c.to_vec()).collect();
    for &reg in &[0.1, 0.01] {
        let r = nengo(json!({"cmd": "decoders", "activities": rows, "targets": yrows, "reg": reg}));
        let want = matf(&r["decoders"]);
        let rmses = vecf(&r["rmses"]);
        let got = nef::builder::lstsq_l2(a.as_ref(), &[&y], &[3], reg).unwrap();
        let (dec, our_rmses) = &got[0];
        let scale = want.iter().flatten().fold(0.0f64, |s, v| s.max(v.abs()));
        for j in 0..n {
            for k in 0..3 {
                assert!(
                    (dec[j * 3 + k] - want[j][k]).abs() <= 1e-6 * scale,
                    "reg {reg} decoder [{j}][{k}]"
                );
            }
        }
        for k in 0..3 {
            assert!(rel_close(our_rmses[k], rmses[k], 1e-6), "rmse {k}");
        }
    }
}

#[test]
fn delay_tables_match_nengo_exactly() {
    let steps = 12;
    let r = nengo(json!({"cmd": "delay_table", "dt": 0.001, "steps": steps}));
    let cases = r["cases"].as_object().unwrap();
    assert!(cases.len() >= 9);
    for (name, want) in cases {
        let want = vecf(want);
        let (got, _) = run_case(name, steps);
        assert_eq!(got.len(), want.len(), "{name}: rows");
        // exact delays: the same steps are zero / non-zero, and the values agree
        for (k, (g, w)) in got.iter().zip(&want).enumerate() {
            assert_eq!(*g == 0.0, *w == 0.0, "{name} step {}: {g} vs {w}", k + 1);
            assert!(
                (g - w).abs() <= 1e-12 * w.abs().max(1.0),
                "{name} step {}: {g} vs {w}",
                k + 1
            );
        }
    }
    let (_, t) = run_case("sample_every", steps);
    assert_eq!(t.len(), vecf(&r["sample_every_t"]).len());
}

#[test]
fn betaincinv_matches_scipy() {
    let mut a = Vec::new();
    let mut b = Vec::new();
    let mut y = Vec::new();
    for &aa in &[0.5, 1.0, 1.5, 2.0, 3.5] {
        for k in 0..=20 {
            a.push(aa);
            b.push(0.5);
            y.push(k as f64 / 20.0);
        }
    }
    let r = nengo(json!({"cmd": "betaincinv", "a": a, "b": b, "y": y}));
    for (i, want) in vecf(&r["x"]).iter().enumerate() {
        let got = nef::dists::betaincinv(a[i], b[i], y[i]);
        assert!(
            (got - want).abs() < 1e-10,
            "betaincinv({}, {}, {}) = {got}, scipy {want}",
            a[i],
            b[i],
            y[i]
        );
    }
}

#[test]
fn channel_rmse_statistically_matches_nengo() {
    let seeds: Vec<u64> = (0..10).collect();
    for (func, square) in [("identity", false), ("square", true)] {
        let r = nengo(
            json!({"cmd": "channel_rmse", "n_neurons": 100, "function": func, "seeds": seeds, "seconds": 2.0, "dt": 0.001, "t_skip": 0.1}),
        );
        let nengo_mean = r["mean"].as_f64().unwrap();
        let ours: Vec<f64> = seeds
            .iter()
            .map(|&s| channel_rmse(100, square, s, 2.0, 0.1))
            .collect();
        let mean = ours.iter().sum::<f64>() / ours.len() as f64;
        eprintln!(
            "channel {func}: nef mean RMSE {mean:.5} (per seed {ours:.4?}), nengo {nengo_mean:.5}"
        );
        assert!(
            (mean - nengo_mean).abs() <= 0.10 * nengo_mean,
            "{func}: nef {mean} vs nengo {nengo_mean}"
        );
    }
    let _ = opts(1);
}

/// RectifiedLinear and SpikingRectifiedLinear: gain/bias, their inverse and the rate curve
/// against Nengo 4.1's classes, for random max rates and intercepts and currents around 0.
#[test]
fn rectified_linear_gain_bias_and_rates_match_nengo() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let n = 200;
    let max_rates: Vec<f64> = (0..n).map(|_| rng.random_range(10.0..490.0)).collect();
    let intercepts: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..0.95)).collect();
    let j: Vec<f64> = (0..101)
        .map(|k| -2.0 + k as f64 * 0.07)
        .chain([0.0, -0.0, 1e-300])
        .collect();
    let amplitude = 0.7;
    let r = nengo(
        json!({"cmd": "relu", "amplitude": amplitude, "max_rates": max_rates, "intercepts": intercepts, "j": j}),
    );
    let models: [(&str, Box<dyn NeuronType>); 2] = [
        ("rate", Box::new(RectifiedLinear { amplitude })),
        ("spiking", Box::new(SpikingRectifiedLinear { amplitude })),
    ];
    for (key, model) in models {
        let want = &r[key];
        let (g, b) = (vecf(&want["gain"]), vecf(&want["bias"]));
        let (m, c) = (vecf(&want["max_rates"]), vecf(&want["intercepts"]));
        for i in 0..n {
            let (gi, bi) = model.gain_bias(max_rates[i], intercepts[i]);
            assert!(
                rel_close(gi, g[i], 1e-12) && rel_close(bi, b[i], 1e-12),
                "{key} neuron {i}: ({gi}, {bi}) vs ({}, {})",
                g[i],
                b[i]
            );
            let (mi, ci) = model.max_rate_intercept(g[i], b[i]);
            assert!(
                rel_close(mi, m[i], 1e-12) && rel_close(ci, c[i], 1e-12),
                "{key} neuron {i}: inverse ({mi}, {ci}) vs ({}, {})",
                m[i],
                c[i]
            );
        }
        for (x, want) in j.iter().zip(vecf(&want["rates"])) {
            assert_eq!(model.rate(*x), want, "{key}: rate at J = {x}");
        }
    }
}

/// SpikingRectifiedLinear's step against Nengo's, bit for bit: voltages after every step and
/// the spike count of every neuron (several per step where J·dt > 1), for currents that are
/// negative, fractional and large.
#[test]
fn spiking_rectified_linear_trace_matches_nengo_bit_for_bit() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let (n, steps, dt, amplitude) = (40, 300, 0.001, 1.3);
    let v0: Vec<f64> = (0..n).map(|_| rng.random_range(0.0..1.0)).collect();
    let currents: Vec<Vec<f64>> = (0..steps)
        .map(|_| {
            (0..n)
                .map(|i| rng.random_range(-200.0..800.0) * (1.0 + 4.0 * (i % 3) as f64))
                .collect()
        })
        .collect();
    let r = nengo(
        json!({"cmd": "spiking_relu_trace", "amplitude": amplitude, "dt": dt, "v0": v0, "currents": currents}),
    );
    let (want_v, want_s) = (matf(&r["voltage"]), &r["spikes"]);
    let model = SpikingRectifiedLinear { amplitude };
    let mut st = model.init_state(v0.clone());
    let mut out = StepOutput::default();
    let mut multi = 0;
    for (k, j) in currents.iter().enumerate() {
        model.step(dt, j, &mut st, &mut out);
        let mut counts = vec![0u64; n];
        for &i in &out.spiked {
            counts[i as usize] += 1;
        }
        multi += counts.iter().filter(|&&c| c > 1).count();
        for i in 0..n {
            assert_eq!(
                st.voltage_at(i).to_bits(),
                want_v[k][i].to_bits(),
                "step {k} neuron {i}: voltage {} vs {}",
                st.voltage_at(i),
                want_v[k][i]
            );
            assert_eq!(
                counts[i],
                want_s[k][i].as_u64().unwrap(),
                "step {k} neuron {i}: spikes"
            );
        }
    }
    assert!(
        multi > 0,
        "the trace has steps with several spikes of one neuron"
    );
}

/// The synapses checked against Nengo: nef's and the `synapse` spec of `nengo_ref.py`.
fn synapse_cases() -> Vec<(&'static str, Synapse, serde_json::Value)> {
    let lf = |num: &[f64], den: &[f64], analog: bool| {
        (
            Synapse::LinearFilter {
                num: num.to_vec(),
                den: den.to_vec(),
                analog,
            },
            json!({"kind": "linear", "num": num, "den": den, "analog": analog}),
        )
    };
    let mut cases = vec![
        (
            "lowpass 5 ms",
            Synapse::Lowpass(0.005),
            json!({"kind": "lowpass", "tau": 0.005}),
        ),
        (
            "lowpass 0",
            Synapse::Lowpass(0.0),
            json!({"kind": "lowpass", "tau": 0.0}),
        ),
        (
            "alpha 5 ms",
            Synapse::Alpha(0.005),
            json!({"kind": "alpha", "tau": 0.005}),
        ),
        (
            "alpha 0.2 ms",
            Synapse::Alpha(0.0002),
            json!({"kind": "alpha", "tau": 0.0002}),
        ),
        (
            "alpha 0",
            Synapse::Alpha(0.0),
            json!({"kind": "alpha", "tau": 0.0}),
        ),
    ];
    let linear: [(&'static str, &[f64], &[f64], bool); 11] = [
        ("analog 0, gain", &[2.0], &[4.0], true),
        ("analog 1, no D", &[1.0], &[0.02, 1.0], true),
        ("analog 1, D", &[1.0, 0.5], &[0.01, 1.0], true),
        ("analog 2, no D", &[1.0, 0.5], &[0.01, 0.2, 1.0], true),
        ("analog 2, D", &[0.002, 1.0, 0.5], &[0.01, 0.2, 1.0], true),
        ("analog 3, no D", &[1.0], &[1e-6, 3e-4, 0.03, 1.0], true),
        (
            "analog 3, D",
            &[5e-7, 1e-4, 0.01, 1.0],
            &[1e-6, 3e-4, 0.03, 1.0],
            true,
        ),
        ("analog 2, fast", &[1.0], &[1e-8, 2e-4, 1.0], true),
        ("digital 1", &[0.1], &[1.0, -0.9], false),
        ("digital 2, no D", &[0.02, 0.01], &[1.0, -1.6, 0.64], false),
        ("digital 2, D", &[0.5, 0.1, 0.05], &[2.0, -1.0, 0.12], false),
    ];
    for (name, num, den, analog) in linear {
        let (s, j) = lf(num, den, analog);
        cases.push((name, s, j));
    }
    cases
}

/// nef's built filter in Nengo's terms: (step form, A rows, B, C, D); `None` for Lowpass, which
/// keeps its own closed form.
type Ss = (&'static str, Vec<Vec<f64>>, Vec<f64>, Vec<f64>, Vec<f64>);
fn nengo_form(f: &builder::Filter) -> Option<Ss> {
    use builder::Filter as F;
    Some(match f {
        F::None | F::Lowpass { .. } => return None,
        F::NoX { d } => ("NoX", vec![], vec![], vec![], vec![*d]),
        // OneX keeps a = A and b = C·B only: compared against Nengo's A and C·B
        F::OneX { a, b } => ("OneX", vec![vec![*a]], vec![], vec![*b], vec![0.0]),
        F::NoD(s) | F::General(s) => (
            if matches!(f, F::NoD(_)) {
                "NoD"
            } else {
                "General"
            },
            s.a.chunks(s.order).map(<[f64]>::to_vec).collect(),
            s.b.clone(),
            s.c.clone(),
            vec![s.d],
        ),
    })
}

/// (max |a − b|, that over max |b|).
fn max_diff(a: &[f64], b: &[f64]) -> (f64, f64) {
    assert_eq!(a.len(), b.len());
    let d = a
        .iter()
        .zip(b)
        .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
    let s = b.iter().fold(0.0f64, |m, y| m.max(y.abs()));
    (d, if s > 0.0 { d / s } else { d })
}

#[test]
fn synapses_match_nengo_on_connections_and_probes() {
    let (dt, steps) = (0.001, 300usize);
    // two channels: a step with a fast sinusoid on it, and uniform noise
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let signal: Vec<Vec<f64>> = (1..=steps)
        .map(|n| {
            let t = n as f64 * dt;
            let step = if n >= 20 { 1.0 } else { 0.0 };
            vec![
                step + 0.5 * (2.0 * std::f64::consts::PI * 7.0 * t).sin(),
                rng.random_range(-1.0..1.0),
            ]
        })
        .collect();
    for (name, syn, spec) in synapse_cases() {
        let r = nengo(json!({"cmd": "synapse", "dt": dt, "signal": signal, "synapse": spec}));
        let mut net = Network::new();
        let sig = signal.clone();
        let stim = net.add_node(Node::time(2, move |t| {
            let n = (t / dt).round() as usize;
            sig[n - 1].clone()
        }));
        let b = net.add_node(Node::passthrough(2));
        net.connect(stim, b, Connection::new().synapse(syn.clone()));
        let p_conn = net.probe(Probe::decoded(b));
        let p_probe = net.probe(Probe::decoded(stim).synapse(syn.clone()));
        let mut sim = Simulator::with_options(&net, dt, 0, opts(1)).unwrap();
        sim.run_steps(steps as u64).unwrap();
        let flat = |v: &serde_json::Value| matf(v).concat();
        let (conn_abs, conn_rel) = max_diff(&sim.data(p_conn).data, &flat(&r["conn"]));
        let (probe_abs, probe_rel) = max_diff(&sim.data(p_probe).data, &flat(&r["probe"]));
        let mut line = format!(
            "{name:16} conn max|Δ| {conn_abs:.2e} (rel {conn_rel:.2e}), probe max|Δ| \
             {probe_abs:.2e} (rel {probe_rel:.2e})"
        );
        assert!(conn_rel <= 1e-12 && probe_rel <= 1e-12, "{line}");
        // the discretised system, entry by entry, and the step form Nengo picks (for 2 values)
        let f = &sim.model().connections[0].filter;
        assert_eq!(*f, sim.model().probes[1].filter);
        if let Some((form, a, bv, c, d)) = nengo_form(f) {
            assert_eq!(form, r["step"].as_str().unwrap(), "{name}: step form");
            let (na, nb, nc, nd) = (matf(&r["A"]), vecf(&r["B"]), vecf(&r["C"]), vecf(&r["D"]));
            let mut worst = 0.0f64;
            let mut exact = true;
            let mut cmp = |x: &[f64], y: &[f64]| {
                let (abs, rel) = max_diff(x, y);
                exact &= abs == 0.0;
                worst = worst.max(rel);
            };
            if form == "OneX" {
                cmp(&a[0], &na[0]);
                cmp(&c, &[nc[0] * nb[0]]);
            } else if form != "NoX" {
                cmp(&a.concat(), &na.concat());
                cmp(&bv, &nb);
                cmp(&c, &nc);
            }
            cmp(&d, &nd);
            line += &format!(
                ", {form}: A B C D {}",
                if exact {
                    "bit for bit".to_string()
                } else {
                    format!("max rel Δ {worst:.2e}")
                }
            );
            assert!(worst <= 1e-13, "{line}");
        }
        println!("{line}");
    }
}
