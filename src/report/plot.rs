//! Figures as data, drawn twice: a [`Figure`] is a list of panels, each a list of named
//! series (circles, solid or dashed polylines) and at most one picture (a camera frame).
//! [`write_figure`] draws it with plotters to PNG and to SVG with the bundled font (no
//! system fonts are ever looked up) and writes the plotted numbers beside them as
//! `<name>.data.csv` (`panel,series,mark,polyline,x,y`), so a test can check that what is
//! drawn is what the result files hold.
//!
//! Pictures are resampled to the panel's pixel size and blitted in the PNG; in the SVG they
//! are embedded as a base64 PNG `<image>` under the plotted series, because plotters'
//! own SVG image support would pull in a second version of the `image` crate.

use crate::io::write_atomic;
use anyhow::Context;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Once;

const FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");
/// The family name the bundled font is registered under; plotters looks fonts up by name.
pub(super) const FAMILY: &str = "beamscope-sans";
/// What the SVG names instead: the bundled font's own family first, then look-alikes a
/// viewer has (the registered name is unknown outside beamscope, and viewers fell back to a
/// serif font).
const SVG_FAMILY: &str = "DejaVu Sans, Verdana, Arial, Helvetica, sans-serif";

pub(super) fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The font is compiled in; failing to parse it is a build defect, caught by tests.
        let _ = plotters::style::register_font(FAMILY, FontStyle::Normal, FONT);
    });
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mark {
    Circle,
    Line,
    Dashed,
    /// Each polyline is one bar: its two points are the ends.
    ErrorBar,
}

impl Mark {
    pub fn name(self) -> &'static str {
        match self {
            Mark::Circle => "circle",
            Mark::Line => "line",
            Mark::Dashed => "dashed",
            Mark::ErrorBar => "error_bar",
        }
    }
}

#[derive(Debug, Clone)]
pub struct Series {
    pub name: String,
    pub mark: Mark,
    pub colour: RGBColor,
    /// Circles: every point of every polyline is one circle.
    pub polylines: Vec<Vec<(f64, f64)>>,
    /// Shown in the legend (repeated series of one family show it once).
    pub legend: bool,
    /// Circle radius in pixels.
    pub size: u32,
}

impl Series {
    pub fn new(name: impl Into<String>, mark: Mark, colour: RGBColor) -> Self {
        Series {
            name: name.into(),
            mark,
            colour,
            polylines: Vec::new(),
            legend: true,
            size: 4,
        }
    }
    pub fn with_points(mut self, points: Vec<(f64, f64)>) -> Self {
        if !points.is_empty() {
            self.polylines.push(points);
        }
        self
    }
    fn points(&self) -> impl Iterator<Item = &(f64, f64)> {
        self.polylines.iter().flatten()
    }
}

/// An RGB image shown in a panel, spanning `x_range` × `y_range` in data coordinates.
#[derive(Debug, Clone)]
pub struct Picture {
    pub width: u32,
    pub height: u32,
    pub rgb: Vec<u8>,
    pub x_range: (f64, f64),
    pub y_range: (f64, f64),
}

#[derive(Debug, Clone, Default)]
pub struct Panel {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub series: Vec<Series>,
    /// Same data units per pixel on both axes (shapes, frames).
    pub equal_aspect: bool,
    /// Tick labels of y shown negated: image rows drawn downward as y = −row.
    pub y_negated: bool,
    pub x_log: bool,
    pub y_log: bool,
    pub x_range: Option<(f64, f64)>,
    pub y_range: Option<(f64, f64)>,
    pub picture: Option<Picture>,
    /// The legend in the lower right corner instead of the upper right.
    pub legend_lower_right: bool,
}

#[derive(Debug, Clone)]
pub struct Figure {
    /// File stem: `<name>.png`, `<name>.svg`, `<name>.data.csv`.
    pub name: String,
    pub caption: String,
    pub columns: usize,
    pub size: (u32, u32),
    pub panels: Vec<Panel>,
}

/// What was written for one figure.
#[derive(Debug, Clone, serde::Serialize)]
pub struct WrittenFigure {
    pub name: String,
    pub caption: String,
    #[serde(with = "crate::io::lossless_path")]
    pub png: PathBuf,
    #[serde(with = "crate::io::lossless_path")]
    pub svg: PathBuf,
    #[serde(with = "crate::io::lossless_path")]
    pub data: PathBuf,
}

