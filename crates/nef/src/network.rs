//! The network *description* (plain data, no simulation state): ensembles, nodes, connections and
//! probes, addressed by small copyable handles (docs/semantics.md §2–4 for the defaults).

use crate::dists::Dist;
use crate::neurons::{Lif, NeuronType};
use std::ops::Range;
use std::sync::Arc;

/// A vector function `f(x) -> y` decoded by a connection (or applied exactly in Direct mode).
pub type VectorFn = Arc<dyn Fn(&[f64]) -> Vec<f64> + Send + Sync>;
/// A node output as a function of time `f(t) -> y`, t in seconds.
pub type TimeFn = Arc<dyn Fn(f64) -> Vec<f64> + Send + Sync>;
/// A node output as a function of time and input `f(t, x) -> y`, t in seconds.
pub type TimeInputFn = Arc<dyn Fn(f64, &[f64]) -> Vec<f64> + Send + Sync>;

/// Handle of an ensemble in a [`Network`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct EnsembleId(pub usize);
/// Handle of a node in a [`Network`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct NodeId(pub usize);
/// Handle of a connection in a [`Network`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct ConnectionId(pub usize);
/// Handle of a probe in a [`Network`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct ProbeId(pub usize);

/// The object at one end of a connection.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Target {
    /// The ensemble's represented vector (decoded output as pre, input vector as post).
    Ensemble(EnsembleId),
    /// The ensemble's neurons (spikes as pre, currents as post).
    Neurons(EnsembleId),
    /// A node's output (as pre) or input (as post).
    Node(NodeId),
}

/// One end of a connection: an object, optionally sliced (`ens[1..3]`, `ens.neurons[0..10]`).
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct Endpoint {
    /// The object.
    pub target: Target,
    /// The slice of its vector, or the whole vector.
    pub slice: Option<Range<usize>>,
}

impl From<EnsembleId> for Endpoint {
    fn from(e: EnsembleId) -> Self {
        Endpoint {
            target: Target::Ensemble(e),
            slice: None,
        }
    }
}
impl From<NodeId> for Endpoint {
    fn from(n: NodeId) -> Self {
        Endpoint {
            target: Target::Node(n),
            slice: None,
        }
    }
}
impl From<Target> for Endpoint {
    fn from(t: Target) -> Self {
        Endpoint {
            target: t,
            slice: None,
        }
    }
}

impl EnsembleId {
    /// The ensemble's neurons (Nengo's `ens.neurons`).
    pub fn neurons(self) -> Endpoint {
        Endpoint {
            target: Target::Neurons(self),
            slice: None,
        }
    }
    /// A slice of the represented vector (Nengo's `ens[a:b]`).
    pub fn slice(self, r: Range<usize>) -> Endpoint {
        Endpoint {
            target: Target::Ensemble(self),
            slice: Some(r),
        }
    }
}
impl NodeId {
    /// A slice of the node's vector (Nengo's `node[a:b]`).
    pub fn slice(self, r: Range<usize>) -> Endpoint {
        Endpoint {
            target: Target::Node(self),
            slice: Some(r),
        }
    }
}
impl Endpoint {
    /// Restricts this endpoint to a sub-range (e.g. `ens.neurons().slice(0..10)`).
    pub fn slice(mut self, r: Range<usize>) -> Endpoint {
        self.slice = Some(r);
        self
    }
}

/// The neuron model of an ensemble: a spiking/rate model, or Nengo's `Direct` (exact maths).
#[derive(Debug, Clone)]
pub enum NeuronModel {
    /// No neurons: the ensemble passes its input through and connections apply their function
    /// exactly, on the same schedule (docs/semantics.md §5).
    Direct,
    /// A neuron model.
    Neural(Arc<dyn NeuronType>),
}

impl NeuronModel {
    /// Nengo's default `LIF()`.
    pub fn lif() -> Self {
        NeuronModel::Neural(Arc::new(Lif::default()))
    }
    /// A custom neuron model.
    pub fn neural(t: impl NeuronType + 'static) -> Self {
        NeuronModel::Neural(Arc::new(t))
    }
}

