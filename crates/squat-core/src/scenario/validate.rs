//! [`Scenario::validate`]: every value of a scenario checked, each failure naming its
//! dotted key.

use nalgebra::Vector3;

use super::{ObstacleConfig, Scenario, ShapeKind, TrajectoryKind};

/// A failed check: the dotted key and a message.
type Invalid = (String, String);

fn finite3(key: &str, v: &[f64; 3]) -> Result<(), Invalid> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err((key.into(), format!("must be finite, got {v:?}")))
    }
}
fn positive(key: &str, v: f64) -> Result<(), Invalid> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err((key.into(), format!("must be a finite number > 0, got {v}")))
    }
}
fn positive3(key: &str, v: &[f64; 3]) -> Result<(), Invalid> {
    if v.iter().all(|x| x.is_finite() && *x > 0.0) {
        Ok(())
    } else {
        Err((
            key.into(),
            format!("every component must be a finite number > 0, got {v:?}"),
        ))
    }
}
fn nonneg(key: &str, v: f64) -> Result<(), Invalid> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err((key.into(), format!("must be a finite number ≥ 0, got {v}")))
    }
}

impl Scenario {
    /// Check every value; on failure, the dotted key and a message.
    pub fn validate(&self) -> Result<(), (String, String)> {
        self.validate_world()?;
        self.validate_planner()?;
        self.validate_mission()?;
        self.validate_vehicle()?;
        self.validate_trajectory()?;
        self.validate_controller()?;
        self.validate_sim()?;
        self.validate_real()?;
        // Work and memory: before anything is built (the forest, the trajectory).
        self.check_limits()
            .map_err(crate::limits::LimitError::into_key_message)?;
        self.validate_geometry()
    }

    /// `[world]` bounds, the listed obstacles and the random forest.
    fn validate_world(&self) -> Result<(), Invalid> {
        let w = &self.world;
        finite3("world.bounds_min", &w.bounds_min)?;
        finite3("world.bounds_max", &w.bounds_max)?;
        if (0..3).any(|i| w.bounds_max[i] <= w.bounds_min[i]) {
            return Err((
                "world.bounds_max".into(),
                "must exceed world.bounds_min on every axis".into(),
            ));
        }
        for (i, o) in self.obstacles.iter().enumerate() {
            o.validate(i)?;
        }
        if let Some(f) = &w.random_forest {
            f.validate()?;
        }
        if let Some(f) = &w.poisson_forest {
            f.validate()?;
        }
        if let Some(p) = &w.pockets {
            p.validate()?;
        }
        Ok(())
    }

    /// `[planner]`, by its own checks (the first failure).
    fn validate_planner(&self) -> Result<(), Invalid> {
        if let Some(p) = &self.planner
            && let Err(errs) = p.validate()
        {
            // Each message starts with its dotted key.
            let first = &errs[0];
            let (key, msg) = first.split_once(' ').unwrap_or((first.as_str(), ""));
            return Err((key.to_string(), msg.to_string()));
        }
        Ok(())
    }

    /// `[mission]`: finite points, a positive goal tolerance.
    fn validate_mission(&self) -> Result<(), Invalid> {
        let m = &self.mission;
        finite3("mission.start", &m.start)?;
        finite3("mission.goal", &m.goal)?;
        for (i, p) in m.waypoints.iter().enumerate() {
            finite3(&format!("mission.waypoints.{i}"), p)?;
        }
        positive("mission.goal_tolerance", m.goal_tolerance)?;
        Ok(())
    }

    /// `[vehicle]`: mass, inertia, collision radius, the real vehicle's keys, thrust and
    /// moment limits.
    fn validate_vehicle(&self) -> Result<(), Invalid> {
        let v = &self.vehicle;
        positive("vehicle.mass", v.mass)?;
        let j = v.inertia.matrix();
        if !j.iter().all(|x| x.is_finite())
            || (j - j.transpose()).norm() > 1e-12 * j.norm()
            || j.cholesky().is_none()
        {
            return Err((
                "vehicle.inertia".into(),
                "must be symmetric positive definite".into(),
            ));
        }
        nonneg("vehicle.collision_radius", v.collision_radius)?;
        self.validate_real()?;
        nonneg("vehicle.thrust_min", v.thrust_min)?;
        positive("vehicle.thrust_max", v.thrust_max)?;
        if self.rotor_params().is_some() {
            // The rotors set the limits (validate_real checks they lift the vehicle).
        } else if v.thrust_max <= v.thrust_min {
            return Err((
                "vehicle.thrust_max".into(),
                "must exceed vehicle.thrust_min".into(),
            ));
        } else if v.thrust_max <= v.mass * v.gravity {
            return Err((
                "vehicle.thrust_max".into(),
                format!(
                    "{} N cannot lift {} kg (needs > {:.3} N)",
                    v.thrust_max,
                    v.mass,
                    v.mass * v.gravity
                ),
            ));
        }
        positive3("vehicle.moment_max", &v.moment_max)?;
        positive("vehicle.arm_length", v.arm_length)?;
        positive("vehicle.gravity", v.gravity)?;
        Ok(())
    }

