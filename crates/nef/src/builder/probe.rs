//! Probes: what each records, its synapse and sampling, and its decode job.

use super::connection::JobIndex;
use super::filter::build_filter;
use super::model::*;
use super::solve::DecodeJob;
use super::validate::*;
use crate::error::BuildError;
use crate::network::*;

/// Validates the probes, queueing a decode job for each decoded one.
pub(crate) fn build_probes(
    net: &Network,
    ensembles: &[BuiltEnsemble],
    dt: f64,
    jobs: &mut [Vec<DecodeJob>],
) -> Result<(Vec<BuiltProbe>, JobIndex), BuildError> {
    let mut probe_jobs: Vec<Option<(usize, usize)>> = vec![None; net.probes.len()];
    let mut probes = Vec::with_capacity(net.probes.len());
    for (pi, p) in net.probes.iter().enumerate() {
        let name = format!("probe {pi} of {}", net.target_name(&p.target.target));
        let filter = build_filter(&name, &p.synapse, dt)?;
        let period_steps = match p.sample_every {
            None => 1.0,
            // (a period shorter than dt records every step, as in Nengo)
            Some(s) if s.is_finite() && s > 0.0 => s / dt,
            Some(s) => return Err(invalid(&name, "sample_every", s, "finite, > 0 s")),
        };
        let size = endpoint_size(net, &p.target.target)?;
        let (source, full) = match (p.target.target, p.attr) {
            (Target::Ensemble(e), ProbeAttr::Decoded) => {
                let ens = &ensembles[e.0];
                if ens.neuron.is_some() {
                    let slice = resolve_slice(&name, &p.target.slice, size)?;
                    jobs[e.0].push(DecodeJob {
                        owner: name.clone(),
                        slice: slice.clone(),
                        function: None,
                        solver: Solver::LstsqL2 { reg: p.reg },
                        eval_points: None,
                        targets: vec![],
                        given_targets: false,
                        fsize: slice.len(),
                        decoders: vec![],
                        rmses: vec![],
                    });
                    probe_jobs[pi] = Some((e.0, jobs[e.0].len() - 1));
                    (
                        ProbeSource::Decoded {
                            ens: e.0,
                            weights: vec![],
                        },
                        slice.len(),
                    )
                } else {
                    (ProbeSource::Signal(Signal::DirectEns(e.0)), size)
                }
            }
            (Target::Ensemble(e), ProbeAttr::Input) => (ProbeSource::EnsembleInput(e.0), size),
            (Target::Node(n), ProbeAttr::Decoded) => {
                (ProbeSource::Signal(Signal::NodeOut(n.0)), size)
            }
            (Target::Neurons(e), ProbeAttr::Spikes) | (Target::Ensemble(e), ProbeAttr::Spikes)
                if ensembles[e.0].neuron.is_some() =>
            {
                (
                    ProbeSource::Signal(Signal::Neurons(e.0)),
                    ensembles[e.0].n_neurons,
                )
            }
            (Target::Neurons(e), ProbeAttr::Voltage)
            | (Target::Ensemble(e), ProbeAttr::Voltage)
                if ensembles[e.0].neuron.is_some() =>
            {
                (ProbeSource::Voltage(e.0), ensembles[e.0].n_neurons)
            }
            (Target::Neurons(e), ProbeAttr::Current)
            | (Target::Ensemble(e), ProbeAttr::Current)
                if ensembles[e.0].neuron.is_some() =>
            {
                (ProbeSource::Current(e.0), ensembles[e.0].n_neurons)
            }
            (t, a) => {
                return Err(invalid(
                    &name,
                    "attribute",
                    format!("{a:?}"),
                    &format!("an attribute that {} has", net.target_name(&t)),
                ))
            }
        };
        // a decoded ensemble probe's slice is applied by its decoders; others slice the source
        let slice = match source {
            ProbeSource::Decoded { .. } => 0..full,
            _ => resolve_slice(&name, &p.target.slice, full)?,
        };
        probes.push(BuiltProbe {
            name,
            source,
            slice,
            filter,
            period_steps,
            keep_history: p.keep_history,
        });
    }
    Ok((probes, probe_jobs))
}
