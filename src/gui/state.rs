//! The GUI's plain application state: the flight (a [`LiveFlight`] on its worker
//! thread), the values being edited, the camera and the view options. No window and no
//! wgpu: every action the panel offers is a method here, so it can be driven and tested
//! headlessly.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use super::live::LiveFlight;
use super::worker::Command;
use squat_core::control::ControllerKind;
use squat_core::flight::Action;
use squat_core::scenario::{BUILTIN, PRESETS, Scenario};
use squat_core::sim::StopReason;
use squat_render::{Camera, TrailColoring};

/// Real time folded into one frame at most, s: a stall (window drag, slow frame) never
/// turns into a burst of catch-up steps.
const MAX_FRAME_DT_S: f64 = 0.1;

/// Default wall-clock budget for stepping the simulation in one frame.
pub const STEP_BUDGET: Duration = Duration::from_millis(12);

/// The automatic 3-D render scale goes no lower: the 3-D view is a small part of a frame's
/// cost on a software rasteriser, and below this it looks blocky.
const MIN_AUTO_RENDER_SCALE: f32 = 0.7;

/// Allowed time-scale range (× real time).
pub const TIME_SCALE_RANGE: (f64, f64) = (0.1, 10.0);

/// Where a scenario of the picker comes from.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ScenarioSource {
    /// Built into the binary, by name ([`BUILTIN`]).
    Builtin(String),
    /// A TOML file.
    File(PathBuf),
}

impl ScenarioSource {
    /// What the picker shows.
    pub fn label(&self) -> String {
        match self {
            ScenarioSource::Builtin(n) => format!("{n} (built-in)"),
            ScenarioSource::File(p) => p.display().to_string(),
        }
    }

    /// Load it (no overrides).
    pub fn load(&self) -> Result<Scenario, String> {
        match self {
            ScenarioSource::Builtin(n) => Scenario::builtin(n, &[]),
            ScenarioSource::File(p) => Scenario::load(p, &[]),
        }
        .map_err(|e| e.to_string())
    }
}

/// The scenarios the picker offers: every built-in, then every `*.toml` in `dir` (sorted)
/// when that folder exists.
pub fn scenario_catalog(dir: &Path) -> Vec<ScenarioSource> {
    let mut list: Vec<ScenarioSource> = BUILTIN
        .iter()
        .map(|(n, _)| ScenarioSource::Builtin(n.to_string()))
        .collect();
    if let Ok(entries) = std::fs::read_dir(dir) {
        let mut files: Vec<PathBuf> = entries
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.is_file() && p.extension().is_some_and(|x| x == "toml"))
            .collect();
        files.sort();
        list.extend(files.into_iter().map(ScenarioSource::File));
    }
    list
}

/// A status line shown under the panel.
#[derive(Clone, Debug, PartialEq)]
pub struct Status {
    /// The text.
    pub text: String,
    /// Whether it reports a failure.
    pub is_error: bool,
}

/// Frame intervals left out of [`FrameStats::mean_ms`]: start-up (shader compilation,
/// first uploads) makes the first frames slow.
pub const WARMUP_FRAMES: u64 = 5;

/// Frame timing, for the HUD and the benchmark printout (constant memory however long it runs).
#[derive(Clone, Debug, Default)]
pub struct FrameStats {
    last: Option<Instant>,
    /// Smoothed frame time, ms.
    pub frame_ms: f64,
    /// Frames drawn.
    pub frames: u64,
    sum_ms: f64,
    counted: u64,
    max_ms: f64,
    /// Counts of the counted frame intervals by 0.1 ms bin (the last bin holds all longer
    /// ones): percentiles in constant memory.
    histogram: Vec<u32>,
}

/// Bins of [`FrameStats`]' histogram: 0.1 ms each, up to 1 s.
const HISTOGRAM_BINS: usize = 10_000;

impl FrameStats {
    /// Record the start of a frame; returns the real time since the previous frame, s
    /// (0 for the first).
    pub fn tick(&mut self, now: Instant) -> f64 {
        self.frames += 1;
        let dt = self.last.map_or(0.0, |l| (now - l).as_secs_f64());
        self.last = Some(now);
        if self.frames > 1 {
            let ms = dt * 1e3;
            // Interval k ends frame k + 1; the first WARMUP_FRAMES intervals are skipped.
            if self.frames > WARMUP_FRAMES + 1 {
                self.sum_ms += ms;
                self.counted += 1;
                self.max_ms = self.max_ms.max(ms);
                if self.histogram.is_empty() {
                    self.histogram = vec![0; HISTOGRAM_BINS];
                }
                let bin = ((ms * 10.0) as usize).min(HISTOGRAM_BINS - 1);
                self.histogram[bin] += 1;
            }
            self.frame_ms = if self.frame_ms == 0.0 {
                ms
            } else {
                self.frame_ms * 0.9 + ms * 0.1
            };
        }
        dt
    }

    /// Frames per second from the smoothed frame time.
    pub fn fps(&self) -> f64 {
        if self.frame_ms > 0.0 {
            1e3 / self.frame_ms
        } else {
            0.0
        }
    }

    /// Mean frame interval after the first [`WARMUP_FRAMES`] intervals, ms.
    pub fn mean_ms(&self) -> Option<f64> {
        (self.counted > 0).then(|| self.sum_ms / self.counted as f64)
    }

    /// Longest frame interval after the warm-up, ms.
    pub fn max_ms(&self) -> Option<f64> {
        (self.counted > 0).then_some(self.max_ms)
    }

