//! The GUI's plain application state: [`AppState`] holds each concern's part — the
//! scenario files ([`ScenarioFiles`]), the flight and how it is played ([`Playback`],
//! [`Replay`]), the A/B runs ([`AbRuns`]), a storyboard ([`Story`]), the 3-D view
//! ([`View`]), the panels' widgets ([`Panels`]) and the sweep ([`SweepPanel`]) — with the
//! scenario being edited. No window and no wgpu: every action the panel offers is a method
//! here, so it can be driven and tested headlessly.

use std::collections::BTreeMap;
use std::path::Path;
use std::time::Duration;

use super::ab_runs::{AbRuns, RunRecord};
use super::files::ScenarioFiles;
use super::live::LiveFlight;
use super::playback::{MAX_FRAME_DT_S, Playback, Replay};
use super::plots::PlotRowCache;
use super::profile::FrameStats;
use super::story::Story;
use super::sweep_panel::{SweepAction, SweepPanel};
use super::view::{View, home_camera};
use squat_core::control::ControllerKind;
use squat_core::flight::storyboard::Storyboard;
use squat_core::flight::{Action, CameraMode, Change, Frame, apply_changes};
use squat_core::scenario::{PRESETS, Scenario};
use squat_render::Camera;

/// The status line at the top of the panel.
#[derive(Clone, Debug, PartialEq)]
pub struct Status {
    /// The text.
    pub text: String,
    /// Whether it reports a failure.
    pub is_error: bool,
}

/// What the panels keep between frames: the plots' window and rows, the text of the
/// fields being edited, and where named widgets were drawn (for automation and tests).
#[derive(Clone, Debug)]
pub struct Panels {
    /// Rolling plot window, s.
    pub plot_window_s: f64,
    /// Frozen plot end time while the plots are paused.
    pub plots_frozen_at: Option<f64>,
    /// The plots span the whole flight instead of the window.
    pub plots_whole: bool,
    /// With a planner: the plots column shows the plan's states and inputs against their
    /// limits instead of the tracking plots.
    pub plots_plan: bool,
    /// The sim-time span the plots showed in the last frame, s.
    pub plot_x: [f64; 2],
    /// The live flight's telemetry as plot rows, kept between frames.
    pub plot_rows: PlotRowCache,
    /// The ghost run's telemetry as plot rows, kept between frames.
    pub ghost_plot_rows: PlotRowCache,
    /// Text of the numeric entry fields while being edited, by field key.
    pub field_text: BTreeMap<String, String>,
    /// Where the last frame placed named widgets (for automation and tests), in points.
    pub widget_rects: BTreeMap<String, egui::Rect>,
    /// What the timeline marker under the pointer said in the last frame (its hover text).
    pub timeline_hover: Option<String>,
    /// Show the Loops panel (poles, verdict, step response) over the 3-D view.
    pub show_loops: bool,
    /// The Loops panel sits in the view's top-right corner (else bottom-right), moved
    /// there when the drone came under it.
    pub loops_at_top: bool,
    /// The Loops panel's details (margins, plots, step) shown or hidden by the user;
    /// `None`: by the view's size.
    pub loops_details: Option<bool>,
}

impl Default for Panels {
    fn default() -> Self {
        Self {
            plot_window_s: 10.0,
            plots_frozen_at: None,
            plots_whole: false,
            plots_plan: false,
            plot_x: [0.0, 10.0],
            plot_rows: Default::default(),
            ghost_plot_rows: Default::default(),
            field_text: BTreeMap::new(),
            widget_rects: BTreeMap::new(),
            timeline_hover: None,
            show_loops: true,
            loops_at_top: false,
            loops_details: None,
        }
    }
}

