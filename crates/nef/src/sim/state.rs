//! The simulator's run-time state: per-ensemble, per-connection and per-probe arrays.

use super::options::{ProbeData, SimCounters};
use crate::builder::Model;
use crate::neurons::{NeuronState, StepOutput};
use std::sync::Arc;

pub(crate) struct EnsState {
    /// Where in `Simulator::hot` the scaled encoders (dimension-major, d × n, for the
    /// contiguous encode loop), the biases and the merged decoders (`dec_width` per row) are.
    pub(crate) enc_t: std::ops::Range<usize>,
    pub(crate) bias: std::ops::Range<usize>,
    pub(crate) dec_w: std::ops::Range<usize>,
    pub(crate) input: Vec<f64>,
    pub(crate) neuron_in: Vec<f64>,
    pub(crate) current: Vec<f64>,
    pub(crate) state: NeuronState,
    /// [`crate::Precision::F32`]: the neuron state, this step's currents (for a current
    /// probe), the input and neuron input rounded to `f32` and the decoded values before they
    /// are widened into `dec_val` (all empty in `F64`, where `state` and `current` are used).
    pub(crate) state32: NeuronState<f32>,
    pub(crate) current32: Vec<f32>,
    pub(crate) input32: Vec<f32>,
    /// [`crate::Precision::F32`]: `(max |bias|, max over neurons of Σ_d |scaled encoder|)`,
    /// which bound every neuron's current by `b + e·max|input| + max|neuron input|` (0 in F64).
    pub(crate) current_bound: (f64, f64),
    pub(crate) neuron_in32: Vec<f32>,
    pub(crate) dec_val32: Vec<f32>,
    pub(crate) out: StepOutput,
    pub(crate) record_current: bool,
    /// Row length of the merged decoders: the distinct decoder columns of every decoded
    /// connection and probe from this ensemble side by side (row-major `n × dec_width`, rows
    /// padded to a multiple of 4; see [`merge_decoders`]): one pass over the spikes decodes
    /// them all, right after the step.
    pub(crate) dec_width: usize,
    /// This step's decoded values (`dec_width`), already multiplied by the spike height.
    pub(crate) dec_val: Vec<f64>,
}

pub(crate) struct ConnState {
    pub(crate) value: Vec<f64>,
    pub(crate) scratch: Vec<f64>,
}

/// A vector of `n` zeros with at least a cache line of spare capacity after them: small vectors
/// written by the tasks of a parallel loop then never share a cache line with each other
/// (false sharing between the cores), whatever the allocator puts next to them.
pub(crate) fn padded_zeros<T: Copy + Default>(n: usize) -> Vec<T> {
    let mut v = Vec::with_capacity(n + 64usize.div_ceil(std::mem::size_of::<T>().max(1)));
    v.resize(n, T::default());
    v
}

pub(crate) struct ProbeState {
    /// Decoded probes: per component, (column of the ensemble's `dec_val`, factor).
    pub(crate) dec: Vec<(usize, f64)>,
    pub(crate) value: Vec<f64>,
    /// The probe filter's state buffer `[y | X]` (see [`crate::builder::Filter`]).
    pub(crate) filt: Vec<f64>,
    /// The buffer the filters other than Lowpass step into (swapped with `filt`); empty for
    /// Lowpass and `None`.
    pub(crate) filt_next: Vec<f64>,
    pub(crate) scratch: Vec<f64>,
    pub(crate) data: ProbeData,
}

/// Runs a built [`Model`] step by step.
pub struct Simulator {
    pub(crate) model: Arc<Model>,
    /// The threads of the per-step parallel loops (helpers + the calling thread).
    pub(crate) team: super::team::Team,
    pub(crate) n_steps: u64,
    pub(crate) ens: Vec<EnsState>,
    /// The read-only arrays of every ensemble's step in one allocation (see `crate::hot`).
    pub(crate) hot: super::hot::HotArrays,
    /// The same arrays in `f32` for [`crate::Precision::F32`] (then `hot` is empty, and the
    /// other way round).
    pub(crate) hot32: super::hot::HotArrays<f32>,
    pub(crate) node_in: Vec<Vec<f64>>,
    pub(crate) node_out: Vec<Vec<f64>>,
    pub(crate) conns: Vec<ConnState>,
    /// Decoded connections: per output component, (column of the pre ensemble's `dec_val`,
    /// factor); empty for the others.
    pub(crate) conn_dec: Vec<Vec<(usize, f64)>>,
    /// Filter state of each connection (empty for unfiltered ones), as of the end of the last
    /// step; only read during a step. The sinks read its first `size_out` values, the filter's
    /// output (the state buffer `[y | X]` of [`crate::builder::Filter`]).
    pub(crate) filt: Vec<Vec<f64>>,
    /// The filter states this step writes (swapped with `filt` at its end).
    pub(crate) filt_next: Vec<Vec<f64>>,
    pub(crate) probes: Vec<ProbeState>,
    /// per level: nodes, neural ensembles, unfiltered connections whose pre is in the level
    pub(crate) plan: Vec<(Vec<usize>, Vec<usize>, Vec<usize>)>,
    /// Per ensemble: its inputs are reset and its filtered inputs added inside its own task.
    pub(crate) own_inputs: Vec<bool>,
    /// Per ensemble: the filtered connections into it, ascending (used when `own_inputs`).
    pub(crate) incoming: Vec<Vec<usize>>,
    /// Per ensemble: the filtered decoded connections out of it, ascending (updated by its task).
    pub(crate) outgoing: Vec<Vec<usize>>,
    /// Filtered connections added into their sinks on the calling thread (sink not `own_inputs`).
    pub(crate) serial_sums: Vec<usize>,
    /// Per level: filtered connections from its nodes and Direct ensembles, updated by the last
    /// item of the level's ensemble loop.
    pub(crate) side_updates: Vec<Vec<usize>>,
    /// Filtered connections from neuron outputs, updated on the calling thread after the loops.
    pub(crate) serial_updates: Vec<usize>,
    pub(crate) counters: SimCounters,
    pub(crate) fanout: Vec<u64>,
    /// Run the functions of connections from nodes and Direct ensembles on the calling thread
    /// (see [`Simulator::set_functions_on_calling_thread`]).
    pub(crate) functions_on_calling_thread: bool,
}
