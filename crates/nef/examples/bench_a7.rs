//! Benchmark of the A.7 model (docs/semantics.md §7): 40 ensembles × 2000 LIF neurons × 4-D, a Node
//! into ensemble 0, a chain ens_i → ens_{i+1} (Lowpass 5 ms), a recurrent connection on each
//! ensemble (τ = 0.1 s, transform 0.5) and a decoded probe per ensemble (τ = 10 ms), 1 ms steps.
//!
//! `cargo run --release -p nef --example bench_a7 -- --threads N --seconds S [--no-cache] [--precision 32|64]`
//! Last line: one JSON object with build_s, ms_per_step, threads, neurons, ...

use clap::Parser;
use nef::*;
use std::time::Instant;

#[derive(Parser)]
struct Args {
    /// Worker threads (0 = all cores).
    #[arg(long, default_value_t = 1)]
    threads: usize,
    /// Simulated seconds.
    #[arg(long, default_value_t = 1.0)]
    seconds: f64,
    /// Ensembles in the chain.
    #[arg(long, default_value_t = 40)]
    ensembles: usize,
    /// Neurons per ensemble.
    #[arg(long, default_value_t = 2000)]
    neurons: usize,
    /// Force a cold build (no decoder cache).
    #[arg(long)]
    no_cache: bool,
    /// Network seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Float precision of the simulation: 64 (default) or 32 (Nengo's `precision.bits`).
    #[arg(long, default_value = "64")]
    precision: String,
}

fn main() {
    let args = Args::parse();
    let precision: Precision = args.precision.parse().unwrap_or_else(|e| {
        eprintln!("--precision: {e}");
        std::process::exit(2)
    });
    let mut net = Network::new();
    let stim = net.add_node(Node::time(4, |t| {
        let s = (2.0 * std::f64::consts::PI * t).sin();
        vec![
            0.5 * s,
            0.5 * (2.0 * std::f64::consts::PI * t).cos(),
            0.2,
            -0.2,
        ]
    }));
    let mut prev = None;
    for i in 0..args.ensembles {
        let e = net.add_ensemble(Ensemble::new(args.neurons, 4).label(format!("ens{i}")));
        match prev {
            None => {
                net.connect(stim, e, Connection::new());
            }
            Some(p) => {
                net.connect(p, e, Connection::new());
            }
        }
        net.connect(
            e,
            e,
            Connection::new().synapse(Synapse::Lowpass(0.1)).scale(0.5),
        );
        net.probe(Probe::decoded(e).synapse(Synapse::Lowpass(0.01)));
        prev = Some(e);
    }
    let threads = if args.threads == 0 {
        None
    } else {
        Some(args.threads)
    };
    let cache = if args.no_cache {
        CachePolicy::Disabled
    } else {
        CachePolicy::FromEnv
    };
    let t0 = Instant::now();
    let mut sim = Simulator::with_options(
        &net,
        0.001,
        args.seed,
        SimOptions {
            threads,
            build: BuildOptions {
                cache,
                progress: None,
                cancel: None,
                precision,
            },
        },
    )
    .unwrap_or_else(|e| {
        eprintln!("build failed: {e}");
        std::process::exit(1)
    });
    let build_s = t0.elapsed().as_secs_f64();
    let steps = (args.seconds / 0.001).round() as u64;
    let t1 = Instant::now();
    sim.run_steps(steps).unwrap_or_else(|e| {
        eprintln!("run failed: {e}");
        std::process::exit(1)
    });
    let run_s = t1.elapsed().as_secs_f64();
    let c = sim.counters().clone();
    let stats = &sim.model().stats;
    let n = sim.model().n_neurons();
    let threads_used = threads.unwrap_or_else(rayon::current_num_threads);
    println!(
        "{}",
        serde_json::json!({
            "model": "A.7",
            "build_s": build_s,
            "solve_s": stats.solve_s,
            "cache_hits": stats.cache_hits,
            "cache_misses": stats.cache_misses,
            "run_s": run_s,
            "steps": steps,
            "ms_per_step": run_s * 1e3 / steps.max(1) as f64,
            "threads": threads_used,
            "precision": precision.bits(),
            "neurons": n,
            "neuron_updates_per_s": c.neuron_updates as f64 / run_s,
            "mean_rate_hz": c.spikes as f64 / (n as f64 * steps as f64 * 0.001),
        })
    );
}
