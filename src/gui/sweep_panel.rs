//! The "Sweep" panel: a λ × K (or any two gains) map of the current scenario, flown in a
//! background thread (rayon across flights, on the cores the UI leaves), filling in as the
//! flights finish. Over it, the stability boundary of the linearised closed loop
//! ([`squat_core::analysis`], computed per cell in another background thread): cells whose
//! poles reach Re s ≥ 0 are hatched and the boundary between them and the stable cells is
//! drawn. Clicking a cell applies its values and restarts the flight; the current gains are
//! marked with a red cross.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

use egui::{Color32, RichText, Sense, Stroke, StrokeKind, pos2, vec2};

use squat_core::scenario::{ControllerConfig, Scenario};
use squat_study::figure::{GridAxis, HeatCell, Heatmap};
use squat_study::spec::{Grid, GridValue, Spacing};
use squat_study::sweep::{FlightRecord, StudyPlan, StudyScenario, point_stats, run_flights};

/// Gains the panel can map: (scenario key, label).
const KEYS: [(&str, &str); 6] = [
    ("controller.lambda", "λ"),
    ("controller.k", "K"),
    ("controller.kp", "Kp"),
    ("controller.kd", "Kd"),
    ("controller.kp_att", "Kp_att"),
    ("controller.kd_att", "Kd_att"),
];

/// Points per axis.
const N: usize = 12;

/// A sweep running (or done) in the background.
struct Job {
    plan: StudyPlan,
    keys: [usize; 2],
    records: Arc<Mutex<Vec<FlightRecord>>>,
    done: Arc<AtomicUsize>,
    cancel: Arc<AtomicBool>,
    /// Per cell (`ix * N + iy`): whether the linearised loop is unstable (`None`: not
    /// analysed yet, or the analysis failed); filled by a background thread.
    unstable: Arc<Mutex<Vec<Option<bool>>>>,
}

/// Whether the linearised closed loop (hover, the scenario's vehicle) of every cell of
/// `gx` × `gy` is unstable (`ix * ny + iy`; `None` where the cell's scenario or analysis
/// fails). Stops early, leaving `None`s, when `cancel` turns true.
fn stability_cells(
    study: &StudyScenario,
    gx: &Grid,
    gy: &Grid,
    cancel: &dyn Fn() -> bool,
    mut each: impl FnMut(usize, Option<bool>),
) {
    for (ix, vx) in gx.values.iter().enumerate() {
        for (iy, vy) in gy.values.iter().enumerate() {
            if cancel() {
                return;
            }
            let sets = [
                format!("{}={}", gx.key, vx.text),
                format!("{}={}", gy.key, vy.text),
            ];
            let verdict = study
                .build(&sets)
                .ok()
                .and_then(|s| squat_core::analysis::analyse_scenario(&s, None).ok())
                .map(|r| r.verdict.fails());
            each(ix * gy.values.len() + iy, verdict);
        }
    }
}

/// The edges between neighbouring cells of an `nx` × `ny` map (`ix * ny + iy`) where one
/// is unstable and the other is not: `((ix, iy), (jx, jy))` with the second cell to the
/// right of or above the first. Cells not analysed have no edges.
fn boundary_edges(
    unstable: &[Option<bool>],
    nx: usize,
    ny: usize,
) -> Vec<((usize, usize), (usize, usize))> {
    let at = |ix: usize, iy: usize| unstable.get(ix * ny + iy).copied().flatten();
    let mut edges = Vec::new();
    for ix in 0..nx {
        for iy in 0..ny {
            let Some(a) = at(ix, iy) else { continue };
            for (jx, jy) in [(ix + 1, iy), (ix, iy + 1)] {
                if jx < nx
                    && jy < ny
                    && let Some(b) = at(jx, jy)
                    && a != b
                {
                    edges.push(((ix, iy), (jx, jy)));
                }
            }
        }
    }
    edges
}

/// The panel's state.
pub struct SweepPanel {
    keys: [usize; 2],
    job: Option<Job>,
}

impl Default for SweepPanel {
    fn default() -> Self {
        Self {
            keys: [0, 1],
            job: None,
        }
    }
}

impl SweepPanel {
    /// Flights finished and flights asked for, when a sweep was started.
    pub fn progress(&self) -> Option<(usize, usize)> {
        self.job
            .as_ref()
            .map(|j| (j.done.load(Ordering::SeqCst), j.plan.flights()))
    }
}

