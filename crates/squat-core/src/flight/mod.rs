//! A flight as a recorded timeline: a scenario plus timed events, flown deterministically
//! and recorded so any instant can be shown again.
//!
//! - [`Flight`]: the scenario and its ordered [`Event`]s (gain or controller changes,
//!   presets, model error, wind, feed-forward, captions, camera moves, pauses, slow motion);
//! - [`FlightRun`]: flies a [`Flight`] step by step, applying each event at the start of
//!   its controller step, and records a [`History`];
//! - [`History::frame_at`]: scrubbing — the [`Frame`] a fresh flight stopped at that time
//!   would show;
//! - [`Flight::fly_from`]: "fly from here" — the same flight up to a step, new values
//!   from there on.
//!
//! Nothing here imports wgpu, winit or egui.

mod change;
pub mod compare;
mod event;
mod history;
pub mod mcap;
pub mod storyboard;

pub use change::{Change, Param, Value, ValueKind, apply_changes};
pub use event::{Action, CameraMode, Event, step_of};
pub use history::{Frame, History, PlanPreviewShared, PlanRecord, PlannerStatus};

use crate::scenario::{Scenario, ScenarioError};
use crate::sim::{Sample, Simulation, Summary};

/// A scenario plus its timed events: everything needed to fly a flight again bit for bit.
#[derive(Clone, Debug, PartialEq)]
pub struct Flight {
    /// The scenario as loaded (before any event).
    pub scenario: Scenario,
    /// Events, ordered by step (stable: events of one step apply in list order).
    pub events: Vec<Event>,
}

impl Flight {
    /// A flight without events.
    pub fn new(scenario: Scenario) -> Self {
        Self {
            scenario,
            events: Vec::new(),
        }
    }

    /// Controller period of the scenario, s.
    pub fn period_s(&self) -> f64 {
        1.0 / self.scenario.sim.controller_rate_hz
    }

    /// Add events and sort them by step (stably).
    pub fn with_events(mut self, events: impl IntoIterator<Item = Event>) -> Self {
        self.events.extend(events);
        self.events.sort_by_key(|e| e.step);
        self
    }

    /// Check every event against the scenario: each flight-changing event applied in turn
    /// must leave a valid scenario (each validated once, as the file loader validates).
    /// The error names the event's index and time.
    pub fn validate(&self) -> Result<(), String> {
        let mut live = self.scenario.clone();
        for (i, e) in self.events.iter().enumerate() {
            let changes = e.action.changes()?;
            apply_changes(&mut live, &changes).map_err(|m| {
                format!(
                    "event {i} at t = {} s: {m}",
                    e.step as f64 * self.period_s()
                )
            })?;
        }
        Ok(())
    }

    /// "Fly from here": this flight's events before `step`, then `changes` at `step`.
    /// Flying the result re-simulates up to `step` exactly as recorded.
    pub fn fly_from(&self, step: u64, changes: impl IntoIterator<Item = Action>) -> Flight {
        let mut events: Vec<Event> = self
            .events
            .iter()
            .filter(|e| e.step < step)
            .cloned()
            .collect();
        events.extend(changes.into_iter().map(|action| Event { step, action }));
        Flight {
            scenario: self.scenario.clone(),
            events,
        }
    }

    /// The scenario with every flight-changing event up to and including `step` applied
    /// (what the panel shows at that time). Events that [`Flight::validate`] would refuse
    /// are skipped.
    pub fn scenario_at(&self, step: u64) -> Scenario {
        let mut live = self.scenario.clone();
        for e in self.events.iter().filter(|e| e.step <= step) {
            if let Ok(changes) = e.action.changes() {
                let _ = apply_changes(&mut live, &changes);
            }
        }
        live
    }
}

/// A flight being flown: the simulation, its pending events and the recorded history.
pub struct FlightRun {
    sim: Simulation,
    flight: Flight,
    /// The scenario with the events so far applied.
    live: Scenario,
    next_event: usize,
    history: History,
    last_revision: u64,
    /// The latest plan record, kept for sharing after [`FlightRun::drain_into`].
    last_plan: Option<PlanPreviewShared>,
}

