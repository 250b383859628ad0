//! The CPU reference simulator (reference note A.4): Nengo's step order and delays — one step of
//! delay per filtered hop, none for `synapse=None` — ZOH Lowpass filters and event-driven
//! decoding (the decoder rows of the neurons that spiked are summed).
//!
//! One step at time t = n·dt:
//! 1. inputs reset; every filtered connection adds its filter state (from the end of step n−1);
//! 2. objects run level by level in the order of the `synapse=None` graph: nodes compute their
//!    output, ensembles encode and step their neurons (in parallel), then the unfiltered
//!    connections leaving that level add their value into their targets;
//! 3. every filtered connection updates its state from this step's value: `X ← a·X + (1 − a)·u`;
//! 4. probes record (a filtered probe records its state before its own update, like Nengo).
//!
//! Determinism: every sum runs in a fixed order inside one task, so the bits do not depend on the
//! thread count.

use crate::builder::{
    apply_transform, build, check_output, BuildOptions, Model, ProbeSource, Signal, Sink, Source,
};
use crate::error::{BuildError, SimError};
use crate::network::{Network, NodeId, NodeOutput, ProbeId};
use crate::neurons::{NeuronState, StepOutput};
use std::sync::Arc;

/// Options of a simulator.
#[derive(Clone, Default)]
pub struct SimOptions {
    /// Worker threads; `None` = all cores, `Some(1)` = single-threaded.
    pub threads: Option<usize>,
    /// Build options (decoder cache, progress).
    pub build: BuildOptions,
}

/// Recorded data of one probe: one row per recorded step.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ProbeData {
    /// Values per row.
    pub width: usize,
    /// Simulated time of each row in seconds.
    pub times: Vec<f64>,
    /// Row-major values.
    pub data: Vec<f64>,
}

impl ProbeData {
    /// Number of recorded rows.
    pub fn rows(&self) -> usize {
        self.times.len()
    }
    /// Row `i`.
    pub fn row(&self, i: usize) -> &[f64] {
        &self.data[i * self.width..(i + 1) * self.width]
    }
    /// Column `k` as a vector.
    pub fn column(&self, k: usize) -> Vec<f64> {
        (0..self.rows())
            .map(|i| self.data[i * self.width + k])
            .collect()
    }
}

/// A simulator of a built network: the CPU [`Simulator`] here, the neuromorphic chip models in
/// the `neuromorphic` crate. Everything a closed loop needs, independent of the backend.
pub trait Backend: Send {
    /// Short backend name, e.g. `cpu`, `loihi`, `spinnaker`.
    fn name(&self) -> &str;
    /// Time step in seconds.
    fn dt(&self) -> f64;
    /// Simulated time in seconds.
    fn time(&self) -> f64;
    /// Runs `steps` steps.
    fn run_steps(&mut self, steps: u64) -> Result<(), SimError>;
    /// Sets the value of an `External` node; it holds until set again.
    fn set_input(&mut self, node: NodeId, value: &[f64]) -> Result<(), SimError>;
    /// Recorded data of a probe.
    fn data(&self, probe: ProbeId) -> &ProbeData;
    /// Takes the recorded data of a probe out (recording continues empty).
    fn take_data(&mut self, probe: ProbeId) -> ProbeData;
    /// Indices of the neurons of an ensemble that spiked in the last step.
    fn spiked(&self, ens: crate::network::EnsembleId) -> &[u32];
    /// Work counters since the last reset.
    fn counters(&self) -> SimCounters;
    /// Neurons simulated (all kinds the backend adds, e.g. decode neurons, included).
    fn n_neurons(&self) -> usize;
    /// Resets to t = 0 with the initial state.
    fn reset(&mut self);
    /// Backend-specific figures of the run so far, as (name with unit, value) pairs, e.g.
    /// modelled on-chip time or modelled energy of a chip model. The CPU backend has none.
    fn report(&self) -> Vec<(String, f64)> {
        Vec::new()
    }
}

/// Builds a backend for a network: (network, dt in s, seed) → backend. Lets crates that know
/// only `nef` (e.g. `cpg`) run on any backend the application chooses.
pub type BackendFactory =
    Arc<dyn Fn(&Network, f64, u64) -> Result<Box<dyn Backend>, BuildError> + Send + Sync>;

/// The CPU backend factory with these options.
pub fn cpu_backend(opts: SimOptions) -> BackendFactory {
    Arc::new(move |net: &Network, dt: f64, seed: u64| {
        Simulator::with_options(net, dt, seed, opts.clone())
            .map(|s| Box::new(s) as Box<dyn Backend>)
    })
}

