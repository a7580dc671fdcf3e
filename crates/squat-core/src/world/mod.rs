//! The world: axis-aligned flight bounds and static obstacles.
//!
//! Obstacles are boxes, cylinders along a coordinate axis (finite or infinite) and
//! ellipsoids. Boxes and finite cylinders are answered by parry3d-f64's point queries;
//! parry has no ellipsoid, so [`Ellipsoid`] implements parry's `SupportMap` (for GJK) and an
//! exact point projection of its own. Names: `signed_distance` is negative inside,
//! `closest_point` lies on the surface, `inflated(r)` returns a conservative superset grown
//! by `r` on every side (semi-axes, radius and half-extents plus `r`).

mod checks;
mod ellipsoid;
mod forest;
mod pockets;
mod poisson;

pub use ellipsoid::Ellipsoid;
pub use forest::{RandomForestConfig, SplitMix64};
pub use pockets::{PLATES_PER_POCKET, PocketsConfig};
pub use poisson::PoissonForestConfig;

use nalgebra::Vector3;
use parry3d_f64::math::Vector as PVec;
use parry3d_f64::query::PointQuery;
use parry3d_f64::shape::{Cuboid, Cylinder};
use serde::{Deserialize, Serialize};

/// Convert a nalgebra vector to parry's glam vector.
fn to_p(v: &Vector3<f64>) -> PVec {
    PVec::new(v.x, v.y, v.z)
}

/// Convert parry's glam vector to a nalgebra vector.
fn from_p(v: PVec) -> Vector3<f64> {
    Vector3::new(v.x, v.y, v.z)
}

/// A coordinate axis.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Axis {
    /// World x.
    X,
    /// World y.
    Y,
    /// World z.
    Z,
}

impl Axis {
    /// Index 0, 1 or 2.
    pub fn index(self) -> usize {
        match self {
            Axis::X => 0,
            Axis::Y => 1,
            Axis::Z => 2,
        }
    }
}

/// The shape of an obstacle, in its own frame centred at the obstacle's centre.
#[derive(Clone, Debug, PartialEq)]
pub enum Shape {
    /// Axis-aligned box.
    Box {
        /// Half extents along x, y, z, m.
        half_extents: Vector3<f64>,
    },
    /// Circular cylinder along a world axis.
    Cylinder {
        /// Axis direction.
        axis: Axis,
        /// Radius, m.
        radius: f64,
        /// Half length along the axis, m; `None` is infinite.
        half_length: Option<f64>,
    },
    /// Axis-aligned ellipsoid.
    Ellipsoid {
        /// Semi-axes along x, y, z, m.
        semi_axes: Vector3<f64>,
    },
}

/// One static obstacle.
#[derive(Clone, Debug, PartialEq)]
pub struct Obstacle {
    /// Centre (a point on the axis for cylinders), world frame, m.
    pub center: Vector3<f64>,
    /// Shape.
    pub shape: Shape,
}

/// Result of a point query against one obstacle.
#[derive(Clone, Copy, Debug)]
pub struct Proximity {
    /// Signed distance from the point to the surface, m (negative inside).
    pub signed_distance: f64,
    /// Closest point on the surface, world frame.
    pub closest: Vector3<f64>,
    /// Outward unit normal at `closest` (from the surface towards the point when outside).
    pub normal: Vector3<f64>,
}

impl Obstacle {
    /// Point query: signed distance, closest surface point and outward normal.
    pub fn proximity(&self, p: &Vector3<f64>) -> Proximity {
        let local = p - self.center;
        let (closest_local, inside) = self.closest_local(&local);
        let delta = local - closest_local;
        let dist = delta.norm();
        let normal = if dist > 1e-12 {
            if inside { -delta / dist } else { delta / dist }
        } else {
            self.surface_normal_local(&closest_local)
        };
        Proximity {
            signed_distance: if inside { -dist } else { dist },
            closest: closest_local + self.center,
            normal,
        }
    }

