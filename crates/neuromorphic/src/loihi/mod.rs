//! The Loihi backend: builds a `nef` network the way nengo-loihi 1.1 does and runs it on an
//! integer emulator with the semantics of nengo-loihi's `target="sim"` (reference note B).
//!
//! Build (note B.1–B.2):
//! - the network is adapted: every `LIF` ensemble becomes [`LoihiLif`] (so `nef::build` solves
//!   decoders on Loihi's aliased rates), intercept distributions are clipped at 0.95 and initial
//!   voltages are zero;
//! - one *block* of compartments per neural ensemble (LIF, `decode_tau` = 5 ms input filter unless
//!   a `.neurons` connection asks for a longer one);
//! - every decoded ensemble → ensemble connection gets a block of 2·d·10 on/off ReLU decode
//!   neurons (`Preset10DecodeNeurons`) filtered with the connection's τ, feeding the post through
//!   the shared `decode_neuron_encoders` synapse (so two filters in series);
//! - host → chip connections are encoded on the host by on/off input neurons (rates 500(1 ± x)
//!   Hz, binary spikes) and enter the post through `node_encoders`, one step later;
//! - chip → host connections and decoded probes read a non-spiking 2·d block's voltage;
//! - each block is discretised ([`discretize`]) exactly as nengo-loihi does.
//!
//! Step (`EmulatorInterface.step`): host step (nodes, input neurons); clear q; add the weights of
//! host spikes of the previous step and of every block spike of the previous step; integer
//! compartment update (decays, bias, threshold, refractory); probes.

pub mod discretize;
pub mod neuron;

use crate::counters::RunCounters;
use crate::error::NeuroError;
use crate::host::{self, HostPart, SendStyle};
use discretize::*;
use nef::builder::Source;
use nef::{
    BuildOptions, Dist, EnsembleId, Model, Network, NeuronModel, NodeId, ProbeAttr, ProbeData,
    ProbeId, SimCounters, SimError, Synapse, Target,
};
pub use neuron::LoihiLif;
use std::sync::Arc;
use std::time::Instant;

/// Options of the Loihi backend (nengo-loihi `Model` defaults).
#[derive(Clone)]
pub struct LoihiOptions {
    /// Filter time constant of decode-neuron and input-neuron synapses into a post block, s.
    pub decode_tau: f64,
    /// Largest intercept an ensemble may have (`Model.intercept_limit`).
    pub intercept_limit: f64,
    /// Threshold of the non-spiking probe/output blocks (`Model.vth_nonspiking`).
    pub vth_nonspiking: f64,
    /// Build options of the decoder solve (cache policy).
    pub build: BuildOptions,
    /// Largest compartments per core for ensemble blocks (nengo-loihi `BlockShape`), or `None`
    /// for the default splitting.
    pub block_shape: Option<usize>,
}

impl Default for LoihiOptions {
    fn default() -> Self {
        LoihiOptions {
            decode_tau: 0.005,
            intercept_limit: 0.95,
            vth_nonspiking: 10.0,
            build: BuildOptions::default(),
            block_shape: None,
        }
    }
}

/// Preset10DecodeNeurons (note B.2): 10 on/off pairs, intercepts linspace(−1.171, 0.484),
/// max rates linspace(171.186, 74.620) Hz, LoihiSpikingRectifiedLinear. Returns (gains, biases,
/// scale) for time step `dt` (s).
pub fn preset10_decode_neurons(dt: f64) -> (Vec<f64>, Vec<f64>, f64) {
    let p = 10;
    // np.linspace: start + k·((stop − start)/(num − 1)), last element exactly stop
    let lin = |a: f64, b: f64, k: usize| {
        if k == p - 1 {
            b
        } else {
            k as f64 * ((b - a) / (p - 1) as f64) + a
        }
    };
    let mut gains = Vec::with_capacity(p);
    let mut biases = Vec::with_capacity(p);
    let mut total = 0.0;
    for k in 0..p {
        let c = lin(-1.171, 0.484, k);
        let m = lin(171.186, 74.620, k);
        // SpikingRectifiedLinear.gain_bias: gain = m/(1 − c), bias = −c·gain
        let g = m / (1.0 - c);
        let b = -c * g;
        gains.push(g);
        biases.push(b);
        // LoihiSpikingRectifiedLinear rate at x = 1
        let j = g + b;
        if j > 0.0 {
            total += (1.0 / dt) / (1.0 / (j * dt)).ceil();
        }
    }
    let scale = 1.02 * 1.0 / (dt * total);
    (gains, biases, scale)
}

/// What a block implements.
#[derive(Debug, Clone, PartialEq)]
pub enum BlockKind {
    /// The LIF compartments of ensemble i.
    Ensemble(usize),
    /// Decode neurons of connection i.
    DecodeNeurons(usize),
    /// Non-spiking output block of connection i (chip → host).
    Output(usize),
    /// Non-spiking decoded-probe block of probe i.
    Probe(usize),
}

/// One block of compartments (one core unless split by the mapper).
#[derive(Debug, Clone)]
pub struct Block {
    /// Display name (used in errors).
    pub name: String,
    /// What it implements.
    pub kind: BlockKind,
    /// Compartments.
    pub n: usize,
    /// Float parameters before discretisation.
    pub float: FloatCompartment,
    /// Input filter τ_s in s (None until a connection sets it).
    pub tau_s: Option<f64>,
    /// Discretised parameters.
    pub disc: DiscreteCompartment,
    /// Offset of the first compartment in the emulator's state arrays.
    pub offset: usize,
}

