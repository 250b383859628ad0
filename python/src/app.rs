//! `scpg._scpg.app`: the scpg app (the engine of `scpg run`) for the Python layer
//! (`python/scpg/app.py`).
//!
//! Scenarios are loaded by the CLI's own functions (`scpg::builtin::load` for a path or a
//! built-in name, `Scenario::from_toml_str` for a dict turned into TOML here, the overrides
//! as `key=value` arguments through `scpg::scenario::apply_override`), and run by
//! `scpg::app::execute` into the run folder: the same checks, messages, files and bits as
//! the CLI. The engine runs on a scoped worker thread with the GIL released; the calling
//! thread polls `Python::check_signals` every 50 ms. When a signal handler raises (Ctrl-C:
//! `KeyboardInterrupt`), the stop flag is set, the engine stops after its current step (or at
//! once in a build) and writes its partial record, and then that exception is raised, with the
//! run folder in its `run_dir` attribute.

use pyo3::exceptions::{PyFileExistsError, PyRuntimeError, PyValueError};
use pyo3::panic::PanicException;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};
use scpg::{app, builtin, Scenario, StopReason};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc, Mutex};
use std::time::{Duration, Instant};

pyo3::create_exception!(
    scpg,
    ScenarioError,
    PyValueError,
    "A scenario that cannot run: an unknown scenario name or file, bad TOML, an unknown key, a \
     value of the wrong type or out of range. The message is the CLI's (it names the file, the \
     key path and the allowed range); `file`, `key`, `value` and `allowed` hold those parts \
     where the error has them (else None)."
);

pyo3::create_exception!(
    scpg,
    RunError,
    PyRuntimeError,
    "A run that started and did not finish (a step failed, the build failed, a file could not \
     be written): the message has the summary's stop_reason; `run_dir` is the run folder and \
     `result` the RunResult of what it holds, where it has a summary."
);

/// How often the calling thread checks for signals (and redraws the progress line).
const POLL: Duration = Duration::from_millis(50);

/// The name a dict scenario goes by in errors, in the resolved scenario, and as its default
/// `name` (the file stem).
const DICT_FILE: &str = "dict";

/// `scpg::ScenarioError` as `scpg.ScenarioError`, with its parts as attributes.
fn scenario_error(py: Python<'_>, e: &scpg::ScenarioError) -> PyErr {
    // The CLI's message (without the trailing newline some parser messages end with).
    let err = ScenarioError::new_err(e.to_string().trim_end().to_string());
    let (file, key, value, allowed) = match e {
        scpg::ScenarioError::Io { file, .. } | scpg::ScenarioError::Syntax { file, .. } => {
            (Some(file.as_str()), None, None, None)
        }
        scpg::ScenarioError::Schema { file, key, .. } => {
            (Some(file.as_str()), Some(key.as_str()), None, None)
        }
        scpg::ScenarioError::OutOfRange {
            file,
            key,
            value,
            allowed,
        } => (
            Some(file.as_str()),
            Some(key.as_str()),
            Some(value.as_str()),
            Some(allowed.as_str()),
        ),
        scpg::ScenarioError::BadOverride { .. } => (None, None, None, None),
    };
    let v = err.value(py);
    // Setting attributes on a fresh exception instance cannot fail in practice; the message
    // carries everything anyway.
    let _ = v.setattr("file", file);
    let _ = v.setattr("key", key);
    let _ = v.setattr("value", value);
    let _ = v.setattr("allowed", allowed);
    err
}

/// A scenario error raised before the CLI's functions see the input (a dict that has no TOML
/// form), in the form of `ScenarioError::Schema`: `<file>: key `<key>`: <message>`.
fn schema_error(py: Python<'_>, file: &str, key: &str, message: &str) -> PyErr {
    scenario_error(
        py,
        &scpg::ScenarioError::Schema {
            file: file.to_string(),
            key: key.to_string(),
            message: message.to_string(),
        },
    )
}

