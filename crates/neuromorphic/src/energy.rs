//! Energy estimates: event counts of a run × published per-event energies — a *model*, not a
//! measurement (nengo-loihi 1.1 has no energy probes, `docs/semantics.md` §11) — and the CPU's
//! package energy from RAPL (`/sys/class/powercap`) when the machine exposes it, otherwise reported
//! as unavailable.

use crate::counters::RunCounters;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Loihi: energy of one synaptic spike operation, J. Davies et al. 2018, "Loihi: A Neuromorphic
/// Manycore Processor with On-Chip Learning", IEEE Micro 38(1), Table 1: 23.6 pJ.
pub const LOIHI_SYNAPTIC_OP_J: f64 = 23.6e-12;
/// Loihi: energy of one active compartment (neuron) update, J. Davies et al. 2018, Table 1:
/// 81 pJ (active), 52 pJ (inactive).
pub const LOIHI_NEURON_UPDATE_ACTIVE_J: f64 = 81e-12;
/// Loihi: energy of one inactive compartment update, J (Davies et al. 2018, Table 1: 52 pJ).
pub const LOIHI_NEURON_UPDATE_INACTIVE_J: f64 = 52e-12;
/// Loihi: energy of one spike sent within a tile, J (Davies et al. 2018, Table 1: 1.7 pJ).
pub const LOIHI_SPIKE_J: f64 = 1.7e-12;
/// Loihi: time of one synaptic spike operation, s (Davies et al. 2018, Table 1: 3.5 ns).
pub const LOIHI_SYNAPTIC_OP_S: f64 = 3.5e-9;
/// Loihi: time of one active compartment update, s (Davies et al. 2018, Table 1: 8.4 ns).
pub const LOIHI_NEURON_UPDATE_S: f64 = 8.4e-9;
/// SpiNNaker: energy of one synaptic event, J. Stromatias et al. 2013, "Power analysis of
/// large-scale, real-time neural networks on SpiNNaker", IJCNN: 8 nJ (the value the paper
/// quotes in its §4).
pub const SPINNAKER_SYNAPTIC_EVENT_J: f64 = 8e-9;
/// SpiNNaker: energy of one neuron update, J (Stromatias et al. 2013: 11 nJ per neuron per
/// 1 ms step).
pub const SPINNAKER_NEURON_UPDATE_J: f64 = 11e-9;

/// An energy estimate of a run on a chip model, J.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EnergyEstimate {
    /// Backend (`loihi` or `spinnaker`).
    pub backend: String,
    /// Always `"model"`: event counts × published per-event energies.
    pub kind: String,
    /// Energy of neuron/compartment updates, J.
    pub neuron_j: f64,
    /// Energy of synaptic events, J.
    pub synaptic_j: f64,
    /// Energy of spikes / packets, J.
    pub spike_j: f64,
    /// Total dynamic energy, J (static/idle power not included).
    pub total_j: f64,
    /// The event counts used.
    pub counters: RunCounters,
    /// Where the per-event energies come from.
    pub source: String,
}

impl EnergyEstimate {
    /// A modelled estimate of `backend` from counts `c`: [neuron, synaptic, spike] energies
    /// (J) and where the per-event energies come from.
    fn model(
        backend: &str,
        c: &RunCounters,
        [neuron_j, synaptic_j, spike_j]: [f64; 3],
        source: &str,
    ) -> Self {
        EnergyEstimate {
            backend: backend.into(),
            kind: "model".into(),
            neuron_j,
            synaptic_j,
            spike_j,
            total_j: neuron_j + synaptic_j + spike_j,
            counters: c.clone(),
            source: source.into(),
        }
    }
}

/// Loihi energy from event counts (Davies et al. 2018, Table 1). Compartments that spiked in a
/// step count as active updates, the others as inactive.
pub fn loihi_energy(c: &RunCounters) -> EnergyEstimate {
    let active = c.spikes.min(c.compartment_updates);
    let neuron_j = active as f64 * LOIHI_NEURON_UPDATE_ACTIVE_J
        + (c.compartment_updates - active) as f64 * LOIHI_NEURON_UPDATE_INACTIVE_J;
    let synaptic_j = c.synaptic_events as f64 * LOIHI_SYNAPTIC_OP_J;
    let spike_j = (c.spikes + c.host_to_chip_spikes) as f64 * LOIHI_SPIKE_J;
    let source = "Davies et al. 2018 (IEEE Micro 38(1)) Table 1: 23.6 pJ/synaptic op, 81/52 pJ \
                  per active/inactive neuron update, 1.7 pJ/spike";
    EnergyEstimate::model("loihi", c, [neuron_j, synaptic_j, spike_j], source)
}

