//! The S16.15 board model of nengo_spinnaker 0.4 (`docs/semantics.md` §12): per step, each
//! ensemble's input is the sum of its receivers' filtered values, its neurons take one fixed-point
//! LIF step, and every stream (decoded spikes, or a host value) is sent as packets and filtered at
//! its receiver for the next step.

use super::neuron::{lif_step, LifFix};
use crate::counters::RunCounters;
use crate::fixed::S1615;
use crate::host::HostPart;
use std::ops::{Add, Mul};

/// One neural ensemble on the board: fixed-point parameters and state.
pub(super) struct EnsFix {
    /// Neurons.
    pub(super) n: usize,
    /// Dimensions.
    pub(super) d: usize,
    /// Encoders with gain and 1/radius folded, row-major `n × d`.
    pub(super) enc: Vec<S1615>,
    /// Bias currents.
    pub(super) bias: Vec<S1615>,
    /// LIF parameters.
    pub(super) lif: LifFix,
    /// Voltages.
    pub(super) v: Vec<S1615>,
    /// Refractory counters (steps).
    pub(super) refr: Vec<u8>,
    /// Input vector of this step (sum of the receivers' filter outputs).
    pub(super) input: Vec<S1615>,
    /// Neurons that spiked in the last step.
    pub(super) spiked: Vec<u32>,
}

/// `J_i = bias_i + Σ_k enc[i,k]·x[k]` (each product S32.30 → S16.15, summed in 64 bits and
/// saturated), then the LIF step; D known at compile time.
fn step_ensemble<const D: usize>(e: &mut EnsFix) {
    e.spiked.clear();
    let x: [i64; D] = std::array::from_fn(|k| e.input[k].0 as i64);
    for (i, ((row, b), (v, r))) in e
        .enc
        .chunks_exact(D)
        .zip(&e.bias)
        .zip(e.v.iter_mut().zip(e.refr.iter_mut()))
        .enumerate()
    {
        let mut acc = b.0 as i64;
        for k in 0..D {
            acc += (row[k].0 as i64 * x[k]) >> 15;
        }
        let j = S1615(acc.clamp(i32::MIN as i64, i32::MAX as i64) as i32);
        if lif_step(&e.lif, j, v, r) {
            e.spiked.push(i as u32);
        }
    }
}

fn step_ensemble_dyn(e: &mut EnsFix) {
    e.spiked.clear();
    let d = e.d;
    for i in 0..e.n {
        let mut acc = e.bias[i].0 as i64;
        for k in 0..d {
            acc += (e.enc[i * d + k].0 as i64 * e.input[k].0 as i64) >> 15;
        }
        let j = S1615(acc.clamp(i32::MIN as i64, i32::MAX as i64) as i32);
        if lif_step(&e.lif, j, &mut e.v[i], &mut e.refr[i]) {
            e.spiked.push(i as u32);
        }
    }
}

/// A decoded (or host-sent) value stream into a chip ensemble's input, filtered at the receiver.
pub(super) struct Receiver {
    /// Post ensemble.
    pub(super) post: usize,
    /// Dimensions of the post's input it adds to.
    pub(super) dims: std::ops::Range<usize>,
    /// Filter `y ← a·y + b·x`.
    pub(super) a: S1615,
    /// See `a`.
    pub(super) b: S1615,
    /// Filter output.
    pub(super) y: Vec<S1615>,
    /// Last value received (held between host transmissions).
    pub(super) x: Vec<S1615>,
}

/// Where a stream's values come from.
pub(super) enum Origin {
    /// Spikes of ensemble `ens` decoded with `dec` (`n × width`, amplitude/dt folded).
    Decoded { ens: usize, dec: Vec<S1615> },
    /// Host send link `send`; `latched`: sent only every I/O period and held in between.
    Host { send: usize, latched: bool },
}

/// One connection touching the board: its origin and where it goes.
pub(super) struct Stream {
    /// Value source.
    pub(super) origin: Origin,
    /// Receiver on the board (chip post).
    pub(super) rx: Option<Receiver>,
    /// Host receive link (host post).
    pub(super) recv: Option<usize>,
}

/// A probe recorded on the board.
pub(super) enum SpProbe {
    /// Decoded value of ensemble `ens` with decoders `dec`.
    Decoded { ens: usize, dec: Vec<S1615> },
    /// Spikes of `ens`, each of height `height` (amplitude/dt, 1/s).
    Spikes { ens: usize, height: f64 },
    /// Voltages of `ens`.
    Voltage { ens: usize },
}

/// The SpiNNaker chip model of a [`super::SpinnakerSim`]: the board's ensembles, streams
/// and probes in S16.15.
pub struct SpinnakerBoard {
    /// Per ensemble of the network (`None` for host ensembles).
    pub(super) ens: Vec<Option<EnsFix>>,
    /// Streams, in connection order.
    pub(super) streams: Vec<Stream>,
    /// Per probe of the network (`None` for host probes).
    pub(super) probes: Vec<Option<SpProbe>>,
    /// Host ↔ board transmission period in steps.
    pub(super) io_steps: u64,
    /// Neurons on the board.
    pub(super) n_neurons: usize,
    /// The `nef` model the board was built from.
    pub(super) model: std::sync::Arc<nef::Model>,
}

/// Decodes `ens`'s spikes of the last step with `dec` into `out` (width = `out.len()`).
pub(super) fn decode(ens: &EnsFix, dec: &[S1615], out: &mut [S1615]) {
    let w = out.len();
    out.fill(S1615::ZERO);
    for &i in &ens.spiked {
        let row = &dec[i as usize * w..(i as usize + 1) * w];
        for (o, r) in out.iter_mut().zip(row) {
            *o = o.add(*r);
        }
    }
}