impl Backend for Simulator {
    fn name(&self) -> &str {
        "cpu"
    }
    fn dt(&self) -> f64 {
        Simulator::dt(self)
    }
    fn time(&self) -> f64 {
        Simulator::time(self)
    }
    fn run_steps(&mut self, steps: u64) -> Result<(), SimError> {
        Simulator::run_steps(self, steps)
    }
    fn set_input(&mut self, node: NodeId, value: &[f64]) -> Result<(), SimError> {
        Simulator::set_input(self, node, value)
    }
    fn data(&self, probe: ProbeId) -> &ProbeData {
        Simulator::data(self, probe)
    }
    fn take_data(&mut self, probe: ProbeId) -> ProbeData {
        Simulator::take_data(self, probe)
    }
    fn spiked(&self, ens: crate::network::EnsembleId) -> &[u32] {
        Simulator::spiked(self, ens)
    }
    fn counters(&self) -> SimCounters {
        Simulator::counters(self).clone()
    }
    fn n_neurons(&self) -> usize {
        self.model().n_neurons()
    }
    fn reset(&mut self) {
        Simulator::reset(self)
    }
}

/// Counters of work done, for runtime and energy models.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SimCounters {
    /// Steps run.
    pub steps: u64,
    /// Neuron updates (neurons × steps).
    pub neuron_updates: u64,
    /// Spikes emitted.
    pub spikes: u64,
    /// Decoder-row additions (spikes × outgoing decoded values).
    pub synaptic_events: u64,
}

struct EnsState {
    /// Scaled encoders, dimension-major (d × n), for the contiguous encode loop.
    enc_t: Vec<f64>,
    input: Vec<f64>,
    neuron_in: Vec<f64>,
    current: Vec<f64>,
    state: NeuronState,
    out: StepOutput,
    record_current: bool,
    /// The distinct decoder columns of every decoded connection and probe from this ensemble
    /// side by side (row-major `n × dec_width`, rows padded to a multiple of 4; see
    /// [`merge_decoders`]): one pass over the spikes decodes them all, right after the step.
    dec_w: Vec<f64>,
    dec_width: usize,
    /// This step's decoded values (`dec_width`), already multiplied by the spike height.
    dec_val: Vec<f64>,
}

struct ConnState {
    /// Decoded sources: per output component, (column of the pre ensemble's `dec_val`, factor).
    dec: Vec<(usize, f64)>,
    value: Vec<f64>,
    filt: Vec<f64>,
    scratch: Vec<f64>,
}

struct ProbeState {
    /// Decoded probes: per component, (column of the ensemble's `dec_val`, factor).
    dec: Vec<(usize, f64)>,
    value: Vec<f64>,
    filt: Vec<f64>,
    scratch: Vec<f64>,
    data: ProbeData,
}

/// Runs a built [`Model`] step by step.
pub struct Simulator {
    model: Arc<Model>,
    /// The threads of the per-step parallel loops (helpers + the calling thread).
    team: crate::team::Team,
    n_steps: u64,
    ens: Vec<EnsState>,
    node_in: Vec<Vec<f64>>,
    node_out: Vec<Vec<f64>>,
    conns: Vec<ConnState>,
    probes: Vec<ProbeState>,
    /// per level: nodes, ensembles, unfiltered connections whose pre is in the level
    plan: Vec<(Vec<usize>, Vec<usize>, Vec<usize>)>,
    ens_level: Vec<usize>,
    filtered: Vec<usize>,
    /// Rough cost of the filtered-connection updates of one step (values + 64 per function).
    filtered_work: usize,
    parallel: bool,
    counters: SimCounters,
    fanout: Vec<u64>,
}

fn signal_object(s: &Signal, n_ens: usize) -> usize {
    match s {
        Signal::NodeOut(n) => n_ens + n,
        Signal::DirectEns(e) | Signal::Neurons(e) => *e,
    }
}

/// The decoders of one ensemble's decoded outputs, merged (see [`merge_decoders`]).
struct MergedDecoders {
    /// Distinct columns, row-major `n × width`.
    weights: Vec<f64>,
    width: usize,
    /// Per output, per component: (column, factor) with output = factor · decoded column.
    maps: Vec<Vec<(usize, f64)>>,
}

/// Most columns compared pairwise when merging (beyond, every column is kept as is).
const MERGE_MAX_COLUMNS: usize = 64;

