//! The SpiNNaker backend: a `nef` network run as nengo_spinnaker 0.4 runs it on SpiNNaker 1
//! (reference note C).
//!
//! - Every neural ensemble's encoders (gain and 1/radius folded), biases, decoders (÷ dt),
//!   voltages and filter coefficients are S16.15 ([`S1615`]).
//! - LIF step ([`lif_step`]): refractory neurons decrement their counter and skip; otherwise
//!   `v += (J − v)·k` with `k = (1 − e^{−dt/τ_rc})·(1 − 2^{−11})`, `v ≥ 0`, spike when `v > 1`,
//!   reset `v −= 1` (the overshoot is kept); refractory counter `⌊τ_ref/dt⌋` steps.
//! - Factored NEF: each ensemble decodes its spikes into one value per outgoing dimension per
//!   step, sent as one multicast packet each; the receiver filters it (`y ← a·y + b·x` in S16.15)
//!   and the ensemble reads the filtered sum next step (same one-step delay as Nengo; a
//!   `synapse=None` connection also takes one step, since packets arrive for the next step).
//! - Function-of-time nodes are precomputed value sources (every step); all other host objects
//!   (External/input nodes, Direct ensembles) exchange values with the board every
//!   `io_period_s` (10 ms, `transmission_period`), held in between.

use crate::chip::lif_params;
use crate::counters::RunCounters;
use crate::error::NeuroError;
use crate::fixed::S1615;
use crate::host::{self, HostPart, SendStyle};
use nef::builder::{Sink, Source};
use nef::{
    BuildOptions, EnsembleId, Model, Network, NeuronModel, NodeId, NodeOutput, ProbeAttr,
    ProbeData, ProbeId, SimCounters, SimError, Synapse, Target,
};
use std::ops::{Add, Mul, Sub};
use std::sync::Arc;
use std::time::Instant;

/// Options of the SpiNNaker backend.
#[derive(Clone)]
pub struct SpinnakerOptions {
    /// Host ↔ board transmission period of host nodes, s (nengo_spinnaker: 0.01).
    pub io_period_s: f64,
    /// Build options of the decoder solve.
    pub build: BuildOptions,
}

impl Default for SpinnakerOptions {
    fn default() -> Self {
        SpinnakerOptions {
            io_period_s: 0.01,
            build: BuildOptions::default(),
        }
    }
}

/// Fixed-point LIF parameters of one ensemble (note C).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LifFix {
    /// `k = (1 − e^{−dt/τ_rc})·(1 − 2^{−11})`.
    pub k: S1615,
    /// Refractory steps `⌊τ_ref/dt⌋` (uint8).
    pub t_ref: u8,
}

impl LifFix {
    /// Parameters for τ_rc, τ_ref (s) at time step `dt` (s).
    pub fn new(tau_rc: f64, tau_ref: f64, dt: f64) -> Self {
        let k = -(-dt / tau_rc).exp_m1() * (1.0 - 2f64.powi(-11));
        LifFix {
            k: S1615::from_f64(k),
            t_ref: (tau_ref / dt).floor().clamp(0.0, 255.0) as u8,
        }
    }
}

/// One nengo_spinnaker LIF step of one neuron with input current `j`; returns true on a spike.
#[inline(always)]
pub fn lif_step(p: &LifFix, j: S1615, v: &mut S1615, refr: &mut u8) -> bool {
    if *refr > 0 {
        *refr -= 1;
        return false;
    }
    let dv = j.sub(*v).mul(p.k);
    let mut vv = v.add(dv);
    if vv.0 < 0 {
        vv = S1615::ZERO;
    }
    if vv.0 <= S1615::ONE.0 {
        *v = vv;
        return false;
    }
    vv = vv.sub(S1615::ONE);
    let mut t = p.t_ref;
    if vv.0 > 2 * S1615::ONE.0 {
        // a very large overshoot: refractory one step shorter, and the last increment undone
        t = t.saturating_sub(1);
        vv = vv.sub(dv);
    }
    *v = vv;
    *refr = t;
    true
}