/// A synapse (weight table) into a block: one row of weights per input axon.
#[derive(Debug, Clone)]
pub struct Syn {
    /// Name (e.g. `decoders`, `decode_neuron_encoders`).
    pub name: String,
    /// Target block.
    pub block: usize,
    /// Input axons (rows).
    pub n_axons: usize,
    /// Float32 weights, row-major `n_axons × block.n`.
    pub weights_f: Vec<f32>,
    /// Integer weights added to q per spike.
    pub weights: Vec<i32>,
    /// The same weights as 8-bit mantissas: `weights = mantissa << shift` (the hot loop reads
    /// these, a quarter of the memory traffic).
    pub mantissas: Vec<i8>,
    /// Common left shift of the mantissas (6 + max(1 + weight_exp, 0)).
    pub shift: u32,
    /// Weight exponent.
    pub weight_exp: i32,
    /// dw_exp of this synapse.
    pub dw_exp: i32,
}

/// A group of axons from the compartments of a source to the rows of a synapse.
#[derive(Debug, Clone)]
pub struct Axon {
    /// Target synapse.
    pub syn: usize,
    /// Axon (row) per source compartment, −1 for none.
    pub map: Vec<i32>,
}

/// Host on/off input neurons of one host → chip connection.
#[derive(Debug, Clone)]
pub struct InputNeurons {
    /// Host send link index.
    pub send: usize,
    /// Value dimensions d (2·d neurons).
    pub dims: usize,
    /// Axons into the post block.
    pub axons: Vec<Axon>,
}

/// How a chip value is read back (output blocks and decoded probes).
#[derive(Debug, Clone)]
pub struct Readout {
    /// The non-spiking block.
    pub block: usize,
    /// Radius multiplying `(v_on − v_off)/v_scale`.
    pub radius: f64,
}

/// A probe of the chip.
#[derive(Debug, Clone)]
pub enum ChipProbe {
    /// Decoded value read from a non-spiking block.
    Decoded(Readout),
    /// Spikes of a block, each of height `height` (amplitude/dt, 1/s).
    Spikes {
        /// The block.
        block: usize,
        /// Spike height.
        height: f64,
    },
    /// Voltages of a block divided by its v_scale.
    Voltage {
        /// The block.
        block: usize,
    },
    /// Integer currents u of a block.
    Current {
        /// The block.
        block: usize,
    },
}

/// The built chip model (blocks, synapses, axons), before or while running.
#[derive(Debug, Clone)]
pub struct LoihiModel {
    /// Time step in s.
    pub dt: f64,
    /// Blocks.
    pub blocks: Vec<Block>,
    /// Synapses.
    pub synapses: Vec<Syn>,
    /// Outgoing axons per block.
    pub block_axons: Vec<Vec<Axon>>,
    /// Host input neuron groups.
    pub inputs: Vec<InputNeurons>,
    /// Chip → host readouts, one per host receive link.
    pub outputs: Vec<Readout>,
    /// Ensemble index → block index.
    pub ens_block: Vec<Option<usize>>,
    /// Total compartments.
    pub n_compartments: usize,
}

/// The LIF parameters of a neuron model ([`nef::NeuronParams::Lif`]: `nef::Lif`, or a LIF
/// variant such as [`LoihiLif`] that reports them), or `None` for any other model.
pub fn lif_params(t: &dyn nef::NeuronType) -> Option<nef::Lif> {
    match t.params() {
        nef::NeuronParams::Lif(l) => Some(l),
        _ => None,
    }
}

/// LIF parameters of an ensemble: (τ_rc s, τ_ref s, amplitude).
pub type LifParams = (f64, f64, f64);

/// The network as nengo-loihi builds it: LIF → [`LoihiLif`] (decoders on Loihi rates),
/// intercepts clipped at `intercept_limit`, zero initial voltages. Returns the adapted network
/// and per-ensemble (τ_rc, τ_ref, amplitude).
pub fn adapt_network(
    net: &Network,
    dt: f64,
    opts: &LoihiOptions,
) -> Result<(Network, Vec<Option<LifParams>>), NeuroError> {
    let mut a = net.clone();
    let mut params = Vec::with_capacity(a.ensembles.len());
    for (i, e) in a.ensembles.iter_mut().enumerate() {
        let NeuronModel::Neural(t) = &e.neuron_type else {
            params.push(None);
            continue;
        };
        let Some(nef::Lif {
            tau_rc,
            tau_ref,
            min_voltage: min_v,
            amplitude: amp,
        }) = lif_params(t.as_ref())
        else {
            return Err(NeuroError::Unsupported {
                object: net.ensemble_name(EnsembleId(i)),
                what: format!("neuron type {}", t.name()),
                backend: "loihi",
                hint: "LIF ensembles (mapped to Loihi compartments) or Direct (host)".into(),
            });
        };
        if min_v != 0.0 {
            return Err(NeuroError::Unsupported {
                object: net.ensemble_name(EnsembleId(i)),
                what: format!("LIF min_voltage {min_v}"),
                backend: "loihi",
                hint: "min_voltage = 0".into(),
            });
        }
        e.neuron_type = NeuronModel::neural(LoihiLif::new(tau_rc, tau_ref, amp, dt));
        e.initial_voltage = Dist::Choice(vec![0.0]);
        let lim = opts.intercept_limit;
        e.intercepts = match &e.intercepts {
            Dist::Uniform { low, high } if *high > lim => Dist::Uniform {
                low: low.min(lim),
                high: lim,
            },
            Dist::Explicit(v) => Dist::Explicit(v.iter().map(|x| x.min(lim)).collect()),
            Dist::Choice(v) => Dist::Choice(v.iter().map(|x| x.min(lim)).collect()),
            d => d.clone(),
        };
        params.push(Some((tau_rc, tau_ref, amp)));
    }
    Ok((a, params))
}

