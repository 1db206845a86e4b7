//! PNG plots of time series and histograms, rendered without any system font.
//!
//! A [`Figure`] is a stack of [`Panel`]s over one shared time axis (the task errors and
//! level energies of each hierarchy level, joint torques against their limits, ...);
//! [`write_png`] renders it. A [`Histogram`] (given bins, e.g. cycle latencies) is rendered
//! by [`write_histogram_png`].
//!
//! What the renderer does with the data:
//! - every series gets its own colour (a ten-colour palette, repeated after ten) and a
//!   legend entry in its panel (series with an empty label get none);
//! - y ranges are automatic: the finite values of the panel's series and its
//!   [`Panel::hlines`], with a 5 % margin; a constant series gets a range around its value;
//! - non-finite values (NaN, ±inf) and values beyond ±1e100 are gaps: the line breaks
//!   there; a panel with nothing finite to draw says so in its middle instead of failing;
//! - long series are decimated per pixel column, keeping the first, last, smallest and
//!   largest point of each column, so 100 000 points render as fast as 4 000 and a
//!   one-sample spike stays visible;
//! - [`Panel::log_y`] plots on a decade axis (energies that span decades); values ≤ 0
//!   are clamped to the bottom of the axis.
//!
//! Text is drawn with DejaVu Sans (Bitstream Vera licence; `assets/fonts/`), compiled into
//! the binary: plotters measures it through its `ab_glyph` font backend and
//! `super::canvas` draws it, so nothing here opens a font file, asks fontconfig or links
//! FreeType. DejaVu Sans covers Greek (`θ ω Δ τ`), super- and subscripts (`² ᵀ ₁`), `· − ±
//! ≤ ½ µ ‖`; text is laid out glyph by glyph without shaping, so a combining mark (`x̃` as
//! `x` + U+0303, `q̇`) sits where the font's default placement puts it, which is fine for
//! a single mark over a lower-case letter. Keep plotters' `ttf` feature off everywhere in
//! the dependency graph: with it, plotters would measure text with fonts from fontconfig.

use std::fmt;
use std::fs::File;
use std::io::BufWriter;
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use ab_glyph::FontRef;
use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::{FontStyle, register_font};

use super::canvas::Canvas;

/// DejaVu Sans 2.37, the only font the plots use.
static FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

/// The family name the font is registered under; plotters' own defaults ask for it too.
const FAMILY: &str = "sans-serif";

/// Values beyond this magnitude are treated like non-finite ones (gaps), which keeps
/// every axis span finite.
const MAX_ABS: f64 = 1e100;

/// Smallest accepted image width.
pub const MIN_WIDTH: u32 = 200;
/// Smallest accepted height per panel (and of a histogram).
pub const MIN_PANEL_HEIGHT: u32 = 100;
/// Largest accepted image side.
pub const MAX_SIDE: u32 = 16_384;

/// One time series: `y[i]` at time `t[i]`, `t` non-decreasing.
///
/// Points past the shorter of `t` and `y` are ignored.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Series {
    /// The legend entry; empty for none.
    pub label: String,
    /// Sample times (the shared x axis), usually seconds.
    pub t: Vec<f64>,
    /// Sample values.
    pub y: Vec<f64>,
}

impl Series {
    /// A series from its label, times and values.
    pub fn new(label: impl Into<String>, t: Vec<f64>, y: Vec<f64>) -> Self {
        Self { label: label.into(), t, y }
    }
}

/// One plot of the figure's stack: its series over the shared time axis.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Panel {
    /// Shown above the panel, left-aligned; empty for none.
    pub title: String,
    /// The y-axis description, e.g. `"position error [m]"`.
    pub y_label: String,
    /// The curves, each in its own colour.
    pub series: Vec<Series>,
    /// Time intervals `(from, to)` shaded grey behind the curves, e.g. while a disturbance
    /// acts.
    pub shaded: Vec<(f64, f64)>,
    /// Horizontal reference lines (zero, torque limits, ...); they count for the y range.
    pub hlines: Vec<f64>,
    /// Decade (log10) y axis; values ≤ 0 are clamped to its bottom.
    pub log_y: bool,
}

/// A stack of panels sharing one time axis, labelled under the bottom panel.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Figure {
    /// Centred above the panels; empty for none.
    pub title: String,
    /// The shared x-axis description, e.g. `"time [s]"`.
    pub x_label: String,
    /// Top to bottom. A figure without panels renders one empty panel with a note.
    pub panels: Vec<Panel>,
}

