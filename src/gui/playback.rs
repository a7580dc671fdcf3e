//! The flight and how it is played: the [`LiveFlight`] on its worker thread, play and
//! pause, the time scale, the values last pushed into it ([`Playback`]), and the replay
//! of its recording ([`Replay`]).

use std::time::Duration;

use super::live::LiveFlight;
use super::worker::Command;
use squat_core::flight::storyboard::Director;
use squat_core::flight::{Action, Change, Frame};
use squat_core::scenario::Scenario;
use squat_core::sim::StopReason;

/// Real time folded into one frame at most, s: a stall (window drag, slow frame) never
/// turns into a burst of catch-up steps.
pub const MAX_FRAME_DT_S: f64 = 0.1;

/// Default wall-clock budget for stepping the simulation in one frame.
pub const STEP_BUDGET: Duration = Duration::from_millis(12);

/// Allowed time-scale range (× real time).
pub const TIME_SCALE_RANGE: (f64, f64) = (0.1, 10.0);

/// `real_dt_s` as folded into one frame: clamped to [0, [`MAX_FRAME_DT_S`]], 0 when not
/// finite.
fn frame_dt(real_dt_s: f64) -> f64 {
    if real_dt_s.is_finite() {
        real_dt_s.clamp(0.0, MAX_FRAME_DT_S)
    } else {
        0.0
    }
}

/// The flight on its worker thread and how it is played.
pub struct Playback {
    /// The flight, flying on its worker thread.
    pub sim: LiveFlight,
    /// Let the worker fly paced by real time (the interactive window); otherwise every
    /// `AppState::advance` asks it for a whole number of controller periods (tests and
    /// screenshot mode, reproducible).
    pub paced: bool,
    /// Sim time the unpaced flight has been asked to reach, s.
    target_s: f64,
    /// Play state and speed last sent to a paced worker.
    sent_play: Option<(bool, f64)>,
    /// Whether sim time advances.
    pub playing: bool,
    /// Sim seconds per real second, within [`TIME_SCALE_RANGE`].
    pub time_scale: f64,
    /// Wall-clock time one `AppState::advance` may spend stepping ([`STEP_BUDGET`]).
    pub step_budget: Duration,
    /// Sim time owed to the unpaced flight, less than a controller period, s.
    accumulator_s: f64,
    /// Counts flight restarts and scenario changes (the host drops its caches on a change).
    pub flight_generation: u64,
    /// Values were changed after the flight had ended (the panel offers "fly again").
    pub changed_after_flight: bool,
    /// The flight (by generation) whose end the status line has reported.
    end_reported: Option<u64>,
    /// The scenario whose live values were last pushed into the flight.
    applied: Scenario,
}

impl Playback {
    /// Play `sim`, flying `scenario`'s values.
    pub fn new(sim: LiveFlight, scenario: &Scenario) -> Self {
        Self {
            sim,
            paced: false,
            target_s: 0.0,
            sent_play: None,
            playing: true,
            time_scale: 1.0,
            step_budget: STEP_BUDGET,
            accumulator_s: 0.0,
            flight_generation: 0,
            changed_after_flight: false,
            applied: scenario.clone(),
            end_reported: None,
        }
    }

    /// Make `sim` the flight, from its start (the old one is dropped: keep its run first).
    pub fn replace(&mut self, sim: LiveFlight) {
        self.sim = sim;
        self.target_s = 0.0;
        self.sent_play = None;
        self.accumulator_s = 0.0;
    }

    /// Record `s`'s live values as those the flight flies (nothing is sent).
    pub fn mark_applied(&mut self, s: &Scenario) {
        self.applied.clone_from(s);
    }

    /// Send the live values of `edited` that changed (gains, controller law, model error,
    /// wind, sensor noise, latency, motor time constant) to the flight, as one event at the current step (recorded in the flight, so
    /// the session replays). Returns a change the worker refused, as a status message.
    pub fn apply_live(&mut self, edited: &Scenario) -> Option<String> {
        let changes = Change::diff(&self.applied, edited);
        if changes.is_empty() {
            return self
                .sim
                .take_error()
                .map(|e| format!("change refused: {e}"));
        }
        if self.sim.is_finished() {
            self.changed_after_flight = true;
        }
        self.sim.send(Command::Event(Action::Set(changes)));
        self.sim.set_controller_view(edited.controller());
        if !self.paced {
            self.sim
                .wait_taken(self.step_budget.max(Duration::from_millis(100)));
        }
        self.applied.clone_from(edited);
        None
    }

    /// Record the preset `name` in the flight (its name on the timeline, not the lines it
    /// sets), `edited` holding the values it gave.
    pub fn send_preset(&mut self, name: &str, edited: &Scenario) {
        self.sim
            .send(Command::Event(Action::Preset(name.to_string())));
        self.sim.set_controller_view(edited.controller());
        if !self.paced {
            self.sim
                .wait_taken(self.step_budget.max(Duration::from_millis(100)));
        }
        self.applied.clone_from(edited);
    }

