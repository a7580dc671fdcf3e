//! The right-hand panel: the seeds' four plots over a window that follows the flight (or
//! the timeline's cursor, or spans the whole flight), and the MPC's solve times when the
//! flight has a planner.

use egui::RichText;

use crate::gui::plots::{clip_to_scale_of, plot_x_range, seed_plots, solve_time_plot, window_rows};
use crate::gui::state::AppState;

/// Rows handed to the plots at most (60 s at 2 kHz); they draw at most
/// [`squat_render::overlay::MAX_PLOT_POINTS`] points per line of them.
const MAX_PLOT_ROWS: usize = 120_000;

/// The plots: the seeds' four over a rolling window, plus MPC solve times with a planner.
pub fn plots(ui: &mut egui::Ui, state: &mut AppState) {
    let log_id = egui::Id::unique("squat-plots-log");
    let comp_id = egui::Id::unique("squat-plots-components");
    let (mut log, mut comp) = ui.data(|d| {
        (
            d.get_temp::<bool>(log_id).unwrap_or(false),
            d.get_temp::<bool>(comp_id).unwrap_or(false),
        )
    });
    let has_planner = state.flight.sim.scenario().planner.is_some();
    if has_planner {
        ui.horizontal_wrapped(|ui| {
            let a = ui.selectable_value(&mut state.panels.plots_plan, false, "tracking");
            let b = ui
                .selectable_value(&mut state.panels.plots_plan, true, "plan vs limits")
                .on_hover_text("the plan showing now over its horizon: velocity, acceleration, jerk, snap (integrator) or velocity, thrust, moments (quadrotor), with the limits it keeps");
            let rects = &mut state.panels.widget_rects;
            rects.insert("plots.tracking".into(), a.rect);
            rects.insert("plots.plan".into(), b.rect);
        });
    }
    if has_planner && state.panels.plots_plan {
        plan_plots(ui, state);
        return;
    }
    // Narrow windows (960 px) leave the plots panel about 260 px: the rows wrap and the
    // slider shrinks instead of pushing the panel's content out of view.
    ui.horizontal_wrapped(|ui| {
        ui.spacing_mut().slider_width = (ui.available_width() - 170.0).clamp(40.0, 100.0);
        ui.label("window");
        ui.add(
            egui::Slider::new(&mut state.panels.plot_window_s, 1.0..=60.0)
                .suffix(" s")
                .logarithmic(true),
        );
        let mut paused = state.panels.plots_frozen_at.is_some();
        if ui.checkbox(&mut paused, "pause").changed() {
            state.panels.plots_frozen_at = paused.then(|| state.flight.sim.time());
        }
        let whole = ui
            .checkbox(&mut state.panels.plots_whole, "whole flight")
            .on_hover_text("the plots span the whole recording; off: the window follows the flight, or the timeline's cursor while scrubbing");
        state
            .panels
            .widget_rects
            .insert("plots.whole".into(), whole.rect);
    });
    ui.horizontal_wrapped(|ui| {
        let l = ui
            .checkbox(&mut log, "log errors")
            .on_hover_text("position and attitude error on a log10 scale");
        state.panels.widget_rects.insert("plots.log".into(), l.rect);
        let c = ui
            .checkbox(&mut comp, "x/y/z")
            .on_hover_text("errors per axis: x, y, z; roll, pitch, yaw");
        state
            .panels
            .widget_rects
            .insert("plots.components".into(), c.rect);
        ui.label(
            RichText::new("drag: pan · double-click: reset")
                .weak()
                .small(),
        );
    });
    ui.data_mut(|d| {
        d.insert_temp(log_id, log);
        d.insert_temp(comp_id, comp);
    });
    // The shown span: the window ending now, centred on the scrubbed instant, or the
    // whole recording ([`plot_x_range`]); its rows decimated to at most MAX_PLOT_ROWS, then
    // by min/max per bucket in the plots.
    let cursor_s = state.replay.scrub.map(|_| state.shown_time());
    let x = plot_x_range(
        state.flight.sim.time(),
        state.plot_end(),
        state.panels.plot_window_s,
        cursor_s,
        state.panels.plots_whole,
    );
    state.panels.plot_x = x;
    let (end, span) = (x[1], x[1] - x[0]);
    let mut live_cache = std::mem::take(&mut state.panels.plot_rows);
    let mut ghost_cache = std::mem::take(&mut state.panels.ghost_plot_rows);
    let all_rows = live_cache.rows(state.flight.flight_generation, state.flight.sim.telemetry());
    let rows = window_rows(all_rows, end, span + 1e-9, MAX_PLOT_ROWS);
    let stats = state.flight.sim.planner_stats();
    let n_plots = if stats.is_some() { 5.0 } else { 4.0 };
    ui.spacing_mut().item_spacing.y = 2.0;
    let pinned = state.ab.pinned.unwrap_or(0) as u64;
    let ghost_failed = state
        .ghost_run()
        .is_some_and(|r| squat_core::flight::compare::failed(&r.summary));
    let ghost_label = state.ghost_run().map(|r| r.label.clone());
    let ghost = state.ghost_run().map(|r| {
        // A run's history never changes: the pinned index and its length name it.
        let key = (pinned << 40) | r.history.samples.len() as u64;
        let s = ghost_cache.rows(key, &r.history.samples);
        let lo = s.partition_point(|x| x.t_s < end - span);
        let hi = s.partition_point(|x| x.t_s <= end).max(lo);
        &s[lo..hi]
    });
    // A reference that failed is clipped to this flight's scale (marked), not the reverse.
    let clipped = ghost
        .filter(|_| ghost_failed)
        .map(|g| clip_to_scale_of(g, &rows));
    let ghost = match &clipped {
        Some((c, _)) => Some(c.as_slice()),
        None => ghost,
    };
    if let Some(label) = ghost_label {
        let mark = if clipped.as_ref().is_some_and(|(_, c)| *c) {
            " (failed: clipped to B's scale)"
        } else {
            ""
        };
        let l = ui.label(
            RichText::new(format!("solid: B, this flight · muted: A, {label}{mark}")).small(),
        );
        state
            .panels
            .widget_rects
            .insert("plots.legend".into(), l.rect);
        if !mark.is_empty() {
            state
                .panels
                .widget_rects
                .insert("plots.clipped".into(), l.rect);
        }
    }
    let h = ((ui.available_height() - n_plots * 20.0 - 18.0) / n_plots).max(40.0);
    let extras = squat_render::overlay::PlotExtras {
        ghost,
        labels: None,
        cursor_s,
    };
    let rects = seed_plots(ui, &rows, x, h, log, comp, &extras);
    drop(rows);
    state.panels.plot_rows = live_cache;
    state.panels.ghost_plot_rows = ghost_cache;
    for (name, r) in ["pos", "att", "moment", "thrust"].iter().zip(rects) {
        state.panels.widget_rects.insert(format!("plot.{name}"), r);
    }
    let stats = state.flight.sim.planner_stats();
    if let Some(stats) = stats {
        let budget_ms = state
            .flight
            .sim
            .scenario()
            .planner
            .as_ref()
            .map_or(0.0, |p| p.solve_budget_s * 1e3);
        solve_time_plot(ui, &stats.solve_t_s, &stats.solve_ms, budget_ms, x, h);
    }
}

/// The plan showing at the shown instant against its limits
/// ([`squat_render::overlay::plan_limit_plots`]), in the GUI's plot style, filling the
/// column's height.
fn plan_plots(ui: &mut egui::Ui, state: &mut AppState) {
    let Some(profile) = state.shown_plan_profile() else {
        ui.label(RichText::new("no plan yet: the planner has not solved its first plan").weak());
        return;
    };
    ui.spacing_mut().item_spacing.y = 2.0;
    let n = squat_render::overlay::plan_limit_plot_count(&profile) as f32;
    let h = ((ui.available_height() - n * 20.0 - 40.0) / n).max(40.0);
    let style = squat_render::overlay::PlotStyle {
        id_salt: "squat-gui-plan".into(),
        x_range: None,
        ..crate::gui::plots::gui_style([0.0, 1.0], h)
    };
    for (name, r) in squat_render::overlay::plan_limit_plots(ui, &profile, &style) {
        state.panels.widget_rects.insert(format!("plot.{name}"), r);
    }
}
