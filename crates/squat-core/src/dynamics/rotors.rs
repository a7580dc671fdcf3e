//! Rotors: per-rotor speed dynamics, thrust and drag torque, the allocation between
//! (collective thrust, body moment) and rotor thrusts, and the mixer that decides what to
//! give up when a command cannot be met.
//!
//! Model (as RotorPy's `Multirotor`, without its rotor drag and flapping terms):
//! - rotor `i` turns at ω_i ≥ 0 rad/s with first-order dynamics ω̇_i = (ω_cmd,i − ω_i) / τ,
//!   τ = `vehicle.motor_time_constant_s`, ω clamped to [ω_min, ω_max];
//! - its thrust is f_i = k_f ω_i² N along body +z and its drag torque is
//!   dir_i · k_m ω_i² N·m about body z (dir = +1, −1, +1, −1 for rotors 1–4);
//! - rotors sit at distance `arm` from the centre: X layout at 45°, 135°, 225°, 315° from
//!   body +x (rotor 1 front-left… as RotorPy's r1 = d(+1, +1)/√2, r2 = d(+1, −1)/√2,
//!   r3 = d(−1, −1)/√2, r4 = d(−1, +1)/√2), + layout at 0°, 90°, 180°, 270° (front, left,
//!   back, right); rotor gyroscopic moments are not modelled.
//!
//! Allocation: [T, M_x, M_y, M_z]ᵀ = A f with rows (1, y_i, −x_i, dir_i k_m/k_f); A is
//! invertible for both layouts, and [`Mixer::allocate`] / [`Mixer::wrench`] are each
//! other's inverse.
//!
//! Saturation ([`Mixer::mix`], PX4's multicopter mixer without air mode): roll and pitch
//! first, then collective thrust, then yaw.
//! 1. The roll/pitch part of the rotor thrusts (A⁻¹ [0, M_x, M_y, 0]) is scaled down, if
//!    its spread exceeds the rotors' thrust range, until it fits.
//! 2. The collective thrust is shifted (never the roll/pitch part) so that every rotor is
//!    within [f_min, f_max].
//! 3. The yaw part is added, scaled down to the largest fraction that keeps every rotor
//!    within its range.
//!
//! The result's [`Mix::saturated`] says whether the command had to change, and
//! [`Mix::rotor_at_limit`] which rotors sit at a limit.

use nalgebra::{Matrix4, Vector3, Vector4};
use serde::{Deserialize, Serialize};

use super::Input;

/// Rotor placement.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum RotorLayout {
    /// Rotors at ±45° and ±135° from body +x (the usual racing and Crazyflie frame).
    #[default]
    X,
    /// Rotors on the body x and y axes.
    Plus,
}

/// Parameters of four identical rotors (SI units).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RotorParams {
    /// Placement.
    pub layout: RotorLayout,
    /// Centre-to-rotor distance, m.
    pub arm_length_m: f64,
    /// Thrust coefficient k_f: f = k_f ω², N/(rad/s)².
    pub thrust_coefficient: f64,
    /// Drag-torque coefficient k_m: τ = k_m ω², N·m/(rad/s)².
    pub torque_coefficient: f64,
    /// Lowest rotor speed, rad/s.
    pub speed_min_radps: f64,
    /// Highest rotor speed, rad/s.
    pub speed_max_radps: f64,
    /// First-order motor time constant τ, s (0: speeds follow their command at once).
    pub motor_time_constant_s: f64,
}

/// Spin direction of rotors 1–4 (+1: its drag torque on the body is along +z).
pub const ROTOR_DIRECTIONS: [f64; 4] = [1.0, -1.0, 1.0, -1.0];

impl RotorParams {
    /// Rotor positions in the body frame (x, y), m.
    pub fn positions(&self) -> [[f64; 2]; 4] {
        let d = self.arm_length_m;
        match self.layout {
            RotorLayout::X => {
                let c = d * std::f64::consts::FRAC_1_SQRT_2;
                [[c, c], [c, -c], [-c, -c], [-c, c]]
            }
            RotorLayout::Plus => [[d, 0.0], [0.0, -d], [-d, 0.0], [0.0, d]],
        }
    }

