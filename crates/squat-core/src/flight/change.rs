//! Typed live changes: which scenario parameter, which value.
//!
//! A slider, a preset, a storyboard line or a GUI edit changes the flight through a
//! [`Change`]: a [`Param`] (one of the scenario values that may change while flying) and a
//! [`Value`] of that parameter's type. Changes are applied to the typed [`Scenario`] and
//! validated once, by [`Scenario::validate`] (the loader's validation). The text form
//! `KEY=VALUE` exists only where a person reads or writes it: storyboards, the timeline's
//! event list, saved sessions ([`Change::parse`], and [`Change`]'s `Display`).

use std::fmt;

use crate::control::ControllerKind;
use crate::scenario::{Scenario, split_override};
use crate::sensors::SensorsConfig;

/// The type of a parameter's value.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ValueKind {
    /// A real number (an optional key reads as absent until set).
    Number,
    /// Three real numbers, `[x, y, z]`.
    Vector,
    /// `true` or `false`.
    Flag,
    /// A controller law, `"pd"` or `"sliding"`.
    Law,
    /// A whole number ≥ 0 (a seed).
    Count,
}

/// A value of a live parameter.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Value {
    /// A real number.
    Number(f64),
    /// Three real numbers.
    Vector([f64; 3]),
    /// A flag.
    Flag(bool),
    /// A controller law.
    Law(ControllerKind),
    /// A whole number.
    Count(u64),
}

impl Value {
    /// The value's type.
    pub fn kind(&self) -> ValueKind {
        match self {
            Value::Number(_) => ValueKind::Number,
            Value::Vector(_) => ValueKind::Vector,
            Value::Flag(_) => ValueKind::Flag,
            Value::Law(_) => ValueKind::Law,
            Value::Count(_) => ValueKind::Count,
        }
    }

    /// Whether the two are the same value, bit for bit (a number and its negative zero
    /// differ; a NaN equals itself), so a change is sent exactly when a bit moved.
    pub fn same(&self, other: &Value) -> bool {
        match (self, other) {
            (Value::Number(a), Value::Number(b)) => a.to_bits() == b.to_bits(),
            (Value::Vector(a), Value::Vector(b)) => {
                a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
            }
            _ => self == other,
        }
    }
}

impl fmt::Display for Value {
    /// TOML, exact: numbers in their shortest round-trip form.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Value::Number(x) => write!(f, "{x:?}"),
            Value::Vector([x, y, z]) => write!(f, "[{x:?}, {y:?}, {z:?}]"),
            Value::Flag(b) => write!(f, "{b}"),
            Value::Law(ControllerKind::Pd) => write!(f, "\"pd\""),
            Value::Law(ControllerKind::Sliding) => write!(f, "\"sliding\""),
            Value::Count(n) => write!(f, "{n}"),
        }
    }
}

