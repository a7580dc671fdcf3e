//! Planning: the receding-horizon MPC of seed 000 for unknown cluttered worlds, with two
//! prediction models (formulation 1, chain of integrators; formulation 2, the full
//! quaternion rigid body), and the global guidance it falls back on.
//!
//! The receding-horizon loop and the two prediction models it can fly are siblings:
//!
//! - [`mpc`]: [`MpcPlanner`], the receding-horizon loop: sensing, replan timing, guidance,
//!   the tube, fallback and emergency stop; the
//!   [`ReferenceSource`](crate::trajectory::ReferenceSource) the simulation flies;
//! - [`formulation`]: [`Formulation`], what the loop asks of a prediction model (one replan,
//!   a hold plan, the tube's actuator limits), and the [`LocalProblem`] of a replan; it
//!   knows neither model, and [`formulation_for`] (here) picks the one a `[planner]` table
//!   names;
//! - [`flown`]: [`FlownPlan`], what the loop needs of a plan of either model to queue and
//!   fly it (each model implements it for its own plan type), and [`ChainState`], the flat
//!   state (p, v, a, j) plans start from;
//! - [`integrator`]: formulation 1 (`planner.model = "integrator"`): the exact
//!   chain of integrators, its piecewise-quartic [`Plan`], its QP and the SCP that solves it;
//! - [`quadrotor`]: formulation 2 (`planner.model = "quadrotor"`): the rigid-body model,
//!   its plans and the SQP that solves them;
//! - [`sparse_qp`]: the sparse-QP layer both formulations solve with (triplets to CSC,
//!   clarabel's settings and status, in-place updates of an unchanged sparsity);
//! - [`guidance`]: A* over the known obstacles for dead ends;
//! - [`config`]: [`PlannerConfig`], the `[planner]` table;
//! - [`tube`]: [`Tube`], the bound on the tracking error under the declared disturbances,
//!   which every plan keeps as extra clearance.
//!
//! Imports run one way, with no cycle: [`formulation`] uses only [`flown`], [`config`] and
//! [`tube`], none of which names a model; [`integrator`] and [`quadrotor`] use those and
//! [`sparse_qp`], never each other; [`mpc`] and this module's [`formulation_for`] use them
//! all. Obstacle geometry both solvers and the guidance
//! share ([`Obstacle::box_distance`](crate::world::Obstacle::box_distance),
//! [`Obstacle::clearance_below`](crate::world::Obstacle::clearance_below)) is the world's.
//!
//! Names: times end in `_s`, `t0_s` is a plan's first knot; `step` indexes the N steps of a
//! horizon (knot `k` is at `t0 + k·dt`); `tau_s` is time inside a step. Obstacles handed to
//! the optimiser are always already inflated by the collision radius.

pub mod config;
pub mod flown;
pub mod formulation;
pub mod guidance;
pub mod integrator;
pub mod mpc;
pub mod quadrotor;
pub mod sparse_qp;
pub mod tube;
pub mod way;

pub use config::{PlannerConfig, PlannerKind, PlannerModel};
pub use flown::{ChainState, FlownPlan};
pub use formulation::{Formulation, LocalProblem, Replan, SolveFailure, Solved};
pub use guidance::GuidanceGrid;
pub use integrator::{Discretisation, Integrator, Plan, ScpResult, plan_cost, solve_scp};
pub use mpc::{
    FailureCounts, MpcPlanner, PlannerError, PlannerOnlyFlight, Progress, benchmark_problem_a,
    fly_planner_only,
};
pub use quadrotor::Quadrotor;
pub use tube::{Disturbance, PlanAcceleration, TrackingLoop, Tube, TubeError};

use crate::dynamics::VehicleParams;

/// The formulation `cfg.model` names; formulation 2 predicts with `vehicle`'s dynamics
/// (`None` for formulation 1, which needs none).
pub fn formulation_for(
    cfg: &PlannerConfig,
    vehicle: Option<&VehicleParams>,
) -> Option<Box<dyn Formulation>> {
    match cfg.model {
        PlannerModel::Integrator => Some(Box::<Integrator>::default()),
        PlannerModel::Quadrotor => vehicle.map(|v| Box::new(Quadrotor::for_planner(cfg, v)) as _),
    }
}
