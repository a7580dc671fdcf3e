//! The "Loops" panel: the live loop analysis of the values being edited
//! ([`squat_core::analysis`]) — the closed-loop poles in the complex plane (position and
//! attitude loop in two colours, the stability boundary drawn), the verdict with its
//! reason, the loops' natural frequencies and damping, and the linearised loop's response
//! to a 1 m position step. It follows every slider at once, before the flight shows it.
//!
//! It also shows the sampled loop's margins (gain, phase and delay, per loop, and the
//! delay margin of the whole system) and, instead of the pole map when chosen, a Bode plot
//! of the attitude and position loops broken at their signals.
//!
//! The analysis is cached in egui's memory, keyed by the values it depends on, so a frame
//! without an edit costs nothing. In the interactive window it runs on a background thread
//! (a real vehicle's sampled loop takes up to a second): the panel shows the last result,
//! marked "updating", until the new one arrives, and only the latest edit is analysed
//! next. Unpaced (tests, screenshots) it runs at once, so what is shown is reproducible.

use std::sync::{Arc, Mutex};

use egui::{Color32, RichText};
use egui_plot::{HLine, Line, Plot, PlotPoints};

use super::loops_plots::{bode_plot, pole_map};
use super::state::AppState;
use squat_core::analysis::{LoopFigures, LoopReport, StepResponse, Verdict, analyse_flying};
use squat_core::scenario::Scenario;
use squat_core::trajectory::FlatOutput;

/// Colour of the position loop's poles.
pub const POSITION_COLOR: Color32 = Color32::from_rgb(30, 100, 220);
/// Colour of the attitude loop's poles.
pub const ATTITUDE_COLOR: Color32 = Color32::from_rgb(230, 120, 0);
/// Colour of the stability boundary and of the "unstable" verdict.
pub const UNSTABLE_COLOR: Color32 = Color32::from_rgb(210, 25, 25);

/// Width of the panel, points.
pub(crate) const WIDTH: f32 = 270.0;

/// What one analysis gives: the report and its step response, or why it could not be made.
type Analysis = Result<Arc<(LoopReport, StepResponse)>, String>;

/// One analysis to make: its key and its inputs.
struct Job {
    key: String,
    scenario: Scenario,
    reference: FlatOutput,
    about: String,
}

impl Job {
    fn run(&self) -> Analysis {
        analyse_flying(&self.scenario, &self.reference, &self.about, true)
            .map(|r| {
                let step = r.step_response(r.step_duration(), 240);
                Arc::new((r, step))
            })
            .map_err(|e| e.to_string())
    }
}

/// The analyses made and being made.
#[derive(Default)]
struct Analyser {
    /// The latest finished analysis, by key.
    done: Option<(String, Analysis)>,
    /// The key being analysed on the background thread.
    running: Option<String>,
    /// The latest edit, to analyse when the running one is done.
    queued: Option<Job>,
}

/// The shared [`Analyser`] in egui's memory.
#[derive(Clone, Default)]
struct Shared(Arc<Mutex<Analyser>>);

/// Analyse `job` and then, until none is left, the latest queued one, on a thread of its
/// own; the window repaints when each is done.
fn spawn(shared: Shared, first: Job, ctx: egui::Context) {
    let spawned = std::thread::Builder::new()
        .name("squat-loops".into())
        .spawn(move || {
            let mut job = first;
            loop {
                let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| job.run()))
                    .unwrap_or_else(|_| Err("the loop analysis failed".to_string()));
                let mut a = shared.0.lock().unwrap_or_else(|e| e.into_inner());
                a.done = Some((job.key, result));
                a.running = None;
                let next = a.queued.take();
                if let Some(n) = &next {
                    a.running = Some(n.key.clone());
                }
                drop(a);
                ctx.request_repaint();
                match next {
                    Some(n) => job = n,
                    None => break,
                }
            }
        });
    if spawned.is_err() {
        // No thread to be had: the panel keeps what it showed (the key stays "running"
        // until a later edit, which then queues and also fails here).
        eprintln!("squat: could not start the loop analysis thread");
    }
}

fn about_reference_id() -> egui::Id {
    egui::Id::unique("squat-loops-about-reference")
}

fn bode_view_id() -> egui::Id {
    egui::Id::unique("squat-loops-bode")
}

