//! [`MpcPlanner`]: the receding-horizon planner flown as a [`ReferenceSource`].
//!
//! The receding-horizon loop, written once for both prediction models. Each replan (every
//! `replan_period_s` of sim time) senses the obstacles within `sensing_radius_m`, picks the
//! plan's start (the plan in hand `solve_budget_s` ahead, or the measured state when the
//! vehicle has left the tube), switches to the guidance path's goal after a stall (and,
//! after `stall_escape_s` without moving, to the furthest point of the path it sees, until it
//! is nearer the goal than before; no path at all stops the flight as unreachable), poses the
//! local problem (known obstacles kept the collision radius plus the tube away, bounds,
//! sensing ball) and hands it to its [`Formulation`]: [`Integrator`](super::Integrator)
//! (SCP over the chain of integrators, warm-started from the plan in hand, the very first
//! plan from the guidance path) or [`Quadrotor`](super::Quadrotor) (SQP over the rigid
//! body, warm-started from the plan in hand's inputs). It times the solve, queues the plan
//! (either model, as a [`FlownPlan`]) or keeps the one in hand, and after a failed or late
//! solve flies the emergency stop when the plan in hand runs into an obstacle known since.
//!
//! Invariants: every accepted plan ends at rest, stays in the flight bounds and the
//! sensing ball shrunk by the collision radius, keeps the collision radius (plus
//! `constraint_margin_m` in the QP) from every known obstacle at its knots and at every
//! checked sub-knot time, and respects the v/a/j/s limits everywhere (v and a at their
//! exact extrema). A failed, infeasible or (optionally) late solve keeps the previous
//! plan. Nothing depends on wall-clock time unless `enforce_wall_budget` is set.

mod flight;
mod guidance;
mod replan;
#[cfg(test)]
mod tests;

pub use flight::{PlannerOnlyFlight, benchmark_problem_a, fly_planner_only};

use std::collections::VecDeque;
use std::sync::Arc;

use nalgebra::Vector3;

use super::config::{PlannerConfig, PlannerModel};
use super::flown::FlownPlan;
use super::formulation::Formulation;
use super::formulation_for;
use super::guidance::GuidanceGrid;
use super::tube::{Tube, fit_per_axis};
use crate::dynamics::{State, VehicleParams};
use crate::trajectory::{
    FlatOutput, PlanLimits, PlanPreview, PlanProfile, PlannerStats, ReferenceSource,
};

/// Samples per horizon step in a preview's [`PlanProfile`].
const PROFILE_PER_STEP: usize = 1;
use crate::world::{Obstacle, World};

/// Why a planner cannot be built.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum PlannerError {
    /// Invalid configuration values (each message names its key).
    #[error("invalid planner configuration: {}", .0.join("; "))]
    Config(Vec<String>),
    /// The mission cannot be flown.
    #[error("{0}")]
    Mission(String),
}

/// How a flight ended (or why it has not yet).
#[derive(Clone, Debug, PartialEq)]
pub enum Progress {
    /// Still flying towards the goal.
    Flying,
    /// The plan start came within the goal tolerance.
    Reached,
    /// The planner stopped safely (at rest on its last plan) for the given reason.
    Stopped(String),
}

/// The receding-horizon MPC planner.
#[derive(Clone)]
pub struct MpcPlanner {
    cfg: PlannerConfig,
    world: World,
    collision_radius_m: f64,
    /// The tracking tube the plans keep clear of everything (0: perfect tracking assumed).
    tube: Option<Tube>,
    /// Replans that started from the measured state because the vehicle had left the tube.
    tube_exits: usize,
    /// Replans that kept less than the whole tube because their start was closer.
    tube_shrunk: usize,
    known: Vec<bool>,
    bounds: (Vector3<f64>, Vector3<f64>),
    goal: Vector3<f64>,
    /// Plans by take-over time; the front is flying now.
    plans: VecDeque<Arc<dyn FlownPlan>>,
    /// The prediction model and its solver (formulation 1 or 2).
    formulation: Box<dyn Formulation>,
    replan_index: u64,
    stats: PlannerStats,
    progress: Progress,
    /// Distance to the goal at the start of each replan.
    history: Vec<f64>,
    /// Start position of each replan's plan (the vehicle's, when it left the tube).
    starts: Vec<Vector3<f64>>,
    /// The vehicle's mass, kg, and gravity, m/s², when the planner was built for one.
    mass_gravity: Option<(f64, f64)>,
    guidance_on: bool,
    grid: Option<GuidanceGrid>,
    grid_marked: Vec<bool>,
    /// The guidance grid grown by the collision radius alone, searched when `grid` (grown
    /// by more) finds no path (see [`MpcPlanner::guidance_search`]).
    loose_grid: Option<GuidanceGrid>,
    loose_marked: Vec<bool>,
    /// The guidance grid that blocks by true clearance (the keep-out), searched last (see
    /// [`MpcPlanner::guidance_search`]).
    clear_grid: Option<GuidanceGrid>,
    clear_marked: Vec<bool>,
    guidance_path: Vec<Vector3<f64>>,
    guidance_goal: Option<Vector3<f64>>,
    /// While escaping a stall ([`MpcPlanner::escaping`]): the smallest distance to the goal
    /// before the stall, m.
    escape_from: Option<f64>,
    last_sense_p: Vector3<f64>,
    /// Knots of every plan start (the executed knots), for checks.
    executed_knots: Vec<Vector3<f64>>,
    qps: Vec<usize>,
    counters: FailureCounts,
}

