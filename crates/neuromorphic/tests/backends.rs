//! Behaviour of the two backends through `nef::Backend`: decoded channels against the CPU
//! reference, host ↔ chip paths, nengo-loihi's weight-exponent limit side by side, the CPG
//! stand-in oscillating, determinism and typed errors.

mod common;
use common::*;
use nef::*;
use neuromorphic::loihi::LoihiOptions;
use neuromorphic::{loihi_backend, spinnaker_backend, LoihiSim, NeuroError, SpinnakerOptions};
use serde_json::json;

fn channel(n: usize) -> (Network, NodeId, ProbeId, ProbeId) {
    let mut net = Network::new();
    let u = net.add_node(Node::external(1).label("u"));
    let a = net.add_ensemble(Ensemble::new(n, 1).label("a"));
    let b = net.add_ensemble(Ensemble::new(n, 1).label("b"));
    let out = net.add_node(Node::passthrough(1).label("out"));
    net.connect(u, a, Connection::new());
    net.connect(a, b, Connection::new());
    net.connect(b, out, Connection::new().synapse(Synapse::Lowpass(0.01)));
    let pb = net.probe(Probe::decoded(b).synapse(Synapse::Lowpass(0.02)));
    let po = net.probe(Probe::decoded(out));
    (net, u, pb, po)
}

fn tail_mean(d: &ProbeData, from: usize) -> f64 {
    let c = d.column(0);
    c[from..].iter().sum::<f64>() / (c.len() - from) as f64
}

fn factories() -> Vec<(&'static str, BackendFactory)> {
    vec![
        (
            "cpu",
            cpu_backend(SimOptions {
                threads: Some(1),
                build: no_cache(),
            }),
        ),
        (
            "loihi",
            loihi_backend(LoihiOptions {
                build: no_cache(),
                ..Default::default()
            }),
        ),
        (
            "spinnaker",
            spinnaker_backend(SpinnakerOptions {
                build: no_cache(),
                ..Default::default()
            }),
        ),
    ]
}

#[test]
fn decoded_channel_and_host_output_agree_with_cpu() {
    let (net, u, pb, po) = channel(200);
    let mut means = Vec::new();
    for (name, f) in factories() {
        let mut sim = f(&net, 0.001, 7).unwrap();
        assert_eq!(sim.name(), name);
        sim.set_input(u, &[0.6]).unwrap();
        sim.run_steps(600).unwrap();
        let m_b = tail_mean(sim.data(pb), 300);
        let m_o = tail_mean(sim.data(po), 300);
        // the host node receives the chip's value (one step later, then its own filter)
        assert!((m_b - 0.6).abs() < 0.08, "{name}: decoded b {m_b}");
        assert!(
            (m_o - m_b).abs() < 0.05,
            "{name}: host output {m_o} vs decoded {m_b}"
        );
        assert!(sim.counters().spikes > 0 && sim.counters().steps == 600);
        means.push(m_b);
    }
    assert!(
        (means[1] - means[0]).abs() < 0.06,
        "loihi {} vs cpu {}",
        means[1],
        means[0]
    );
    assert!(
        (means[2] - means[0]).abs() < 0.06,
        "spinnaker {} vs cpu {}",
        means[2],
        means[0]
    );
}

#[test]
fn weight_exponent_limit_matches_nengo_loihi() {
    // docs/semantics.md §8: a 2000-neuron pre with transform 0.5 and τ = 0.1 s fails; τ = 0.02 s
    // builds
    for (tau, ok) in [(0.1, false), (0.02, true)] {
        let py = oracle(
            json!({"cmd": "recurrent_build", "n": 2000, "d": 4, "tau": tau,
                               "transform": 0.5, "seed": 1, "loihi_defaults": false}),
        );
        assert_eq!(
            py["ok"].as_bool().unwrap(),
            ok,
            "nengo-loihi at tau {tau}: {py}"
        );
        let mut net = Network::new();
        let a = net.add_ensemble(Ensemble::new(2000, 4).label("a"));
        net.connect(
            a,
            a,
            Connection::new().scale(0.5).synapse(Synapse::Lowpass(tau)),
        );
        let opts = LoihiOptions {
            build: no_cache(),
            ..Default::default()
        };
        match LoihiSim::new(&net, 0.001, 1, &opts) {
            Ok(_) => assert!(ok, "we built tau {tau}, nengo-loihi did not"),
            Err(NeuroError::WeightExponent {
                block,
                vth,
                vth_max,
                bias,
                bias_max,
                ..
            }) => {
                assert!(!ok, "we failed tau {tau}, nengo-loihi built it");
                assert!(
                    block.starts_with("decode neurons of connection 0"),
                    "{block}"
                );
                assert!(vth > vth_max || bias > bias_max);
            }
            Err(e) => panic!("unexpected error {e}"),
        }
    }
}