    /// Frame interval not exceeded by a fraction `q` of the intervals after the warm-up
    /// (nearest 0.1 ms bin, upper edge; capped by the longest), ms.
    pub fn quantile_ms(&self, q: f64) -> Option<f64> {
        if self.counted == 0 {
            return None;
        }
        let want = ((q.clamp(0.0, 1.0) * self.counted as f64).ceil() as u64).max(1);
        let mut seen = 0u64;
        for (i, n) in self.histogram.iter().enumerate() {
            seen += u64::from(*n);
            if seen >= want {
                return Some(((i + 1) as f64 * 0.1).min(self.max_ms));
            }
        }
        Some(self.max_ms)
    }
}

/// A camera looking down at the centre of `s`'s world from the −y side, far enough that the
/// whole box fits a view of aspect `aspect` (width / height) both ways.
pub fn home_camera(s: &Scenario, aspect: f64) -> Camera {
    let w = s.world();
    let mut c = Camera::framing(&w.bounds_min, &w.bounds_max);
    // From the −y side, a little to −x, fairly high: tall obstacles hide less of the path.
    c.yaw = -1.9;
    c.pitch = 1.0;
    let aspect = if aspect.is_finite() && aspect > 0.05 {
        aspect
    } else {
        1.0
    };
    let radius = ((w.bounds_max - w.bounds_min) * 0.5).norm().max(0.5);
    let half_fov_x = (aspect * (c.fov_y * 0.5).tan()).atan();
    c.distance = c.distance.max(radius / half_fov_x.sin() * 0.95);
    c
}

/// The whole application state.
pub struct AppState {
    /// Scenarios the picker offers.
    pub catalog: Vec<ScenarioSource>,
    /// Index of the catalog entry in use, if the scenario came from it.
    pub selected: Option<usize>,
    /// The path typed into "open file".
    pub open_path: String,
    /// The path typed into "save as".
    pub save_path: String,
    /// The path typed into "save session" (a storyboard).
    pub session_path: String,
    /// The scenario as loaded (what "reset to scenario values" restores).
    pub loaded: Scenario,
    /// The scenario with the panel's live edits (gains, disturbances); the flight restarts
    /// from it on reset, and "save as" writes it.
    pub edited: Scenario,
    /// The flight, flying on its worker thread.
    pub sim: LiveFlight,
    /// Let the worker fly paced by real time (the interactive window); otherwise every
    /// [`Self::advance`] asks it for a whole number of controller periods (tests and
    /// screenshot mode, reproducible).
    pub paced: bool,
    /// Sim time the unpaced flight has been asked to reach, s.
    target_s: f64,
    /// Play state and speed last sent to a paced worker.
    sent_play: Option<(bool, f64)>,
    /// The recorded step shown instead of the live flight (scrubbing); `None`: live.
    pub scrub: Option<u64>,
    /// Replaying the recording at this speed (× real time, negative: backwards).
    pub replay: Option<f64>,
    /// Speed the replay buttons use.
    pub replay_speed: f64,
    replay_pos_s: f64,
    /// Earlier runs (at most [`super::compare::MAX_RUNS`]), oldest first.
    pub runs: Vec<super::compare::RunRecord>,
    /// The run pinned as the reference A, by index in [`Self::runs`].
    pub pinned: Option<usize>,
    runs_made: usize,
    /// A storyboard being played, and the act flying.
    pub story: Option<(squat_core::flight::storyboard::Storyboard, usize)>,
    story_events_shown: usize,
    /// Playback seconds the current act has held its last picture (its `hold`), s.
    story_hold_s: f64,
    /// Playback of the act flying (its pauses, slow motion and camera), as in
    /// `squat render STORYBOARD`; `None` outside a storyboard or once its flight restarts.
    pub director: Option<squat_core::flight::storyboard::Director>,
    /// The storyboard drives the camera (until the user drags or zooms the view).
    pub story_camera: bool,
    /// Whether sim time advances.
    pub playing: bool,
    /// Sim seconds per real second, within [`TIME_SCALE_RANGE`].
    pub time_scale: f64,
    /// Wall-clock time [`Self::advance`] may spend stepping per call ([`STEP_BUDGET`]).
    pub step_budget: Duration,
    accumulator_s: f64,
    /// The 3-D view's camera.
    pub camera: Camera,
    /// Keep the camera's target on the drone.
    pub follow: bool,
    /// Width / height of the 3-D view, updated by the panel every frame.
    pub view_aspect: f64,
    /// Backgrounds of the panels over the 3-D view, painted by its blit (see
    /// [`super::viewport::Backdrops`]); refilled every frame.
    pub backdrops: super::viewport::Backdrops,
    /// The live flight's telemetry as plot rows, kept between frames.
    pub plot_rows: super::plots::PlotRowCache,
    /// The ghost run's telemetry as plot rows, kept between frames.
    pub ghost_plot_rows: super::plots::PlotRowCache,
    /// Set when the camera should frame the whole world again at the next frame (after
    /// the layout has given the view its aspect).
    pub reframe: bool,
    /// Trail colouring.
    pub trail: TrailColoring,
    /// Draw obstacles translucent.
    pub see_through: bool,
    /// Resolution of the 3-D view relative to the window's pixels, in (0.25, 1].
    pub render_scale: f32,
    /// Lower the render scale by itself when frames are slow.
    pub auto_render_scale: bool,
    /// Rolling plot window, s.
    pub plot_window_s: f64,
    /// Frozen plot end time while the plots are paused.
    pub plots_frozen_at: Option<f64>,
    /// Counts flight restarts and scenario changes (the host drops its caches on a change).
    pub flight_generation: u64,
    /// Last status message.
    pub status: Option<Status>,
    /// Frame timing.
    pub frames: FrameStats,
    /// Text of the numeric entry fields while being edited, by field key.
    pub field_text: BTreeMap<String, String>,
    /// Where the last frame placed named widgets (for automation and tests), in points.
    pub widget_rects: BTreeMap<String, egui::Rect>,
    /// What the timeline marker under the pointer said in the last frame (its hover text).
    pub timeline_hover: Option<String>,
    /// Values were changed after the flight had ended (the panel offers "fly again").
    pub changed_after_flight: bool,
    /// Show the Loops panel (poles, verdict, step response) over the 3-D view.
    pub show_loops: bool,
    /// Display scale of the vehicle model.
    pub vehicle_scale: squat_render::VehicleScale,
    /// Draw the collision sphere.
    pub show_collision_sphere: bool,
    /// The "Sweep" panel (its background flights).
    pub sweep: super::sweep_panel::SweepPanel,
    applied: Applied,
}

