//! The integer emulator of a built [`LoihiModel`] (nengo-loihi's `EmulatorInterface.step`,
//! `docs/semantics.md` §8–§9): host on/off input neurons, event-driven spike delivery into the
//! synaptic accumulators q, and one pass of the integer compartment update per block.

use super::discretize::{decay_int, overflow_signed, Q_BITS, U_BITS};
use super::model::{LoihiModel, Readout};
use crate::counters::RunCounters;
use crate::host::HostPart;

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

/// The chip state and the emulator's working arrays.
pub(super) struct Emulator {
    /// Compartment state.
    pub(super) state: ChipState,
    /// Spikes arriving this step per (synapse, axon); zero outside [`Emulator::deliver`].
    axon_counts: Vec<Vec<u32>>,
    /// The (synapse, axon) pairs with a count this step.
    touched: Vec<(u32, u32)>,
    /// Voltages of the host input neurons, per input group (2·d each).
    input_v: Vec<Vec<f64>>,
    /// Input-neuron spikes delivered this chip step, per input group.
    pending: Vec<Vec<u32>>,
    /// Input-neuron spikes of this host step, delivered next chip step.
    next_pending: Vec<Vec<u32>>,
}

impl Emulator {
    /// The initial state of `chip` (all zero, nothing pending).
    pub(super) fn new(chip: &LoihiModel) -> Self {
        let n = chip.n_compartments;
        Emulator {
            state: ChipState {
                q: vec![0; n],
                u: vec![0; n],
                v: vec![0; n],
                ref_count: vec![0; n],
                spiked: vec![Vec::new(); chip.blocks.len()],
            },
            axon_counts: chip.synapses.iter().map(|s| vec![0; s.n_axons]).collect(),
            touched: vec![],
            input_v: chip.inputs.iter().map(|i| vec![0.0; 2 * i.dims]).collect(),
            pending: vec![Vec::new(); chip.inputs.len()],
            next_pending: vec![],
        }
    }

    /// The host's on/off input neurons (nengo `SpikingRectifiedLinear`, gain = bias = 500,
    /// binary sends) encode this host step's send values; their spikes reach the chip next
    /// step.
    pub(super) fn encode_inputs(
        &mut self,
        chip: &LoihiModel,
        host: &HostPart,
        dt: f64,
        counters: &mut RunCounters,
    ) {
        let mut new_pending: Vec<Vec<u32>> = Vec::with_capacity(chip.inputs.len());
        for (k, inp) in chip.inputs.iter().enumerate() {
            let x = host.sim.node_output(host.sends[inp.send].node);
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
            counters.host_to_chip_spikes += sp.len() as u64;
            new_pending.push(sp);
        }
        self.next_pending = new_pending;
    }

    /// One chip step: clear q, deliver the host spikes and block spikes of the previous step,
    /// update every compartment.
    pub(super) fn step(&mut self, chip: &LoihiModel, counters: &mut RunCounters) {
        self.state.q.fill(0);
        let syn_events = self.deliver(chip);
        self.pending = std::mem::take(&mut self.next_pending);
        let (spikes, overflows) = update_compartments(chip, &mut self.state);
        counters.compartment_updates += chip.n_compartments as u64;
        counters.synaptic_events += syn_events;
        counters.spikes += spikes;
        counters.overflows += overflows;
    }

    /// Event-driven delivery: count the spikes arriving on each (synapse, axon) this step,
    /// then add each touched weight row once, times its count. Integer addition wraps like
    /// the int32 arrays of nengo-loihi's emulator, so the sum is the same bits as adding the
    /// row once per spike; the returned synaptic-event count still counts every spike × row.
    fn deliver(&mut self, chip: &LoihiModel) -> u64 {
        let st = &mut self.state;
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
        let mut syn_events = 0u64;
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
        syn_events
    }

    /// A chip value read from a non-spiking block: `(v_on − v_off)·radius/v_scale`.
    pub(super) fn readout(&self, chip: &LoihiModel, r: &Readout, out: &mut [f64]) {
        let blk = &chip.blocks[r.block];
        let d = blk.n / 2;
        let v = &self.state.v[blk.offset..blk.offset + blk.n];
        let k = r.radius / blk.disc.v_scale;
        for j in 0..d {
            out[j] = (v[j] as f64 - v[d + j] as f64) * k;
        }
    }
}

/// The integer compartment update of every block (decays, bias, voltage limits, refractory
/// period, threshold); returns (spikes, fixed-point overflows).
fn update_compartments(chip: &LoihiModel, st: &mut ChipState) -> (u64, u64) {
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
    (spikes, overflows)
}
