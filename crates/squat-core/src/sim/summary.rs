//! Run summary: the figures `squat run` prints and writes as JSON.

use nalgebra::Vector3;
use serde::Serialize;

use super::{RealSample, Sample, Simulation, StopReason};
use crate::dynamics::State;
use crate::world::World;

/// Running aggregates kept while flying (so a summary never rescans the telemetry).
#[derive(Clone, Debug, Default)]
pub(super) struct Aggregates {
    pub steps: u64,
    pub sum_sq_error: f64,
    pub max_error: f64,
    pub max_att_error: f64,
    pub max_thrust: f64,
    pub max_moment: f64,
    pub saturated_steps: u64,
    pub min_clearance: Option<f64>,
    pub first_collision_s: Option<f64>,
    pub time_to_goal_s: Option<f64>,
    pub path_length_m: f64,
    /// Largest ‖v‖², m²/s² (its square root is the largest speed, exactly).
    pub max_speed_sq: f64,
    /// First time within [`ARRIVAL_RADIUS_M`] of the goal and the path length up to then.
    pub arrival: Option<(f64, f64)>,
    /// The real vehicle's aggregates, when it is modelled.
    pub real: Option<RealAggregates>,
}

/// Running aggregates of a real vehicle's flight.
#[derive(Clone, Debug, Default)]
pub(super) struct RealAggregates {
    /// Σ ‖p̂ − p‖², m².
    pub sum_sq_estimate_error: f64,
    /// Largest rotor speed, rad/s.
    pub peak_rotor_speed: f64,
    /// Σ over steps and rotors of (Δω / Δt)², (rad/s²)².
    pub sum_sq_rotor_accel: f64,
    /// Terms in that sum.
    pub rotor_accel_terms: u64,
    /// Rotor speeds and time of the previous step.
    pub previous: Option<([f64; 4], f64)>,
}

/// Arrival, for `arrival_time_s` and `average_speed_mps`: first within this distance of the
/// goal (seed 000's figures use the same definition), m.
pub const ARRIVAL_RADIUS_M: f64 = 0.5;

impl Aggregates {
    /// Check the clearance of `state` and record the minimum; returns it.
    pub fn observe_clearance(
        &mut self,
        world: &World,
        state: &State,
        radius: f64,
        t_s: f64,
    ) -> f64 {
        let c = world.nearest(&state.p).0 - radius;
        if self.min_clearance.is_none_or(|m| c < m) {
            self.min_clearance = Some(c);
        }
        if c < 0.0 && self.first_collision_s.is_none() {
            self.first_collision_s = Some(t_s);
        }
        c
    }

    #[inline(always)]
    pub fn observe(
        &mut self,
        s: &Sample,
        real: Option<&RealSample>,
        goal: &Vector3<f64>,
        tol: f64,
    ) {
        self.steps += 1;
        self.sum_sq_error += s.position_error_m * s.position_error_m;
        self.max_error = self.max_error.max(s.position_error_m);
        self.max_att_error = self.max_att_error.max(s.attitude_error_rad);
        self.max_thrust = self.max_thrust.max(s.input.thrust_n);
        self.max_moment = self.max_moment.max(s.input.moment_body_nm.amax());
        self.saturated_steps += u64::from(s.saturated);
        self.max_speed_sq = self.max_speed_sq.max(s.state.v.norm_squared());
        if let (Some(r), Some(real)) = (&mut self.real, real) {
            r.sum_sq_estimate_error += (real.estimate.p - s.state.p).norm_squared();
            let w = real.rotor_speeds_radps;
            r.peak_rotor_speed = w.iter().copied().fold(r.peak_rotor_speed, f64::max);
            if let Some((prev, t_prev)) = r.previous {
                let dt = s.t_s - t_prev;
                if dt > 0.0 {
                    for i in 0..4 {
                        let a = (w[i] - prev[i]) / dt;
                        r.sum_sq_rotor_accel += a * a;
                    }
                    r.rotor_accel_terms += 4;
                }
            }
            r.previous = Some((w, s.t_s));
        }
        // Distances compared squared: no square root per step.
        if self.time_to_goal_s.is_none() || self.arrival.is_none() {
            let d_goal_sq = (s.state.p - goal).norm_squared();
            if self.time_to_goal_s.is_none() && d_goal_sq < tol * tol && tol > 0.0 {
                self.time_to_goal_s = Some(s.t_s);
            }
            if self.arrival.is_none() && d_goal_sq < ARRIVAL_RADIUS_M * ARRIVAL_RADIUS_M {
                self.arrival = Some((s.t_s, self.path_length_m));
            }
        }
    }
}

