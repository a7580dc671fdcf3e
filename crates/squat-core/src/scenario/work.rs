//! How much work and memory a scenario asks for, checked against [`crate::limits`] before
//! anything is built (the forest, the trajectory, the planner) or flown.

use super::{Scenario, TrajectoryKind};
use crate::limits::{self, Limit, LimitError};

/// Flight duration of a scenario with a planner and no `sim.duration`, s.
pub const OPEN_FLIGHT_DURATION_S: f64 = 60.0;

/// A duration and the input most responsible for it (the key an error should name).
#[derive(Clone, Debug, PartialEq)]
pub struct FlightDuration {
    /// Seconds of flight.
    pub seconds: f64,
    /// Dotted key that set most of it.
    pub key: String,
    /// That key's value, as text.
    pub value: String,
}

impl Scenario {
    /// How long the flight lasts at most, s, without building anything: `sim.duration`, or
    /// the trajectory's duration plus `sim.settle`, or [`OPEN_FLIGHT_DURATION_S`] for a
    /// planner. Equal to [`crate::sim::Simulation::duration_hint`] of the flight.
    pub fn flight_duration(&self) -> FlightDuration {
        let s = &self.sim;
        if let Some(d) = s.duration {
            return FlightDuration {
                seconds: d,
                key: "sim.duration".into(),
                value: limits::number(d),
            };
        }
        if self.planner.is_some() {
            return FlightDuration {
                seconds: OPEN_FLIGHT_DURATION_S,
                key: "sim.duration".into(),
                value: format!("{OPEN_FLIGHT_DURATION_S} (a planner's default)"),
            };
        }
        let t = &self.trajectory;
        // (seconds of the trajectory, its key, the key's value)
        let (traj_s, key, value): (f64, &str, String) = match t.kind {
            TrajectoryKind::Hover => (0.0, "sim.settle", format!("{}", s.settle)),
            TrajectoryKind::Lemniscate => {
                let (laps, period) = (t.laps.unwrap_or(1.0), t.period.unwrap_or(4.0));
                let secs = laps * period + t.ramp.unwrap_or(0.0);
                if laps >= period {
                    (secs, "trajectory.laps", format!("{laps}"))
                } else {
                    (secs, "trajectory.period", format!("{period}"))
                }
            }
            TrajectoryKind::MinJerk | TrajectoryKind::MinSnap => match &t.durations {
                Some(d) => (
                    d.iter().sum(),
                    "trajectory.durations",
                    format!("{:?}", d.iter().take(4).collect::<Vec<_>>()),
                ),
                None => {
                    let speed = t.speed.unwrap_or(1.0);
                    let d = crate::trajectory::allocate_durations(&self.route(), speed);
                    (d.iter().sum(), "trajectory.speed", format!("{speed}"))
                }
            },
        };
        if s.settle > traj_s {
            FlightDuration {
                seconds: traj_s + s.settle,
                key: "sim.settle".into(),
                value: format!("{}", s.settle),
            }
        } else {
            FlightDuration {
                seconds: traj_s + s.settle,
                key: key.into(),
                value,
            }
        }
    }

    /// Controller steps of the whole flight (an upper bound: it may stop earlier).
    pub fn flight_steps(&self) -> f64 {
        (self.flight_duration().seconds * self.sim.controller_rate_hz).ceil()
    }

    /// Refuse a flight whose every step cannot be kept: for `--csv`, `squat render` and the
    /// GUI, which hold the whole telemetry ([`limits::RECORDED_STEPS`]).
    pub fn check_recordable(&self) -> Result<(), super::ScenarioError> {
        self.check_steps(&limits::RECORDED_STEPS).map_err(|e| {
            let mut err = super::ScenarioError::plain(&self.origin, e.detail());
            err.key = Some(e.key);
            err
        })
    }

    /// Controller steps against `limit`, naming the duration's key or the rate.
    fn check_steps(&self, limit: &Limit) -> Result<(), LimitError> {
        let d = self.flight_duration();
        let rate = self.sim.controller_rate_hz;
        let steps = self.flight_steps();
        // Blame the duration unless it would fit at the default rate of 1 kHz.
        if d.seconds * rate.min(1000.0) > limit.max as f64 {
            limit.check(&d.key, &d.value, steps)
        } else {
            limit.check("sim.controller_rate_hz", limits::number(rate), steps)
        }
    }