struct Builder<'a> {
    model: &'a Model,
    dt: f64,
    opts: &'a LoihiOptions,
    blocks: Vec<Block>,
    synapses: Vec<Syn>,
    block_axons: Vec<Vec<Axon>>,
    named: Vec<(usize, &'static str, usize)>,
}

fn empty_disc() -> DiscreteCompartment {
    DiscreteCompartment {
        decay_u: 0,
        decay_v: 0,
        refract_delay: 1,
        vth: 0,
        bias: vec![],
        bias_man: vec![],
        bias_exp: vec![],
        vmin: 0,
        vmax: 0,
        w_exp: 0,
        v_scale: 1.0,
        b_scale: 1.0,
        w_scale: 1.0,
    }
}

impl Builder<'_> {
    fn add_block(&mut self, name: String, kind: BlockKind, float: FloatCompartment) -> usize {
        let n = float.bias.len();
        self.blocks.push(Block {
            name,
            kind,
            n,
            float,
            tau_s: None,
            disc: empty_disc(),
            offset: 0,
        });
        self.block_axons.push(Vec::new());
        self.blocks.len() - 1
    }

    /// `configure_filter`: keeps the larger τ.
    fn configure_filter(&mut self, b: usize, tau: f64) -> Result<(), NeuroError> {
        let blk = &mut self.blocks[b];
        if let Some(t) = blk.tau_s {
            if tau <= t {
                return Ok(());
            }
        }
        let d = decay_u_float(tau, self.dt);
        if (d as f64) <= DECAY_SCALE_TH {
            return Err(NeuroError::DecayTooSmall {
                block: blk.name.clone(),
                what: "current (U)",
                decay: d as f64,
                tau_s: tau,
            });
        }
        blk.float.decay_u = d;
        blk.float.scale_u = true;
        blk.tau_s = Some(tau);
        Ok(())
    }

    fn add_syn(&mut self, name: &str, block: usize, n_axons: usize, w: Vec<f64>) -> usize {
        self.synapses.push(Syn {
            name: name.to_string(),
            block,
            n_axons,
            weights_f: w.into_iter().map(|x| x as f32).collect(),
            weights: vec![],
            mantissas: vec![],
            shift: 0,
            weight_exp: 0,
            dw_exp: 0,
        });
        self.synapses.len() - 1
    }

    /// Non-spiking 2·d block reading `decoders` (n_pre × d, amplitude/dt folded) from `pre`.
    fn readout(
        &mut self,
        name: String,
        kind: BlockKind,
        pre: usize,
        lw: &[f64],
        d: usize,
    ) -> Result<Readout, NeuroError> {
        let pre_ens = &self.model.ensembles[pre];
        let n_pre = pre_ens.n_neurons;
        let radius = pre_ens.radius;
        let g = 1.0 / radius;
        let float = FloatCompartment {
            decay_u: 1.0,
            decay_v: 1.0,
            scale_u: true,
            scale_v: false,
            refract_delay: 1,
            vth: self.opts.vth_nonspiking as f32,
            bias: vec![0.0; 2 * d],
            vmin: 0.0,
            vmax: f64::INFINITY,
        };
        let b = self.add_block(name, kind, float);
        let mut w = vec![0.0; n_pre * 2 * d];
        for i in 0..n_pre {
            for j in 0..d {
                w[i * 2 * d + j] = lw[i * d + j] * g;
                w[i * 2 * d + d + j] = -lw[i * d + j] * g;
            }
        }
        let s = self.add_syn("probe_decoders", b, n_pre, w);
        self.configure_filter(b, 0.0)?;
        let pb = self.ens_block(pre);
        self.block_axons[pb].push(Axon {
            syn: s,
            map: (0..n_pre as i32).collect(),
        });
        Ok(Readout { block: b, radius })
    }

    fn ens_block(&self, e: usize) -> usize {
        self.blocks
            .iter()
            .position(|b| b.kind == BlockKind::Ensemble(e))
            .expect("ensemble block")
    }

    /// The shared encoder synapse (`decode_neuron_encoders` / `node_encoders`) of a post block.
    fn encoders_syn(&mut self, post: usize, kind: &'static str, scale: f64) -> usize {
        let pb = self.ens_block(post);
        if let Some(&(_, _, s)) = self.named.iter().find(|x| x.0 == pb && x.1 == kind) {
            return s;
        }
        let e = &self.model.ensembles[post];
        let (n, d) = (e.n_neurons, e.dimensions);
        let mut w = vec![0.0; 2 * d * n];
        for j in 0..d {
            for i in 0..n {
                let se = e.encoders[i * d + j] * e.gain[i] * scale;
                w[j * n + i] = se;
                w[(d + j) * n + i] = -se;
            }
        }
        let s = self.add_syn(kind, pb, 2 * d, w);
        self.named.push((pb, kind, s));
        s
    }
}

fn decoded_lw(model: &Model, ci: usize) -> Option<(usize, Vec<f64>, usize)> {
    let c = &model.connections[ci];
    let Source::Decoded { ens, weights } = &c.source else {
        return None;
    };
    let amp = model.ensembles[*ens]
        .neuron
        .as_ref()
        .map_or(1.0, |t| t.amplitude());
    let d = c.size_out;
    // nengo-loihi: scale_matrix(weights, 1/dt), then scale_matrix(weights, amplitude)
    let inv_dt = 1.0 / model.dt;
    Some((*ens, weights.iter().map(|w| w * inv_dt * amp).collect(), d))
}