/// A histogram over given bins: `counts[i]` samples fell in `edges[i]..edges[i + 1]`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Histogram {
    /// Centred above the plot; empty for none.
    pub title: String,
    /// The x-axis description, e.g. `"cycle latency [us]"`.
    pub x_label: String,
    /// The y-axis description, e.g. `"cycles"`.
    pub y_label: String,
    /// Bin edges, finite and strictly increasing; one more than `counts` (or both empty).
    pub edges: Vec<f64>,
    /// Samples per bin.
    pub counts: Vec<u64>,
    /// Decade (log10) count axis, for tails that are rare but matter; empty bins show no bar.
    pub log_y: bool,
    /// Vertical reference lines, e.g. the cycle deadline.
    pub vlines: Vec<f64>,
}

/// Why a plot was not written.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// The requested image size is outside what the renderer accepts.
    #[error(
        "plot {path}: {width}x{height} px does not fit the figure (width {MIN_WIDTH}..={MAX_SIDE}, \
         at least {MIN_PANEL_HEIGHT} px per panel and room for its titles and axes, height at \
         most {MAX_SIDE})"
    )]
    Size {
        /// The file that was to be written.
        path: PathBuf,
        /// Requested width.
        width: u32,
        /// Total height that would result.
        height: u32,
    },
    /// A histogram whose bins do not fit its counts.
    #[error("histogram {path}: {reason}")]
    Bins {
        /// The file that was to be written.
        path: PathBuf,
        /// What is wrong with the edges.
        reason: String,
    },
    /// The embedded font did not load (a broken build).
    #[error("plot {path}: the embedded font does not load")]
    Font {
        /// The file that was to be written.
        path: PathBuf,
    },
    /// The plotting backend failed while drawing.
    #[error("plot {path}: drawing failed: {message}")]
    Draw {
        /// The file that was to be written.
        path: PathBuf,
        /// The backend's message.
        message: String,
    },
    /// The PNG file could not be created or encoded.
    #[error("plot {path}: writing the PNG failed: {message}")]
    Write {
        /// The file that was to be written.
        path: PathBuf,
        /// The file system's or the encoder's message.
        message: String,
    },
}

/// Renders `figure` to a PNG file at `path`, `width` × `height_per_panel · panels` pixels
/// (one panel's height for a figure without panels).
///
/// The figure title and the time axis under the bottom panel take their room from that
/// height; the plot areas of all panels are equally tall and aligned.
pub fn write_png(
    figure: &Figure,
    path: &Path,
    width: u32,
    height_per_panel: u32,
) -> Result<(), PlotError> {
    let panels = figure.panels.len().max(1);
    let height = u32::try_from(panels)
        .ok()
        .and_then(|n| n.checked_mul(height_per_panel))
        .unwrap_or(u32::MAX);
    let size_error = || PlotError::Size { path: path.to_owned(), width, height };
    if !(MIN_WIDTH..=MAX_SIDE).contains(&width)
        || height_per_panel < MIN_PANEL_HEIGHT
        || height > MAX_SIDE
    {
        return Err(size_error());
    }
    let style = Style::new(width, height_per_panel);
    let heights =
        style.panel_heights(!figure.title.is_empty(), panels, height).ok_or_else(size_error)?;
    render(path, width, height, |root| draw_figure(root, figure, &style, &heights))
}

/// Renders `histogram` to a PNG file at `path`, `width` × `height` pixels.
pub fn write_histogram_png(
    histogram: &Histogram,
    path: &Path,
    width: u32,
    height: u32,
) -> Result<(), PlotError> {
    let size_error = || PlotError::Size { path: path.to_owned(), width, height };
    if !(MIN_WIDTH..=MAX_SIDE).contains(&width) || !(MIN_PANEL_HEIGHT..=MAX_SIDE).contains(&height)
    {
        return Err(size_error());
    }
    check_bins(histogram).map_err(|reason| PlotError::Bins { path: path.to_owned(), reason })?;
    let style = Style::new(width, height);
    let heights =
        style.panel_heights(!histogram.title.is_empty(), 1, height).ok_or_else(size_error)?;
    render(path, width, height, |root| draw_histogram(root, histogram, &style, heights[0]))
}

type Area<'a> = DrawingArea<Canvas<'a>, Shift>;
type Chart<'a, 'b> = ChartContext<'a, Canvas<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;
type DrawResult = Result<(), String>;
type Formatter = dyn Fn(&f64) -> String;

