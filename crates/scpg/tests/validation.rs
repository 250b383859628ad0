//! Reliability at the edges (issue 20): every documented range works or is refused with an error
//! naming the key; no NaN or out-of-run time is accepted; a CPG that does not oscillate reports
//! no frequency; scenario names cannot leave `runs/`; seeds take the whole u64 range; a closed or
//! full stdout ends the CLI quietly; an unusable decoder cache is said once.

use std::path::Path;
use std::process::{Command, Output, Stdio};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_scpg"))
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// `scpg validate` of the empty scenario (the defaults) with these overrides.
fn validate(sets: &[&str]) -> Output {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("empty.toml");
    std::fs::write(&f, "").unwrap();
    let mut c = bin();
    c.arg("validate").arg(&f);
    for s in sets {
        c.args(["--set", s]);
    }
    c.output().unwrap()
}

/// Asserts a scenario error (exit 2) naming `key`, without a panic.
fn refused(sets: &[&str], key: &str) -> String {
    let o = validate(sets);
    let t = text(&o);
    assert_eq!(o.status.code(), Some(2), "{sets:?}: {t}");
    assert!(t.contains(&format!("key `{key}`")), "{sets:?}: {t}");
    assert!(!t.contains("panicked"), "{t}");
    t
}

/// A short isolated maths run (no plots) into a temporary folder; returns the summary.
fn run_summary(sets: &[&str]) -> serde_json::Value {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let mut c = bin();
    c.args(["run", "i1_limit_cycle", "--quiet", "--out"])
        .arg(&out);
    for s in [
        "cpg.model=maths",
        "output.plots=false",
        "output.animation=false",
    ]
    .iter()
    .chain(sets)
    {
        c.args(["--set", s]);
    }
    let o = c.output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap()
}