/// Builds the chip model of `net` (adapted by [`adapt_network`] and built by `nef::build`).
pub fn build_chip(
    net: &Network,
    model: &Model,
    host: &HostPart,
    ens_params: &[Option<LifParams>],
    opts: &LoihiOptions,
) -> Result<(LoihiModel, Vec<Option<ChipProbe>>), NeuroError> {
    let dt = model.dt;
    let mut b = Builder {
        model,
        dt,
        opts,
        blocks: vec![],
        synapses: vec![],
        block_axons: vec![],
        named: vec![],
    };
    let mut ens_block = vec![None; model.ensembles.len()];
    for (i, e) in model.ensembles.iter().enumerate() {
        let Some((tau_rc, tau_ref, _amp)) = ens_params[i] else {
            continue;
        };
        let d_v = decay_v_float(tau_rc, dt);
        if (d_v as f64) <= DECAY_SCALE_TH {
            return Err(NeuroError::DecayTooSmall {
                block: e.name.clone(),
                what: "voltage (V)",
                decay: d_v as f64,
                tau_s: tau_rc,
            });
        }
        let float = FloatCompartment {
            decay_u: 1.0,
            decay_v: d_v,
            scale_u: true,
            scale_v: true,
            refract_delay: refract_delay(tau_ref, dt),
            vth: 1.0,
            bias: e.bias.iter().map(|x| *x as f32).collect(),
            vmin: 0.0,
            vmax: f64::INFINITY,
        };
        let blk = b.add_block(e.name.clone(), BlockKind::Ensemble(i), float);
        ens_block[i] = Some(blk);
    }
    // configure_default_filter(decode_tau) happens at ensemble build: only if nothing set it,
    // which is the case here; later configure_filter calls keep the larger tau.
    for &eb in ens_block.iter().flatten() {
        b.configure_filter(eb, opts.decode_tau)?;
    }
    let (dn_gain, dn_bias, dn_scale) = preset10_decode_neurons(dt);
    let pairs = dn_gain.len();
    let mut inputs = Vec::new();
    for (ci, (pre, post, c)) in net.connections.iter().enumerate() {
        let pre_chip = host::endpoint_on_chip(net, &pre.target);
        let post_chip = host::endpoint_on_chip(net, &post.target);
        let name = net.connection_name(ci);
        let tau_s = match c.synapse {
            Synapse::None => 0.0,
            Synapse::Lowpass(t) => t,
        };
        if pre_chip && post_chip {
            // weights lw: n_src × d (rows = source compartments), axon map for the source
            let (src_ens, lw, d, src_map) = match decoded_lw(model, ci) {
                Some((e, lw, d)) => {
                    let n = model.ensembles[e].n_neurons;
                    (e, lw, d, (0..n as i32).collect::<Vec<i32>>())
                }
                None => {
                    // neurons → X: transform T (d × slice) · amplitude / dt
                    let Target::Neurons(e) = pre.target else {
                        unreachable!("chip pre is an ensemble or its neurons")
                    };
                    let n = model.ensembles[e.0].n_neurons;
                    let sl = pre.slice.clone().unwrap_or(0..n);
                    let amp = ens_params[e.0].map_or(1.0, |p| p.2);
                    let d = host::conn_size_out(net, ci);
                    let k = sl.len();
                    let mut t = vec![0.0; d * k];
                    match &c.transform {
                        nef::Transform::Identity => (0..d).for_each(|j| t[j * k + j] = 1.0),
                        nef::Transform::Scalar(s) => (0..d).for_each(|j| t[j * k + j] = *s),
                        nef::Transform::Dense { data, .. } => t.copy_from_slice(data),
                    }
                    let mut lw = vec![0.0; k * d];
                    for i in 0..k {
                        for j in 0..d {
                            lw[i * d + j] = t[j * k + i] * (1.0 / dt) * amp;
                        }
                    }
                    let mut map = vec![-1i32; n];
                    for (a, i) in sl.enumerate() {
                        map[i] = a as i32;
                    }
                    (e.0, lw, d, map)
                }
            };
            let n_rows = lw.len() / d.max(1);
            let src_block = ens_block[src_ens].expect("chip pre");
            match post.target {
                Target::Neurons(pe) => {
                    let pm = &model.ensembles[pe.0];
                    if post.slice.as_ref().is_some_and(|r| r.len() != pm.n_neurons) {
                        return Err(NeuroError::Unsupported {
                            object: name,
                            what: "a sliced .neurons post".into(),
                            backend: "loihi",
                            hint: "nengo-loihi asserts post_slice == slice(None)".into(),
                        });
                    }
                    let n_post = pm.n_neurons;
                    let mut w = vec![0.0; n_rows * n_post];
                    for i in 0..n_rows {
                        for k in 0..n_post {
                            w[i * n_post + k] = lw[i * d + k] * pm.gain[k];
                        }
                    }
                    let pb = ens_block[pe.0].expect("chip post");
                    let s = b.add_syn("neuron_weights", pb, n_rows, w);
                    b.block_axons[src_block].push(Axon {
                        syn: s,
                        map: src_map,
                    });
                    b.configure_filter(pb, tau_s)?;
                }
                Target::Ensemble(pe) => {
                    let pm = &model.ensembles[pe.0];
                    let post_d = pm.dimensions;
                    let sl = post.slice.clone().unwrap_or(0..post_d);
                    let g = 1.0 / pm.radius;
                    let nd = 2 * d * pairs;
                    let float = FloatCompartment {
                        decay_u: 1.0,
                        decay_v: 0.0,
                        scale_u: true,
                        scale_v: false,
                        refract_delay: 1,
                        vth: 1.0,
                        bias: (0..nd)
                            .map(|m| (dn_bias[m / (2 * d)] * dt) as f32)
                            .collect(),
                        vmin: 0.0,
                        vmax: f64::INFINITY,
                    };
                    let db = b.add_block(
                        format!("decode neurons of {name}"),
                        BlockKind::DecodeNeurons(ci),
                        float,
                    );
                    let mut w = vec![0.0; n_rows * nd];
                    for i in 0..n_rows {
                        for k in 0..pairs {
                            let gk = dn_gain[k] * dt;
                            for j in 0..d {
                                let x = lw[i * d + j] * g;
                                w[i * nd + k * 2 * d + j] = x * gk;
                                w[i * nd + k * 2 * d + d + j] = -x * gk;
                            }
                        }
                    }
                    let s = b.add_syn("decoders", db, n_rows, w);
                    b.block_axons[src_block].push(Axon {
                        syn: s,
                        map: src_map,
                    });
                    b.configure_filter(db, tau_s)?;
                    let es = b.encoders_syn(pe.0, "decode_neuron_encoders", dn_scale);
                    let map = (0..nd)
                        .map(|m| {
                            let j = m % d;
                            let off = (m / d) % 2;
                            (off * post_d + sl.start + j) as i32
                        })
                        .collect();
                    b.block_axons[db].push(Axon { syn: es, map });
                    let pb = ens_block[pe.0].expect("chip post");
                    b.configure_filter(pb, opts.decode_tau)?;
                }
                Target::Node(_) => unreachable!("node posts are on the host"),
            }
        } else if !pre_chip && post_chip {
            let Target::Ensemble(pe) = post.target else {
                unreachable!("host -> .neurons is rejected by the split")
            };
            let send = host
                .sends
                .iter()
                .position(|s| s.conn == ci)
                .expect("send link");
            let d = host.sends[send].size;
            let post_d = model.ensembles[pe.0].dimensions;
            let sl = post.slice.clone().unwrap_or(0..post_d);
            let es = b.encoders_syn(pe.0, "node_encoders", 1.0);
            let map = (0..2 * d)
                .map(|m| ((m / d) * post_d + sl.start + m % d) as i32)
                .collect();
            let pb = ens_block[pe.0].expect("chip post");
            b.configure_filter(pb, opts.decode_tau)?;
            inputs.push(InputNeurons {
                send,
                dims: d,
                axons: vec![Axon { syn: es, map }],
            });
        }
    }
    // chip → host outputs, in the order of the host's receive links
    let mut outputs = Vec::new();
    for r in &host.recvs {
        let ci = r.conn;
        let Some((e, lw, d)) = decoded_lw(model, ci) else {
            return Err(NeuroError::Unsupported {
                object: net.connection_name(ci),
                what: "a .neurons -> host connection".into(),
                backend: "loihi",
                hint: "decode from the ensemble instead".into(),
            });
        };
        let ro = b.readout(
            format!("output of {}", net.connection_name(ci)),
            BlockKind::Output(ci),
            e,
            &lw,
            d,
        )?;
        outputs.push(ro);
    }
    // probes on chip objects
    let mut probe_kinds: Vec<Option<ChipProbe>> = Vec::new();
    for (pi, p) in net.probes.iter().enumerate() {
        if host.probes[pi].is_some() {
            probe_kinds.push(None);
            continue;
        }
        let bp = &model.probes[pi];
        let e = match p.target.target {
            Target::Ensemble(e) | Target::Neurons(e) => e.0,
            Target::Node(_) => unreachable!(),
        };
        let eb = ens_block[e].expect("chip ensemble");
        let k = match (p.attr, &bp.source) {
            (ProbeAttr::Decoded, nef::builder::ProbeSource::Decoded { weights, .. }) => {
                let amp = ens_params[e].map_or(1.0, |x| x.2);
                let d = bp.slice.len();
                let lw: Vec<f64> = weights.iter().map(|w| w * (1.0 / dt) * amp).collect();
                ChipProbe::Decoded(b.readout(bp.name.clone(), BlockKind::Probe(pi), e, &lw, d)?)
            }
            (ProbeAttr::Spikes, _) => ChipProbe::Spikes {
                block: eb,
                height: ens_params[e].map_or(1.0, |x| x.2) / dt,
            },
            (ProbeAttr::Voltage, _) => ChipProbe::Voltage { block: eb },
            (ProbeAttr::Current, _) => ChipProbe::Current { block: eb },
            (a, _) => {
                return Err(NeuroError::Unsupported {
                    object: bp.name.clone(),
                    what: format!("probe attribute {a:?}"),
                    backend: "loihi",
                    hint: "decoded, spikes, voltage or current probes".into(),
                })
            }
        };
        probe_kinds.push(Some(k));
    }
    // discretise every block (w_max over its synapses), then its synapses
    let mut offset = 0;
    for bi in 0..b.blocks.len() {
        let syns: Vec<usize> = (0..b.synapses.len())
            .filter(|&s| b.synapses[s].block == bi)
            .collect();
        let maxes: Vec<f64> = syns
            .iter()
            .map(|&s| max_abs_weight(&b.synapses[s].weights_f))
            .collect();
        let w_max = maxes.iter().copied().fold(0.0, f64::max);
        let blk = &mut b.blocks[bi];
        blk.disc = discretize_compartment(&blk.name, &blk.float, w_max)?;
        blk.offset = offset;
        offset += blk.n;
        let (ws, we) = (blk.disc.w_scale, blk.disc.w_exp);
        for (&s, &wm) in syns.iter().zip(&maxes) {
            let syn = &mut b.synapses[s];
            let (wexp, dw) = synapse_exponents(w_max, wm, we);
            syn.weight_exp = wexp;
            syn.dw_exp = dw;
            syn.weights = discretize_weights(&syn.weights_f, ws, dw, wexp);
            syn.shift = (6 + (1 + wexp).max(0)) as u32;
            let sh = syn.shift;
            syn.mantissas = syn
                .weights
                .iter()
                .map(|&w| {
                    let m = w >> sh;
                    debug_assert_eq!(m << sh, w, "weight {w} is not a mantissa << {sh}");
                    m.clamp(-128, 127) as i8
                })
                .collect();
        }
    }
    let probes = probe_kinds;
    let lm = LoihiModel {
        dt,
        blocks: b.blocks,
        synapses: b.synapses,
        block_axons: b.block_axons,
        inputs,
        outputs,
        ens_block,
        n_compartments: offset,
    };
    Ok((lm, probes))
}