impl Drop for SweepPanel {
    fn drop(&mut self) {
        if let Some(j) = &self.job {
            j.cancel.store(true, Ordering::SeqCst);
        }
    }
}

fn value_of(s: &Scenario, key: &str) -> f64 {
    let c = &s.controller;
    match key {
        "controller.lambda" => c.lambda,
        "controller.k" => c.k,
        "controller.kp" => c.kp,
        "controller.kd" => c.kd,
        "controller.kp_att" => c.kp_att,
        _ => c.kd_att,
    }
}

/// A log grid from a fifth to five times `v` (or 1–100 when `v` is 0).
fn grid_around(key: &str, v: f64) -> Grid {
    let (lo, hi) = if v > 0.0 {
        (v / 5.0, v * 5.0)
    } else {
        (1.0, 100.0)
    };
    let values = (0..N)
        .map(|i| {
            let x = (lo.ln() + (hi.ln() - lo.ln()) * i as f64 / (N - 1) as f64).exp();
            let x = (x * 1000.0).round() / 1000.0;
            GridValue {
                text: squat_study::spec::format_number(x),
                num: Some(x),
            }
        })
        .collect();
    Grid {
        key: key.to_string(),
        values,
        spacing: Spacing::Log,
    }
}

/// What the panel asks of the application, in the order it asked.
#[derive(Clone, Debug, PartialEq)]
pub enum SweepAction {
    /// Report a failure in the status line.
    Error(String),
    /// Fly a clicked cell: take its controller and restart the flight.
    Apply {
        /// The edited controller with the cell's values.
        controller: ControllerConfig,
        /// The cell's `KEY=VALUE` lines, joined by spaces (for the status line).
        sets: String,
    },
}

/// Draw the panel for the scenario being edited (`edited`); named widgets go into
/// `widget_rects` (`sweep.start`, `sweep.map`). Returns what the application should do.
pub fn show(
    ui: &mut egui::Ui,
    panel: &mut SweepPanel,
    edited: &Scenario,
    widget_rects: &mut BTreeMap<String, egui::Rect>,
) -> Vec<SweepAction> {
    let mut actions = Vec::new();
    key_pickers(ui, panel);
    let running = panel
        .job
        .as_ref()
        .is_some_and(|j| j.done.load(Ordering::SeqCst) < j.plan.flights());
    let (start_rect, error) = controls(ui, panel, edited, running);
    if let Some(e) = error {
        actions.push(SweepAction::Error(e));
    }
    if let Some(r) = start_rect {
        widget_rects.insert("sweep.start".into(), r);
    }
    let Some(job) = &panel.job else {
        ui.label("maps RMS error over two gains; click a cell to fly it");
        return actions;
    };
    let mut records: Vec<FlightRecord> = job.records.lock().map(|v| v.clone()).unwrap_or_default();
    records.sort_by_key(|r| r.spec.flight);
    let stats = point_stats(&job.plan, &records, "rms_position_error_m");
    let (gx, gy) = (&job.plan.grids[0], &job.plan.grids[1]);
    let map = Heatmap {
        title: String::new(),
        x: GridAxis::of(gx),
        y: GridAxis::of(gy),
        cells: squat_study::figure::heat_cells(job.plan.points(), &stats),
        value_label: String::new(),
        log_color: true,
        higher_better: false,
        best: None,
        current: None,
    };
    ui.label(format!(
        "{} / {} flights; x {} , y {} (log, ×5 around)",
        job.done.load(Ordering::SeqCst),
        job.plan.flights(),
        KEYS[job.keys[0]].1,
        KEYS[job.keys[1]].1
    ));
    // Room for the y tick labels on the left and the x tick labels under the map.
    let (left_m, bottom_m) = (34.0, 16.0);
    // Within the visible width (the scroll bar takes some of what is available).
    let visible_w = ui
        .available_width()
        .min(ui.clip_rect().right() - ui.cursor().left());
    let side = (visible_w - left_m - 14.0).clamp(60.0, 260.0);
    let (resp, painter) = ui.allocate_painter(vec2(side + left_m, side + bottom_m), Sense::click());
    let rect = egui::Rect::from_min_size(resp.rect.min + vec2(left_m, 0.0), vec2(side, side));
    widget_rects.insert("sweep.map".into(), rect);
    let cell = side / N as f32;
    paint_cells(&painter, &map, rect, cell);
    // The linearised loop's stability: unstable cells hatched, the boundary drawn.
    let unstable: Vec<Option<bool>> = job.unstable.lock().map(|u| u.clone()).unwrap_or_default();
    paint_stability(&painter, &unstable, rect, cell);
    let analysed = unstable.iter().filter(|u| u.is_some()).count();
    painter.rect_stroke(
        rect,
        0.0,
        Stroke::new(1.0, Color32::GRAY),
        StrokeKind::Inside,
    );
    // The current gains.
    let cur = [0, 1].map(|a| value_of(edited, KEYS[job.keys[a]].0));
    if let (Some(px), Some(py)) = (map.x.position(cur[0]), map.y.position(cur[1])) {
        let p = pos2(
            rect.left() + (px as f32 + 0.5) * cell,
            rect.bottom() - (py as f32 + 0.5) * cell,
        );
        let s = Stroke::new(2.0, Color32::RED);
        painter.line_segment([p - vec2(6.0, 6.0), p + vec2(6.0, 6.0)], s);
        painter.line_segment([p - vec2(6.0, -6.0), p + vec2(6.0, -6.0)], s);
    }
    axis_ticks(ui, &painter, &map, rect, cell);
    color_bar(ui, &map, widget_rects);
    hover_readout(
        ui,
        &map,
        &job.keys,
        resp.hover_pos(),
        rect,
        cell,
        widget_rects,
    );
    ui.label(format!(
        "hatched: linearised loop unstable (a pole at Re s ≥ 0), magenta: the stability boundary{}; red ×: the current gains",
        if analysed < N * N {
            format!(" ({analysed}/{} cells analysed)", N * N)
        } else {
            String::new()
        }
    ));
    if resp.clicked()
        && let Some(pos) = resp.interact_pointer_pos().filter(|p| rect.contains(*p))
    {
        let ix = (((pos.x - rect.left()) / cell) as usize).min(N - 1);
        let iy = (((rect.bottom() - pos.y) / cell) as usize).min(N - 1);
        actions.push(fly_cell(edited, gx, gy, ix, iy));
    }
    if running || analysed < N * N {
        ui.ctx().request_repaint();
    }
    actions
}

