//! What the build produces: the built ensembles, connections and probes of a [`Model`], and
//! the build's options and statistics.

pub use super::filter::{Filter, StateSpace};
use crate::cpu::CpuFeatures;
use crate::network::*;
use crate::neurons::NeuronType;
use crate::precision::Precision;
use std::ops::Range;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

/// Where decoder solves are cached.
#[derive(Debug, Clone, Default)]
pub enum CachePolicy {
    /// Use [`DecoderCache::from_env`](crate::cache::DecoderCache::from_env) (default location unless `SCPG_NO_DECODER_CACHE` is set).
    #[default]
    FromEnv,
    /// Never read or write a cache.
    Disabled,
    /// Use this cache.
    Dir(std::path::PathBuf),
}

/// Progress callback of the build: (ensembles solved, ensembles to solve).
pub type ProgressFn = Arc<dyn Fn(usize, usize) + Send + Sync>;

/// Options of the build step.
#[derive(Clone, Default)]
pub struct BuildOptions {
    /// Decoder cache policy.
    pub cache: CachePolicy,
    /// Called after each ensemble's decoders are solved.
    pub progress: Option<ProgressFn>,
    /// Set to true (from any thread) to cancel the build: it is checked before each ensemble's
    /// decoder solve and between the phases of a solve (activities, Gram matrix and Cholesky
    /// factor, solve), and the build then ends with [`crate::BuildError::Cancelled`]. A phase
    /// already running finishes first (the solves' arithmetic is not split, so the bits stay
    /// the same).
    pub cancel: Option<Arc<AtomicBool>>,
    /// Floating-point precision of the simulation (Nengo's `precision.bits`; default
    /// [`Precision::F64`]). Recorded in [`Model::precision`]; the decoder solves run in `f64`
    /// either way (and share one cache entry), [`Precision::F32`] rounds their result once.
    pub precision: Precision,
}

impl BuildOptions {
    /// Whether [`BuildOptions::cancel`] has been set.
    pub fn cancelled(&self) -> bool {
        self.cancel
            .as_ref()
            .is_some_and(|c| c.load(std::sync::atomic::Ordering::Relaxed))
    }
}

/// Wall-clock timings and counters of a build.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct BuildStats {
    /// Total build time in seconds.
    pub total_s: f64,
    /// Time spent computing activities, Gram matrices and Cholesky solves, in seconds (summed over threads).
    pub solve_s: f64,
    /// Decoder solves served from the cache.
    pub cache_hits: usize,
    /// Decoder solves computed.
    pub cache_misses: usize,
}

/// A built ensemble: every per-neuron array the simulator needs.
#[derive(Debug, Clone)]
pub struct BuiltEnsemble {
    /// Display name.
    pub name: String,
    /// Neurons (0 for Direct).
    pub n_neurons: usize,
    /// Represented dimensions.
    pub dimensions: usize,
    /// Radius.
    pub radius: f64,
    /// Neuron model; `None` for Direct mode.
    pub neuron: Option<Arc<dyn NeuronType>>,
    /// Gains (n).
    pub gain: Vec<f64>,
    /// Biases (n).
    pub bias: Vec<f64>,
    /// Unit encoders, row-major n × d.
    pub encoders: Vec<f64>,
    /// `gain_i · e_i / radius`, row-major n × d.
    pub scaled_encoders: Vec<f64>,
    /// Eval points scaled by the radius, row-major m × d.
    pub eval_points: Vec<f64>,
    /// Initial voltages (n).
    pub initial_voltage: Vec<f64>,
    /// Seed of this ensemble's parameter stream.
    pub seed: u64,
    /// True if some connection targets `.neurons` of this ensemble.
    pub has_neuron_input: bool,
}

/// Where a connection's value comes from.
#[derive(Clone)]
pub enum Source {
    /// Decoded from a neural ensemble's activity: `weights` is row-major `n_pre × size_out`
    /// (row i = T·d_i, the transform folded into neuron i's decoder).
    Decoded {
        /// Pre ensemble index.
        ens: usize,
        /// Folded decoders, one row per pre neuron.
        weights: Vec<f64>,
    },
    /// A vector signal: `T · f(signal[slice])`.
    Value {
        /// The signal.
        signal: Signal,
        /// Slice of the signal.
        slice: Range<usize>,
        /// Optional function (output size, function).
        function: Option<(usize, VectorFn)>,
        /// Transform applied to the function output.
        transform: Transform,
    },
}

