//! Every invalid description is a typed error naming the object and the value, never a panic.

mod common;
use common::opts;
use nef::*;

fn build_err(net: &Network) -> BuildError {
    match Simulator::with_options(net, 0.001, 0, opts(1)) {
        Ok(_) => panic!("expected a build error"),
        Err(e) => e,
    }
}

fn one(e: Ensemble) -> Network {
    let mut net = Network::new();
    net.add_ensemble(e.label("bad"));
    net
}

#[test]
fn invalid_ensembles_are_named() {
    let cases: Vec<(Ensemble, &str)> = vec![
        (Ensemble::new(0, 1), "n_neurons = 0"),
        (Ensemble::new(10, 0), "dimensions = 0"),
        (Ensemble::new(10, 1).radius(0.0), "radius = 0"),
        (Ensemble::new(10, 1).radius(-2.0), "radius = -2"),
        (
            Ensemble::new(10, 1).max_rates(Dist::uniform(400.0, 600.0)),
            "1/tau_ref = 500 Hz",
        ),
        (
            Ensemble::new(3, 1).intercepts(Dist::Explicit(vec![0.0, 1.0, 0.5])),
            "intercepts[1] = 1",
        ),
        (
            Ensemble::new(3, 1).encoders(Dist::Explicit(vec![1.0, 0.0, 1.0])),
            "encoders[1]",
        ),
        (
            Ensemble::new(3, 2).encoders(Dist::Explicit(vec![1.0, 0.0])),
            "need 3 x 2",
        ),
        (
            Ensemble::new(2, 1).gain_bias(vec![1.0, f64::INFINITY], vec![0.0, 0.0]),
            "gain[1] = inf",
        ),
    ];
    for (e, needle) in cases {
        let msg = build_err(&one(e)).to_string();
        assert!(
            msg.contains("ensemble \"bad\"") && msg.contains(needle),
            "{msg:?} lacks {needle:?}"
        );
    }
}

#[test]
fn invalid_neuron_parameters_are_named() {
    let lif = |f: fn(&mut Lif)| {
        let mut l = Lif::default();
        f(&mut l);
        Ensemble::new(10, 1).neuron_type(NeuronModel::neural(l))
    };
    let rate = |f: fn(&mut LifRate)| {
        let mut l = LifRate::default();
        f(&mut l);
        Ensemble::new(10, 1).neuron_type(NeuronModel::neural(l))
    };
    let cases: Vec<(Ensemble, &str)> = vec![
        (
            lif(|l| l.tau_rc = 0.0),
            "tau_rc = 0 is invalid (allowed: finite, > 0 s)",
        ),
        (lif(|l| l.tau_rc = f64::NAN), "tau_rc = NaN"),
        (lif(|l| l.tau_ref = -0.001), "tau_ref = -0.001"),
        (lif(|l| l.amplitude = f64::INFINITY), "amplitude = inf"),
        (
            lif(|l| l.min_voltage = 1.0),
            "min_voltage = 1 is invalid (allowed: < 1 (-inf: no lower bound))",
        ),
        (lif(|l| l.min_voltage = f64::NAN), "min_voltage = NaN"),
        (rate(|l| l.tau_rc = -0.02), "tau_rc = -0.02"),
        (rate(|l| l.amplitude = 0.0), "amplitude = 0"),
    ];
    for (e, needle) in cases {
        let msg = build_err(&one(e)).to_string();
        assert!(
            msg.contains("ensemble \"bad\"") && msg.contains(needle),
            "{msg:?} lacks {needle:?}"
        );
    }
    // in range: negative min_voltage, and -inf for no lower bound (Nengo allows both), builds
    for ok in [
        lif(|l| l.min_voltage = -0.5),
        lif(|l| l.min_voltage = f64::NEG_INFINITY),
    ] {
        assert!(Simulator::with_options(&one(ok), 0.001, 0, opts(1)).is_ok());
    }
    // any finite gain, as in Nengo (a negative gain flips the tuning; all gains <= 0 give an
    // all-zero activity matrix, which the decoder solve reports)
    let mut net = Network::new();
    let e = net.add_ensemble(Ensemble::new(2, 1).gain_bias(vec![1.0, -1.0], vec![1.5, 1.5]));
    net.probe(Probe::decoded(e));
    assert!(Simulator::with_options(&net, 0.001, 0, opts(1)).is_ok());
    let mut net = Network::new();
    let e = net.add_ensemble(
        Ensemble::new(2, 1)
            .gain_bias(vec![0.0, 0.0], vec![0.0, 0.0])
            .label("z"),
    );
    net.probe(Probe::decoded(e));
    let msg = build_err(&net).to_string();
    assert!(msg.contains("'activities' matrix is all zero"), "{msg}");
}