/// Puts the decoder columns of all of an ensemble's decoded outputs (`(width, n × width
/// row-major weights)` each) side by side, keeping only one of columns that are exact scalar
/// multiples of each other: a column `c` is mapped to an earlier kept column `b` with factor
/// `a` when `a·b_i == c_i` bit for bit for every neuron (duplicates, scaled identities and
/// slices of the same function, e.g. a probe, a recurrent connection ×0.5 and a feed-forward
/// connection of one ensemble). Decoding then costs one pass over the spikes for all outputs
/// and touches each spiking neuron's row once; the outputs are `a × Σ b_i` instead of
/// `Σ a·b_i` (a rounding difference only).
fn merge_decoders(n: usize, parts: &[(usize, &[f64])]) -> MergedDecoders {
    let total: usize = parts.iter().map(|p| p.0).sum();
    let column = |p: usize, k: usize| {
        let (w, weights) = parts[p];
        (0..n).map(move |i| weights[i * w + k])
    };
    let mut kept: Vec<(usize, usize)> = Vec::new(); // (part, column)
    let mut maps: Vec<Vec<(usize, f64)>> = Vec::with_capacity(parts.len());
    for (p, &(w, _)) in parts.iter().enumerate() {
        let mut map = Vec::with_capacity(w);
        for k in 0..w {
            let found = if total <= MERGE_MAX_COLUMNS {
                kept.iter().enumerate().find_map(|(bi, &(bp, bk))| {
                    let first = column(bp, bk).zip(column(p, k)).find(|(b, _)| *b != 0.0)?;
                    let a = first.1 / first.0;
                    column(bp, bk)
                        .zip(column(p, k))
                        .all(|(b, c)| a * b == c)
                        .then_some((bi, a))
                })
            } else {
                None
            };
            map.push(found.unwrap_or_else(|| {
                kept.push((p, k));
                (kept.len() - 1, 1.0)
            }));
        }
        maps.push(map);
    }
    let width = kept.len().div_ceil(4) * 4;
    let mut weights = vec![0.0; n * width];
    for (col, &(p, k)) in kept.iter().enumerate() {
        for (i, x) in column(p, k).enumerate() {
            weights[i * width + col] = x;
        }
    }
    MergedDecoders {
        weights,
        width,
        maps,
    }
}

/// Below this much filtered-connection work per step (see `Simulator::filtered_work`) the
/// updates run on one thread: a parallel region costs more than a few hundred small updates.
const PAR_FILTER_WORK: usize = 8192;

/// Sums the decoder rows of the spiking neurons (or weights · rates), times the spike height.
#[inline]
fn decode(weights: &[f64], width: usize, out: &StepOutput, height: f64, value: &mut [f64]) {
    value.fill(0.0);
    if !out.rates.is_empty() {
        for (row, &r) in weights.chunks_exact(width).zip(&out.rates) {
            if r != 0.0 {
                for (v, w) in value.iter_mut().zip(row) {
                    *v += w * r;
                }
            }
        }
        return;
    }
    match width {
        1 => sum_rows::<1>(weights, &out.spiked, value),
        2 => sum_rows::<2>(weights, &out.spiked, value),
        3 => sum_rows::<3>(weights, &out.spiked, value),
        4 => sum_rows::<4>(weights, &out.spiked, value),
        8 => sum_rows::<8>(weights, &out.spiked, value),
        12 => sum_rows::<12>(weights, &out.spiked, value),
        16 => sum_rows::<16>(weights, &out.spiked, value),
        20 => sum_rows::<20>(weights, &out.spiked, value),
        24 => sum_rows::<24>(weights, &out.spiked, value),
        28 => sum_rows::<28>(weights, &out.spiked, value),
        32 => sum_rows::<32>(weights, &out.spiked, value),
        _ => {
            for &i in &out.spiked {
                let row = &weights[i as usize * width..(i as usize + 1) * width];
                for (v, w) in value.iter_mut().zip(row) {
                    *v += w;
                }
            }
        }
    }
    for v in value.iter_mut() {
        *v *= height;
    }
}

/// Σ of the decoder rows of the spiking neurons, for a fixed width `W` (the hot case).
#[inline(always)]
fn sum_rows<const W: usize>(weights: &[f64], spiked: &[u32], value: &mut [f64]) {
    // two accumulators (even and odd spikes) halve the chain of dependent additions
    let mut acc = [[0.0f64; W]; 2];
    let rows = weights.as_chunks::<W>().0;
    let pairs = spiked.as_chunks::<2>();
    const AHEAD: usize = 16;
    for (k, &[a, b]) in pairs.0.iter().enumerate() {
        // the rows are scattered over a matrix that is usually out of cache: ask for the rows
        // of the spikes a little ahead so their loads overlap
        #[cfg(target_arch = "x86_64")]
        if let Some(&[pa, pb]) = pairs.0.get(k + AHEAD / 2) {
            use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
            // SAFETY: prefetching is a hint; the addresses are inside `rows`
            unsafe {
                _mm_prefetch::<_MM_HINT_T0>(rows[pa as usize].as_ptr().cast());
                _mm_prefetch::<_MM_HINT_T0>(rows[pb as usize].as_ptr().cast());
            }
        }
        let (ra, rb) = (&rows[a as usize], &rows[b as usize]);
        for k in 0..W {
            acc[0][k] += ra[k];
            acc[1][k] += rb[k];
        }
    }
    for &i in pairs.1 {
        let row = &rows[i as usize];
        for k in 0..W {
            acc[0][k] += row[k];
        }
    }
    for k in 0..W {
        value[k] = acc[0][k] + acc[1][k];
    }
}

