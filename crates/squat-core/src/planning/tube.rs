//! The tracking tube: a bound on how far the closed loop (controller + vehicle) can stray
//! from the plan under the disturbances a scenario declares, so the planner can keep that
//! much more clearance from every obstacle, bound and sensing limit.
//!
//! # Model
//! Around the plan, with exact flatness feed-forward, the position error `e = p − p_ref`
//! of the nominal-gain loop on a plant of mass and inertia `(1 + ε)` × nominal obeys, per
//! world axis (small tilt errors, linearised),
//!
//! ```text
//! ë = κ α − κ (Kp e + Kd ė + Ki ∫e) · [vertical axis only] + d
//! ```
//!
//! with `κ = 1/(1 + ε)`. On a horizontal axis the correction acts through the tilt: `α`
//! (the horizontal acceleration the tilt error makes, m/s²) follows the commanded
//! `α_d = −(Kp e + Kd ė + Ki ∫e)` through the attitude loop,
//! `α̈ = κ [−k_p′ (α − α_d) − k_d′ α̇]` (PD: `k_p′ = Kp_att/2` since the law acts on the
//! half-angle vector part, `k_d′ = Kd_att`; sliding mode: `k_p′ = K λ/2`,
//! `k_d′ = K + λ/2`). The reference's own tilt is fed forward and drops out.
//! The disturbance is
//!
//! ```text
//! d = −κ ε (a_ref − g) + κ f_wind(t) / m
//! ```
//!
//! (the model error scales the thrust the controller asks for by κ; wind and gust act on
//! the true mass). Split `d = d_c + d_v` into a constant part `d_c` (the model error on
//! gravity, the constant wind) and a varying part with `|d_v,i| ≤ κ|ε| a_max,i +
//! κ gust_i / m`. With `h` the impulse response of the axis' error dynamics and `S` its step
//! response, linearity gives, per axis,
//!
//! ```text
//! |e_i(t)| ≤ max_t |S(t)| · |d_c,i| + ‖h‖₁ · sup|d_v,i|
//! ```
//!
//! (an L∞-to-L∞ / ISS gain: exact for the linear model, whatever the disturbance's time
//! course). The tube radius is the norm of the three axis bounds times a safety factor
//! for what the linear model leaves out (the controller's zero-order hold, second-order
//! tilt terms, gyroscopic and inertia-error torques).
//!
//! # Assumptions (README "What the tube assumes")
//! The disturbance is what the scenario declares (`sim.model_error`, `sim.wind`,
//! `sim.gust`), the plan's per-axis acceleration stays within `a_max`, the commands stay
//! inside the actuator limits (the plans are held inside [`Tube::plan_thrust_n`]), and the
//! state is known to within `estimate_error_m` (with `[sensors]`: 4√3 σ of the estimator's
//! settled position covariance, [`ESTIMATE_GAIN`] × that added to the radius; zero when the
//! state is measured exactly). A disturbance the scenario does not declare is not covered.

use nalgebra::Vector3;

use crate::control::{ControllerKind, Gains};
use crate::dynamics::{VehicleParams, rk4_step};

/// What the scenario declares about the disturbances the vehicle meets.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Disturbance {
    /// Relative model error ε: true mass and inertia are (1 + ε) × nominal.
    pub model_error: f64,
    /// Constant wind force, world frame, N.
    pub wind_n: Vector3<f64>,
    /// Gust amplitude per axis, N (the gust's peak on that axis).
    pub gust_amplitude_n: Vector3<f64>,
    /// Bound on the estimator's position error, m (0: the state is measured exactly).
    pub estimate_error_m: f64,
}

impl Disturbance {
    /// Whether anything is declared at all.
    pub fn is_zero(&self) -> bool {
        self.model_error == 0.0
            && self.wind_n == Vector3::zeros()
            && self.gust_amplitude_n == Vector3::zeros()
            && self.estimate_error_m == 0.0
    }
}

/// The tracking loop the tube is computed for.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrackingLoop {
    /// Attitude law.
    pub kind: ControllerKind,
    /// Gains.
    pub gains: Gains,
}

/// Safety factor on the linear bound (zero-order hold of the 100 Hz controller, neglected
/// second-order terms). Measured on forest seeds 0–99: flown errors reach up to 65 % of the
/// radius.
pub const SAFETY_FACTOR: f64 = 1.25;

