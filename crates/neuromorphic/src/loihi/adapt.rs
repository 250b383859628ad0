//! The network as nengo-loihi builds it (note B.1): LIF ensembles become [`LoihiLif`] (decoders
//! on Loihi's aliased rates), intercepts are clipped, initial voltages are zero.

use super::model::LoihiOptions;
use super::neuron::LoihiLif;
use crate::error::NeuroError;
use nef::{Dist, EnsembleId, Network, NeuronModel};

/// The LIF parameters of a neuron model ([`nef::NeuronParams::Lif`]: `nef::Lif`, or a LIF
/// variant such as [`LoihiLif`] that reports them), or `None` for any other model.
pub fn lif_params(t: &dyn nef::NeuronType) -> Option<nef::Lif> {
    match t.params() {
        nef::NeuronParams::Lif(l) => Some(l),
        _ => None,
    }
}

/// LIF parameters of an ensemble: (τ_rc s, τ_ref s, amplitude).
pub type LifParams = (f64, f64, f64);

/// The network as nengo-loihi builds it: LIF → [`LoihiLif`] (decoders on Loihi rates),
/// intercepts clipped at `intercept_limit`, zero initial voltages. Returns the adapted network
/// and per-ensemble (τ_rc, τ_ref, amplitude).
pub fn adapt_network(
    net: &Network,
    dt: f64,
    opts: &LoihiOptions,
) -> Result<(Network, Vec<Option<LifParams>>), NeuroError> {
    let mut a = net.clone();
    let mut params = Vec::with_capacity(a.ensembles.len());
    for (i, e) in a.ensembles.iter_mut().enumerate() {
        let NeuronModel::Neural(t) = &e.neuron_type else {
            params.push(None);
            continue;
        };
        let Some(nef::Lif {
            tau_rc,
            tau_ref,
            min_voltage: min_v,
            amplitude: amp,
        }) = lif_params(t.as_ref())
        else {
            return Err(NeuroError::Unsupported {
                object: net.ensemble_name(EnsembleId(i)),
                what: format!("neuron type {}", t.name()),
                backend: "loihi",
                hint: "LIF ensembles (mapped to Loihi compartments) or Direct (host)".into(),
            });
        };
        if min_v != 0.0 {
            return Err(NeuroError::Unsupported {
                object: net.ensemble_name(EnsembleId(i)),
                what: format!("LIF min_voltage {min_v}"),
                backend: "loihi",
                hint: "min_voltage = 0".into(),
            });
        }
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
        params.push(Some((tau_rc, tau_ref, amp)));
    }
    Ok((a, params))
}
