//! Scenario files: TOML in, validated typed configuration out.
//!
//! A scenario names the world, the obstacles, the mission, the vehicle, the reference
//! (trajectory or planner), the controller and the simulation settings. Loading goes
//! text → TOML tree → `--set KEY=VALUE` overrides applied to the tree → serde into
//! [`Scenario`] (unknown keys refused) → [`Scenario::validate`]. Every error names the
//! origin (file or `--set`), the line and column where the file holds the key, and the key.

mod error;
mod overrides;
mod presets;
mod real;
mod validate;
mod work;

pub use error::{ScenarioError, leaf_keys};
pub use overrides::{apply_override, split_override};
pub use presets::{PRESETS, Preset, overrides_with_preset, preset};
pub use work::{FlightDuration, OPEN_FLIGHT_DURATION_S};

use std::path::Path;

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use crate::control::{Controller, ControllerKind, Gains};
use crate::dynamics::RotorLayout;
use crate::dynamics::{STANDARD_GRAVITY, StepScheme, VehicleParams, Wind};
use crate::planning::PlannerConfig;
use crate::sensors::SensorsConfig;
use crate::trajectory::{self, Trajectory};
use crate::world::{
    Axis, Obstacle, PocketsConfig, PoissonForestConfig, RandomForestConfig, Shape, World,
};

/// Largest scenario file read, bytes (scenarios are a few kB; this keeps a stray large file
/// from being read whole).
pub const MAX_FILE_BYTES: u64 = 4 << 20;

/// Scenarios shipped inside the binary, by name.
pub const BUILTIN: &[(&str, &str)] = &[
    (
        "warehouse",
        include_str!("../../../../scenarios/warehouse.toml"),
    ),
    (
        "aggressive",
        include_str!("../../../../scenarios/aggressive.toml"),
    ),
    ("forest", include_str!("../../../../scenarios/forest.toml")),
    ("city", include_str!("../../../../scenarios/city.toml")),
    ("trap", include_str!("../../../../scenarios/trap.toml")),
    (
        "bench_mpc",
        include_str!("../../../../scenarios/bench_mpc.toml"),
    ),
    (
        "crazyflie",
        include_str!("../../../../scenarios/crazyflie.toml"),
    ),
];

/// A whole scenario, as written in a TOML file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Display name.
    pub name: String,
    /// One-paragraph description.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub description: String,
    /// Flight bounds.
    pub world: WorldConfig,
    /// Static obstacles.
    #[serde(default)]
    pub obstacles: Vec<ObstacleConfig>,
    /// Start, goal and waypoints.
    pub mission: MissionConfig,
    /// Vehicle parameters.
    #[serde(default)]
    pub vehicle: VehicleConfig,
    /// Reference trajectory (used when there is no planner).
    #[serde(default)]
    pub trajectory: TrajectoryConfig,
    /// Receding-horizon planner; when present it replaces `[trajectory]` as the reference.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub planner: Option<PlannerConfig>,
    /// Tracking controller.
    #[serde(default)]
    pub controller: ControllerConfig,
    /// Simulation settings.
    #[serde(default)]
    pub sim: SimConfig,
    /// Sensors, estimator and latency; left out: the controller reads the true state at
    /// once (the ideal vehicle).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sensors: Option<SensorsConfig>,
    /// Where the scenario came from (file path or built-in name); not part of the file.
    #[serde(skip)]
    pub origin: String,
}

/// `[world]`: the flight volume.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorldConfig {
    /// Lower corner, m.
    pub bounds_min: [f64; 3],
    /// Upper corner, m.
    pub bounds_max: [f64; 3],
    /// Seeded random obstacles added to `[[obstacles]]` (seed 000's forest).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub random_forest: Option<RandomForestConfig>,
    /// A seeded Poisson forest by density (trunks from the floor up, optional canopies),
    /// added after the random forest's obstacles.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub poisson_forest: Option<PoissonForestConfig>,
    /// Seeded pockets resting on the floor or hanging from the ceiling, added after the
    /// Poisson forest's obstacles.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pockets: Option<PocketsConfig>,
}