fn osc_metrics(x: &[f64], dt: f64) -> (f64, f64) {
    // frequency from up-crossings with hysteresis (±30 % of the amplitude around the mean) over
    // the last three quarters, amplitude = (max − min)/2
    let h = &x[x.len() / 4..];
    let mean = h.iter().sum::<f64>() / h.len() as f64;
    let (lo, hi) = (
        h.iter().cloned().fold(f64::MAX, f64::min),
        h.iter().cloned().fold(f64::MIN, f64::max),
    );
    let band = 0.3 * (hi - lo) / 2.0;
    let mut ups = Vec::new();
    let mut below = false;
    for (i, &v) in h.iter().enumerate() {
        if v < mean - band {
            below = true;
        } else if below && v > mean + band {
            ups.push(i);
            below = false;
        }
    }
    let f = if ups.len() >= 2 {
        (ups.len() - 1) as f64 / ((ups[ups.len() - 1] - ups[0]) as f64 * dt)
    } else {
        0.0
    };
    let amp = (h.iter().cloned().fold(f64::MIN, f64::max)
        - h.iter().cloned().fold(f64::MAX, f64::min))
        / 2.0;
    (f, amp)
}

#[test]
fn cpg_standin_oscillates_on_every_backend() {
    // τ = 0.02 s keeps the Loihi decode blocks within the weight-exponent limit at this size
    let (net, probes) = neuromorphic::standin::cpg_standin(150, 0.02, true);
    for (name, f) in factories() {
        let mut sim = f(&net, 0.001, 3).unwrap();
        sim.run_steps(6000).unwrap();
        let x = sim.data(probes[0]).column(0);
        let (freq, amp) = osc_metrics(&x, 0.001);
        eprintln!("{name}: oscillator 0 at {freq:.3} Hz, amplitude {amp:.3}");
        assert!(
            (0.2..1.6).contains(&freq) && amp > 0.15,
            "{name}: oscillator 0 at {freq:.3} Hz, amplitude {amp:.3}"
        );
    }
}

#[test]
fn same_seed_same_bits() {
    let (net, u, pb, _) = channel(80);
    for (name, f) in factories().into_iter().skip(1) {
        let run = || {
            let mut s = f(&net, 0.001, 11).unwrap();
            s.set_input(u, &[0.3]).unwrap();
            s.run_steps(200).unwrap();
            s.take_data(pb)
        };
        assert_eq!(run(), run(), "{name}");
        let mut s = f(&net, 0.001, 11).unwrap();
        s.set_input(u, &[0.3]).unwrap();
        s.run_steps(200).unwrap();
        let first = s.data(pb).clone();
        s.reset();
        s.set_input(u, &[0.3]).unwrap();
        s.run_steps(200).unwrap();
        assert_eq!(s.data(pb), &first, "{name}: reset");
    }
}

#[test]
fn bad_inputs_are_typed_errors() {
    let (net, u, _, _) = channel(20);
    for (name, f) in factories().into_iter().skip(1) {
        let mut s = f(&net, 0.001, 0).unwrap();
        let e = s.set_input(u, &[f64::NAN]).unwrap_err();
        assert!(matches!(e, SimError::BadInput { .. }), "{name}: {e}");
        let e = s.set_input(NodeId(1), &[0.0]).unwrap_err();
        assert!(e.to_string().contains("External"), "{name}: {e}");
        // the backends' own send/receive nodes are not the user's
        let e = s.set_input(NodeId(3), &[0.0]).unwrap_err();
        assert!(e.to_string().contains("no such node"), "{name}: {e}");
    }
    // unsupported neuron types name the ensemble
    let mut net = Network::new();
    net.add_ensemble(
        Ensemble::new(10, 1)
            .label("rate")
            .neuron_type(NeuronModel::neural(LifRate::default())),
    );
    let e = match LoihiSim::new(&net, 0.001, 0, &LoihiOptions::default()) {
        Err(e) => e,
        Ok(_) => panic!("LIFRate accepted"),
    };
    assert!(e.to_string().contains("ensemble \"rate\""), "{e}");
    let e = match neuromorphic::SpinnakerSim::new(
        &net,
        0.001,
        0,
        &SpinnakerOptions {
            io_period_s: 0.0,
            ..Default::default()
        },
    ) {
        Err(e) => e,
        Ok(_) => panic!("io period 0 accepted"),
    };
    assert!(e.to_string().contains("io_period_s"), "{e}");
}

