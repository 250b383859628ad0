//! # nef — a Nengo-faithful Neural Engineering Framework simulator
//!
//! Describe a spiking network ([`Network`]: ensembles, nodes, connections, probes), build it
//! ([`build`] → [`Model`]: gains, biases, encoders, factored decoders) and simulate it
//! ([`Simulator`]) with the semantics of Nengo 4.1's reference simulator
//! (docs/semantics.md §1–7).
//!
//! ```
//! use nef::*;
//! let mut net = Network::new();
//! let stim = net.add_node(Node::time(1, |t| vec![(2.0 * std::f64::consts::PI * t).sin()]));
//! let a = net.add_ensemble(Ensemble::new(50, 1).label("a"));
//! net.connect(stim, a, Connection::new());
//! let p = net.probe(Probe::decoded(a).synapse(Synapse::Lowpass(0.01)));
//! let mut sim = Simulator::with_options(&net, 0.001, 0, SimOptions { threads: Some(1), build: BuildOptions { cache: CachePolicy::Disabled, ..Default::default() } }).unwrap();
//! sim.run(0.2).unwrap();
//! assert_eq!(sim.data(p).rows(), 200);
//! ```

// The crate's `unsafe` (SIMD kernels, the huge-page mapping, the parallel step's disjoint
// writes) is all here, and each block says why it is sound.
#![deny(unsafe_op_in_unsafe_fn)]
#![deny(clippy::undocumented_unsafe_blocks)]

pub mod builder;
pub mod cache;
pub mod cpu;
pub mod dists;
pub mod error;
pub mod fastmath;
pub mod network;
pub mod neurons;
pub mod precision;
pub mod sim;

pub use builder::{build, BuildOptions, BuildStats, CachePolicy, Model};
pub use cpu::CpuFeatures;
pub use dists::Dist;
pub use error::{BackendError, BuildError, SimError};
pub use network::*;
pub use neurons::{
    Lif, LifRate, NeuronParams, NeuronState, NeuronType, RateBase, RectifiedLinear, RegularSpiking,
    Sigmoid, SpikingRectifiedLinear, StateLayout, StepOutput, Tanh,
};
pub use precision::{Precision, Real};
pub use sim::{
    cpu_backend, Backend, BackendFactory, BackendReport, EnergyReport, ProbeData, SimCounters,
    SimOptions, Simulator,
};