/// A vector signal of the model.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Signal {
    /// Output of node i.
    NodeOut(usize),
    /// Input (= output) of Direct ensemble i.
    DirectEns(usize),
    /// Spike vector (height amplitude/dt) or rates of ensemble i.
    Neurons(usize),
}

/// Where a connection's value goes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Sink {
    /// Added into ensemble i's input vector at these dimensions.
    EnsembleIn(usize, Range<usize>),
    /// Added into node i's input at these indices.
    NodeIn(usize, Range<usize>),
    /// Multiplied by the post gains and added into these neurons' currents.
    NeuronsIn(usize, Range<usize>),
    /// Added as is into all of ensemble i's neuron currents (full weight matrices).
    Currents(usize),
}

/// A built connection.
#[derive(Clone)]
pub struct BuiltConnection {
    /// Display name.
    pub name: String,
    /// Value source.
    pub source: Source,
    /// Value sink.
    pub sink: Sink,
    /// Size of the value.
    pub size_out: usize,
    /// The built synapse ([`Filter::None`] for `synapse=None`).
    pub filter: Filter,
    /// RMS decoding error per function output over the eval points (decoded sources only;
    /// empty for given decoders).
    pub solver_rmses: Vec<f64>,
    /// The solved decoders before the transform, `n_pre × function size` row-major (Nengo's
    /// decoders; decoded sources only, else empty).
    pub decoders: Vec<f64>,
}

/// What a built probe records.
#[derive(Clone)]
pub enum ProbeSource {
    /// Decoded value of neural ensemble `ens` with its own decoders (`n × width`).
    Decoded {
        /// Ensemble index.
        ens: usize,
        /// Decoders, row-major n × width.
        weights: Vec<f64>,
    },
    /// A signal (node output, Direct ensemble value, neuron output).
    Signal(Signal),
    /// An ensemble's input vector.
    EnsembleInput(usize),
    /// Neuron voltages of an ensemble.
    Voltage(usize),
    /// Total neuron currents of an ensemble (bias included).
    Current(usize),
}

/// A built probe.
#[derive(Clone)]
pub struct BuiltProbe {
    /// Display name.
    pub name: String,
    /// Recorded source.
    pub source: ProbeSource,
    /// Slice of the source recorded.
    pub slice: Range<usize>,
    /// The built synapse ([`Filter::None`] records the value as it is).
    pub filter: Filter,
    /// Sampling period in steps (1 = every step).
    pub period_steps: f64,
    /// Keep every row, or only the latest.
    pub keep_history: bool,
}

/// A built model: plain arrays plus the step schedule.
#[derive(Clone)]
pub struct Model {
    /// Time step in seconds.
    pub dt: f64,
    /// Master seed the per-object seeds were drawn from.
    pub seed: u64,
    /// Ensembles, in description order.
    pub ensembles: Vec<BuiltEnsemble>,
    /// Nodes, in description order.
    pub nodes: Vec<Node>,
    /// Connections, in description order.
    pub connections: Vec<BuiltConnection>,
    /// Probes, in description order.
    pub probes: Vec<BuiltProbe>,
    /// Objects in dependency order of the `synapse=None` graph, grouped in levels; an object id
    /// is an ensemble index, or `n_ensembles + node index`.
    pub levels: Vec<Vec<usize>>,
    /// Build statistics.
    pub stats: BuildStats,
    /// The CPU features the step's kernels may use (detected once at build; narrow it, e.g.
    /// to [`CpuFeatures::portable`], to run another kernel variant: same bits).
    pub cpu: CpuFeatures,
    /// Precision the simulator steps in (from [`BuildOptions::precision`]; set it before
    /// [`crate::Simulator::from_model`] to run a built model in the other precision).
    pub precision: Precision,
}

impl Model {
    /// Total neurons.
    pub fn n_neurons(&self) -> usize {
        self.ensembles.iter().map(|e| e.n_neurons).sum()
    }
}