/// One `[[obstacles]]` entry. Which keys apply depends on `shape`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObstacleConfig {
    /// "box" | "cylinder" | "ellipsoid".
    pub shape: ShapeKind,
    /// Centre (a point on the axis for cylinders), m.
    pub center: [f64; 3],
    /// Box half extents, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub half_extents: Option<[f64; 3]>,
    /// Cylinder axis.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub axis: Option<Axis>,
    /// Cylinder radius, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub radius: Option<f64>,
    /// Cylinder half length, m; left out: infinite.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub half_length: Option<f64>,
    /// Ellipsoid semi-axes, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub semi_axes: Option<[f64; 3]>,
}

/// Obstacle shape names.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ShapeKind {
    /// Axis-aligned box.
    Box,
    /// Cylinder along x, y or z.
    Cylinder,
    /// Axis-aligned ellipsoid.
    Ellipsoid,
}

/// `[mission]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MissionConfig {
    /// Start position (at rest, level), m.
    pub start: [f64; 3],
    /// Goal position, m.
    pub goal: [f64; 3],
    /// Intermediate waypoints, m.
    #[serde(default)]
    pub waypoints: Vec<[f64; 3]>,
    /// Distance to the goal under which the goal counts as reached, m.
    #[serde(default = "default_goal_tolerance")]
    pub goal_tolerance: f64,
}

fn default_goal_tolerance() -> f64 {
    0.1
}

/// Inertia as a diagonal `[Jxx, Jyy, Jzz]` or a full 3 × 3 matrix (rows), kg·m².
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum InertiaConfig {
    /// Diagonal entries.
    Diagonal([f64; 3]),
    /// Full symmetric matrix, row by row.
    Full([[f64; 3]; 3]),
}

impl InertiaConfig {
    /// As a matrix.
    pub fn matrix(&self) -> Matrix3<f64> {
        match self {
            InertiaConfig::Diagonal(d) => Matrix3::from_diagonal(&Vector3::from(*d)),
            InertiaConfig::Full(r) => Matrix3::from_fn(|i, j| r[i][j]),
        }
    }
}

/// `[vehicle]`. Defaults: a 250 g quadrotor (seed 001's mass, realistic inertia).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VehicleConfig {
    /// Mass, kg.
    pub mass: f64,
    /// Inertia, kg·m².
    pub inertia: InertiaConfig,
    /// Collision sphere radius, m.
    pub collision_radius: f64,
    /// Minimum collective thrust, N.
    pub thrust_min: f64,
    /// Maximum collective thrust, N.
    pub thrust_max: f64,
    /// Per-axis body moment limit, N·m.
    pub moment_max: [f64; 3],
    /// Arm length, m (drawing only).
    pub arm_length: f64,
    /// Gravity, m/s².
    pub gravity: f64,
    /// Rotor placement, "x" or "plus" (rotors are modelled when
    /// `rotor_thrust_coefficient` is given; see [`crate::dynamics::rotors`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rotor_layout: Option<RotorLayout>,
    /// Rotor thrust coefficient k_f, N/(rad/s)².
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rotor_thrust_coefficient: Option<f64>,
    /// Rotor drag-torque coefficient k_m, N·m/(rad/s)².
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rotor_torque_coefficient: Option<f64>,
    /// Lowest rotor speed, rad/s (default 0).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rotor_speed_min_radps: Option<f64>,
    /// Highest rotor speed, rad/s.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rotor_speed_max_radps: Option<f64>,
    /// First-order motor time constant, s (default 0: speeds follow at once).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub motor_time_constant_s: Option<f64>,
}

