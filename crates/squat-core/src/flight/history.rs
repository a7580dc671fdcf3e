//! The recorded history of a flight and what it shows at any recorded instant.
//!
//! [`History`] keeps every controller step's [`Sample`] (state, reference, command,
//! applied input, errors, clearance) as plain f64 structs, and, for planner scenarios,
//! every plan the planner published with the obstacles it knew then. [`History::frame_at`]
//! gives a [`Frame`]: the data a scene and a HUD are built from, equal to what a fresh
//! flight stopped at that instant shows.

use std::borrow::Cow;
use std::sync::Arc;

use crate::dynamics::{State, VehicleParams};
use crate::scenario::Scenario;
use crate::sim::{RealSample, Sample, Simulation, StopReason};
use crate::trajectory::PlanPreview;
use crate::world::World;

use super::event::Event;

/// The planner's counters at one instant, for the HUD.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PlannerStatus {
    /// Replans attempted.
    pub replans: usize,
    /// Failed or infeasible solves.
    pub failed_solves: usize,
    /// Solves over budget.
    pub late_solves: usize,
    /// Why the planner stopped, if it did.
    pub stop_reason: Option<String>,
}

impl PlannerStatus {
    /// The planner status of a running simulation (`None` without a planner).
    pub fn of(sim: &Simulation) -> Option<Self> {
        sim.planner_stats().map(|s| Self {
            replans: s.replans,
            failed_solves: s.failed_solves,
            late_solves: s.late_solves,
            stop_reason: s.stop_reason,
        })
    }

    /// One line for the HUD.
    pub fn line(&self) -> String {
        match &self.stop_reason {
            Some(r) => format!("planner stopped: {r}"),
            None => format!(
                "replans {} (failed {}, late {})",
                self.replans, self.failed_solves, self.late_solves
            ),
        }
    }
}

/// A plan the planner published, and what it knew when it made it.
#[derive(Clone, Debug)]
pub struct PlanRecord {
    /// Number of controller steps flown when the plan was the latest (it shows from here).
    pub from_step: u64,
    /// The plan, the obstacles known and the guidance. The guidance path is shared with the
    /// previous record when it did not change.
    pub preview: PlanPreviewShared,
    /// Counters at that time.
    pub status: PlannerStatus,
}

/// A [`PlanPreview`] whose large, rarely changing parts are shared between records.
#[derive(Clone, Debug)]
pub struct PlanPreviewShared {
    /// Planned knots, m.
    pub knots: Vec<nalgebra::Vector3<f64>>,
    /// The plan's curve, m.
    pub curve: Vec<nalgebra::Vector3<f64>>,
    /// Sensing radius, m.
    pub sensing_radius_m: f64,
    /// Known obstacles (shared while unchanged).
    pub known_obstacles: Arc<Vec<bool>>,
    /// Guidance goal.
    pub guidance_goal: Option<nalgebra::Vector3<f64>>,
    /// Guidance path (shared while unchanged).
    pub guidance_path: Arc<Vec<nalgebra::Vector3<f64>>>,
    /// Radius of the tracking tube around the plan (0: none), m.
    pub tube_radius_m: f64,
    /// The plan's states and inputs over its horizon (shared between copies).
    pub profile: Arc<crate::trajectory::PlanProfile>,
}

impl PlanPreviewShared {
    /// Wrap `p`, sharing the parts equal to `prev`'s.
    pub fn new(p: PlanPreview, prev: Option<&PlanPreviewShared>) -> Self {
        let known = match prev {
            Some(q) if *q.known_obstacles == p.known_obstacles => q.known_obstacles.clone(),
            _ => Arc::new(p.known_obstacles),
        };
        let guidance = match prev {
            Some(q) if *q.guidance_path == p.guidance_path => q.guidance_path.clone(),
            _ => Arc::new(p.guidance_path),
        };
        Self {
            knots: p.knots,
            curve: p.curve,
            sensing_radius_m: p.sensing_radius_m,
            known_obstacles: known,
            guidance_goal: p.guidance_goal,
            guidance_path: guidance,
            tube_radius_m: p.tube_radius_m,
            profile: Arc::new(p.profile),
        }
    }