/// Integer compartment state of the whole chip, struct-of-arrays.
#[derive(Debug, Clone, Default)]
pub struct ChipState {
    /// Synaptic input accumulator q of this step.
    pub q: Vec<i32>,
    /// Compartment current u.
    pub u: Vec<i32>,
    /// Membrane voltage v.
    pub v: Vec<i32>,
    /// Refractory counters.
    pub ref_count: Vec<i32>,
    /// Spiked compartments of the last step, per block (indices within the block).
    pub spiked: Vec<Vec<u32>>,
}

/// The Loihi backend: host part + integer chip emulator.
pub struct LoihiSim {
    mapping: crate::mapping::MappingReport,
    model: Arc<Model>,
    chip: LoihiModel,
    host: HostPart,
    probes: Vec<Option<ChipProbe>>,
    probe_filter: Vec<Option<f64>>,
    probe_state: Vec<Vec<f64>>,
    probe_period: Vec<f64>,
    probe_keep: Vec<bool>,
    data: Vec<ProbeData>,
    state: ChipState,
    axon_counts: Vec<Vec<u32>>,
    touched: Vec<(u32, u32)>,
    input_v: Vec<Vec<f64>>,
    pending: Vec<Vec<u32>>,
    out_values: Vec<Vec<f64>>,
    ens_spiked: Vec<Vec<u32>>,
    n_steps: u64,
    counters: RunCounters,
    /// Wall-clock seconds of the build (nef build + chip build + discretisation).
    pub build_s: f64,
    /// Wall-clock seconds spent in the chip emulator.
    pub chip_s: f64,
    /// Wall-clock seconds spent on the host side (nodes, input neurons, transfers).
    pub host_s: f64,
}

