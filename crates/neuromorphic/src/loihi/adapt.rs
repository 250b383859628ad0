//! The network as nengo-loihi builds it (`docs/semantics.md` §8): LIF ensembles become [`LoihiLif`]
//! (decoders on Loihi's aliased rates), intercepts are clipped, initial voltages are zero.

use super::model::LoihiOptions;
use super::neuron::LoihiLif;
use crate::chip::{chip_lif_params, LifParams};
use crate::error::NeuroError;
use nef::{Dist, Network, NeuronModel};

/// The network as nengo-loihi builds it: LIF → [`LoihiLif`] (decoders on Loihi rates),
/// intercepts clipped at `intercept_limit`, zero initial voltages. Returns the adapted network
/// and per-ensemble (τ_rc, τ_ref, amplitude).
pub fn adapt_network(
    net: &Network,
    dt: f64,
    opts: &LoihiOptions,
) -> Result<(Network, Vec<Option<LifParams>>), NeuroError> {
    let params = chip_lif_params(
        net,
        "loihi",
        "LIF ensembles (mapped to Loihi compartments) or Direct (host)",
    )?;
    let mut a = net.clone();
    for (e, p) in a.ensembles.iter_mut().zip(&params) {
        let Some((tau_rc, tau_ref, amp)) = *p else {
            continue;
        };
        e.neuron_type = NeuronModel::neural(LoihiLif::new(tau_rc, tau_ref, amp, dt));
        e.initial_voltage = Dist::Choice(vec![0.0]);
        let lim = opts.intercept_limit;
        e.intercepts = match &e.intercepts {
            Dist::Uniform { low, high } if *high > lim => Dist::Uniform {
                low: low.min(lim),
                high: lim,
            },
            Dist::Explicit(v) => Dist::Explicit(v.iter().map(|x| x.min(lim)).collect()),
            Dist::Choice(v) => Dist::Choice(v.iter().map(|x| x.min(lim)).collect()),
            d => d.clone(),
        };
    }
    Ok((a, params))
}
