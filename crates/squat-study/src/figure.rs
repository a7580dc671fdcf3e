//! Figures of studies, drawn with plotters into PNG (bitmap, text rasterised from the
//! embedded Ubuntu font, no system font library) or SVG: the heatmap of a two-grid sweep,
//! the line-and-band of a one-grid sweep. `squat plot`'s telemetry panels live in
//! [`super::telemetry_plot`] and share [`FigureSize`] and [`save`].

use std::path::Path;
use std::sync::Once;

use plotters::coord::Shift;
use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
use plotters::prelude::*;
use plotters::style::FontStyle;

use super::limits::MAX_FIGURE_PX;
use super::raster::TextBitmap;
use super::spec::{Grid, Spacing};
use super::sweep::{PointStats, StudyPlan, StudyScenario, best_point, higher_is_better};

/// The font family every figure uses (registered from the embedded Ubuntu Light).
pub const FONT: &str = "sans-serif";

static FONTS: Once = Once::new();

/// Register the embedded font with plotters (once per process).
pub fn ensure_fonts() {
    FONTS.call_once(|| {
        // The bytes are a valid TrueType font shipped with egui; failure would only mean
        // text-less bitmaps, never a panic.
        let _ = plotters::style::register_font(
            FONT,
            FontStyle::Normal,
            epaint_default_fonts::UBUNTU_LIGHT,
        );
    });
}

/// Output format, from the file extension.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    /// `.png`.
    Png,
    /// `.svg`.
    Svg,
}

impl Format {
    /// `.png` or `.svg` (any case); anything else is refused, naming `flag`.
    pub fn of(flag: &str, path: &Path) -> Result<Format, String> {
        match path
            .extension()
            .map(|e| e.to_string_lossy().to_ascii_lowercase())
            .as_deref()
        {
            Some("png") => Ok(Format::Png),
            Some("svg") => Ok(Format::Svg),
            _ => Err(format!(
                "{flag} {}: the figure must be a .png or a .svg file",
                path.display()
            )),
        }
    }
}

/// Pixel size of a figure and the scale of its text and lines (1 = 100 dpi).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FigureSize {
    /// Width, px.
    pub width_px: u32,
    /// Height, px.
    pub height_px: u32,
    /// Text and line scale: dots per inch / 100.
    pub scale: f64,
}

impl FigureSize {
    /// `width × height` pixels at 100 dpi.
    pub fn pixels(width_px: u32, height_px: u32) -> Self {
        Self {
            width_px,
            height_px,
            scale: 1.0,
        }
    }

    /// Parse a size flag named `flag` (`WxH` in pixels, or `7x5in` / `18x12cm`) with `--dpi` (used for the
    /// physical units; SVG counts 96 px per inch, as browsers do).
    pub fn parse(flag: &str, size: &str, dpi: f64, format: Format) -> Result<Self, String> {
        if !(dpi.is_finite() && (20.0..=2400.0).contains(&dpi)) {
            return Err(format!("--dpi {dpi}: must lie in 20–2400"));
        }
        let s = size.trim().to_ascii_lowercase();
        let (body, per_unit) = if let Some(b) = s.strip_suffix("in") {
            (b, Some(1.0))
        } else if let Some(b) = s.strip_suffix("cm") {
            (b, Some(1.0 / 2.54))
        } else {
            (s.strip_suffix("px").unwrap_or(&s), None)
        };
        let (w, h) = body
            .split_once('x')
            .ok_or_else(|| format!("{flag} {size}: expected WxH, 7x5in or 18x12cm"))?;
        let num = |t: &str| -> Result<f64, String> {
            t.trim()
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite() && *x > 0.0)
                .ok_or_else(|| format!("{flag} {size}: `{t}` is not a positive number"))
        };
        let (w, h) = (num(w)?, num(h)?);
        let (px_per_unit, scale) = match (per_unit, format) {
            (Some(u), Format::Png) => (dpi * u, dpi / 100.0),
            (Some(u), Format::Svg) => (96.0 * u, 0.96),
            (None, _) => (1.0, 1.0),
        };
        let (wp, hp) = ((w * px_per_unit).round(), (h * px_per_unit).round());
        let max = f64::from(MAX_FIGURE_PX);
        if !(160.0..=max).contains(&wp) || !(120.0..=max).contains(&hp) {
            return Err(format!(
                "{flag} {size} at {dpi} dpi is {wp}×{hp} px; each side must lie in 160/120–{MAX_FIGURE_PX} px"
            ));
        }
        Ok(Self {
            width_px: wp as u32,
            height_px: hp as u32,
            scale,
        })
    }

    /// A length of `x` at 100 dpi, in this figure's pixels.
    pub fn px(&self, x: f64) -> i32 {
        (x * self.scale).round() as i32
    }

    /// A font size of `pt` points at 100 dpi.
    pub fn font(&self, pt: f64) -> f64 {
        pt * self.scale
    }
}

/// Something that draws itself on a plotters area.
pub trait Figure {
    /// Draw on `area` (already sized).
    fn draw<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        size: &FigureSize,
    ) -> Result<(), String>;
}

/// Draw `fig` as a PNG image in memory (RGB, 8 bits per channel).
pub fn render_rgb<F: Figure>(fig: &F, size: &FigureSize) -> Result<image::RgbImage, String> {
    ensure_fonts();
    let (w, h) = (size.width_px, size.height_px);
    let mut buf = vec![255u8; w as usize * h as usize * 3];
    {
        let root = TextBitmap::with_buffer(&mut buf, (w, h)).into_drawing_area();
        fig.draw(&root, size)?;
        root.present().map_err(|e| e.to_string())?;
    }
    image::RgbImage::from_raw(w, h, buf).ok_or_else(|| "figure buffer size".to_string())
}