#[test]
fn invalid_connections_are_named() {
    let mut net = Network::new();
    let a = net.add_ensemble(Ensemble::new(10, 2).label("a"));
    let b = net.add_ensemble(Ensemble::new(10, 1).label("b"));
    net.connect(a.slice(1..3), b, Connection::new());
    let e = build_err(&net);
    assert!(
        matches!(
            e,
            BuildError::SliceOutOfRange {
                start: 1,
                end: 3,
                size: 2,
                ..
            }
        ),
        "{e}"
    );

    let mut net = Network::new();
    let a = net.add_ensemble(Ensemble::new(10, 2).label("a"));
    let b = net.add_ensemble(Ensemble::new(10, 1).label("b"));
    net.connect(a, b, Connection::new());
    let e = build_err(&net).to_string();
    assert!(
        e.contains("connection 0") && e.contains("expected 1, got 2"),
        "{e}"
    );

    let mut net = Network::new();
    let a = net.add_ensemble(Ensemble::new(10, 1).label("a"));
    let b = net.add_ensemble(Ensemble::new(10, 1).label("b"));
    net.connect(a, b, Connection::new().function(1, |x| vec![x[0], 1.0]));
    let e = build_err(&net).to_string();
    assert!(e.contains("returned 2 values, expected 1"), "{e}");

    let mut net = Network::new();
    let a = net.add_ensemble(Ensemble::new(10, 1).label("a"));
    let b = net.add_ensemble(Ensemble::new(10, 1).label("b"));
    net.connect(a, b, Connection::new().function(1, |x| vec![x[0].ln()]));
    let e = build_err(&net).to_string();
    assert!(e.contains("non-finite"), "{e}");

    let mut net = Network::new();
    let a = net.add_ensemble(Ensemble::new(10, 1).label("a"));
    net.connect(a, a, Connection::new().synapse(Synapse::Lowpass(-0.1)));
    assert!(build_err(&net).to_string().contains("synapse tau = -0.1"));
}

#[test]
fn bad_alpha_and_linear_filters_name_the_object_and_field() {
    let mut net = Network::new();
    let a = net.add_ensemble(Ensemble::new(10, 1).label("a"));
    net.connect(a, a, Connection::new().synapse(Synapse::Alpha(f64::NAN)));
    let e = build_err(&net).to_string();
    assert!(
        e.contains("connection 0") && e.contains("synapse tau = NaN") && e.contains(">= 0 s"),
        "{e}"
    );

    let mut net = Network::new();
    let a = net.add_ensemble(Ensemble::new(10, 1).label("a"));
    let improper = Synapse::LinearFilter {
        num: vec![1.0, 0.0, 0.0],
        den: vec![0.01, 1.0],
        analog: true,
    };
    net.connect(a, a, Connection::new().synapse(improper));
    let e = build_err(&net);
    match &e {
        BuildError::InvalidParameter {
            object,
            field,
            value,
            allowed,
        } => {
            assert!(object.starts_with("connection 0"), "{e}");
            assert_eq!(field, "synapse");
            assert!(value.contains("num: [1.0, 0.0, 0.0]"), "{e}");
            assert!(allowed.contains("proper"), "{e}");
        }
        other => panic!("{other}"),
    }

    let mut net = Network::new();
    let n = net.add_node(Node::constant(vec![1.0]).label("n"));
    net.probe(Probe::decoded(n).synapse(Synapse::LinearFilter {
        num: vec![1.0],
        den: vec![0.0, 1.0],
        analog: false,
    }));
    let e = build_err(&net).to_string();
    assert!(
        e.contains("probe 0 of node \"n\"") && e.contains("synapse den = [0.0, 1.0]"),
        "{e}"
    );
}

#[test]
fn algebraic_loop_is_an_error() {
    let mut net = Network::new();
    let x = net.add_node(Node::passthrough(1).label("x"));
    let y = net.add_node(Node::passthrough(1).label("y"));
    net.connect(x, y, Connection::new().synapse(Synapse::None));
    net.connect(y, x, Connection::new().synapse(Synapse::None));
    let e = build_err(&net);
    match &e {
        BuildError::AlgebraicLoop { objects } => assert!(
            objects.contains("\"x\"") && objects.contains("\"y\""),
            "{e}"
        ),
        other => panic!("{other}"),
    }
    // the same loop with a synapse is fine
    let mut net = Network::new();
    let x = net.add_node(Node::passthrough(1).label("x"));
    let y = net.add_node(Node::passthrough(1).label("y"));
    net.connect(x, y, Connection::new().synapse(Synapse::None));
    net.connect(y, x, Connection::new());
    assert!(Simulator::with_options(&net, 0.001, 0, opts(1)).is_ok());
}

