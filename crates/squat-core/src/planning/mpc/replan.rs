//! One replan: the start, the local problem, the solve and what is kept of it, and the
//! emergency stop after a failed or late solve.

use std::sync::Arc;
use std::time::Instant;

use nalgebra::Vector3;

use super::{MpcPlanner, Progress};
use crate::dynamics::State;
use crate::planning::config::PlannerModel;
use crate::planning::flown::{ChainState, FlownPlan};
use crate::planning::formulation::{LocalProblem, Replan, SolveFailure, Solved};
use crate::planning::integrator::Plan;
use crate::planning::integrator::qp::{Cut, QpProblem, QpSettings};
use crate::world::Obstacle;

impl MpcPlanner {
    /// Replan now (sim time `t_s`, vehicle state `state`). Normally driven by
    /// [`ReferenceSource::reference`](crate::trajectory::ReferenceSource::reference).
    pub fn replan(&mut self, t_s: f64, state: &State) {
        self.sense(&state.p);
        let t_start = t_s + self.cfg.solve_budget_s;
        let current = Arc::clone(self.shared_plan_at(t_start));
        let mut x0 = current.chain_state_at(t_start);
        let offset = self.offset_outside_tube(t_s, state);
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
        self.starts.push(x0.p);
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
        // Guided cold start whenever no plan has been accepted yet (formulations that ask).
        let no_plan_yet = current.as_integrator().is_some_and(|p| p.steps() == 0);
        let cold_guess = self.cold_guess_turn(no_plan_yet, &x0, &goal);
        let obstacles: Vec<&Obstacle> = self
            .world
            .obstacles
            .iter()
            .zip(&self.known)
            .filter(|(_, k)| **k)
            .map(|(o, _)| o)
            .collect();
        let (keep_out, shrunk) = self.replan_keep_out_m(&obstacles, &x0.p);
        if shrunk {
            self.tube_shrunk += 1;
        }
        let clock = Instant::now();
        // (plan, QPs, interior-point iterations) or a failure.
        // The bounds keep the constraint margin, as the obstacles do.
        let bounds = margined_bounds(
            self.bounds.0,
            self.bounds.1,
            self.cfg.constraint_margin_m,
            &[x0.p, goal],
        );
        let replan = Replan {
            problem: LocalProblem {
                start: x0,
                t0_s: t_start,
                goal,
                obstacles,
                radius_m: keep_out,
                bounds,
                ball,
            },
            current: current.as_ref(),
            offset,
            first: self.replan_index == 0,
            stuck: self.stuck(),
            cold_guess,
        };
        let result = self.formulation.solve(&self.cfg, &replan);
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
        self.keep_result(t_s, t_start, result, late);
    }

    /// Outside the tube the vehicle no longer follows the plan within the bound the
    /// constraints assume: a replan then plans from where it is. The vehicle's measured
    /// offset `(dp, dv)` from the reference at `t_s`, when it is outside the tube.
    fn offset_outside_tube(&self, t_s: f64, state: &State) -> Option<(Vector3<f64>, Vector3<f64>)> {
        self.tube.and_then(|tube| {
            let r = self.plan_at(t_s).sample(t_s);
            let dp = state.p - r.p;
            (dp.norm() > tube.radius_m).then_some((dp, state.v - r.v))
        })
    }

    /// The guess of this replan's first-plan try. While no plan has been accepted, the
    /// tries take turns: the guess along the guidance path at half the speed limit, the
    /// hold (a guidance path the first QP cannot follow must not keep the vehicle at the
    /// start), and the guess along the path paced within the axis limits (see
    /// [`MpcPlanner::cold_guess`]).
    fn cold_guess_turn(
        &mut self,
        no_plan_yet: bool,
        x0: &ChainState,
        goal: &Vector3<f64>,
    ) -> Option<Vec<Vector3<f64>>> {
        let turn = self.stats.failed_solves % 3;
        if no_plan_yet
            && turn != 1
            && self.cfg.guided_cold_start
            && self.formulation.wants_cold_guess()
        {
            self.cold_guess(x0, goal, turn == 2)
        } else {
            None
        }
    }

    /// The keep-out of this replan's obstacle rows from the start `x0` (the collision
    /// radius plus the part of the tube kept), m, and whether it keeps less than the whole
    /// tube.
    fn replan_keep_out_m(&self, obstacles: &[&Obstacle], x0: &Vector3<f64>) -> (f64, bool) {
        // A plan that starts inside the tube of an obstacle (a start placed within the
        // collision radius plus the tube of one) could not keep it at its first knots: that
        // replan keeps only the clearance its start has (the error is still small so close
        // to where the vehicle started at rest). See [`kept_tube_m`].
        let r = self.collision_radius_m;
        let clearance = |p: &Vector3<f64>| {
            obstacles
                .iter()
                .map(|o| o.signed_distance(p) - r)
                .fold(f64::INFINITY, f64::min)
        };
        let mut c0 = clearance(x0);
        // Likewise a goal closer than that to an obstacle, on the last approach.
        if (x0 - self.goal).norm() < self.cfg.sensing_radius_m {
            c0 = c0.min(clearance(&self.goal));
        }
        let tube = self.tube_radius_m();
        let m = self.cfg.constraint_margin_m;
        let usable = if self.formulation.model() == PlannerModel::Quadrotor {
            kept_tube_m(tube, c0, m)
        } else {
            // Formulation 1's obstacle rows are hard and margined: a start at rest
            // closer than the tube plus the margin would make its first QP infeasible
            // (forest seeds 6, 62 and 83 in wind then failed every solve), so it keeps
            // two margins' room, as before, and still loses up to a margin per replan
            // while riding on its keep-out (no collision measured).
            tube.min((c0 - 2.0 * m).max(0.0))
        };
        (r + usable, usable < tube)
    }