/// Description of an ensemble of neurons representing a vector (Nengo's `Ensemble`).
#[derive(Debug, Clone)]
pub struct Ensemble {
    /// Label used in errors and outputs.
    pub label: String,
    /// Number of neurons (≥ 1).
    pub n_neurons: usize,
    /// Dimensions of the represented vector (≥ 1).
    pub dimensions: usize,
    /// Radius of the represented space (> 0).
    pub radius: f64,
    /// Neuron model.
    pub neuron_type: NeuronModel,
    /// Maximum firing rates in Hz (default Uniform(200, 400)).
    pub max_rates: Dist,
    /// Intercepts in represented units / radius (default Uniform(−1, 0.9)).
    pub intercepts: Dist,
    /// Encoders (default ScatteredHypersphere surface); rows are normalised unless
    /// `normalize_encoders` is false.
    pub encoders: Dist,
    /// Scale each encoder to unit length (Nengo's `normalize_encoders`, default true).
    pub normalize_encoders: bool,
    /// Evaluation points for decoder solving, in the unit ball (scaled by the radius).
    pub eval_points: Dist,
    /// Number of eval points; `None` = Nengo's `max(clip(500 d, 750, 2500), 2 n)`.
    pub n_eval_points: Option<usize>,
    /// Explicit gains (with `bias`); overrides max_rates/intercepts.
    pub gain: Option<Vec<f64>>,
    /// Explicit biases (with `gain`).
    pub bias: Option<Vec<f64>>,
    /// Initial membrane voltages (default Uniform(0, 1), from the ensemble's second stream).
    pub initial_voltage: Dist,
    /// Own seed; `None` derives one from the network seed.
    pub seed: Option<u64>,
}

impl Ensemble {
    /// An LIF ensemble with Nengo's defaults.
    pub fn new(n_neurons: usize, dimensions: usize) -> Self {
        Ensemble {
            label: String::new(),
            n_neurons,
            dimensions,
            radius: 1.0,
            neuron_type: NeuronModel::lif(),
            max_rates: Dist::uniform(200.0, 400.0),
            intercepts: Dist::uniform(-1.0, 0.9),
            encoders: Dist::ScatteredHypersphere { surface: true },
            normalize_encoders: true,
            eval_points: Dist::ScatteredHypersphere { surface: false },
            n_eval_points: None,
            gain: None,
            bias: None,
            initial_voltage: Dist::uniform(0.0, 1.0),
            seed: None,
        }
    }
    /// A Direct-mode ensemble (no neurons).
    pub fn direct(dimensions: usize) -> Self {
        Ensemble {
            neuron_type: NeuronModel::Direct,
            ..Ensemble::new(1, dimensions)
        }
    }
    /// Sets the label.
    pub fn label(mut self, l: impl Into<String>) -> Self {
        self.label = l.into();
        self
    }
    /// Sets the radius.
    pub fn radius(mut self, r: f64) -> Self {
        self.radius = r;
        self
    }
    /// Sets the neuron model.
    pub fn neuron_type(mut self, t: NeuronModel) -> Self {
        self.neuron_type = t;
        self
    }
    /// Sets the max-rate distribution (Hz).
    pub fn max_rates(mut self, d: Dist) -> Self {
        self.max_rates = d;
        self
    }
    /// Sets the intercept distribution.
    pub fn intercepts(mut self, d: Dist) -> Self {
        self.intercepts = d;
        self
    }
    /// Sets the encoder distribution (or explicit `n × d` array).
    pub fn encoders(mut self, d: Dist) -> Self {
        self.encoders = d;
        self
    }
    /// Sets the eval-point distribution (or explicit `m × d` array in represented units / radius).
    pub fn eval_points(mut self, d: Dist) -> Self {
        self.eval_points = d;
        self
    }
    /// Sets the number of eval points.
    pub fn n_eval_points(mut self, m: usize) -> Self {
        self.n_eval_points = Some(m);
        self
    }
    /// Sets explicit gains and biases.
    pub fn gain_bias(mut self, gain: Vec<f64>, bias: Vec<f64>) -> Self {
        self.gain = Some(gain);
        self.bias = Some(bias);
        self
    }
    /// Sets the initial voltage distribution.
    pub fn initial_voltage(mut self, d: Dist) -> Self {
        self.initial_voltage = d;
        self
    }
    /// Sets the ensemble's own seed.
    pub fn seed(mut self, s: u64) -> Self {
        self.seed = Some(s);
        self
    }
}