fn msg<E: fmt::Display>(e: E) -> String {
    e.to_string()
}

/// The embedded font, registered with plotters once per process (plotters measures text
/// with it; [`Canvas`] draws it). `None` if the bytes do not parse.
fn font() -> Option<&'static FontRef<'static>> {
    static FONT_REF: OnceLock<Option<FontRef<'static>>> = OnceLock::new();
    FONT_REF
        .get_or_init(|| {
            let font = FontRef::try_from_slice(FONT).ok()?;
            register_font(FAMILY, FontStyle::Normal, FONT).ok()?;
            Some(font)
        })
        .as_ref()
}

/// Draws into an RGB buffer with `draw`, then writes the buffer as a PNG.
fn render(
    path: &Path,
    width: u32,
    height: u32,
    draw: impl FnOnce(&Area<'_>) -> DrawResult,
) -> Result<(), PlotError> {
    let Some(font) = font() else {
        return Err(PlotError::Font { path: path.to_owned() });
    };
    let mut rgb = vec![0u8; width as usize * height as usize * 3];
    {
        let root = Canvas::new(&mut rgb, (width, height), font).into_drawing_area();
        root.fill(&WHITE)
            .map_err(msg)
            .and_then(|()| draw(&root))
            .and_then(|()| root.present().map_err(msg))
            .map_err(|message| PlotError::Draw { path: path.to_owned(), message })?;
    }
    write_rgb_png(path, width, height, &rgb)
        .map_err(|message| PlotError::Write { path: path.to_owned(), message })
}

fn write_rgb_png(path: &Path, width: u32, height: u32, rgb: &[u8]) -> Result<(), String> {
    let file = File::create(path).map_err(msg)?;
    let mut encoder = png::Encoder::new(BufWriter::new(file), width, height);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    let mut writer = encoder.write_header().map_err(msg)?;
    writer.write_image_data(rgb).map_err(msg)?;
    writer.finish().map_err(msg)
}

/// Ten distinguishable colours (matplotlib's "tab10").
const PALETTE: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];
const TEXT: RGBColor = RGBColor(20, 20, 20);
const REFERENCE: RGBColor = RGBColor(60, 60, 60);

/// Sizes in pixels, scaled with the image.
struct Style {
    scale: f64,
}

impl Style {
    fn new(width: u32, height_per_panel: u32) -> Self {
        let scale =
            (f64::from(width) / 1000.0).min(f64::from(height_per_panel) / 200.0).clamp(0.7, 2.5);
        Self { scale }
    }

    fn px(&self, base: f64) -> u32 {
        (base * self.scale).round() as u32
    }

    fn font(&self, base: f64) -> TextStyle<'static> {
        (FAMILY, base * self.scale).into_font().color(&TEXT)
    }

    fn figure_title_h(&self, has_title: bool) -> u32 {
        if has_title { self.px(40.0) } else { self.px(8.0) }
    }

    fn panel_title_h(&self) -> u32 {
        self.px(24.0)
    }

    /// Tick labels and the x-axis description under the bottom panel.
    fn x_axis_h(&self) -> u32 {
        self.px(52.0)
    }

    fn y_axis_w(&self) -> u32 {
        self.px(88.0)
    }

    /// Room left of the y-axis description, whose tallest glyphs reach a little past the
    /// text box plotters places it by.
    fn left_margin(&self) -> u32 {
        self.px(10.0)
    }

    fn right_margin(&self) -> u32 {
        self.px(24.0)
    }

    /// Heights of the panels' areas (the last one includes the x axis), or `None` if a
    /// plot area would be too small.
    fn panel_heights(&self, has_title: bool, panels: usize, height: u32) -> Option<Vec<u32>> {
        let fixed = self.figure_title_h(has_title) + self.x_axis_h();
        let per_panel = height.checked_sub(fixed)? / panels as u32;
        if per_panel < self.panel_title_h() + self.px(40.0) {
            return None;
        }
        let mut heights = vec![per_panel; panels];
        heights[panels - 1] =
            height - self.figure_title_h(has_title) - per_panel * (panels as u32 - 1);
        Some(heights)
    }
}

/// How a y value maps onto the plotted (linear) coordinate.
#[derive(Debug, Clone, Copy)]
enum YAxis {
    Linear {
        lo: f64,
        hi: f64,
    },
    /// Decades `lo..hi` of log10.
    Log {
        lo: i32,
        hi: i32,
    },
}

