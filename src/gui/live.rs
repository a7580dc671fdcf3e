//! The UI thread's view of the flight flying on the [`SimWorker`]: a replica of the
//! recorded history, moved over from the worker after every batch, and the read API the
//! panel and the view need (the same names as [`crate::sim::Simulation`]'s).

use std::time::{Duration, Instant};

use super::worker::{Command, SimWorker};
use crate::control::Controller;
use crate::flight::{Flight, Frame, History};
use crate::scenario::{Scenario, ScenarioError};
use crate::sim::{Sample, StopReason, Summary};
use crate::trajectory::{PlanPreview, PlannerStats};

/// The flight as the UI sees it.
pub struct LiveFlight {
    worker: SimWorker,
    local: History,
    controller: Controller,
    stats: Option<PlannerStats>,
    summary: Summary,
    sent: u64,
    error: Option<String>,
}

impl LiveFlight {
    /// Start flying `scenario` on a worker thread (holding).
    pub fn new(scenario: &Scenario) -> Result<Self, ScenarioError> {
        Self::from_flight(Flight::new(scenario.clone()))
    }

    /// Start flying `flight` (its events included) on a worker thread (holding).
    pub fn from_flight(flight: Flight) -> Result<Self, ScenarioError> {
        let worker = SimWorker::spawn(flight)?;
        let (local, controller, stats, summary) = {
            let s = worker.read();
            (
                s.history.clone_header(),
                s.controller.clone(),
                s.stats.clone(),
                s.summary.clone(),
            )
        };
        let mut me = Self {
            worker,
            local,
            controller,
            stats,
            summary,
            sent: 0,
            error: None,
        };
        me.sync();
        Ok(me)
    }

    /// Send a command to the worker.
    pub fn send(&mut self, c: Command) {
        self.sent += 1;
        self.worker.send(c);
    }

    /// Move what the worker recorded since the last call into the replica. Returns the
    /// steps that arrived.
    pub fn sync(&mut self) -> usize {
        let before = self.local.samples.len();
        let mut s = self.worker.shared_mut();
        let out = &mut s.history;
        self.local.samples.append(&mut out.samples);
        self.local.plans.append(&mut out.plans);
        self.local.events.clone_from(&out.events);
        self.local.final_state = out.final_state;
        self.local.first_collision_s = out.first_collision_s;
        self.local.stop = out.stop;
        // Until the worker has taken every change, keep the view's own (newer) controller.
        let caught_up = s.processed >= self.sent;
        if caught_up {
            self.controller.clone_from(&s.controller);
        }
        self.stats.clone_from(&s.stats);
        self.summary = s.summary.clone();
        if let Some(e) = s.error.take() {
            self.error = Some(e);
        }
        drop(s);
        self.local.samples.len() - before
    }

    /// Wait until the worker has taken every command sent and holds, for at most `budget`;
    /// then sync. Returns whether it got there.
    pub fn wait_idle(&mut self, budget: Duration) -> bool {
        let start = Instant::now();
        loop {
            let done = {
                let s = self.worker.read();
                s.processed >= self.sent && s.idle
            };
            if done {
                self.sync();
                return true;
            }
            if start.elapsed() >= budget {
                self.sync();
                return false;
            }
            std::thread::sleep(Duration::from_micros(200));
        }
    }

    /// Wait until the worker has taken every command sent, for at most `budget`; then sync.
    pub fn wait_taken(&mut self, budget: Duration) -> bool {
        let start = Instant::now();
        loop {
            if self.worker.read().processed >= self.sent {
                self.sync();
                return true;
            }
            if start.elapsed() >= budget {
                self.sync();
                return false;
            }
            std::thread::sleep(Duration::from_micros(200));
        }
    }

    /// Show `c` as the flying controller until the worker reports it (it applies a change
    /// at once, before its next step).
    pub fn set_controller_view(&mut self, c: Controller) {
        self.controller = c;
    }

    /// A flag that turns false when the worker thread has ended.
    pub fn alive_flag(&self) -> std::sync::Arc<std::sync::atomic::AtomicBool> {
        self.worker.alive_flag()
    }

    /// A change refused by the worker since the last call, if any.
    pub fn take_error(&mut self) -> Option<String> {
        self.error.take()
    }

    /// The recorded flight so far (the replica).
    pub fn history(&self) -> &History {
        &self.local
    }

    /// The flight's current instant.
    pub fn frame(&self) -> Frame<'_> {
        self.local.frame_at_step(self.local.steps())
    }

    /// Sim time, s.
    pub fn time(&self) -> f64 {
        self.local.end_s()
    }

    /// Controller period, s.
    pub fn period(&self) -> f64 {
        self.local.period_s
    }

    /// Planned flight duration, s.
    pub fn duration_hint(&self) -> f64 {
        self.local.duration_hint_s
    }

    /// Every recorded controller step.
    pub fn telemetry(&self) -> &[Sample] {
        &self.local.samples
    }

    /// The vehicle's latest state.
    pub fn state(&self) -> &crate::dynamics::State {
        &self.local.final_state
    }

    /// Why the flight stopped, or `Running`.
    pub fn stop_reason(&self) -> StopReason {
        self.local.stop
    }

    /// Whether the flight has ended.
    pub fn is_finished(&self) -> bool {
        self.local.stop != StopReason::Running
    }

    /// The scenario the flight was built from.
    pub fn scenario(&self) -> &Scenario {
        &self.local.scenario
    }

    /// The reference at the latest published step (hover at the vehicle before the first).
    pub fn current_reference(&self) -> crate::trajectory::FlatOutput {
        self.telemetry().last().map_or_else(
            || crate::trajectory::FlatOutput::hover(self.state().p),
            |s| s.reference,
        )
    }

    /// The controller as flying (after the changes the worker has taken).
    pub fn controller(&self) -> &Controller {
        &self.controller
    }

    /// The planner's latest plan.
    pub fn plan_preview(&self) -> Option<PlanPreview> {
        self.local
            .plan_at_step(self.local.steps())
            .map(|r| r.preview.to_preview())
    }

    /// Planner counters and timings.
    pub fn planner_stats(&self) -> Option<PlannerStats> {
        self.stats.clone()
    }

    /// Summary of the flight so far (wall time not measured).
    pub fn summary(&self) -> &Summary {
        &self.summary
    }

    /// The flight as recorded: scenario and every event.
    pub fn flight(&self) -> Flight {
        Flight {
            scenario: self.local.scenario.clone(),
            events: self.local.events.clone(),
        }
    }
}