/// Where a parameter lives in the scenario, mutably.
enum Slot<'a> {
    Number(&'a mut f64),
    Optional(&'a mut Option<f64>),
    Vector(&'a mut [f64; 3]),
    Flag(&'a mut bool),
    Law(&'a mut ControllerKind),
    Count(&'a mut u64),
}

impl Slot<'_> {
    fn set(self, value: Value) {
        match (self, value) {
            (Slot::Number(x), Value::Number(v)) => *x = v,
            (Slot::Optional(x), Value::Number(v)) => *x = Some(v),
            (Slot::Vector(x), Value::Vector(v)) => *x = v,
            (Slot::Flag(x), Value::Flag(v)) => *x = v,
            (Slot::Law(x), Value::Law(v)) => *x = v,
            (Slot::Count(x), Value::Count(v)) => *x = v,
            // A `Change` is built only with a value of its parameter's kind.
            _ => unreachable!("a change's value has its parameter's kind"),
        }
    }
}

/// The section of the scenario a parameter lives in: mutably (an absent `[sensors]`
/// table is created with its defaults, as a `sensors.KEY` line in a file would) and by
/// reference (absent: `None`).
macro_rules! section {
    (mut controller, $s:expr) => {
        &mut $s.controller
    };
    (mut sim, $s:expr) => {
        &mut $s.sim
    };
    (mut vehicle, $s:expr) => {
        &mut $s.vehicle
    };
    (mut sensors, $s:expr) => {
        $s.sensors.get_or_insert_with(SensorsConfig::default)
    };
    (ref controller, $s:expr) => {
        Some(&$s.controller)
    };
    (ref sim, $s:expr) => {
        Some(&$s.sim)
    };
    (ref vehicle, $s:expr) => {
        Some(&$s.vehicle)
    };
    (ref sensors, $s:expr) => {
        $s.sensors.as_ref()
    };
}

/// A field's value as a [`Value`] (an optional field that is absent: `None`).
macro_rules! read {
    (Number, $x:expr) => {
        Some(Value::Number(*$x))
    };
    (Optional, $x:expr) => {
        $x.map(Value::Number)
    };
    (Vector, $x:expr) => {
        Some(Value::Vector(*$x))
    };
    (Flag, $x:expr) => {
        Some(Value::Flag(*$x))
    };
    (Law, $x:expr) => {
        Some(Value::Law(*$x))
    };
    (Count, $x:expr) => {
        Some(Value::Count(*$x))
    };
}

/// The value kind of a slot kind.
macro_rules! kind_of {
    (Optional) => {
        ValueKind::Number
    };
    ($k:ident) => {
        ValueKind::$k
    };
}

/// One table of the live parameters: name, key, slot kind, section and field. Everything
/// else (the key's spelling, reading, writing, the value's type) is made from it.
macro_rules! params {
    ($( $(#[$doc:meta])* $name:ident = $key:literal, $slot:ident, $sec:ident . $field:ident; )*) => {
        /// A scenario parameter that may change while flying.
        #[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
        pub enum Param {
            $( $(#[$doc])* $name, )*
        }

        impl Param {
            /// Every live parameter, in the order changes are listed.
            pub const ALL: &'static [Param] = &[$(Param::$name),*];

            /// The scenario key (`controller.kp`).
            pub fn key(self) -> &'static str {
                match self {
                    $(Param::$name => $key,)*
                }
            }

            /// The type of the parameter's value.
            pub fn kind(self) -> ValueKind {
                match self {
                    $(Param::$name => kind_of!($slot),)*
                }
            }

            /// The parameter's value in `s` (`None` when `s` has no such value: an
            /// optional key left out, or no `[sensors]` table).
            pub fn get(self, s: &Scenario) -> Option<Value> {
                match self {
                    $(Param::$name => {
                        let section = section!(ref $sec, s)?;
                        read!($slot, &section.$field)
                    })*
                }
            }

            fn slot(self, s: &mut Scenario) -> Slot<'_> {
                match self {
                    $(Param::$name => Slot::$slot(&mut section!(mut $sec, s).$field),)*
                }
            }
        }
    };
}

params! {
    /// `controller.kind`: the attitude law.
    ControllerKind = "controller.kind", Law, controller.kind;
    /// `controller.kp`, 1/s².
    Kp = "controller.kp", Number, controller.kp;
    /// `controller.kd`, 1/s.
    Kd = "controller.kd", Number, controller.kd;
    /// `controller.ki`, 1/s³.
    Ki = "controller.ki", Number, controller.ki;
    /// `controller.kp_att`, 1/s².
    KpAtt = "controller.kp_att", Number, controller.kp_att;
    /// `controller.kd_att`, 1/s.
    KdAtt = "controller.kd_att", Number, controller.kd_att;
    /// `controller.lambda` (λ), 1/s.
    Lambda = "controller.lambda", Number, controller.lambda;
    /// `controller.k` (K), 1/s.
    K = "controller.k", Number, controller.k;
    /// `controller.integral_limit`, m·s.
    IntegralLimit = "controller.integral_limit", Number, controller.integral_limit;
    /// `controller.feedforward`.
    Feedforward = "controller.feedforward", Flag, controller.feedforward;
    /// `sim.model_error`, relative.
    ModelError = "sim.model_error", Number, sim.model_error;
    /// `sim.wind`, world frame, N.
    Wind = "sim.wind", Vector, sim.wind;
    /// `sim.gust`, per axis, N.
    Gust = "sim.gust", Vector, sim.gust;
    /// `sim.gust_frequency`, Hz.
    GustFrequency = "sim.gust_frequency", Number, sim.gust_frequency;
    /// `sensors.seed`.
    SensorSeed = "sensors.seed", Count, sensors.seed;
    /// `sensors.imu_rate_hz`.
    ImuRate = "sensors.imu_rate_hz", Number, sensors.imu_rate_hz;
    /// `sensors.gyro_noise_density`, rad/s/√Hz.
    GyroNoiseDensity = "sensors.gyro_noise_density", Number, sensors.gyro_noise_density;
    /// `sensors.gyro_bias_random_walk`, rad/s²/√Hz.
    GyroBiasRandomWalk = "sensors.gyro_bias_random_walk", Number, sensors.gyro_bias_random_walk;
    /// `sensors.gyro_bias`, body frame, rad/s.
    GyroBias = "sensors.gyro_bias", Vector, sensors.gyro_bias;
    /// `sensors.accel_noise_density`, m/s²/√Hz.
    AccelNoiseDensity = "sensors.accel_noise_density", Number, sensors.accel_noise_density;
    /// `sensors.accel_bias_random_walk`, m/s³/√Hz.
    AccelBiasRandomWalk = "sensors.accel_bias_random_walk", Number, sensors.accel_bias_random_walk;
    /// `sensors.position_rate_hz`.
    PositionRate = "sensors.position_rate_hz", Number, sensors.position_rate_hz;
    /// `sensors.position_noise_m`.
    PositionNoise = "sensors.position_noise_m", Number, sensors.position_noise_m;
    /// `sensors.attitude_noise_rad`.
    AttitudeNoise = "sensors.attitude_noise_rad", Number, sensors.attitude_noise_rad;
    /// `sensors.velocity_noise_mps` (absent: no velocity measurement).
    VelocityNoise = "sensors.velocity_noise_mps", Optional, sensors.velocity_noise_mps;
    /// `sensors.latency_s`.
    Latency = "sensors.latency_s", Number, sensors.latency_s;
    /// `sensors.attitude_gain`, 1/s.
    AttitudeGain = "sensors.attitude_gain", Number, sensors.attitude_gain;
    /// `sensors.gyro_bias_gain`, 1/s.
    GyroBiasGain = "sensors.gyro_bias_gain", Number, sensors.gyro_bias_gain;
    /// `sensors.derivative_cutoff_hz` (absent: no low-pass).
    DerivativeCutoff = "sensors.derivative_cutoff_hz", Optional, sensors.derivative_cutoff_hz;
    /// `vehicle.motor_time_constant_s` (absent: speeds follow at once).
    MotorTimeConstant = "vehicle.motor_time_constant_s", Optional, vehicle.motor_time_constant_s;
}

impl Param {
    /// The parameter named by a scenario key, if that key may change while flying.
    fn from_key(key: &str) -> Option<Param> {
        Param::ALL.iter().copied().find(|p| p.key() == key)
    }

    /// The key's last part, the field within its table (`kp` for `controller.kp`).
    pub fn field(self) -> &'static str {
        let key = self.key();
        key.rsplit_once('.').map_or(key, |(_, f)| f)
    }

    /// Every live key, comma-separated (for messages).
    pub fn keys() -> String {
        Param::ALL
            .iter()
            .map(|p| p.key())
            .collect::<Vec<_>>()
            .join(", ")
    }

    /// `value` as this parameter's value, or a message saying what it takes.
    fn value_from(self, value: &toml::Value) -> Result<Value, String> {
        let number = |v: &toml::Value| match v {
            toml::Value::Float(x) => Some(*x),
            toml::Value::Integer(i) => Some(*i as f64),
            _ => None,
        };
        let got = match (self.kind(), value) {
            (ValueKind::Number, v) => number(v).map(Value::Number),
            (ValueKind::Vector, toml::Value::Array(items)) if items.len() == 3 => {
                let xs: Option<Vec<f64>> = items.iter().map(number).collect();
                xs.map(|xs| Value::Vector([xs[0], xs[1], xs[2]]))
            }
            (ValueKind::Flag, toml::Value::Boolean(b)) => Some(Value::Flag(*b)),
            (ValueKind::Law, toml::Value::String(s)) => match s.as_str() {
                "pd" => Some(Value::Law(ControllerKind::Pd)),
                "sliding" => Some(Value::Law(ControllerKind::Sliding)),
                _ => None,
            },
            (ValueKind::Count, toml::Value::Integer(i)) => u64::try_from(*i).ok().map(Value::Count),
            _ => None,
        };
        got.ok_or_else(|| {
            let wants = match self.kind() {
                ValueKind::Number => "a number",
                ValueKind::Vector => "three numbers, [x, y, z]",
                ValueKind::Flag => "true or false",
                ValueKind::Law => "\"pd\" or \"sliding\"",
                ValueKind::Count => "a whole number ≥ 0",
            };
            format!("`{}` takes {wants}, not `{value}`", self.key())
        })
    }
}

impl fmt::Display for Param {
    /// The scenario key.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.key())
    }
}

/// One live change: a parameter and its new value (of the parameter's type).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Change {
    param: Param,
    value: Value,
}

impl Change {
    /// The change of `param` to `value`; `None` when the value is not of the parameter's
    /// type ([`Param::kind`]).
    pub fn new(param: Param, value: Value) -> Option<Change> {
        (value.kind() == param.kind()).then_some(Change { param, value })
    }

    /// The change of a number parameter (`Param::Kp` …) to `x`; `None` for a parameter
    /// that is not a number.
    pub fn number(param: Param, x: f64) -> Option<Change> {
        Change::new(param, Value::Number(x))
    }

    /// Read `KEY=VALUE` (VALUE in TOML, a bare word taken as a string). Errors name the
    /// line and say what the key takes; a key that cannot change while flying lists the
    /// live keys.
    pub fn parse(line: &str) -> Result<Change, String> {
        let (key, raw) = split_override(line).map_err(|m| format!("`{line}` {m}"))?;
        let param = Param::from_key(key).ok_or_else(|| {
            format!(
                "`{line}`: `{key}` cannot change during a flight (live keys: {})",
                Param::keys()
            )
        })?;
        let value = param
            .value_from(&raw)
            .map_err(|m| format!("`{line}`: {m}"))?;
        Ok(Change { param, value })
    }

    /// Read several `KEY=VALUE` lines (the first bad one is the error).
    pub fn parse_all<S: AsRef<str>>(
        lines: impl IntoIterator<Item = S>,
    ) -> Result<Vec<Change>, String> {
        lines
            .into_iter()
            .map(|l| Change::parse(l.as_ref()))
            .collect()
    }

    /// The parameter.
    pub fn param(&self) -> Param {
        self.param
    }

    /// The new value.
    pub fn value(&self) -> Value {
        self.value
    }

    /// Write the value into `s`, without validating (see [`apply_changes`]).
    pub fn write_to(&self, s: &mut Scenario) {
        self.param.slot(s).set(self.value);
    }

    /// The changes that turn the live values of `a` into those of `b`, in [`Param::ALL`]'s
    /// order: each parameter `b` has whose value differs from `a`'s by a bit. (A value `b`
    /// lacks is never removed: no change can unset a key.)
    pub fn diff(a: &Scenario, b: &Scenario) -> Vec<Change> {
        Param::ALL
            .iter()
            .filter_map(|&param| {
                let to = param.get(b)?;
                let unchanged = param.get(a).is_some_and(|from| from.same(&to));
                (!unchanged).then_some(Change { param, value: to })
            })
            .collect()
    }
}

impl fmt::Display for Change {
    /// `KEY=VALUE`, as [`Change::parse`] reads it back exactly.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}={}", self.param.key(), self.value)
    }
}

/// Apply `changes` to `scenario` in order and validate the result once, as the file
/// loader does ([`Scenario::validate`]). On error the scenario is unchanged and the
/// message names the key.
pub fn apply_changes(scenario: &mut Scenario, changes: &[Change]) -> Result<(), String> {
    if changes.is_empty() {
        return Ok(());
    }
    let mut next = scenario.clone();
    for c in changes {
        c.write_to(&mut next);
    }
    next.validate()
        .map_err(|(key, message)| format!("`{key}` {message}"))?;
    *scenario = next;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parse_display_round_trip_and_types() {
        for line in [
            "controller.kp=50.0",
            "controller.kind=\"pd\"",
            "controller.feedforward=false",
            "sim.wind=[1.0, -0.0, 2.5e-7]",
            "sensors.seed=7",
            "vehicle.motor_time_constant_s=0.03",
        ] {
            let c = Change::parse(line).unwrap();
            assert_eq!(c.to_string(), line);
            assert_eq!(Change::parse(&c.to_string()).unwrap(), c);
        }
        // Integers are numbers; bare words are strings.
        assert_eq!(
            Change::parse("controller.kp=50").unwrap(),
            Change::number(Param::Kp, 50.0).unwrap()
        );
        assert_eq!(
            Change::parse("controller.kind=sliding").unwrap().value(),
            Value::Law(ControllerKind::Sliding)
        );
        for (bad, says) in [
            ("controller.kp=abc", "takes a number"),
            ("controller.kind=bang", "\"pd\" or \"sliding\""),
            ("sim.wind=[1, 2]", "three numbers"),
            ("sensors.seed=-1", "whole number"),
            ("controller.feedforward=1", "true or false"),
            ("mission.goal=[1, 1, 1]", "cannot change during a flight"),
            ("controller.bogus=1", "cannot change during a flight"),
            ("controller.kp", "KEY=VALUE"),
        ] {
            let e = Change::parse(bad).unwrap_err();
            assert!(e.contains(says), "{bad}: {e}");
        }
        assert!(Change::new(Param::Kp, Value::Flag(true)).is_none());
        assert!(Change::number(Param::Wind, 1.0).is_none());
        // Every key is found back.
        for &p in Param::ALL {
            assert_eq!(Param::from_key(p.key()), Some(p));
        }
    }

    #[test]
    fn apply_validates_once_and_leaves_a_refused_scenario_as_it_was() {
        let mut s = Scenario::builtin("warehouse", &[]).unwrap();
        let changes = Change::parse_all(["controller.kp=50", "sim.wind=[1, 0, 0]"]).unwrap();
        apply_changes(&mut s, &changes).unwrap();
        assert_eq!(s.controller.kp, 50.0);
        assert_eq!(s.sim.wind, [1.0, 0.0, 0.0]);
        let before = s.clone();
        let e =
            apply_changes(&mut s, &Change::parse_all(["controller.kp=-1"]).unwrap()).unwrap_err();
        assert!(e.contains("controller.kp"), "{e}");
        assert_eq!(s, before, "a refused change leaves the scenario as it was");
        // The same values by the file loader's path (`--set` on the TOML tree).
        let by_text = Scenario::builtin(
            "warehouse",
            &["controller.kp=50".into(), "sim.wind=[1, 0, 0]".into()],
        )
        .unwrap();
        assert_eq!(s.controller, by_text.controller);
        assert_eq!(s.sim, by_text.sim);
    }

    #[test]
    fn diff_lists_exactly_what_moved() {
        let a = Scenario::builtin("crazyflie", &[]).unwrap();
        let mut b = a.clone();
        assert!(Change::diff(&a, &b).is_empty());
        b.controller.lambda = 12.5;
        b.sim.wind[2] = 0.25;
        let s = b.sensors.as_mut().unwrap();
        s.latency_s = 0.01;
        s.derivative_cutoff_hz = Some(40.0);
        b.vehicle.motor_time_constant_s = Some(0.05);
        let d = Change::diff(&a, &b);
        let lines: Vec<String> = d.iter().map(|c| c.to_string()).collect();
        assert_eq!(
            lines,
            [
                "controller.lambda=12.5",
                "sim.wind=[0.0, 0.0, 0.25]",
                "sensors.latency_s=0.01",
                "sensors.derivative_cutoff_hz=40.0",
                "vehicle.motor_time_constant_s=0.05",
            ]
        );
        let mut c = a.clone();
        apply_changes(&mut c, &d).unwrap();
        assert_eq!(c, b, "the diff turns one scenario into the other");
        // An ideal scenario has no sensor values to diff.
        let w = Scenario::builtin("warehouse", &[]).unwrap();
        assert_eq!(Param::Latency.get(&w), None);
        assert!(Change::diff(&w, &w.clone()).is_empty());
    }
}