/// Draw `fig` as SVG text.
pub fn render_svg<F: Figure>(fig: &F, size: &FigureSize) -> Result<String, String> {
    ensure_fonts();
    let mut text = String::new();
    {
        let root =
            SVGBackend::with_string(&mut text, (size.width_px, size.height_px)).into_drawing_area();
        fig.draw(&root, size)?;
        root.present().map_err(|e| e.to_string())?;
    }
    Ok(text)
}

/// Draw `fig` and write it to `path` (PNG or SVG by extension), atomically.
pub fn save<F: Figure>(fig: &F, path: &Path, size: &FigureSize) -> Result<(), String> {
    let bytes = match Format::of("figure", path)? {
        Format::Png => {
            let img = render_rgb(fig, size)?;
            let mut png = Vec::new();
            image::codecs::png::PngEncoder::new(&mut png)
                .write_image_rgb(&img)
                .map_err(|e| e.to_string())?;
            png
        }
        Format::Svg => render_svg(fig, size)?.into_bytes(),
    };
    squat_core::util::write_atomic(path, |w| w.write_all(&bytes))
        .map_err(|e| format!("{}: cannot write figure: {e}", path.display()))
}

trait WriteRgb {
    fn write_image_rgb(self, img: &image::RgbImage) -> image::ImageResult<()>;
}

impl<W: std::io::Write> WriteRgb for image::codecs::png::PngEncoder<W> {
    fn write_image_rgb(self, img: &image::RgbImage) -> image::ImageResult<()> {
        use image::ImageEncoder;
        self.write_image(
            img.as_raw(),
            img.width(),
            img.height(),
            image::ExtendedColorType::Rgb8,
        )
    }
}

/// The unit of a summary field, from its name's suffix.
pub fn metric_unit(metric: &str) -> &'static str {
    for (suffix, unit) in [
        ("_nm", "N·m"),
        ("_mps", "m/s"),
        ("_rad", "rad"),
        ("_ms", "ms"),
        ("_m", "m"),
        ("_n", "N"),
        ("_s", "s"),
    ] {
        if metric.ends_with(suffix) {
            return unit;
        }
    }
    "1"
}

/// A grid key with its unit, when it is a known gain (`controller.kp [1/s²]`).
pub fn key_label(key: &str) -> String {
    let unit = match key.rsplit('.').next().unwrap_or(key) {
        "kp" | "kp_att" => "1/s²",
        "kd" | "kd_att" | "lambda" | "k" => "1/s",
        "ki" => "1/s³",
        "integral_limit" => "m·s",
        "dt" | "duration" | "settle" => "s",
        "controller_rate_hz" | "gust_frequency" => "Hz",
        "wind" | "gust" | "thrust_min" | "thrust_max" => "N",
        "mass" => "kg",
        "divergence_limit" | "collision_radius" | "radius" => "m",
        _ => "",
    };
    if unit.is_empty() {
        key.to_string()
    } else {
        format!("{key} [{unit}]")
    }
}

