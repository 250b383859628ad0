//! `scpg sweep` end to end: the local pool killed mid-way and resumed (only the missing tasks
//! run again, every task equal to the same scenario run alone), a failing task among good ones,
//! bad sweep files, the shipped sweep files, and a real single-node Slurm (`sbatch --array`,
//! `scancel`, resume) when the test command has started one (`SCPG_TEST_SLURM=1`).

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn scpg() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_scpg"));
    c.current_dir(env!("CARGO_MANIFEST_DIR")).arg("sweep");
    c
}

fn ok(o: &Output) -> String {
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(o.status.success(), "{}: {text}", o.status);
    text
}

/// A sweep of 6 closed-loop maths-CPG tasks of `duration_s` each (about 1.5 s each at 120 s).
fn maths_sweep(dir: &Path, duration_s: f64) -> PathBuf {
    let f = dir.join("grid.toml");
    std::fs::write(
        &f,
        format!(
            r#"description = "test grid"
scenario = "s3_speed_direction"
metrics = ["forward_speed_mps", "turn_rate_deg_s", "frequency_hz"]
[set]
duration_s = {duration_s:?}
drive.schedule = []
cpg.model = "maths"
output = {{ plots = false, animation = false, sample_dt_s = 0.1 }}
[axes]
drive.left = [2.0, 3.0]
drive.right = {{ start = 2.0, stop = 4.0, step = 1.0 }}
[slurm]
time = "00:05:00"
mem = "500M"
"#
        ),
    )
    .unwrap();
    f
}

fn plan(out: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(out.join("sweep.json")).unwrap()).unwrap()
}

fn ids(out: &Path) -> Vec<String> {
    plan(out)["tasks"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t["id"].as_str().unwrap().to_string())
        .collect()
}

fn summary(p: &Path) -> Option<Value> {
    serde_json::from_str(&std::fs::read_to_string(p.join("summary.json")).ok()?).ok()
}

fn complete(out: &Path, id: &str) -> bool {
    summary(&out.join("tasks").join(id)).is_some_and(|s| s["complete"] == true)
}

/// The summary without what depends on the wall clock.
fn comparable(mut s: Value) -> Value {
    for k in ["build_s", "run_s", "realtime_factor", "backend_report"] {
        s.as_object_mut().unwrap().remove(k);
    }
    s
}

