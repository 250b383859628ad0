//! The build step (docs/semantics.md §2, §3, §6): turns a [`Network`] description into a
//! [`Model`] of plain arrays — gains, biases, encoders, eval points, factored decoders with the
//! transform folded in, the discretised synapses ([`Filter`]) and the step schedule — that any
//! backend can run.
mod connection;
mod ensemble;
mod expm;
mod filter;
mod memory;
mod model;
mod probe;
mod schedule;
mod solve;
mod validate;

pub use ensemble::default_n_eval_points;
pub use memory::{available_memory_bytes, check_build_memory, estimate_build_bytes};
pub use model::{
    BuildOptions, BuildStats, BuiltConnection, BuiltEnsemble, BuiltProbe, CachePolicy, Filter,
    Model, ProbeSource, ProgressFn, Signal, Sink, Source, StateSpace,
};
pub use solve::{activities, activities_at, clear_upper_simd_state, lstsq_l2, lstsq_l2nz, Solved};
pub use validate::apply_transform;
pub(crate) use validate::check_output_in;

use crate::cpu::CpuFeatures;
use crate::error::BuildError;
use crate::network::*;
use connection::{build_connections, fold_decoders};
use ensemble::{build_ensemble, draw_seeds};
use probe::build_probes;
use rayon::prelude::*;
use schedule::schedule;
use solve::{solve_all, DecodeJob};
use std::time::Instant;
use validate::invalid;

/// Builds a model from a network description with time step `dt` (s) and master `seed`.
pub fn build(net: &Network, dt: f64, seed: u64, opts: &BuildOptions) -> Result<Model, BuildError> {
    let t_start = Instant::now();
    if !(dt.is_finite() && dt > 0.0) {
        return Err(invalid("simulator", "dt", dt, "finite, > 0 s"));
    }
    memory::check_memory(net)?;
    let seeds = draw_seeds(net, seed);
    let mut ensembles: Vec<BuiltEnsemble> = net
        .ensembles
        .par_iter()
        .enumerate()
        .map(|(i, e)| build_ensemble(e, net.ensemble_name(EnsembleId(i)), seeds.ensembles[i]))
        .collect::<Result<_, _>>()?;
    for (i, node) in net.nodes.iter().enumerate() {
        let name = net.node_name(NodeId(i));
        if let NodeOutput::Constant(v) = &node.output {
            check_output_in(v, v.len(), opts.precision).map_err(|problem| {
                BuildError::BadFunction {
                    object: name.clone(),
                    problem,
                }
            })?;
        }
    }

    // connections and probes: validate, classify, queue decode jobs
    let mut jobs: Vec<Vec<DecodeJob>> = (0..ensembles.len()).map(|_| Vec::new()).collect();
    let (mut conns, conn_jobs) = build_connections(net, &mut ensembles, dt, &mut jobs)?;
    let (mut probes, probe_jobs) = build_probes(net, &ensembles, dt, &mut jobs)?;
    let levels = schedule(net, &conns, ensembles.len())?;
    let mut stats = solve_all(&ensembles, &mut jobs, opts)?;
    fold_decoders(net, &ensembles, &mut conns, &conn_jobs, &mut jobs)?;
    for (pi, probe) in probes.iter_mut().enumerate() {
        if let Some((e, k)) = probe_jobs[pi] {
            probe.source = ProbeSource::Decoded {
                ens: e,
                weights: std::mem::take(&mut jobs[e][k].decoders),
            };
        }
    }
    stats.total_s = t_start.elapsed().as_secs_f64();
    Ok(Model {
        dt,
        seed,
        ensembles,
        nodes: net.nodes.clone(),
        connections: conns,
        probes,
        levels,
        stats,
        cpu: CpuFeatures::detect(),
        precision: opts.precision,
    })
}