/// A short tick label: `0`, `12`, `0.25`, `3e-6`.
pub fn tick(v: f64) -> String {
    let a = v.abs();
    if a < 1e-300 {
        "0".to_string()
    } else if !(1e-2..1e5).contains(&a) {
        let s = format!("{v:.1e}");
        s.replace(".0e", "e")
    } else if a >= 100.0 {
        format!("{v:.0}")
    } else {
        let s = format!("{v:.3}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    }
}

/// Viridis colour map at `t` ∈ [0, 1] (clamped): dark blue (low) to yellow (high).
pub fn viridis(t: f64) -> [u8; 3] {
    const STOPS: [[f64; 3]; 9] = [
        [68.0, 1.0, 84.0],
        [71.0, 44.0, 122.0],
        [59.0, 81.0, 139.0],
        [44.0, 113.0, 142.0],
        [33.0, 144.0, 141.0],
        [39.0, 173.0, 129.0],
        [92.0, 200.0, 99.0],
        [170.0, 220.0, 50.0],
        [253.0, 231.0, 37.0],
    ];
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let x = t * (STOPS.len() - 1) as f64;
    let i = (x.floor() as usize).min(STOPS.len() - 2);
    let f = x - i as f64;
    let c = |k: usize| (STOPS[i][k] + f * (STOPS[i + 1][k] - STOPS[i][k])).round() as u8;
    [c(0), c(1), c(2)]
}

/// One axis of a figure over a grid: its label and the tick label of each point.
#[derive(Clone, Debug, PartialEq)]
pub struct GridAxis {
    /// Axis description (the key and its unit).
    pub label: String,
    /// The points' tick labels.
    pub ticks: Vec<String>,
    /// The points as numbers, when all are numbers.
    pub values: Option<Vec<f64>>,
    /// Log-spaced (`log(a..b):n`).
    pub log: bool,
}

impl GridAxis {
    /// From a parsed grid.
    pub fn of(grid: &Grid) -> Self {
        Self {
            label: key_label(&grid.key),
            ticks: grid
                .values
                .iter()
                .map(|v| v.num.map_or_else(|| v.text.clone(), tick))
                .collect(),
            values: grid.values.iter().map(|v| v.num).collect(),
            log: grid.spacing == Spacing::Log,
        }
    }

    /// The fractional index of value `x` (between the points it lies between; log spacing
    /// interpolates logarithmically), or `None` outside the grid or on a non-numeric one.
    pub fn position(&self, x: f64) -> Option<f64> {
        let v = self.values.as_ref()?;
        let f = |y: f64| if self.log { y.max(1e-300).ln() } else { y };
        if v.len() == 1 {
            return (x == v[0]).then_some(0.0);
        }
        for i in 0..v.len() - 1 {
            let (a, b) = (f(v[i]), f(v[i + 1]));
            let (lo, hi) = if a <= b { (a, b) } else { (b, a) };
            let fx = f(x);
            if (lo..=hi).contains(&fx) && b != a {
                return Some(i as f64 + (fx - a) / (b - a));
            }
        }
        None
    }
}

/// One cell of a heatmap (one grid point).
#[derive(Clone, Debug, PartialEq)]
pub struct HeatCell {
    /// The statistic shown (mean of the metric), if any flight gave one.
    pub value: Option<f64>,
    /// Fraction of flights that succeeded.
    pub success_rate: f64,
    /// Some flight diverged.
    pub diverged: bool,
    /// Some flight collided.
    pub collided: bool,
    /// Flights flown here (0: not flown yet).
    pub flights: usize,
}

/// The heatmap of a two-grid sweep: x = first grid, y = second.
#[derive(Clone, Debug, PartialEq)]
pub struct Heatmap {
    /// Title above the map.
    pub title: String,
    /// First grid.
    pub x: GridAxis,
    /// Second grid.
    pub y: GridAxis,
    /// Cells, `ix * ny + iy` (the sweep's grid-point order).
    pub cells: Vec<HeatCell>,
    /// Colour bar description (metric and unit).
    pub value_label: String,
    /// Logarithmic colour scale.
    pub log_color: bool,
    /// Larger values are better (the colour map is then reversed, so best is always yellow).
    pub higher_better: bool,
    /// The best cell `(ix, iy)`.
    pub best: Option<(usize, usize)>,
    /// The scenario's own values as fractional cell indices, when inside the grid.
    pub current: Option<(f64, f64)>,
}

/// Cells of a sweep from its per-point figures (points not flown yet stay empty).
pub fn heat_cells(points: usize, stats: &[PointStats]) -> Vec<HeatCell> {
    let mut cells = vec![
        HeatCell {
            value: None,
            success_rate: 0.0,
            diverged: false,
            collided: false,
            flights: 0,
        };
        points
    ];
    for p in stats {
        if let Some(c) = cells.get_mut(p.grid_point) {
            *c = HeatCell {
                value: p.metric.as_ref().map(|m| m.mean),
                success_rate: p.success_rate,
                diverged: p.diverged > 0,
                collided: p.collided > 0,
                flights: p.flights,
            };
        }
    }
    cells
}

/// `Err("{what}, the sweep has N")` unless the sweep has `n` grids.
fn require_grids(plan: &StudyPlan, n: usize, what: &str) -> Result<(), String> {
    if plan.grids.len() == n {
        Ok(())
    } else {
        Err(format!("{what}, the sweep has {}", plan.grids.len()))
    }
}

impl Heatmap {
    /// The heatmap of a two-grid sweep.
    pub fn of_sweep(
        plan: &StudyPlan,
        stats: &[PointStats],
        metric: &str,
        log_color: bool,
        study: Option<&StudyScenario>,
    ) -> Result<Heatmap, String> {
        require_grids(plan, 2, "a heatmap needs two grids")?;
        let (gx, gy) = (&plan.grids[0], &plan.grids[1]);
        let (x, y) = (GridAxis::of(gx), GridAxis::of(gy));
        let ny = gy.values.len();
        let best = best_point(stats, metric).map(|p| (p.grid_point / ny, p.grid_point % ny));
        let current = study.and_then(|s| {
            let px = x.position(s.number_at(&gx.key)?)?;
            let py = y.position(s.number_at(&gy.key)?)?;
            Some((px, py))
        });
        let samples = plan.samples;
        Ok(Heatmap {
            title: format!(
                "{}: mean {metric}{}",
                study.map_or("sweep", |s| s.base.name.as_str()),
                if samples > 1 {
                    format!(" over {samples} flights per cell")
                } else {
                    String::new()
                }
            ),
            x,
            y,
            cells: heat_cells(plan.points(), stats),
            value_label: format!("{metric} [{}]", metric_unit(metric)),
            log_color,
            higher_better: higher_is_better(metric),
            best,
            current,
        })
    }

    /// Range of the colour scale: the values of cells where every flight succeeded (or of
    /// every cell with a value when none did); log scales ignore values ≤ 0.
    pub fn value_range(&self) -> Option<(f64, f64)> {
        let usable = |c: &&HeatCell| {
            c.value
                .is_some_and(|v| v.is_finite() && (!self.log_color || v > 0.0))
        };
        let mut vals: Vec<f64> = self
            .cells
            .iter()
            .filter(usable)
            .filter(|c| c.success_rate >= 1.0)
            .filter_map(|c| c.value)
            .collect();
        if vals.is_empty() {
            vals = self
                .cells
                .iter()
                .filter(usable)
                .filter_map(|c| c.value)
                .collect();
        }
        let lo = vals.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = vals.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        if !lo.is_finite() {
            return None;
        }
        if hi > lo {
            Some((lo, hi))
        } else {
            let pad = if lo == 0.0 { 1.0 } else { lo.abs() * 0.1 };
            Some(if self.log_color {
                (lo / 1.5, lo * 1.5)
            } else {
                (lo - pad, lo + pad)
            })
        }
    }

    /// Where `v` falls on the colour scale, 0 (low end) to 1.
    pub fn scale_position(&self, v: f64, (lo, hi): (f64, f64)) -> f64 {
        if self.log_color {
            if v <= 0.0 {
                return 0.0;
            }
            (v.ln() - lo.ln()) / (hi.ln() - lo.ln())
        } else {
            (v - lo) / (hi - lo)
        }
    }

    /// The RGB colour of a value: viridis with the best end yellow.
    pub fn color_of(&self, v: f64, range: (f64, f64)) -> [u8; 3] {
        let t = self.scale_position(v, range).clamp(0.0, 1.0);
        viridis(if self.higher_better { t } else { 1.0 - t })
    }

    fn nx(&self) -> usize {
        self.x.ticks.len()
    }

    fn ny(&self) -> usize {
        self.y.ticks.len()
    }
}

/// Fill colours of cells where no flight succeeded.
const DIVERGED_FILL: RGBColor = RGBColor(150, 150, 150);
const COLLIDED_FILL: RGBColor = RGBColor(190, 90, 80);

fn err<E: std::fmt::Display>(e: E) -> String {
    e.to_string()
}

/// Show at most `max` tick labels of `n` evenly.
fn label_stride(n: usize, max: usize) -> usize {
    n.div_ceil(max.max(1)).max(1)
}

impl Figure for Heatmap {
    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        size: &FigureSize,
    ) -> Result<(), String> {
        root.fill(&WHITE).map_err(err)?;
        let (w, h) = (size.width_px as i32, size.height_px as i32);
        let bar_w = size.px(120.0).min(w / 3);
        let legend_h = size.px(34.0);
        let (upper, legend) = root.split_vertically(h - legend_h);
        let (main, bar) = upper.split_horizontally(w - bar_w);
        let (nx, ny) = (self.nx(), self.ny());
        let label_font = (FONT, size.font(13.0)).into_font();
        let desc_font = (FONT, size.font(15.0)).into_font();
        let mut chart = ChartBuilder::on(&main)
            .caption(&self.title, (FONT, size.font(18.0)))
            .margin(size.px(10.0))
            .x_label_area_size(size.px(52.0))
            .y_label_area_size(size.px(64.0))
            .build_cartesian_2d(-0.5f64..nx as f64 - 0.5, -0.5f64..ny as f64 - 0.5)
            .map_err(err)?;
        let (sx, sy) = (label_stride(nx, 12), label_stride(ny, 12));
        let xfmt = |v: &f64| index_label(*v, &self.x.ticks, sx);
        let yfmt = |v: &f64| index_label(*v, &self.y.ticks, sy);
        chart
            .configure_mesh()
            .disable_mesh()
            .x_labels(nx.min(40))
            .y_labels(ny.min(40))
            .x_label_formatter(&xfmt)
            .y_label_formatter(&yfmt)
            .x_desc(&self.x.label)
            .y_desc(&self.y.label)
            .label_style(label_font.clone())
            .axis_desc_style(desc_font.clone())
            .draw()
            .map_err(err)?;
        let range = self.value_range();
        let stroke = size.px(1.5).max(1) as u32;
        for ix in 0..nx {
            for iy in 0..ny {
                let Some(c) = self.cells.get(ix * ny + iy) else {
                    continue;
                };
                if c.flights == 0 {
                    continue;
                }
                let (x0, y0, x1, y1) = (
                    ix as f64 - 0.5,
                    iy as f64 - 0.5,
                    ix as f64 + 0.5,
                    iy as f64 + 0.5,
                );
                let fill = match (c.success_rate > 0.0, c.value, range) {
                    (true, Some(v), Some(r)) => {
                        let [r_, g, b] = self.color_of(v, r);
                        RGBColor(r_, g, b)
                    }
                    _ if c.collided => COLLIDED_FILL,
                    _ => DIVERGED_FILL,
                };
                chart
                    .draw_series(std::iter::once(Rectangle::new(
                        [(x0, y0), (x1, y1)],
                        fill.filled(),
                    )))
                    .map_err(err)?;
                if c.success_rate <= 0.0 {
                    // No flight succeeded: a cross over the cell.
                    let s = BLACK.stroke_width(stroke);
                    let (a, b) = (0.32, 0.32);
                    chart
                        .draw_series([
                            PathElement::new(
                                vec![
                                    (ix as f64 - a, iy as f64 - b),
                                    (ix as f64 + a, iy as f64 + b),
                                ],
                                s,
                            ),
                            PathElement::new(
                                vec![
                                    (ix as f64 - a, iy as f64 + b),
                                    (ix as f64 + a, iy as f64 - b),
                                ],
                                s,
                            ),
                        ])
                        .map_err(err)?;
                } else if c.success_rate < 1.0 {
                    // Some flights failed: a hollow dot.
                    chart
                        .draw_series(std::iter::once(Circle::new(
                            (ix as f64, iy as f64),
                            size.px(4.0).max(2),
                            BLACK.stroke_width(stroke),
                        )))
                        .map_err(err)?;
                }
            }
        }
        if let Some((bx, by)) = self.best {
            let (x0, y0, x1, y1) = (
                bx as f64 - 0.5,
                by as f64 - 0.5,
                bx as f64 + 0.5,
                by as f64 + 0.5,
            );
            for (col, wdt) in [(WHITE, 3.5), (BLACK, 1.5)] {
                chart
                    .draw_series(std::iter::once(Rectangle::new(
                        [(x0, y0), (x1, y1)],
                        col.stroke_width(size.px(wdt).max(1) as u32),
                    )))
                    .map_err(err)?;
            }
        }
        if let Some((cx, cy)) = self.current {
            let r = size.px(9.0).max(4);
            for (col, wdt) in [(WHITE, 4.0), (RED, 2.0)] {
                chart
                    .draw_series(std::iter::once(Cross::new(
                        (cx, cy),
                        r,
                        col.stroke_width(size.px(wdt).max(1) as u32),
                    )))
                    .map_err(err)?;
            }
        }
        self.draw_color_bar(&bar, size, range)?;
        self.draw_legend(&legend, size)
    }
}

/// The tick label at integer position `v` (every `stride`-th), else nothing.
fn index_label(v: f64, ticks: &[String], stride: usize) -> String {
    let i = v.round();
    if (v - i).abs() > 1e-6 || i < 0.0 {
        return String::new();
    }
    let i = i as usize;
    if i >= ticks.len() || !i.is_multiple_of(stride) {
        return String::new();
    }
    ticks[i].clone()
}

impl Heatmap {
    fn draw_color_bar<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        size: &FigureSize,
        range: Option<(f64, f64)>,
    ) -> Result<(), String> {
        let Some((lo, hi)) = range else {
            return Ok(());
        };
        if self.log_color {
            self.color_bar_in(area, size, (lo, hi), log_axis(lo, hi))
        } else {
            self.color_bar_in(area, size, (lo, hi), lo..hi)
        }
    }

    fn color_bar_in<DB: DrawingBackend, Y>(
        &self,
        area: &DrawingArea<DB, Shift>,
        size: &FigureSize,
        (lo, hi): (f64, f64),
        y: Y,
    ) -> Result<(), String>
    where
        Y: AsRangedCoord<Value = f64>,
        Y::CoordDescType: ValueFormatter<f64>,
    {
        let mut chart = ChartBuilder::on(area)
            .margin_top(size.px(44.0))
            .margin_bottom(size.px(62.0))
            .margin_right(size.px(8.0))
            .y_label_area_size(size.px(48.0))
            .build_cartesian_2d(0f64..1f64, y)
            .map_err(err)?;
        let fmt = |v: &f64| tick(*v);
        chart
            .configure_mesh()
            .disable_mesh()
            .disable_x_axis()
            .y_labels(8)
            .y_label_formatter(&fmt)
            .y_desc(&self.value_label)
            .label_style((FONT, size.font(12.0)))
            .axis_desc_style((FONT, size.font(13.0)))
            .draw()
            .map_err(err)?;
        let steps = 128;
        let at = |i: usize| {
            let t = i as f64 / steps as f64;
            if self.log_color {
                (lo.ln() + t * (hi.ln() - lo.ln())).exp()
            } else {
                lo + t * (hi - lo)
            }
        };
        chart
            .draw_series((0..steps).map(|i| {
                let (a, b) = (at(i), at(i + 1));
                let mid = if self.log_color {
                    (a * b).sqrt()
                } else {
                    0.5 * (a + b)
                };
                let [r, g, bl] = self.color_of(mid, (lo, hi));
                Rectangle::new([(0.0, a), (1.0, b)], RGBColor(r, g, bl).filled())
            }))
            .map_err(err)?;
        Ok(())
    }

    fn draw_legend<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        size: &FigureSize,
    ) -> Result<(), String> {
        let font = (FONT, size.font(12.5)).into_font().color(&BLACK);
        let y = size.px(10.0);
        let box_w = size.px(14.0);
        let mut x = size.px(14.0);
        let stroke = size.px(1.5).max(1) as u32;
        let gap = size.px(6.0);
        let text = |x: &mut i32, t: &str| -> Result<(), String> {
            area.draw(&Text::new(t.to_string(), (*x, y), font.clone()))
                .map_err(err)?;
            let (tw, _) = area.estimate_text_size(t, &font).map_err(err)?;
            *x += tw as i32 + size.px(20.0);
            Ok(())
        };
        let cross = |x: i32| -> Result<(), String> {
            for (a, b) in [
                ((2, 2), (box_w - 2, box_w - 2)),
                ((2, box_w - 2), (box_w - 2, 2)),
            ] {
                area.draw(&PathElement::new(
                    vec![(x + a.0, y + a.1), (x + b.0, y + b.1)],
                    BLACK.stroke_width(stroke),
                ))
                .map_err(err)?;
            }
            Ok(())
        };
        for (label, fill) in [
            ("diverged: no flight succeeded", DIVERGED_FILL),
            ("collided", COLLIDED_FILL),
        ] {
            area.draw(&Rectangle::new(
                [(x, y), (x + box_w, y + box_w)],
                fill.filled(),
            ))
            .map_err(err)?;
            cross(x)?;
            x += box_w + gap;
            text(&mut x, label)?;
        }
        area.draw(&Circle::new(
            (x + box_w / 2, y + box_w / 2),
            (box_w / 3).max(2) as u32,
            BLACK.stroke_width(stroke),
        ))
        .map_err(err)?;
        x += box_w + gap;
        text(&mut x, "some flights failed")?;
        for (c, wdt) in [(WHITE, 3.0), (BLACK, 1.5)] {
            area.draw(&Rectangle::new(
                [(x, y), (x + box_w, y + box_w)],
                c.stroke_width(size.px(wdt).max(1) as u32),
            ))
            .map_err(err)?;
        }
        x += box_w + gap;
        text(&mut x, "best")?;
        if self.current.is_some() {
            area.draw(&Cross::new(
                (x + box_w / 2, y + box_w / 2),
                box_w / 2,
                RED.stroke_width(size.px(2.0).max(1) as u32),
            ))
            .map_err(err)?;
            x += box_w + gap;
            text(&mut x, "the scenario's values")?;
        }
        Ok(())
    }
}

