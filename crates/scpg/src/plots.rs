//! Plots of a run, each as PNG (rendered here with the embedded DejaVu Sans font, so they look
//! the same on any machine) and SVG (text as `<text>` in font-family `sans-serif`):
//! CPG outputs per oscillator, spike raster, joint angles vs targets, trajectory from above with
//! the water zones, drives and heading over time.

use crate::draw::{
    draw_body, fit_aspect, init_fonts, png_and_svg, world_bounds, LEFT, REF, RIGHT, ZONE,
};
use crate::output::sample_indices;
use crate::scenario::Scenario;
use crate::sim::RunRecord;
use anyhow::{anyhow, Result};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

fn pe<E: std::fmt::Debug>(e: E) -> anyhow::Error {
    anyhow!("plotting: {e:?}")
}

/// One line series: label, colour, dashed?, points (x, y).
pub struct Series<'a> {
    /// Legend label ("" for none).
    pub label: &'a str,
    /// Colour.
    pub color: RGBColor,
    /// Points.
    pub points: Vec<(f64, f64)>,
}

fn bounds(series: &[Series]) -> ((f64, f64), (f64, f64)) {
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for s in series {
        for &(x, y) in &s.points {
            if x.is_finite() && y.is_finite() {
                x0 = x0.min(x);
                x1 = x1.max(x);
                y0 = y0.min(y);
                y1 = y1.max(y);
            }
        }
    }
    if !x0.is_finite() {
        return ((0.0, 1.0), (0.0, 1.0));
    }
    if x1 - x0 < 1e-12 {
        x1 = x0 + 1.0;
    }
    let pad = ((y1 - y0) * 0.08).max(1e-6);
    ((x0, x1), (y0 - pad, y1 + pad))
}

/// Draw a line chart into an area.
pub fn line_chart<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
    title_px: u32,
) -> Result<()> {
    let ((x0, x1), (y0, y1)) = bounds(series);
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", title_px))
        .margin(6)
        .x_label_area_size(34)
        .y_label_area_size(58)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(pe)?;
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc(y_label)
        .label_style(("sans-serif", 12))
        .axis_desc_style(("sans-serif", 13))
        .x_labels(6)
        .y_labels(5)
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(pe)?;
    let mut any_label = false;
    for s in series {
        let c = s.color;
        let ls = chart
            .draw_series(LineSeries::new(s.points.iter().copied(), c.stroke_width(1)))
            .map_err(pe)?;
        if !s.label.is_empty() {
            any_label = true;
            ls.label(s.label).legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2))
            });
        }
    }
    if any_label {
        crate::draw::legend(&mut chart, SeriesLabelPosition::UpperRight)?;
    }
    Ok(())
}

fn side_name(i: usize) -> &'static str {
    if i & 1 == 0 {
        "left"
    } else {
        "right"
    }
}

/// CPG outputs x̂_i (shown as x-hat) of all oscillators (the paper's figure of 16 traces): 8 rows (segments, head
/// first) × 2 columns (left, right).
fn cpg_outputs<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    rec: &RunRecord,
    idx: &[usize],
) -> Result<()> {
    let tr = &rec.trace;
    let n = tr.x_hat.len();
    let (top, rest) = root.split_vertically(36);
    top.titled("CPG outputs (motoneuron output x-hat = r + x) per oscillator; left column: left side, right column: right side", ("sans-serif", 18))
        .map_err(pe)?;
    let rows = n.div_ceil(2);
    let cells = rest.split_evenly((rows, 2));
    for (i, cell) in cells.iter().enumerate().take(n) {
        let pts: Vec<(f64, f64)> = idx
            .iter()
            .map(|&k| (tr.time_s[k], tr.x_hat[i][k]))
            .collect();
        let color = if i & 1 == 0 { LEFT } else { RIGHT };
        line_chart(
            cell,
            &format!("oscillator {i} (segment {}, {})", i / 2, side_name(i)),
            "t (s)",
            "x-hat (state units)",
            &[Series {
                label: "",
                color,
                points: pts,
            }],
            13,
        )?;
    }
    Ok(())
}