/// The key of the values the analysis depends on: the controller, the vehicle (its
/// rotors and motor lag), `[sensors]` (noise, estimator, latency), the controller rate and
/// step, and the reference it is linearised about.
fn key_of(s: &Scenario, reference: &FlatOutput) -> String {
    format!(
        "{:?}|{:?}|{:?}|{:?} {:?} {:?}|{reference:?}",
        s.controller, s.vehicle, s.sensors, s.sim.controller_rate_hz, s.sim.dt, s.sim.integrator
    )
}

/// The analysis of the edited controller and nominal vehicle, about hover at the start
/// (or, when chosen in the panel, about the reference the flight tracks now), with its
/// step response; recomputed only when an input changed. `None` when it cannot be made
/// (the reason is shown in the panel), or before the first analysis has arrived. In the
/// interactive window it may be the previous edit's until the new one arrives.
pub fn report(ctx: &egui::Context, state: &AppState) -> Option<Arc<(LoopReport, StepResponse)>> {
    cached(ctx, state).0.ok()
}

/// Whether the analysis [`report`] gives is of the values now edited (false while a newer
/// one is being made on the background thread).
pub fn is_current(ctx: &egui::Context, state: &AppState) -> bool {
    cached(ctx, state).1
}

/// The analysis to show and whether it is of the values now edited (false: a newer one is
/// being made).
fn cached(ctx: &egui::Context, state: &AppState) -> (Analysis, bool) {
    let about_ref = ctx.data(|d| d.get_temp::<bool>(about_reference_id()).unwrap_or(false));
    let s = &state.edited;
    let (reference, about) = if about_ref {
        let r = state.flight.sim.current_reference();
        (
            r,
            format!("the reference at t = {:.2} s", state.flight.sim.time()),
        )
    } else {
        let p = nalgebra::Vector3::from(s.mission.start);
        (
            FlatOutput::hover(p),
            format!("hover at ({}, {}, {}) m", p.x, p.y, p.z),
        )
    };
    let key = key_of(s, &reference);
    let id = egui::Id::unique("squat-loops-cache");
    let shared = ctx.data_mut(|d| d.get_temp_mut_or_default::<Shared>(id).clone());
    let mut a = shared.0.lock().unwrap_or_else(|e| e.into_inner());
    if let Some((k, r)) = &a.done
        && *k == key
    {
        return (r.clone(), true);
    }
    let job = Job {
        key: key.clone(),
        scenario: s.clone(),
        reference,
        about,
    };
    if !state.flight.paced {
        let result = job.run();
        a.done = Some((key, result.clone()));
        return (result, true);
    }
    if a.running.as_ref() == Some(&key) {
        a.queued = None;
    } else if a.running.is_some() {
        a.queued = Some(job);
    } else {
        a.running = Some(key);
        spawn(shared.clone(), job, ctx.clone());
    }
    match &a.done {
        Some((_, r)) => (r.clone(), false),
        None => (Err("analysing…".to_string()), false),
    }
}

/// Colour of a verdict.
pub fn verdict_color(v: Verdict) -> Color32 {
    match v {
        Verdict::Stable => Color32::from_rgb(20, 140, 40),
        Verdict::LightlyDamped => Color32::from_rgb(200, 120, 0),
        Verdict::Unstable | Verdict::Saturating => UNSTABLE_COLOR,
        Verdict::Chattering => Color32::from_rgb(200, 120, 0),
    }
}

/// A margin for the table: "—" when there is none.
fn margin(x: Option<f64>, unit: &str) -> String {
    match x {
        Some(v) if v.is_finite() => {
            if unit == "ms" {
                let ms = v * 1e3;
                if ms < 10.0 {
                    format!("{ms:.1} ms")
                } else {
                    format!("{ms:.0} ms")
                }
            } else {
                format!("{v:.1}{unit}")
            }
        }
        _ => "—".into(),
    }
}

/// The margins of one loop as the table shows them: gain (dB), phase (°), delay (ms).
pub fn margin_cells(f: &LoopFigures) -> [String; 3] {
    [
        margin(f.gain_margin_db, " dB"),
        margin(f.phase_margin_deg, "°"),
        margin(f.delay_margin_s, "ms"),
    ]
}

