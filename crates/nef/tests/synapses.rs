//! Alpha and general linear synapses on every path of the step (docs/semantics.md §4): decoded
//! connections updated in their ensemble's task, connections from nodes and Direct ensembles
//! (the loop's tail item), from neurons (the calling thread), into ensembles that form their own
//! inputs and into nodes; on one thread and on two. Each filtered signal must be its unfiltered
//! twin run through the built filter and read one step late, bit for bit. (The values against
//! Nengo itself are in `parity.rs`.)

mod common;
use common::opts;
use nef::builder::Filter;
use nef::*;

const DT: f64 = 0.001;

/// Runs `f` over the rows of `u` (width w each) and returns what the sinks read in each step:
/// the output of the update of the step before (zeros in the first step).
fn filtered(f: &Filter, w: usize, u: &[f64]) -> Vec<f64> {
    let n = f.state_len(w);
    let (mut cur, mut next) = (vec![0.0; n], vec![0.0; n]);
    let mut out = Vec::with_capacity(u.len());
    for row in u.chunks(w) {
        out.extend_from_slice(&cur[..w]);
        f.step(w, &cur, &mut next, |i| row[i]);
        std::mem::swap(&mut cur, &mut next);
    }
    out
}

struct Pair {
    name: &'static str,
    raw: ProbeId,
    filtered: ProbeId,
    conn: usize,
}

fn network(syn: &Synapse) -> (Network, Vec<Pair>) {
    let mut net = Network::new();
    let stim = net.add_node(Node::time(1, |t| {
        vec![(2.0 * std::f64::consts::PI * 3.0 * t).sin()]
    }));
    let a = net.add_ensemble(Ensemble::new(1200, 1).label("a"));
    let b = net.add_ensemble(Ensemble::new(1200, 1).label("b"));
    let d = net.add_ensemble(Ensemble::direct(1).label("d"));
    net.connect(stim, a, Connection::new());
    net.connect(stim, d, Connection::new().synapse(Synapse::None));
    let mut pairs = Vec::new();
    let mut pair = |net: &mut Network,
                    name: &'static str,
                    pre: Endpoint,
                    width: usize,
                    raw: Option<ProbeId>| {
        let raw = raw.unwrap_or_else(|| {
            let r = net.add_node(Node::passthrough(width));
            net.connect(pre.clone(), r, Connection::new().synapse(Synapse::None));
            net.probe(Probe::decoded(r))
        });
        let f = net.add_node(Node::passthrough(width));
        let conn = net
            .connect(pre, f, Connection::new().synapse(syn.clone()))
            .0;
        pairs.push(Pair {
            name,
            raw,
            filtered: net.probe(Probe::decoded(f)),
            conn,
        });
    };
    pair(&mut net, "decoded (ensemble task)", a.into(), 1, None);
    let stim_p = net.probe(Probe::decoded(stim));
    pair(&mut net, "node (tail item)", stim.into(), 1, Some(stim_p));
    pair(&mut net, "Direct (tail item)", d.into(), 1, None);
    pair(
        &mut net,
        "neurons (calling thread)",
        a.neurons().slice(0..3),
        3,
        None,
    );
    // into an ensemble that sums its own filtered inputs: b's input is the filtered decode of a
    let conn = net.connect(a, b, Connection::new().synapse(syn.clone())).0;
    let raw = pairs[0].raw;
    pairs.push(Pair {
        name: "into an ensemble",
        raw,
        filtered: net.probe(Probe::new(b, ProbeAttr::Input)),
        conn,
    });
    (net, pairs)
}

#[test]
fn every_step_path_runs_the_built_filter_one_step_late() {
    let synapses = [
        Synapse::Alpha(0.004),
        Synapse::LinearFilter {
            num: vec![0.002, 1.0, 0.5],
            den: vec![0.01, 0.2, 1.0],
            analog: true,
        },
        Synapse::LinearFilter {
            num: vec![0.02, 0.01],
            den: vec![1.0, -1.6, 0.64],
            analog: false,
        },
        Synapse::LinearFilter {
            num: vec![1.0],
            den: vec![0.01, 1.0],
            analog: true,
        },
        Synapse::Lowpass(0.003),
    ];
    for syn in &synapses {
        let (net, pairs) = network(syn);
        let mut runs = Vec::new();
        for threads in [1, 2] {
            let mut sim = Simulator::with_options(&net, DT, 3, opts(threads)).unwrap();
            sim.run_steps(200).unwrap();
            for p in &pairs {
                let filter = &sim.model().connections[p.conn].filter;
                let raw = &sim.data(p.raw).data;
                let w = sim.data(p.raw).width;
                let want = filtered(filter, w, raw);
                let got = &sim.data(p.filtered).data;
                assert!(
                    got.iter().any(|&x| x != 0.0),
                    "{syn:?}, {}: all zero",
                    p.name
                );
                assert_eq!(got, &want, "{syn:?}, {}, {threads} threads", p.name);
            }
            runs.push(
                pairs
                    .iter()
                    .map(|p| sim.data(p.filtered).data.clone())
                    .collect::<Vec<_>>(),
            );
        }
        assert_eq!(runs[0], runs[1], "{syn:?}: 1 vs 2 threads");
    }
}

#[test]
fn reset_clears_the_filter_states() {
    let syn = Synapse::LinearFilter {
        num: vec![0.002, 1.0, 0.5],
        den: vec![0.01, 0.2, 1.0],
        analog: true,
    };
    let (net, pairs) = network(&syn);
    let mut sim = Simulator::with_options(&net, DT, 3, opts(2)).unwrap();
    sim.run_steps(50).unwrap();
    let first: Vec<Vec<f64>> = pairs
        .iter()
        .map(|p| sim.data(p.filtered).data.clone())
        .collect();
    sim.reset();
    sim.run_steps(50).unwrap();
    for (p, f) in pairs.iter().zip(&first) {
        assert_eq!(&sim.data(p.filtered).data, f, "{}", p.name);
    }
}