/// The chip models run LIF only: Nengo's rate and RegularSpiking types are refused by both,
/// naming the ensemble and the type, while the CPU backend runs them.
#[test]
fn chip_models_refuse_the_non_lif_types() {
    let models = [
        NeuronModel::neural(Sigmoid::default()),
        NeuronModel::neural(Tanh::default()),
        NeuronModel::neural(RegularSpiking::new(LifRate::default())),
        NeuronModel::neural(RegularSpiking::new(Tanh::default())),
        NeuronModel::neural(SpikingRectifiedLinear::default()),
    ];
    for model in models {
        let NeuronModel::Neural(t) = &model else {
            unreachable!()
        };
        let name = t.name();
        let mut net = Network::new();
        net.add_ensemble(Ensemble::new(10, 1).label("x").neuron_type(model.clone()));
        for (backend, factory) in factories() {
            match factory(&net, 0.001, 0) {
                Ok(_) => assert_eq!(backend, "cpu", "{backend} accepted {name}"),
                Err(e) => {
                    let msg = e.to_string();
                    assert_ne!(backend, "cpu", "{msg}");
                    assert!(
                        msg.contains("ensemble \"x\"") && msg.contains(&name),
                        "{backend}: {msg}"
                    );
                }
            }
        }
    }
}

#[test]
fn synapses_other_than_lowpass_run_on_the_host_only() {
    let alpha = Synapse::Alpha(0.005);
    let err = |f: &BackendFactory, net: &Network| match f(net, 0.001, 0) {
        Err(e) => Some(e.to_string()),
        Ok(_) => None,
    };
    for (name, f) in factories().into_iter().skip(1) {
        // chip -> chip: unsupported, naming the connection
        let (mut net, ..) = channel(20);
        net.connections[1].2.synapse = alpha.clone();
        let e = err(&f, &net).unwrap_or_else(|| panic!("{name}: Alpha on chip accepted"));
        assert!(
            e.contains("connection 1") && e.contains("Alpha(0.005)"),
            "{name}: {e}"
        );
        // a probe of a chip object: unsupported, naming the probe
        let (mut net, ..) = channel(20);
        net.probes[0].synapse = alpha.clone();
        let e = err(&f, &net).unwrap_or_else(|| panic!("{name}: Alpha chip probe accepted"));
        assert!(
            e.contains("probe 0") && e.contains("Alpha(0.005)"),
            "{name}: {e}"
        );
        // chip -> host node and a probe of a host node: the host's nef filters them
        let (mut net, u, _, po) = channel(20);
        net.connections[2].2.synapse = alpha.clone();
        net.probes[1].synapse = alpha.clone();
        let mut s = f(&net, 0.001, 0).unwrap_or_else(|e| panic!("{name}: {e}"));
        s.set_input(u, &[0.5]).unwrap();
        s.run_steps(50).unwrap();
        assert_eq!(s.data(po).rows(), 50, "{name}");
    }
}

#[test]
fn spinnaker_host_io_every_10_ms() {
    // External input → chip and chip → host node: values cross every transmission period
    let (net, u, _, po) = channel(50);
    let mut sim = neuromorphic::SpinnakerSim::new(
        &net,
        0.001,
        1,
        &SpinnakerOptions {
            build: no_cache(),
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(sim.io_period_steps(), 10);
    sim.set_input(u, &[0.5]).unwrap();
    sim.run_steps(100).unwrap();
    let c = sim.run_counters().clone();
    assert_eq!(c.host_to_chip_values, 10);
    assert_eq!(c.chip_to_host_values, 10);
    // the host node receives a new chip value only at steps 1, 11, 21, …: the host output's
    // increments change slope only there (it is a first-order filter of a held value)
    let out = nef::Backend::data(&sim, po).column(0);
    assert_eq!(out.len(), 100);
    let a = (-0.001f64 / 0.01).exp();
    // y_i = a·y_{i−1} + (1 − a)·x_i: recover the held input x; it changes only every 10 steps
    let x: Vec<f64> = (1..100)
        .map(|i| (out[i] - a * out[i - 1]) / (1.0 - a))
        .collect();
    let changes: Vec<usize> = (1..x.len())
        .filter(|&i| (x[i] - x[i - 1]).abs() > 1e-9)
        .collect();
    assert!(changes.len() >= 5, "{changes:?}");
    for w in changes.windows(2) {
        assert_eq!((w[1] - w[0]) % 10, 0, "changes at {changes:?}");
    }
    let rt = sim.runtime();
    assert_eq!(rt.modelled_chip_s, Some(0.1));
    assert!(rt.execution_s > 0.0 && rt.setup_s > 0.0);
    let e = sim.energy();
    assert!(e.total_j > 0.0 && e.kind == "model");
}