impl YAxis {
    fn range(self) -> Range<f64> {
        match self {
            YAxis::Linear { lo, hi } => lo..hi,
            YAxis::Log { lo, hi } => f64::from(lo)..f64::from(hi),
        }
    }

    /// The plotted coordinate of `y`, `None` for a gap.
    fn map(self, y: f64) -> Option<f64> {
        if !usable(y) {
            return None;
        }
        match self {
            YAxis::Linear { .. } => Some(y),
            YAxis::Log { lo, .. } => {
                Some(if y > 0.0 { y.log10().max(f64::from(lo)) } else { f64::from(lo) })
            }
        }
    }
}

fn usable(v: f64) -> bool {
    v.is_finite() && v.abs() <= MAX_ABS
}

/// Smallest and largest of the usable values, `None` if there are none.
fn extent(values: impl IntoIterator<Item = f64>) -> Option<(f64, f64)> {
    values.into_iter().filter(|v| usable(*v)).fold(None, |acc, v| match acc {
        None => Some((v, v)),
        Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
    })
}

/// A linear range around `lo..=hi` with a 5 % margin (or around a constant value);
/// `floor_zero` keeps a non-negative range starting at zero (histogram counts).
fn linear_axis(extent: Option<(f64, f64)>, floor_zero: bool) -> YAxis {
    let Some((lo, hi)) = extent else {
        return YAxis::Linear { lo: 0.0, hi: 1.0 };
    };
    let mag = lo.abs().max(hi.abs());
    let (lo, hi) = if hi - lo <= (mag * 1e-9).max(1e-100) {
        let pad = if mag > 1e-100 { mag * 0.1 } else { 1.0 };
        (lo - pad, hi + pad)
    } else {
        let pad = (hi - lo) * 0.05;
        (lo - pad, hi + pad)
    };
    if floor_zero && lo < 0.0 { YAxis::Linear { lo: 0.0, hi } } else { YAxis::Linear { lo, hi } }
}

/// Whole decades around the positive values; `tail` extends the bottom for bars of the
/// smallest value to have height.
fn log_axis(values: impl IntoIterator<Item = f64>, tail: bool) -> YAxis {
    let Some((lo, hi)) = extent(values.into_iter().filter(|v| *v > 0.0)) else {
        return YAxis::Log { lo: -1, hi: 0 };
    };
    let lo = if tail { lo * 0.5 } else { lo };
    let lo_dec = lo.log10().floor() as i32;
    let hi_dec = (hi.log10().ceil() as i32).max(lo_dec + 1);
    YAxis::Log { lo: lo_dec, hi: hi_dec }
}

/// The x range of the whole figure: all usable sample times.
fn time_range(figure: &Figure) -> Range<f64> {
    let times = figure.panels.iter().flat_map(|p| &p.series).flat_map(|s| s.t.iter().copied());
    match extent(times) {
        None => 0.0..1.0,
        Some((lo, hi)) if hi - lo <= (lo.abs().max(hi.abs()) * 1e-12).max(1e-100) => {
            let pad = if lo.abs() > 1e-100 { lo.abs() * 0.05 } else { 0.5 };
            (lo - pad)..(hi + pad)
        }
        Some((lo, hi)) => lo..hi,
    }
}

/// Tick labels with as many decimals as the tick spacing needs; scientific notation for
/// very large or small magnitudes.
fn tick_formatter(range: Range<f64>, ticks: usize) -> impl Fn(&f64) -> String {
    let keys: Vec<f64> = RangedCoordf64::from(range.clone()).key_points(ticks);
    let step = match keys.as_slice() {
        [a, b, ..] => (b - a).abs(),
        _ => (range.end - range.start).abs(),
    };
    let mag = keys.iter().fold(0.0_f64, |m, v| m.max(v.abs())).max(step);
    let step_exp = step.log10().floor() as i32;
    let mag_exp = mag.log10().floor() as i32;
    let scientific = !(-3..5).contains(&mag_exp);
    move |v: &f64| {
        let v = if v.abs() < step * 1e-6 { 0.0 } else { *v };
        if scientific {
            format!("{:.*e}", (mag_exp - step_exp).clamp(0, 6) as usize, v)
        } else {
            format!("{:.*}", (-step_exp).clamp(0, 9) as usize, v)
        }
    }
}