    /// As a plain preview.
    pub fn to_preview(&self) -> PlanPreview {
        PlanPreview {
            knots: self.knots.clone(),
            curve: self.curve.clone(),
            sensing_radius_m: self.sensing_radius_m,
            known_obstacles: (*self.known_obstacles).clone(),
            guidance_goal: self.guidance_goal,
            guidance_path: (*self.guidance_path).clone(),
            tube_radius_m: self.tube_radius_m,
            profile: (*self.profile).clone(),
        }
    }

    fn heap_bytes(&self, prev: Option<&PlanPreviewShared>) -> usize {
        let v3 = std::mem::size_of::<nalgebra::Vector3<f64>>();
        let mut b = (self.knots.capacity() + self.curve.capacity()) * v3;
        if prev.is_none_or(|q| !Arc::ptr_eq(&q.known_obstacles, &self.known_obstacles)) {
            b += self.known_obstacles.capacity();
        }
        if prev.is_none_or(|q| !Arc::ptr_eq(&q.guidance_path, &self.guidance_path)) {
            b += self.guidance_path.capacity() * v3;
        }
        let f = &*self.profile;
        let rows = [&f.v, &f.a, &f.j, &f.s, &f.moment_nm];
        b += (f.t_s.capacity() + f.thrust_n.capacity()) * 4;
        b + rows.iter().map(|r| r.capacity() * 12).sum::<usize>()
    }
}

/// What one instant of a flight shows: everything a scene and a HUD are built from.
#[derive(Clone, Debug)]
pub struct Frame<'a> {
    /// The scenario flown.
    pub scenario: &'a Scenario,
    /// The true world.
    pub world: &'a World,
    /// The nominal vehicle.
    pub vehicle: &'a VehicleParams,
    /// Controller steps flown.
    pub step: u64,
    /// Sim time, s.
    pub t_s: f64,
    /// The vehicle's state at `t_s`.
    pub state: State,
    /// Every recorded step before `t_s` (empty when a simulation records nothing).
    pub telemetry: &'a [Sample],
    /// The latest step taken (its input is the one applied now).
    pub last: Option<&'a Sample>,
    /// The latest step's real-vehicle record (estimate, rotor speeds), when modelled.
    pub last_real: Option<&'a RealSample>,
    /// The planner's latest plan at `t_s`.
    pub preview: Option<Cow<'a, PlanPreview>>,
    /// The planner's counters at `t_s`.
    pub planner: Option<PlannerStatus>,
    /// Whether the vehicle had touched an obstacle by `t_s`.
    pub collided: bool,
    /// The reference is a fixed trajectory (not a planner).
    pub fixed_reference: bool,
}

impl<'a> Frame<'a> {
    /// The current instant of a running simulation.
    pub fn of_sim(sim: &'a Simulation) -> Self {
        Self {
            scenario: sim.scenario(),
            world: sim.world(),
            vehicle: sim.vehicle(),
            step: sim.steps(),
            t_s: sim.time(),
            state: *sim.state(),
            telemetry: sim.telemetry(),
            last: sim.last_sample(),
            last_real: sim.last_real_sample(),
            preview: sim.plan_preview().map(Cow::Owned),
            planner: PlannerStatus::of(sim),
            collided: sim.collided(),
            fixed_reference: sim.has_fixed_reference(),
        }
    }

    /// The latest step taken.
    pub fn last_sample(&self) -> Option<&'a Sample> {
        self.last
    }
}

/// The recorded history of one flight.
#[derive(Clone, Debug)]
pub struct History {
    /// The scenario flown (as loaded, before any event).
    pub scenario: Scenario,
    /// The true world.
    pub world: World,
    /// The nominal vehicle.
    pub vehicle: VehicleParams,
    /// Controller period, s.
    pub period_s: f64,
    /// Planned duration of the flight, s.
    pub duration_hint_s: f64,
    /// Whether the reference is a fixed trajectory.
    pub fixed_reference: bool,
    /// Every controller step.
    pub samples: Vec<Sample>,
    /// The real vehicle's record of every step (empty for an ideal vehicle).
    pub real_samples: Vec<RealSample>,
    /// Every published plan, by `from_step`.
    pub plans: Vec<PlanRecord>,
    /// Events applied (or scheduled), by step.
    pub events: Vec<Event>,
    /// The state after the last recorded step.
    pub final_state: State,
    /// Time of the first collision, s.
    pub first_collision_s: Option<f64>,
    /// Why the flight stopped (or `Running`).
    pub stop: StopReason,
}

