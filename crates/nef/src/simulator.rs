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
//! How the work is split (same results as the order above): each neural ensemble is one task
//! of the parallel loop of its level that also does the parts of steps 1 and 3 that are its
//! own: for an ensemble of level 0 (no `synapse=None` input), resetting its inputs and adding
//! its incoming filtered connections; for every ensemble, updating the filters of its outgoing
//! decoded connections. The filter states are double-buffered (read from `filt`, written to
//! `filt_next`, swapped at the end of the step), so a task never sees a state of this step.
//! The filters of connections from nodes and Direct ensembles are updated by one more item of
//! the loop (the tail item, taken by the first thread that runs out of its own ensembles);
//! nodes, the other sums and updates, and probes run on the calling thread. Each thread owns a
//! contiguous share of a level's ensembles and runs it forwards on even steps and backwards on
//! odd ones, so that a step starts on the ensembles whose arrays the last one left in that
//! thread's L2 cache (3–6 % on the paper CPG; see `team`).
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
    /// A chip model's figures of the run so far (wall-time breakdown, modelled chip time and
    /// energy); `None` for the CPU backend, which has none.
    fn report(&self) -> Option<BackendReport> {
        None
    }
}

/// What a chip model reports about a run so far ([`Backend::report`]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BackendReport {
    /// Wall time spent building and mapping the network (s).
    pub setup_wall_s: f64,
    /// Wall time spent stepping the emulated chip (s).
    pub execution_wall_s: f64,
    /// Wall time spent on the host side and its input/output (s).
    pub host_io_wall_s: f64,
    /// Modelled time the real chip would take for the steps run so far (s), where the model
    /// has one.
    pub modelled_chip_s: Option<f64>,
    /// Modelled energy of the steps run so far, where the model has one.
    pub energy: Option<EnergyReport>,
}

/// Modelled energy of a run (event counts × per-event energies of the chip: a model, not a
/// measurement), in J.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct EnergyReport {
    /// Neuron (compartment) updates (J).
    pub neuron_j: f64,
    /// Synaptic operations (J).
    pub synaptic_j: f64,
    /// Spike transmission (J).
    pub spike_j: f64,
    /// Sum of the above (J).
    pub total_j: f64,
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
    /// Where in `Simulator::hot` the scaled encoders (dimension-major, d × n, for the
    /// contiguous encode loop), the biases and the merged decoders (`dec_width` per row) are.
    enc_t: std::ops::Range<usize>,
    bias: std::ops::Range<usize>,
    dec_w: std::ops::Range<usize>,
    input: Vec<f64>,
    neuron_in: Vec<f64>,
    current: Vec<f64>,
    state: NeuronState,
    out: StepOutput,
    record_current: bool,
    /// Row length of the merged decoders: the distinct decoder columns of every decoded
    /// connection and probe from this ensemble side by side (row-major `n × dec_width`, rows
    /// padded to a multiple of 4; see [`merge_decoders`]): one pass over the spikes decodes
    /// them all, right after the step.
    dec_width: usize,
    /// This step's decoded values (`dec_width`), already multiplied by the spike height.
    dec_val: Vec<f64>,
}

struct ConnState {
    value: Vec<f64>,
    scratch: Vec<f64>,
}

