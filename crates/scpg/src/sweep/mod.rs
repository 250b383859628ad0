//! Parameter sweeps (`scpg sweep`): a sweep file (`sweeps/*.toml`, schema in `docs/sweeps.md`)
//! names a base scenario, overrides and axes over any scenario key; [`Plan::load`] expands the
//! axes (`product` or `zip`) into tasks, each an ordinary scenario whose run folder
//! `tasks/<id>` is named by a hash of its resolved scenario, so a rerun skips what finished.
//!
//! - [`Plan`]: the sweep file checked and expanded (every task's scenario resolved before
//!   anything runs; errors name the file, the axis and the value).
//! - [`task`]: one task run in this process, under a lock, and the state of a task's folder.
//! - [`local`]: the bounded pool of worker processes; [`slurm`]: the `sbatch --array` engine.
//! - [`collect`]: the results table (CSV, JSON lines) and [`plots`] its figures.

pub mod collect;
pub mod local;
pub mod plots;
pub mod slurm;
pub mod table;
pub mod task;

use crate::scenario::{Scenario, ScenarioError};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};
use thiserror::Error;

/// Most tasks one sweep may expand to.
pub const MAX_TASKS: usize = 100_000;

/// Errors of reading and expanding a sweep file; each names the file, and the axis and value
/// where one is at fault.
#[derive(Debug, Error)]
pub enum SweepError {
    /// The file could not be read.
    #[error("{file}: cannot read the sweep file: {source}")]
    Io {
        /// The sweep file.
        file: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// Not valid TOML, an unknown key, a wrong type.
    #[error("{file}: {message}")]
    Schema {
        /// The sweep file.
        file: String,
        /// What is wrong.
        message: String,
    },
    /// An axis is malformed (empty, a bad range).
    #[error("{file}: axis `{axis}`: {message}")]
    Axis {
        /// The sweep file.
        file: String,
        /// The axis key.
        axis: String,
        /// What is wrong, with what is allowed.
        message: String,
    },
    /// One value of an axis makes the base scenario invalid (unknown key, out of range).
    #[error("{file}: axis `{axis}` = {value}: {source}")]
    AxisValue {
        /// The sweep file.
        file: String,
        /// The axis key.
        axis: String,
        /// The value, as TOML.
        value: String,
        /// The scenario's error.
        source: Box<ScenarioError>,
    },
    /// The base scenario (with the sweep's `set` and `--set`) is invalid.
    #[error("{file}: base scenario `{scenario}`: {source}")]
    Base {
        /// The sweep file.
        file: String,
        /// The base scenario as named in the file.
        scenario: String,
        /// The scenario's error.
        source: Box<ScenarioError>,
    },
    /// A combination of values is invalid although each value alone is valid.
    #[error("{file}: task {index} ({values}): {source}")]
    Task {
        /// The sweep file.
        file: String,
        /// Index of the task.
        index: usize,
        /// Its axis values, `key = value, …`.
        values: String,
        /// The scenario's error.
        source: Box<ScenarioError>,
    },
}

/// How the axes combine.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// Every combination; the first axis varies slowest.
    #[default]
    Product,
    /// The i-th value of every axis together; all axes have the same length.
    Zip,
}

/// `[slurm]` of a sweep file: what each array task asks for (`scpg sweep`'s flags replace its
/// values; [`slurm::check_options`] checks them).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SlurmSection {
    /// Time limit per task (`sbatch --time`, e.g. `"00:30:00"`).
    pub time: String,
    /// Memory per task (`sbatch --mem`, e.g. `"2G"`).
    pub mem: String,
    /// CPUs per task (`sbatch --cpus-per-task`); the task runs that many threads.
    pub cpus_per_task: usize,
    /// Partition (`sbatch --partition`); empty: the cluster's default.
    pub partition: String,
    /// Most array tasks running at once (`--array=…%N`); 0: no limit.
    pub max_running: usize,
}