impl LoihiSim {
    /// Builds `net` with time step `dt` (s) and `seed` as nengo-loihi would.
    pub fn new(net: &Network, dt: f64, seed: u64, opts: &LoihiOptions) -> Result<Self, NeuroError> {
        let t0 = Instant::now();
        let (adapted, params) = adapt_network(net, dt, opts)?;
        // nengo-loihi validates every (split) block before running, also in the emulator
        // (chip counts are only checked on hardware)
        let mapping = crate::mapping::map(
            &adapted,
            crate::mapping::Target::Loihi,
            &crate::mapping::MapOptions {
                dt,
                block_shape: opts.block_shape,
                boards_available: usize::MAX,
                ..Default::default()
            },
        )?;
        mapping.check()?;
        let model = nef::build(&adapted, dt, seed, &opts.build)?;
        let host = host::split(&adapted, dt, seed, SendStyle::FilteredOverRadius, "loihi")?;
        let (chip, probes) = build_chip(&adapted, &model, &host, &params, opts)?;
        let probe_filter = net
            .probes
            .iter()
            .map(|p| host::probe_filter_coef(p.synapse, dt))
            .collect();
        let probe_period = model.probes.iter().map(|p| p.period_steps).collect();
        let probe_keep = net.probes.iter().map(|p| p.keep_history).collect();
        let mut s = LoihiSim {
            mapping,
            model: Arc::new(model),
            chip,
            host,
            probes,
            probe_filter,
            probe_state: vec![],
            probe_period,
            probe_keep,
            data: vec![],
            state: ChipState::default(),
            axon_counts: vec![],
            touched: vec![],
            input_v: vec![],
            pending: vec![],
            out_values: vec![],
            ens_spiked: vec![Vec::new(); net.ensembles.len()],
            n_steps: 0,
            counters: RunCounters::default(),
            build_s: 0.0,
            chip_s: 0.0,
            host_s: 0.0,
        };
        s.reset_state();
        s.build_s = t0.elapsed().as_secs_f64();
        Ok(s)
    }

    /// How the network maps onto Loihi cores (validated at build).
    pub fn mapping(&self) -> &crate::mapping::MappingReport {
        &self.mapping
    }

    /// Runtime breakdown so far: measured wall-clock build, emulator and host time on this
    /// machine, and the modelled on-chip time (Davies et al. 2018 per-operation times).
    pub fn runtime(&self) -> crate::counters::RuntimeBreakdown {
        let per_core = self
            .mapping
            .rows
            .iter()
            .map(|r| r.per_core)
            .max()
            .unwrap_or(0);
        crate::counters::RuntimeBreakdown {
            backend: "loihi".into(),
            simulated_s: self.n_steps as f64 * self.chip.dt,
            setup_s: self.build_s,
            execution_s: self.chip_s,
            host_io_s: self.host_s,
            modelled_chip_s: Some(crate::energy::loihi_chip_time_s(
                &self.counters,
                self.mapping.cores,
                per_core,
            )),
        }
    }