impl SpinnakerBoard {
    /// One board step (`io`: a host transmission step): inputs, neurons, streams.
    pub(super) fn step(
        &mut self,
        io: bool,
        host: &HostPart,
        out: &mut [Vec<f64>],
        counters: &mut RunCounters,
    ) {
        self.gather_inputs();
        let (spikes, updates) = self.update_neurons();
        self.send_streams(io, host, out, counters);
        counters.compartment_updates += updates;
        counters.spikes += spikes;
    }

    /// Phase 1: each ensemble's input = sum of its receivers' filter outputs (state of step
    /// n−1).
    fn gather_inputs(&mut self) {
        for e in self.ens.iter_mut().flatten() {
            e.input.fill(S1615::ZERO);
        }
        for s in &self.streams {
            if let Some(r) = &s.rx {
                if let Some(e) = self.ens[r.post].as_mut() {
                    for (x, y) in e.input[r.dims.clone()].iter_mut().zip(&r.y) {
                        *x = x.add(*y);
                    }
                }
            }
        }
    }

    /// Phase 2: neuron updates; returns (spikes, neuron updates).
    fn update_neurons(&mut self) -> (u64, u64) {
        let mut spikes = 0u64;
        let mut updates = 0u64;
        for e in self.ens.iter_mut().flatten() {
            match e.d {
                1 => step_ensemble::<1>(e),
                2 => step_ensemble::<2>(e),
                3 => step_ensemble::<3>(e),
                4 => step_ensemble::<4>(e),
                _ => step_ensemble_dyn(e),
            }
            spikes += e.spiked.len() as u64;
            updates += e.n as u64;
        }
        (spikes, updates)
    }

    /// Phase 3: decode, send packets, filter at the receivers (used next step); on `io`
    /// steps the chip → host values `out` are written and latched host values are sent.
    fn send_streams(
        &mut self,
        io: bool,
        host: &HostPart,
        out: &mut [Vec<f64>],
        counters: &mut RunCounters,
    ) {
        let mut packets = 0u64;
        let mut syn = 0u64;
        let mut latched_sends = 0u64;
        for s in &mut self.streams {
            let mut val: Vec<S1615>;
            match &s.origin {
                Origin::Decoded { ens, dec } => {
                    let e = self.ens[*ens].as_ref().expect("chip ensemble");
                    let w = dec.len() / e.n.max(1);
                    val = vec![S1615::ZERO; w];
                    decode(e, dec, &mut val);
                    packets += w as u64;
                    syn += e.spiked.len() as u64 * w as u64;
                }
                Origin::Host { send, latched } => {
                    let x = host.sim.node_output(host.sends[*send].node);
                    if *latched && !io {
                        // held value of the last transmission
                        val = s.rx.as_ref().map_or(vec![], |r| r.x.clone());
                    } else {
                        val = x.iter().map(|v| S1615::from_f64(*v)).collect();
                        if *latched {
                            latched_sends += val.len() as u64;
                        }
                    }
                    packets += val.len() as u64;
                }
            }
            if let Some(r) = &mut s.rx {
                for ((y, x), v) in r.y.iter_mut().zip(r.x.iter_mut()).zip(&val) {
                    *y = y.mul(r.a).add(v.mul(r.b));
                    *x = *v;
                }
            }
            if let Some(k) = s.recv {
                if io {
                    for (o, v) in out[k].iter_mut().zip(&val) {
                        *o = v.to_f64();
                    }
                }
            }
        }
        counters.packets += packets;
        counters.synaptic_events += syn;
        counters.host_to_chip_values += latched_sends;
    }

    /// Back to the initial state (v = 0: nengo_spinnaker has no initial-state support).
    pub(super) fn reset(&mut self) {
        for e in self.ens.iter_mut().flatten() {
            e.v.fill(S1615::ZERO);
            e.refr.fill(0);
            e.input.fill(S1615::ZERO);
            e.spiked.clear();
        }
        for s in &mut self.streams {
            if let Some(r) = &mut s.rx {
                r.y.fill(S1615::ZERO);
                r.x.fill(S1615::ZERO);
            }
        }
    }

    /// Width of probe `pi`'s record.
    pub(super) fn probe_width(&self, pi: usize) -> usize {
        match &self.probes[pi] {
            Some(SpProbe::Decoded { ens, dec }) => {
                dec.len() / self.ens[*ens].as_ref().map_or(1, |e| e.n.max(1))
            }
            Some(SpProbe::Spikes { ens, .. }) | Some(SpProbe::Voltage { ens }) => {
                self.ens[*ens].as_ref().map_or(0, |e| e.n)
            }
            None => 0,
        }
    }

    /// Probe `pi`'s value after this step (recorded on the board), into `out`.
    pub(super) fn probe_value(&self, pi: usize, out: &mut [f64]) {
        let Some(p) = &self.probes[pi] else {
            return;
        };
        match p {
            SpProbe::Decoded { ens, dec } => {
                let mut o = vec![S1615::ZERO; out.len()];
                decode(self.ens[*ens].as_ref().expect("ens"), dec, &mut o);
                for (y, x) in out.iter_mut().zip(&o) {
                    *y = x.to_f64();
                }
            }
            SpProbe::Spikes { ens, height } => {
                out.fill(0.0);
                for &i in &self.ens[*ens].as_ref().expect("ens").spiked {
                    out[i as usize] = *height;
                }
            }
            SpProbe::Voltage { ens } => {
                let e = self.ens[*ens].as_ref().expect("ens");
                for (y, v) in out.iter_mut().zip(&e.v) {
                    *y = v.to_f64();
                }
            }
        }
    }
}
