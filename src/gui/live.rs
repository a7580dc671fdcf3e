//! The UI thread's view of the flight flying on the [`SimWorker`]: a replica of the
//! recorded history, moved over from the worker after every batch, and the read API the
//! panel and the view need (the same names as [`squat_core::sim::Simulation`]'s).

use std::time::{Duration, Instant};

use super::worker::{Command, SimWorker};
use squat_core::control::Controller;
use squat_core::flight::{Flight, Frame, History};
use squat_core::scenario::{Scenario, ScenarioError};
use squat_core::sim::{Sample, StopReason, Summary};
use squat_core::trajectory::{PlanPreview, PlannerStats};

/// The flight as the UI sees it.
pub struct LiveFlight {
    worker: SimWorker,
    local: History,
    controller: Controller,
    stats: Option<PlannerStats>,
    summary: Summary,
    sent: u64,
    error: Option<String>,
    /// The step this flight was resumed from (a snapshot of an earlier flight); 0 when it
    /// flew from the start.
    resumed_from: u64,
}

impl LiveFlight {
    /// Start flying `scenario` on a worker thread (holding).
    pub fn new(scenario: &Scenario) -> Result<Self, ScenarioError> {
        Self::from_flight(Flight::new(scenario.clone()))
    }

    /// Start flying `flight` (its events included) on a worker thread (holding).
    pub fn from_flight(flight: Flight) -> Result<Self, ScenarioError> {
        let worker = SimWorker::spawn(flight)?;
        let local = worker.read().history.clone_header();
        Ok(Self::attach(worker, local, 0))
    }

    /// The replica of `worker`'s flight, holding `local` (what was flown up to
    /// `resumed_from`), brought up to date with what the worker has published.
    fn attach(worker: SimWorker, local: History, resumed_from: u64) -> Self {
        let (controller, stats, summary) = {
            let s = worker.read();
            (s.controller.clone(), s.stats.clone(), s.summary.clone())
        };
        let mut me = Self {
            worker,
            local,
            controller,
            stats,
            summary,
            sent: 0,
            error: None,
            resumed_from,
        };
        me.sync();
        me
    }

    /// "Fly from here": a new flight — this one's events before `step`, then `changes` at
    /// `step` ([`Flight::fly_from`]) — started from the latest snapshot at or before
    /// `step` instead of from t = 0, so only the remainder is re-simulated (the steps
    /// before the snapshot are this flight's, copied). Holding at the snapshot's step;
    /// bit-identical to the new flight flown from the start. Without a fitting snapshot it
    /// flies from the start.
    pub fn fly_from(
        &mut self,
        step: u64,
        changes: impl IntoIterator<Item = squat_core::flight::Action>,
    ) -> Result<Self, ScenarioError> {
        self.sync();
        let flight = self.flight().fly_from(step, changes);
        let resumed = {
            let snaps = self.worker.snapshots();
            snaps
                .resume(step.min(self.local.steps()), &flight)
                .map(|run| {
                    let n = run.step_index();
                    (run, snaps.inherit(n, &flight))
                })
        };
        let Some((run, snaps)) = resumed else {
            return Self::from_flight(flight);
        };
        let n = run.step_index();
        let mut local = self.local.clone_header();
        local
            .samples
            .extend_from_slice(&self.local.samples[..n as usize]);
        // The real vehicle's records (one per step; none for an ideal vehicle).
        let real = &self.local.real_samples;
        local
            .real_samples
            .extend_from_slice(&real[..real.len().min(n as usize)]);
        local.plans.extend(
            self.local
                .plans
                .iter()
                .filter(|p| p.from_step <= n)
                .cloned(),
        );
        local.events.clone_from(&flight.events);
        let worker = SimWorker::spawn_run(run, snaps)?;
        Ok(Self::attach(worker, local, n))
    }

    /// Whether the worker may still bring something to draw: it has commands not taken
    /// yet, is flying, or has published steps the replica has not moved in yet.
    pub fn has_news(&self) -> bool {
        let s = self.worker.read();
        s.processed < self.sent || !s.idle || !s.history.samples.is_empty()
    }

    /// The step this flight was resumed from by [`Self::fly_from`] (0: from the start).
    pub fn resumed_from(&self) -> u64 {
        self.resumed_from
    }

    /// Steps of the snapshots the worker keeps now, ascending.
    pub fn snapshot_steps(&self) -> Vec<u64> {
        self.worker.snapshots().steps()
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
        self.local.real_samples.append(&mut out.real_samples);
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
        let sent = self.sent;
        self.wait_until(budget, |s| s.processed >= sent && s.idle)
    }

    /// Wait until the worker has taken every command sent, for at most `budget`; then sync.
    pub fn wait_taken(&mut self, budget: Duration) -> bool {
        let sent = self.sent;
        self.wait_until(budget, |s| s.processed >= sent)
    }

