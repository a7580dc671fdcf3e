//! Study figures: a small heatmap against its golden image, its cells coloured by their
//! values, failures and the best cell marked; SVG output; the line-and-band figure.

mod support;

use std::path::{Path, PathBuf};

use image::RgbImage;
use squat_study::figure::{
    Band, FigureSize, GridAxis, HeatCell, Heatmap, render_rgb, render_svg, viridis,
};
use squat_study::spec::Grid;
use support::{ok, read, refused, scratch, squat};

/// Mean absolute difference per channel (0–255) above which a golden comparison fails.
/// The figure is bit-identical run to run (integer rasterisation, an embedded font): the
/// limits leave room for a few pixels of a font rasteriser's rounding and no more (the
/// old ones, 0.5 and 0.1 % of the pixels, let about 300 strongly changed pixels pass).
const GOLDEN_TOLERANCE: f64 = 0.02;
/// Pixels allowed to differ by more than 64 in a channel.
const GOLDEN_STRONG_PIXELS: usize = 10;

fn golden_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests")
        .join("golden")
}

/// Compare with `tests/golden/NAME.png`; `UPDATE_GOLDEN=1` rewrites it; on failure the new
/// image is written beside it as `NAME.new.png`.
pub fn check_golden(name: &str, img: &RgbImage) {
    let path = golden_dir().join(format!("{name}.png"));
    if std::env::var_os("UPDATE_GOLDEN").is_some_and(|v| v == "1") {
        img.save(&path).unwrap();
        return;
    }
    let golden = image::open(&path)
        .unwrap_or_else(|e| panic!("missing golden {} ({e}); UPDATE_GOLDEN=1", path.display()))
        .to_rgb8();
    let new_path = golden_dir().join(format!("{name}.new.png"));
    let (mad, strong) = if golden.dimensions() == img.dimensions() {
        let diffs: Vec<i32> = golden
            .as_raw()
            .iter()
            .zip(img.as_raw())
            .map(|(a, b)| (*a as i32 - *b as i32).abs())
            .collect();
        let mad = diffs.iter().map(|d| *d as f64).sum::<f64>() / diffs.len() as f64;
        let strong = diffs
            .chunks(3)
            .filter(|p| p.iter().any(|d| *d > 64))
            .count();
        (mad, strong)
    } else {
        (f64::INFINITY, usize::MAX)
    };
    if mad > GOLDEN_TOLERANCE || strong > GOLDEN_STRONG_PIXELS {
        img.save(&new_path).unwrap();
        panic!(
            "{name}: mean abs difference {mad:.3} (limit {GOLDEN_TOLERANCE}), {strong} pixels \
             strongly changed (limit {GOLDEN_STRONG_PIXELS}); see {}",
            new_path.display()
        );
    }
    let _ = std::fs::remove_file(new_path);
}

fn cell(value: Option<f64>, success_rate: f64, diverged: bool, collided: bool) -> HeatCell {
    HeatCell {
        value,
        success_rate,
        diverged,
        collided,
        flights: 4,
    }
}

/// λ ∈ {20, 60, 100, 140} × K ∈ {20, 80, 140}: the first column diverged or collided, one
/// cell partly failed, the rest graded.
fn small_heatmap() -> Heatmap {
    let x = GridAxis::of(&Grid::parse("controller.lambda=20..140:4").unwrap());
    let y = GridAxis::of(&Grid::parse("controller.k=20..140:3").unwrap());
    let mut cells = Vec::new();
    for ix in 0..4 {
        for iy in 0..3 {
            cells.push(match (ix, iy) {
                (0, 0) => cell(Some(3.0), 0.0, true, false),
                (0, 1) => cell(Some(1.0), 0.0, false, true),
                (0, 2) => cell(Some(0.02), 0.5, true, false),
                _ => cell(
                    Some(1e-3 * (1.0 + (3 - ix) as f64 + 2.0 * iy as f64)),
                    1.0,
                    false,
                    false,
                ),
            });
        }
    }
    Heatmap {
        title: "Warehouse: mean rms_position_error_m".into(),
        x,
        y,
        cells,
        value_label: "rms_position_error_m [m]".into(),
        log_color: true,
        higher_better: false,
        best: Some((3, 0)),
        current: Some((1.5, 1.0)),
    }
}