    /// Thrust of one rotor at its lowest and highest speed, N.
    fn rotor_thrust_range_n(&self) -> (f64, f64) {
        let k = self.thrust_coefficient;
        (
            k * self.speed_min_radps * self.speed_min_radps,
            k * self.speed_max_radps * self.speed_max_radps,
        )
    }

    /// Collective thrust range, N.
    pub fn thrust_range_n(&self) -> (f64, f64) {
        let (lo, hi) = self.rotor_thrust_range_n();
        (4.0 * lo, 4.0 * hi)
    }

    /// The largest moment about each body axis that the rotors can give alone (the other
    /// two axes at zero, thrust in the middle of its range), N·m.
    pub fn moment_range_nm(&self) -> Vector3<f64> {
        let (lo, hi) = self.rotor_thrust_range_n();
        let span = hi - lo;
        let p = self.positions();
        // Half the rotors at +span/2, half at −span/2, signed by their lever.
        let roll: f64 = p.iter().map(|r| r[1].abs()).sum::<f64>() * span / 2.0;
        let pitch: f64 = p.iter().map(|r| r[0].abs()).sum::<f64>() * span / 2.0;
        let yaw = 4.0 * self.torque_coefficient / self.thrust_coefficient * span / 2.0;
        Vector3::new(roll, pitch, yaw)
    }

    /// Rotor speed at which four rotors hold `weight_n`, rad/s: √(W / 4 k_f).
    pub fn hover_speed_radps(&self, weight_n: f64) -> f64 {
        (weight_n / (4.0 * self.thrust_coefficient)).sqrt()
    }
}

/// What the mixer made of a command.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Mix {
    /// Commanded rotor speeds, rad/s.
    pub speeds_radps: [f64; 4],
    /// The collective thrust and moment those speeds give (what is applied once the rotors
    /// reach them).
    pub achieved: Input,
    /// Whether the command had to change to fit the rotors' limits.
    pub saturated: bool,
    /// Which rotors are at their lowest or highest speed.
    pub rotor_at_limit: [bool; 4],
}

/// The allocation of one rotor set and its inverse.
#[derive(Clone, Debug)]
pub struct Mixer {
    params: RotorParams,
    /// [T, M]ᵀ = A f.
    a: Matrix4<f64>,
    /// f = A⁻¹ [T, M]ᵀ.
    a_inv: Matrix4<f64>,
}

impl Mixer {
    /// The mixer of `params` (validated: positive coefficients and arm).
    pub fn new(params: RotorParams) -> Self {
        let p = params.positions();
        let c = params.torque_coefficient / params.thrust_coefficient;
        let a = Matrix4::from_fn(|r, i| match r {
            0 => 1.0,
            1 => p[i][1],
            2 => -p[i][0],
            _ => ROTOR_DIRECTIONS[i] * c,
        });
        // Both layouts give an invertible A for a positive arm and k_m; a degenerate one
        // (validation refuses it) would fall back to the identity.
        let a_inv = a.try_inverse().unwrap_or_else(Matrix4::identity);
        Self { params, a, a_inv }
    }

    /// The rotor parameters.
    pub fn params(&self) -> &RotorParams {
        &self.params
    }

    /// Rotor thrusts that give exactly `input`, N (possibly outside the rotors' range).
    pub fn allocate(&self, input: &Input) -> Vector4<f64> {
        let m = &input.moment_body_nm;
        self.a_inv * Vector4::new(input.thrust_n, m.x, m.y, m.z)
    }

    /// Collective thrust and body moment of rotor thrusts `f`, N.
    #[inline]
    pub fn wrench(&self, f: &Vector4<f64>) -> Input {
        let w = self.a * f;
        Input {
            thrust_n: w[0],
            moment_body_nm: Vector3::new(w[1], w[2], w[3]),
        }
    }