/// The line-and-band figure of a one-grid sweep: the metric's median over the samples, its
/// p10–p90 band, failures marked.
#[derive(Clone, Debug, PartialEq)]
pub struct Band {
    /// Title.
    pub title: String,
    /// The grid.
    pub x: GridAxis,
    /// Per point: `(p10, median, p90)`, if any flight gave a value.
    pub points: Vec<Option<(f64, f64, f64)>>,
    /// Per point: fraction of flights that succeeded (`None`: not flown).
    pub success: Vec<Option<f64>>,
    /// Y axis description.
    pub value_label: String,
    /// Logarithmic y axis.
    pub log_y: bool,
    /// The best point.
    pub best: Option<usize>,
}

impl Band {
    /// The band figure of a one-grid sweep.
    pub fn of_sweep(
        plan: &StudyPlan,
        stats: &[PointStats],
        metric: &str,
        log_y: bool,
        study: Option<&StudyScenario>,
    ) -> Result<Band, String> {
        require_grids(plan, 1, "a line plot needs one grid")?;
        let n = plan.points();
        let mut points = vec![None; n];
        let mut success = vec![None; n];
        for p in stats {
            if p.grid_point < n {
                points[p.grid_point] = p.metric.as_ref().map(|m| (m.p10, m.median, m.p90));
                success[p.grid_point] = Some(p.success_rate);
            }
        }
        Ok(Band {
            title: format!(
                "{}: {metric}, median and p10–p90 over {} flight(s) per point",
                study.map_or("sweep", |s| s.base.name.as_str()),
                plan.samples
            ),
            x: GridAxis::of(&plan.grids[0]),
            points,
            success,
            value_label: format!("{metric} [{}]", metric_unit(metric)),
            log_y,
            best: best_point(stats, metric).map(|p| p.grid_point),
        })
    }