    /// `[trajectory]`: durations, speed, the lemniscate's keys.
    fn validate_trajectory(&self) -> Result<(), Invalid> {
        let m = &self.mission;
        let t = &self.trajectory;
        if let Some(d) = &t.durations {
            let legs = m.waypoints.len() + 1;
            if d.len() != legs {
                return Err((
                    "trajectory.durations".into(),
                    format!(
                        "needs {legs} entries (start → {} waypoints → goal), got {}",
                        m.waypoints.len(),
                        d.len()
                    ),
                ));
            }
            if let Some(x) = d.iter().find(|x| !(x.is_finite() && **x > 0.0)) {
                return Err((
                    "trajectory.durations".into(),
                    format!("every duration must be > 0 s, got {x}"),
                ));
            }
        }
        if let Some(s) = t.speed {
            positive("trajectory.speed", s)?;
        }
        // Lemniscate keys are checked whatever the kind: a value that does not apply is
        // still refused when it is not a number.
        for (key, val) in [
            ("amplitude", t.amplitude),
            ("period", t.period),
            ("laps", t.laps),
            ("ramp", t.ramp),
        ] {
            if let Some(v) = val
                && !v.is_finite()
            {
                return Err((
                    format!("trajectory.{key}"),
                    format!("must be finite, got {v}"),
                ));
            }
        }
        if let Some(c) = &t.center {
            finite3("trajectory.center", c)?;
        }
        if t.kind == TrajectoryKind::Lemniscate {
            self.validate_lemniscate()?;
        }
        Ok(())
    }

    /// A lemniscate's centre, amplitude, period, laps and ramp, and its fit in the world.
    fn validate_lemniscate(&self) -> Result<(), Invalid> {
        let t = &self.trajectory;
        let m = &self.mission;
        finite3(
            "trajectory.center",
            &t.center.ok_or((
                "trajectory.center".to_string(),
                "is required for a lemniscate".to_string(),
            ))?,
        )?;
        for (key, val) in [
            ("amplitude", t.amplitude),
            ("period", t.period),
            ("laps", t.laps),
        ] {
            positive(
                &format!("trajectory.{key}"),
                val.ok_or((
                    format!("trajectory.{key}"),
                    "is required for a lemniscate".into(),
                ))?,
            )?;
        }
        nonneg("trajectory.ramp", t.ramp.unwrap_or(0.0))?;
        // The figure spans ±A along x and ±A/2 along y around its centre: it must fit
        // in the world, like every point of a mission.
        let (c, a) = (t.center.unwrap_or(m.start), t.amplitude.unwrap_or(1.0));
        let (lo, hi) = (&self.world.bounds_min, &self.world.bounds_max);
        let half = [a, a / 2.0, 0.0];
        if (0..3).any(|i| c[i] - half[i] < lo[i] || c[i] + half[i] > hi[i]) {
            return Err((
                "trajectory.amplitude".into(),
                format!(
                    "{a} m around {c:?} leaves the world bounds {lo:?}–{hi:?} (the figure spans ±amplitude along x, ±amplitude/2 along y)"
                ),
            ));
        }
        Ok(())
    }

    /// `[controller]`: non-negative gains and integral limit.
    fn validate_controller(&self) -> Result<(), Invalid> {
        let c = &self.controller;
        for (key, val) in [
            ("kp", c.kp),
            ("kd", c.kd),
            ("ki", c.ki),
            ("kp_att", c.kp_att),
            ("kd_att", c.kd_att),
            ("lambda", c.lambda),
            ("k", c.k),
        ] {
            nonneg(&format!("controller.{key}"), val)?;
        }
        nonneg("controller.integral_limit", c.integral_limit)?;
        Ok(())
    }

