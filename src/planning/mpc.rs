//! [`MpcPlanner`]: the receding-horizon planner flown as a [`ReferenceSource`].
//!
//! Each replan (every `replan_period_s` of sim time) senses, then solves a short sequence
//! of convex QPs (sequential convex programming). At every knot, and at the sub-knot times
//! where the warm start grazes an obstacle or an earlier iterate's continuous polynomial
//! cut into one, the obstacle grown by the collision radius is replaced by the tangent
//! plane of the *true* surface at the projection of the previous iterate, moved out by the
//! radius. For a convex obstacle that half-space lies outside the exact Minkowski sum, so
//! the inflation is exact (no grown-shape approximation). The first iterate is the current
//! plan shifted to the new start (the very first plan: the guidance path). Limits that
//! the warm start does not approach enter the QP only when a solution breaks them; v and a
//! between knots are bounded by the inner Bernstein coefficients of their polynomials.
//!
//! With `model = "quadrotor"` the same planner (sensing, timing, guidance, fallback) solves
//! each replan with the full-dynamics SQP of [`super::quadrotor`] instead, warm-started from
//! the current plan's inputs shifted to the new start; plans of either model are queued and
//! flown as a [`FlownPlan`].
//!
//! Invariants: every accepted plan ends at rest, stays in the flight bounds and the
//! sensing ball shrunk by the collision radius, keeps the collision radius (plus
//! `constraint_margin_m` in the QP) from every known obstacle at its knots and at every
//! checked sub-knot time, and respects the v/a/j/s limits everywhere (v and a at their
//! exact extrema). A failed, infeasible or (optionally) late solve keeps the previous
//! plan. Nothing depends on wall-clock time unless `enforce_wall_budget` is set.

use std::collections::VecDeque;
use std::time::Instant;

use nalgebra::Vector3;

use super::chain::{ChainState, Plan};
use super::config::{PlannerConfig, PlannerModel};
use super::flown::FlownPlan;
use super::guidance::{GuidanceGrid, point_along};
use super::qp::{BOUND_ROWS, BallPoint, Cut, QpProblem, QpSettings, bernstein_inner, bound_index};
use super::quadrotor::{
    QuadModel, QuadPlan, SqpConfig, SqpFailure, SqpProblem, solve_sqp, warm_start,
};
use super::tube::Tube;
use crate::dynamics::{State, VehicleParams};
use crate::trajectory::{FlatOutput, PlanPreview, PlannerStats, ReferenceSource};
use crate::world::{Obstacle, World};

/// Fraction of the vehicle's moment limits a formulation-2 plan may use under a tracking
/// tube (the rest is the attitude feedback's).
pub const PLAN_MOMENT_HEADROOM: f64 = 0.75;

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

/// Why one replan produced no plan.
#[derive(Clone, Debug, PartialEq)]
pub enum SolveFailure {
    /// The QP is (primal) infeasible: no plan satisfies the linearised constraints.
    Infeasible(String),
    /// The QP solver stopped without a solution (iterations, numerical trouble).
    Solver(String),
    /// SCP ran out of iterations without a plan that passes the continuous check.
    Unsafe,
}

/// Outcome of one SCP solve.
#[derive(Clone, Debug)]
pub struct ScpResult {
    /// The accepted plan.
    pub plan: Plan,
    /// QPs solved.
    pub qps: usize,
    /// Interior-point iterations summed over the QPs.
    pub iterations: usize,
}

/// The local problem of one replan: everything the SCP needs.
#[derive(Clone, Debug)]
pub struct LocalProblem<'a> {
    /// Plan start state and its time.
    pub start: ChainState,
    /// Sim time of the start, s.
    pub t0_s: f64,
    /// (Intermediate) goal.
    pub goal: Vector3<f64>,
    /// Known obstacles (true shapes; the optimiser keeps `radius_m` from them).
    pub obstacles: Vec<&'a Obstacle>,
    /// Collision radius: the exact inflation. A tangent plane of the true (convex) surface
    /// moved out by `radius_m` bounds the Minkowski sum exactly, with no approximation of
    /// the grown shape.
    pub radius_m: f64,
    /// Flight bounds shrunk by the collision radius.
    pub bounds: (Vector3<f64>, Vector3<f64>),
    /// Sensing ball (centre, radius already shrunk) when sensing is finite.
    pub ball: Option<(Vector3<f64>, f64)>,
}