/// What a node outputs each step.
#[derive(Clone)]
pub enum NodeOutput {
    /// A constant vector.
    Constant(Vec<f64>),
    /// `f(t)` with `size_out` values.
    Time {
        /// Output size.
        size_out: usize,
        /// The function.
        f: TimeFn,
    },
    /// `f(t, x)` with `size_in` inputs and `size_out` outputs.
    TimeInput {
        /// Input size.
        size_in: usize,
        /// Output size.
        size_out: usize,
        /// The function.
        f: TimeInputFn,
    },
    /// Output = input, same step (Nengo's `Node(size_in=n)`).
    Passthrough(usize),
    /// A value set from outside between steps with `Simulator::set_input` (closed loops).
    External(usize),
}

impl std::fmt::Debug for NodeOutput {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            NodeOutput::Constant(v) => write!(f, "Constant({v:?})"),
            NodeOutput::Time { size_out, .. } => write!(f, "Time(size_out={size_out})"),
            NodeOutput::TimeInput {
                size_in, size_out, ..
            } => {
                write!(f, "TimeInput(size_in={size_in}, size_out={size_out})")
            }
            NodeOutput::Passthrough(n) => write!(f, "Passthrough({n})"),
            NodeOutput::External(n) => write!(f, "External({n})"),
        }
    }
}

/// Description of a node (Nengo's `Node`): a non-neural source or function of its input.
#[derive(Debug, Clone)]
pub struct Node {
    /// Label used in errors.
    pub label: String,
    /// Output kind.
    pub output: NodeOutput,
}

impl Node {
    /// A constant node.
    pub fn constant(v: Vec<f64>) -> Self {
        Node {
            label: String::new(),
            output: NodeOutput::Constant(v),
        }
    }
    /// A node computing `f(t)`.
    pub fn time(size_out: usize, f: impl Fn(f64) -> Vec<f64> + Send + Sync + 'static) -> Self {
        Node {
            label: String::new(),
            output: NodeOutput::Time {
                size_out,
                f: Arc::new(f),
            },
        }
    }
    /// A node computing `f(t, x)`.
    pub fn time_input(
        size_in: usize,
        size_out: usize,
        f: impl Fn(f64, &[f64]) -> Vec<f64> + Send + Sync + 'static,
    ) -> Self {
        Node {
            label: String::new(),
            output: NodeOutput::TimeInput {
                size_in,
                size_out,
                f: Arc::new(f),
            },
        }
    }
    /// A passthrough node of size n.
    pub fn passthrough(n: usize) -> Self {
        Node {
            label: String::new(),
            output: NodeOutput::Passthrough(n),
        }
    }
    /// A node whose value is set from outside (closed loops); starts at zero.
    pub fn external(n: usize) -> Self {
        Node {
            label: String::new(),
            output: NodeOutput::External(n),
        }
    }
    /// Sets the label.
    pub fn label(mut self, l: impl Into<String>) -> Self {
        self.label = l.into();
        self
    }
    /// Input size.
    pub fn size_in(&self) -> usize {
        match &self.output {
            NodeOutput::Constant(_) | NodeOutput::Time { .. } | NodeOutput::External(_) => 0,
            NodeOutput::TimeInput { size_in, .. } => *size_in,
            NodeOutput::Passthrough(n) => *n,
        }
    }
    /// Output size.
    pub fn size_out(&self) -> usize {
        match &self.output {
            NodeOutput::Constant(v) => v.len(),
            NodeOutput::Time { size_out, .. } | NodeOutput::TimeInput { size_out, .. } => *size_out,
            NodeOutput::Passthrough(n) | NodeOutput::External(n) => *n,
        }
    }
}