/// A vector of `n` zeros with at least a cache line of spare capacity after them: small vectors
/// written by the tasks of a parallel loop then never share a cache line with each other
/// (false sharing between the cores), whatever the allocator puts next to them.
fn padded_zeros<T: Copy + Default>(n: usize) -> Vec<T> {
    let mut v = Vec::with_capacity(n + 64usize.div_ceil(std::mem::size_of::<T>().max(1)));
    v.resize(n, T::default());
    v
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
    /// The read-only arrays of every ensemble's step in one allocation (see `crate::hot`).
    hot: crate::hot::HotArrays,
    node_in: Vec<Vec<f64>>,
    node_out: Vec<Vec<f64>>,
    conns: Vec<ConnState>,
    /// Decoded connections: per output component, (column of the pre ensemble's `dec_val`,
    /// factor); empty for the others.
    conn_dec: Vec<Vec<(usize, f64)>>,
    /// Filter state of each connection (empty for unfiltered ones), as of the end of the last
    /// step; only read during a step.
    filt: Vec<Vec<f64>>,
    /// The filter states this step writes (swapped with `filt` at its end).
    filt_next: Vec<Vec<f64>>,
    probes: Vec<ProbeState>,
    /// per level: nodes, neural ensembles, unfiltered connections whose pre is in the level
    plan: Vec<(Vec<usize>, Vec<usize>, Vec<usize>)>,
    /// Per ensemble: its inputs are reset and its filtered inputs added inside its own task.
    own_inputs: Vec<bool>,
    /// Per ensemble: the filtered connections into it, ascending (used when `own_inputs`).
    incoming: Vec<Vec<usize>>,
    /// Per ensemble: the filtered decoded connections out of it, ascending (updated by its task).
    outgoing: Vec<Vec<usize>>,
    /// Filtered connections added into their sinks on the calling thread (sink not `own_inputs`).
    serial_sums: Vec<usize>,
    /// Per level: filtered connections from its nodes and Direct ensembles, updated by the last
    /// item of the level's ensemble loop.
    side_updates: Vec<Vec<usize>>,
    /// Filtered connections from neuron outputs, updated on the calling thread after the loops.
    serial_updates: Vec<usize>,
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
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: AVX2 is available (checked above)
        unsafe { sum_rows_avx2(weights, width, &out.spiked, value) };
    } else {
        sum_rows_any(weights, width, &out.spiked, value);
    }
    #[cfg(not(target_arch = "x86_64"))]
    sum_rows_any(weights, width, &out.spiked, value);
    for v in value.iter_mut() {
        *v *= height;
    }
}

/// [`sum_rows_any`] compiled for AVX2 (a row of 4 is one vector add instead of two).
///
/// # Safety
/// The CPU has AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn sum_rows_avx2(weights: &[f64], width: usize, spiked: &[u32], value: &mut [f64]) {
    sum_rows_any(weights, width, spiked, value);
}

