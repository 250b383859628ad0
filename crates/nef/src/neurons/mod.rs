//! Neuron models (docs/semantics.md §1): the [`NeuronType`] interface, the population state,
//! Nengo's spiking LIF (fractional refractory time, spike-time interpolation, branch-free and
//! hand-vectorised kernels), LIFRate, RectifiedLinear and SpikingRectifiedLinear, Sigmoid and
//! Tanh, and RegularSpiking (any of the rate models as a spiking one). Other models (e.g. the
//! Loihi model's) implement [`NeuronType`] too.

mod lif;
mod lif_rate;
mod neuron_type;
mod params;
mod regular;
mod relu;
mod saturating;
mod state;

pub use lif_rate::{
    check_lif_parameters, lif_gain_bias, lif_max_rate_intercept, lif_rate, lif_rate_scaled,
};
pub use neuron_type::{bits_key, encode, transpose_encoders, NeuronType};
pub use params::{
    Lif, LifRate, NeuronParams, RateBase, RectifiedLinear, RegularSpiking, Sigmoid,
    SpikingRectifiedLinear, Tanh,
};
pub use relu::{relu_gain_bias, relu_max_rate_intercept};
pub use saturating::{
    sigmoid_gain_bias, sigmoid_max_rate_intercept, sigmoid_rate, tanh_gain_bias,
    tanh_max_rate_intercept, tanh_rate,
};
pub use state::{NeuronState, StateLayout, StepOutput};