impl Default for SlurmSection {
    fn default() -> Self {
        SlurmSection {
            time: "01:00:00".into(),
            mem: "2G".into(),
            cpus_per_task: 1,
            partition: String::new(),
            max_running: 0,
        }
    }
}

/// A sweep file as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct SweepFile {
    #[serde(default)]
    name: String,
    #[serde(default)]
    description: String,
    scenario: String,
    #[serde(default)]
    mode: Mode,
    #[serde(default)]
    set: toml::Table,
    axes: toml::Table,
    metrics: Vec<String>,
    #[serde(default)]
    slurm: SlurmSection,
}

/// One axis: a scenario key and its values (also as recorded in `sweep.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Axis {
    /// Dotted scenario key (`drive.left`, `cpg.neurons_per_ensemble`, `seed`).
    pub key: String,
    /// Its values, in order.
    pub values: Vec<toml::Value>,
}

/// One task: a scenario of the sweep.
#[derive(Debug, Clone)]
pub struct Task {
    /// Index in the expansion (the Slurm array index).
    pub index: usize,
    /// First 16 hex digits of the SHA-256 of the resolved scenario: the folder `tasks/<id>`.
    pub id: String,
    /// The value of each axis, in axis order.
    pub values: Vec<toml::Value>,
    /// The scenario, resolved.
    pub scenario: Scenario,
}

/// A sweep file checked and expanded.
#[derive(Debug, Clone)]
pub struct Plan {
    /// The sweep file as given.
    pub file: String,
    /// Name (the `name` key, else the file stem).
    pub name: String,
    /// Description.
    pub description: String,
    /// How the axes combine.
    pub mode: Mode,
    /// The base scenario as named in the file (a built-in name or a path).
    pub base: String,
    /// The base scenario's file, as scenario errors and `scenario.toml` name it.
    pub base_file: String,
    /// Overrides of the base scenario: the file's `set`, then the command line's `--set`.
    pub overrides: Vec<String>,
    /// The axes, in file order.
    pub axes: Vec<Axis>,
    /// Metric paths into `summary.json` ([`METRICS`]).
    pub metrics: Vec<String>,
    /// What Slurm array tasks ask for.
    pub slurm: SlurmSection,
    /// The tasks, in index order.
    pub tasks: Vec<Task>,
}

/// The metrics a sweep can collect: dotted paths into `summary.json`, with their meaning.
pub const METRICS: &[(&str, &str)] = &[
    (
        "forward_speed_mps",
        "forward speed over the analysis window (m/s)",
    ),
    ("forward_speed_bl_s", "forward speed (body lengths/s)"),
    (
        "lateral_drift_m",
        "offset from the initial course line at the end (m)",
    ),
    ("heading_deg", "mean heading over the window (deg)"),
    (
        "turn_rate_deg_s",
        "turn rate over the window (deg/s, anticlockwise +)",
    ),
    (
        "final_heading_error_deg",
        "|heading error| at the end (deg)",
    ),
    ("max_heading_error_deg", "max |heading error| (deg)"),
    ("frequency_hz", "joint-target frequency (Hz)"),
    ("gait.wave_number", "waves along the body"),
    (
        "gait.antiphase_error_deg",
        "left/right antiphase error (deg)",
    ),
    ("swim.lateral_head_amp_m", "peak-to-peak head excursion (m)"),
    ("swim.mean_power_w", "mean mechanical power (W)"),
    ("swim.cost_of_transport", "mean power / (m g v)"),
    ("swim.path_curvature_per_m", "turn rate / speed (1/m)"),
    (
        "maths_reference.nrmse",
        "Ψ NRMSE against the maths model (analysis.maths_reference)",
    ),
    (
        "maths_reference.high_freq_power_fraction",
        "fraction of Ψ power above 5× the oscillation frequency (analysis.maths_reference)",
    ),
    ("neurons_total", "neurons of the spiking network"),
    ("build_s", "wall time of the build (s)"),
    ("run_s", "wall time of the loop (s)"),
    ("realtime_factor", "simulated / wall time of the loop"),
    (
        "backend_report.modelled_chip_s",
        "modelled chip time (s), chip backends",
    ),
    (
        "backend_report.energy_model_total_j",
        "modelled energy (J), chip backends",
    ),
];

