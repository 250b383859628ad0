//! Shared helpers of the integration tests: small reference networks and the Nengo oracle.
#![allow(dead_code)]

use nef::*;
use std::io::Write;
use std::path::PathBuf;
use std::process::{Command, Stdio};

/// Simulator options for tests: one thread unless asked, no decoder cache.
pub fn opts(threads: usize) -> SimOptions {
    SimOptions {
        threads: Some(threads),
        build: BuildOptions {
            cache: CachePolicy::Disabled,
            progress: None,
            cancel: None,
            ..Default::default()
        },
    }
}

/// The channel network of the parity notes: stim sin(2πt) → a → b (function f) → probe (10 ms).
pub fn channel(n: usize, square: bool, direct: bool) -> (Network, ProbeId) {
    channel_with(n, square, direct.then_some(NeuronModel::Direct))
}

/// [`channel`] with both ensembles of neuron model `neuron` (`None`: the ensemble default, LIF).
pub fn channel_with(n: usize, square: bool, neuron: Option<NeuronModel>) -> (Network, ProbeId) {
    let mut net = Network::new();
    let stim = net.add_node(Node::time(1, |t| {
        vec![(2.0 * std::f64::consts::PI * t).sin()]
    }));
    let mk = |label: &str| {
        let e = Ensemble::new(n, 1).label(label);
        match &neuron {
            Some(m) => e.neuron_type(m.clone()),
            None => e,
        }
    };
    let a = net.add_ensemble(mk("a"));
    let b = net.add_ensemble(mk("b"));
    net.connect(stim, a, Connection::new());
    let c = if square {
        Connection::new().function(1, |x| vec![x[0] * x[0]])
    } else {
        Connection::new()
    };
    net.connect(a, b, c);
    let p = net.probe(Probe::decoded(b).synapse(Synapse::Lowpass(0.01)));
    (net, p)
}

/// RMSE of the spiking channel against the Direct-mode channel over t ≥ t_skip.
pub fn channel_rmse(n: usize, square: bool, seed: u64, seconds: f64, t_skip: f64) -> f64 {
    channel_rmse_with(n, square, None, seed, seconds, t_skip)
}

/// [`channel_rmse`] with both ensembles of neuron model `neuron` (`None`: LIF).
pub fn channel_rmse_with(
    n: usize,
    square: bool,
    neuron: Option<NeuronModel>,
    seed: u64,
    seconds: f64,
    t_skip: f64,
) -> f64 {
    let run = |neuron: Option<NeuronModel>| {
        let (net, p) = channel_with(n, square, neuron);
        let mut sim = Simulator::with_options(&net, 0.001, seed, opts(1)).unwrap();
        sim.run(seconds).unwrap();
        sim.data(p).clone()
    };
    let (s, d) = (run(neuron), run(Some(NeuronModel::Direct)));
    let mut acc = 0.0;
    let mut k = 0;
    for i in 0..s.rows() {
        if s.times[i] >= t_skip - 1e-9 * 0.001 {
            acc += (s.row(i)[0] - d.row(i)[0]).powi(2);
            k += 1;
        }
    }
    (acc / k as f64).sqrt()
}

fn repo_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .canonicalize()
        .unwrap()
}

/// Path of the Python with nengo 4.1 (`SCPG_NENGO_PYTHON`, else the repo's `.venv-nengo`).
pub fn nengo_python() -> PathBuf {
    if let Some(p) = std::env::var_os("SCPG_NENGO_PYTHON") {
        return PathBuf::from(p);
    }
    let p = repo_root().join(".venv-nengo/bin/python");
    assert!(
        p.exists(),
        "the Nengo parity tests need Python with nengo 4.1: run `bash scripts/nengo-venv.sh` \
         (the README test command does) or set SCPG_NENGO_PYTHON"
    );
    p
}

