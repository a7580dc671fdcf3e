//! Axis-aligned ellipsoid: exact point projection and parry's `SupportMap`.

use nalgebra::Vector3;
use parry3d_f64::math::Vector as PVec;
use parry3d_f64::shape::SupportMap;

/// Ellipsoid centred at the origin with semi-axes along x, y, z.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ellipsoid {
    /// Semi-axes, m (all > 0).
    pub semi_axes: Vector3<f64>,
}

impl Ellipsoid {
    /// New ellipsoid with the given semi-axes.
    pub fn new(semi_axes: Vector3<f64>) -> Self {
        Self { semi_axes }
    }

    /// Whether a local point lies inside (or on) the ellipsoid.
    pub fn contains_local_point(&self, p: &Vector3<f64>) -> bool {
        p.component_div(&self.semi_axes).norm_squared() <= 1.0
    }

    /// Closest point on the surface to a local point. Solves the Lagrange condition
    /// x_i = e_i² y_i / (t + e_i²) with Σ (x_i / e_i)² = 1 for t by safeguarded bisection,
    /// which is exact to machine precision for points outside and for generic interior points.
    pub fn project_local_point(&self, y: &Vector3<f64>) -> Vector3<f64> {
        let e = self.semi_axes;
        let e2 = e.component_mul(&e);
        let f = |t: f64| -> f64 {
            (0..3)
                .map(|i| {
                    let r = e[i] * y[i] / (t + e2[i]);
                    r * r
                })
                .sum::<f64>()
                - 1.0
        };
        // Lower end: just above the largest pole among non-zero components, else −min e².
        let mut lo = f64::NEG_INFINITY;
        for i in 0..3 {
            if y[i].abs() > 1e-300 {
                lo = lo.max(-e2[i]);
            }
        }
        if !lo.is_finite() {
            // The centre: nearest point is the end of the shortest semi-axis.
            let mut k = 0;
            for i in 1..3 {
                if e[i] < e[k] {
                    k = i;
                }
            }
            let mut c = Vector3::zeros();
            c[k] = e[k];
            return c;
        }
        let inside = self.contains_local_point(y);
        let min_e2 = e2.min();
        if inside {
            lo = lo.max(-min_e2);
        }
        // f is decreasing on (lo, ∞). Upper bracket: t with f(t) ≤ 0.
        let mut hi = if inside {
            0.0
        } else {
            (e.max() * y.norm()).max(1e-12)
        };
        while f(hi) > 0.0 {
            hi *= 2.0;
        }
        let mut a = lo;
        let mut b = hi;
        for _ in 0..200 {
            let m = 0.5 * (a + b);
            if m <= a || m >= b {
                break;
            }
            if f(m) > 0.0 { a = m } else { b = m }
        }
        let t = 0.5 * (a + b);
        let x = Vector3::new(
            e2[0] * y[0] / (t + e2[0]),
            e2[1] * y[1] / (t + e2[1]),
            e2[2] * y[2] / (t + e2[2]),
        );
        // Snap onto the surface against round-off.
        let s = x.component_div(&e).norm();
        if s > 0.0 { x / s } else { x }
    }
}

impl SupportMap for Ellipsoid {
    /// Support point in direction d: A² d / ‖A d‖ with A = diag(semi-axes).
    fn local_support_point(&self, dir: PVec) -> PVec {
        let a = PVec::new(self.semi_axes.x, self.semi_axes.y, self.semi_axes.z);
        let ad = a * dir;
        let n = ad.length();
        if n <= 0.0 { PVec::ZERO } else { a * ad / n }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use parry3d_f64::math::Pose;
    use parry3d_f64::query::details::distance_support_map_support_map;
    use parry3d_f64::shape::Ball;

    #[test]
    fn projection_of_axis_points() {
        let e = Ellipsoid::new(Vector3::new(1.0, 0.7, 0.7));
        let c = e.project_local_point(&Vector3::new(3.0, 0.0, 0.0));
        assert!((c - Vector3::new(1.0, 0.0, 0.0)).norm() < 1e-12);
        let c = e.project_local_point(&Vector3::new(0.0, 0.0, -2.0));
        assert!((c - Vector3::new(0.0, 0.0, -0.7)).norm() < 1e-12);
    }

    #[test]
    fn projection_is_orthogonal_and_nearest() {
        let e = Ellipsoid::new(Vector3::new(1.25, 0.95, 0.6));
        for i in 0..50 {
            let t = i as f64;
            let y = Vector3::new(
                2.0 * (0.3 * t).sin(),
                1.7 * (0.7 * t).cos(),
                1.5 * (1.1 * t).sin() + 0.1,
            );
            let x = e.project_local_point(&y);
            // On the surface.
            assert!((x.component_div(&e.semi_axes).norm() - 1.0).abs() < 1e-12);
            // y − x is parallel to the surface normal.
            let n = x
                .component_div(&e.semi_axes.component_mul(&e.semi_axes))
                .normalize();
            let d = y - x;
            if d.norm() > 1e-9 {
                assert!(d.normalize().cross(&n).norm() < 1e-7, "{y} {x}");
            }
            // No sampled surface point is closer (outside points).
            if !e.contains_local_point(&y) {
                for k in 0..400 {
                    let th = k as f64 * 0.0157 * 5.0;
                    let ph = k as f64 * 0.39;
                    let s = Vector3::new(th.sin() * ph.cos(), th.sin() * ph.sin(), th.cos())
                        .component_mul(&e.semi_axes);
                    assert!((y - s).norm() >= (y - x).norm() - 1e-9);
                }
            }
        }
    }

    #[test]
    fn gjk_distance_matches_exact_projection() {
        let e = Ellipsoid::new(Vector3::new(1.0, 0.7, 0.5));
        let ball = Ball::new(0.2);
        for i in 0..20 {
            let t = i as f64 * 0.9;
            let y = Vector3::new(2.0 * t.cos(), 1.5 * t.sin(), (0.5 * t).cos() * 1.2);
            let exact = (y - e.project_local_point(&y)).norm() - 0.2;
            let pos12 = Pose::from_translation(PVec::new(y.x, y.y, y.z));
            let d = distance_support_map_support_map(&pos12, &e, &ball);
            // GJK stops at a relative tolerance of about 1e-6.
            assert!((d - exact).abs() < 1e-5, "{d} vs {exact}");
        }
    }
}