pub const BLUE: RGBColor = RGBColor(31, 119, 180);
pub const ORANGE: RGBColor = RGBColor(230, 110, 20);
pub const GREEN: RGBColor = RGBColor(44, 150, 44);
pub const RED: RGBColor = RGBColor(214, 39, 40);
pub const PURPLE: RGBColor = RGBColor(128, 80, 170);
pub const GREY: RGBColor = RGBColor(110, 110, 110);

/// Colours for families of curves (phases of a period, levels, model sizes).
pub fn palette(i: usize) -> RGBColor {
    const P: [RGBColor; 10] = [
        BLUE,
        ORANGE,
        GREEN,
        RED,
        PURPLE,
        RGBColor(140, 86, 75),
        RGBColor(227, 119, 194),
        GREY,
        RGBColor(188, 189, 34),
        RGBColor(23, 190, 207),
    ];
    P[i % P.len()]
}

fn font(size: f64) -> FontDesc<'static> {
    FontDesc::new(FontFamily::Name(FAMILY), size, FontStyle::Normal)
}

const CAPTION_PX: u32 = 30;
const X_LABEL_PX: u32 = 45;
const Y_LABEL_PX: u32 = 70;
const MARGIN_PX: u32 = 12;

fn data_range(panel: &Panel) -> ((f64, f64), (f64, f64)) {
    let mut xr = (f64::INFINITY, f64::NEG_INFINITY);
    let mut yr = xr;
    for s in &panel.series {
        for &(x, y) in s.points() {
            if x.is_finite()
                && y.is_finite()
                && (!panel.x_log || x > 0.0)
                && (!panel.y_log || y > 0.0)
            {
                xr = (xr.0.min(x), xr.1.max(x));
                yr = (yr.0.min(y), yr.1.max(y));
            }
        }
    }
    if let Some(p) = &panel.picture {
        xr = (xr.0.min(p.x_range.0), xr.1.max(p.x_range.1));
        yr = (yr.0.min(p.y_range.0), yr.1.max(p.y_range.1));
    }
    let pad = |r: (f64, f64), log: bool, fixed: Option<(f64, f64)>| -> (f64, f64) {
        if let Some(f) = fixed {
            return f;
        }
        if !r.0.is_finite() {
            return if log { (1.0, 10.0) } else { (0.0, 1.0) };
        }
        if log {
            let (a, b) = (r.0.ln(), r.1.ln().max(r.0.ln() + 1e-3));
            let m = 0.05 * (b - a);
            ((a - m).exp(), (b + m).exp())
        } else {
            let span = (r.1 - r.0).max(1e-9 * r.0.abs().max(1.0));
            (r.0 - 0.04 * span, r.1 + 0.04 * span)
        }
    };
    let xr = if panel.picture.is_some() && panel.x_range.is_none() {
        panel.picture.as_ref().map(|p| p.x_range).unwrap_or(xr)
    } else {
        pad(xr, panel.x_log, panel.x_range)
    };
    let yr = if panel.picture.is_some() && panel.y_range.is_none() {
        panel.picture.as_ref().map(|p| p.y_range).unwrap_or(yr)
    } else {
        pad(yr, panel.y_log, panel.y_range)
    };
    (xr, yr)
}

/// Widens one range so both axes carry the same units per pixel.
fn equalise(
    (xr, yr): ((f64, f64), (f64, f64)),
    (w_px, h_px): (u32, u32),
) -> ((f64, f64), (f64, f64)) {
    let (w, h) = (w_px.max(1) as f64, h_px.max(1) as f64);
    let (sx, sy) = ((xr.1 - xr.0) / w, (yr.1 - yr.0) / h);
    if sx > sy {
        let c = 0.5 * (yr.0 + yr.1);
        let half = 0.5 * sx * h;
        (xr, (c - half, c + half))
    } else {
        let c = 0.5 * (xr.0 + xr.1);
        let half = 0.5 * sy * w;
        ((c - half, c + half), yr)
    }
}

