//! An aggressive figure-eight reference: the lemniscate of Gerono flown at a steady
//! angular rate, entered from rest and left to rest through a smooth phase ramp.

use std::f64::consts::{PI, SQRT_2};

use nalgebra::Vector3;

use super::polynomial::poly_derivative;
use super::{FlatOutput, Trajectory, TrajectoryError};

/// `G(u) = ∫₀ᵘ S`, where `S(u) = 35u⁴ − 84u⁵ + 70u⁶ − 20u⁷` is the 7th-order smoothstep
/// (`S(0) = 0`, `S(1) = 1`, derivatives 1–3 zero at both ends); `G(1) = 1/2`.
const RAMP_INTEGRAL: [f64; 9] = [0.0, 0.0, 0.0, 0.0, 0.0, 7.0, -14.0, 10.0, -2.5];

/// Figure-eight (lemniscate of Gerono) in the horizontal plane through `center`:
///
/// ```text
/// p(t) = center + A · (sin φ(t), sin φ(t) · cos φ(t), 0)
/// ```
///
/// The phase rate `φ̇` ramps from 0 up to `ω = 2π / period` over `ramp_s` seconds as
/// `ω · S(t / ramp_s)` (7th-order smoothstep `S`), stays at `ω`, and ramps back down to 0
/// the same way, ending after exactly `laps` laps (`φ = 2π · laps`). Because `S` has zero
/// derivatives 1–3 at both ends, the vehicle starts and ends at rest (v = a = j = s = 0)
/// and snap is continuous throughout. Total duration `laps · period + ramp_s`. Outside
/// `[0, duration]` the end points are held at rest. Yaw is 0.
///
/// All derivatives are analytic: those of `φ` from the ramp polynomial, composed with those
/// of the curve by Faà di Bruno's formula up to the 4th order.
///
/// At the cruise rate the peak speed is `√2 · A · ω` (at the crossing point) and the peak
/// acceleration `17/8 · A · ω²`; e.g. `A = 3 m`, `period = 4.5 s` gives 5.9 m/s and
/// 12.4 m/s² (1.26 g).
#[derive(Clone, Debug, PartialEq)]
pub struct Lemniscate {
    center: Vector3<f64>,
    amplitude_m: f64,
    period_s: f64,
    laps: f64,
    ramp_s: f64,
    omega: f64,
    total_phase: f64,
    duration_s: f64,
}

impl Lemniscate {
    /// Figure-eight around `center` (m; flown at height `center.z`) with half-width
    /// `amplitude_m` along x (the lobes span `±A/2` along y), cruise `period_s` per lap,
    /// `laps` laps in total (may be fractional) and `ramp_s` seconds of speed-up and of
    /// slow-down.
    ///
    /// Errors unless every argument is finite, `amplitude_m`, `period_s`, `laps` and
    /// `ramp_s` are positive and `ramp_s <= laps · period_s` (the ramps must fit).
    pub fn new(
        center: Vector3<f64>,
        amplitude_m: f64,
        period_s: f64,
        laps: f64,
        ramp_s: f64,
    ) -> Result<Self, TrajectoryError> {
        if center.iter().any(|x| !x.is_finite()) {
            return Err(TrajectoryError::NonFiniteWaypoint { index: 0 });
        }
        let positive = |name, value: f64| {
            if value.is_finite() && value > 0.0 {
                Ok(())
            } else {
                Err(TrajectoryError::InvalidParameter {
                    name,
                    value,
                    reason: "must be finite and positive",
                })
            }
        };
        positive("amplitude_m", amplitude_m)?;
        positive("period_s", period_s)?;
        positive("laps", laps)?;
        positive("ramp_s", ramp_s)?;
        if ramp_s > laps * period_s {
            return Err(TrajectoryError::InvalidParameter {
                name: "ramp_s",
                value: ramp_s,
                reason: "must not exceed laps * period_s",
            });
        }
        Ok(Self {
            center,
            amplitude_m,
            period_s,
            laps,
            ramp_s,
            omega: 2.0 * PI / period_s,
            total_phase: 2.0 * PI * laps,
            duration_s: laps * period_s + ramp_s,
        })
    }