/// Σ of the decoder rows of `spiked` into `value` (zeroed), for any row length `width`.
#[inline(always)]
fn sum_rows_any(weights: &[f64], width: usize, spiked: &[u32], value: &mut [f64]) {
    match width {
        1 => sum_rows::<1>(weights, spiked, value),
        2 => sum_rows::<2>(weights, spiked, value),
        3 => sum_rows::<3>(weights, spiked, value),
        4 => sum_rows::<4>(weights, spiked, value),
        8 => sum_rows::<8>(weights, spiked, value),
        12 => sum_rows::<12>(weights, spiked, value),
        16 => sum_rows::<16>(weights, spiked, value),
        20 => sum_rows::<20>(weights, spiked, value),
        24 => sum_rows::<24>(weights, spiked, value),
        28 => sum_rows::<28>(weights, spiked, value),
        32 => sum_rows::<32>(weights, spiked, value),
        _ => {
            for &i in spiked {
                let row = &weights[i as usize * width..(i as usize + 1) * width];
                for (v, w) in value.iter_mut().zip(row) {
                    *v += w;
                }
            }
        }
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
                .map_err(|e| BuildError::ThreadPool {
                    threads: t.unwrap_or(0),
                    reason: e.to_string(),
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
        let team = crate::team::Team::new(helpers).map_err(|e| BuildError::ThreadTeam {
            helpers,
            threads,
            reason: e.to_string(),
        })?;
        let mut obj_level = vec![0usize; n_ens + model.nodes.len()];
        for (l, objs) in model.levels.iter().enumerate() {
            for &o in objs {
                obj_level[o] = l;
            }
        }
        let neural = |e: usize| model.ensembles[e].neuron.is_some();
        let mut plan: Vec<(Vec<usize>, Vec<usize>, Vec<usize>)> = model
            .levels
            .iter()
            .map(|objs| {
                let nodes = objs
                    .iter()
                    .filter(|&&o| o >= n_ens)
                    .map(|&o| o - n_ens)
                    .collect();
                // Direct ensembles have nothing to step: their value is their input
                let ens = objs
                    .iter()
                    .copied()
                    .filter(|&o| o < n_ens && neural(o))
                    .collect();
                (nodes, ens, Vec::new())
            })
            .collect();
        // an ensemble of level 0 has no synapse=None input, so all of its input is the sum of
        // its filtered connections, which its task can form itself
        let own_inputs: Vec<bool> = (0..n_ens).map(|e| neural(e) && obj_level[e] == 0).collect();
        let mut incoming = vec![Vec::new(); n_ens];
        let mut outgoing = vec![Vec::new(); n_ens];
        let (mut serial_sums, mut serial_updates) = (Vec::new(), Vec::new());
        let mut side_updates = vec![Vec::new(); plan.len()];
        let mut fanout = vec![0u64; n_ens];
        for (ci, c) in model.connections.iter().enumerate() {
            let pre_obj = match &c.source {
                Source::Decoded { ens, .. } => {
                    fanout[*ens] += c.size_out as u64;
                    *ens
                }
                Source::Value { signal, .. } => signal_object(signal, n_ens),
            };
            if c.filter_a.is_none() {
                plan[obj_level[pre_obj]].2.push(ci);
                continue;
            }
            let sink_ens = match &c.sink {
                Sink::EnsembleIn(e, _) | Sink::NeuronsIn(e, _) | Sink::Currents(e) => Some(*e),
                Sink::NodeIn(..) => None,
            };
            match sink_ens {
                Some(e) if own_inputs[e] => incoming[e].push(ci),
                _ => serial_sums.push(ci),
            }
            match &c.source {
                Source::Decoded { ens, .. } => outgoing[*ens].push(ci),
                // a node's output is final once its level's nodes ran, a Direct ensemble's
                // value (its input) once its level starts: the update can run inside that
                // level's ensemble loop
                Source::Value {
                    signal: Signal::NodeOut(_) | Signal::DirectEns(_),
                    ..
                } => side_updates[obj_level[pre_obj]].push(ci),
                Source::Value { .. } => serial_updates.push(ci),
            }
        }
        let mut sim = Simulator {
            ens: Vec::new(),
            hot: crate::hot::HotArrays::with_capacity(0),
            node_in: Vec::new(),
            node_out: Vec::new(),
            conns: Vec::new(),
            conn_dec: Vec::new(),
            filt: Vec::new(),
            filt_next: Vec::new(),
            probes: Vec::new(),
            plan,
            own_inputs,
            incoming,
            outgoing,
            serial_sums,
            side_updates,
            serial_updates,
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
        let hot_len: usize = m
            .ensembles
            .iter()
            .zip(&merged)
            .map(|(e, md)| e.scaled_encoders.len() + e.bias.len() + md.weights.len())
            .sum();
        let mut hot = crate::hot::HotArrays::with_capacity(hot_len);
        let mut put = |x: &[f64]| hot.push(x);
        self.ens = m
            .ensembles
            .iter()
            .zip(record_current)
            .zip(merged)
            .map(|((e, rc), md)| EnsState {
                enc_t: put(&crate::neurons::transpose_encoders(
                    &e.scaled_encoders,
                    e.n_neurons,
                    e.dimensions,
                )),
                bias: put(&e.bias),
                dec_w: put(&md.weights),
                dec_width: md.width,
                dec_val: padded_zeros(md.width),
                input: padded_zeros(e.dimensions),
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
        self.hot = hot;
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
            .map(|c| ConnState {
                value: vec![0.0; c.size_out],
                scratch: Vec::new(),
            })
            .collect();
        self.conn_dec = conn_dec;
        let filter_states = || -> Vec<Vec<f64>> {
            m.connections
                .iter()
                .map(|c| padded_zeros(if c.filter_a.is_some() { c.size_out } else { 0 }))
                .collect()
        };
        self.filt = filter_states();
        self.filt_next = filter_states();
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

        // 1. reset accumulators, add filtered connection outputs (state from the previous step);
        //    the ensembles with `own_inputs` do this in their task (step_ensemble)
        for (e, own) in self.ens.iter_mut().zip(&self.own_inputs) {
            if !own {
                e.input.fill(0.0);
                e.neuron_in.fill(0.0);
            }
        }
        for v in &mut self.node_in {
            v.fill(0.0);
        }
        for &ci in &self.serial_sums {
            let sink = &model.connections[ci].sink;
            add_to_sink(
                &model,
                sink,
                &self.filt[ci],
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
            // the filter updates of step 3 that depend on this level's nodes and Direct
            // ensembles only: one more item of the level's loop, its tail item, taken by
            // whichever thread runs out of its own ensembles first
            let side_error = std::sync::Mutex::new(None::<SimError>);
            let conns = crate::team::SharedMut(self.conns.as_mut_ptr());
            let filt_next = crate::team::SharedMut(self.filt_next.as_mut_ptr());
            let ens = crate::team::SharedMut(self.ens.as_mut_ptr());
            let side = || {
                for &ci in &self.side_updates[level] {
                    let c = &model.connections[ci];
                    let a = c.filter_a.expect("a filtered connection");
                    // SAFETY: the ensemble tasks touch neither `conns` nor the next states of
                    // connections from nodes and Direct ensembles, and the signals read here
                    // (node outputs, Direct ensembles' inputs) are not written during the loop
                    let (cs, next) = unsafe { (&mut *conns.at(ci), &mut *filt_next.at(ci)) };
                    // SAFETY: only Direct ensembles are read (no task steps them)
                    let ens_at = |e: usize| unsafe { &*ens.at(e) };
                    if let Err(p) =
                        compute_value(&model, ci, ens_at, &self.node_out, &self.conn_dec[ci], cs)
                    {
                        let mut g = side_error.lock().unwrap_or_else(|p| p.into_inner());
                        *g = Some(bad(&c.name, p));
                        return;
                    }
                    lowpass_update(a, &self.filt[ci], &cs.value, next);
                }
            };
            let task = EnsembleTask {
                model: &model,
                own_inputs: &self.own_inputs,
                incoming: &self.incoming,
                outgoing: &self.outgoing,
                filt: &self.filt,
                filt_next,
                dec: &self.conn_dec,
                hot: self.hot.as_slice(),
            };
            let run = |k: usize| {
                let Some(&i) = ens_ids.get(k) else {
                    return side();
                };
                // SAFETY: `ens_ids` are distinct indices into `self.ens`, and the team hands each
                // k to one thread; `self.ens` outlives the loop.
                let st = unsafe { &mut *ens.at(i) };
                // SAFETY: the connections in `outgoing[i]` have ensemble i as their only pre, so
                // no other task of this loop touches their next state; `filt` is not written
                // during the loop.
                unsafe { task.step_ensemble(i, st) };
            };
            // odd steps run each thread's ensembles backwards: see `team`
            self.team
                .run(ens_ids.len() + 1, self.n_steps % 2 == 1, &run);
            if let Some(e) = side_error.into_inner().unwrap_or_else(|p| p.into_inner()) {
                return Err(e);
            }
            for &ci in unfiltered {
                let c = &model.connections[ci];
                let cs = &mut self.conns[ci];
                compute_value(
                    &model,
                    ci,
                    |e| &self.ens[e],
                    &self.node_out,
                    &self.conn_dec[ci],
                    cs,
                )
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

        // 3. the filtered connections updated neither by an ensemble's task nor by a loop item
        //    (those from neuron outputs) update from this step's values; then the new states
        //    become current
        for &ci in &self.serial_updates {
            let c = &model.connections[ci];
            let a = c.filter_a.expect("a filtered connection");
            let cs = &mut self.conns[ci];
            compute_value(
                &model,
                ci,
                |e| &self.ens[e],
                &self.node_out,
                &self.conn_dec[ci],
                cs,
            )
            .map_err(|p| bad(&c.name, p))?;
            lowpass_update(a, &self.filt[ci], &cs.value, &mut self.filt_next[ci]);
        }
        std::mem::swap(&mut self.filt, &mut self.filt_next);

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
                        |e| &self.ens[e],
                        &self.node_out,
                        &mut ps.scratch,
                    );
                    ps.value.copy_from_slice(&ps.scratch);
                }
                ProbeSource::EnsembleInput(e) => ps
                    .value
                    .copy_from_slice(&self.ens[*e].input[p.slice.clone()]),
                ProbeSource::Voltage(e) => {
                    let st = &self.ens[*e].state;
                    for (x, i) in ps.value.iter_mut().zip(p.slice.clone()) {
                        *x = st.voltage_at(i);
                    }
                }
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

/// `ens(e)` is ensemble e's state (a function, so an item of a parallel loop can reach the
/// ensembles it reads without borrowing the others).
fn read_signal<'a>(
    model: &Model,
    s: &Signal,
    slice: std::ops::Range<usize>,
    ens: impl Fn(usize) -> &'a EnsState,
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
            dst.extend_from_slice(&ens(*e).input[slice]);
        }
        Signal::Neurons(e) => {
            let h = model.ensembles[*e]
                .neuron
                .as_ref()
                .map_or(0.0, |t| t.amplitude())
                / model.dt;
            neuron_vector(&ens(*e).out, h, slice, dst);
        }
    }
}

fn compute_value<'a>(
    model: &Model,
    ci: usize,
    ens: impl Fn(usize) -> &'a EnsState,
    node_out: &[Vec<f64>],
    dec: &[(usize, f64)],
    cs: &mut ConnState,
) -> Result<(), String> {
    let c = &model.connections[ci];
    match &c.source {
        Source::Decoded { ens: e, .. } => {
            let dv = &ens(*e).dec_val;
            for (v, &(col, a)) in cs.value.iter_mut().zip(dec) {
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
        Sink::NodeIn(n, r) => {
            for (x, v) in node_in[*n][r.clone()].iter_mut().zip(value) {
                *x += v;
            }
        }
        Sink::EnsembleIn(e, _) | Sink::Currents(e) | Sink::NeuronsIn(e, _) => {
            add_into_ensemble(model, sink, value, &mut ens[*e]);
        }
    }
}

/// [`add_to_sink`] for a sink in ensemble `st` (a node sink is ignored).
fn add_into_ensemble(model: &Model, sink: &Sink, value: &[f64], st: &mut EnsState) {
    match sink {
        Sink::EnsembleIn(_, r) => {
            for (x, v) in st.input[r.clone()].iter_mut().zip(value) {
                *x += v;
            }
        }
        Sink::Currents(_) => {
            for (x, v) in st.neuron_in.iter_mut().zip(value) {
                *x += v;
            }
        }
        Sink::NeuronsIn(e, r) => {
            let gain = &model.ensembles[*e].gain[r.clone()];
            for ((x, v), g) in st.neuron_in[r.clone()].iter_mut().zip(value).zip(gain) {
                *x += g * v;
            }
        }
        Sink::NodeIn(..) => {}
    }
}

/// ZOH Lowpass step `X_next = a·X + (1 − a)·u`.
#[inline]
fn lowpass_update(a: f64, x: &[f64], u: &[f64], next: &mut [f64]) {
    let b = 1.0 - a;
    for ((n, x), u) in next.iter_mut().zip(x).zip(u) {
        *n = a * *x + b * u;
    }
}

/// What the task of one neural ensemble reads and writes (see the module docs).
struct EnsembleTask<'a> {
    model: &'a Model,
    own_inputs: &'a [bool],
    incoming: &'a [Vec<usize>],
    outgoing: &'a [Vec<usize>],
    filt: &'a [Vec<f64>],
    filt_next: crate::team::SharedMut<Vec<f64>>,
    /// `Simulator::hot`.
    hot: &'a [f64],
    /// `Simulator::conn_dec`.
    dec: &'a [Vec<(usize, f64)>],
}

impl EnsembleTask<'_> {
    /// Ensemble `i`'s part of a step: its inputs (if `own_inputs`), encode + neuron step,
    /// decode, and the filter updates of its outgoing decoded connections.
    ///
    /// # Safety
    /// `st` is ensemble `i`'s state, and no other thread touches the `filt_next` entries of
    /// `outgoing[i]` meanwhile (each connection has one pre).
    unsafe fn step_ensemble(&self, i: usize, st: &mut EnsState) {
        let model = self.model;
        let dt = model.dt;
        let e = &model.ensembles[i];
        if self.own_inputs[i] {
            st.input.fill(0.0);
            st.neuron_in.fill(0.0);
            for &ci in &self.incoming[i] {
                add_into_ensemble(model, &model.connections[ci].sink, &self.filt[ci], st);
            }
        }
        let Some(t) = &e.neuron else { return };
        let extra = if e.has_neuron_input {
            Some(st.neuron_in.as_slice())
        } else {
            None
        };
        let (bias, enc_t) = (&self.hot[st.bias.clone()], &self.hot[st.enc_t.clone()]);
        if st.record_current {
            crate::neurons::encode(bias, enc_t, &st.input, extra, &mut st.current);
            t.step(dt, &st.current, &mut st.state, &mut st.out);
        } else {
            t.step_encoded(
                dt,
                bias,
                enc_t,
                &st.input,
                extra,
                &mut st.current,
                &mut st.state,
                &mut st.out,
            );
        }
        if st.dec_width > 0 {
            let h = t.amplitude() / dt;
            decode(
                &self.hot[st.dec_w.clone()],
                st.dec_width,
                &st.out,
                h,
                &mut st.dec_val,
            );
        }
        for &ci in &self.outgoing[i] {
            let a = model.connections[ci]
                .filter_a
                .expect("a filtered connection");
            let b = 1.0 - a;
            // SAFETY: the caller's guarantee: this task alone writes this entry
            let next = unsafe { &mut *self.filt_next.at(ci) };
            // the value f·dec_val goes straight into the filter (`lowpass_update`'s operations)
            for ((n, x), &(col, f)) in next.iter_mut().zip(&self.filt[ci]).zip(&self.dec[ci]) {
                *n = a * *x + b * (f * st.dec_val[col]);
            }
        }
    }
}
