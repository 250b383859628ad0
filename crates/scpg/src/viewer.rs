//! `viewer.html`: the run in the browser, one self-contained file (the page, its scripts, uPlot
//! and the run's data inlined; it opens from `file://` with no server and no network). The data
//! (`window.SCPG_DATA`, schema `scpg-viewer-1`, docs/viewer.md) is the record decimated for
//! display: at most [`MAX_PANEL_SAMPLES`] samples per trace and [`MAX_FRAMES`] robot frames, values
//! rounded to 5 significant digits, so a 60 s run of the spiking CPG stays a few MB.

use crate::scenario::Scenario;
use crate::sim::RunRecord;
use crate::summary::Summary;
use anyhow::Result;
use serde_json::{json, Value};
use std::path::Path;

/// The page (HTML, CSS and the viewer's script); `/*SCPG_UPLOT_CSS*/`, `/*SCPG_UPLOT_JS*/` and
/// `/*SCPG_DATA*/` are replaced when a run's page is written.
pub const TEMPLATE: &str = include_str!("../assets/viewer.html");
/// uPlot (MIT licence, vendored: `assets/vendor/uplot-1.6.32/`), the time-series panels.
const UPLOT_JS: &str = include_str!("../assets/vendor/uplot-1.6.32/uPlot.iife.min.js");
const UPLOT_CSS: &str = include_str!("../assets/vendor/uplot-1.6.32/uPlot.min.css");

/// Most samples per trace of the panels.
pub const MAX_PANEL_SAMPLES: usize = 4000;
/// Most robot frames.
pub const MAX_FRAMES: usize = 3000;
/// Shortest interval between robot frames (s): 50 frames per simulated second.
pub const MIN_FRAME_DT_S: f64 = 0.02;

/// `v` rounded to 5 significant digits; non-finite values become null.
pub(crate) fn round5(v: f64) -> Value {
    if !v.is_finite() {
        return Value::Null;
    }
    if v == 0.0 {
        return json!(0.0);
    }
    let m = 10f64.powi(4 - v.abs().log10().floor() as i32);
    let x = (v * m).round() / m;
    json!(if x.is_finite() { x } else { v })
}

use round5 as r;

/// A water zone as the page draws it: name, corners (m), velocity (m/s).
pub(crate) fn zone_json(z: &swim::WaterZone) -> Value {
    json!({
        "name": z.name,
        "min_m": [r(z.min_m[0]), r(z.min_m[1])],
        "max_m": [r(z.max_m[0]), r(z.max_m[1])],
        "velocity_mps": [r(z.velocity_mps[0]), r(z.velocity_mps[1])],
    })
}

fn series(v: impl Iterator<Item = f64>) -> Value {
    Value::Array(v.map(r).collect())
}

fn opt(v: Option<f64>) -> Value {
    v.map_or(Value::Null, r)
}

/// Indices 0, k, 2k, … of `len` samples, k the smallest stride keeping at most `max`.
fn strided(len: usize, max: usize) -> (usize, Vec<usize>) {
    let k = len.div_ceil(max.max(1)).max(1);
    (k, (0..len).step_by(k).collect())
}