/// Decade labels `10ⁿ` at whole exponents, nothing between.
fn decade_label(v: &f64) -> String {
    if (v - v.round()).abs() > 1e-6 {
        return String::new();
    }
    const SUPERSCRIPT: [char; 10] = ['⁰', '¹', '²', '³', '⁴', '⁵', '⁶', '⁷', '⁸', '⁹'];
    let e = v.round() as i64;
    let mut label = String::from("10");
    if e < 0 {
        label.push('⁻');
    }
    for d in e.unsigned_abs().to_string().bytes() {
        label.push(SUPERSCRIPT[usize::from(d - b'0')]);
    }
    label
}

/// What a panel's frame needs to know.
struct Frame<'s> {
    title: &'s str,
    y_label: &'s str,
    /// The x-axis description when this plot carries the x axis.
    x_axis: Option<&'s str>,
    x: Range<f64>,
    y: YAxis,
}

/// Draws the panel title, the axes, grid and tick labels, and returns the chart to draw
/// the data into.
fn draw_frame<'a, 'b>(
    area: &'a Area<'b>,
    style: &Style,
    frame: &Frame<'_>,
) -> Result<Chart<'a, 'b>, String> {
    let (title_area, chart_area) = area.split_vertically(style.panel_title_h());
    if !frame.title.is_empty() {
        let font = style.font(15.0).pos(plotters::style::text_anchor::Pos::new(
            plotters::style::text_anchor::HPos::Left,
            plotters::style::text_anchor::VPos::Center,
        ));
        let y = style.panel_title_h() as i32 / 2 + style.px(2.0) as i32;
        title_area
            .draw_text(frame.title, &font, ((style.left_margin() + style.y_axis_w()) as i32, y))
            .map_err(msg)?;
    }
    // Under the bottom plot: tick labels and the description, with room below for its
    // descenders.
    let (x_area_h, bottom_margin) = if frame.x_axis.is_some() {
        (style.x_axis_h() - style.px(6.0), style.px(6.0))
    } else {
        (0, 0)
    };
    let mut chart = ChartBuilder::on(&chart_area)
        .margin_left(style.left_margin())
        .margin_right(style.right_margin())
        .margin_top(style.px(2.0))
        .margin_bottom(bottom_margin)
        .x_label_area_size(x_area_h)
        .y_label_area_size(style.y_axis_w())
        .build_cartesian_2d(frame.x.clone(), frame.y.range())
        .map_err(msg)?;
    let (plot_w, plot_h) = chart.plotting_area().dim_in_pixel();
    let x_ticks = (plot_w as usize / style.px(90.0).max(1) as usize).clamp(2, 12);
    let x_format = tick_formatter(frame.x.clone(), x_ticks);
    let max_y_ticks = (plot_h as usize / style.px(32.0).max(1) as usize).clamp(2, 10);
    let (y_ticks, y_format): (usize, Box<Formatter>) = match frame.y {
        YAxis::Linear { lo, hi } => (max_y_ticks, Box::new(tick_formatter(lo..hi, max_y_ticks))),
        YAxis::Log { lo, hi } => (
            // At most one label per decade: the key points then fall on whole decades.
            (usize::try_from(hi - lo).unwrap_or(1) + 1).min(max_y_ticks),
            Box::new(decade_label),
        ),
    };
    let grid = RGBColor(0, 0, 0).mix(0.14);
    let light = RGBColor(0, 0, 0).mix(0.05);
    let mut mesh = chart.configure_mesh();
    mesh.x_labels(x_ticks)
        .y_labels(y_ticks)
        .x_label_formatter(&x_format)
        .y_label_formatter(&*y_format)
        .label_style(style.font(13.0))
        .axis_desc_style(style.font(14.0))
        .bold_line_style(grid)
        .light_line_style(light)
        .axis_style(TEXT)
        .x_max_light_lines(4)
        .y_max_light_lines(if matches!(frame.y, YAxis::Log { .. }) { 0 } else { 4 })
        .y_desc(frame.y_label);
    if let Some(x_label) = frame.x_axis {
        mesh.x_desc(x_label);
    }
    mesh.draw().map_err(msg)?;
    if let YAxis::Log { lo, hi } = frame.y {
        // Minor grid at 2..9 times each decade, if the decades are far enough apart.
        if plot_h as f64 / f64::from(hi - lo) > 4.0 * style.px(12.0) as f64 {
            let x = frame.x.clone();
            let minors =
                (lo..hi).flat_map(|d| (2..10).map(move |k| f64::from(d) + f64::from(k).log10()));
            chart
                .draw_series(
                    minors.map(|y| PathElement::new(vec![(x.start, y), (x.end, y)], light)),
                )
                .map_err(msg)?;
        }
    }
    Ok(chart)
}