/// Dense neuron output (spike heights or rates) of a slice of a population.
fn neuron_vector(out: &StepOutput, height: f64, range: std::ops::Range<usize>, dst: &mut Vec<f64>) {
    dst.clear();
    if !out.rates.is_empty() {
        dst.extend_from_slice(&out.rates[range]);
        return;
    }
    dst.resize(range.len(), 0.0);
    for &i in &out.spiked {
        let i = i as usize;
        if range.contains(&i) {
            dst[i - range.start] += height;
        }
    }
}

fn zero_threads() -> BuildError {
    BuildError::InvalidParameter {
        object: "simulator".into(),
        field: "threads".into(),
        value: "0".into(),
        allowed: ">= 1".into(),
    }
}

impl Simulator {
    /// Builds `net` with time step `dt` (s) and master `seed`, default options (all threads,
    /// decoder cache from the environment).
    pub fn new(net: &Network, dt: f64, seed: u64) -> Result<Self, BuildError> {
        Self::with_options(net, dt, seed, SimOptions::default())
    }

    /// Builds `net` with explicit options.
    pub fn with_options(
        net: &Network,
        dt: f64,
        seed: u64,
        opts: SimOptions,
    ) -> Result<Self, BuildError> {
        let pool = Self::make_pool(opts.threads)?;
        // the build honours the thread count too (decoder solves run one ensemble per thread)
        let model = match &pool {
            Some(p) => p.install(|| build(net, dt, seed, &opts.build))?,
            None => match rayon::ThreadPoolBuilder::new().num_threads(1).build() {
                Ok(one) => one.install(|| build(net, dt, seed, &opts.build))?,
                Err(_) => build(net, dt, seed, &opts.build)?,
            },
        };
        Self::assemble(Arc::new(model), opts.threads)
    }

    /// A simulator of an already built model.
    pub fn from_model(model: Arc<Model>, threads: Option<usize>) -> Result<Self, BuildError> {
        Self::assemble(model, threads)
    }

    fn make_pool(threads: Option<usize>) -> Result<Option<rayon::ThreadPool>, BuildError> {
        match threads {
            Some(0) => Err(zero_threads()),
            Some(1) => Ok(None),
            t => rayon::ThreadPoolBuilder::new()
                .num_threads(t.unwrap_or(0))
                .build()
                .map(Some)
                .map_err(|e| BuildError::InvalidParameter {
                    object: "simulator".into(),
                    field: "threads".into(),
                    value: format!("{t:?}"),
                    allowed: format!("a thread pool that can be created ({e})"),
                }),
        }
    }

    fn assemble(model: Arc<Model>, threads: Option<usize>) -> Result<Self, BuildError> {
        if threads == Some(0) {
            return Err(zero_threads());
        }
        let threads =
            threads.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
        let n_ens = model.ensembles.len();
        // small models step on the calling thread alone: no helper threads are started
        let parallel = threads > 1 && model.n_neurons() >= 2000 && n_ens > 1;
        let helpers = if parallel { threads - 1 } else { 0 };
        let team = crate::team::Team::new(helpers).map_err(|e| BuildError::InvalidParameter {
            object: "simulator".into(),
            field: "threads".into(),
            value: threads.to_string(),
            allowed: format!("a number of threads that can be started ({e})"),
        })?;
        let mut obj_level = vec![0usize; n_ens + model.nodes.len()];
        for (l, objs) in model.levels.iter().enumerate() {
            for &o in objs {
                obj_level[o] = l;
            }
        }
        let mut plan: Vec<(Vec<usize>, Vec<usize>, Vec<usize>)> = model
            .levels
            .iter()
            .map(|objs| {
                let nodes = objs
                    .iter()
                    .filter(|&&o| o >= n_ens)
                    .map(|&o| o - n_ens)
                    .collect();
                let ens = objs.iter().copied().filter(|&o| o < n_ens).collect();
                (nodes, ens, Vec::new())
            })
            .collect();
        let mut filtered = Vec::new();
        let mut fanout = vec![0u64; n_ens];
        for (ci, c) in model.connections.iter().enumerate() {
            let pre_obj = match &c.source {
                Source::Decoded { ens, .. } => {
                    fanout[*ens] += c.size_out as u64;
                    *ens
                }
                Source::Value { signal, .. } => signal_object(signal, n_ens),
            };
            if c.filter_a.is_some() {
                filtered.push(ci);
            } else {
                plan[obj_level[pre_obj]].2.push(ci);
            }
        }
        let filtered_work = filtered
            .iter()
            .map(|&ci| {
                let c = &model.connections[ci];
                let f = matches!(
                    &c.source,
                    Source::Value {
                        function: Some(_),
                        ..
                    }
                );
                c.size_out + if f { 64 } else { 0 }
            })
            .sum();
        let mut sim = Simulator {
            ens: Vec::new(),
            node_in: Vec::new(),
            node_out: Vec::new(),
            conns: Vec::new(),
            probes: Vec::new(),
            plan,
            ens_level: (0..n_ens).map(|e| obj_level[e]).collect(),
            filtered,
            filtered_work,
            parallel,
            counters: SimCounters::default(),
            fanout,
            n_steps: 0,
            team,
            model,
        };
        sim.reset();
        Ok(sim)
    }