/// The two gain pickers.
fn key_pickers(ui: &mut egui::Ui, panel: &mut SweepPanel) {
    ui.horizontal(|ui| {
        for (axis, name) in [(0, "x"), (1, "y")] {
            egui::ComboBox::from_id_salt(("squat-sweep-key", axis))
                .selected_text(format!("{name}: {}", KEYS[panel.keys[axis]].1))
                .show_ui(ui, |ui| {
                    for (i, (_, label)) in KEYS.iter().enumerate() {
                        ui.selectable_value(&mut panel.keys[axis], i, *label);
                    }
                });
        }
    });
}

/// The start (restart) and stop buttons: the start button's rect, and why a sweep could
/// not start.
fn controls(
    ui: &mut egui::Ui,
    panel: &mut SweepPanel,
    edited: &Scenario,
    running: bool,
) -> (Option<egui::Rect>, Option<String>) {
    let mut error = None;
    let start_rect = ui
        .horizontal(|ui| {
            let start = ui.add_enabled(
                panel.keys[0] != panel.keys[1],
                egui::Button::new(if running {
                    "Restart sweep"
                } else {
                    "Sweep ×5 around"
                }),
            );
            let start_rect = start.rect;
            if start.clicked() {
                if let Some(j) = panel.job.take() {
                    j.cancel.store(true, Ordering::SeqCst);
                }
                match start_job(panel.keys, edited) {
                    Ok(job) => panel.job = Some(job),
                    Err(e) => error = Some(e),
                }
            }
            if running
                && ui.button("Stop").clicked()
                && let Some(j) = &panel.job
            {
                j.cancel.store(true, Ordering::SeqCst);
            }
            Some(start_rect)
        })
        .inner;
    (start_rect, error)
}