impl History {
    /// A copy of everything but the samples and plans.
    pub fn clone_header(&self) -> History {
        History {
            scenario: self.scenario.clone(),
            world: self.world.clone(),
            vehicle: self.vehicle.clone(),
            period_s: self.period_s,
            duration_hint_s: self.duration_hint_s,
            fixed_reference: self.fixed_reference,
            samples: Vec::new(),
            real_samples: Vec::new(),
            plans: Vec::new(),
            events: self.events.clone(),
            final_state: self.final_state,
            first_collision_s: self.first_collision_s,
            stop: self.stop,
        }
    }

    /// Controller steps recorded.
    pub fn steps(&self) -> u64 {
        self.samples.len() as u64
    }

    /// Sim time of the last recorded instant, s.
    pub fn end_s(&self) -> f64 {
        self.steps() as f64 * self.period_s
    }

    /// The step a simulation run with `run_until(t_s)` stops at, clamped to the record.
    pub fn step_at(&self, t_s: f64) -> u64 {
        if !t_s.is_finite() || t_s <= 0.0 {
            return 0;
        }
        // The smallest n with n · period ≥ t − 1e-9, as `Simulation::run_until` steps.
        let lim = t_s - 1e-9;
        let mut n = (lim / self.period_s).ceil().max(0.0) as u64;
        while n > 0 && (n - 1) as f64 * self.period_s >= lim {
            n -= 1;
        }
        while (n as f64) * self.period_s < lim {
            n += 1;
        }
        n.min(self.steps())
    }

    /// State after `n` steps.
    pub fn state_at_step(&self, n: u64) -> State {
        self.samples
            .get(n as usize)
            .map_or(self.final_state, |s| s.state)
    }

    /// The plan record showing after `n` steps.
    pub fn plan_at_step(&self, n: u64) -> Option<&PlanRecord> {
        let i = self.plans.partition_point(|r| r.from_step <= n);
        i.checked_sub(1).map(|i| &self.plans[i])
    }

    /// What the flight showed after `n` steps (clamped to the record).
    pub fn frame_at_step(&self, n: u64) -> Frame<'_> {
        let n = n.min(self.steps());
        let t_s = n as f64 * self.period_s;
        let plan = self.plan_at_step(n);
        Frame {
            scenario: &self.scenario,
            world: &self.world,
            vehicle: &self.vehicle,
            step: n,
            t_s,
            state: self.state_at_step(n),
            telemetry: &self.samples[..n as usize],
            last: n.checked_sub(1).map(|i| &self.samples[i as usize]),
            last_real: n
                .checked_sub(1)
                .and_then(|i| self.real_samples.get(i as usize)),
            preview: plan.map(|p| Cow::Owned(p.preview.to_preview())),
            planner: plan.map(|p| p.status.clone()),
            collided: self.first_collision_s.is_some_and(|c| c <= t_s + 1e-12),
            fixed_reference: self.fixed_reference,
        }
    }

    /// What the flight showed at sim time `t_s` (the step `run_until(t_s)` stops at).
    pub fn frame_at(&self, t_s: f64) -> Frame<'_> {
        self.frame_at_step(self.step_at(t_s))
    }

    /// Heap bytes held by the record (samples, plans, events), for the memory figure.
    fn heap_bytes(&self) -> usize {
        let mut b = self.samples.capacity() * std::mem::size_of::<Sample>();
        b += self.real_samples.capacity() * std::mem::size_of::<RealSample>();
        b += self.plans.capacity() * std::mem::size_of::<PlanRecord>();
        let mut prev: Option<&PlanPreviewShared> = None;
        for r in &self.plans {
            b += r.preview.heap_bytes(prev);
            b += r.status.stop_reason.as_ref().map_or(0, String::capacity);
            prev = Some(&r.preview);
        }
        b += self.events.capacity() * std::mem::size_of::<Event>();
        b
    }

    /// Heap bytes per recorded controller step.
    pub fn bytes_per_step(&self) -> f64 {
        self.heap_bytes() as f64 / self.steps().max(1) as f64
    }
}
