//! Connections: validation, classification into sources and sinks, decode jobs, and the
//! transforms folded into the decoders.

use super::filter::build_filter;
use super::model::*;
use super::solve::DecodeJob;
use super::validate::*;
use crate::error::BuildError;
use crate::network::*;

/// The index of the decode job of each connection or probe that has one: (ensemble, job index
/// in that ensemble's list).
pub(crate) type JobIndex = Vec<Option<(usize, usize)>>;

/// Validates and classifies the connections, queueing a decode job for each decoded one.
/// (~155 lines: one `match` over the pre/post kinds, each arm a few lines; kept together so
/// every combination is seen beside the others.)
pub(crate) fn build_connections(
    net: &Network,
    ensembles: &mut [BuiltEnsemble],
    dt: f64,
    jobs: &mut [Vec<DecodeJob>],
) -> Result<(Vec<BuiltConnection>, JobIndex), BuildError> {
    // (connection index or probe index, job index in the ensemble's list)
    let mut conn_jobs: Vec<Option<(usize, usize)>> = vec![None; net.connections.len()];
    let mut conns: Vec<BuiltConnection> = Vec::with_capacity(net.connections.len());
    for (ci, (pre, post, c)) in net.connections.iter().enumerate() {
        let name = net.connection_name(ci);
        let pre_size = endpoint_size(net, &pre.target)?;
        let post_size = post_endpoint_size(net, &post.target)?;
        let pre_slice = resolve_slice(&name, &pre.slice, pre_size)?;
        let post_slice = resolve_slice(&name, &post.slice, post_size)?;
        if let Solver::LstsqL2 { reg } | Solver::LstsqL2nz { reg } = c.solver {
            if !(reg.is_finite() && reg >= 0.0) {
                return Err(invalid(&name, "reg", reg, "finite, >= 0"));
            }
        }
        let fsize = match (&c.function, &c.targets) {
            (Some(_), Some(_)) => {
                return Err(invalid(
                    &name,
                    "function",
                    "both a function and target values",
                    "one of them",
                ))
            }
            (Some((s, _)), None) | (None, Some((s, _))) => *s,
            (None, None) => pre_slice.len(),
        };
        let size_out = transform_shape(&name, &c.transform, fsize)?;
        if size_out != post_slice.len() {
            return Err(BuildError::DimensionMismatch {
                object: name,
                what: "connection output size vs post (slice) size".into(),
                expected: post_slice.len(),
                got: size_out,
            });
        }
        if let Target::Neurons(e) = pre.target {
            if pre_size == 0 {
                return Err(invalid(
                    &name,
                    "pre",
                    "Direct ensemble .neurons",
                    "a neural ensemble (Direct mode has no neurons)",
                ));
            }
            if c.function.is_some() {
                return Err(invalid(
                    &name,
                    "function",
                    "given",
                    "no function on a .neurons pre",
                ));
            }
            let _ = e;
        }
        if let Target::Neurons(_) = post.target {
            if post_size == 0 {
                return Err(invalid(
                    &name,
                    "post",
                    "Direct ensemble .neurons",
                    "a neural ensemble (Direct mode has no neurons)",
                ));
            }
        }
        if let Target::Node(nd) = post.target {
            let node = &net.nodes[nd.0];
            if node.size_in() == 0 {
                return Err(BuildError::DimensionMismatch {
                    object: name,
                    what: "post node input size".into(),
                    expected: post_slice.len(),
                    got: 0,
                });
            }
        }
        let filter = build_filter(&name, &c.synapse, dt)?;
        if c.full_weights {
            let neural = |t: &Target| matches!(t, Target::Ensemble(e) if matches!(net.ensembles[e.0].neuron_type, NeuronModel::Neural(_)));
            if !(neural(&pre.target) && neural(&post.target)) {
                return Err(invalid(
                    &name,
                    "full_weights",
                    true,
                    "only between neural ensembles (not nodes, .neurons or Direct)",
                ));
            }
        }
        let sink = match post.target {
            Target::Ensemble(e) if c.full_weights => {
                ensembles[e.0].has_neuron_input = true;
                Sink::Currents(e.0)
            }
            Target::Ensemble(e) => Sink::EnsembleIn(e.0, post_slice),
            Target::Neurons(e) => {
                ensembles[e.0].has_neuron_input = true;
                Sink::NeuronsIn(e.0, post_slice)
            }
            Target::Node(n) => Sink::NodeIn(n.0, post_slice),
        };
        let decoded = matches!(pre.target, Target::Ensemble(e) if ensembles[e.0].neuron.is_some());
        if !decoded {
            for (field, given) in [
                ("function", c.targets.is_some()),
                ("eval_points", c.eval_points.is_some()),
                ("solver", !matches!(c.solver, Solver::LstsqL2 { .. })),
            ] {
                if given {
                    return Err(invalid(
                        &name,
                        field,
                        match field {
                            "function" => "target values".to_string(),
                            "solver" => c.solver.describe(),
                            _ => "given".to_string(),
                        },
                        "only on a connection from a neural ensemble (others apply their function exactly)",
                    ));
                }
            }
        }
        let source = match pre.target {
            Target::Ensemble(e) if decoded => {
                let ens = &ensembles[e.0];
                let (m, d) = (ens.eval_points.len() / ens.dimensions, ens.dimensions);
                let m = match &c.eval_points {
                    Some(p) => {
                        if p.is_empty() || p.len() % d != 0 {
                            return Err(invalid(
                                &name,
                                "eval_points",
                                format!("{} values", p.len()),
                                &format!("a non-empty m x {d} array (pre dimensions {d})"),
                            ));
                        }
                        if let Some(x) = p.iter().find(|x| !x.is_finite()) {
                            return Err(invalid(&name, "eval_points", x, "finite values"));
                        }
                        p.len() / d
                    }
                    None => m,
                };
                if let Some((s, t)) = &c.targets {
                    if t.len() != m * s {
                        return Err(invalid(
                            &name,
                            "function",
                            format!("{} target values", t.len()),
                            &format!("{m} eval points x {s} values = {}", m * s),
                        ));
                    }
                    if let Some(x) = t.iter().find(|x| !x.is_finite()) {
                        return Err(invalid(&name, "function", x, "finite target values"));
                    }
                }
                if let Solver::Given(dec) = &c.solver {
                    if dec.len() != ens.n_neurons * fsize {
                        return Err(invalid(
                            &name,
                            "solver",
                            c.solver.describe(),
                            &format!(
                                "decoders of {} neurons x {fsize} values = {}",
                                ens.n_neurons,
                                ens.n_neurons * fsize
                            ),
                        ));
                    }
                    if let Some(x) = dec.iter().find(|x| !x.is_finite()) {
                        return Err(invalid(&name, "solver", x, "finite decoders"));
                    }
                }
                jobs[e.0].push(DecodeJob {
                    owner: name.clone(),
                    slice: pre_slice,
                    function: c.function.clone(),
                    solver: c.solver.clone(),
                    eval_points: c.eval_points.clone(),
                    targets: c.targets.as_ref().map(|t| t.1.clone()).unwrap_or_default(),
                    given_targets: c.targets.is_some(),
                    fsize,
                    decoders: vec![],
                    rmses: vec![],
                });
                conn_jobs[ci] = Some((e.0, jobs[e.0].len() - 1));
                Source::Decoded {
                    ens: e.0,
                    weights: vec![],
                }
            }
            Target::Ensemble(e) => Source::Value {
                signal: Signal::DirectEns(e.0),
                slice: pre_slice,
                function: c.function.clone(),
                transform: c.transform.clone(),
            },
            Target::Neurons(e) => Source::Value {
                signal: Signal::Neurons(e.0),
                slice: pre_slice,
                function: None,
                transform: c.transform.clone(),
            },
            Target::Node(n) => Source::Value {
                signal: Signal::NodeOut(n.0),
                slice: pre_slice,
                function: c.function.clone(),
                transform: c.transform.clone(),
            },
        };
        // functions on non-neural pres are checked once on a zero input
        if let Source::Value {
            function: Some((fs, f)),
            slice,
            ..
        } = &source
        {
            let y = f(&vec![0.0; slice.len()]);
            check_output(&y, *fs).map_err(|problem| BuildError::BadFunction {
                object: name.clone(),
                problem: format!("{problem} at zero input"),
            })?;
        }
        conns.push(BuiltConnection {
            name,
            source,
            sink,
            size_out,
            filter,
            solver_rmses: vec![],
            decoders: vec![],
        });
    }
    Ok((conns, conn_jobs))
}