/// Start the sweep of `keys` ×5 around `edited`'s values: the flights and the linearised
/// loop's stability of every cell, each on a thread of its own.
fn start_job(keys: [usize; 2], edited: &Scenario) -> Result<Job, String> {
    let grids = keys.map(|k| grid_around(KEYS[k].0, value_of(edited, KEYS[k].0)));
    let study = StudyScenario::from_scenario(edited)?;
    let plan = StudyPlan {
        grids: grids.to_vec(),
        varies: Vec::new(),
        samples: 1,
        seed: 0,
    };
    let job = Job {
        plan: plan.clone(),
        keys,
        records: Arc::new(Mutex::new(Vec::new())),
        done: Arc::new(AtomicUsize::new(0)),
        cancel: Arc::new(AtomicBool::new(false)),
        unstable: Arc::new(Mutex::new(vec![None; N * N])),
    };
    let (unstable, cancel) = (job.unstable.clone(), job.cancel.clone());
    let (astudy, [gx, gy]) = (study.clone(), grids.clone());
    std::thread::spawn(move || {
        let cancelled = || cancel.load(Ordering::SeqCst);
        stability_cells(&astudy, &gx, &gy, &cancelled, |i, v| {
            if let Ok(mut u) = unstable.lock() {
                u[i] = v;
            }
        });
    });
    let (records, done, cancel) = (job.records.clone(), job.done.clone(), job.cancel.clone());
    std::thread::spawn(move || {
        let cancelled = || cancel.load(Ordering::SeqCst);
        run_flights(&study, &plan, 0..plan.flights(), &cancelled, &|r| {
            if let Ok(mut v) = records.lock() {
                v.push(r.clone());
            }
            done.fetch_add(1, Ordering::SeqCst);
        });
    });
    Ok(job)
}

/// Cell `(ix, iy)` of the map drawn in `rect` (`cell` points a side), `iy` up.
fn cell_rect(rect: egui::Rect, cell: f32, ix: usize, iy: usize) -> egui::Rect {
    egui::Rect::from_min_size(
        pos2(
            rect.left() + ix as f32 * cell,
            rect.bottom() - (iy + 1) as f32 * cell,
        ),
        vec2(cell, cell),
    )
}

/// The flown cells, coloured by their value (collided ones red, failed ones crossed).
fn paint_cells(painter: &egui::Painter, map: &Heatmap, rect: egui::Rect, cell: f32) {
    let range = map.value_range();
    for ix in 0..N {
        for iy in 0..N {
            let c: &HeatCell = &map.cells[ix * N + iy];
            if c.flights == 0 {
                continue;
            }
            let color = match (c.success_rate > 0.0, c.value, range) {
                (true, Some(v), Some(r)) => {
                    let [r_, g, b] = map.color_of(v, r);
                    Color32::from_rgb(r_, g, b)
                }
                _ if c.collided => Color32::from_rgb(190, 90, 80),
                _ => Color32::from_gray(150),
            };
            let r = cell_rect(rect, cell, ix, iy);
            painter.rect_filled(r, 0.0, color);
            if c.success_rate <= 0.0 {
                let s = Stroke::new(1.0, Color32::BLACK);
                painter.line_segment([r.left_top(), r.right_bottom()], s);
                painter.line_segment([r.left_bottom(), r.right_top()], s);
            }
        }
    }
}

/// A grid point's value as a tick label: three significant digits.
fn tick_text(axis: &GridAxis, i: usize) -> String {
    match axis.values.as_ref().and_then(|v| v.get(i)) {
        Some(v) => crate::gui::ab_runs::sig3(*v),
        None => axis.ticks.get(i).cloned().unwrap_or_default(),
    }
}

/// Tick labels at the first, middle and last grid points of both axes, outside the map.
fn axis_ticks(ui: &egui::Ui, painter: &egui::Painter, map: &Heatmap, rect: egui::Rect, cell: f32) {
    let font = egui::TextStyle::Small.resolve(ui.style());
    let color = ui.visuals().text_color();
    for i in [0, N / 2, N - 1] {
        let x = rect.left() + (i as f32 + 0.5) * cell;
        painter.text(
            pos2(x, rect.bottom() + 2.0),
            egui::Align2::CENTER_TOP,
            tick_text(&map.x, i),
            font.clone(),
            color,
        );
        let y = rect.bottom() - (i as f32 + 0.5) * cell;
        painter.text(
            pos2(rect.left() - 3.0, y),
            egui::Align2::RIGHT_CENTER,
            tick_text(&map.y, i),
            font.clone(),
            color,
        );
    }
}