impl Default for VehicleConfig {
    fn default() -> Self {
        Self {
            mass: 0.25,
            inertia: InertiaConfig::Diagonal([2.5e-4, 2.5e-4, 4.5e-4]),
            collision_radius: 0.15,
            thrust_min: 0.0,
            thrust_max: 6.0,
            moment_max: [0.15, 0.15, 0.03],
            arm_length: 0.1,
            gravity: STANDARD_GRAVITY,
            rotor_layout: None,
            rotor_thrust_coefficient: None,
            rotor_torque_coefficient: None,
            rotor_speed_min_radps: None,
            rotor_speed_max_radps: None,
            motor_time_constant_s: None,
        }
    }
}

/// Reference trajectory kinds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum TrajectoryKind {
    /// Rest-to-rest quintic segments through the waypoints (seed 001).
    #[default]
    MinJerk,
    /// Minimum-snap 7th-order segments through the waypoints.
    MinSnap,
    /// Figure-eight around `center`.
    Lemniscate,
    /// Hold the start.
    Hover,
}

/// `[trajectory]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrajectoryConfig {
    /// Kind of reference.
    pub kind: TrajectoryKind,
    /// Segment durations, s (one per leg start → waypoints → goal).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub durations: Option<Vec<f64>>,
    /// Cruise speed for duration allocation when `durations` is left out, m/s.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub speed: Option<f64>,
    /// Lemniscate centre, m.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub center: Option<[f64; 3]>,
    /// Lemniscate amplitude, m.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub amplitude: Option<f64>,
    /// Lemniscate period, s.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub period: Option<f64>,
    /// Lemniscate laps.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub laps: Option<f64>,
    /// Lemniscate ramp-up and ramp-down time, s.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ramp: Option<f64>,
}

impl Default for TrajectoryConfig {
    fn default() -> Self {
        Self {
            kind: TrajectoryKind::MinJerk,
            durations: None,
            speed: Some(1.0),
            center: None,
            amplitude: None,
            period: None,
            laps: None,
            ramp: None,
        }
    }
}

/// `[controller]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerConfig {
    /// "pd" | "sliding".
    pub kind: ControllerKind,
    /// Position Kp, 1/s².
    pub kp: f64,
    /// Position Kd, 1/s.
    pub kd: f64,
    /// Position integral gain, 1/s³.
    pub ki: f64,
    /// PD attitude proportional gain, 1/s².
    pub kp_att: f64,
    /// PD attitude derivative gain, 1/s.
    pub kd_att: f64,
    /// Sliding surface slope λ, 1/s.
    pub lambda: f64,
    /// Sliding reaching gain K, 1/s.
    pub k: f64,
    /// Differential-flatness feed-forward on or off.
    pub feedforward: bool,
    /// Anti-windup bound on each integrated error component, m·s.
    pub integral_limit: f64,
}

impl Default for ControllerConfig {
    fn default() -> Self {
        Self {
            kind: ControllerKind::Sliding,
            kp: 100.0,
            kd: 20.0,
            ki: 0.0,
            kp_att: 2500.0,
            kd_att: 100.0,
            lambda: 80.0,
            k: 80.0,
            feedforward: true,
            integral_limit: 1.0,
        }
    }
}

impl ControllerConfig {
    /// The gains as the controller's struct.
    pub fn gains(&self) -> Gains {
        Gains {
            kp: self.kp,
            kd: self.kd,
            ki: self.ki,
            kp_att: self.kp_att,
            kd_att: self.kd_att,
            lambda: self.lambda,
            k: self.k,
        }
    }
}