/// Joint angles q_k (measured) vs the targets that acted (rad), head joint first.
fn joints<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    rec: &RunRecord,
    idx: &[usize],
) -> Result<()> {
    let b = rec.body.as_ref().ok_or_else(|| anyhow!("no body"))?;
    let s = &b.swim;
    let nj = s.n_joints;
    let (top, rest) = root.split_vertically(36);
    top.titled("Joint angles vs targets", ("sans-serif", 18))
        .map_err(pe)?;
    let cells = rest.split_evenly((nj.div_ceil(2), 2));
    for (j, cell) in cells.iter().enumerate().take(nj) {
        let q: Vec<(f64, f64)> = idx
            .iter()
            .map(|&k| (s.time_s[k + 1], s.joint_angles_rad[(k + 1) * nj + j]))
            .collect();
        let t: Vec<(f64, f64)> = idx
            .iter()
            .map(|&k| (s.time_s[k + 1], b.active_targets_rad[(k + 1) * nj + j]))
            .collect();
        line_chart(
            cell,
            &format!("joint {j}{}", if j == 0 { " (head)" } else { "" }),
            "t (s)",
            "angle (rad)",
            &[
                Series {
                    label: "target",
                    color: REF,
                    points: t,
                },
                Series {
                    label: "measured q",
                    color: LEFT,
                    points: q,
                },
            ],
            13,
        )?;
    }
    Ok(())
}

/// Drives (commanded and scheduled) and heading (head yaw, R_z, target) over time.
fn drives_heading<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    rec: &RunRecord,
    scn: &Scenario,
    idx: &[usize],
) -> Result<()> {
    let tr = &rec.trace;
    let areas = root.split_evenly((2, 1));
    let pick = |f: &dyn Fn(usize) -> f64| {
        idx.iter()
            .map(|&k| (tr.time_s[k], f(k)))
            .collect::<Vec<_>>()
    };
    line_chart(
        &areas[0],
        "Drives",
        "t (s)",
        "drive (unitless)",
        &[
            Series {
                label: "left scheduled",
                color: RGBColor(150, 190, 220),
                points: pick(&|k| rec.scheduled[k].left),
            },
            Series {
                label: "right scheduled",
                color: RGBColor(235, 160, 160),
                points: pick(&|k| rec.scheduled[k].right),
            },
            Series {
                label: "left commanded",
                color: LEFT,
                points: pick(&|k| tr.drives[k].left),
            },
            Series {
                label: "right commanded",
                color: RIGHT,
                points: pick(&|k| tr.drives[k].right),
            },
        ],
        16,
    )?;
    if let Some(b) = &rec.body {
        let yaw = pick(&|k| b.swim.head_yaw_rad[k + 1].to_degrees());
        let rz = pick(&|k| b.averaged_yaw_rad[k + 1].to_degrees());
        let tgt = pick(&|_| scn.control.target_heading_deg);
        line_chart(
            &areas[1],
            "Heading",
            "t (s)",
            "heading (deg, counter-clockwise)",
            &[
                Series {
                    label: "head yaw",
                    color: RGBColor(160, 160, 160),
                    points: yaw,
                },
                Series {
                    label: "R_z (0.5 s mean)",
                    color: BLACK,
                    points: rz,
                },
                Series {
                    label: "target",
                    color: RGBColor(44, 160, 44),
                    points: tgt,
                },
            ],
            16,
        )?;
    }
    Ok(())
}

