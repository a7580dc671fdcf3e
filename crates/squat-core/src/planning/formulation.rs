//! [`Formulation`]: what the receding-horizon loop ([`MpcPlanner`](super::MpcPlanner)) asks
//! of a prediction model, so that sensing, replan timing, guidance, the tube and the
//! emergency stop are written once and fly either model without knowing which it has.
//!
//! This file knows neither model: plans cross it as [`FlownPlan`] trait objects, states as
//! the flat [`ChainState`], and the first plan's guess as bare knot positions. The two
//! implementations, which import it, are siblings: `Integrator` (formulation 1, chain of
//! integrators solved by SCP, [`super::integrator`]) and `Quadrotor` (formulation 2, full
//! rigid-body dynamics solved by SQP, [`super::quadrotor`]);
//! [`formulation_for`](super::formulation_for), in the parent module, picks the one a
//! `[planner]` table names.

use std::sync::Arc;

use nalgebra::Vector3;

use super::config::{PlannerConfig, PlannerModel};
use super::flown::{ChainState, FlownPlan};
use super::tube::Tube;
use crate::world::Obstacle;

/// Why one replan produced no plan.
#[derive(Clone, Debug, PartialEq)]
pub enum SolveFailure {
    /// The QP is (primal) infeasible: no plan satisfies the linearised constraints.
    Infeasible(String),
    /// The QP solver stopped without a solution (iterations, numerical trouble).
    Solver(String),
    /// The solver ran out of iterations without a plan that passes the continuous check.
    Unsafe,
}

/// The local problem of one replan: everything the SCP needs (and, with the vehicle
/// model, the SQP).
#[derive(Clone, Debug)]
pub struct LocalProblem<'a> {
    /// Plan start state (flat outputs p, v, a, j) and its time.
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

/// One replan as the loop poses it.
#[derive(Clone, Debug)]
pub struct Replan<'a> {
    /// The local problem; its start already carries `offset`.
    pub problem: LocalProblem<'a>,
    /// The plan flying at the start time (the warm start's source).
    pub current: &'a dyn FlownPlan,
    /// The measured offset `(Δp, Δv)` of the vehicle from the plan when it has left the
    /// tube (the plan starts from where the vehicle is), else `None`.
    pub offset: Option<(Vector3<f64>, Vector3<f64>)>,
    /// Whether this is the flight's first replan.
    pub first: bool,
    /// Whether the vehicle is stuck: the guidance is on and the plan has not moved for
    /// `stall_replans` replans. A formulation that spends few iterations per replan
    /// spends its first plan's budget then.
    pub stuck: bool,
    /// A first iterate along the guidance path, when [`Formulation::wants_cold_guess`]
    /// and no plan has been accepted yet: the positions of knots `0..=N` (knot `k` at
    /// `t0 + k·dt`), for the formulation to make its own guess of.
    pub cold_guess: Option<Vec<Vector3<f64>>>,
}

/// An accepted plan and what it cost.
#[derive(Clone, Debug)]
pub struct Solved {
    /// The plan.
    pub plan: Arc<dyn FlownPlan>,
    /// QPs solved.
    pub qps: usize,
    /// Interior-point iterations summed over the QPs.
    pub iterations: usize,
}

/// A prediction model and its solver, as the receding-horizon loop drives it.
pub trait Formulation: Send {
    /// The `planner.model` value it implements.
    fn model(&self) -> PlannerModel;

    /// The plan that holds `p` at rest from `t0_s` (flown before the first solve).
    fn hold(&self, cfg: &PlannerConfig, t0_s: f64, p: Vector3<f64>) -> Arc<dyn FlownPlan>;

    /// Whether the first plan is solved from a guess along the guidance path (the loop
    /// builds it, as [`Replan::cold_guess`], when `planner.guided_cold_start` is set).
    fn wants_cold_guess(&self) -> bool {
        false
    }

    /// Adapt the model's own actuator limits to a tracking tube (the loop shrinks the
    /// geometric constraints and the planner's acceleration limits itself).
    fn set_tube(&mut self, _tube: &Tube) {}

    /// The thrust range (N) and body moment limits (N·m) the plans may use, for a model
    /// whose inputs are thrust and moments; `None` for one planned in its flat outputs.
    fn input_limits(&self) -> Option<((f64, f64), [f64; 3])> {
        None
    }

    /// Solve one replan.
    fn solve(&mut self, cfg: &PlannerConfig, replan: &Replan<'_>) -> Result<Solved, SolveFailure>;

    /// QPs solved so far by updating the previous clarabel solver in place, and by a new
    /// solver ([`QpWorkspace::counts`](super::sparse_qp::QpWorkspace::counts)).
    fn qp_counts(&self) -> (usize, usize);

    /// A boxed copy (planners are cloned by the benchmarks and the GUI).
    fn box_clone(&self) -> Box<dyn Formulation>;
}

impl Clone for Box<dyn Formulation> {
    fn clone(&self) -> Self {
        self.box_clone()
    }
}