/// Where a picture landed in backend pixels: for the SVG, which embeds it afterwards.
struct Placement {
    x: i32,
    y: i32,
    w: u32,
    h: u32,
    rgb: Vec<u8>,
}

fn resample(p: &Picture, w: u32, h: u32) -> Vec<u8> {
    let mut out = vec![0u8; (w * h * 3) as usize];
    for r in 0..h {
        let sr = ((r as f64 + 0.5) / h as f64 * p.height as f64) as u32;
        let sr = sr.min(p.height - 1);
        for c in 0..w {
            let sc = ((c as f64 + 0.5) / w as f64 * p.width as f64) as u32;
            let sc = sc.min(p.width - 1);
            let si = ((sr * p.width + sc) * 3) as usize;
            let di = ((r * w + c) * 3) as usize;
            out[di..di + 3].copy_from_slice(&p.rgb[si..si + 3]);
        }
    }
    out
}

type DrawResult<T> = Result<T, String>;

fn err<E: std::fmt::Debug>(e: E) -> String {
    format!("{e:?}")
}

/// Draws a panel's series (circles, lines, dashed lines, error bars) on `$chart` and its
/// legend; a macro, like `draw_with!` in [`draw_panel`], because each of the four axis
/// kinds is its own chart type.
macro_rules! draw_series_and_legend {
    ($chart:ident, $panel:ident) => {{
        let (chart, panel) = (&mut $chart, $panel);
        let mut legend = false;
        for s in &panel.series {
            let colour = s.colour;
            let style = ShapeStyle::from(&colour).stroke_width(2);
            let anno = match s.mark {
                Mark::Circle => {
                    let pts: Vec<(f64, f64)> = s.points().copied().collect();
                    let (r, stroke) = (s.size, if s.size > 3 { 2 } else { 1 });
                    chart
                        .draw_series(pts.into_iter().map(move |p| {
                            Circle::new(p, r, ShapeStyle::from(&colour).stroke_width(stroke))
                        }))
                        .map_err(err)?
                }
                Mark::Line => {
                    let mut last = None;
                    for pl in &s.polylines {
                        last = Some(
                            chart
                                .draw_series(LineSeries::new(pl.iter().copied(), style))
                                .map_err(err)?,
                        );
                    }
                    match last {
                        Some(a) => a,
                        None => continue,
                    }
                }
                Mark::ErrorBar => {
                    let thin = ShapeStyle::from(&colour).stroke_width(1);
                    let mut last = None;
                    for pl in &s.polylines {
                        last = Some(
                            chart
                                .draw_series(LineSeries::new(pl.iter().copied(), thin))
                                .map_err(err)?,
                        );
                    }
                    match last {
                        Some(a) => a,
                        None => continue,
                    }
                }
                Mark::Dashed => {
                    let mut last = None;
                    for pl in &s.polylines {
                        last = Some(
                            chart
                                .draw_series(DashedLineSeries::new(pl.iter().copied(), 6, 4, style))
                                .map_err(err)?,
                        );
                    }
                    match last {
                        Some(a) => a,
                        None => continue,
                    }
                }
            };
            if s.legend && !s.name.is_empty() {
                legend = true;
                let mark = s.mark;
                anno.label(s.name.as_str()).legend(
                    move |(x, y)| -> DynElement<'static, DB, (i32, i32)> {
                        match mark {
                            Mark::Circle => Circle::new(
                                (x + 8, y),
                                3,
                                ShapeStyle::from(&colour).stroke_width(1),
                            )
                            .into_dyn(),
                            Mark::ErrorBar => PathElement::new(
                                vec![(x + 8, y - 5), (x + 8, y + 5)],
                                ShapeStyle::from(&colour).stroke_width(1),
                            )
                            .into_dyn(),
                            Mark::Line => PathElement::new(
                                vec![(x, y), (x + 16, y)],
                                ShapeStyle::from(&colour).stroke_width(2),
                            )
                            .into_dyn(),
                            // the key shows the dash, so unstable is told from stable
                            Mark::Dashed => plotters::element::DashedPathElement::new(
                                vec![(x, y), (x + 16, y)],
                                5,
                                3,
                                ShapeStyle::from(&colour).stroke_width(2),
                            )
                            .into_dyn(),
                        }
                    },
                );
            }
        }
        if legend {
            chart
                .configure_series_labels()
                .label_font(font(13.0))
                .background_style(WHITE.mix(0.85))
                .border_style(RGBColor(180, 180, 180))
                .position(if panel.legend_lower_right {
                    SeriesLabelPosition::LowerRight
                } else {
                    SeriesLabelPosition::UpperRight
                })
                .draw()
                .map_err(err)?;
        }
    }};
}

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    panel: &Panel,
    blit: bool,
    placements: &mut Vec<Placement>,
) -> DrawResult<()> {
    let (aw, ah) = area.dim_in_pixel();
    let inner = (
        aw.saturating_sub(Y_LABEL_PX + 2 * MARGIN_PX),
        ah.saturating_sub(X_LABEL_PX + CAPTION_PX + 2 * MARGIN_PX),
    );
    let mut ranges = data_range(panel);
    if panel.equal_aspect {
        ranges = equalise(ranges, inner);
    }
    let ((x0, x1), (y0, y1)) = ranges;
    let (x_decimals, y_decimals) = (decimals_for(x1 - x0), decimals_for(y1 - y0));
    let mut builder = ChartBuilder::on(area);
    builder
        .margin(MARGIN_PX)
        .caption(&panel.title, font(17.0))
        .x_label_area_size(X_LABEL_PX)
        .y_label_area_size(Y_LABEL_PX);
    // Four coordinate types (linear/log on each axis) need four chart types; a macro keeps
    // the drawing code in one place.
    macro_rules! draw_with {
        ($xs:expr, $ys:expr) => {{
            let mut chart = builder.build_cartesian_2d($xs, $ys).map_err(err)?;
            let y_neg = panel.y_negated;
            chart
                .configure_mesh()
                .x_desc(panel.x_label.as_str())
                .y_desc(panel.y_label.as_str())
                .label_style(font(14.0))
                .axis_desc_style(font(15.0))
                .bold_line_style(RGBColor(215, 215, 215))
                .light_line_style(RGBColor(242, 242, 242))
                .y_label_formatter(&|v: &f64| {
                    let v = if y_neg { -*v } else { *v };
                    tick_label(v, y_decimals)
                })
                .x_label_formatter(&|v: &f64| tick_label(*v, x_decimals))
                .draw()
                .map_err(err)?;
            if let Some(p) = &panel.picture {
                let a = chart.backend_coord(&(p.x_range.0, p.y_range.1));
                let b = chart.backend_coord(&(p.x_range.1, p.y_range.0));
                let (w, h) = ((b.0 - a.0).max(1) as u32, (b.1 - a.1).max(1) as u32);
                let rgb = resample(p, w, h);
                if blit {
                    let el =
                        BitMapElement::with_owned_buffer((p.x_range.0, p.y_range.1), (w, h), rgb)
                            .ok_or("picture buffer of the wrong size")?;
                    chart.draw_series(std::iter::once(el)).map_err(err)?;
                } else {
                    placements.push(Placement {
                        x: a.0,
                        y: a.1,
                        w,
                        h,
                        rgb,
                    });
                }
            }
            draw_series_and_legend!(chart, panel);
        }};
    }
    // log axes labelled at 1, 2 and 5 of every decade (plotters' own choice can leave a
    // decade with no label at all)
    let lx = || (x0..x1).log_scale().with_key_points(log_ticks(x0, x1));
    let ly = || (y0..y1).log_scale().with_key_points(log_ticks(y0, y1));
    match (panel.x_log, panel.y_log) {
        (false, false) => draw_with!(x0..x1, y0..y1),
        (true, false) => draw_with!(lx(), y0..y1),
        (false, true) => draw_with!(x0..x1, ly()),
        (true, true) => draw_with!(lx(), ly()),
    }
    Ok(())
}