/// The `KEY=VALUE` lines that turn the values of `a` into those of `b`.
fn live_lines(a: &Applied, b: &Applied) -> Vec<String> {
    let mut out = Vec::new();
    let (ca, cb) = (&a.controller, &b.controller);
    if ca.kind != cb.kind {
        let k = match cb.kind {
            ControllerKind::Pd => "pd",
            ControllerKind::Sliding => "sliding",
        };
        out.push(format!("controller.kind=\"{k}\""));
    }
    for (name, x, y) in [
        ("kp", ca.kp, cb.kp),
        ("kd", ca.kd, cb.kd),
        ("ki", ca.ki, cb.ki),
        ("kp_att", ca.kp_att, cb.kp_att),
        ("kd_att", ca.kd_att, cb.kd_att),
        ("lambda", ca.lambda, cb.lambda),
        ("k", ca.k, cb.k),
        ("integral_limit", ca.integral_limit, cb.integral_limit),
    ] {
        if x.to_bits() != y.to_bits() {
            out.push(format!("controller.{name}={y:?}"));
        }
    }
    if ca.feedforward != cb.feedforward {
        out.push(format!("controller.feedforward={}", cb.feedforward));
    }
    if a.model_error.to_bits() != b.model_error.to_bits() {
        out.push(format!("sim.model_error={:?}", b.model_error));
    }
    if a.wind != b.wind {
        let w = b.wind;
        out.push(format!("sim.wind=[{:?}, {:?}, {:?}]", w[0], w[1], w[2]));
    }
    out
}

/// What was last pushed into the simulation, to push only changes.
#[derive(Clone, Debug, PartialEq)]
struct Applied {
    controller: squat_core::scenario::ControllerConfig,
    model_error: f64,
    wind: [f64; 3],
}

impl Applied {
    fn of(s: &Scenario) -> Self {
        Self {
            controller: s.controller.clone(),
            model_error: s.sim.model_error,
            wind: s.sim.wind,
        }
    }
}

impl AppState {
    /// State flying `scenario`, with the picker listing the built-ins and `scenario_dir`.
    pub fn new(scenario: Scenario, scenario_dir: &Path) -> Result<Self, String> {
        let sim = LiveFlight::new(&scenario).map_err(|e| e.to_string())?;
        let mut catalog = scenario_catalog(scenario_dir);
        // Scenarios of the current folder too (what "Save as scenario" writes by default).
        for src in scenario_catalog(Path::new(".")) {
            if !catalog.contains(&src) {
                catalog.push(src);
            }
        }
        let selected = catalog.iter().position(|c| match c {
            ScenarioSource::Builtin(n) => *n == scenario.origin,
            ScenarioSource::File(p) => p.display().to_string() == scenario.origin,
        });
        let camera = home_camera(&scenario, 16.0 / 9.0);
        Ok(Self {
            catalog,
            selected,
            open_path: String::new(),
            save_path: "my_scenario.toml".into(),
            sweep: Default::default(),
            session_path: "session.toml".into(),
            applied: Applied::of(&scenario),
            loaded: scenario.clone(),
            edited: scenario,
            sim,
            paced: false,
            target_s: 0.0,
            sent_play: None,
            scrub: None,
            replay: None,
            replay_speed: 1.0,
            replay_pos_s: 0.0,
            runs: Vec::new(),
            pinned: None,
            runs_made: 0,
            story: None,
            story_events_shown: 0,
            story_hold_s: 0.0,
            director: None,
            story_camera: false,
            playing: true,
            time_scale: 1.0,
            step_budget: STEP_BUDGET,
            accumulator_s: 0.0,
            camera,
            follow: false,
            view_aspect: 16.0 / 9.0,
            reframe: true,
            trail: TrailColoring::Speed,
            see_through: false,
            render_scale: 1.0,
            auto_render_scale: true,
            plot_window_s: 10.0,
            plots_frozen_at: None,
            flight_generation: 0,
            status: None,
            frames: FrameStats::default(),
            field_text: BTreeMap::new(),
            widget_rects: BTreeMap::new(),
            backdrops: Default::default(),
            plot_rows: Default::default(),
            ghost_plot_rows: Default::default(),
            timeline_hover: None,
            changed_after_flight: false,
            show_loops: true,
            vehicle_scale: squat_render::VehicleScale::Auto,
            show_collision_sphere: false,
        })
    }

