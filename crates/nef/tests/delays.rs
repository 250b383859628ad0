//! The step-ordering and delay table of docs/semantics.md §4 and the Direct-mode chain of §5,
//! built in nef and checked against the hand values recorded there.

mod common;
use common::opts;
use nef::*;

const DT: f64 = 0.001;
use common::run_case;

fn close(a: &[f64], b: &[f64], tol: f64) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tol)
}

#[test]
fn delay_table_of_note_a4() {
    let a = (-0.2f64).exp();
    let lp: Vec<f64> = (0..8)
        .map(|k: i32| if k < 3 { 0.0 } else { 1.0 - a.powi(k - 2) })
        .collect();
    assert!((lp[3] - 0.18127).abs() < 1e-5 && (lp[7] - 0.63212).abs() < 1e-5);
    assert_eq!(
        run_case("node_node_none", 8).0,
        vec![0., 0., 1., 1., 1., 1., 1., 1.]
    );
    assert_eq!(
        run_case("node_node_zero", 8).0,
        vec![0., 0., 0., 1., 1., 1., 1., 1.]
    );
    assert!(close(&run_case("node_node_lowpass", 8).0, &lp, 1e-12));
    assert!(close(&run_case("probe_lowpass", 8).0, &lp, 1e-12));
    // Node -> neurons with synapse=None: the current is 10 in the same step
    assert_eq!(
        run_case("node_neurons_none", 5).0,
        vec![0., 0., 10., 10., 10.]
    );
}

#[test]
fn neuron_to_neuron_without_synapse_is_same_step() {
    // v(0) = 0, J = 10 from step 3: v = 0.48771, 0.95163, then a spike at step 5 (by hand:
    // v_k = 10 (1 - e^{-0.05 k})); the target sees 1000 · 0.02 = 20 in that very step.
    let (spikes, _) = run_case("neurons_spikes", 10);
    let (input, _) = run_case("neurons_neurons_none", 10);
    let first = spikes.iter().position(|&s| s > 0.0).unwrap();
    assert_eq!(first, 4, "{spikes:?}");
    assert_eq!(spikes[first], 1000.0);
    for (s, i) in spikes.iter().zip(&input) {
        assert_eq!(*i, s * 0.02);
    }
}

#[test]
fn direct_chain_of_note_a5() {
    // x² immediate (synapse None), 2x one step late and filtered
    let (v, _) = run_case("direct_chain", 5);
    let expect = [0.0, 0.0, 1.0, 1.36254, 1.65936];
    assert!(close(&v, &expect, 1e-5), "{v:?}");
}

#[test]
fn sample_every_records_every_second_step() {
    let (v, t) = run_case("sample_every", 10);
    assert_eq!(v, vec![0.0, 1.0, 1.0, 1.0, 1.0]);
    assert!(close(&t, &[0.002, 0.004, 0.006, 0.008, 0.010], 1e-15));
}

#[test]
fn slices_route_dimensions_like_nengo() {
    // docs/semantics.md §4: Node[0] -> ens[2] and Node -> ens[:2] with transform [[1,0],[0,2]]
    let mut net = Network::new();
    let node = net.add_node(Node::constant(vec![0.3, -0.2]));
    let e = net.add_ensemble(Ensemble::new(10, 3));
    net.connect(
        node.slice(0..1),
        e.slice(2..3),
        Connection::new().synapse(Synapse::None),
    );
    net.connect(
        node,
        e.slice(0..2),
        Connection::new()
            .transform(Transform::dense(vec![vec![1.0, 0.0], vec![0.0, 2.0]]))
            .synapse(Synapse::None),
    );
    let p = net.probe(Probe::new(e, ProbeAttr::Input));
    let mut sim = Simulator::with_options(&net, DT, 0, opts(1)).unwrap();
    sim.step().unwrap();
    let row = sim.data(p).row(0).to_vec();
    assert!(close(&row, &[0.3, -0.4, 0.3], 1e-15), "{row:?}");
}

#[test]
fn ensemble_chain_has_one_step_per_filtered_hop() {
    // Node -> Direct a (5 ms) -> Direct b (5 ms): the value reaches b two steps after the node
    let mut net = Network::new();
    let stim = net.add_node(Node::time(1, |t| {
        vec![if t > 2.5 * DT { 1.0 } else { 0.0 }]
    }));
    let a = net.add_ensemble(Ensemble::direct(1));
    let b = net.add_ensemble(Ensemble::direct(1));
    net.connect(stim, a, Connection::new());
    net.connect(a, b, Connection::new());
    let p = net.probe(Probe::decoded(b));
    let mut sim = Simulator::with_options(&net, DT, 0, opts(1)).unwrap();
    sim.run_steps(6).unwrap();
    let v = sim.data(p).column(0);
    assert_eq!(&v[..4], &[0.0, 0.0, 0.0, 0.0]);
    let b1 = 1.0 - (-0.2f64).exp();
    assert!((v[4] - b1 * b1).abs() < 1e-15, "{v:?}");
}

#[test]
fn spiking_ensemble_input_is_its_filtered_inputs_of_the_step_before() {
    // stim -> a (LIF) -> b (LIF, Lowpass 10 ms, x0.7) and a constant -> b (Lowpass(0): a pure
    // one-step delay). b's input in step k must be, by hand from a's probed decoded output u:
    // x_k = e^{-dt/τ} x_{k-1} + (1 - e^{-dt/τ}) · 0.7 u_{k-1}, plus 0.1 from step 2 on; on one
    // thread and on several (each ensemble's task forms its own inputs and updates the filters
    // of its outgoing connections).
    let mut net = Network::new();
    let stim = net.add_node(Node::time(1, |t| vec![(9.0 * t).sin()]));
    let a = net.add_ensemble(Ensemble::new(1200, 1).label("a"));
    let b = net.add_ensemble(Ensemble::new(1200, 1).label("b"));
    let c = net.add_node(Node::constant(vec![0.1]));
    net.connect(stim, a, Connection::new());
    net.connect(
        a,
        b,
        Connection::new().scale(0.7).synapse(Synapse::Lowpass(0.01)),
    );
    net.connect(c, b, Connection::new().synapse(Synapse::Lowpass(0.0)));
    let pa = net.probe(Probe::decoded(a));
    let pb = net.probe(Probe::new(b, ProbeAttr::Input));
    for threads in [1, 2] {
        let mut sim = Simulator::with_options(&net, DT, 3, opts(threads)).unwrap();
        sim.run_steps(300).unwrap();
        let (u, input) = (sim.data(pa).column(0), sim.data(pb).column(0));
        let fa = (-DT / 0.01f64).exp();
        let mut x = 0.0;
        for k in 0..300 {
            let expected = x + if k >= 1 { 0.1 } else { 0.0 };
            assert!(
                (input[k] - expected).abs() <= 1e-12,
                "threads {threads}, step {k}: input {} vs {expected}",
                input[k]
            );
            x = fa * x + (1.0 - fa) * (0.7 * u[k]);
        }
        assert!(u.iter().any(|&v| v.abs() > 0.3), "a decodes its input");
    }
}