/// Figures of one flight. Keys are stable: tools read the JSON.
#[derive(Clone, Debug, Serialize)]
pub struct Summary {
    /// Scenario name.
    pub scenario: String,
    /// Ended within `mission.goal_tolerance` of the goal.
    pub reached_goal: bool,
    /// Touched an obstacle at some point.
    pub collided: bool,
    /// Time of the first collision, s.
    pub first_collision_s: Option<f64>,
    /// Smallest clearance between the collision sphere and any obstacle, m.
    pub min_clearance_m: f64,
    /// RMS of ‖p − p_ref‖ over every step, m.
    pub rms_position_error_m: f64,
    /// Largest ‖p − p_ref‖, m.
    pub max_position_error_m: f64,
    /// ‖p − p_ref‖ at the end, m.
    pub final_position_error_m: f64,
    /// ‖p − goal‖ at the end, m.
    pub final_goal_distance_m: f64,
    /// Largest attitude error angle, rad.
    pub max_attitude_error_rad: f64,
    /// Largest applied thrust, N.
    pub max_thrust_n: f64,
    /// Largest applied moment component, N·m.
    pub max_moment_nm: f64,
    /// Fraction of steps with a clipped command.
    pub saturated_fraction: f64,
    /// Flight diverged (error beyond the limit, or the state left the finite numbers).
    pub diverged: bool,
    /// Why the flight ended.
    pub stop_reason: StopReason,
    /// Simulated time, s.
    pub sim_time_s: f64,
    /// Wall time of the simulation, s.
    pub wall_time_s: f64,
    /// Real-time factor sim_time / wall_time.
    pub real_time_factor: f64,
    /// Controller steps.
    pub steps: u64,
    /// First time within the goal tolerance, s.
    pub time_to_goal_s: Option<f64>,
    /// Length of the flown path, m.
    pub path_length_m: f64,
    /// Largest speed, m/s.
    pub max_speed_mps: f64,
    /// First time within 0.5 m of the goal, s.
    pub arrival_time_s: Option<f64>,
    /// Path length up to the arrival ÷ the arrival time, m/s.
    pub average_speed_mps: Option<f64>,
    /// Planner figures, when a planner flew.
    #[serde(skip_serializing_if = "Option::is_none", flatten)]
    pub planner: Option<PlannerSummary>,
    /// Real-vehicle figures, when rotors or sensors are modelled.
    #[serde(skip_serializing_if = "Option::is_none", flatten)]
    pub real: Option<RealSummary>,
}

/// Figures of a real vehicle's flight.
#[derive(Clone, Debug, Serialize)]
pub struct RealSummary {
    /// RMS of ‖p̂ − p‖ (estimate against truth) over every step, m.
    pub estimator_rms_position_error_m: f64,
    /// Fraction of steps on which the mixer (or the limits) could not meet the command.
    pub motor_saturated_fraction: f64,
    /// Largest rotor speed, rad/s (0 without rotors).
    pub peak_rotor_speed_radps: f64,
    /// RMS of the rotors' speed change per controller step over its duration, rad/s²: a
    /// proxy for motor heat (0 without rotors).
    pub rms_rotor_acceleration_radps2: f64,
    /// Tracking error and motor effort in one number, for `sweep` and `tune --metric`:
    /// `rms_position_error_m / ERROR_SCALE_M + rms_rotor_acceleration_radps2 /
    /// EFFORT_SCALE_RADPS2` (1 cm of RMS error weighs as much as 1000 rad/s² of RMS rotor
    /// acceleration).
    pub error_effort_cost: f64,
}

/// The tracking error that counts 1 in [`RealSummary::error_effort_cost`], m.
pub const ERROR_SCALE_M: f64 = 0.01;
/// The RMS rotor acceleration that counts 1 in [`RealSummary::error_effort_cost`], rad/s².
pub const EFFORT_SCALE_RADPS2: f64 = 1000.0;