/// A Python value as a TOML value: bool, int (one beyond TOML's i64 becomes its string of
/// digits, as the CLI's `--set` parser reads it), float (any, `nan` and `inf` included), str,
/// list or tuple (or anything with `tolist`, a numpy array), dict with str keys. `None` and
/// other types are errors naming `key` (the dotted path) and `file`.
fn to_toml(py: Python<'_>, obj: &Bound<'_, PyAny>, file: &str, key: &str) -> PyResult<toml::Value> {
    let bad = |what: String| schema_error(py, file, key, &what);
    if let Ok(b) = obj.extract::<bool>() {
        return Ok(toml::Value::Boolean(b));
    }
    if obj.is_instance_of::<PyInt>() {
        return Ok(match obj.extract::<i64>() {
            Ok(v) => toml::Value::Integer(v),
            Err(_) => toml::Value::String(obj.str()?.to_string()),
        });
    }
    if obj.is_instance_of::<PyFloat>() {
        return Ok(toml::Value::Float(obj.extract::<f64>()?));
    }
    if let Ok(s) = obj.cast::<PyString>() {
        return Ok(toml::Value::String(s.to_str()?.to_string()));
    }
    if let Ok(d) = obj.cast::<PyDict>() {
        return Ok(toml::Value::Table(to_table(py, d, file, key)?));
    }
    if obj.is_instance_of::<PyList>() || obj.is_instance_of::<PyTuple>() {
        let mut out = Vec::new();
        for (i, item) in obj.try_iter()?.enumerate() {
            out.push(to_toml(py, &item?, file, &format!("{key}[{i}]"))?);
        }
        return Ok(toml::Value::Array(out));
    }
    // numpy scalars and arrays: their Python value (a scalar, or nested lists)
    if obj.hasattr("tolist")? {
        let v = obj.call_method0("tolist")?;
        if !v.is(obj) {
            return to_toml(py, &v, file, key);
        }
    }
    // other integers and reals (`operator.index`, `float`)
    if obj.hasattr("__index__")? {
        return to_toml(py, &obj.call_method0("__index__")?, file, key);
    }
    if obj.hasattr("__float__")? {
        return Ok(toml::Value::Float(obj.extract::<f64>()?));
    }
    if obj.is_none() {
        return Err(bad(
            "None has no TOML form (leave the key out to get its default)".into(),
        ));
    }
    Err(bad(format!(
        "a value of type {} has no TOML form (allowed: bool, int, float, str, list, dict)",
        obj.get_type().name()?
    )))
}

/// A dict as a TOML table (keys must be str); `prefix` is the dotted path of the dict.
fn to_table(
    py: Python<'_>,
    d: &Bound<'_, PyDict>,
    file: &str,
    prefix: &str,
) -> PyResult<toml::Table> {
    let mut t = toml::Table::new();
    for (k, v) in d.iter() {
        let Ok(k) = k.cast::<PyString>() else {
            let path = if prefix.is_empty() {
                "(top level)"
            } else {
                prefix
            };
            return Err(schema_error(
                py,
                file,
                path,
                &format!("key {} is not a str", k.repr()?),
            ));
        };
        let k = k.to_str()?;
        let path = if prefix.is_empty() {
            k.to_string()
        } else {
            format!("{prefix}.{k}")
        };
        t.insert(k.to_string(), to_toml(py, &v, file, &path)?);
    }
    Ok(t)
}

/// The overrides as the CLI's `key.path=value` arguments: each value written as a TOML literal,
/// which `apply_override` parses back (so the types are what `--set` would give).
fn override_args(py: Python<'_>, overrides: Option<&Bound<'_, PyDict>>) -> PyResult<Vec<String>> {
    let Some(d) = overrides else {
        return Ok(Vec::new());
    };
    let mut out = Vec::new();
    for (k, v) in d.iter() {
        let Ok(k) = k.cast::<PyString>() else {
            return Err(ScenarioError::new_err(format!(
                "overrides: key {} is not a str (a dotted key path such as \"cpg.model\")",
                k.repr()?
            )));
        };
        let k = k.to_str()?;
        if k.contains('=') {
            return Err(ScenarioError::new_err(format!(
                "overrides: key `{k}` contains `=` (a dotted key path such as \"cpg.model\")"
            )));
        }
        let value = to_toml(py, &v, "overrides", k)?;
        out.push(format!("{k}={value}"));
    }
    Ok(out)
}

