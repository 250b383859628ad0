//! Benchmark of the closed loop: the default scenario (S5, barrier with heading control) at a
//! given neuron count and length, no outputs written. Prints one JSON line.
//!
//! `cargo run --release -p scpg --example bench_closed_loop -- --neurons 2000 --seconds 20 [--precision 32]`
//! (`--model maths` times the ODE brain instead; `--scenario NAME` another built-in scenario;
//! `--precision` sets `cpg.precision`).

use clap::Parser;
use std::sync::atomic::AtomicBool;

#[derive(Parser)]
struct Args {
    /// Neurons per ensemble of the spiking CPG.
    #[arg(long, default_value_t = 2000)]
    neurons: usize,
    /// Simulated seconds.
    #[arg(long, default_value_t = 20.0)]
    seconds: f64,
    /// `spiking` or `maths`.
    #[arg(long, default_value = "spiking")]
    model: String,
    /// Built-in scenario.
    #[arg(long, default_value = scpg::builtin::DEFAULT)]
    scenario: String,
    /// Float bits of the spiking CPG (`cpg.precision`): 64 or 32.
    #[arg(long, default_value_t = 64)]
    precision: u32,
}

fn main() -> anyhow::Result<()> {
    let a = Args::parse();
    let text = scpg::builtin::get(&a.scenario)
        .ok_or_else(|| anyhow::anyhow!("no built-in scenario {}", a.scenario))?;
    let set = vec![
        format!("cpg.model={}", a.model),
        format!("cpg.neurons_per_ensemble={}", a.neurons),
        format!("duration_s={}", a.seconds),
        format!("cpg.precision={}", a.precision),
    ];
    let file = format!("scenarios/{}.toml", a.scenario);
    let scn = scpg::Scenario::from_toml_str(text, &file, &set)?;
    let stop = AtomicBool::new(false);
    let out = scpg::sim::run(&scn, &file, &stop, &mut scpg::sim::NoProgress)?;
    let s = scpg::summary::summarize(&out, &scn);
    let line = serde_json::json!({
        "scenario": scn.name,
        "model": a.model,
        "neurons_per_ensemble": a.neurons,
        "seconds": a.seconds,
        "realtime_factor": s.realtime_factor,
        "build_s": s.build_s,
        "run_s": s.run_s,
        "neurons_total": s.neurons_total,
        "backend": s.backend,
        "precision": s.precision,
        "complete": s.complete,
        "threads": std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1),
    });
    println!("{line}");
    Ok(())
}
