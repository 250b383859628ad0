//! `scpg sweep collect DIR`: the table of every task of a sweep folder (axis values, seed,
//! metrics, status, error) as `results.csv` and `results.jsonl`, and its figures in `plots/`.
//! It reads only the sweep folder (`sweep.json` and `tasks/`), not the sweep file.

use super::table::{AxisValue, Row, Table, TaskStatus};
use super::task;
use super::PlanRecord;
use crate::output::write_bytes;
use anyhow::Result;
use std::fmt::Write as _;
use std::path::Path;

/// A dotted path (`gait.wave_number`) into a summary: the number there, `None` when it is null,
/// missing or not a number.
pub fn metric(summary: &serde_json::Value, path: &str) -> Option<f64> {
    let mut v = summary;
    for k in path.split('.') {
        v = v.get(k)?;
    }
    v.as_f64().filter(|x| x.is_finite())
}

/// The table of the sweep folder `dir`, each task's state read now.
pub fn table(dir: &Path, plan: &PlanRecord) -> Table {
    let rows = plan
        .tasks
        .iter()
        .map(|t| {
            let st = task::state(dir, &t.id);
            let seed = st
                .summary
                .as_ref()
                .and_then(|s| s.get("seed"))
                .and_then(|s| s.as_u64())
                .unwrap_or(t.seed);
            let metrics = plan
                .metrics
                .iter()
                .map(|m| {
                    if st.status == TaskStatus::Done {
                        st.summary.as_ref().and_then(|s| metric(s, m))
                    } else {
                        None
                    }
                })
                .collect();
            Row {
                index: t.index,
                id: t.id.clone(),
                status: st.status,
                values: (0..plan.axes.len())
                    .map(|i| {
                        t.values
                            .get(i)
                            .map_or(AxisValue::Text(String::new()), AxisValue::from_toml)
                    })
                    .collect(),
                seed,
                metrics,
                error: st.error,
            }
        })
        .collect();
    Table {
        name: plan.name.clone(),
        axes: plan.axes.iter().map(|a| a.key.clone()).collect(),
        metrics: plan.metrics.clone(),
        rows,
    }
}

/// Counts of the statuses, in [`TaskStatus`] order: done, failed, running, incomplete, pending.
pub fn counts(t: &Table) -> [usize; 5] {
    let mut c = [0; 5];
    for r in &t.rows {
        c[match r.status {
            TaskStatus::Done => 0,
            TaskStatus::Failed => 1,
            TaskStatus::Running => 2,
            TaskStatus::Incomplete => 3,
            TaskStatus::Pending => 4,
        }] += 1;
    }
    c
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// `results.csv`: `index, id, status, <axes…>, seed, <metrics…>, error`; empty cells for
/// missing values.
pub fn csv(t: &Table) -> String {
    let mut out = String::new();
    let mut head = vec!["index".to_string(), "id".into(), "status".into()];
    head.extend(t.axes.iter().filter(|a| *a != "seed").cloned());
    head.push("seed".into());
    head.extend(t.metrics.iter().cloned());
    head.push("error".into());
    out.push_str(
        &head
            .iter()
            .map(|h| csv_field(h))
            .collect::<Vec<_>>()
            .join(","),
    );
    out.push('\n');
    for r in &t.rows {
        let mut f = vec![
            r.index.to_string(),
            r.id.clone(),
            r.status.name().to_string(),
        ];
        f.extend(
            t.axes
                .iter()
                .zip(&r.values)
                .filter(|(a, _)| *a != "seed")
                .map(|(_, v)| csv_field(&v.to_string())),
        );
        f.push(r.seed.to_string());
        f.extend(
            r.metrics
                .iter()
                .map(|m| m.map_or(String::new(), |x| format!("{x}"))),
        );
        f.push(csv_field(r.error.as_deref().unwrap_or("")));
        let _ = writeln!(out, "{}", f.join(","));
    }
    out
}

/// `results.jsonl`: one JSON object per task, `{index, id, status, folder, values: {axis:
/// value}, seed, metrics: {path: value|null}, error}`.
pub fn jsonl(t: &Table, plan: &PlanRecord) -> String {
    let mut out = String::new();
    for (r, tr) in t.rows.iter().zip(&plan.tasks) {
        let values: serde_json::Map<String, serde_json::Value> = t
            .axes
            .iter()
            .zip(&tr.values)
            .map(|(a, v)| {
                (
                    a.clone(),
                    serde_json::to_value(v).unwrap_or(serde_json::Value::Null),
                )
            })
            .collect();
        let metrics: serde_json::Map<String, serde_json::Value> = t
            .metrics
            .iter()
            .zip(&r.metrics)
            .map(|(m, v)| (m.clone(), v.map_or(serde_json::Value::Null, |x| x.into())))
            .collect();
        let o = serde_json::json!({
            "index": r.index,
            "id": r.id,
            "status": r.status.name(),
            "folder": format!("tasks/{}", r.id),
            "values": values,
            "seed": r.seed,
            "metrics": metrics,
            "error": r.error,
        });
        out.push_str(&o.to_string());
        out.push('\n');
    }
    out
}

/// What [`collect`] wrote.
#[derive(Debug)]
pub struct Collected {
    /// The table.
    pub table: Table,
    /// Files written, relative to the sweep folder.
    pub files: Vec<String>,
}

/// Collect the sweep folder `dir`: `results.csv`, `results.jsonl` and `plots/*.{png,svg}`, each
/// written atomically.
pub fn collect(dir: &Path) -> Result<Collected> {
    let plan = PlanRecord::read(dir)?;
    let t = table(dir, &plan);
    write_bytes(&dir.join("results.csv"), csv(&t).as_bytes())?;
    write_bytes(&dir.join("results.jsonl"), jsonl(&t, &plan).as_bytes())?;
    let mut files = vec!["results.csv".to_string(), "results.jsonl".to_string()];
    let plots = super::plots::write_plots(&dir.join("plots"), &t)?;
    // Figures of an earlier collect that this one did not draw (a metric or a category since
    // removed) would pass for current ones: they go.
    if let Ok(entries) = std::fs::read_dir(dir.join("plots")) {
        for e in entries.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            if (name.ends_with(".png") || name.ends_with(".svg")) && !plots.contains(&name) {
                let _ = std::fs::remove_file(e.path());
            }
        }
    }
    files.extend(plots.into_iter().map(|f| format!("plots/{f}")));
    Ok(Collected { table: t, files })
}