/// Load the scenario as the CLI does: `scenario` a str (a path, else a built-in name) or a dict
/// (the TOML structure, named [`DICT_FILE`]); `None` is the CLI's default scenario.
fn load(
    py: Python<'_>,
    scenario: Option<&Bound<'_, PyAny>>,
    overrides: Option<&Bound<'_, PyDict>>,
) -> PyResult<(Scenario, String)> {
    let set = override_args(py, overrides)?;
    let loaded = match scenario {
        None => builtin::load(builtin::DEFAULT, &set),
        Some(s) => {
            if let Ok(d) = s.cast::<PyDict>() {
                let table = to_table(py, d, DICT_FILE, "")?;
                let text = toml::to_string(&table).map_err(|e| {
                    schema_error(py, DICT_FILE, "(top level)", &format!("no TOML form: {e}"))
                })?;
                Scenario::from_toml_str(&text, DICT_FILE, &set).map(|s| (s, DICT_FILE.into()))
            } else if let Ok(p) = s.cast::<PyString>() {
                builtin::load(p.to_str()?, &set)
            } else {
                return Err(pyo3::exceptions::PyTypeError::new_err(format!(
                    "a scenario is a built-in name or a path (str) or a dict, not {}",
                    s.get_type().name()?
                )));
            }
        }
    };
    loaded.map_err(|e| scenario_error(py, &e))
}

/// The built-in scenarios, in `scpg list`'s order: (name, description, is the default).
#[pyfunction]
fn list_scenarios() -> Vec<(String, String, bool)> {
    builtin::SCENARIOS
        .iter()
        .map(|(name, text)| {
            let d = Scenario::from_toml_str(text, name, &[])
                .map(|s| s.description)
                .unwrap_or_else(|e| format!("(invalid: {e})"));
            (name.to_string(), d, *name == builtin::DEFAULT)
        })
        .collect()
}

/// The resolved scenario (every default filled in) as TOML, as `scpg validate --verbose`
/// prints it; with its name and the file it goes by.
#[pyfunction]
#[pyo3(signature = (scenario, overrides))]
fn resolve(
    py: Python<'_>,
    scenario: Option<&Bound<'_, PyAny>>,
    overrides: Option<&Bound<'_, PyDict>>,
) -> PyResult<(String, String, String)> {
    let (scn, file) = load(py, scenario, overrides)?;
    let text = scn
        .resolved_toml(&file)
        .map_err(|e| scenario_error(py, &e))?;
    Ok((scn.name, file, text))
}

/// What the progress line shows, shared by the engine thread and the calling thread.
#[derive(Default)]
struct ProgressState {
    phase: String,
    done: u64,
    total: u64,
    sim_time_s: Option<f64>,
    started: Option<Instant>,
    changed: bool,
}

/// The engine's progress sink: writes into the shared state only.
struct SharedProgress(Arc<Mutex<ProgressState>>);

fn lock(s: &Mutex<ProgressState>) -> std::sync::MutexGuard<'_, ProgressState> {
    s.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

impl scpg::Progress for SharedProgress {
    fn begin(&mut self, phase: &str, total: u64) {
        let mut s = lock(&self.0);
        s.phase = phase.to_string();
        s.total = total;
        s.done = 0;
        s.sim_time_s = None;
        s.started = Some(Instant::now());
        s.changed = true;
    }
    fn update(&mut self, done: u64, sim_time_s: Option<f64>) {
        let mut s = lock(&self.0);
        s.done = done;
        s.sim_time_s = sim_time_s;
        s.changed = true;
    }
    fn end(&mut self) {}
    fn sync_callback(&self) -> Option<scpg::sim::SyncProgress> {
        let state = self.0.clone();
        Some(Arc::new(move |done: u64, total: u64| {
            let mut s = lock(&state);
            s.phase = "decoders".into();
            s.done = done;
            s.total = total;
            s.sim_time_s = None;
            s.changed = true;
        }))
    }
}