    /// The x coordinate of point `i`: its value, or its index on lists.
    fn x_of(&self, i: usize) -> f64 {
        match &self.x.values {
            Some(v) => v[i],
            None => i as f64,
        }
    }

    fn draw_in<DB: DrawingBackend, X, Y>(
        &self,
        root: &DrawingArea<DB, Shift>,
        size: &FigureSize,
        xr: impl Fn() -> X,
        yr: Y,
        y_lo: f64,
    ) -> Result<(), String>
    where
        X: AsRangedCoord<Value = f64>,
        X::CoordDescType: ValueFormatter<f64>,
        Y: AsRangedCoord<Value = f64>,
        Y::CoordDescType: ValueFormatter<f64>,
    {
        let n = self.points.len();
        let xs: Vec<f64> = (0..n).map(|i| self.x_of(i)).collect();
        let mut chart = ChartBuilder::on(root)
            .caption(&self.title, (FONT, size.font(17.0)))
            .margin(size.px(12.0))
            .x_label_area_size(size.px(52.0))
            .y_label_area_size(size.px(72.0))
            .right_y_label_area_size(size.px(64.0))
            .build_cartesian_2d(xr(), yr)
            .map_err(err)?
            .set_secondary_coord(xr(), -0.03..1.03);
        let list = self.x.values.is_none();
        let stride = label_stride(n, 12);
        let xfmt = |v: &f64| {
            if list {
                index_label(*v, &self.x.ticks, stride)
            } else {
                tick(*v)
            }
        };
        let yfmt = |v: &f64| tick(*v);
        chart
            .configure_mesh()
            .x_labels(if list { n.min(40) } else { 10 })
            .y_labels(10)
            .x_label_formatter(&xfmt)
            .y_label_formatter(&yfmt)
            .x_desc(&self.x.label)
            .y_desc(&self.value_label)
            .label_style((FONT, size.font(13.0)))
            .axis_desc_style((FONT, size.font(15.0)))
            .light_line_style(RGBColor(238, 238, 238))
            .bold_line_style(RGBColor(215, 215, 215))
            .draw()
            .map_err(err)?;
        let pct = |v: &f64| format!("{:.0} %", 100.0 * v);
        chart
            .configure_secondary_axes()
            .y_labels(6)
            .y_label_formatter(&pct)
            .y_desc("success rate (orange)")
            .label_style((FONT, size.font(13.0)))
            .axis_desc_style((FONT, size.font(15.0)))
            .draw()
            .map_err(err)?;
        let blue = RGBColor(31, 119, 180);
        let band = blue.mix(0.25).filled();
        let line = blue.stroke_width(size.px(2.0).max(1) as u32);
        let runs = runs(&self.points);
        if list {
            // Categories: no line between them; the p10–p90 range as an error bar, the
            // median as a dot.
            let w = size.px(10.0).max(3);
            let bars: Vec<(f64, (f64, f64, f64))> = (0..n)
                .filter_map(|i| self.points[i].map(|p| (xs[i], p)))
                .collect();
            if !bars.is_empty() {
                chart
                    .draw_series(
                        bars.iter().map(|&(x, (lo, _, hi))| {
                            PathElement::new(vec![(x, lo), (x, hi)], line)
                        }),
                    )
                    .map_err(err)?
                    .label("median, p10–p90")
                    .legend(move |(x, y)| PathElement::new(vec![(x, y - 6), (x, y + 6)], line));
                let caps = bars.iter().flat_map(|&(x, (lo, _, hi))| [(x, lo), (x, hi)]);
                chart
                    .draw_series(caps.map(|p| {
                        EmptyElement::at(p) + PathElement::new(vec![(-w, 0), (w, 0)], line)
                    }))
                    .map_err(err)?;
                chart
                    .draw_series(bars.iter().map(|&(x, (_, m, _))| {
                        Circle::new((x, m), size.px(5.0).max(3), blue.filled())
                    }))
                    .map_err(err)?;
            }
        } else {
            // The band, one polygon per run of consecutive points with values.
            for run in &runs {
                let value = |i: usize| self.points[i].unwrap_or((y_lo, y_lo, y_lo));
                let mut poly: Vec<(f64, f64)> = run.iter().map(|&i| (xs[i], value(i).2)).collect();
                poly.extend(run.iter().rev().map(|&i| (xs[i], value(i).0)));
                let s = chart
                    .draw_series(std::iter::once(Polygon::new(poly, band)))
                    .map_err(err)?;
                if std::ptr::eq(run, &runs[0]) {
                    s.label("p10–p90")
                        .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 20, y + 5)], band));
                }
            }
            for (k, run) in runs.iter().enumerate() {
                let s = chart
                    .draw_series(LineSeries::new(
                        run.iter()
                            .filter_map(|&i| self.points[i].map(|(_, m, _)| (xs[i], m))),
                        line,
                    ))
                    .map_err(err)?;
                if k == 0 {
                    s.label("median")
                        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], line));
                }
            }
        }
        // The success rate on the right axis (orange squares, joined on numeric grids).
        let orange = RGBColor(230, 120, 10);
        let oline = orange.stroke_width(size.px(1.5).max(1) as u32);
        let rate: Vec<(f64, f64)> = (0..n)
            .filter_map(|i| self.success[i].map(|s| (xs[i], s)))
            .collect();
        if !rate.is_empty() {
            if !list {
                chart
                    .draw_secondary_series(LineSeries::new(rate.iter().copied(), oline))
                    .map_err(err)?;
            }
            let half = size.px(4.0).max(2);
            chart
                .draw_secondary_series(rate.iter().map(|&p| {
                    EmptyElement::at(p)
                        + Rectangle::new([(-half, -half), (half, half)], orange.filled())
                }))
                .map_err(err)?
                .label("success rate")
                .legend(move |(x, y)| {
                    Rectangle::new([(x + 6, y - 4), (x + 14, y + 4)], orange.filled())
                });
        }
        // Failures: red crosses at the bottom (none succeeded), rings on the line (some).
        let r = size.px(6.0).max(3);
        let red = RGBColor(200, 30, 30).stroke_width(size.px(2.0).max(1) as u32);
        let failed: Vec<(f64, f64)> = (0..n)
            .filter(|&i| self.success[i].is_some_and(|s| s <= 0.0))
            .map(|i| (xs[i], y_lo))
            .collect();
        if !failed.is_empty() {
            chart
                .draw_series(failed.iter().map(|&p| Cross::new(p, r, red)))
                .map_err(err)?
                .label("no flight succeeded")
                .legend(move |(x, y)| Cross::new((x + 10, y), 5, red));
        }
        let partial: Vec<(f64, f64)> = (0..n)
            .filter(|&i| self.success[i].is_some_and(|s| s > 0.0 && s < 1.0))
            .filter_map(|i| self.points[i].map(|(_, m, _)| (xs[i], m)))
            .collect();
        if !partial.is_empty() {
            chart
                .draw_series(partial.iter().map(|&p| Circle::new(p, r, red)))
                .map_err(err)?
                .label("some flights failed")
                .legend(move |(x, y)| Circle::new((x + 10, y), 5, red));
        }
        if let Some(b) = self.best
            && let Some((_, m, _)) = self.points[b]
        {
            let star = BLACK.filled();
            chart
                .draw_series(std::iter::once(TriangleMarker::new(
                    (xs[b], m),
                    size.px(8.0).max(4),
                    star,
                )))
                .map_err(err)?
                .label(format!("best: {}", self.x.ticks[b]))
                .legend(move |(x, y)| TriangleMarker::new((x + 10, y), 5, star));
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(180, 180, 180))
            .label_font((FONT, size.font(12.5)))
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(err)?;
        Ok(())
    }
}