/// 1, 2 and 5 times the powers of ten within [lo, hi]; every integer multiple where that
/// leaves fewer than three.
fn log_ticks(lo: f64, hi: f64) -> Vec<f64> {
    if !(lo > 0.0 && hi > lo) {
        return Vec::new();
    }
    let within = |mults: &[f64]| -> Vec<f64> {
        let (d0, d1) = (lo.log10().floor() as i32, hi.log10().ceil() as i32);
        (d0..=d1)
            .flat_map(|d| mults.iter().map(move |m| m * 10f64.powi(d)))
            .filter(|v| *v >= lo * (1.0 - 1e-9) && *v <= hi * (1.0 + 1e-9))
            .collect()
    };
    let ticks = within(&[1.0, 2.0, 5.0]);
    if ticks.len() >= 3 {
        ticks
    } else {
        within(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0])
    }
}

/// Decimals that tell an axis's ticks apart: a digit below a tenth of its span, and at
/// least four. A calibration profile spans 0.00369–0.00371, where four decimals printed
/// every tick as 0.0037.
fn decimals_for(span: f64) -> usize {
    if !(span.is_finite() && span > 0.0) {
        return 4;
    }
    ((-(span / 10.0).log10()).ceil().max(0.0) as usize + 1).clamp(4, 10)
}

