//! `squat plot`: the seeds' four-panel figure (position error norm, attitude error, applied
//! moments, applied thrust over time) from `squat run --csv` files or `squat run --mcap`
//! files (each run of the file: A, and B when compared), several runs overlaid with a
//! legend, in SI units, sized for a paper.

use std::path::{Path, PathBuf};

use clap::Args;
use plotters::coord::Shift;
use plotters::prelude::*;

use super::cli::CliError;
use super::figure::{FONT, Figure, FigureSize, Format, save_into, tick};
use super::limits::{MAX_PLOT_FILES, MAX_TELEMETRY_BYTES};

/// One panel of the figure.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Panel {
    /// ‖p − p_ref‖, m.
    Error,
    /// Attitude error angle, rad.
    Attitude,
    /// Applied body moments, N·m (three components).
    Moment,
    /// Applied collective thrust, N.
    Thrust,
}

impl Panel {
    fn label(self) -> &'static str {
        match self {
            Panel::Error => "position error |p − p_ref| [m]",
            Panel::Attitude => "attitude error [rad]",
            Panel::Moment => "moment M [N·m]",
            Panel::Thrust => "thrust T [N]",
        }
    }
}

/// `squat plot`.
#[derive(Args, Clone, Debug)]
pub struct PlotArgs {
    /// Telemetry files written by `squat run --csv` (one run each) or `--mcap` (its run,
    /// and run B when it has one), overlaid.
    #[arg(value_name = "TELEMETRY.csv|.mcap", required = true)]
    pub files: Vec<PathBuf>,
    /// The figure, `.png` or `.svg`.
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
    /// Panels, comma-separated, in order.
    #[arg(
        long,
        value_enum,
        value_delimiter = ',',
        default_value = "error,attitude,moment,thrust"
    )]
    pub panels: Vec<Panel>,
    /// Figure size: `7x5in`, `18x12cm` or pixels `WxH`.
    #[arg(
        long,
        value_name = "SIZE",
        default_value = "7x5in",
        allow_hyphen_values = true
    )]
    pub size: String,
    /// Dots per inch (PNG).
    #[arg(
        long,
        value_name = "DPI",
        default_value_t = 300.0,
        allow_negative_numbers = true
    )]
    pub dpi: f64,
    /// Legend names of the runs, comma-separated (default: the file names).
    #[arg(long, value_name = "NAMES", value_delimiter = ',')]
    pub labels: Vec<String>,
}

/// The columns of one run the figure needs.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Run {
    /// Legend name.
    pub name: String,
    /// Sim time, s.
    pub t_s: Vec<f64>,
    /// ‖p − p_ref‖, m.
    pub error_m: Vec<f64>,
    /// Attitude error, rad.
    pub attitude_rad: Vec<f64>,
    /// Applied moment components, N·m.
    pub moment_nm: [Vec<f64>; 3],
    /// Applied thrust, N.
    pub thrust_n: Vec<f64>,
}

/// Read a `squat run --csv` file (refused past [`MAX_TELEMETRY_BYTES`]); errors name the
/// file, the line and the column.
pub fn read_run(path: &Path, name: String) -> Result<Run, String> {
    let text = squat_core::util::read_input_to_string(path, MAX_TELEMETRY_BYTES)?;
    parse_run(&text, &path.display().to_string(), name)
}

/// The runs of a telemetry file: a `squat run --csv` file holds one, a `squat run --mcap`
/// file (by its extension) one or two (run B is named `NAME (B)`). Files are refused past
/// [`MAX_TELEMETRY_BYTES`]; errors name the file and the line, or the message and field.
pub fn read_runs(path: &Path, name: String) -> Result<Vec<Run>, String> {
    let is_mcap = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("mcap"));
    if !is_mcap {
        return read_run(path, name).map(|r| vec![r]);
    }
    let bytes = squat_core::util::read_input(path, MAX_TELEMETRY_BYTES)?;
    let origin = path.display().to_string();
    let runs = squat_core::flight::mcap::read_telemetry(&bytes, MAX_ROWS)
        .map_err(|e| format!("{origin}: {e}"))?;
    if runs.is_empty() {
        return Err(format!(
            "{origin}: no telemetry channel (expected `squat run --mcap` output)"
        ));
    }
    runs.iter()
        .map(|(prefix, msgs)| {
            let name = if prefix.is_empty() {
                name.clone()
            } else {
                format!("{name} ({})", prefix.trim_start_matches('/').to_uppercase())
            };
            mcap_run(msgs, &format!("{origin}: {prefix}/telemetry"), name)
        })
        .collect()
}