impl Figure for Band {
    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        size: &FigureSize,
    ) -> Result<(), String> {
        root.fill(&WHITE).map_err(err)?;
        let n = self.points.len();
        let xs: Vec<f64> = (0..n).map(|i| self.x_of(i)).collect();
        let x_log = self.x.log && xs.iter().all(|x| *x > 0.0);
        let (mut x_lo, mut x_hi) = (
            xs.iter().copied().fold(f64::INFINITY, f64::min),
            xs.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        );
        if x_hi <= x_lo {
            (x_lo, x_hi) = if x_log {
                (x_lo / 2.0, x_hi * 2.0)
            } else {
                (x_lo - 0.5, x_hi + 0.5)
            };
        }
        let ys: Vec<f64> = self
            .points
            .iter()
            .flatten()
            .flat_map(|(a, b, c)| [*a, *b, *c])
            .filter(|v| v.is_finite() && (!self.log_y || *v > 0.0))
            .collect();
        let (mut y_lo, mut y_hi) = (
            ys.iter().copied().fold(f64::INFINITY, f64::min),
            ys.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        );
        let y_log = self.log_y && y_lo.is_finite();
        if !y_lo.is_finite() {
            (y_lo, y_hi) = (0.0, 1.0);
        }
        if y_hi <= y_lo {
            (y_lo, y_hi) = if y_log {
                (y_lo / 2.0, y_hi * 2.0)
            } else {
                (y_lo - 0.5, y_hi + 0.5)
            };
        }
        // Margins: a few per cent of the span (in log space on log axes).
        let widen = |lo: f64, hi: f64, log: bool, f: f64| {
            if log {
                let r = (hi / lo).powf(f);
                (lo / r, hi * r)
            } else {
                let d = f * (hi - lo);
                (lo - d, hi + d)
            }
        };
        // Categories sit half a slot in from the ends; numbers get a small margin.
        let (x_lo, x_hi) = if self.x.values.is_none() {
            (-0.5, n as f64 - 0.5)
        } else {
            widen(x_lo, x_hi, x_log, 0.03)
        };
        let (y_lo, y_hi) = widen(y_lo, y_hi, y_log, 0.06);
        // Where failed points are drawn: just above the bottom.
        let y_fail = if y_log {
            y_lo * (y_hi / y_lo).powf(0.025)
        } else {
            y_lo + 0.025 * (y_hi - y_lo)
        };
        match (x_log, y_log) {
            (false, false) => self.draw_in(root, size, || x_lo..x_hi, y_lo..y_hi, y_fail),
            (true, false) => self.draw_in(root, size, || log_axis(x_lo, x_hi), y_lo..y_hi, y_fail),
            (false, true) => self.draw_in(root, size, || x_lo..x_hi, log_axis(y_lo, y_hi), y_fail),
            (true, true) => self.draw_in(
                root,
                size,
                || log_axis(x_lo, x_hi),
                log_axis(y_lo, y_hi),
                y_fail,
            ),
        }
    }
}

