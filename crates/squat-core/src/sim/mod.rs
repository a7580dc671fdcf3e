//! The closed-loop simulation: reference source → controller → actuator limits → plant.
//!
//! One [`Simulation::step`] is one controller period: the reference is sampled, the
//! controller computes a command from the nominal model, the command is clipped to the
//! vehicle's limits and held while the plant (true mass and inertia, wind) integrates
//! `substeps` plant steps. Time is `step_index × period`, so runs are bit-for-bit
//! repeatable. Collisions are checked after every controller step against the true world.
//! The flight stops at its duration, on divergence (position error beyond
//! `sim.divergence_limit`) or if the state stops being finite; a collision with an obstacle
//! is recorded (and marked) but the flight goes on, since the sim models no contact. The
//! floor is solid: a centre below `world.bounds_min.z + collision_radius` (by more than
//! [`FLOOR_CONTACT_TOLERANCE_M`]) ends the flight as [`StopReason::Crashed`], a centre
//! outside the bounds as [`StopReason::LeftBounds`]; both count as a collision.

mod planner;
pub mod real;
mod summary;
mod telemetry;
#[cfg(test)]
mod tests;

pub use planner::{estimate_error_bound, planner_for, tube_for};
pub use real::{PeriodOutcome, RealVehicle};
pub use summary::{ARRIVAL_RADIUS_M, PlannerSummary, Summary, quantile as summary_quantile};
pub use summary::{EFFORT_SCALE_RADPS2, ERROR_SCALE_M, RealSummary};
pub use telemetry::{RealSample, Sample, write_csv, write_csv_rows};

use nalgebra::Vector3;

use crate::control::Controller;
use crate::dynamics::{Plant, State, VehicleParams, Wind};
use crate::scenario::{Scenario, ScenarioError};
use crate::trajectory::{FixedTrajectory, FlatOutput, PlanPreview, PlannerStats, ReferenceSource};
use crate::world::World;
use planner::planner_in;

/// How far the collision sphere may dip into the floor before the flight counts as
/// crashed, m: a graze, not a crash. The MPC keeps its plans in the bounds shrunk by the
/// collision radius exactly, so a plan that rides the floor bound is tracked a millimetre
/// or so into it.
pub const FLOOR_CONTACT_TOLERANCE_M: f64 = 0.01;

/// Slack of the clearance bound of a summary-only flight, m: a step skips its exact
/// clearance query only when (last exact clearance − path flown since − this) is above both
/// the minimum so far and zero. It covers the round-off of the distance queries and of the
/// summed step lengths (about 1e-12 m at warehouse scales) many times over.
const CLEARANCE_BOUND_SLACK_M: f64 = 1e-6;

/// Why a flight ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum StopReason {
    /// Still flying.
    Running,
    /// Flew its whole duration (or reached the goal, for planners).
    Completed,
    /// Position error exceeded `sim.divergence_limit`.
    Diverged,
    /// The state stopped being finite (stopped before it spread).
    NonFinite,
    /// Hit the floor: the collision sphere went below `world.bounds_min.z`.
    Crashed,
    /// The centre left the world bounds (other than through the floor).
    LeftBounds,
    /// The planner found no path to the goal through the obstacles it knows and brought
    /// the vehicle to rest (a safe stop short of the goal).
    GoalUnreachable,
}

/// Error building a simulation.
pub type SimError = ScenarioError;

