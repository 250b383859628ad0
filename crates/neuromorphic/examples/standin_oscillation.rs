//! The CPG stand-in (38 ensembles × 4-D × N) on the CPU, Loihi and SpiNNaker backends:
//! frequency and amplitude of the 16 oscillators' x, and the quality (fraction of the signal's
//! power near the dominant frequency is not computed here: we report the spread of the 16
//! oscillators' frequencies instead). One JSON line.
//!
//! `cargo run --release -p neuromorphic --example standin_oscillation -- --neurons 500 --seconds 6 --tau 0.1`

use nef::{BuildOptions, CachePolicy, SimOptions};
use neuromorphic::{loihi_backend, spinnaker_backend, LoihiOptions, SpinnakerOptions};
use serde_json::json;

fn arg<T: std::str::FromStr>(args: &[String], key: &str, default: T) -> T {
    args.iter()
        .position(|a| a == key)
        .and_then(|i| args.get(i + 1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// (frequency Hz from hysteresis up-crossings, amplitude (max − min)/2) over x[from..].
fn metrics(x: &[f64], from: usize, dt: f64) -> (f64, f64) {
    let h = &x[from..];
    let mean = h.iter().sum::<f64>() / h.len() as f64;
    let lo = h.iter().cloned().fold(f64::MAX, f64::min);
    let hi = h.iter().cloned().fold(f64::MIN, f64::max);
    let band = 0.3 * (hi - lo) / 2.0;
    let (mut ups, mut below) = (Vec::new(), false);
    for (i, &v) in h.iter().enumerate() {
        if v < mean - band {
            below = true;
        } else if below && v > mean + band {
            ups.push(i);
            below = false;
        }
    }
    let f = if ups.len() >= 2 {
        (ups.len() - 1) as f64 / ((ups[ups.len() - 1] - ups[0]) as f64 * dt)
    } else {
        0.0
    };
    (f, (hi - lo) / 2.0)
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n = arg(&args, "--neurons", 500usize);
    let seconds = arg(&args, "--seconds", 6.0f64);
    let tau = arg(&args, "--tau", 0.1f64);
    let block_shape = arg(&args, "--block-shape", 500usize);
    let dt = 0.001;
    let build = BuildOptions {
        cache: CachePolicy::FromEnv,
        progress: None,
        cancel: None,
        ..Default::default()
    };
    let (net, probes) = neuromorphic::standin::cpg_standin(n, tau, true);
    let factories = [
        (
            "cpu",
            nef::cpu_backend(SimOptions {
                threads: Some(1),
                build: build.clone(),
            }),
        ),
        (
            "loihi",
            loihi_backend(LoihiOptions {
                build: build.clone(),
                block_shape: Some(block_shape),
                ..Default::default()
            }),
        ),
        (
            "spinnaker",
            spinnaker_backend(SpinnakerOptions {
                build: build.clone(),
                ..Default::default()
            }),
        ),
    ];
    let mut out = json!({"neurons_per_ensemble": n, "seconds": seconds, "tau_recurrent_s": tau});
    // Loihi weight quantisation: share of decode-neuron input weights that round to 0
    if let Ok(s) = neuromorphic::LoihiSim::new(
        &net,
        dt,
        0,
        &LoihiOptions {
            build: build.clone(),
            block_shape: Some(block_shape),
            ..Default::default()
        },
    ) {
        let (mut zero, mut total) = (0usize, 0usize);
        let mut exps = Vec::new();
        for syn in s.chip().synapses.iter().filter(|x| x.name == "decoders") {
            zero += syn.weights.iter().filter(|w| **w == 0).count();
            total += syn.weights.len();
            exps.push(syn.weight_exp);
        }
        out["loihi_decoder_weights_zero_fraction"] = json!(zero as f64 / total.max(1) as f64);
        out["loihi_decoder_weight_exp_min"] = json!(exps.iter().min());
    }
    for (name, f) in factories {
        let r = (|| -> Result<serde_json::Value, String> {
            let mut sim = f(&net, dt, 0).map_err(|e| e.to_string())?;
            sim.run_steps((seconds / dt) as u64)
                .map_err(|e| e.to_string())?;
            let ms: Vec<(f64, f64)> = probes
                .iter()
                .map(|p| metrics(&sim.data(*p).column(0), 1000, dt))
                .collect();
            let fs: Vec<f64> = ms.iter().map(|m| m.0).collect();
            let amps: Vec<f64> = ms.iter().map(|m| m.1).collect();
            let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
            let (fmin, fmax) = fs
                .iter()
                .fold((f64::MAX, f64::MIN), |a, &x| (a.0.min(x), a.1.max(x)));
            Ok(
                json!({"frequency_hz_mean": mean(&fs), "frequency_hz_min": fmin, "frequency_hz_max": fmax,
                      "amplitude_mean": mean(&amps), "oscillating": fs.iter().filter(|f| **f > 0.1).count()}),
            )
        })();
        out[name] = r.unwrap_or_else(|e| json!({"error": e}));
    }
    println!("{out}");
}
