//! Seeded pockets: cups that rest on the floor or hang from the ceiling, open towards −y
//! (towards a mission flown along +y), the traps a planner pulled straight towards the goal
//! flies into and must back out of. Each pocket is five plates (boxes) of `wall_m`: the
//! back wall, two side walls, the bottom and the top; a floor pocket's bottom lies on the
//! floor (`world.bounds_min` z), a ceiling pocket's top against the ceiling
//! (`world.bounds_max` z). A pocket that comes within the clearance of the start or the
//! goal is left out. One seeded SplitMix64 stream, six numbers a pocket whether or not it
//! is kept, so a seed gives the same pockets on every machine, bit for bit.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::checks;
use super::forest::SplitMix64;
use super::{Obstacle, Shape};

/// `[world.pockets]`: how many, the seed, the floor rectangle their mouths lie in and their
/// sizes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PocketsConfig {
    /// Pockets drawn (those near the start or the goal are then left out).
    pub count: u64,
    /// PRNG seed.
    pub seed: u64,
    /// Lower corner `[x, y]` of the rectangle the pockets' centres (x) and mouths (y) are
    /// drawn in, m.
    pub area_min: [f64; 2],
    /// Upper corner `[x, y]`, m.
    pub area_max: [f64; 2],
    /// Outer width (along x) range `[lo, hi]`, m (uniform).
    pub width_range: [f64; 2],
    /// Outer depth (along y, mouth to back) range `[lo, hi]`, m (uniform).
    pub depth_range: [f64; 2],
    /// Outer height range `[lo, hi]`, m (uniform; at most the bounds' height).
    pub height_range: [f64; 2],
    /// Probability that a pocket hangs from the ceiling rather than rests on the floor.
    pub ceiling_probability: f64,
    /// Plate thickness, m.
    pub wall_m: f64,
    /// Minimum distance of every plate from the start and the goal, m; left out: the
    /// vehicle's collision radius.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub clearance_m: Option<f64>,
}

impl Default for PocketsConfig {
    fn default() -> Self {
        Self {
            count: 4,
            seed: 0,
            area_min: [0.0, 4.0],
            area_max: [10.0, 30.0],
            width_range: [3.0, 7.0],
            depth_range: [2.5, 5.0],
            height_range: [2.5, 5.0],
            ceiling_probability: 0.5,
            wall_m: 0.2,
            clearance_m: None,
        }
    }
}

/// Obstacles a pocket is made of.
pub const PLATES_PER_POCKET: u64 = 5;

impl PocketsConfig {
    /// Check the values; on failure the key (under `world.pockets`) and a message. The
    /// amount of work (the count) is checked by the scenario against `limits::POCKETS`.
    pub fn validate(&self) -> Result<(), (String, String)> {
        let k = |f: &str| format!("world.pockets.{f}");
        if (0..2).any(|i| {
            !self.area_min[i].is_finite()
                || !self.area_max[i].is_finite()
                || self.area_max[i] < self.area_min[i]
        }) {
            return Err((
                k("area_max"),
                format!(
                    "must be at least area_min on x and y (finite), got {:?} and {:?}",
                    self.area_min, self.area_max
                ),
            ));
        }
        let w = self.wall_m;
        if !(w > 0.0 && w.is_finite()) {
            return Err((k("wall_m"), format!("must be > 0 and finite, got {w}")));
        }
        for (name, r) in [
            ("width_range", self.width_range),
            ("depth_range", self.depth_range),
            ("height_range", self.height_range),
        ] {
            checks::range(k(name), r, 2.0 * w)?;
        }
        checks::probability(k("ceiling_probability"), self.ceiling_probability)?;
        checks::clearance(k("clearance_m"), self.clearance_m)?;
        Ok(())
    }