/// The colour scale: a bar from the best to the worst RMS error of the flights that
/// succeeded, its ends labelled in a unit prefix chosen from them.
fn color_bar(ui: &mut egui::Ui, map: &Heatmap, widget_rects: &mut BTreeMap<String, egui::Rect>) {
    let Some((lo, hi)) = map.value_range() else {
        ui.label(RichText::new("colour: RMS position error (no flight has succeeded yet)").small());
        return;
    };
    let (k, prefix) = squat_render::overlay::si_prefix(hi.abs());
    let unit = format!("{prefix}m");
    ui.horizontal(|ui| {
        let f = |v: f64| crate::gui::ab_runs::sig3(v * k);
        ui.label(RichText::new(f(lo)).small());
        let (r, painter) = ui.allocate_painter(vec2(120.0, 10.0), Sense::hover());
        let n = 24;
        for i in 0..n {
            let t = (i as f64 + 0.5) / n as f64;
            let v = if map.log_color && lo > 0.0 {
                lo * (hi / lo).powf(t)
            } else {
                lo + (hi - lo) * t
            };
            let [cr, cg, cb] = map.color_of(v, (lo, hi));
            let w = r.rect.width() / n as f32;
            let cell = egui::Rect::from_min_size(
                pos2(r.rect.left() + i as f32 * w, r.rect.top()),
                vec2(w + 0.5, r.rect.height()),
            );
            painter.rect_filled(cell, 0.0, Color32::from_rgb(cr, cg, cb));
        }
        widget_rects.insert("sweep.colorbar".into(), r.rect);
        ui.label(RichText::new(format!("{} {unit}", f(hi))).small());
    });
    let scale = if map.log_color { ", log scale" } else { "" };
    ui.label(RichText::new(format!("colour: RMS position error [{unit}]{scale}")).small());
}

/// What the cell under the pointer holds: its two gains and its RMS error (or why it has
/// none). One row always, so the panel does not jump as the pointer moves.
#[allow(clippy::too_many_arguments)]
fn hover_readout(
    ui: &mut egui::Ui,
    map: &Heatmap,
    keys: &[usize; 2],
    pointer: Option<egui::Pos2>,
    rect: egui::Rect,
    cell: f32,
    widget_rects: &mut BTreeMap<String, egui::Rect>,
) {
    let text = match pointer.filter(|p| rect.contains(*p)) {
        Some(pos) => {
            let ix = (((pos.x - rect.left()) / cell) as usize).min(N - 1);
            let iy = (((rect.bottom() - pos.y) / cell) as usize).min(N - 1);
            let c: &HeatCell = &map.cells[ix * N + iy];
            let value = match (c.flights, c.value) {
                (0, _) => "not flown yet".to_string(),
                (_, Some(v)) if c.success_rate > 0.0 => {
                    format!("RMS {}", crate::gui::panel::fmt_si(v, "m"))
                }
                (_, v) => {
                    let what = if c.collided { "collided" } else { "failed" };
                    match v {
                        Some(v) => format!("{what} (RMS {})", crate::gui::panel::fmt_si(v, "m")),
                        None => what.into(),
                    }
                }
            };
            format!(
                "{} {}, {} {}: {value}",
                KEYS[keys[0]].1,
                tick_text(&map.x, ix),
                KEYS[keys[1]].1,
                tick_text(&map.y, iy)
            )
        }
        None => "hover a cell for its values".into(),
    };
    let r = ui.label(RichText::new(text).small());
    widget_rects.insert("sweep.hover".into(), r.rect);
}