/// `[sim]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimConfig {
    /// Plant integration step, s.
    pub dt: f64,
    /// Controller rate, Hz; its period must be a whole number of plant steps.
    pub controller_rate_hz: f64,
    /// Flight duration, s; left out: the trajectory's duration plus `settle`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub duration: Option<f64>,
    /// Time flown after the trajectory ends when `duration` is left out, s.
    pub settle: f64,
    /// "rk4" | "euler".
    pub integrator: StepScheme,
    /// Relative model error: the plant's mass and inertia are (1 + model_error) × nominal.
    pub model_error: f64,
    /// Constant wind force, world frame, N.
    pub wind: [f64; 3],
    /// Gust amplitude per axis, N.
    pub gust: [f64; 3],
    /// Gust base frequency, Hz.
    pub gust_frequency: f64,
    /// Position error beyond which the flight is declared diverged and stopped, m.
    pub divergence_limit: f64,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            dt: 0.001,
            controller_rate_hz: 1000.0,
            duration: None,
            settle: 2.0,
            integrator: StepScheme::Rk4,
            model_error: 0.0,
            wind: [0.0; 3],
            gust: [0.0; 3],
            gust_frequency: 0.5,
            divergence_limit: 5.0,
        }
    }
}

impl SimConfig {
    /// Wind model.
    pub fn wind_model(&self) -> Wind {
        Wind {
            constant_n: Vector3::from(self.wind),
            gust_amplitude_n: Vector3::from(self.gust),
            gust_frequency_hz: self.gust_frequency,
        }
    }

    /// Plant steps per controller period (validated to be a positive integer).
    pub fn substeps(&self) -> usize {
        ((1.0 / self.controller_rate_hz) / self.dt).round().max(1.0) as usize
    }
}

impl Scenario {
    /// Load a scenario file (or a built-in by name when no such path exists), apply
    /// `KEY=VALUE` overrides, deserialise and validate.
    ///
    /// A path that exists but cannot be read (a directory, no permission, not UTF-8) is an
    /// error even when a built-in has that name ([`Scenario::is_builtin`] tells which was
    /// used).
    pub fn load(path: &Path, overrides: &[String]) -> Result<Scenario, ScenarioError> {
        let (origin, text) = Self::read_source(path)?;
        Self::from_toml(&text, &origin, overrides)
    }