    /// Draw the pockets between the floor `floor_z` and the ceiling `ceiling_z` (a pocket
    /// is at most that tall), keeping `clearance_m` (left out: `default_clearance_m`) from
    /// `start` and `goal`: five plates a pocket.
    pub fn generate(
        &self,
        floor_z: f64,
        ceiling_z: f64,
        start: &Vector3<f64>,
        goal: &Vector3<f64>,
        default_clearance_m: f64,
    ) -> Vec<Obstacle> {
        let clearance = self.clearance_m.unwrap_or(default_clearance_m);
        let mut rng = SplitMix64::new(self.seed);
        let t = self.wall_m;
        let mut out = Vec::new();
        for _ in 0..self.count {
            let cx = rng.uniform(self.area_min[0], self.area_max[0]);
            let y0 = rng.uniform(self.area_min[1], self.area_max[1]);
            let width = rng.uniform(self.width_range[0], self.width_range[1]);
            let depth = rng.uniform(self.depth_range[0], self.depth_range[1]);
            let height = rng
                .uniform(self.height_range[0], self.height_range[1])
                .min(ceiling_z - floor_z);
            let ceiling = rng.unit() < self.ceiling_probability;
            let (z0, z1) = if ceiling {
                (ceiling_z - height, ceiling_z)
            } else {
                (floor_z, floor_z + height)
            };
            let (hx, hy, hz) = (0.5 * width, 0.5 * depth, 0.5 * (z1 - z0));
            let (cy, cz) = (y0 + hy, 0.5 * (z0 + z1));
            let plate = |c: [f64; 3], h: [f64; 3]| Obstacle {
                center: Vector3::from(c),
                shape: Shape::Box {
                    half_extents: Vector3::from(h),
                },
            };
            let cup = [
                plate([cx, y0 + depth - 0.5 * t, cz], [hx, 0.5 * t, hz]),
                plate([cx - hx + 0.5 * t, cy, cz], [0.5 * t, hy, hz]),
                plate([cx + hx - 0.5 * t, cy, cz], [0.5 * t, hy, hz]),
                plate([cx, cy, z0 + 0.5 * t], [hx, hy, 0.5 * t]),
                plate([cx, cy, z1 - 0.5 * t], [hx, hy, 0.5 * t]),
            ];
            let near = |p: &Vector3<f64>| cup.iter().any(|o| o.signed_distance(p) < clearance);
            if near(start) || near(goal) {
                continue;
            }
            out.extend(cup);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pockets_rest_on_the_floor_or_hang_from_the_ceiling_open_towards_the_start() {
        let cfg = PocketsConfig {
            count: 40,
            ..Default::default()
        };
        let (s, g) = (Vector3::new(5.0, 0.0, 2.0), Vector3::new(5.0, 36.0, 2.0));
        let a = cfg.generate(0.0, 10.0, &s, &g, 0.5);
        assert_eq!(a, cfg.generate(0.0, 10.0, &s, &g, 0.5));
        let other = PocketsConfig {
            seed: 1,
            ..cfg.clone()
        };
        assert_ne!(a, other.generate(0.0, 10.0, &s, &g, 0.5));
        assert_eq!(a.len() % 5, 0);
        let (mut floor, mut ceiling) = (0, 0);
        for cup in a.chunks(5) {
            let (lo, hi) = cup
                .iter()
                .map(|o| o.aabb())
                .reduce(|(a, b), (c, d)| (a.inf(&c), b.sup(&d)))
                .unwrap();
            if lo.z.abs() < 1e-12 {
                floor += 1;
            }
            if (hi.z - 10.0).abs() < 1e-12 {
                ceiling += 1;
            }
            assert!(
                lo.z.abs() < 1e-12 || (hi.z - 10.0).abs() < 1e-12,
                "{lo} {hi}"
            );
            // Open towards −y: a point just inside the mouth, at mid height, is free, and
            // one inside the cup is enclosed on five sides (the back wall behind it).
            let mid = 0.5 * (lo + hi);
            let mouth = Vector3::new(mid.x, lo.y + 0.05, mid.z);
            assert!(cup.iter().all(|o| o.signed_distance(&mouth) > 0.0));
            let back = Vector3::new(mid.x, hi.y + 0.01, mid.z);
            assert!(cup[0].signed_distance(&back) < 0.02);
            for o in cup {
                assert!(o.signed_distance(&s) >= 0.5 && o.signed_distance(&g) >= 0.5);
            }
        }
        assert!(floor > 5 && ceiling > 5, "{floor} {ceiling}");
    }

    #[test]
    fn bad_values_name_their_key() {
        let bad = |c: PocketsConfig| c.validate().unwrap_err().0;
        let d = PocketsConfig::default();
        d.validate().unwrap();
        assert_eq!(
            bad(PocketsConfig {
                width_range: [0.3, 1.0],
                ..d.clone()
            }),
            "world.pockets.width_range"
        );
        assert_eq!(
            bad(PocketsConfig {
                ceiling_probability: -0.1,
                ..d.clone()
            }),
            "world.pockets.ceiling_probability"
        );
        assert_eq!(
            bad(PocketsConfig {
                area_max: [f64::NAN, 1.0],
                ..d.clone()
            }),
            "world.pockets.area_max"
        );
        assert_eq!(
            bad(PocketsConfig {
                wall_m: 0.0,
                ..d.clone()
            }),
            "world.pockets.wall_m"
        );
    }
}