    /// `[sim]`: step, controller rate (a whole number of steps), duration, settle, model
    /// error, wind and gusts, divergence limit.
    fn validate_sim(&self) -> Result<(), Invalid> {
        let s = &self.sim;
        positive("sim.dt", s.dt)?;
        if s.dt > 0.1 {
            return Err((
                "sim.dt".into(),
                format!(
                    "{} s is too coarse for the attitude dynamics (≤ 0.1 s)",
                    s.dt
                ),
            ));
        }
        positive("sim.controller_rate_hz", s.controller_rate_hz)?;
        let ratio = (1.0 / s.controller_rate_hz) / s.dt;
        if ratio < 0.999 || (ratio - ratio.round()).abs() > 1e-6 {
            return Err((
                "sim.controller_rate_hz".into(),
                format!(
                    "its period must be a whole number (≥ 1) of sim.dt = {} s",
                    s.dt
                ),
            ));
        }
        if let Some(d) = s.duration {
            positive("sim.duration", d)?;
        }
        nonneg("sim.settle", s.settle)?;
        if !(s.model_error.is_finite() && s.model_error > -0.9 && s.model_error < 10.0) {
            return Err((
                "sim.model_error".into(),
                format!("must lie in (-0.9, 10), got {}", s.model_error),
            ));
        }
        finite3("sim.wind", &s.wind)?;
        finite3("sim.gust", &s.gust)?;
        positive("sim.gust_frequency", s.gust_frequency)?;
        // NaN compared false with every error: the flight could never diverge.
        positive("sim.divergence_limit", s.divergence_limit)?;
        Ok(())
    }

    /// Geometry: start, waypoints and goal must be in bounds and clear of obstacles.
    fn validate_geometry(&self) -> Result<(), Invalid> {
        let m = &self.mission;
        let v = &self.vehicle;
        let world = self.world();
        let r = v.collision_radius;
        let points = std::iter::once(("mission.start".to_string(), m.start))
            .chain(
                m.waypoints
                    .iter()
                    .enumerate()
                    .map(|(i, w)| (format!("mission.waypoints.{i}"), *w)),
            )
            .chain(std::iter::once(("mission.goal".to_string(), m.goal)));
        for (key, raw) in points {
            let key = key.as_str();
            let p = Vector3::from(raw);
            if !world.in_bounds(&p) {
                return Err((
                    key.into(),
                    format!(
                        "{raw:?} lies outside the world bounds {:?}–{:?}",
                        self.world.bounds_min, self.world.bounds_max
                    ),
                ));
            }
            let (d, idx) = world.nearest(&p);
            if d < r {
                let i = idx.unwrap_or(0);
                return Err((
                    key.into(),
                    format!(
                        "lies inside obstacle {i} ({}) or within the collision radius {r} m of it (clearance {d:.3} m)",
                        world.obstacles[i].kind_name()
                    ),
                ));
            }
        }
        Ok(())
    }
}

impl ObstacleConfig {
    /// The keys of obstacle `i` (`obstacles.i.*`): those of its shape only, each valid.
    fn validate(&self, i: usize) -> Result<(), Invalid> {
        let k = |f: &str| format!("obstacles.{i}.{f}");
        finite3(&k("center"), &self.center)?;
        let allowed: &[&str] = match self.shape {
            ShapeKind::Box => &["half_extents"],
            ShapeKind::Cylinder => &["axis", "radius", "half_length"],
            ShapeKind::Ellipsoid => &["semi_axes"],
        };
        let present = [
            ("half_extents", self.half_extents.is_some()),
            ("axis", self.axis.is_some()),
            ("radius", self.radius.is_some()),
            ("half_length", self.half_length.is_some()),
            ("semi_axes", self.semi_axes.is_some()),
        ];
        for (name, there) in present {
            if there && !allowed.contains(&name) {
                return Err((
                    k(name),
                    format!(
                        "does not apply to a {:?} (its keys: {})",
                        self.shape,
                        allowed.join(", ")
                    ),
                ));
            }
        }
        match self.shape {
            ShapeKind::Box => positive3(
                &k("half_extents"),
                &self
                    .half_extents
                    .ok_or((k("half_extents"), "is required for a box".into()))?,
            )?,
            ShapeKind::Cylinder => {
                self.axis.ok_or((
                    k("axis"),
                    "is required for a cylinder (\"x\" | \"y\" | \"z\")".into(),
                ))?;
                positive(
                    &k("radius"),
                    self.radius
                        .ok_or((k("radius"), "is required for a cylinder".into()))?,
                )?;
                if let Some(h) = self.half_length {
                    positive(&k("half_length"), h)?;
                }
            }
            ShapeKind::Ellipsoid => positive3(
                &k("semi_axes"),
                &self
                    .semi_axes
                    .ok_or((k("semi_axes"), "is required for an ellipsoid".into()))?,
            )?,
        }
        Ok(())
    }
}