/// How many times the estimator's error bound the tube adds: the truth lies that far from
/// the estimate the controller tracks, and the loop's response to the estimate's error is
/// at most that much again (a complementary sensitivity of peak ≤ 1).
pub const ESTIMATE_GAIN: f64 = 2.0;

/// The computed tube.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tube {
    /// Radius of the tube around the plan, m: the planner keeps this much more clearance.
    pub radius_m: f64,
    /// Per-axis error bounds before the safety factor, m.
    pub axis_bound_m: Vector3<f64>,
    /// Constant part of the disturbance, m/s².
    pub constant_mps2: Vector3<f64>,
    /// Bound of the varying part of the disturbance, m/s².
    pub varying_mps2: Vector3<f64>,
    /// ‖h‖₁ of a horizontal / the vertical axis, s².
    pub l1_gain_s2: [f64; 2],
    /// Peak of the step response of a horizontal / the vertical axis, s².
    pub step_peak_s2: [f64; 2],
    /// The (horizontal, vertical) per-axis acceleration limits the plans must keep
    /// (`None`: the plan's thrust bounds its acceleration, formulation 2) so that the
    /// commands, disturbance rejection included, stay inside the thrust limits on the true
    /// vehicle, m/s².
    pub max_acceleration_mps2: Option<(f64, f64)>,
    /// The thrust range a plan may use, in the nominal model's newtons: the true vehicle
    /// needs (1 + ε) × as much, and rejecting the disturbance takes up to
    /// `force_margin_n` more (formulation 2 plans within it), N.
    pub plan_thrust_n: (f64, f64),
    /// The disturbance force the feedback must reject on top of the plan, N.
    pub force_margin_n: f64,
    /// Factor on the moment limits a plan may use (formulation 2): the true inertia is
    /// (1 + ε) × nominal.
    pub plan_moment_scale: f64,
}

/// How a plan's acceleration is bounded, for the tube's model-error term.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PlanAcceleration {
    /// Per-axis limits, horizontal and vertical, m/s² (formulation 1, the chain of
    /// integrators).
    PerAxis(f64, f64),
    /// Only by the thrust limits (formulation 2, the rigid body).
    Thrust,
}

/// Why no tube can be computed.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum TubeError {
    /// The linearised closed loop does not settle: no finite bound exists.
    #[error("the tracking loop's linearised error dynamics are not stable (gains {0}): no tube")]
    Unstable(String),
}

/// Most RK4 steps of one tube response (the normal case, 600 s at 1 ms, is 6e5).
const MAX_TUBE_STEPS: usize = 20_000_000;

