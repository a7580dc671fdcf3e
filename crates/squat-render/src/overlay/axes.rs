//! The plotted series and their axes: decimation, number formats, SI prefixes, grid marks.

use egui_plot::GridMark;

use super::TelemetryRow;

/// At most this many points per plotted line (the minimum and maximum of half as many
/// buckets).
pub const MAX_PLOT_POINTS: usize = 600;

/// How values are mapped onto a plot's y axis.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum YMap {
    /// Multiplied by this factor (an SI prefix).
    Linear(f64),
    /// log10 of the magnitude (floored at 1e-15).
    Log10,
}

impl YMap {
    /// The plotted coordinate of `v`.
    pub fn apply(self, v: f64) -> f64 {
        match self {
            YMap::Linear(k) => v * k,
            YMap::Log10 => v.abs().max(1e-15).log10(),
        }
    }
}

/// The line of `f` over `rows`: at most [`MAX_PLOT_POINTS`] points, the minimum and the
/// maximum of each bucket of consecutive rows in time order (so a spike inside a bucket
/// stays, and the line has no holes), non-finite values left out, the newest row kept.
pub fn series<S: TelemetryRow>(rows: &[S], f: impl Fn(&S) -> f64, map: YMap) -> Vec<[f64; 2]> {
    let pts = rows
        .iter()
        .map(|r| [r.t_s(), map.apply(f(r))])
        .filter(|p| p[0].is_finite() && p[1].is_finite());
    let all: Vec<[f64; 2]> = pts.collect();
    decimate_min_max(&all, MAX_PLOT_POINTS)
}

/// Min/max decimation of `pts` (in time order) to at most `max_points` (≥ 4).
pub fn decimate_min_max(pts: &[[f64; 2]], max_points: usize) -> Vec<[f64; 2]> {
    let max_points = max_points.max(4);
    if pts.len() <= max_points {
        return pts.to_vec();
    }
    let buckets = max_points / 2 - 1;
    let per = pts.len().div_ceil(buckets);
    let mut out = Vec::with_capacity(max_points);
    for chunk in pts.chunks(per) {
        let (mut lo, mut hi) = (0, 0);
        for (i, p) in chunk.iter().enumerate() {
            if p[1] < chunk[lo][1] {
                lo = i;
            }
            if p[1] > chunk[hi][1] {
                hi = i;
            }
        }
        let (a, b) = if lo <= hi { (lo, hi) } else { (hi, lo) };
        out.push(chunk[a]);
        if b != a {
            out.push(chunk[b]);
        }
    }
    // The newest point, so the line reaches the current time.
    if let Some(last) = pts.last()
        && out.last() != Some(last)
    {
        out.push(*last);
    }
    out
}

/// A short axis label: `0`, `12`, `0.25`, `3e-6`.
pub fn compact(v: f64) -> String {
    let a = v.abs();
    if a < 1e-12 {
        "0".to_string()
    } else if !(1e-2..1e4).contains(&a) {
        format!("{v:.0e}")
    } else if a >= 10.0 {
        format!("{v:.0}")
    } else {
        let s = format!("{v:.2}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    }
}

/// The SI prefix that brings values up to `max_abs` into 1–1000: (factor, prefix). Values
/// of 1 and more (and 0, NaN) keep the base unit.
pub fn si_prefix(max_abs: f64) -> (f64, &'static str) {
    if !(max_abs.is_finite() && max_abs > 0.0) || max_abs >= 1.0 {
        return (1.0, "");
    }
    match ((max_abs.log10() / 3.0).floor() as i32).clamp(-3, 0) {
        -1 => (1e3, "m"),
        -2 => (1e6, "µ"),
        -3 => (1e9, "n"),
        _ => (1.0, ""),
    }
}

/// The largest 1, 2 or 5 × 10ᵏ not above `x` (> 0).
fn nice_floor(x: f64) -> f64 {
    let p = 10f64.powf(x.log10().floor());
    let m = x / p;
    p * if m >= 5.0 {
        5.0
    } else if m >= 2.0 {
        2.0
    } else {
        1.0
    }
}

/// Grid marks over `bounds`: a nice step of at most 1/`divisions` of the range, so there
/// are at least `divisions` marks (at most about 2.5 × as many); all of one size, so
/// egui_plot labels every one (none fades as a "minor" mark).
pub fn spaced_marks(bounds: (f64, f64), divisions: f64) -> Vec<GridMark> {
    let (lo, hi) = bounds;
    let range = hi - lo;
    if !(range.is_finite() && range > 0.0) {
        return Vec::new();
    }
    let step = nice_floor(range / divisions);
    let first = (lo / step).ceil() as i64;
    (first..first + 64)
        .map(|k| k as f64 * step)
        .take_while(|v| *v <= hi + step * 1e-9)
        .map(|value| GridMark {
            value,
            step_size: step,
        })
        .collect()
}

/// Whole decades over `bounds` (a log10 axis), thinned to at most about four marks.
pub fn decade_marks(bounds: (f64, f64)) -> Vec<GridMark> {
    let (lo, hi) = bounds;
    if !(lo.is_finite() && hi.is_finite() && hi > lo) {
        return Vec::new();
    }
    let step = ((hi - lo) / 3.0).ceil().max(1.0);
    let first = (lo / step).ceil() as i64;
    (first..first + 64)
        .map(|k| k as f64 * step)
        .take_while(|v| *v <= hi)
        .map(|value| GridMark {
            value,
            step_size: step,
        })
        .collect()
}