/// A running flight.
pub struct Simulation {
    scenario: Scenario,
    world: World,
    nominal: VehicleParams,
    plant: Plant,
    wind: Wind,
    controller: Controller,
    source: Box<dyn ReferenceSource>,
    /// The source has no duration (a planner): the flight ends at the goal.
    open_ended: bool,
    state: State,
    step_index: u64,
    period_s: f64,
    substeps: usize,
    duration_s: f64,
    telemetry: Vec<Sample>,
    /// Keep every sample (`true`, the default) or only the last one.
    recording: bool,
    last: Option<Sample>,
    stop: StopReason,
    agg: summary::Aggregates,
    model_error: f64,
    /// Only the summary is wanted ([`Simulation::set_summary_only`]).
    summary_only: bool,
    /// The last clearance computed exactly, m, and the path flown since, m: clearance is
    /// 1-Lipschitz in position, so their difference bounds the clearance from below.
    clearance_anchor_m: f64,
    flown_since_anchor_m: f64,
    /// Rotors, sensors, estimator and latency, when the scenario turns any on.
    real: Option<RealVehicle>,
    /// One record per recorded sample when `real` is on (else empty).
    real_telemetry: Vec<RealSample>,
    /// The last step's real-vehicle record.
    last_real: Option<RealSample>,
}

impl Simulation {
    /// Build the flight a scenario describes.
    pub fn new(scenario: &Scenario) -> Result<Self, SimError> {
        let world = scenario.world();
        let nominal = scenario.vehicle_params();
        let source: Box<dyn ReferenceSource> = match planner_in(scenario, &world, &nominal)? {
            Some(planner) => Box::new(planner),
            None => Box::new(FixedTrajectory(scenario.trajectory()?.into())),
        };
        Ok(Self::with_source(scenario, world, nominal, source))
    }

    /// A copy of this flight at its current step, which flies on bit for bit as this one
    /// would (a snapshot, for "fly from here"); `None` when its reference source cannot be
    /// copied (see [`ReferenceSource::clone_source`]).
    pub fn try_clone(&self) -> Option<Self> {
        Some(Self {
            scenario: self.scenario.clone(),
            world: self.world.clone(),
            nominal: self.nominal.clone(),
            plant: self.plant.clone(),
            wind: self.wind.clone(),
            controller: self.controller.clone(),
            source: self.source.clone_source()?,
            open_ended: self.open_ended,
            state: self.state,
            step_index: self.step_index,
            period_s: self.period_s,
            substeps: self.substeps,
            duration_s: self.duration_s,
            telemetry: self.telemetry.clone(),
            recording: self.recording,
            last: self.last,
            stop: self.stop,
            agg: self.agg.clone(),
            model_error: self.model_error,
            summary_only: self.summary_only,
            clearance_anchor_m: self.clearance_anchor_m,
            flown_since_anchor_m: self.flown_since_anchor_m,
            real: self.real.clone(),
            real_telemetry: self.real_telemetry.clone(),
            last_real: self.last_real,
        })
    }

    /// Build a flight with an explicit reference source (a planner, or a test trajectory).
    pub fn with_source(
        scenario: &Scenario,
        world: World,
        nominal: VehicleParams,
        source: Box<dyn ReferenceSource>,
    ) -> Self {
        let sim = &scenario.sim;
        let plant = Plant::new(nominal.with_model_error(sim.model_error), sim.integrator);
        let period_s = 1.0 / sim.controller_rate_hz;
        let duration_s = sim.duration.unwrap_or_else(|| {
            source
                .duration()
                .map_or(crate::scenario::OPEN_FLIGHT_DURATION_S, |d| d + sim.settle)
        });
        let start = State::at_rest(Vector3::from(scenario.mission.start));
        let open_ended = source.duration().is_none();
        let real = scenario.has_real_vehicle().then(|| {
            RealVehicle::new(
                scenario.rotor_params(),
                scenario.sensors.as_ref(),
                &nominal,
                &start,
                sim.dt,
                scenario.latency_periods(),
            )
        });
        let mut s = Self {
            scenario: scenario.clone(),
            world,
            nominal,
            plant,
            wind: sim.wind_model(),
            controller: scenario.controller(),
            source,
            open_ended,
            state: start,
            step_index: 0,
            period_s,
            substeps: sim.substeps(),
            duration_s,
            // At most 2¹⁶ samples reserved (untouched pages until written); a longer flight
            // grows it as it goes, so no duration asks for its whole size at once.
            telemetry: Vec::with_capacity(((duration_s / period_s) as usize + 2).min(1 << 16)),
            recording: true,
            last: None,
            stop: StopReason::Running,
            agg: summary::Aggregates::default(),
            model_error: sim.model_error,
            summary_only: false,
            clearance_anchor_m: f64::NEG_INFINITY,
            flown_since_anchor_m: 0.0,
            real,
            real_telemetry: Vec::new(),
            last_real: None,
        };
        if s.real.is_some() {
            s.agg.real = Some(summary::RealAggregates::default());
        }
        s.agg
            .observe_clearance(&s.world, &s.state, s.nominal.collision_radius_m, 0.0);
        s
    }

