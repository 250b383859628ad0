//! Reliability of a run folder: a run never says `complete: true` with missing data (sub-runs
//! stopped, a full disk), a killed or signalled run is recognisable (the `running` summary,
//! SIGTERM like SIGINT, a second signal leaves no temporary file, a cold build stops within a
//! second), and errors about `--out` name the path. Signal tests send real signals to a child
//! process of the built binary.

use scpg::sim::{Progress, StopReason};
use scpg::Scenario;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// The tests that time a child process run one at a time (CI has 2 cores).
static TIMED: Mutex<()> = Mutex::new(());

fn timed() -> std::sync::MutexGuard<'static, ()> {
    TIMED
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_scpg"))
}

fn scenario(name: &str, set: &[&str]) -> Scenario {
    let text = scpg::builtin::get(name).expect("built-in scenario");
    let set: Vec<String> = set.iter().map(|s| s.to_string()).collect();
    Scenario::from_toml_str(text, &format!("scenarios/{name}.toml"), &set).expect("valid")
}

fn summary(dir: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join("summary.json")).expect("summary.json");
    serde_json::from_str(&text).expect("summary.json parses")
}

/// Files of `dir` whose name ends in `.tmp`.
fn temporary_files(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .map(|d| {
            d.filter_map(|e| e.ok())
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| n.ends_with(".tmp"))
                .collect()
        })
        .unwrap_or_default()
}

/// Sets `stop` when the `n`-th "simulate" phase begins (`at_end = false`) or ends.
struct StopAt<'a> {
    stop: &'a AtomicBool,
    n: usize,
    at_end: bool,
    seen_begin: usize,
    seen_end: usize,
    phase: String,
}

impl<'a> StopAt<'a> {
    fn new(stop: &'a AtomicBool, n: usize, at_end: bool) -> Self {
        StopAt {
            stop,
            n,
            at_end,
            seen_begin: 0,
            seen_end: 0,
            phase: String::new(),
        }
    }
}

impl Progress for StopAt<'_> {
    fn begin(&mut self, phase: &str, _: u64) {
        self.phase = phase.to_string();
        if phase == "simulate" {
            self.seen_begin += 1;
            if !self.at_end && self.seen_begin == self.n {
                self.stop.store(true, Ordering::SeqCst);
            }
        }
    }
    fn update(&mut self, _: u64, _: Option<f64>) {}
    fn end(&mut self) {
        if self.phase == "simulate" {
            self.seen_end += 1;
            if self.at_end && self.seen_end == self.n {
                self.stop.store(true, Ordering::SeqCst);
            }
        }
        self.phase.clear();
    }
}

#[test]
fn an_interrupted_sweep_run_makes_the_run_incomplete() {
    // The main run finishes; the stop flag is set as the first sweep point starts.
    let scn = scenario(
        "i2_neuron_sweep",
        &[
            "cpg.model=maths",
            "duration_s=2",
            "analysis.from_s=1",
            "sweep.neurons_per_ensemble=[10, 20, 30]",
            "output.plots=false",
        ],
    );
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let stop = AtomicBool::new(false);
    let report = scpg::app::execute(&scn, "t", &out, &stop, &mut StopAt::new(&stop, 2, false))
        .expect("the run folder is written");
    assert!(report.outcome.complete, "the main run itself finished");
    assert!(!report.summary.complete);
    assert_eq!(report.summary.stop_reason, StopReason::Interrupted);
    assert!(
        report.summary.sweep.is_empty(),
        "no entry for the unfinished point"
    );
    let s = summary(&out);
    assert_eq!(s["complete"], false);
    assert_eq!(s["stop_reason"], "interrupted");
}

