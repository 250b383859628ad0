//! A stand-in for the paper's spiking CPG with its topology (`docs/cpg.md` §6),
//! used by the mapping report, the benchmarks and the backend tests, which need a load of that
//! shape without depending on `cpg`: 16 oscillator ensembles and 22 coupling ensembles, all 4-D.
//! The oscillator dynamics are a Hopf oscillator (radius 0.5, 0.8 Hz) decoded the NEF way
//! (`x + τ·f(x)` on a Lowpass(τ) recurrent connection); the coupling ensembles decode a
//! cross-product term into dimension 3 of both oscillators. It is a load with the right shape,
//! not the CPG model.

use nef::*;

/// A paper-size CPG stand-in with the CPG's topology: 16 oscillator ensembles (4-D, recurrent)
/// and 22 coupling ensembles (4-D) fed by their two oscillators and decoding into both, two
/// drive values (one 2-D node, left/right), probes on the oscillators. `tau` is the recurrent
/// synapse (s).
pub fn cpg_standin(n: usize, tau: f64, probes: bool) -> (Network, Vec<ProbeId>) {
    let mut net = Network::new();
    let drive =
        net.add_node(Node::time(2, |t| vec![if t < 0.1 { 0.5 } else { 0.3 }, 0.3]).label("drive"));
    let osc: Vec<EnsembleId> = (0..16)
        .map(|i| net.add_ensemble(Ensemble::new(n, 4).label(format!("osc{i}"))))
        .collect();
    let omega = 2.0 * std::f64::consts::PI * 0.8;
    for (i, &o) in osc.iter().enumerate() {
        net.connect(
            drive.slice(i % 2..i % 2 + 1),
            o.slice(2..3),
            Connection::new(),
        );
        net.connect(
            o,
            o.slice(0..2),
            Connection::new()
                .function(2, move |x| {
                    let r2 = x[0] * x[0] + x[1] * x[1];
                    let a = 5.0 * (0.25 - r2);
                    vec![
                        x[0] + tau * (a * x[0] - omega * x[1]),
                        x[1] + tau * (a * x[1] + omega * x[0]),
                    ]
                })
                .synapse(Synapse::Lowpass(tau)),
        );
    }
    let mut pairs = Vec::new();
    for s in 0..8 {
        pairs.push((2 * s, 2 * s + 1));
        if s < 7 {
            pairs.push((2 * s, 2 * s + 2));
            pairs.push((2 * s + 1, 2 * s + 3));
        }
    }
    for (k, &(i, j)) in pairs.iter().enumerate() {
        let c = net.add_ensemble(Ensemble::new(n, 4).label(format!("coupling{k}")));
        net.connect(osc[i].slice(0..2), c.slice(0..2), Connection::new());
        net.connect(osc[j].slice(0..2), c.slice(2..4), Connection::new());
        net.connect(
            c,
            osc[i].slice(3..4),
            Connection::new().function(1, |x| vec![0.3 * (x[0] * x[3] - x[2] * x[1])]),
        );
        net.connect(
            c,
            osc[j].slice(3..4),
            Connection::new().function(1, |x| vec![0.3 * (x[2] * x[1] - x[0] * x[3])]),
        );
    }
    let ps = if probes {
        osc.iter()
            .map(|&o| net.probe(Probe::decoded(o.slice(0..2)).synapse(Synapse::Lowpass(0.01))))
            .collect()
    } else {
        vec![]
    };
    (net, ps)
}

/// The oscillator ensembles' ids in a network made by [`cpg_standin`] (the first 16 ensembles).
pub fn oscillators() -> Vec<EnsembleId> {
    (0..16).map(EnsembleId).collect()
}