    /// The surface point closest to `local` (a point in the obstacle's local frame, i.e.
    /// relative to its centre), also local, and whether `local` lies inside.
    #[inline]
    fn closest_local(&self, local: &Vector3<f64>) -> (Vector3<f64>, bool) {
        let local = *local;
        match &self.shape {
            Shape::Box { half_extents } => {
                let proj = Cuboid::new(to_p(half_extents)).project_local_point(to_p(&local), false);
                (from_p(proj.point), proj.is_inside)
            }
            Shape::Cylinder {
                axis,
                radius,
                half_length,
            } => {
                let a = axis.index();
                match half_length {
                    None => {
                        let mut radial = local;
                        radial[a] = 0.0;
                        let r = radial.norm();
                        let dir = if r > 1e-12 {
                            radial / r
                        } else {
                            let mut d = Vector3::zeros();
                            d[(a + 1) % 3] = 1.0;
                            d
                        };
                        let mut c = dir * *radius;
                        c[a] = local[a];
                        (c, r < *radius)
                    }
                    Some(h) => {
                        // parry's cylinder runs along its local y axis: permute.
                        let perm = |v: &Vector3<f64>| -> Vector3<f64> {
                            match axis {
                                Axis::X => Vector3::new(v.y, v.x, v.z),
                                Axis::Y => *v,
                                Axis::Z => Vector3::new(v.x, v.z, v.y),
                            }
                        };
                        let proj = Cylinder::new(*h, *radius)
                            .project_local_point(to_p(&perm(&local)), false);
                        (perm(&from_p(proj.point)), proj.is_inside)
                    }
                }
            }
            Shape::Ellipsoid { semi_axes } => {
                let e = Ellipsoid::new(*semi_axes);
                (
                    e.project_local_point(&local),
                    e.contains_local_point(&local),
                )
            }
        }
    }

    /// Whether `signed_distance(p) < 0`, with the exact distance computed only where a
    /// cheaper test cannot tell: an ellipsoid's implicit function decides every point
    /// outside it (not inside: the distance is ≥ 0) and every point clearly inside it (its
    /// closest surface point is then far more than rounding away, so the distance is < 0);
    /// the points within 1e-9 of its surface in that function, and the other shapes, take
    /// the exact distance. The answer is always that of the exact distance.
    pub fn is_inside(&self, p: &Vector3<f64>) -> bool {
        if let Shape::Ellipsoid { semi_axes } = &self.shape {
            let ratio = (p - self.center).component_div(semi_axes).norm_squared();
            if ratio > 1.0 {
                return false;
            }
            if ratio < 1.0 - 1e-9 {
                return true;
            }
        }
        self.signed_distance(p) < 0.0
    }

    /// Whether `signed_distance(p) ≥ d` is certain without computing it: true for an
    /// ellipsoid when `p` lies outside the ellipsoid scaled by `(a_min + d) / a_min` (for
    /// `d > 0`; itself for `d ≤ 0`), which contains every point within `d` of it (the
    /// scaling of [`Obstacle::inflated`]), by a relative 1e-9 of its implicit function, so
    /// that the exact distance exceeds `d` by far more than its rounding. False otherwise
    /// (and for the other shapes): the caller computes the distance. Prefilters that skip
    /// an obstacle on `true` therefore decide exactly as the exact distance would.
    pub fn surely_beyond(&self, p: &Vector3<f64>, d: f64) -> bool {
        let Shape::Ellipsoid { semi_axes } = &self.shape else {
            return false;
        };
        let a_min = semi_axes.min();
        let s = if d > 0.0 { (a_min + d) / a_min } else { 1.0 };
        let ratio = (p - self.center).component_div(semi_axes).norm_squared();
        ratio > s * s * (1.0 + 1e-9)
    }

    /// Distance from `p` to the obstacle's (axis-aligned) bounding box: a cheap lower bound
    /// of its distance to the obstacle, which spares the exact (iterative, for ellipsoids)
    /// projection of obstacles that are far away.
    pub fn box_distance(&self, p: &Vector3<f64>) -> f64 {
        let (lo, hi) = self.aabb();
        let mut d2 = 0.0;
        for a in 0..3 {
            let e = (lo[a] - p[a]).max(p[a] - hi[a]).max(0.0);
            d2 += e * e;
        }
        d2.sqrt()
    }

