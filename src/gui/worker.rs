//! The simulation (and its planner) on a worker thread.
//!
//! The worker owns a [`FlightRun`]; the UI sends it [`Command`]s — changes as timed events,
//! play / pause, speed, run-until — and reads the [`Shared`] replica of the recorded
//! history, which the worker extends after every batch of steps under a short write lock.
//! A slow planner solve therefore costs the worker time, never a UI frame. Changes apply
//! at the start of the next controller step and are recorded in the flight, so the flight
//! stays a pure function of its scenario and events. Dropping the worker (window closed,
//! scenario changed) stops the thread and joins it.
//!
//! The worker also keeps [`Snapshots`] of the flight (a copy of the whole run every so
//! many steps, at most [`MAX_SNAPSHOTS`]), so "fly from here" restarts from the nearest
//! one at or before the time asked and re-simulates only the remainder.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, Sender, channel};
use std::sync::{Arc, Mutex, RwLock, RwLockReadGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use squat_core::flight::{Action, Flight, FlightRun, History};
use squat_core::scenario::ScenarioError;
use squat_core::sim::Summary;

/// Wall time of one batch of steps before the worker publishes and reads commands again.
const BATCH: Duration = Duration::from_millis(4);
/// The paced flight never lags real time by more than this; beyond, it drops the lag.
const MAX_LAG_S: f64 = 0.1;

/// Most snapshots a flight keeps. When one more is due, every other one is dropped and
/// the interval doubles, so the snapshots always span the whole flight and "fly from here"
/// re-simulates at most one interval: 1 s of sim time for flights up to 32 s, 2 s up to
/// 64 s, and so on. Each snapshot is a copy of the simulation (measured as the growth of
/// the resident set per copy at t = 5 s): about 10 kB for the warehouse (no planner),
/// 0.12 MB for the forest with the quadrotor model and 0.53 MB with the point-mass model
/// (its MPC planner's matrices), so a flight's snapshots stay under about 17 MB.
pub const MAX_SNAPSHOTS: usize = 32;

/// Sim time between snapshots at the start of a flight, s.
pub const SNAPSHOT_INTERVAL_S: f64 = 1.0;

/// Copies of a run at steps spaced [`Snapshots::interval`] apart (the step-0 state is the
/// flight's own start and is not kept).
pub struct Snapshots {
    interval: u64,
    runs: Vec<FlightRun>,
}

impl Snapshots {
    /// No snapshots yet; one every `interval_steps` (at least 1) steps.
    pub fn new(interval_steps: u64) -> Self {
        Self {
            interval: interval_steps.max(1),
            runs: Vec::new(),
        }
    }

    /// Steps between snapshots now.
    pub fn interval(&self) -> u64 {
        self.interval
    }

    /// Steps of the snapshots kept, ascending.
    pub fn steps(&self) -> Vec<u64> {
        self.runs.iter().map(FlightRun::step_index).collect()
    }

    /// Keep a copy of `run` if its step is due (a multiple of the interval, after every
    /// kept one), thinning the snapshots to stay within [`MAX_SNAPSHOTS`]. Call right
    /// after a step, before any change of the step is applied.
    pub fn offer(&mut self, run: &FlightRun) {
        let step = run.step_index();
        if step == 0
            || !step.is_multiple_of(self.interval)
            || self.runs.last().is_some_and(|r| r.step_index() >= step)
        {
            return;
        }
        if self.runs.len() >= MAX_SNAPSHOTS {
            self.interval = self.interval.saturating_mul(2);
            let every = self.interval;
            self.runs.retain(|r| r.step_index().is_multiple_of(every));
            if !step.is_multiple_of(every) {
                return;
            }
        }
        if let Some(copy) = run.try_clone() {
            self.runs.push(copy);
        }
    }

    /// The latest snapshot at or before `step`, resumed as a run of `flight` (see
    /// [`FlightRun::resume_with`]); `None` when there is none or it does not fit `flight`.
    pub fn resume(&self, step: u64, flight: &Flight) -> Option<FlightRun> {
        let i = self.runs.partition_point(|r| r.step_index() <= step);
        self.runs[..i]
            .iter()
            .rev()
            .find_map(|r| r.resume_with(flight.clone()))
    }

    /// The snapshots at or before `step` that are valid for `flight` too, re-targeted to
    /// it (a flight flown from a snapshot inherits the earlier ones).
    pub fn inherit(&self, step: u64, flight: &Flight) -> Self {
        let runs = self
            .runs
            .iter()
            .filter(|r| r.step_index() <= step)
            .filter_map(|r| r.resume_with(flight.clone()))
            .collect();
        Self {
            interval: self.interval,
            runs,
        }
    }
}

/// What the UI asks of the worker.
#[derive(Clone, Debug, PartialEq)]
pub enum Command {
    /// Record and apply a change at the current step.
    Event(Action),
    /// Fly paced by real time × `speed` (`true`) or hold (`false`).
    Play(bool),
    /// Sim seconds per real second.
    Speed(f64),
    /// Fly, unpaced, until this sim time (screenshot mode and tests), then hold.
    RunUntil(f64),
    /// Fly one controller step, then hold.
    Step,
}

/// What the worker publishes.
#[derive(Debug)]
pub struct Shared {
    /// The recorded flight so far.
    pub history: History,
    /// Summary of the flight so far (wall time not measured).
    pub summary: Summary,
    /// Whether the worker flies paced by real time.
    pub playing: bool,
    /// Last refused change, if any.
    pub error: Option<String>,
    /// Commands the worker has taken in so far.
    pub processed: u64,
    /// Whether the worker holds (nothing to fly until the next command).
    pub idle: bool,
    /// The controller flying now (gains after every event so far).
    pub controller: squat_core::control::Controller,
    /// Planner counters and timings, if a planner flies.
    pub stats: Option<squat_core::trajectory::PlannerStats>,
}

/// A flight flying on its own thread.
pub struct SimWorker {
    tx: Sender<Command>,
    shared: Arc<RwLock<Shared>>,
    alive: Arc<AtomicBool>,
    stop: Arc<AtomicBool>,
    snapshots: Arc<Mutex<Snapshots>>,
    handle: Option<JoinHandle<Flight>>,
}

impl SimWorker {
    /// Build the flight and start its thread (holding until told to play).
    pub fn spawn(flight: Flight) -> Result<Self, ScenarioError> {
        let run = FlightRun::new(flight)?;
        let every = (SNAPSHOT_INTERVAL_S / run.sim().period()).round().max(1.0) as u64;
        Self::spawn_run(run, Snapshots::new(every))
    }

    /// Start the thread on a run already built (possibly flown some way, e.g. resumed from
    /// a snapshot), with the snapshots it starts with.
    pub fn spawn_run(run: FlightRun, snapshots: Snapshots) -> Result<Self, ScenarioError> {
        let shared = Arc::new(RwLock::new(Shared {
            history: run.empty_history(),
            summary: run.summary(0.0),
            playing: false,
            error: None,
            processed: 0,
            idle: true,
            controller: run.sim().controller().clone(),
            stats: run.sim().planner_stats(),
        }));
        let (tx, rx) = channel();
        let alive = Arc::new(AtomicBool::new(true));
        let stop = Arc::new(AtomicBool::new(false));
        let snapshots = Arc::new(Mutex::new(snapshots));
        let handle = {
            let (shared, alive, stop) = (shared.clone(), alive.clone(), stop.clone());
            let snaps = snapshots.clone();
            std::thread::Builder::new()
                .name("squat-sim".into())
                .spawn(move || {
                    let flight = worker_loop(run, &rx, &shared, &stop, &snaps);
                    alive.store(false, Ordering::SeqCst);
                    flight
                })
                .map_err(|e| {
                    ScenarioError::plain("gui", format!("cannot start the sim thread: {e}"))
                })?
        };
        Ok(Self {
            tx,
            shared,
            alive,
            stop,
            snapshots,
            handle: Some(handle),
        })
    }

    /// The flight's snapshots (the worker adds to them as it flies).
    pub fn snapshots(&self) -> std::sync::MutexGuard<'_, Snapshots> {
        self.snapshots.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Send a command (ignored once the thread has ended).
    pub fn send(&self, c: Command) {
        let _ = self.tx.send(c);
    }

    /// Read the published state.
    pub fn read(&self) -> RwLockReadGuard<'_, Shared> {
        self.shared.read().unwrap_or_else(|e| e.into_inner())
    }

    /// Write access to the published state (the UI moves the recorded steps out of it).
    pub fn shared_mut(&self) -> std::sync::RwLockWriteGuard<'_, Shared> {
        self.shared.write().unwrap_or_else(|e| e.into_inner())
    }

    /// A flag that turns false when the thread has ended.
    pub fn alive_flag(&self) -> Arc<AtomicBool> {
        self.alive.clone()
    }

    /// Stop the thread, wait for it and return the flight it recorded (scenario and every
    /// event).
    pub fn shutdown(mut self) -> Option<Flight> {
        self.stop_and_join()
    }

    fn stop_and_join(&mut self) -> Option<Flight> {
        self.stop.store(true, Ordering::SeqCst);
        let h = self.handle.take()?;
        h.join().ok()
    }
}

