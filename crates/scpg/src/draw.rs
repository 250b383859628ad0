//! Drawing helpers shared by the plots ([`crate::plots`]) and the animation ([`crate::anim`]):
//! the embedded font, the colours, PNG encoding and the PNG + SVG pair writer, the world bounds
//! of a run and their fit to a pixel area, the robot's outline, and the legend style (also the
//! sweep figures', [`crate::sweep::plots`]).

use crate::scenario::Scenario;
use crate::sim::RunRecord;
use anyhow::{anyhow, Result};
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use std::sync::Once;
use swim::RobotModel;

/// The embedded font (DejaVu Sans, Bitstream Vera licence, `assets/DejaVuSans-LICENSE.txt`).
pub static FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

static FONT_ONCE: Once = Once::new();

/// Register the embedded font as plotters' `sans-serif` (idempotent).
pub fn init_fonts() {
    FONT_ONCE.call_once(|| {
        for style in [FontStyle::Normal, FontStyle::Bold] {
            // The font is compiled in and known to parse; a failure would be a build defect.
            plotters::style::register_font("sans-serif", style, FONT)
                .unwrap_or_else(|_| panic!("embedded DejaVu Sans failed to parse"));
        }
    });
}

/// Colour of the left side / first series.
pub const LEFT: RGBColor = RGBColor(31, 119, 180);
/// Colour of the right side / second series.
pub const RIGHT: RGBColor = RGBColor(214, 39, 40);
/// Colour of targets / references.
pub const REF: RGBColor = RGBColor(90, 90, 90);
/// Colour of water zones.
pub const ZONE: RGBColor = RGBColor(120, 190, 235);

fn pe<E: std::fmt::Debug>(e: E) -> anyhow::Error {
    anyhow!("drawing: {e:?}")
}

/// Draw a chart's legend in the style of every figure (white box, grey border, 12 px labels) at
/// `position`.
pub fn legend<'a, DB: DrawingBackend + 'a, CT: plotters::coord::CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
    position: SeriesLabelPosition,
) -> Result<()> {
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.3))
        .label_font(("sans-serif", 12))
        .position(position)
        .draw()
        .map_err(pe)
}

/// Encode an RGB buffer as PNG bytes.
pub fn png_bytes(rgb: &[u8], w: u32, h: u32) -> Result<Vec<u8>> {
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, w, h);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        enc.set_compression(png::Compression::Best);
        enc.set_filter(png::FilterType::Paeth);
        let mut wr = enc.write_header()?;
        wr.write_image_data(rgb)?;
    }
    Ok(out)
}

/// `png_and_svg!(pe, dir, stem, (w, h), f)`: draw with `f` (called once per backend with a
/// white `&DrawingArea<_, Shift>`) into `<dir>/<stem>.png` (rendered here, embedded font) and
/// `<dir>/<stem>.svg`, both written atomically; `pe` maps plotters' errors to `anyhow::Error`.
/// Evaluates to the two file names. (A macro: `f` must be generic over the drawing backend.)
macro_rules! png_and_svg {
    ($pe:expr, $dir:expr, $stem:expr, $size:expr, $f:expr) => {{
        use ::plotters::prelude::IntoDrawingArea as _;
        let (w, h) = $size;
        let mut buf = vec![255u8; (w * h * 3) as usize];
        {
            let root = ::plotters::prelude::BitMapBackend::with_buffer(&mut buf, (w, h))
                .into_drawing_area();
            root.fill(&::plotters::prelude::WHITE).map_err($pe)?;
            $f(&root)?;
            root.present().map_err($pe)?;
        }
        $crate::output::write_bytes(
            &$dir.join(format!("{}.png", $stem)),
            &$crate::draw::png_bytes(&buf, w, h)?,
        )?;
        let mut svg = String::new();
        {
            let root =
                ::plotters::prelude::SVGBackend::with_string(&mut svg, (w, h)).into_drawing_area();
            root.fill(&::plotters::prelude::WHITE).map_err($pe)?;
            $f(&root)?;
            root.present().map_err($pe)?;
        }
        $crate::output::write_bytes(&$dir.join(format!("{}.svg", $stem)), svg.as_bytes())?;
        vec![format!("{}.png", $stem), format!("{}.svg", $stem)]
    }};
}
pub(crate) use png_and_svg;

/// Square data bounds that contain the track and the zones near it (m).
pub fn world_bounds(rec: &RunRecord, scn: &Scenario) -> ((f64, f64), (f64, f64)) {
    let b = rec.body.as_ref().expect("world bounds need a body");
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for shape in &b.shape {
        for p in shape {
            x0 = x0.min(p[0]);
            x1 = x1.max(p[0]);
            y0 = y0.min(p[1]);
            y1 = y1.max(p[1]);
        }
    }
    let m = 0.25;
    let (cx0, cx1, cy0, cy1) = (x0 - 1.0, x1 + 1.0, y0 - 1.0, y1 + 1.0);
    for z in &scn.water.zones {
        // Zones are shown where they are near the track (clipped to 1 m around it).
        x0 = x0.min(z.min_m[0].max(cx0));
        x1 = x1.max(z.max_m[0].min(cx1));
        y0 = y0.min(z.min_m[1].max(cy0));
        y1 = y1.max(z.max_m[1].min(cy1));
    }
    x0 -= m;
    x1 += m;
    y0 -= m;
    y1 += m;
    ((x0, x1), (y0, y1))
}

/// Expand bounds to the aspect ratio w/h of a pixel area.
pub fn fit_aspect(b: ((f64, f64), (f64, f64)), w: f64, h: f64) -> ((f64, f64), (f64, f64)) {
    let ((x0, x1), (y0, y1)) = b;
    let (dx, dy) = (x1 - x0, y1 - y0);
    let want = w / h;
    if dx / dy > want {
        let ny = dx / want;
        let c = 0.5 * (y0 + y1);
        ((x0, x1), (c - 0.5 * ny, c + 0.5 * ny))
    } else {
        let nx = dy * want;
        let c = 0.5 * (x0 + x1);
        ((c - 0.5 * nx, c + 0.5 * nx), (y0, y1))
    }
}

/// The outline polygon of every segment (world coordinates, m) of one shape sample.
pub fn body_polygons(model: &RobotModel, shape: &[[f64; 3]]) -> Vec<Vec<(f64, f64)>> {
    model
        .segments
        .iter()
        .zip(shape)
        .map(|(seg, p)| {
            let (s, c) = p[2].sin_cos();
            seg.outline_m()
                .iter()
                .map(|q| (p[0] + c * q[0] - s * q[1], p[1] + s * q[0] + c * q[1]))
                .collect()
        })
        .collect()
}

/// Draw the robot's segments (filled, head in a darker shade) into a chart.
pub fn draw_body<DB: DrawingBackend>(
    chart: &mut ChartContext<'_, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
    model: &RobotModel,
    shape: &[[f64; 3]],
    color: RGBColor,
) -> Result<()> {
    for (i, poly) in body_polygons(model, shape).into_iter().enumerate() {
        let fill = if i == 0 { RGBColor(20, 20, 20) } else { color };
        chart
            .draw_series(std::iter::once(Polygon::new(poly.clone(), fill.filled())))
            .map_err(pe)?;
        let mut closed = poly;
        closed.push(closed[0]);
        chart
            .draw_series(std::iter::once(PathElement::new(
                closed,
                WHITE.stroke_width(1),
            )))
            .map_err(pe)?;
    }
    Ok(())
}