/// The loops' figures and margins, one row per loop, and the whole system's delay margin.
fn figures_table(ui: &mut egui::Ui, r: &LoopReport) -> egui::Rect {
    let small = |t: &str| RichText::new(t).small();
    let head = |ui: &mut egui::Ui, t: &str, hint: &str| {
        ui.label(small(t).weak()).on_hover_text(hint);
    };
    let g = egui::Grid::new("squat-loops-figures")
        .num_columns(6)
        .spacing([6.0, 0.0])
        .show(ui, |ui| {
            ui.label("");
            head(ui, "ωn", "natural frequency of the dominant pole, rad/s");
            head(ui, "ζ", "smallest damping ratio among the loop's poles");
            head(
                ui,
                "gain",
                "gain margin: how much the loop gain may grow (dB) before the sampled loop goes unstable",
            );
            head(
                ui,
                "phase",
                "phase margin: 180° + the phase where the broken loop's gain falls through 0 dB",
            );
            head(
                ui,
                "delay",
                "delay margin: the extra delay in this loop alone that makes it unstable",
            );
            ui.end_row();
            for (name, f, c) in [
                ("position", &r.position, POSITION_COLOR),
                ("attitude", &r.attitude, ATTITUDE_COLOR),
            ] {
                ui.label(small(name).color(c));
                let (w, z) = match (f.natural_frequency_radps, f.min_damping) {
                    (Some(w), Some(z)) if w < 1.0 => (format!("{w:.2}"), format!("{z:.2}")),
                    (Some(w), Some(z)) => (format!("{w:.1}"), format!("{z:.2}")),
                    _ => ("—".into(), "—".into()),
                };
                ui.label(small(&w));
                ui.label(small(&z));
                for cell in margin_cells(f) {
                    ui.label(small(&cell));
                }
                ui.end_row();
            }
        });
    ui.label(small(&format!(
        "delay margin, all commands delayed: {}",
        margin(r.delay_margin_s, "ms")
    )))
    .on_hover_text("the extra sensors.latency_s that makes the sampled loop unstable");
    g.response.rect
}

/// Whether the panel shows the Bode plot (else the pole map): the user's choice, or by
/// default the Bode plot for a real vehicle (its sampled loop is what the margins are of).
fn shows_bode(ctx: &egui::Context, state: &AppState) -> bool {
    ctx.data(|d| d.get_temp::<bool>(bode_view_id()))
        .unwrap_or_else(|| state.edited.has_real_vehicle())
}

/// A 3-D view less high than this gets the panel without its step response, so that the
/// panel leaves some of the view uncovered (960×540 windows).
const COMPACT_BELOW_PX: f32 = 600.0;

/// Smallest 3-D view (width, height in points) whose Loops panel shows its details unless
/// asked otherwise: at 960×540 the view is about 480×500 and the details would cover most of
/// it, so there the panel starts as verdict and reason only.
const DETAILS_FROM_PX: [f32; 2] = [640.0, 480.0];

/// The panel's content (verdict, reason, margins, pole map or Bode plot, and unless
/// `compact` the step response).
pub fn contents(ui: &mut egui::Ui, state: &mut AppState, compact: bool, details: bool) {
    ui.horizontal(|ui| {
        ui.label(RichText::new("Loops").strong());
        let mut shown = details;
        let d = ui
            .checkbox(&mut shown, "details")
            .on_hover_text("the margins table, the pole map or Bode plot and the step preview (hidden by default in small views)");
        state.panels.widget_rects.insert("loops.details".into(), d.rect);
        if d.changed() {
            state.panels.loops_details = Some(shown);
        }
        let mut about_ref = ui.data(|d| d.get_temp::<bool>(about_reference_id()).unwrap_or(false));
        if ui
            .checkbox(&mut about_ref, "about the reference now")
            .on_hover_text(
                "linearise about the reference the flight tracks now (default: hover at the start)",
            )
            .changed()
        {
            ui.data_mut(|d| d.insert_temp(about_reference_id(), about_ref));
        }
    });
    let (result, fresh) = cached(ui.ctx(), state);
    let rs = match result {
        Ok(rs) => rs,
        Err(e) => {
            let c = if fresh {
                UNSTABLE_COLOR
            } else {
                ui.visuals().weak_text_color()
            };
            ui.label(RichText::new(e).color(c));
            return;
        }
    };
    let (r, step) = (&rs.0, &rs.1);
    let verdict = ui
        .horizontal(|ui| {
            let v = ui.label(
                RichText::new(r.verdict.label().to_uppercase())
                    .strong()
                    .color(verdict_color(r.verdict)),
            );
            if !fresh {
                ui.label(RichText::new("updating…").small().weak());
            }
            v
        })
        .inner;
    state
        .panels
        .widget_rects
        .insert("loops.verdict".into(), verdict.rect);
    ui.add(egui::Label::new(RichText::new(&r.reason).small()).wrap());
    if !details {
        return;
    }

    let table = figures_table(ui, r);
    state
        .panels
        .widget_rects
        .insert("loops.margins".into(), table);

    // Pole map or Bode plot.
    let mut bode = shows_bode(ui.ctx(), state);
    ui.horizontal(|ui| {
        let p = ui
            .selectable_label(!bode, RichText::new("poles").small())
            .on_hover_text("closed-loop poles (equivalent s-plane poles of the sampled loop)");
        let b = ui
            .selectable_label(bode, RichText::new("Bode").small())
            .on_hover_text("the broken loops' gain and phase against frequency; ● crossover");
        state
            .panels
            .widget_rects
            .insert("loops.show_poles".into(), p.rect);
        state
            .panels
            .widget_rects
            .insert("loops.show_bode".into(), b.rect);
        if p.clicked() || b.clicked() {
            bode = b.clicked();
            ui.data_mut(|d| d.insert_temp(bode_view_id(), bode));
        }
    });
    if bode {
        let rect = bode_plot(ui, r);
        state.panels.widget_rects.insert("loops.bode".into(), rect);
    } else {
        pole_map(ui, state, r);
    }
    let ratio = bandwidth_text(r);
    ui.label(
        RichText::new(format!(
            "bandwidth ratio attitude/position {ratio} (≥ 3× wanted)"
        ))
        .small(),
    );

    if compact {
        return;
    }
    step_preview(ui, state, r, step);
}

