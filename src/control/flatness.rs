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

/// Feed-forward of a reference sample under gravity `g_mps2`. Degenerate (free-fall)
/// references give zero rates rather than NaN.
pub fn body_rates(r: &FlatOutput, g_mps2: f64) -> BodyRates {
    let f = r.a + Vector3::new(0.0, 0.0, g_mps2);
    let c = f.norm();
    if !(c.is_finite() && c > 1e-6) {
        return BodyRates {
            omega: Vector3::zeros(),
            alpha: Vector3::zeros(),
        };
    }
    let q = desired_attitude(&f, r.yaw);
    let [x_b, y_b, z_b] = crate::dynamics::rotated_axes(&q);
    let c_dot = z_b.dot(&r.j);
    let h_w = (r.j - z_b * c_dot) / c; // = ω × z_b (world)
    let wx = -h_w.dot(&y_b);
    let wy = h_w.dot(&x_b);
    let z_dot = h_w;
    let c_ddot = z_dot.dot(&r.j) + z_b.dot(&r.s);
    let z_ddot = (r.s - z_b * c_ddot - z_dot * (2.0 * c_dot)) / c;
    // Rate of the shortest-arc frame about z_b (singular only for z_b = −e3).
    let den = (1.0 + z_b.z).max(1e-9);
    let cross_dot = z_b.y * z_dot.x - z_b.x * z_dot.y;
    let wz = r.yaw_rate + cross_dot / den;
    let az =
        r.yaw_acc + (z_b.y * z_ddot.x - z_b.x * z_ddot.y) / den - cross_dot * z_dot.z / (den * den);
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