impl FlightRun {
    /// Build the simulation of a flight and validate its events.
    pub fn new(flight: Flight) -> Result<Self, ScenarioError> {
        flight
            .validate()
            .map_err(|m| ScenarioError::plain(&flight.scenario.origin, m))?;
        let mut sim = Simulation::new(&flight.scenario)?;
        sim.set_recording(false);
        let period_s = sim.period();
        let cap = ((sim.duration_hint() / period_s).ceil() as usize).saturating_add(2);
        let mut history = History {
            scenario: flight.scenario.clone(),
            world: sim.world().clone(),
            vehicle: sim.vehicle().clone(),
            period_s,
            duration_hint_s: sim.duration_hint(),
            fixed_reference: sim.has_fixed_reference(),
            samples: Vec::with_capacity(cap.min(10_000_000)),
            real_samples: Vec::new(),
            plans: Vec::new(),
            events: flight.events.clone(),
            final_state: *sim.state(),
            first_collision_s: sim.first_collision_s(),
            stop: sim.stop_reason(),
        };
        if let (Some(p), status) = (sim.plan_preview(), PlannerStatus::of(&sim)) {
            history.plans.push(PlanRecord {
                from_step: 0,
                preview: PlanPreviewShared::new(p, None),
                status: status.unwrap_or_default(),
            });
        }
        let last_revision = sim.plan_revision();
        Ok(Self {
            live: flight.scenario.clone(),
            sim,
            flight,
            next_event: 0,
            last_plan: history.plans.last().map(|r| r.preview.clone()),
            history,
            last_revision,
        })
    }

    /// The flight (scenario and every event, including live ones added so far).
    pub fn flight(&self) -> &Flight {
        &self.flight
    }

    /// The simulation (recording is off: the telemetry lives in [`FlightRun::history`]).
    pub fn sim(&self) -> &Simulation {
        &self.sim
    }

    /// The recorded history so far.
    pub fn history(&self) -> &History {
        &self.history
    }

    /// Take the history out, ending the run.
    pub fn into_history(mut self) -> History {
        self.history.samples.shrink_to_fit();
        self.history.real_samples.shrink_to_fit();
        self.history
    }

    /// Controller steps flown.
    pub fn step_index(&self) -> u64 {
        self.sim.steps()
    }

    /// Sim time, s.
    pub fn time(&self) -> f64 {
        self.sim.time()
    }

    /// Whether the flight has ended.
    pub fn is_finished(&self) -> bool {
        self.sim.is_finished()
    }

    /// Add an event at the current step (a live change from the GUI): it applies before
    /// the next step and is recorded in the flight. A change that would make the scenario
    /// invalid is refused with a message and not recorded. Validated once: the checked
    /// scenario becomes the live one.
    pub fn push_now(&mut self, action: Action) -> Result<(), String> {
        let changes = action.changes()?;
        // Events already due at this step go first (as they would before the next step),
        // so the new one applies on top of them and goes after them in the list.
        self.apply_due_events();
        let mut next = self.live.clone();
        apply_changes(&mut next, &changes)?;
        let e = Event {
            step: self.sim.steps(),
            action,
        };
        let at = self.next_event;
        debug_assert_eq!(at, self.flight.events.partition_point(|x| x.step <= e.step));
        self.flight.events.insert(at, e.clone());
        self.history.events.insert(at, e);
        self.next_event += 1;
        // Applied now: nothing happens between now and the next step, so this is the same
        // as applying it before that step, and the controller shows the new values at once.
        if !changes.is_empty() {
            self.live = next;
            apply_scenario_values(&mut self.sim, &self.live);
        }
        Ok(())
    }

    /// Apply the events due at the current step, in order. Each was validated when it
    /// entered the flight ([`Flight::validate`] in [`FlightRun::new`] and
    /// [`FlightRun::resume_with`], or [`FlightRun::push_now`]), in this order from the
    /// same scenario, so its values are written without validating again.
    fn apply_due_events(&mut self) {
        let step = self.sim.steps();
        while let Some(e) = self.flight.events.get(self.next_event) {
            if e.step > step {
                break;
            }
            let changes = e.action.changes().unwrap_or_default();
            self.next_event += 1;
            if changes.is_empty() {
                continue;
            }
            for c in &changes {
                c.write_to(&mut self.live);
            }
            apply_scenario_values(&mut self.sim, &self.live);
        }
    }

    /// Apply due events and fly one controller step; records it. Does nothing once ended.
    pub fn step(&mut self) -> Option<&Sample> {
        if self.sim.is_finished() {
            return None;
        }
        self.apply_due_events();
        self.sim.step();
        let sample = *self.sim.last_sample()?;
        self.history.samples.push(sample);
        if let Some(r) = self.sim.last_real_sample() {
            self.history.real_samples.push(*r);
        }
        self.history.final_state = *self.sim.state();
        self.history.first_collision_s = self.sim.first_collision_s();
        self.history.stop = self.sim.stop_reason();
        let rev = self.sim.plan_revision();
        if rev != self.last_revision {
            self.last_revision = rev;
            if let Some(p) = self.sim.plan_preview() {
                let preview = PlanPreviewShared::new(p, self.last_plan.as_ref());
                self.last_plan = Some(preview.clone());
                self.history.plans.push(PlanRecord {
                    from_step: self.sim.steps(),
                    preview,
                    status: PlannerStatus::of(&self.sim).unwrap_or_default(),
                });
            }
        }
        self.history.samples.last()
    }

