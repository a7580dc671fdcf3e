//! Formulation 1 (`planner.model = "integrator"`, seed 000's default): a chain of
//! integrators `p → v → a → j` per axis driven by a piecewise-constant snap, solved by
//! sequential convex programming.
//!
//! - [`chain`]: the exact zero-order-hold discretisation, the exact step of a
//!   [`ChainState`] and the piecewise-quartic [`Plan`];
//! - [`qp`]: one convex subproblem over the knot states, assembled for clarabel;
//! - [`scp`]: [`solve_scp`], one replan: linearise the obstacles at the previous iterate,
//!   solve, check the continuous plan, repeat;
//! - [`Integrator`]: the [`Formulation`] the receding-horizon loop drives; [`Plan`] is the
//!   [`FlownPlan`] it flies.
//!
//! Names: `k` or `step` indexes the N steps of a horizon (knot `k` is at `t0 + k·dt`),
//! `tau_s` is time inside a step.

pub mod chain;
pub mod qp;
pub mod scp;

use std::sync::Arc;

use nalgebra::Vector3;

pub use chain::{Discretisation, Plan};
pub use scp::{ScpResult, plan_cost, solve_scp, solve_scp_in};

use super::config::{PlannerConfig, PlannerModel};
use super::flown::{ChainState, FlownPlan};
use super::formulation::{Formulation, Replan, SolveFailure, Solved};
use super::sparse_qp::QpWorkspace;
use crate::control::{desired_attitude, flatness};
use crate::dynamics::State;
use crate::trajectory::FlatOutput;

/// Formulation 1 as the receding-horizon loop flies it: each replan is an SCP solve
/// warm-started from the plan in hand (shifted to the new start by sampling it at the new
/// knot times), or from the guidance path for the first plan ([`Replan::cold_guess`], its
/// knots at rest with zero snaps). Its QPs are solved in one
/// [`QpWorkspace`] kept from replan to replan.
#[derive(Clone, Debug, Default)]
pub struct Integrator {
    workspace: QpWorkspace,
}

impl Formulation for Integrator {
    fn model(&self) -> PlannerModel {
        PlannerModel::Integrator
    }

    fn hold(&self, _cfg: &PlannerConfig, t0_s: f64, p: Vector3<f64>) -> Arc<dyn FlownPlan> {
        Arc::new(Plan::hold(t0_s, p))
    }

    fn wants_cold_guess(&self) -> bool {
        true
    }

    fn solve(&mut self, cfg: &PlannerConfig, replan: &Replan<'_>) -> Result<Solved, SolveFailure> {
        let prob = &replan.problem;
        let built;
        let guess = match (replan.cold_guess.as_ref(), replan.current.as_integrator()) {
            // The guidance path's knots, each at rest, with zero snaps: not a rollout, only
            // the first iterate the SCP linearises at.
            (Some(knots), _) => {
                built = Plan {
                    t0_s: prob.t0_s,
                    dt_s: cfg.dt_s(),
                    knots: knots.iter().map(|p| ChainState::at_rest(*p)).collect(),
                    snaps: vec![Vector3::zeros(); cfg.steps],
                };
                &built
            }
            (None, Some(g)) => g,
            (None, None) => {
                built = Plan::hold(prob.t0_s, prob.start.p);
                &built
            }
        };
        solve_scp_in(cfg, prob, guess, &mut self.workspace).map(|r| Solved {
            plan: Arc::new(r.plan),
            qps: r.qps,
            iterations: r.iterations,
        })
    }

    fn qp_counts(&self) -> (usize, usize) {
        self.workspace.counts()
    }

    fn box_clone(&self) -> Box<dyn Formulation> {
        Box::new(self.clone())
    }
}

impl FlownPlan for Plan {
    fn t0_s(&self) -> f64 {
        self.t0_s
    }

    fn end_s(&self) -> f64 {
        Plan::end_s(self)
    }

    fn sample(&self, t_s: f64) -> FlatOutput {
        Plan::sample(self, t_s)
    }

    fn knot_positions(&self) -> Vec<Vector3<f64>> {
        self.knots.iter().map(|k| k.p).collect()
    }

    fn start_position(&self) -> Vector3<f64> {
        self.knots[0].p
    }

    fn curve(&self, per_step: usize) -> Vec<Vector3<f64>> {
        Plan::curve(self, per_step)
    }

    fn chain_state_at(&self, t_s: f64) -> ChainState {
        self.state_at(t_s).0
    }

    fn rigid_state_at(&self, t_s: f64, g_mps2: f64) -> State {
        let r = Plan::sample(self, t_s);
        let f = r.a + Vector3::new(0.0, 0.0, g_mps2);
        State {
            p: r.p,
            v: r.v,
            q: desired_attitude(&f, r.yaw),
            omega_body: flatness::body_rates(&r, g_mps2).omega,
        }
    }
}

impl dyn FlownPlan {
    /// The chain-of-integrators plan, if this is one.
    pub fn as_integrator(&self) -> Option<&Plan> {
        self.downcast_ref()
    }
}
