//! Formulation 1 (`planner.model = "integrator"`, seed 000's default): a chain of
//! integrators `p → v → a → j` per axis driven by a piecewise-constant snap, solved by
//! sequential convex programming.
//!
//! - [`chain`]: the exact zero-order-hold discretisation and the piecewise-quartic [`Plan`];
//! - [`qp`]: one convex subproblem over the knot states, assembled for clarabel;
//! - [`scp`]: [`solve_scp`], one replan: linearise the obstacles at the previous iterate,
//!   solve, check the continuous plan, repeat;
//! - [`Integrator`]: the [`Formulation`] the receding-horizon loop drives.
//!
//! Names: `k` or `step` indexes the N steps of a horizon (knot `k` is at `t0 + k·dt`),
//! `tau_s` is time inside a step.

pub mod chain;
pub mod qp;
pub mod scp;

use nalgebra::Vector3;

pub use chain::{ChainState, Discretisation, Plan};
pub use scp::{ScpResult, plan_cost, solve_scp, solve_scp_in};

use super::config::{PlannerConfig, PlannerModel};
use super::flown::FlownPlan;
use super::formulation::{Formulation, Replan, SolveFailure, Solved};
use super::sparse_qp::QpWorkspace;

/// Formulation 1 as the receding-horizon loop flies it: each replan is an SCP solve
/// warm-started from the plan in hand (shifted to the new start by sampling it at the new
/// knot times), or from the guidance path for the first plan. Its QPs are solved in one
/// [`QpWorkspace`] kept from replan to replan.
#[derive(Clone, Debug, Default)]
pub struct Integrator {
    workspace: QpWorkspace,
}

impl Formulation for Integrator {
    fn model(&self) -> PlannerModel {
        PlannerModel::Integrator
    }

    fn hold(&self, _cfg: &PlannerConfig, t0_s: f64, p: Vector3<f64>) -> FlownPlan {
        FlownPlan::Integrator(Plan::hold(t0_s, p))
    }

    fn wants_cold_guess(&self) -> bool {
        true
    }

    fn solve(&mut self, cfg: &PlannerConfig, replan: &Replan<'_>) -> Result<Solved, SolveFailure> {
        let prob = &replan.problem;
        let held;
        let guess = match (replan.cold_guess.as_ref(), replan.current.as_integrator()) {
            (Some(g), _) | (None, Some(g)) => g,
            (None, None) => {
                held = Plan::hold(prob.t0_s, prob.start.p);
                &held
            }
        };
        solve_scp_in(cfg, prob, guess, &mut self.workspace).map(|r| Solved {
            plan: FlownPlan::Integrator(r.plan),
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