/// A synapse filtering a connection or probe (docs/semantics.md §4). Every synapse but `None`
/// delays its signal by one step (its output is read in the next step), like Nengo's.
#[derive(Debug, Clone, PartialEq)]
pub enum Synapse {
    /// No filter and no delay (`synapse=None`).
    None,
    /// First-order lowpass with time constant τ in seconds (ZOH-discretised; τ = 0 is a pure
    /// one-step delay, like Nengo's `Lowpass(0)`).
    Lowpass(f64),
    /// Nengo's `Alpha(τ)`, τ in seconds: the transfer function `1 / (τ²s² + 2τs + 1)` (impulse
    /// response `t/τ² · e^{−t/τ}`), ZOH-discretised; τ = 0 is a pure one-step delay.
    Alpha(f64),
    /// Nengo's `LinearFilter(num, den, analog)`: the transfer function `num(s) / den(s)`
    /// (coefficients highest power first), proper (`num` no longer than `den` once its leading
    /// zeros are dropped), `den[0] ≠ 0`. Analog coefficients are discretised by zero-order hold
    /// at the simulator's dt (Nengo's `method="zoh"`); digital ones (`analog: false`, a transfer
    /// function in z) are used as given.
    LinearFilter {
        /// Numerator coefficients, highest power first.
        num: Vec<f64>,
        /// Denominator coefficients, highest power first.
        den: Vec<f64>,
        /// Continuous-time (s) coefficients; `false` for discrete-time (z) ones.
        analog: bool,
    },
}

impl Synapse {
    /// Nengo's default connection synapse, Lowpass(5 ms).
    pub const DEFAULT: Synapse = Synapse::Lowpass(0.005);
}

/// A linear transform applied after the function (Nengo's `transform`).
#[derive(Debug, Clone, PartialEq)]
pub enum Transform {
    /// Identity (size_out = size of the function output).
    Identity,
    /// Scalar gain.
    Scalar(f64),
    /// Dense `rows × cols` matrix, row-major.
    Dense {
        /// Rows (= connection size_out).
        rows: usize,
        /// Columns (= function output size).
        cols: usize,
        /// Row-major entries.
        data: Vec<f64>,
    },
}

impl Transform {
    /// A dense transform from rows.
    pub fn dense(rows: Vec<Vec<f64>>) -> Self {
        let r = rows.len();
        let c = rows.first().map_or(0, |x| x.len());
        let data = rows.into_iter().flatten().collect();
        Transform::Dense {
            rows: r,
            cols: c,
            data,
        }
    }
}

/// How a connection's decoders are found (Nengo's `solver`; docs/semantics.md §3).
#[derive(Debug, Clone, PartialEq)]
pub enum Solver {
    /// Nengo's `LstsqL2`: `(AᵀA + m σ² I) D = AᵀY` with `σ = reg·max(A)`.
    LstsqL2 {
        /// Regularisation as a fraction of the largest activity (≥ 0).
        reg: f64,
    },
    /// Nengo's `LstsqL2nz`: as `LstsqL2`, but neuron j's noise is
    /// `σ_j = reg·max|A|·√(fraction of eval points where A_j ≠ 0)` (a never-active neuron gets
    /// the largest σ_j).
    LstsqL2nz {
        /// Regularisation as a fraction of the largest activity (≥ 0).
        reg: f64,
    },
    /// Decoders given as they are (Nengo's `NoSolver`): `n_pre × function size`, row-major.
    Given(Vec<f64>),
}

impl Solver {
    /// Nengo's default solver, `LstsqL2(reg=0.1)`.
    pub const DEFAULT: Solver = Solver::LstsqL2 { reg: 0.1 };

    /// Short description for messages.
    pub fn describe(&self) -> String {
        match self {
            Solver::LstsqL2 { reg } => format!("LstsqL2(reg={reg})"),
            Solver::LstsqL2nz { reg } => format!("LstsqL2nz(reg={reg})"),
            Solver::Given(d) => format!("given decoders ({} values)", d.len()),
        }
    }
}

/// Description of a connection (Nengo's `Connection`).
#[derive(Clone)]
pub struct Connection {
    /// Function decoded from the pre (size of its output, function); `None` = identity.
    pub function: Option<(usize, VectorFn)>,
    /// The function's values given at the eval points instead of a function (Nengo's
    /// `function=<array>`): (function size, `m × size` row-major, one row per eval point of
    /// the connection — [`Connection::eval_points`] if set, else the pre ensemble's). Only for
    /// neural pres, and not together with [`Connection::function`].
    pub targets: Option<(usize, Vec<f64>)>,
    /// Eval points of this connection's decoder solve, in represented units (already scaled
    /// by the radius; `m × pre dimensions`, row-major); `None` = the pre ensemble's.
    pub eval_points: Option<Vec<f64>>,
    /// Transform applied after the function.
    pub transform: Transform,
    /// Synapse (default Lowpass(5 ms)).
    pub synapse: Synapse,
    /// Decoder solver (default `LstsqL2(reg=0.1)`).
    pub solver: Solver,
    /// Solve for a full `n_pre × n_post` weight matrix (Nengo's `LstsqL2(weights=True)`):
    /// `W = E_post[:, post_slice]·T·D`, added straight into the post neurons' currents. Only for
    /// neural ensemble → neural ensemble connections; the default (false) keeps factored decoders.
    pub full_weights: bool,
    /// Label used in errors.
    pub label: String,
}