fn wait_until(what: &str, limit: Duration, mut f: impl FnMut() -> bool) {
    let t0 = Instant::now();
    while !f() {
        assert!(t0.elapsed() < limit, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn kill(sig: &str, pid: u32) {
    let _ = Command::new("kill").args([sig, &pid.to_string()]).status();
}

fn children(pid: u32) -> Vec<u32> {
    let o = Command::new("pgrep")
        .args(["-P", &pid.to_string()])
        .output()
        .unwrap();
    String::from_utf8_lossy(&o.stdout)
        .lines()
        .filter_map(|l| l.trim().parse().ok())
        .collect()
}

/// Modification time of a task's summary (to show it was not rewritten).
fn mtime(out: &Path, id: &str) -> std::time::SystemTime {
    std::fs::metadata(out.join("tasks").join(id).join("summary.json"))
        .unwrap()
        .modified()
        .unwrap()
}

#[test]
fn local_sweep_stopped_killed_and_resumed_equals_single_runs() {
    let tmp = tempfile::tempdir().unwrap();
    let file = maths_sweep(tmp.path(), 120.0);
    let out = tmp.path().join("out");
    let start = || {
        scpg()
            .arg(&file)
            .args(["--jobs", "1", "--quiet", "--out"])
            .arg(&out)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };
    // 1. SIGTERM after the first task: the pool stops launching, the running worker stops
    //    after its step with its folder written (interrupted), exit status 130.
    let child = start();
    wait_until("sweep.json", Duration::from_secs(60), || {
        out.join("sweep.json").exists()
    });
    let ids = ids(&out);
    assert_eq!(ids.len(), 6);
    wait_until("a first finished task", Duration::from_secs(120), || {
        complete(&out, &ids[0])
    });
    kill("-TERM", child.id());
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(130), "{o:?}");
    let done1: Vec<&String> = ids.iter().filter(|id| complete(&out, id)).collect();
    assert!(!done1.is_empty() && done1.len() < 6, "{done1:?}");
    let status = ok(&scpg().arg("status").arg(&out).output().unwrap());
    assert!(
        status.contains(&format!("6 tasks: {} done, 0 failed", done1.len())),
        "{status}"
    );
    let stamps: Vec<_> = done1.iter().map(|id| mtime(&out, id)).collect();

    // 2. SIGKILL of the pool and its worker mid-way (a crashed node): the worker's folder is
    //    left `running`.
    let child = start();
    let n_before = done1.len();
    wait_until("one more finished task", Duration::from_secs(120), || {
        ids.iter().filter(|id| complete(&out, id)).count() > n_before
    });
    let workers = children(child.id());
    kill("-KILL", child.id());
    for w in workers {
        kill("-KILL", w);
    }
    let _ = child.wait_with_output();
    let done2: Vec<String> = ids
        .iter()
        .filter(|id| complete(&out, id))
        .cloned()
        .collect();
    assert!(done2.len() > n_before && done2.len() < 6, "{done2:?}");
    let stamps2: Vec<_> = done2.iter().map(|id| mtime(&out, id)).collect();

    // 3. Resume: only the missing tasks run; the finished folders are untouched.
    let o = start().wait_with_output().unwrap();
    let text = ok(&o);
    assert!(
        text.contains(&format!(
            "{} done now, {} finished before, 0 failed",
            6 - done2.len(),
            done2.len()
        )),
        "{text}"
    );
    for (id, t) in done1.iter().zip(&stamps) {
        assert_eq!(mtime(&out, id), *t, "task {id} was rerun");
    }
    for (id, t) in done2.iter().zip(&stamps2) {
        assert_eq!(mtime(&out, id), *t, "task {id} was rerun");
    }
    assert!(ids.iter().all(|id| complete(&out, id)));
    let csv = std::fs::read_to_string(out.join("results.csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(
        lines[0],
        "index,id,status,drive.left,drive.right,seed,forward_speed_mps,turn_rate_deg_s,frequency_hz,error"
    );
    assert_eq!(lines.len(), 7);
    assert!(lines[1..].iter().all(|l| l.contains(",done,")), "{csv}");
    assert_eq!(
        std::fs::read_to_string(out.join("results.jsonl"))
            .unwrap()
            .lines()
            .count(),
        6
    );

    // 4. Every task is the same bits as its scenario run alone with `scpg run`.
    for id in &ids {
        let task = out.join("tasks").join(id);
        let alone = tmp.path().join(format!("alone-{id}"));
        ok(&Command::new(env!("CARGO_BIN_EXE_scpg"))
            .arg("run")
            .arg(task.join("scenario.toml"))
            .arg("--quiet")
            .arg("--out")
            .arg(&alone)
            .output()
            .unwrap());
        assert_eq!(
            comparable(summary(&task).unwrap()),
            comparable(summary(&alone).unwrap()),
            "task {id}"
        );
        assert_eq!(
            std::fs::read(task.join("timeseries.csv")).unwrap(),
            std::fs::read(alone.join("timeseries.csv")).unwrap(),
            "task {id}"
        );
    }
    // 5. A rerun of a finished sweep runs nothing.
    let text = ok(&start().wait_with_output().unwrap());
    assert!(text.contains("0 done now, 6 finished before"), "{text}");
}

#[test]
fn a_failing_task_is_recorded_and_does_not_stop_the_others() {
    let tmp = tempfile::tempdir().unwrap();
    let f = tmp.path().join("fails.toml");
    // 5000 neurons per ensemble do not fit Loihi's cores: that task's build fails.
    std::fs::write(
        &f,
        r#"scenario = "i1_limit_cycle"
metrics = ["frequency_hz"]
set = { duration_s = 1.0, analysis.from_s = 0.5, cpg.backend = "loihi", output.plots = false }
[axes]
cpg.neurons_per_ensemble = [5000, 20]
seed = [1, 2]
"#,
    )
    .unwrap();
    let out = tmp.path().join("out");
    let o = scpg()
        .arg(&f)
        .arg("--quiet")
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    assert_eq!(o.status.code(), Some(1), "{text}");
    assert!(
        text.contains("2 done now, 0 finished before, 2 failed"),
        "{text}"
    );
    let rows: Vec<Value> = std::fs::read_to_string(out.join("results.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    for r in &rows {
        if r["values"]["cpg.neurons_per_ensemble"] == 5000 {
            assert_eq!(r["status"], "failed");
            let e = r["error"].as_str().unwrap();
            assert!(e.contains("exceeds the limit"), "{e}");
            assert!(r["metrics"]["frequency_hz"].is_null());
        } else {
            assert_eq!(r["status"], "done", "{r}");
        }
    }
}

#[test]
fn bad_sweep_files_fail_before_anything_runs() {
    let tmp = tempfile::tempdir().unwrap();
    let cases = [
        (
            "[axes]\ncpg.neurons_per_ensembl = [1]\n",
            "axis `cpg.neurons_per_ensembl` = 1: ",
        ),
        (
            "[axes]\ndrive.right = [3.0, -1.0]\n",
            "axis `drive.right` = -1.0: ",
        ),
        ("[axes]\nseed = []\n", "axis `seed`: no values"),
        ("[axes]\nseed = \"3..3\"\n", "axis `seed`: no values"),
    ];
    for (i, (body, want)) in cases.iter().enumerate() {
        let f = tmp.path().join(format!("bad{i}.toml"));
        std::fs::write(
            &f,
            format!("scenario = \"s3_speed_direction\"\nmetrics = [\"frequency_hz\"]\n{body}"),
        )
        .unwrap();
        let out = tmp.path().join(format!("out{i}"));
        let o = scpg().arg(&f).arg("--out").arg(&out).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(
            err.starts_with(&format!("error: {}: {want}", f.display())),
            "{err}"
        );
        assert!(!out.exists(), "a bad sweep made its folder");
    }
}

#[test]
fn shipped_sweep_files_are_valid() {
    for (f, n) in [
        ("i2_neuron_sweep", 25),
        ("s1_neuron_count", 25),
        ("s3_drive_grid", 50),
    ] {
        let path = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../sweeps")
            .join(format!("{f}.toml"));
        let out = tempfile::tempdir().unwrap();
        let text = ok(&scpg()
            .arg(&path)
            .arg("--dry-run")
            .arg("--out")
            .arg(out.path().join("x"))
            .output()
            .unwrap());
        assert!(text.contains(&format!(": {n} tasks (product of")), "{text}");
        assert_eq!(text.lines().count(), n + 1, "{text}");
    }
}

fn slurm_wanted() -> bool {
    std::env::var("SCPG_TEST_SLURM").is_ok_and(|v| v == "1")
}

fn squeue_empty(job: &str) -> bool {
    let o = Command::new("squeue")
        .args(["-h", "-r", "-j", job])
        .output()
        .unwrap();
    String::from_utf8_lossy(&o.stdout).trim().is_empty()
}

/// Against the real single-node Slurm that `scripts/slurm-local.sh start` runs (the test
/// command starts it and sets `SCPG_TEST_SLURM=1`): submit, cancel one array task, let the rest
/// finish, resume, and compare with the local engine.
#[test]
fn slurm_sweep_cancel_and_resume_equals_local() {
    if !slurm_wanted() {
        eprintln!(
            "skipped: SCPG_TEST_SLURM is not 1 (scripts/test.sh starts a local Slurm and sets it)"
        );
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let file = maths_sweep(tmp.path(), 200.0);
    let out = tmp.path().join("slurm");
    let text = ok(&scpg()
        .arg(&file)
        .args(["--engine", "slurm", "--jobs", "1", "--out"])
        .arg(&out)
        .output()
        .unwrap());
    let job = text
        .split("submitted array job ")
        .nth(1)
        .and_then(|t| t.split_whitespace().next())
        .unwrap_or_else(|| panic!("{text}"))
        .to_string();
    let script = std::fs::read_to_string(out.join("sweep.sbatch")).unwrap();
    assert!(script.contains("#SBATCH --array=0-5%1"), "{script}");
    assert!(script.contains("TASKS=(0 1 2 3 4 5)\n"), "{script}");
    assert!(script.contains("#SBATCH --mem=500M"), "{script}");
    assert!(
        script.contains("--task \"${TASKS[$SLURM_ARRAY_TASK_ID]}\""),
        "{script}"
    );
    let ids = ids(&out);
    // One at a time (%1): cancel task 1 while it runs (its worker gets SIGTERM and writes an
    // interrupted folder) and task 5 while it waits.
    wait_until(
        "task 1 running under Slurm",
        Duration::from_secs(240),
        || {
            out.join("tasks")
                .join(&ids[1])
                .join("summary.json")
                .exists()
        },
    );
    ok(&Command::new("scancel")
        .arg(format!("{job}_1"))
        .arg(format!("{job}_5"))
        .output()
        .unwrap());
    let status = ok(&scpg().arg("status").arg(&out).output().unwrap());
    assert!(status.contains(&format!("slurm jobs {job}:")), "{status}");
    wait_until(
        "the array to leave the queue",
        Duration::from_secs(300),
        || squeue_empty(&job),
    );
    let text = ok(&scpg().arg("collect").arg(&out).output().unwrap());
    let missing: Vec<usize> = (0..6).filter(|&i| !complete(&out, &ids[i])).collect();
    // Task 1 may have finished just before the cancel reached it; task 5 never started.
    assert!(missing == [1, 5] || missing == [5], "{missing:?} {text}");
    assert!(
        text.contains(&format!("6 tasks: {} done, 0 failed", 6 - missing.len())),
        "{text}"
    );
    if missing.len() == 2 {
        let s = summary(&out.join("tasks").join(&ids[1])).unwrap();
        assert_eq!(s["stop_reason"], "interrupted", "{s}");
        let status = ok(&scpg().arg("status").arg(&out).output().unwrap());
        assert!(status.contains("incomplete: task 1"), "{status}");
    }
    // Each array task's log is where the script says.
    assert!(out.join("logs").join(format!("slurm-{job}_0.log")).exists());
    // Resume: only the missing tasks are submitted; --wait collects.
    let text = ok(&scpg()
        .arg(&file)
        .args(["--engine", "slurm", "--wait", "--quiet", "--out"])
        .arg(&out)
        .output()
        .unwrap());
    assert!(
        text.contains(&format!(
            "({} tasks; {} finished before)",
            missing.len(),
            6 - missing.len()
        )),
        "{text}"
    );
    assert!(text.contains("6 tasks: 6 done, 0 failed"), "{text}");
    let script = std::fs::read_to_string(out.join("sweep.sbatch")).unwrap();
    // Array indices 0.. map to the missing tasks.
    let list = missing
        .iter()
        .map(|i| i.to_string())
        .collect::<Vec<_>>()
        .join(" ");
    assert!(
        script.contains(&format!("#SBATCH --array=0-{}\n", missing.len() - 1)),
        "{script}"
    );
    assert!(script.contains(&format!("TASKS=({list})\n")), "{script}");
    // The same sweep on the local engine: the same table, bit for bit (but the status column).
    let local = tmp.path().join("local");
    ok(&scpg()
        .arg(&file)
        .args(["--quiet", "--out"])
        .arg(&local)
        .output()
        .unwrap());
    assert_eq!(
        std::fs::read_to_string(out.join("results.csv")).unwrap(),
        std::fs::read_to_string(local.join("results.csv")).unwrap()
    );
}

fn run_summary(dir: &Path, args: &[&str]) -> Value {
    let out = dir.join(args.join("_").replace(['/', '=', '.', '[', ']'], "-"));
    ok(&Command::new(env!("CARGO_BIN_EXE_scpg"))
        .arg("run")
        .args(args)
        .args(["--quiet", "--set", "output.plots=false", "--out"])
        .arg(&out)
        .output()
        .unwrap());
    summary(&out).unwrap()
}

/// `analysis.maths_reference`: the maths model against itself is exact, and a spiking run's
/// comparison is the `[sweep]` entry of the same count (the same run, the same bits).
#[test]
fn maths_reference_is_exact_for_maths_and_equals_the_sweep_entry() {
    let tmp = tempfile::tempdir().unwrap();
    let s = run_summary(
        tmp.path(),
        &[
            "i2_neuron_sweep",
            "--set",
            "cpg.model=maths",
            "--set",
            "sweep.neurons_per_ensemble=[]",
            "--set",
            "analysis.maths_reference=true",
        ],
    );
    assert_eq!(
        s["maths_reference"]["nrmse"], 0.0,
        "{}",
        s["maths_reference"]
    );
    let s = run_summary(
        tmp.path(),
        &[
            "i2_neuron_sweep",
            "--set",
            "duration_s=4.0",
            "--set",
            "analysis.from_s=2.0",
            "--set",
            "cpg.neurons_per_ensemble=100",
            "--set",
            "sweep.neurons_per_ensemble=[100]",
            "--set",
            "analysis.maths_reference=true",
        ],
    );
    let m = &s["maths_reference"];
    let e = &s["sweep"][0];
    assert!(m["nrmse"].as_f64().unwrap() > 0.0, "{m}");
    assert_eq!(m["nrmse"], e["nrmse"], "{m} {e}");
    assert_eq!(
        m["high_freq_power_fraction"], e["high_freq_power_fraction"],
        "{m} {e}"
    );
    assert!(s["complete"] == true);
}