    /// Move the steps and plans recorded since the last call into `into` (a replica of
    /// this run's history kept elsewhere, e.g. by a UI thread), and bring its events, final
    /// state and stop reason up to date. This run's own history keeps only its header.
    pub fn drain_into(&mut self, into: &mut History) {
        into.samples.append(&mut self.history.samples);
        into.real_samples.append(&mut self.history.real_samples);
        into.plans.append(&mut self.history.plans);
        into.events.clone_from(&self.history.events);
        into.final_state = self.history.final_state;
        into.first_collision_s = self.history.first_collision_s;
        into.stop = self.history.stop;
    }

    /// An empty history with this run's header (scenario, world, vehicle, period), to
    /// receive [`FlightRun::drain_into`].
    pub fn empty_history(&self) -> History {
        self.history.clone_header()
    }

    /// A copy of this run at its current step (a snapshot): flown on, it records what
    /// this run would. `None` when the simulation cannot be copied
    /// ([`Simulation::try_clone`]).
    pub fn try_clone(&self) -> Option<FlightRun> {
        Some(FlightRun {
            sim: self.sim.try_clone()?,
            flight: self.flight.clone(),
            live: self.live.clone(),
            next_event: self.next_event,
            history: self.history.clone(),
            last_revision: self.last_revision,
            last_plan: self.last_plan.clone(),
        })
    }

    /// A run of `flight` that starts from this run's state at its current step instead of
    /// from t = 0: "fly from here" without re-simulating what was flown. Valid, and then
    /// bit-identical to `FlightRun::new(flight)` flown to this step and on, when `flight`
    /// has this run's scenario and exactly this run's events before the current step (as
    /// [`Flight::fly_from`] at this or a later step makes) and no event of the current
    /// step has been applied yet (a run just after [`FlightRun::step`]); `None` otherwise,
    /// or when the simulation cannot be copied. The new run's history holds only its
    /// header (the steps so far are this run's).
    pub fn resume_with(&self, flight: Flight) -> Option<FlightRun> {
        let now = self.sim.steps();
        let before = |f: &Flight| f.events.partition_point(|e| e.step < now);
        let n = before(&self.flight);
        if flight.scenario != self.flight.scenario
            || self.next_event != n
            || before(&flight) != n
            || flight.events[..n] != self.flight.events[..n]
            || flight.validate().is_err()
        {
            return None;
        }
        let mut history = self.history.clone_header();
        history.events.clone_from(&flight.events);
        Some(FlightRun {
            sim: self.sim.try_clone()?,
            flight,
            live: self.live.clone(),
            next_event: n,
            history,
            last_revision: self.last_revision,
            last_plan: self.last_plan.clone(),
        })
    }

    /// Fly until `t_s` (as [`Simulation::run_until`]) or the end of the flight.
    pub fn run_until(&mut self, t_s: f64) {
        while !self.sim.is_finished() && self.sim.time() < t_s - 1e-9 {
            self.step();
        }
    }

    /// Fly to the end.
    pub fn run_to_end(&mut self) {
        while !self.sim.is_finished() {
            self.step();
        }
    }

    /// Figures of the flight so far.
    pub fn summary(&self, wall_time_s: f64) -> Summary {
        self.sim.summary(wall_time_s)
    }
}

/// Push a scenario's live values (controller, model error, wind) into a running simulation.
/// Only what differs is touched: the controller keeps its integral state.
fn apply_scenario_values(sim: &mut Simulation, s: &Scenario) {
    let c = sim.controller_mut();
    c.kind = s.controller.kind;
    c.gains = s.controller.gains();
    c.feedforward = s.controller.feedforward;
    c.integral_limit = s.controller.integral_limit;
    if sim.model_error() != s.sim.model_error {
        sim.set_model_error(s.sim.model_error);
    }
    sim.set_wind(s.sim.wind_model());
    sim.set_real_config(s);
}

/// Fly a scenario to the end through a [`FlightRun`], keeping its whole history (every
/// step and every plan: what `--mcap` writes), and measure its wall time. `stop` is asked
/// before each step; `Ok(None)` when it said stop.
pub fn fly_recorded(
    scenario: &Scenario,
    stop: impl Fn() -> bool,
) -> Result<Option<(FlightRun, f64)>, ScenarioError> {
    scenario.check_recordable()?;
    let t0 = std::time::Instant::now();
    let mut run = FlightRun::new(Flight::new(scenario.clone()))?;
    while !run.is_finished() {
        if stop() {
            return Ok(None);
        }
        run.step();
    }
    Ok(Some((run, t0.elapsed().as_secs_f64())))
}

/// Fly a flight to the end and return its history and summary (wall time measured).
pub fn fly(flight: Flight) -> Result<(History, Summary), ScenarioError> {
    let t0 = std::time::Instant::now();
    let mut run = FlightRun::new(flight)?;
    run.run_to_end();
    let summary = run.summary(t0.elapsed().as_secs_f64());
    Ok((run.into_history(), summary))
}