impl Drop for SimWorker {
    fn drop(&mut self) {
        self.stop_and_join();
    }
}

enum Mode {
    Hold,
    Paced { anchor: Instant, anchor_t: f64 },
    Until(f64),
}

fn worker_loop(
    mut run: FlightRun,
    rx: &Receiver<Command>,
    shared: &RwLock<Shared>,
    stop: &AtomicBool,
    snapshots: &Mutex<Snapshots>,
) -> Flight {
    // One controller step, then a snapshot when one is due.
    let step = |run: &mut FlightRun| {
        run.step();
        let due = run.step_index();
        let mut s = snapshots.lock().unwrap_or_else(|e| e.into_inner());
        if due.is_multiple_of(s.interval()) {
            s.offer(run);
        }
    };
    let mut mode = Mode::Hold;
    let mut speed = 1.0;
    let mut playing = false;
    loop {
        if stop.load(Ordering::SeqCst) {
            break;
        }
        // Commands: wait a little when there is nothing to fly.
        let idle = matches!(mode, Mode::Hold) || run.is_finished();
        let first = if idle {
            match rx.recv_timeout(Duration::from_millis(5)) {
                Ok(c) => Some(c),
                Err(RecvTimeoutError::Timeout) => None,
                Err(RecvTimeoutError::Disconnected) => break,
            }
        } else {
            rx.try_recv().ok()
        };
        let mut error = None;
        let mut taken = 0u64;
        for c in first.into_iter().chain(rx.try_iter()) {
            taken += 1;
            match c {
                Command::Event(a) => {
                    if let Err(e) = run.push_now(a) {
                        error = Some(e);
                    }
                }
                Command::Play(on) => {
                    playing = on;
                    mode = if on {
                        Mode::Paced {
                            anchor: Instant::now(),
                            anchor_t: run.time(),
                        }
                    } else {
                        Mode::Hold
                    };
                }
                Command::Speed(s) => {
                    if s.is_finite() && s > 0.0 {
                        speed = s;
                        if let Mode::Paced { .. } = mode {
                            mode = Mode::Paced {
                                anchor: Instant::now(),
                                anchor_t: run.time(),
                            };
                        }
                    }
                }
                Command::RunUntil(t) => {
                    playing = false;
                    mode = Mode::Until(t);
                }
                Command::Step => {
                    playing = false;
                    mode = Mode::Hold;
                    step(&mut run);
                }
            }
        }
        // A batch of steps.
        let start = Instant::now();
        match &mut mode {
            Mode::Hold => {}
            Mode::Until(t) => {
                let t = *t;
                while !run.is_finished() && run.time() < t - 1e-9 && start.elapsed() < BATCH {
                    step(&mut run);
                }
                if run.is_finished() || run.time() >= t - 1e-9 {
                    mode = Mode::Hold;
                }
            }
            Mode::Paced { anchor, anchor_t } => {
                let mut target = *anchor_t + anchor.elapsed().as_secs_f64() * speed;
                if target - run.time() > MAX_LAG_S * speed {
                    // Behind real time (a slow solve): drop the lag instead of spiralling.
                    *anchor = Instant::now();
                    *anchor_t = run.time();
                    target = run.time() + run.sim().period();
                }
                while !run.is_finished() && run.time() < target - 1e-9 && start.elapsed() < BATCH {
                    step(&mut run);
                }
            }
        }
        let mut s = shared.write().unwrap_or_else(|e| e.into_inner());
        run.drain_into(&mut s.history);
        s.summary = run.summary(0.0);
        s.playing = playing && !run.is_finished();
        s.processed += taken;
        s.idle = matches!(mode, Mode::Hold) || run.is_finished();
        s.controller.clone_from(run.sim().controller());
        if run.sim().plan_revision() != 0 || s.stats.is_some() {
            s.stats = run.sim().planner_stats();
        }
        if error.is_some() {
            s.error = error;
        }
        drop(s);
        if matches!(mode, Mode::Paced { .. }) && !run.is_finished() {
            // Leave the core to others until the next step is due.
            std::thread::sleep(Duration::from_micros(500));
        }
    }
    run.flight().clone()
}