/// Replans that kept the previous plan, by kind (their sum, less `late_discarded`, is
/// [`PlannerStats::failed_solves`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FailureCounts {
    /// QP infeasible.
    pub infeasible: usize,
    /// QP solver gave up (iteration limit, numerical error, insufficient progress).
    pub solver_errors: usize,
    /// SCP ran out of iterations without a plan that passes the continuous check.
    pub unsafe_plans: usize,
    /// Solved but over the wall-clock budget, discarded (`enforce_wall_budget` only).
    pub late_discarded: usize,
    /// Replans whose plan in hand ran into an obstacle known only now while the new solve
    /// failed or was late: the emergency stop plan took over at once.
    pub emergency_stops: usize,
}

impl MpcPlanner {
    /// Build a planner for flying from `start` to `goal` in `world` with a vehicle of
    /// collision radius `collision_radius_m`. Fails with a clear message on bad
    /// configuration values, a start or goal inside an (inflated) obstacle or a goal outside
    /// the bounds.
    ///
    /// `model = "quadrotor"` needs the vehicle's dynamics: use [`MpcPlanner::with_vehicle`].
    pub fn new(
        cfg: PlannerConfig,
        world: &World,
        start: Vector3<f64>,
        goal: Vector3<f64>,
        collision_radius_m: f64,
    ) -> Result<Self, PlannerError> {
        if cfg.model == PlannerModel::Quadrotor {
            return Err(PlannerError::Mission(
                "planner.model = \"quadrotor\" needs the vehicle (build the planner with MpcPlanner::with_vehicle)"
                    .to_string(),
            ));
        }
        let formulation = formulation_for(&cfg, None).expect("formulation 1 needs no vehicle");
        Self::build(cfg, world, start, goal, collision_radius_m, formulation)
    }

    /// Build a planner for `vehicle` (its collision radius and, for `model = "quadrotor"`,
    /// its mass, inertia, gravity and actuator limits as the prediction model). Same
    /// checks as [`MpcPlanner::new`].
    pub fn with_vehicle(
        cfg: PlannerConfig,
        world: &World,
        start: Vector3<f64>,
        goal: Vector3<f64>,
        vehicle: &VehicleParams,
    ) -> Result<Self, PlannerError> {
        let formulation = formulation_for(&cfg, Some(vehicle)).expect("a vehicle is given");
        let mut planner = Self::build(
            cfg,
            world,
            start,
            goal,
            vehicle.collision_radius_m,
            formulation,
        )?;
        planner.mass_gravity = Some((vehicle.mass_kg, vehicle.gravity_mps2));
        Ok(planner)
    }