    /// Resets time, neuron state (initial voltages), filters, external inputs and probe data.
    pub fn reset(&mut self) {
        let m = &self.model;
        let record_current: Vec<bool> = (0..m.ensembles.len())
            .map(|e| {
                m.probes
                    .iter()
                    .any(|p| matches!(p.source, ProbeSource::Current(x) if x == e))
            })
            .collect();
        // merged decoders: the folded decoders of each decoded connection, then probe
        let mut parts: Vec<Vec<(usize, &[f64])>> = vec![Vec::new(); m.ensembles.len()];
        let mut conn_part = vec![None; m.connections.len()];
        let mut probe_part = vec![None; m.probes.len()];
        for (ci, c) in m.connections.iter().enumerate() {
            if let Source::Decoded { ens, weights } = &c.source {
                conn_part[ci] = Some((*ens, parts[*ens].len()));
                parts[*ens].push((c.size_out, weights));
            }
        }
        for (pi, p) in m.probes.iter().enumerate() {
            if let ProbeSource::Decoded { ens, weights } = &p.source {
                probe_part[pi] = Some((*ens, parts[*ens].len()));
                parts[*ens].push((p.slice.len(), weights));
            }
        }
        let mut merged: Vec<MergedDecoders> = m
            .ensembles
            .iter()
            .zip(&parts)
            .map(|(e, parts)| merge_decoders(e.n_neurons, parts))
            .collect();
        let mut take_map = |part: Option<(usize, usize)>| match part {
            Some((e, k)) => std::mem::take(&mut merged[e].maps[k]),
            None => Vec::new(),
        };
        let conn_dec: Vec<_> = conn_part.iter().map(|&p| take_map(p)).collect();
        let probe_dec: Vec<_> = probe_part.iter().map(|&p| take_map(p)).collect();
        self.ens = m
            .ensembles
            .iter()
            .zip(record_current)
            .zip(merged)
            .map(|((e, rc), md)| EnsState {
                dec_w: md.weights,
                dec_width: md.width,
                dec_val: vec![0.0; md.width],
                enc_t: crate::neurons::transpose_encoders(
                    &e.scaled_encoders,
                    e.n_neurons,
                    e.dimensions,
                ),
                input: vec![0.0; e.dimensions],
                neuron_in: if e.has_neuron_input {
                    vec![0.0; e.n_neurons]
                } else {
                    Vec::new()
                },
                current: Vec::with_capacity(e.n_neurons),
                state: e
                    .neuron
                    .as_ref()
                    .map(|t| t.init_state(e.initial_voltage.clone()))
                    .unwrap_or_default(),
                out: StepOutput::default(),
                record_current: rc,
            })
            .collect();
        self.node_in = m.nodes.iter().map(|n| vec![0.0; n.size_in()]).collect();
        self.node_out = m
            .nodes
            .iter()
            .map(|n| match &n.output {
                NodeOutput::Constant(v) => v.clone(),
                _ => vec![0.0; n.size_out()],
            })
            .collect();
        self.conns = m
            .connections
            .iter()
            .zip(conn_dec)
            .map(|(c, dec)| ConnState {
                dec,
                value: vec![0.0; c.size_out],
                filt: vec![0.0; c.size_out],
                scratch: Vec::new(),
            })
            .collect();
        self.probes = m
            .probes
            .iter()
            .zip(probe_dec)
            .map(|(p, dec)| {
                let w = p.slice.len();
                ProbeState {
                    dec,
                    value: vec![0.0; w],
                    filt: vec![0.0; w],
                    scratch: Vec::new(),
                    data: ProbeData {
                        width: w,
                        ..Default::default()
                    },
                }
            })
            .collect();
        self.n_steps = 0;
        self.counters = SimCounters::default();
    }

