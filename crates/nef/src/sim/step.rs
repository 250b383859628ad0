//! One simulator step, phase by phase (docs/semantics.md §4), and the ensemble task of the
//! parallel loop.

use super::decode::{decode, neuron_vector};
use super::state::{ConnState, EnsState, Simulator};
use crate::builder::{
    apply_transform, check_output_in, Filter, Model, ProbeSource, Signal, Sink, Source,
};
use crate::error::SimError;
use crate::network::NodeOutput;
use crate::precision::{round32, Precision};

/// The step being run, for error messages.
#[derive(Clone, Copy)]
struct StepAt {
    /// Step number (the first is 1).
    step: u64,
    /// Simulated time at the end of the step, t = step·dt (s).
    time_s: f64,
}

impl StepAt {
    /// A bad value of `object` in this step.
    fn bad(&self, object: &str, problem: String) -> SimError {
        SimError::BadValue {
            object: object.to_string(),
            step: self.step,
            time_s: self.time_s,
            problem,
        }
    }
}

impl Simulator {
    /// One step at t = n·dt, phase by phase (the order of the module docs).
    pub(crate) fn step_inner(&mut self) -> Result<(), SimError> {
        let model = self.model.clone();
        self.n_steps += 1;
        let at = StepAt {
            step: self.n_steps,
            time_s: self.n_steps as f64 * model.dt,
        };
        self.add_filtered_inputs(&model);
        for level in 0..self.plan.len() {
            self.run_nodes(&model, level, at)?;
            self.run_ensembles(&model, level, at)?;
            self.add_unfiltered(&model, level, at)?;
        }
        self.update_remaining_filters(&model, at)?;
        std::mem::swap(&mut self.filt, &mut self.filt_next);
        self.record_probes(&model, at);
        self.count_work(&model);
        Ok(())
    }

    /// Step 1: reset the accumulators and add the filtered connection outputs (state from the
    /// previous step); the ensembles with `own_inputs` do this in their task (`step_ensemble`).
    fn add_filtered_inputs(&mut self, model: &Model) {
        for (e, own) in self.ens.iter_mut().zip(&self.own_inputs) {
            if !own {
                e.input.fill(0.0);
                e.neuron_in.fill(0.0);
            }
        }
        for v in &mut self.node_in {
            v.fill(0.0);
        }
        for &ci in &self.serial_sums {
            let c = &model.connections[ci];
            add_to_sink(
                model,
                &c.sink,
                &self.filt[ci][..c.size_out],
                &mut self.ens,
                &mut self.node_in,
            );
        }
    }

    /// Step 2, first part of a level: its nodes compute their output.
    fn run_nodes(&mut self, model: &Model, level: usize, at: StepAt) -> Result<(), SimError> {
        let t = at.time_s;
        for &n in &self.plan[level].0 {
            let node = &model.nodes[n];
            let name = || {
                if node.label.is_empty() {
                    format!("node {n}")
                } else {
                    format!("node \"{}\"", node.label)
                }
            };
            match &node.output {
                NodeOutput::Constant(_) | NodeOutput::External(_) => {}
                NodeOutput::Passthrough(_) => {
                    let (i, o) = (&self.node_in[n], &mut self.node_out[n]);
                    o.copy_from_slice(i);
                }
                NodeOutput::Time { size_out, f } => {
                    let y = f(t);
                    check_output_in(&y, *size_out, model.precision)
                        .map_err(|p| at.bad(&name(), format!("output {p}")))?;
                    self.node_out[n].copy_from_slice(&y);
                }
                NodeOutput::TimeInput { size_out, f, .. } => {
                    let y = f(t, &self.node_in[n]);
                    check_output_in(&y, *size_out, model.precision)
                        .map_err(|p| at.bad(&name(), format!("output {p}")))?;
                    self.node_out[n].copy_from_slice(&y);
                }
            }
        }
        Ok(())
    }