/// The plot area's pixel centre of cell (ix, iy): found from the figure itself by locating
/// the cell's colour, so the test does not depend on margins.
fn find_color(img: &RgbImage, rgb: [u8; 3]) -> Option<(u32, u32)> {
    let mut sum = (0u64, 0u64, 0u64);
    for (x, y, p) in img.enumerate_pixels() {
        if p.0 == rgb {
            sum = (sum.0 + x as u64, sum.1 + y as u64, sum.2 + 1);
        }
    }
    (sum.2 > 50).then(|| ((sum.0 / sum.2) as u32, (sum.1 / sum.2) as u32))
}

#[test]
fn small_heatmap_matches_its_golden_image() {
    let map = small_heatmap();
    let img = render_rgb(&map, &FigureSize::pixels(640, 480)).unwrap();
    check_golden("heatmap_small", &img);
}

#[test]
fn heatmap_cells_are_coloured_by_value_and_failures_are_marked() {
    let map = small_heatmap();
    let range = map.value_range().unwrap();
    // The range comes from the cells where every flight succeeded.
    assert_eq!(range, (1e-3, 7e-3));
    // Lower is better: the best value is yellow, the worst dark.
    assert_eq!(map.color_of(range.0, range), viridis(1.0));
    assert_eq!(map.color_of(range.1, range), viridis(0.0));
    let img = render_rgb(&map, &FigureSize::pixels(640, 480)).unwrap();
    // Cell (3, 0) holds the smallest value and cell (0, 2)'s partly failed flights hold a
    // larger one; colours appear where their cells are: x grows with λ, y (down) with K.
    let best = find_color(&img, map.color_of(1e-3, range)).expect("best colour drawn");
    let worst = find_color(&img, map.color_of(7e-3, range)).expect("worst colour drawn");
    assert!(best.0 > worst.0, "λ grows to the right: {best:?} {worst:?}");
    assert!(best.1 > worst.1, "K grows upwards: {best:?} {worst:?}");
    // Diverged and collided cells are grey and red, crossed out.
    let grey = find_color(&img, [150, 150, 150]).expect("diverged cell");
    let red = find_color(&img, [190, 90, 80]).expect("collided cell");
    assert!(grey.0 < best.0 && red.0 < best.0);
    assert!(grey.1 > red.1, "K = 20 below K = 80");
    // Viridis goes from dark to light.
    let lum = |c: [u8; 3]| c[0] as u32 + c[1] as u32 + c[2] as u32;
    assert!(lum(viridis(1.0)) > lum(viridis(0.5)) && lum(viridis(0.5)) > lum(viridis(0.0)));
}

#[test]
fn svg_has_labels_and_cells() {
    let map = small_heatmap();
    let svg = render_svg(&map, &FigureSize::pixels(640, 480)).unwrap();
    assert!(svg.starts_with("<svg"));
    for text in [
        "controller.lambda [1/s]",
        "controller.k [1/s]",
        "rms_position_error_m [m]",
        "collided",
    ] {
        assert!(svg.contains(text), "svg lacks {text}");
    }
    assert!(svg.matches("<rect").count() > 12);
}

