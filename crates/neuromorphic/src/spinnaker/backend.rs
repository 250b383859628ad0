//! [`SpinnakerSim`]: the SpiNNaker backend, a [`ChipSim`] running [`SpinnakerBoard`] behind
//! `nef::Backend`.

use super::build::build_board;
use super::emulator::SpinnakerBoard;
use crate::chip::{backend_factory, chip_lif_params, ChipModel, ChipSim};
use crate::counters::RunCounters;
use crate::energy::{spinnaker_energy, EnergyEstimate};
use crate::error::NeuroError;
use crate::host::{self, HostPart, SendStyle};
use nef::{BuildOptions, EnsembleId, Model, Network};
use std::time::Instant;

/// Options of the SpiNNaker backend.
#[derive(Clone)]
pub struct SpinnakerOptions {
    /// Host ↔ board transmission period of host nodes, s (nengo_spinnaker: 0.01).
    pub io_period_s: f64,
    /// Build options of the decoder solve.
    pub build: BuildOptions,
}

impl Default for SpinnakerOptions {
    fn default() -> Self {
        SpinnakerOptions {
            io_period_s: 0.01,
            build: BuildOptions::default(),
        }
    }
}

/// The SpiNNaker backend: host part + S16.15 board model (nengo_spinnaker 0.4).
pub type SpinnakerSim = ChipSim<SpinnakerBoard>;

impl ChipSim<SpinnakerBoard> {
    /// Builds `net` with time step `dt` (s) and `seed` as nengo_spinnaker would.
    pub fn new(
        net: &Network,
        dt: f64,
        seed: u64,
        opts: &SpinnakerOptions,
    ) -> Result<Self, NeuroError> {
        let t0 = Instant::now();
        if !(opts.io_period_s.is_finite() && opts.io_period_s >= dt) {
            return Err(NeuroError::InvalidOption {
                field: "io_period_s",
                value: opts.io_period_s.to_string(),
                allowed: format!("finite, >= dt = {dt} s"),
            });
        }
        let params = chip_lif_params(net, "spinnaker", "LIF with min_voltage 0, or Direct (host)")?;
        let model = std::sync::Arc::new(nef::build(net, dt, seed, &opts.build)?);
        let host = host::split(net, dt, seed, SendStyle::Unfiltered, "spinnaker")?;
        let io_steps = (opts.io_period_s / dt).round().max(1.0) as u64;
        let board = build_board(net, &model, &host, &params, io_steps)?;
        Ok(ChipSim::assemble(board, host, net, &model, dt, t0))
    }

    /// The `nef` model the board was built from (its gains, biases, encoders and decoders).
    pub fn model(&self) -> &std::sync::Arc<Model> {
        &self.chip.model
    }

    /// Number of host ↔ board transmission periods in steps.
    pub fn io_period_steps(&self) -> u64 {
        self.chip.io_steps
    }
}

impl ChipModel for SpinnakerBoard {
    const NAME: &'static str = "spinnaker";

    /// Host values cross every `io_period_s`, starting with the first step.
    fn io_step(&self, n: u64) -> bool {
        // (`is_multiple_of` needs Rust 1.87; the workspace supports 1.85)
        #[allow(clippy::manual_is_multiple_of)]
        let io = (n - 1) % self.io_steps == 0;
        io
    }

    fn step_chip(&mut self, io: bool, host: &HostPart, out: &mut [Vec<f64>], c: &mut RunCounters) {
        self.step(io, host, out, c);
    }

    fn probe_width(&self, probe: usize) -> usize {
        SpinnakerBoard::probe_width(self, probe)
    }

    fn probe_value(&self, probe: usize, out: &mut [f64]) {
        SpinnakerBoard::probe_value(self, probe, out);
    }

    fn spiked(&self, ens: EnsembleId) -> &[u32] {
        self.ens
            .get(ens.0)
            .and_then(|e| e.as_ref())
            .map_or(&[], |e| &e.spiked)
    }

    fn n_neurons(&self) -> usize {
        self.n_neurons
    }

    fn reset(&mut self) {
        SpinnakerBoard::reset(self);
    }

    /// nengo_spinnaker runs the board in real time (`machine_timestep = dt`): the simulated
    /// time.
    fn modelled_chip_s(&self, _counters: &RunCounters, simulated_s: f64) -> Option<f64> {
        Some(simulated_s)
    }

    /// Event counts × Stromatias et al. 2013 energies.
    fn energy(&self, counters: &RunCounters) -> EnergyEstimate {
        spinnaker_energy(counters)
    }
}

/// A `nef::BackendFactory` building [`SpinnakerSim`]s with these options.
pub fn spinnaker_backend(opts: SpinnakerOptions) -> nef::BackendFactory {
    backend_factory(opts, SpinnakerSim::new)
}