impl Default for Connection {
    fn default() -> Self {
        Connection {
            function: None,
            targets: None,
            eval_points: None,
            transform: Transform::Identity,
            synapse: Synapse::DEFAULT,
            solver: Solver::DEFAULT,
            full_weights: false,
            label: String::new(),
        }
    }
}

impl std::fmt::Debug for Connection {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Connection")
            .field("function_size", &self.function.as_ref().map(|x| x.0))
            .field("transform", &self.transform)
            .field("synapse", &self.synapse)
            .field("targets", &self.targets.as_ref().map(|t| t.0))
            .field("eval_points", &self.eval_points.as_ref().map(Vec::len))
            .field("solver", &self.solver)
            .field("label", &self.label)
            .finish()
    }
}

impl Connection {
    /// A connection with Nengo's defaults (identity, Lowpass 5 ms, LstsqL2 reg 0.1).
    pub fn new() -> Self {
        Self::default()
    }
    /// Decodes `f` (returning `size_out` values) instead of the identity.
    pub fn function(
        mut self,
        size_out: usize,
        f: impl Fn(&[f64]) -> Vec<f64> + Send + Sync + 'static,
    ) -> Self {
        self.function = Some((size_out, Arc::new(f)));
        self
    }
    /// Sets the transform.
    pub fn transform(mut self, t: Transform) -> Self {
        self.transform = t;
        self
    }
    /// Sets a scalar transform.
    pub fn scale(mut self, s: f64) -> Self {
        self.transform = Transform::Scalar(s);
        self
    }
    /// Sets the synapse.
    pub fn synapse(mut self, s: Synapse) -> Self {
        self.synapse = s;
        self
    }
    /// Asks for a full `n_pre × n_post` weight matrix instead of factored decoders.
    pub fn full_weights(mut self) -> Self {
        self.full_weights = true;
        self
    }
    /// Sets the solver's regularisation (an `LstsqL2` / `LstsqL2nz` keeps its kind; given
    /// decoders become `LstsqL2`).
    pub fn reg(mut self, r: f64) -> Self {
        self.solver = match self.solver {
            Solver::LstsqL2nz { .. } => Solver::LstsqL2nz { reg: r },
            _ => Solver::LstsqL2 { reg: r },
        };
        self
    }
    /// Sets the solver.
    pub fn solver(mut self, s: Solver) -> Self {
        self.solver = s;
        self
    }
    /// Gives the function's values at the eval points instead of a function.
    pub fn targets(mut self, size_out: usize, values: Vec<f64>) -> Self {
        self.targets = Some((size_out, values));
        self
    }
    /// Sets this connection's own eval points (represented units, `m × pre dimensions`).
    pub fn eval_points(mut self, points: Vec<f64>) -> Self {
        self.eval_points = Some(points);
        self
    }
    /// Sets the label.
    pub fn label(mut self, l: impl Into<String>) -> Self {
        self.label = l.into();
        self
    }
}

/// What a probe records.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ProbeAttr {
    /// The decoded value of an ensemble (its own hidden decoders), or a node's output.
    Decoded,
    /// An ensemble's summed input vector (`ens.in`).
    Input,
    /// Neuron spikes (height amplitude/dt) or rates.
    Spikes,
    /// Neuron membrane voltages.
    Voltage,
    /// Total neuron input currents, bias included.
    Current,
}

/// Description of a probe (Nengo's `Probe`).
#[derive(Debug, Clone)]
pub struct Probe {
    /// The probed object and slice.
    pub target: Endpoint,
    /// What is recorded.
    pub attr: ProbeAttr,
    /// Synapse applied to the recorded signal (default none).
    pub synapse: Synapse,
    /// Record every this many seconds (`None` = every step).
    pub sample_every: Option<f64>,
    /// Solver regularisation for a decoded ensemble probe.
    pub reg: f64,
    /// Keep every recorded row (`true`, default) or only the latest one (closed loops that read
    /// the probe each step and need no history).
    pub keep_history: bool,
}