    /// Whether `self.signed_distance(p) − radius_m < d`, with the exact distance only
    /// computed where the bounding box does not already rule it out (the box test has 1 nm
    /// to spare, so rounding in the exact distance cannot make the two disagree).
    pub fn clearance_below(&self, p: &Vector3<f64>, radius_m: f64, d: f64) -> bool {
        self.box_distance(p) - radius_m < d + 1e-9
            && !self.surely_beyond(p, radius_m + d)
            && self.signed_distance(p) - radius_m < d
    }

    /// Signed distance from `p` to the surface, m (negative inside): the `signed_distance`
    /// of [`Obstacle::proximity`], without the closest point and normal.
    pub fn signed_distance(&self, p: &Vector3<f64>) -> f64 {
        let local = p - self.center;
        let (closest_local, inside) = self.closest_local(&local);
        let dist = (local - closest_local).norm();
        if inside { -dist } else { dist }
    }

    /// Outward normal at a surface point given in the local frame.
    fn surface_normal_local(&self, c: &Vector3<f64>) -> Vector3<f64> {
        let n = match &self.shape {
            Shape::Box { half_extents } => {
                // Face whose slab is closest to being saturated.
                let mut best = 0;
                let mut best_ratio = f64::MIN;
                for i in 0..3 {
                    let r = c[i].abs() / half_extents[i].max(1e-12);
                    if r > best_ratio {
                        best_ratio = r;
                        best = i;
                    }
                }
                let mut n = Vector3::zeros();
                n[best] = c[best].signum();
                n
            }
            Shape::Cylinder { axis, .. } => {
                let mut n = *c;
                n[axis.index()] = 0.0;
                n
            }
            Shape::Ellipsoid { semi_axes } => c.component_div(&semi_axes.component_mul(semi_axes)),
        };
        n.try_normalize(1e-12).unwrap_or_else(Vector3::z)
    }

    /// A conservative superset grown by `margin_m` on every side.
    pub fn inflated(&self, margin_m: f64) -> Obstacle {
        let shape = match &self.shape {
            Shape::Box { half_extents } => Shape::Box {
                half_extents: half_extents.add_scalar(margin_m),
            },
            Shape::Cylinder {
                axis,
                radius,
                half_length,
            } => Shape::Cylinder {
                axis: *axis,
                radius: radius + margin_m,
                half_length: half_length.map(|h| h + margin_m),
            },
            // Adding the margin to each semi-axis is NOT a superset of the margin-offset
            // body for elongated ellipsoids. Scaling by (a_min + r) / a_min is: the ball of
            // radius r lies inside (r / a_min)·E, and E ⊕ sE = (1 + s)E for convex E.
            Shape::Ellipsoid { semi_axes } => Shape::Ellipsoid {
                semi_axes: semi_axes * ((semi_axes.min() + margin_m) / semi_axes.min()),
            },
        };
        Obstacle {
            center: self.center,
            shape,
        }
    }

    /// Axis-aligned bounding box `(min, max)`; infinite cylinders extend to ±∞ along their axis.
    pub fn aabb(&self) -> (Vector3<f64>, Vector3<f64>) {
        let half = match &self.shape {
            Shape::Box { half_extents } => *half_extents,
            Shape::Cylinder {
                axis,
                radius,
                half_length,
            } => {
                let mut h = Vector3::repeat(*radius);
                h[axis.index()] = half_length.unwrap_or(f64::INFINITY);
                h
            }
            Shape::Ellipsoid { semi_axes } => *semi_axes,
        };
        (self.center - half, self.center + half)
    }

    /// Whether the obstacle intersects the sphere of `radius_m` around `p` (sensing test).
    pub fn intersects_sphere(&self, p: &Vector3<f64>, radius_m: f64) -> bool {
        self.signed_distance(p) <= radius_m
    }

    /// Short human name of the shape kind.
    pub fn kind_name(&self) -> &'static str {
        match self.shape {
            Shape::Box { .. } => "box",
            Shape::Cylinder { .. } => "cylinder",
            Shape::Ellipsoid { .. } => "ellipsoid",
        }
    }
}

/// Flight volume and obstacles.
#[derive(Clone, Debug, PartialEq)]
pub struct World {
    /// Lower corner of the flight bounds, m.
    pub bounds_min: Vector3<f64>,
    /// Upper corner of the flight bounds, m.
    pub bounds_max: Vector3<f64>,
    /// Static obstacles.
    pub obstacles: Vec<Obstacle>,
}

