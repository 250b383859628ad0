//! The figures of a sweep, each as PNG (rendered with the embedded font, see [`crate::draw`])
//! and SVG, drawn from its [`Table`].
//!
//! Only rows whose status is [`TaskStatus::Done`] and that have a (finite) value of a metric
//! count. Rows that agree on every axis except the one named exactly `seed` (the replicate axis)
//! are replicates: a figure shows their mean, and where there are two or more, ± 1 sample
//! standard deviation (n − 1) as whiskers with caps ([`group_stats`]).
//!
//! The other axes are *numeric* when every value is a number, *categorical* otherwise. The
//! number of numeric axes picks the figure, one per metric (`<metric>` below is the metric path
//! and `<axis>` the axis key, each with every character other than a letter, a digit, `-` or `_`,
//! dots included, replaced by `_`):
//!
//! - **none** (only seeds, or only categorical axes): the mean ± s.d. per combination of the
//!   categorical values, as points with whiskers, the categories along x: `<metric>.png`;
//! - **one**: a line chart of the mean ± s.d. against that axis, one series (colour and legend
//!   entry) per combination of the categorical axes; the x axis is logarithmic when every x is
//!   positive and max/min ≥ 10: `<metric>_vs_<axis>.png`;
//! - **two**: a heat map of the mean, the first numeric axis (in the table's order) along x, the
//!   second along y, one equal-size cell per grid value, the mean (and ± s.d.) written in each
//!   cell, cells without a value grey with "n/a", and a colour bar. The colour map is viridis,
//!   or blue–white–red centred on 0 when the metric's means have both signs (e.g. a turn rate:
//!   clockwise vs anticlockwise). The scale is the same in every heat map of one metric. One
//!   heat map per combination of the categorical axes: `<metric>_heatmap.png` without
//!   categorical axes, `<metric>_heatmap_<cat>_<value>[_<cat>_<value>…].png` with them;
//! - **more than two**: no figure (the caller says so); [`write_plots`] returns no file.
//!
//! Each PNG has its SVG twin of the same stem. A metric that no finished task has a value of
//! still gets its figures, saying so in words. A table without rows or metrics gets none.

use super::table::{AxisValue, Row, Table, TaskStatus};
use crate::draw::{init_fonts, png_and_svg, LEFT, REF, RIGHT};
use anyhow::{anyhow, Context, Result};
use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::collections::{HashMap, HashSet};
use std::path::Path;

/// The name of the replicate axis.
pub const SEED_AXIS: &str = "seed";

/// Size of the line and category charts (px).
const CHART_SIZE: (u32, u32) = (800, 500);
/// Size of the heat maps (px).
const HEATMAP_SIZE: (u32, u32) = (800, 560);
/// What a figure of a metric without any value says.
const NO_VALUE: &str = "no finished task has a value";
/// Colour of the heat map cells without a value.
const MISSING: RGBColor = RGBColor(200, 200, 200);

