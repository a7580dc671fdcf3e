//! Differential-flatness feed-forward (Mellinger & Kumar 2011; Tal & Karaman 2021, the
//! formula seed 000 quotes): body rate and angular acceleration of the reference frame from
//! the reference jerk and snap.
//!
//! With f = a + g e3 = c z_b (c the mass-normalised thrust, z_b the body z axis):
//! ċ = z_b·j, ω × z_b = (j − ċ z_b) / c, and
//! α × z_b = (s − c̈ z_b − 2 ċ ż_b) / c − ω × (ω × z_b), c̈ = ż_b·j + z_b·s.
//! The components about x_b and y_b follow exactly. The attitude reference is the shortest
//! arc e3 → z_b composed with Rz(ψ), whose rate about z_b is
//! ω_z = ψ̇ + (z₂ż₁ − z₁ż₂)/(1 + z₃), and α_z is its time derivative; so the feed-forward
//! is the exact rate of the very frame the controllers track.
//! Outputs are in the desired body frame, rad/s and rad/s².

use nalgebra::Vector3;

#[cfg(doc)]
use super::desired_attitude;
use crate::trajectory::FlatOutput;

/// Feed-forward body rate and acceleration in the desired body frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BodyRates {
    /// Body rate, rad/s.
    pub omega: Vector3<f64>,
    /// Body angular acceleration, rad/s².
    pub alpha: Vector3<f64>,
}

/// Body axes `[x_b, y_b, z_b]` (world frame) of [`desired_attitude`]`(f, yaw)` for a
/// force `f` of norm `c > 0`, in closed form: the shortest arc e3 → z_b is
/// R = I + [k]× + [k]×² / (1 + z₃) with k = e3 × z_b, so
/// x = (1 − z₁²/(1+z₃), −z₁z₂/(1+z₃), −z₁), y = (−z₁z₂/(1+z₃), 1 − z₂²/(1+z₃), −z₂), then
/// rotated by ψ about z_b. Also returns 1/c and 1/(1 + z₃) (bounded below by 1e-9), which
/// the rates reuse.
#[inline(always)]
fn desired_axes(f: &Vector3<f64>, c: f64, yaw_rad: f64) -> ([Vector3<f64>; 3], f64, f64) {
    let inv_c = 1.0 / c;
    let z_b = f * inv_c;
    let one_plus_z = 1.0 + z_b.z;
    // desired_attitude's antiparallel case (u = −e3 within 1e-12): π about x.
    let (x_t, y_t, inv_den) = if f.z + c < 1e-12 * c {
        (Vector3::x(), -Vector3::y(), 1e9)
    } else {
        let d = 1.0 / one_plus_z.max(1e-9);
        let xy = -(z_b.x * z_b.y) * d;
        (
            Vector3::new(1.0 - z_b.x * z_b.x * d, xy, -z_b.x),
            Vector3::new(xy, 1.0 - z_b.y * z_b.y * d, -z_b.y),
            d,
        )
    };
    let axes = if yaw_rad == 0.0 {
        [x_t, y_t, z_b]
    } else {
        let (s, c) = yaw_rad.sin_cos();
        [x_t * c + y_t * s, y_t * c - x_t * s, z_b]
    };
    (axes, inv_c, inv_den)
}