impl Probe {
    /// A probe of `attr` on `target`.
    pub fn new(target: impl Into<Endpoint>, attr: ProbeAttr) -> Self {
        Probe {
            target: target.into(),
            attr,
            synapse: Synapse::None,
            sample_every: None,
            reg: 0.1,
            keep_history: true,
        }
    }
    /// Decoded value (ensembles) or output (nodes).
    pub fn decoded(target: impl Into<Endpoint>) -> Self {
        Self::new(target, ProbeAttr::Decoded)
    }
    /// Sets the probe synapse.
    pub fn synapse(mut self, s: Synapse) -> Self {
        self.synapse = s;
        self
    }
    /// Keeps only the latest recorded row (see [`Probe::keep_history`]).
    pub fn latest_only(mut self) -> Self {
        self.keep_history = false;
        self
    }
    /// Sets the sampling period in seconds.
    pub fn sample_every(mut self, s: f64) -> Self {
        self.sample_every = Some(s);
        self
    }
}

/// A whole network description.
#[derive(Debug, Clone, Default)]
pub struct Network {
    /// Ensembles in insertion order.
    pub ensembles: Vec<Ensemble>,
    /// Nodes in insertion order.
    pub nodes: Vec<Node>,
    /// Connections: (pre, post, parameters), in insertion order.
    pub connections: Vec<(Endpoint, Endpoint, Connection)>,
    /// Probes in insertion order.
    pub probes: Vec<Probe>,
}

impl Network {
    /// An empty network.
    pub fn new() -> Self {
        Self::default()
    }
    /// Adds an ensemble.
    pub fn add_ensemble(&mut self, e: Ensemble) -> EnsembleId {
        self.ensembles.push(e);
        EnsembleId(self.ensembles.len() - 1)
    }
    /// Adds a node.
    pub fn add_node(&mut self, n: Node) -> NodeId {
        self.nodes.push(n);
        NodeId(self.nodes.len() - 1)
    }
    /// Connects `pre` to `post`.
    pub fn connect(
        &mut self,
        pre: impl Into<Endpoint>,
        post: impl Into<Endpoint>,
        c: Connection,
    ) -> ConnectionId {
        self.connections.push((pre.into(), post.into(), c));
        ConnectionId(self.connections.len() - 1)
    }
    /// Adds a probe.
    pub fn probe(&mut self, p: Probe) -> ProbeId {
        self.probes.push(p);
        ProbeId(self.probes.len() - 1)
    }
    /// Total number of neurons (Direct ensembles count zero).
    pub fn n_neurons(&self) -> usize {
        self.ensembles
            .iter()
            .filter(|e| matches!(e.neuron_type, NeuronModel::Neural(_)))
            .map(|e| e.n_neurons)
            .sum()
    }
    /// Display name of an ensemble for messages.
    pub fn ensemble_name(&self, e: EnsembleId) -> String {
        match self.ensembles.get(e.0) {
            Some(x) if !x.label.is_empty() => format!("ensemble \"{}\"", x.label),
            _ => format!("ensemble {}", e.0),
        }
    }
    /// Display name of a node for messages.
    pub fn node_name(&self, n: NodeId) -> String {
        match self.nodes.get(n.0) {
            Some(x) if !x.label.is_empty() => format!("node \"{}\"", x.label),
            _ => format!("node {}", n.0),
        }
    }
    /// Display name of a connection end.
    pub fn target_name(&self, t: &Target) -> String {
        match t {
            Target::Ensemble(e) => self.ensemble_name(*e),
            Target::Neurons(e) => format!("{}.neurons", self.ensemble_name(*e)),
            Target::Node(n) => self.node_name(*n),
        }
    }
    /// Display name of a connection for messages.
    pub fn connection_name(&self, c: usize) -> String {
        let (pre, post, p) = &self.connections[c];
        let lab = if p.label.is_empty() {
            String::new()
        } else {
            format!(" \"{}\"", p.label)
        };
        format!(
            "connection {c}{lab} ({} -> {})",
            self.target_name(&pre.target),
            self.target_name(&post.target)
        )
    }
}
