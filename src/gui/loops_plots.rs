//! The Loops panel's plots: the closed-loop poles on symmetric log axes (unstable poles
//! ringed) and the Bode plot of the loops broken at their signals, with their axis marks.

use egui::{Color32, RichText};
use egui_plot::{AxisHints, HLine, Line, LineStyle, MarkerShape, Plot, PlotPoints, Points, VLine};

use super::loops_panel::{ATTITUDE_COLOR, POSITION_COLOR, UNSTABLE_COLOR, WIDTH};
use super::state::AppState;
use squat_core::analysis::{LoopKind, LoopReport};

/// sign(x)·log10(1 + |x|): keeps 0 (the stability boundary) at 0 and shows poles from
/// 0.1 to 10⁴ rad/s side by side.
pub(crate) fn symlog(x: f64) -> f64 {
    x.signum() * x.abs().ln_1p() / std::f64::consts::LN_10
}

fn symlog_inv(y: f64) -> f64 {
    y.signum() * (10f64.powf(y.abs()) - 1.0)
}

fn tick(v: f64) -> String {
    let x = symlog_inv(v);
    let a = x.abs();
    if a < 0.5 {
        return "0".into();
    }
    let p = 10f64.powf(a.log10().round());
    let sign = if x < 0.0 { "-" } else { "" };
    if p >= 1000.0 {
        format!("{sign}{}k", (p / 1000.0) as i64)
    } else {
        format!("{sign}{}", p as i64)
    }
}
/// The crossover of a Bode plot: the first frequency where |L| falls through 0 dB
/// (log-interpolated), rad/s, with the phase there, degrees.
pub fn crossover(bode: &[[f64; 3]]) -> Option<(f64, f64)> {
    bode.windows(2).find_map(|w| {
        let (a, b) = (w[0], w[1]);
        (a[1] >= 0.0 && b[1] < 0.0).then(|| {
            let t = a[1] / (a[1] - b[1]);
            let lw = a[0].log10() + t * (b[0].log10() - a[0].log10());
            (10f64.powf(lw), a[2] + t * (b[2] - a[2]))
        })
    })
}

/// A frequency tick label on the log10 axis: 0.1, 1, 10, 100, 1k (rad/s).
fn freq_tick(log_w: f64) -> String {
    let w = 10f64.powf(log_w.round());
    if w >= 1000.0 {
        format!("{}k", (w / 1000.0).round() as i64)
    } else if w >= 1.0 {
        format!("{}", w.round() as i64)
    } else {
        format!("{w}")
    }
}

/// Marks at whole decades of a log10 axis.
fn log_decades(input: egui_plot::GridInput) -> Vec<egui_plot::GridMark> {
    let (lo, hi) = input.bounds;
    (lo.ceil() as i64..=hi.floor() as i64)
        .map(|k| egui_plot::GridMark {
            value: k as f64,
            step_size: 1.0,
        })
        .collect()
}

/// Marks every `step` over `bounds`.
fn every(step: f64) -> impl Fn(egui_plot::GridInput) -> Vec<egui_plot::GridMark> {
    move |input| {
        let (lo, hi) = input.bounds;
        ((lo / step).ceil() as i64..=(hi / step).floor() as i64)
            .map(|k| egui_plot::GridMark {
                value: k as f64 * step,
                step_size: step,
            })
            .collect()
    }
}

/// Shown range of |L|, dB (the plot clips beyond it).
const BODE_DB: (f64, f64) = (-60.0, 60.0);