#[test]
fn run_time_function_errors_name_node_and_step() {
    let mut net = Network::new();
    let n = net
        .add_node(Node::time(1, |t| vec![if t > 0.0025 { f64::NAN } else { 0.0 }]).label("sensor"));
    let d = net.add_ensemble(Ensemble::direct(1));
    net.connect(n, d, Connection::new());
    let mut sim = Simulator::with_options(&net, 0.001, 0, opts(1)).unwrap();
    let e = sim.run(0.01).unwrap_err();
    match &e {
        SimError::BadValue { object, step, .. } => {
            assert_eq!(object, "node \"sensor\"");
            assert_eq!(*step, 3);
        }
        other => panic!("{other}"),
    }
    assert!(sim.run(f64::NAN).is_err());
    assert!(Simulator::with_options(&net, 0.0, 0, opts(1)).is_err());
    assert!(Simulator::with_options(&net, 0.001, 0, opts(0)).is_err());
    let model = std::sync::Arc::new(build(&net, 0.001, 0, &opts(1).build).unwrap());
    let e = match Simulator::from_model(model, Some(0)) {
        Ok(_) => panic!("threads = 0 accepted"),
        Err(e) => e.to_string(),
    };
    assert!(e.contains("threads") && e.contains(">= 1"), "{e}");
}

#[test]
fn a_bad_function_value_names_its_connection_and_step_on_any_thread_count() {
    // the filter of a connection from a Direct ensemble is updated inside the parallel
    // ensemble loop (as its last item); its error must still come out, named, at its step
    let mut net = Network::new();
    let stim = net.add_node(Node::time(1, |t| vec![t]));
    let d = net.add_ensemble(Ensemble::direct(1).label("d"));
    let a = net.add_ensemble(Ensemble::new(1500, 1).label("a"));
    let b = net.add_ensemble(Ensemble::new(1500, 1).label("b"));
    net.connect(stim, d, Connection::new().synapse(Synapse::None));
    net.connect(
        d,
        a,
        Connection::new()
            .function(1, |x| vec![if x[0] > 0.0045 { f64::NAN } else { x[0] }])
            .label("fragile"),
    );
    net.connect(a, b, Connection::new());
    for threads in [1, 2] {
        let mut sim = Simulator::with_options(&net, 0.001, 0, opts(threads)).unwrap();
        match sim.run(0.02).unwrap_err() {
            SimError::BadValue { object, step, .. } => {
                assert!(object.contains("fragile"), "{object}");
                assert_eq!(step, 5, "threads {threads}");
            }
            other => panic!("{other}"),
        }
    }
}

#[test]
fn probe_attribute_must_exist() {
    let mut net = Network::new();
    let d = net.add_ensemble(Ensemble::direct(1).label("d"));
    net.probe(Probe::new(d.neurons(), ProbeAttr::Voltage));
    let e = build_err(&net).to_string();
    assert!(e.contains("attribute"), "{e}");
}

#[test]
fn invalid_sigmoid_tanh_and_regular_spiking_are_named() {
    let with = |t: NeuronModel| Ensemble::new(10, 1).neuron_type(t);
    let cases: Vec<(Ensemble, &str)> = vec![
        (
            with(NeuronModel::neural(Sigmoid { tau_ref: 0.0 })),
            "Sigmoid(tau_ref=0): tau_ref = 0 is invalid (allowed: finite, > 0 s)",
        ),
        (
            with(NeuronModel::neural(Tanh { tau_ref: f64::NAN })),
            "tau_ref = NaN",
        ),
        // the max-rate limit 1/tau_ref (400 Hz at the default 2.5 ms)
        (
            with(NeuronModel::neural(Tanh::default())).max_rates(Dist::uniform(300.0, 450.0)),
            "1/tau_ref = 400 Hz",
        ),
        // Sigmoid's gain is positive only above half its ceiling (200 Hz here)
        (
            with(NeuronModel::neural(Sigmoid::default())).max_rates(Dist::uniform(100.0, 150.0)),
            "a value giving a finite gain > 0 with max_rates",
        ),
        (
            with(NeuronModel::neural(
                RegularSpiking::new(Sigmoid::default()).with_amplitude(-1.0),
            )),
            "amplitude = -1 is invalid (allowed: finite, > 0)",
        ),
        (
            with(NeuronModel::neural(RegularSpiking::new(Tanh {
                tau_ref: -0.002,
            }))),
            "base.tau_ref = -0.002 is invalid (allowed: finite, > 0 s)",
        ),
        (
            with(NeuronModel::neural(RegularSpiking::new(LifRate {
                tau_rc: 0.0,
                ..LifRate::default()
            }))),
            "base.tau_rc = 0",
        ),
    ];
    for (e, needle) in cases {
        let msg = build_err(&one(e)).to_string();
        assert!(
            msg.contains("ensemble \"bad\"") && msg.contains(needle),
            "{msg:?} lacks {needle:?}"
        );
    }
    // a spiking model is no RegularSpiking base: named, with what is allowed
    let e = RateBase::try_from(Lif::default().params()).unwrap_err();
    assert!(
        e.starts_with("base = LIF(tau_rc=0.02") && e.contains("allowed: a rate model"),
        "{e}"
    );
    let e = RateBase::try_from(RegularSpiking::new(Tanh::default()).params()).unwrap_err();
    assert!(
        e.starts_with("base = RegularSpiking(Tanh(tau_ref=0.0025)"),
        "{e}"
    );
    assert_eq!(
        RateBase::try_from(Sigmoid::default().params()),
        Ok(RateBase::Sigmoid(Sigmoid::default()))
    );
}