    fn build(
        cfg: PlannerConfig,
        world: &World,
        start: Vector3<f64>,
        goal: Vector3<f64>,
        collision_radius_m: f64,
        formulation: Box<dyn Formulation>,
    ) -> Result<Self, PlannerError> {
        cfg.validate().map_err(PlannerError::Config)?;
        if !collision_radius_m.is_finite() || collision_radius_m < 0.0 {
            return Err(PlannerError::Mission(format!(
                "vehicle collision radius must be ≥ 0 (got {collision_radius_m})"
            )));
        }
        let r = collision_radius_m;
        let lo = world.bounds_min.add_scalar(r);
        let hi = world.bounds_max.add_scalar(-r);
        if (0..3).any(|i| lo[i] > hi[i]) {
            return Err(PlannerError::Mission(
                "the flight bounds are smaller than the vehicle".to_string(),
            ));
        }
        let inside = |p: &Vector3<f64>| (0..3).all(|i| p[i] >= lo[i] && p[i] <= hi[i]);
        for (name, p) in [("start", start), ("goal", goal)] {
            if !inside(&p) {
                return Err(PlannerError::Mission(format!(
                    "mission.{name} {:?} is outside the flight bounds (shrunk by the collision radius {r} m)",
                    p.as_slice()
                )));
            }
            for (i, o) in world.obstacles.iter().enumerate() {
                let d = o.signed_distance(&p);
                if d < r {
                    return Err(PlannerError::Mission(format!(
                        "mission.{name} {:?} is inside obstacle {i} ({}) inflated by the collision radius {r} m (clearance {d:.3} m)",
                        p.as_slice(),
                        o.kind_name()
                    )));
                }
            }
        }
        let first = formulation.hold(&cfg, 0.0, start);
        let n_obs = world.obstacles.len();
        Ok(Self {
            cfg,
            world: world.clone(),
            collision_radius_m: r,
            tube: None,
            tube_exits: 0,
            tube_shrunk: 0,
            known: vec![false; n_obs],
            bounds: (lo, hi),
            goal,
            plans: VecDeque::from([first]),
            formulation,
            replan_index: 0,
            stats: PlannerStats::default(),
            progress: Progress::Flying,
            history: Vec::new(),
            starts: Vec::new(),
            mass_gravity: None,
            guidance_on: false,
            grid: None,
            grid_marked: vec![false; n_obs],
            loose_grid: None,
            loose_marked: vec![false; n_obs],
            clear_grid: None,
            clear_marked: vec![false; n_obs],
            guidance_path: Vec::new(),
            guidance_goal: None,
            escape_from: None,
            last_sense_p: start,
            executed_knots: vec![start],
            qps: Vec::new(),
            counters: FailureCounts::default(),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &PlannerConfig {
        &self.cfg
    }

    /// Fly with the tracking tube `tube`: every obstacle, the flight bounds and the sensing
    /// sphere are kept `tube.radius_m` further away than the collision radius, and a replan
    /// starts from the measured state whenever the vehicle is found outside the tube; the
    /// plans' acceleration (formulation 1) or thrust (formulation 2) limits shrink to what
    /// the tube leaves ([`Tube::max_acceleration_mps2`], [`Tube::plan_thrust_n`]; under
    /// formulation 2 the per-axis limits of the emergency stop are fitted to that thrust
    /// range, [`fit_per_axis`]). Set it
    /// before the flight starts.
    pub fn set_tube(&mut self, tube: Tube) -> Result<(), PlannerError> {
        let keep = self.collision_radius_m + tube.radius_m;
        let lo = self.world.bounds_min.add_scalar(keep);
        let hi = self.world.bounds_max.add_scalar(-keep);
        let start = self.executed_knots[0];
        if (0..3).any(|i| lo[i] > hi[i] || start[i] < lo[i] || start[i] > hi[i]) {
            return Err(PlannerError::Mission(format!(
                "the tracking tube ({:.3} m) leaves no room for the start inside the flight bounds",
                tube.radius_m
            )));
        }
        self.bounds = (lo, hi);
        // Actuator limits: plans leave the thrust the disturbance rejection needs.
        // Formulation 2's plans keep inside the tube's thrust range by their own thrust
        // limits; the emergency stop (a chain-of-integrators plan braking at the per-axis
        // limits) is held there by per-axis limits fitted to it.
        let per_axis = tube.max_acceleration_mps2.or_else(|| {
            self.mass_gravity.map(|(m, g)| {
                fit_per_axis(
                    tube.plan_thrust_n.1 / m,
                    g,
                    self.cfg.max_acceleration_mps2,
                    self.cfg.vertical_acceleration_mps2(),
                )
            })
        });
        if let Some((a_h, a_z)) = per_axis {
            let a_z = a_z.min(self.cfg.vertical_acceleration_mps2()).max(1e-3);
            self.cfg.max_acceleration_mps2 = self.cfg.max_acceleration_mps2.min(a_h).max(1e-3);
            self.cfg.max_vertical_acceleration_mps2 = Some(a_z);
        }
        self.formulation.set_tube(&tube);
        self.tube = Some(tube);
        // The guidance grid is marked again with the tube (see `guidance_keep_m`).
        self.grid = None;
        self.grid_marked.iter_mut().for_each(|m| *m = false);
        self.loose_grid = None;
        self.loose_marked.iter_mut().for_each(|m| *m = false);
        self.clear_grid = None;
        self.clear_marked.iter_mut().for_each(|m| *m = false);
        self.stats.tube_radius_m = tube.radius_m;
        Ok(())
    }

    /// The tracking tube in use, if one was set.
    pub fn tube(&self) -> Option<&Tube> {
        self.tube.as_ref()
    }

    /// Tube radius, m (0 without a tube).
    pub fn tube_radius_m(&self) -> f64 {
        self.tube.map_or(0.0, |t| t.radius_m)
    }

    /// Replans so far that started from the measured state (the vehicle had left the tube).
    pub fn tube_exits(&self) -> usize {
        self.tube_exits
    }

    /// Replans that kept less than the whole tube from an obstacle because their start was
    /// already closer to it than the collision radius plus the tube.
    pub fn tube_shrunk_replans(&self) -> usize {
        self.tube_shrunk
    }

    /// Distance every plan keeps from the true obstacle surfaces: the collision radius plus
    /// the tube, m.
    fn keep_out_m(&self) -> f64 {
        self.collision_radius_m + self.tube_radius_m()
    }

    /// How far the guidance grid grows each obstacle. Formulation 2's grid keeps what its
    /// plans keep, the keep-out and the constraint margin: a gap its plans may not pass is
    /// no way through (forest seed 14 in wind stalled in front of one narrower than twice
    /// the keep-out; seeds 92 under model error 0.1 and 22 and 88 under both disturbances
    /// hovered for good in front of paths whose cells kept the keep-out but not the
    /// margin). Formulation 1, which still lets its keep-out shrink near obstacles, grows
    /// by the collision radius, so its flights stay as they were.
    fn guidance_keep_m(&self) -> f64 {
        if self.formulation.model() == PlannerModel::Quadrotor {
            self.keep_out_m() + self.cfg.constraint_margin_m
        } else {
            self.collision_radius_m
        }
    }

    /// How the flight stands.
    pub fn progress(&self) -> &Progress {
        &self.progress
    }

    /// Whether the planner has finished (goal reached or stopped); the last plan then
    /// brings the vehicle to rest.
    pub fn finished(&self) -> bool {
        self.progress != Progress::Flying
    }

    /// Start positions of every accepted plan (the knots the vehicle is sent through).
    pub fn executed_knots(&self) -> &[Vector3<f64>] {
        &self.executed_knots
    }

    /// Replans that kept the previous plan, by kind.
    pub fn failure_counts(&self) -> FailureCounts {
        self.counters
    }

    /// QPs solved per replan.
    pub fn qps_per_replan(&self) -> &[usize] {
        &self.qps
    }

    /// QPs solved so far by updating the previous clarabel solver in place (the same
    /// sparsity), and by a new solver.
    pub fn qp_counts(&self) -> (usize, usize) {
        self.formulation.qp_counts()
    }

    /// Which obstacles the planner knows.
    pub fn known(&self) -> &[bool] {
        &self.known
    }

    /// The plan flying at sim time `t_s` (the latest one that has taken over).
    pub fn plan_at(&self, t_s: f64) -> &dyn FlownPlan {
        self.shared_plan_at(t_s).as_ref()
    }

    /// [`MpcPlanner::plan_at`] as the queue holds it (a replan keeps the plan in hand while
    /// it changes the planner).
    fn shared_plan_at(&self, t_s: f64) -> &Arc<dyn FlownPlan> {
        self.plans
            .iter()
            .rev()
            .find(|p| p.t0_s() <= t_s + 1e-12)
            .unwrap_or_else(|| self.plans.front().expect("at least one plan"))
    }

    /// The limits the plans keep now (after the tube shrank them).
    pub fn plan_limits(&self) -> PlanLimits {
        let c = &self.cfg;
        let inputs = self.formulation.input_limits();
        let chain = inputs.is_none();
        PlanLimits {
            velocity_mps: c.max_velocity_mps,
            acceleration_mps2: chain
                .then(|| (c.max_acceleration_mps2, c.vertical_acceleration_mps2())),
            jerk_mps3: chain.then_some(c.max_jerk_mps3),
            snap_mps4: chain.then_some(c.max_snap_mps4),
            thrust_n: inputs.map(|i| i.0),
            moment_nm: inputs.map(|i| i.1),
        }
    }

    /// `plan` sampled [`PROFILE_PER_STEP`] times per step over its horizon and once more
    /// just before each step's end (so a piecewise-constant input draws as steps), with the
    /// limits it keeps; the inputs only for a rigid-body plan.
    fn profile(&self, plan: &dyn FlownPlan) -> PlanProfile {
        let (t0, end) = (plan.t0_s(), plan.end_s());
        let steps = self.cfg.steps.clamp(1, 1 << 10);
        let dt = (end - t0) / steps as f64;
        // Exactly as long as needed: a flight's history keeps one profile per plan.
        let n = steps * (PROFILE_PER_STEP + 1);
        let quad = plan.as_quadrotor();
        let (chain, rigid) = if quad.is_some() { (0, n) } else { (n, 0) };
        let mut f = PlanProfile {
            t_s: Vec::with_capacity(n),
            v: Vec::with_capacity(n),
            a: Vec::with_capacity(chain),
            j: Vec::with_capacity(chain),
            s: Vec::with_capacity(chain),
            thrust_n: Vec::with_capacity(rigid),
            moment_nm: Vec::with_capacity(rigid),
            limits: self.plan_limits(),
        };
        let times = (0..steps).flat_map(|k| {
            let a = t0 + dt * k as f64;
            (0..PROFILE_PER_STEP)
                .map(move |i| a + dt * i as f64 / PROFILE_PER_STEP as f64)
                .chain(std::iter::once(a + dt * (1.0 - 1e-6)))
        });
        let v3 = |x: Vector3<f64>| [x.x as f32, x.y as f32, x.z as f32];
        for t in times {
            let r = plan.sample(t);
            f.t_s.push((t - t0) as f32);
            f.v.push(v3(r.v));
            match quad {
                Some(q) => {
                    let u = q.input_at(t);
                    f.thrust_n.push(u.thrust_n as f32);
                    f.moment_nm.push(v3(u.moment_body_nm));
                }
                None => {
                    f.a.push(v3(r.a));
                    f.j.push(v3(r.j));
                    f.s.push(v3(r.s));
                }
            }
        }
        f
    }

    /// Every plan still queued (the flying one first).
    pub fn plans(&self) -> impl Iterator<Item = &dyn FlownPlan> {
        self.plans.iter().map(|p| p.as_ref())
    }

    fn sense(&mut self, p: &Vector3<f64>) {
        self.last_sense_p = *p;
        for (i, o) in self.world.obstacles.iter().enumerate() {
            if !self.known[i] && o.intersects_sphere(p, self.cfg.sensing_radius_m) {
                self.known[i] = true;
            }
        }
    }

    /// The configuration, to change between replans (tests, live tuning): it takes effect at
    /// the next replan. Values are not re-validated.
    pub fn config_mut(&mut self) -> &mut PlannerConfig {
        &mut self.cfg
    }

    /// Add an obstacle to the world the planner senses (one that appears during the
    /// flight); it becomes known once it intersects the sensing sphere at a replan.
    pub fn add_obstacle(&mut self, obstacle: Obstacle) {
        self.world.obstacles.push(obstacle);
        self.known.push(false);
        self.grid_marked.push(false);
        self.loose_marked.push(false);
        self.clear_marked.push(false);
    }

    /// Drop plans that have been superseded by time `t_s`.
    fn advance(&mut self, t_s: f64) {
        while self.plans.len() > 1 && self.plans[1].t0_s() <= t_s + 1e-12 {
            self.plans.pop_front();
        }
    }

    /// Next scheduled replan time, s.
    pub fn next_replan_s(&self) -> f64 {
        self.replan_index as f64 * self.cfg.replan_period_s
    }
}

impl ReferenceSource for MpcPlanner {
    fn reference(&mut self, t_s: f64, state: &State) -> FlatOutput {
        while !self.finished() && t_s + 1e-9 >= self.next_replan_s() {
            let tr = self.next_replan_s();
            self.replan(tr, state);
            self.replan_index += 1;
        }
        self.advance(t_s);
        self.plan_at(t_s).sample(t_s)
    }

    fn duration(&self) -> Option<f64> {
        None
    }

    fn preview(&self) -> Option<PlanPreview> {
        let plan = self.plans.back().expect("at least one plan");
        Some(PlanPreview {
            knots: plan.knot_positions(),
            curve: plan.curve(8),
            sensing_radius_m: self.cfg.sensing_radius_m,
            known_obstacles: self.known.clone(),
            guidance_goal: self.guidance_goal,
            guidance_path: self.guidance_path.clone(),
            tube_radius_m: self.tube_radius_m(),
            profile: self.profile(plan.as_ref()),
        })
    }

    fn stats(&self) -> Option<PlannerStats> {
        Some(self.stats.clone())
    }

    fn revision(&self) -> u64 {
        self.replan_index
    }

    fn stopped(&self) -> bool {
        matches!(self.progress, Progress::Stopped(_))
    }
    fn clone_source(&self) -> Option<Box<dyn ReferenceSource>> {
        Some(Box::new(self.clone()))
    }
}