    /// The built model.
    pub fn model(&self) -> &Arc<Model> {
        &self.model
    }
    /// Time step in seconds.
    pub fn dt(&self) -> f64 {
        self.model.dt
    }
    /// Steps run since the last reset.
    pub fn n_steps(&self) -> u64 {
        self.n_steps
    }
    /// Simulated time in seconds.
    pub fn time(&self) -> f64 {
        self.n_steps as f64 * self.model.dt
    }
    /// Work counters since the last reset.
    pub fn counters(&self) -> &SimCounters {
        &self.counters
    }
    /// Recorded data of a probe.
    pub fn data(&self, p: ProbeId) -> &ProbeData {
        &self.probes[p.0].data
    }
    /// Takes the recorded data of a probe out of the simulator (recording continues empty).
    pub fn take_data(&mut self, p: ProbeId) -> ProbeData {
        let w = self.probes[p.0].data.width;
        std::mem::replace(
            &mut self.probes[p.0].data,
            ProbeData {
                width: w,
                ..Default::default()
            },
        )
    }
    /// Indices of the neurons of ensemble `e` that spiked in the last step.
    pub fn spiked(&self, e: crate::network::EnsembleId) -> &[u32] {
        &self.ens[e.0].out.spiked
    }
    /// Output of node `n` in the last step.
    pub fn node_output(&self, n: NodeId) -> &[f64] {
        &self.node_out[n.0]
    }

    /// Sets the value of an `External` node; it holds until set again.
    pub fn set_input(&mut self, n: NodeId, value: &[f64]) -> Result<(), SimError> {
        let model = &self.model;
        let Some(node) = model.nodes.get(n.0) else {
            return Err(SimError::BadInput {
                object: format!("node {}", n.0),
                problem: "no such node".into(),
            });
        };
        let name = if node.label.is_empty() {
            format!("node {}", n.0)
        } else {
            format!("node \"{}\"", node.label)
        };
        if !matches!(node.output, NodeOutput::External(_)) {
            return Err(SimError::BadInput {
                object: name,
                problem: "set_input needs an External node".into(),
            });
        }
        check_output(value, node.size_out()).map_err(|p| SimError::BadInput {
            object: name,
            problem: format!("value {p}"),
        })?;
        self.node_out[n.0].copy_from_slice(value);
        Ok(())
    }

    /// Runs for `seconds` of simulated time (rounded to whole steps).
    pub fn run(&mut self, seconds: f64) -> Result<(), SimError> {
        if !(seconds.is_finite() && seconds >= 0.0) {
            return Err(SimError::BadDuration { seconds });
        }
        let steps = (seconds / self.model.dt).round() as u64;
        self.run_steps(steps)
    }

    /// Runs `steps` steps.
    pub fn run_steps(&mut self, steps: u64) -> Result<(), SimError> {
        (0..steps).try_for_each(|_| self.step_inner())
    }

    /// Runs one step.
    pub fn step(&mut self) -> Result<(), SimError> {
        self.run_steps(1)
    }

