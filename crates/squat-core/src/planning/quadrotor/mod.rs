//! Full-dynamics MPC (seed 000, formulation 2): the quaternion rigid-body model solved by
//! sequential quadratic programming with clarabel.
//!
//! - [`model`]: [`QuadModel`], the RK4 step of the rigid body and its analytic tangent-space
//!   Jacobians, and the `⊞`/`⊟` operators of the error state;
//! - [`plan`]: [`QuadPlan`], a piecewise-constant input sequence with its rollout, sampled
//!   as the tracking reference (p, v, a, jerk, snap, yaw and its rates);
//! - [`sqp`]: [`solve_sqp`], one replan: linearise, QP, line search on an ℓ1 merit;
//! - [`Quadrotor`]: the [`Formulation`] the receding-horizon loop drives; [`QuadPlan`] is
//!   the [`FlownPlan`] it flies.
//!
//! Names: `k` indexes horizon steps (knot `k` at `t0 + k·dt`), `j` the RK4 sub-steps of a
//! step, `tau_s` the time into a step; `δ` quantities are tangent-space increments about the
//! previous iterate. Obstacles handed to the solver are the true surfaces with the collision
//! radius beside them (the plan keeps its sphere clear: an exact offset, as in formulation 1).

pub mod model;
pub mod plan;
pub mod sqp;

pub use model::QuadModel;
pub use plan::{QuadPlan, flat_output, yaw_of};
pub use sqp::{
    SqpConfig, SqpFailure, SqpProblem, SqpResult, plan_cost, solve_sqp, solve_sqp_in, warm_start,
};

use std::sync::Arc;

use nalgebra::Vector3;

use super::config::{PlannerConfig, PlannerModel};
use super::flown::{ChainState, FlownPlan};
use super::formulation::{Formulation, Replan, SolveFailure, Solved};
use super::sparse_qp::QpWorkspace;
use super::tube::Tube;
use crate::dynamics::{State, VehicleParams};
use crate::trajectory::FlatOutput;

/// Fraction of the vehicle's moment limits a formulation-2 plan may use under a tracking
/// tube (the rest is the attitude feedback's).
pub const PLAN_MOMENT_HEADROOM: f64 = 0.75;

/// Formulation 2 as the receding-horizon loop flies it: each replan is an SQP solve from
/// the rigid-body state of the plan in hand at the new start, warm-started from that
/// plan's inputs shifted to the new step grid ([`warm_start`]). Its QPs are solved in one
/// [`QpWorkspace`] kept from replan to replan.
#[derive(Clone, Debug)]
pub struct Quadrotor {
    /// The prediction model: the nominal vehicle with the actuator limits a plan may use
    /// (shrunk by the feedback's headroom and under a tube).
    pub model: QuadModel,
    workspace: QpWorkspace,
    /// The nominal vehicle, with its whole actuator range.
    nominal: VehicleParams,
    /// Thrust kept free at both ends of the range, N.
    thrust_headroom_n: f64,
    /// Fraction of the moment limits a plan may use.
    moment_fraction: f64,
}

impl Quadrotor {
    /// Formulation 2 predicting with `model`, whose actuator limits plans may use whole.
    pub fn new(model: QuadModel) -> Self {
        Self {
            nominal: model.vehicle.clone(),
            model,
            thrust_headroom_n: 0.0,
            moment_fraction: 1.0,
            workspace: QpWorkspace::default(),
        }
    }

    /// Formulation 2 for `vehicle` under `cfg`: plans keep `plan_thrust_headroom` × the
    /// weight from both thrust limits and use `plan_moment_fraction` of the moment limits,
    /// so that the tracking feedback rides on top of a plan without saturating.
    pub fn for_planner(cfg: &PlannerConfig, vehicle: &VehicleParams) -> Self {
        let mut f = Self::new(QuadModel::new(vehicle.clone()));
        f.thrust_headroom_n = cfg.plan_thrust_headroom * vehicle.mass_kg * vehicle.gravity_mps2;
        f.moment_fraction = cfg.plan_moment_fraction;
        f.rebuild(None);
        f
    }

    /// The plan's actuator limits from the nominal vehicle, the headroom and `tube`.
    fn rebuild(&mut self, tube: Option<&Tube>) {
        let mut v = self.nominal.clone();
        let hover = v.mass_kg * v.gravity_mps2;
        let (mut lo, mut hi) = (
            v.thrust_min_n + self.thrust_headroom_n,
            v.thrust_max_n - self.thrust_headroom_n,
        );
        let mut moment = self.moment_fraction;
        if let Some(tube) = tube {
            lo = lo.max(tube.plan_thrust_n.0);
            hi = hi.min(tube.plan_thrust_n.1);
            moment = moment.min(PLAN_MOMENT_HEADROOM) * tube.plan_moment_scale;
        }
        v.thrust_max_n = hi.max(hover * 1.01);
        v.thrust_min_n = lo.min(hover * 0.99);
        v.moment_max_nm *= moment;
        self.model = QuadModel::new(v);
    }
}

impl Formulation for Quadrotor {
    fn model(&self) -> PlannerModel {
        PlannerModel::Quadrotor
    }

    fn hold(&self, cfg: &PlannerConfig, t0_s: f64, p: Vector3<f64>) -> Arc<dyn FlownPlan> {
        Arc::new(QuadPlan::hold(
            &self.model,
            t0_s,
            cfg.dt_s(),
            cfg.model_substeps,
            0,
            p,
        ))
    }