#[test]
fn an_interrupted_reference_run_makes_the_run_incomplete() {
    // The perturbed run finishes; the stop flag is set as it ends, before the reference run.
    let scn = scenario(
        "i3_perturbation",
        &["cpg.model=maths", "duration_s=6", "output.plots=false"],
    );
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let stop = AtomicBool::new(false);
    let report = scpg::app::execute(&scn, "t", &out, &stop, &mut StopAt::new(&stop, 1, true))
        .expect("the run folder is written");
    assert!(report.outcome.complete);
    assert!(!report.summary.complete);
    assert_eq!(report.summary.stop_reason, StopReason::Interrupted);
    assert!(
        report.summary.perturbation.is_none(),
        "not measured against a partial reference"
    );
    let s = summary(&out);
    assert_eq!(s["complete"], false);
    assert_eq!(s["stop_reason"], "interrupted");
}

#[test]
fn a_failed_sub_run_is_named_in_the_stop_reason() {
    let e = StopReason::SubRun {
        run: "reference run (unperturbed)".into(),
        reason: Box::new(StopReason::Error {
            part: scpg::sim::LoopPart::Cpg,
            step: 3,
            time_s: 0.002,
            message: "diverged".into(),
        }),
    };
    assert_eq!(
        e.to_string(),
        "error: reference run (unperturbed): cpg at step 3 (t = 0.002 s): diverged"
    );
    let w = StopReason::WriteFailed {
        file: "timeseries.csv".into(),
        message: "No space left on device (os error 28)".into(),
    };
    assert_eq!(
        serde_json::to_string(&w).unwrap(),
        "\"error: writing timeseries.csv: No space left on device (os error 28)\""
    );
    assert_eq!(
        serde_json::to_string(&StopReason::Running).unwrap(),
        "\"running\""
    );
}

/// A child process, killed if a test fails before it ends.
struct Killed(Child);