    /// Report a message in the status line.
    pub fn say(&mut self, text: impl Into<String>, is_error: bool) {
        self.status = Some(Status {
            text: text.into(),
            is_error,
        });
    }

    /// Advance the flight by `real_dt_s` seconds of real time × the time scale.
    ///
    /// Paced ([`Self::paced`]): the worker flies by real time on its own; this only moves
    /// what it recorded into the view. Unpaced: the flight is asked for whole controller
    /// periods (the remainder carries over; at most `MAX_FRAME_DT_S` of real time per
    /// call) and waited for at most [`Self::step_budget`] — a slow solve makes the view
    /// lag, never the frame. Returns the steps that arrived.
    pub fn advance(&mut self, real_dt_s: f64) -> usize {
        self.apply_live();
        self.advance_replay(real_dt_s);
        self.story_step(real_dt_s);
        if self.story_holding() {
            // The act's last picture stays for its `hold`, as in `squat render`.
            if self.paced && self.sent_play != Some((false, self.time_scale)) {
                self.sim.send(Command::Play(false));
                self.sent_play = Some((false, self.time_scale));
            }
            return self.sim.sync();
        }
        if self.director.as_ref().is_some_and(|d| d.at_end()) {
            // Past the act's end (the last act): the flight flies on as any other.
            self.director = None;
        }
        if self.director.is_some() {
            return self.advance_directed(real_dt_s);
        }
        if self.paced {
            let want = (self.playing && !self.sim.is_finished(), self.time_scale);
            if self.sent_play != Some(want) {
                self.sim.send(Command::Speed(want.1));
                self.sim.send(Command::Play(want.0));
                self.sent_play = Some(want);
            }
            return self.sim.sync();
        }
        if !self.playing || self.sim.is_finished() {
            self.accumulator_s = 0.0;
            return self.sim.sync();
        }
        let dt = if real_dt_s.is_finite() {
            real_dt_s.clamp(0.0, MAX_FRAME_DT_S)
        } else {
            0.0
        };
        self.accumulator_s += dt * self.time_scale;
        let period = self.sim.period();
        let n = (self.accumulator_s / period + 1e-9).floor();
        if n >= 1.0 {
            self.accumulator_s -= n * period;
            let base = self.target_s.max(self.sim.time());
            self.target_s = base + n * period;
            self.sim.send(Command::RunUntil(self.target_s));
        }
        let before = self.sim.telemetry().len();
        self.sim.wait_idle(self.step_budget);
        if self.sim.is_finished() {
            self.accumulator_s = 0.0;
        }
        self.sim.telemetry().len() - before
    }

    /// [`Self::advance`] while a storyboard act plays: its [`Director`] turns real time ×
    /// the time scale into sim time (held through pauses, stretched by slow motion) and the
    /// worker is asked for exactly that time, paced or not.
    ///
    /// [`Director`]: squat_core::flight::storyboard::Director
    fn advance_directed(&mut self, real_dt_s: f64) -> usize {
        if self.paced && self.sent_play != Some((false, self.time_scale)) {
            // The director paces the flight, not the worker's clock.
            self.sim.send(Command::Play(false));
            self.sent_play = Some((false, self.time_scale));
        }
        if self.playing
            && !self.sim.is_finished()
            && let Some(d) = &mut self.director
        {
            let dt = if real_dt_s.is_finite() {
                real_dt_s.clamp(0.0, MAX_FRAME_DT_S)
            } else {
                0.0
            };
            let t = d.advance(dt * self.time_scale);
            if t > self.target_s {
                self.target_s = t;
                self.sim.send(Command::RunUntil(t));
            }
        }
        if self.paced {
            return self.sim.sync();
        }
        let before = self.sim.telemetry().len();
        self.sim.wait_idle(self.step_budget);
        self.sim.telemetry().len() - before
    }

    /// The storyboard's camera mode at the shown time, while it drives the camera.
    pub fn story_camera_mode(&self) -> Option<squat_core::flight::CameraMode> {
        if !self.story_camera {
            return None;
        }
        Some(self.director.as_ref()?.camera_at(self.shown_time()).0)
    }

    /// The camera the storyboard asks for at the shown time (orbit, follow or fixed view,
    /// then its zoom), framed for the view's aspect, as `squat render STORYBOARD` places it;
    /// `None` when no storyboard drives the camera.
    pub fn directed_camera(&self) -> Option<Camera> {
        if !self.story_camera {
            return None;
        }
        let (mode, zoom) = self.director.as_ref()?.camera_at(self.shown_time());
        let fr = self.shown_frame();
        let base = home_camera(&self.edited, self.view_aspect);
        let mut c = squat_render::camera_for(
            &base,
            mode,
            fr.world,
            &fr.state.p,
            fr.telemetry,
            fr.t_s,
            None,
        );
        c.zoom(1.0 / zoom);
        Some(c)
    }

    /// Wait (at most `budget`) until the flight has reached every time asked of it.
    pub fn settle(&mut self, budget: Duration) -> bool {
        self.sim.wait_idle(budget)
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
        self.keep_run();
        self.sim = sim;
        self.director = None;
        self.story_camera = false;
        self.scrub = None;
        self.replay = None;
        self.target_s = 0.0;
        self.sent_play = None;
        self.accumulator_s = 0.0;
    }

