//! Behavioural tests of the NEF: decoding error falls with neuron count, an integrator holds its
//! value, an oscillator runs at its design frequency; determinism, reset and the decoder cache.

mod common;
use common::{channel, channel_rmse, opts};
use nef::*;
use std::f64::consts::PI;

#[test]
fn decoding_error_falls_with_neuron_count() {
    for square in [false, true] {
        let errs: Vec<f64> = [20usize, 80, 320]
            .iter()
            .map(|&n| {
                (0..2)
                    .map(|s| channel_rmse(n, square, s, 1.0, 0.1))
                    .sum::<f64>()
                    / 2.0
            })
            .collect();
        assert!(
            errs[0] > 1.3 * errs[1] && errs[1] > 1.3 * errs[2],
            "square={square}: {errs:?}"
        );
        assert!(errs[2] < 0.05, "square={square}: {errs:?}");
    }
}

#[test]
fn integrator_holds_its_value() {
    // Nengo's integrator: input through transform τ, recurrent identity, both Lowpass(τ).
    let tau = 0.1;
    let mut net = Network::new();
    let stim = net.add_node(Node::time(1, |t| vec![if t < 0.5 { 1.0 } else { 0.0 }]));
    let a = net.add_ensemble(Ensemble::new(300, 1).label("integrator"));
    net.connect(
        stim,
        a,
        Connection::new().scale(tau).synapse(Synapse::Lowpass(tau)),
    );
    net.connect(a, a, Connection::new().synapse(Synapse::Lowpass(tau)));
    let p = net.probe(Probe::decoded(a).synapse(Synapse::Lowpass(0.01)));
    let mut sim = Simulator::with_options(&net, 0.001, 3, opts(1)).unwrap();
    sim.run(2.0).unwrap();
    let v = sim.data(p).column(0);
    let at = |t: f64| v[(t / 0.001) as usize - 1];
    // ∫ 1 dt over 0.5 s = 0.5, then held for 1.5 s
    assert!((at(0.6) - 0.5).abs() < 0.1, "value after input {}", at(0.6));
    assert!(
        (at(2.0) - at(0.6)).abs() < 0.1,
        "drift {} -> {}",
        at(0.6),
        at(2.0)
    );
    assert!(
        at(0.25) > 0.15 && at(0.25) < 0.35,
        "ramp midway {}",
        at(0.25)
    );
}

/// Frequency from upward zero crossings (linear interpolation), with hysteresis so spiking noise
/// near zero does not count twice: after a crossing the signal must fall below −`hyst` first.
fn zero_cross_freq(x: &[f64], dt: f64, hyst: f64) -> f64 {
    let mut cross = Vec::new();
    let mut armed = false;
    for i in 1..x.len() {
        if x[i] < -hyst {
            armed = true;
        }
        if armed && x[i - 1] < 0.0 && x[i] >= 0.0 {
            cross.push((i - 1) as f64 + x[i - 1] / (x[i - 1] - x[i]));
            armed = false;
        }
    }
    assert!(cross.len() >= 3, "too few zero crossings");
    (cross.len() - 1) as f64 / ((cross[cross.len() - 1] - cross[0]) * dt)
}

#[test]
fn oscillator_runs_at_design_frequency() {
    // ẋ = ω [−x1, x0] with recurrent decoded function τ·f(x) + x (the NEF recipe), 1 Hz.
    let (tau, omega) = (0.1, 2.0 * PI * 1.0);
    let mut net = Network::new();
    let kick = net.add_node(Node::time(2, |t| {
        if t < 0.1 {
            vec![1.0, 0.0]
        } else {
            vec![0.0, 0.0]
        }
    }));
    let osc = net.add_ensemble(Ensemble::new(500, 2).label("oscillator"));
    net.connect(kick, osc, Connection::new());
    net.connect(
        osc,
        osc,
        Connection::new()
            .function(2, move |x| {
                vec![x[0] - tau * omega * x[1], x[1] + tau * omega * x[0]]
            })
            .synapse(Synapse::Lowpass(tau)),
    );
    let p = net.probe(Probe::decoded(osc).synapse(Synapse::Lowpass(0.01)));
    let mut sim = Simulator::with_options(&net, 0.001, 1, opts(1)).unwrap();
    sim.run(6.0).unwrap();
    let x0 = sim.data(p).column(0);
    let f = zero_cross_freq(&x0[1000..], 0.001, 0.1);
    assert!((f - 1.0).abs() < 0.02, "oscillator frequency {f} Hz");
    let amp = x0[1000..].iter().fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(amp > 0.3, "oscillation died out (amplitude {amp})");
}

