//! The robot seen from above: an animated GIF (body, head trail, water zones, time stamp) and a
//! snapshot strip like the paper's figure of robot configurations (one snapshot every 160 ms),
//! drawn in a frame that moves with the centre of mass and turns with the mean segment heading.

use crate::draw::{draw_body, fit_aspect, init_fonts, png_and_svg, world_bounds, LEFT, ZONE};
use crate::output::write_atomic;
use crate::scenario::Scenario;
use crate::sim::{BodyRecord, RunRecord};
use anyhow::{anyhow, Result};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

fn pe<E: std::fmt::Debug>(e: E) -> anyhow::Error {
    anyhow!("drawing: {e:?}")
}

fn com_of(b: &BodyRecord, j: usize) -> [f64; 2] {
    // Shape sample j was taken at the same time as swim sample round(t/dt).
    let t = b.shape_time_s[j];
    let k = b
        .swim
        .time_s
        .partition_point(|&x| x < t - 1e-9)
        .min(b.swim.len() - 1);
    b.swim.com_position_m[k]
}

fn draw_frame<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    b: &BodyRecord,
    scn: &Scenario,
    j: usize,
    view: ((f64, f64), (f64, f64)),
) -> Result<()> {
    root.fill(&WHITE).map_err(pe)?;
    let ((x0, x1), (y0, y1)) = view;
    let mut chart = ChartBuilder::on(root)
        .margin(6)
        .x_label_area_size(28)
        .y_label_area_size(40)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(pe)?;
    chart
        .configure_mesh()
        .x_desc("x (m)")
        .y_desc("y (m)")
        .label_style(("sans-serif", 11))
        .axis_desc_style(("sans-serif", 12))
        .light_line_style(RGBColor(236, 236, 236))
        .bold_line_style(RGBColor(215, 215, 215))
        .draw()
        .map_err(pe)?;
    for z in &scn.water.zones {
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [(z.min_m[0], z.min_m[1]), (z.max_m[0], z.max_m[1])],
                ZONE.mix(0.35).filled(),
            )))
            .map_err(pe)?;
    }
    let t = b.shape_time_s[j];
    let k = b
        .swim
        .time_s
        .partition_point(|&x| x < t - 1e-9)
        .min(b.swim.len() - 1);
    chart
        .draw_series(LineSeries::new(
            b.swim.head_position_m[..=k]
                .iter()
                .step_by(10)
                .map(|p| (p[0], p[1])),
            LEFT.stroke_width(1),
        ))
        .map_err(pe)?;
    draw_body(&mut chart, &b.model, &b.shape[j], RGBColor(110, 110, 110))?;
    root.draw(&Text::new(
        format!("t = {t:.2} s"),
        (50, 10),
        ("sans-serif", 16).into_font().color(&BLACK),
    ))
    .map_err(pe)?;
    Ok(())
}

/// Write `robot.gif`; returns the number of frames.
pub fn write_gif(path: &Path, rec: &RunRecord, scn: &Scenario) -> Result<usize> {
    init_fonts();
    let b = rec
        .body
        .as_ref()
        .ok_or_else(|| anyhow!("no body to animate"))?;
    if b.shape.is_empty() {
        return Ok(0);
    }
    let w = scn.output.gif_width_px;
    let h = (w as f64 * 0.75).round() as u32;
    let full = world_bounds(rec, scn);
    let follow = (full.0 .1 - full.0 .0) > 4.0 || (full.1 .1 - full.1 .0) > 3.0;
    let t_end = *b.shape_time_s.last().unwrap_or(&0.0);
    let frame_dt = scn.output.gif_speed / scn.output.gif_fps;
    let n_frames = ((t_end / frame_dt).floor() as usize + 1).min(600);
    let delay = (100.0 / scn.output.gif_fps).round().max(2.0) as u16;
    write_atomic(path, |wr| {
        let mut enc = gif::Encoder::new(wr, w as u16, h as u16, &[])?;
        enc.set_repeat(gif::Repeat::Infinite)?;
        let mut buf = vec![255u8; (w * h * 3) as usize];
        for f in 0..n_frames {
            let t = f as f64 * frame_dt;
            let j = b
                .shape_time_s
                .partition_point(|&x| x < t - 1e-9)
                .min(b.shape.len() - 1);
            let view = if follow {
                let c = com_of(b, j);
                fit_aspect(
                    ((c[0] - 2.0, c[0] + 2.0), (c[1] - 1.5, c[1] + 1.5)),
                    w as f64 - 46.0,
                    h as f64 - 34.0,
                )
            } else {
                fit_aspect(full, w as f64 - 46.0, h as f64 - 34.0)
            };
            {
                let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
                draw_frame(&root, b, scn, j, view)?;
                root.present().map_err(pe)?;
            }
            let mut frame = gif::Frame::from_rgb_speed(w as u16, h as u16, &buf, 20);
            frame.delay = delay;
            enc.write_frame(&frame)?;
        }
        Ok(())
    })?;
    Ok(n_frames)
}