/// The whole application state.
pub struct AppState {
    /// The picker's catalog and the typed paths.
    pub files: ScenarioFiles,
    /// The scenario as loaded (what "reset to scenario values" restores).
    pub loaded: Scenario,
    /// The scenario with the panel's live edits (gains, disturbances); the flight restarts
    /// from it on reset, and "save as" writes it.
    pub edited: Scenario,
    /// The flight, flying on its worker thread, and how it is played.
    pub flight: Playback,
    /// The recorded instant shown instead of the live flight, and its replay.
    pub replay: Replay,
    /// Earlier runs and the reference run A.
    pub ab: AbRuns,
    /// A storyboard being played.
    pub story: Story,
    /// The 3-D view's camera and options.
    pub view: View,
    /// What the panels keep between frames.
    pub panels: Panels,
    /// The "Sweep" panel (its background flights).
    pub sweep: SweepPanel,
    /// Last status message.
    pub status: Option<Status>,
    /// Frame timing.
    pub frames: FrameStats,
}

impl AppState {
    /// State flying `scenario`, with the picker listing the built-ins and `scenario_dir`.
    pub fn new(scenario: Scenario, scenario_dir: &Path) -> Result<Self, String> {
        let sim = LiveFlight::new(&scenario).map_err(|e| e.to_string())?;
        Ok(Self {
            files: ScenarioFiles::new(scenario_dir, &scenario.origin),
            flight: Playback::new(sim, &scenario),
            replay: Replay::default(),
            ab: AbRuns::default(),
            story: Story::default(),
            view: View::new(&scenario),
            panels: Panels::default(),
            sweep: Default::default(),
            status: None,
            frames: FrameStats::default(),
            loaded: scenario.clone(),
            edited: scenario,
        })
    }

    /// Report a message in the status line.
    pub fn say(&mut self, text: impl Into<String>, is_error: bool) {
        self.status = Some(Status {
            text: text.into(),
            is_error,
        });
    }

    /// Report `result` in the status line: `Ok` as a message, `Err` as a failure.
    fn report(&mut self, result: Result<String, String>) {
        match result {
            Ok(m) => self.say(m, false),
            Err(m) => self.say(m, true),
        }
    }

    /// Advance the flight by `real_dt_s` seconds of real time × the time scale: the
    /// pending edits go first, then a replay, a storyboard's hold or its director, or
    /// [`Playback::advance`] (paced or unpaced, within [`Playback::step_budget`]). Returns
    /// the steps that arrived.
    ///
    /// When the flight ends (outside a storyboard, whose acts say their own), the status
    /// line says how: a completed flight's RMS and max error, time to goal and clearance,
    /// or why it stopped.
    pub fn advance(&mut self, real_dt_s: f64) -> usize {
        let n = self.advance_flight(real_dt_s);
        if self.story.board.is_none()
            && let Some((text, failed)) = self.flight.take_end_report()
        {
            self.say(text, failed);
        }
        n
    }

    fn advance_flight(&mut self, real_dt_s: f64) -> usize {
        self.apply_live();
        self.replay.advance(real_dt_s, &self.flight.sim);
        self.story_step(real_dt_s);
        if self.story_holding() {
            // The act's last picture stays for its `hold`, as in `squat render`.
            return self.flight.hold_still();
        }
        if self.story.director.as_ref().is_some_and(|d| d.at_end()) {
            // Past the act's end (the last act): the flight flies on as any other.
            self.story.director = None;
        }
        if let Some(d) = &mut self.story.director {
            return self.flight.advance_directed(d, real_dt_s);
        }
        self.flight.advance(real_dt_s)
    }

    /// The storyboard's camera mode at the shown time, while it drives the camera.
    pub fn story_camera_mode(&self) -> Option<CameraMode> {
        Some(self.story.camera_at(self.shown_time())?.0)
    }