#[test]
fn a_network_too_large_for_memory_is_refused_naming_the_key() {
    // 100 000 neurons per ensemble (documented maximum): before, a 160 GB allocation panicked in
    // faer after 28 s of build. Now the estimate refuses it at once, before any allocation.
    let t0 = std::time::Instant::now();
    let t = refused(
        &["cpg.model=spiking", "cpg.neurons_per_ensemble=100000"],
        "cpg.neurons_per_ensemble",
    );
    assert!(
        t.contains("= 100000") && t.contains("GiB") && t.contains("available"),
        "{t}"
    );
    let t = refused(
        &["sweep.neurons_per_ensemble=[100, 100000]"],
        "sweep.neurons_per_ensemble[1]",
    );
    assert!(t.contains("GiB"), "{t}");
    // `run` refuses it the same way (exit 2), without building anything
    let dir = tempfile::tempdir().unwrap();
    let o = bin()
        .args(["run", "i1_limit_cycle", "--quiet", "--set"])
        .arg("cpg.neurons_per_ensemble=100000")
        .arg("--out")
        .arg(dir.path().join("run"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(
        text(&o).contains("cpg.neurons_per_ensemble"),
        "{}",
        text(&o)
    );
    assert!(t0.elapsed().as_secs_f64() < 10.0, "{:?}", t0.elapsed());
}

#[test]
fn every_float_key_refuses_nan_and_infinities() {
    let keys = [
        "duration_s",
        "dt_s",
        "cpg.initial_radius",
        "drive.left",
        "drive.right",
        "body.initial_heading_deg",
        "body.initial_position_m[0]",
        "water.current_mps[1]",
        "control.cf_per_rad",
        "control.target_heading_deg",
        "control.window_s",
        "control.start_s",
        "analysis.from_s",
        "analysis.heading_from_s",
        "analysis.heading_window_s",
        "analysis.phase_settle_s",
        "output.sample_dt_s",
        "output.gif_fps",
        "output.gif_speed",
        "output.snapshot_interval_s",
        "output.snapshot_start_s",
        "output.raster_window_s",
        "cpg.params.alpha",
    ];
    for key in keys {
        for v in ["nan", "inf", "-inf"] {
            let set = match key.split_once('[') {
                Some((k, "0]")) => format!("{k}=[{v}, 0]"),
                Some((k, _)) => format!("{k}=[0, {v}]"),
                None => format!("{key}={v}"),
            };
            refused(&[&set], key);
        }
    }
    for (set, key) in [
        (
            "drive.schedule=[{t_s=nan, left=1, right=1}]",
            "drive.schedule[0].t_s",
        ),
        (
            "drive.schedule=[{t_s=1, left=inf, right=1}]",
            "drive.schedule[0].left",
        ),
        (
            "perturbation=[{oscillator=0, start_s=1, end_s=nan, value=[0,0,0,0]}]",
            "perturbation[0].end_s",
        ),
        (
            "water.zones=[{min_m=[0,0], max_m=[inf,1], velocity_mps=[0,0]}]",
            "water.zones[0].max_m[0]",
        ),
    ] {
        refused(&[set], key);
    }
}

#[test]
fn times_beyond_the_run_are_refused_naming_the_key_and_range() {
    // analysis.from_s near the end: before, accepted and silently replaced by half the run
    let t = refused(&["analysis.from_s=9.5"], "analysis.from_s");
    assert!(t.contains("= 9]") && t.contains("negative"), "{t}");
    let t = refused(&["analysis.heading_from_s=11"], "analysis.heading_from_s");
    assert!(t.contains("duration_s = 10"), "{t}");
    // a sample interval longer than the run gave a header-only CSV marked complete
    let t = refused(
        &["duration_s=0.5", "output.sample_dt_s=0.8"],
        "output.sample_dt_s",
    );
    assert!(t.contains("0.5"), "{t}");
    refused(&["output.snapshot_start_s=10.5"], "output.snapshot_start_s");
    // the edges are accepted: the last second, the end, one sample
    for ok in [
        &["analysis.from_s=9"][..],
        &["analysis.heading_from_s=10"],
        &["duration_s=0.5", "output.sample_dt_s=0.5"],
    ] {
        let o = validate(ok);
        assert!(o.status.success(), "{ok:?}: {}", text(&o));
    }
}

#[test]
fn analysis_from_s_is_honoured_up_to_the_last_second() {
    // 3 s run, window from 2 s (= duration − 1 s): before, replaced by half the run (1.5 s).
    let s = run_summary(&["duration_s=3", "analysis.from_s=2"]);
    assert_eq!(s["analysis_window_s"][0], 2.0, "{}", s["analysis_window_s"]);
    // a run shorter than 2 s keeps half of it: 0.5 s run, window from 0.25 s
    let t = refused(
        &["duration_s=0.5", "analysis.from_s=0.3"],
        "analysis.from_s",
    );
    assert!(t.contains("= 0.25]"), "{t}");
}

#[test]
fn a_cpg_that_does_not_oscillate_reports_no_frequency_and_says_why() {
    // Drives 0/0 are below d_low: before, frequency_hz was reported (the transient's 0.11 Hz).
    let s = run_summary(&["drive.left=0", "drive.right=0", "duration_s=6"]);
    assert!(s["frequency_hz"].is_null(), "{}", s["frequency_hz"]);
    assert!(s["gait"].is_null());
    let note = s["gait_note"].as_str().expect("gait_note");
    assert!(note.contains("does not oscillate"), "{note}");
    // an oscillating one has its frequency and no note
    let s = run_summary(&["duration_s=6"]);
    assert!(s["frequency_hz"].as_f64().unwrap() > 0.5);
    assert!(s["gait_note"].is_null());
}

#[test]
fn scenario_names_are_safe_file_names() {
    let long = format!("name=\"{}\"", "a".repeat(101));
    for bad in [
        "name=\"../../x\"",
        "name=\"/tmp/x\"",
        "name=\"a\\nb\"",
        "name=\".hidden\"",
        "name=\"-rf\"",
        "name=\"a/b\"",
        &long,
    ] {
        let t = refused(&[bad], "name");
        assert!(t.contains("A-Z a-z 0-9 _ . -"), "{t}");
    }
    let o = validate(&["name=\"run_1.v-2\""]);
    assert!(o.status.success(), "{}", text(&o));
    // A file name outside the alphabet gives a cleaned default name, inside runs/.
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("my run (1).toml"), "duration_s = 0.05\n").unwrap();
    let o = bin()
        .current_dir(dir.path())
        .args([
            "run",
            "my run (1).toml",
            "--quiet",
            "--set",
            "output.plots=false",
            "--set",
            "output.animation=false",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let runs: Vec<String> = std::fs::read_dir(dir.path().join("runs"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(
        runs.len() == 1 && runs[0].starts_with("my_run__1_-"),
        "{runs:?}"
    );
}

#[test]
fn seeds_take_the_whole_u64_range() {
    let max = u64::MAX.to_string();
    // --set and the file: an integer up to 2^63 - 1, a string of digits for any u64
    for set in [
        format!("seed={max}"),
        format!("seed=\"{max}\""),
        "seed=9223372036854775807".to_string(),
        "seed=\"9223372036854775808\"".to_string(),
    ] {
        let o = validate(&[&set]);
        assert!(o.status.success(), "{set}: {}", text(&o));
    }
    for bad in [
        "seed=-1",
        "seed=\"12x\"",
        "seed=\"18446744073709551616\"",
        "seed=1.5",
    ] {
        refused(&[bad], "seed");
    }
    // --seed: a run records the seed, and its resolved scenario.toml loads again with it
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let o = bin()
        .args(["run", "i1_limit_cycle", "--quiet", "--seed", &max])
        .args(["--set", "cpg.model=maths", "--set", "duration_s=0.2"])
        .args(["--set", "analysis.from_s=-1"])
        .args([
            "--set",
            "output.plots=false",
            "--set",
            "output.animation=false",
        ])
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let summary = std::fs::read_to_string(out.join("summary.json")).unwrap();
    assert!(summary.contains(&format!("\"seed\": {max}")), "{summary}");
    let resolved = std::fs::read_to_string(out.join("scenario.toml")).unwrap();
    assert!(
        resolved.contains(&format!("seed = \"{max}\"")),
        "{resolved}"
    );
    let o = bin()
        .arg("validate")
        .arg(out.join("scenario.toml"))
        .arg("--verbose")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains(&format!("seed = \"{max}\"")));
}

/// Runs the CLI with `args` and stdout connected to a pipe whose read end is already closed.
fn with_closed_stdout(args: &[&str]) -> Output {
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    let child = bin()
        .args(args)
        .stdout(writer)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    child.wait_with_output().unwrap()
}

#[test]
fn a_closed_pipe_ends_the_cli_quietly_with_status_141() {
    for args in [
        &["list"][..],
        &["validate", "i1_limit_cycle", "--verbose"],
        &["map", "--backend", "spinnaker", "--neurons", "40"],
    ] {
        let o = with_closed_stdout(args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!err.contains("panicked"), "{args:?}: {err}");
        assert_eq!(o.status.code(), Some(141), "{args:?}: {err}");
        assert!(err.is_empty(), "{args:?}: quiet, got {err}");
    }
    // the shell's view: `scpg list | head -1` prints one line, no backtrace
    let o = Command::new("sh")
        .arg("-c")
        .arg(format!(
            "'{}' list | head -c 1 >/dev/null",
            env!("CARGO_BIN_EXE_scpg")
        ))
        .output()
        .unwrap();
    assert!(!text(&o).contains("panicked"), "{}", text(&o));
}

#[test]
fn a_full_stdout_is_an_error_naming_standard_output() {
    if !Path::new("/dev/full").exists() {
        eprintln!("no /dev/full on this machine: nothing to check");
        return;
    }
    for args in [&["list"][..], &["validate", "i1_limit_cycle"]] {
        let full = std::fs::OpenOptions::new()
            .write(true)
            .open("/dev/full")
            .unwrap();
        let o = bin()
            .args(args)
            .stdout(full)
            .stderr(Stdio::piped())
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!err.contains("panicked"), "{args:?}: {err}");
        assert_eq!(o.status.code(), Some(1), "{args:?}: {err}");
        assert!(err.contains("error: writing to standard output"), "{err}");
    }
}

#[test]
fn an_unusable_decoder_cache_is_said_once() {
    // The cache location is a file: every write fails. Before: silently cold, every run.
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("not-a-directory");
    std::fs::write(&file, "x").unwrap();
    let o = bin()
        .env_remove("SCPG_NO_DECODER_CACHE")
        .env("SCPG_DECODER_CACHE_DIR", &file)
        .args(["run", "i1_limit_cycle", "--quiet"])
        .args([
            "--set",
            "cpg.neurons_per_ensemble=20",
            "--set",
            "duration_s=0.1",
        ])
        .args(["--set", "analysis.from_s=-1"])
        .args([
            "--set",
            "output.plots=false",
            "--set",
            "output.animation=false",
        ])
        .arg("--out")
        .arg(dir.path().join("run"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(
        err.matches("decoder cache").count(),
        1,
        "once per process: {err}"
    );
    assert!(
        err.contains("not usable") && err.contains(&file.display().to_string()),
        "{err}"
    );
}