impl World {
    /// Smallest signed distance from `p` to any obstacle surface and the index of that
    /// obstacle; `(∞, None)` for an empty world.
    pub fn nearest(&self, p: &Vector3<f64>) -> (f64, Option<usize>) {
        let mut best = (f64::INFINITY, None);
        for (i, o) in self.obstacles.iter().enumerate() {
            let d = o.signed_distance(p);
            if d < best.0 {
                best = (d, Some(i));
            }
        }
        best
    }

    /// Whether `p` lies within the bounds.
    pub fn in_bounds(&self, p: &Vector3<f64>) -> bool {
        (0..3).all(|i| p[i] >= self.bounds_min[i] && p[i] <= self.bounds_max[i])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Uniform draws in [0, 1) from a fixed seed (a 64-bit LCG's top 53 bits).
    fn uniform(mut seed: u64) -> impl FnMut() -> f64 {
        move || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    #[test]
    fn surely_beyond_never_contradicts_the_exact_distance() {
        // Ellipsoids elongated and round, offsets negative to large, points near the
        // offset surface (where the bound is tight, at the shortest axis) and far off.
        let mut next = uniform(99);
        let mut skipped = 0;
        let mut total = 0;
        for axes in [[0.3, 0.3, 3.0], [1.0, 1.0, 1.0], [0.05, 0.8, 0.4]] {
            let o = Obstacle {
                center: Vector3::new(2.0, 1.0, -1.0),
                shape: Shape::Ellipsoid {
                    semi_axes: Vector3::from(axes),
                },
            };
            for d in [-0.1f64, 0.0, 1e-6, 0.2, 0.7, 2.5] {
                for k in 0..3000 {
                    let dir = Vector3::new(next() - 0.5, next() - 0.5, next() - 0.5).normalize();
                    // Distances from the centre up to the offset body's reach and beyond,
                    // a third of them right at the shortest axis' tip of the bound.
                    let reach = Vector3::from(axes).max() + d.max(0.0);
                    let p = if k % 3 == 0 {
                        let mut t = Vector3::zeros();
                        let i = (0..3).min_by(|&a, &b| axes[a].total_cmp(&axes[b])).unwrap();
                        t[i] = (axes[i] + d.max(0.0)) * (1.0 + (next() - 0.5) * 1e-8);
                        o.center + t
                    } else {
                        o.center + dir * (2.0 * reach * next())
                    };
                    total += 1;
                    if o.surely_beyond(&p, d) {
                        skipped += 1;
                        assert!(o.signed_distance(&p) >= d, "{axes:?} d {d} at {p:?}");
                    }
                }
            }
        }
        assert!(
            skipped > total / 10,
            "{skipped} of {total} settled by the bound"
        );
    }

    #[test]
    fn is_inside_answers_as_the_exact_signed_distance() {
        // Points spread over each obstacle's box, and points on, just inside and just
        // outside an ellipsoid's surface (where the cheap test must defer to the distance).
        let shapes = [
            Shape::Ellipsoid {
                semi_axes: Vector3::new(0.7, 1.3, 2.9),
            },
            Shape::Box {
                half_extents: Vector3::new(0.5, 1.0, 2.0),
            },
            Shape::Cylinder {
                axis: Axis::Z,
                radius: 0.6,
                half_length: Some(1.5),
            },
        ];
        let mut next = uniform(12345);
        let (mut inside, mut outside) = (0, 0);
        for shape in shapes {
            let o = Obstacle {
                center: Vector3::new(1.0, -2.0, 3.0),
                shape,
            }
            .inflated(0.25);
            let (lo, hi) = o.aabb();
            for k in 0..4000 {
                let mut p = Vector3::from_fn(|i, _| lo[i] + (hi[i] - lo[i]) * next());
                if k % 2 == 0
                    && let Shape::Ellipsoid { semi_axes } = &o.shape
                {
                    // Onto the surface along the ray from the centre, then nudged by ±1e-12 .. ±1e-6.
                    let d = p - o.center;
                    let r = d.component_div(semi_axes).norm();
                    let nudge =
                        10f64.powf(-6.0 - 6.0 * next()) * if k % 4 == 0 { 1.0 } else { -1.0 };
                    p = o.center + d * ((1.0 + nudge) / r);
                }
                let exact = o.signed_distance(&p) < 0.0;
                assert_eq!(o.is_inside(&p), exact, "{:?} at {p:?}", o.shape);
                if exact {
                    inside += 1;
                } else {
                    outside += 1;
                }
            }
        }
        assert!(
            inside > 1000 && outside > 1000,
            "{inside} inside, {outside} outside"
        );
    }

    #[test]
    fn box_distance_outside_inside() {
        let o = Obstacle {
            center: Vector3::new(5.0, 4.0, 2.5),
            shape: Shape::Box {
                half_extents: Vector3::new(0.5, 4.0, 2.5),
            },
        };
        let p = o.proximity(&Vector3::new(3.0, 4.0, 2.0));
        assert!((p.signed_distance - 1.5).abs() < 1e-12);
        assert!((p.normal - Vector3::new(-1.0, 0.0, 0.0)).norm() < 1e-12);
        // Corner distance.
        let d = o.signed_distance(&Vector3::new(4.0, 9.0, 2.0));
        assert!((d - (0.25f64 + 1.0).sqrt()).abs() < 1e-12);
        assert!(o.signed_distance(&Vector3::new(5.0, 4.0, 2.5)) < -0.49);
    }

    #[test]
    fn infinite_and_finite_cylinders() {
        let inf = Obstacle {
            center: Vector3::new(3.0, 0.2, 0.0),
            shape: Shape::Cylinder {
                axis: Axis::Z,
                radius: 0.8,
                half_length: None,
            },
        };
        assert!((inf.signed_distance(&Vector3::new(5.0, 0.2, 100.0)) - 1.2).abs() < 1e-12);
        assert!((inf.signed_distance(&Vector3::new(3.0, 0.6, -7.0)) + 0.4).abs() < 1e-12);
        let fin = Obstacle {
            center: Vector3::zeros(),
            shape: Shape::Cylinder {
                axis: Axis::X,
                radius: 1.0,
                half_length: Some(2.0),
            },
        };
        assert!((fin.signed_distance(&Vector3::new(3.0, 0.0, 0.0)) - 1.0).abs() < 1e-12);
        assert!((fin.signed_distance(&Vector3::new(0.0, 0.0, 3.0)) - 2.0).abs() < 1e-12);
        let n = fin.proximity(&Vector3::new(0.0, 0.0, 3.0)).normal;
        assert!((n - Vector3::z()).norm() < 1e-12);
    }

    #[test]
    fn inflation_is_conservative() {
        let shapes = [
            Shape::Box {
                half_extents: Vector3::new(1.0, 0.5, 2.0),
            },
            Shape::Cylinder {
                axis: Axis::Y,
                radius: 0.7,
                half_length: Some(1.0),
            },
            Shape::Ellipsoid {
                semi_axes: Vector3::new(1.0, 0.7, 0.4),
            },
            // Elongated: adding r to each semi-axis would not be conservative here.
            Shape::Ellipsoid {
                semi_axes: Vector3::new(2.97, 0.56, 2.57),
            },
        ];
        for shape in shapes {
            let o = Obstacle {
                center: Vector3::new(1.0, 2.0, 3.0),
                shape,
            };
            let inf = o.inflated(0.3);
            // Points just outside the inflated surface, all around it, are ≥ 0.3 m away.
            for i in 0..2000 {
                let z = -1.0 + 2.0 * (i as f64 + 0.5) / 2000.0;
                let phi = i as f64 * 2.399_963;
                let r = (1.0 - z * z).sqrt();
                let dir = Vector3::new(r * phi.cos(), r * phi.sin(), z);
                let far = o.center + dir * 50.0;
                let prox = inf.proximity(&far);
                let p = prox.closest + prox.normal * 1e-9;
                assert!(
                    o.signed_distance(&p) >= 0.3 - 1e-7,
                    "{:?} at {p}: {}",
                    o.shape,
                    o.signed_distance(&p)
                );
            }
        }
    }
}