/// The linearised loop's response to a 1 m step of the x reference, in the verdict's
/// colour, cut at −2…4 m with a note saying how far it went.
fn step_preview(ui: &mut egui::Ui, state: &mut AppState, r: &LoopReport, step: &StepResponse) {
    ui.label(RichText::new("1 m step of the x reference: x [m] vs t [s]").small());
    let line: Vec<[f64; 2]> = step
        .t_s
        .iter()
        .zip(&step.x_m)
        .map(|(t, x)| [*t, x.clamp(-2.0, 4.0)])
        .collect();
    let t_end = step.t_s.last().copied().unwrap_or(1.0);
    // Outside [−2, 4] m the line is cut at the frame: say so, with how far it went.
    let (lo, hi) = step
        .x_m
        .iter()
        .filter(|x| x.is_finite())
        .fold((0.0f64, 0.0f64), |(lo, hi), x| (lo.min(*x), hi.max(*x)));
    let diverges = step.x_m.iter().any(|x| !x.is_finite());
    if hi > 4.0 || lo < -2.0 || diverges {
        let reach = if diverges {
            "to infinity".to_string()
        } else if hi > 4.0 {
            format!("to {hi:.3} m")
        } else {
            format!("to {lo:.3} m")
        };
        let c = ui
            .label(
                RichText::new(format!("clipped at −2…4 m: x goes {reach}"))
                    .small()
                    .color(UNSTABLE_COLOR),
            )
            .rect;
        state
            .panels
            .widget_rects
            .insert("loops.step_clipped".into(), c);
    }
    let resp = Plot::new("squat-loops-step")
        .show_background(false)
        .show_grid(false)
        .height(60.0)
        .width(WIDTH - 12.0)
        .allow_drag(false)
        .allow_zoom(false)
        .allow_scroll(false)
        .allow_boxed_zoom(false)
        .show_x(false)
        .show_y(false)
        .y_axis_label("x [m]")
        .include_y(0.0)
        .include_y(1.2)
        .include_x(0.0)
        .include_x(t_end)
        .show(ui, |p| {
            p.hline(HLine::new("reference", 1.0).color(Color32::GRAY));
            p.line(
                Line::new("x", PlotPoints::new(line))
                    .allow_band(false)
                    .color(verdict_color(r.verdict))
                    .width(2.0),
            );
        });
    state
        .panels
        .widget_rects
        .insert("loops.step".into(), resp.response.rect);
}