/// The Bode plot of the attitude and position loops broken at their signals: |L| in dB
/// over log10 ω, the phase below it, the 0 dB and −180° lines, each loop's crossover
/// marked. Returns the rect of both plots.
pub(crate) fn bode_plot(ui: &mut egui::Ui, r: &LoopReport) -> egui::Rect {
    let loops = [
        ("position", &r.position, POSITION_COLOR),
        ("attitude", &r.attitude, ATTITUDE_COLOR),
    ];
    let all = loops.iter().flat_map(|l| l.1.bode.iter());
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    let (mut ph_lo, mut ph_hi) = (-180.0f64, -180.0f64);
    for p in all {
        if p[0] > 0.0 && p[0].is_finite() {
            lo = lo.min(p[0].log10());
            hi = hi.max(p[0].log10());
        }
        if p[2].is_finite() {
            ph_lo = ph_lo.min(p[2]);
            ph_hi = ph_hi.max(p[2]);
        }
    }
    if lo >= hi || !lo.is_finite() || !hi.is_finite() {
        let l = ui.label(
            RichText::new("no Bode plot for these values")
                .small()
                .weak(),
        );
        return l.rect;
    }
    // Whole half turns around the data, from −540° (the crossovers lie above −360°) to
    // at most +180°.
    let ph_lo = ((ph_lo / 180.0).floor() * 180.0).max(-540.0);
    let ph_hi = ((ph_hi / 180.0).ceil() * 180.0).clamp(ph_lo + 180.0, 180.0);
    let width = WIDTH - 12.0;
    let base = |name: &str, h: f32| {
        Plot::new(name.to_string())
            .show_background(false)
            .height(h)
            .width(width)
            .allow_drag(false)
            .allow_zoom(false)
            .allow_scroll(false)
            .allow_boxed_zoom(false)
            .allow_double_click_reset(false)
            .show_x(false)
            .show_y(false)
            .y_axis_min_width(30.0)
            .x_grid_spacer(log_decades)
    };
    let line = |b: &[[f64; 3]], k: usize, clamp: (f64, f64)| -> Vec<[f64; 2]> {
        b.iter()
            .filter(|p| p[0] > 0.0 && p[k].is_finite())
            .map(|p| [p[0].log10(), p[k].clamp(clamp.0 - 10.0, clamp.1 + 10.0)])
            .collect()
    };
    // Small tick labels (a body-sized label needs more height than a 56-point plot has
    // between its marks), and y axes of one width so that both plots share the x scale.
    let tick_font = egui::FontId::proportional(10.0);
    let y_axis = |label: &str| {
        AxisHints::new_y()
            .label(RichText::new(label).small())
            .label_spacing(8.0..=10.0)
            .min_thickness(46.0)
            .tick_label_font(tick_font.clone())
            .formatter(
                |m: egui_plot::GridMark, _r: &std::ops::RangeInclusive<f64>| {
                    format!("{:.0}", m.value)
                },
            )
    };
    let mag = base("squat-loops-bode-mag", 56.0)
        .show_axes([false, true])
        .custom_y_axes(vec![y_axis("|L| dB")])
        .y_grid_spacer(every(40.0))
        .show(ui, |p| {
            p.set_plot_bounds_x(lo..=hi);
            p.set_plot_bounds_y(BODE_DB.0..=BODE_DB.1);
            p.hline(HLine::new("0 dB", 0.0).color(Color32::GRAY).width(1.0));
            for (name, f, c) in loops {
                p.line(
                    Line::new(name, PlotPoints::new(line(&f.bode, 1, BODE_DB)))
                        .allow_band(false)
                        .color(c)
                        .width(1.5),
                );
                if let Some((w, _)) = crossover(&f.bode) {
                    p.points(
                        Points::new(format!("{name} crossover"), vec![[w.log10(), 0.0]])
                            .color(c)
                            .shape(MarkerShape::Circle)
                            .radius(3.0),
                    );
                }
            }
        });
    let x_axis = AxisHints::new_x()
        .label(RichText::new("ω [rad/s]").small())
        .label_spacing(18.0..=22.0)
        .tick_label_font(tick_font.clone())
        .formatter(|m: egui_plot::GridMark, _r: &std::ops::RangeInclusive<f64>| freq_tick(m.value));
    let phase = base("squat-loops-bode-phase", 78.0)
        .custom_x_axes(vec![x_axis])
        .custom_y_axes(vec![y_axis("phase °")])
        .y_grid_spacer(every(180.0))
        .show(ui, |p| {
            p.set_plot_bounds_x(lo..=hi);
            p.set_plot_bounds_y(ph_lo..=ph_hi);
            p.hline(HLine::new("−180°", -180.0).color(UNSTABLE_COLOR).width(1.0));
            for (name, f, c) in loops {
                p.line(
                    Line::new(name, PlotPoints::new(line(&f.bode, 2, (ph_lo, ph_hi))))
                        .allow_band(false)
                        .color(c)
                        .width(1.5),
                );
                if let Some((w, ph)) = crossover(&f.bode) {
                    p.vline(
                        VLine::new(format!("{name} crossover"), w.log10())
                            .color(c)
                            .width(1.0)
                            .style(LineStyle::dashed_dense()),
                    );
                    p.points(
                        Points::new(format!("{name} phase at crossover"), vec![[w.log10(), ph]])
                            .color(c)
                            .shape(MarkerShape::Circle)
                            .radius(3.0),
                    );
                }
            }
        });
    mag.response.rect.union(phase.response.rect)
}
/// The closed-loop poles in the complex plane on symmetric log axes, the stability
/// boundary drawn.
pub(crate) fn pole_map(ui: &mut egui::Ui, state: &mut AppState, r: &LoopReport) {
    let pts = |k: LoopKind| -> Vec<[f64; 2]> {
        r.poles
            .iter()
            .filter(|p| p.loop_kind == k)
            .map(|p| [symlog(p.re), symlog(p.im)])
            .collect()
    };
    let extent = r
        .poles
        .iter()
        .map(|p| symlog(p.re.abs().max(p.im.abs())))
        .fold(1.0, f64::max);
    // No plot backgrounds: on a software rasteriser every filled pixel costs, and the
    // panel's own fill is behind them already.
    let plot = Plot::new("squat-loops-poles")
        .show_background(false)
        .height(120.0)
        .width(WIDTH - 12.0)
        .allow_drag(false)
        .allow_zoom(false)
        .allow_scroll(false)
        .allow_boxed_zoom(false)
        .show_x(false)
        .show_y(false)
        .include_x(-extent * 1.05)
        .include_x(extent * 0.35)
        .include_y(-extent * 0.6)
        .include_y(extent * 0.6)
        // Labels wherever their marks are, at least 14 points apart: egui_plot's default
        // spacing (40 points) hid every Re label once the poles spread over 5 decades
        // (λ = K = 400); `decade_marks` thins the decades instead.
        .custom_x_axes(vec![ticked(AxisHints::new_x(), "Re s [rad/s]", 14.0)])
        .custom_y_axes(vec![ticked(AxisHints::new_y(), "Im s", 10.0)])
        .x_grid_spacer(|i| decade_marks(i, 26.0))
        .y_grid_spacer(|i| decade_marks(i, 14.0));
    let resp = plot.show(ui, |p| {
        p.vline(
            VLine::new("stability boundary", 0.0)
                .color(UNSTABLE_COLOR)
                .width(1.5),
        );
        p.points(
            Points::new("position", PlotPoints::new(pts(LoopKind::Position)))
                .color(POSITION_COLOR)
                .shape(MarkerShape::Cross)
                .radius(4.0),
        );
        p.points(
            Points::new("attitude", PlotPoints::new(pts(LoopKind::Attitude)))
                .color(ATTITUDE_COLOR)
                .shape(MarkerShape::Cross)
                .radius(4.0),
        );
        // Unstable poles (right half plane) ringed in the warning colour.
        let unstable: Vec<[f64; 2]> = r
            .poles
            .iter()
            .filter(|p| p.re > 0.0)
            .map(|p| [symlog(p.re), symlog(p.im)])
            .collect();
        if !unstable.is_empty() {
            p.points(
                Points::new("unstable", PlotPoints::new(unstable))
                    .color(UNSTABLE_COLOR)
                    .shape(MarkerShape::Circle)
                    .filled(false)
                    .radius(7.0),
            );
        }
    });
    state
        .panels
        .widget_rects
        .insert("loops.poles".into(), resp.response.rect);
}