/// The viewer's data for a run (schema `scpg-viewer-1`, docs/viewer.md).
pub fn data(rec: &RunRecord, scn: &Scenario, s: &Summary, live: bool) -> Value {
    let tr = &rec.trace;
    let (k, idx) = strided(tr.len(), MAX_PANEL_SAMPLES);
    let pick = |v: &[f64]| series(idx.iter().map(|&i| v[i]));
    let t0 = tr.time_s.first().copied().unwrap_or(rec.dt_s);
    let body = rec.body.as_ref();
    // Body samples are at t = j·dt (the first at 0): the one at each panel time.
    let body_index = |t: f64, n: usize| ((t / rec.dt_s).round() as usize).min(n.saturating_sub(1));
    let n_j = tr.psi_rad.len();
    let joint = |flat: &[f64], n: usize, j: usize| {
        let stride = flat.len() / n.max(1);
        series(idx.iter().map(|&i| {
            let b = body_index(tr.time_s[i], n);
            if stride == 0 {
                f64::NAN
            } else {
                flat[b * stride + j]
            }
        }))
    };
    let heading = crate::summary::heading_error(rec, scn);
    let panels = json!({
        "t0_s": r(t0),
        "dt_s": r(rec.dt_s * k as f64),
        "n": idx.len(),
        "x_hat": tr.x_hat.iter().map(|v| pick(v)).collect::<Vec<_>>(),
        "psi_rad": tr.psi_rad.iter().map(|v| pick(v)).collect::<Vec<_>>(),
        "joint_angle_rad": body.map(|b| {
            let n = b.swim.time_s.len();
            (0..n_j.min(b.swim.n_joints)).map(|j| joint(&b.swim.joint_angles_rad, n, j)).collect::<Vec<_>>()
        }),
        "joint_target_rad": body.map(|b| {
            let n = b.swim.time_s.len();
            (0..n_j.min(b.swim.n_joints)).map(|j| joint(&b.active_targets_rad, n, j)).collect::<Vec<_>>()
        }),
        "drive_left": series(idx.iter().map(|&i| tr.drives[i].left)),
        "drive_right": series(idx.iter().map(|&i| tr.drives[i].right)),
        "drive_left_scheduled": series(idx.iter().map(|&i| rec.scheduled.get(i).map_or(f64::NAN, |d| d.left))),
        "drive_right_scheduled": series(idx.iter().map(|&i| rec.scheduled.get(i).map_or(f64::NAN, |d| d.right))),
        "heading_error_deg": heading.as_ref().map(|(_, e)| {
            series(idx.iter().map(|&i| {
                e.get(body_index(tr.time_s[i], e.len())).map_or(f64::NAN, |v| v.to_degrees())
            }))
        }),
    });
    let body_json = body.map(|b| {
        let n = b.shape.len();
        let frame_dt = if n > 1 {
            (b.shape_time_s[n - 1] - b.shape_time_s[0]) / (n - 1) as f64
        } else {
            rec.dt_s
        };
        let min_k = (MIN_FRAME_DT_S / frame_dt.max(1e-12)).ceil().max(1.0) as usize;
        // At most MAX_FRAMES frames, at least MIN_FRAME_DT_S apart.
        let k = strided(n, MAX_FRAMES).0.max(min_k);
        let fidx: Vec<usize> = (0..n).step_by(k).collect();
        let frames: Vec<Value> = fidx
            .iter()
            .map(|&f| series(b.shape[f].iter().flat_map(|p| [p[0], p[1], p[2]])))
            .collect();
        let ((x0, x1), (y0, y1)) = crate::draw::world_bounds(rec, scn);
        json!({
            "t0_s": r(b.shape_time_s.first().copied().unwrap_or(0.0)),
            "dt_s": r(frame_dt * k as f64),
            "n": fidx.len(),
            "segments": b.model.segments.len(),
            "outlines_m": b.model.segments.iter().map(|s| {
                s.outline_m().iter().map(|p| json!([r(p[0]), r(p[1])])).collect::<Vec<_>>()
            }).collect::<Vec<_>>(),
            "frames": frames,
            "bounds_m": [[r(x0), r(y0)], [r(x1), r(y1)]],
            "zones": scn.water.zones.iter().map(zone_json).collect::<Vec<_>>(),
            "current_mps": [r(scn.water.current_mps[0]), r(scn.water.current_mps[1])],
            "target_heading_deg": r(scn.control.target_heading_deg),
            "controller": scn.control.enabled,
            "body_length_m": r(b.swim.body_length_m),
        })
    });
    let raster = rec.spikes.as_ref().map(|sp| {
        let end = tr.time_s.last().copied().unwrap_or(0.0);
        json!({
            "population": sp.population,
            "neurons": sp.times_s.len(),
            "window_s": [r((end - scn.output.raster_window_s).max(0.0)), r(end)],
            "times_s": sp.times_s.iter().map(|t| series(t.iter().copied())).collect::<Vec<_>>(),
        })
    });
    json!({
        "format": "scpg-viewer-1",
        "run": {
            "scenario": s.scenario,
            "description": s.description,
            "duration_s": r(scn.duration_s),
            "simulated_s": r(s.simulated_s),
            "seed": s.seed.to_string(),
            "model": s.model,
            "preset": s.preset,
            "neurons_per_ensemble": s.neurons_per_ensemble,
            "neurons_total": s.neurons_total,
            "backend": s.backend,
            "complete": s.complete,
            "stop_reason": s.stop_reason.to_string(),
            "live": live,
        },
        "headline": {
            "forward_speed_mps": opt(s.forward_speed_mps),
            "frequency_hz": opt(s.frequency_hz),
            "turn_rate_deg_s": opt(s.turn_rate_deg_s),
            "final_heading_error_deg": opt(s.final_heading_error_deg),
            "max_heading_error_deg": opt(s.max_heading_error_deg),
            "lateral_drift_m": opt(s.lateral_drift_m),
            "realtime_factor": r(s.realtime_factor),
        },
        "panels": panels,
        "body": body_json,
        "raster": raster,
    })
}

/// The page with `data` inlined. Every `<` in the JSON is written `\u003c` (the same string to
/// JSON and JavaScript), so no string of the scenario (a description, a zone name) can end the
/// script element or change how the HTML parser reads it (`<!--`, `</script>`).
pub fn page(data: &Value) -> String {
    let json = data.to_string().replace('<', "\\u003c");
    TEMPLATE
        .replacen("/*SCPG_UPLOT_CSS*/", UPLOT_CSS, 1)
        .replacen("/*SCPG_UPLOT_JS*/", UPLOT_JS, 1)
        .replacen("/*SCPG_DATA*/", &format!("window.SCPG_DATA = {json};"), 1)
}

/// Write `viewer.html` of a run into `dir` (atomically).
pub fn write_viewer(dir: &Path, rec: &RunRecord, scn: &Scenario, s: &Summary) -> Result<()> {
    let html = page(&data(rec, scn, s, false));
    crate::output::write_bytes(&dir.join("viewer.html"), html.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rounding_keeps_five_significant_digits() {
        assert_eq!(r(0.123456789), json!(0.12346));
        assert_eq!(r(-1234567.0), json!(-1234600.0));
        assert_eq!(r(2.718281828e-9), json!(2.7183e-9));
        assert_eq!(r(f64::NAN), Value::Null);
        assert_eq!(r(0.0), json!(0.0));
    }

    #[test]
    fn no_scenario_string_can_leave_the_script() {
        let d = json!({"run": {"description": "a </script><!--<script> b"}});
        let p = page(&d);
        let start = p.find("window.SCPG_DATA = ").unwrap();
        let tail = &p[start..];
        let end = tail.find("</script>").unwrap();
        assert!(!tail[..end].contains('<'), "{}", &tail[..end]);
        let json = &tail["window.SCPG_DATA = ".len()..tail[..end].rfind(';').unwrap()];
        assert_eq!(serde_json::from_str::<Value>(json).unwrap(), d);
    }

    #[test]
    fn strides_bound_the_samples() {
        assert_eq!(strided(10, 4), (3, vec![0, 3, 6, 9]));
        assert_eq!(strided(4, 4), (1, vec![0, 1, 2, 3]));
        assert_eq!(strided(0, 4).1.len(), 0);
    }
}
