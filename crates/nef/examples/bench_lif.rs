//! Micro-benchmark of the LIF kernel alone: `cargo run --release -p nef --example bench_lif -- N STEPS`
//! (N neurons, 4-D encoders, A.7-like rates). Prints ns per neuron-step.
use nef::neurons::{Lif, NeuronType, StepOutput};
use rand::{Rng, SeedableRng};
use std::time::Instant;

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let n: usize = a.get(1).and_then(|s| s.parse().ok()).unwrap_or(2000);
    let steps: usize = a.get(2).and_then(|s| s.parse().ok()).unwrap_or(2000);
    let lif = Lif::default();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let d = 4;
    let mut bias = Vec::new();
    let mut enc = vec![0.0; n * d];
    for i in 0..n {
        let m: f64 = rng.random_range(200.0..400.0);
        let c: f64 = rng.random_range(-1.0..1.0);
        let (g, b) = lif.gain_bias(m, c);
        bias.push(b);
        let mut e: Vec<f64> = (0..d).map(|_| rng.random_range(-1.0..1.0)).collect();
        let norm = e.iter().map(|x| x * x).sum::<f64>().sqrt();
        for x in &mut e {
            *x *= g / norm;
        }
        for k in 0..d {
            enc[k * n + i] = e[k];
        }
    }
    let mut st = lif.init_state((0..n).map(|_| rng.random()).collect());
    let mut out = StepOutput::default();
    let mut cur = Vec::new();
    let mut spikes = 0;
    let t0 = Instant::now();
    for s in 0..steps {
        let t = s as f64 * 0.001;
        let w = std::f64::consts::TAU * t;
        let u = [0.5 * w.sin(), 0.5 * w.cos(), 0.2, -0.2];
        lif.step_encoded(
            nef::CpuFeatures::detect(),
            0.001,
            &bias,
            &enc,
            &u,
            None,
            &mut cur,
            &mut st,
            &mut out,
        );
        spikes += out.spiked.len();
    }
    let el = t0.elapsed().as_secs_f64();
    println!(
        "n {n} ns/neuron-step {:.3} rate {:.1} Hz",
        el * 1e9 / (n * steps) as f64,
        spikes as f64 / (n as f64 * steps as f64 * 0.001)
    );
}