/// The columns of a run from its `squat.Telemetry` messages.
fn mcap_run(msgs: &[serde_json::Value], origin: &str, name: String) -> Result<Run, String> {
    let mut run = Run {
        name,
        ..Run::default()
    };
    for (i, m) in msgs.iter().enumerate() {
        let field = |path: &[&str]| -> Result<f64, String> {
            let mut v = m;
            for k in path {
                v = &v[*k];
            }
            v.as_f64().filter(|x| x.is_finite()).ok_or_else(|| {
                format!(
                    "{origin}: message {}: `{}` is not a finite number",
                    i + 1,
                    path.join(".")
                )
            })
        };
        let t = field(&["t_s"])?;
        if run.t_s.last().is_some_and(|last| t < *last) {
            return Err(format!("{origin}: message {}: time goes backwards", i + 1));
        }
        run.t_s.push(t);
        run.error_m.push(field(&["position_error_m"])?);
        run.attitude_rad.push(field(&["attitude_error_rad"])?);
        for (a, k) in ["x", "y", "z"].iter().enumerate() {
            run.moment_nm[a].push(field(&["moment_body_nm", k])?);
        }
        run.thrust_n.push(field(&["thrust_n"])?);
    }
    if run.t_s.is_empty() {
        return Err(format!("{origin}: no messages"));
    }
    Ok(run)
}

/// Most rows of one telemetry file: a recorded flight's steps and its first state.
pub const MAX_ROWS: usize = squat_core::limits::RECORDED_STEPS.max as usize + 1;

/// Parse telemetry CSV text named `origin`.
pub fn parse_run(text: &str, origin: &str, name: String) -> Result<Run, String> {
    let mut lines = text.lines();
    let header: Vec<&str> = lines
        .next()
        .ok_or_else(|| format!("{origin}: empty file (expected `squat run --csv` telemetry)"))?
        .split(',')
        .map(str::trim)
        .collect();
    let col = |c: &str| {
        header.iter().position(|h| *h == c).ok_or_else(|| {
            format!("{origin}:1: no column `{c}` (expected `squat run --csv` telemetry)")
        })
    };
    let idx = [
        col("t_s")?,
        col("position_error_m")?,
        col("attitude_error_rad")?,
        col("mx_nm")?,
        col("my_nm")?,
        col("mz_nm")?,
        col("thrust_n")?,
    ];
    let mut run = Run {
        name,
        ..Run::default()
    };
    for (i, line) in lines.enumerate() {
        // A signal stops the parse of a large file within milliseconds.
        if i % 65_536 == 0 && squat_core::util::interrupted() {
            return Err(format!("{origin}: interrupted"));
        }
        if line.trim().is_empty() {
            continue;
        }
        // `squat run --csv` writes at most this many rows: the memory a run holds is
        // bounded by it (7 numbers a row: 28 MB), whatever the file's length.
        if run.t_s.len() >= MAX_ROWS {
            return Err(format!(
                "{origin}:{}: more than {MAX_ROWS} rows (`squat run --csv` records at most {} steps)",
                i + 2,
                squat_core::limits::RECORDED_STEPS.max
            ));
        }
        let cells: Vec<&str> = line.split(',').collect();
        let mut v = [0.0; 7];
        for (k, &c) in idx.iter().enumerate() {
            let cell = cells.get(c).map(|s| s.trim()).ok_or_else(|| {
                format!(
                    "{origin}:{}: {} cells, column `{}` missing",
                    i + 2,
                    cells.len(),
                    header[c]
                )
            })?;
            v[k] = cell
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| {
                    format!(
                        "{origin}:{}: column `{}`: `{cell}` is not a finite number",
                        i + 2,
                        header[c]
                    )
                })?;
        }
        if run.t_s.last().is_some_and(|t| v[0] < *t) {
            return Err(format!("{origin}:{}: time goes backwards", i + 2));
        }
        run.t_s.push(v[0]);
        run.error_m.push(v[1]);
        run.attitude_rad.push(v[2]);
        for a in 0..3 {
            run.moment_nm[a].push(v[3 + a]);
        }
        run.thrust_n.push(v[6]);
    }
    if run.t_s.is_empty() {
        return Err(format!("{origin}: no rows"));
    }
    Ok(run)
}

