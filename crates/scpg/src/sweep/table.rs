//! The results table of a sweep: one row per task (axis values, seed, metrics, status), read
//! from the task folders, written as `results.csv` and `results.jsonl`.

use std::fmt;

/// One value of an axis: a number (plotted on a numeric axis) or anything else (a category,
/// e.g. `cpg.model = "spiking"`, shown by its TOML text).
#[derive(Debug, Clone, PartialEq)]
pub enum AxisValue {
    /// An integer or float.
    Num(f64),
    /// A string, bool, array or table, by its text (strings without quotes).
    Text(String),
}

impl AxisValue {
    /// The value of a TOML axis entry.
    pub fn from_toml(v: &toml::Value) -> AxisValue {
        match v {
            toml::Value::Integer(i) => AxisValue::Num(*i as f64),
            toml::Value::Float(x) => AxisValue::Num(*x),
            toml::Value::String(s) => AxisValue::Text(s.clone()),
            other => AxisValue::Text(other.to_string()),
        }
    }

    /// The number, for a numeric value.
    pub fn num(&self) -> Option<f64> {
        match self {
            AxisValue::Num(x) => Some(*x),
            AxisValue::Text(_) => None,
        }
    }
}

impl fmt::Display for AxisValue {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            AxisValue::Num(x) => write!(f, "{x}"),
            AxisValue::Text(s) => f.write_str(s),
        }
    }
}

/// Where a task stands, from its folder.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TaskStatus {
    /// The run finished and every file is whole (`complete: true`).
    Done,
    /// The run ended with an error (`stop_reason: error: …`), or the task could not run.
    Failed,
    /// A process is running it now (its lock is held).
    Running,
    /// The folder was left incomplete (killed, interrupted, cancelled): redone by the next run.
    Incomplete,
    /// Not started.
    Pending,
}

impl TaskStatus {
    /// The name used in tables and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            TaskStatus::Done => "done",
            TaskStatus::Failed => "failed",
            TaskStatus::Running => "running",
            TaskStatus::Incomplete => "incomplete",
            TaskStatus::Pending => "pending",
        }
    }
}

/// One task of the table.
#[derive(Debug, Clone)]
pub struct Row {
    /// Index of the task in the sweep's expansion (the Slurm array index).
    pub index: usize,
    /// Its id: the hash of its resolved scenario, which names its folder `tasks/<id>`.
    pub id: String,
    /// Where it stands.
    pub status: TaskStatus,
    /// The value of each axis, in the order of [`Table::axes`].
    pub values: Vec<AxisValue>,
    /// The run's seed (from the resolved scenario, whether or not `seed` is an axis).
    pub seed: u64,
    /// Each metric in the order of [`Table::metrics`]; `None` when the run has no value (not
    /// finished, or null in its summary, e.g. no gait).
    pub metrics: Vec<Option<f64>>,
    /// Why the task failed or is incomplete (`stop_reason`, or the worker's error); `None` otherwise.
    pub error: Option<String>,
}

/// The whole table of a sweep.
#[derive(Debug, Clone)]
pub struct Table {
    /// Name of the sweep (titles of plots).
    pub name: String,
    /// The axis keys, in the sweep file's order (dotted scenario keys, `seed` among them when
    /// it is an axis).
    pub axes: Vec<String>,
    /// The metric paths (dotted into `summary.json`, e.g. `forward_speed_mps`, `gait.wave_number`).
    pub metrics: Vec<String>,
    /// One row per task, in index order.
    pub rows: Vec<Row>,
}