/// The first 16 hex digits of the SHA-256 of `text`.
pub fn hash_id(text: &str) -> String {
    let d = Sha256::digest(text.as_bytes());
    d.iter().take(8).map(|b| format!("{b:02x}")).collect()
}

/// `key = value, …` of a task's axis values.
pub fn describe_values(axes: &[Axis], values: &[toml::Value]) -> String {
    axes.iter()
        .zip(values)
        .map(|(a, v)| format!("{} = {v}", a.key))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Leaves of a TOML table as (dotted path, value); tables recurse, except those `is_leaf` keeps.
fn flatten(
    prefix: &str,
    t: &toml::Table,
    is_leaf: &dyn Fn(&toml::Table) -> bool,
    out: &mut Vec<(String, toml::Value)>,
) {
    for (k, v) in t {
        let path = if prefix.is_empty() {
            k.clone()
        } else {
            format!("{prefix}.{k}")
        };
        match v {
            toml::Value::Table(sub) if !is_leaf(sub) => flatten(&path, sub, is_leaf, out),
            _ => out.push((path, v.clone())),
        }
    }
}

/// A range table: `{ start, stop, num }` or `{ start, stop, step }`.
fn is_range_table(t: &toml::Table) -> bool {
    t.contains_key("start")
        && t.keys()
            .all(|k| ["start", "stop", "num", "step"].contains(&k.as_str()))
}

fn as_f64(v: &toml::Value) -> Option<f64> {
    match v {
        toml::Value::Integer(i) => Some(*i as f64),
        toml::Value::Float(x) => Some(*x),
        _ => None,
    }
}

/// The values of one axis as written: a list, `"a..b"` / `"a..=b"` (integers), or a range table.
fn axis_values(v: &toml::Value) -> Result<Vec<toml::Value>, String> {
    const ALLOWED: &str = "allowed: a non-empty list, an integer range \"a..b\" (b excluded) or \
        \"a..=b\", { start, stop, num } (num evenly spaced values, both ends included) or \
        { start, stop, step } (start, start + step, … up to stop)";
    let values = match v {
        toml::Value::Array(a) => a.clone(),
        toml::Value::String(s) => {
            let (a, b, inclusive) = if let Some((a, b)) = s.split_once("..=") {
                (a, b, true)
            } else if let Some((a, b)) = s.split_once("..") {
                (a, b, false)
            } else {
                return Err(format!("\"{s}\" is not a range ({ALLOWED})"));
            };
            let parse = |x: &str| {
                x.trim()
                    .parse::<i64>()
                    .map_err(|_| format!("\"{s}\": `{x}` is not an integer ({ALLOWED})"))
            };
            let (a, b) = (parse(a)?, parse(b)?);
            let end = if inclusive { b.checked_add(1) } else { Some(b) };
            let end = end.ok_or_else(|| format!("\"{s}\": the end is too large"))?;
            if end.saturating_sub(a) > MAX_TASKS as i64 {
                return Err(format!("\"{s}\" has more than {MAX_TASKS} values"));
            }
            (a..end).map(toml::Value::Integer).collect()
        }
        toml::Value::Table(t) if is_range_table(t) => range_table(t, ALLOWED)?,
        other => return Err(format!("{other} is not a list of values ({ALLOWED})")),
    };
    if values.is_empty() {
        return Err(format!("no values ({ALLOWED})"));
    }
    Ok(values)
}

fn range_table(t: &toml::Table, allowed: &str) -> Result<Vec<toml::Value>, String> {
    let get = |k: &str| -> Result<Option<f64>, String> {
        match t.get(k) {
            None => Ok(None),
            Some(v) => match as_f64(v) {
                Some(x) if x.is_finite() => Ok(Some(x)),
                _ => Err(format!("`{k}` = {v} is not a finite number ({allowed})")),
            },
        }
    };
    let start = get("start")?.expect("is_range_table checked start");
    let stop = get("stop")?.ok_or_else(|| format!("`stop` is missing ({allowed})"))?;
    let ints = ["start", "stop", "step"]
        .iter()
        .filter_map(|k| t.get(*k))
        .all(|v| matches!(v, toml::Value::Integer(_)));
    let mut out = Vec::new();
    match (t.get("num"), get("step")?) {
        (Some(_), Some(_)) => return Err(format!("give `num` or `step`, not both ({allowed})")),
        (None, None) => return Err(format!("`num` or `step` is missing ({allowed})")),
        (Some(n), None) => {
            let n = match n {
                toml::Value::Integer(n) if (1..=MAX_TASKS as i64).contains(n) => *n as usize,
                _ => return Err(format!("`num` = {n} is not an integer in [1, {MAX_TASKS}]")),
            };
            for i in 0..n {
                let x = if n == 1 {
                    start
                } else {
                    start + (stop - start) * i as f64 / (n - 1) as f64
                };
                out.push(x);
            }
        }
        (None, Some(step)) => {
            if step == 0.0 || (stop - start) * step < 0.0 {
                return Err(format!(
                    "`step` = {step} does not lead from {start} to {stop} ({allowed})"
                ));
            }
            let steps = ((stop - start) / step + 1e-9).floor();
            if steps.is_nan() || steps >= MAX_TASKS as f64 {
                return Err(format!("more than {MAX_TASKS} values"));
            }
            let n = steps as usize + 1;
            out.extend((0..n).map(|i| start + step * i as f64));
        }
    }
    Ok(out
        .into_iter()
        .map(|x| {
            if ints && x.fract() == 0.0 {
                toml::Value::Integer(x as i64)
            } else {
                toml::Value::Float(x)
            }
        })
        .collect())
}

/// An override argument `key=value` (the value as TOML).
fn override_arg(key: &str, v: &toml::Value) -> String {
    format!("{key}={v}")
}

/// The base scenario's text and file name: a path relative to the sweep file's folder, a path
/// as given, or a built-in name.
fn base_text(sweep_file: &Path, base: &str) -> Result<(String, String), ScenarioError> {
    let beside = sweep_file.parent().map(|d| d.join(base));
    for p in beside.iter().chain(std::iter::once(&PathBuf::from(base))) {
        if p.is_file() {
            let file = p.display().to_string();
            let text = std::fs::read_to_string(p).map_err(|source| ScenarioError::Io {
                file: file.clone(),
                source,
            })?;
            return Ok((text, file));
        }
    }
    if let Some(text) = crate::builtin::get(base) {
        return Ok((
            text.to_string(),
            format!("scenarios/{}.toml", base.trim_end_matches(".toml")),
        ));
    }
    Err(ScenarioError::Io {
        file: base.to_string(),
        source: std::io::Error::new(
            std::io::ErrorKind::NotFound,
            "no such file (beside the sweep file or from here) and no built-in scenario of that name",
        ),
    })
}

impl Plan {
    /// Read, check and expand a sweep file; `cli_set` are `--set` overrides of the base
    /// scenario (after the file's `set`). Every task's scenario is resolved and checked here, so
    /// nothing runs unless all are valid.
    pub fn load(path: &Path, cli_set: &[String]) -> Result<Plan, SweepError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| SweepError::Io {
            file: file.clone(),
            source,
        })?;
        Self::from_toml_str(&text, path, cli_set)
    }

    /// [`Plan::load`] from the file's text; `path` places relative base scenarios and names errors.
    pub fn from_toml_str(text: &str, path: &Path, cli_set: &[String]) -> Result<Plan, SweepError> {
        let file = path.display().to_string();
        let schema = |message: String| SweepError::Schema {
            file: file.clone(),
            message,
        };
        let table: toml::Table = text.parse().map_err(|e: toml::de::Error| {
            schema(format!(
                "not valid TOML: {}",
                e.to_string().trim().replace('\n', " | ")
            ))
        })?;
        let sf: SweepFile =
            serde_path_to_error::deserialize(toml::Value::Table(table)).map_err(|e| {
                let key = e.path().to_string();
                schema(if key == "." {
                    e.into_inner().to_string()
                } else {
                    format!("key `{key}`: {}", e.into_inner())
                })
            })?;
        let name = if sf.name.is_empty() {
            path.file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "sweep".into())
        } else {
            sf.name.clone()
        };
        if !crate::scenario::is_safe_name(&name) {
            return Err(schema(format!(
                "name `{name}` is not a folder name (allowed: 1–{} characters of A-Z a-z 0-9 _ . -, not starting with . or -)",
                crate::scenario::MAX_NAME_LEN
            )));
        }
        if sf.metrics.is_empty() {
            return Err(schema(format!(
                "`metrics` is empty (allowed: any of {})",
                metric_names()
            )));
        }
        for (i, m) in sf.metrics.iter().enumerate() {
            if !METRICS.iter().any(|(k, _)| k == m) {
                return Err(schema(format!(
                    "metrics[{i}] = \"{m}\" is not a metric (allowed: {})",
                    metric_names()
                )));
            }
        }
        if sf.slurm.cpus_per_task == 0 || sf.slurm.cpus_per_task > 1024 {
            return Err(schema(format!(
                "key `slurm.cpus_per_task` = {} is out of range (allowed: [1, 1024])",
                sf.slurm.cpus_per_task
            )));
        }
        slurm::check_options(&sf.slurm).map_err(|e| schema(format!("[slurm]: {e}")))?;
        // The base scenario with the file's `set`, then `--set`.
        let mut overrides = Vec::new();
        let mut sets = Vec::new();
        flatten("", &sf.set, &|_| false, &mut sets);
        overrides.extend(sets.iter().map(|(k, v)| override_arg(k, v)));
        overrides.extend(cli_set.iter().cloned());
        let (btext, bfile) = base_text(path, &sf.scenario).map_err(|source| SweepError::Base {
            file: file.clone(),
            scenario: sf.scenario.clone(),
            source: Box::new(source),
        })?;
        Scenario::from_toml_str(&btext, &bfile, &overrides).map_err(|source| SweepError::Base {
            file: file.clone(),
            scenario: sf.scenario.clone(),
            source: Box::new(source),
        })?;
        // The axes, each value checked alone on the base.
        let mut leaves = Vec::new();
        flatten("", &sf.axes, &is_range_table, &mut leaves);
        if leaves.is_empty() {
            return Err(schema(
                "`axes` is empty: a sweep needs at least one axis".into(),
            ));
        }
        let mut axes = Vec::new();
        for (key, v) in leaves {
            let values = axis_values(&v).map_err(|message| SweepError::Axis {
                file: file.clone(),
                axis: key.clone(),
                message,
            })?;
            for val in &values {
                let mut o = overrides.clone();
                o.push(override_arg(&key, val));
                Scenario::from_toml_str(&btext, &bfile, &o).map_err(|source| {
                    SweepError::AxisValue {
                        file: file.clone(),
                        axis: key.clone(),
                        value: val.to_string(),
                        source: Box::new(source),
                    }
                })?;
            }
            axes.push(Axis { key, values });
        }
        let combos = combinations(&axes, sf.mode).map_err(&schema)?;
        let mut tasks: Vec<Task> = Vec::with_capacity(combos.len());
        let mut seen = std::collections::HashMap::new();
        for (index, values) in combos.into_iter().enumerate() {
            let mut o = overrides.clone();
            o.extend(
                axes.iter()
                    .zip(&values)
                    .map(|(a, v)| override_arg(&a.key, v)),
            );
            let task_err = |source| SweepError::Task {
                file: file.clone(),
                index,
                values: describe_values(&axes, &values),
                source: Box::new(source),
            };
            let scenario = Scenario::from_toml_str(&btext, &bfile, &o).map_err(task_err)?;
            let resolved = scenario.resolved_toml(&bfile).map_err(task_err)?;
            let id = hash_id(&resolved);
            if let Some(&j) = seen.get(&id) {
                let other: &Task = &tasks[j];
                return Err(schema(format!(
                    "tasks {j} ({}) and {index} ({}) are the same scenario (a value repeated?)",
                    describe_values(&axes, &other.values),
                    describe_values(&axes, &values)
                )));
            }
            seen.insert(id.clone(), index);
            tasks.push(Task {
                index,
                id,
                values,
                scenario,
            });
        }
        Ok(Plan {
            file,
            name,
            description: sf.description,
            mode: sf.mode,
            base: sf.scenario,
            base_file: bfile,
            overrides,
            axes,
            metrics: sf.metrics,
            slurm: sf.slurm,
            tasks,
        })
    }

    /// The record of the plan written as `sweep.json` in the sweep folder (what `status` and
    /// `collect` read, without the sweep file).
    pub fn record(&self) -> PlanRecord {
        PlanRecord {
            name: self.name.clone(),
            file: self.file.clone(),
            description: self.description.clone(),
            mode: self.mode,
            base: self.base.clone(),
            overrides: self.overrides.clone(),
            axes: self.axes.clone(),
            metrics: self.metrics.clone(),
            tasks: self
                .tasks
                .iter()
                .map(|t| TaskRecord {
                    index: t.index,
                    id: t.id.clone(),
                    values: t.values.clone(),
                    seed: t.scenario.seed,
                })
                .collect(),
        }
    }
}