/// At most this many points per line: each bucket of samples keeps its minimum and maximum
/// (in time order), so spikes survive decimation.
const MAX_POINTS: usize = 4000;

fn decimate(t: &[f64], y: &[f64]) -> Vec<(f64, f64)> {
    if t.len() <= MAX_POINTS {
        return t.iter().copied().zip(y.iter().copied()).collect();
    }
    let bucket = t.len().div_ceil(MAX_POINTS / 2);
    let mut out = Vec::with_capacity(MAX_POINTS + 2);
    for start in (0..t.len()).step_by(bucket) {
        let end = (start + bucket).min(t.len());
        let (mut lo, mut hi) = (start, start);
        for i in start..end {
            if y[i] < y[lo] {
                lo = i;
            }
            if y[i] > y[hi] {
                hi = i;
            }
        }
        let (a, b) = if lo <= hi { (lo, hi) } else { (hi, lo) };
        out.push((t[a], y[a]));
        if b != a {
            out.push((t[b], y[b]));
        }
    }
    out
}

/// `pts` cut into pieces at the vertices where the line, in pixels (`to_px`), turns by
/// more than 60°: consecutive pieces share that vertex.
fn split_at_sharp_turns(
    pts: &[(f64, f64)],
    to_px: impl Fn(&(f64, f64)) -> (i32, i32),
) -> Vec<Vec<(f64, f64)>> {
    let px: Vec<(f64, f64)> = pts
        .iter()
        .map(|p| {
            let (x, y) = to_px(p);
            (f64::from(x), f64::from(y))
        })
        .collect();
    let mut pieces = vec![Vec::new()];
    // The last segment of non-zero length in pixels, as a direction.
    let mut dir: Option<(f64, f64)> = None;
    for (i, p) in pts.iter().enumerate() {
        if i > 0 {
            let d = (px[i].0 - px[i - 1].0, px[i].1 - px[i - 1].1);
            let len = d.0.hypot(d.1);
            if len > 0.0 {
                let d = (d.0 / len, d.1 / len);
                // cos 60° = 0.5
                if dir.is_some_and(|o| o.0 * d.0 + o.1 * d.1 < 0.5) {
                    let prev = pts[i - 1];
                    pieces.push(vec![prev]);
                }
                dir = Some(d);
            }
        }
        if let Some(last) = pieces.last_mut() {
            last.push(*p);
        }
    }
    pieces
}

/// One line of a panel: run index, moment component (0 otherwise), points.
type Series = (usize, usize, Vec<(f64, f64)>);

/// The figure: runs × panels.
#[derive(Clone, Debug, PartialEq)]
pub struct TelemetryFigure {
    /// The runs, overlaid.
    pub runs: Vec<Run>,
    /// Panels in order.
    pub panels: Vec<Panel>,
}

/// Line colours of the runs (Tableau 10).
const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
];