    /// Center of the figure, m.
    pub fn center(&self) -> Vector3<f64> {
        self.center
    }

    /// Half-width along x, m.
    pub fn amplitude_m(&self) -> f64 {
        self.amplitude_m
    }

    /// Cruise period of one lap, s.
    pub fn period_s(&self) -> f64 {
        self.period_s
    }

    /// Number of laps.
    pub fn laps(&self) -> f64 {
        self.laps
    }

    /// Duration of each of the two phase ramps, s.
    pub fn ramp_s(&self) -> f64 {
        self.ramp_s
    }

    /// Peak speed at the cruise rate, `√2 · A · ω`, m/s.
    pub fn cruise_peak_speed(&self) -> f64 {
        SQRT_2 * self.amplitude_m * self.omega
    }

    /// Peak acceleration magnitude at the cruise rate, `17/8 · A · ω²`, m/s².
    pub fn cruise_peak_acceleration(&self) -> f64 {
        17.0 / 8.0 * self.amplitude_m * self.omega * self.omega
    }

    /// Phase `φ` and its time derivatives 1–4 at `t_s`.
    fn phase(&self, t_s: f64) -> [f64; 5] {
        let (r, w, d) = (self.ramp_s, self.omega, self.duration_s);
        if t_s.is_nan() || t_s <= 0.0 {
            return [0.0; 5];
        }
        if t_s >= d {
            return [self.total_phase, 0.0, 0.0, 0.0, 0.0];
        }
        if t_s < r {
            // φ = ω r G(t/r).
            let u = t_s / r;
            std::array::from_fn(|k| {
                w * r * poly_derivative(&RAMP_INTEGRAL, k, u) / r.powi(k as i32)
            })
        } else if t_s > d - r {
            // φ = Φ − ω r G((d − t)/r).
            let u = (d - t_s) / r;
            let mut out: [f64; 5] = std::array::from_fn(|k| {
                -w * r * poly_derivative(&RAMP_INTEGRAL, k, u) * (-1.0 / r).powi(k as i32)
            });
            out[0] += self.total_phase;
            out
        } else {
            [0.5 * w * r + w * (t_s - r), w, 0.0, 0.0, 0.0]
        }
    }
}

impl Trajectory for Lemniscate {
    fn sample(&self, t_s: f64) -> FlatOutput {
        let [ph, p1, p2, p3, p4] = self.phase(t_s);
        let a = self.amplitude_m;
        let (s1, c1) = ph.sin_cos();
        let (s2, c2) = (2.0 * ph).sin_cos();
        // Curve f(φ) = A (sin φ, ½ sin 2φ, 0) and its φ-derivatives.
        let f0 = Vector3::new(a * s1, 0.5 * a * s2, 0.0);
        let f1 = Vector3::new(a * c1, a * c2, 0.0);
        let f2 = Vector3::new(-a * s1, -2.0 * a * s2, 0.0);
        let f3 = Vector3::new(-a * c1, -4.0 * a * c2, 0.0);
        let f4 = Vector3::new(a * s1, 8.0 * a * s2, 0.0);
        // Faà di Bruno for p(t) = f(φ(t)).
        FlatOutput {
            p: self.center + f0,
            v: f1 * p1,
            a: f2 * (p1 * p1) + f1 * p2,
            j: f3 * p1.powi(3) + f2 * (3.0 * p1 * p2) + f1 * p3,
            s: f4 * p1.powi(4)
                + f3 * (6.0 * p1 * p1 * p2)
                + f2 * (3.0 * p2 * p2 + 4.0 * p1 * p3)
                + f1 * p4,
            yaw: 0.0,
            yaw_rate: 0.0,
            yaw_acc: 0.0,
        }
    }