/// Tick values of a log axis over `[lo, hi]` (lo > 0): decades, or 1-2-5 per decade when
/// that gives fewer than three, or every digit; the light grid lines at every digit.
pub fn log_ticks(lo: f64, hi: f64) -> (Vec<f64>, Vec<f64>) {
    let (k0, k1) = (lo.log10().floor() as i32, hi.log10().ceil() as i32);
    let within = |m: &[f64]| -> Vec<f64> {
        (k0..=k1)
            .flat_map(|k| {
                m.iter().map(move |d| {
                    if k < 0 {
                        d / 10f64.powi(-k)
                    } else {
                        d * 10f64.powi(k)
                    }
                })
            })
            .filter(|v| *v >= lo * (1.0 - 1e-9) && *v <= hi * (1.0 + 1e-9))
            .collect()
    };
    let digits = within(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0]);
    let mut bold = within(&[1.0]);
    if bold.len() < 3 {
        bold = within(&[1.0, 2.0, 5.0]);
    }
    if bold.len() < 3 {
        bold = digits.clone();
    }
    (bold, digits)
}

/// A log axis over `[lo, hi]` with [`log_ticks`].
fn log_axis(
    lo: f64,
    hi: f64,
) -> plotters::coord::combinators::WithKeyPoints<plotters::coord::combinators::LogCoord<f64>> {
    use plotters::coord::combinators::{BindKeyPoints, LogCoord};
    let (bold, light) = log_ticks(lo, hi);
    LogCoord::from((lo..hi).log_scale())
        .with_key_points(bold)
        .with_light_points(light)
}