impl Figure for TelemetryFigure {
    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        size: &FigureSize,
    ) -> Result<(), String> {
        let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
        root.fill(&WHITE).map_err(e)?;
        let n = self.panels.len();
        let (rows, cols) = match n {
            4 => (2, 2),
            k => (k, 1),
        };
        let areas = root.split_evenly((rows, cols));
        let t_max = self
            .runs
            .iter()
            .filter_map(|r| r.t_s.last().copied())
            .fold(0.0, f64::max)
            .max(1e-6);
        let t_min = self
            .runs
            .iter()
            .filter_map(|r| r.t_s.first().copied())
            .fold(f64::INFINITY, f64::min)
            .min(t_max - 1e-6);
        let (t_min, t_max) = drawable_range(t_min, t_max);
        for (k, (panel, area)) in self.panels.iter().zip(areas.iter()).enumerate() {
            // Series of this panel: (run index, component, points).
            let mut series: Vec<Series> = Vec::new();
            for (ri, r) in self.runs.iter().enumerate() {
                match panel {
                    Panel::Error => series.push((ri, 0, decimate(&r.t_s, &r.error_m))),
                    Panel::Attitude => series.push((ri, 0, decimate(&r.t_s, &r.attitude_rad))),
                    Panel::Thrust => series.push((ri, 0, decimate(&r.t_s, &r.thrust_n))),
                    Panel::Moment => {
                        for a in 0..3 {
                            series.push((ri, a, decimate(&r.t_s, &r.moment_nm[a])));
                        }
                    }
                }
            }
            let (mut lo, mut hi) = series
                .iter()
                .flat_map(|(_, _, p)| p.iter().map(|q| q.1))
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), y| {
                    (a.min(y), b.max(y))
                });
            if !lo.is_finite() {
                (lo, hi) = (0.0, 1.0);
            }
            if matches!(panel, Panel::Error | Panel::Attitude) {
                lo = lo.min(0.0);
            }
            (lo, hi) = drawable_range(lo, hi);
            let pad = 0.05 * (hi - lo);
            let mut chart = ChartBuilder::on(area)
                .margin(size.px(8.0))
                .x_label_area_size(size.px(34.0))
                .y_label_area_size(size.px(56.0))
                .build_cartesian_2d(t_min..t_max, (lo - pad)..(hi + pad))
                .map_err(e)?;
            // A tick a rounding error away from zero reads 0, not "-2.8e-17".
            let y_span = hi - lo + 2.0 * pad;
            let t_span = t_max - t_min;
            let snap = |v: f64, span: f64| if v.abs() < 1e-9 * span { 0.0 } else { v };
            let fmt_t = |v: &f64| tick(snap(*v, t_span));
            let fmt_y = |v: &f64| tick(snap(*v, y_span));
            chart
                .configure_mesh()
                .x_labels(7)
                .y_labels(6)
                .x_label_formatter(&fmt_t)
                .y_label_formatter(&fmt_y)
                .x_desc("time t [s]")
                .y_desc(panel.label())
                .label_style((FONT, size.font(9.5)))
                .axis_desc_style((FONT, size.font(10.5)))
                .light_line_style(RGBColor(240, 240, 240))
                .bold_line_style(RGBColor(220, 220, 220))
                .draw()
                .map_err(e)?;
            let width = size.px(1.4).max(1) as u32;
            let single = self.runs.len() == 1;
            for (ri, comp, pts) in series {
                // One run: a colour per moment component; several: a colour per run, the
                // components in three shades of it.
                let base = PALETTE[ri % PALETTE.len()];
                let color = if single && *panel == Panel::Moment {
                    PALETTE[comp]
                } else {
                    let f = [0.0, 0.45, 0.7][comp];
                    let mix = |c: u8| (f64::from(c) + f * (255.0 - f64::from(c))).round() as u8;
                    RGBColor(mix(base.0), mix(base.1), mix(base.2))
                };
                let style = color.stroke_width(width);
                let name = if *panel == Panel::Moment {
                    let axis = ["M_x", "M_y", "M_z"][comp];
                    if single {
                        axis.to_string()
                    } else {
                        format!("{} {axis}", self.runs[ri].name)
                    }
                } else {
                    self.runs[ri].name.clone()
                };
                // A thick polyline is drawn in pieces split at its sharp turns, each turn
                // rounded by a dot: one mitred path spikes far past the axes where the
                // line doubles back (a moment's steps at 300 dpi).
                let pieces = split_at_sharp_turns(&pts, |p| chart.backend_coord(p));
                let mut first = true;
                for piece in &pieces {
                    let drawn = chart
                        .draw_series(LineSeries::new(piece.iter().copied(), style))
                        .map_err(e)?;
                    // The legend: the runs in the first panel, the components in the
                    // moment panel.
                    let legend =
                        (k == 0 && *panel != Panel::Moment && !single) || *panel == Panel::Moment;
                    if first && legend {
                        let l = size.px(18.0);
                        drawn.label(name.clone()).legend(move |(x, y)| {
                            PathElement::new(vec![(x, y), (x + l, y)], style)
                        });
                    }
                    first = false;
                }
                if width > 2 && pieces.len() > 1 {
                    let r = width / 2;
                    chart
                        .draw_series(
                            pieces[1..]
                                .iter()
                                .filter_map(|p| p.first())
                                .map(|p| Circle::new(*p, r, style.filled())),
                        )
                        .map_err(e)?;
                }
            }
            let legend = (k == 0 && !single && *panel != Panel::Moment) || *panel == Panel::Moment;
            if legend {
                chart
                    .configure_series_labels()
                    // Room for the 18 pt swatch and a gap before the name.
                    .legend_area_size(size.px(24.0))
                    .background_style(WHITE.mix(0.85))
                    .border_style(RGBColor(190, 190, 190))
                    .label_font((FONT, size.font(9.0)))
                    .position(SeriesLabelPosition::UpperRight)
                    .draw()
                    .map_err(e)?;
            }
        }
        Ok(())
    }
}

