//! A Poisson forest by density, as forest benchmarks draw them (ETH's forest generator):
//! tree positions are a homogeneous Poisson point process over a floor rectangle, so the
//! number of trees is Poisson-distributed with mean `density_per_m2 × area`. Each tree is
//! a vertical trunk standing on the floor (a capped cylinder from `floor_z` up to its
//! height) and, with probability `canopy_probability`, an ellipsoid canopy centred on the
//! trunk's top. A tree that comes within the clearance of the start or the goal is left out
//! (thinning keeps the rest a Poisson process). One seeded SplitMix64 stream, drawn in a
//! fixed order (seven numbers per tree whether or not it is kept), so a seed gives the same
//! forest on every machine, bit for bit.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::checks;
use super::forest::SplitMix64;
use super::{Axis, Obstacle, Shape};

/// `[world.poisson_forest]`: tree density, seed, floor rectangle and tree shapes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PoissonForestConfig {
    /// Trees per square metre of the rectangle (the mean; the count is Poisson).
    pub density_per_m2: f64,
    /// PRNG seed.
    pub seed: u64,
    /// Lower corner `[x, y]` of the rectangle the trees stand in, m.
    pub area_min: [f64; 2],
    /// Upper corner `[x, y]`, m.
    pub area_max: [f64; 2],
    /// Trunk radius range `[lo, hi]`, m (uniform).
    pub trunk_radius_range: [f64; 2],
    /// Trunk height range `[lo, hi]` above the floor (`world.bounds_min` z), m (uniform).
    pub trunk_height_range: [f64; 2],
    /// Probability that a tree carries a canopy, in [0, 1].
    pub canopy_probability: f64,
    /// Canopy horizontal semi-axis range `[lo, hi]`, m (uniform; the same along x and y).
    pub canopy_radius_range: [f64; 2],
    /// Canopy vertical semi-axis range `[lo, hi]`, m (uniform).
    pub canopy_half_height_range: [f64; 2],
    /// Minimum distance of every tree (trunk and canopy) from the start and the goal, m;
    /// left out: the vehicle's collision radius.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub clearance_m: Option<f64>,
}

impl Default for PoissonForestConfig {
    fn default() -> Self {
        Self {
            density_per_m2: 0.1,
            seed: 0,
            area_min: [0.0, 0.0],
            area_max: [10.0, 40.0],
            trunk_radius_range: [0.15, 0.4],
            trunk_height_range: [6.0, 10.0],
            canopy_probability: 0.0,
            canopy_radius_range: [1.0, 2.0],
            canopy_half_height_range: [0.8, 1.5],
            clearance_m: None,
        }
    }
}

impl PoissonForestConfig {
    /// Area of the rectangle, m².
    pub fn area_m2(&self) -> f64 {
        (self.area_max[0] - self.area_min[0]) * (self.area_max[1] - self.area_min[1])
    }

    /// The mean number of trees, `density_per_m2 × area` (what the scenario checks against
    /// `limits::FOREST_TREES`).
    pub fn expected_trees(&self) -> f64 {
        self.density_per_m2 * self.area_m2()
    }

    /// Check the values; on failure the key (under `world.poisson_forest`) and a message.
    /// The amount of work (the expected tree count) is checked by the scenario against
    /// `limits::FOREST_TREES`.
    pub fn validate(&self) -> Result<(), (String, String)> {
        let k = |f: &str| format!("world.poisson_forest.{f}");
        let d = self.density_per_m2;
        if !(d >= 0.0 && d.is_finite()) {
            return Err((
                k("density_per_m2"),
                format!("must be ≥ 0 and finite, got {d}"),
            ));
        }
        if (0..2).any(|i| {
            !self.area_min[i].is_finite()
                || !self.area_max[i].is_finite()
                || self.area_max[i] <= self.area_min[i]
        }) {
            return Err((
                k("area_max"),
                format!(
                    "must exceed area_min on x and y (finite), got {:?} and {:?}",
                    self.area_min, self.area_max
                ),
            ));
        }
        for (name, r) in [
            ("trunk_radius_range", self.trunk_radius_range),
            ("trunk_height_range", self.trunk_height_range),
            ("canopy_radius_range", self.canopy_radius_range),
            ("canopy_half_height_range", self.canopy_half_height_range),
        ] {
            checks::range(k(name), r, 0.0)?;
        }
        checks::probability(k("canopy_probability"), self.canopy_probability)?;
        checks::clearance(k("clearance_m"), self.clearance_m)?;
        Ok(())
    }