    /// Modelled energy of the run so far (event counts × Davies et al. 2018 energies).
    pub fn energy(&self) -> crate::energy::EnergyEstimate {
        crate::energy::loihi_energy(&self.counters)
    }

    /// The `nef` model the chip was built from (LoihiLIF decoders).
    pub fn model(&self) -> &Arc<Model> {
        &self.model
    }

    /// The chip model (blocks, synapses, discretised integers).
    pub fn chip(&self) -> &LoihiModel {
        &self.chip
    }

    /// Integer state of the chip.
    pub fn state(&self) -> &ChipState {
        &self.state
    }

    /// Event counters of the run (for the energy model).
    pub fn run_counters(&self) -> &RunCounters {
        &self.counters
    }

    fn reset_state(&mut self) {
        let n = self.chip.n_compartments;
        self.state = ChipState {
            q: vec![0; n],
            u: vec![0; n],
            v: vec![0; n],
            ref_count: vec![0; n],
            spiked: vec![Vec::new(); self.chip.blocks.len()],
        };
        self.axon_counts = self
            .chip
            .synapses
            .iter()
            .map(|s| vec![0; s.n_axons])
            .collect();
        self.input_v = self
            .chip
            .inputs
            .iter()
            .map(|i| vec![0.0; 2 * i.dims])
            .collect();
        self.pending = vec![Vec::new(); self.chip.inputs.len()];
        self.out_values = self.host.recvs.iter().map(|r| vec![0.0; r.size]).collect();
        self.probe_state = self
            .probes
            .iter()
            .map(|p| match p {
                Some(ChipProbe::Decoded(r)) => vec![0.0; self.chip.blocks[r.block].n / 2],
                Some(ChipProbe::Spikes { block, .. })
                | Some(ChipProbe::Voltage { block })
                | Some(ChipProbe::Current { block }) => vec![0.0; self.chip.blocks[*block].n],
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
        for s in &mut self.ens_spiked {
            s.clear();
        }
        self.n_steps = 0;
        self.counters = RunCounters::default();
    }

    fn readout_value(&self, r: &Readout, out: &mut [f64]) {
        let blk = &self.chip.blocks[r.block];
        let d = blk.n / 2;
        let v = &self.state.v[blk.offset..blk.offset + blk.n];
        let k = r.radius / blk.disc.v_scale;
        for j in 0..d {
            out[j] = (v[j] as f64 - v[d + j] as f64) * k;
        }
    }

    fn step(&mut self) -> Result<(), SimError> {
        self.n_steps += 1;
        let dt = self.chip.dt;
        let th = Instant::now();
        // --- host step: chip values of the previous step arrive, then nodes run
        for (r, v) in self.host.recvs.iter().zip(&self.out_values) {
            self.host.sim.set_input(r.node, v)?;
        }
        self.host.sim.step()?;
        // on/off input neurons (nengo SpikingRectifiedLinear, gain = bias = 500, binary sends);
        // their spikes reach the chip next step
        let mut new_pending: Vec<Vec<u32>> = Vec::with_capacity(self.chip.inputs.len());
        for (k, inp) in self.chip.inputs.iter().enumerate() {
            let x = self.host.sim.node_output(self.host.sends[inp.send].node);
            let d = inp.dims;
            let vs = &mut self.input_v[k];
            let mut sp = Vec::new();
            for m in 0..2 * d {
                let e = if m < d { x[m] } else { -x[m - d] };
                let j = 500.0 * e + 500.0;
                vs[m] += j.max(0.0) * dt;
                let ns = vs[m].floor();
                vs[m] -= ns;
                if ns > 0.0 {
                    sp.push(m as u32);
                }
            }
            self.counters.host_to_chip_spikes += sp.len() as u64;
            new_pending.push(sp);
        }
        self.host_s += th.elapsed().as_secs_f64();
        let tc = Instant::now();
        // --- chip step
        let st = &mut self.state;
        st.q.fill(0);
        let mut syn_events = 0u64;
        let chip = &self.chip;
        // Event-driven delivery: count the spikes arriving on each (synapse, axon) this step,
        // then add each touched weight row once, times its count. Integer addition wraps like
        // the int32 arrays of nengo-loihi's emulator, so the sum is the same bits as adding the
        // row once per spike; the synaptic-event counter still counts every spike × row.
        let counts = &mut self.axon_counts;
        let touched = &mut self.touched;
        touched.clear();
        let mut hit = |syn: usize, a: usize| {
            let c = &mut counts[syn][a];
            if *c == 0 {
                touched.push((syn as u32, a as u32));
            }
            *c += 1;
        };
        for (k, inp) in chip.inputs.iter().enumerate() {
            for &c in &self.pending[k] {
                for ax in &inp.axons {
                    let a = ax.map[c as usize];
                    if a >= 0 {
                        hit(ax.syn, a as usize);
                    }
                }
            }
        }
        for (bi, axons) in chip.block_axons.iter().enumerate() {
            for &c in &st.spiked[bi] {
                for ax in axons {
                    let a = ax.map[c as usize];
                    if a >= 0 {
                        hit(ax.syn, a as usize);
                    }
                }
            }
        }
        for &(syn, a) in touched.iter() {
            let sy = &chip.synapses[syn as usize];
            let blk = &chip.blocks[sy.block];
            let (a, n) = (a as usize, blk.n);
            let cnt = std::mem::take(&mut counts[syn as usize][a]);
            let row = &sy.mantissas[a * n..(a + 1) * n];
            let q = &mut st.q[blk.offset..blk.offset + n];
            let k = (cnt as i32).wrapping_shl(sy.shift);
            for (x, w) in q.iter_mut().zip(row) {
                *x = x.wrapping_add((*w as i32).wrapping_mul(k));
            }
            syn_events += cnt as u64 * n as u64;
        }
        self.pending = new_pending;
        let mut overflows = 0u64;
        let mut spikes = 0u64;
        for (bi, blk) in chip.blocks.iter().enumerate() {
            let r = blk.offset..blk.offset + blk.n;
            let dsc = &blk.disc;
            let sp = &mut st.spiked[bi];
            sp.clear();
            let (q, u, v, rc) = (
                &st.q[r.clone()],
                &mut st.u[r.clone()],
                &mut st.v[r.clone()],
                &mut st.ref_count[r.clone()],
            );
            for i in 0..blk.n {
                let (q0, o1) = overflow_signed(q[i], Q_BITS);
                let (ui, o2) =
                    overflow_signed(decay_int(u[i], dsc.decay_u, 1).wrapping_add(q0), U_BITS);
                u[i] = ui;
                let (u2, o3) = overflow_signed(ui.wrapping_add(dsc.bias[i]), U_BITS);
                overflows += (o1 as u64) + (o2 as u64) + (o3 as u64);
                let mut vi = decay_int(v[i], dsc.decay_v, 0).wrapping_add(u2);
                vi = vi.clamp(dsc.vmin, dsc.vmax);
                if rc[i] > 0 {
                    vi = 0;
                }
                if vi > dsc.vth {
                    vi = 0;
                    rc[i] = dsc.refract_delay;
                    sp.push(i as u32);
                }
                v[i] = vi;
                rc[i] = (rc[i] - 1).max(0);
            }
            spikes += sp.len() as u64;
        }
        self.counters.compartment_updates += chip.n_compartments as u64;
        self.counters.synaptic_events += syn_events;
        self.counters.spikes += spikes;
        self.counters.overflows += overflows;
        self.counters.steps += 1;
        for (e, b) in chip.ens_block.iter().enumerate() {
            if let Some(b) = b {
                self.ens_spiked[e].clone_from(&self.state.spiked[*b]);
            }
        }
        self.chip_s += tc.elapsed().as_secs_f64();
        // --- chip → host values (delivered next host step)
        let th = Instant::now();
        let mut vals = std::mem::take(&mut self.out_values);
        for (r, v) in self.chip.outputs.iter().zip(vals.iter_mut()) {
            self.readout_value(r, v);
            self.counters.chip_to_host_values += v.len() as u64;
        }
        self.out_values = vals;
        // --- probes
        let t = self.n_steps as f64 * dt;
        for pi in 0..self.probes.len() {
            let Some(p) = &self.probes[pi] else { continue };
            let mut x = std::mem::take(&mut self.probe_state[pi]);
            let raw: Vec<f64> = match p {
                ChipProbe::Decoded(r) => {
                    let mut o = vec![0.0; x.len()];
                    self.readout_value(r, &mut o);
                    o
                }
                ChipProbe::Spikes { block, height } => {
                    let mut o = vec![0.0; x.len()];
                    for &i in &self.state.spiked[*block] {
                        o[i as usize] = *height;
                    }
                    o
                }
                ChipProbe::Voltage { block } => {
                    let blk = &self.chip.blocks[*block];
                    self.state.v[blk.offset..blk.offset + blk.n]
                        .iter()
                        .map(|v| *v as f64 / blk.disc.v_scale)
                        .collect()
                }
                ChipProbe::Current { block } => {
                    let blk = &self.chip.blocks[*block];
                    self.state.u[blk.offset..blk.offset + blk.n]
                        .iter()
                        .map(|v| *v as f64)
                        .collect()
                }
            };
            match self.probe_filter[pi] {
                Some(a) => {
                    for (y, u) in x.iter_mut().zip(&raw) {
                        *y = a * *y + (1.0 - a) * u;
                    }
                }
                None => x.copy_from_slice(&raw),
            }
            let record = (self.n_steps as f64) % self.probe_period[pi] < 1.0;
            let d = &mut self.data[pi];
            if record {
                if !self.probe_keep[pi] {
                    d.data.clear();
                    d.times.clear();
                }
                d.data.extend_from_slice(&x);
                d.times.push(t);
            }
            self.probe_state[pi] = x;
        }
        self.host_s += th.elapsed().as_secs_f64();
        Ok(())
    }
}

impl nef::Backend for LoihiSim {
    fn report(&self) -> Option<nef::BackendReport> {
        Some(crate::backend_report(&self.runtime(), &self.energy()))
    }
    fn name(&self) -> &str {
        "loihi"
    }
    fn dt(&self) -> f64 {
        self.chip.dt
    }
    fn time(&self) -> f64 {
        self.n_steps as f64 * self.chip.dt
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
        &self.ens_spiked[ens.0]
    }
    fn counters(&self) -> SimCounters {
        self.counters.as_sim_counters()
    }
    fn n_neurons(&self) -> usize {
        self.chip.n_compartments
    }
    fn reset(&mut self) {
        self.host.sim.reset();
        self.reset_state();
    }
}

/// A `nef::BackendFactory` building [`LoihiSim`]s with these options.
pub fn loihi_backend(opts: LoihiOptions) -> nef::BackendFactory {
    Arc::new(move |net: &Network, dt: f64, seed: u64| {
        LoihiSim::new(net, dt, seed, &opts)
            .map(|s| Box::new(s) as Box<dyn nef::Backend>)
            .map_err(|e| e.into_build_error("loihi"))
    })
}