/// What the continuous check found wrong with a plan.
#[derive(Default, Debug)]
struct Violations {
    /// Sub-knot times (step, τ) that cut into an obstacle.
    obstacle_points: Vec<(usize, f64)>,
    /// Knots inside an obstacle or out of bounds (handled by re-linearisation).
    knots: usize,
    /// Between-knot limit violations: the cut at the peak and, from step 1 on, the
    /// Bernstein rows (mask indices) that rule the violation out for the whole step.
    limit_cuts: Vec<(Cut, Vec<usize>)>,
    /// Sub-knot points outside the sensing ball.
    ball_points: Vec<BallPoint>,
}

impl Violations {
    fn is_empty(&self) -> bool {
        self.obstacle_points.is_empty()
            && self.knots == 0
            && self.limit_cuts.is_empty()
            && self.ball_points.is_empty()
    }
}

/// Sequential convex programming for one replan. `guess` is sampled at the knot and
/// sub-knot times for the first linearisation.
pub fn solve_scp(
    cfg: &PlannerConfig,
    prob: &LocalProblem<'_>,
    guess: &Plan,
) -> Result<ScpResult, SolveFailure> {
    let n = cfg.steps;
    let dt = cfg.dt_s();
    let lim = [
        cfg.max_velocity_mps,
        cfg.max_acceleration_mps2,
        cfg.max_jerk_mps3,
        cfg.max_snap_mps4,
    ];
    let d_goal = if cfg.terminal_normalised {
        (prob.start.p - prob.goal).norm().max(1.0)
    } else {
        1.0
    };
    let mut qp = QpProblem {
        start: prob.start,
        goal: prob.goal,
        dt_s: dt,
        steps: n,
        position_weight: cfg.position_weight,
        snap_weight: cfg.snap_weight,
        terminal_weight: cfg.terminal_weight / d_goal,
        limits: lim,
        vertical_acceleration: cfg.vertical_acceleration_mps2(),
        cuts: Vec::new(),
        ball: prob.ball,
        ball_points: (0..n).map(|k| BallPoint { step: k, tau_s: dt }).collect(),
        bound_mask: None,
    };
    // Limits that the guess uses by more than half are constrained from the start; the
    // others are added when a solution breaks them.
    let mut mask = vec![false; 3 * BOUND_ROWS * n];
    for k in 0..n {
        let (x, _) = guess.state_at(prob.t0_s + (k as f64 + 1.0) * dt);
        let (_, s_k) = guess.state_at(prob.t0_s + (k as f64 + 0.5) * dt);
        let (x_k, _) = guess.state_at(prob.t0_s + k as f64 * dt);
        for ax in 0..3 {
            for order in 1..=4 {
                let val = if order == 4 {
                    s_k[ax]
                } else {
                    x.order(order)[ax]
                };
                if val.abs() > cfg.bound_activation * cfg.limit(order, ax) {
                    mask[bound_index(k, ax, order)] = true;
                }
            }
            let b = bernstein_inner(x_k.v[ax], x_k.a[ax], x_k.j[ax], dt);
            let a_lim = cfg.limit(2, ax);
            for (i, (bv, l)) in b.iter().zip([lim[0], lim[0], a_lim]).enumerate() {
                if k >= 1 && bv.abs() > cfg.bound_activation * l {
                    mask[bound_index(k, ax, 5 + i)] = true;
                }
            }
        }
    }
    let settings = QpSettings {
        tolerance: cfg.solver_tolerance,
        max_iterations: cfg.solver_max_iterations,
        iterative_refinement: cfg.solver_iterative_refinement,
        equilibrate: cfg.solver_equilibrate,
    };
    let mut sub_points: Vec<(usize, f64)> = Vec::new();
    let mut limit_cuts: Vec<Cut> = Vec::new();
    let mut reference = guess.clone();
    let mut best_safe: Option<Plan> = None;
    let mut iterations = 0usize;
    let mut qps = 0usize;
    'scp: for it in 0..cfg.scp_max_iterations {
        qp.cuts.clear();
        let t0 = prob.t0_s;
        let mut lin = Vec::new();
        for k in 0..n {
            linearise_at(cfg, prob, &reference, t0, k, dt, dt, &mut qp.cuts, &mut lin);
        }
        for &(k, tau) in &sub_points {
            linearise_at(
                cfg,
                prob,
                &reference,
                t0,
                k,
                tau,
                dt,
                &mut qp.cuts,
                &mut lin,
            );
        }
        // Sub-knot times where the reference runs close to an obstacle get their tangent
        // planes up front (the warm start predicts where the polynomial will graze).
        if it == 0 && cfg.subknot_samples > 0 {
            for k in 0..n {
                for i in 1..=cfg.subknot_samples {
                    let tau = dt * i as f64 / (cfg.subknot_samples + 1) as f64;
                    let x = reference.sample(t0 + k as f64 * dt + tau);
                    let p = x.p;
                    if prob
                        .obstacles
                        .iter()
                        .any(|o| o.signed_distance(&p) - prob.radius_m < cfg.subknot_activation_m)
                    {
                        sub_points.push((k, tau));
                        linearise_at(
                            cfg,
                            prob,
                            &reference,
                            t0,
                            k,
                            tau,
                            dt,
                            &mut qp.cuts,
                            &mut lin,
                        );
                    }
                }
            }
        }
        qp.cuts.extend_from_slice(&limit_cuts);
        let mut tries = 0;
        let plan = loop {
            qp.bound_mask = Some(mask.clone());
            let sol = match qp.solve(&settings) {
                Ok(sol) => sol,
                // A later iteration that fails leaves the last safe iterate standing.
                Err(_) if best_safe.is_some() => break 'scp,
                Err(e) if e.is_infeasible() => return Err(SolveFailure::Infeasible(e.to_string())),
                Err(e) => return Err(SolveFailure::Solver(e.to_string())),
            };
            qps += 1;
            iterations += sol.iterations as usize;
            let plan = Plan::rollout(t0, dt, prob.start, sol.snaps);
            tries += 1;
            // A relaxation that broke a left-out limit is not this linearisation's
            // solution: add the broken limits (after three tries, all) and solve again.
            let broken = add_broken_limits(&plan, cfg, &mut mask);
            if broken == 0 {
                break plan;
            }
            if tries >= 3 {
                mask.iter_mut().for_each(|m| *m = true);
            }
        };
        let viol = check_plan(cfg, prob, &plan);
        // Converged when re-linearising at the new iterate could not relax any nearly
        // active obstacle constraint by more than the tolerance: the gap between the true
        // distance and the tangent plane (≥ 0 for convex obstacles) is small wherever the
        // plane is within 5 cm of active.
        let moved = lin
            .iter()
            .filter_map(|&(ci, oi)| {
                let c = &qp.cuts[ci];
                let p = plan.sample(t0 + c.step as f64 * dt + c.tau_s).p;
                let plane = c.normal.dot(&p) - (c.rhs - cfg.constraint_margin_m);
                (plane < 0.05)
                    .then(|| prob.obstacles[oi].signed_distance(&p) - prob.radius_m - plane)
            })
            .fold(0.0, f64::max);
        let safe = viol.is_empty();
        if safe {
            best_safe = Some(plan.clone());
            if moved <= cfg.scp_tolerance_m {
                break;
            }
        } else {
            for p in viol.obstacle_points {
                if !sub_points.contains(&p) {
                    sub_points.push(p);
                }
            }
            for (cut, rows) in viol.limit_cuts {
                // Prefer the Bernstein rows (one settles the whole step); the cut at the
                // peak when there are none or they are in already.
                if !rows.is_empty() && rows.iter().any(|&r| !mask[r]) {
                    rows.iter().for_each(|&r| mask[r] = true);
                } else {
                    limit_cuts.push(cut);
                }
            }
            for b in viol.ball_points {
                if !qp.ball_points.contains(&b) {
                    qp.ball_points.push(b);
                }
            }
        }
        reference = plan;
    }
    match best_safe {
        Some(plan) => Ok(ScpResult {
            plan,
            qps,
            iterations,
        }),
        None => Err(SolveFailure::Unsafe),
    }
}

