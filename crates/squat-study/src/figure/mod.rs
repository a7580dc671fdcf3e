//! Figures of studies, drawn with plotters into PNG (bitmap, text rasterised from the
//! embedded Ubuntu font, no system font library) or SVG: the heatmap of a two-grid sweep,
//! the line-and-band of a one-grid sweep. `squat plot`'s telemetry panels live in
//! [`super::telemetry_plot`] and share [`FigureSize`] and [`save`].
//!
//! This file holds what every figure shares (sizes, formats, fonts, labels, ticks, axes);
//! [`heatmap`] and [`band`] hold the two sweep figures.

mod band;
mod heatmap;

pub use band::Band;
pub use heatmap::{HeatCell, Heatmap, heat_cells};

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
fn ensure_fonts() {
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
    let bytes = encode(fig, path, size)?;
    squat_core::util::write_atomic(path, |w| w.write_all(&bytes))
        .map_err(|e| format!("{}: cannot write figure: {e}", path.display()))
}

/// Draw `fig` as output `path` would hold it (PNG or SVG by extension) and write it to
/// `into`, a temporary reserved for `path` (see [`squat_core::util::Staging`]).
pub fn save_into<F: Figure>(
    fig: &F,
    path: &Path,
    into: &Path,
    size: &FigureSize,
) -> Result<(), String> {
    let bytes = encode(fig, path, size)?;
    squat_core::util::write_file_even_if_interrupted(into, |w| w.write_all(&bytes))
        .map_err(|e| format!("{}: cannot write figure: {e}", path.display()))
}

/// The bytes of `fig` as a PNG or SVG file, by `path`'s extension.
fn encode<F: Figure>(fig: &F, path: &Path, size: &FigureSize) -> Result<Vec<u8>, String> {
    Ok(match Format::of("figure", path)? {
        Format::Png => {
            let img = render_rgb(fig, size)?;
            let mut png = Vec::new();
            image::codecs::png::PngEncoder::new(&mut png)
                .write_image_rgb(&img)
                .map_err(|e| e.to_string())?;
            png
        }
        Format::Svg => render_svg(fig, size)?.into_bytes(),
    })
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
        ("_radps2", "rad/s²"),
        ("_radps", "rad/s"),
        ("_mps2", "m/s²"),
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
fn key_label(key: &str) -> String {
    let unit = match key.rsplit('.').next().unwrap_or(key) {
        "kp" | "kp_att" => "1/s²",
        "kd" | "kd_att" | "lambda" | "k" => "1/s",
        "ki" => "1/s³",
        "integral_limit" => "m·s",
        "dt" | "duration" | "settle" => "s",
        "controller_rate_hz" | "gust_frequency" | "imu_rate_hz" | "position_rate_hz" => "Hz",
        "latency_s" | "motor_time_constant_s" => "s",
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

/// `Err("{what}, the sweep has N")` unless the sweep has `n` grids.
/// What a sweep's figure shows: the study's scenario name ("sweep" without one) and the
/// metric's axis label, `metric [unit]`.
fn sweep_labels<'a>(study: Option<&'a StudyScenario>, metric: &str) -> (&'a str, String) {
    (
        study.map_or("sweep", |s| s.base.name.as_str()),
        format!("{metric} [{}]", metric_unit(metric)),
    )
}

fn require_grids(plan: &StudyPlan, n: usize, what: &str) -> Result<(), String> {
    if plan.grids.len() == n {
        Ok(())
    } else {
        Err(format!("{what}, the sweep has {}", plan.grids.len()))
    }
}

fn err<E: std::fmt::Display>(e: E) -> String {
    e.to_string()
}

/// Show at most `max` tick labels of `n` evenly.
fn label_stride(n: usize, max: usize) -> usize {
    n.div_ceil(max.max(1)).max(1)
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

/// Tick values of a log axis over `[lo, hi]` (lo > 0): decades, or 1-2-5 per decade when
/// that gives fewer than three, or every digit; the light grid lines at every digit.
fn log_ticks(lo: f64, hi: f64) -> (Vec<f64>, Vec<f64>) {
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

/// Draw the figure of a sweep (heatmap for two grids, band for one) as output `path`
/// (PNG or SVG by its extension) into `into`, the temporary reserved for it.
#[allow(clippy::too_many_arguments)]
pub fn plot_sweep(
    path: &Path,
    into: &Path,
    size: &FigureSize,
    plan: &StudyPlan,
    stats: &[PointStats],
    metric: &str,
    log_scale: bool,
    study: Option<&StudyScenario>,
) -> Result<(), String> {
    match plan.grids.len() {
        2 => save_into(
            &Heatmap::of_sweep(plan, stats, metric, log_scale, study)?,
            path,
            into,
            size,
        ),
        1 => save_into(
            &Band::of_sweep(plan, stats, metric, log_scale, study)?,
            path,
            into,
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
        assert_eq!(metric_unit("rms_rotor_acceleration_radps2"), "rad/s²");
        assert_eq!(metric_unit("peak_rotor_speed_radps"), "rad/s");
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