fn metric_names() -> String {
    METRICS
        .iter()
        .map(|(k, _)| *k)
        .collect::<Vec<_>>()
        .join(", ")
}

/// The axis values of every task: the product (first axis slowest) or the zip.
fn combinations(axes: &[Axis], mode: Mode) -> Result<Vec<Vec<toml::Value>>, String> {
    match mode {
        Mode::Zip => {
            let n = axes[0].values.len();
            if let Some(a) = axes.iter().find(|a| a.values.len() != n) {
                return Err(format!(
                    "mode = \"zip\" needs axes of one length: `{}` has {n} values, `{}` has {}",
                    axes[0].key,
                    a.key,
                    a.values.len()
                ));
            }
            Ok((0..n)
                .map(|i| axes.iter().map(|a| a.values[i].clone()).collect())
                .collect())
        }
        Mode::Product => {
            let total = axes
                .iter()
                .try_fold(1usize, |acc, a| acc.checked_mul(a.values.len()))
                .filter(|&n| n <= MAX_TASKS)
                .ok_or_else(|| {
                    format!(
                        "the axes expand to more than {MAX_TASKS} tasks ({})",
                        axes.iter()
                            .map(|a| format!("{}: {}", a.key, a.values.len()))
                            .collect::<Vec<_>>()
                            .join(" × ")
                    )
                })?;
            let mut out = Vec::with_capacity(total);
            for mut i in 0..total {
                let mut v = vec![toml::Value::Boolean(false); axes.len()];
                for (k, a) in axes.iter().enumerate().rev() {
                    v[k] = a.values[i % a.values.len()].clone();
                    i /= a.values.len();
                }
                out.push(v);
            }
            Ok(out)
        }
    }
}