/// Frames the plot area, and writes `note` in its middle if there is one.
fn finish_frame(
    root: &Area<'_>,
    chart: &Chart<'_, '_>,
    style: &Style,
    note: Option<&str>,
) -> DrawResult {
    if let Some(note) = note {
        let (x, y) = {
            let x = chart.x_range();
            let y = chart.y_range();
            ((x.start + x.end) / 2.0, (y.start + y.end) / 2.0)
        };
        let font = style.font(15.0).color(&RGBColor(110, 110, 110)).pos(
            plotters::style::text_anchor::Pos::new(
                plotters::style::text_anchor::HPos::Center,
                plotters::style::text_anchor::VPos::Center,
            ),
        );
        chart.plotting_area().draw(&Text::new(note.to_owned(), (x, y), font)).map_err(msg)?;
    }
    // Just outside the plot area, where plotters draws its left and bottom axis lines.
    let (xs, ys) = chart.plotting_area().get_pixel_range();
    root.draw(&Rectangle::new(
        [(xs.start - 1, ys.start - 1), (xs.end, ys.end)],
        TEXT.stroke_width(1),
    ))
    .map_err(msg)
}

fn draw_legend<'a, 'b: 'a>(chart: &mut Chart<'a, 'b>, style: &Style) -> DrawResult {
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .margin(style.px(6.0))
        .legend_area_size(style.px(26.0))
        .label_font(style.font(13.0))
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(0, 0, 0).mix(0.35))
        .draw()
        .map_err(msg)
}

fn draw_figure(root: &Area<'_>, figure: &Figure, style: &Style, heights: &[u32]) -> DrawResult {
    let (header, mut rest) = root.split_vertically(style.figure_title_h(!figure.title.is_empty()));
    draw_title(&header, &figure.title, style)?;
    let x = time_range(figure);
    let placeholder = [Panel::default()];
    let panels: &[Panel] = if figure.panels.is_empty() { &placeholder } else { &figure.panels };
    for (i, (panel, height)) in panels.iter().zip(heights).enumerate() {
        let (area, below) = rest.split_vertically(*height);
        rest = below;
        let bottom = i + 1 == panels.len();
        let note = if figure.panels.is_empty() { Some("no panels") } else { None };
        draw_panel(
            root,
            &area,
            panel,
            style,
            x.clone(),
            bottom.then_some(figure.x_label.as_str()),
            note,
        )?;
    }
    Ok(())
}

fn draw_title(header: &Area<'_>, title: &str, style: &Style) -> DrawResult {
    if title.is_empty() {
        return Ok(());
    }
    let (w, h) = header.dim_in_pixel();
    let font = style.font(20.0).pos(plotters::style::text_anchor::Pos::new(
        plotters::style::text_anchor::HPos::Center,
        plotters::style::text_anchor::VPos::Center,
    ));
    header.draw_text(title, &font, (w as i32 / 2, h as i32 / 2 + style.px(4.0) as i32)).map_err(msg)
}

