//! [`LoihiSim`]: the Loihi backend (host part + integer chip emulator) behind `nef::Backend`.

use super::adapt::adapt_network;
use super::build_chip::build_chip;
use super::discretize::*;
use super::model::{ChipProbe, LoihiModel, LoihiOptions, Readout};
use crate::counters::RunCounters;
use crate::error::NeuroError;
use crate::host::{self, HostPart, SendStyle};
use nef::{EnsembleId, Model, Network, NodeId, ProbeData, ProbeId, SimCounters, SimError};
use std::sync::Arc;
use std::time::Instant;

/// Integer compartment state of the whole chip, struct-of-arrays.
#[derive(Debug, Clone, Default)]
pub struct ChipState {
    /// Synaptic input accumulator q of this step.
    pub q: Vec<i32>,
    /// Compartment current u.
    pub u: Vec<i32>,
    /// Membrane voltage v.
    pub v: Vec<i32>,
    /// Refractory counters.
    pub ref_count: Vec<i32>,
    /// Spiked compartments of the last step, per block (indices within the block).
    pub spiked: Vec<Vec<u32>>,
}

/// The Loihi backend: host part + integer chip emulator.
pub struct LoihiSim {
    mapping: crate::mapping::MappingReport,
    model: Arc<Model>,
    chip: LoihiModel,
    host: HostPart,
    probes: Vec<Option<ChipProbe>>,
    probe_filter: Vec<Option<f64>>,
    probe_state: Vec<Vec<f64>>,
    probe_period: Vec<f64>,
    probe_keep: Vec<bool>,
    data: Vec<ProbeData>,
    state: ChipState,
    axon_counts: Vec<Vec<u32>>,
    touched: Vec<(u32, u32)>,
    input_v: Vec<Vec<f64>>,
    pending: Vec<Vec<u32>>,
    out_values: Vec<Vec<f64>>,
    ens_spiked: Vec<Vec<u32>>,
    n_steps: u64,
    counters: RunCounters,
    /// Wall-clock seconds of the build (nef build + chip build + discretisation).
    pub build_s: f64,
    /// Wall-clock seconds spent in the chip emulator.
    pub chip_s: f64,
    /// Wall-clock seconds spent on the host side (nodes, input neurons, transfers).
    pub host_s: f64,
}

impl LoihiSim {
    /// Builds `net` with time step `dt` (s) and `seed` as nengo-loihi would.
    pub fn new(net: &Network, dt: f64, seed: u64, opts: &LoihiOptions) -> Result<Self, NeuroError> {
        let t0 = Instant::now();
        let (adapted, params) = adapt_network(net, dt, opts)?;
        // nengo-loihi validates every (split) block before running, also in the emulator
        // (chip counts are only checked on hardware)
        let mapping = crate::mapping::map(
            &adapted,
            crate::mapping::Target::Loihi,
            &crate::mapping::MapOptions {
                dt,
                block_shape: opts.block_shape,
                boards_available: usize::MAX,
                ..Default::default()
            },
        )?;
        mapping.check()?;
        let model = nef::build(&adapted, dt, seed, &opts.build)?;
        let host = host::split(&adapted, dt, seed, SendStyle::FilteredOverRadius, "loihi")?;
        let (chip, probes) = build_chip(&adapted, &model, &host, &params, opts)?;
        let probe_filter = net
            .probes
            .iter()
            .map(|p| host::probe_filter_coef(p.synapse, dt))
            .collect();
        let probe_period = model.probes.iter().map(|p| p.period_steps).collect();
        let probe_keep = net.probes.iter().map(|p| p.keep_history).collect();
        let mut s = LoihiSim {
            mapping,
            model: Arc::new(model),
            chip,
            host,
            probes,
            probe_filter,
            probe_state: vec![],
            probe_period,
            probe_keep,
            data: vec![],
            state: ChipState::default(),
            axon_counts: vec![],
            touched: vec![],
            input_v: vec![],
            pending: vec![],
            out_values: vec![],
            ens_spiked: vec![Vec::new(); net.ensembles.len()],
            n_steps: 0,
            counters: RunCounters::default(),
            build_s: 0.0,
            chip_s: 0.0,
            host_s: 0.0,
        };
        s.reset_state();
        s.build_s = t0.elapsed().as_secs_f64();
        Ok(s)
    }