#[test]
fn band_figure_draws_median_band_and_failures() {
    let x = GridAxis::of(&Grid::parse("controller.kp=log(5..400):5").unwrap());
    let band = Band {
        title: "band".into(),
        x,
        points: vec![
            None,
            Some((0.05, 0.08, 0.1)),
            Some((0.01, 0.012, 0.02)),
            Some((2e-3, 3e-3, 4e-3)),
            Some((5e-4, 6e-4, 8e-4)),
        ],
        success: vec![Some(0.0), Some(0.5), Some(1.0), Some(1.0), Some(1.0)],
        value_label: "rms_position_error_m [m]".into(),
        log_y: true,
        best: Some(4),
    };
    let img = render_rgb(&band, &FigureSize::pixels(640, 480)).unwrap();
    // The median line (pure blue) descends from left to right.
    let blue: Vec<(u32, u32)> = img
        .enumerate_pixels()
        .filter(|(_, _, p)| p.0 == [31, 119, 180])
        .map(|(x, y, _)| (x, y))
        .collect();
    assert!(blue.len() > 200, "line drawn");
    let left = blue
        .iter()
        .filter(|p| p.0 < 320)
        .map(|p| p.1)
        .min()
        .unwrap();
    let right = blue
        .iter()
        .filter(|p| p.0 > 420)
        .map(|p| p.1)
        .max()
        .unwrap();
    assert!(right > left);
    // Red marks for the failed and the partly failed points.
    let red = img.pixels().filter(|p| p.0 == [200, 30, 30]).count();
    assert!(red > 20);
}

fn synthetic_run(name: &str, gain: f64) -> squat_study::telemetry_plot::Run {
    use squat_study::telemetry_plot::Run;
    let t: Vec<f64> = (0..=2000).map(|i| i as f64 * 5e-3).collect();
    let f = |g: &dyn Fn(f64) -> f64| t.iter().map(|&x| g(x)).collect::<Vec<f64>>();
    Run {
        name: name.into(),
        error_m: f(&|x| gain * 0.02 * (1.0 - (-x).exp()) * (1.0 + 0.2 * (3.0 * x).sin())),
        attitude_rad: f(&|x| gain * 1e-3 * (-(x - 5.0).powi(2)).exp()),
        moment_nm: [
            f(&|x| gain * 1e-3 * (2.0 * x).sin()),
            f(&|x| gain * 5e-4 * (2.0 * x).cos()),
            f(&|x| gain * 2e-4 * (0.5 * x).sin()),
        ],
        thrust_n: f(&|x| 2.45 + gain * 0.05 * (0.7 * x).sin()),
        t_s: t,
    }
}

#[test]
fn telemetry_figure_matches_its_golden_image() {
    use squat_study::telemetry_plot::{Panel, TelemetryFigure};
    let fig = TelemetryFigure {
        runs: vec![synthetic_run("stable", 1.0), synthetic_run("gentle", 2.0)],
        panels: vec![Panel::Error, Panel::Attitude, Panel::Moment, Panel::Thrust],
    };
    let img = render_rgb(&fig, &FigureSize::pixels(800, 560)).unwrap();
    check_golden("telemetry_two_runs", &img);
    // Both runs' colours are drawn (Tableau blue and orange).
    for c in [[31, 119, 180], [255, 127, 14]] {
        assert!(img.pixels().filter(|p| p.0 == c).count() > 300, "{c:?}");
    }
}