/// Feed-forward of a reference sample under gravity `g_mps2`. Degenerate (free-fall)
/// references give zero rates rather than NaN.
#[inline(always)]
pub fn body_rates(r: &FlatOutput, g_mps2: f64) -> BodyRates {
    let f = Vector3::new(r.a.x, r.a.y, r.a.z + g_mps2);
    let c = f.norm();
    if !(c.is_finite() && c > 1e-6) {
        return BodyRates {
            omega: Vector3::zeros(),
            alpha: Vector3::zeros(),
        };
    }
    let ([x_b, y_b, z_b], inv_c, inv_den) = desired_axes(&f, c, r.yaw);
    let c_dot = z_b.dot(&r.j);
    let h_w = (r.j - z_b * c_dot) * inv_c; // = ω × z_b (world)
    let wx = -h_w.dot(&y_b);
    let wy = h_w.dot(&x_b);
    let z_dot = h_w;
    let c_ddot = z_dot.dot(&r.j) + z_b.dot(&r.s);
    let z_ddot = (r.s - z_b * c_ddot - z_dot * (2.0 * c_dot)) * inv_c;
    // Rate of the shortest-arc frame about z_b (singular only for z_b = −e3).
    let cross_dot = z_b.y * z_dot.x - z_b.x * z_dot.y;
    let wz = r.yaw_rate + cross_dot * inv_den;
    let az = r.yaw_acc
        + ((z_b.y * z_ddot.x - z_b.x * z_ddot.y) - cross_dot * z_dot.z * inv_den) * inv_den;
    let omega_world = x_b * wx + y_b * wy + z_b * wz;
    let h_a = z_ddot - omega_world.cross(&omega_world.cross(&z_b));
    let ax = -h_a.dot(&y_b);
    let ay = h_a.dot(&x_b);
    BodyRates {
        omega: Vector3::new(wx, wy, wz),
        alpha: Vector3::new(ax, ay, az),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::desired_attitude;
    use nalgebra::UnitQuaternion;

    /// A smooth analytic reference: circle in the xy-plane, yaw 0.
    fn circle(t: f64) -> FlatOutput {
        let w: f64 = 1.5;
        let r = 2.0;
        let (s, c) = (w * t).sin_cos();
        FlatOutput {
            p: Vector3::new(r * c, r * s, 1.0),
            v: Vector3::new(-r * w * s, r * w * c, 0.0),
            a: Vector3::new(-r * w * w * c, -r * w * w * s, 0.0),
            j: Vector3::new(r * w.powi(3) * s, -r * w.powi(3) * c, 0.0),
            s: Vector3::new(r * w.powi(4) * c, r * w.powi(4) * s, 0.0),
            ..Default::default()
        }
    }

    #[test]
    fn closed_form_axes_are_those_of_desired_attitude() {
        let mut k = 0.37f64;
        let mut next = || {
            k = (k * 7.31 + 0.113).fract();
            k * 2.0 - 1.0
        };
        let mut worst = 0.0f64;
        for i in 0..2000 {
            // Mostly upright forces, some steep, a few nearly upside down.
            let z = match i % 4 {
                0 => -0.999,
                1 => 0.2,
                _ => 9.8,
            };
            let f = Vector3::new(3.0 * next(), 3.0 * next(), z + next());
            let yaw = if i % 3 == 0 { 0.0 } else { 3.0 * next() };
            let (axes, _, _) = desired_axes(&f, f.norm(), yaw);
            let q = desired_attitude(&f, yaw);
            for (axis, e) in axes.iter().zip([Vector3::x(), Vector3::y(), Vector3::z()]) {
                worst = worst.max((axis - q * e).norm());
            }
        }
        let down = Vector3::new(0.0, 0.0, -4.0);
        let (axes, _, _) = desired_axes(&down, 4.0, 0.0);
        let q = desired_attitude(&down, 0.0);
        for (axis, e) in axes.iter().zip([Vector3::x(), Vector3::y(), Vector3::z()]) {
            worst = worst.max((axis - q * e).norm());
        }
        // Round-off only: about 4e-15 at worst (near upside down), 1e-16 upright.
        assert!(worst < 3e-14, "{worst}");
    }

    #[test]
    fn rates_match_numerical_derivative_of_desired_attitude() {
        let g = 9.81;
        let h = 1e-5;
        for &t in &[0.0, 0.4, 1.3] {
            let att = |t: f64| {
                let r = circle(t);
                desired_attitude(&(r.a + Vector3::new(0.0, 0.0, g)), 0.0)
            };
            // Body rate from q(t) and q(t+h): ω ≈ log(q(t)* q(t+h)) / h.
            let rate = |t: f64| -> Vector3<f64> {
                let dq: UnitQuaternion<f64> = att(t).inverse() * att(t + h);
                dq.scaled_axis() / h
            };
            let w_num = (rate(t) + rate(t - h)) / 2.0;
            let ff = body_rates(&circle(t), g);
            assert!(
                (ff.omega - w_num).norm() < 1e-5,
                "{} vs {}",
                ff.omega,
                w_num
            );
            let a_num = (rate(t + h) - rate(t - h)) / (2.0 * h);
            assert!(
                (ff.alpha - a_num).norm() < 1e-3,
                "{} vs {}",
                ff.alpha,
                a_num
            );
        }
    }
}