    fn step_inner(&mut self) -> Result<(), SimError> {
        let model = self.model.clone();
        let dt = model.dt;
        self.n_steps += 1;
        let step = self.n_steps;
        let t = step as f64 * dt;
        let bad = |object: &str, problem: String| SimError::BadValue {
            object: object.to_string(),
            step,
            time_s: t,
            problem,
        };

        // 1. reset accumulators, add filtered connection outputs (state from the previous step)
        for e in &mut self.ens {
            e.input.fill(0.0);
            e.neuron_in.fill(0.0);
        }
        for v in &mut self.node_in {
            v.fill(0.0);
        }
        for &ci in &self.filtered {
            let c = &model.connections[ci];
            add_to_sink(
                &model,
                &c.sink,
                &self.conns[ci].filt,
                &mut self.ens,
                &mut self.node_in,
            );
        }

        // 2. levels of the synapse=None graph
        for (level, (nodes, ens_ids, unfiltered)) in self.plan.iter().enumerate() {
            for &n in nodes {
                let node = &model.nodes[n];
                let name = || {
                    if node.label.is_empty() {
                        format!("node {n}")
                    } else {
                        format!("node \"{}\"", node.label)
                    }
                };
                match &node.output {
                    NodeOutput::Constant(_) | NodeOutput::External(_) => {}
                    NodeOutput::Passthrough(_) => {
                        let (i, o) = (&self.node_in[n], &mut self.node_out[n]);
                        o.copy_from_slice(i);
                    }
                    NodeOutput::Time { size_out, f } => {
                        let y = f(t);
                        check_output(&y, *size_out)
                            .map_err(|p| bad(&name(), format!("output {p}")))?;
                        self.node_out[n].copy_from_slice(&y);
                    }
                    NodeOutput::TimeInput { size_out, f, .. } => {
                        let y = f(t, &self.node_in[n]);
                        check_output(&y, *size_out)
                            .map_err(|p| bad(&name(), format!("output {p}")))?;
                        self.node_out[n].copy_from_slice(&y);
                    }
                }
            }
            let step_ens = |(i, st): (usize, &mut EnsState)| {
                let e = &model.ensembles[i];
                if let Some(t) = &e.neuron {
                    let extra = if e.has_neuron_input {
                        Some(st.neuron_in.as_slice())
                    } else {
                        None
                    };
                    if st.record_current {
                        crate::neurons::encode(
                            &e.bias,
                            &st.enc_t,
                            &st.input,
                            extra,
                            &mut st.current,
                        );
                        t.step(dt, &st.current, &mut st.state, &mut st.out);
                    } else {
                        t.step_encoded(
                            dt,
                            &e.bias,
                            &st.enc_t,
                            &st.input,
                            extra,
                            &mut st.current,
                            &mut st.state,
                            &mut st.out,
                        );
                    }
                    if st.dec_width > 0 {
                        let h = t.amplitude() / dt;
                        decode(&st.dec_w, st.dec_width, &st.out, h, &mut st.dec_val);
                    }
                }
            };
            if !ens_ids.is_empty() {
                let ens_level = &self.ens_level;
                if self.parallel && ens_ids.len() > 1 {
                    let ens = crate::team::SharedMut(self.ens.as_mut_ptr());
                    self.team.run(ens_ids.len(), &|k| {
                        let i = ens_ids[k];
                        // SAFETY: `ens_ids` are distinct indices into `self.ens`, and the team
                        // hands each k to one thread; `self.ens` outlives the loop.
                        let st = unsafe { &mut *ens.at(i) };
                        step_ens((i, st));
                    });
                } else {
                    self.ens
                        .iter_mut()
                        .enumerate()
                        .filter(|(i, _)| ens_level[*i] == level)
                        .for_each(step_ens);
                }
            }
            for &ci in unfiltered {
                let c = &model.connections[ci];
                let cs = &mut self.conns[ci];
                compute_value(&model, ci, &self.ens, &self.node_out, cs)
                    .map_err(|p| bad(&c.name, p))?;
                add_to_sink(
                    &model,
                    &c.sink,
                    &self.conns[ci].value,
                    &mut self.ens,
                    &mut self.node_in,
                );
            }
        }

        // 3. filtered connections update from this step's values
        {
            let ens = &self.ens;
            let node_out = &self.node_out;
            let update = |(ci, cs): (usize, &mut ConnState)| -> Result<(), SimError> {
                let c = &model.connections[ci];
                let Some(a) = c.filter_a else { return Ok(()) };
                compute_value(&model, ci, ens, node_out, cs).map_err(|p| bad(&c.name, p))?;
                let b = 1.0 - a;
                for (x, u) in cs.filt.iter_mut().zip(&cs.value) {
                    *x = a * *x + b * u;
                }
                Ok(())
            };
            if self.parallel && self.filtered_work > PAR_FILTER_WORK {
                let conns = crate::team::SharedMut(self.conns.as_mut_ptr());
                let first_error = std::sync::Mutex::new(None::<(usize, SimError)>);
                self.team.run(self.conns.len(), &|ci| {
                    // SAFETY: each connection index goes to one thread; `self.conns` outlives
                    // the loop.
                    let cs = unsafe { &mut *conns.at(ci) };
                    if let Err(e) = update((ci, cs)) {
                        let mut g = first_error.lock().unwrap_or_else(|p| p.into_inner());
                        // the lowest connection index wins, whichever thread found it first
                        if g.as_ref().is_none_or(|(c, _)| ci < *c) {
                            *g = Some((ci, e));
                        }
                    }
                });
                let first = first_error.into_inner().unwrap_or_else(|p| p.into_inner());
                if let Some((_, e)) = first {
                    return Err(e);
                }
            } else {
                self.conns.iter_mut().enumerate().try_for_each(update)?;
            }
        }

        // 4. probes
        for (pi, p) in model.probes.iter().enumerate() {
            let ps = &mut self.probes[pi];
            match &p.source {
                ProbeSource::Decoded { ens, .. } => {
                    let dv = &self.ens[*ens].dec_val;
                    for (v, &(col, a)) in ps.value.iter_mut().zip(&ps.dec) {
                        *v = a * dv[col];
                    }
                }
                ProbeSource::Signal(s) => {
                    read_signal(
                        &model,
                        s,
                        p.slice.clone(),
                        &self.ens,
                        &self.node_out,
                        &mut ps.scratch,
                    );
                    ps.value.copy_from_slice(&ps.scratch);
                }
                ProbeSource::EnsembleInput(e) => ps
                    .value
                    .copy_from_slice(&self.ens[*e].input[p.slice.clone()]),
                ProbeSource::Voltage(e) => ps
                    .value
                    .copy_from_slice(&self.ens[*e].state.voltage[p.slice.clone()]),
                ProbeSource::Current(e) => ps
                    .value
                    .copy_from_slice(&self.ens[*e].current[p.slice.clone()]),
            }
            let record = (step as f64) % p.period_steps < 1.0;
            if record && !p.keep_history {
                ps.data.data.clear();
                ps.data.times.clear();
            }
            match p.filter_a {
                Some(a) => {
                    if record {
                        ps.data.data.extend_from_slice(&ps.filt);
                        ps.data.times.push(t);
                    }
                    let b = 1.0 - a;
                    for (x, u) in ps.filt.iter_mut().zip(&ps.value) {
                        *x = a * *x + b * u;
                    }
                }
                None => {
                    if record {
                        ps.data.data.extend_from_slice(&ps.value);
                        ps.data.times.push(t);
                    }
                }
            }
        }

        // counters
        self.counters.steps += 1;
        for (i, (e, st)) in model.ensembles.iter().zip(&self.ens).enumerate() {
            self.counters.neuron_updates += e.n_neurons as u64;
            let s = st.out.spiked.len() as u64;
            self.counters.spikes += s;
            self.counters.synaptic_events += s * self.fanout[i];
        }
        Ok(())
    }
}

