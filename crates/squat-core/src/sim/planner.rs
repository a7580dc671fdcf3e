//! The planner a scenario flies and the tracking tube of the disturbances it declares.

use nalgebra::Vector3;

use super::{RealVehicle, SimError};
use crate::dynamics::{State, VehicleParams};
use crate::planning::{
    Disturbance, MpcPlanner, PlanAcceleration, PlannerModel, TrackingLoop, Tube, TubeError,
};
use crate::scenario::{Scenario, ScenarioError};
use crate::world::World;

/// The receding-horizon planner a scenario with a `[planner]` flies: its world, start, goal
/// and nominal vehicle, and the tube of the disturbances it declares ([`tube_for`]); `None`
/// when it flies a fixed trajectory. [`Simulation::new`] flies this planner; a planner-only
/// flight (tests, benches) builds the same one here.
pub fn planner_for(scenario: &Scenario) -> Result<Option<MpcPlanner>, SimError> {
    planner_in(scenario, &scenario.world(), &scenario.vehicle_params())
}

/// [`planner_for`] with the scenario's world and nominal vehicle already built.
pub(super) fn planner_in(
    scenario: &Scenario,
    world: &World,
    nominal: &VehicleParams,
) -> Result<Option<MpcPlanner>, SimError> {
    let Some(cfg) = &scenario.planner else {
        return Ok(None);
    };
    let err = |e: String| ScenarioError::plain(&scenario.origin, format!("planner: {e}"));
    let mut planner = MpcPlanner::with_vehicle(
        cfg.clone(),
        world,
        Vector3::from(scenario.mission.start),
        Vector3::from(scenario.mission.goal),
        nominal,
    )
    .map_err(|e| err(e.to_string()))?;
    if let Some(tube) = tube_for(scenario, nominal).map_err(|e| err(e.to_string()))? {
        planner.set_tube(tube).map_err(|e| err(e.to_string()))?;
    }
    Ok(Some(planner))
}

/// The tracking tube of a planner scenario: the bound on the tracking error its controller
/// keeps under the disturbances it declares (`sim.model_error`, `sim.wind`, `sim.gust`,
/// and the estimator's error with `[sensors]`); `None` when it declares none.
pub fn tube_for(scenario: &Scenario, nominal: &VehicleParams) -> Result<Option<Tube>, TubeError> {
    let s = &scenario.sim;
    let dist = Disturbance {
        model_error: s.model_error,
        wind_n: Vector3::from(s.wind),
        gust_amplitude_n: Vector3::from(s.gust),
        estimate_error_m: estimate_error_bound(scenario, nominal),
    };
    if dist.is_zero() {
        return Ok(None);
    }
    let accel = match &scenario.planner {
        Some(p) if p.model == PlannerModel::Quadrotor => PlanAcceleration::Thrust,
        Some(p) => {
            PlanAcceleration::PerAxis(p.max_acceleration_mps2, p.vertical_acceleration_mps2())
        }
        None => PlanAcceleration::PerAxis(0.0, 0.0),
    };
    let lp = TrackingLoop {
        kind: scenario.controller.kind,
        gains: scenario.controller.gains(),
    };
    Tube::compute(&lp, nominal, &dist, accel).map(Some)
}

/// The bound on the estimator's position error the tube covers, m: 4√3 σ of the
/// estimator's settled position covariance per axis (0 without `[sensors]`).
pub fn estimate_error_bound(scenario: &Scenario, nominal: &VehicleParams) -> f64 {
    let Some(cfg) = &scenario.sensors else {
        return 0.0;
    };
    let start = State::at_rest(Vector3::from(scenario.mission.start));
    let mut rv = RealVehicle::new(None, Some(cfg), nominal, &start, scenario.sim.dt, 0);
    let substeps = scenario.sim.substeps();
    let hyper = (rv.hyperperiod(substeps) * substeps) as u64;
    rv.settle_covariance(scenario.sim.dt, hyper, 30.0);
    rv.sensing.as_ref().map_or(0.0, |s| {
        4.0 * 3f64.sqrt() * s.estimator.filter.p[(0, 0)].max(0.0).sqrt()
    })
}
