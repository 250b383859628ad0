//! The step schedule: the objects in the order of the `synapse=None` graph.

use super::model::*;
use crate::error::BuildError;
use crate::network::*;

/// Orders objects by the `synapse=None` graph (Kahn's algorithm, longest-path levels); a cycle is
/// an algebraic loop.
pub(crate) fn schedule(
    net: &Network,
    conns: &[BuiltConnection],
    n_ens: usize,
) -> Result<Vec<Vec<usize>>, BuildError> {
    let n_obj = n_ens + net.nodes.len();
    let obj_of_signal = |s: &Signal| match s {
        Signal::NodeOut(n) => n_ens + n,
        Signal::DirectEns(e) | Signal::Neurons(e) => *e,
    };
    let mut adj: Vec<Vec<usize>> = vec![Vec::new(); n_obj];
    let mut indeg = vec![0usize; n_obj];
    for c in conns.iter().filter(|c| c.filter.is_none()) {
        let from = match &c.source {
            Source::Decoded { ens, .. } => *ens,
            Source::Value { signal, .. } => obj_of_signal(signal),
        };
        let to = match &c.sink {
            Sink::EnsembleIn(e, _) | Sink::NeuronsIn(e, _) | Sink::Currents(e) => *e,
            Sink::NodeIn(n, _) => n_ens + n,
        };
        adj[from].push(to);
        indeg[to] += 1;
    }
    let mut level = vec![0usize; n_obj];
    let mut queue: Vec<usize> = (0..n_obj).filter(|&i| indeg[i] == 0).collect();
    let mut seen = 0;
    while let Some(u) = queue.pop() {
        seen += 1;
        for &v in &adj[u] {
            level[v] = level[v].max(level[u] + 1);
            indeg[v] -= 1;
            if indeg[v] == 0 {
                queue.push(v);
            }
        }
    }
    let name = |i: usize| {
        if i < n_ens {
            net.ensemble_name(EnsembleId(i))
        } else {
            net.node_name(NodeId(i - n_ens))
        }
    };
    if seen < n_obj {
        let on_loop: Vec<String> = (0..n_obj).filter(|&i| indeg[i] > 0).map(name).collect();
        return Err(BuildError::AlgebraicLoop {
            objects: on_loop.join(", "),
        });
    }
    let n_levels = level.iter().copied().max().map_or(0, |m| m + 1);
    let mut levels = vec![Vec::new(); n_levels];
    for (i, &l) in level.iter().enumerate() {
        levels[l].push(i);
    }
    Ok(levels)
}