    /// The camera the storyboard asks for at the shown time (orbit, follow or fixed view,
    /// then its zoom), framed for the view's aspect, as `squat render STORYBOARD` places it;
    /// `None` when no storyboard drives the camera.
    pub fn directed_camera(&self) -> Option<Camera> {
        let (mode, zoom) = self.story.camera_at(self.shown_time())?;
        let fr = self.shown_frame();
        let base = home_camera(&self.edited, self.view.view_aspect);
        // The A/B ghost at the shown time, framed with the flight by the follow camera.
        let ghost = self
            .ghost_run()
            .map(|g| g.history.frame_at(self.shown_time()).state.p);
        let mut c = squat_render::camera_for(
            &base,
            mode,
            fr.world,
            &fr.state.p,
            fr.telemetry,
            fr.preview.as_ref().map_or(&[][..], |p| p.curve.as_slice()),
            ghost.as_ref(),
            fr.t_s,
            None,
        );
        c.zoom(1.0 / zoom);
        Some(c)
    }

    /// Wait (at most `budget`) until the flight has reached every time asked of it.
    pub fn settle(&mut self, budget: Duration) -> bool {
        self.flight.sim.wait_idle(budget)
    }

    /// Start a new flight of `scenario` on a fresh worker (the old one is stopped).
    fn restart(&mut self, scenario: &Scenario) -> Result<(), String> {
        self.restart_flight(squat_core::flight::Flight::new(scenario.clone()))
    }

    /// Start `flight` (its events included) on a fresh worker; the current run goes into
    /// the run history.
    fn restart_flight(&mut self, flight: squat_core::flight::Flight) -> Result<(), String> {
        let sim = LiveFlight::from_flight(flight).map_err(|e| e.to_string())?;
        self.restart_with(sim);
        Ok(())
    }

    /// Make `sim` the flight; the current one goes into the run history.
    fn restart_with(&mut self, sim: LiveFlight) {
        self.ab.keep(&mut self.flight.sim);
        self.flight.replace(sim);
        self.story.director = None;
        self.story.camera = false;
        self.replay.go_live();
    }

    /// Fly `scenario` headlessly to its end and keep it as the pinned reference run A.
    pub fn add_reference_run(&mut self, scenario: &Scenario, label: &str) -> Result<(), String> {
        self.ab.add_reference(scenario, label)
    }

    /// The pinned reference run A, if any.
    pub fn pinned_run(&self) -> Option<&RunRecord> {
        self.ab.pinned_run()
    }

    /// The pinned run, when it flew the same scenario as this flight (so its ghost and
    /// plot lines are drawn at the same sim time).
    pub fn ghost_run(&self) -> Option<&RunRecord> {
        self.ab.ghost_run(&self.flight.sim.scenario().name)
    }

    /// Sim time shown: the scrubbed instant, or the live one.
    pub fn shown_time(&self) -> f64 {
        self.replay.shown_time(&self.flight.sim)
    }