    /// Every work and memory limit of [`crate::limits`] that the scenario's values set.
    /// Call after the values themselves are validated (finite, positive rates).
    pub(super) fn check_limits(&self) -> Result<(), LimitError> {
        let s = &self.sim;
        let substeps = (1.0 / s.controller_rate_hz) / s.dt;
        limits::PLANT_SUBSTEPS.check("sim.dt", limits::number(s.dt), substeps.round())?;
        self.check_steps(&limits::CONTROLLER_STEPS)?;
        let d = self.flight_duration();
        let plant_steps = self.flight_steps() * substeps.round().max(1.0);
        if d.seconds * 1000.0 > limits::PLANT_STEPS.max as f64 {
            limits::PLANT_STEPS.check(&d.key, &d.value, plant_steps)?;
        }
        limits::PLANT_STEPS.check("sim.dt", limits::number(s.dt), plant_steps)?;

        let forest = self.world.random_forest.as_ref().map_or(0, |f| f.count);
        // A Poisson forest's trees: their mean, limited itself, and as obstacles (two a
        // tree with canopies).
        let mut poisson = 0.0;
        if let Some(f) = &self.world.poisson_forest {
            let trees = f.expected_trees();
            limits::FOREST_TREES.check(
                "world.poisson_forest.density_per_m2",
                limits::number(f.density_per_m2),
                trees,
            )?;
            poisson = trees * if f.canopy_probability > 0.0 { 2.0 } else { 1.0 };
        }
        let pockets = self.world.pockets.as_ref().map_or(0, |p| p.count);
        limits::POCKETS.check("world.pockets.count", pockets, pockets as f64)?;
        let plates = (pockets * crate::world::PLATES_PER_POCKET) as f64;
        let obstacles = self.obstacles.len() as f64 + forest as f64 + poisson + plates;
        if pockets > 0 {
            limits::OBSTACLES.check("world.pockets.count", pockets, obstacles)?;
        }
        if forest > 0 {
            limits::OBSTACLES.check("world.random_forest.count", forest, obstacles)?;
        }
        if poisson > 0.0 {
            limits::OBSTACLES.check(
                "world.poisson_forest.density_per_m2",
                limits::number(
                    self.world
                        .poisson_forest
                        .as_ref()
                        .map_or(0.0, |f| f.density_per_m2),
                ),
                obstacles,
            )?;
        }
        limits::OBSTACLES.check("obstacles", self.obstacles.len(), obstacles)?;

        let waypoints = self.mission.waypoints.len();
        limits::WAYPOINTS.check("mission.waypoints", waypoints, waypoints as f64)?;
        if self.planner.is_none() && self.trajectory.kind == TrajectoryKind::MinSnap {
            limits::MIN_SNAP_SEGMENTS.check(
                "mission.waypoints",
                format!("{waypoints} waypoints"),
                waypoints as f64 + 1.0,
            )?;
        }

        if let Some(p) = &self.planner {
            let key = |k: &str| format!("planner.{k}");
            limits::PLANNER_STEPS.check(&key("steps"), p.steps, p.steps as f64)?;
            limits::SUBKNOT_SAMPLES.check(
                &key("subknot_samples"),
                p.subknot_samples,
                p.subknot_samples as f64,
            )?;
            limits::SUBKNOT_POINTS.check(
                &key("subknot_samples"),
                p.subknot_samples,
                p.steps as f64 * p.subknot_samples as f64,
            )?;
            let replans = (d.seconds / p.replan_period_s).ceil();
            if d.seconds / 0.5 > limits::REPLANS.max as f64 {
                limits::REPLANS.check(&d.key, &d.value, replans)?;
            }
            limits::REPLANS.check(
                &key("replan_period_s"),
                limits::number(p.replan_period_s),
                replans,
            )?;
            for (k, v) in [
                ("scp_max_iterations", p.scp_max_iterations),
                ("sqp_max_iterations", p.sqp_max_iterations),
                ("sqp_first_iterations", p.sqp_first_iterations),
                ("sqp_stuck_iterations", p.sqp_stuck_iterations),
            ] {
                limits::PLANNER_ITERATIONS.check(&key(k), v, v as f64)?;
            }
            limits::SOLVER_ITERATIONS.check(
                &key("solver_max_iterations"),
                p.solver_max_iterations,
                p.solver_max_iterations as f64,
            )?;
            limits::MODEL_SUBSTEPS.check(
                &key("model_substeps"),
                p.model_substeps,
                p.model_substeps as f64,
            )?;
            if p.guidance || p.guided_cold_start {
                let (lo, hi) = (self.world.bounds_min, self.world.bounds_max);
                let cells: f64 = (0..3)
                    .map(|i| ((hi[i] - lo[i]) / p.guidance_cell_m).floor() + 1.0)
                    .product();
                // Blame the bounds when even the default cell (0.5 m) would not fit.
                let default_cells: f64 = (0..3)
                    .map(|i| ((hi[i] - lo[i]) / 0.5).floor() + 1.0)
                    .product();
                if default_cells > limits::GUIDANCE_CELLS.max as f64 {
                    limits::GUIDANCE_CELLS.check(
                        "world.bounds_max",
                        format!("{hi:?} (bounds_min {lo:?})"),
                        cells,
                    )?;
                }
                limits::GUIDANCE_CELLS.check(&key("guidance_cell_m"), p.guidance_cell_m, cells)?;
            }
        }
        Ok(())
    }
}