/// Runs one request through `tests/parity/nengo_ref.py` and returns the JSON reply.
pub fn nengo(request: serde_json::Value) -> serde_json::Value {
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/parity/nengo_ref.py");
    let mut child = Command::new(nengo_python())
        .arg(script)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start the Nengo oracle");
    child
        .stdin
        .take()
        .unwrap()
        .write_all(request.to_string().as_bytes())
        .unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "nengo_ref.py failed for {request}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("JSON reply")
}

/// A JSON array of numbers as a vector.
pub fn vecf(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_f64().expect("number"))
        .collect()
}

/// A JSON array of arrays of numbers as a matrix.
pub fn matf(v: &serde_json::Value) -> Vec<Vec<f64>> {
    v.as_array().expect("array").iter().map(vecf).collect()
}

/// Time step of the delay-table cases, s.
pub const DT: f64 = 0.001;

/// Builds one named case of the delay table; returns (network, probe).
pub fn delay_case(name: &str) -> (Network, ProbeId) {
    let mut net = Network::new();
    let stim =
        net.add_node(Node::time(1, |t| vec![if t > 2.5 * DT { 1.0 } else { 0.0 }]).label("stim"));
    let unit = |n: usize| Ensemble::new(n, 1).gain_bias(vec![1.0; n], vec![0.0; n]);
    let p = match name {
        "node_node_none" | "node_node_zero" | "node_node_lowpass" => {
            let b = net.add_node(Node::passthrough(1).label("b"));
            let syn = match name {
                "node_node_none" => Synapse::None,
                "node_node_zero" => Synapse::Lowpass(0.0),
                _ => Synapse::Lowpass(0.005),
            };
            net.connect(stim, b, Connection::new().synapse(syn));
            net.probe(Probe::decoded(b))
        }
        "probe_lowpass" => net.probe(Probe::decoded(stim).synapse(Synapse::Lowpass(0.005))),
        "node_neurons_none" => {
            let e = net.add_ensemble(unit(1));
            net.connect(
                stim,
                e.neurons(),
                Connection::new().scale(10.0).synapse(Synapse::None),
            );
            net.probe(Probe::new(e.neurons(), ProbeAttr::Current))
        }
        "neurons_neurons_none" | "neurons_spikes" => {
            let a = net.add_ensemble(unit(1).initial_voltage(Dist::Choice(vec![0.0])));
            net.connect(
                stim,
                a.neurons(),
                Connection::new().scale(10.0).synapse(Synapse::None),
            );
            let b = net.add_ensemble(unit(1));
            net.connect(
                a.neurons(),
                b.neurons(),
                Connection::new().scale(0.02).synapse(Synapse::None),
            );
            if name == "neurons_spikes" {
                net.probe(Probe::new(a.neurons(), ProbeAttr::Spikes))
            } else {
                net.probe(Probe::new(b.neurons(), ProbeAttr::Current))
            }
        }
        "direct_chain" => {
            let d = net.add_ensemble(Ensemble::direct(1));
            net.connect(stim, d, Connection::new().synapse(Synapse::None));
            let d2 = net.add_ensemble(Ensemble::direct(1));
            net.connect(
                d,
                d2,
                Connection::new()
                    .function(1, |x| vec![2.0 * x[0]])
                    .synapse(Synapse::Lowpass(0.005)),
            );
            net.connect(
                d,
                d2,
                Connection::new()
                    .function(1, |x| vec![x[0] * x[0]])
                    .synapse(Synapse::None),
            );
            net.probe(Probe::decoded(d2))
        }
        "sample_every" => net.probe(Probe::decoded(stim).sample_every(2.0 * DT)),
        other => panic!("unknown case {other}"),
    };
    (net, p)
}

/// Runs a case for `steps` steps and returns the recorded first column and times.
pub fn run_case(name: &str, steps: u64) -> (Vec<f64>, Vec<f64>) {
    let (net, p) = delay_case(name);
    let mut sim = Simulator::with_options(&net, DT, 0, opts(1)).unwrap();
    sim.run_steps(steps).unwrap();
    (sim.data(p).column(0), sim.data(p).times.clone())
}
