//! The peak memory of a build, estimated from the description before anything is allocated, so
//! a network too large for this machine is refused with [`BuildError::TooLarge`] instead of
//! failing an allocation (an abort) deep in a decoder solve.
//!
//! Where the memory goes: the decoder solve of a neural ensemble of n neurons over m eval points
//! (docs/semantics.md §3) holds its activities A (m × n) and the Gram matrix AᵀA (n × n) at
//! once. With Nengo's default m = max(…, 2n) ([`default_n_eval_points`]) that is 24·n² bytes:
//! 2.4 GB at n = 10 000, 240 GB at n = 100 000. Solves of different ensembles run in parallel,
//! one per build thread.

use super::ensemble::default_n_eval_points;
use crate::error::BuildError;
use crate::network::*;

/// Bytes of one f64.
const F64: u128 = 8;

/// What the estimate counts for one neural ensemble.
#[derive(Debug, Clone, Copy)]
struct EnsembleCost {
    /// Bytes held from its build to the end of the build (model arrays, targets, decoders).
    kept: u128,
    /// Bytes of its decoder solve's work arrays, freed when the solve ends.
    solve: u128,
    /// Neurons.
    n: usize,
    /// Eval points.
    m: usize,
}

/// Number of eval points the build will use for `e` (explicit points, the given count, or
/// Nengo's default).
fn eval_point_count(e: &Ensemble) -> usize {
    match (&e.eval_points, e.n_eval_points) {
        (crate::dists::Dist::Explicit(v), None) => v.len() / e.dimensions.max(1),
        (_, Some(m)) => m,
        (_, None) => default_n_eval_points(e.n_neurons, e.dimensions),
    }
}

/// Width of the decoded output of a connection or probe from `(ensemble, slice)`.
fn width(net: &Network, e: EnsembleId, slice: &Option<std::ops::Range<usize>>) -> usize {
    match slice {
        Some(r) => r.len(),
        None => net.ensembles.get(e.0).map_or(0, |x| x.dimensions),
    }
}

/// The cost of each neural ensemble, with its index.
fn costs(net: &Network) -> Vec<(usize, EnsembleCost)> {
    // decoded output columns of each ensemble (all its connections and decoded probes)
    let mut cols = vec![0u128; net.ensembles.len()];
    let mut weights = 0u128;
    for (pre, post, c) in &net.connections {
        if let Target::Ensemble(e) = pre.target {
            let w = c
                .function
                .as_ref()
                .map_or_else(|| width(net, e, &pre.slice), |(s, _)| *s);
            if let Some(k) = cols.get_mut(e.0) {
                *k += w as u128;
            }
            if c.full_weights {
                if let (Some(a), Target::Ensemble(b)) = (net.ensembles.get(e.0), post.target) {
                    let nb = net.ensembles.get(b.0).map_or(0, |x| x.n_neurons);
                    weights += F64 * a.n_neurons as u128 * nb as u128;
                }
            }
        }
    }
    for p in &net.probes {
        if let (Target::Ensemble(e), ProbeAttr::Decoded) = (p.target.target, p.attr) {
            if let Some(k) = cols.get_mut(e.0) {
                *k += width(net, e, &p.target.slice) as u128;
            }
        }
    }
    let mut out: Vec<(usize, EnsembleCost)> = net
        .ensembles
        .iter()
        .zip(&cols)
        .enumerate()
        .filter(|(_, (e, _))| matches!(e.neuron_type, NeuronModel::Neural(_)))
        .map(|(i, (e, &w))| {
            let (n, d, m) = (
                e.n_neurons as u128,
                e.dimensions as u128,
                eval_point_count(e) as u128,
            );
            let cost = EnsembleCost {
                // eval points m × d; gain, bias, initial voltage n; encoders, scaled encoders
                // n × d; targets m × w and decoders + rmses (n + 1) × w
                kept: F64 * (m * d + 3 * n + 2 * n * d + m * w + (n + 1) * w),
                // activities m × n (+ eval points by column m × d), Gram n × n, right-hand
                // sides, residuals m × w, solution n × w; no solve without decoded outputs
                solve: if w == 0 {
                    0
                } else {
                    F64 * (m * n + m * d + n * n + 2 * m * w + n * w)
                },
                n: e.n_neurons,
                m: eval_point_count(e),
            };
            (i, cost)
        })
        .collect();
    if let Some((_, first)) = out.first_mut() {
        first.kept += weights;
    }
    out
}

/// Estimated peak bytes of building `net` with `parallel_solves` decoder solves at a time (the
/// build's thread count) and every solve computed (a cold decoder cache: the worst case).
///
/// Counted: every neural ensemble's model arrays, targets and decoders, full weight matrices,
/// and the work arrays of the `parallel_solves` largest solves at once (activities m × n, Gram
/// matrix n × n, right-hand sides, residuals). Not counted: the simulator built afterwards and
/// small per-object overheads, so the true peak is a little higher.
pub fn estimate_build_bytes(net: &Network, parallel_solves: usize) -> u64 {
    let c = costs(net);
    let kept: u128 = c.iter().map(|(_, e)| e.kept).sum();
    let mut solves: Vec<u128> = c.iter().map(|(_, e)| e.solve).collect();
    solves.sort_unstable_by(|a, b| b.cmp(a));
    let work: u128 = solves.iter().take(parallel_solves.max(1)).sum();
    u64::try_from(kept + work).unwrap_or(u64::MAX)
}

/// Memory available to a new allocation now (bytes): `MemAvailable` of `/proc/meminfo`; `None`
/// where that cannot be read (not Linux), in which case no build is refused.
pub fn available_memory_bytes() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kib: u64 = line
        .trim_start_matches("MemAvailable:")
        .trim()
        .trim_end_matches("kB")
        .trim()
        .parse()
        .ok()?;
    kib.checked_mul(1024)
}

/// Refuses to build `net` with `parallel_solves` solves at a time when its estimate
/// ([`estimate_build_bytes`]) exceeds `available` bytes; names the largest ensemble.
pub fn check_build_memory(
    net: &Network,
    parallel_solves: usize,
    available: u64,
) -> Result<(), BuildError> {
    let needed = estimate_build_bytes(net, parallel_solves);
    if needed <= available {
        return Ok(());
    }
    let all = costs(net);
    let object = match all.iter().max_by_key(|(_, c)| c.solve) {
        Some((i, c)) => format!(
            "{} ({} neurons, {} eval points; {} neural ensembles, {} solved at a time)",
            net.ensemble_name(EnsembleId(*i)),
            c.n,
            c.m,
            all.len(),
            parallel_solves.max(1)
        ),
        None => "network".to_string(),
    };
    Err(BuildError::TooLarge {
        object,
        bytes_needed: needed,
        bytes_available: available,
    })
}

/// The check [`super::build`] makes first: the estimate with the current thread pool's size
/// against [`available_memory_bytes`] (no check where that is unknown).
pub(crate) fn check_memory(net: &Network) -> Result<(), BuildError> {
    match available_memory_bytes() {
        Some(avail) => check_build_memory(net, rayon::current_num_threads(), avail),
        None => Ok(()),
    }
}