/// The progress line: phase, percent, and the simulated time with the real-time factor (or
/// the units done).
fn progress_line(s: &ProgressState, duration_s: f64) -> String {
    let pct = (100 * s.done).checked_div(s.total).unwrap_or(0).min(100);
    match s.sim_time_s {
        Some(t) => {
            let wall = s
                .started
                .map_or(0.0, |t0| t0.elapsed().as_secs_f64())
                .max(1e-9);
            format!(
                "{:>9} {pct:>3}% t = {t:.2}/{duration_s:.2} s, {:.1}x real time",
                s.phase,
                t / wall
            )
        }
        None => format!("{:>9} {pct:>3}% {}/{}", s.phase, s.done, s.total),
    }
}

/// Write `text` to Python's `sys.stderr` (so notebooks show it too); errors are ignored.
fn write_stderr(py: Python<'_>, text: &str) {
    if let Ok(err) = py.import("sys").and_then(|sys| sys.getattr("stderr")) {
        let _ = err.call_method1("write", (text,));
        let _ = err.call_method0("flush");
    }
}

/// The run folder for `out`: the given one (new, or an existing empty folder, as `scpg run
/// --out`), or a new `scpg-runs/<name>-<UTC timestamp>` in the system's temporary folder.
fn run_dir(out: Option<PathBuf>, name: &str) -> PyResult<PathBuf> {
    if let Some(dir) = out {
        // The same checks and messages as app::execute's, raised as FileExistsError.
        if dir.exists() && !dir.is_dir() {
            return Err(PyFileExistsError::new_err(format!(
                "output folder {} exists and is not a folder",
                dir.display()
            )));
        }
        if dir.is_dir() && std::fs::read_dir(&dir).is_ok_and(|mut e| e.next().is_some()) {
            return Err(PyFileExistsError::new_err(format!(
                "output folder {} exists and is not empty",
                dir.display()
            )));
        }
        return Ok(dir);
    }
    let root = std::env::temp_dir().join("scpg-runs");
    std::fs::create_dir_all(&root).map_err(|e| {
        pyo3::exceptions::PyOSError::new_err(format!("creating {}: {e}", root.display()))
    })?;
    // Made here (create_dir fails on a folder that exists), so two runs never share one.
    loop {
        let dir = app::default_run_dir(&root, name);
        match std::fs::create_dir(&dir) {
            Ok(()) => return Ok(dir),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => {
                return Err(pyo3::exceptions::PyOSError::new_err(format!(
                    "creating output folder {}: {e}",
                    dir.display()
                )))
            }
        }
    }
}

/// Set `run_dir` on an exception when the folder holds a summary.
fn with_run_dir(py: Python<'_>, err: PyErr, dir: &Path) -> PyErr {
    if dir.join("summary.json").is_file() {
        let _ = err.value(py).setattr("run_dir", dir.display().to_string());
    }
    err
}