    fn duration(&self) -> f64 {
        self.duration_s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::trajectory::test_util::check_derivatives;

    fn aggressive() -> Lemniscate {
        Lemniscate::new(Vector3::new(5.0, 5.0, 2.0), 3.0, 4.5, 2.0, 3.0).unwrap()
    }

    #[test]
    fn starts_and_ends_at_rest_at_center() {
        let l = aggressive();
        assert!((l.duration() - 12.0).abs() < 1e-12);
        for t in [-1.0, 0.0, l.duration(), l.duration() + 5.0] {
            let f = l.sample(t);
            assert!((f.p - l.center()).norm() < 1e-12, "t = {t}: {}", f.p);
            for d in [f.v, f.a, f.j, f.s] {
                assert!(d.norm() < 1e-12, "t = {t}: {d}");
            }
        }
        // Just inside the ramps the motion is still very gentle (u⁴ start).
        assert!(l.sample(1e-3).v.norm() < 1e-8);
        // Flat: always at the center's height.
        assert!((l.sample(5.3).p.z - 2.0).abs() < 1e-15);
    }

    #[test]
    fn analytic_derivatives_match_finite_differences() {
        let l = aggressive();
        check_derivatives(&l, 0.0, l.duration(), 400, 1e-5, 1e-5);
        // Ramps only (no cruise) and a fractional lap.
        let l = Lemniscate::new(Vector3::zeros(), 1.0, 2.0, 0.75, 1.5).unwrap();
        check_derivatives(&l, 0.0, l.duration(), 400, 1e-5, 1e-5);
    }

    #[test]
    fn continuous_up_to_snap_at_ramp_boundaries() {
        let l = aggressive();
        let eps = 1e-9;
        for t in [l.ramp_s(), l.duration() - l.ramp_s()] {
            let (a, b) = (l.sample(t - eps), l.sample(t + eps));
            for (x, y) in [(a.p, b.p), (a.v, b.v), (a.a, b.a), (a.j, b.j), (a.s, b.s)] {
                assert!((x - y).norm() < 1e-6, "t = {t}: {x} vs {y}");
            }
        }
    }

    #[test]
    fn aggressive_enough() {
        let l = aggressive();
        assert!(l.cruise_peak_speed() >= 4.0);
        assert!(l.cruise_peak_acceleration() >= 9.81);
        let n = 20_000;
        let (mut vmax, mut amax) = (0.0f64, 0.0f64);
        for m in 0..=n {
            let f = l.sample(l.duration() * m as f64 / n as f64);
            vmax = vmax.max(f.v.norm());
            amax = amax.max(f.a.norm());
        }
        assert!(vmax >= 4.0 && amax >= 9.81, "peak {vmax} m/s, {amax} m/s²");
        // The sampled peaks match the closed forms (the ramps do not overshoot much).
        assert!((vmax / l.cruise_peak_speed() - 1.0).abs() < 1e-3, "{vmax}");
        assert!(amax / l.cruise_peak_acceleration() > 0.999, "{amax}");
        assert!(amax / l.cruise_peak_acceleration() < 1.2, "{amax}");
    }

    #[test]
    fn fractional_laps_end_where_the_phase_says() {
        let l = Lemniscate::new(Vector3::zeros(), 2.0, 3.0, 0.25, 0.5).unwrap();
        let end = l.sample(l.duration());
        assert!((end.p - Vector3::new(2.0, 0.0, 0.0)).norm() < 1e-12);
        assert!(end.v.norm() < 1e-12);
    }

    #[test]
    fn rejects_bad_parameters() {
        let c = Vector3::zeros();
        assert!(Lemniscate::new(c, 0.0, 4.0, 1.0, 1.0).is_err());
        assert!(Lemniscate::new(c, 1.0, -4.0, 1.0, 1.0).is_err());
        assert!(Lemniscate::new(c, 1.0, 4.0, 0.0, 1.0).is_err());
        assert!(Lemniscate::new(c, 1.0, 4.0, 1.0, 0.0).is_err());
        assert!(Lemniscate::new(c, 1.0, 4.0, 1.0, f64::NAN).is_err());
        assert!(Lemniscate::new(c, f64::INFINITY, 4.0, 1.0, 1.0).is_err());
        assert!(matches!(
            Lemniscate::new(c, 1.0, 4.0, 1.0, 4.5),
            Err(TrajectoryError::InvalidParameter { name: "ramp_s", .. })
        ));
        assert!(Lemniscate::new(Vector3::new(f64::NAN, 0.0, 0.0), 1.0, 4.0, 1.0, 1.0).is_err());
        assert!(Lemniscate::new(c, 1.0, 4.0, 1.0, 4.0).is_ok());
    }
}