    /// Poll the worker's shared state every 200 µs until `done` holds of it, for at most
    /// `budget`; then sync. Returns whether it held.
    fn wait_until(
        &mut self,
        budget: Duration,
        done: impl Fn(&super::worker::Shared) -> bool,
    ) -> bool {
        let start = Instant::now();
        loop {
            let held = done(&self.worker.read());
            if held {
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
    pub fn state(&self) -> &squat_core::dynamics::State {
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
    pub fn current_reference(&self) -> squat_core::trajectory::FlatOutput {
        self.telemetry().last().map_or_else(
            || squat_core::trajectory::FlatOutput::hover(self.state().p),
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

    /// The planner's tracking tube radius, m (0 without a planner or a tube), read
    /// without copying the counters.
    pub fn tube_radius_m(&self) -> f64 {
        self.stats.as_ref().map_or(0.0, |s| s.tube_radius_m)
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

#[cfg(test)]
mod tests {
    use super::*;
    use squat_core::flight::{Action, FlightRun};

    /// Fly `live` to `t` (unpaced) and wait for it.
    fn fly_to(live: &mut LiveFlight, t: f64) {
        live.send(Command::RunUntil(t));
        assert!(
            live.wait_idle(Duration::from_secs(300)),
            "never reached {t}"
        );
    }

    /// Fly a scenario with a change at 1.3 s to 2.7 s, fly from 2.45 s with another
    /// change, and compare with the same flight flown from t = 0.
    fn check(name: &str, sets: &[&str]) {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        let scenario = Scenario::builtin(name, &sets).unwrap();
        let mut live = LiveFlight::new(&scenario).unwrap();
        fly_to(&mut live, 1.3);
        live.send(Command::Event(
            Action::set_lines(["controller.kd=8"]).unwrap(),
        ));
        fly_to(&mut live, 2.7);
        let period = live.period();
        assert_eq!(
            live.snapshot_steps(),
            vec![(1.0 / period).round() as u64, (2.0 / period).round() as u64],
            "{name}: a snapshot every second"
        );
        let step = live.history().step_at(2.45);
        let change = vec![Action::set_lines(["controller.kp=30"]).unwrap()];
        let mut resumed = live.fly_from(step, change.clone()).unwrap();
        assert_eq!(
            resumed.resumed_from(),
            (2.0 / period).round() as u64,
            "{name}: resumed from the snapshot at 2 s"
        );
        assert_eq!(
            resumed.telemetry()[..],
            live.telemetry()[..resumed.telemetry().len()]
        );
        fly_to(&mut resumed, 3.5);
        // The same flight from t = 0.
        let flight = live.flight().fly_from(step, change);
        assert_eq!(resumed.flight(), flight);
        let mut fresh = FlightRun::new(flight).unwrap();
        fresh.run_until(3.5);
        let h = fresh.history();
        assert_eq!(resumed.telemetry().len(), h.samples.len());
        assert!(
            resumed.telemetry() == &h.samples[..],
            "{name}: the flight from the snapshot differs from the one flown from 0"
        );
        assert_eq!(resumed.controller().gains.kp, 30.0);
        assert_eq!(resumed.controller().gains.kd, 8.0);
        let plans = |x: &History| {
            x.plans
                .iter()
                .map(|p| (p.from_step, p.preview.to_preview().knots.clone()))
                .collect::<Vec<_>>()
        };
        assert_eq!(plans(resumed.history()), plans(h), "{name}: the plans");
        assert_eq!(resumed.state(), &h.final_state);
        // A flight flown from a snapshot keeps the earlier snapshots.
        assert_eq!(
            resumed.snapshot_steps()[..2],
            [(1.0 / period).round() as u64, (2.0 / period).round() as u64]
        );
    }

    #[test]
    fn fly_from_here_from_a_snapshot_equals_the_flight_flown_from_the_start() {
        check("warehouse", &["sim.duration=4"]);
    }

    #[test]
    fn fly_from_here_from_a_snapshot_equals_the_flight_flown_from_the_start_with_a_planner() {
        check("forest", &["sim.duration=4"]);
    }

    #[test]
    fn snapshots_stay_bounded_and_span_the_flight() {
        let scenario = Scenario::builtin("warehouse", &[]).unwrap();
        let mut run = FlightRun::new(Flight::new(scenario)).unwrap();
        let mut snaps = crate::gui::worker::Snapshots::new(10);
        for _ in 0..2_000 {
            run.step();
            snaps.offer(&run);
        }
        let steps = snaps.steps();
        assert!(steps.len() <= crate::gui::worker::MAX_SNAPSHOTS);
        assert!(
            steps.len() > crate::gui::worker::MAX_SNAPSHOTS / 2,
            "{steps:?}"
        );
        let every = snaps.interval();
        assert_eq!(every, 80, "10 steps doubled three times");
        let want: Vec<u64> = (1..=2_000 / every).map(|k| k * every).collect();
        assert_eq!(steps, want);
    }
}