fn draw_panel(
    root: &Area<'_>,
    area: &Area<'_>,
    panel: &Panel,
    style: &Style,
    x: Range<f64>,
    x_axis: Option<&str>,
    note: Option<&str>,
) -> DrawResult {
    let values = || {
        panel
            .series
            .iter()
            .flat_map(|s| s.y.iter().take(s.t.len()).copied())
            .chain(panel.hlines.iter().copied())
    };
    let y =
        if panel.log_y { log_axis(values(), false) } else { linear_axis(extent(values()), false) };
    let frame = Frame { title: &panel.title, y_label: &panel.y_label, x_axis, x: x.clone(), y };
    let mut chart = draw_frame(area, style, &frame)?;
    let y_range = y.range();
    // Shading in pixels, over the whole height of the plot area.
    let (_, rows) = chart.plotting_area().get_pixel_range();
    for &(a, b) in &panel.shaded {
        let (a, b) = (a.min(b).max(x.start), a.max(b).min(x.end));
        if usable(a) && usable(b) && a < b {
            let (xa, _) = chart.backend_coord(&(a, y_range.start));
            let (xb, _) = chart.backend_coord(&(b, y_range.start));
            root.draw(&Rectangle::new(
                [(xa, rows.start), (xb, rows.end)],
                RGBColor(0, 0, 0).mix(0.09).filled(),
            ))
            .map_err(msg)?;
        }
    }
    let hlines = panel.hlines.iter().filter_map(|&h| {
        y.map(h)
            .map(|h| PathElement::new(vec![(x.start, h), (x.end, h)], REFERENCE.stroke_width(1)))
    });
    chart.draw_series(hlines).map_err(msg)?;

    let columns = chart.plotting_area().dim_in_pixel().0.max(1) as usize;
    let stroke = style.px(2.0).max(1);
    let mut drawn = false;
    for (i, series) in panel.series.iter().enumerate() {
        let color = PALETTE[i % PALETTE.len()];
        let segments = decimate(&series.t, &series.y, |v| y.map(v), x.clone(), columns);
        drawn |= !segments.is_empty();
        let dot = style.px(2.0).max(1);
        let elements =
            segments.into_iter().map(|segment| -> DynElement<'static, Canvas<'_>, (f64, f64)> {
                if segment.len() == 1 {
                    Circle::new(segment[0], dot, color.filled()).into_dyn()
                } else {
                    PathElement::new(segment, color.stroke_width(stroke)).into_dyn()
                }
            });
        let anno = chart.draw_series(elements).map_err(msg)?;
        if !series.label.is_empty() {
            let legend = style.px(18.0) as i32;
            anno.label(series.label.as_str()).legend(move |(lx, ly)| {
                PathElement::new(vec![(lx, ly), (lx + legend, ly)], color.stroke_width(stroke))
            });
        }
    }
    let positive = || values().any(|v| usable(v) && v > 0.0);
    let note = note
        .or((!drawn).then_some("no finite data"))
        .or((panel.log_y && !positive()).then_some("no positive data (log axis)"));
    finish_frame(root, &chart, style, note)?;
    if panel.series.iter().any(|s| !s.label.is_empty()) {
        draw_legend(&mut chart, style)?;
    }
    Ok(())
}

/// The polyline pieces of one series in plotted coordinates: broken at gaps, and reduced
/// to at most four points (first, smallest, largest, last) per pixel column.
fn decimate(
    t: &[f64],
    y: &[f64],
    map: impl Fn(f64) -> Option<f64>,
    x: Range<f64>,
    columns: usize,
) -> Vec<Vec<(f64, f64)>> {
    #[derive(Clone, Copy)]
    struct Point {
        index: usize,
        t: f64,
        y: f64,
    }
    struct Bucket {
        column: usize,
        first: Point,
        min: Point,
        max: Point,
        last: Point,
    }
    fn flush(bucket: &mut Option<Bucket>, segment: &mut Vec<(f64, f64)>) {
        if let Some(b) = bucket.take() {
            let mut points = [b.first, b.min, b.max, b.last];
            points.sort_by_key(|p| p.index);
            let mut previous = None;
            for p in points {
                if previous != Some(p.index) {
                    segment.push((p.t, p.y));
                    previous = Some(p.index);
                }
            }
        }
    }
    let scale = columns as f64 / (x.end - x.start);
    let mut segments = Vec::new();
    let mut segment = Vec::new();
    let mut bucket: Option<Bucket> = None;
    for (index, (&t, &v)) in t.iter().zip(y).enumerate() {
        let point = match (usable(t), map(v)) {
            (true, Some(y)) => Point { index, t, y },
            _ => {
                flush(&mut bucket, &mut segment);
                if !segment.is_empty() {
                    segments.push(std::mem::take(&mut segment));
                }
                continue;
            }
        };
        let column = (((t - x.start) * scale).floor().max(0.0) as usize).min(columns - 1);
        match &mut bucket {
            Some(b) if b.column == column => {
                if point.y < b.min.y {
                    b.min = point;
                }
                if point.y > b.max.y {
                    b.max = point;
                }
                b.last = point;
            }
            _ => {
                flush(&mut bucket, &mut segment);
                bucket = Some(Bucket { column, first: point, min: point, max: point, last: point });
            }
        }
    }
    flush(&mut bucket, &mut segment);
    if !segment.is_empty() {
        segments.push(segment);
    }
    segments
}

