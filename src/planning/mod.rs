//! Planning: the receding-horizon MPC of seed 000 for unknown cluttered worlds, with two
//! prediction models (formulation 1, chain of integrators; formulation 2, the full
//! quaternion rigid body), and the global guidance it falls back on.
//!
//! - [`chain`]: the exact zero-order-hold chain of integrators and the piecewise-quartic
//!   [`Plan`] it produces;
//! - [`qp`]: one convex subproblem assembled for clarabel;
//! - [`mpc`]: [`MpcPlanner`], sensing, sequential convex programming, replan timing, the
//!   [`ReferenceSource`](crate::trajectory::ReferenceSource) the simulation flies;
//! - [`guidance`]: A* over the known obstacles for dead ends;
//! - [`config`]: [`PlannerConfig`], the `[planner]` table;
//! - [`flown`]: [`FlownPlan`], a plan of either model as the planner queues and flies it;
//! - [`tube`]: [`Tube`], the bound on the tracking error under the declared disturbances;
//! - [`tube`]: [`Tube`], the bound on the tracking error under the declared disturbances,
//!   which every plan keeps as extra clearance;
//! - [`quadrotor`]: formulation 2 (`planner.model = "quadrotor"`): the rigid-body model,
//!   its plans and the SQP that solves them.
//!
//! Names: times end in `_s`, `t0_s` is a plan's first knot; `step` indexes the N steps of a
//! horizon (knot `k` is at `t0 + k·dt`); `tau_s` is time inside a step. Obstacles handed to
//! the optimiser are always already inflated by the collision radius.

pub mod chain;
pub mod config;
pub mod flown;
pub mod guidance;
pub mod mpc;
pub mod qp;
pub mod quadrotor;
pub mod tube;

pub use chain::{ChainState, Discretisation, Plan};
pub use config::{PlannerConfig, PlannerKind, PlannerModel};
pub use flown::FlownPlan;
pub use guidance::GuidanceGrid;
pub use mpc::{
    FailureCounts, LocalProblem, MpcPlanner, PlannerError, PlannerOnlyFlight, Progress, ScpResult,
    SolveFailure, benchmark_problem_a, fly_planner_only, plan_cost, solve_scp,
};
pub use tube::{Disturbance, PlanAcceleration, TrackingLoop, Tube, TubeError};