    /// Step 2, the parallel loop of a level: each neural ensemble's task (inputs, encode, neuron
    /// step, decode, its outgoing filters), plus one tail item with the filter updates of step 3
    /// that depend on this level's nodes and Direct ensembles only, taken by whichever thread
    /// runs out of its own ensembles first.
    fn run_ensembles(&mut self, model: &Model, level: usize, at: StepAt) -> Result<(), SimError> {
        let ens_ids = &self.plan[level].1;
        let side_error = std::sync::Mutex::new(None::<SimError>);
        let conns = super::team::SharedMut(self.conns.as_mut_ptr());
        let filt_next = super::team::SharedMut(self.filt_next.as_mut_ptr());
        let ens = super::team::SharedMut(self.ens.as_mut_ptr());
        let side = || {
            for &ci in &self.side_updates[level] {
                let c = &model.connections[ci];
                // SAFETY: the ensemble tasks touch neither `conns` nor the next states of
                // connections from nodes and Direct ensembles, and the signals read here
                // (node outputs, Direct ensembles' inputs) are not written during the loop
                let (cs, next) = unsafe { (&mut *conns.at(ci), &mut *filt_next.at(ci)) };
                // SAFETY: only Direct ensembles are read (no task steps them)
                let ens_at = |e: usize| unsafe { &*ens.at(e) };
                if let Err(p) =
                    compute_value(model, ci, ens_at, &self.node_out, &self.conn_dec[ci], cs)
                {
                    let mut g = side_error.lock().unwrap_or_else(|p| p.into_inner());
                    *g = Some(at.bad(&c.name, p));
                    return;
                }
                if let Err(p) =
                    filter_update(model.precision, &c.filter, &self.filt[ci], &cs.value, next)
                {
                    let mut g = side_error.lock().unwrap_or_else(|p| p.into_inner());
                    *g = Some(at.bad(&c.name, p));
                    return;
                }
            }
        };
        let task = EnsembleTask {
            model,
            own_inputs: &self.own_inputs,
            incoming: &self.incoming,
            outgoing: &self.outgoing,
            filt: &self.filt,
            filt_next,
            dec: &self.conn_dec,
            hot: self.hot.as_slice(),
            hot32: self.hot32.as_slice(),
        };
        let run = |k: usize| {
            let Some(&i) = ens_ids.get(k) else {
                return side();
            };
            // SAFETY: `ens_ids` are distinct indices into `self.ens`, and the team hands each
            // k to one thread; `self.ens` outlives the loop.
            let st = unsafe { &mut *ens.at(i) };
            // SAFETY: the connections in `outgoing[i]` have ensemble i as their only pre, so
            // no other task of this loop touches their next state; `filt` is not written
            // during the loop.
            if let Err((object, problem)) = unsafe { task.step_ensemble(i, st) } {
                let mut g = side_error.lock().unwrap_or_else(|p| p.into_inner());
                g.get_or_insert_with(|| at.bad(&object, problem));
            }
        };
        // odd steps run each thread's ensembles backwards: see `team`. With
        // `functions_on_calling_thread` the tail item runs here first, on this thread.
        let items = if self.functions_on_calling_thread {
            side();
            ens_ids.len()
        } else {
            ens_ids.len() + 1
        };
        self.team.run(items, self.n_steps % 2 == 1, &run);
        if let Some(e) = side_error.into_inner().unwrap_or_else(|p| p.into_inner()) {
            return Err(e);
        }
        Ok(())
    }

    /// Step 2, last part of a level: the unfiltered (`synapse=None`) connections leaving it add
    /// their value into their targets.
    fn add_unfiltered(&mut self, model: &Model, level: usize, at: StepAt) -> Result<(), SimError> {
        for &ci in &self.plan[level].2 {
            let c = &model.connections[ci];
            let cs = &mut self.conns[ci];
            compute_value(
                model,
                ci,
                |e| &self.ens[e],
                &self.node_out,
                &self.conn_dec[ci],
                cs,
            )
            .map_err(|p| at.bad(&c.name, p))?;
            add_to_sink(
                model,
                &c.sink,
                &self.conns[ci].value,
                &mut self.ens,
                &mut self.node_in,
            );
        }
        Ok(())
    }