#[cfg(test)]
mod tests {
    use super::*;
    use squat_core::flight::fly;
    use squat_core::scenario::Scenario;

    fn wait_until(w: &SimWorker, t: f64) {
        for _ in 0..60_000 {
            if w.read().history.end_s() >= t - 1e-9
                || w.read().history.stop != squat_core::sim::StopReason::Running
            {
                return;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        panic!("the worker never reached t = {t}");
    }

    #[test]
    fn changes_sent_to_the_worker_replay_bit_for_bit() {
        let s = Scenario::builtin("warehouse", &["sim.duration=4".into()]).unwrap();
        let w = SimWorker::spawn(Flight::new(s)).unwrap();
        w.send(Command::RunUntil(1.0));
        wait_until(&w, 1.0);
        w.send(Command::Event(
            Action::set_lines(["controller.kp=60"]).unwrap(),
        ));
        w.send(Command::Event(
            Action::set_lines(["controller.kp=-1"]).unwrap(),
        ));
        w.send(Command::RunUntil(2.5));
        wait_until(&w, 2.5);
        w.send(Command::Event(Action::Preset("gentle".into())));
        w.send(Command::RunUntil(10.0));
        wait_until(&w, 4.0);
        let samples = w.read().history.samples.clone();
        assert!(
            w.read()
                .error
                .as_deref()
                .is_some_and(|e| e.contains("controller.kp"))
        );
        let flight = w.shutdown().unwrap();
        assert_eq!(flight.events.len(), 2, "the refused change is not recorded");
        assert_eq!(flight.events[0].step, 1000);
        assert_eq!(flight.events[1].step, 2500);
        let (replayed, _) = fly(flight).unwrap();
        assert_eq!(samples.len(), replayed.samples.len());
        for (a, b) in samples.iter().zip(&replayed.samples) {
            assert_eq!(format!("{a:?}"), format!("{b:?}"));
        }
    }

    #[test]
    fn the_thread_ends_when_the_worker_is_dropped_or_replaced() {
        let s = Scenario::builtin("forest", &[]).unwrap();
        let w = SimWorker::spawn(Flight::new(s.clone())).unwrap();
        let alive = w.alive_flag();
        w.send(Command::Play(true));
        w.send(Command::Speed(10.0));
        std::thread::sleep(Duration::from_millis(50));
        assert!(alive.load(Ordering::SeqCst));
        // "Scenario change": a new worker replaces the old one, which is dropped.
        let mut current = w;
        current = {
            let next = SimWorker::spawn(Flight::new(Scenario::builtin("warehouse", &[]).unwrap()))
                .unwrap();
            drop(std::mem::replace(&mut current, next));
            current
        };
        assert!(!alive.load(Ordering::SeqCst), "the old thread still runs");
        let alive2 = current.alive_flag();
        assert!(alive2.load(Ordering::SeqCst));
        // "Window closed": the app drops its worker.
        drop(current);
        assert!(!alive2.load(Ordering::SeqCst));
    }
}