/// Trajectory of the head and the centre of mass from above, with the water zones.
fn trajectory<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    rec: &RunRecord,
    scn: &Scenario,
    size: (u32, u32),
) -> Result<()> {
    let b = rec.body.as_ref().ok_or_else(|| anyhow!("no body"))?;
    let ((x0, x1), (y0, y1)) = fit_aspect(
        world_bounds(rec, scn),
        size.0 as f64 - 90.0,
        size.1 as f64 - 90.0,
    );
    let mut chart = ChartBuilder::on(root)
        .caption("Trajectory seen from above", ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(pe)?;
    chart
        .configure_mesh()
        .x_desc("x (m)")
        .y_desc("y (m)")
        .label_style(("sans-serif", 12))
        .axis_desc_style(("sans-serif", 14))
        .light_line_style(RGBColor(238, 238, 238))
        .draw()
        .map_err(pe)?;
    for z in &scn.water.zones {
        let v = z.velocity_mps;
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [(z.min_m[0], z.min_m[1]), (z.max_m[0], z.max_m[1])],
                ZONE.mix(0.35).filled(),
            )))
            .map_err(pe)?
            .label(format!("zone {} ({:+.2}, {:+.2}) m/s", z.name, v[0], v[1]))
            .legend(|(x, y)| Rectangle::new([(x, y - 5), (x + 14, y + 5)], ZONE.mix(0.6).filled()));
    }
    let s = &b.swim;
    chart
        .draw_series(LineSeries::new(
            s.head_position_m.iter().step_by(5).map(|p| (p[0], p[1])),
            LEFT.stroke_width(1),
        ))
        .map_err(pe)?
        .label("head")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], LEFT.stroke_width(2)));
    chart
        .draw_series(LineSeries::new(
            s.com_position_m.iter().step_by(5).map(|p| (p[0], p[1])),
            RIGHT.stroke_width(2),
        ))
        .map_err(pe)?
        .label("centre of mass")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], RIGHT.stroke_width(2)));
    if let Some(last) = b.shape.last() {
        draw_body(&mut chart, &b.model, last, RGBColor(60, 60, 60))?;
    }
    let p0 = s.com_position_m[0];
    chart
        .draw_series(std::iter::once(Circle::new(
            (p0[0], p0[1]),
            4,
            BLACK.filled(),
        )))
        .map_err(pe)?
        .label("start (COM)")
        .legend(|(x, y)| Circle::new((x + 8, y), 4, BLACK.filled()));
    crate::draw::legend(&mut chart, SeriesLabelPosition::UpperLeft)?;
    Ok(())
}

/// Spike raster of one oscillator population.
fn raster<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    rec: &RunRecord,
    window_s: f64,
) -> Result<()> {
    let sp = rec.spikes.as_ref().ok_or_else(|| anyhow!("no spikes"))?;
    let t1 = rec.trace.time_s.last().copied().unwrap_or(1.0);
    let t0 = (t1 - window_s).max(0.0);
    let n = sp.times_s.len().max(1);
    let mut chart = ChartBuilder::on(root)
        .caption(
            format!("Spike raster: {}", sp.population),
            ("sans-serif", 18),
        )
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(t0..t1, 0.0..n as f64)
        .map_err(pe)?;
    chart
        .configure_mesh()
        .x_desc("t (s)")
        .y_desc("neuron")
        .label_style(("sans-serif", 12))
        .axis_desc_style(("sans-serif", 14))
        .draw()
        .map_err(pe)?;
    for (i, ts) in sp.times_s.iter().enumerate() {
        chart
            .draw_series(ts.iter().filter(|&&t| t >= t0).map(|&t| {
                PathElement::new(
                    vec![(t, i as f64 + 0.1), (t, i as f64 + 0.9)],
                    BLACK.stroke_width(1),
                )
            }))
            .map_err(pe)?;
    }
    Ok(())
}

/// Write every plot that applies; returns the file names written.
pub fn write_plots(dir: &Path, rec: &RunRecord, scn: &Scenario) -> Result<Vec<String>> {
    init_fonts();
    let idx = sample_indices(rec, scn.output.sample_dt_s);
    let mut files = Vec::new();
    if rec.trace.is_empty() {
        return Ok(files);
    }
    files.extend(png_and_svg!(
        pe,
        dir,
        "cpg_outputs",
        (1100u32, 1500u32),
        |r: &DrawingArea<_, Shift>| cpg_outputs(r, rec, &idx)
    ));
    files.extend(png_and_svg!(
        pe,
        dir,
        "drives_heading",
        (1000u32, 760u32),
        |r: &DrawingArea<_, Shift>| drives_heading(r, rec, scn, &idx)
    ));
    if rec.spikes.is_some() {
        files.extend(png_and_svg!(
            pe,
            dir,
            "spike_raster",
            (1000u32, 500u32),
            |r: &DrawingArea<_, Shift>| raster(r, rec, scn.output.raster_window_s)
        ));
    }
    if rec.body.is_some() {
        files.extend(png_and_svg!(
            pe,
            dir,
            "joints",
            (1100u32, 1200u32),
            |r: &DrawingArea<_, Shift>| joints(r, rec, &idx)
        ));
        let size = (900u32, 720u32);
        files.extend(png_and_svg!(
            pe,
            dir,
            "trajectory",
            size,
            |r: &DrawingArea<_, Shift>| trajectory(r, rec, scn, size)
        ));
    }
    Ok(files)
}