    /// Step 3: the filtered connections updated neither by an ensemble's task nor by a loop item
    /// (those from neuron outputs) update from this step's values (the caller then makes the new
    /// states current).
    fn update_remaining_filters(&mut self, model: &Model, at: StepAt) -> Result<(), SimError> {
        for &ci in &self.serial_updates {
            let c = &model.connections[ci];
            let cs = &mut self.conns[ci];
            compute_value(
                model,
                ci,
                |e| &self.ens[e],
                &self.node_out,
                &self.conn_dec[ci],
                cs,
            )
            .map_err(|p| at.bad(&c.name, p))?;
            filter_update(
                model.precision,
                &c.filter,
                &self.filt[ci],
                &cs.value,
                &mut self.filt_next[ci],
            )
            .map_err(|p| at.bad(&c.name, p))?;
        }
        Ok(())
    }

    /// Step 4: probes record (a filtered probe records its filter's output as of the last step,
    /// before its own update, like Nengo).
    fn record_probes(&mut self, model: &Model, at: StepAt) {
        let (step, t) = (at.step, at.time_s);
        for (pi, p) in model.probes.iter().enumerate() {
            let ps = &mut self.probes[pi];
            match &p.source {
                ProbeSource::Decoded { ens, .. } => {
                    let dv = &self.ens[*ens].dec_val;
                    for (v, &(col, a)) in ps.value.iter_mut().zip(&ps.dec) {
                        *v = a * dv[col];
                    }
                    if model.precision == Precision::F32 {
                        round_all(&mut ps.value);
                    }
                }
                ProbeSource::Signal(s) => {
                    read_signal(
                        model,
                        s,
                        p.slice.clone(),
                        |e| &self.ens[e],
                        &self.node_out,
                        &mut ps.scratch,
                    );
                    ps.value.copy_from_slice(&ps.scratch);
                }
                ProbeSource::EnsembleInput(e) => {
                    ps.value
                        .copy_from_slice(&self.ens[*e].input[p.slice.clone()]);
                    // F32: the input as the ensemble uses it (`input32`)
                    if model.precision == Precision::F32 {
                        round_all(&mut ps.value);
                    }
                }
                ProbeSource::Voltage(e) => {
                    let es = &self.ens[*e];
                    for (x, i) in ps.value.iter_mut().zip(p.slice.clone()) {
                        *x = match model.precision {
                            Precision::F64 => es.state.voltage_at(i),
                            Precision::F32 => es.state32.voltage_at(i) as f64,
                        };
                    }
                }
                ProbeSource::Current(e) => match model.precision {
                    Precision::F64 => ps
                        .value
                        .copy_from_slice(&self.ens[*e].current[p.slice.clone()]),
                    Precision::F32 => {
                        let c = &self.ens[*e].current32[p.slice.clone()];
                        for (x, &j) in ps.value.iter_mut().zip(c) {
                            *x = j as f64;
                        }
                    }
                },
            }
            let record = (step as f64) % p.period_steps < 1.0;
            if record && !p.keep_history {
                ps.data.data.clear();
                ps.data.times.clear();
            }
            match &p.filter {
                Filter::None => {
                    if record {
                        ps.data.data.extend_from_slice(&ps.value);
                        ps.data.times.push(t);
                    }
                }
                Filter::Lowpass { a } => {
                    if record {
                        ps.data.data.extend_from_slice(&ps.filt);
                        ps.data.times.push(t);
                    }
                    match model.precision {
                        Precision::F64 => {
                            let b = 1.0 - a;
                            for (x, u) in ps.filt.iter_mut().zip(&ps.value) {
                                *x = a * *x + b * u;
                            }
                        }
                        Precision::F32 => {
                            let (a, b) = lowpass32(*a);
                            for (x, &u) in ps.filt.iter_mut().zip(&ps.value) {
                                *x = (a * *x as f32 + b * u as f32) as f64;
                            }
                        }
                    }
                }
                f => {
                    let w = ps.value.len();
                    if record {
                        ps.data.data.extend_from_slice(&ps.filt[..w]);
                        ps.data.times.push(t);
                    }
                    let value = &ps.value;
                    f.step(w, &ps.filt, &mut ps.filt_next, |i| value[i]);
                    if model.precision == Precision::F32 {
                        round_all(&mut ps.filt_next);
                    }
                    std::mem::swap(&mut ps.filt, &mut ps.filt_next);
                }
            }
        }
    }

