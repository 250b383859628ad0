//! Steps per second of each backend on a paper-size network (the CPG stand-in: 38 ensembles ×
//! 4-D × N neurons), with the runtime breakdown, modelled energy and the CPU's RAPL energy
//! where readable. Prints one JSON line.
//!
//! `cargo run --release -p neuromorphic --example bench_backends -- --neurons 2000 --seconds 1`
//! Options: `--neurons N` (default 2000), `--seconds S` (default 1), `--tau T` recurrent
//! synapse in s (default 0.1), `--block-shape K` Loihi compartments per core (default 500),
//! `--backends cpu,loihi,spinnaker`, `--threads T` for the CPU backend (default 1).

use nef::{Backend, BuildOptions, CachePolicy, SimOptions, Simulator};
use neuromorphic::energy::read_rapl;
use neuromorphic::{cpu_energy_rapl, LoihiOptions, LoihiSim, SpinnakerOptions, SpinnakerSim};
use serde_json::{json, Value};
use std::time::Instant;

fn arg<T: std::str::FromStr>(args: &[String], key: &str, default: T) -> Result<T, String> {
    match args.iter().position(|a| a == key) {
        None => Ok(default),
        Some(i) => args
            .get(i + 1)
            .ok_or(format!("{key} needs a value"))?
            .parse()
            .map_err(|_| format!("{key}: cannot parse {:?}", args[i + 1])),
    }
}

fn timed_run(b: &mut dyn Backend, steps: u64) -> Result<(f64, Option<f64>), String> {
    let r0 = read_rapl();
    let t0 = Instant::now();
    b.run_steps(steps).map_err(|e| e.to_string())?;
    let wall = t0.elapsed().as_secs_f64();
    let cpu_j = match (r0, read_rapl()) {
        (Some(a), Some(z)) => Some(cpu_energy_rapl(&a, &z)),
        _ => None,
    };
    Ok((wall, cpu_j))
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let parsed = (|| -> Result<_, String> {
        Ok((
            arg(&args, "--neurons", 2000usize)?,
            arg(&args, "--seconds", 1.0f64)?,
            arg(&args, "--tau", 0.1f64)?,
            arg(&args, "--block-shape", 500usize)?,
            arg(&args, "--backends", "cpu,loihi,spinnaker".to_string())?,
            arg(&args, "--threads", 1usize)?,
        ))
    })();
    let (n, seconds, tau, block_shape, backends, threads) = match parsed {
        Ok(x) => x,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(2);
        }
    };
    let dt = 0.001;
    let steps = (seconds / dt).round() as u64;
    let (net, _) = neuromorphic::standin::cpg_standin(n, tau, true);
    let build = BuildOptions {
        cache: CachePolicy::FromEnv,
        progress: None,
        cancel: None,
        ..Default::default()
    };
    let mut out = json!({
        "network": "cpg_standin (38 ensembles x 4-D)",
        "neurons_per_ensemble": n,
        "neurons": net.n_neurons(),
        "seconds": seconds,
        "tau_recurrent_s": tau,
        "rapl": read_rapl().is_some(),
    });
    for be in backends.split(',') {
        let t0 = Instant::now();
        let res: Result<Value, String> = match be {
            "cpu" => (|| {
                let mut s = Simulator::with_options(
                    &net,
                    dt,
                    0,
                    SimOptions {
                        threads: Some(threads),
                        build: build.clone(),
                    },
                )
                .map_err(|e| e.to_string())?;
                let b = t0.elapsed().as_secs_f64();
                let (wall, cpu_j) = timed_run(&mut s, steps)?;
                Ok(
                    json!({"build_s": b, "run_s": wall, "steps_per_s": steps as f64 / wall,
                          "threads": threads, "cpu_energy_j": cpu_j}),
                )
            })(),
            "loihi" => (|| {
                let opts = LoihiOptions {
                    build: build.clone(),
                    block_shape: Some(block_shape),
                    ..Default::default()
                };
                let mut s = LoihiSim::new(&net, dt, 0, &opts).map_err(|e| e.to_string())?;
                let (wall, cpu_j) = timed_run(&mut s, steps)?;
                let m = s.mapping();
                Ok(json!({"run_s": wall, "steps_per_s": steps as f64 / wall,
                          "compartments": s.n_neurons(), "cores": m.cores, "chips": m.chips,
                          "runtime": s.runtime(), "energy_model": s.energy(),
                          "cpu_energy_j": cpu_j}))
            })(),
            "spinnaker" => (|| {
                let opts = SpinnakerOptions {
                    build: build.clone(),
                    ..Default::default()
                };
                let mut s = SpinnakerSim::new(&net, dt, 0, &opts).map_err(|e| e.to_string())?;
                let (wall, cpu_j) = timed_run(&mut s, steps)?;
                Ok(json!({"run_s": wall, "steps_per_s": steps as f64 / wall,
                          "runtime": s.runtime(), "energy_model": s.energy(),
                          "cpu_energy_j": cpu_j}))
            })(),
            other => Err(format!("unknown backend {other:?} (cpu, loihi, spinnaker)")),
        };
        out[be] = match res {
            Ok(v) => v,
            Err(e) => json!({"error": e}),
        };
    }
    println!("{out}");
}