    /// How the network maps onto Loihi cores (validated at build).
    pub fn mapping(&self) -> &crate::mapping::MappingReport {
        &self.mapping
    }

    /// Runtime breakdown so far: measured wall-clock build, emulator and host time on this
    /// machine, and the modelled on-chip time (Davies et al. 2018 per-operation times).
    pub fn runtime(&self) -> crate::counters::RuntimeBreakdown {
        let per_core = self
            .mapping
            .rows
            .iter()
            .map(|r| r.per_core)
            .max()
            .unwrap_or(0);
        crate::counters::RuntimeBreakdown {
            backend: "loihi".into(),
            simulated_s: self.n_steps as f64 * self.chip.dt,
            setup_s: self.build_s,
            execution_s: self.chip_s,
            host_io_s: self.host_s,
            modelled_chip_s: Some(crate::energy::loihi_chip_time_s(
                &self.counters,
                self.mapping.cores,
                per_core,
            )),
        }
    }

    /// Modelled energy of the run so far (event counts × Davies et al. 2018 energies).
    pub fn energy(&self) -> crate::energy::EnergyEstimate {
        crate::energy::loihi_energy(&self.counters)
    }

    /// The `nef` model the chip was built from (LoihiLIF decoders).
    pub fn model(&self) -> &Arc<Model> {
        &self.model
    }

    /// The chip model (blocks, synapses, discretised integers).
    pub fn chip(&self) -> &LoihiModel {
        &self.chip
    }

    /// Integer state of the chip.
    pub fn state(&self) -> &ChipState {
        &self.state
    }

    /// Event counters of the run (for the energy model).
    pub fn run_counters(&self) -> &RunCounters {
        &self.counters
    }

    fn reset_state(&mut self) {
        let n = self.chip.n_compartments;
        self.state = ChipState {
            q: vec![0; n],
            u: vec![0; n],
            v: vec![0; n],
            ref_count: vec![0; n],
            spiked: vec![Vec::new(); self.chip.blocks.len()],
        };
        self.axon_counts = self
            .chip
            .synapses
            .iter()
            .map(|s| vec![0; s.n_axons])
            .collect();
        self.input_v = self
            .chip
            .inputs
            .iter()
            .map(|i| vec![0.0; 2 * i.dims])
            .collect();
        self.pending = vec![Vec::new(); self.chip.inputs.len()];
        self.out_values = self.host.recvs.iter().map(|r| vec![0.0; r.size]).collect();
        self.probe_state = self
            .probes
            .iter()
            .map(|p| match p {
                Some(ChipProbe::Decoded(r)) => vec![0.0; self.chip.blocks[r.block].n / 2],
                Some(ChipProbe::Spikes { block, .. })
                | Some(ChipProbe::Voltage { block })
                | Some(ChipProbe::Current { block }) => vec![0.0; self.chip.blocks[*block].n],
                None => vec![],
            })
            .collect();
        self.data = self
            .probe_state
            .iter()
            .map(|s| ProbeData {
                width: s.len(),
                ..Default::default()
            })
            .collect();
        for s in &mut self.ens_spiked {
            s.clear();
        }
        self.n_steps = 0;
        self.counters = RunCounters::default();
    }

    fn readout_value(&self, r: &Readout, out: &mut [f64]) {
        let blk = &self.chip.blocks[r.block];
        let d = blk.n / 2;
        let v = &self.state.v[blk.offset..blk.offset + blk.n];
        let k = r.radius / blk.disc.v_scale;
        for j in 0..d {
            out[j] = (v[j] as f64 - v[d + j] as f64) * k;
        }
    }