/// Impulse-response L1 norm and step-response peak of the position error of one axis.
/// `horizontal`: the correction goes through the attitude loop. Integrated by RK4 until
/// the response has died out (at most 600 s of model time).
fn axis_gains(lp: &TrackingLoop, kappa: f64, horizontal: bool) -> Result<(f64, f64), TubeError> {
    let g = &lp.gains;
    let (kp_a, kd_a) = match lp.kind {
        ControllerKind::Pd => (0.5 * g.kp_att, g.kd_att),
        ControllerKind::Sliding => (0.5 * g.k * g.lambda, g.k + 0.5 * g.lambda),
    };
    // State: [∫e, e, ė, α, α̇] (α unused on the vertical axis).
    let f = |x: &[f64; 5], d: f64| -> [f64; 5] {
        let fb = g.kp * x[1] + g.kd * x[2] + g.ki * x[0];
        if horizontal {
            let alpha_d = -fb;
            [
                x[1],
                x[2],
                kappa * x[3] + d,
                x[4],
                kappa * (-kp_a * (x[3] - alpha_d) - kd_a * x[4]),
            ]
        } else {
            [x[1], x[2], -kappa * fb + d, 0.0, 0.0]
        }
    };
    let fastest = (kd_a + kp_a.sqrt()).max(g.kd + g.kp.sqrt()).max(1.0);
    let dt = (0.05 / fastest).min(1e-3);
    // Bounded in work too: gains of very different speeds (a step of 5e-8 s for the
    // fastest, a slow pole that needs the whole 600 s) would take 1e10 steps, minutes in
    // `Simulation::new` (found by the fuzzing of issue 26). 2e7 steps is about a second.
    let max_steps = ((600.0 / dt) as usize).min(MAX_TUBE_STEPS);
    // The one RK4 scheme on arrays: `x[i] + k[i]·s`, the sum `k1 + 2 k2 + 2 k3 + k4` left to
    // right.
    let rk4 = |x: &[f64; 5], d: f64| rk4_step(x, dt, |x| f(x, d));
    let unstable = || {
        TubeError::Unstable(format!(
            "kp {}, kd {}, ki {}, attitude ({kp_a}, {kd_a})",
            g.kp, g.kd, g.ki
        ))
    };
    // ∫e settles at a non-zero value without integral action: only its effect counts.
    let settled = |x: &[f64; 5], scale: f64| {
        x[1..].iter().all(|v| v.abs() < 1e-10 * scale) && (g.ki * x[0]).abs() < 1e-10 * scale
    };
    // Impulse: ė(0) = 1. Trapezoidal sum of |e|.
    let mut x = [0.0, 0.0, 1.0, 0.0, 0.0];
    let mut l1 = 0.0;
    let mut steps = None;
    for i in 0..max_steps {
        let nx = rk4(&x, 0.0);
        l1 += 0.5 * (x[1].abs() + nx[1].abs()) * dt;
        x = nx;
        if !x.iter().all(|v| v.is_finite()) || x[1..].iter().any(|v| v.abs() > 1e9) {
            return Err(unstable());
        }
        if i as f64 * dt > 1.0 && settled(&x, 1.0) {
            steps = Some(i + 1);
            break;
        }
    }
    let steps = steps.ok_or_else(unstable)?;
    // Unit step: the error settles at 0 with integral action, at 1/(κ Kp) without; the
    // step response is the impulse response's integral, so it has settled by the same time.
    let mut x = [0.0; 5];
    let mut peak: f64 = 0.0;
    for _ in 0..steps {
        x = rk4(&x, 1.0);
        peak = peak.max(x[1].abs());
    }
    Ok((l1, peak))
}

/// Per-axis acceleration limits `(a_h, a_z)` (m/s²) lowered from the ones asked for until a
/// plan using them on all three axes at once needs at most `specific_thrust_mps2` (thrust
/// over mass): ‖(a_h, a_h, g + a_z)‖ ≤ T/m. The horizontal limit first goes down to at most
/// what leaves 40 % of the headroom above the hover for climbing, then the vertical one.
pub fn fit_per_axis(specific_thrust_mps2: f64, g: f64, a_h: f64, a_z: f64) -> (f64, f64) {
    let c2 = specific_thrust_mps2.powi(2);
    let head = (c2 - g * g).max(0.0);
    let a_h = a_h.min((0.3 * head).sqrt());
    let a_z = a_z.min((c2 - 2.0 * a_h * a_h).max(0.0).sqrt() - g);
    (a_h, a_z.max(0.0))
}

