//! Seed 000's random forest: obstacles scattered over a map from a small seeded PRNG
//! (SplitMix64), so a `(count, seed)` pair always gives the same world on every machine.
//!
//! Distribution: half ellipsoids (centre uniform in the map, each semi-axis uniform in
//! `semi_axis_range`), half infinite cylinders along x or z, never y (axis through a point
//! uniform in the map, radius uniform in `radius_range`). A draw that comes within
//! `clearance_m` of the start or the goal is rejected and drawn again.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::{Axis, Obstacle, Shape};

/// SplitMix64: a tiny, fast, well-distributed 64-bit generator.
#[derive(Clone, Debug)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    /// Seeded generator.
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }

    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in [lo, hi).
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }
}

/// `[world.random_forest]`: how many obstacles, which seed, over which map.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RandomForestConfig {
    /// Number of obstacles.
    pub count: usize,
    /// PRNG seed.
    pub seed: u64,
    /// Lower corner of the map the centres are drawn in, m.
    pub map_min: [f64; 3],
    /// Upper corner of the map, m.
    pub map_max: [f64; 3],
    /// Ellipsoid semi-axis range, m.
    pub semi_axis_range: [f64; 2],
    /// Cylinder radius range, m.
    pub radius_range: [f64; 2],
    /// Minimum distance of every obstacle from the start and the goal, m; left out: the
    /// vehicle's collision radius.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub clearance_m: Option<f64>,
}

impl Default for RandomForestConfig {
    fn default() -> Self {
        Self {
            count: 30,
            seed: 3,
            map_min: [0.0, 0.0, 0.0],
            map_max: [10.0, 40.0, 10.0],
            semi_axis_range: [0.5, 3.0],
            radius_range: [0.5, 3.0],
            clearance_m: None,
        }
    }
}

impl RandomForestConfig {
    /// Check the values; on failure the key (under `world.random_forest`) and a message.
    pub fn validate(&self) -> Result<(), (String, String)> {
        let k = |f: &str| format!("world.random_forest.{f}");
        if (0..3).any(|i| {
            self.map_max[i] <= self.map_min[i]
                || !self.map_min[i].is_finite()
                || !self.map_max[i].is_finite()
        }) {
            return Err((
                k("map_max"),
                "must exceed map_min on every axis (finite)".into(),
            ));
        }
        for (name, r) in [
            ("semi_axis_range", self.semi_axis_range),
            ("radius_range", self.radius_range),
        ] {
            if !(r[0] > 0.0 && r[1] >= r[0] && r[1].is_finite()) {
                return Err((
                    k(name),
                    format!("must be [lo, hi] with 0 < lo ≤ hi, got {r:?}"),
                ));
            }
        }
        if let Some(c) = self.clearance_m
            && !(c >= 0.0 && c.is_finite())
        {
            return Err((k("clearance_m"), format!("must be ≥ 0, got {c}")));
        }
        Ok(())
    }

    /// Draw the forest, keeping `clearance` (or `clearance_m`) from `start` and `goal`.
    /// Gives up on a draw after 1000 rejections in a row (returns fewer obstacles).
    pub fn generate(
        &self,
        start: &Vector3<f64>,
        goal: &Vector3<f64>,
        default_clearance_m: f64,
    ) -> Vec<Obstacle> {
        let clearance = self.clearance_m.unwrap_or(default_clearance_m);
        let mut rng = SplitMix64::new(self.seed);
        let mut out = Vec::with_capacity(self.count);
        let lo = Vector3::from(self.map_min);
        let hi = Vector3::from(self.map_max);
        let mut rejected = 0;
        while out.len() < self.count && rejected < 1000 {
            let center = Vector3::new(
                rng.uniform(lo.x, hi.x),
                rng.uniform(lo.y, hi.y),
                rng.uniform(lo.z, hi.z),
            );
            let shape = if rng.unit() < 0.5 {
                let [a, b] = self.semi_axis_range;
                Shape::Ellipsoid {
                    semi_axes: Vector3::new(
                        rng.uniform(a, b),
                        rng.uniform(a, b),
                        rng.uniform(a, b),
                    ),
                }
            } else {
                let axis = if rng.unit() < 0.5 { Axis::X } else { Axis::Z };
                let [a, b] = self.radius_range;
                Shape::Cylinder {
                    axis,
                    radius: rng.uniform(a, b),
                    half_length: None,
                }
            };
            let o = Obstacle { center, shape };
            if o.signed_distance(start) < clearance || o.signed_distance(goal) < clearance {
                rejected += 1;
                continue;
            }
            rejected = 0;
            out.push(o);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_forest_and_distribution_holds() {
        let cfg = RandomForestConfig::default();
        let s = Vector3::new(5.0, 0.0, 5.0);
        let g = Vector3::new(5.0, 40.0, 5.0);
        let a = cfg.generate(&s, &g, 0.5);
        let b = cfg.generate(&s, &g, 0.5);
        assert_eq!(a, b);
        assert_eq!(a.len(), 30);
        for o in &a {
            assert!(o.signed_distance(&s) >= 0.5 && o.signed_distance(&g) >= 0.5);
            assert!((0..3).all(|i| o.center[i] >= 0.0 && o.center[i] <= [10.0, 40.0, 10.0][i]));
            match &o.shape {
                Shape::Ellipsoid { semi_axes } => {
                    assert!(semi_axes.iter().all(|x| (0.5..=3.0).contains(x)))
                }
                Shape::Cylinder {
                    axis,
                    radius,
                    half_length,
                } => {
                    assert!(
                        *axis != Axis::Y && (0.5..=3.0).contains(radius) && half_length.is_none()
                    )
                }
                Shape::Box { .. } => panic!("no boxes in a forest"),
            }
        }
        let other = RandomForestConfig { seed: 4, ..cfg }.generate(&s, &g, 0.5);
        assert_ne!(a, other);
    }
}