/// Mark every knot limit the plan breaks (beyond a relative 1e-6) in `mask`; returns how
/// many were newly marked (a broken limit already in the mask cannot happen beyond the
/// solver tolerance and is ignored).
fn add_broken_limits(plan: &Plan, cfg: &PlannerConfig, mask: &mut [bool]) -> usize {
    let mut added = 0;
    let n = plan.steps();
    for k in 0..n {
        for ax in 0..3 {
            for order in 1..=4 {
                if order < 4 && k + 1 == n {
                    continue;
                }
                let val = if order == 4 {
                    plan.snaps[k][ax]
                } else {
                    plan.knots[k + 1].order(order)[ax]
                };
                let i = bound_index(k, ax, order);
                if !mask[i] && val.abs() > cfg.limit(order, ax) * (1.0 + 1e-6) {
                    mask[i] = true;
                    added += 1;
                }
            }
        }
    }
    added
}

/// Tangent half-spaces (obstacles and bounds) at `τ` into step `k`, linearised at the
/// reference curve. Obstacle cuts are also recorded in `linearised` as (cut index in
/// `cuts`, obstacle index).
#[allow(clippy::too_many_arguments)]
fn linearise_at(
    cfg: &PlannerConfig,
    prob: &LocalProblem<'_>,
    reference: &Plan,
    t0: f64,
    k: usize,
    tau: f64,
    dt: f64,
    cuts: &mut Vec<Cut>,
    linearised: &mut Vec<(usize, usize)>,
) {
    let p = reference.sample(t0 + k as f64 * dt + tau).p;
    // Knots take every obstacle near them; a sub-knot point only the ones it grazes.
    let act = if (tau - dt).abs() <= 1e-12 {
        cfg.activation_distance_m
    } else {
        cfg.subknot_activation_m.max(cfg.constraint_margin_m)
    };
    for (oi, o) in prob.obstacles.iter().enumerate() {
        let prox = o.proximity(&p);
        if prox.signed_distance - prob.radius_m < act {
            linearised.push((cuts.len(), oi));
            cuts.push(Cut {
                step: k,
                tau_s: tau,
                order: 0,
                normal: prox.normal,
                rhs: prox.normal.dot(&prox.closest) + prob.radius_m + cfg.constraint_margin_m,
            });
        }
    }
    let (lo, hi) = prob.bounds;
    for ax in 0..3 {
        let mut e = Vector3::zeros();
        e[ax] = 1.0;
        if p[ax] - lo[ax] < act {
            cuts.push(Cut {
                step: k,
                tau_s: tau,
                order: 0,
                normal: e,
                rhs: lo[ax],
            });
        }
        if hi[ax] - p[ax] < act {
            cuts.push(Cut {
                step: k,
                tau_s: tau,
                order: 0,
                normal: -e,
                rhs: -hi[ax],
            });
        }
    }
}