    /// Ask the flight to reach sim time `t_s` (from where it is).
    pub fn run_until(&mut self, t_s: f64) {
        self.sim.send(Command::RunUntil(t_s));
        self.target_s = t_s;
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

    /// Advance exactly one controller period (paused).
    pub fn single_step(&mut self) {
        self.playing = false;
        self.sim.send(Command::Step);
        self.sim.wait_idle(Duration::from_secs(10));
        self.target_s = self.sim.time();
        self.sent_play = Some((false, self.time_scale));
    }

    /// Set the time scale, clamped to [`TIME_SCALE_RANGE`]; non-finite values are refused.
    pub fn set_time_scale(&mut self, x: f64) {
        if x.is_finite() {
            self.time_scale = x.clamp(TIME_SCALE_RANGE.0, TIME_SCALE_RANGE.1);
        }
    }

    /// Whether sim time is to advance: playing, and the flight not ended.
    pub fn flying(&self) -> bool {
        self.playing && !self.sim.is_finished()
    }

    /// Whether the flight ended and failed (crashed, touched an obstacle, diverged, left
    /// the world: [`squat_core::flight::compare::failed`]), shown in the warning colour.
    pub fn failed(&self) -> bool {
        self.sim.is_finished() && squat_core::flight::compare::failed(self.sim.summary())
    }

    /// Once per flight, when it has ended: its [`Self::flight_status`] and whether it
    /// failed (for the status line).
    pub fn take_end_report(&mut self) -> Option<(String, bool)> {
        if !self.sim.is_finished() || self.end_reported == Some(self.flight_generation) {
            return None;
        }
        self.end_reported = Some(self.flight_generation);
        Some((self.flight_status(), self.failed()))
    }

    /// Where the flight stands in a word or two ("flying", "paused", "reached the goal",
    /// "crashed", …): one line whatever happens, for the Flight section, so nothing below it
    /// moves when the flight ends; the status line gets [`Self::flight_status`].
    pub fn flight_word(&self) -> &'static str {
        match self.sim.stop_reason() {
            StopReason::Running if self.playing => "flying",
            StopReason::Running => "paused",
            _ => squat_core::flight::compare::outcome(self.sim.summary()),
        }
    }

    /// One line describing where the flight stands; a completed flight's figures.
    pub fn flight_status(&self) -> String {
        match self.sim.stop_reason() {
            StopReason::Running if self.playing => "flying".into(),
            StopReason::Running => "paused".into(),
            StopReason::Completed => finished_summary(self.sim.summary()),
            StopReason::Diverged => "DIVERGED: press R to reset".into(),
            StopReason::NonFinite => "state became non-finite: press R to reset".into(),
            StopReason::Crashed => "CRASHED into the floor: press R to reset".into(),
            StopReason::LeftBounds => "LEFT THE WORLD BOUNDS: press R to reset".into(),
            StopReason::GoalUnreachable => {
                "GOAL UNREACHABLE through the known obstacles: stopped safely".into()
            }
        }
    }

    /// Stop a paced worker's own clock (a storyboard's director or hold paces the flight).
    fn pause_paced_worker(&mut self) {
        if self.paced && self.sent_play != Some((false, self.time_scale)) {
            self.sim.send(Command::Play(false));
            self.sent_play = Some((false, self.time_scale));
        }
    }

    /// A frame while a storyboard act holds its last picture: the flight stays where it
    /// is. Returns the steps that arrived.
    pub fn hold_still(&mut self) -> usize {
        self.pause_paced_worker();
        self.sim.sync()
    }