    /// Draw the forest on the floor at height `floor_z`, keeping `clearance_m` (left out:
    /// `default_clearance_m`) from `start` and `goal`: each trunk followed by its canopy.
    /// At most `max_trees` trees are drawn (the scenario passes twice the limit on the
    /// mean, which a Poisson draw reaches with probability below 1e-100).
    pub fn generate(
        &self,
        floor_z: f64,
        start: &Vector3<f64>,
        goal: &Vector3<f64>,
        default_clearance_m: f64,
        max_trees: u64,
    ) -> Vec<Obstacle> {
        let clearance = self.clearance_m.unwrap_or(default_clearance_m);
        let mut rng = SplitMix64::new(self.seed);
        let trees = poisson_count(&mut rng, self.expected_trees(), max_trees);
        let mut out = Vec::new();
        for _ in 0..trees {
            let x = rng.uniform(self.area_min[0], self.area_max[0]);
            let y = rng.uniform(self.area_min[1], self.area_max[1]);
            let [r0, r1] = self.trunk_radius_range;
            let radius = rng.uniform(r0, r1);
            let [h0, h1] = self.trunk_height_range;
            let height = rng.uniform(h0, h1);
            let canopy = rng.unit() < self.canopy_probability;
            let [a0, a1] = self.canopy_radius_range;
            let a = rng.uniform(a0, a1);
            let [c0, c1] = self.canopy_half_height_range;
            let c = rng.uniform(c0, c1);
            let mut tree = vec![Obstacle {
                center: Vector3::new(x, y, floor_z + 0.5 * height),
                shape: Shape::Cylinder {
                    axis: Axis::Z,
                    radius,
                    half_length: Some(0.5 * height),
                },
            }];
            if canopy {
                tree.push(Obstacle {
                    center: Vector3::new(x, y, floor_z + height),
                    shape: Shape::Ellipsoid {
                        semi_axes: Vector3::new(a, a, c),
                    },
                });
            }
            let near = |p: &Vector3<f64>| tree.iter().any(|o| o.signed_distance(p) < clearance);
            if near(start) || near(goal) {
                continue;
            }
            out.extend(tree);
        }
        out
    }
}

/// A Poisson-distributed count of mean `mean` (at most `cap`): the arrivals of a unit-rate
/// process before time `mean`, from exponential gaps `−ln(1 − u)`.
fn poisson_count(rng: &mut SplitMix64, mean: f64, cap: u64) -> u64 {
    let mut t = 0.0;
    let mut n = 0;
    while n < cap {
        t += -(1.0 - rng.unit()).ln();
        if t > mean {
            break;
        }
        n += 1;
    }
    n
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ends() -> (Vector3<f64>, Vector3<f64>) {
        (Vector3::new(5.0, 0.0, 2.0), Vector3::new(5.0, 40.0, 2.0))
    }

    #[test]
    fn same_seed_same_forest_trunks_stand_on_the_floor() {
        let cfg = PoissonForestConfig {
            canopy_probability: 0.5,
            ..Default::default()
        };
        let (s, g) = ends();
        let a = cfg.generate(0.0, &s, &g, 0.5, 4000);
        assert_eq!(a, cfg.generate(0.0, &s, &g, 0.5, 4000));
        let other = PoissonForestConfig {
            seed: 1,
            ..cfg.clone()
        };
        assert_ne!(a, other.generate(0.0, &s, &g, 0.5, 4000));
        let (mut trunks, mut canopies) = (0, 0);
        for o in &a {
            assert!(o.signed_distance(&s) >= 0.5 && o.signed_distance(&g) >= 0.5);
            assert!((0.0..=10.0).contains(&o.center.x) && (0.0..=40.0).contains(&o.center.y));
            match &o.shape {
                Shape::Cylinder {
                    axis: Axis::Z,
                    radius,
                    half_length: Some(h),
                } => {
                    trunks += 1;
                    assert!((0.15..=0.4).contains(radius));
                    assert!((3.0..=5.0).contains(h));
                    // From the floor up.
                    assert!((o.center.z - h).abs() < 1e-12);
                }
                Shape::Ellipsoid { semi_axes } => {
                    canopies += 1;
                    assert_eq!(semi_axes.x, semi_axes.y);
                    assert!((6.0..=10.0).contains(&o.center.z));
                }
                other => panic!("not a tree: {other:?}"),
            }
        }
        assert!(
            trunks > 20 && canopies > 5 && canopies < trunks,
            "{trunks} {canopies}"
        );
    }

    #[test]
    fn the_count_follows_the_density() {
        // 0.1 trees/m² over 400 m²: a mean of 40; over 50 seeds the mean count is within
        // a few standard errors (√(40/50) ≈ 0.9) of it, and the clearance thins a little.
        let (s, g) = ends();
        let counts: Vec<usize> = (0..50)
            .map(|seed| {
                PoissonForestConfig {
                    seed,
                    clearance_m: Some(0.0),
                    ..Default::default()
                }
                .generate(0.0, &s, &g, 0.0, 4000)
                .len()
            })
            .collect();
        let mean = counts.iter().sum::<usize>() as f64 / counts.len() as f64;
        assert!((mean - 40.0).abs() < 4.0, "{mean}");
        let spread = counts.iter().max().unwrap() - counts.iter().min().unwrap();
        assert!(spread > 5, "a Poisson count varies: {counts:?}");
        let none = PoissonForestConfig {
            density_per_m2: 0.0,
            ..Default::default()
        };
        assert!(none.generate(0.0, &s, &g, 0.5, 4000).is_empty());
    }

    #[test]
    fn bad_values_name_their_key() {
        let bad = |c: PoissonForestConfig| c.validate().unwrap_err().0;
        let d = PoissonForestConfig::default();
        assert_eq!(
            bad(PoissonForestConfig {
                density_per_m2: -1.0,
                ..d.clone()
            }),
            "world.poisson_forest.density_per_m2"
        );
        assert_eq!(
            bad(PoissonForestConfig {
                area_max: [10.0, -1.0],
                ..d.clone()
            }),
            "world.poisson_forest.area_max"
        );
        assert_eq!(
            bad(PoissonForestConfig {
                trunk_radius_range: [0.0, 1.0],
                ..d.clone()
            }),
            "world.poisson_forest.trunk_radius_range"
        );
        assert_eq!(
            bad(PoissonForestConfig {
                canopy_probability: 1.5,
                ..d.clone()
            }),
            "world.poisson_forest.canopy_probability"
        );
        d.validate().unwrap();
    }
}