/// Check the continuous plan: knots and `subknot_samples` interior points per step against
/// the obstacles, the bounds, the sensing ball and the v/a limits (j is linear and s
/// constant inside a step, so their knot bounds hold throughout).
fn check_plan(cfg: &PlannerConfig, prob: &LocalProblem<'_>, plan: &Plan) -> Violations {
    let mut v = Violations::default();
    let dt = plan.dt_s;
    let m = cfg.subknot_samples;
    let reach = 3f64.sqrt() * cfg.max_velocity_mps * dt * 1.5 + cfg.activation_distance_m;
    let (lo, hi) = prob.bounds;
    let tol = 1e-6;
    for k in 0..plan.steps() {
        let x0 = plan.knots[k];
        let s = plan.snaps[k];
        // Knot k+1.
        let pk = plan.knots[k + 1].p;
        let knot_bad = prob
            .obstacles
            .iter()
            .any(|o| o.signed_distance(&pk) - prob.radius_m < -tol)
            || (0..3).any(|i| pk[i] < lo[i] - tol || pk[i] > hi[i] + tol);
        if knot_bad {
            v.knots += 1;
        }
        if m == 0 {
            continue;
        }
        let near: Vec<&&Obstacle> = prob
            .obstacles
            .iter()
            .filter(|o| o.signed_distance(&x0.p) - prob.radius_m < reach)
            .collect();
        for i in 1..=m {
            let tau = dt * i as f64 / (m + 1) as f64;
            let x = x0.advance(&s, tau);
            if near
                .iter()
                .any(|o| o.signed_distance(&x.p) - prob.radius_m < -tol)
                || (0..3).any(|a| x.p[a] < lo[a] - tol || x.p[a] > hi[a] + tol)
            {
                v.obstacle_points.push((k, tau));
            }
            if let Some((c, r)) = prob.ball
                && (x.p - c).norm() > r + tol
            {
                v.ball_points.push(BallPoint {
                    step: k,
                    tau_s: tau,
                });
            }
        }
        // v (cubic) and a (quadratic) peak between the knots where their derivative
        // vanishes: check them exactly there.
        for ax in 0..3 {
            let (a0, j0, s0) = (x0.a[ax], x0.j[ax], s[ax]);
            let mut times: Vec<(usize, f64)> = Vec::new();
            if s0 != 0.0 {
                times.push((2, -j0 / s0));
                // a(τ) = a0 + j0 τ + s0 τ²/2 = 0.
                let disc = j0 * j0 - 2.0 * s0 * a0;
                if disc >= 0.0 {
                    let r = disc.sqrt();
                    times.push((1, (-j0 + r) / s0));
                    times.push((1, (-j0 - r) / s0));
                }
            } else if j0 != 0.0 {
                times.push((1, -a0 / j0));
            }
            for (order, tau) in times {
                if !(tau > 1e-9 && tau < dt - 1e-9) {
                    continue;
                }
                let lim = cfg.limit(order, ax);
                let val = x0.advance(&s, tau).order(order)[ax];
                if val.abs() > lim * (1.0 + 1e-6) {
                    let mut nrm = Vector3::zeros();
                    nrm[ax] = -val.signum();
                    let rows = match (k, order) {
                        (0, _) => vec![],
                        (_, 1) => vec![bound_index(k, ax, 5), bound_index(k, ax, 6)],
                        _ => vec![bound_index(k, ax, 7)],
                    };
                    v.limit_cuts.push((
                        Cut {
                            step: k,
                            tau_s: tau,
                            order,
                            normal: nrm,
                            rhs: -lim,
                        },
                        rows,
                    ));
                }
            }
        }
    }
    v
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
    /// Obstacles grown by the collision radius, for the guidance grid only.
    inflated: Vec<Obstacle>,
    known: Vec<bool>,
    bounds: (Vector3<f64>, Vector3<f64>),
    goal: Vector3<f64>,
    /// Plans by take-over time; the front is flying now.
    plans: VecDeque<FlownPlan>,
    /// The prediction model of `model = "quadrotor"`.
    quad_model: Option<QuadModel>,
    replan_index: u64,
    stats: PlannerStats,
    progress: Progress,
    /// Distance to the goal at the start of each replan.
    history: Vec<f64>,
    guidance_on: bool,
    grid: Option<GuidanceGrid>,
    grid_marked: Vec<bool>,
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
        Self::build(cfg, world, start, goal, collision_radius_m, None)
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
        let model = (cfg.model == PlannerModel::Quadrotor).then(|| QuadModel::new(vehicle.clone()));
        Self::build(cfg, world, start, goal, vehicle.collision_radius_m, model)
    }

    fn build(
        cfg: PlannerConfig,
        world: &World,
        start: Vector3<f64>,
        goal: Vector3<f64>,
        collision_radius_m: f64,
        quad_model: Option<QuadModel>,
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
        let inflated = world.obstacles.iter().map(|o| o.inflated(r)).collect();
        let first = match &quad_model {
            Some(m) => FlownPlan::Quadrotor(Box::new(QuadPlan::hold(
                m,
                0.0,
                cfg.dt_s(),
                cfg.model_substeps,
                0,
                start,
            ))),
            None => FlownPlan::Integrator(Plan::hold(0.0, start)),
        };
        let n_obs = world.obstacles.len();
        Ok(Self {
            cfg,
            world: world.clone(),
            collision_radius_m: r,
            tube: None,
            tube_exits: 0,
            tube_shrunk: 0,
            inflated,
            known: vec![false; n_obs],
            bounds: (lo, hi),
            goal,
            plans: VecDeque::from([first]),
            quad_model,
            replan_index: 0,
            stats: PlannerStats::default(),
            progress: Progress::Flying,
            history: Vec::new(),
            guidance_on: false,
            grid: None,
            grid_marked: vec![false; n_obs],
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
    /// the tube leaves ([`Tube::max_acceleration_mps2`], [`Tube::plan_thrust_n`]). Set it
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
        if let Some((a_h, a_z)) = tube.max_acceleration_mps2 {
            let a_z = a_z.min(self.cfg.vertical_acceleration_mps2()).max(1e-3);
            self.cfg.max_acceleration_mps2 = self.cfg.max_acceleration_mps2.min(a_h).max(1e-3);
            self.cfg.max_vertical_acceleration_mps2 = Some(a_z);
        }
        if let Some(model) = &self.quad_model {
            let mut v = model.vehicle.clone();
            let hover = v.mass_kg * v.gravity_mps2;
            v.thrust_max_n = tube.plan_thrust_n.1.max(hover * 1.01);
            v.thrust_min_n = tube.plan_thrust_n.0.min(hover * 0.99);
            // The true inertia is (1 + ε) × larger, and the feedback needs room.
            v.moment_max_nm *= tube.plan_moment_scale * PLAN_MOMENT_HEADROOM;
            self.quad_model = Some(QuadModel::new(v));
        }
        self.tube = Some(tube);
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

    /// Which obstacles the planner knows.
    pub fn known(&self) -> &[bool] {
        &self.known
    }

    /// The plan flying at sim time `t_s` (the latest one that has taken over).
    pub fn plan_at(&self, t_s: f64) -> &FlownPlan {
        self.plans
            .iter()
            .rev()
            .find(|p| p.t0_s() <= t_s + 1e-12)
            .unwrap_or_else(|| self.plans.front().expect("at least one plan"))
    }

    /// Every plan still queued (the flying one first).
    pub fn plans(&self) -> impl Iterator<Item = &FlownPlan> {
        self.plans.iter()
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
        let current = self.plan_at(t_start).clone();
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
        // Guided cold start whenever no plan has been accepted yet (integrator model only).
        let no_plan_yet = current.as_integrator().is_some_and(|p| p.steps() == 0);
        let cold_guess = if no_plan_yet && self.cfg.guided_cold_start && self.quad_model.is_none() {
            self.cold_guess(&x0, t_start, &goal)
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
        // A plan that starts inside the tube's margin of an obstacle (a start placed within
        // the collision radius plus the tube of one) could not keep it at its first knots:
        // that replan keeps only the clearance its start has (the error is still small so
        // close to where the vehicle started at rest).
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
            let usable = tube.min((c0 - 2.0 * self.cfg.constraint_margin_m).max(0.0));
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
        let result: Result<(FlownPlan, usize, usize), SolveFailure> = match &self.quad_model {
            None => {
                let prob = LocalProblem {
                    start: x0,
                    t0_s: t_start,
                    goal,
                    obstacles,
                    radius_m: keep_out,
                    bounds,
                    ball,
                };
                let held;
                let guess = match (cold_guess.as_ref(), current.as_integrator()) {
                    (Some(g), _) | (None, Some(g)) => g,
                    (None, None) => {
                        held = Plan::hold(t_start, x0.p);
                        &held
                    }
                };
                solve_scp(&self.cfg, &prob, guess)
                    .map(|r| (FlownPlan::Integrator(r.plan), r.qps, r.iterations))
            }
            Some(model) => {
                let mut start = current.rigid_state_at(t_start, model.vehicle.gravity_mps2);
                if let Some((dp, dv)) = offset {
                    start.p += dp;
                    start.v += dv;
                }
                let sqp = SqpConfig::from_planner(&self.cfg, self.replan_index == 0);
                let prob = SqpProblem {
                    model,
                    start,
                    t0_s: t_start,
                    goal,
                    obstacles,
                    radius_m: keep_out,
                    bounds,
                    ball,
                };
                // Warm start: the current plan, shifted to the new start.
                let guess = current
                    .as_quadrotor()
                    .map_or_else(Vec::new, |p| warm_start(&sqp, &prob, p));
                let res = solve_sqp(&sqp, &prob, &guess);
                match res {
                    // Possibly the warm start itself, when no step improved on it: it is the
                    // current plan re-rolled from the new start and passed the dense check
                    // against every obstacle known now, so it is flown like any other plan.
                    Ok(r) => Ok((
                        FlownPlan::Quadrotor(Box::new(r.plan)),
                        r.sqp_iterations,
                        r.qp_iterations,
                    )),
                    Err(SqpFailure::Unsafe(_)) => Err(SolveFailure::Unsafe),
                    Err(SqpFailure::Infeasible(e)) => Err(SolveFailure::Infeasible(e)),
                    Err(SqpFailure::Solver(e)) => Err(SolveFailure::Solver(e)),
                }
            }
        };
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
            Ok((plan, qps, iterations)) => {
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

    /// The plans in hand from `t_s` on, sampled every 20 ms, against the known obstacles:
    /// the smallest clearance of the vehicle's sphere plus the tube, m.
    fn clearance_ahead(&self, t_s: f64, plan: Option<&FlownPlan>) -> f64 {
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
        let stop = FlownPlan::Integrator(stop);
        if self.clearance_ahead(t_s, Some(&stop)) > ahead {
            while self.plans.len() > 1 && self.plans.back().is_some_and(|p| p.t0_s() >= t_s) {
                self.plans.pop_back();
            }
            self.plans.push_back(stop);
            self.counters.emergency_stops += 1;
        }
    }

    /// The emergency stop from the reference at `t_s`: a chain-of-integrators plan that
    /// brakes along the current velocity as hard as the v/a/j/s limits allow (its knots are
    /// pulled to the point a constant maximum deceleration would stop at) and ends at rest.
    /// No obstacle constraints: it is only flown when the plan in hand is worse. `None` if
    /// the QP fails.
    pub fn emergency_stop_plan(&self, t_s: f64) -> Option<Plan> {
        let x = self.plan_at(t_s).chain_state_at(t_s);
        let n = self.cfg.steps;
        let dt = self.cfg.dt_s();
        let a = self
            .cfg
            .max_acceleration_mps2
            .min(self.cfg.vertical_acceleration_mps2());
        let speed = x.v.norm();
        let qp = QpProblem {
            start: x,
            goal: x.p + x.v * (speed / (2.0 * a)),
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
            cuts: Vec::new(),
            ball: None,
            ball_points: Vec::new(),
            bound_mask: None,
        };
        let settings = QpSettings {
            tolerance: 1e-6,
            max_iterations: 200,
            iterative_refinement: true,
            equilibrate: true,
        };
        let sol = qp.solve(&settings).ok()?;
        Some(Plan::rollout(t_s, dt, x, sol.snaps))
    }

    /// The configuration, to change between replans (tests, live tuning): it takes effect at
    /// the next replan. Values are not re-validated.
    pub fn config_mut(&mut self) -> &mut PlannerConfig {
        &mut self.cfg
    }

    /// Add an obstacle to the world the planner senses (one that appears during the
    /// flight); it becomes known once it intersects the sensing sphere at a replan.
    pub fn add_obstacle(&mut self, obstacle: Obstacle) {
        self.inflated
            .push(obstacle.inflated(self.collision_radius_m));
        self.world.obstacles.push(obstacle);
        self.known.push(false);
        self.grid_marked.push(false);
    }

    /// The guidance grid with every known obstacle marked.
    fn marked_grid(&mut self) -> &GuidanceGrid {
        let grid = self.grid.get_or_insert_with(|| {
            GuidanceGrid::new(self.bounds.0, self.bounds.1, self.cfg.guidance_cell_m)
        });
        for (i, o) in self.inflated.iter().enumerate() {
            if self.known[i] && !self.grid_marked[i] {
                grid.mark(o);
                self.grid_marked[i] = true;
            }
        }
        grid
    }

    /// First-plan guess: the knots move along the guidance path at half the speed limit.
    fn cold_guess(&mut self, x0: &ChainState, t0_s: f64, goal: &Vector3<f64>) -> Option<Plan> {
        let path = self.marked_grid().search(&x0.p, goal)?;
        let dt = self.cfg.dt_s();
        let knots = (0..=self.cfg.steps)
            .map(|k| {
                ChainState::at_rest(point_along(
                    &path,
                    0.5 * self.cfg.max_velocity_mps * dt * k as f64,
                ))
            })
            .collect();
        Some(Plan {
            t0_s,
            dt_s: dt,
            knots,
            snaps: vec![Vector3::zeros(); self.cfg.steps],
        })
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
        let goal = self.goal;
        match self.marked_grid().search(p, &goal) {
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
}

/// The benchmark's cost of a plan: `Σ_{k=1..N} w_p‖p_k − g‖² + w_s Σ_{k=0..N−1} ‖s_k‖²`.
pub fn plan_cost(plan: &Plan, goal: &Vector3<f64>, position_weight: f64, snap_weight: f64) -> f64 {
    let pos: f64 = plan.knots[1..]
        .iter()
        .map(|k| (k.p - goal).norm_squared())
        .sum();
    let snap: f64 = plan.snaps.iter().map(|s| s.norm_squared()).sum();
    position_weight * pos + snap_weight * snap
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

/// Benchmark problem A of REFERENCE.md: its planner settings, world, start, goal and the
/// obstacle margin (used as the collision radius).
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