/// Colours of the series, in order (the first two are the run plots' left and right).
const PALETTE: [RGBColor; 10] = [
    LEFT,
    RIGHT,
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    REF,
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

/// A diverging blue–white–red map (ColorBrewer's RdBu, reversed), sampled evenly; white is the
/// middle.
const DIVERGING: [RGBColor; 11] = [
    RGBColor(5, 48, 97),
    RGBColor(33, 102, 172),
    RGBColor(67, 147, 195),
    RGBColor(146, 197, 222),
    RGBColor(209, 229, 240),
    RGBColor(247, 247, 247),
    RGBColor(253, 219, 199),
    RGBColor(244, 165, 130),
    RGBColor(214, 96, 77),
    RGBColor(178, 24, 43),
    RGBColor(103, 0, 31),
];

fn pe<E: std::fmt::Debug>(e: E) -> anyhow::Error {
    anyhow!("plotting a sweep: {e:?}")
}

/// The mean and spread over seeds of one metric for one group of replicates.
#[derive(Debug, Clone, PartialEq)]
pub struct GroupStat {
    /// The values of the axes other than `seed`, in the order of [`Table::axes`] without it.
    pub values: Vec<AxisValue>,
    /// How many rows of the group have a value of the metric.
    pub n: usize,
    /// Their mean; `None` when none has one.
    pub mean: Option<f64>,
    /// Their sample standard deviation (n − 1); `None` for n < 2.
    pub std: Option<f64>,
}

/// The indices (into [`Table::axes`]) of the axes other than `seed`.
fn non_seed_axes(table: &Table) -> Vec<usize> {
    (0..table.axes.len())
        .filter(|&i| table.axes[i] != SEED_AXIS)
        .collect()
}

/// The value of axis `i` of a row (an empty text where the row lacks it).
fn axis_value(row: &Row, i: usize) -> AxisValue {
    row.values
        .get(i)
        .cloned()
        .unwrap_or_else(|| AxisValue::Text(String::new()))
}

/// A row's values of the axes `keep`.
fn key_of(row: &Row, keep: &[usize]) -> Vec<AxisValue> {
    keep.iter().map(|&i| axis_value(row, i)).collect()
}

/// A hashable text that tells values apart (numbers and texts apart, numbers exactly).
fn key_text(values: &[AxisValue]) -> String {
    format!("{values:?}")
}

/// A row's finite value of metric `metric`.
fn metric_value(row: &Row, metric: usize) -> Option<f64> {
    row.metrics
        .get(metric)
        .copied()
        .flatten()
        .filter(|v| v.is_finite())
}

/// Mean and sample standard deviation of some values.
fn mean_std(v: &[f64]) -> (Option<f64>, Option<f64>) {
    if v.is_empty() {
        return (None, None);
    }
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let std = (v.len() >= 2)
        .then(|| (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt());
    (Some(mean), std)
}

/// Mean and spread over seeds of metric `metric` (an index into [`Table::metrics`]): one
/// [`GroupStat`] per group of `Done` rows that agree on every axis other than `seed`, in the
/// order of their first row. A group whose rows have no value has `n = 0` and no mean.
pub fn group_stats(table: &Table, metric: usize) -> Vec<GroupStat> {
    let keep = non_seed_axes(table);
    let mut index: HashMap<String, usize> = HashMap::new();
    let mut groups: Vec<(Vec<AxisValue>, Vec<f64>)> = Vec::new();
    for row in table.rows.iter().filter(|r| r.status == TaskStatus::Done) {
        let key = key_of(row, &keep);
        let g = *index.entry(key_text(&key)).or_insert_with(|| {
            groups.push((key, Vec::new()));
            groups.len() - 1
        });
        if let Some(v) = metric_value(row, metric) {
            groups[g].1.push(v);
        }
    }
    groups
        .into_iter()
        .map(|(values, v)| {
            let (mean, std) = mean_std(&v);
            GroupStat {
                values,
                n: v.len(),
                mean,
                std,
            }
        })
        .collect()
}

/// The shape of a table: which of the non-seed axes are numeric, the combinations of the
/// categorical ones, the grid of the numeric ones, and the replicates.
struct Layout {
    /// Keys of the non-seed axes (their order in [`GroupStat::values`]).
    keys: Vec<String>,
    /// Positions (in `keys`) of the numeric axes.
    numeric: Vec<usize>,
    /// Positions (in `keys`) of the categorical axes.
    categorical: Vec<usize>,
    /// The distinct combinations of the categorical values over all rows, in order of first
    /// appearance (one empty combination without categorical axes).
    combos: Vec<Vec<AxisValue>>,
    /// The distinct values of each numeric axis over all rows, ascending.
    grids: Vec<Vec<f64>>,
    /// The number of distinct seeds when `seed` is an axis.
    seeds: Option<usize>,
}

impl Layout {
    fn of(table: &Table) -> Layout {
        let keep = non_seed_axes(table);
        let keys: Vec<String> = keep.iter().map(|&i| table.axes[i].clone()).collect();
        let (mut numeric, mut categorical) = (Vec::new(), Vec::new());
        for (k, &i) in keep.iter().enumerate() {
            if table
                .rows
                .iter()
                .all(|r| matches!(r.values.get(i), Some(AxisValue::Num(_))))
            {
                numeric.push(k);
            } else {
                categorical.push(k);
            }
        }
        let mut seen = HashSet::new();
        let mut combos = Vec::new();
        for row in &table.rows {
            let c: Vec<AxisValue> = categorical
                .iter()
                .map(|&k| axis_value(row, keep[k]))
                .collect();
            if seen.insert(key_text(&c)) {
                combos.push(c);
            }
        }
        if combos.is_empty() {
            combos.push(Vec::new());
        }
        let grids = numeric
            .iter()
            .map(|&k| {
                let mut v: Vec<f64> = table
                    .rows
                    .iter()
                    .filter_map(|r| r.values.get(keep[k]).and_then(AxisValue::num))
                    .filter(|x| x.is_finite())
                    .collect();
                v.sort_by(f64::total_cmp);
                v.dedup();
                v
            })
            .collect();
        let seeds = table.axes.iter().position(|a| a == SEED_AXIS).map(|s| {
            let distinct: HashSet<String> = table
                .rows
                .iter()
                .map(|r| key_text(&[axis_value(r, s)]))
                .collect();
            distinct.len()
        });
        Layout {
            keys,
            numeric,
            categorical,
            combos,
            grids,
            seeds,
        }
    }

    /// The categorical values of a group.
    fn combo_of(&self, s: &GroupStat) -> Vec<AxisValue> {
        self.categorical
            .iter()
            .map(|&k| s.values[k].clone())
            .collect()
    }

    /// "cat = value, …" of a combination ("" without categorical axes).
    fn combo_label(&self, combo: &[AxisValue]) -> String {
        self.categorical
            .iter()
            .zip(combo)
            .map(|(&k, v)| format!("{} = {v}", self.keys[k]))
            .collect::<Vec<_>>()
            .join(", ")
    }

    /// "_cat_value…" of a combination, for file names.
    fn combo_stem(&self, combo: &[AxisValue]) -> String {
        self.categorical
            .iter()
            .zip(combo)
            .map(|(&k, v)| format!("_{}_{}", sanitize(&self.keys[k]), sanitize(&v.to_string())))
            .collect()
    }

    /// What the points of a figure are: "mean ± s.d. over N seeds" (`spread`) or "mean over N
    /// seeds", or "one run per point".
    fn replicates(&self, spread: bool) -> String {
        match self.seeds {
            Some(n) => format!(
                "mean{} over {n} seed{}",
                if spread { " ± s.d." } else { "" },
                if n == 1 { "" } else { "s" }
            ),
            None => "one run per point".into(),
        }
    }
}

/// A file-name-safe form of a key or value: every character other than an ASCII letter, a digit,
/// `-` or `_` becomes `_`.
fn sanitize(s: &str) -> String {
    let out: String = s
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect();
    if out.is_empty() {
        "_".into()
    } else {
        out
    }
}

/// A number in about 3 significant digits, without trailing zeros.
fn fmt_num(v: f64) -> String {
    fmt_sig(v, 3)
}

/// A number in about `sig` significant digits, without trailing zeros (in scientific notation
/// below 0.001 and from 10⁶).
fn fmt_sig(v: f64, sig: usize) -> String {
    if !v.is_finite() {
        return "-".into();
    }
    if v == 0.0 {
        return "0".into();
    }
    let trim = |s: String| {
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    };
    let a = v.abs();
    let sig = sig.max(1);
    if !(1e-3..1e6).contains(&a) {
        let s = format!("{v:.*e}", sig - 1);
        return match s.split_once('e') {
            Some((m, e)) => format!("{}e{e}", trim(m.to_string())),
            None => s,
        };
    }
    let d = (sig as i32 - 1 - a.log10().floor() as i32).clamp(0, sig as i32 + 2) as usize;
    trim(format!("{v:.d$}"))
}

/// The label of a grid value: its exact text when short, else 4 significant digits.
fn grid_label(v: f64) -> String {
    let exact = AxisValue::Num(v).to_string();
    if exact.len() <= 8 {
        exact
    } else {
        fmt_sig(v, 4)
    }
}

/// A range around `lo..hi` padded by `frac` of its span on each side, or by a small amount when
/// the span is (nearly) zero.
fn pad_range(lo: f64, hi: f64, frac: f64) -> (f64, f64) {
    let span = hi - lo;
    if span.abs() < 1e-12 * lo.abs().max(hi.abs()).max(1e-300) || span <= 0.0 {
        let p = (lo.abs() * 0.05).max(1e-3);
        (lo - p, hi + p)
    } else {
        (lo - frac * span, hi + frac * span)
    }
}

/// The label of the tick at `v` of a categorical axis (cells at 0, 1, …): `labels[v]` at
/// integers, "" elsewhere.
fn index_label(labels: &[String], v: f64) -> String {
    let i = v.round();
    if (v - i).abs() > 1e-6 || i < 0.0 {
        return String::new();
    }
    labels.get(i as usize).cloned().unwrap_or_default()
}

/// A colour map: viridis over `lo..hi`, or diverging blue–white–red centred on 0.
#[derive(Debug, Clone, Copy)]
struct ColorScale {
    lo: f64,
    hi: f64,
    diverging: bool,
}

impl ColorScale {
    /// The scale for some values: diverging when they have both signs (symmetric about 0),
    /// viridis over their range otherwise (padded when they are all equal).
    fn of(values: impl Iterator<Item = f64>) -> Option<ColorScale> {
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for v in values.filter(|v| v.is_finite()) {
            lo = lo.min(v);
            hi = hi.max(v);
        }
        if !lo.is_finite() {
            return None;
        }
        if lo < 0.0 && hi > 0.0 {
            let a = lo.abs().max(hi);
            return Some(ColorScale {
                lo: -a,
                hi: a,
                diverging: true,
            });
        }
        let (lo, hi) = pad_range(lo, hi, 0.0);
        Some(ColorScale {
            lo,
            hi,
            diverging: false,
        })
    }

    fn color(&self, v: f64) -> RGBColor {
        use plotters::style::colors::colormaps::{ColorMap, DerivedColorMap, ViridisRGB};
        let v = v.clamp(self.lo, self.hi);
        if self.diverging {
            DerivedColorMap::new(&DIVERGING).get_color_normalized(v, self.lo, self.hi)
        } else {
            ViridisRGB.get_color_normalized(v, self.lo, self.hi)
        }
    }
}

/// Black or white, whichever reads better on `c`.
fn text_color(c: RGBColor) -> RGBColor {
    let l = 0.299 * c.0 as f64 + 0.587 * c.1 as f64 + 0.114 * c.2 as f64;
    if l > 140.0 {
        BLACK
    } else {
        WHITE
    }
}

fn centered(size: f64, color: RGBColor) -> TextStyle<'static> {
    ("sans-serif", size)
        .into_font()
        .color(&color)
        .pos(Pos::new(HPos::Center, VPos::Center))
}

/// A figure without data: its title and a sentence in the middle.
fn no_value<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, title: &str) -> Result<()> {
    let (top, rest) = root.split_vertically(40);
    top.titled(title, ("sans-serif", 17)).map_err(pe)?;
    let (w, h) = rest.dim_in_pixel();
    rest.draw(&Text::new(
        NO_VALUE,
        (w as i32 / 2, h as i32 / 2),
        centered(18.0, REF),
    ))
    .map_err(pe)?;
    Ok(())
}

