//! Benchmark of `scpg live`: the real server (the `scpg` binary beside this example, built by
//! `cargo build --release -p scpg`) paced to real time, watched by a WebSocket client for
//! `--seconds` of wall time. Reports the state messages per second the page gets, the achieved
//! real-time factor (simulated s per wall s), and the CPU the server used (cores: user + system
//! time of its process over the wall time; 1.0 = one core busy), then stops the run (which
//! writes its run folder) and prints one JSON line.
//!
//!     cargo build --release -p scpg && cargo run --release -p scpg --example bench_live -- \
//!         --neurons 1000 --seconds 30 [--speed 1] [--scenario s5_barrier_adaptive]

use serde_json::{json, Value};
use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use tungstenite::Message;

/// User + system CPU time of process `pid` (s), from /proc (Linux).
fn cpu_s(pid: u32) -> f64 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).expect("reading /proc stat");
    // Fields after the command name (which is in parentheses and may hold spaces).
    let rest = &stat[stat.rfind(')').expect("stat has a command name") + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f[11].parse::<f64>().unwrap() + f[12].parse::<f64>().unwrap();
    // The kernel's clock ticks per second (USER_HZ) is 100 on Linux.
    ticks / 100.0
}

fn arg(args: &[String], name: &str, default: &str) -> String {
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .cloned()
        .unwrap_or_else(|| default.to_string())
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let neurons = arg(&args, "--neurons", "1000");
    let seconds: f64 = arg(&args, "--seconds", "30").parse().expect("--seconds");
    let speed = arg(&args, "--speed", "1");
    let scenario = arg(&args, "--scenario", "s5_barrier_adaptive");
    let exe = std::env::current_exe().unwrap();
    let scpg = exe.parent().unwrap().parent().unwrap().join("scpg");
    assert!(
        scpg.is_file(),
        "{} is missing: cargo build --release -p scpg first",
        scpg.display()
    );
    let out = std::env::temp_dir().join(format!("scpg-bench-live-{}", std::process::id()));
    let mut child = Command::new(&scpg)
        .args(["live", &scenario, "--port", "0", "--speed", &speed, "--out"])
        .arg(&out)
        .args(["--set", &format!("cpg.neurons_per_ensemble={neurons}")])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .spawn()
        .expect("starting scpg live");
    let mut line = String::new();
    BufReader::new(child.stdout.as_mut().unwrap())
        .read_line(&mut line)
        .unwrap();
    let url = line
        .split_whitespace()
        .find(|w| w.starts_with("http://"))
        .expect("scpg live prints its URL")
        .trim_end_matches('/')
        .replace("http://", "ws://");
    let (mut ws, _) = tungstenite::connect(format!("{url}/ws")).expect("connecting");
    let recv = |ws: &mut tungstenite::WebSocket<_>| -> Value {
        loop {
            if let Message::Text(t) = ws.read().expect("reading the socket") {
                return serde_json::from_str(t.as_str()).unwrap();
            }
        }
    };
    // The hello arrives once the brain is built; the swim starts now that a page is connected.
    while recv(&mut ws)["type"] != "hello" {}
    while recv(&mut ws)["type"] != "state" {}
    let (t0, cpu0) = (Instant::now(), cpu_s(child.id()));
    let mut first: Option<f64> = None;
    let (mut messages, mut bytes, mut sim_end) = (0usize, 0usize, 0.0);
    let mut gaps_ms: Vec<f64> = Vec::new();
    let mut last = Instant::now();
    while t0.elapsed() < Duration::from_secs_f64(seconds) {
        let m = match ws.read().expect("reading the socket") {
            Message::Text(t) => {
                bytes += t.len();
                serde_json::from_str::<Value>(t.as_str()).unwrap()
            }
            _ => continue,
        };
        if m["type"] != "state" {
            continue;
        }
        let t = m["status"]["t_s"].as_f64().unwrap();
        first.get_or_insert(t);
        sim_end = t;
        messages += 1;
        gaps_ms.push(last.elapsed().as_secs_f64() * 1e3);
        last = Instant::now();
    }
    let wall = t0.elapsed().as_secs_f64();
    let cpu = cpu_s(child.id()) - cpu0;
    ws.send(Message::Text(json!({"cmd": "stop"}).to_string().into()))
        .unwrap();
    while recv(&mut ws)["type"] != "stopped" {}
    let status = child.wait().unwrap();
    let _ = std::fs::remove_dir_all(&out);
    gaps_ms.sort_by(f64::total_cmp);
    let q = |p: f64| gaps_ms[((gaps_ms.len() - 1) as f64 * p).round() as usize];
    let sim = sim_end - first.unwrap_or(0.0);
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let report = json!({
        "scenario": scenario,
        "neurons_per_ensemble": neurons.parse::<usize>().unwrap(),
        "speed": speed.parse::<f64>().unwrap(),
        "wall_s": wall,
        "simulated_s": sim,
        "realtime_factor": sim / wall,
        "state_messages_per_s": messages as f64 / wall,
        "state_gap_ms": {"p50": q(0.5), "p95": q(0.95), "max": q(1.0)},
        "kbytes_per_s": bytes as f64 / wall / 1e3,
        "server_cpu_cores": cpu / wall,
        "machine_cores": cores,
        "exit_status": status.code(),
    });
    println!("{report}");
}