    /// Sim time, s.
    pub fn time(&self) -> f64 {
        self.step_index as f64 * self.period_s
    }

    /// Controller steps taken.
    pub fn steps(&self) -> u64 {
        self.step_index
    }

    /// Whether the reference is a fixed trajectory (not a planner).
    pub fn has_fixed_reference(&self) -> bool {
        self.source.duration().is_some()
    }

    /// Time of the first collision so far, s.
    pub fn first_collision_s(&self) -> Option<f64> {
        self.agg.first_collision_s
    }

    /// Changes whenever the planner's plan preview may have changed (0 without a planner).
    pub fn plan_revision(&self) -> u64 {
        self.source.revision()
    }

    /// The plant's current model error.
    pub fn model_error(&self) -> f64 {
        self.model_error
    }

    /// Controller period, s.
    pub fn period(&self) -> f64 {
        self.period_s
    }

    /// Planned flight duration, s (the flight may stop earlier).
    pub fn duration_hint(&self) -> f64 {
        self.duration_s
    }

    /// True state of the vehicle.
    pub fn state(&self) -> &State {
        &self.state
    }

    /// The true world.
    pub fn world(&self) -> &World {
        &self.world
    }

    /// Nominal vehicle (what the controller believes).
    pub fn vehicle(&self) -> &VehicleParams {
        &self.nominal
    }

    /// The scenario the flight came from.
    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// Every recorded controller step.
    ///
    /// Empty when recording is off ([`Simulation::set_recording`]).
    pub fn telemetry(&self) -> &[Sample] {
        &self.telemetry
    }

    /// Keep every controller step in [`Simulation::telemetry`] (the default), or, when
    /// `false`, only the last one: the summary is kept by running aggregates either way, so
    /// `squat run` without `--csv` does not hold a whole flight in memory.
    ///
    /// Turning recording on also turns [`Simulation::set_summary_only`] off.
    pub fn set_recording(&mut self, on: bool) {
        self.recording = on;
        if on {
            self.summary_only = false;
        } else {
            self.telemetry = Vec::new();
            self.real_telemetry = Vec::new();
        }
    }

    /// Fly for the summary only (`true`; implies `set_recording(false)`), as `squat run`
    /// without `--csv` does. The flight and its summary stay bit for bit the same; what
    /// changes is the per-step clearance of [`Simulation::last_sample`]: a step whose
    /// clearance cannot lower the minimum nor start a collision (the last exact clearance
    /// minus the path flown since, a lower bound since clearance is 1-Lipschitz in
    /// position, is above both) skips the distance query to every obstacle, and its
    /// sample's `clearance_m` holds that lower bound instead. Anything that reads the
    /// per-step samples (the GUI, a recorded history) must leave this off (the default).
    pub fn set_summary_only(&mut self, on: bool) {
        self.summary_only = on;
        if on {
            self.set_recording(false);
        }
    }