/// One series of points with whiskers.
struct Points {
    label: String,
    color: RGBColor,
    /// (x, mean, s.d.), ascending in x.
    points: Vec<(f64, f64, Option<f64>)>,
}

/// The y range of some series: their means ± s.d., padded, with room at the top for the legend
/// (one row per labelled series).
fn y_range(series: &[Points]) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for &(_, m, s) in series.iter().flat_map(|s| &s.points) {
        let s = s.unwrap_or(0.0);
        lo = lo.min(m - s);
        hi = hi.max(m + s);
    }
    if !(lo.is_finite() && hi.is_finite()) {
        return (0.0, 1.0);
    }
    let (lo, hi) = pad_range(lo, hi, 0.08);
    let rows = series.iter().filter(|s| !s.label.is_empty()).count();
    let legend = if rows == 0 {
        0.0
    } else {
        0.03 + 0.06 * rows as f64
    };
    (lo, hi + legend * (hi - lo))
}

/// Draw series of means with whiskers (± s.d., capped) into a chart with x coordinates `x`;
/// `x_fmt` labels the x ticks, `lines` joins each series' points.
#[allow(clippy::too_many_arguments)]
fn points_chart<DB: DrawingBackend, X>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    x_label: &str,
    y_label: &str,
    x: X,
    x_labels: usize,
    x_fmt: &dyn Fn(&f64) -> String,
    series: &[Points],
    lines: bool,
) -> Result<()>
where
    X: AsRangedCoord<Value = f64>,
    X::CoordDescType: ValueFormatter<f64>,
{
    let (y0, y1) = y_range(series);
    let mut chart = ChartBuilder::on(root)
        .caption(title, ("sans-serif", 17))
        .margin(10)
        .x_label_area_size(44)
        .y_label_area_size(70)
        .build_cartesian_2d(x, y0..y1)
        .map_err(pe)?;
    let y_fmt = |v: &f64| fmt_num(*v);
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc(y_label)
        .label_style(("sans-serif", 12))
        .axis_desc_style(("sans-serif", 14))
        .x_labels(x_labels)
        .y_labels(6)
        .x_label_formatter(x_fmt)
        .y_label_formatter(&y_fmt)
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(pe)?;
    let mut any_label = false;
    for s in series {
        let c = s.color;
        let style = c.stroke_width(1);
        chart
            .draw_series(s.points.iter().filter_map(|&(x, m, sd)| {
                sd.filter(|&sd| sd > 0.0)
                    .map(|sd| PathElement::new(vec![(x, m - sd), (x, m + sd)], style))
            }))
            .map_err(pe)?;
        for sign in [-1.0, 1.0] {
            chart
                .draw_series(s.points.iter().filter_map(|&(x, m, sd)| {
                    sd.filter(|&sd| sd > 0.0).map(|sd| {
                        EmptyElement::at((x, m + sign * sd))
                            + PathElement::new(vec![(-4, 0), (4, 0)], style)
                    })
                }))
                .map_err(pe)?;
        }
        if lines {
            chart
                .draw_series(LineSeries::new(
                    s.points.iter().map(|&(x, m, _)| (x, m)),
                    c.stroke_width(2),
                ))
                .map_err(pe)?;
        }
        let dots = chart
            .draw_series(
                s.points
                    .iter()
                    .map(|&(x, m, _)| Circle::new((x, m), 3, c.filled())),
            )
            .map_err(pe)?;
        if !s.label.is_empty() {
            any_label = true;
            dots.label(s.label.as_str()).legend(move |(x, y)| {
                EmptyElement::at((x, y))
                    + PathElement::new(vec![(0, 0), (18, 0)], c.stroke_width(2))
                    + Circle::new((9, 0), 3, c.filled())
            });
        }
    }
    if any_label {
        crate::draw::legend(&mut chart, SeriesLabelPosition::UpperRight)?;
    }
    Ok(())
}