/// Largest magnitude an axis of `squat plot` spans: values beyond are clipped at the frame
/// (the tick search of plotters never ends on a range that overflows, such as ±1.7e308).
pub const MAX_AXIS_MAGNITUDE: f64 = 1e300;

/// An axis range that can be drawn: within ±[`MAX_AXIS_MAGNITUDE`] and of a width that is
/// a number (a flat line gets a range of 1, or of its own magnitude when that is larger).
fn drawable_range(lo: f64, hi: f64) -> (f64, f64) {
    let clamp = |v: f64| {
        if v.is_nan() {
            0.0
        } else {
            v.clamp(-MAX_AXIS_MAGNITUDE, MAX_AXIS_MAGNITUDE)
        }
    };
    let (lo, mut hi) = (clamp(lo), clamp(hi));
    if hi - lo <= f64::EPSILON * hi.abs().max(1.0) {
        hi = lo + 1.0;
        if hi - lo <= f64::EPSILON * hi.abs() {
            hi = lo + lo.abs();
        }
    }
    (lo, hi)
}

/// `squat plot`.
pub fn plot(args: &PlotArgs) -> Result<(), CliError> {
    let bad = CliError::Input;
    let format = Format::of("--out", &args.out).map_err(bad)?;
    let size = FigureSize::parse("--size", &args.size, args.dpi, format).map_err(bad)?;
    // The figure is reserved before any file is read: refused with exit 2 when it cannot
    // be written or names one of the CSVs plotted.
    let mut staging = squat_core::util::Staging::new();
    staging
        .inputs(args.files.iter().map(PathBuf::as_path))
        .map_err(|f| bad(f.message))?;
    let tmp = staging
        .output("--out", &args.out)
        .map_err(|f| bad(f.message))?;
    squat_core::util::install_interrupt_handler();
    if args.files.len() > MAX_PLOT_FILES {
        return Err(bad(format!(
            "{} files; at most {MAX_PLOT_FILES} runs are overlaid",
            args.files.len()
        )));
    }
    if args.panels.is_empty() {
        return Err(bad("--panels: name at least one panel".into()));
    }
    if !args.labels.is_empty() && args.labels.len() != args.files.len() {
        return Err(bad(format!(
            "--labels: {} names for {} files",
            args.labels.len(),
            args.files.len()
        )));
    }
    let runs = args
        .files
        .iter()
        .enumerate()
        .map(|(i, f)| {
            let name = args.labels.get(i).cloned().unwrap_or_else(|| {
                f.file_stem()
                    .map_or_else(|| f.display().to_string(), |s| s.to_string_lossy().into())
            });
            if squat_core::util::interrupted() {
                return Err("interrupted".to_string());
            }
            read_runs(f, name)
        })
        .collect::<Result<Vec<Vec<_>>, _>>()
        .map_err(|e| {
            if squat_core::util::interrupted() {
                CliError::Interrupted("nothing written".into())
            } else {
                bad(e)
            }
        })?;
    let runs: Vec<Run> = runs.into_iter().flatten().collect();
    let fig = TelemetryFigure {
        runs,
        panels: args.panels.clone(),
    };
    save_into(&fig, &args.out, &tmp, &size).map_err(CliError::Failed)?;
    if squat_core::util::interrupted() {
        return Err(CliError::Interrupted("nothing written".into()));
    }
    staging
        .commit()
        .map_err(|e| CliError::Failed(format!("--out: {e}")))
}

#[cfg(test)]
mod tests {
    use super::*;

    const HEADER: &str = "t_s,px,position_error_m,attitude_error_rad,thrust_n,mx_nm,my_nm,mz_nm";