    /// Collective thrust and moment of rotor speeds ω (rad/s): the wrench of k_f ω².
    fn wrench_of_speeds(&self, speeds_radps: &[f64; 4]) -> Input {
        let k = self.params.thrust_coefficient;
        self.wrench(&Vector4::from_fn(|i, _| {
            k * speeds_radps[i] * speeds_radps[i]
        }))
    }

    /// Rotor speeds for `input` under the priority of the module docs. A non-finite command
    /// gives every rotor its lowest speed (and counts as saturated).
    #[inline]
    pub fn mix(&self, input: &Input) -> Mix {
        let (f_min, f_max) = self.params.rotor_thrust_range_n();
        let m = &input.moment_body_nm;
        let finite = input.thrust_n.is_finite() && m.iter().all(|x| x.is_finite());
        let mut changed = !finite;
        let f = if finite {
            // A⁻¹'s columns: thrust (1/4 on every rotor for both layouts), roll, pitch, yaw.
            let rp = self.a_inv.column(1) * m.x + self.a_inv.column(2) * m.y;
            let yaw = self.a_inv.column(3) * m.z;
            let per_rotor_thrust = input.thrust_n / 4.0;
            // 1. Roll/pitch fit the range.
            let (lo, hi) = (rp.min(), rp.max());
            let range = f_max - f_min;
            let rp = if hi - lo > range && hi - lo > 0.0 {
                changed = true;
                rp * (range / (hi - lo))
            } else {
                rp
            };
            let (lo, hi) = (rp.min(), rp.max());
            // 2. Collective thrust shifted into [f_min − lo, f_max − hi] (non-empty after 1).
            let (t_lo, t_hi) = (f_min - lo, (f_max - hi).max(f_min - lo));
            if t_lo.is_nan() || t_hi.is_nan() {
                // NaN bounds (a moment past what f64 holds through A⁻¹): as a non-finite
                // command, every rotor at its lowest speed, rather than a panic in clamp.
                return self.mix(&Input {
                    thrust_n: f64::NAN,
                    ..*input
                });
            }
            let t = per_rotor_thrust.clamp(t_lo, t_hi);
            changed |= t != per_rotor_thrust;
            let base = rp.add_scalar(t);
            // 3. The largest fraction of yaw every rotor can take.
            let mut s: f64 = 1.0;
            for i in 0..4 {
                if yaw[i] > 0.0 {
                    s = s.min(((f_max - base[i]) / yaw[i]).max(0.0));
                } else if yaw[i] < 0.0 {
                    s = s.min(((f_min - base[i]) / yaw[i]).max(0.0));
                }
            }
            changed |= s < 1.0;
            base + yaw * s
        } else {
            Vector4::repeat(f_min)
        };
        let k = self.params.thrust_coefficient;
        let (w_min, w_max) = (self.params.speed_min_radps, self.params.speed_max_radps);
        let mut speeds = [0.0; 4];
        let mut at_limit = [false; 4];
        let tol = 1e-9 * w_max;
        for i in 0..4 {
            let w = (f[i].max(0.0) / k).sqrt();
            let clamped = w.clamp(w_min, w_max);
            // Past a limit by more than rounding: the command is not met.
            changed |= (clamped - w).abs() > tol;
            speeds[i] = clamped;
            at_limit[i] = clamped <= w_min + tol || clamped >= w_max - tol;
        }
        let achieved = if changed {
            self.wrench_of_speeds(&speeds)
        } else {
            *input
        };
        Mix {
            speeds_radps: speeds,
            achieved,
            saturated: changed,
            rotor_at_limit: at_limit,
        }
    }
}

/// Four rotors' speeds and their first-order lag.
#[derive(Clone, Debug)]
pub struct Rotors {
    /// The allocation.
    pub mixer: Mixer,
    /// Current speeds, rad/s.
    pub speeds_radps: [f64; 4],
    /// The step's lag coefficients (h, e^{−h/τ}, mean of e^{−t/τ}, mean of e^{−2t/τ}),
    /// kept for the last step length.
    lag: Option<[f64; 4]>,
}