/// The line chart of a metric against the one numeric axis.
fn line_figure<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    table: &Table,
    lay: &Layout,
    metric: usize,
    stats: &[GroupStat],
) -> Result<()> {
    let xk = lay.numeric[0];
    let x_key = &lay.keys[xk];
    let m = &table.metrics[metric];
    let title = format!("{}: {m} vs {x_key} ({})", table.name, lay.replicates(true));
    let series: Vec<Points> = lay
        .combos
        .iter()
        .enumerate()
        .map(|(ci, combo)| {
            let mut points: Vec<(f64, f64, Option<f64>)> = stats
                .iter()
                .filter(|s| &lay.combo_of(s) == combo)
                .filter_map(|s| Some((s.values[xk].num()?, s.mean?, s.std)))
                .filter(|p| p.0.is_finite())
                .collect();
            points.sort_by(|a, b| a.0.total_cmp(&b.0));
            Points {
                label: lay.combo_label(combo),
                color: PALETTE[ci % PALETTE.len()],
                points,
            }
        })
        .filter(|s| !s.points.is_empty())
        .collect();
    let xs = series.iter().flat_map(|s| s.points.iter().map(|p| p.0));
    let (x0, x1) = xs.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
        (a.min(x), b.max(x))
    });
    if !x0.is_finite() {
        return no_value(root, &title);
    }
    let fmt = |v: &f64| fmt_num(*v);
    if x0 > 0.0 && x1 / x0 >= 10.0 {
        let r = (x1 / x0).powf(0.04);
        let x = (x0 / r..x1 * r).log_scale();
        let grid = &lay.grids[0];
        if grid.len() <= 12 {
            // Ticks at the grid values (a log axis has few of its own).
            let x = x.with_key_points(grid.clone());
            points_chart(root, &title, x_key, m, x, 12, &fmt, &series, true)
        } else {
            points_chart(root, &title, x_key, m, x, 8, &fmt, &series, true)
        }
    } else {
        let (a, b) = pad_range(x0, x1, 0.04);
        points_chart(root, &title, x_key, m, a..b, 8, &fmt, &series, true)
    }
}