impl Tube {
    /// The tube of `lp` flying `vehicle` (nominal) under `dist`, for plans whose per-axis
    /// acceleration is bounded as `accel` says. No disturbance gives a zero radius.
    ///
    /// Actuator limits: the true vehicle needs (1 + ε) × the nominal thrust of a plan plus
    /// the wind and gust force (and 5 % of its weight for the feedback's transients), so the
    /// plans are held inside [`Tube::plan_thrust_n`]; per-axis limits are lowered until a
    /// plan using them on all three axes at once fits (the horizontal limit to at most
    /// what leaves 40 % of the thrust's headroom for climbing, then the vertical one).
    pub fn compute(
        lp: &TrackingLoop,
        vehicle: &VehicleParams,
        dist: &Disturbance,
        accel: PlanAcceleration,
    ) -> Result<Self, TubeError> {
        let eps = dist.model_error;
        let kappa = 1.0 / (1.0 + eps);
        let m = vehicle.mass_kg;
        let g = vehicle.gravity_mps2;
        let (l1_h, peak_h) = axis_gains(lp, kappa, true)?;
        let (l1_v, peak_v) = axis_gains(lp, kappa, false)?;
        // Wind and gust, and 5 % of the weight for the feedback's transients.
        let force_margin_n =
            (dist.wind_n.abs() + dist.gust_amplitude_n.abs()).norm() + 0.05 * m * g;
        let t_hi = (vehicle.thrust_max_n - force_margin_n) * kappa;
        let t_lo = ((vehicle.thrust_min_n + force_margin_n) * kappa).min(t_hi);
        let fit = |a_h: f64, a_z: f64| fit_per_axis(t_hi / m, g, a_h, a_z);
        // d = −κε(a_ref − g_vec) + κ f/m, g_vec = −g e3.
        let wind = dist.wind_n * (kappa / m);
        let gust = dist.gust_amplitude_n.abs() * (kappa / m);
        let (max_acceleration_mps2, constant, varying) = match accel {
            PlanAcceleration::PerAxis(a_h, a_z) => {
                let (a_h, a_z) = if dist.is_zero() {
                    (a_h, a_z)
                } else {
                    fit(a_h, a_z)
                };
                // Constant part: the model error on gravity and the constant wind.
                let c = Vector3::new(0.0, 0.0, -kappa * eps * g) + wind;
                let a = Vector3::new(a_h, a_h, a_z);
                (Some((a_h, a_z)), c, a * (kappa * eps.abs()) + gust)
            }
            PlanAcceleration::Thrust => {
                // |(a_ref − g_vec)_i| ≤ ‖a_ref − g_vec‖ = T/m ≤ t_hi/m on every axis.
                (
                    None,
                    wind,
                    Vector3::repeat(kappa * eps.abs() * t_hi / m) + gust,
                )
            }
        };
        let mut axis = Vector3::zeros();
        for i in 0..3 {
            let (l1, peak) = if i < 2 {
                (l1_h, peak_h)
            } else {
                (l1_v, peak_v)
            };
            axis[i] = peak * constant[i].abs() + l1 * varying[i];
        }
        let radius_m = if dist.is_zero() {
            0.0
        } else {
            SAFETY_FACTOR * (axis.norm() + ESTIMATE_GAIN * dist.estimate_error_m)
        };
        Ok(Self {
            radius_m,
            axis_bound_m: axis,
            constant_mps2: constant,
            varying_mps2: varying,
            l1_gain_s2: [l1_h, l1_v],
            step_peak_s2: [peak_h, peak_v],
            max_acceleration_mps2,
            plan_thrust_n: (t_lo, t_hi),
            force_margin_n,
            plan_moment_scale: kappa.min(1.0),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pd(kp: f64, kd: f64, ki: f64) -> TrackingLoop {
        TrackingLoop {
            kind: ControllerKind::Pd,
            gains: Gains {
                kp,
                kd,
                ki,
                kp_att: 250.0,
                kd_att: 50.0,
                lambda: 0.0,
                k: 0.0,
            },
        }
    }

    #[test]
    fn overdamped_vertical_axis_has_dc_gain_one_over_kp() {
        // s² + 10 s + 5: real poles, h ≥ 0, so ‖h‖₁ = S(∞) = 1/Kp.
        let (l1, peak) = axis_gains(&pd(5.0, 10.0, 0.0), 1.0, false).unwrap();
        assert!((l1 - 0.2).abs() < 1e-4, "{l1}");
        assert!((peak - 0.2).abs() < 1e-4, "{peak}");
        // The attitude lag can only add to the horizontal gain.
        let (l1h, _) = axis_gains(&pd(5.0, 10.0, 0.0), 1.0, true).unwrap();
        assert!(l1h >= l1 - 1e-6, "{l1h}");
    }

    #[test]
    fn integral_action_removes_the_constant_part() {
        let (l1, peak) = axis_gains(&pd(5.0, 10.0, 2.0), 1.0, false).unwrap();
        // The step response returns to 0: its peak is below the PD's 1/Kp.
        assert!(peak < 0.2 && peak > 0.05, "{peak}");
        assert!(l1 > peak, "{l1} {peak}");
    }

    #[test]
    fn unstable_gains_are_refused() {
        // Position loop as fast as a slow attitude loop: unstable cascade.
        let mut lp = pd(400.0, 5.0, 0.0);
        lp.gains.kp_att = 20.0;
        lp.gains.kd_att = 2.0;
        assert!(matches!(
            Tube::compute(
                &lp,
                &VehicleParams::reference_2kg(),
                &Disturbance::default(),
                PlanAcceleration::PerAxis(2.0, 2.0)
            ),
            Err(TubeError::Unstable(_))
        ));
    }

    #[test]
    fn radius_grows_with_the_declared_disturbance() {
        let v = VehicleParams::reference_2kg();
        let lp = pd(5.0, 10.0, 0.0);
        let none = Tube::compute(
            &lp,
            &v,
            &Disturbance::default(),
            PlanAcceleration::PerAxis(2.0, 2.0),
        )
        .unwrap();
        assert_eq!(none.radius_m, 0.0);
        let me = Disturbance {
            model_error: 0.1,
            ..Default::default()
        };
        let t = Tube::compute(&lp, &v, &me, PlanAcceleration::PerAxis(0.5, 0.5)).unwrap();
        // Vertical: the gains act scaled by κ = 1/1.1, so ‖h‖₁ = S(∞) = 1/(κ Kp), and the
        // disturbance is κ ε (g + a_max): the bound is ε (g + a_max) / Kp (a_max 0.5 is
        // below what the thrust allows, so it stays).
        assert_eq!(t.max_acceleration_mps2, Some((0.5, 0.5)));
        let want_z = 0.1 * (9.80665 + 0.5) / 5.0;
        assert!((t.axis_bound_m.z - want_z).abs() < 1e-3, "{t:?}");
        let both = Disturbance {
            wind_n: Vector3::new(1.0, 0.0, 0.0),
            ..me
        };
        let t2 = Tube::compute(&lp, &v, &both, PlanAcceleration::PerAxis(0.5, 0.5)).unwrap();
        assert!(t2.radius_m > t.radius_m);
        // The estimator's error adds ESTIMATE_GAIN × its bound, times the safety factor.
        let sensed = Disturbance {
            estimate_error_m: 0.01,
            ..both
        };
        let t3 = Tube::compute(&lp, &v, &sensed, PlanAcceleration::PerAxis(0.5, 0.5)).unwrap();
        let added = t3.radius_m - t2.radius_m;
        assert!(
            (added - SAFETY_FACTOR * ESTIMATE_GAIN * 0.01).abs() < 1e-12,
            "{added}"
        );
    }

    #[test]
    fn plans_are_held_inside_the_thrust_the_true_vehicle_has() {
        let v = VehicleParams::reference_2kg();
        let mut lp = pd(25.0, 10.0, 15.0);
        // (With the seed's attitude gains, 250 and 50, this position loop is unstable.)
        assert!(Tube::compute(&lp, &v, &Disturbance::default(), PlanAcceleration::Thrust).is_err());
        lp.gains.kp_att = 1250.0;
        let d = Disturbance {
            model_error: 0.1,
            ..Default::default()
        };
        let t = Tube::compute(&lp, &v, &d, PlanAcceleration::PerAxis(2.0, 2.0)).unwrap();
        let (a_h, a_z) = t.max_acceleration_mps2.unwrap();
        // 1.3 m g on a vehicle 10 % heavier leaves less than 2 m/s² upwards: the true thrust
        // for (a_h, a_h, g + a_z) plus the margin is exactly the limit.
        assert!(
            a_h > 1.0 && a_h <= 2.0 && a_z > 0.1 && a_z < 2.0,
            "{a_h} {a_z}"
        );
        let g = v.gravity_mps2;
        let need = 1.1 * v.mass_kg * Vector3::new(a_h, a_h, g + a_z).norm() + t.force_margin_n;
        assert!(
            (need - v.thrust_max_n).abs() < 1e-6 * v.thrust_max_n,
            "{need}"
        );
        let q = Tube::compute(&lp, &v, &d, PlanAcceleration::Thrust).unwrap();
        assert!((1.1 * q.plan_thrust_n.1 + q.force_margin_n - v.thrust_max_n).abs() < 1e-9);
        // Formulation 2's accelerations are only bounded by the thrust: a larger tube.
        assert!(q.radius_m > t.radius_m);
        // Nothing declared: the limits stay.
        let z = Tube::compute(
            &lp,
            &v,
            &Disturbance::default(),
            PlanAcceleration::PerAxis(2.0, 2.0),
        )
        .unwrap();
        assert_eq!(z.max_acceleration_mps2, Some((2.0, 2.0)));
    }
}
