//! Parity of the Sigmoid, Tanh and RegularSpiking neuron types with Python Nengo 4.1, side by
//! side: the Nengo numbers are produced now by `tests/parity/nengo_ref.py` (`neuron_curves`,
//! `regular_spiking_trace`, `channel_rmse` with a `neuron_type`).
//!
//! NumPy's `exp`, `log`, `tanh`, `arctanh` and `log1p` are its own vectorised versions on CPUs
//! with AVX-512, and differ from the C library's (which Rust calls) by an ulp or so: gains,
//! biases, max rates, intercepts and rates are compared to a few ulps of their scale (times the
//! condition number where the formula cancels: LIF's gain near its max-rate limit), the
//! voltages of the spiking step to 1e-12 and its spike counts exactly (bit for bit where no
//! transcendental function is involved: a RectifiedLinear base).

mod common;
use common::{channel_rmse_with, matf, nengo, vecf};
use nef::neurons::StepOutput;
use nef::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::{json, Value};

/// A model as the oracle's `neuron_type` object.
fn spec(p: NeuronParams) -> Value {
    match p {
        NeuronParams::LifRate(t) => json!({"type": "LIFRate", "tau_rc": t.tau_rc,
                                           "tau_ref": t.tau_ref, "amplitude": t.amplitude}),
        NeuronParams::RectifiedLinear(t) => {
            json!({"type": "RectifiedLinear", "amplitude": t.amplitude})
        }
        NeuronParams::Sigmoid(t) => json!({"type": "Sigmoid", "tau_ref": t.tau_ref}),
        NeuronParams::Tanh(t) => json!({"type": "Tanh", "tau_ref": t.tau_ref}),
        NeuronParams::RegularSpiking(t) => json!({"type": "RegularSpiking",
                                                  "base": spec(t.base.params()),
                                                  "amplitude": t.amplitude}),
        other => panic!("no oracle spec for {other:?}"),
    }
}

/// `|a − b|` in units of ε·`scale` (0 when both are equal, NaN ones included).
fn err_eps(a: f64, b: f64, scale: f64) -> f64 {
    if a == b || (a.is_nan() && b.is_nan()) {
        0.0
    } else {
        (a - b).abs() / (f64::EPSILON * scale)
    }
}

/// The largest errors (in ε of their scale) of one model's curves against Nengo's.
#[derive(Debug, Default)]
struct CurveErrors {
    gain_bias: f64,
    max_rate: f64,
    intercept: f64,
    rate: f64,
}

/// Gain/bias, their inverse and the rate curve of `model` against Nengo's `neuron_curves`.
fn curve_errors(model: &dyn NeuronType, max_rates: &[f64], intercepts: &[f64]) -> CurveErrors {
    let j: Vec<f64> = (0..161)
        .map(|k| -8.0 + k as f64 * 0.1)
        .chain([
            0.0,
            -0.0,
            1e-300,
            1.0,
            1.0 + 1e-9,
            -40.0,
            40.0,
            -800.0,
            800.0,
        ])
        .map(|x| match model.params() {
            // the rectified-linear rate is J itself: currents of the size of its max rates
            NeuronParams::RegularSpiking(RegularSpiking {
                base: RateBase::RectifiedLinear(_),
                ..
            }) => x * 50.0,
            _ => x,
        })
        .collect();
    let r = nengo(
        json!({"cmd": "neuron_curves", "neuron_type": spec(model.params()),
                         "max_rates": max_rates, "intercepts": intercepts, "j": j}),
    );
    let (g, b) = (vecf(&r["gain"]), vecf(&r["bias"]));
    let (m, c) = (vecf(&r["max_rates"]), vecf(&r["intercepts"]));
    let mut e = CurveErrors::default();
    for i in 0..max_rates.len() {
        let (gi, bi) = model.gain_bias(max_rates[i], intercepts[i]);
        // bias = inverse − gain (Sigmoid) cancels: its error is that of the larger operand;
        // LIF's 1 − exp(x) cancels near the max-rate limit, multiplying exp's error by
        // e^x/(1 − e^x)
        let cond = match lif_base(model) {
            Some(l) => {
                let ex = ((l.tau_ref - 1.0 / max_rates[i]) / l.tau_rc).exp();
                1.0 + (ex / (1.0 - ex)).abs()
            }
            None => 1.0,
        };
        let scale = g[i].abs().max(b[i].abs()) * cond;
        e.gain_bias = e
            .gain_bias
            .max(err_eps(gi, g[i], scale))
            .max(err_eps(bi, b[i], scale));
        // the inverse of Nengo's own gain and bias
        let (mi, ci) = model.max_rate_intercept(g[i], b[i]);
        e.max_rate = e.max_rate.max(err_eps(mi, m[i], m[i].abs()));
        e.intercept = e.intercept.max(err_eps(ci, c[i], c[i].abs().max(1.0)));
    }
    for (x, want) in j.iter().zip(vecf(&r["rates"])) {
        let got = model.rate(*x);
        let s = want.abs().max(f64::MIN_POSITIVE);
        e.rate = e.rate.max(err_eps(got, want, s));
        assert_eq!(got == 0.0, want == 0.0, "{}: rate at J = {x}", model.name());
    }
    e
}

