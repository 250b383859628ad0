//! Turning a built model into a runnable simulator: the per-level plan of the parallel step,
//! merged decoders, the huge-page step arrays, the initial state (and `reset`).

use super::decode::{merge_decoders, MergedDecoders};
use super::options::ProbeData;
use super::options::{zero_threads, SimCounters};
use super::state::{padded_zeros, ConnState, EnsState, ProbeState, Simulator};
use crate::builder::{Filter, Model, ProbeSource, Signal, Sink, Source};
use crate::error::BuildError;
use crate::network::NodeOutput;
use crate::neurons::StepOutput;
use crate::precision::Precision;
use std::sync::Arc;

fn signal_object(s: &Signal, n_ens: usize) -> usize {
    match s {
        Signal::NodeOut(n) => n_ens + n,
        Signal::DirectEns(e) | Signal::Neurons(e) => *e,
    }
}

impl Simulator {
    pub(crate) fn assemble(model: Arc<Model>, threads: Option<usize>) -> Result<Self, BuildError> {
        if threads == Some(0) {
            return Err(zero_threads());
        }
        let threads =
            threads.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
        let n_ens = model.ensembles.len();
        // small models step on the calling thread alone: no helper threads are started
        let parallel = threads > 1 && model.n_neurons() >= 2000 && n_ens > 1;
        let helpers = if parallel { threads - 1 } else { 0 };
        let team = super::team::Team::new(helpers).map_err(|e| BuildError::ThreadTeam {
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
            if c.filter.is_none() {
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
            hot: super::hot::HotArrays::with_capacity(0),
            hot32: super::hot::HotArrays::with_capacity(0),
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
            functions_on_calling_thread: false,
            n_steps: 0,
            team,
            model,
        };
        sim.check_parallel_plan()
            .map_err(|what| BuildError::Internal { what })?;
        sim.reset();
        if sim.model.precision == Precision::F32 {
            sim.check_f32_model()?;
        }
        Ok(sim)
    }

    /// [`Precision::F32`]'s checks of the assembled simulator, for a model built in either
    /// precision (`Model::precision` may be switched after the build): every constant node
    /// output within the f32 range, and the rounded encoders, biases and decoders of each
    /// ensemble finite (a larger double rounds to ±inf, which makes the currents infinite and
    /// the neuron state NaN).
    fn check_f32_model(&self) -> Result<(), BuildError> {
        let m = &self.model;
        for (i, node) in m.nodes.iter().enumerate() {
            if let NodeOutput::Constant(v) = &node.output {
                crate::builder::check_output_in(v, v.len(), Precision::F32).map_err(|problem| {
                    BuildError::BadFunction {
                        object: if node.label.is_empty() {
                            format!("node {i}")
                        } else {
                            format!("node \"{}\"", node.label)
                        },
                        problem,
                    }
                })?;
            }
        }
        let hot = self.hot32.as_slice();
        for (e, st) in m.ensembles.iter().zip(&self.ens) {
            for (field, r) in [
                ("encoders", &st.enc_t),
                ("bias", &st.bias),
                ("decoders", &st.dec_w),
            ] {
                if let Some(k) = hot[r.clone()].iter().position(|x| !x.is_finite()) {
                    return Err(BuildError::InvalidParameter {
                        object: e.name.clone(),
                        field: field.to_string(),
                        value: format!("a value beyond the f32 range at index {k}"),
                        allowed: format!(
                            "|x| <= {:e} (precision 32; the gains and scaled encoders, biases \
                             and decoders with any transform folded in are rounded to f32)",
                            f32::MAX
                        ),
                    });
                }
            }
        }
        Ok(())
    }

    /// Checks what the `unsafe` accesses of the parallel step (`step.rs`) rely on, so that a
    /// plan breaking it is an error at build time instead of a data race: every item of a
    /// level's loop is a distinct neural ensemble (stepped by one task alone; Direct ensembles,
    /// which the tail item reads, are never stepped); each ensemble's outgoing filtered
    /// connections are decoded from it alone; the tail items update only connections from nodes
    /// and Direct ensembles; and every filtered connection's next state has exactly one writer
    /// (its ensemble's task, a tail item, or the calling thread after the loop).
    pub(crate) fn check_parallel_plan(&self) -> Result<(), String> {
        let m = &self.model;
        let n_ens = m.ensembles.len();
        let mut stepped = vec![false; n_ens];
        for (l, (_, ens_ids, _)) in self.plan.iter().enumerate() {
            for &i in ens_ids {
                if i >= n_ens || m.ensembles[i].neuron.is_none() {
                    return Err(format!("level {l}: loop item {i} is not a neural ensemble"));
                }
                if std::mem::replace(&mut stepped[i], true) {
                    return Err(format!("ensemble {i} is an item of more than one loop"));
                }
            }
        }
        let mut writer: Vec<Option<String>> = vec![None; m.connections.len()];
        let mut claim = |ci: usize, who: String| match &writer[ci] {
            Some(first) => Err(format!(
                "connection {ci}: next filter state written by {first} and by {who}"
            )),
            None => {
                writer[ci] = Some(who);
                Ok(())
            }
        };
        for (i, out) in self.outgoing.iter().enumerate() {
            for &ci in out {
                if !matches!(m.connections[ci].source, Source::Decoded { ens, .. } if ens == i) {
                    return Err(format!(
                        "connection {ci} is updated by ensemble {i}'s task but not decoded from it"
                    ));
                }
                claim(ci, format!("ensemble {i}'s task"))?;
            }
        }
        for (l, side) in self.side_updates.iter().enumerate() {
            for &ci in side {
                if !matches!(
                    m.connections[ci].source,
                    Source::Value {
                        signal: Signal::NodeOut(_) | Signal::DirectEns(_),
                        ..
                    }
                ) {
                    return Err(format!(
                        "connection {ci} is updated by level {l}'s tail item but not from a node \
                         or a Direct ensemble"
                    ));
                }
                claim(ci, format!("level {l}'s tail item"))?;
            }
        }
        for &ci in &self.serial_updates {
            claim(ci, "the calling thread".to_string())?;
        }
        for (ci, c) in m.connections.iter().enumerate() {
            if !c.filter.is_none() && writer[ci].is_none() {
                return Err(format!("filtered connection {ci} is never updated"));
            }
        }
        Ok(())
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
        // F64: the arrays as built; F32: rounded once (the decoders were solved in f64)
        let f32_mode = m.precision == Precision::F32;
        let mut hot = super::hot::HotArrays::with_capacity(if f32_mode { 0 } else { hot_len });
        let mut hot32 =
            super::hot::HotArrays::<f32>::with_capacity(if f32_mode { hot_len } else { 0 });
        let mut put = |x: &[f64]| {
            if f32_mode {
                hot32.push(&x.iter().map(|&v| v as f32).collect::<Vec<f32>>())
            } else {
                hot.push(x)
            }
        };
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
                current: Vec::with_capacity(if f32_mode { 0 } else { e.n_neurons }),
                current32: Vec::with_capacity(if f32_mode { e.n_neurons } else { 0 }),
                input32: padded_zeros(if f32_mode { e.dimensions } else { 0 }),
                current_bound: if f32_mode {
                    let b = e.bias.iter().fold(0.0f64, |m, x| m.max(x.abs()));
                    let enc = e
                        .scaled_encoders
                        .chunks(e.dimensions.max(1))
                        .map(|row| row.iter().map(|x| x.abs()).sum::<f64>())
                        .fold(0.0f64, f64::max);
                    (b, enc)
                } else {
                    (0.0, 0.0)
                },
                neuron_in32: Vec::new(),
                dec_val32: padded_zeros(if f32_mode { md.width } else { 0 }),
                state: if f32_mode {
                    Default::default()
                } else {
                    e.neuron
                        .as_ref()
                        .map(|t| t.init_state(e.initial_voltage.clone()))
                        .unwrap_or_default()
                },
                state32: if f32_mode {
                    e.neuron
                        .as_ref()
                        .map(|t| t.init_state(e.initial_voltage.clone()).to_precision())
                        .unwrap_or_default()
                } else {
                    Default::default()
                },
                out: StepOutput::default(),
                record_current: rc,
            })
            .collect();
        self.hot = hot;
        self.hot32 = hot32;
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
                .map(|c| padded_zeros(c.filter.state_len(c.size_out)))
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
                // Lowpass updates its state in place; the other filters step from one buffer
                // into the other
                let next = match p.filter {
                    Filter::None | Filter::Lowpass { .. } => 0,
                    _ => p.filter.state_len(w),
                };
                ProbeState {
                    dec,
                    value: vec![0.0; w],
                    filt: vec![0.0; p.filter.state_len(w).max(w)],
                    filt_next: vec![0.0; next],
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
}

#[cfg(test)]
mod tests {
    use crate::*;

    /// A model with two neural ensembles in one loop, a Direct ensemble and a node feeding
    /// them, and filtered connections of every kind.
    fn sim() -> Simulator {
        let mut net = Network::new();
        let stim = net.add_node(Node::time(1, |t| vec![t.sin()]));
        let a = net.add_ensemble(Ensemble::new(1200, 1).label("a"));
        let b = net.add_ensemble(Ensemble::new(1200, 1).label("b"));
        let d = net.add_ensemble(
            Ensemble::new(1, 1)
                .neuron_type(NeuronModel::Direct)
                .label("d"),
        );
        net.connect(stim, a, Connection::new());
        net.connect(stim, d, Connection::new());
        net.connect(d, b, Connection::new());
        net.connect(a, b, Connection::new());
        net.connect(b, a, Connection::new());
        let opts = SimOptions {
            threads: Some(2),
            build: BuildOptions {
                cache: CachePolicy::Disabled,
                ..Default::default()
            },
        };
        Simulator::with_options(&net, 0.001, 1, opts).unwrap()
    }

    #[test]
    fn the_parallel_plan_is_checked_and_holds() {
        let mut s = sim();
        assert_eq!(s.check_parallel_plan(), Ok(()));
        // an ensemble stepped by two loop items
        let i = s.plan[0].1[0];
        s.plan[0].1.push(i);
        assert!(s
            .check_parallel_plan()
            .unwrap_err()
            .contains("more than one loop"));
        s.plan[0].1.pop();
        // a connection with two writers of its next state
        let ci = s.outgoing[i][0];
        s.serial_updates.push(ci);
        let e = s.check_parallel_plan().unwrap_err();
        assert!(
            e.contains("written by ensemble") && e.contains("calling thread"),
            "{e}"
        );
        s.serial_updates.pop();
        // a task updating a connection that is not its own
        let other = (0..s.outgoing.len())
            .find(|&k| k != i && !s.outgoing[k].is_empty())
            .unwrap();
        let foreign = s.outgoing[other].pop().unwrap();
        s.outgoing[i].push(foreign);
        assert!(s
            .check_parallel_plan()
            .unwrap_err()
            .contains("not decoded from it"));
    }
}