/// Modelled on-chip Loihi execution time, s: per step the slowest core's compartment updates
/// and synaptic ops (Davies et al. 2018 Table 1 times), summed over steps; cores run in
/// parallel. `per_core_comp` is the largest compartments per core.
pub fn loihi_chip_time_s(c: &RunCounters, cores: usize, per_core_comp: usize) -> f64 {
    if c.steps == 0 || cores == 0 {
        return 0.0;
    }
    let syn_per_core_step = c.synaptic_events as f64 / c.steps as f64 / cores as f64;
    c.steps as f64
        * (per_core_comp as f64 * LOIHI_NEURON_UPDATE_S + syn_per_core_step * LOIHI_SYNAPTIC_OP_S)
}

/// SpiNNaker energy from event counts (Stromatias et al. 2013): neuron updates and synaptic
/// events (decoder-row additions plus received value packets).
pub fn spinnaker_energy(c: &RunCounters) -> EnergyEstimate {
    let neuron_j = c.compartment_updates as f64 * SPINNAKER_NEURON_UPDATE_J;
    let synaptic_j = c.synaptic_events as f64 * SPINNAKER_SYNAPTIC_EVENT_J;
    let spike_j = c.packets as f64 * SPINNAKER_SYNAPTIC_EVENT_J;
    let source = "Stromatias et al. 2013 (IJCNN): 11 nJ/neuron update, 8 nJ/synaptic event \
                  (packets counted as synaptic events)";
    EnergyEstimate::model("spinnaker", c, [neuron_j, synaptic_j, spike_j], source)
}

/// One RAPL energy counter (`energy_uj`) read, µJ.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RaplReading {
    /// The powercap zone directory.
    pub zone: PathBuf,
    /// Counter value, µJ.
    pub energy_uj: u64,
    /// Counter wrap-around range, µJ.
    pub max_range_uj: u64,
}

/// Reads the package-0 RAPL counter, or `None` when `/sys/class/powercap` is absent or not
/// readable (the usual case in containers and VMs): then the CPU energy is unavailable.
pub fn read_rapl() -> Option<RaplReading> {
    read_rapl_at(Path::new("/sys/class/powercap/intel-rapl:0"))
}

/// Reads a RAPL zone at `zone`.
pub fn read_rapl_at(zone: &Path) -> Option<RaplReading> {
    let rd = |f: &str| -> Option<u64> {
        std::fs::read_to_string(zone.join(f))
            .ok()?
            .trim()
            .parse()
            .ok()
    };
    Some(RaplReading {
        zone: zone.to_path_buf(),
        energy_uj: rd("energy_uj")?,
        max_range_uj: rd("max_energy_range_uj").unwrap_or(u64::MAX),
    })
}

/// CPU package energy between two readings, J (handles one counter wrap).
pub fn cpu_energy_rapl(before: &RaplReading, after: &RaplReading) -> f64 {
    let d = if after.energy_uj >= before.energy_uj {
        after.energy_uj - before.energy_uj
    } else {
        after.max_range_uj - before.energy_uj + after.energy_uj
    };
    d as f64 * 1e-6
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn energies_are_counts_times_published_values() {
        let c = RunCounters {
            steps: 10,
            compartment_updates: 1000,
            synaptic_events: 5000,
            spikes: 100,
            ..Default::default()
        };
        let e = loihi_energy(&c);
        let want = 100.0 * 81e-12 + 900.0 * 52e-12 + 5000.0 * 23.6e-12 + 100.0 * 1.7e-12;
        assert!((e.total_j - want).abs() < 1e-18);
        let s = spinnaker_energy(&c);
        assert!((s.total_j - (1000.0 * 11e-9 + 5000.0 * 8e-9)).abs() < 1e-15);
    }

    #[test]
    fn rapl_missing_zone_is_unavailable_and_wrap_is_handled() {
        assert!(read_rapl_at(Path::new("/nonexistent/powercap/zone")).is_none());
        let a = RaplReading {
            zone: PathBuf::new(),
            energy_uj: 900,
            max_range_uj: 1000,
        };
        let b = RaplReading {
            energy_uj: 100,
            ..a.clone()
        };
        assert!((cpu_energy_rapl(&a, &b) - 200e-6).abs() < 1e-12);
    }
}