    /// Put the current run into the run history (if it flew at all).
    fn keep_run(&mut self) {
        self.sim.sync();
        if self.sim.telemetry().is_empty() {
            return;
        }
        self.runs_made += 1;
        let h = self.sim.history();
        let changes = h
            .events
            .iter()
            .filter(|e| e.action.changes_flight())
            .count();
        let c = &self.sim.scenario().controller;
        let label = format!(
            "run {}: {} (Kp {}, Kd {}, λ {}, K {}){} {:.1} s",
            self.runs_made,
            self.sim.scenario().name,
            c.kp,
            c.kd,
            c.lambda,
            c.k,
            if changes > 0 {
                format!(", {changes} changes,")
            } else {
                ",".into()
            },
            self.sim.time()
        );
        self.runs.push(super::compare::RunRecord {
            label,
            history: h.clone(),
            summary: self.sim.summary().clone(),
        });
        if self.runs.len() > super::compare::MAX_RUNS {
            self.runs.remove(0);
            self.pinned = self.pinned.and_then(|p| p.checked_sub(1));
        }
    }

    /// Fly `scenario` headlessly to its end and keep it as the pinned reference run A.
    pub fn add_reference_run(&mut self, scenario: &Scenario, label: &str) -> Result<(), String> {
        let (history, summary) =
            squat_core::flight::fly(squat_core::flight::Flight::new(scenario.clone()))
                .map_err(|e| e.to_string())?;
        self.runs.push(super::compare::RunRecord {
            label: format!("reference: {label}"),
            history,
            summary,
        });
        self.pinned = Some(self.runs.len() - 1);
        Ok(())
    }

    /// The pinned reference run A, if any.
    pub fn pinned_run(&self) -> Option<&super::compare::RunRecord> {
        self.pinned.and_then(|i| self.runs.get(i))
    }

    /// The pinned run, when it flew the same scenario as this flight (so its ghost and
    /// plot lines are drawn at the same sim time).
    pub fn ghost_run(&self) -> Option<&super::compare::RunRecord> {
        self.pinned_run()
            .filter(|r| r.history.scenario.name == self.sim.scenario().name)
    }

    /// Sim time shown: the scrubbed instant, or the live one.
    pub fn shown_time(&self) -> f64 {
        self.scrub
            .map_or_else(|| self.sim.time(), |n| n as f64 * self.sim.period())
    }