/// Planner figures of a flight.
#[derive(Clone, Debug, Serialize)]
pub struct PlannerSummary {
    /// Replans attempted.
    pub replans: usize,
    /// Failed or infeasible solves.
    pub failed_solves: usize,
    /// Solves over budget.
    pub late_solves: usize,
    /// Median solve time, ms.
    pub solve_ms_median: f64,
    /// 90th percentile solve time, ms.
    pub solve_ms_p90: f64,
    /// 99th percentile solve time, ms.
    pub solve_ms_p99: f64,
    /// Longest solve, ms.
    pub solve_ms_max: f64,
    /// Median interior-point iterations per solve.
    pub qp_iterations_median: f64,
    /// Why the planner stopped, if it gave up.
    pub planner_stop_reason: Option<String>,
    /// Radius of the tracking tube the plans kept clear (0: no disturbance declared), m.
    pub tube_radius_m: f64,
    /// Stalls the planner escaped from along the guidance path (escapes started).
    pub stall_escapes: usize,
}

/// Value at quantile `q` of an unsorted slice (nearest rank); 0 for an empty slice.
pub fn quantile(values: &[f64], q: f64) -> f64 {
    if values.is_empty() {
        return 0.0;
    }
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f64::total_cmp);
    let idx = ((q * (v.len() - 1) as f64).round() as usize).min(v.len() - 1);
    v[idx]
}

pub(super) fn build(sim: &Simulation, wall_time_s: f64) -> Summary {
    let a = &sim.agg;
    let goal = Vector3::from(sim.scenario.mission.goal);
    let final_goal = (sim.state.p - goal).norm();
    // The last step taken, recorded or not (a summary-only flight keeps no telemetry).
    let final_err = sim
        .last
        .as_ref()
        .map_or(0.0, |s| (sim.state.p - s.reference.p).norm());
    let planner = sim.source.stats().map(|st| {
        let iters: Vec<f64> = st.qp_iterations.iter().map(|&i| i as f64).collect();
        PlannerSummary {
            replans: st.replans,
            failed_solves: st.failed_solves,
            late_solves: st.late_solves,
            solve_ms_median: quantile(&st.solve_ms, 0.5),
            solve_ms_p90: quantile(&st.solve_ms, 0.9),
            solve_ms_p99: quantile(&st.solve_ms, 0.99),
            solve_ms_max: st.solve_ms.iter().copied().fold(0.0, f64::max),
            qp_iterations_median: quantile(&iters, 0.5),
            planner_stop_reason: st.stop_reason,
            tube_radius_m: st.tube_radius_m,
            stall_escapes: st.stall_escapes,
        }
    });
    let sim_time = sim.time();
    Summary {
        scenario: sim.scenario.name.clone(),
        reached_goal: final_goal < sim.scenario.mission.goal_tolerance,
        collided: a.first_collision_s.is_some(),
        first_collision_s: a.first_collision_s,
        min_clearance_m: a.min_clearance.unwrap_or(f64::INFINITY).min(1e9),
        rms_position_error_m: if a.steps > 0 {
            (a.sum_sq_error / a.steps as f64).sqrt()
        } else {
            0.0
        },
        max_position_error_m: a.max_error,
        final_position_error_m: final_err,
        final_goal_distance_m: final_goal,
        max_attitude_error_rad: a.max_att_error,
        max_thrust_n: a.max_thrust,
        max_moment_nm: a.max_moment,
        saturated_fraction: if a.steps > 0 {
            a.saturated_steps as f64 / a.steps as f64
        } else {
            0.0
        },
        diverged: matches!(sim.stop, StopReason::Diverged | StopReason::NonFinite),
        stop_reason: sim.stop,
        sim_time_s: sim_time,
        wall_time_s,
        real_time_factor: if wall_time_s > 0.0 {
            sim_time / wall_time_s
        } else {
            0.0
        },
        steps: a.steps,
        time_to_goal_s: a.time_to_goal_s,
        path_length_m: a.path_length_m,
        max_speed_mps: a.max_speed_sq.sqrt(),
        arrival_time_s: a.arrival.map(|(t, _)| t),
        average_speed_mps: a.arrival.and_then(|(t, l)| (t > 0.0).then(|| l / t)),
        planner,
        real: a.real.as_ref().map(|r| {
            let steps = a.steps.max(1) as f64;
            let rms_accel = if r.rotor_accel_terms > 0 {
                (r.sum_sq_rotor_accel / r.rotor_accel_terms as f64).sqrt()
            } else {
                0.0
            };
            let rms_error = if a.steps > 0 {
                (a.sum_sq_error / a.steps as f64).sqrt()
            } else {
                0.0
            };
            RealSummary {
                estimator_rms_position_error_m: (r.sum_sq_estimate_error / steps).sqrt(),
                motor_saturated_fraction: a.saturated_steps as f64 / steps,
                peak_rotor_speed_radps: r.peak_rotor_speed,
                rms_rotor_acceleration_radps2: rms_accel,
                error_effort_cost: rms_error / ERROR_SCALE_M + rms_accel / EFFORT_SCALE_RADPS2,
            }
        }),
    }
}