    /// The origin (as errors name it) and the TOML text [`Scenario::load`] reads for `path`:
    /// the file, or the built-in of that name when no such file exists. Hosts that build
    /// many variants of one scenario (sweeps) read it once and call [`Scenario::from_toml`].
    pub fn read_source(path: &Path) -> Result<(String, String), ScenarioError> {
        let origin = path.display().to_string();
        let builtin = BUILTIN.iter().find(|(n, _)| *n == origin);
        match std::fs::symlink_metadata(path) {
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                return match builtin {
                    Some((name, text)) => Ok((name.to_string(), text.to_string())),
                    None => Err(ScenarioError::io(&origin, &e)),
                };
            }
            Ok(meta) if meta.is_dir() => {
                return Err(ScenarioError::plain(
                    &origin,
                    format!(
                        "is a directory, not a scenario file{}",
                        if builtin.is_some() {
                            " (the built-in of that name is flown only when no such path exists)"
                        } else {
                            ""
                        }
                    ),
                ));
            }
            _ => {}
        }
        let meta = std::fs::metadata(path).map_err(|e| ScenarioError::io(&origin, &e))?;
        if meta.len() > MAX_FILE_BYTES {
            return Err(ScenarioError::plain(
                &origin,
                format!(
                    "is {} bytes; a scenario file is at most {MAX_FILE_BYTES} bytes",
                    meta.len()
                ),
            ));
        }
        let text = std::fs::read_to_string(path).map_err(|e| ScenarioError::io(&origin, &e))?;
        Ok((origin, text))
    }

    /// Whether this scenario is a built-in one (its origin names a built-in and no such
    /// path exists, which is when [`Scenario::load`] flies the built-in).
    pub fn is_builtin(&self) -> bool {
        BUILTIN.iter().any(|(n, _)| *n == self.origin)
            && std::fs::symlink_metadata(&self.origin).is_err()
    }

    /// A built-in scenario by name, with overrides.
    pub fn builtin(name: &str, overrides: &[String]) -> Result<Scenario, ScenarioError> {
        let (_, text) = BUILTIN.iter().find(|(n, _)| *n == name).ok_or_else(|| {
            ScenarioError::plain(name, format!("no built-in scenario named `{name}`"))
        })?;
        Self::from_toml(text, name, overrides)
    }

    /// Parse `text` (named `origin` in errors), apply overrides, validate.
    pub fn from_toml(
        text: &str,
        origin: &str,
        overrides: &[String],
    ) -> Result<Scenario, ScenarioError> {
        crate::limits::OVERRIDES
            .check(
                "--set",
                format!("{} overrides", overrides.len()),
                overrides.len() as f64,
            )
            .map_err(|e| ScenarioError::plain(origin, e.to_string()))?;
        let mut table: toml::Table =
            toml::from_str(text).map_err(|e| ScenarioError::from_toml(origin, text, &e))?;
        // The file alone must be valid, so that an error after the overrides is theirs.
        let mut scenario: Scenario = table
            .clone()
            .try_into()
            .map_err(|e: toml::de::Error| ScenarioError::from_toml_value(origin, text, &e))?;
        if !overrides.is_empty() {
            for o in overrides {
                apply_override(&mut table, o).map_err(|m| ScenarioError::set(o, m))?;
            }
            scenario = match table.try_into() {
                Ok(s) => s,
                Err(e) => return Err(Self::blame_override(text, overrides, &e)),
            };
        }
        scenario.origin = origin.to_string();
        if let Err((key, message)) = scenario.validate() {
            return Err(ScenarioError::invalid(
                origin, text, overrides, &key, message,
            ));
        }
        Ok(scenario)
    }

    /// The error of the first override after which the tree no longer deserialises, naming
    /// that override and its key (the tree carries no spans, so serde's message alone would
    /// not say where, e.g. "invalid length 4, expected fewer elements in array").
    fn blame_override(text: &str, overrides: &[String], all: &toml::de::Error) -> ScenarioError {
        let mut table: toml::Table = toml::from_str(text).unwrap_or_default();
        for o in overrides {
            if apply_override(&mut table, o).is_err() {
                break;
            }
            if let Err(e) = table.clone().try_into::<Scenario>() {
                let mut err = ScenarioError::set(o, e.message().trim().to_string());
                err.key = o.split('=').next().map(|k| k.trim().to_string());
                return err;
            }
        }
        ScenarioError::set(&overrides.join(" "), all.message().trim().to_string())
    }

    /// Serialise back to TOML that [`Scenario::load`] accepts.
    pub fn to_toml(&self) -> Result<String, toml::ser::Error> {
        toml::to_string(self)
    }

    /// The world with its obstacles (the listed ones, then the random forest's, the
    /// Poisson forest's, then the pockets').
    pub fn world(&self) -> World {
        let mut obstacles: Vec<Obstacle> = self
            .obstacles
            .iter()
            .map(ObstacleConfig::obstacle)
            .collect();
        if let Some(f) = &self.world.random_forest {
            obstacles.extend(f.generate(
                &Vector3::from(self.mission.start),
                &Vector3::from(self.mission.goal),
                self.vehicle.collision_radius,
            ));
        }
        if let Some(f) = &self.world.poisson_forest {
            obstacles.extend(f.generate(
                self.world.bounds_min[2],
                &Vector3::from(self.mission.start),
                &Vector3::from(self.mission.goal),
                self.vehicle.collision_radius,
                2 * crate::limits::FOREST_TREES.max,
            ));
        }
        if let Some(p) = &self.world.pockets {
            obstacles.extend(p.generate(
                self.world.bounds_min[2],
                self.world.bounds_max[2],
                &Vector3::from(self.mission.start),
                &Vector3::from(self.mission.goal),
                self.vehicle.collision_radius,
            ));
        }
        World {
            bounds_min: Vector3::from(self.world.bounds_min),
            bounds_max: Vector3::from(self.world.bounds_max),
            obstacles,
        }
    }

    /// Nominal vehicle parameters (what the controller believes).
    ///
    /// With rotors, the thrust and moment limits are the rotors' (`vehicle.thrust_min`,
    /// `thrust_max` and `moment_max` are then not used): the collective thrust range
    /// 4 k_f ω², and per axis the largest moment the rotors give alone at mid thrust.
    pub fn vehicle_params(&self) -> VehicleParams {
        let v = &self.vehicle;
        let mut params = VehicleParams {
            mass_kg: v.mass,
            inertia: v.inertia.matrix(),
            collision_radius_m: v.collision_radius,
            thrust_min_n: v.thrust_min,
            thrust_max_n: v.thrust_max,
            moment_max_nm: Vector3::from(v.moment_max),
            arm_length_m: v.arm_length,
            gravity_mps2: v.gravity,
        };
        if let Some(r) = self.rotor_params() {
            (params.thrust_min_n, params.thrust_max_n) = r.thrust_range_n();
            params.moment_max_nm = r.moment_range_nm();
        }
        params
    }

    /// A controller built from `[controller]`.
    pub fn controller(&self) -> Controller {
        let c = &self.controller;
        Controller::new(c.kind, c.gains(), c.feedforward, c.integral_limit)
    }

    /// Start, waypoints and goal in order.
    pub fn route(&self) -> Vec<Vector3<f64>> {
        let m = &self.mission;
        std::iter::once(m.start)
            .chain(m.waypoints.iter().copied())
            .chain(std::iter::once(m.goal))
            .map(Vector3::from)
            .collect()
    }

    /// The reference trajectory of `[trajectory]`.
    pub fn trajectory(&self) -> Result<Box<dyn Trajectory>, ScenarioError> {
        let t = &self.trajectory;
        let route = self.route();
        let durations = || match &t.durations {
            Some(d) => d.clone(),
            None => trajectory::allocate_durations(&route, t.speed.unwrap_or(1.0)),
        };
        let wrap = |e: trajectory::TrajectoryError| {
            ScenarioError::plain(&self.origin, format!("trajectory: {e}"))
        };
        Ok(match t.kind {
            TrajectoryKind::MinJerk => {
                Box::new(trajectory::min_jerk(&route, &durations()).map_err(wrap)?)
            }
            TrajectoryKind::MinSnap => {
                Box::new(trajectory::min_snap(&route, &durations()).map_err(wrap)?)
            }
            TrajectoryKind::Lemniscate => Box::new(
                trajectory::Lemniscate::new(
                    Vector3::from(t.center.unwrap_or(self.mission.start)),
                    t.amplitude.unwrap_or(1.0),
                    t.period.unwrap_or(4.0),
                    t.laps.unwrap_or(1.0),
                    t.ramp.unwrap_or(0.0),
                )
                .map_err(wrap)?,
            ),
            TrajectoryKind::Hover => Box::new(trajectory::Hover {
                p: Vector3::from(self.mission.start),
                yaw: 0.0,
            }),
        })
    }
}

impl ObstacleConfig {
    /// The geometric obstacle (call after validation).
    pub fn obstacle(&self) -> Obstacle {
        let shape = match self.shape {
            ShapeKind::Box => Shape::Box {
                half_extents: Vector3::from(self.half_extents.unwrap_or([0.5; 3])),
            },
            ShapeKind::Cylinder => Shape::Cylinder {
                axis: self.axis.unwrap_or(Axis::Z),
                radius: self.radius.unwrap_or(0.5),
                half_length: self.half_length,
            },
            ShapeKind::Ellipsoid => Shape::Ellipsoid {
                semi_axes: Vector3::from(self.semi_axes.unwrap_or([0.5; 3])),
            },
        };
        Obstacle {
            center: Vector3::from(self.center),
            shape,
        }
    }
}
