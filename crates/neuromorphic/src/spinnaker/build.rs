//! The board built from a network as nengo_spinnaker builds it (`docs/semantics.md` §12): every
//! neural ensemble in S16.15 (encoders with gain and 1/radius folded, biases, LIF constants), one
//! stream per connection touching the board (decoders ÷ dt, or a host value) with its receiver's
//! filter, and the board's probes.

use super::emulator::{EnsFix, Origin, Receiver, SpProbe, SpinnakerBoard, Stream};
use super::neuron::LifFix;
use crate::chip::{chip_probes, chip_synapse_tau, LifParams, ProbeRead};
use crate::error::NeuroError;
use crate::fixed::S1615;
use crate::host::{self, HostPart};
use nef::builder::{Sink, Source};
use nef::{Model, Network, NodeOutput, ProbeAttr, Target};
use std::sync::Arc;

/// The board of `net` built into `model`, with the host part `host`, per-ensemble LIF
/// parameters and the host I/O period in steps.
pub(super) fn build_board(
    net: &Network,
    model: &Arc<Model>,
    host: &HostPart,
    params: &[Option<LifParams>],
    io_steps: u64,
) -> Result<SpinnakerBoard, NeuroError> {
    let ens = board_ensembles(model, params);
    let streams = streams(net, model, host, params)?;
    let probes = board_probes(net, model, host, params)?;
    let n_neurons = ens.iter().flatten().map(|e| e.n).sum();
    Ok(SpinnakerBoard {
        ens,
        streams,
        probes,
        io_steps,
        n_neurons,
        model: Arc::clone(model),
    })
}

/// The S16.15 ensembles (`None` for Direct ensembles, which run on the host).
fn board_ensembles(model: &Model, params: &[Option<LifParams>]) -> Vec<Option<EnsFix>> {
    let dt = model.dt;
    model
        .ensembles
        .iter()
        .zip(params)
        .map(|(e, p)| {
            p.map(|(rc, rf, _)| EnsFix {
                n: e.n_neurons,
                d: e.dimensions,
                enc: e
                    .scaled_encoders
                    .iter()
                    .map(|x| S1615::from_f64(*x))
                    .collect(),
                bias: e.bias.iter().map(|x| S1615::from_f64(*x)).collect(),
                lif: LifFix::new(rc, rf, dt),
                // nengo_spinnaker starts neurons at v = 0 (no initial-state support)
                v: vec![S1615::ZERO; e.n_neurons],
                refr: vec![0; e.n_neurons],
                input: vec![S1615::ZERO; e.dimensions],
                spiked: Vec::new(),
            })
        })
        .collect()
}

/// The receiver filter `y ← a·y + b·x` in S16.15 of a synapse of time constant `tau` (s; 0 for
/// none).
fn filter_fix(tau: f64, dt: f64) -> (S1615, S1615) {
    if tau == 0.0 {
        (S1615::ZERO, S1615::ONE)
    } else {
        let a = (-dt / tau).exp();
        (S1615::from_f64(a), S1615::from_f64(1.0 - a))
    }
}

/// One stream per connection with an end on the board, in connection order.
fn streams(
    net: &Network,
    model: &Model,
    host: &HostPart,
    params: &[Option<LifParams>],
) -> Result<Vec<Stream>, NeuroError> {
    let dt = model.dt;
    let mut streams = Vec::new();
    for (ci, (pre, post, c)) in net.connections.iter().enumerate() {
        let pre_chip = host::endpoint_on_chip(net, &pre.target);
        let post_chip = host::endpoint_on_chip(net, &post.target);
        let name = net.connection_name(ci);
        if !pre_chip && !post_chip {
            continue;
        }
        if matches!(pre.target, Target::Neurons(_)) || matches!(post.target, Target::Neurons(_)) {
            return Err(NeuroError::Unsupported {
                object: name,
                what: ".neurons connections".into(),
                backend: "spinnaker",
                hint: "nengo_spinnaker supports decoded connections (and global inhibition)".into(),
            });
        }
        let bc = &model.connections[ci];
        let origin = if pre_chip {
            let Source::Decoded { ens, weights } = &bc.source else {
                unreachable!("chip pre is a neural ensemble")
            };
            let amp = params[*ens].map_or(1.0, |p| p.2);
            Origin::Decoded {
                ens: *ens,
                dec: weights
                    .iter()
                    .map(|w| S1615::from_f64(w * amp / dt))
                    .collect(),
            }
        } else {
            let send = host.sends.iter().position(|s| s.conn == ci).expect("send");
            let latched = !matches!(
                pre.target,
                Target::Node(n) if matches!(
                    net.nodes[n.0].output,
                    NodeOutput::Time { .. } | NodeOutput::Constant(_)
                )
            );
            Origin::Host { send, latched }
        };
        let rx = if post_chip {
            let Sink::EnsembleIn(pe, r) = &bc.sink else {
                unreachable!("chip post is an ensemble")
            };
            let tau = chip_synapse_tau(&c.synapse, || name.clone(), "spinnaker")?;
            let (a, b) = filter_fix(tau, dt);
            Some(Receiver {
                post: *pe,
                dims: r.clone(),
                a,
                b,
                y: vec![S1615::ZERO; bc.size_out],
                x: vec![S1615::ZERO; bc.size_out],
            })
        } else {
            None
        };
        let recv = if post_chip {
            None
        } else {
            Some(host.recvs.iter().position(|r| r.conn == ci).expect("recv"))
        };
        streams.push(Stream { origin, rx, recv });
    }
    Ok(streams)
}

/// The probes recorded on the board (decoders ÷ dt × amplitude in S16.15).
fn board_probes(
    net: &Network,
    model: &Model,
    host: &HostPart,
    params: &[Option<LifParams>],
) -> Result<Vec<Option<SpProbe>>, NeuroError> {
    let dt = model.dt;
    let reads = chip_probes(
        net,
        model,
        host,
        params,
        &[ProbeAttr::Decoded, ProbeAttr::Spikes, ProbeAttr::Voltage],
        "spinnaker",
        "decoded, spikes or voltage probes",
    )?;
    Ok(reads
        .into_iter()
        .map(|r| {
            r.map(|r| match r {
                ProbeRead::Decoded {
                    ens,
                    weights,
                    amplitude,
                    ..
                } => SpProbe::Decoded {
                    ens,
                    dec: weights
                        .iter()
                        .map(|w| S1615::from_f64(w * amplitude / dt))
                        .collect(),
                },
                ProbeRead::Spikes { ens, height } => SpProbe::Spikes { ens, height },
                ProbeRead::Voltage { ens } => SpProbe::Voltage { ens },
                ProbeRead::Current { .. } => unreachable!("not a supported attribute"),
            })
        })
        .collect())
}