    /// What the view shows: the recorded instant being scrubbed, or the live flight.
    pub fn shown_frame(&self) -> squat_core::flight::Frame<'_> {
        match self.scrub {
            Some(n) => self.sim.history().frame_at_step(n),
            None => self.sim.frame(),
        }
    }

    /// Show the recorded flight at step `n` (clamped to the record).
    pub fn scrub_to_step(&mut self, n: u64) {
        self.scrub = Some(n.min(self.sim.history().steps()));
        self.replay = None;
    }

    /// Show the recorded flight at sim time `t_s`.
    pub fn scrub_to_time(&mut self, t_s: f64) {
        let n = self.sim.history().step_at(t_s);
        self.scrub_to_step(n);
    }

    /// Move the scrubbed instant by `steps` controller steps (from the live end when live).
    pub fn scrub_by(&mut self, steps: i64) {
        let now = self.scrub.unwrap_or_else(|| self.sim.history().steps());
        let n = (now as i64 + steps).max(0) as u64;
        self.scrub_to_step(n);
    }

    /// Back to the live flight.
    pub fn go_live(&mut self) {
        self.scrub = None;
        self.replay = None;
    }

    /// Replay the recording from the shown instant at `speed` × real time (negative:
    /// backwards), without re-simulating.
    pub fn start_replay(&mut self, speed: f64) {
        if !speed.is_finite() || speed == 0.0 {
            return;
        }
        let from = self.scrub.unwrap_or(0);
        self.scrub = Some(from);
        self.replay_pos_s = from as f64 * self.sim.period();
        self.replay = Some(speed);
    }

    fn advance_replay(&mut self, real_dt_s: f64) {
        let Some(speed) = self.replay else {
            return;
        };
        let dt = if real_dt_s.is_finite() {
            real_dt_s.clamp(0.0, MAX_FRAME_DT_S)
        } else {
            0.0
        };
        let end = self.sim.time();
        self.replay_pos_s = (self.replay_pos_s + speed * dt).clamp(0.0, end);
        self.scrub = Some(self.sim.history().step_at(self.replay_pos_s));
        if self.replay_pos_s <= 0.0 || self.replay_pos_s >= end {
            self.replay = None;
        }
    }

    /// "Fly from here": restart from the scrubbed instant with the values now in the
    /// panel (from the latest snapshot at or before it, re-simulated exactly up to there,
    /// bit for bit as from t = 0); the old flight stays in the
    /// run history.
    pub fn fly_from_here(&mut self) {
        let Some(step) = self.scrub else {
            self.say("scrub to a time first", true);
            return;
        };
        let old = self.sim.flight();
        let then = Applied::of(&old.scenario_at(step));
        let lines = live_lines(&then, &Applied::of(&self.edited));
        let changes = if lines.is_empty() {
            Vec::new()
        } else {
            vec![Action::Set(lines)]
        };
        // From the latest snapshot at or before the step: only the rest is re-simulated.
        let t = step as f64 * self.sim.period();
        match self.sim.fly_from(step, changes) {
            Ok(sim) => {
                self.restart_with(sim);
                self.flight_generation += 1;
                self.applied = Applied::of(&self.edited);
                self.sim.send(Command::RunUntil(t));
                self.target_s = t;
                self.playing = false;
                self.sim.wait_idle(self.step_budget);
                self.say(format!("flying from t = {t:.3} s"), false);
            }
            Err(e) => self.say(format!("cannot fly from here: {e}"), true),
        }
    }

    /// Play a storyboard: its first act flies now, each next one when the act ends.
    pub fn play_storyboard(
        &mut self,
        sb: squat_core::flight::storyboard::Storyboard,
    ) -> Result<(), String> {
        self.story = Some((sb, 0));
        self.start_act(0)
    }

    fn start_act(&mut self, i: usize) -> Result<(), String> {
        let Some((sb, _)) = &self.story else {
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
        self.flight_generation += 1;
        self.reframe = true;
        self.loaded = act.flight.scenario.clone();
        self.edited = act.flight.scenario.clone();
        self.applied = Applied::of(&self.edited);
        self.field_text.clear();
        self.follow = act.camera == squat_core::flight::CameraMode::Follow;
        self.director = Some(squat_core::flight::storyboard::Director::new(&act));
        self.story_camera = true;
        if let Some(b) = &act.compare {
            self.add_reference_run(b, &act.compare_label)?;
        }
        if let Some(story) = &mut self.story {
            story.1 = i;
        }
        self.story_events_shown = 0;
        self.story_hold_s = 0.0;
        self.say(format!("storyboard: {label}"), false);
        Ok(())
    }

    /// The storyboard act playing and its captions at the shown time.
    pub fn story_captions(&self) -> Vec<String> {
        let Some((sb, i)) = &self.story else {
            return Vec::new();
        };
        let Some(act) = sb.acts.get(*i) else {
            return Vec::new();
        };
        squat_core::flight::storyboard::Director::new(act)
            .captions_at(self.shown_time())
            .into_iter()
            .map(str::to_string)
            .collect()
    }

    /// Whether the next frame can differ from this one without any input: the flight
    /// flies (or the worker has steps not shown yet), a replay or a storyboard plays or
    /// holds. The window draws a frame only then or on input (egui repaints on input by
    /// itself), so a paused or finished flight costs no frames.
    pub fn needs_repaint(&self) -> bool {
        let flying = self.playing && !self.sim.is_finished();
        flying
            || self.sim.has_news()
            || self.replay.is_some()
            || (self.playing && (self.director.is_some() || self.story_holding()))
    }

    /// Whether the storyboard act playing has flown its duration (or its flight ended)
    /// and another act follows: its last picture then holds for the act's `hold` before
    /// the next act starts. The last act never holds: its flight flies on.
    pub fn story_holding(&self) -> bool {
        let Some((sb, i)) = &self.story else {
            return false;
        };
        *i + 1 < sb.acts.len()
            && (self.sim.time() >= sb.acts[*i].duration_s - 1e-9 || self.sim.is_finished())
    }

    /// Start the next act when the current one has flown its duration and held its last
    /// picture for its `hold` (playback seconds: real seconds × the time scale while
    /// playing, as the act's pauses count); show the values the act's own events have set
    /// in the panel.
    fn story_step(&mut self, real_dt_s: f64) {
        let Some((sb, i)) = &self.story else {
            return;
        };
        let i = *i;
        let act = &sb.acts[i].flight;
        let now = self.sim.history().steps();
        let passed = act
            .events
            .iter()
            .filter(|e| e.action.changes_flight() && e.step <= now)
            .count();
        if passed != self.story_events_shown {
            self.story_events_shown = passed;
            let live = act.scenario_at(now);
            self.edited.controller = live.controller.clone();
            self.edited.sim.model_error = live.sim.model_error;
            self.edited.sim.wind = live.sim.wind;
            self.applied = Applied::of(&self.edited);
            self.field_text.clear();
        }
        let hold = sb.acts[i].hold_s;
        if !self.story_holding() {
            return;
        }
        if self.playing && real_dt_s.is_finite() {
            self.story_hold_s += real_dt_s.clamp(0.0, MAX_FRAME_DT_S) * self.time_scale;
        }
        if self.story_hold_s >= hold - 1e-9
            && let Err(e) = self.start_act(i + 1)
        {
            self.say(e, true);
        }
    }

    /// Play or pause.
    pub fn toggle_play(&mut self) {
        self.playing = !self.playing;
        if !self.playing && !self.paced {
            // Hold where the flight is: drop what was asked but not flown yet.
            self.sim.send(Command::Play(false));
            self.sim.wait_idle(self.step_budget);
            self.target_s = self.sim.time();
        }
    }

    /// Pause and advance exactly one controller period.
    pub fn single_step(&mut self) {
        self.playing = false;
        self.apply_live();
        self.sim.send(Command::Step);
        self.sim.wait_idle(Duration::from_secs(10));
        self.target_s = self.sim.time();
        self.sent_play = Some((false, self.time_scale));
    }

    /// Restart the flight from the edited scenario (gains and disturbances kept).
    pub fn reset_flight(&mut self) {
        let edited = self.edited.clone();
        let gains_changed = self.sim.scenario().controller != edited.controller;
        match self.restart(&edited) {
            Ok(()) => {
                if gains_changed && !self.runs.is_empty() {
                    self.pinned = Some(self.runs.len() - 1);
                }
                self.flight_generation += 1;
                self.applied = Applied::of(&self.edited);
                self.plots_frozen_at = None;
                self.changed_after_flight = false;
            }
            Err(e) => self.say(format!("cannot restart: {e}"), true),
        }
    }

    /// Put the edited values back to the scenario's, live like a preset (the playing state
    /// is kept; planner settings apply at the next restart).
    pub fn reset_values(&mut self) {
        self.edited = self.loaded.clone();
        self.field_text.clear();
        self.apply_live();
        self.say("values reset to the scenario's", false);
    }

    /// Fly another scenario (camera re-framed, flight restarted).
    pub fn set_scenario(&mut self, scenario: Scenario) {
        match self.restart(&scenario) {
            Ok(()) => {
                self.reframe = true;
                self.flight_generation += 1;
                self.applied = Applied::of(&scenario);
                self.loaded = scenario.clone();
                self.edited = scenario;
                self.plots_frozen_at = None;
                self.field_text.clear();
                self.say(format!("loaded {}", self.loaded.origin), false);
            }
            Err(e) => self.say(e, true),
        }
    }

    /// Load the catalog entry `index`.
    pub fn select(&mut self, index: usize) {
        let Some(src) = self.catalog.get(index).cloned() else {
            return;
        };
        match src.load() {
            Ok(s) => {
                self.set_scenario(s);
                self.selected = Some(index);
            }
            Err(e) => self.say(e, true),
        }
    }

    /// Load the file (or built-in name) typed into "open file".
    pub fn open_typed_path(&mut self) {
        let path = self.open_path.trim().to_string();
        if path.is_empty() {
            self.say("type a scenario path first", true);
            return;
        }
        match Scenario::load(Path::new(&path), &[]) {
            Ok(s) => {
                self.set_scenario(s);
                self.selected = self.catalog.iter().position(|c| match c {
                    ScenarioSource::File(p) => p == Path::new(&path),
                    ScenarioSource::Builtin(n) => *n == path,
                });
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
        let sets: Vec<String> = p.sets.iter().map(|s| s.to_string()).collect();
        let result = self
            .edited
            .to_toml()
            .map_err(|e| e.to_string())
            .and_then(|text| {
                Scenario::from_toml(&text, &self.edited.origin, &sets).map_err(|e| e.to_string())
            });
        match result {
            Ok(s) => {
                // Edits not sent yet go first, so the preset applies on top of what flies.
                self.apply_live();
                if self.sim.is_finished() {
                    self.changed_after_flight = true;
                }
                self.edited.controller = s.controller;
                self.field_text.clear();
                // Recorded as the preset (its name on the timeline), not as the lines it sets.
                self.sim
                    .send(Command::Event(Action::Preset(name.to_string())));
                self.sim.set_controller_view(self.edited.controller());
                if !self.paced {
                    self.sim
                        .wait_taken(self.step_budget.max(Duration::from_millis(100)));
                }
                self.applied = Applied::of(&self.edited);
                self.say(format!("preset {name} applied"), false);
            }
            Err(e) => self.say(format!("preset {name}: {e}"), true),
        }
    }

    /// Send changed gains, controller law, model error and wind to the flight, as one
    /// event at the current step (recorded in the flight, so the session replays).
    pub fn apply_live(&mut self) {
        let now = Applied::of(&self.edited);
        if now == self.applied {
            if let Some(e) = self.sim.take_error() {
                self.say(format!("change refused: {e}"), true);
            }
            return;
        }
        if self.sim.is_finished() {
            self.changed_after_flight = true;
        }
        let lines = live_lines(&self.applied, &now);
        if !lines.is_empty() {
            self.sim.send(Command::Event(Action::Set(lines)));
            self.sim.set_controller_view(self.edited.controller());
            if !self.paced {
                self.sim
                    .wait_taken(self.step_budget.max(Duration::from_millis(100)));
            }
        }
        self.applied = now;
    }

    /// Check the edited scenario and write it as TOML to the "save as" path, atomically.
    /// The file is read back through [`Scenario::load`] before reporting success.
    pub fn save_as(&mut self) {
        let path = PathBuf::from(self.save_path.trim());
        if path.as_os_str().is_empty() {
            self.say("type a file name to save to", true);
            return;
        }
        if let Err((key, msg)) = self.edited.validate() {
            self.say(format!("not saved: {key} {msg}"), true);
            return;
        }
        let text = match self.edited.to_toml() {
            Ok(t) => t,
            Err(e) => return self.say(format!("not saved: {e}"), true),
        };
        let header = format!(
            "# Saved from the SQuAT GUI (based on {}).\n",
            self.loaded.origin
        );
        let written = squat_core::util::write_atomic(&path, |w| {
            w.write_all(header.as_bytes())?;
            w.write_all(text.as_bytes())
        });
        match written
            .map_err(|e| e.to_string())
            .and_then(|()| Scenario::load(&path, &[]).map_err(|e| e.to_string()))
        {
            Ok(_) => {
                // The picker offers what was saved.
                let src = ScenarioSource::File(path.clone());
                if !self.catalog.contains(&src) {
                    self.catalog.push(src);
                }
                self.say(format!("saved {}", path.display()), false)
            }
            Err(e) => self.say(format!("{}: {e}", path.display()), true),
        }
    }

    /// Save this flight — its scenario and every recorded change — as a storyboard at the
    /// "save session" path, with the scenario beside it (`NAME.scenario.toml`). Both are
    /// written atomically and the storyboard is read back before reporting success.
    pub fn save_session(&mut self) {
        let path = PathBuf::from(self.session_path.trim());
        if path.as_os_str().is_empty() {
            self.say("type a file name for the session", true);
            return;
        }
        self.sim.sync();
        let stem = path
            .file_stem()
            .map_or_else(|| "session".into(), |s| s.to_string_lossy().into_owned());
        let scenario_name = format!("{stem}.scenario.toml");
        let scenario_path = path.with_file_name(&scenario_name);
        let flight = self.sim.flight();
        let duration = self.sim.time().max(self.sim.period());
        let result = (|| -> Result<(), String> {
            let scenario_text = flight.scenario.to_toml().map_err(|e| e.to_string())?;
            let sb = squat_core::flight::storyboard::session_toml(
                &scenario_name,
                &flight,
                &format!("Session on {}", flight.scenario.name),
                duration,
            )?;
            squat_core::util::write_atomic(&scenario_path, |w| {
                w.write_all(b"# Scenario of a session saved from the SQuAT GUI.\n")?;
                w.write_all(scenario_text.as_bytes())
            })
            .map_err(|e| format!("{}: {e}", scenario_path.display()))?;
            squat_core::util::write_atomic(&path, |w| {
                w.write_all(
                    b"# Session saved from the SQuAT GUI: squat render or squat gui it.\n",
                )?;
                w.write_all(sb.as_bytes())
            })
            .map_err(|e| format!("{}: {e}", path.display()))?;
            squat_core::flight::storyboard::Storyboard::load(&path)
                .map(|_| ())
                .map_err(|e| e.to_string())
        })();
        match result {
            Ok(()) => self.say(format!("session saved: {}", path.display()), false),
            Err(e) => self.say(format!("session not saved: {e}"), true),
        }
    }

    /// Whether the edited planner settings differ from those the flying planner was built
    /// with (they take effect at the next restart).
    pub fn loaded_planner_differs(&self) -> bool {
        self.edited.planner != self.sim.scenario().planner
    }

    /// Set the time scale, clamped to [`TIME_SCALE_RANGE`]; non-finite values are refused.
    pub fn set_time_scale(&mut self, x: f64) {
        if x.is_finite() {
            self.time_scale = x.clamp(TIME_SCALE_RANGE.0, TIME_SCALE_RANGE.1);
        }
    }

    /// Frame the whole world again and stop following.
    pub fn reset_view(&mut self) {
        self.camera = home_camera(&self.edited, self.view_aspect);
        self.follow = false;
        self.reframe = false;
    }

    /// One line describing where the flight stands.
    pub fn flight_status(&self) -> String {
        match self.sim.stop_reason() {
            StopReason::Running if self.playing => "flying".into(),
            StopReason::Running => "paused".into(),
            StopReason::Completed => "completed".into(),
            StopReason::Diverged => "DIVERGED: press R to reset".into(),
            StopReason::NonFinite => "state became non-finite: press R to reset".into(),
            StopReason::Crashed => "CRASHED into the floor: press R to reset".into(),
            StopReason::LeftBounds => "LEFT THE WORLD BOUNDS: press R to reset".into(),
        }
    }

    /// The end of the plotted window, s: sim time, or the frozen time while paused.
    pub fn plot_end(&self) -> f64 {
        self.plots_frozen_at.unwrap_or_else(|| self.sim.time())
    }

    /// Whether the controller law is PD.
    pub fn is_pd(&self) -> bool {
        self.edited.controller.kind == ControllerKind::Pd
    }

    /// Let the frame time steer the 3-D render scale (when automatic): down by steps when
    /// frames are slower than `target_ms`, back up when well under it.
    pub fn adapt_render_scale(&mut self, target_ms: f64) {
        if !self.auto_render_scale
            || self.frames.frames < 10
            || !self.frames.frames.is_multiple_of(15)
        {
            return;
        }
        let ms = self.frames.frame_ms;
        if ms > target_ms * 1.1 {
            self.render_scale = (self.render_scale - 0.1).max(MIN_AUTO_RENDER_SCALE);
        } else if ms < target_ms * 0.6 {
            self.render_scale = (self.render_scale + 0.1).min(1.0);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_stats_skip_warmup_and_average() {
        let mut f = FrameStats::default();
        let t0 = Instant::now();
        assert_eq!(f.tick(t0), 0.0);
        // Five slow warm-up intervals, then ten of 20 ms.
        let mut t = t0;
        for _ in 0..WARMUP_FRAMES {
            t += Duration::from_millis(500);
            f.tick(t);
        }
        assert_eq!(f.mean_ms(), None);
        for _ in 0..10 {
            t += Duration::from_millis(20);
            f.tick(t);
        }
        assert!((f.mean_ms().unwrap() - 20.0).abs() < 1e-9);
        assert_eq!(f.frames, 16);
        // One slow frame in 100: the max sees it, p99 of 100 intervals does not.
        for k in 0..90 {
            t += Duration::from_millis(if k == 40 { 70 } else { 20 });
            f.tick(t);
        }
        assert!((f.max_ms().unwrap() - 70.0).abs() < 1e-6);
        assert!((f.quantile_ms(0.99).unwrap() - 20.0).abs() < 0.11);
        assert!((f.quantile_ms(1.0).unwrap() - 70.0).abs() < 1e-6);
        assert!(f.fps() > 1.0);
    }
}