/// Run a scenario into its run folder with `scpg::app::execute`; returns the folder.
///
/// Raises `ScenarioError` for a scenario that cannot run, `FileExistsError` for an `out` that
/// is not new or empty, `RunError` for a run that stopped without finishing (its stop reason),
/// and whatever a signal handler raised during the run (Ctrl-C: `KeyboardInterrupt`) once the
/// partial record is written; `run_dir` on the exception names the folder where it has a
/// summary.
#[pyfunction]
#[pyo3(signature = (scenario, overrides, out, progress))]
fn run(
    py: Python<'_>,
    scenario: Option<&Bound<'_, PyAny>>,
    overrides: Option<&Bound<'_, PyDict>>,
    out: Option<PathBuf>,
    progress: bool,
) -> PyResult<String> {
    let (scn, file) = load(py, scenario, overrides)?;
    let dir = run_dir(out, &scn.name)?;
    let stop = AtomicBool::new(false);
    let state = Arc::new(Mutex::new(ProgressState::default()));
    let duration_s = scn.duration_s;

    let (result, raised) = py.detach(|| {
        std::thread::scope(|s| {
            let (done_tx, done_rx) = mpsc::channel::<()>();
            let worker = {
                let (scn, file, dir, stop) = (&scn, &file, &dir, &stop);
                let mut sink = SharedProgress(state.clone());
                s.spawn(move || {
                    let r = app::execute(scn, file, dir, stop, &mut sink);
                    let _ = done_tx.send(());
                    r
                })
            };
            let mut raised: Option<PyErr> = None;
            let mut shown = 0usize;
            let mut last_draw = Instant::now();
            loop {
                match done_rx.recv_timeout(POLL) {
                    Ok(()) | Err(mpsc::RecvTimeoutError::Disconnected) => break,
                    Err(mpsc::RecvTimeoutError::Timeout) => {}
                }
                Python::attach(|py| {
                    // After the first exception, further signals wait (their handlers run
                    // when control is back in Python): the partial record is being written.
                    if raised.is_none() {
                        if let Err(e) = py.check_signals() {
                            stop.store(true, Ordering::SeqCst);
                            raised = Some(e);
                        }
                    }
                    if progress && last_draw.elapsed() >= Duration::from_millis(200) {
                        last_draw = Instant::now();
                        let mut st = lock(&state);
                        if st.changed {
                            st.changed = false;
                            let line = progress_line(&st, duration_s);
                            drop(st);
                            let pad = shown.saturating_sub(line.chars().count());
                            write_stderr(py, &format!("\r{line}{}", " ".repeat(pad)));
                            shown = line.chars().count();
                        }
                    }
                });
            }
            if progress && shown > 0 {
                Python::attach(|py| write_stderr(py, &format!("\r{}\r", " ".repeat(shown))));
            }
            (worker.join(), raised)
        })
    });

    let report = match result {
        Ok(r) => r,
        Err(panic) => {
            let msg = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "a panic".into());
            return Err(with_run_dir(
                py,
                PanicException::new_err(format!("the scpg engine panicked: {msg}")),
                &dir,
            ));
        }
    };
    if let Some(e) = raised {
        return Err(with_run_dir(py, e, &dir));
    }
    let report = match report {
        Ok(r) => r,
        Err(e) => {
            let err = match e.downcast_ref::<scpg::ScenarioError>() {
                Some(se) => scenario_error(py, se),
                None => match e.downcast_ref::<scpg::SimError>() {
                    Some(scpg::SimError::Scenario(se)) => scenario_error(py, se),
                    _ => RunError::new_err(format!("{e:#}")),
                },
            };
            return Err(with_run_dir(py, err, &dir));
        }
    };
    match &report.summary.stop_reason {
        StopReason::Finished => Ok(report.dir.display().to_string()),
        StopReason::Interrupted => Err(with_run_dir(
            py,
            pyo3::exceptions::PyKeyboardInterrupt::new_err(
                "interrupted: the run folder holds what was recorded (complete = false)",
            ),
            &dir,
        )),
        reason => {
            let err = RunError::new_err(format!(
                "run stopped: {reason} (the run folder holds what was recorded)"
            ));
            let _ = err.value(py).setattr("stop_reason", reason.to_string());
            Err(with_run_dir(py, err, &dir))
        }
    }
}

/// Add the `app` submodule to `_scpg`.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    let sub = PyModule::new(py, "app")?;
    sub.add_function(wrap_pyfunction!(list_scenarios, &sub)?)?;
    sub.add_function(wrap_pyfunction!(resolve, &sub)?)?;
    sub.add_function(wrap_pyfunction!(run, &sub)?)?;
    sub.add("ScenarioError", py.get_type::<ScenarioError>())?;
    sub.add("RunError", py.get_type::<RunError>())?;
    sub.add("DEFAULT_SCENARIO", builtin::DEFAULT)?;
    m.add_submodule(&sub)?;
    Ok(())
}