    /// What the view shows: the recorded instant being scrubbed, or the live flight.
    pub fn shown_frame(&self) -> Frame<'_> {
        self.replay.shown_frame(&self.flight.sim)
    }

    /// The plan showing at the shown instant, sampled over its horizon with the limits it
    /// keeps (`None` before a planner's first plan, or without a planner).
    pub fn shown_plan_profile(
        &self,
    ) -> Option<std::sync::Arc<squat_core::trajectory::PlanProfile>> {
        let h = self.flight.sim.history();
        let n = self.replay.scrub.unwrap_or_else(|| h.steps());
        h.plan_at_step(n).map(|r| r.preview.profile.clone())
    }

    /// Show the recorded flight at step `n` (clamped to the record).
    pub fn scrub_to_step(&mut self, n: u64) {
        self.replay.scrub_to_step(n, &self.flight.sim);
    }

    /// Show the recorded flight at sim time `t_s`.
    pub fn scrub_to_time(&mut self, t_s: f64) {
        self.replay.scrub_to_time(t_s, &self.flight.sim);
    }

    /// Move the scrubbed instant by `steps` controller steps (from the live end when live).
    pub fn scrub_by(&mut self, steps: i64) {
        self.replay.scrub_by(steps, &self.flight.sim);
    }

    /// Back to the live flight.
    pub fn go_live(&mut self) {
        self.replay.go_live();
    }

    /// Replay the recording from the shown instant at `speed` × real time (negative:
    /// backwards), without re-simulating.
    pub fn start_replay(&mut self, speed: f64) {
        self.replay.start(speed, &self.flight.sim);
    }

    /// "Fly from here": restart from the scrubbed instant with the values now in the
    /// panel (from the latest snapshot at or before it, re-simulated exactly up to there,
    /// bit for bit as from t = 0); the old flight stays in the
    /// run history.
    pub fn fly_from_here(&mut self) {
        let Some(step) = self.replay.scrub else {
            self.say("scrub to a time first", true);
            return;
        };
        let old = self.flight.sim.flight();
        let diff = Change::diff(&old.scenario_at(step), &self.edited);
        let changes = if diff.is_empty() {
            Vec::new()
        } else {
            vec![Action::Set(diff)]
        };
        // From the latest snapshot at or before the step: only the rest is re-simulated.
        let t = step as f64 * self.flight.sim.period();
        match self.flight.sim.fly_from(step, changes) {
            Ok(sim) => {
                self.restart_with(sim);
                self.flight.flight_generation += 1;
                self.flight.mark_applied(&self.edited);
                self.flight.run_until(t);
                self.flight.playing = false;
                self.flight.sim.wait_idle(self.flight.step_budget);
                self.say(format!("flying from t = {t:.3} s"), false);
            }
            Err(e) => self.say(format!("cannot fly from here: {e}"), true),
        }
    }

    /// Play a storyboard: its first act flies now, each next one when the act ends.
    pub fn play_storyboard(&mut self, sb: Storyboard) -> Result<(), String> {
        self.story.board = Some((sb, 0));
        self.start_act(0)
    }

    /// Go to act `i` of the storyboard playing (from its start), reporting a failure in
    /// the status line; nothing outside a storyboard or past its last act.
    pub fn go_to_act(&mut self, i: usize) {
        if let Err(e) = self.start_act(i) {
            self.say(e, true);
        }
    }

    /// The next act (PgDn), the previous one (PgUp; the first stays the first), or the
    /// act flying again from its start (R while a storyboard plays).
    pub fn step_act(&mut self, by: isize) {
        if let Some(i) = self.story.act() {
            self.go_to_act(i.saturating_add_signed(by));
        }
    }

    /// Fly act `i` of the storyboard (nothing when there is no such act).
    fn start_act(&mut self, i: usize) -> Result<(), String> {
        let Some((sb, _)) = &self.story.board else {
            return Ok(());
        };
        let Some(act) = sb.acts.get(i).cloned() else {
            return Ok(());
        };
        let label = if act.title.is_empty() {
            format!("act {}", i + 1)
        } else {
            act.title.clone()
        };
        self.restart_flight(act.flight.clone())?;
        self.flight.flight_generation += 1;
        self.view.reframe = true;
        self.loaded = act.flight.scenario.clone();
        self.edited = act.flight.scenario.clone();
        self.flight.mark_applied(&self.edited);
        self.panels.field_text.clear();
        self.view.follow = act.camera == CameraMode::Follow;
        self.story.direct(&act);
        if let Some(b) = &act.compare {
            self.add_reference_run(b, &act.compare_label)?;
        }
        self.story.enter_act(i);
        self.say(format!("storyboard: {label}"), false);
        Ok(())
    }

    /// The storyboard act playing and its captions at the shown time.
    pub fn story_captions(&self) -> Vec<String> {
        self.story.captions_at(self.shown_time())
    }

    /// Whether the next frame can differ from this one without any input: the flight
    /// flies (or the worker has steps not shown yet), a replay or a storyboard plays or
    /// holds. The window draws a frame only then or on input (egui repaints on input by
    /// itself), so a paused or finished flight costs no frames.
    pub fn needs_repaint(&self) -> bool {
        self.flight.flying()
            || self.flight.sim.has_news()
            || self.replay.rate.is_some()
            || (self.flight.playing && (self.story.director.is_some() || self.story_holding()))
    }

    /// Whether the storyboard act playing has flown its duration (or its flight ended)
    /// and another act follows: its last picture then holds for the act's `hold` before
    /// the next act starts. The last act never holds: its flight flies on.
    pub fn story_holding(&self) -> bool {
        self.story.holding(&self.flight.sim)
    }

    /// Start the next act when the current one has flown its duration and held its last
    /// picture for its `hold` (playback seconds: real seconds × the time scale while
    /// playing, as the act's pauses count); show the values the act's own events have set
    /// in the panel.
    fn story_step(&mut self, real_dt_s: f64) {
        let Some(i) = self.story.act() else {
            return;
        };
        if let Some(live) = self.story.new_values(self.flight.sim.history().steps()) {
            self.edited.controller = live.controller;
            self.edited.sim.model_error = live.sim.model_error;
            self.edited.sim.wind = live.sim.wind;
            self.edited.sensors = live.sensors;
            self.edited.vehicle.motor_time_constant_s = live.vehicle.motor_time_constant_s;
            self.flight.mark_applied(&self.edited);
            self.panels.field_text.clear();
        }
        if !self.story_holding() {
            return;
        }
        if self.flight.playing && real_dt_s.is_finite() {
            self.story
                .hold(real_dt_s.clamp(0.0, MAX_FRAME_DT_S) * self.flight.time_scale);
        }
        if self.story.hold_done() {
            if self.story.waits() {
                let msg = "end of the act: PgDn (or \"next >\") for the next act";
                if self.status.as_ref().is_none_or(|s| s.text != msg) {
                    self.say(msg, false);
                }
            } else if let Err(e) = self.start_act(i + 1) {
                self.say(e, true);
            }
        }
    }

    /// Play or pause.
    pub fn toggle_play(&mut self) {
        self.flight.toggle_play();
    }

    /// Pause and advance exactly one controller period.
    pub fn single_step(&mut self) {
        self.flight.playing = false;
        self.apply_live();
        self.flight.single_step();
    }

    /// Restart the flight from the edited scenario (gains and disturbances kept).
    pub fn reset_flight(&mut self) {
        let edited = self.edited.clone();
        let gains_changed = self.flight.sim.scenario().controller != edited.controller;
        match self.restart(&edited) {
            Ok(()) => {
                if gains_changed {
                    self.ab.pin_latest();
                }
                self.flight.flight_generation += 1;
                self.flight.mark_applied(&self.edited);
                self.panels.plots_frozen_at = None;
                self.flight.changed_after_flight = false;
            }
            Err(e) => self.say(format!("cannot restart: {e}"), true),
        }
    }

    /// Put the edited values back to the scenario's, live like a preset (the playing state
    /// is kept; planner settings apply at the next restart).
    pub fn reset_values(&mut self) {
        self.edited = self.loaded.clone();
        self.panels.field_text.clear();
        self.apply_live();
        self.say("values reset to the scenario's", false);
    }

    /// Fly another scenario (camera re-framed, flight restarted).
    pub fn set_scenario(&mut self, scenario: Scenario) {
        match self.restart(&scenario) {
            Ok(()) => {
                self.view.reframe = true;
                self.flight.flight_generation += 1;
                self.flight.mark_applied(&scenario);
                self.loaded = scenario.clone();
                self.edited = scenario;
                self.panels.plots_frozen_at = None;
                self.panels.field_text.clear();
                self.say(format!("loaded {}", self.loaded.origin), false);
            }
            Err(e) => self.say(e, true),
        }
    }

    /// Load the catalog entry `index`.
    pub fn select(&mut self, index: usize) {
        let Some(src) = self.files.catalog.get(index).cloned() else {
            return;
        };
        match src.load() {
            Ok(s) => {
                self.set_scenario(s);
                self.files.selected = Some(index);
            }
            Err(e) => self.say(e, true),
        }
    }

    /// Load the file (or built-in name) typed into "open file".
    pub fn open_typed_path(&mut self) {
        let path = self.files.open_path.trim().to_string();
        if path.is_empty() {
            self.say("type a scenario path first", true);
            return;
        }
        match Scenario::load(Path::new(&path), &[]) {
            Ok(s) => {
                self.set_scenario(s);
                self.files.selected = self.files.position_of(&path);
            }
            Err(e) => self.say(e.to_string(), true),
        }
    }

    /// Apply a named preset to the edited values (live, without restarting).
    pub fn apply_preset(&mut self, name: &str) {
        let Some(p) = PRESETS.iter().find(|p| p.name == name) else {
            self.say(format!("no preset named {name}"), true);
            return;
        };
        let mut s = self.edited.clone();
        let result = Change::parse_all(p.sets)
            .and_then(|changes| apply_changes(&mut s, &changes))
            .map(|()| s);
        match result {
            Ok(s) => {
                // Edits not sent yet go first, so the preset applies on top of what flies.
                self.apply_live();
                if self.flight.sim.is_finished() {
                    self.flight.changed_after_flight = true;
                }
                self.edited.controller = s.controller;
                self.panels.field_text.clear();
                // Recorded as the preset (its name on the timeline), not as the lines it sets.
                self.flight.send_preset(name, &self.edited);
                self.say(format!("preset {name} applied"), false);
            }
            Err(e) => self.say(format!("preset {name}: {e}"), true),
        }
    }

    /// Send changed gains, controller law, model error, wind, sensor noise, latency and
    /// motor time constant to the flight, as one event at the current step (recorded in the flight, so the session replays).
    pub fn apply_live(&mut self) {
        if let Some(e) = self.flight.apply_live(&self.edited) {
            self.say(e, true);
        }
    }

    /// Do what the sweep panel asked: report its failure, or fly a clicked cell (its
    /// values applied live, then the flight restarted).
    pub fn apply_sweep(&mut self, action: SweepAction) {
        match action {
            SweepAction::Error(e) => self.say(e, true),
            SweepAction::Apply { controller, sets } => {
                self.edited.controller = controller;
                self.panels.field_text.clear();
                self.apply_live();
                self.reset_flight();
                self.say(format!("sweep cell applied: {sets}"), false);
            }
        }
    }

    /// Check the edited scenario and write it as TOML to the "save as" path, atomically.
    /// The file is read back through [`Scenario::load`] before reporting success.
    pub fn save_as(&mut self) {
        let result = self.files.save_scenario(&self.edited, &self.loaded.origin);
        self.report(result);
    }

    /// Save this flight — its scenario and every recorded change — as a storyboard at the
    /// "save session" path, with the scenario beside it (`NAME.scenario.toml`). Both are
    /// written atomically and the storyboard is read back before reporting success.
    pub fn save_session(&mut self) {
        let result = self.files.save_session(&mut self.flight.sim);
        self.report(result);
    }

    /// Whether the edited planner settings differ from those the flying planner was built
    /// with (they take effect at the next restart).
    pub fn loaded_planner_differs(&self) -> bool {
        self.edited.planner != self.flight.sim.scenario().planner
    }

    /// Set the time scale, clamped to the allowed range; non-finite values are refused.
    pub fn set_time_scale(&mut self, x: f64) {
        self.flight.set_time_scale(x);
    }

    /// Frame the whole world again and stop following.
    pub fn reset_view(&mut self) {
        self.view.reset(&self.edited);
    }

    /// One line describing where the flight stands.
    pub fn flight_status(&self) -> String {
        self.flight.flight_status()
    }

    /// The end of the plotted window, s: sim time, or the frozen time while paused.
    pub fn plot_end(&self) -> f64 {
        self.panels
            .plots_frozen_at
            .unwrap_or_else(|| self.flight.sim.time())
    }

    /// Whether the controller law is PD.
    pub fn is_pd(&self) -> bool {
        self.edited.controller.kind == ControllerKind::Pd
    }

    /// Let the frame time steer the 3-D render scale (when automatic): down by steps when
    /// frames are slower than `target_ms`, back up when well under it.
    pub fn adapt_render_scale(&mut self, target_ms: f64) {
        self.view.adapt_render_scale(&self.frames, target_ms);
    }
}