/// Times of the snapshots (s): `snapshot_count` of them, `snapshot_interval_s` apart.
pub fn snapshot_times(scn: &Scenario, t_end: f64) -> Vec<f64> {
    let o = &scn.output;
    let span = o.snapshot_interval_s * (o.snapshot_count.saturating_sub(1)) as f64;
    let start = if o.snapshot_start_s >= 0.0 {
        o.snapshot_start_s
    } else {
        (t_end - span).max(0.0)
    };
    (0..o.snapshot_count)
        .map(|i| (start + i as f64 * o.snapshot_interval_s).min(t_end))
        .collect()
}

fn strip<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    b: &BodyRecord,
    times: &[f64],
) -> Result<()> {
    let (top, rest) = root.split_vertically(34);
    top.titled(
        "Robot configurations (body frame, moving with the centre of mass)",
        ("sans-serif", 16),
    )
    .map_err(pe)?;
    let rows = rest.split_evenly((times.len(), 1));
    let last = times.len() - 1;
    for (r, (area, &t)) in rows.iter().zip(times).enumerate() {
        let j = b
            .shape_time_s
            .partition_point(|&x| x < t - 1e-9)
            .min(b.shape.len() - 1);
        let c = com_of(b, j);
        let heading = b.shape[j].iter().map(|p| p[2]).sum::<f64>() / b.shape[j].len() as f64;
        let (s, co) = (-heading).sin_cos();
        let local: Vec<[f64; 3]> = b.shape[j]
            .iter()
            .map(|p| {
                let (dx, dy) = (p[0] - c[0], p[1] - c[1]);
                [co * dx - s * dy, s * dx + co * dy, p[2] - heading]
            })
            .collect();
        let mut chart = ChartBuilder::on(area)
            .margin(3)
            .x_label_area_size(if r == last { 30 } else { 0 })
            .y_label_area_size(48)
            .build_cartesian_2d(-0.6..0.6, -0.15..0.15)
            .map_err(pe)?;
        let mut mesh = chart.configure_mesh();
        mesh.y_desc("lateral (m)")
            .label_style(("sans-serif", 10))
            .axis_desc_style(("sans-serif", 11))
            .y_labels(3)
            .light_line_style(RGBColor(240, 240, 240));
        if r == last {
            mesh.x_desc("along the body (m), head to the right");
        }
        mesh.draw().map_err(pe)?;
        draw_body(&mut chart, &b.model, &local, RGBColor(110, 110, 110))?;
        area.draw(&Text::new(
            format!("t = {t:.2} s"),
            (56, 4),
            ("sans-serif", 12).into_font().color(&BLACK),
        ))
        .map_err(pe)?;
    }
    Ok(())
}

/// Write the snapshot strip as `snapshots.png` and `snapshots.svg`; returns the file names.
pub fn write_snapshots(dir: &Path, rec: &RunRecord, scn: &Scenario) -> Result<Vec<String>> {
    init_fonts();
    let b = rec.body.as_ref().ok_or_else(|| anyhow!("no body"))?;
    let t_end = *b.shape_time_s.last().unwrap_or(&0.0);
    let times = snapshot_times(scn, t_end);
    let size = (760u32, 34 + 110 * times.len() as u32 + 30);
    Ok(png_and_svg!(
        pe,
        dir,
        "snapshots",
        size,
        |r: &DrawingArea<_, Shift>| strip(r, b, &times)
    ))
}
