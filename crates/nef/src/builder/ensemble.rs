//! Ensembles (docs/semantics.md §2): per-object seeds in Nengo's order, gains and biases,
//! encoders, eval points, initial voltages.

use super::model::BuiltEnsemble;
use super::validate::*;
use crate::error::BuildError;
use crate::network::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Nengo's default number of eval points: `max(clip(500 d, 750, 2500), 2 n)`.
pub fn default_n_eval_points(n_neurons: usize, dims: usize) -> usize {
    (500 * dims).clamp(750, 2500).max(2 * n_neurons)
}

/// Per-object seeds drawn from the master seed in Nengo's object-type order (docs/semantics.md §6):
/// connections, ensembles, nodes, probes; each draw happens even when the object has its own seed.
pub(crate) struct Seeds {
    pub(crate) ensembles: Vec<u64>,
}

pub(crate) fn draw_seeds(net: &Network, seed: u64) -> Seeds {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    for _ in &net.connections {
        let _: u64 = rng.random();
    }
    let ensembles = net
        .ensembles
        .iter()
        .map(|e| {
            let s: u64 = rng.random();
            e.seed.unwrap_or(s)
        })
        .collect();
    Seeds { ensembles }
}

/// Builds one ensemble: validation, then intercepts, max rates, gains and biases, encoders,
/// eval points and initial voltages. (One function, ~180 lines, on purpose: every draw comes
/// from the ensemble's one parameter stream in Nengo's order, and reading it top to bottom is
/// how that order is checked.)
pub(crate) fn build_ensemble(
    e: &Ensemble,
    name: String,
    seed: u64,
) -> Result<BuiltEnsemble, BuildError> {
    let obj = name.as_str();
    if e.dimensions == 0 {
        return Err(invalid(obj, "dimensions", 0, ">= 1"));
    }
    if !(e.radius.is_finite() && e.radius > 0.0) {
        return Err(invalid(obj, "radius", e.radius, "finite, > 0"));
    }
    let d = e.dimensions;
    let neuron = match &e.neuron_type {
        NeuronModel::Direct => {
            return Ok(BuiltEnsemble {
                name,
                n_neurons: 0,
                dimensions: d,
                radius: e.radius,
                neuron: None,
                gain: vec![],
                bias: vec![],
                encoders: vec![],
                scaled_encoders: vec![],
                eval_points: vec![],
                initial_voltage: vec![],
                seed,
                has_neuron_input: false,
            })
        }
        NeuronModel::Neural(t) => t.clone(),
    };
    if let Err((field, value, allowed)) = neuron.check_parameters() {
        return Err(invalid(
            obj,
            &format!("neuron_type {}: {field}", neuron.name()),
            value,
            allowed,
        ));
    }
    let n = e.n_neurons;
    if n == 0 {
        return Err(invalid(obj, "n_neurons", 0, ">= 1"));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let m = e
        .n_eval_points
        .unwrap_or_else(|| default_n_eval_points(n, d));
    if m == 0 {
        return Err(invalid(obj, "n_eval_points", 0, ">= 1"));
    }
    let eval_unit = match &e.eval_points {
        crate::dists::Dist::Explicit(v) if e.n_eval_points.is_none() => {
            if v.len() % d != 0 || v.is_empty() {
                return Err(BuildError::DimensionMismatch {
                    object: name.clone(),
                    what: "explicit eval_points length (multiple of dimensions)".into(),
                    expected: d * (v.len() / d).max(1),
                    got: v.len(),
                });
            }
            v.clone()
        }
        dist => dist
            .sample_vectors(m, d, &mut rng)
            .map_err(|msg| invalid(obj, "eval_points", dist.describe(), &msg))?,
    };
    if let Some(v) = eval_unit.iter().find(|v| !v.is_finite()) {
        return Err(invalid(obj, "eval_points", v, "finite values"));
    }
    let eval_points: Vec<f64> = eval_unit.iter().map(|x| x * e.radius).collect();
    let mut encoders = e
        .encoders
        .sample_vectors(n, d, &mut rng)
        .map_err(|msg| invalid(obj, "encoders", e.encoders.describe(), &msg))?;
    for i in 0..n {
        let row = &mut encoders[i * d..(i + 1) * d];
        let norm = row.iter().map(|v| v * v).sum::<f64>().sqrt();
        if !e.normalize_encoders {
            if let Some(v) = row.iter().find(|v| !v.is_finite()) {
                return Err(invalid(obj, &format!("encoders[{i}]"), v, "finite values"));
            }
            continue;
        }
        if !(norm.is_finite() && norm > 0.0) {
            return Err(invalid(
                obj,
                &format!("encoders[{i}]"),
                format!("{row:?}"),
                "non-zero, finite rows: zero-length encoders cannot be normalised (set \
                 normalize_encoders to false to keep them)",
            ));
        }
        row.iter_mut().for_each(|v| *v /= norm);
    }
    let max_rates = e
        .max_rates
        .sample_scalars(n, &mut rng)
        .map_err(|msg| invalid(obj, "max_rates", e.max_rates.describe(), &msg))?;
    let intercepts = e
        .intercepts
        .sample_scalars(n, &mut rng)
        .map_err(|msg| invalid(obj, "intercepts", e.intercepts.describe(), &msg))?;
    let (gain, bias) = match (&e.gain, &e.bias) {
        (Some(g), Some(b)) => {
            if g.len() != n || b.len() != n {
                return Err(BuildError::DimensionMismatch {
                    object: name.clone(),
                    what: "explicit gain/bias length vs n_neurons".into(),
                    expected: n,
                    got: if g.len() != n { g.len() } else { b.len() },
                });
            }
            // any finite gain, as in Nengo (a gain <= 0 gives a neuron that never fires for
            // any input, or fires for the opposite direction; an ensemble of such neurons has
            // all-zero activities, which the decoder solve reports)
            if let Some((i, v)) = g.iter().enumerate().find(|(_, v)| !v.is_finite()) {
                return Err(invalid(obj, &format!("gain[{i}]"), v, "finite"));
            }
            if let Some((i, v)) = b.iter().enumerate().find(|(_, v)| !v.is_finite()) {
                return Err(invalid(obj, &format!("bias[{i}]"), v, "finite"));
            }
            (g.clone(), b.clone())
        }
        (None, None) => {
            let limit = neuron.max_rate_limit_hz();
            let mut gain = Vec::with_capacity(n);
            let mut bias = Vec::with_capacity(n);
            for i in 0..n {
                let (mr, c) = (max_rates[i], intercepts[i]);
                let ok_rate = mr.is_finite() && mr > 0.0 && limit.is_none_or(|l| mr < l);
                if !ok_rate {
                    let allowed = match limit {
                        Some(l) => format!("0 < max_rate < 1/tau_ref = {l} Hz"),
                        None => "finite, > 0 Hz".into(),
                    };
                    return Err(invalid(obj, &format!("max_rates[{i}]"), mr, &allowed));
                }
                if !c.is_finite() {
                    return Err(invalid(obj, &format!("intercepts[{i}]"), c, "finite"));
                }
                // which intercepts are possible depends on the neuron type (LIF-like: < 1;
                // Sigmoid: any, given the max rate): the gain says, as in Nengo
                let (g, b) = neuron.gain_bias(mr, c);
                if !(g.is_finite() && g > 0.0 && b.is_finite()) {
                    return Err(invalid(
                        obj,
                        &format!("intercepts[{i}]"),
                        c,
                        &format!(
                            "a value giving a finite gain > 0 with max_rates[{i}] = {mr} Hz (these \
                             intercepts lead to neurons with negative or non-finite gain; for \
                             LIF-like neurons intercepts must be < 1)"
                        ),
                    ));
                }
                gain.push(g);
                bias.push(b);
            }
            (gain, bias)
        }
        _ => {
            return Err(invalid(
                obj,
                "gain/bias",
                "only one given",
                "both gain and bias, or neither",
            ))
        }
    };
    let scaled_encoders: Vec<f64> = (0..n * d)
        .map(|k| encoders[k] * gain[k / d] / e.radius)
        .collect();
    let mut vrng = ChaCha8Rng::seed_from_u64(seed.wrapping_add(1));
    let initial_voltage = e
        .initial_voltage
        .sample_scalars(n, &mut vrng)
        .map_err(|msg| invalid(obj, "initial_voltage", e.initial_voltage.describe(), &msg))?;
    Ok(BuiltEnsemble {
        name,
        n_neurons: n,
        dimensions: d,
        radius: e.radius,
        neuron: Some(neuron),
        gain,
        bias,
        encoders,
        scaled_encoders,
        eval_points,
        initial_voltage,
        seed,
        has_neuron_input: false,
    })
}