    #[test]
    fn reads_the_columns_it_needs_and_names_bad_lines() {
        let text = format!("{HEADER}\n0,1,0.5,0.1,2.4,0.01,0.02,0.03\n0.001,1,0.4,0.1,2.5,0,0,0\n");
        let r = parse_run(&text, "a.csv", "a".into()).unwrap();
        assert_eq!(r.t_s, [0.0, 0.001]);
        assert_eq!(r.error_m, [0.5, 0.4]);
        assert_eq!(r.moment_nm[2], [0.03, 0.0]);
        assert_eq!(r.thrust_n, [2.4, 2.5]);
        let e =
            parse_run(&format!("{HEADER}\n0,1,x,0,0,0,0,0\n"), "a.csv", "a".into()).unwrap_err();
        assert!(
            e.contains("a.csv:2") && e.contains("position_error_m"),
            "{e}"
        );
        let e = parse_run("t_s,foo\n0,1\n", "a.csv", "a".into()).unwrap_err();
        assert!(
            e.contains("a.csv:1") && e.contains("position_error_m"),
            "{e}"
        );
        let e = parse_run(
            &format!("{HEADER}\n1,1,0,0,0,0,0,0\n0,1,0,0,0,0,0,0\n"),
            "a.csv",
            "a".into(),
        )
        .unwrap_err();
        assert!(e.contains("backwards"), "{e}");
        assert!(parse_run("", "a.csv", "a".into()).is_err());
        assert!(
            parse_run(
                &format!("{HEADER}\n0,1,inf,0,0,0,0,0\n"),
                "a.csv",
                "a".into()
            )
            .is_err()
        );
    }

    #[test]
    fn axis_ranges_are_finite_and_wide_enough_for_any_finite_input() {
        for (lo, hi) in [
            (-1.7e308, 1.7e308),
            (1.7e308, 1.7e308),
            (-f64::MAX, -f64::MAX),
            (0.0, 5e-324),
            (5e-324, 5e-324),
            (1e300, 1e300),
            (2.0, 2.0),
        ] {
            let (a, b) = drawable_range(lo, hi);
            let pad = 0.05 * (b - a);
            assert!(
                a.is_finite() && b.is_finite() && (a - pad).is_finite() && (b + pad).is_finite(),
                "{lo}..{hi}: {a}..{b}"
            );
            assert!(
                b - a > f64::EPSILON * b.abs().max(a.abs()),
                "{lo}..{hi}: {a}..{b}"
            );
        }
        assert_eq!(drawable_range(0.0, 0.0), (0.0, 1.0));
        assert_eq!(drawable_range(-1.0, 3.0), (-1.0, 3.0));
    }

    #[test]
    fn thick_lines_split_where_they_double_back() {
        // A square wave in pixels: right, up, right, down… splits at every corner.
        let square: Vec<(f64, f64)> = (0..8)
            .map(|i| ((i / 2) as f64, if (i + 1) % 4 < 2 { 0.0 } else { 1.0 }))
            .collect();
        let px = |p: &(f64, f64)| ((p.0 * 100.0) as i32, (p.1 * -100.0) as i32);
        let pieces = split_at_sharp_turns(&square, px);
        assert_eq!(pieces.len(), 7, "{pieces:?}");
        // Consecutive pieces share their corner; every point is kept, in order.
        for w in pieces.windows(2) {
            assert_eq!(w[0].last(), w[1].first());
        }
        let flat: Vec<_> = pieces.iter().flat_map(|p| p[1..].iter()).copied().collect();
        assert_eq!(flat, square[1..]);
        // A gentle curve (turns under 60°) and repeated points stay one piece.
        let curve: Vec<(f64, f64)> = (0..50)
            .map(|i| (f64::from(i) * 0.1, (f64::from(i) * 0.1).sin()))
            .chain(std::iter::once((4.9, (4.9f64).sin())))
            .collect();
        assert_eq!(split_at_sharp_turns(&curve, px).len(), 1);
    }

    #[test]
    fn decimation_keeps_spikes() {
        let t: Vec<f64> = (0..100_000).map(|i| i as f64 * 1e-3).collect();
        let mut y = vec![0.0; t.len()];
        y[54_321] = 7.0;
        let d = decimate(&t, &y);
        assert!(d.len() <= MAX_POINTS + 2);
        assert!(d.iter().any(|p| p.1 == 7.0));
        assert!(d.windows(2).all(|w| w[0].0 <= w[1].0));
    }
}