fn read_signal(
    model: &Model,
    s: &Signal,
    slice: std::ops::Range<usize>,
    ens: &[EnsState],
    node_out: &[Vec<f64>],
    dst: &mut Vec<f64>,
) {
    match s {
        Signal::NodeOut(n) => {
            dst.clear();
            dst.extend_from_slice(&node_out[*n][slice]);
        }
        Signal::DirectEns(e) => {
            dst.clear();
            dst.extend_from_slice(&ens[*e].input[slice]);
        }
        Signal::Neurons(e) => {
            let h = model.ensembles[*e]
                .neuron
                .as_ref()
                .map_or(0.0, |t| t.amplitude())
                / model.dt;
            neuron_vector(&ens[*e].out, h, slice, dst);
        }
    }
}

fn compute_value(
    model: &Model,
    ci: usize,
    ens: &[EnsState],
    node_out: &[Vec<f64>],
    cs: &mut ConnState,
) -> Result<(), String> {
    let c = &model.connections[ci];
    match &c.source {
        Source::Decoded { ens: e, .. } => {
            let dv = &ens[*e].dec_val;
            for (v, &(col, a)) in cs.value.iter_mut().zip(&cs.dec) {
                *v = a * dv[col];
            }
        }
        Source::Value {
            signal,
            slice,
            function,
            transform,
        } => {
            read_signal(model, signal, slice.clone(), ens, node_out, &mut cs.scratch);
            match function {
                Some((fsize, f)) => {
                    let y = f(&cs.scratch);
                    check_output(&y, *fsize)
                        .map_err(|p| format!("function {p} for input {:?}", cs.scratch))?;
                    apply_transform(transform, &y, &mut cs.value);
                }
                None => apply_transform(transform, &cs.scratch, &mut cs.value),
            }
        }
    }
    Ok(())
}

fn add_to_sink(
    model: &Model,
    sink: &Sink,
    value: &[f64],
    ens: &mut [EnsState],
    node_in: &mut [Vec<f64>],
) {
    match sink {
        Sink::EnsembleIn(e, r) => {
            for (x, v) in ens[*e].input[r.clone()].iter_mut().zip(value) {
                *x += v;
            }
        }
        Sink::NodeIn(n, r) => {
            for (x, v) in node_in[*n][r.clone()].iter_mut().zip(value) {
                *x += v;
            }
        }
        Sink::Currents(e) => {
            for (x, v) in ens[*e].neuron_in.iter_mut().zip(value) {
                *x += v;
            }
        }
        Sink::NeuronsIn(e, r) => {
            let gain = &model.ensembles[*e].gain[r.clone()];
            for ((x, v), g) in ens[*e].neuron_in[r.clone()].iter_mut().zip(value).zip(gain) {
                *x += g * v;
            }
        }
    }
}