    /// The work counters of this step.
    fn count_work(&mut self, model: &Model) {
        self.counters.steps += 1;
        for (i, (e, st)) in model.ensembles.iter().zip(&self.ens).enumerate() {
            self.counters.neuron_updates += e.n_neurons as u64;
            let s = (st.out.spiked.len() + st.out.spiked_negative.len()) as u64;
            self.counters.spikes += s;
            self.counters.synaptic_events += s * self.fanout[i];
        }
    }
}

/// `ens(e)` is ensemble e's state (a function, so an item of a parallel loop can reach the
/// ensembles it reads without borrowing the others).
pub(crate) fn read_signal<'a>(
    model: &Model,
    s: &Signal,
    slice: std::ops::Range<usize>,
    ens: impl Fn(usize) -> &'a EnsState,
    node_out: &[Vec<f64>],
    dst: &mut Vec<f64>,
) {
    match s {
        Signal::NodeOut(n) => {
            dst.clear();
            dst.extend_from_slice(&node_out[*n][slice]);
        }
        Signal::DirectEns(e) => {
            dst.clear();
            dst.extend_from_slice(&ens(*e).input[slice]);
        }
        Signal::Neurons(e) => {
            let h = model.ensembles[*e]
                .neuron
                .as_ref()
                .map_or(0.0, |t| t.amplitude())
                / model.dt;
            neuron_vector(&ens(*e).out, h, slice, dst);
        }
    }
}

pub(crate) fn compute_value<'a>(
    model: &Model,
    ci: usize,
    ens: impl Fn(usize) -> &'a EnsState,
    node_out: &[Vec<f64>],
    dec: &[(usize, f64)],
    cs: &mut ConnState,
) -> Result<(), String> {
    let c = &model.connections[ci];
    match &c.source {
        Source::Decoded { ens: e, .. } => {
            let dv = &ens(*e).dec_val;
            for (v, &(col, a)) in cs.value.iter_mut().zip(dec) {
                *v = a * dv[col];
            }
        }
        Source::Value {
            signal,
            slice,
            function,
            transform,
        } => {
            read_signal(model, signal, slice.clone(), ens, node_out, &mut cs.scratch);
            match function {
                Some((fsize, f)) => {
                    let y = f(&cs.scratch);
                    check_output_in(&y, *fsize, model.precision)
                        .map_err(|p| format!("function {p} for input {:?}", cs.scratch))?;
                    apply_transform(transform, &y, &mut cs.value);
                }
                None => apply_transform(transform, &cs.scratch, &mut cs.value),
            }
        }
    }
    Ok(())
}

pub(crate) fn add_to_sink(
    model: &Model,
    sink: &Sink,
    value: &[f64],
    ens: &mut [EnsState],
    node_in: &mut [Vec<f64>],
) {
    match sink {
        Sink::NodeIn(n, r) => {
            for (x, v) in node_in[*n][r.clone()].iter_mut().zip(value) {
                *x += v;
            }
        }
        Sink::EnsembleIn(e, _) | Sink::Currents(e) | Sink::NeuronsIn(e, _) => {
            add_into_ensemble(model, sink, value, &mut ens[*e]);
        }
    }
}

