//! Mapping against the measured nengo-loihi mapping (`docs/semantics.md` §10) and
//! nengo_spinnaker's cost model (§12).

use nef::*;
use neuromorphic::mapping::{
    map, spinnaker_cycles, spinnaker_dtcm_bytes, MapOptions, Target, LOIHI_MAX_OUT_AXONS,
};
use neuromorphic::NeuroError;

/// The A.7 model (`docs/semantics.md` §7): 40 × 2000 LIF × 4-D, a Node into ens 0, a chain ens_i →
/// ens_{i+1}, a recurrent connection (τ = 0.1 s, transform 0.5) on each, a decoded probe per
/// ensemble.
fn a7_model(n: usize) -> Network {
    let mut net = Network::new();
    let u = net.add_node(Node::constant(vec![0.1; 4]));
    let ens: Vec<EnsembleId> = (0..40)
        .map(|i| net.add_ensemble(Ensemble::new(n, 4).label(format!("e{i}"))))
        .collect();
    net.connect(u, ens[0], Connection::new());
    for i in 0..40 {
        if i + 1 < 40 {
            net.connect(ens[i], ens[i + 1], Connection::new());
        }
        net.connect(
            ens[i],
            ens[i],
            Connection::new().scale(0.5).synapse(Synapse::Lowpass(0.1)),
        );
        net.probe(Probe::decoded(ens[i]).synapse(Synapse::Lowpass(0.01)));
    }
    net
}

#[test]
fn a7_model_fails_default_splitting_on_out_axons_like_nengo_loihi() {
    // docs/semantics.md §10: each pre neuron needs 5 out-axons (2 + 2 decode halves + 1 probe) →
    // 5000 > 4096
    let r = map(&a7_model(2000), Target::Loihi, &MapOptions::default()).unwrap();
    assert!(!r.fits);
    let v = r
        .violations
        .iter()
        .find(|v| v.limit == "out-axons per core")
        .expect("an out-axon violation");
    assert_eq!(v.value, 5000);
    assert_eq!(v.max, LOIHI_MAX_OUT_AXONS);
    assert!(v.object.starts_with("ensemble \"e"), "{}", v.object);
    match r.check() {
        Err(NeuroError::DoesNotFit {
            value, max, excess, ..
        }) => assert_eq!((value, max, excess), (5000, 4096, 904)),
        other => panic!("expected DoesNotFit, got {other:?}"),
    }
}

#[test]
fn a7_model_with_block_shape_500_matches_measured_mapping() {
    // docs/semantics.md §10: 358 blocks = 160 ensemble cores + 158 decode cores + 40 probe blocks,
    // ≥ 3 chips; worst case 49 % compartments, 49 % in-axons, 61 % out-axons, 73 % synapse memory
    let opts = MapOptions {
        block_shape: Some(500),
        boards_available: 2,
        ..Default::default()
    };
    let r = map(&a7_model(2000), Target::Loihi, &opts).unwrap();
    assert!(r.violations.is_empty(), "{:?}", r.violations);
    assert_eq!(r.cores, 358);
    assert_eq!(r.chips, 3);
    assert_eq!(r.neurons_total, 80_000);
    let worst = |name: &str| {
        r.rows
            .iter()
            .flat_map(|row| row.utilisation.iter())
            .filter(|(k, _)| k == name)
            .map(|(_, v)| *v)
            .fold(0.0, f64::max)
    };
    assert_eq!((worst("compartments") * 100.0).round(), 49.0);
    assert_eq!((worst("in-axons") * 100.0).round(), 49.0);
    assert_eq!((worst("out-axons") * 100.0).round(), 61.0);
    assert_eq!((worst("synapse bits") * 100.0).round(), 73.0);
    assert!((r.max_core_utilisation - 0.732421875).abs() < 1e-12);
    let json = r.summary_json();
    for k in [
        "fits",
        "cores",
        "chips",
        "boards",
        "neurons_total",
        "max_core_utilisation",
    ] {
        assert!(json.get(k).is_some(), "summary JSON lacks {k}");
    }
    assert!(r.table().contains("decode neurons of connection"));
}

#[test]
fn spinnaker_partitioning_follows_the_cost_model() {
    // D_in = 4, D_out = 8: ~950 neurons per core from DTCM (`docs/semantics.md` §12)
    let max_n = (1..3000u64)
        .take_while(|&n| spinnaker_dtcm_bytes(n, 4, 8, 1) as f64 <= 0.9 * 65536.0)
        .last()
        .unwrap();
    assert!((940..=960).contains(&max_n), "{max_n}");
    assert!(spinnaker_cycles(max_n, 4, 8, 1) as f64 <= 0.8 * 200e6 * 0.001);
    // a 2000-neuron 4-D ensemble with 8 decoded outputs: 2 cores do not fit, 3 do
    let mut net = Network::new();
    let a = net.add_ensemble(Ensemble::new(2000, 4).label("a"));
    let b = net.add_ensemble(Ensemble::new(10, 4).label("b"));
    net.connect(a, b, Connection::new());
    net.connect(a, b, Connection::new());
    let r = map(&net, Target::Spinnaker, &MapOptions::default()).unwrap();
    assert!(r.fits);
    assert_eq!(r.rows[0].cores, 3);
    assert_eq!(r.rows[0].per_core, 667);
    assert_eq!(r.rows[1].cores, 1);
    assert_eq!(r.chips, 1);
    assert_eq!(r.boards, 1);
}

#[test]
fn spinnaker_board_limit_names_the_excess() {
    // 40 ensembles × 3 cores = 120 cores > 64 application cores of one SpiNN-3 board
    let r = map(&a7_model(2000), Target::Spinnaker, &MapOptions::default()).unwrap();
    assert!(!r.fits);
    let err = r.check().unwrap_err().to_string();
    assert!(
        err.contains("SpiNNaker chips") && err.contains("exceeds the limit 4"),
        "{err}"
    );
}