fn bits(d: &ProbeData) -> Vec<u64> {
    d.data.iter().map(|x| x.to_bits()).collect()
}

fn multi_ensemble_net() -> (Network, Vec<ProbeId>) {
    let mut net = Network::new();
    let stim = net.add_node(Node::time(2, |t| vec![(3.0 * t).sin(), (5.0 * t).cos()]));
    let mut probes = Vec::new();
    let mut prev = None;
    for i in 0..6 {
        let e = net.add_ensemble(Ensemble::new(500, 2).label(format!("e{i}")));
        match prev {
            None => net.connect(stim, e, Connection::new()),
            Some(p) => net.connect(
                p,
                e,
                Connection::new().function(2, |x| vec![x[1], x[0] * x[0]]),
            ),
        };
        net.connect(
            e,
            e,
            Connection::new().scale(0.3).synapse(Synapse::Lowpass(0.05)),
        );
        probes.push(net.probe(Probe::decoded(e).synapse(Synapse::Lowpass(0.01))));
        probes.push(net.probe(Probe::new(e.neurons(), ProbeAttr::Spikes)));
        prev = Some(e);
    }
    // every kind of work of a step: a Direct ensemble and a function of it (updated beside the
    // ensemble loop), an ensemble one synapse=None hop downstream (second level: its inputs are
    // summed on the calling thread), a node fed from an ensemble, a neuron-output connection
    let d = net.add_ensemble(Ensemble::direct(2).label("direct"));
    net.connect(stim, d, Connection::new());
    let late = net.add_ensemble(Ensemble::new(400, 2).label("late"));
    net.connect(
        d,
        late,
        Connection::new()
            .function(2, |x| vec![x[0] * x[1], x[0] - x[1]])
            .synapse(Synapse::None),
    );
    let e5 = prev.expect("six ensembles");
    net.connect(e5, late, Connection::new().scale(0.5));
    net.connect(
        late,
        late,
        Connection::new().scale(0.2).synapse(Synapse::Lowpass(0.05)),
    );
    let sink = net.add_node(Node::passthrough(2).label("sink"));
    net.connect(late, sink, Connection::new());
    let w: Vec<Vec<f64>> = (0..2)
        .map(|r| {
            (0..500)
                .map(|i| 1e-4 * ((i * (r + 3)) % 7) as f64 - 3e-4)
                .collect()
        })
        .collect();
    net.connect(
        e5.neurons(),
        late,
        Connection::new().transform(Transform::dense(w)),
    );
    probes.push(net.probe(Probe::decoded(late)));
    probes.push(net.probe(Probe::decoded(sink)));
    probes.push(net.probe(Probe::new(late, ProbeAttr::Input)));
    (net, probes)
}

#[test]
fn same_seed_same_bits_whatever_the_thread_count() {
    let (net, probes) = multi_ensemble_net();
    let run = |threads: usize, seed: u64| {
        let mut sim = Simulator::with_options(&net, 0.001, seed, opts(threads)).unwrap();
        sim.run(0.3).unwrap();
        probes
            .iter()
            .map(|&p| bits(sim.data(p)))
            .collect::<Vec<_>>()
    };
    let one = run(1, 7);
    assert_eq!(one, run(2, 7));
    assert_eq!(one, run(3, 7));
    assert_ne!(
        one,
        run(1, 8),
        "a different seed must give a different network"
    );
}

#[test]
fn reset_reproduces_the_run() {
    let (net, p) = channel(50, true, false);
    let mut sim = Simulator::with_options(&net, 0.001, 11, opts(1)).unwrap();
    sim.run(0.3).unwrap();
    let first = sim.data(p).clone();
    sim.reset();
    assert_eq!(sim.time(), 0.0);
    sim.run(0.3).unwrap();
    assert_eq!(bits(&first), bits(sim.data(p)));
}