    fn step(&mut self) -> Result<(), SimError> {
        self.n_steps += 1;
        let dt = self.chip.dt;
        let th = Instant::now();
        // --- host step: chip values of the previous step arrive, then nodes run
        for (r, v) in self.host.recvs.iter().zip(&self.out_values) {
            self.host.sim.set_input(r.node, v)?;
        }
        self.host.sim.step()?;
        // on/off input neurons (nengo SpikingRectifiedLinear, gain = bias = 500, binary sends);
        // their spikes reach the chip next step
        let mut new_pending: Vec<Vec<u32>> = Vec::with_capacity(self.chip.inputs.len());
        for (k, inp) in self.chip.inputs.iter().enumerate() {
            let x = self.host.sim.node_output(self.host.sends[inp.send].node);
            let d = inp.dims;
            let vs = &mut self.input_v[k];
            let mut sp = Vec::new();
            for m in 0..2 * d {
                let e = if m < d { x[m] } else { -x[m - d] };
                let j = 500.0 * e + 500.0;
                vs[m] += j.max(0.0) * dt;
                let ns = vs[m].floor();
                vs[m] -= ns;
                if ns > 0.0 {
                    sp.push(m as u32);
                }
            }
            self.counters.host_to_chip_spikes += sp.len() as u64;
            new_pending.push(sp);
        }
        self.host_s += th.elapsed().as_secs_f64();
        let tc = Instant::now();
        // --- chip step
        let st = &mut self.state;
        st.q.fill(0);
        let mut syn_events = 0u64;
        let chip = &self.chip;
        // Event-driven delivery: count the spikes arriving on each (synapse, axon) this step,
        // then add each touched weight row once, times its count. Integer addition wraps like
        // the int32 arrays of nengo-loihi's emulator, so the sum is the same bits as adding the
        // row once per spike; the synaptic-event counter still counts every spike × row.
        let counts = &mut self.axon_counts;
        let touched = &mut self.touched;
        touched.clear();
        let mut hit = |syn: usize, a: usize| {
            let c = &mut counts[syn][a];
            if *c == 0 {
                touched.push((syn as u32, a as u32));
            }
            *c += 1;
        };
        for (k, inp) in chip.inputs.iter().enumerate() {
            for &c in &self.pending[k] {
                for ax in &inp.axons {
                    let a = ax.map[c as usize];
                    if a >= 0 {
                        hit(ax.syn, a as usize);
                    }
                }
            }
        }
        for (bi, axons) in chip.block_axons.iter().enumerate() {
            for &c in &st.spiked[bi] {
                for ax in axons {
                    let a = ax.map[c as usize];
                    if a >= 0 {
                        hit(ax.syn, a as usize);
                    }
                }
            }
        }
        for &(syn, a) in touched.iter() {
            let sy = &chip.synapses[syn as usize];
            let blk = &chip.blocks[sy.block];
            let (a, n) = (a as usize, blk.n);
            let cnt = std::mem::take(&mut counts[syn as usize][a]);
            let row = &sy.mantissas[a * n..(a + 1) * n];
            let q = &mut st.q[blk.offset..blk.offset + n];
            let k = (cnt as i32).wrapping_shl(sy.shift);
            for (x, w) in q.iter_mut().zip(row) {
                *x = x.wrapping_add((*w as i32).wrapping_mul(k));
            }
            syn_events += cnt as u64 * n as u64;
        }
        self.pending = new_pending;
        let mut overflows = 0u64;
        let mut spikes = 0u64;
        for (bi, blk) in chip.blocks.iter().enumerate() {
            let r = blk.offset..blk.offset + blk.n;
            let dsc = &blk.disc;
            let sp = &mut st.spiked[bi];
            sp.clear();
            let (q, u, v, rc) = (
                &st.q[r.clone()],
                &mut st.u[r.clone()],
                &mut st.v[r.clone()],
                &mut st.ref_count[r.clone()],
            );
            for i in 0..blk.n {
                let (q0, o1) = overflow_signed(q[i], Q_BITS);
                let (ui, o2) =
                    overflow_signed(decay_int(u[i], dsc.decay_u, 1).wrapping_add(q0), U_BITS);
                u[i] = ui;
                let (u2, o3) = overflow_signed(ui.wrapping_add(dsc.bias[i]), U_BITS);
                overflows += (o1 as u64) + (o2 as u64) + (o3 as u64);
                let mut vi = decay_int(v[i], dsc.decay_v, 0).wrapping_add(u2);
                vi = vi.clamp(dsc.vmin, dsc.vmax);
                if rc[i] > 0 {
                    vi = 0;
                }
                if vi > dsc.vth {
                    vi = 0;
                    rc[i] = dsc.refract_delay;
                    sp.push(i as u32);
                }
                v[i] = vi;
                rc[i] = (rc[i] - 1).max(0);
            }
            spikes += sp.len() as u64;
        }
        self.counters.compartment_updates += chip.n_compartments as u64;
        self.counters.synaptic_events += syn_events;
        self.counters.spikes += spikes;
        self.counters.overflows += overflows;
        self.counters.steps += 1;
        for (e, b) in chip.ens_block.iter().enumerate() {
            if let Some(b) = b {
                self.ens_spiked[e].clone_from(&self.state.spiked[*b]);
            }
        }
        self.chip_s += tc.elapsed().as_secs_f64();
        // --- chip → host values (delivered next host step)
        let th = Instant::now();
        let mut vals = std::mem::take(&mut self.out_values);
        for (r, v) in self.chip.outputs.iter().zip(vals.iter_mut()) {
            self.readout_value(r, v);
            self.counters.chip_to_host_values += v.len() as u64;
        }
        self.out_values = vals;
        // --- probes
        let t = self.n_steps as f64 * dt;
        for pi in 0..self.probes.len() {
            let Some(p) = &self.probes[pi] else { continue };
            let mut x = std::mem::take(&mut self.probe_state[pi]);
            let raw: Vec<f64> = match p {
                ChipProbe::Decoded(r) => {
                    let mut o = vec![0.0; x.len()];
                    self.readout_value(r, &mut o);
                    o
                }
                ChipProbe::Spikes { block, height } => {
                    let mut o = vec![0.0; x.len()];
                    for &i in &self.state.spiked[*block] {
                        o[i as usize] = *height;
                    }
                    o
                }
                ChipProbe::Voltage { block } => {
                    let blk = &self.chip.blocks[*block];
                    self.state.v[blk.offset..blk.offset + blk.n]
                        .iter()
                        .map(|v| *v as f64 / blk.disc.v_scale)
                        .collect()
                }
                ChipProbe::Current { block } => {
                    let blk = &self.chip.blocks[*block];
                    self.state.u[blk.offset..blk.offset + blk.n]
                        .iter()
                        .map(|v| *v as f64)
                        .collect()
                }
            };
            match self.probe_filter[pi] {
                Some(a) => {
                    for (y, u) in x.iter_mut().zip(&raw) {
                        *y = a * *y + (1.0 - a) * u;
                    }
                }
                None => x.copy_from_slice(&raw),
            }
            let record = (self.n_steps as f64) % self.probe_period[pi] < 1.0;
            let d = &mut self.data[pi];
            if record {
                if !self.probe_keep[pi] {
                    d.data.clear();
                    d.times.clear();
                }
                d.data.extend_from_slice(&x);
                d.times.push(t);
            }
            self.probe_state[pi] = x;
        }
        self.host_s += th.elapsed().as_secs_f64();
        Ok(())
    }
}