/// The cells whose linearised loop is unstable, hatched, and the stability boundary.
fn paint_stability(
    painter: &egui::Painter,
    unstable: &[Option<bool>],
    rect: egui::Rect,
    cell: f32,
) {
    let hatch = Stroke::new(1.0, Color32::from_rgba_unmultiplied(255, 255, 255, 150));
    for ix in 0..N {
        for iy in 0..N {
            if unstable.get(ix * N + iy).copied().flatten() == Some(true) {
                let r = cell_rect(rect, cell, ix, iy);
                for k in 1..4 {
                    let f = k as f32 / 4.0;
                    painter.line_segment(
                        [
                            pos2(r.left(), r.bottom() - f * cell),
                            pos2(r.left() + f * cell, r.bottom()),
                        ],
                        hatch,
                    );
                    painter.line_segment(
                        [
                            pos2(r.left() + f * cell, r.top()),
                            pos2(r.right(), r.bottom() - f * cell),
                        ],
                        hatch,
                    );
                }
            }
        }
    }
    let edge = Stroke::new(2.5, Color32::from_rgb(255, 0, 200));
    for ((ix, iy), (jx, _)) in boundary_edges(unstable, N, N) {
        let r = cell_rect(rect, cell, ix, iy);
        let seg = if jx > ix {
            [r.right_top(), r.right_bottom()]
        } else {
            [r.left_top(), r.right_top()]
        };
        painter.line_segment(seg, edge);
    }
}

/// What a click on cell `(ix, iy)` asks: fly the edited scenario with its gains.
fn fly_cell(edited: &Scenario, gx: &Grid, gy: &Grid, ix: usize, iy: usize) -> SweepAction {
    let sets = [
        format!("{}={}", gx.key, gx.values[ix].text),
        format!("{}={}", gy.key, gy.values[iy].text),
    ];
    match StudyScenario::from_scenario(edited)
        .and_then(|s| s.build(&sets).map_err(|e| e.to_string()))
    {
        Ok(s) => SweepAction::Apply {
            controller: s.controller,
            sets: sets.join(" "),
        },
        Err(e) => SweepAction::Error(e),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seed_001s_gains_lie_on_the_unstable_side_of_the_boundary() {
        // Seed 001's Kp = 100, Kd = 10 with λ and K around 20: the attitude loop (poles near
        // −λ/2 and −K) no faster than the position loop (√Kp = 10 rad/s) diverges, and a
        // loop several times faster is stable (README, REFERENCE).
        let study = StudyScenario::load(
            std::path::Path::new("warehouse"),
            Some("seed001-sliding"),
            &[],
        )
        .unwrap();
        let (gx, gy) = (
            grid_around("controller.lambda", 20.0),
            grid_around("controller.k", 20.0),
        );
        let mut cells = vec![None; N * N];
        stability_cells(&study, &gx, &gy, &|| false, |i, v| cells[i] = v);
        assert!(cells.iter().all(Option::is_some), "every cell analysed");
        // Seed 001's own (20, 20) is not on the grid (its points are rounded), but the
        // cells around it are unstable and the fastest corner is stable.
        assert_eq!(cells[0], Some(true), "λ = K = 4");
        assert_eq!(cells[N * N - 1], Some(false), "λ = K = 100");
        let unstable = cells.iter().filter(|c| **c == Some(true)).count();
        assert!(
            unstable > 10 && unstable < N * N - 10,
            "{unstable} unstable cells"
        );
        // More of either gain never makes a stable cell unstable here: the boundary is a
        // staircase with the unstable side towards the origin.
        for ix in 0..N {
            for iy in 0..N {
                let u = cells[ix * N + iy].unwrap();
                if !u {
                    if ix + 1 < N {
                        assert!(!cells[(ix + 1) * N + iy].unwrap(), "({ix}, {iy}) right");
                    }
                    if iy + 1 < N {
                        assert!(!cells[ix * N + iy + 1].unwrap(), "({ix}, {iy}) up");
                    }
                }
            }
        }
        let edges = boundary_edges(&cells, N, N);
        assert!(!edges.is_empty());
        for ((ix, iy), (jx, jy)) in &edges {
            assert_ne!(cells[ix * N + iy], cells[jx * N + jy]);
            assert_eq!((jx - ix) + (jy - iy), 1, "neighbours");
        }
        // Every unstable-stable neighbour pair is an edge.
        let pairs = (0..N)
            .flat_map(|ix| (0..N).map(move |iy| (ix, iy)))
            .flat_map(|(ix, iy)| [((ix, iy), (ix + 1, iy)), ((ix, iy), (ix, iy + 1))])
            .filter(|(_, (jx, jy))| *jx < N && *jy < N)
            .filter(|((ix, iy), (jx, jy))| cells[ix * N + iy] != cells[jx * N + jy])
            .count();
        assert_eq!(edges.len(), pairs);
        // Unanalysed cells have no edges.
        assert!(boundary_edges(&[None; N * N], N, N).is_empty());
    }
}