struct EnsFix {
    n: usize,
    d: usize,
    enc: Vec<S1615>,
    bias: Vec<S1615>,
    lif: LifFix,
    v: Vec<S1615>,
    refr: Vec<u8>,
    input: Vec<S1615>,
    spiked: Vec<u32>,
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
struct Receiver {
    post: usize,
    dims: std::ops::Range<usize>,
    a: S1615,
    b: S1615,
    y: Vec<S1615>,
    x: Vec<S1615>,
}

enum Origin {
    Decoded { ens: usize, dec: Vec<S1615> },
    Host { send: usize, latched: bool },
}

struct Stream {
    origin: Origin,
    rx: Option<Receiver>,
    recv: Option<usize>,
}

enum SpProbe {
    Decoded { ens: usize, dec: Vec<S1615> },
    Spikes { ens: usize, height: f64 },
    Voltage { ens: usize },
}

/// The SpiNNaker backend: host part + S16.15 board model.
pub struct SpinnakerSim {
    dt: f64,
    ens: Vec<Option<EnsFix>>,
    streams: Vec<Stream>,
    host: HostPart,
    probes: Vec<Option<SpProbe>>,
    probe_filter: Vec<Option<f64>>,
    probe_period: Vec<f64>,
    probe_keep: Vec<bool>,
    probe_state: Vec<Vec<f64>>,
    data: Vec<ProbeData>,
    out_values: Vec<Vec<f64>>,
    io_steps: u64,
    n_steps: u64,
    counters: RunCounters,
    empty: Vec<u32>,
    n_neurons: usize,
    /// Wall-clock seconds of the build.
    pub build_s: f64,
    /// Wall-clock seconds spent in the board model.
    pub chip_s: f64,
    /// Wall-clock seconds spent on the host side and host I/O.
    pub host_s: f64,
}

fn filter_fix(s: Synapse, dt: f64) -> (S1615, S1615) {
    match s {
        Synapse::None => (S1615::ZERO, S1615::ONE),
        Synapse::Lowpass(0.0) => (S1615::ZERO, S1615::ONE),
        Synapse::Lowpass(t) => {
            let a = (-dt / t).exp();
            (S1615::from_f64(a), S1615::from_f64(1.0 - a))
        }
    }
}

impl SpinnakerSim {
    /// Builds `net` with time step `dt` (s) and `seed` as nengo_spinnaker would.
    pub fn new(
        net: &Network,
        dt: f64,
        seed: u64,
        opts: &SpinnakerOptions,
    ) -> Result<Self, NeuroError> {
        let t0 = Instant::now();
        if !(opts.io_period_s.is_finite() && opts.io_period_s >= dt) {
            return Err(NeuroError::InvalidOption {
                field: "io_period_s",
                value: opts.io_period_s.to_string(),
                allowed: format!("finite, >= dt = {dt} s"),
            });
        }
        let mut params = Vec::new();
        for (i, e) in net.ensembles.iter().enumerate() {
            match &e.neuron_type {
                NeuronModel::Direct => params.push(None),
                NeuronModel::Neural(t) => match lif_params(t.as_ref()) {
                    Some(l) if l.min_voltage == 0.0 => {
                        params.push(Some((l.tau_rc, l.tau_ref, l.amplitude)))
                    }
                    _ => {
                        return Err(NeuroError::Unsupported {
                            object: net.ensemble_name(EnsembleId(i)),
                            what: format!("neuron type {}", t.name()),
                            backend: "spinnaker",
                            hint: "LIF with min_voltage 0, or Direct (host)".into(),
                        })
                    }
                },
            }
        }
        let model: Model = nef::build(net, dt, seed, &opts.build)?;
        let host = host::split(net, dt, seed, SendStyle::Unfiltered, "spinnaker")?;
        let ens: Vec<Option<EnsFix>> = model
            .ensembles
            .iter()
            .zip(&params)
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
            .collect();
        let mut streams = Vec::new();
        for (ci, (pre, post, c)) in net.connections.iter().enumerate() {
            let pre_chip = host::endpoint_on_chip(net, &pre.target);
            let post_chip = host::endpoint_on_chip(net, &post.target);
            let name = net.connection_name(ci);
            if !pre_chip && !post_chip {
                continue;
            }
            if matches!(pre.target, Target::Neurons(_)) || matches!(post.target, Target::Neurons(_))
            {
                return Err(NeuroError::Unsupported {
                    object: name,
                    what: ".neurons connections".into(),
                    backend: "spinnaker",
                    hint: "nengo_spinnaker supports decoded connections (and global inhibition)"
                        .into(),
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
                let (a, b) = filter_fix(c.synapse, dt);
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
        let mut probes = Vec::new();
        for (pi, p) in net.probes.iter().enumerate() {
            if host.probes[pi].is_some() {
                probes.push(None);
                continue;
            }
            let bp = &model.probes[pi];
            let e = match p.target.target {
                Target::Ensemble(e) | Target::Neurons(e) => e.0,
                Target::Node(_) => unreachable!(),
            };
            let amp = params[e].map_or(1.0, |x| x.2);
            probes.push(Some(match (p.attr, &bp.source) {
                (ProbeAttr::Decoded, nef::builder::ProbeSource::Decoded { weights, .. }) => {
                    SpProbe::Decoded {
                        ens: e,
                        dec: weights
                            .iter()
                            .map(|w| S1615::from_f64(w * amp / dt))
                            .collect(),
                    }
                }
                (ProbeAttr::Spikes, _) => SpProbe::Spikes {
                    ens: e,
                    height: amp / dt,
                },
                (ProbeAttr::Voltage, _) => SpProbe::Voltage { ens: e },
                (a, _) => {
                    return Err(NeuroError::Unsupported {
                        object: bp.name.clone(),
                        what: format!("probe attribute {a:?}"),
                        backend: "spinnaker",
                        hint: "decoded, spikes or voltage probes".into(),
                    })
                }
            }));
        }
        let io_steps = (opts.io_period_s / dt).round().max(1.0) as u64;
        let n_neurons = ens.iter().flatten().map(|e| e.n).sum();
        let mut s = SpinnakerSim {
            dt,
            ens,
            streams,
            probe_filter: net
                .probes
                .iter()
                .map(|p| host::probe_filter_coef(p.synapse, dt))
                .collect(),
            probe_period: model.probes.iter().map(|p| p.period_steps).collect(),
            probe_keep: net.probes.iter().map(|p| p.keep_history).collect(),
            probe_state: vec![],
            data: vec![],
            out_values: host.recvs.iter().map(|r| vec![0.0; r.size]).collect(),
            probes,
            host,
            io_steps,
            n_steps: 0,
            counters: RunCounters::default(),
            empty: vec![],
            n_neurons,
            build_s: 0.0,
            chip_s: 0.0,
            host_s: 0.0,
        };
        s.reset_state();
        s.build_s = t0.elapsed().as_secs_f64();
        Ok(s)
    }

    /// Event counters of the run (for the energy model).
    pub fn run_counters(&self) -> &RunCounters {
        &self.counters
    }

    /// Runtime breakdown so far: measured wall-clock times on this machine; the modelled
    /// on-chip time is the simulated time (nengo_spinnaker runs the board in real time,
    /// `machine_timestep = dt`).
    pub fn runtime(&self) -> crate::counters::RuntimeBreakdown {
        let sim = self.n_steps as f64 * self.dt;
        crate::counters::RuntimeBreakdown {
            backend: "spinnaker".into(),
            simulated_s: sim,
            setup_s: self.build_s,
            execution_s: self.chip_s,
            host_io_s: self.host_s,
            modelled_chip_s: Some(sim),
        }
    }

    /// Modelled energy of the run so far (event counts × Stromatias et al. 2013 energies).
    pub fn energy(&self) -> crate::energy::EnergyEstimate {
        crate::energy::spinnaker_energy(&self.counters)
    }

    /// Number of host ↔ board transmission periods in steps.
    pub fn io_period_steps(&self) -> u64 {
        self.io_steps
    }

    fn reset_state(&mut self) {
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
        for v in &mut self.out_values {
            v.fill(0.0);
        }
        self.probe_state = self
            .probes
            .iter()
            .map(|p| match p {
                Some(SpProbe::Decoded { ens, dec }) => {
                    vec![0.0; dec.len() / self.ens[*ens].as_ref().map_or(1, |e| e.n.max(1))]
                }
                Some(SpProbe::Spikes { ens, .. }) | Some(SpProbe::Voltage { ens }) => {
                    vec![0.0; self.ens[*ens].as_ref().map_or(0, |e| e.n)]
                }
                None => vec![],
            })
            .collect();
        self.data = self
            .probe_state
            .iter()
            .map(|s| ProbeData {
                width: s.len(),
                ..Default::default()
            })
            .collect();
        self.n_steps = 0;
        self.counters = RunCounters::default();
    }

    fn decode(ens: &EnsFix, dec: &[S1615], out: &mut [S1615]) {
        let w = out.len();
        out.fill(S1615::ZERO);
        for &i in &ens.spiked {
            let row = &dec[i as usize * w..(i as usize + 1) * w];
            for (o, r) in out.iter_mut().zip(row) {
                *o = o.add(*r);
            }
        }
    }

    fn step(&mut self) -> Result<(), SimError> {
        self.n_steps += 1;
        let n = self.n_steps;
        // (`is_multiple_of` needs Rust 1.87; the workspace supports 1.85)
        #[allow(clippy::manual_is_multiple_of)]
        let io_step = (n - 1) % self.io_steps == 0;
        let th = Instant::now();
        // host: chip values arrive every io period
        if io_step {
            for (r, v) in self.host.recvs.iter().zip(&self.out_values) {
                self.host.sim.set_input(r.node, v)?;
                self.counters.chip_to_host_values += v.len() as u64;
            }
        }
        self.host.sim.step()?;
        self.host_s += th.elapsed().as_secs_f64();
        let tc = Instant::now();
        // 1. each ensemble's input = sum of its receivers' filter outputs (state of step n−1)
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
        // 2. neuron updates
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
        // 3. decode, send packets, filter at the receivers (used next step)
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
                    Self::decode(e, dec, &mut val);
                    packets += w as u64;
                    syn += e.spiked.len() as u64 * w as u64;
                }
                Origin::Host { send, latched } => {
                    let x = self.host.sim.node_output(self.host.sends[*send].node);
                    if *latched && !io_step {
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
                if io_step {
                    for (o, v) in self.out_values[k].iter_mut().zip(&val) {
                        *o = v.to_f64();
                    }
                }
            }
        }
        self.counters.steps += 1;
        self.counters.compartment_updates += updates;
        self.counters.spikes += spikes;
        self.counters.packets += packets;
        self.counters.synaptic_events += syn;
        self.counters.host_to_chip_values += latched_sends;
        self.chip_s += tc.elapsed().as_secs_f64();
        // 4. probes (recorded on the board, filtered like Nengo's probe synapse)
        let t = n as f64 * self.dt;
        for pi in 0..self.probes.len() {
            let Some(p) = &self.probes[pi] else { continue };
            let w = self.probe_state[pi].len();
            let raw: Vec<f64> = match p {
                SpProbe::Decoded { ens, dec } => {
                    let mut o = vec![S1615::ZERO; w];
                    Self::decode(self.ens[*ens].as_ref().expect("ens"), dec, &mut o);
                    o.iter().map(|x| x.to_f64()).collect()
                }
                SpProbe::Spikes { ens, height } => {
                    let mut o = vec![0.0; w];
                    for &i in &self.ens[*ens].as_ref().expect("ens").spiked {
                        o[i as usize] = *height;
                    }
                    o
                }
                SpProbe::Voltage { ens } => self.ens[*ens]
                    .as_ref()
                    .expect("ens")
                    .v
                    .iter()
                    .map(|v| v.to_f64())
                    .collect(),
            };
            let x = &mut self.probe_state[pi];
            match self.probe_filter[pi] {
                Some(a) => {
                    for (y, u) in x.iter_mut().zip(&raw) {
                        *y = a * *y + (1.0 - a) * u;
                    }
                }
                None => x.copy_from_slice(&raw),
            }
            if (n as f64) % self.probe_period[pi] < 1.0 {
                let d = &mut self.data[pi];
                if !self.probe_keep[pi] {
                    d.data.clear();
                    d.times.clear();
                }
                d.data.extend_from_slice(x);
                d.times.push(t);
            }
        }
        Ok(())
    }
}

impl nef::Backend for SpinnakerSim {
    fn report(&self) -> Option<nef::BackendReport> {
        Some(crate::chip::backend_report(&self.runtime(), &self.energy()))
    }
    fn name(&self) -> &str {
        "spinnaker"
    }
    fn dt(&self) -> f64 {
        self.dt
    }
    fn time(&self) -> f64 {
        self.n_steps as f64 * self.dt
    }
    fn run_steps(&mut self, steps: u64) -> Result<(), SimError> {
        (0..steps).try_for_each(|_| self.step())
    }
    fn set_input(&mut self, node: NodeId, value: &[f64]) -> Result<(), SimError> {
        self.host.set_input(node, value)
    }
    fn data(&self, probe: ProbeId) -> &ProbeData {
        self.host.probe_data(&self.data, probe)
    }
    fn take_data(&mut self, probe: ProbeId) -> ProbeData {
        self.host.take_probe_data(&mut self.data, probe)
    }
    fn spiked(&self, ens: EnsembleId) -> &[u32] {
        self.ens
            .get(ens.0)
            .and_then(|e| e.as_ref())
            .map_or(&self.empty, |e| &e.spiked)
    }
    fn counters(&self) -> SimCounters {
        self.counters.as_sim_counters()
    }
    fn n_neurons(&self) -> usize {
        self.n_neurons
    }
    fn reset(&mut self) {
        self.host.sim.reset();
        self.reset_state();
    }
}

/// A `nef::BackendFactory` building [`SpinnakerSim`]s with these options.
pub fn spinnaker_backend(opts: SpinnakerOptions) -> nef::BackendFactory {
    Arc::new(move |net: &Network, dt: f64, seed: u64| {
        SpinnakerSim::new(net, dt, seed, &opts)
            .map(|s| Box::new(s) as Box<dyn nef::Backend>)
            .map_err(|e| e.into_build_error("spinnaker"))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lif_step_follows_note_c() {
        let p = LifFix::new(0.02, 0.002, 0.001);
        // k = (1 − e^{−0.05})(1 − 2^{−11}) ≈ 0.0487479 → S16.15 raw round(k·32768)
        let k = -(-0.05f64).exp_m1() * (1.0 - 1.0 / 2048.0);
        assert_eq!(p.k.0, (k * 32768.0).round() as i32);
        assert_eq!(p.t_ref, 2);
        // sub-threshold: v1 = v0 + (J − v0)·k in fixed point
        let (mut v, mut r) = (S1615::ZERO, 0u8);
        let j = S1615::from_f64(0.5);
        assert!(!lif_step(&p, j, &mut v, &mut r));
        assert_eq!(v.0, ((j.0 as i64 * p.k.0 as i64) >> 15) as i32);
        // negative input clips at 0
        let mut v2 = S1615::ZERO;
        lif_step(&p, S1615::from_f64(-3.0), &mut v2, &mut r);
        assert_eq!(v2, S1615::ZERO);
        // spike: overshoot kept (v − 1), refractory for 2 steps, then integration resumes
        let mut v3 = S1615::from_f64(0.99);
        let j3 = S1615::from_f64(10.0);
        let expect = v3.add(j3.sub(v3).mul(p.k)).sub(S1615::ONE);
        assert!(lif_step(&p, j3, &mut v3, &mut r));
        assert_eq!(v3, expect);
        assert_eq!(r, 2);
        let held = v3;
        assert!(!lif_step(&p, j3, &mut v3, &mut r));
        assert!(!lif_step(&p, j3, &mut v3, &mut r));
        assert_eq!(v3, held);
        assert_eq!(r, 0);
        lif_step(&p, j3, &mut v3, &mut r);
        assert!(v3 > held);
    }

    #[test]
    fn constant_current_rate_is_close_to_lif() {
        // J = 2 (LIF rate 63.04 Hz); nengo_spinnaker's fudge keeps it within ~5 Hz
        let p = LifFix::new(0.02, 0.002, 0.001);
        let (mut v, mut r) = (S1615::ZERO, 0u8);
        let j = S1615::from_f64(2.0);
        let spikes = (0..10_000)
            .filter(|_| lif_step(&p, j, &mut v, &mut r))
            .count();
        let rate = spikes as f64 / 10.0;
        assert!((rate - 63.04).abs() < 5.0, "rate {rate}");
    }
}