impl Summary {
    /// Human-readable multi-line report.
    pub fn human(&self) -> String {
        let mut s = String::new();
        use std::fmt::Write;
        let _ = writeln!(s, "scenario               {}", self.scenario);
        let _ = writeln!(s, "stop reason            {:?}", self.stop_reason);
        let _ = writeln!(s, "reached goal           {}", self.reached_goal);
        let _ = writeln!(s, "diverged               {}", self.diverged);
        let _ = writeln!(
            s,
            "collided               {}{}",
            self.collided,
            self.first_collision_s
                .map_or(String::new(), |t| format!(" (first at {t:.3} s)"))
        );
        let _ = writeln!(s, "min clearance          {:.4} m", self.min_clearance_m);
        let _ = writeln!(
            s,
            "RMS position error     {:.3e} m",
            self.rms_position_error_m
        );
        let _ = writeln!(
            s,
            "max position error     {:.3e} m",
            self.max_position_error_m
        );
        let _ = writeln!(
            s,
            "final position error   {:.3e} m",
            self.final_position_error_m
        );
        let _ = writeln!(
            s,
            "max attitude error     {:.3e} rad",
            self.max_attitude_error_rad
        );
        let _ = writeln!(s, "max thrust             {:.4} N", self.max_thrust_n);
        let _ = writeln!(s, "max moment             {:.5} N·m", self.max_moment_nm);
        let _ = writeln!(
            s,
            "saturated              {:.2} %",
            100.0 * self.saturated_fraction
        );
        let _ = writeln!(
            s,
            "path length            {:.3} m   max speed {:.3} m/s",
            self.path_length_m, self.max_speed_mps
        );
        if let Some(t) = self.time_to_goal_s {
            let _ = writeln!(s, "time to goal           {t:.3} s");
        }
        if let (Some(t), Some(v)) = (self.arrival_time_s, self.average_speed_mps) {
            let _ = writeln!(
                s,
                "arrival (0.5 m)        {t:.3} s, average speed {v:.3} m/s"
            );
        }
        if let Some(p) = &self.planner {
            let _ = writeln!(
                s,
                "replans                {} (failed {}, late {})",
                p.replans, p.failed_solves, p.late_solves
            );
            let _ = writeln!(
                s,
                "solve time             median {:.3} ms, p90 {:.3} ms, max {:.3} ms",
                p.solve_ms_median, p.solve_ms_p90, p.solve_ms_max
            );
            let _ = writeln!(
                s,
                "QP iterations          median {}",
                p.qp_iterations_median
            );
            let _ = writeln!(s, "stall escapes          {}", p.stall_escapes);
            if p.tube_radius_m > 0.0 {
                let _ = writeln!(s, "tracking tube          {:.4} m", p.tube_radius_m);
            }
            if let Some(r) = &p.planner_stop_reason {
                let _ = writeln!(s, "planner stopped        {r}");
            }
        }
        if let Some(r) = &self.real {
            let _ = writeln!(
                s,
                "estimator RMS error    {:.3e} m",
                r.estimator_rms_position_error_m
            );
            let _ = writeln!(
                s,
                "motors saturated       {:.2} %",
                100.0 * r.motor_saturated_fraction
            );
            if r.peak_rotor_speed_radps > 0.0 {
                let _ = writeln!(
                    s,
                    "rotor speed            peak {:.1} rad/s, RMS acceleration {:.1} rad/s²",
                    r.peak_rotor_speed_radps, r.rms_rotor_acceleration_radps2
                );
            }
        }
        let _ = writeln!(
            s,
            "sim time               {:.3} s in {} steps, wall {:.3} s ({:.0}× real time)",
            self.sim_time_s, self.steps, self.wall_time_s, self.real_time_factor
        );
        s
    }
}