/// The panel in a right-hand corner of the 3-D view `rect` (when shown): the bottom one
/// at first (the default cameras look at the start from the bottom left, where the drone
/// begins), the top one while the drone would be under it there.
pub fn overlay(ui: &egui::Ui, rect: egui::Rect, state: &mut AppState) {
    if !state.panels.show_loops {
        return;
    }
    // Out of the drone's way: when the drone comes under the panel (its last place, with
    // a margin), the panel moves to the other right-hand corner (the HUD keeps the top
    // left), and stays there until the drone comes under it again.
    let size = [rect.width().max(1.0) as u32, rect.height().max(1.0) as u32];
    let drone = state
        .view
        .camera
        .project(&state.shown_frame().state.p, size)
        .map(|[x, y]| rect.min + egui::vec2(x as f32, y as f32));
    if let (Some(p), Some(last)) = (drone, state.panels.widget_rects.get("loops").copied())
        && last.expand(24.0).contains(p)
    {
        // Where it would go; not when the drone would be under it there too (no flicker).
        let other = if state.panels.loops_at_top {
            last.translate(egui::vec2(0.0, rect.bottom() - 8.0 - last.bottom()))
        } else {
            last.translate(egui::vec2(0.0, rect.top() + 8.0 - last.top()))
        };
        if !other.expand(24.0).contains(p) {
            state.panels.loops_at_top = !state.panels.loops_at_top;
        }
    }
    let (pivot, at) = if state.panels.loops_at_top {
        (
            egui::Align2::RIGHT_TOP,
            rect.right_top() + egui::vec2(-8.0, 8.0),
        )
    } else {
        (
            egui::Align2::RIGHT_BOTTOM,
            rect.right_bottom() + egui::vec2(-8.0, -8.0),
        )
    };
    let fill = super::viewport::overlay_fill(ui.visuals(), 225);
    let backdrops = state.view.backdrops.clone();
    let r = egui::Area::new(egui::Id::unique("squat-gui-loops"))
        .pivot(pivot)
        .fixed_pos(at)
        .fade_in(false)
        .show(ui.ctx(), |ui| {
            super::viewport::backdrop_frame(ui, rect, &backdrops, fill, 4.0, 6.0, |ui| {
                ui.set_width(WIDTH - 12.0);
                ui.spacing_mut().item_spacing.y = 2.0;
                // Details by default only where the panel leaves most of the view free.
                let details = state.panels.loops_details.unwrap_or(
                    rect.height() >= DETAILS_FROM_PX[1] && rect.width() >= DETAILS_FROM_PX[0],
                );
                contents(ui, state, rect.height() < COMPACT_BELOW_PX, details);
            });
        });
    state
        .panels
        .widget_rects
        .insert("loops".into(), r.response.rect);
}

/// The bandwidth ratio line: the design loops' ratio (slowest attitude-alone pole over
/// slowest position-alone pole); when the position loop alone is not defined (the attitude
/// loop alone has a pole at 0 or is unstable) the ratio of the coupled loops' slowest
/// poles, the ωn the table shows, so the figure is always there when those are.
pub fn bandwidth_text(r: &LoopReport) -> String {
    if let Some(x) = r.bandwidth_ratio {
        return format!("{x:.1}×");
    }
    match (
        r.attitude.slowest_frequency(),
        r.position.slowest_frequency(),
    ) {
        (Some(wa), Some(wp)) if wp > 1e-9 => format!("{:.1}× (coupled poles)", wa / wp),
        _ => "undefined (no position pole away from 0)".to_string(),
    }
}

/// The gains a verdict's reason names (each as `NAME = value`, e.g. "raise Kd (Kd = 3) or
/// lower Kp (Kp = 100)": `["Kd", "Kp"]`): the sliders that turn the warning colour, so
/// only the culprits do.
pub fn gains_named(reason: &str) -> Vec<&str> {
    let mut names = Vec::new();
    let mut rest = reason;
    while let Some(i) = rest.find(" = ") {
        let before = &rest[..i];
        let start = before
            .char_indices()
            .rev()
            .find(|(_, c)| !(c.is_alphanumeric() || *c == '_'))
            .map_or(0, |(k, c)| k + c.len_utf8());
        let name = &before[start..];
        let is_gain = ["Kp", "Kd", "Ki", "λ", "K", "Kp_att", "Kd_att"].contains(&name);
        if is_gain && !names.contains(&name) {
            names.push(name);
        }
        rest = &rest[i + 3..];
    }
    names
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_reason_names_its_culprit_gains() {
        assert_eq!(
            gains_named(
                "position loop unstable: its pole has damping -0.04; raise Kd (Kd = 3) or lower Kp (Kp = 100); pole |z| = 1.000 per 1.0 ms (s = 0.391 ± 10.002i)"
            ),
            ["Kd", "Kp"]
        );
        assert_eq!(
            gains_named("raise λ and K above 0 (λ = 0, K = 0)"),
            ["λ", "K"]
        );
        assert_eq!(gains_named("raise Kd_att (Kd_att = 5)"), ["Kd_att"]);
        assert!(gains_named("every pole inside the unit circle").is_empty());
    }
}
