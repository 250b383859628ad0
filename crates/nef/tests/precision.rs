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

/// Every value an F32 simulator holds in its state is an f32: the probed voltages, currents
/// and filter outputs round-trip through f32 exactly.
#[test]
fn f32_state_values_are_f32_numbers() {
    let (net, probes) = looped();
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