    /// A summary-only flight's lower bound on the clearance now, when it proves that the
    /// exact clearance could not lower the minimum so far nor be a collision; `None` when
    /// the exact clearance is needed.
    #[inline]
    fn clearance_bound(&self) -> Option<f64> {
        if !self.summary_only {
            return None;
        }
        let lower = self.clearance_anchor_m - self.flown_since_anchor_m - CLEARANCE_BOUND_SLACK_M;
        let min = self.agg.min_clearance?;
        (lower > min.max(0.0)).then_some(lower)
    }

    /// The last step taken (recorded or not).
    pub fn last_sample(&self) -> Option<&Sample> {
        self.last.as_ref()
    }

    /// The controller, for live gain changes.
    pub fn controller_mut(&mut self) -> &mut Controller {
        &mut self.controller
    }

    /// The real vehicle's record of every recorded step (empty for an ideal vehicle or
    /// when recording is off).
    pub fn real_telemetry(&self) -> &[RealSample] {
        &self.real_telemetry
    }

    /// The real vehicle's record of the last step.
    pub fn last_real_sample(&self) -> Option<&RealSample> {
        self.last_real.as_ref()
    }

    /// The controller.
    pub fn controller(&self) -> &Controller {
        &self.controller
    }

    /// Change the plant's model error live (mass and inertia × (1 + e)).
    pub fn set_model_error(&mut self, e: f64) {
        if e.is_finite() && e > -0.9 {
            self.plant = Plant::new(self.nominal.with_model_error(e), self.plant.integrator);
            self.model_error = e;
        }
    }

    /// Change the rotors, sensors and latency live to those of `s` (a no-op when they are
    /// the flight's already); see [`RealVehicle::reconfigure`].
    pub fn set_real_config(&mut self, s: &Scenario) {
        let (rotors, sensors, latency) =
            (s.rotor_params(), s.sensors.as_ref(), s.latency_periods());
        let now = (
            self.scenario.rotor_params(),
            self.scenario.sensors.as_ref(),
            self.scenario.latency_periods(),
        );
        if now == (rotors, sensors, latency) {
            return;
        }
        if rotors.is_none() && sensors.is_none() {
            self.real = None;
        } else {
            self.real = Some(RealVehicle::reconfigured(
                self.real.take(),
                rotors,
                sensors,
                &self.nominal,
                &self.state,
                s.sim.dt,
                latency,
            ));
            if self.agg.real.is_none() {
                self.agg.real = Some(summary::RealAggregates::default());
            }
        }
        self.scenario.vehicle = s.vehicle.clone();
        self.scenario.sensors = s.sensors.clone();
    }

    /// Change the wind live.
    pub fn set_wind(&mut self, wind: Wind) {
        self.wind = wind;
    }

    /// Why the flight stopped, or `Running`.
    pub fn stop_reason(&self) -> StopReason {
        self.stop
    }

    /// Whether the flight has ended.
    pub fn is_finished(&self) -> bool {
        self.stop != StopReason::Running
    }

    /// Whether the vehicle has touched an obstacle so far.
    pub fn collided(&self) -> bool {
        self.agg.first_collision_s.is_some()
    }

    /// The reference at the current time, without advancing anything (fixed trajectories);
    /// for planners, the last reference used.
    pub fn current_reference(&self) -> FlatOutput {
        self.last
            .as_ref()
            .map_or_else(|| FlatOutput::hover(self.state.p), |s| s.reference)
    }

    /// The reference path sampled for drawing: the recorded references so far for planners,
    /// the whole trajectory for fixed ones.
    pub fn reference_path(&self) -> Vec<Vector3<f64>> {
        if self.source.duration().is_some()
            && let Ok(traj) = self.scenario.trajectory()
        {
            let d = traj.duration();
            let n = ((d / 0.05).ceil() as usize).clamp(2, 4000);
            return (0..=n)
                .map(|i| traj.sample(d * i as f64 / n as f64).p)
                .collect();
        }
        self.telemetry
            .iter()
            .step_by(20)
            .map(|s| s.reference.p)
            .collect()
    }