#[test]
fn squat_plot_draws_run_csvs_and_refuses_bad_ones() {
    let dir = scratch("plot");
    let (a, b) = (dir.join("a.csv"), dir.join("b.csv"));
    for (csv, preset) in [(&a, "stable"), (&b, "gentle")] {
        ok(squat()
            .args([
                "run",
                "warehouse",
                "--set",
                "sim.duration=2",
                "--quiet",
                "--preset",
                preset,
                "--csv",
            ])
            .arg(csv)
            .output()
            .unwrap());
    }
    let png = dir.join("fig.png");
    ok(squat()
        .arg("plot")
        .arg(&a)
        .arg(&b)
        .args(["--size", "7x5in", "--dpi", "100", "--out"])
        .arg(&png)
        .output()
        .unwrap());
    let img = image::open(&png).unwrap().to_rgb8();
    assert_eq!(img.dimensions(), (700, 500));
    let svg = dir.join("fig.svg");
    ok(squat()
        .arg("plot")
        .arg(&a)
        .args(["--panels", "error,thrust", "--out"])
        .arg(&svg)
        .output()
        .unwrap());
    let text = read(&svg);
    assert!(text.contains("thrust T [N]") && !text.contains("moment M"));
    let bad = dir.join("bad.csv");
    std::fs::write(&bad, "t_s,x\n0,1\n").unwrap();
    for (args, needle) in [
        (vec![bad.display().to_string()], "bad.csv:1"),
        (vec![dir.join("none.csv").display().to_string()], "none.csv"),
        (
            vec![a.display().to_string(), "--panels".into(), "speed".into()],
            "--panels",
        ),
        (
            vec![a.display().to_string(), "--size".into(), "7x".into()],
            "--size",
        ),
    ] {
        let o = squat()
            .arg("plot")
            .args(&args)
            .arg("--out")
            .arg(dir.join("x.png"))
            .output()
            .unwrap();
        refused(&o, needle, &args);
        assert!(!dir.join("x.png").exists());
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// Pixels of exactly `rgb`.
fn pixels_of(img: &RgbImage, rgb: [u8; 3]) -> Vec<(u32, u32)> {
    img.enumerate_pixels()
        .filter(|(_, _, p)| p.0 == rgb)
        .map(|(x, y, _)| (x, y))
        .collect()
}

const ORANGE: [u8; 3] = [230, 120, 10];
const BLUE: [u8; 3] = [31, 119, 180];

#[test]
fn band_figure_shows_the_success_rate_on_its_right_axis() {
    // Success rises with the grid value: 10 %, 35 %, 60 % (clear of the legend and of the
    // bottom, where a point with no success gets its cross).
    let band = Band {
        title: "speed and success".into(),
        x: GridAxis::of(&Grid::parse("planner.max_velocity_mps=1..3:3").unwrap()),
        points: vec![
            Some((1.0, 1.2, 1.3)),
            Some((1.5, 1.7, 1.8)),
            Some((2.0, 2.2, 2.5)),
        ],
        success: vec![Some(0.1), Some(0.35), Some(0.6)],
        value_label: "average_speed_mps [m/s]".into(),
        log_y: false,
        best: None,
    };
    let img = render_rgb(&band, &FigureSize::pixels(800, 600)).unwrap();
    // The markers: 7 × 7 blocks of orange (the joining line is thinner than that); their
    // centres' heights follow the rate, the middle one half-way.
    let orange: std::collections::BTreeSet<(u32, u32)> =
        pixels_of(&img, ORANGE).into_iter().collect();
    assert!(orange.len() > 100, "success line and markers drawn");
    let mut marks: Vec<(u32, u32)> = Vec::new();
    for &(x, y) in &orange {
        if (0..7).all(|dx| (0..7).all(|dy| orange.contains(&(x + dx, y + dy)))) {
            marks.push((x + 3, y + 3));
        }
    }
    let centre = |x0: u32, x1: u32| {
        let ys: Vec<f64> = marks
            .iter()
            // The legend's own sample square sits in the top 140 px.
            .filter(|p| p.0 >= x0 && p.0 < x1 && p.1 > 160)
            .map(|p| p.1 as f64)
            .collect();
        assert!(!ys.is_empty(), "no marker between x {x0} and {x1}");
        ys.iter().sum::<f64>() / ys.len() as f64
    };
    // The points sit at x = 1, 2, 3 on an axis from about 0.94 to 3.06 in the plot area.
    let (w, _) = img.dimensions();
    let (y0, y1, y2) = (
        centre(0, w / 3),
        centre(w / 3, 2 * w / 3),
        centre(2 * w / 3, w - 60),
    );
    assert!(y0 > y1 + 70.0 && y1 > y2 + 70.0, "{y0} {y1} {y2}");
    assert!(((y0 + y2) / 2.0 - y1).abs() < 4.0, "{y0} {y1} {y2}");
    let svg = render_svg(&band, &FigureSize::pixels(800, 600)).unwrap();
    assert!(svg.contains("success rate") && svg.contains("100 %"));
}

#[test]
fn categorical_band_draws_error_bars_not_a_band() {
    let band = |x: &str| Band {
        title: "models".into(),
        x: GridAxis::of(&Grid::parse(x).unwrap()),
        points: vec![Some((1.4, 1.6, 1.9)), Some((1.3, 1.45, 1.7))],
        success: vec![Some(1.0), Some(1.0)],
        value_label: "average_speed_mps [m/s]".into(),
        log_y: false,
        best: None,
    };
    let size = FigureSize::pixels(800, 600);
    let listed = render_rgb(&band("planner.model=[integrator,quadrotor]"), &size).unwrap();
    let numeric = render_rgb(&band("planner.max_velocity_mps=[1,2]"), &size).unwrap();
    // The translucent band fills the numeric figure only.
    let band_fill = |img: &RgbImage| {
        img.pixels()
            .filter(|p| {
                let [r, g, b] = p.0;
                (195..=203).contains(&r) && (217..=225).contains(&g) && (232..=240).contains(&b)
            })
            .count()
    };
    assert!(band_fill(&numeric) > 5_000, "{}", band_fill(&numeric));
    assert!(band_fill(&listed) < 100, "{}", band_fill(&listed));
    // Two vertical bars, far apart, the longer for the wider p10–p90 range: the columns
    // holding a long unbroken run of the line's blue.
    let blue: std::collections::BTreeSet<(u32, u32)> =
        pixels_of(&listed, BLUE).into_iter().collect();
    let run_in = |x: u32| {
        let (mut best, mut cur) = (0u32, 0u32);
        for y in 0..listed.height() {
            if blue.contains(&(x, y)) {
                cur += 1;
                best = best.max(cur);
            } else {
                cur = 0;
            }
        }
        best
    };
    let bars: Vec<(u32, u32)> = (0..listed.width())
        .map(|x| (x, run_in(x)))
        .filter(|&(_, r)| r > 100)
        .collect();
    assert!(!bars.is_empty(), "no bar drawn");
    let (first, last) = (bars[0].0, bars[bars.len() - 1].0);
    assert!(last - first > 300, "bars far apart: {first}..{last}");
    let height = |x0: u32, x1: u32| {
        bars.iter()
            .filter(|b| b.0 >= x0 && b.0 <= x1)
            .map(|b| b.1)
            .max()
            .unwrap()
    };
    // p10–p90 spans 0.5 and 0.4 m/s: the bars' lengths are in that ratio.
    let (a, b) = (height(first, first + 10), height(last - 10, last));
    let ratio = a as f64 / b as f64;
    assert!((ratio - 1.25).abs() < 0.03, "bar heights {a} {b}");
}

/// At 4×3 in (400×300 px at 100 dpi, 1200×900 at 300 dpi) a long title shrinks or is cut
/// and the legend wraps: no ink in the figure's outer columns (the title used to start
/// left of the figure and the legend to run off its right edge), every legend entry drawn.
#[test]
fn a_small_figure_keeps_its_title_and_legend_inside() {
    let mut map = small_heatmap();
    map.title = "Warehouse: mean rms_position_error_m over 20 flights per cell".into();
    for dpi in [100.0, 300.0] {
        let size = FigureSize::parse(
            "--plot-size",
            "4x3in",
            dpi,
            squat_study::figure::Format::Png,
        )
        .unwrap();
        let img = render_rgb(&map, &size).unwrap();
        let (w, h) = img.dimensions();
        let edge = (size.scale * 3.0).ceil() as u32;
        let inked = |x: u32| (0..h).any(|y| img.get_pixel(x, y).0.iter().all(|&c| c < 120));
        for x in (0..edge).chain(w - edge..w) {
            assert!(!inked(x), "{dpi} dpi: ink in column {x} of {w}");
        }
        // The legend's last entry (the scenario's ringed red dot) is inside the figure.
        let red_low = (h * 3 / 4..h).any(|y| {
            (0..w).any(|x| {
                let p = img.get_pixel(x, y).0;
                p[0] > 200 && p[1] < 60 && p[2] < 60
            })
        });
        assert!(
            red_low,
            "{dpi} dpi: the scenario's mark is missing from the legend"
        );
    }
}