/// A pole-map axis titled `label`, its ticks [`tick`]-formatted and shown from `spacing`
/// points apart.
fn ticked(axis: AxisHints<'static>, label: &str, spacing: f32) -> AxisHints<'static> {
    axis.label(label.to_owned())
        .label_spacing(spacing..=spacing + 2.0)
        .formatter(|m: egui_plot::GridMark, _r: &std::ops::RangeInclusive<f64>| tick(m.value))
}

/// Grid marks at 0 and ±1, ±10, … ±10⁶ rad/s on the symmetric log scale, inside the
/// visible range (marks outside it would be labelled outside the plot); every second or
/// third decade only when the decades are closer than `label_px`, the room a label needs
/// along the axis ("-10k" about 26 points across, a label about 14 points high).
fn decade_marks(input: egui_plot::GridInput, label_px: f64) -> Vec<egui_plot::GridMark> {
    let (lo, hi) = input.bounds;
    // egui_plot's base step is 8 points' worth of plot units.
    let px_per_decade = if input.base_step_size > 0.0 {
        8.0 / input.base_step_size
    } else {
        f64::INFINITY
    };
    let stride = if px_per_decade >= label_px {
        1
    } else if px_per_decade >= label_px / 2.0 {
        2
    } else {
        3
    };
    // ±1 sits only 0.3 decade from 0: left out where its label would touch 0's.
    let ones = 0.3 * px_per_decade >= 0.55 * label_px;
    std::iter::once(0.0)
        .chain(
            (0..=6)
                .filter(|k| k % stride == 0 && (*k > 0 || ones))
                .flat_map(|k| {
                    let v = symlog(10f64.powi(k));
                    [v, -v]
                }),
        )
        .filter(|v| (lo..=hi).contains(v))
        .map(|value| egui_plot::GridMark {
            value,
            step_size: stride as f64,
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn symlog_round_trips_and_keeps_the_boundary() {
        assert_eq!(symlog(0.0), 0.0);
        for x in [-3000.0, -40.0, -0.5, 0.2, 9.0] {
            assert!((symlog_inv(symlog(x)) - x).abs() < 1e-9 * (1.0 + x.abs()));
            assert_eq!(symlog(x).signum(), x.signum());
        }
        assert_eq!(tick(symlog(-100.0)), "-100");
        assert_eq!(tick(symlog(1000.0)), "1k");
        assert_eq!(tick(0.0), "0");
    }
}