    /// The planner's current plan, if the reference comes from a planner.
    pub fn plan_preview(&self) -> Option<PlanPreview> {
        self.source.preview()
    }

    /// The planner's counters, if any.
    pub fn planner_stats(&self) -> Option<PlannerStats> {
        self.source.stats()
    }

    /// Advance one controller period. Does nothing once the flight has ended.
    ///
    /// On x86-64 CPUs with AVX2 the step (controller, limits, plant) is compiled for AVX2
    /// as well and that copy runs: the same IEEE operations in the same order (Rust never
    /// fuses or reassociates floating-point arithmetic), so both copies give the same
    /// flight bit for bit (tested); AVX2 only gives the compiler wider registers and
    /// three-operand instructions.
    pub fn step(&mut self) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: `step_avx2` only needs AVX2, which the CPU was just found to have.
            unsafe { self.step_avx2() };
            return;
        }
        self.step_portable();
    }

    /// [`Simulation::step`] compiled with AVX2 enabled.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn step_avx2(&mut self) {
        self.step_portable();
    }

    /// The step itself, inlined into both compiled copies. One function (about 150
    /// lines) on purpose: it is the hot loop, written in the order of one controller period
    /// (reference, controller, limits, plant substeps, telemetry), and the reference flights
    /// are pinned bit for bit to that order.
    #[inline(always)]
    fn step_portable(&mut self) {
        if self.is_finished() {
            return;
        }
        let t = self.time();
        let (out, input, saturated, next, real) = match &mut self.real {
            None => {
                let reference = self.source.reference(t, &self.state);
                let out =
                    self.controller
                        .update(&self.state, &reference, &self.nominal, self.period_s);
                let (input, saturated) = out.command.saturate(&self.plant.vehicle);
                let dt = self.period_s / self.substeps as f64;
                let mut next = self.state;
                // A steady wind's force is its constant part: no call per substep.
                let steady = self.wind.is_steady().then_some(self.wind.constant_n);
                for k in 0..self.substeps {
                    let f_ext = steady.unwrap_or_else(|| self.wind.force(t + k as f64 * dt));
                    next = self.plant.step(&next, &input, &f_ext, dt);
                }
                ((out, reference), input, saturated, next, None)
            }
            Some(rv) => {
                // The planner, like the controller, knows only the estimate.
                let reference = self.source.reference(t, &rv.seen(&self.state));
                let mut next = self.state;
                let o = rv.period(
                    &mut next,
                    &mut self.controller,
                    &reference,
                    &self.nominal,
                    &self.plant,
                    &self.wind,
                    t,
                    self.period_s,
                    self.substeps,
                );
                let real = RealSample {
                    estimate: o.estimate,
                    rotor_speeds_radps: o.rotor_speeds_radps,
                };
                (
                    (o.control, reference),
                    o.input,
                    o.saturated,
                    next,
                    Some(real),
                )
            }
        };
        let (out, reference) = out;
        let position_error_m = out.position_error.norm();
        // An estimate (and so the controller's error) gone non-finite, e.g. under a huge
        // `sensors.gyro_bias_gain`, stops the flight as non-finite before it is recorded:
        // saturation would otherwise fly the plant on finite but meaningless commands and
        // the summary's error figures would be NaN (`null`).
        if !position_error_m.is_finite() || real.as_ref().is_some_and(|r| !r.estimate.is_finite()) {
            self.stop = StopReason::NonFinite;
            return;
        }
        let clearance_m = match self.clearance_bound() {
            Some(lower) => lower,
            None => {
                let c = self.agg.observe_clearance(
                    &self.world,
                    &self.state,
                    self.nominal.collision_radius_m,
                    t,
                );
                self.clearance_anchor_m = c;
                self.flown_since_anchor_m = 0.0;
                c
            }
        };
        // Built in place as the latest sample; the telemetry gets the one copy.
        let sample = self.last.insert(Sample {
            t_s: t,
            state: self.state,
            reference,
            command: out.command,
            input,
            saturated,
            position_error_m,
            attitude_error_rad: out.attitude_error_rad,
            q_desired: out.q_desired,
            clearance_m,
        });
        self.agg.observe(
            sample,
            real.as_ref(),
            &Vector3::from(self.scenario.mission.goal),
            self.scenario.mission.goal_tolerance,
        );
        if self.recording {
            self.telemetry.push(*sample);
            if let Some(r) = real {
                self.real_telemetry.push(r);
            }
        }
        if real.is_some() {
            self.last_real = real;
        }
        self.step_index += 1;
        let moved_m = (next.p - self.state.p).norm();
        // A state too large to measure (its norms overflow, e.g. under a 1e300 N wind)
        // counts as non-finite too.
        if !next.is_finite() || !moved_m.is_finite() || !next.v.norm_squared().is_finite() {
            // Keep the last finite state: nothing non-finite spreads into telemetry.
            self.stop = StopReason::NonFinite;
            return;
        }
        self.agg.path_length_m += moved_m;
        self.flown_since_anchor_m += moved_m;
        self.state = next;
        // Compared squared (no square root); NaN, and an error too large to square, count as
        // diverged below.
        let err_now_sq = (self.state.p - reference.p).norm_squared();
        let limit = self.scenario.sim.divergence_limit;
        let floor_z =
            self.world.bounds_min.z + self.nominal.collision_radius_m - FLOOR_CONTACT_TOLERANCE_M;
        if self.state.p.z < floor_z || !self.world.in_bounds(&self.state.p) {
            self.stop = if self.state.p.z < floor_z {
                StopReason::Crashed
            } else {
                StopReason::LeftBounds
            };
            self.agg.first_collision_s.get_or_insert(self.time());
        // NaN counts as diverged.
        } else if err_now_sq.is_nan() || err_now_sq > limit * limit || err_now_sq == f64::INFINITY {
            self.stop = StopReason::Diverged;
        } else if self.time() >= self.duration_s - 1e-9 {
            self.stop = StopReason::Completed;
        } else if self.open_ended {
            let goal = Vector3::from(self.scenario.mission.goal);
            if (self.state.p - goal).norm() < self.scenario.mission.goal_tolerance
                && self.state.v.norm() < 0.1
            {
                self.stop = StopReason::Completed;
            } else if self.source.stopped() && self.state.v.norm() < 0.05 {
                // The planner gave up and its last plan has brought the vehicle to rest.
                let unreachable = self.source.stats().is_some_and(|s| s.goal_unreachable);
                self.stop = if unreachable {
                    StopReason::GoalUnreachable
                } else {
                    StopReason::Completed
                };
            }
        }
        if self.is_finished() {
            // The final state is checked too.
            self.agg.observe_clearance(
                &self.world,
                &self.state,
                self.nominal.collision_radius_m,
                self.time(),
            );
        }
    }

    /// Step until `t_s` or the end of the flight.
    pub fn run_until(&mut self, t_s: f64) {
        while !self.is_finished() && self.time() < t_s - 1e-9 {
            self.step();
        }
    }

    /// Step until `t_s` or the end of the flight, asking `stop` every tenth of a sim second
    /// whether to give up (an interrupt); returns `false` when it gave up.
    pub fn run_until_unless(&mut self, t_s: f64, stop: impl Fn() -> bool) -> bool {
        while !self.is_finished() && self.time() < t_s - 1e-9 {
            if stop() {
                return false;
            }
            self.run_until(t_s.min(self.time() + 0.1));
        }
        !stop()
    }

    /// Fly to the end.
    pub fn run_to_end(&mut self) {
        while !self.is_finished() {
            self.step();
        }
    }

    /// Figures of the flight so far. `wall_time_s` is the caller's measurement.
    pub fn summary(&self, wall_time_s: f64) -> Summary {
        summary::build(self, wall_time_s)
    }
}