/// Folds each decoded connection's transform into its decoders (and, for `weights=True`, the
/// post ensemble's encoders: full weights).
pub(crate) fn fold_decoders(
    net: &Network,
    ensembles: &[BuiltEnsemble],
    conns: &mut [BuiltConnection],
    conn_jobs: &JobIndex,
    jobs: &mut [Vec<DecodeJob>],
) -> Result<(), BuildError> {
    for (ci, conn) in conns.iter_mut().enumerate() {
        if let Some((e, k)) = conn_jobs[ci] {
            let job = &mut jobs[e][k];
            let t = &net.connections[ci].2.transform;
            let n = ensembles[e].n_neurons;
            let mut w = vec![0.0; n * conn.size_out];
            #[allow(clippy::needless_range_loop)]
            for j in 0..n {
                apply_transform(
                    t,
                    &job.decoders[j * job.fsize..(j + 1) * job.fsize],
                    &mut w[j * conn.size_out..(j + 1) * conn.size_out],
                );
            }
            if let Sink::Currents(post) = conn.sink {
                // W_full row j = E_post[:, post_slice] · (T d_j)  (docs/semantics.md §3,
                // weights=True)
                let Target::Ensemble(_) = net.connections[ci].1.target else {
                    unreachable!()
                };
                let pe = &ensembles[post];
                let ps = resolve_slice(&conn.name, &net.connections[ci].1.slice, pe.dimensions)?;
                let (np, dp) = (pe.n_neurons, pe.dimensions);
                let mut full = vec![0.0; n * np];
                for j in 0..n {
                    let wj = &w[j * conn.size_out..(j + 1) * conn.size_out];
                    for p in 0..np {
                        let row = &pe.scaled_encoders[p * dp + ps.start..p * dp + ps.end];
                        full[j * np + p] = row.iter().zip(wj).map(|(a, b)| a * b).sum();
                    }
                }
                w = full;
                conn.size_out = np;
            }
            conn.source = Source::Decoded { ens: e, weights: w };
            conn.solver_rmses = job.rmses.clone();
            conn.decoders = std::mem::take(&mut job.decoders);
        }
    }
    Ok(())
}