impl nef::Backend for LoihiSim {
    fn report(&self) -> Option<nef::BackendReport> {
        Some(crate::backend_report(&self.runtime(), &self.energy()))
    }
    fn name(&self) -> &str {
        "loihi"
    }
    fn dt(&self) -> f64 {
        self.chip.dt
    }
    fn time(&self) -> f64 {
        self.n_steps as f64 * self.chip.dt
    }
    fn run_steps(&mut self, steps: u64) -> Result<(), SimError> {
        (0..steps).try_for_each(|_| self.step())
    }
    fn set_input(&mut self, node: NodeId, value: &[f64]) -> Result<(), SimError> {
        self.host.set_input(node, value)
    }
    fn data(&self, probe: ProbeId) -> &ProbeData {
        self.host.probe_data(&self.data, probe)
    }
    fn take_data(&mut self, probe: ProbeId) -> ProbeData {
        self.host.take_probe_data(&mut self.data, probe)
    }
    fn spiked(&self, ens: EnsembleId) -> &[u32] {
        &self.ens_spiked[ens.0]
    }
    fn counters(&self) -> SimCounters {
        self.counters.as_sim_counters()
    }
    fn n_neurons(&self) -> usize {
        self.chip.n_compartments
    }
    fn reset(&mut self) {
        self.host.sim.reset();
        self.reset_state();
    }
}

/// A `nef::BackendFactory` building [`LoihiSim`]s with these options.
pub fn loihi_backend(opts: LoihiOptions) -> nef::BackendFactory {
    Arc::new(move |net: &Network, dt: f64, seed: u64| {
        LoihiSim::new(net, dt, seed, &opts)
            .map(|s| Box::new(s) as Box<dyn nef::Backend>)
            .map_err(|e| e.into_build_error("loihi"))
    })
}