/// Runs of consecutive indices whose entries are `Some`.
fn runs<T>(v: &[Option<T>]) -> Vec<Vec<usize>> {
    let mut out: Vec<Vec<usize>> = Vec::new();
    let mut cur = Vec::new();
    for (i, p) in v.iter().enumerate() {
        if p.is_some() {
            cur.push(i);
        } else if !cur.is_empty() {
            out.push(std::mem::take(&mut cur));
        }
    }
    if !cur.is_empty() {
        out.push(cur);
    }
    out
}

/// Draw the figure of a sweep (heatmap for two grids, band for one) to `path`.
pub fn plot_sweep(
    path: &Path,
    size: &FigureSize,
    plan: &StudyPlan,
    stats: &[PointStats],
    metric: &str,
    log_scale: bool,
    study: Option<&StudyScenario>,
) -> Result<(), String> {
    match plan.grids.len() {
        2 => save(
            &Heatmap::of_sweep(plan, stats, metric, log_scale, study)?,
            path,
            size,
        ),
        1 => save(
            &Band::of_sweep(plan, stats, metric, log_scale, study)?,
            path,
            size,
        ),
        n => Err(format!("--plot needs one or two grids, the sweep has {n}")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse_in_pixels_and_inches() {
        let s = FigureSize::parse("--size", "7x5in", 300.0, Format::Png).unwrap();
        assert_eq!((s.width_px, s.height_px), (2100, 1500));
        assert_eq!(s.scale, 3.0);
        let v = FigureSize::parse("--size", "7x5in", 300.0, Format::Svg).unwrap();
        assert_eq!((v.width_px, v.height_px), (672, 480));
        let p = FigureSize::parse("--size", "800x600", 100.0, Format::Png).unwrap();
        assert_eq!((p.width_px, p.height_px, p.scale), (800, 600, 1.0));
        let c = FigureSize::parse("--size", "25.4x12.7cm", 100.0, Format::Png).unwrap();
        assert_eq!((c.width_px, c.height_px), (1000, 500));
        for bad in ["7x", "x5in", "0x5in", "100000x5", "-3x5in", "7by5in"] {
            assert!(
                FigureSize::parse("--size", bad, 300.0, Format::Png).is_err(),
                "{bad}"
            );
        }
        assert!(FigureSize::parse("--size", "7x5in", 0.0, Format::Png).is_err());
        assert!(FigureSize::parse("--size", "7x5in", f64::NAN, Format::Png).is_err());
    }

    #[test]
    fn formats_units_and_colours() {
        assert!(Format::of("--out", Path::new("a.PNG")).is_ok());
        assert!(Format::of("--out", Path::new("a.svg")).is_ok());
        assert!(
            Format::of("--out", Path::new("a.jpg"))
                .unwrap_err()
                .contains("--out")
        );
        assert_eq!(metric_unit("rms_position_error_m"), "m");
        assert_eq!(metric_unit("max_moment_nm"), "N·m");
        assert_eq!(metric_unit("max_speed_mps"), "m/s");
        assert_eq!(metric_unit("saturated_fraction"), "1");
        assert_eq!(key_label("controller.lambda"), "controller.lambda [1/s]");
        assert_eq!(viridis(0.0), [68, 1, 84]);
        assert_eq!(viridis(1.0), [253, 231, 37]);
        assert_eq!(viridis(f64::NAN), viridis(0.0));
        assert_eq!(tick(0.25), "0.25");
        assert_eq!(tick(3e-6), "3e-6");
        assert_eq!(tick(120.0), "120");
    }

    #[test]
    fn log_ticks_are_round_numbers() {
        let (b, l) = log_ticks(5e-3, 3e-2);
        assert_eq!(b, [5e-3, 1e-2, 2e-2]);
        assert_eq!(l, [5e-3, 6e-3, 7e-3, 8e-3, 9e-3, 1e-2, 2e-2, 3e-2]);
        let (b, _) = log_ticks(3e-3, 9e-3);
        assert_eq!(b, [3e-3, 4e-3, 5e-3, 6e-3, 7e-3, 8e-3, 9e-3]);
        let (b, _) = log_ticks(1.0, 1e6);
        assert_eq!(b.len(), 7);
    }

    #[test]
    fn axis_positions_interpolate_between_points() {
        let lin = GridAxis::of(&Grid::parse("controller.k=10..50:5").unwrap());
        assert_eq!(lin.position(30.0), Some(2.0));
        assert_eq!(lin.position(35.0), Some(2.5));
        assert_eq!(lin.position(60.0), None);
        let log = GridAxis::of(&Grid::parse("controller.k=log(1..100):3").unwrap());
        assert!((log.position(10.0).unwrap() - 1.0).abs() < 1e-12);
        let s = GridAxis::of(&Grid::parse("planner.model=[integrator,quadrotor]").unwrap());
        assert_eq!(s.position(1.0), None);
        assert_eq!(s.ticks, ["integrator", "quadrotor"]);
    }
}