/// The LIFRate parameters of `model` or of its RegularSpiking base.
fn lif_base(model: &dyn NeuronType) -> Option<LifRate> {
    match model.params() {
        NeuronParams::LifRate(l)
        | NeuronParams::RegularSpiking(RegularSpiking {
            base: RateBase::LifRate(l),
            ..
        }) => Some(l),
        _ => None,
    }
}

/// Random max rates in (lo, hi)·1/τ_ref-ish ranges and intercepts in (−1, 0.95).
fn draws(seed: u64, n: usize, lo: f64, hi: f64) -> (Vec<f64>, Vec<f64>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let m = (0..n).map(|_| rng.random_range(lo..hi)).collect();
    let c = (0..n).map(|_| rng.random_range(-1.0..0.95)).collect();
    (m, c)
}

/// The tolerance of the curves, in ε of their scale (see the file's comment).
const CURVE_EPS: f64 = 4.0;

/// Sigmoid and Tanh: gain/bias, their inverse and the rate curve against Nengo 4.1's classes,
/// for two τ_ref each, random max rates below 1/τ_ref (Sigmoid's above 1/(2τ_ref), where its
/// gain is positive) and currents from −800 to 800.
#[test]
fn sigmoid_and_tanh_curves_match_nengo() {
    for (k, tau_ref) in [0.0025, 0.004].into_iter().enumerate() {
        let top = 1.0 / tau_ref;
        let (m, c) = draws(10 + k as u64, 200, 0.51 * top, 0.99 * top);
        let e = curve_errors(&Sigmoid { tau_ref }, &m, &c);
        eprintln!("Sigmoid(tau_ref={tau_ref}): errors in ε of scale {e:?}");
        check(&e, "Sigmoid");
        let (m, c) = draws(20 + k as u64, 200, 0.01 * top, 0.99 * top);
        let e = curve_errors(&Tanh { tau_ref }, &m, &c);
        eprintln!("Tanh(tau_ref={tau_ref}): errors in ε of scale {e:?}");
        check(&e, "Tanh");
    }
}

fn check(e: &CurveErrors, name: &str) {
    for (what, v) in [
        ("gain/bias", e.gain_bias),
        ("max rate", e.max_rate),
        ("intercept", e.intercept),
        ("rate", e.rate),
    ] {
        assert!(
            v <= CURVE_EPS,
            "{name}: {what} off by {v} ε (allowed {CURVE_EPS})"
        );
    }
}

/// The four rate models a RegularSpiking neuron can spike at, with parameters off their
/// defaults.
fn bases() -> [RateBase; 4] {
    [
        LifRate {
            tau_rc: 0.03,
            tau_ref: 0.0015,
            amplitude: 0.8,
        }
        .into(),
        RectifiedLinear { amplitude: 1.5 }.into(),
        Sigmoid { tau_ref: 0.003 }.into(),
        Tanh { tau_ref: 0.0025 }.into(),
    ]
}

/// RegularSpiking's gain/bias, inverse and rates are its base's, as Nengo delegates them.
#[test]
fn regular_spiking_curves_match_nengo() {
    for base in bases() {
        let model = RegularSpiking::new(base).with_amplitude(1.3);
        let top = model.max_rate_limit_hz().unwrap_or(1000.0);
        let lo = if matches!(base, RateBase::Sigmoid(_)) {
            0.51
        } else {
            0.01
        };
        let (m, c) = draws(30, 100, lo * top, 0.99 * top);
        let e = curve_errors(&model, &m, &c);
        eprintln!("{}: errors in ε of scale {e:?}", model.name());
        check(&e, &model.name());
        // delegated exactly: the same numbers as the base itself gives
        let b = base.neuron_type();
        for i in 0..m.len() {
            assert_eq!(model.gain_bias(m[i], c[i]), b.gain_bias(m[i], c[i]));
        }
        assert_eq!(model.rate(1.7), b.rate(1.7));
        assert_eq!(model.max_rate_limit_hz(), b.max_rate_limit_hz());
    }
}