    /// Advance by `real_dt_s` seconds of real time × the time scale, outside a storyboard.
    ///
    /// Paced: the worker flies by real time on its own; this only moves what it recorded
    /// into the view. Unpaced: the flight is asked for whole controller periods (the
    /// remainder carries over; at most [`MAX_FRAME_DT_S`] of real time per call) and
    /// waited for at most [`Self::step_budget`] — a slow solve makes the view lag, never
    /// the frame. Returns the steps that arrived.
    pub fn advance(&mut self, real_dt_s: f64) -> usize {
        if self.paced {
            let want = (self.flying(), self.time_scale);
            if self.sent_play != Some(want) {
                self.sim.send(Command::Speed(want.1));
                self.sim.send(Command::Play(want.0));
                self.sent_play = Some(want);
            }
            return self.sim.sync();
        }
        if !self.flying() {
            self.accumulator_s = 0.0;
            return self.sim.sync();
        }
        self.accumulator_s += frame_dt(real_dt_s) * self.time_scale;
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

    /// [`Self::advance`] while a storyboard act plays: its `director` turns real time × the
    /// time scale into sim time (held through pauses, stretched by slow motion) and the
    /// worker is asked for exactly that time, paced or not.
    pub fn advance_directed(&mut self, director: &mut Director, real_dt_s: f64) -> usize {
        // The director paces the flight, not the worker's clock.
        self.pause_paced_worker();
        if self.flying() {
            let t = director.advance(frame_dt(real_dt_s) * self.time_scale);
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
}

/// The recorded instant shown instead of the live flight, and its replay.
#[derive(Clone, Debug)]
pub struct Replay {
    /// The recorded step shown instead of the live flight (scrubbing); `None`: live.
    pub scrub: Option<u64>,
    /// Replaying the recording at this rate (× real time, negative: backwards).
    pub rate: Option<f64>,
    /// Speed the replay buttons use.
    pub speed: f64,
    /// Sim time the replay has reached, s.
    pos_s: f64,
}

impl Default for Replay {
    fn default() -> Self {
        Self {
            scrub: None,
            rate: None,
            speed: 1.0,
            pos_s: 0.0,
        }
    }
}

impl Replay {
    /// Sim time shown: the scrubbed instant of `sim`'s record, or its live time.
    pub fn shown_time(&self, sim: &LiveFlight) -> f64 {
        self.scrub
            .map_or_else(|| sim.time(), |n| n as f64 * sim.period())
    }

    /// What the view shows: the recorded instant being scrubbed, or the live flight.
    pub fn shown_frame<'a>(&self, sim: &'a LiveFlight) -> Frame<'a> {
        match self.scrub {
            Some(n) => sim.history().frame_at_step(n),
            None => sim.frame(),
        }
    }

    /// Show `sim`'s record at step `n` (clamped to the record).
    pub fn scrub_to_step(&mut self, n: u64, sim: &LiveFlight) {
        self.scrub = Some(n.min(sim.history().steps()));
        self.rate = None;
    }

    /// Show `sim`'s record at sim time `t_s`.
    pub fn scrub_to_time(&mut self, t_s: f64, sim: &LiveFlight) {
        let n = sim.history().step_at(t_s);
        self.scrub_to_step(n, sim);
    }

    /// Move the scrubbed instant by `steps` controller steps (from the live end when live).
    pub fn scrub_by(&mut self, steps: i64, sim: &LiveFlight) {
        let now = self.scrub.unwrap_or_else(|| sim.history().steps());
        let n = (now as i64 + steps).max(0) as u64;
        self.scrub_to_step(n, sim);
    }

    /// Back to the live flight.
    pub fn go_live(&mut self) {
        self.scrub = None;
        self.rate = None;
    }

    /// Replay `sim`'s record from the shown instant at `speed` × real time (negative:
    /// backwards), without re-simulating.
    pub fn start(&mut self, speed: f64, sim: &LiveFlight) {
        if !speed.is_finite() || speed == 0.0 {
            return;
        }
        let from = self.scrub.unwrap_or(0);
        self.scrub = Some(from);
        self.pos_s = from as f64 * sim.period();
        self.rate = Some(speed);
    }

    /// Move a replay on by `real_dt_s` seconds of real time; it stops at either end of
    /// `sim`'s record.
    pub fn advance(&mut self, real_dt_s: f64, sim: &LiveFlight) {
        let Some(speed) = self.rate else {
            return;
        };
        let dt = frame_dt(real_dt_s);
        let end = sim.time();
        self.pos_s = (self.pos_s + speed * dt).clamp(0.0, end);
        self.scrub = Some(sim.history().step_at(self.pos_s));
        if self.pos_s <= 0.0 || self.pos_s >= end {
            self.rate = None;
        }
    }
}

/// A completed flight in one line: "completed: RMS error …, max …, goal at … s, min
/// clearance …" (the figures a tuner compares; the rest is in the A/B table).
pub fn finished_summary(s: &squat_core::sim::Summary) -> String {
    let goal = match s.time_to_goal_s {
        Some(t) => format!("goal at {t:.1} s"),
        None => format!(
            "goal not reached ({} away)",
            length(s.final_goal_distance_m)
        ),
    };
    // No obstacle anywhere: the summary holds 1e9 m.
    let clearance = if s.min_clearance_m.is_finite() && s.min_clearance_m < 1e8 {
        format!(", min clearance {}", length(s.min_clearance_m))
    } else {
        String::new()
    };
    format!(
        "completed: RMS error {}, max {}, {goal}{clearance}",
        length(s.rms_position_error_m),
        length(s.max_position_error_m)
    )
}

/// A length with a unit that suits it (3 figures): nm, µm, mm below 1 cm, cm below 1 m, m.
fn length(m: f64) -> String {
    if !m.is_finite() {
        return "—".into();
    }
    let a = m.abs();
    let (scale, unit) = match a {
        _ if a == 0.0 => (1.0, "m"),
        _ if a < 1e-6 => (1e9, "nm"),
        _ if a < 1e-3 => (1e6, "µm"),
        _ if a < 1e-2 => (1e3, "mm"),
        _ if a < 1.0 => (1e2, "cm"),
        _ => (1.0, "m"),
    };
    format!("{} {unit}", super::ab_runs::sig3(m * scale))
}