fn check_bins(h: &Histogram) -> Result<(), String> {
    if h.edges.is_empty() && h.counts.is_empty() {
        return Ok(());
    }
    if h.edges.len() != h.counts.len() + 1 {
        return Err(format!(
            "{} bin edges for {} counts (need one more edge than counts)",
            h.edges.len(),
            h.counts.len()
        ));
    }
    if let Some(e) = h.edges.iter().find(|e| !usable(**e)) {
        return Err(format!("bin edge {e} is not finite"));
    }
    if let Some(w) = h.edges.windows(2).find(|w| w[0] >= w[1]) {
        return Err(format!("bin edges {} and {} do not increase", w[0], w[1]));
    }
    Ok(())
}

fn draw_histogram(root: &Area<'_>, h: &Histogram, style: &Style, height: u32) -> DrawResult {
    let (header, rest) = root.split_vertically(style.figure_title_h(!h.title.is_empty()));
    draw_title(&header, &h.title, style)?;
    let (area, _) = rest.split_vertically(height);
    let x = match (h.edges.first(), h.edges.last()) {
        (Some(&a), Some(&b)) if a < b => a..b,
        _ => 0.0..1.0,
    };
    let counts = || h.counts.iter().map(|&c| c as f64);
    let y = if h.log_y {
        log_axis(counts(), true)
    } else {
        linear_axis(extent(counts().chain(std::iter::once(0.0))), true)
    };
    let frame = Frame { title: "", y_label: &h.y_label, x_axis: Some(&h.x_label), x: x.clone(), y };
    let mut chart = draw_frame(&area, style, &frame)?;
    let base = y.range().start;
    let color = PALETTE[0];
    let bars = h.counts.iter().enumerate().filter_map(|(i, &c)| {
        let top = if c == 0 { None } else { y.map(c as f64) }?;
        Some(Rectangle::new([(h.edges[i], base), (h.edges[i + 1], top)], color.mix(0.8).filled()))
    });
    chart.draw_series(bars).map_err(msg)?;
    let y_range = y.range();
    let vlines = h.vlines.iter().filter(|v| usable(**v) && x.contains(v)).map(|&v| {
        PathElement::new(
            vec![(v, y_range.start), (v, y_range.end)],
            PALETTE[3].stroke_width(style.px(2.0).max(1)),
        )
    });
    chart.draw_series(vlines).map_err(msg)?;
    let note = h.counts.iter().all(|&c| c == 0).then_some("no samples");
    finish_frame(root, &chart, style, note)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decimation_keeps_extremes_in_order_and_breaks_at_gaps() {
        let t: Vec<f64> = (0..1000).map(f64::from).collect();
        let mut y = vec![0.0; 1000];
        y[10] = 5.0;
        y[11] = -5.0;
        y[500] = f64::NAN;
        let segments = decimate(&t, &y, |v| v.is_finite().then_some(v), 0.0..999.0, 10);
        assert_eq!(segments.len(), 2);
        let first = &segments[0];
        assert!(first.len() <= 4 * 6);
        let spike = first.iter().position(|p| p.1 == 5.0).unwrap();
        assert_eq!(first[spike + 1].1, -5.0);
        assert!(first.windows(2).all(|w| w[0].0 < w[1].0));
        assert_eq!(first.last().unwrap().0, 499.0);
        assert_eq!(segments[1][0].0, 501.0);
    }

    #[test]
    fn axes_handle_constant_empty_and_decades() {
        let YAxis::Linear { lo, hi } = linear_axis(extent([3.0, 3.0, f64::NAN]), false) else {
            panic!()
        };
        assert!(lo < 3.0 && hi > 3.0);
        assert!(matches!(
            linear_axis(extent([f64::INFINITY]), false),
            YAxis::Linear { lo: 0.0, hi: 1.0 }
        ));
        assert!(matches!(log_axis([2e-5, 0.0, -1.0, 30.0], false), YAxis::Log { lo: -5, hi: 2 }));
        assert!(matches!(log_axis([1.0, 1.0], false), YAxis::Log { lo: 0, hi: 1 }));
        assert_eq!(YAxis::Log { lo: -5, hi: 2 }.map(-3.0), Some(-5.0));
    }

    #[test]
    fn labels() {
        assert_eq!(decade_label(&-3.0), "10⁻³");
        assert_eq!(decade_label(&12.0), "10¹²");
        assert_eq!(decade_label(&0.5), "");
        let f = tick_formatter(-1.0..1.0, 6);
        assert_eq!(f(&0.5), "0.5");
        assert_eq!(f(&-0.0), "0.0");
        let f = tick_formatter(0.0..2e-4, 5);
        assert_eq!(f(&1e-4), "1.0e-4");
    }
}
