//! The CPU reference simulator (docs/semantics.md §4): Nengo's step order and delays — one step of
//! delay per filtered hop, none for `synapse=None` — ZOH Lowpass and general linear filters
//! ([`crate::builder::Filter`]) and event-driven decoding (the decoder rows of the neurons that
//! spiked are summed).
//!
//! One step at time t = n·dt:
//! 1. inputs reset; every filtered connection adds its filter output (from the end of step n−1);
//! 2. objects run level by level in the order of the `synapse=None` graph: nodes compute their
//!    output, ensembles encode and step their neurons (in parallel), then the unfiltered
//!    connections leaving that level add their value into their targets;
//! 3. every filtered connection updates its state from this step's value: `X ← a·X + (1 − a)·u`
//!    for Lowpass, the step form of its `Filter` otherwise (the output y it computes is what
//!    the sinks add in step n+1);
//! 4. probes record (a filtered probe records its filter's output before its own update, like
//!    Nengo).
//!
//! How the work is split (same results as the order above): each neural ensemble is one task
//! of the parallel loop of its level that also does the parts of steps 1 and 3 that are its
//! own: for an ensemble of level 0 (no `synapse=None` input), resetting its inputs and adding
//! its incoming filtered connections; for every ensemble, updating the filters of its outgoing
//! decoded connections. The filter states are double-buffered (read from `filt`, written to
//! `filt_next`, swapped at the end of the step), so a task never sees a state of this step.
//! The filters of connections from nodes and Direct ensembles are updated by one more item of
//! the loop (the tail item, taken by the first thread that runs out of its own ensembles; or, with
//! [`Simulator::set_functions_on_calling_thread`], by the calling thread before the loop);
//! nodes, the other sums and updates, and probes run on the calling thread. Each thread owns a
//! contiguous share of a level's ensembles and runs it forwards on even steps and backwards on
//! odd ones, so that a step starts on the ensembles whose arrays the last one left in that
//! thread's L2 cache (3–6 % on the paper CPG; see `team`).
//!
//! Determinism: every sum runs in a fixed order inside one task, so the bits do not depend on the
//! thread count.

mod assemble;
mod backend;
mod decode;
pub(crate) mod hot;
mod options;
mod state;
mod step;
pub(crate) mod team;

pub use backend::{cpu_backend, Backend, BackendFactory, BackendReport, EnergyReport};
pub use options::{ProbeData, SimCounters, SimOptions};
pub use state::Simulator;

use crate::builder::{build, check_output_in, Model};
use crate::error::{BuildError, SimError};
use crate::network::{Network, NodeId, NodeOutput, ProbeId};
use options::zero_threads;
use std::sync::Arc;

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

    /// The built model.
    pub fn model(&self) -> &Arc<Model> {
        &self.model
    }
    /// The decoders a decoded connection is stepped with, `n_pre × size_out` row-major, as
    /// the step reads them: in [`crate::Precision::F32`] the assembled (rounded) f32 values,
    /// widened, times the merge factor of their column (1 unless merged with a multiple);
    /// `None` for a connection not decoded from an ensemble's neurons.
    pub fn connection_decoders(&self, c: crate::network::ConnectionId) -> Option<Vec<f64>> {
        let conn = self.model.connections.get(c.0)?;
        let crate::builder::Source::Decoded { ens, .. } = &conn.source else {
            return None;
        };
        let st = &self.ens[*ens];
        let map = &self.conn_dec[c.0];
        let n = self.model.ensembles[*ens].n_neurons;
        let w = st.dec_width;
        let weight = |i: usize| match self.model.precision {
            crate::Precision::F64 => self.hot.as_slice()[st.dec_w.clone()][i],
            crate::Precision::F32 => self.hot32.as_slice()[st.dec_w.clone()][i] as f64,
        };
        Some(
            (0..n)
                .flat_map(|j| map.iter().map(move |&(col, f)| (j, col, f)))
                .map(|(j, col, f)| f * weight(j * w + col))
                .collect(),
        )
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
    /// Indices of the neurons of ensemble `e` that spiked in the last step (positive spikes;
    /// see [`Simulator::spiked_negative`]).
    pub fn spiked(&self, e: crate::network::EnsembleId) -> &[u32] {
        &self.ens[e.0].out.spiked
    }
    /// Indices of the neurons of ensemble `e` that emitted a negative spike in the last step
    /// (only models with negative rates do: [`crate::RegularSpiking`] of [`crate::Tanh`]).
    pub fn spiked_negative(&self, e: crate::network::EnsembleId) -> &[u32] {
        &self.ens[e.0].out.spiked_negative
    }
    /// Output of node `n` in the last step.
    pub fn node_output(&self, n: NodeId) -> &[f64] {
        &self.node_out[n.0]
    }

    /// Runs the functions of connections from nodes and Direct ensembles on the calling thread,
    /// before each level's parallel loop, instead of as the loop's last item on whichever
    /// thread gets there first (the default, which overlaps them with the ensembles). The
    /// results are the same bits; use it when those functions call into a runtime bound to the
    /// calling thread (the Python backend's callbacks: a Python call from another thread must
    /// set up a thread state each time).
    pub fn set_functions_on_calling_thread(&mut self, on: bool) {
        self.functions_on_calling_thread = on;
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
        check_output_in(value, node.size_out(), model.precision).map_err(|p| {
            SimError::BadInput {
                object: name,
                problem: format!("value {p}"),
            }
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
}