fn tick_label(v: f64, decimals: usize) -> String {
    let a = v.abs();
    if a < 1e-12 {
        "0".into()
    } else if !(1e-3..1e5).contains(&a) {
        format!("{v:.0e}")
    } else {
        let s = format!("{v:.decimals$}");
        let s = s.trim_end_matches('0').trim_end_matches('.');
        s.to_string()
    }
}

fn draw_figure<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    fig: &Figure,
    blit: bool,
) -> DrawResult<Vec<Placement>> {
    root.fill(&WHITE).map_err(err)?;
    let root = root.titled(&fig.caption, font(19.0)).map_err(err)?;
    let cols = fig.columns.max(1);
    let rows = fig.panels.len().div_ceil(cols).max(1);
    let areas = root.split_evenly((rows, cols));
    let mut placements = Vec::new();
    for (panel, area) in fig.panels.iter().zip(areas.iter()) {
        draw_panel(area, panel, blit, &mut placements)?;
    }
    root.present().map_err(err)?;
    Ok(placements)
}

fn base64(data: &[u8]) -> String {
    const T: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut s = String::with_capacity(data.len().div_ceil(3) * 4);
    for chunk in data.chunks(3) {
        let b = [
            chunk[0],
            *chunk.get(1).unwrap_or(&0),
            *chunk.get(2).unwrap_or(&0),
        ];
        let n = (b[0] as u32) << 16 | (b[1] as u32) << 8 | b[2] as u32;
        for i in 0..4 {
            if i <= chunk.len() {
                s.push(T[(n >> (18 - 6 * i) & 63) as usize] as char);
            } else {
                s.push('=');
            }
        }
    }
    s
}

fn png_bytes(rgb: &[u8], w: u32, h: u32) -> anyhow::Result<Vec<u8>> {
    use image::ImageEncoder;
    let mut out = Vec::new();
    image::codecs::png::PngEncoder::new(&mut out).write_image(
        rgb,
        w,
        h,
        image::ExtendedColorType::Rgb8,
    )?;
    Ok(out)
}

/// The plotted numbers, one row per point.
pub fn figure_data_csv(fig: &Figure) -> String {
    let mut s = String::from("panel,series,mark,polyline,x,y\n");
    for (pi, p) in fig.panels.iter().enumerate() {
        for ser in &p.series {
            for (li, pl) in ser.polylines.iter().enumerate() {
                for &(x, y) in pl {
                    let _ = writeln!(
                        s,
                        "{pi},\"{}\",{},{li},{x:.9e},{y:.9e}",
                        ser.name.replace('"', "'"),
                        ser.mark.name()
                    );
                }
            }
        }
    }
    s
}

