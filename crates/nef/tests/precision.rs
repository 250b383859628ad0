//! The float32 mode ([`Precision::F32`]) of the simulator: the same bits for any thread count,
//! the default unchanged, the step's state really held in f32, and the decoded channel close
//! to the f64 one (the Nengo 4.1 parity of the f32 mode is in `parity_f32.rs`).

mod common;

use common::channel;
use nef::*;

fn opts32(threads: usize, precision: Precision) -> SimOptions {
    let mut o = common::opts(threads);
    o.build.precision = precision;
    o
}

/// Three LIF ensembles of 1000 neurons in a loop, fed by a node (≥ 2000 neurons and several
/// ensembles, so 2 threads start a helper), with Lowpass and Alpha synapses, a current and a
/// voltage probe.
fn looped() -> (Network, Vec<ProbeId>) {
    let mut net = Network::new();
    let stim = net.add_node(Node::time(2, |t| vec![(6.0 * t).sin(), (3.0 * t).cos()]));
    let a = net.add_ensemble(Ensemble::new(1000, 2).label("a"));
    let b = net.add_ensemble(Ensemble::new(1000, 2).label("b"));
    let c = net.add_ensemble(Ensemble::new(1000, 1).label("c"));
    net.connect(stim, a, Connection::new());
    net.connect(a, b, Connection::new().function(2, |x| vec![x[1], -x[0]]));
    net.connect(
        b,
        c,
        Connection::new()
            .function(1, |x| vec![x[0] * x[1]])
            .synapse(Synapse::Alpha(0.01)),
    );
    net.connect(
        c,
        a,
        Connection::new().transform(Transform::dense(vec![vec![0.5], vec![-0.5]])),
    );
    let probes = vec![
        net.probe(Probe::decoded(c).synapse(Synapse::Lowpass(0.01))),
        net.probe(Probe::decoded(b).synapse(Synapse::Alpha(0.005))),
        net.probe(Probe::new(a.neurons().slice(0..50), ProbeAttr::Voltage)),
        net.probe(Probe::new(b.neurons().slice(0..50), ProbeAttr::Current)),
    ];
    (net, probes)
}

fn run(net: &Network, probes: &[ProbeId], o: SimOptions, steps: u64) -> (Vec<Vec<u64>>, u64) {
    let mut sim = Simulator::with_options(net, 0.001, 3, o).unwrap();
    sim.run_steps(steps).unwrap();
    let data = probes
        .iter()
        .map(|&p| sim.data(p).data.iter().map(|x| x.to_bits()).collect())
        .collect();
    (data, sim.counters().spikes)
}

#[test]
fn f32_gives_the_same_bits_for_any_thread_count() {
    let (net, probes) = looped();
    let one = run(&net, &probes, opts32(1, Precision::F32), 400);
    let two = run(&net, &probes, opts32(2, Precision::F32), 400);
    let three = run(&net, &probes, opts32(3, Precision::F32), 400);
    assert!(one.1 > 10_000, "{} spikes", one.1);
    assert_eq!(one, two, "1 vs 2 threads");
    assert_eq!(one, three, "1 vs 3 threads");
    // and the two precisions really differ (the mode is not ignored)
    let f64_run = run(&net, &probes, opts32(2, Precision::F64), 400);
    assert_ne!(one.0, f64_run.0);
}

#[test]
fn f64_stays_the_default_and_explicit_f64_is_the_same_bits() {
    let (net, probes) = looped();
    assert_eq!(BuildOptions::default().precision, Precision::F64);
    let default = run(&net, &probes, common::opts(2), 300);
    let explicit = run(&net, &probes, opts32(2, Precision::F64), 300);
    assert_eq!(default, explicit);
}

