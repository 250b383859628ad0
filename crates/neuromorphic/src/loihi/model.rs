//! The Loihi backend's options and the built chip's types: blocks of compartments, synapses
//! (weight tables), axons, host input neurons, readouts and probes.

use super::discretize::{DiscreteCompartment, FloatCompartment};
use nef::BuildOptions;

/// Options of the Loihi backend (nengo-loihi `Model` defaults).
#[derive(Clone)]
pub struct LoihiOptions {
    /// Filter time constant of decode-neuron and input-neuron synapses into a post block, s.
    pub decode_tau: f64,
    /// Largest intercept an ensemble may have (`Model.intercept_limit`).
    pub intercept_limit: f64,
    /// Threshold of the non-spiking probe/output blocks (`Model.vth_nonspiking`).
    pub vth_nonspiking: f64,
    /// Build options of the decoder solve (cache policy).
    pub build: BuildOptions,
    /// Largest compartments per core for ensemble blocks (nengo-loihi `BlockShape`), or `None`
    /// for the default splitting.
    pub block_shape: Option<usize>,
}

impl Default for LoihiOptions {
    fn default() -> Self {
        LoihiOptions {
            decode_tau: 0.005,
            intercept_limit: 0.95,
            vth_nonspiking: 10.0,
            build: BuildOptions::default(),
            block_shape: None,
        }
    }
}

/// What a block implements.
#[derive(Debug, Clone, PartialEq)]
pub enum BlockKind {
    /// The LIF compartments of ensemble i.
    Ensemble(usize),
    /// Decode neurons of connection i.
    DecodeNeurons(usize),
    /// Non-spiking output block of connection i (chip → host).
    Output(usize),
    /// Non-spiking decoded-probe block of probe i.
    Probe(usize),
}

/// One block of compartments (one core unless split by the mapper).
#[derive(Debug, Clone)]
pub struct Block {
    /// Display name (used in errors).
    pub name: String,
    /// What it implements.
    pub kind: BlockKind,
    /// Compartments.
    pub n: usize,
    /// Float parameters before discretisation.
    pub float: FloatCompartment,
    /// Input filter τ_s in s (None until a connection sets it).
    pub tau_s: Option<f64>,
    /// Discretised parameters.
    pub disc: DiscreteCompartment,
    /// Offset of the first compartment in the emulator's state arrays.
    pub offset: usize,
}

/// A synapse (weight table) into a block: one row of weights per input axon.
#[derive(Debug, Clone)]
pub struct Syn {
    /// Name (e.g. `decoders`, `decode_neuron_encoders`).
    pub name: String,
    /// Target block.
    pub block: usize,
    /// Input axons (rows).
    pub n_axons: usize,
    /// Float32 weights, row-major `n_axons × block.n`.
    pub weights_f: Vec<f32>,
    /// Integer weights added to q per spike.
    pub weights: Vec<i32>,
    /// The same weights as 8-bit mantissas: `weights = mantissa << shift` (the hot loop reads
    /// these, a quarter of the memory traffic).
    pub mantissas: Vec<i8>,
    /// Common left shift of the mantissas (6 + max(1 + weight_exp, 0)).
    pub shift: u32,
    /// Weight exponent.
    pub weight_exp: i32,
    /// dw_exp of this synapse.
    pub dw_exp: i32,
}

/// A group of axons from the compartments of a source to the rows of a synapse.
#[derive(Debug, Clone)]
pub struct Axon {
    /// Target synapse.
    pub syn: usize,
    /// Axon (row) per source compartment, −1 for none.
    pub map: Vec<i32>,
}

/// Host on/off input neurons of one host → chip connection.
#[derive(Debug, Clone)]
pub struct InputNeurons {
    /// Host send link index.
    pub send: usize,
    /// Value dimensions d (2·d neurons).
    pub dims: usize,
    /// Axons into the post block.
    pub axons: Vec<Axon>,
}

/// How a chip value is read back (output blocks and decoded probes).
#[derive(Debug, Clone)]
pub struct Readout {
    /// The non-spiking block.
    pub block: usize,
    /// Radius multiplying `(v_on − v_off)/v_scale`.
    pub radius: f64,
}

/// A probe of the chip.
#[derive(Debug, Clone)]
pub enum ChipProbe {
    /// Decoded value read from a non-spiking block.
    Decoded(Readout),
    /// Spikes of a block, each of height `height` (amplitude/dt, 1/s).
    Spikes {
        /// The block.
        block: usize,
        /// Spike height.
        height: f64,
    },
    /// Voltages of a block divided by its v_scale.
    Voltage {
        /// The block.
        block: usize,
    },
    /// Integer currents u of a block.
    Current {
        /// The block.
        block: usize,
    },
}

/// The built chip model (blocks, synapses, axons), before or while running.
#[derive(Debug, Clone)]
pub struct LoihiModel {
    /// Time step in s.
    pub dt: f64,
    /// Blocks.
    pub blocks: Vec<Block>,
    /// Synapses.
    pub synapses: Vec<Syn>,
    /// Outgoing axons per block.
    pub block_axons: Vec<Vec<Axon>>,
    /// Host input neuron groups.
    pub inputs: Vec<InputNeurons>,
    /// Chip → host readouts, one per host receive link.
    pub outputs: Vec<Readout>,
    /// Ensemble index → block index.
    pub ens_block: Vec<Option<usize>>,
    /// Total compartments.
    pub n_compartments: usize,
}