/// `sweep.json`: the plan as recorded in the sweep folder.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PlanRecord {
    /// Sweep name.
    pub name: String,
    /// The sweep file as given.
    pub file: String,
    /// Description.
    pub description: String,
    /// How the axes combine.
    pub mode: Mode,
    /// The base scenario as named.
    pub base: String,
    /// The overrides of the base (file `set`, then `--set`).
    pub overrides: Vec<String>,
    /// The axes.
    pub axes: Vec<Axis>,
    /// Metric paths.
    pub metrics: Vec<String>,
    /// The tasks.
    pub tasks: Vec<TaskRecord>,
}

/// A task in `sweep.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TaskRecord {
    /// Index.
    pub index: usize,
    /// Id (folder `tasks/<id>`).
    pub id: String,
    /// Axis values.
    pub values: Vec<toml::Value>,
    /// The task's seed (from its resolved scenario, whether or not `seed` is an axis); a
    /// string of digits, as any u64.
    #[serde(with = "crate::scenario::seed_toml")]
    pub seed: u64,
}

impl PlanRecord {
    /// Read `sweep.json` of a sweep folder; the error names the file.
    pub fn read(dir: &Path) -> anyhow::Result<PlanRecord> {
        use anyhow::Context;
        let p = dir.join("sweep.json");
        let text = std::fs::read_to_string(&p).with_context(|| {
            format!(
                "reading {} (is {} a sweep folder made by `scpg sweep`?)",
                p.display(),
                dir.display()
            )
        })?;
        serde_json::from_str(&text).with_context(|| format!("parsing {}", p.display()))
    }