/// The chart of a metric per category (no numeric axis).
fn category_figure<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    table: &Table,
    lay: &Layout,
    metric: usize,
    stats: &[GroupStat],
) -> Result<()> {
    let m = &table.metrics[metric];
    let title = format!("{}: {m} ({})", table.name, lay.replicates(true));
    let labels: Vec<String> = lay
        .combos
        .iter()
        .map(|c| {
            if c.is_empty() {
                "all tasks".to_string()
            } else {
                c.iter()
                    .map(|v| v.to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            }
        })
        .collect();
    let points: Vec<(f64, f64, Option<f64>)> = lay
        .combos
        .iter()
        .enumerate()
        .filter_map(|(i, combo)| {
            let s = stats.iter().find(|s| &lay.combo_of(s) == combo)?;
            Some((i as f64, s.mean?, s.std))
        })
        .collect();
    if points.is_empty() {
        return no_value(root, &title);
    }
    let x_label = lay
        .categorical
        .iter()
        .map(|&k| lay.keys[k].as_str())
        .collect::<Vec<_>>()
        .join(", ");
    let n = lay.combos.len();
    let fmt = |v: &f64| index_label(&labels, *v);
    points_chart(
        root,
        &title,
        &x_label,
        m,
        -0.5..n as f64 - 0.5,
        n.min(16),
        &fmt,
        &[Points {
            label: String::new(),
            color: LEFT,
            points,
        }],
        false,
    )
}

/// One heat map cell: mean and s.d.
type Cell = Option<(f64, Option<f64>)>;

/// The heat map of a metric over the two numeric axes, for one combination of the categorical
/// ones, coloured by `scale` (the metric's, shared by its heat maps).
fn heatmap_figure<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    table: &Table,
    lay: &Layout,
    metric: usize,
    stats: &[GroupStat],
    combo: &[AxisValue],
    scale: Option<ColorScale>,
) -> Result<()> {
    let (xk, yk) = (lay.numeric[0], lay.numeric[1]);
    let (xs, ys) = (&lay.grids[0], &lay.grids[1]);
    let m = &table.metrics[metric];
    let label = lay.combo_label(combo);
    let title = format!(
        "{}: {m} ({}){}{label}",
        table.name,
        lay.replicates(false).replace("per point", "per cell"),
        if label.is_empty() { "" } else { ", " },
    );
    let Some(scale) = scale else {
        return no_value(root, &title);
    };
    let (nx, ny) = (xs.len(), ys.len());
    let mut cells: Vec<Vec<Cell>> = vec![vec![None; nx]; ny];
    for s in stats.iter().filter(|s| lay.combo_of(s) == combo) {
        let (Some(x), Some(y), Some(mean)) = (s.values[xk].num(), s.values[yk].num(), s.mean)
        else {
            continue;
        };
        let i = xs.iter().position(|&v| v == x);
        let j = ys.iter().position(|&v| v == y);
        if let (Some(i), Some(j)) = (i, j) {
            cells[j][i] = Some((mean, s.std));
        }
    }

    let (top, rest) = root.split_vertically(40);
    top.titled(&title, ("sans-serif", 17)).map_err(pe)?;
    let (w, _) = rest.dim_in_pixel();
    let (main, bar) = rest.split_horizontally(w.saturating_sub(110));

    let x_labels: Vec<String> = xs.iter().map(|&v| grid_label(v)).collect();
    let y_labels: Vec<String> = ys.iter().map(|&v| grid_label(v)).collect();
    let fx = |v: &f64| index_label(&x_labels, *v);
    let fy = |v: &f64| index_label(&y_labels, *v);
    let mut chart = ChartBuilder::on(&main)
        .margin(10)
        .x_label_area_size(44)
        .y_label_area_size(70)
        .build_cartesian_2d(-0.5..nx as f64 - 0.5, -0.5..ny as f64 - 0.5)
        .map_err(pe)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc(lay.keys[xk].as_str())
        .y_desc(lay.keys[yk].as_str())
        .label_style(("sans-serif", 12))
        .axis_desc_style(("sans-serif", 14))
        .x_labels(nx.min(16))
        .y_labels(ny.min(16))
        .x_label_formatter(&fx)
        .y_label_formatter(&fy)
        .draw()
        .map_err(pe)?;
    let (pw, ph) = chart.plotting_area().dim_in_pixel();
    let (cw, ch) = (pw as f64 / nx as f64, ph as f64 / ny as f64);
    for (j, row) in cells.iter().enumerate() {
        for (i, cell) in row.iter().enumerate() {
            let (x, y) = (i as f64, j as f64);
            let fill = cell.map_or(MISSING, |(mean, _)| scale.color(mean));
            chart
                .draw_series([
                    Rectangle::new([(x - 0.5, y - 0.5), (x + 0.5, y + 0.5)], fill.filled()),
                    Rectangle::new([(x - 0.5, y - 0.5), (x + 0.5, y + 0.5)], WHITE),
                ])
                .map_err(pe)?;
            let (main_text, sd_text) = match cell {
                Some((mean, sd)) => (fmt_num(*mean), sd.map(|s| format!("± {}", fmt_num(s)))),
                None => ("n/a".to_string(), None),
            };
            let chars = main_text
                .chars()
                .count()
                .max(sd_text.as_ref().map_or(0, |s| s.chars().count()));
            let size = (ch * 0.3).min(cw / (0.62 * chars as f64 + 1.0)).min(14.0);
            if size < 7.0 {
                continue;
            }
            let color = text_color(fill);
            match sd_text.filter(|_| ch >= 2.6 * size + 4.0) {
                Some(sd) => {
                    let off = (0.65 * size).round() as i32;
                    chart
                        .draw_series(std::iter::once(
                            EmptyElement::at((x, y))
                                + Text::new(main_text, (0, -off), centered(size, color))
                                + Text::new(sd, (0, off), centered(size * 0.85, color)),
                        ))
                        .map_err(pe)?;
                }
                None => {
                    chart
                        .draw_series(std::iter::once(Text::new(
                            main_text,
                            (x, y),
                            centered(size, color),
                        )))
                        .map_err(pe)?;
                }
            }
        }
    }

    colour_bar(&bar, scale)
}

/// The colour bar of a heat map: the scale's colours from its low to its high end, with ticks.
fn colour_bar<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, scale: ColorScale) -> Result<()> {
    let mut bar = ChartBuilder::on(area)
        .margin_top(10)
        .margin_bottom(10)
        .margin_left(12)
        .margin_right(4)
        .x_label_area_size(44)
        .right_y_label_area_size(62)
        .build_cartesian_2d(0.0..1.0, scale.lo..scale.hi)
        .map_err(pe)?;
    let fmt = |v: &f64| fmt_num(*v);
    bar.configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_labels(7)
        .y_label_formatter(&fmt)
        .label_style(("sans-serif", 12))
        .draw()
        .map_err(pe)?;
    let bands = 128;
    let step = (scale.hi - scale.lo) / bands as f64;
    bar.draw_series((0..bands).map(|k| {
        let a = scale.lo + k as f64 * step;
        Rectangle::new(
            [(0.0, a), (1.0, a + step)],
            scale.color(a + 0.5 * step).filled(),
        )
    }))
    .map_err(pe)?;
    bar.draw_series(std::iter::once(Rectangle::new(
        [(0.0, scale.lo), (1.0, scale.hi)],
        BLACK.mix(0.5),
    )))
    .map_err(pe)?;
    Ok(())
}

