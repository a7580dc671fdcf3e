//! [`FlownPlan`]: a plan of either prediction model, as the [`MpcPlanner`](super::MpcPlanner)
//! queues and flies it. The planner's sensing, timing and fallback rules only use what
//! this type offers (times, samples, start states), so both models share them.

use nalgebra::Vector3;

use super::integrator::{ChainState, Plan};
use super::quadrotor::QuadPlan;
use crate::control::{desired_attitude, flatness};
use crate::dynamics::State;
use crate::trajectory::FlatOutput;

/// One accepted plan.
#[derive(Clone, Debug)]
pub enum FlownPlan {
    /// Formulation 1: chain of integrators (piecewise-quartic positions).
    Integrator(Plan),
    /// Formulation 2: full rigid-body dynamics (piecewise-constant thrust and moment),
    /// boxed (it carries its model and every RK4 state).
    Quadrotor(Box<QuadPlan>),
}

impl FlownPlan {
    /// Sim time of knot 0, s.
    pub fn t0_s(&self) -> f64 {
        match self {
            FlownPlan::Integrator(p) => p.t0_s,
            FlownPlan::Quadrotor(p) => p.t0_s,
        }
    }

    /// Sim time of the last knot, s.
    pub fn end_s(&self) -> f64 {
        match self {
            FlownPlan::Integrator(p) => p.end_s(),
            FlownPlan::Quadrotor(p) => p.end_s(),
        }
    }

    /// The tracking reference at sim time `t_s`.
    pub fn sample(&self, t_s: f64) -> FlatOutput {
        match self {
            FlownPlan::Integrator(p) => p.sample(t_s),
            FlownPlan::Quadrotor(p) => p.sample(t_s),
        }
    }

    /// Knot positions, m.
    pub fn knot_positions(&self) -> Vec<Vector3<f64>> {
        match self {
            FlownPlan::Integrator(p) => p.knots.iter().map(|k| k.p).collect(),
            FlownPlan::Quadrotor(p) => p.knots.iter().map(|k| k.p).collect(),
        }
    }

    /// Position of knot 0, m.
    pub fn start_position(&self) -> Vector3<f64> {
        match self {
            FlownPlan::Integrator(p) => p.knots[0].p,
            FlownPlan::Quadrotor(p) => p.knots[0].p,
        }
    }

    /// Positions along the plan, `per_step` samples per step, m.
    pub fn curve(&self, per_step: usize) -> Vec<Vector3<f64>> {
        match self {
            FlownPlan::Integrator(p) => p.curve(per_step),
            FlownPlan::Quadrotor(p) => p.curve(per_step),
        }
    }

    /// The chain-of-integrators plan, if this is one.
    pub fn as_integrator(&self) -> Option<&Plan> {
        match self {
            FlownPlan::Integrator(p) => Some(p),
            FlownPlan::Quadrotor(_) => None,
        }
    }

    /// The full-dynamics plan, if this is one.
    pub fn as_quadrotor(&self) -> Option<&QuadPlan> {
        match self {
            FlownPlan::Integrator(_) => None,
            FlownPlan::Quadrotor(p) => Some(p),
        }
    }

    /// (p, v, a, j) at `t_s`: exact for either model (a quadrotor plan's flat output).
    pub fn chain_state_at(&self, t_s: f64) -> ChainState {
        match self {
            FlownPlan::Integrator(p) => p.state_at(t_s).0,
            FlownPlan::Quadrotor(p) => {
                let r = p.sample(t_s);
                ChainState {
                    p: r.p,
                    v: r.v,
                    a: r.a,
                    j: r.j,
                }
            }
        }
    }

    /// The rigid-body state at `t_s` under gravity `g_mps2`: exact for a quadrotor plan;
    /// for a chain plan the flat state (attitude from the acceleration with zero yaw, body
    /// rate from the differential-flatness map).
    pub fn rigid_state_at(&self, t_s: f64, g_mps2: f64) -> State {
        match self {
            FlownPlan::Quadrotor(p) => p.state_at(t_s).0,
            FlownPlan::Integrator(p) => {
                let r = p.sample(t_s);
                let f = r.a + Vector3::new(0.0, 0.0, g_mps2);
                State {
                    p: r.p,
                    v: r.v,
                    q: desired_attitude(&f, r.yaw),
                    omega_body: flatness::body_rates(&r, g_mps2).omega,
                }
            }
        }
    }
}