/// [`add_to_sink`] for a sink in ensemble `st` (a node sink is ignored).
pub(crate) fn add_into_ensemble(model: &Model, sink: &Sink, value: &[f64], st: &mut EnsState) {
    match sink {
        Sink::EnsembleIn(_, r) => {
            for (x, v) in st.input[r.clone()].iter_mut().zip(value) {
                *x += v;
            }
        }
        Sink::Currents(_) => {
            for (x, v) in st.neuron_in.iter_mut().zip(value) {
                *x += v;
            }
        }
        Sink::NeuronsIn(e, r) => {
            let gain = &model.ensembles[*e].gain[r.clone()];
            for ((x, v), g) in st.neuron_in[r.clone()].iter_mut().zip(value).zip(gain) {
                *x += g * v;
            }
        }
        Sink::NodeIn(..) => {}
    }
}

/// ZOH Lowpass step `X_next = a·X + (1 − a)·u`.
#[inline]
pub(crate) fn lowpass_update(a: f64, x: &[f64], u: &[f64], next: &mut [f64]) {
    let b = 1.0 - a;
    for ((n, x), u) in next.iter_mut().zip(x).zip(u) {
        *n = a * *x + b * u;
    }
}

/// [`Precision::F32`]'s Lowpass coefficients: `a` and `1 − a` (formed in f64), each rounded
/// once to f32.
#[inline(always)]
pub(crate) fn lowpass32(a: f64) -> (f32, f32) {
    (a as f32, (1.0 - a) as f32)
}

/// Rounds every value of a filter state to f32 ([`Precision::F32`]'s state after a step of a
/// filter other than Lowpass, which steps in f64).
#[inline]
pub(crate) fn round_all(x: &mut [f64]) {
    for v in x.iter_mut() {
        *v = round32(*v);
    }
}

/// One step of a connection's filter from this step's value `u`: Lowpass by
/// [`lowpass_update`] (in [`Precision::F32`]: `a·X + (1 − a)·u` in f32, Nengo's `OneX`
/// operations), the others by [`Filter::step`] (the state buffers `[y | X]`; in F32 their
/// result rounded to f32 once). In F32 a value `u` or a new state beyond the f32 range (±inf
/// once rounded) is an error (the problem, for the caller to name the connection).
#[inline]
pub(crate) fn filter_update(
    precision: Precision,
    f: &Filter,
    x: &[f64],
    u: &[f64],
    next: &mut [f64],
) -> Result<(), String> {
    match (precision, f) {
        (Precision::F64, Filter::Lowpass { a }) => lowpass_update(*a, x, u, next),
        (Precision::F32, Filter::Lowpass { a }) => {
            let (a, b) = lowpass32(*a);
            for ((n, &x), &u) in next.iter_mut().zip(x).zip(u) {
                *n = (a * x as f32 + b * u as f32) as f64;
            }
            check_f32_range("filter input", u.iter().map(|&u| u as f32))?;
        }
        (Precision::F64, f) => f.step(u.len(), x, next, |i| u[i]),
        (Precision::F32, f) => {
            f.step(u.len(), x, next, |i| u[i]);
            round_all(next);
            check_f32_range("filter state", next.iter().map(|&v| v as f32))?;
        }
    }
    Ok(())
}

/// [`Precision::F32`]: the values `v` (already rounded to f32) are all finite; otherwise the
/// problem (`what`, the index and the value), for the caller to name the object and step.
#[inline]
pub(crate) fn check_f32_range(what: &str, v: impl Iterator<Item = f32>) -> Result<(), String> {
    for (k, x) in v.enumerate() {
        if !x.is_finite() {
            return Err(format!(
                "{what} {x} at index {k}: beyond the f32 range (|x| <= {:e}) of precision 32",
                f32::MAX
            ));
        }
    }
    Ok(())
}

