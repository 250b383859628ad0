//! The SpiNNaker backend: a `nef` network run as nengo_spinnaker 0.4 runs it on SpiNNaker 1
//! (`docs/semantics.md` §12).
//!
//! - Every neural ensemble's encoders (gain and 1/radius folded), biases, decoders (÷ dt),
//!   voltages and filter coefficients are S16.15 ([`crate::S1615`]).
//! - LIF step ([`lif_step`]): refractory neurons decrement their counter and skip; otherwise
//!   `v += (J − v)·k` with `k = (1 − e^{−dt/τ_rc})·(1 − 2^{−11})`, `v ≥ 0`, spike when `v > 1`,
//!   reset `v −= 1` (the overshoot is kept); refractory counter `⌊τ_ref/dt⌋` steps.
//! - Factored NEF: each ensemble decodes its spikes into one value per outgoing dimension per
//!   step, sent as one multicast packet each; the receiver filters it (`y ← a·y + b·x` in S16.15)
//!   and the ensemble reads the filtered sum next step (same one-step delay as Nengo; a
//!   `synapse=None` connection also takes one step, since packets arrive for the next step).
//! - Function-of-time nodes are precomputed value sources (every step); all other host objects
//!   (External/input nodes, Direct ensembles) exchange values with the board every
//!   `io_period_s` (10 ms, `transmission_period`), held in between.
//!
//! Files: `neuron.rs` (the fixed-point LIF), `build.rs` (the board built from the network),
//! `emulator.rs` (the board's step), `backend.rs` ([`SpinnakerSim`] =
//! [`crate::chip::ChipSim`] running [`SpinnakerBoard`], options, factory).

mod backend;
mod build;
mod emulator;
mod neuron;

pub use backend::{spinnaker_backend, SpinnakerOptions, SpinnakerSim};
pub use emulator::SpinnakerBoard;
pub use neuron::{lif_step, LifFix};