#[test]
fn decoder_cache_serves_identical_decoders_and_survives_corruption() {
    let dir = std::env::temp_dir().join(format!("nef-cache-it-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let (net, _) = multi_ensemble_net();
    let o = |c: CachePolicy| SimOptions {
        threads: Some(1),
        build: BuildOptions {
            cache: c,
            progress: None,
            cancel: None,
            ..Default::default()
        },
    };
    let weights = |m: &Model| -> Vec<Vec<f64>> {
        m.connections
            .iter()
            .filter_map(|c| match &c.source {
                nef::builder::Source::Decoded { weights, .. } => Some(weights.clone()),
                _ => None,
            })
            .collect()
    };
    let cold = Simulator::with_options(&net, 0.001, 5, o(CachePolicy::Disabled)).unwrap();
    let first = Simulator::with_options(&net, 0.001, 5, o(CachePolicy::Dir(dir.clone()))).unwrap();
    assert_eq!(first.model().stats.cache_hits, 0);
    let warm = Simulator::with_options(&net, 0.001, 5, o(CachePolicy::Dir(dir.clone()))).unwrap();
    let jobs = first.model().stats.cache_misses;
    assert!(jobs >= 12);
    assert_eq!(warm.model().stats.cache_hits, jobs);
    assert_eq!(warm.model().stats.cache_misses, 0);
    assert_eq!(weights(cold.model()), weights(warm.model()));
    // corrupt every entry: each one must be recomputed, not trusted
    for f in std::fs::read_dir(&dir).unwrap() {
        let path = f.unwrap().path();
        let mut b = std::fs::read(&path).unwrap();
        let k = b.len() / 2;
        b[k] ^= 0xff;
        std::fs::write(&path, b).unwrap();
    }
    let again = Simulator::with_options(&net, 0.001, 5, o(CachePolicy::Dir(dir.clone()))).unwrap();
    assert_eq!(again.model().stats.cache_hits, 0);
    assert_eq!(weights(cold.model()), weights(again.model()));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn external_node_drives_the_network() {
    let mut net = Network::new();
    let u = net.add_node(Node::external(1).label("drive"));
    let d = net.add_ensemble(Ensemble::direct(1));
    net.connect(
        u,
        d,
        Connection::new()
            .synapse(Synapse::None)
            .function(1, |x| vec![3.0 * x[0]]),
    );
    let p = net.probe(Probe::decoded(d));
    let mut sim = Simulator::with_options(&net, 0.001, 0, opts(1)).unwrap();
    sim.set_input(u, &[0.5]).unwrap();
    sim.step().unwrap();
    sim.set_input(u, &[-1.0]).unwrap();
    sim.step().unwrap();
    assert_eq!(sim.data(p).column(0), vec![1.5, -3.0]);
    let e = sim.set_input(u, &[f64::NAN]).unwrap_err();
    assert!(
        e.to_string().contains("drive") && e.to_string().contains("non-finite"),
        "{e}"
    );
    let e = sim.set_input(u, &[1.0, 2.0]).unwrap_err();
    assert!(
        e.to_string().contains("returned 2 values, expected 1"),
        "{e}"
    );
}

#[test]
fn latest_only_probe_keeps_one_row_and_backend_trait_runs() {
    let (mut net, p) = channel(30, false, false);
    let q = net.probe(Probe::decoded(NodeId(0)).latest_only());
    let factory = cpu_backend(opts(1));
    let mut b = factory(&net, 0.001, 2).unwrap();
    assert_eq!(b.name(), "cpu");
    b.run_steps(250).unwrap();
    assert_eq!(b.data(q).rows(), 1);
    assert!((b.data(q).times[0] - 0.25).abs() < 1e-12);
    assert!((b.data(q).row(0)[0] - (2.0 * PI * 0.25).sin()).abs() < 1e-12);
    assert_eq!(b.data(p).rows(), 250);
    assert_eq!(b.counters().steps, 250);
    assert_eq!(b.n_neurons(), 60);
}

#[test]
fn full_weight_matrix_gives_the_same_currents_as_factored_decoders() {
    let build = |full: bool| {
        let mut net = Network::new();
        let stim = net.add_node(Node::time(2, |t| vec![(6.0 * t).sin(), 0.5]));
        let a = net.add_ensemble(Ensemble::new(80, 2).label("a"));
        let b = net.add_ensemble(Ensemble::new(60, 3).label("b"));
        net.connect(stim, a, Connection::new());
        let mut c = Connection::new()
            .function(1, |x| vec![x[0] * x[1]])
            .scale(2.0);
        if full {
            c = c.full_weights();
        }
        net.connect(a, b.slice(1..2), c);
        let p = net.probe(Probe::new(b.neurons(), ProbeAttr::Current));
        (net, p)
    };
    let run = |full: bool| {
        let (net, p) = build(full);
        let mut sim = Simulator::with_options(&net, 0.001, 9, opts(1)).unwrap();
        sim.run(0.05).unwrap();
        sim.data(p).clone()
    };
    let (f, d) = (run(true), run(false));
    assert_eq!(f.rows(), d.rows());
    let worst = f
        .data
        .iter()
        .zip(&d.data)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max);
    let scale = d.data.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    assert!(
        worst <= 1e-9 * scale,
        "max current difference {worst} (scale {scale})"
    );
    // and full weights are refused where Nengo refuses them
    let mut net = Network::new();
    let n = net.add_node(Node::constant(vec![1.0]));
    let b = net.add_ensemble(Ensemble::new(10, 1));
    net.connect(n, b, Connection::new().full_weights());
    assert!(Simulator::with_options(&net, 0.001, 0, opts(1)).is_err());
}

#[test]
fn lif_rate_channel_decodes_better_than_spiking() {
    let run = |rate: bool| {
        let (mut net, p) = channel(60, false, false);
        if rate {
            for e in &mut net.ensembles {
                e.neuron_type = NeuronModel::neural(LifRate::default());
            }
        }
        let (dnet, dp) = channel(60, false, true);
        let mut s = Simulator::with_options(&net, 0.001, 4, opts(1)).unwrap();
        let mut d = Simulator::with_options(&dnet, 0.001, 4, opts(1)).unwrap();
        s.run(1.0).unwrap();
        d.run(1.0).unwrap();
        let (a, b) = (s.data(p).column(0), d.data(dp).column(0));
        (a[100..]
            .iter()
            .zip(&b[100..])
            .map(|(x, y)| (x - y).powi(2))
            .sum::<f64>()
            / 900.0)
            .sqrt()
    };
    let (rate, spiking) = (run(true), run(false));
    assert!(
        rate < 0.85 * spiking && rate < 0.025,
        "LIFRate {rate} vs LIF {spiking}"
    );
}

/// A communication channel of rectified-linear neurons (rate and spiking, Nengo's
/// `RectifiedLinear` / `SpikingRectifiedLinear`) decodes a 1 Hz sine: the decoders are solved on
/// their rate curve and the spiking ones decode event by event, several spikes a step included.
#[test]
fn rectified_linear_channels_decode_a_sine() {
    let models: [(&str, NeuronModel); 2] = [
        (
            "RectifiedLinear",
            NeuronModel::neural(RectifiedLinear::default()),
        ),
        (
            "SpikingRectifiedLinear",
            NeuronModel::neural(SpikingRectifiedLinear::default()),
        ),
    ];
    for (name, model) in models {
        let mut net = Network::new();
        let stim = net.add_node(Node::time(1, |t| vec![(2.0 * PI * t).sin()]));
        let a = net.add_ensemble(Ensemble::new(200, 1).neuron_type(model.clone()).label("a"));
        let b = net.add_ensemble(Ensemble::new(200, 1).neuron_type(model).label("b"));
        net.connect(stim, a, Connection::new());
        net.connect(a, b, Connection::new());
        let p = net.probe(Probe::decoded(b).synapse(Synapse::Lowpass(0.01)));
        let mut sim = Simulator::with_options(&net, 0.001, 3, opts(1)).unwrap();
        sim.run(1.0).unwrap();
        let d = sim.data(p);
        let (mut acc, mut k) = (0.0, 0);
        for i in 0..d.rows() {
            let t = d.times[i];
            if t >= 0.1 {
                // two filtered hops (stim → a → b) and the probe: about 0.02 s of lag
                let want = (2.0 * PI * (t - 0.02)).sin();
                acc += (d.row(i)[0] - want).powi(2);
                k += 1;
            }
        }
        let rmse = (acc / k as f64).sqrt();
        eprintln!("{name}: channel RMSE {rmse:.4}");
        assert!(rmse < 0.1, "{name}: RMSE {rmse}");
        assert!(sim.counters().spikes > 0 || name == "RectifiedLinear");
    }
}

/// A connection's function given as values at the eval points gives the same decoders as the
/// function itself; its own eval points change the solve; given decoders are used as they are;
/// wrong sizes are errors that name the connection and the key.
#[test]
fn targets_eval_points_and_given_decoders() {
    let build_with = |c: Connection| {
        let mut net = Network::new();
        let a = net.add_ensemble(Ensemble::new(40, 1).n_eval_points(200).seed(3));
        let b = net.add_node(Node::passthrough(1));
        net.connect(a, b, c);
        build(&net, 0.001, 1, &opts(1).build)
    };
    let square = |x: &[f64]| vec![x[0] * x[0]];
    let by_fn = build_with(Connection::new().function(1, square)).unwrap();
    let ep = by_fn.ensembles[0].eval_points.clone();
    let targets: Vec<f64> = ep.iter().map(|x| x * x).collect();
    let by_values = build_with(Connection::new().targets(1, targets.clone())).unwrap();
    assert_eq!(
        by_fn.connections[0].decoders,
        by_values.connections[0].decoders
    );
    assert_eq!(by_fn.connections[0].decoders.len(), 40);

    let own: Vec<f64> = (0..50).map(|i| -1.0 + 2.0 * i as f64 / 49.0).collect();
    let own_t: Vec<f64> = own.iter().map(|x| x * x).collect();
    let by_own = build_with(Connection::new().eval_points(own.clone()).targets(1, own_t)).unwrap();
    assert_ne!(
        by_own.connections[0].decoders,
        by_fn.connections[0].decoders
    );
    let by_own_fn = build_with(Connection::new().eval_points(own).function(1, square)).unwrap();
    assert_eq!(
        by_own.connections[0].decoders,
        by_own_fn.connections[0].decoders
    );

    let given: Vec<f64> = (0..40).map(|j| j as f64 * 1e-3).collect();
    let m = build_with(Connection::new().solver(Solver::Given(given.clone()))).unwrap();
    assert_eq!(m.connections[0].decoders, given);
    assert!(m.connections[0].solver_rmses.is_empty());

    let e = build_with(Connection::new().targets(1, targets[..10].to_vec()))
        .err()
        .expect("an error");
    let msg = e.to_string();
    assert!(
        msg.contains("connection 0") && msg.contains("function"),
        "{msg}"
    );
    assert!(msg.contains("200 eval points"), "{msg}");
    let e = build_with(Connection::new().solver(Solver::Given(vec![0.0; 3])))
        .err()
        .expect("an error");
    assert!(e.to_string().contains("40 neurons"), "{e}");
    let e = build_with(Connection::new().solver(Solver::LstsqL2nz { reg: f64::NAN }))
        .err()
        .expect("an error");
    assert!(e.to_string().contains("reg"), "{e}");
}

/// A node whose input and output sizes differ (Nengo's `Node(f, size_in=1, size_out=0)`, a
/// sink) takes a connection of its input size, and its function sees the input every step.
#[test]
fn node_with_different_input_and_output_sizes() {
    use std::sync::{Arc, Mutex};
    let seen = Arc::new(Mutex::new(Vec::new()));
    let s2 = seen.clone();
    let mut net = Network::new();
    let u = net.add_node(Node::time(1, |t| vec![t]));
    let v = net.add_node(Node::time_input(1, 0, move |_t, x| {
        s2.lock().unwrap().push(x[0]);
        vec![]
    }));
    net.connect(u, v, Connection::new().synapse(Synapse::None));
    let w = net.add_node(Node::time_input(2, 1, |_t, x| vec![x[0] + x[1]]));
    net.connect(
        u,
        NodeId(w.0).slice(1..2),
        Connection::new().synapse(Synapse::None),
    );
    let p = net.probe(Probe::decoded(w));
    let mut sim = Simulator::with_options(&net, 0.001, 0, opts(1)).unwrap();
    sim.run_steps(3).unwrap();
    // (one more call at build: nef checks node functions once)
    let got = seen.lock().unwrap().clone();
    assert_eq!(&got[got.len() - 3..], &[0.001, 0.002, 0.003]);
    assert_eq!(sim.data(p).column(0), vec![0.001, 0.002, 0.003]);
}

/// RegularSpiking of Tanh fires negative spikes where the rate is negative: the spike probe
/// reads −amplitude/dt for them, a connection from the neurons carries them, the counters count
/// them, and the voltage probe shows the integrator (voltage += rate·dt, minus whole spikes).
#[test]
fn regular_spiking_tanh_fires_negative_spikes() {
    let (amplitude, dt) = (0.5, 0.001);
    let model = RegularSpiking::new(Tanh::default()).with_amplitude(amplitude);
    let mut net = Network::new();
    // neuron 0: J = −2 (rate −385.6 Hz), neuron 1: J = 1.5 (+362.1 Hz), neuron 2: J = 0
    let e = net.add_ensemble(
        Ensemble::new(3, 1)
            .neuron_type(NeuronModel::neural(model))
            .gain_bias(vec![1.0; 3], vec![-2.0, 1.5, 0.0])
            .initial_voltage(Dist::Choice(vec![0.5])),
    );
    let sink = net.add_node(Node::passthrough(1));
    net.connect(
        e.neurons().slice(0..1),
        sink,
        Connection::new().synapse(Synapse::None),
    );
    let ps = net.probe(Probe::new(e.neurons(), ProbeAttr::Spikes));
    let pv = net.probe(Probe::new(e.neurons(), ProbeAttr::Voltage));
    let pn = net.probe(Probe::decoded(sink));
    let mut sim = Simulator::with_options(&net, dt, 0, opts(1)).unwrap();
    let steps = 1000;
    sim.run_steps(steps).unwrap();
    let (s, v, n) = (sim.data(ps), sim.data(pv), sim.data(pn));
    let h = amplitude / dt;
    let count = |i: usize, sign: f64| (0..s.rows()).filter(|&k| s.row(k)[i] == sign * h).count();
    let rate = |j: f64| Tanh::default().rate(j);
    // the counts of a regular train: ⌊0.5 + 1000 steps · rate·dt⌋ in magnitude, ±1 for rounding
    let want_neg = (0.5 - steps as f64 * dt * rate(-2.0)).floor() as usize;
    let want_pos = (0.5 + steps as f64 * dt * rate(1.5)).floor() as usize;
    assert!(
        count(0, -1.0).abs_diff(want_neg) <= 1,
        "{} vs {want_neg}",
        count(0, -1.0)
    );
    assert!(
        count(1, 1.0).abs_diff(want_pos) <= 1,
        "{} vs {want_pos}",
        count(1, 1.0)
    );
    assert_eq!(
        count(0, 1.0) + count(1, -1.0) + count(2, 1.0) + count(2, -1.0),
        0
    );
    for k in 0..s.rows() {
        assert!((0.0..1.0).contains(&v.row(k)[0]), "voltage stays in [0, 1)");
        // the node sees neuron 0's output in the same step (synapse None)
        assert_eq!(n.row(k)[0], s.row(k)[0], "step {k}");
    }
    assert_eq!(v.row(0)[2], 0.5, "J = 0: the voltage holds");
    let total = (count(0, -1.0) + count(1, 1.0)) as u64;
    assert_eq!(sim.counters().spikes, total);
}

/// Running the functions of connections from nodes and Direct ensembles on the calling thread
/// gives the same bits as the default (overlapped with the ensembles' tasks), with threads.
#[test]
fn functions_on_calling_thread_same_bits() {
    let mut net = Network::new();
    let stim = net.add_node(Node::time(1, |t| vec![(6.0 * t).sin()]));
    let d = net.add_ensemble(Ensemble::direct(1));
    net.connect(stim, d, Connection::new());
    let mut probes = Vec::new();
    for k in 0..4 {
        let e = net.add_ensemble(Ensemble::new(100, 1).seed(k));
        net.connect(
            d,
            e,
            Connection::new().function(1, move |x| vec![x[0] * (k as f64 + 1.0) / 4.0]),
        );
        probes.push(net.probe(Probe::decoded(e).synapse(Synapse::Lowpass(0.01))));
    }
    let run = |on: bool| {
        let mut sim = Simulator::with_options(&net, 0.001, 3, opts(2)).unwrap();
        sim.set_functions_on_calling_thread(on);
        sim.run_steps(300).unwrap();
        probes
            .iter()
            .map(|&p| sim.data(p).data.clone())
            .collect::<Vec<_>>()
    };
    assert_eq!(run(false), run(true));
}