/// What the task of one neural ensemble reads and writes (see the module docs).
pub(crate) struct EnsembleTask<'a> {
    model: &'a Model,
    own_inputs: &'a [bool],
    incoming: &'a [Vec<usize>],
    outgoing: &'a [Vec<usize>],
    filt: &'a [Vec<f64>],
    filt_next: super::team::SharedMut<Vec<f64>>,
    /// `Simulator::hot`.
    hot: &'a [f64],
    /// `Simulator::hot32`.
    hot32: &'a [f32],
    /// `Simulator::conn_dec`.
    dec: &'a [Vec<(usize, f64)>],
}

impl EnsembleTask<'_> {
    /// Ensemble `i`'s part of a step: its inputs (if `own_inputs`), encode + neuron step,
    /// decode, and the filter updates of its outgoing decoded connections.
    ///
    /// # Safety
    /// `st` is ensemble `i`'s state, and no other thread touches the `filt_next` entries of
    /// `outgoing[i]` meanwhile (each connection has one pre).
    ///
    /// In [`Precision::F32`] a value beyond the f32 range is an error: the object (ensemble or
    /// connection) and the problem (F64 never fails).
    unsafe fn step_ensemble(&self, i: usize, st: &mut EnsState) -> Result<(), (String, String)> {
        let model = self.model;
        let dt = model.dt;
        let e = &model.ensembles[i];
        if self.own_inputs[i] {
            st.input.fill(0.0);
            st.neuron_in.fill(0.0);
            for &ci in &self.incoming[i] {
                let c = &model.connections[ci];
                add_into_ensemble(model, &c.sink, &self.filt[ci][..c.size_out], st);
            }
        }
        let Some(t) = &e.neuron else { return Ok(()) };
        if model.precision == Precision::F32 {
            // SAFETY: the caller's guarantee, passed on
            return unsafe { self.step_ensemble_f32(i, st, t.as_ref()) };
        }
        let extra = if e.has_neuron_input {
            Some(st.neuron_in.as_slice())
        } else {
            None
        };
        let (bias, enc_t) = (&self.hot[st.bias.clone()], &self.hot[st.enc_t.clone()]);
        if st.record_current {
            crate::neurons::encode(bias, enc_t, &st.input, extra, &mut st.current);
            t.step(dt, &st.current, &mut st.state, &mut st.out);
        } else {
            t.step_encoded(
                self.model.cpu,
                dt,
                bias,
                enc_t,
                &st.input,
                extra,
                &mut st.current,
                &mut st.state,
                &mut st.out,
            );
        }
        if st.dec_width > 0 {
            let h = t.amplitude() / dt;
            decode(
                &self.hot[st.dec_w.clone()],
                st.dec_width,
                &st.out,
                h,
                &mut st.dec_val,
            );
        }
        for &ci in &self.outgoing[i] {
            // SAFETY: the caller's guarantee: this task alone writes this entry
            let next = unsafe { &mut *self.filt_next.at(ci) };
            let dec = &self.dec[ci];
            // the value f·dec_val goes straight into the filter (`lowpass_update`'s operations)
            match &model.connections[ci].filter {
                Filter::Lowpass { a } => {
                    let (a, b) = (*a, 1.0 - a);
                    for ((n, x), &(col, f)) in next.iter_mut().zip(&self.filt[ci]).zip(dec) {
                        *n = a * *x + b * (f * st.dec_val[col]);
                    }
                }
                filter => filter.step(dec.len(), &self.filt[ci], next, |k| {
                    let (col, f) = dec[k];
                    f * st.dec_val[col]
                }),
            }
        }
        Ok(())
    }

    /// [`EnsembleTask::step_ensemble`] after the inputs, in [`Precision::F32`]: the input and
    /// neuron input rounded to f32, encode + step + decode in f32 on `hot32` and `state32`, the
    /// decoded values widened (exactly) into `dec_val`, the outgoing Lowpass filters in f32.
    ///
    /// # Safety
    /// As [`EnsembleTask::step_ensemble`].
    unsafe fn step_ensemble_f32(
        &self,
        i: usize,
        st: &mut EnsState,
        t: &dyn crate::neurons::NeuronType,
    ) -> Result<(), (String, String)> {
        let model = self.model;
        let dt = model.dt;
        let e = &model.ensembles[i];
        st.input32.clear();
        st.input32.extend(st.input.iter().map(|&x| x as f32));
        // a sum of connections or a transform can leave the f32 range (±inf: infinite
        // currents, NaN neuron state): `dimensions` values checked, not the neurons
        check_f32_range("input", st.input32.iter().copied()).map_err(|p| (e.name.clone(), p))?;
        let extra = if e.has_neuron_input {
            st.neuron_in32.clear();
            st.neuron_in32
                .extend(st.neuron_in.iter().map(|&x| x as f32));
            check_f32_range("neuron input", st.neuron_in32.iter().copied())
                .map_err(|p| (e.name.clone(), p))?;
            Some(st.neuron_in32.as_slice())
        } else {
            None
        };
        // in-range inputs can still make a current beyond the f32 range: checked against the
        // bound b + e·max|x| + max|neuron input| (a little slack for the f32 roundings), so
        // nothing per neuron in the kernel
        let (b, enc) = st.current_bound;
        let x_max = st
            .input32
            .iter()
            .fold(0.0f64, |m, &x| m.max((x as f64).abs()));
        let n_max = extra.map_or(0.0, |v| {
            v.iter().fold(0.0f64, |m, &x| m.max((x as f64).abs()))
        });
        let bound = (b + enc * x_max + n_max) * (1.0 + 1e-5);
        if bound > f32::MAX as f64 {
            return Err((
                e.name.clone(),
                format!(
                    "input (max |x| {x_max:e}) can make a neuron current beyond the f32 range \
                     (|J| <= {:e}) of precision 32 (bound {bound:e})",
                    f32::MAX
                ),
            ));
        }
        let (bias, enc_t) = (&self.hot32[st.bias.clone()], &self.hot32[st.enc_t.clone()]);
        if st.record_current {
            crate::neurons::encode(bias, enc_t, &st.input32, extra, &mut st.current32);
            t.step_f32(dt, &st.current32, &mut st.state32, &mut st.out);
        } else {
            t.step_encoded_f32(
                model.cpu,
                dt,
                bias,
                enc_t,
                &st.input32,
                extra,
                &mut st.current32,
                &mut st.state32,
                &mut st.out,
            );
        }
        if st.dec_width > 0 {
            let h = t.amplitude() / dt;
            decode(
                &self.hot32[st.dec_w.clone()],
                st.dec_width,
                &st.out,
                h,
                &mut st.dec_val32,
            );
            for (v, &x) in st.dec_val.iter_mut().zip(&st.dec_val32) {
                *v = x as f64;
            }
        }
        for &ci in &self.outgoing[i] {
            // SAFETY: the caller's guarantee: this task alone writes this entry
            let next = unsafe { &mut *self.filt_next.at(ci) };
            let dec = &self.dec[ci];
            let c = &model.connections[ci];
            match &c.filter {
                Filter::Lowpass { a } => {
                    let (a, b) = lowpass32(*a);
                    for ((n, &x), &(col, f)) in next.iter_mut().zip(&self.filt[ci]).zip(dec) {
                        *n = (a * x as f32 + b * (f * st.dec_val[col]) as f32) as f64;
                    }
                    check_f32_range(
                        "filter input",
                        dec.iter().map(|&(col, f)| (f * st.dec_val[col]) as f32),
                    )
                    .map_err(|p| (c.name.clone(), p))?;
                }
                filter => {
                    filter.step(dec.len(), &self.filt[ci], next, |k| {
                        let (col, f) = dec[k];
                        f * st.dec_val[col]
                    });
                    round_all(next);
                    check_f32_range("filter state", next.iter().map(|&v| v as f32))
                        .map_err(|p| (c.name.clone(), p))?;
                }
            }
        }
        Ok(())
    }
}