impl Rotors {
    /// Rotors turning at `speeds_radps`.
    pub fn new(params: RotorParams, speeds_radps: [f64; 4]) -> Self {
        Self {
            mixer: Mixer::new(params),
            speeds_radps,
            lag: None,
        }
    }

    /// Change the rotor parameters (the speeds stay, clamped into the new range).
    pub fn set_params(&mut self, params: RotorParams) {
        self.mixer = Mixer::new(params);
        self.lag = None;
        for w in &mut self.speeds_radps {
            *w = w.clamp(params.speed_min_radps, params.speed_max_radps);
        }
    }

    /// Advance the speeds by `h_s` towards `command_radps` (held over the step), exactly:
    /// ω(t) = ω_c + (ω₀ − ω_c) e^{−t/τ}. Returns the wrench of the rotors' mean k_f ω² over
    /// the step (the exact mean of the square of that exponential), which the rigid body
    /// holds over the same step.
    #[inline]
    pub fn advance(&mut self, command_radps: &[f64; 4], h_s: f64) -> Input {
        let tau = self.mixer.params.motor_time_constant_s;
        let k = self.mixer.params.thrust_coefficient;
        let mut mean_sq = [0.0; 4];
        if tau <= 0.0 {
            self.speeds_radps = *command_radps;
            for (m, w) in mean_sq.iter_mut().zip(command_radps) {
                *m = w * w;
            }
        } else {
            let [_, e1, m1, m2] = match self.lag {
                Some(c) if c[0] == h_s => c,
                _ => {
                    let r = h_s / tau;
                    // (τ/h)(1 − e^{−h/τ}) and (τ/2h)(1 − e^{−2h/τ}), by expm1 for small h/τ.
                    let c = [
                        h_s,
                        (-r).exp(),
                        -(-r).exp_m1() / r,
                        -(-2.0 * r).exp_m1() / (2.0 * r),
                    ];
                    self.lag = Some(c);
                    c
                }
            };
            for i in 0..4 {
                let c = command_radps[i];
                let d = self.speeds_radps[i] - c;
                mean_sq[i] = c * c + 2.0 * c * d * m1 + d * d * m2;
                self.speeds_radps[i] = c + d * e1;
            }
        }
        self.mixer.wrench(&Vector4::from_fn(|i, _| k * mean_sq[i]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn crazyflie() -> RotorParams {
        super::super::vehicles::crazyflie_2_rotors()
    }

    #[test]
    fn allocation_and_its_inverse_round_trip() {
        for layout in [RotorLayout::X, RotorLayout::Plus] {
            let mixer = Mixer::new(RotorParams {
                layout,
                ..crazyflie()
            });
            let input = Input {
                thrust_n: 0.31,
                moment_body_nm: Vector3::new(1.2e-3, -0.7e-3, 2e-5),
            };
            let back = mixer.wrench(&mixer.allocate(&input));
            assert!((back.thrust_n - input.thrust_n).abs() < 1e-14);
            assert!((back.moment_body_nm - input.moment_body_nm).norm() < 1e-15);
            let f = Vector4::new(0.07, 0.08, 0.09, 0.075);
            assert!((mixer.allocate(&mixer.wrench(&f)) - f).norm() < 1e-14);
            // An achievable command is mixed unchanged.
            let mix = mixer.mix(&input);
            assert!(!mix.saturated, "{layout:?}");
            assert!((mix.achieved.moment_body_nm - input.moment_body_nm).norm() < 1e-12);
        }
    }

    #[test]
    fn hover_speed_is_the_square_root_of_weight_over_four_k_f() {
        let p = crazyflie();
        let weight = 0.03 * 9.81;
        let w = p.hover_speed_radps(weight);
        assert!((w - (weight / (4.0 * 2.3e-8)).sqrt()).abs() < 1e-9);
        let mix = Mixer::new(p).mix(&Input {
            thrust_n: weight,
            moment_body_nm: Vector3::zeros(),
        });
        for s in mix.speeds_radps {
            assert!((s - w).abs() < 1e-9 * w, "{s} vs {w}");
        }
    }

    #[test]
    fn rotor_speed_step_follows_its_first_order_lag() {
        let p = crazyflie();
        let mut r = Rotors::new(p, [1000.0; 4]);
        let h = 1e-3;
        for k in 1..=200 {
            r.advance(&[2000.0; 4], h);
            let t = k as f64 * h;
            let expected = 2000.0 - 1000.0 * (-t / p.motor_time_constant_s).exp();
            // The issue asks for 1 % of the step; the exact update is within rounding.
            assert!((r.speeds_radps[0] - expected).abs() < 1e-6, "{t}");
        }
    }

    #[test]
    fn a_moment_past_f64_through_the_mixer_gives_the_lowest_speeds_not_a_panic() {
        let p = crazyflie();
        let w_min = p.speed_min_radps;
        let mix = Mixer::new(p).mix(&Input {
            thrust_n: 0.3,
            moment_body_nm: Vector3::new(1e308, -1e308, 1e308),
        });
        assert!(mix.saturated);
        assert_eq!(mix.speeds_radps, [w_min; 4]);
    }

    #[test]
    fn mixer_keeps_roll_and_pitch_first_then_thrust_then_yaw() {
        let p = crazyflie();
        let mixer = Mixer::new(p);
        let (_, f_max) = p.rotor_thrust_range_n();
        // Full thrust with a roll moment: the thrust gives way, the roll is kept.
        let roll = 2e-3;
        let mix = mixer.mix(&Input {
            thrust_n: 4.0 * f_max,
            moment_body_nm: Vector3::new(roll, 0.0, 0.0),
        });
        assert!(mix.saturated);
        assert!((mix.achieved.moment_body_nm.x - roll).abs() < 1e-12);
        assert!(mix.achieved.thrust_n < 4.0 * f_max);
        assert!(mix.rotor_at_limit.iter().any(|&b| b));
        // Hover with a huge yaw: yaw is cut, thrust and roll kept.
        let weight = 0.3;
        let mix = mixer.mix(&Input {
            thrust_n: weight,
            moment_body_nm: Vector3::new(1e-3, 0.0, 1.0),
        });
        assert!(mix.saturated);
        assert!((mix.achieved.thrust_n - weight).abs() < 1e-12);
        assert!((mix.achieved.moment_body_nm.x - 1e-3).abs() < 1e-12);
        assert!(mix.achieved.moment_body_nm.z > 0.0 && mix.achieved.moment_body_nm.z < 1.0);
        // Non-finite: lowest speeds.
        let mix = mixer.mix(&Input {
            thrust_n: f64::NAN,
            moment_body_nm: Vector3::zeros(),
        });
        assert!(mix.saturated && mix.speeds_radps == [0.0; 4]);
    }

    #[test]
    fn moment_range_is_reachable_and_not_exceeded() {
        let p = crazyflie();
        let mixer = Mixer::new(p);
        let (lo, hi) = p.thrust_range_n();
        let mid = 0.5 * (lo + hi);
        let r = p.moment_range_nm();
        for axis in 0..3 {
            let mut m = Vector3::zeros();
            m[axis] = r[axis];
            let ok = mixer.mix(&Input {
                thrust_n: mid,
                moment_body_nm: m,
            });
            assert!(
                (ok.achieved.moment_body_nm[axis] - r[axis]).abs() < 1e-9 * r[axis],
                "{axis}"
            );
            m[axis] = 1.01 * r[axis];
            let over = mixer.mix(&Input {
                thrust_n: mid,
                moment_body_nm: m,
            });
            assert!(over.saturated, "{axis}");
        }
    }
}