/// FNV-1a (64 bits) of the little-endian bytes of every probed value, probe by probe.
fn fnv_of_bits(data: &[Vec<u64>]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for bits in data.iter().flatten() {
        for b in bits.to_le_bytes() {
            h ^= b as u64;
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
    }
    h
}

/// The f64 results are those of the simulator before the f32 mode: the spike count and the
/// FNV-1a hash of the probes' f64 bits of `looped()` (seed 3, dt 1 ms, 300 steps, 2 threads)
/// were recorded on `main` before the f32 change (at 5410edf, where the f32 branch starts; the
/// same network and run as a test there).
#[test]
fn f64_results_are_those_recorded_before_the_f32_mode() {
    let (net, probes) = looped();
    let (data, spikes) = run(&net, &probes, common::opts(2), 300);
    assert_eq!(spikes, 107_652);
    assert_eq!(fnv_of_bits(&data), 0x8e9b_92f7_a878_e2f1);
}

/// Every value an F32 simulator holds in its state is an f32: the probed voltages, currents,
/// filter outputs, ensemble inputs and unfiltered decoded values round-trip through f32
/// exactly.
#[test]
fn f32_state_values_are_f32_numbers() {
    let (mut net, mut probes) = looped();
    probes.push(net.probe(Probe::new(EnsembleId(0), ProbeAttr::Input)));
    probes.push(net.probe(Probe::decoded(EnsembleId(1))));
    let mut sim = Simulator::with_options(&net, 0.001, 3, opts32(1, Precision::F32)).unwrap();
    assert_eq!(sim.model().precision, Precision::F32);
    sim.run_steps(200).unwrap();
    for &p in &probes {
        let d = &sim.data(p).data;
        assert!(d.iter().any(|&x| x != 0.0));
        for &x in d {
            assert_eq!(x, x as f32 as f64, "probe {p:?}: {x} is not an f32");
        }
    }
}

/// The decoded channel (stim → a → b, 10 ms probe) in f32 follows the f64 run: the RMSE of the
/// difference is far below the channel's own error against the ideal (Direct) output, and the
/// two precisions' errors against the ideal agree within 5 %.
#[test]
fn f32_channel_is_as_accurate_as_f64() {
    let (net, p) = channel(200, false, false);
    let (ideal, _) = channel(200, false, true);
    let series = |net: &Network, o: SimOptions| {
        let mut sim = Simulator::with_options(net, 0.001, 5, o).unwrap();
        sim.run(2.0).unwrap();
        sim.data(p).column(0)
    };
    let s64 = series(&net, opts32(1, Precision::F64));
    let s32 = series(&net, opts32(1, Precision::F32));
    let d = series(&ideal, opts32(1, Precision::F64));
    let rmse = |a: &[f64], b: &[f64]| {
        let skip = 100;
        let n = (a.len() - skip) as f64;
        (a[skip..]
            .iter()
            .zip(&b[skip..])
            .map(|(x, y)| (x - y).powi(2))
            .sum::<f64>()
            / n)
            .sqrt()
    };
    let (e64, e32, between) = (rmse(&s64, &d), rmse(&s32, &d), rmse(&s32, &s64));
    eprintln!("channel RMSE: f64 {e64:.5}, f32 {e32:.5}, f32 vs f64 {between:.5}");
    assert!(e64 < 0.05 && e32 < 0.05, "f64 {e64}, f32 {e32}");
    assert!((e32 - e64).abs() <= 0.05 * e64, "f64 {e64} vs f32 {e32}");
    assert!(
        between < 0.5 * e64,
        "f32 vs f64 {between}, channel error {e64}"
    );
}

/// A model built in f64 runs in f32 when its precision is changed before `from_model`, and the
/// portable kernels give the same bits as the detected ones in f32 too.
#[test]
fn f32_from_model_and_portable_kernels_give_the_same_bits() {
    let (net, probes) = looped();
    let o = opts32(1, Precision::F32);
    let model = build(&net, 0.001, 3, &o.build).unwrap();
    let mut m64 = model.clone();
    m64.precision = Precision::F64;
    let mut portable = model.clone();
    portable.cpu = CpuFeatures::portable();
    let record = |m: Model| {
        let mut sim = Simulator::from_model(std::sync::Arc::new(m), Some(1)).unwrap();
        sim.run_steps(300).unwrap();
        probes
            .iter()
            .map(|&p| {
                sim.data(p)
                    .data
                    .iter()
                    .map(|x| x.to_bits())
                    .collect::<Vec<_>>()
            })
            .collect::<Vec<_>>()
    };
    let detected = record(model);
    assert_eq!(detected, run(&net, &probes, o, 300).0);
    assert_eq!(
        detected,
        record(portable),
        "portable vs detected kernels (f32)"
    );
    assert_eq!(
        record(m64),
        run(&net, &probes, opts32(1, Precision::F64), 300).0
    );
}

/// A node value beyond the f32 range (finite in f64, ±inf in an f32 state, then NaN) is a
/// typed error naming the node in F32, never passed on; in F64 it is a valid value.
#[test]
fn f32_refuses_values_outside_the_f32_range_by_name() {
    let net_with = |value: f64| {
        let mut net = Network::new();
        let stim = net.add_node(
            Node::time(1, move |t| vec![if t > 0.0015 { value } else { 0.0 }]).label("big"),
        );
        let a = net.add_ensemble(Ensemble::new(20, 1));
        net.connect(stim, a, Connection::new());
        net
    };
    let mut sim =
        Simulator::with_options(&net_with(1e39), 0.001, 1, opts32(1, Precision::F32)).unwrap();
    sim.step().unwrap();
    let e = sim.step().unwrap_err().to_string();
    assert!(
        e.contains("\"big\"") && e.contains("f32 range") && e.contains("1e39"),
        "{e}"
    );
    let mut sim =
        Simulator::with_options(&net_with(1e39), 0.001, 1, opts32(1, Precision::F64)).unwrap();
    sim.run_steps(3).unwrap();
    // a constant node is checked when the model is built
    let mut net = Network::new();
    net.add_node(Node::constant(vec![0.0, -4e38]).label("c"));
    let e = match Simulator::with_options(&net, 0.001, 1, opts32(1, Precision::F32)) {
        Err(e) => e.to_string(),
        Ok(_) => panic!("a constant beyond the f32 range was accepted"),
    };
    assert!(e.contains("\"c\"") && e.contains("f32 range"), "{e}");
    // an External node's input
    let mut net = Network::new();
    let ext = net.add_node(Node::external(1).label("ext"));
    let mut sim = Simulator::with_options(&net, 0.001, 1, opts32(1, Precision::F32)).unwrap();
    let e = sim.set_input(ext, &[f64::MAX]).unwrap_err().to_string();
    assert!(e.contains("\"ext\"") && e.contains("f32 range"), "{e}");
    sim.set_input(ext, &[3e38]).unwrap();
}

/// `reset` in F32 restores the initial f32 state: a second run gives the first run's bits.
#[test]
fn f32_reset_replays_the_same_bits() {
    let (net, probes) = looped();
    let mut sim = Simulator::with_options(&net, 0.001, 3, opts32(2, Precision::F32)).unwrap();
    let record = |sim: &mut Simulator| {
        sim.run_steps(150).unwrap();
        probes
            .iter()
            .map(|&p| {
                sim.data(p)
                    .data
                    .iter()
                    .map(|x| x.to_bits())
                    .collect::<Vec<_>>()
            })
            .collect::<Vec<_>>()
    };
    let first = record(&mut sim);
    sim.reset();
    assert_eq!(sim.n_steps(), 0);
    assert_eq!(record(&mut sim), first);
}

/// Runs `net` in F32 for up to 5 steps and returns the step error (object, step).
fn f32_step_error(net: &Network) -> (String, u64, String) {
    let mut sim = Simulator::with_options(net, 0.001, 1, opts32(1, Precision::F32)).unwrap();
    for _ in 0..5 {
        if let Err(e) = sim.step() {
            let text = e.to_string();
            match e {
                SimError::BadValue { object, step, .. } => return (object, step, text),
                other => panic!("not a BadValue: {other:?}"),
            }
        }
    }
    panic!("5 steps in f32 without an error");
}

/// Values each within the f32 range whose transform or sum leaves it are typed errors naming
/// the ensemble (its input) or the connection (its filter input) and the step in F32; in F64
/// the same networks run.
#[test]
fn f32_refuses_transforms_and_sums_beyond_the_f32_range() {
    // a transform > 1 on a synapse=None connection: the ensemble's input is 1e30·1e10
    let mut net = Network::new();
    let n = net.add_node(Node::constant(vec![1e30]).label("n"));
    let a = net.add_ensemble(Ensemble::new(20, 1).label("a"));
    net.connect(
        n,
        a,
        Connection::new()
            .transform(Transform::Scalar(1e10))
            .synapse(Synapse::None),
    );
    let (object, step, text) = f32_step_error(&net);
    assert_eq!((object.as_str(), step), ("ensemble \"a\"", 1), "{text}");
    assert!(
        text.contains("input") && text.contains("f32 range"),
        "{text}"
    );
    let nets_f64_run = |net: &Network| {
        let mut sim = Simulator::with_options(net, 0.001, 1, opts32(1, Precision::F64)).unwrap();
        sim.run_steps(5).unwrap();
    };
    nets_f64_run(&net);

    // the same transform on a filtered connection: the filter's input, naming the connection
    let mut net = Network::new();
    let n = net.add_node(Node::constant(vec![1e30]).label("n"));
    let a = net.add_ensemble(Ensemble::new(20, 1).label("a"));
    net.connect(
        n,
        a,
        Connection::new()
            .transform(Transform::Scalar(1e10))
            .label("big"),
    );
    let (object, step, text) = f32_step_error(&net);
    assert!(object.contains("\"big\"") && step == 1, "{text}");
    assert!(
        text.contains("filter input") && text.contains("f32 range"),
        "{text}"
    );
    nets_f64_run(&net);

    // a sum of two filtered connections, each value within the range
    let mut net = Network::new();
    let n1 = net.add_node(Node::constant(vec![3e38]));
    let n2 = net.add_node(Node::constant(vec![3e38]));
    let a = net.add_ensemble(Ensemble::new(20, 1).label("sum"));
    net.connect(n1, a, Connection::new().synapse(Synapse::Lowpass(0.0001)));
    net.connect(n2, a, Connection::new().synapse(Synapse::Lowpass(0.0001)));
    let (object, step, text) = f32_step_error(&net);
    assert!(object == "ensemble \"sum\"" && step <= 3, "{text}");
    nets_f64_run(&net);

    // an input within the range whose currents (gain·encoder·x) would leave it
    let mut net = Network::new();
    let n = net.add_node(Node::constant(vec![1e38]));
    let a = net.add_ensemble(Ensemble::new(20, 1).label("j"));
    net.connect(n, a, Connection::new().synapse(Synapse::None));
    let (object, step, text) = f32_step_error(&net);
    assert_eq!((object.as_str(), step), ("ensemble \"j\"", 1), "{text}");
    assert!(text.contains("neuron current"), "{text}");
    nets_f64_run(&net);

    // a decoded connection (ensemble → ensemble) whose decoded value leaves the range at run
    // time (decoders, transform folded in, within it): f·dec_val goes into the filter
    let mut net = Network::new();
    let stim = net.add_node(Node::constant(vec![0.5]));
    let a = net.add_ensemble(Ensemble::new(50, 1).label("pre"));
    let b = net.add_ensemble(Ensemble::new(50, 1).label("post"));
    net.connect(stim, a, Connection::new().synapse(Synapse::None));
    net.connect(
        a,
        b,
        Connection::new()
            .function(1, |_| vec![10.0])
            .transform(Transform::Scalar(1e38))
            .label("dec"),
    );
    let (object, step, text) = f32_step_error(&net);
    assert!(object.contains("\"dec\"") && step <= 5, "{text}");
    assert!(text.contains("filter input"), "{text}");
    nets_f64_run(&net);
}

/// The rounded encoders, biases and decoders of an F32 simulator are checked at assembly: a
/// gain or a decoder (transform folded in) beyond the f32 range is an error naming the
/// ensemble, also for a model built in f64 and switched to F32 afterwards.
#[test]
fn f32_refuses_hot_arrays_beyond_the_f32_range_at_assembly() {
    let assembly_error = |net: &Network| {
        let model = build(net, 0.001, 1, &opts32(1, Precision::F64).build).unwrap();
        let mut m32 = model.clone();
        m32.precision = Precision::F32;
        Simulator::from_model(std::sync::Arc::new(model), Some(1)).unwrap();
        match Simulator::from_model(std::sync::Arc::new(m32), Some(1)) {
            Err(BuildError::InvalidParameter { object, field, .. }) => (object, field),
            Err(e) => panic!("{e:?}"),
            Ok(_) => panic!("accepted in f32"),
        }
    };
    // a huge gain: the scaled encoders
    let mut net = Network::new();
    net.add_ensemble(
        Ensemble::new(2, 1)
            .label("hot")
            .gain_bias(vec![1e39, 1.0], vec![0.0, 0.0]),
    );
    assert_eq!(
        assembly_error(&net),
        ("ensemble \"hot\"".to_string(), "encoders".to_string())
    );
    // a huge bias
    let mut net = Network::new();
    net.add_ensemble(
        Ensemble::new(2, 1)
            .label("hot")
            .gain_bias(vec![1.0, 1.0], vec![0.0, -1e39]),
    );
    assert_eq!(assembly_error(&net).1, "bias");
    // a huge decoder: a decoded probe's transform-free decoders are small, so a connection
    // whose transform is folded into its decoders
    let mut net = Network::new();
    let a = net.add_ensemble(Ensemble::new(50, 1).label("pre"));
    let b = net.add_ensemble(Ensemble::new(50, 1).label("post"));
    net.connect(a, b, Connection::new().transform(Transform::Scalar(1e300)));
    assert_eq!(
        assembly_error(&net),
        ("ensemble \"pre\"".to_string(), "decoders".to_string())
    );
}

/// The constant-node range check also runs when a model built in f64 is switched to F32
/// (`Model::precision`) before `from_model`.
#[test]
fn f32_checks_constant_nodes_of_a_model_switched_after_the_build() {
    let mut net = Network::new();
    net.add_node(Node::constant(vec![0.0, -4e38]).label("c"));
    let mut model = build(&net, 0.001, 1, &opts32(1, Precision::F64).build).unwrap();
    model.precision = Precision::F32;
    match Simulator::from_model(std::sync::Arc::new(model), Some(1)) {
        Err(e @ BuildError::BadFunction { .. }) => {
            let e = e.to_string();
            assert!(e.contains("\"c\"") && e.contains("f32 range"), "{e}");
        }
        Err(e) => panic!("{e:?}"),
        Ok(_) => panic!("a constant beyond the f32 range was accepted"),
    }
}