/// Writes `<dir>/<name>.png`, `.svg` and `.data.csv`.
pub fn write_figure(fig: &Figure, dir: &Path) -> anyhow::Result<WrittenFigure> {
    register_font();
    let (w, h) = fig.size;
    let mut buf = vec![255u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        draw_figure(root, fig, true)
            .map_err(|e| anyhow::anyhow!("drawing figure {}: {e}", fig.name))?;
    }
    let png = dir.join(format!("{}.png", fig.name));
    write_atomic(&png, &png_bytes(&buf, w, h)?)?;
    let mut svg_text = String::new();
    let placements = {
        let root = SVGBackend::with_string(&mut svg_text, (w, h)).into_drawing_area();
        draw_figure(root, fig, false)
            .map_err(|e| anyhow::anyhow!("drawing figure {} as SVG: {e}", fig.name))?
    };
    if !placements.is_empty() {
        // Under everything the panel draws after its background: after the first element.
        let at = svg_text
            .find("<svg")
            .and_then(|i| svg_text[i..].find('>').map(|j| i + j + 1))
            .and_then(|i| svg_text[i..].find("/>").map(|j| i + j + 2))
            .context("unexpected SVG from plotters")?;
        let mut images = String::new();
        for p in &placements {
            let _ = write!(
                images,
                "\n<image x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\" href=\"data:image/png;base64,{}\"/>",
                p.x,
                p.y,
                p.w,
                p.h,
                base64(&png_bytes(&p.rgb, p.w, p.h)?)
            );
        }
        svg_text.insert_str(at, &images);
    }
    let svg_text = svg_text.replace(
        &format!("font-family=\"{FAMILY}\""),
        &format!("font-family=\"{SVG_FAMILY}\""),
    );
    let svg = dir.join(format!("{}.svg", fig.name));
    write_atomic(&svg, svg_text.as_bytes())?;
    let data = dir.join(format!("{}.data.csv", fig.name));
    write_atomic(&data, figure_data_csv(fig).as_bytes())?;
    Ok(WrittenFigure {
        name: fig.name.clone(),
        caption: fig.caption.clone(),
        png,
        svg,
        data,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_matches_rfc4648_vectors() {
        for (raw, enc) in [
            ("", ""),
            ("f", "Zg=="),
            ("fo", "Zm8="),
            ("foo", "Zm9v"),
            ("foob", "Zm9vYg=="),
            ("fooba", "Zm9vYmE="),
            ("foobar", "Zm9vYmFy"),
        ] {
            assert_eq!(base64(raw.as_bytes()), enc);
        }
    }

    #[test]
    fn equal_aspect_gives_equal_units_per_pixel() {
        let ((x0, x1), (y0, y1)) = equalise(((0.0, 2.0), (0.0, 1.0)), (100, 200));
        assert!(((x1 - x0) / 100.0 - (y1 - y0) / 200.0).abs() < 1e-12);
        assert!(x0 <= 0.0 && x1 >= 2.0 && y0 <= 0.0 && y1 >= 1.0);
    }

    #[test]
    fn svg_holds_one_circle_per_point_and_the_embedded_picture() {
        let dir = tempfile::tempdir().unwrap();
        let keep = std::env::var_os("BEAMSCOPE_KEEP_PLOT");
        let fig = Figure {
            name: "t".into(),
            caption: "test".into(),
            columns: 2,
            size: (800, 400),
            panels: vec![
                Panel {
                    title: "points".into(),
                    series: vec![
                        Series::new("measured", Mark::Circle, BLUE).with_points(vec![
                            (0.0, 1.0),
                            (1.0, 2.0),
                            (2.0, 0.5),
                        ]),
                        Series::new("model", Mark::Dashed, ORANGE)
                            .with_points(vec![(0.0, 0.0), (2.0, 2.0)]),
                    ],
                    ..Default::default()
                },
                Panel {
                    title: "picture".into(),
                    picture: Some(Picture {
                        width: 2,
                        height: 2,
                        rgb: vec![0, 0, 0, 255, 255, 255, 255, 0, 0, 0, 255, 0],
                        x_range: (0.0, 2.0),
                        y_range: (-2.0, 0.0),
                    }),
                    equal_aspect: true,
                    y_negated: true,
                    ..Default::default()
                },
            ],
        };
        let w = write_figure(&fig, dir.path()).unwrap();
        let svg = std::fs::read_to_string(&w.svg).unwrap();
        // the three data circles plus the one legend marker
        assert_eq!(svg.matches("<circle").count(), 4);
        assert_eq!(svg.matches("data:image/png;base64,").count(), 1);
        let png = image::open(&w.png).unwrap();
        assert_eq!((png.width(), png.height()), (800, 400));
        let data = std::fs::read_to_string(&w.data).unwrap();
        assert_eq!(data.lines().count(), 1 + 3 + 2);
        if let Some(k) = keep {
            std::fs::copy(&w.png, k).unwrap();
        }
    }
}
