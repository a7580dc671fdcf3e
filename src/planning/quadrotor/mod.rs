//! Full-dynamics MPC (seed 000, formulation 2): the quaternion rigid-body model solved by
//! sequential quadratic programming with clarabel.
//!
//! - [`model`]: [`QuadModel`], the RK4 step of the rigid body and its analytic tangent-space
//!   Jacobians, and the `⊞`/`⊟` operators of the error state;
//! - [`plan`]: [`QuadPlan`], a piecewise-constant input sequence with its rollout, sampled
//!   as the tracking reference (p, v, a, jerk, snap, yaw and its rates);
//! - [`sqp`]: [`solve_sqp`], one replan: linearise, QP, line search on an ℓ1 merit.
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
pub use sqp::{SqpConfig, SqpFailure, SqpProblem, SqpResult, plan_cost, solve_sqp, warm_start};
