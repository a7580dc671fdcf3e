//! [`MpcPlanner`]: the receding-horizon planner flown as a [`ReferenceSource`].
//!
//! The receding-horizon loop, written once for both prediction models. Each replan (every
//! `replan_period_s` of sim time) senses the obstacles within `sensing_radius_m`, picks the
//! plan's start (the plan in hand `solve_budget_s` ahead, or the measured state when the
//! vehicle has left the tube), switches to the guidance path's goal after a stall, poses the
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

use std::collections::VecDeque;
use std::sync::Arc;
use std::time::Instant;

use nalgebra::Vector3;

use super::config::{PlannerConfig, PlannerModel};
use super::flown::{ChainState, FlownPlan};
use super::formulation::{Formulation, LocalProblem, Replan, SolveFailure, Solved};
use super::formulation_for;
use super::guidance::{GuidanceGrid, paced_along, point_along};
use super::integrator::Plan;
use super::integrator::qp::{Cut, QpProblem, QpSettings};
use super::tube::{Tube, fit_per_axis};
use crate::dynamics::{State, VehicleParams};
use crate::trajectory::{FlatOutput, PlanPreview, PlannerStats, ReferenceSource};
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
    guidance_path: Vec<Vector3<f64>>,
    guidance_goal: Option<Vector3<f64>>,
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
            guidance_path: Vec::new(),
            guidance_goal: None,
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

    /// Replan now (sim time `t_s`, vehicle state `state`). Normally driven by
    /// [`ReferenceSource::reference`].
    pub fn replan(&mut self, t_s: f64, state: &State) {
        self.sense(&state.p);
        let t_start = t_s + self.cfg.solve_budget_s;
        let current = Arc::clone(self.shared_plan_at(t_start));
        let mut x0 = current.chain_state_at(t_start);
        // Outside the tube the vehicle no longer follows the plan within the bound the
        // constraints assume: plan from where it is (its measured offset from the reference,
        // carried to the plan's start).
        let offset = self.tube.and_then(|tube| {
            let r = self.plan_at(t_s).sample(t_s);
            let dp = state.p - r.p;
            (dp.norm() > tube.radius_m).then_some((dp, state.v - r.v))
        });
        if let Some((dp, dv)) = offset {
            x0.p += dp;
            x0.v += dv;
            self.tube_exits += 1;
        }
        let d_goal = (x0.p - self.goal).norm();
        if d_goal <= self.cfg.goal_tolerance_m {
            self.progress = Progress::Reached;
            return;
        }
        self.history.push(d_goal);
        self.starts.push(x0.p);
        self.update_guidance(&x0.p);
        if self.finished() {
            return;
        }
        let goal = self.guidance_goal.unwrap_or(self.goal);
        let r = self.cfg.sensing_radius_m;
        let ball = if r.is_finite() {
            Some((state.p, r - self.keep_out_m()))
        } else {
            None
        };
        // Guided cold start whenever no plan has been accepted yet (formulations that ask).
        let no_plan_yet = current.as_integrator().is_some_and(|p| p.steps() == 0);
        // While no plan has been accepted, the tries take turns: the guess along the
        // guidance path at half the speed limit, the hold (a guidance path the first QP
        // cannot follow must not keep the vehicle at the start), and the guess along the
        // path paced within the axis limits (see [`MpcPlanner::cold_guess`]).
        let turn = self.stats.failed_solves % 3;
        let cold_guess = if no_plan_yet
            && turn != 1
            && self.cfg.guided_cold_start
            && self.formulation.wants_cold_guess()
        {
            self.cold_guess(&x0, &goal, turn == 2)
        } else {
            None
        };
        let obstacles: Vec<&Obstacle> = self
            .world
            .obstacles
            .iter()
            .zip(&self.known)
            .filter(|(_, k)| **k)
            .map(|(o, _)| o)
            .collect();
        // A plan that starts inside the tube of an obstacle (a start placed within the
        // collision radius plus the tube of one) could not keep it at its first knots: that
        // replan keeps only the clearance its start has (the error is still small so close
        // to where the vehicle started at rest). See [`kept_tube_m`].
        let keep_out = {
            let r = self.collision_radius_m;
            let clearance = |p: &Vector3<f64>| {
                obstacles
                    .iter()
                    .map(|o| o.signed_distance(p) - r)
                    .fold(f64::INFINITY, f64::min)
            };
            let mut c0 = clearance(&x0.p);
            // Likewise a goal closer than that to an obstacle, on the last approach.
            if (x0.p - self.goal).norm() < self.cfg.sensing_radius_m {
                c0 = c0.min(clearance(&self.goal));
            }
            let tube = self.tube_radius_m();
            let m = self.cfg.constraint_margin_m;
            let usable = if self.formulation.model() == PlannerModel::Quadrotor {
                kept_tube_m(tube, c0, m)
            } else {
                // Formulation 1's obstacle rows are hard and margined: a start at rest
                // closer than the tube plus the margin would make its first QP infeasible
                // (forest seeds 6, 62 and 83 in wind then failed every solve), so it keeps
                // two margins' room, as before, and still loses up to a margin per replan
                // while riding on its keep-out (no collision measured).
                tube.min((c0 - 2.0 * m).max(0.0))
            };
            if usable < tube {
                self.tube_shrunk += 1;
            }
            r + usable
        };
        let clock = Instant::now();
        // (plan, QPs, interior-point iterations) or a failure.
        // The bounds keep the constraint margin, as the obstacles do.
        let bounds = margined_bounds(
            self.bounds.0,
            self.bounds.1,
            self.cfg.constraint_margin_m,
            &[x0.p, goal],
        );
        let replan = Replan {
            problem: LocalProblem {
                start: x0,
                t0_s: t_start,
                goal,
                obstacles,
                radius_m: keep_out,
                bounds,
                ball,
            },
            current: current.as_ref(),
            offset,
            first: self.replan_index == 0,
            stuck: self.stuck(),
            cold_guess,
        };
        let result = self.formulation.solve(&self.cfg, &replan);
        let wall_s = clock.elapsed().as_secs_f64();
        self.stats.replans += 1;
        self.stats.solve_ms.push(wall_s * 1e3);
        self.stats.solve_t_s.push(t_s);
        // With a zero budget (idealised instantaneous solves) the only deadline left is the
        // next replan.
        let deadline_s = if self.cfg.solve_budget_s > 0.0 {
            self.cfg.solve_budget_s
        } else {
            self.cfg.replan_period_s
        };
        let late = wall_s > deadline_s;
        if late {
            self.stats.late_solves += 1;
        }
        match result {
            Ok(Solved {
                plan,
                qps,
                iterations,
            }) => {
                self.stats.qp_iterations.push(iterations);
                self.qps.push(qps);
                if late && self.cfg.enforce_wall_budget {
                    self.counters.late_discarded += 1;
                    self.stop_if_unsafe(t_s);
                    return;
                }
                self.executed_knots.push(plan.start_position());
                // Plans taking over after this one are superseded.
                while self.plans.len() > 1 && self.plans.back().is_some_and(|p| p.t0_s() >= t_start)
                {
                    self.plans.pop_back();
                }
                self.plans.push_back(plan);
            }
            Err(f) => {
                match f {
                    SolveFailure::Infeasible(_) => self.counters.infeasible += 1,
                    SolveFailure::Solver(_) => self.counters.solver_errors += 1,
                    SolveFailure::Unsafe => self.counters.unsafe_plans += 1,
                }
                self.stats.failed_solves += 1;
                self.stats.qp_iterations.push(0);
                self.qps.push(0);
                self.stop_if_unsafe(t_s);
            }
        }
    }

    /// The plans in hand from `t_s` on, sampled every 20 ms, against the known obstacles
    /// and the flight bounds: the smallest clearance of the vehicle's sphere plus the
    /// tube, m.
    fn clearance_ahead(&self, t_s: f64, plan: Option<&dyn FlownPlan>) -> f64 {
        let r = self.keep_out_m();
        let end = plan.map_or_else(
            || self.plans.back().map_or(t_s, |p| p.end_s()),
            |p| p.end_s(),
        );
        let n = (((end - t_s) / 0.02).ceil().max(0.0) as usize).min(100_000);
        let mut worst = f64::INFINITY;
        for i in 0..=n {
            let t = (t_s + i as f64 * 0.02).min(end);
            let p = plan.unwrap_or_else(|| self.plan_at(t)).sample(t).p;
            let (lo, hi) = self.bounds;
            worst = worst.min((p - lo).min()).min((hi - p).min());
            for (o, _) in self
                .world
                .obstacles
                .iter()
                .zip(&self.known)
                .filter(|(_, k)| **k)
            {
                worst = worst.min(o.signed_distance(&p) - r);
            }
        }
        worst
    }

    /// After a failed or discarded solve: if the plans in hand now run into an obstacle
    /// sensed since they were made, fly the emergency stop plan from `t_s` on (when it is
    /// clear of the known obstacles, or at least clearer than the plans in hand).
    fn stop_if_unsafe(&mut self, t_s: f64) {
        let ahead = self.clearance_ahead(t_s, None);
        if ahead >= 0.0 {
            return;
        }
        let Some(stop) = self.emergency_stop_plan(t_s) else {
            return;
        };
        let stop: Arc<dyn FlownPlan> = Arc::new(stop);
        if self.clearance_ahead(t_s, Some(stop.as_ref())) > ahead {
            while self.plans.len() > 1 && self.plans.back().is_some_and(|p| p.t0_s() >= t_s) {
                self.plans.pop_back();
            }
            self.plans.push_back(stop);
            self.counters.emergency_stops += 1;
        }
    }

    /// The emergency stop from the reference at `t_s`: a chain-of-integrators plan that
    /// brakes along the current velocity as hard as the v/a/j/s limits allow (its knots are
    /// pulled to the point a constant maximum deceleration would stop at, kept inside the
    /// flight bounds) and ends at rest. It keeps the flight bounds the plans keep (shrunk by
    /// the collision radius, the tube and the margin) at its knots and at
    /// `subknot_samples` points inside every step: braking along a descending velocity must
    /// not take the vehicle through the floor. No obstacle constraints: it is only flown
    /// when the plan in hand is worse. When no stop inside the bounds exists within the
    /// limits, the unbounded stop; `None` if that QP fails too.
    pub fn emergency_stop_plan(&self, t_s: f64) -> Option<Plan> {
        let x = self.plan_at(t_s).chain_state_at(t_s);
        let n = self.cfg.steps;
        let dt = self.cfg.dt_s();
        let a = self
            .cfg
            .max_acceleration_mps2
            .min(self.cfg.vertical_acceleration_mps2());
        let speed = x.v.norm();
        let (lo, hi) = margined_bounds(
            self.bounds.0,
            self.bounds.1,
            self.cfg.constraint_margin_m,
            &[x.p],
        );
        let along = x.p + x.v * (speed / (2.0 * a));
        let goal = Vector3::from_fn(|i, _| along[i].clamp(lo[i], hi[i]));
        let m = self.cfg.subknot_samples;
        let mut cuts = Vec::with_capacity(6 * n * (m + 1));
        for k in 0..n {
            for i in 1..=m + 1 {
                let tau_s = dt * i as f64 / (m + 1) as f64;
                for ax in 0..3 {
                    let e = Vector3::ith(ax, 1.0);
                    cuts.push(Cut {
                        step: k,
                        tau_s,
                        order: 0,
                        normal: e,
                        rhs: lo[ax],
                    });
                    cuts.push(Cut {
                        step: k,
                        tau_s,
                        order: 0,
                        normal: -e,
                        rhs: -hi[ax],
                    });
                }
            }
        }
        let mut qp = QpProblem {
            start: x,
            goal,
            dt_s: dt,
            steps: n,
            position_weight: 1.0,
            snap_weight: 1e-6,
            terminal_weight: 0.0,
            limits: [
                self.cfg.max_velocity_mps.max(speed),
                self.cfg.max_acceleration_mps2,
                self.cfg.max_jerk_mps3,
                self.cfg.max_snap_mps4,
            ],
            vertical_acceleration: self.cfg.vertical_acceleration_mps2(),
            cuts,
            ball: None,
            ball_points: Vec::new(),
            bound_mask: None,
        };
        let settings = QpSettings {
            tolerance: 1e-6,
            gap_tolerance: 1e-6,
            max_iterations: 200,
            iterative_refinement: true,
            equilibrate: true,
        };
        let sol = qp.solve(&settings).or_else(|_| {
            qp.cuts.clear();
            qp.goal = along;
            qp.solve(&settings)
        });
        Some(Plan::rollout(t_s, dt, x, sol.ok()?.snaps))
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
    }

    /// The guidance grid with every known obstacle marked (grown by
    /// [`MpcPlanner::guidance_keep_m`]).
    fn marked_grid(&mut self) -> &GuidanceGrid {
        let keep = self.guidance_keep_m();
        self.grid_grown_by(false, keep)
    }

    /// The guidance grid `loose` (grown by the collision radius alone) or the main one,
    /// grown by `keep_m`, with every known obstacle marked. A start's line of sight keeps
    /// what the plans keep: collision radius, tube and constraint margin.
    fn grid_grown_by(&mut self, loose: bool, keep_m: f64) -> &GuidanceGrid {
        let sight = self.keep_out_m() + self.cfg.constraint_margin_m - keep_m;
        let (slot, marked) = if loose {
            (&mut self.loose_grid, &mut self.loose_marked)
        } else {
            (&mut self.grid, &mut self.grid_marked)
        };
        let grid = slot.get_or_insert_with(|| {
            let mut g = GuidanceGrid::new(self.bounds.0, self.bounds.1, self.cfg.guidance_cell_m);
            g.set_sight_margin(sight);
            g
        });
        for (i, o) in self.world.obstacles.iter().enumerate() {
            if self.known[i] && !marked[i] {
                grid.mark_grown(o, keep_m);
                marked[i] = true;
            }
        }
        grid
    }

    /// The guidance path from `p` to the goal: through the grid grown by the whole keep-out
    /// where one exists, else (formulation 2, whose grid keeps the tube too) through the
    /// grid grown by the collision radius alone. The wider grid is conservative twice over
    /// (its inflated ellipsoids are supersets, and a cell is blocked by its centre), so a
    /// vehicle that flew into a pocket through a gap its plans could pass can find the
    /// pocket sealed in it: forest seeds 57 and 88 under model error 0.1 (a 0.16 m tube)
    /// and 25 in wind stopped there with "guidance search exhausted". The path is only the
    /// planner's intermediate goal; every plan still keeps the whole keep-out.
    fn guidance_search(&mut self, p: &Vector3<f64>) -> Option<Vec<Vector3<f64>>> {
        let goal = self.goal;
        if let Some(path) = self.marked_grid().search(p, &goal) {
            return Some(path);
        }
        let r = self.collision_radius_m;
        if self.guidance_keep_m() <= r {
            return None;
        }
        self.grid_grown_by(true, r).search(p, &goal)
    }

    /// First-plan guess ([`Replan::cold_guess`], the knot positions from the start's knot
    /// on, one step apart): the knots move along the guidance path at half the speed limit,
    /// or, `paced`, at up to half the speed limit but each no further from the start on any
    /// axis than a plan from rest could go and stop within that knot's time under the
    /// per-axis acceleration limits ([`paced_along`]). The first QP's obstacle cuts are
    /// linearised at these knots, so a guess that outruns the limits can pose tangent planes
    /// no plan reaches in time: forest seed 61's guidance path dives 1.75 m under an
    /// ellipsoid, and with a tube (0.56 m/s² of vertical acceleration left under model
    /// error 0.1) the cuts of the obstacle above asked for a descent no plan can make;
    /// every first plan from that guess, and from the hold, was infeasible. The unpaced
    /// guess is tried first: it serves the other worlds, whose flights stay as they were.
    fn cold_guess(
        &mut self,
        x0: &ChainState,
        goal: &Vector3<f64>,
        paced: bool,
    ) -> Option<Vec<Vector3<f64>>> {
        let path = self.marked_grid().search(&x0.p, goal)?;
        let dt = self.cfg.dt_s();
        let speed = 0.5 * self.cfg.max_velocity_mps;
        let arc: Vec<f64> = if paced {
            let accel = Vector3::new(
                self.cfg.max_acceleration_mps2,
                self.cfg.max_acceleration_mps2,
                self.cfg.vertical_acceleration_mps2(),
            );
            paced_along(&path, speed, &accel, dt, self.cfg.steps)
        } else {
            (0..=self.cfg.steps)
                .map(|k| speed * dt * k as f64)
                .collect()
        };
        Some(arc.into_iter().map(|s| point_along(&path, s)).collect())
    }

    /// Whether the guidance is on and the plan starts of the last `stall_replans` replans
    /// have stayed within `stall_progress_m` of the one before them: the vehicle is not
    /// moving along the guidance path. A formulation whose few iterations per replan end
    /// on no plan that passes its check again and again (formulation 2 warm-starts each
    /// replan from the plan in hand, here the hover) would hold it there for good.
    fn stuck(&self) -> bool {
        let w = self.cfg.stall_replans;
        if !self.guidance_on || self.starts.len() <= w {
            return false;
        }
        let recent = &self.starts[self.starts.len() - w - 1..];
        recent
            .iter()
            .all(|p| (p - recent[0]).norm() < self.cfg.stall_progress_m)
    }

    fn update_guidance(&mut self, p: &Vector3<f64>) {
        if !self.cfg.guidance {
            return;
        }
        let w = self.cfg.stall_replans;
        if !self.guidance_on && self.history.len() > w {
            let h = &self.history;
            let before = h[..h.len() - w]
                .iter()
                .cloned()
                .fold(f64::INFINITY, f64::min);
            let recent = h[h.len() - w..]
                .iter()
                .cloned()
                .fold(f64::INFINITY, f64::min);
            if before - recent < self.cfg.stall_progress_m {
                self.guidance_on = true;
            }
        }
        if !self.guidance_on {
            return;
        }
        match self.guidance_search(p) {
            Some(path) => {
                let look = if self.cfg.sensing_radius_m.is_finite() {
                    (self.cfg.sensing_radius_m - self.keep_out_m()) * 0.8
                } else {
                    self.cfg.max_velocity_mps * self.cfg.horizon_s
                };
                let target = point_along(&path, look.max(self.cfg.guidance_cell_m));
                self.guidance_goal = Some(target);
                self.guidance_path = path;
            }
            None => {
                self.guidance_goal = None;
                self.guidance_path.clear();
                let reason =
                    "no path to the goal through the known obstacles (guidance search exhausted)"
                        .to_string();
                self.stats.stop_reason = Some(reason.clone());
                self.progress = Progress::Stopped(reason);
            }
        }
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

/// A flight with perfect tracking: the vehicle is wherever the reference is.
#[derive(Clone, Debug)]
pub struct PlannerOnlyFlight {
    /// Reference samples `(t, flat output)` every `dt_s`.
    pub samples: Vec<(f64, FlatOutput)>,
    /// How it ended.
    pub progress: Progress,
    /// Sim time when the planner finished, s (`None` if it ran out of time).
    pub finished_s: Option<f64>,
}

/// The part of the tube `tube_m` a formulation-2 replan (soft obstacle rows) keeps from the
/// obstacles when its start (or, on
/// the last approach, its goal) has clearance `start_clearance_m` (beyond the collision
/// radius): the whole tube when the start keeps it, else the start's clearance less one
/// constraint margin (so that the start meets the QP's margined rows), never below 0.
/// "Keeps the tube" allows 10 µm: the plans' own checks pass a point 1 µm inside.
///
/// A start on a plan in hand that kept the whole tube keeps it, so a plan riding on its
/// keep-out is followed by one that keeps the same: the keep-out does not ratchet down from
/// one replan to the next. (It used to shrink whenever the start was closer than the tube
/// plus two margins, so that a plan riding on its keep-out lost up to a margin at every
/// replan, down to the bare collision radius.)
fn kept_tube_m(tube_m: f64, start_clearance_m: f64, margin_m: f64) -> f64 {
    if start_clearance_m >= tube_m - 1e-5 {
        tube_m
    } else {
        (start_clearance_m - margin_m).max(0.0)
    }
}

/// Fly `planner` with perfect tracking, sampling its reference every `dt_s` until it
/// finishes (goal reached or stopped; then until its last plan is at rest) or `max_s`.
pub fn fly_planner_only(planner: &mut MpcPlanner, dt_s: f64, max_s: f64) -> PlannerOnlyFlight {
    let mut samples = Vec::new();
    let mut state = State::at_rest(planner.plan_at(0.0).start_position());
    let mut finished_s = None;
    let mut i = 0u64;
    loop {
        let t = i as f64 * dt_s;
        if t > max_s + 1e-9 {
            break;
        }
        let r = planner.reference(t, &state);
        state.p = r.p;
        state.v = r.v;
        samples.push((t, r));
        if planner.finished() && finished_s.is_none() {
            finished_s = Some(t);
        }
        if let Some(tf) = finished_s {
            let end = planner.plans().last().map_or(tf, |p| p.end_s());
            if t >= end {
                break;
            }
        }
        i += 1;
    }
    PlannerOnlyFlight {
        samples,
        progress: planner.progress().clone(),
        finished_s,
    }
}

/// Benchmark problem A (`docs/benchmark-problem-a.md`): its planner settings, world, start,
/// goal and the obstacle margin (used as the collision radius).
pub fn benchmark_problem_a() -> (PlannerConfig, World, Vector3<f64>, Vector3<f64>, f64) {
    use crate::world::{Axis, Shape};
    let cfg = PlannerConfig {
        horizon_s: 3.0,
        steps: 30,
        sensing_radius_m: f64::INFINITY,
        solve_budget_s: 0.0,
        replan_period_s: 0.1,
        position_weight: 1.0,
        snap_weight: 1e-3,
        terminal_weight: 0.0,
        terminal_normalised: false,
        max_velocity_mps: 3.0,
        max_acceleration_mps2: 5.0,
        max_jerk_mps3: 20.0,
        max_snap_mps4: 100.0,
        goal_tolerance_m: 0.1,
        constraint_margin_m: 0.0,
        guidance: false,
        activation_distance_m: 0.6,
        solver_equilibrate: false,
        ..PlannerConfig::default()
    };
    let cyl = |x: f64, y: f64| Obstacle {
        center: Vector3::new(x, y, 0.0),
        shape: Shape::Cylinder {
            axis: Axis::Z,
            radius: 0.8,
            half_length: None,
        },
    };
    let world = World {
        bounds_min: Vector3::new(-10.0, -10.0, -10.0),
        bounds_max: Vector3::new(20.0, 10.0, 10.0),
        obstacles: vec![
            cyl(3.0, 0.2),
            cyl(5.5, -0.5),
            cyl(7.5, 0.4),
            Obstacle {
                center: Vector3::new(4.5, 1.5, 1.5),
                shape: Shape::Ellipsoid {
                    semi_axes: Vector3::new(1.0, 0.7, 0.7),
                },
            },
        ],
    };
    (
        cfg,
        world,
        Vector3::new(0.0, 0.0, 1.0),
        Vector3::new(10.0, 0.0, 1.0),
        0.25,
    )
}

/// The flight bounds the plans keep: `lo`..`hi` (already shrunk by the collision radius and
/// any tube) shrunk by the constraint margin too, as the obstacles are, so a plan that rides
/// a bound never puts the flown vehicle's sphere past it; never so far that one of `keep_in`
/// (the start, the goal) falls outside.
fn margined_bounds(
    lo: Vector3<f64>,
    hi: Vector3<f64>,
    margin_m: f64,
    keep_in: &[Vector3<f64>],
) -> (Vector3<f64>, Vector3<f64>) {
    let (mut lo_m, mut hi_m) = (lo.add_scalar(margin_m), hi.add_scalar(-margin_m));
    for i in 0..3 {
        for p in keep_in {
            lo_m[i] = lo_m[i].min(p[i]).max(lo[i]);
            hi_m[i] = hi_m[i].max(p[i]).min(hi[i]);
        }
    }
    (lo_m, hi_m)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn late_plans_are_counted_and_only_dropped_when_enforced() {
        let (cfg, world, start, goal, r) = benchmark_problem_a();
        // A 1 ns budget: every solve is late.
        let cfg = PlannerConfig {
            solve_budget_s: 1e-9,
            ..cfg
        };
        let mut relaxed = MpcPlanner::new(cfg.clone(), &world, start, goal, r).unwrap();
        let f = fly_planner_only(&mut relaxed, 0.1, 2.0);
        let st = relaxed.stats().unwrap();
        assert_eq!(st.late_solves, st.replans);
        assert!(f.samples.last().unwrap().1.p.x > 1.0, "flies on by default");
        let mut strict = MpcPlanner::new(
            PlannerConfig {
                enforce_wall_budget: true,
                ..cfg
            },
            &world,
            start,
            goal,
            r,
        )
        .unwrap();
        let f = fly_planner_only(&mut strict, 0.1, 2.0);
        let st = strict.stats().unwrap();
        // Every solve that succeeded was discarded for lateness.
        assert_eq!(st.failed_solves, 0);
        assert_eq!(
            strict.failure_counts().late_discarded,
            st.replans - st.failed_solves
        );
        // Every plan dropped: the vehicle holds the start, at rest.
        assert_eq!(f.samples.last().unwrap().1.p, start);
    }

    #[test]
    fn bad_missions_are_refused() {
        let (cfg, world, start, goal, r) = benchmark_problem_a();
        let inside = Vector3::new(3.0, 0.2, 1.0);
        let e = MpcPlanner::new(cfg.clone(), &world, inside, goal, r)
            .err()
            .unwrap();
        assert!(e.to_string().contains("mission.start"), "{e}");
        let e = MpcPlanner::new(cfg.clone(), &world, start, Vector3::new(99.0, 0.0, 1.0), r)
            .err()
            .unwrap();
        assert!(e.to_string().contains("outside the flight bounds"), "{e}");
        let e = MpcPlanner::new(PlannerConfig { steps: 0, ..cfg }, &world, start, goal, r)
            .err()
            .unwrap();
        assert!(e.to_string().contains("planner.steps must be ≥ 1"), "{e}");
    }
}
