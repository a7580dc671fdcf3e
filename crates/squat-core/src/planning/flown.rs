//! [`FlownPlan`]: what the [`MpcPlanner`](super::MpcPlanner) needs of a plan of either
//! prediction model to queue and fly it, and [`ChainState`], the flat state (p, v, a, j)
//! plans start from and are sampled to. The planner's sensing, timing and fallback rules
//! only use what the trait offers (times, samples, start states), so both models share
//! them.
//!
//! Neither formulation is named here: each one implements [`FlownPlan`] for its own plan
//! type (formulation 1's chain-of-integrators plan, formulation 2's rigid-body plan), and
//! the loop holds accepted plans as `Arc<dyn FlownPlan>`. Code that needs one model's plan
//! itself asks for it by its type (`downcast_ref`, or the `as_integrator` and
//! `as_quadrotor` each formulation adds).

use std::any::Any;
use std::fmt::Debug;

use nalgebra::Vector3;

use crate::dynamics::State;
use crate::trajectory::FlatOutput;

/// One axis-stacked knot state: position, velocity, acceleration, jerk.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct ChainState {
    /// Position, m.
    pub p: Vector3<f64>,
    /// Velocity, m/s.
    pub v: Vector3<f64>,
    /// Acceleration, m/s².
    pub a: Vector3<f64>,
    /// Jerk, m/s³.
    pub j: Vector3<f64>,
}

impl ChainState {
    /// At rest at `p`.
    pub fn at_rest(p: Vector3<f64>) -> Self {
        Self {
            p,
            ..Default::default()
        }
    }

    /// Derivative `order` (0 = p … 3 = j).
    pub fn order(&self, order: usize) -> &Vector3<f64> {
        match order {
            0 => &self.p,
            1 => &self.v,
            2 => &self.a,
            _ => &self.j,
        }
    }
}

/// One accepted plan, of either prediction model, as the planner queues and flies it.
pub trait FlownPlan: Any + Debug + Send + Sync {
    /// Sim time of knot 0, s.
    fn t0_s(&self) -> f64;

    /// Sim time of the last knot, s.
    fn end_s(&self) -> f64;

    /// The tracking reference at sim time `t_s`.
    fn sample(&self, t_s: f64) -> FlatOutput;

    /// Knot positions, m.
    fn knot_positions(&self) -> Vec<Vector3<f64>>;

    /// Position of knot 0, m.
    fn start_position(&self) -> Vector3<f64>;

    /// Positions along the plan, `per_step` samples per step, m.
    fn curve(&self, per_step: usize) -> Vec<Vector3<f64>>;

    /// (p, v, a, j) at `t_s`: exact for either model (a rigid-body plan's flat output).
    fn chain_state_at(&self, t_s: f64) -> ChainState;

    /// The rigid-body state at `t_s` under gravity `g_mps2`: exact for a rigid-body plan;
    /// for a chain plan the flat state (attitude from the acceleration with zero yaw, body
    /// rate from the differential-flatness map).
    fn rigid_state_at(&self, t_s: f64, g_mps2: f64) -> State;
}

impl dyn FlownPlan {
    /// The plan as its own type `P`, if it is one.
    pub fn downcast_ref<P: FlownPlan>(&self) -> Option<&P> {
        (self as &dyn Any).downcast_ref()
    }
}