    /// Write `sweep.json` atomically.
    pub fn write(&self, dir: &Path) -> anyhow::Result<()> {
        let text = serde_json::to_string_pretty(self)?;
        crate::output::write_bytes(&dir.join("sweep.json"), text.as_bytes())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plan(text: &str) -> Result<Plan, SweepError> {
        Plan::from_toml_str(text, Path::new("sweeps/t.toml"), &[])
    }

    #[test]
    fn product_order_and_ranges() {
        let p = plan(
            r#"scenario = "i1_limit_cycle"
metrics = ["frequency_hz"]
set = { duration_s = 2.0, analysis.from_s = -1.0, cpg.model = "maths" }
[axes]
drive.left = { start = 1.0, stop = 2.0, num = 3 }
seed = "0..2"
"#,
        )
        .unwrap();
        assert_eq!(p.axes[0].key, "drive.left");
        assert_eq!(p.axes[1].key, "seed");
        assert_eq!(p.tasks.len(), 6);
        let v: Vec<String> = p
            .tasks
            .iter()
            .map(|t| describe_values(&p.axes, &t.values))
            .collect();
        assert_eq!(v[0], "drive.left = 1.0, seed = 0");
        assert_eq!(v[1], "drive.left = 1.0, seed = 1");
        assert_eq!(v[2], "drive.left = 1.5, seed = 0");
        assert_eq!(v[5], "drive.left = 2.0, seed = 1");
        assert_eq!(p.tasks[3].scenario.drive.left, 1.5);
        assert_eq!(p.tasks[3].scenario.seed, 1);
        assert_eq!(p.tasks[0].scenario.duration_s, 2.0);
        // ids are distinct hashes of the resolved scenarios
        let ids: std::collections::HashSet<_> = p.tasks.iter().map(|t| &t.id).collect();
        assert_eq!(ids.len(), 6);
    }

    #[test]
    fn zip_and_inclusive_ranges() {
        let p = plan(
            r#"scenario = "i1_limit_cycle"
metrics = ["frequency_hz"]
mode = "zip"
[axes]
"drive.left" = [1.0, 2.0, 3.0]
seed = "4..=6"
"#,
        )
        .unwrap();
        assert_eq!(p.tasks.len(), 3);
        assert_eq!(p.tasks[2].scenario.seed, 6);
        assert_eq!(p.tasks[2].scenario.drive.left, 3.0);
        assert_eq!(
            range_table(
                &toml::toml! { start = 100
                stop = 300
                step = 100 },
                ""
            )
            .unwrap(),
            vec![
                toml::Value::Integer(100),
                toml::Value::Integer(200),
                toml::Value::Integer(300)
            ]
        );
    }

    fn err(text: &str) -> String {
        plan(text).unwrap_err().to_string()
    }

    #[test]
    fn bad_sweep_files_name_the_file_axis_and_value() {
        let head = "scenario = \"i1_limit_cycle\"\nmetrics = [\"frequency_hz\"]\nset = { cpg.model = \"maths\" }\n[axes]\n";
        let e = err(&format!("{head}cpg.neuron_per_ensemble = [1, 2]\n"));
        assert!(
            e.starts_with("sweeps/t.toml: axis `cpg.neuron_per_ensemble` = 1: "),
            "{e}"
        );
        assert!(e.contains("unknown field `neuron_per_ensemble`"), "{e}");
        let e = err(&format!("{head}drive.left = [1.0, 20.0]\n"));
        assert!(
            e.starts_with("sweeps/t.toml: axis `drive.left` = 20.0: "),
            "{e}"
        );
        assert!(
            e.contains("out of range (allowed: a number in [0, 10])"),
            "{e}"
        );
        let e = err(&format!("{head}drive.left = []\n"));
        assert!(
            e.starts_with("sweeps/t.toml: axis `drive.left`: no values"),
            "{e}"
        );
        let e = err(&format!("{head}seed = \"5..2\"\n"));
        assert!(
            e.starts_with("sweeps/t.toml: axis `seed`: no values"),
            "{e}"
        );
        let e = err(&format!("{head}seed = \"a..2\"\n"));
        assert!(e.contains("`a` is not an integer"), "{e}");
        let e = err(&format!("{head}drive.left = {{ start = 1, stop = 2 }}\n"));
        assert!(e.contains("`num` or `step` is missing"), "{e}");
        let e = err(&format!(
            "{head}drive.left = {{ start = 0.0, stop = 1e300, step = 1e-300 }}\n"
        ));
        assert!(e.contains("more than 100000 values"), "{e}");
        let e = err(
            &format!("{head}[slurm]\ntime = \"soon\"\n[axes]\nseed = [1]\n")
                .replace("[axes]\n[slurm]", "[slurm]"),
        );
        assert!(e.contains("[slurm]: slurm time `soon`"), "{e}");
        let e = err(&format!("{head}drive.left = 3.0\n"));
        assert!(e.contains("3.0 is not a list of values"), "{e}");
        let e = err("scenario = \"i1_limit_cycle\"\nmetrics = [\"speed\"]\n[axes]\nseed = [1]\n");
        assert!(e.contains("metrics[0] = \"speed\" is not a metric"), "{e}");
        let e = err("scenario = \"nope\"\nmetrics = [\"frequency_hz\"]\n[axes]\nseed = [1]\n");
        assert!(e.starts_with("sweeps/t.toml: base scenario `nope`:"), "{e}");
        let e = err("scenario = \"i1_limit_cycle\"\nmetric = []\n");
        assert!(e.contains("unknown field `metric`"), "{e}");
        let e = err(&format!("{head}[axes.x]\n"));
        assert!(e.contains("`axes` is empty") || e.contains("axis"), "{e}");
        let e = err(
            "scenario = \"i1_limit_cycle\"\nmetrics = [\"frequency_hz\"]\nmode = \"zip\"\n[axes]\nseed = [1, 2]\ndrive.left = [1.0]\n",
        );
        assert!(e.contains("`seed` has 2 values, `drive.left` has 1"), "{e}");
        // each value valid alone, the combination not: the task is named
        let e = err(
            "scenario = \"i1_limit_cycle\"\nmetrics = [\"frequency_hz\"]\nset = { analysis.from_s = -1.0 }\n[axes]\nduration_s = [2.0, 6.0]\n\"analysis.from_s\" = [4.0]\n",
        );
        assert!(
            e.starts_with("sweeps/t.toml: task 0 (duration_s = 2.0, analysis.from_s = 4.0): "),
            "{e}"
        );
        // a repeated value: two tasks are one scenario
        let e = err(&format!("{head}seed = [1, 2, 1]\n"));
        assert!(e.contains("tasks 0 (seed = 1) and 2 (seed = 1)"), "{e}");
        assert!(e.contains("are the same scenario"), "{e}");
    }
}