    /// Plans leave the thrust the disturbance rejection needs ([`Tube::plan_thrust_n`]);
    /// the true inertia is `(1 + ε)` × larger and the attitude feedback needs room, so the
    /// moment limits shrink by [`Tube::plan_moment_scale`] × at most
    /// [`PLAN_MOMENT_HEADROOM`].
    fn set_tube(&mut self, tube: &Tube) {
        self.rebuild(Some(tube));
    }

    fn input_limits(&self) -> Option<((f64, f64), [f64; 3])> {
        let v = &self.model.vehicle;
        Some(((v.thrust_min_n, v.thrust_max_n), v.moment_max_nm.into()))
    }

    fn solve(&mut self, cfg: &PlannerConfig, replan: &Replan<'_>) -> Result<Solved, SolveFailure> {
        let lp = &replan.problem;
        let model = &self.model;
        let mut start = replan
            .current
            .rigid_state_at(lp.t0_s, model.vehicle.gravity_mps2);
        if let Some((dp, dv)) = replan.offset {
            start.p += dp;
            start.v += dv;
        }
        // Stuck (a few iterations from the plan in hand reach no plan that passes the
        // check, replan after replan): the first plan's budget.
        let sqp = SqpConfig::from_planner(cfg, replan.first, replan.stuck);
        let prob = SqpProblem {
            model,
            start,
            t0_s: lp.t0_s,
            goal: lp.goal,
            obstacles: lp.obstacles.clone(),
            radius_m: lp.radius_m,
            bounds: lp.bounds,
            ball: lp.ball,
            // The input flown just before the start (the plan in hand's; an integrator
            // plan, flown only as an emergency stop, has none).
            previous_input: replan
                .current
                .as_quadrotor()
                .map(|p| p.input_at(lp.t0_s - 0.5 * p.dt_s.min(cfg.dt_s()))),
        };
        // Warm start: the current plan, shifted to the new start.
        let guess = replan
            .current
            .as_quadrotor()
            .map_or_else(Vec::new, |p| warm_start(&sqp, &prob, p));
        // A loose duality gap first, its plans keeping `sqp_retry_check_margin_m` more from
        // the obstacles; a replan it leaves without such a plan again at the tight retry gap
        // with the plain check (the QP and IPM counts of both attempts add up).
        let retry = cfg.sqp_solver_retry_gap_tolerance < cfg.sqp_solver_gap_tolerance;
        let first = SqpConfig {
            check_margin_m: if retry {
                cfg.sqp_retry_check_margin_m
            } else {
                0.0
            },
            ..sqp.clone()
        };
        let mut outcome = solve_sqp_in(&first, &prob, &guess, &mut self.workspace);
        let mut spent = (0, 0);
        if let Err(SqpFailure::Unsafe {
            qps, iterations, ..
        }) = outcome
            && retry
        {
            spent = (qps, iterations);
            let tight = SqpConfig {
                solver_gap_tolerance: cfg.sqp_solver_retry_gap_tolerance,
                ..sqp.clone()
            };
            outcome = solve_sqp_in(&tight, &prob, &guess, &mut self.workspace);
        }
        match outcome {
            // Possibly the warm start itself, when no step improved on it: it is the
            // current plan re-rolled from the new start and passed the dense check against
            // every obstacle known now, so it is flown like any other plan.
            Ok(r) => Ok(Solved {
                plan: Arc::new(r.plan),
                qps: spent.0 + r.sqp_iterations,
                iterations: spent.1 + r.qp_iterations,
            }),
            Err(SqpFailure::Unsafe { .. }) => Err(SolveFailure::Unsafe),
            Err(SqpFailure::Infeasible(e)) => Err(SolveFailure::Infeasible(e)),
            Err(SqpFailure::Solver(e)) => Err(SolveFailure::Solver(e)),
        }
    }

    fn qp_counts(&self) -> (usize, usize) {
        self.workspace.counts()
    }

    fn box_clone(&self) -> Box<dyn Formulation> {
        Box::new(self.clone())
    }
}

impl FlownPlan for QuadPlan {
    fn t0_s(&self) -> f64 {
        self.t0_s
    }

    fn end_s(&self) -> f64 {
        QuadPlan::end_s(self)
    }

    fn sample(&self, t_s: f64) -> FlatOutput {
        QuadPlan::sample(self, t_s)
    }

    fn knot_positions(&self) -> Vec<Vector3<f64>> {
        self.knots.iter().map(|k| k.p).collect()
    }

    fn start_position(&self) -> Vector3<f64> {
        self.knots[0].p
    }

    fn curve(&self, per_step: usize) -> Vec<Vector3<f64>> {
        QuadPlan::curve(self, per_step)
    }

    fn chain_state_at(&self, t_s: f64) -> ChainState {
        let r = QuadPlan::sample(self, t_s);
        ChainState {
            p: r.p,
            v: r.v,
            a: r.a,
            j: r.j,
        }
    }

    fn rigid_state_at(&self, t_s: f64, _g_mps2: f64) -> State {
        self.state_at(t_s).0
    }
}

impl dyn FlownPlan {
    /// The full-dynamics plan, if this is one.
    pub fn as_quadrotor(&self) -> Option<&QuadPlan> {
        self.downcast_ref()
    }
}