/// RegularSpiking's step against Nengo's two operators (the base's rate, then the integration
/// and spikes), over 1000 steps for each base: constant currents below, at and above threshold
/// and random ones, at dt = 1 ms and at dt = 4 ms (where rate·dt > 1 gives several spikes in a
/// step). Spike counts exactly (negative ones for a Tanh base), voltages to 1e-12, bit for bit
/// for the RectifiedLinear base.
#[test]
fn regular_spiking_traces_match_nengo() {
    let constant = [
        -3.0, -0.5, 0.0, 0.3, 0.9, 1.0, 1.05, 1.5, 3.0, 10.0, 30.0, 100.0,
    ];
    let n = constant.len() + 10;
    for (dt, steps) in [(0.001, 1000), (0.004, 1000)] {
        for base in bases() {
            let model = RegularSpiking::new(base).with_amplitude(1.3);
            let scale = if matches!(base, RateBase::RectifiedLinear(_)) {
                100.0
            } else {
                1.0
            };
            let mut rng = ChaCha8Rng::seed_from_u64(5);
            let v0: Vec<f64> = (0..n).map(|_| rng.random_range(0.0..1.0)).collect();
            let currents: Vec<Vec<f64>> = (0..steps)
                .map(|_| {
                    (0..n)
                        .map(|i| {
                            scale
                                * constant
                                    .get(i)
                                    .copied()
                                    .unwrap_or_else(|| rng.random_range(-3.0..40.0))
                        })
                        .collect()
                })
                .collect();
            let r = nengo(
                json!({"cmd": "regular_spiking_trace", "neuron_type": spec(model.params()),
                                 "dt": dt, "v0": v0, "currents": currents}),
            );
            let (want_v, want_s) = (matf(&r["voltage"]), &r["spikes"]);
            let mut st = model.init_state(v0.clone());
            let mut out = StepOutput::default();
            let (mut max_dv, mut spikes, mut negative, mut multi) = (0.0f64, 0, 0, 0);
            for (k, j) in currents.iter().enumerate() {
                model.step(dt, j, &mut st, &mut out);
                assert!(out.rates.is_empty(), "a spiking model reports no rates");
                let mut counts = vec![0i64; n];
                for &i in &out.spiked {
                    counts[i as usize] += 1;
                }
                for &i in &out.spiked_negative {
                    counts[i as usize] -= 1;
                }
                for i in 0..n {
                    let (v, w) = (st.voltage_at(i), want_v[k][i]);
                    let want = want_s[k][i].as_i64().unwrap();
                    assert_eq!(
                        counts[i],
                        want,
                        "{} dt {dt} step {k} neuron {i}: spikes (v {v} vs {w})",
                        model.name()
                    );
                    if matches!(base, RateBase::RectifiedLinear(_)) {
                        assert_eq!(v.to_bits(), w.to_bits(), "step {k} neuron {i}: {v} vs {w}");
                    }
                    max_dv = max_dv.max((v - w).abs());
                    spikes += counts[i].unsigned_abs();
                    negative += (counts[i] < 0) as usize;
                    multi += (counts[i].abs() > 1) as usize;
                }
            }
            eprintln!(
                "{} dt {dt}: {steps} steps, {spikes} spikes ({negative} steps with negative ones, \
                 {multi} with several), max |Δv| {max_dv:e}",
                model.name()
            );
            assert!(max_dv <= 1e-12, "{}: voltage off by {max_dv}", model.name());
            assert!(spikes > 1000, "the trace must spike ({spikes} spikes)");
            assert_eq!(
                negative > 0,
                matches!(base, RateBase::Tanh(_)),
                "negative spikes"
            );
            if dt > 0.002 {
                assert!(multi > 0, "{}: no step with several spikes", model.name());
            }
        }
    }
}

/// A decoded channel (stim sin(2πt) → a → b → probe, 100 neurons each, Nengo's defaults
/// otherwise) of each new type: nef's RMSE against Direct mode, averaged over 10 seeds, within
/// 10 % of Nengo's.
#[test]
fn channels_of_the_new_types_match_nengo() {
    let seeds: Vec<u64> = (0..10).collect();
    let models: Vec<NeuronParams> = vec![
        Sigmoid::default().params(),
        Tanh::default().params(),
        RegularSpiking::new(LifRate::default()).params(),
        RegularSpiking::new(RectifiedLinear::default()).params(),
        RegularSpiking::new(Sigmoid::default()).params(),
        RegularSpiking::new(Tanh::default()).params(),
    ];
    for p in models {
        let model = match p {
            NeuronParams::Sigmoid(t) => NeuronModel::neural(t),
            NeuronParams::Tanh(t) => NeuronModel::neural(t),
            NeuronParams::RegularSpiking(t) => NeuronModel::neural(t),
            _ => unreachable!(),
        };
        let r = nengo(
            json!({"cmd": "channel_rmse", "n_neurons": 100, "function": "identity",
                             "seeds": seeds, "seconds": 2.0, "dt": 0.001, "t_skip": 0.1,
                             "neuron_type": spec(p)}),
        );
        let nengo_mean = r["mean"].as_f64().unwrap();
        let ours: Vec<f64> = seeds
            .iter()
            .map(|&s| channel_rmse_with(100, false, Some(model.clone()), s, 2.0, 0.1))
            .collect();
        let mean = ours.iter().sum::<f64>() / ours.len() as f64;
        let name = match &model {
            NeuronModel::Neural(t) => t.name(),
            NeuronModel::Direct => unreachable!(),
        };
        eprintln!(
            "channel {name}: nef mean RMSE {mean:.5} (per seed {ours:.4?}), nengo {nengo_mean:.5} \
             (std {:.5}), ratio {:.3}",
            r["std"].as_f64().unwrap(),
            mean / nengo_mean
        );
        assert!(
            (mean - nengo_mean).abs() <= 0.10 * nengo_mean,
            "{name}: nef {mean} vs nengo {nengo_mean}"
        );
    }
}