/// Writes the sweep's figures into `dir` (created if missing), PNG + SVG each; returns the file
/// names written (relative to `dir`), sorted. Which figures: see the module's documentation. A
/// table without rows or metrics, or with more than two numeric axes, gets none (and `dir` is
/// not created).
pub fn write_plots(dir: &Path, table: &Table) -> Result<Vec<String>> {
    let lay = Layout::of(table);
    if table.rows.is_empty() || table.metrics.is_empty() || lay.numeric.len() > 2 {
        return Ok(Vec::new());
    }
    init_fonts();
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut used = HashSet::new();
    let mut unique = |stem: String| {
        let mut s = stem.clone();
        let mut k = 2;
        while !used.insert(s.clone()) {
            s = format!("{stem}_{k}");
            k += 1;
        }
        s
    };
    let mut files = Vec::new();
    for (mi, metric) in table.metrics.iter().enumerate() {
        let stats = group_stats(table, mi);
        let m = sanitize(metric);
        match lay.numeric.len() {
            0 => {
                let stem = unique(m);
                files.extend(png_and_svg!(
                    pe,
                    dir,
                    stem,
                    CHART_SIZE,
                    |r: &DrawingArea<_, Shift>| category_figure(r, table, &lay, mi, &stats)
                ));
            }
            1 => {
                let stem = unique(format!("{m}_vs_{}", sanitize(&lay.keys[lay.numeric[0]])));
                files.extend(png_and_svg!(
                    pe,
                    dir,
                    stem,
                    CHART_SIZE,
                    |r: &DrawingArea<_, Shift>| line_figure(r, table, &lay, mi, &stats)
                ));
            }
            _ => {
                let scale = ColorScale::of(stats.iter().filter_map(|s| s.mean));
                for combo in &lay.combos {
                    let stem = unique(format!("{m}_heatmap{}", lay.combo_stem(combo)));
                    files.extend(png_and_svg!(
                        pe,
                        dir,
                        stem,
                        HEATMAP_SIZE,
                        |r: &DrawingArea<_, Shift>| heatmap_figure(
                            r, table, &lay, mi, &stats, combo, scale
                        )
                    ));
                }
            }
        }
    }
    files.sort();
    Ok(files)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(
        index: usize,
        status: TaskStatus,
        values: Vec<AxisValue>,
        metrics: Vec<Option<f64>>,
    ) -> Row {
        let seed = values.iter().rev().find_map(AxisValue::num).unwrap_or(0.0) as u64;
        Row {
            index,
            id: format!("t{index}"),
            status,
            values,
            seed,
            metrics,
            error: None,
        }
    }

    fn num(x: f64) -> AxisValue {
        AxisValue::Num(x)
    }

    fn text(s: &str) -> AxisValue {
        AxisValue::Text(s.into())
    }

    fn table(axes: &[&str], metrics: &[&str], rows: Vec<Row>) -> Table {
        Table {
            name: "test sweep".into(),
            axes: axes.iter().map(|s| s.to_string()).collect(),
            metrics: metrics.iter().map(|s| s.to_string()).collect(),
            rows,
        }
    }

    fn strings(v: &[&str]) -> Vec<String> {
        v.iter().map(|s| s.to_string()).collect()
    }

    /// Decodes a PNG; returns its size.
    fn png_size(path: &Path) -> (u32, u32) {
        let bytes = std::fs::read(path).unwrap();
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
        let dec = png::Decoder::new(std::io::Cursor::new(bytes));
        let mut reader = dec.read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size()];
        let info = reader.next_frame(&mut buf).unwrap();
        (info.width, info.height)
    }

    #[test]
    fn group_stats_mean_and_sample_sd_over_seeds() {
        use TaskStatus::*;
        let t = table(
            &["drive", "seed"],
            &["speed"],
            vec![
                row(0, Done, vec![num(1.0), num(1.0)], vec![Some(1.0)]),
                row(1, Done, vec![num(2.0), num(1.0)], vec![Some(5.0)]),
                row(2, Done, vec![num(1.0), num(2.0)], vec![Some(2.0)]),
                row(3, Done, vec![num(2.0), num(2.0)], vec![None]),
                row(4, Done, vec![num(1.0), num(3.0)], vec![Some(3.0)]),
                row(5, Failed, vec![num(1.0), num(4.0)], vec![Some(100.0)]),
                row(6, Done, vec![num(2.0), num(3.0)], vec![Some(f64::NAN)]),
                row(7, Done, vec![num(3.0), num(1.0)], vec![None]),
                row(8, Pending, vec![num(4.0), num(1.0)], vec![None]),
            ],
        );
        let g = group_stats(&t, 0);
        assert_eq!(g.len(), 3, "{g:?}");
        assert_eq!(g[0].values, vec![num(1.0)]);
        assert_eq!(g[0].n, 3);
        assert!((g[0].mean.unwrap() - 2.0).abs() < 1e-12);
        assert!((g[0].std.unwrap() - 1.0).abs() < 1e-12);
        assert_eq!(
            g[1],
            GroupStat {
                values: vec![num(2.0)],
                n: 1,
                mean: Some(5.0),
                std: None
            }
        );
        assert_eq!(
            g[2],
            GroupStat {
                values: vec![num(3.0)],
                n: 0,
                mean: None,
                std: None
            }
        );
        // Two values: mean 3, s.d. sqrt(((1-3)^2 + (5-3)^2) / 1) = sqrt(8).
        let t2 = table(
            &["seed", "cpg.model"],
            &["a", "b"],
            vec![
                row(
                    0,
                    Done,
                    vec![num(1.0), text("x")],
                    vec![Some(9.0), Some(1.0)],
                ),
                row(
                    1,
                    Done,
                    vec![num(2.0), text("x")],
                    vec![Some(9.0), Some(5.0)],
                ),
            ],
        );
        let g = group_stats(&t2, 1);
        assert_eq!(g.len(), 1);
        assert_eq!(g[0].values, vec![text("x")]);
        assert!((g[0].mean.unwrap() - 3.0).abs() < 1e-12);
        assert!((g[0].std.unwrap() - 8f64.sqrt()).abs() < 1e-12);
        // A metric index out of range is no value, not a panic.
        assert_eq!(group_stats(&t2, 7)[0].n, 0);
    }

    fn neurons_table() -> Table {
        let mut rows = Vec::new();
        for n in [100.0f64, 200.0, 500.0, 1000.0, 2000.0] {
            for model in ["maths", "spiking"] {
                for seed in [1.0, 2.0, 3.0] {
                    let v = n.ln() + seed * 0.1 + if model == "spiking" { 0.5 } else { 0.0 };
                    rows.push(row(
                        rows.len(),
                        TaskStatus::Done,
                        vec![num(n), text(model), num(seed)],
                        vec![Some(v), None],
                    ));
                }
            }
        }
        table(
            &["cpg.n_neurons", "cpg.model", "seed"],
            &["forward_speed_mps", "gait.wave_number"],
            rows,
        )
    }

    #[test]
    fn line_charts_for_one_numeric_axis() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("plots");
        let files = write_plots(&out, &neurons_table()).unwrap();
        assert_eq!(
            files,
            strings(&[
                "forward_speed_mps_vs_cpg_n_neurons.png",
                "forward_speed_mps_vs_cpg_n_neurons.svg",
                "gait_wave_number_vs_cpg_n_neurons.png",
                "gait_wave_number_vs_cpg_n_neurons.svg",
            ])
        );
        assert_eq!(
            png_size(&out.join("forward_speed_mps_vs_cpg_n_neurons.png")),
            CHART_SIZE
        );
        let svg =
            std::fs::read_to_string(out.join("forward_speed_mps_vs_cpg_n_neurons.svg")).unwrap();
        assert!(svg.contains("cpg.n_neurons"));
        assert!(svg.contains("forward_speed_mps"));
        assert!(svg.contains("cpg.model = maths"));
        assert!(svg.contains("cpg.model = spiking"));
        assert!(svg.contains("mean ± s.d. over 3 seeds"));
        // The metric without any value says so.
        let svg =
            std::fs::read_to_string(out.join("gait_wave_number_vs_cpg_n_neurons.svg")).unwrap();
        assert!(svg.contains(NO_VALUE));
        assert_eq!(
            png_size(&out.join("gait_wave_number_vs_cpg_n_neurons.png")),
            CHART_SIZE
        );
    }

    #[test]
    fn line_chart_odd_cases() {
        use TaskStatus::*;
        // One x value, all-equal values, no seed axis, a failed row, a negative x.
        let t = table(
            &["drive.left"],
            &["turn_rate_deg_s"],
            vec![
                row(0, Done, vec![num(-1.0)], vec![Some(2.0)]),
                row(1, Failed, vec![num(3.0)], vec![None]),
            ],
        );
        let dir = tempfile::tempdir().unwrap();
        let files = write_plots(dir.path(), &t).unwrap();
        assert_eq!(
            files,
            strings(&[
                "turn_rate_deg_s_vs_drive_left.png",
                "turn_rate_deg_s_vs_drive_left.svg"
            ])
        );
        let svg = std::fs::read_to_string(dir.path().join(&files[1])).unwrap();
        assert!(svg.contains("one run per point"));
    }

    fn grid_table(skip: Option<(f64, f64)>, model: bool) -> Table {
        let mut rows = Vec::new();
        let models: &[&str] = if model { &["maths", "spiking"] } else { &[""] };
        for l in [0.5, 1.0, 2.0] {
            for r in [0.5, 1.0, 1.5, 2.0] {
                if skip == Some((l, r)) {
                    continue;
                }
                for m in models {
                    for seed in [1.0, 2.0] {
                        let turn = 30.0 * (r - l) + seed;
                        let speed = 0.1 * (l + r) + 0.01 * seed;
                        let mut values = vec![num(l), num(r)];
                        if model {
                            values.push(text(m));
                        }
                        values.push(num(seed));
                        rows.push(row(
                            rows.len(),
                            TaskStatus::Done,
                            values,
                            vec![Some(turn), Some(speed)],
                        ));
                    }
                }
            }
        }
        let axes: &[&str] = if model {
            &["drive.left", "drive.right", "cpg.model", "seed"]
        } else {
            &["drive.left", "drive.right", "seed"]
        };
        table(axes, &["turn_rate_deg_s", "speed_mps"], rows)
    }

    #[test]
    fn heat_maps_for_two_numeric_axes() {
        let dir = tempfile::tempdir().unwrap();
        let files = write_plots(dir.path(), &grid_table(None, false)).unwrap();
        assert_eq!(
            files,
            strings(&[
                "speed_mps_heatmap.png",
                "speed_mps_heatmap.svg",
                "turn_rate_deg_s_heatmap.png",
                "turn_rate_deg_s_heatmap.svg",
            ])
        );
        for f in &files {
            if f.ends_with(".png") {
                assert_eq!(png_size(&dir.path().join(f)), HEATMAP_SIZE);
            }
        }
        let svg = std::fs::read_to_string(dir.path().join("turn_rate_deg_s_heatmap.svg")).unwrap();
        assert!(svg.contains("drive.left") && svg.contains("drive.right"));
        assert!(svg.contains("mean over 2 seeds"));
        assert!(!svg.contains("n/a"));

        // One missing grid point, and a categorical axis.
        let dir = tempfile::tempdir().unwrap();
        let files = write_plots(dir.path(), &grid_table(Some((1.0, 1.5)), true)).unwrap();
        assert_eq!(
            files,
            strings(&[
                "speed_mps_heatmap_cpg_model_maths.png",
                "speed_mps_heatmap_cpg_model_maths.svg",
                "speed_mps_heatmap_cpg_model_spiking.png",
                "speed_mps_heatmap_cpg_model_spiking.svg",
                "turn_rate_deg_s_heatmap_cpg_model_maths.png",
                "turn_rate_deg_s_heatmap_cpg_model_maths.svg",
                "turn_rate_deg_s_heatmap_cpg_model_spiking.png",
                "turn_rate_deg_s_heatmap_cpg_model_spiking.svg",
            ])
        );
        let svg = std::fs::read_to_string(dir.path().join("speed_mps_heatmap_cpg_model_maths.svg"))
            .unwrap();
        assert!(svg.contains("n/a"));
        assert!(svg.contains("cpg.model = maths"));
        assert_eq!(
            png_size(&dir.path().join("speed_mps_heatmap_cpg_model_spiking.png")),
            HEATMAP_SIZE
        );
    }

    #[test]
    fn colour_scales() {
        // Both signs: diverging, symmetric, white at 0, blue below, red above.
        let s = ColorScale::of([-10.0, 4.0].into_iter()).unwrap();
        assert!(s.diverging);
        assert_eq!((s.lo, s.hi), (-10.0, 10.0));
        assert_eq!(s.color(0.0), RGBColor(247, 247, 247));
        let (b, r) = (s.color(-8.0), s.color(8.0));
        assert!(b.2 > b.0 && r.0 > r.2);
        // One sign: viridis over the range.
        let s = ColorScale::of([1.0, 3.0, f64::NAN].into_iter()).unwrap();
        assert!(!s.diverging);
        assert_eq!(s.color(1.0), RGBColor(68, 1, 84));
        assert_eq!(s.color(3.0), RGBColor(254, 232, 37));
        // All equal: a padded range.
        let s = ColorScale::of([0.0, 0.0].into_iter()).unwrap();
        assert!(s.lo < 0.0 && s.hi > 0.0 && !s.diverging);
        assert!(ColorScale::of(std::iter::empty()).is_none());
        assert_eq!(text_color(RGBColor(254, 232, 37)), BLACK);
        assert_eq!(text_color(RGBColor(68, 1, 84)), WHITE);
    }

    #[test]
    fn heat_map_of_a_metric_without_values_and_single_cells() {
        use TaskStatus::*;
        let t = table(
            &["a", "b"],
            &["m"],
            vec![
                row(0, Failed, vec![num(1.0), num(2.0)], vec![None]),
                row(1, Done, vec![num(1.0), num(2.0)], vec![None]),
            ],
        );
        let dir = tempfile::tempdir().unwrap();
        let files = write_plots(dir.path(), &t).unwrap();
        assert_eq!(files, strings(&["m_heatmap.png", "m_heatmap.svg"]));
        let svg = std::fs::read_to_string(dir.path().join("m_heatmap.svg")).unwrap();
        assert!(svg.contains(NO_VALUE));
        // A 1×1 grid with one value.
        let t = table(
            &["a", "b"],
            &["m"],
            vec![row(0, Done, vec![num(1.0), num(2.0)], vec![Some(0.25)])],
        );
        let files = write_plots(dir.path(), &t).unwrap();
        assert_eq!(files, strings(&["m_heatmap.png", "m_heatmap.svg"]));
        let svg = std::fs::read_to_string(dir.path().join("m_heatmap.svg")).unwrap();
        assert!(svg.contains("0.25"));
    }

    #[test]
    fn category_charts_without_numeric_axes() {
        use TaskStatus::*;
        let mut rows = Vec::new();
        for model in ["maths", "spiking", "nef"] {
            for seed in [1.0, 2.0, 3.0] {
                let status = if model == "nef" { Failed } else { Done };
                rows.push(row(
                    rows.len(),
                    status,
                    vec![text(model), num(seed)],
                    vec![Some(seed)],
                ));
            }
        }
        let dir = tempfile::tempdir().unwrap();
        let t = table(&["cpg.model", "seed"], &["gait.frequency_hz"], rows);
        let files = write_plots(dir.path(), &t).unwrap();
        assert_eq!(
            files,
            strings(&["gait_frequency_hz.png", "gait_frequency_hz.svg"])
        );
        let svg = std::fs::read_to_string(dir.path().join("gait_frequency_hz.svg")).unwrap();
        assert!(svg.contains("spiking") && svg.contains("cpg.model"));
        assert_eq!(
            png_size(&dir.path().join("gait_frequency_hz.png")),
            CHART_SIZE
        );

        // Only seeds.
        let t = table(
            &["seed"],
            &["speed"],
            (0..4)
                .map(|s| row(s, Done, vec![num(s as f64)], vec![Some(s as f64)]))
                .collect(),
        );
        let files = write_plots(dir.path(), &t).unwrap();
        assert_eq!(files, strings(&["speed.png", "speed.svg"]));
        let svg = std::fs::read_to_string(dir.path().join("speed.svg")).unwrap();
        assert!(svg.contains("all tasks") && svg.contains("over 4 seeds"));
    }

    #[test]
    fn three_numeric_axes_write_nothing() {
        let t = table(
            &["a", "b", "c", "seed"],
            &["m"],
            vec![row(
                0,
                TaskStatus::Done,
                vec![num(1.0), num(2.0), num(3.0), num(1.0)],
                vec![Some(1.0)],
            )],
        );
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("plots");
        assert!(write_plots(&out, &t).unwrap().is_empty());
        assert!(!out.exists());
    }

    #[test]
    fn empty_table_writes_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("plots");
        let t = table(&["a", "seed"], &["m"], Vec::new());
        assert!(write_plots(&out, &t).unwrap().is_empty());
        let t = table(&[], &[], Vec::new());
        assert!(write_plots(&out, &t).unwrap().is_empty());
        assert!(!out.exists());
    }

    #[test]
    fn names_and_numbers() {
        assert_eq!(sanitize("gait.wave_number"), "gait_wave_number");
        assert_eq!(sanitize("a b/c"), "a_b_c");
        assert_eq!(fmt_num(12.345), "12.3");
        assert_eq!(fmt_num(0.5), "0.5");
        assert_eq!(fmt_num(2000.0), "2000");
        assert_eq!(fmt_num(-0.0123), "-0.0123");
        assert_eq!(fmt_num(0.0), "0");
        assert_eq!(fmt_num(5.5e5), "550000");
        assert_eq!(fmt_num(2.5e7), "2.5e7");
        assert_eq!(fmt_num(1e-4), "1e-4");
        assert_eq!(fmt_num(999.6), "1000");
        assert_eq!(grid_label(0.6000000000000001), "0.6");
        assert_eq!(grid_label(100.0), "100");
        assert_eq!(index_label(&strings(&["a", "b"]), 1.0), "b");
        assert_eq!(index_label(&strings(&["a", "b"]), 0.5), "");
        assert_eq!(index_label(&strings(&["a", "b"]), 5.0), "");
    }
}