    /// Keep a solve's plan (queued to take over at `t_start`, superseding later ones) or,
    /// after a failure or a late solve under `enforce_wall_budget`, the plans in hand.
    fn keep_result(
        &mut self,
        t_s: f64,
        t_start: f64,
        result: Result<Solved, SolveFailure>,
        late: bool,
    ) {
        match result {
            Ok(Solved {
                plan,
                qps,
                iterations,
            }) => {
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

    /// The plans in hand from `t_s` on, sampled every 20 ms, against the known obstacles
    /// and the flight bounds: the smallest clearance of the vehicle's sphere plus the
    /// tube, m.
    fn clearance_ahead(&self, t_s: f64, plan: Option<&dyn FlownPlan>) -> f64 {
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
            let (lo, hi) = self.bounds;
            worst = worst.min((p - lo).min()).min((hi - p).min());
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
        let stop: Arc<dyn FlownPlan> = Arc::new(stop);
        if self.clearance_ahead(t_s, Some(stop.as_ref())) > ahead {
            while self.plans.len() > 1 && self.plans.back().is_some_and(|p| p.t0_s() >= t_s) {
                self.plans.pop_back();
            }
            self.plans.push_back(stop);
            self.counters.emergency_stops += 1;
        }
    }

    /// The emergency stop from the reference at `t_s`: a chain-of-integrators plan that
    /// brakes along the current velocity as hard as the v/a/j/s limits allow (its knots are
    /// pulled to the point a constant maximum deceleration would stop at, kept inside the
    /// flight bounds) and ends at rest. It keeps the flight bounds the plans keep (shrunk by
    /// the collision radius, the tube and the margin) at its knots and at
    /// `subknot_samples` points inside every step: braking along a descending velocity must
    /// not take the vehicle through the floor. No obstacle constraints: it is only flown
    /// when the plan in hand is worse. When no stop inside the bounds exists within the
    /// limits, the unbounded stop; `None` if that QP fails too.
    pub fn emergency_stop_plan(&self, t_s: f64) -> Option<Plan> {
        let x = self.plan_at(t_s).chain_state_at(t_s);
        let n = self.cfg.steps;
        let dt = self.cfg.dt_s();
        let a = self
            .cfg
            .max_acceleration_mps2
            .min(self.cfg.vertical_acceleration_mps2());
        let speed = x.v.norm();
        let (lo, hi) = margined_bounds(
            self.bounds.0,
            self.bounds.1,
            self.cfg.constraint_margin_m,
            &[x.p],
        );
        let along = x.p + x.v * (speed / (2.0 * a));
        let goal = Vector3::from_fn(|i, _| along[i].clamp(lo[i], hi[i]));
        let m = self.cfg.subknot_samples;
        let mut cuts = Vec::with_capacity(6 * n * (m + 1));
        for k in 0..n {
            for i in 1..=m + 1 {
                let tau_s = dt * i as f64 / (m + 1) as f64;
                for ax in 0..3 {
                    let e = Vector3::ith(ax, 1.0);
                    cuts.push(Cut {
                        step: k,
                        tau_s,
                        order: 0,
                        normal: e,
                        rhs: lo[ax],
                    });
                    cuts.push(Cut {
                        step: k,
                        tau_s,
                        order: 0,
                        normal: -e,
                        rhs: -hi[ax],
                    });
                }
            }
        }
        let mut qp = QpProblem {
            start: x,
            goal,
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
            cuts,
            ball: None,
            ball_points: Vec::new(),
            bound_mask: None,
        };
        let settings = QpSettings {
            tolerance: 1e-6,
            gap_tolerance: 1e-6,
            max_iterations: 200,
            iterative_refinement: true,
            equilibrate: true,
        };
        let sol = qp.solve(&settings).or_else(|_| {
            qp.cuts.clear();
            qp.goal = along;
            qp.solve(&settings)
        });
        Some(Plan::rollout(t_s, dt, x, sol.ok()?.snaps))
    }
}

/// The part of the tube `tube_m` a formulation-2 replan (soft obstacle rows) keeps from the
/// obstacles when its start (or, on
/// the last approach, its goal) has clearance `start_clearance_m` (beyond the collision
/// radius): the whole tube when the start keeps it, else the start's clearance less one
/// constraint margin (so that the start meets the QP's margined rows), never below 0.
/// "Keeps the tube" allows 10 µm: the plans' own checks pass a point 1 µm inside.
///
/// A start on a plan in hand that kept the whole tube keeps it, so a plan riding on its
/// keep-out is followed by one that keeps the same: the keep-out does not ratchet down from
/// one replan to the next. (It used to shrink whenever the start was closer than the tube
/// plus two margins, so that a plan riding on its keep-out lost up to a margin at every
/// replan, down to the bare collision radius.)
fn kept_tube_m(tube_m: f64, start_clearance_m: f64, margin_m: f64) -> f64 {
    if start_clearance_m >= tube_m - 1e-5 {
        tube_m
    } else {
        (start_clearance_m - margin_m).max(0.0)
    }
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