impl Drop for Killed {
    fn drop(&mut self) {
        if let Ok(None) = self.0.try_wait() {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
}

/// A child `scpg run` into `out`.
fn spawn(out: &Path, set: &[&str], env: &[(&str, &str)]) -> Child {
    let mut c = bin();
    c.args(["run", "--quiet"]);
    for s in set {
        c.args(["--set", s]);
    }
    c.arg("--out").arg(out);
    for (k, v) in env {
        c.env(k, v);
    }
    c.stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// A long maths closed loop (s2), every step sampled: big time series to write.
fn long_run(duration_s: &str) -> Vec<String> {
    vec![
        "s2_straight".into(),
        "cpg.model=maths".into(),
        format!("duration_s={duration_s}"),
        "output.sample_dt_s=0.001".into(),
        "output.plots=false".into(),
        "output.animation=false".into(),
    ]
}

fn spawn_scenario(out: &Path, args: &[String], env: &[(&str, &str)]) -> Child {
    let mut c = bin();
    c.args(["run", "--quiet", &args[0]]);
    for s in &args[1..] {
        c.args(["--set", s]);
    }
    c.arg("--out").arg(out);
    for (k, v) in env {
        c.env(k, v);
    }
    c.stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// Waits (up to 60 s) for the child's `running` summary: the run has started.
fn wait_for_running_summary(child: &mut Child, out: &Path) -> serde_json::Value {
    let t0 = Instant::now();
    loop {
        if let Ok(text) = std::fs::read_to_string(out.join("summary.json")) {
            return serde_json::from_str(&text).expect("the running summary parses");
        }
        if let Some(st) = child.try_wait().unwrap() {
            panic!("the run ended ({st}) before writing a summary");
        }
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "no summary.json after 60 s (the running summary is written when the run starts)"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
}

fn signal(child: &Child, sig: &str) {
    let k = Command::new("kill")
        .args([&format!("-{sig}"), &child.id().to_string()])
        .status()
        .unwrap();
    assert!(k.success(), "kill -{sig}");
}

/// The child's exit status, waiting at most `limit`.
fn wait_at_most(child: &mut Child, limit: Duration) -> Option<ExitStatus> {
    let t0 = Instant::now();
    while t0.elapsed() < limit {
        if let Some(st) = child.try_wait().unwrap() {
            return Some(st);
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    None
}

fn stderr_of(child: &mut Child) -> String {
    use std::io::Read;
    let mut s = String::new();
    if let Some(mut e) = child.stderr.take() {
        let _ = e.read_to_string(&mut s);
    }
    s
}

#[test]
fn sigterm_stops_the_run_like_ctrl_c_and_the_folder_says_running_before() {
    let _t = timed();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let mut guard = Killed(spawn(
        &out,
        &[
            "cpg.model=maths",
            "duration_s=3000",
            "output.plots=false",
            "output.animation=false",
        ],
        &[],
    ));
    let child = &mut guard.0;
    let running = wait_for_running_summary(child, &out);
    assert_eq!(running["complete"], false);
    assert_eq!(running["stop_reason"], "running");
    std::thread::sleep(Duration::from_millis(300));
    signal(child, "TERM");
    let st = wait_at_most(child, Duration::from_secs(60)).expect("the run stops");
    let err = stderr_of(child);
    assert_eq!(st.code(), Some(130), "{st}: {err}");
    let s = summary(&out);
    assert_eq!(s["complete"], false);
    assert_eq!(s["stop_reason"], "interrupted");
    assert!(
        out.join("timeseries.csv").exists(),
        "what was recorded is written"
    );
    assert!(temporary_files(&out).is_empty());
}

#[test]
fn a_second_signal_exits_at_once_and_leaves_a_consistent_folder() {
    let _t = timed();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let mut guard = Killed(spawn_scenario(&out, &long_run("3000"), &[]));
    let child = &mut guard.0;
    wait_for_running_summary(child, &out);
    // Long enough for a big record, so the second signal lands while it is being written.
    std::thread::sleep(Duration::from_millis(1500));
    signal(child, "INT");
    std::thread::sleep(Duration::from_millis(100));
    if child.try_wait().unwrap().is_none() {
        signal(child, "INT");
    }
    let st = wait_at_most(child, Duration::from_secs(5)).expect("exits at once");
    let err = stderr_of(child);
    assert_eq!(st.code(), Some(130), "{st}: {err}");
    let s = summary(&out);
    assert_eq!(s["complete"], false, "{s}");
    let reason = s["stop_reason"].as_str().unwrap();
    assert!(reason == "running" || reason == "interrupted", "{reason}");
    assert!(
        temporary_files(&out).is_empty(),
        "{:?}",
        temporary_files(&out)
    );
    for f in s["files"].as_array().unwrap() {
        assert!(
            out.join(f.as_str().unwrap()).exists(),
            "{f} listed but absent"
        );
    }
}

#[test]
fn ctrl_c_during_a_cold_build_stops_within_a_second() {
    let _t = timed();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let cache = dir.path().join("cache");
    let mut guard = Killed(spawn_scenario(
        &out,
        &[
            "i1_limit_cycle".into(),
            "cpg.model=spiking".into(),
            "cpg.neurons_per_ensemble=1000".into(),
            "duration_s=1".into(),
            "analysis.from_s=0".into(),
            "output.plots=false".into(),
        ],
        // An empty cache of its own: every decoder solve is computed (38 of 1000 neurons).
        &[("SCPG_DECODER_CACHE_DIR", cache.to_str().unwrap())],
    ));
    let child = &mut guard.0;
    wait_for_running_summary(child, &out);
    std::thread::sleep(Duration::from_millis(200));
    let t0 = Instant::now();
    signal(child, "INT");
    let st = wait_at_most(child, Duration::from_secs(120)).expect("the run stops");
    let waited = t0.elapsed();
    let err = stderr_of(child);
    assert_eq!(st.code(), Some(130), "{st}: {err}");
    let s = summary(&out);
    assert_eq!(s["complete"], false);
    assert_eq!(s["stop_reason"], "interrupted");
    assert_eq!(s["simulated_s"].as_f64(), Some(0.0), "stopped in the build");
    assert!(
        waited < Duration::from_secs(1),
        "took {waited:?} to stop after Ctrl-C during the build"
    );
}

/// A tmpfs of `size` mounted at `dir` (unmounted on drop), or why not.
struct Mount(PathBuf);

impl Mount {
    fn tmpfs(dir: &Path, options: &str) -> Result<Self, String> {
        std::fs::create_dir_all(dir).map_err(|e| e.to_string())?;
        let o = Command::new("mount")
            .args(["-t", "tmpfs", "-o", options, "tmpfs"])
            .arg(dir)
            .output()
            .map_err(|e| format!("cannot run mount: {e}"))?;
        if o.status.success() {
            Ok(Mount(dir.to_path_buf()))
        } else {
            Err(String::from_utf8_lossy(&o.stderr).trim().to_string())
        }
    }
}

impl Drop for Mount {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
    }
}

#[test]
fn a_full_disk_makes_the_run_incomplete_naming_the_file() {
    let _t = timed();
    let dir = tempfile::tempdir().unwrap();
    let mnt = match Mount::tmpfs(&dir.path().join("small"), "size=256k") {
        Ok(m) => m,
        Err(why) => {
            eprintln!("skipped: cannot mount a small tmpfs here ({why}); a_write_to_a_full_device_removes_its_temporary_file covers the write path");
            return;
        }
    };
    let out = mnt.0.join("run");
    let o = bin()
        .args(["run", "--quiet", "s2_straight"])
        .args(
            long_run("5")
                .iter()
                .skip(1)
                .flat_map(|s| ["--set", s.as_str()]),
        )
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("timeseries.csv"), "{err}");
    let s = summary(&out);
    assert_eq!(s["complete"], false, "{s}");
    let reason = s["stop_reason"].as_str().unwrap();
    assert!(
        reason.starts_with("error: writing timeseries.csv: "),
        "{reason}"
    );
    let files: Vec<&str> = s["files"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f.as_str().unwrap())
        .collect();
    assert_eq!(files, ["scenario.toml", "summary.json"]);
    assert!(!out.join("timeseries.csv").exists());
    assert!(
        temporary_files(&out).is_empty(),
        "{:?}",
        temporary_files(&out)
    );
}

#[test]
fn a_write_to_a_full_device_removes_its_temporary_file() {
    let full = Path::new("/dev/full");
    if !full.exists() {
        eprintln!("skipped: no /dev/full on this system");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("timeseries.csv");
    // The temporary name write_atomic uses, pointing at a device that is always full.
    let tmp = dir.path().join(".timeseries.csv.tmp");
    std::os::unix::fs::symlink(full, &tmp).unwrap();
    let e = scpg::output::write_bytes(&path, &vec![b'x'; 1 << 20]).expect_err("a full device");
    let named = e
        .downcast_ref::<scpg::output::FileWrite>()
        .expect("the error names the file");
    assert_eq!(named.0, path);
    assert!(format!("{e:#}").contains("timeseries.csv"), "{e:#}");
    assert!(!path.exists());
    assert!(
        tmp.symlink_metadata().is_err(),
        "temporary file left behind"
    );
}

#[test]
fn errors_about_out_name_the_path() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("a_file");
    std::fs::write(&file, "x").unwrap();
    let mut cases = vec![file.clone(), file.join("below")];
    let ro = Mount::tmpfs(&dir.path().join("ro"), "ro,size=64k");
    match &ro {
        Ok(m) => {
            cases.push(m.0.clone());
            cases.push(m.0.join("run"));
        }
        Err(why) => eprintln!("not-writable case skipped: cannot mount a read-only tmpfs ({why})"),
    }
    for out in cases {
        let o = bin()
            .args(["run", "s2_straight", "--quiet", "--set", "cpg.model=maths"])
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{}: {err}", out.display());
        assert!(
            err.contains(&out.display().to_string()),
            "--out {}: {err}",
            out.display()
        );
    }
}
