//! `squat sweep --known-ratio`: every flight of a study flown a second time with the whole
//! world known, for the price of not knowing (the benchmark table's arrival ratio).
//!
//! The flown plan is the study's grids with one more grid, the fastest,
//! `planner.sensing_radius_m = [R, inf]` (R the scenario's own radius): grid point `2p` of
//! it is the study's point `p` as the scenario senses it, `2p + 1` the same point with the
//! whole world known. So the CSV holds both flights of each world (the grid's column
//! tells them apart), a shard slices both alike, the flight limit counts both, and
//! `--from` reads them back with the same flags. [`KnownWorld::split`] renumbers the
//! flights as the study's own, so the two flights of one world share a flight index.

use super::*;

/// The key `--known-ratio` sets to `inf` for the known world's flights.
pub const SENSING_RADIUS_KEY: &str = "planner.sensing_radius_m";

/// The key whose value the average speed is divided by (the planner's per-axis speed limit).
pub const SPEED_LIMIT_KEY: &str = "planner.max_velocity_mps";

/// A study flown twice: as the scenario senses, and with the whole world known.
#[derive(Clone, Debug)]
pub struct KnownWorld {
    /// The plan flown: the study's grids, then `planner.sensing_radius_m = [R, inf]`.
    pub flown: StudyPlan,
}

impl KnownWorld {
    /// The flown plan of `plan` on `study`, checked as a plan is (its flights, doubled,
    /// within the flight limit; `inf` accepted by the scenario). Errors name `--known-ratio`.
    pub fn of(study: &StudyScenario, plan: &StudyPlan) -> Result<Self, String> {
        let Some(radius) = study.base.planner.as_ref().map(|p| p.sensing_radius_m) else {
            return Err(format!(
                "--known-ratio: scenario `{}` has no [planner]: nothing is sensed, so there is no known world to compare with",
                study.base.name
            ));
        };
        let sets_radius = plan
            .grids
            .iter()
            .map(|g| (g.key.as_str(), "--grid"))
            .chain(plan.varies.iter().map(|v| (v.key.as_str(), "--vary")))
            .find(|(k, _)| touches(k, SENSING_RADIUS_KEY));
        if let Some((key, flag)) = sets_radius {
            return Err(format!(
                "--known-ratio: {flag} {key} sets the sensing radius, which --known-ratio sets to the scenario's and to inf; set it with --set instead"
            ));
        }
        let mut flown = plan.clone();
        flown.grids.push(Grid {
            key: SENSING_RADIUS_KEY.into(),
            values: vec![
                GridValue {
                    text: format!("{radius:?}"),
                    num: radius.is_finite().then_some(radius),
                },
                GridValue {
                    text: "inf".into(),
                    num: None,
                },
            ],
            spacing: Spacing::List,
        });
        flown
            .check(study)
            .map_err(|e| format!("--known-ratio (the known world's flights added): {e}"))?;
        Ok(Self { flown })
    }

    /// Whether flight `flight` of the flown plan is one of the scenario's own (its grid
    /// point is even; the odd ones are the known world's).
    pub fn is_own_flight(&self, flight: usize) -> bool {
        (flight / self.flown.samples.max(1)).is_multiple_of(2)
    }

    /// Outcomes of the flown plan split into the scenario's flights and the known world's,
    /// each renumbered as the study's own flights (point and flight index of the study's
    /// plan: the flown plan less its last grid), in their order.
    pub fn split(&self, outcomes: &[Outcome]) -> (Vec<Outcome>, Vec<Outcome>) {
        let samples = self.flown.samples.max(1);
        let (mut own, mut known) = (Vec::new(), Vec::new());
        for o in outcomes {
            let point = o.point / 2;
            let renumbered = Outcome {
                flight: point * samples + o.flight % samples,
                point,
                ..o.clone()
            };
            if self.is_own_flight(o.flight) {
                own.push(renumbered);
            } else {
                known.push(renumbered);
            }
        }
        (own, known)
    }
}

/// Whether a `--set` of `key` can change `target` (the key itself or a table above it).
fn touches(key: &str, target: &str) -> bool {
    key == target || target.strip_prefix(key).is_some_and(|r| r.starts_with('.'))
}

/// The planner's speed limit (`planner.max_velocity_mps`) of flight `flight` of `plan`:
/// the base scenario's, unless a grid or a sampled value sets it (that flight's scenario is
/// then built). `None` without a planner, or when the flight's scenario cannot be built.
pub fn planner_speed_limit(study: &StudyScenario, plan: &StudyPlan, flight: usize) -> Option<f64> {
    let varied = plan
        .grids
        .iter()
        .map(|g| g.key.as_str())
        .chain(plan.varies.iter().map(|v| v.key.as_str()))
        .any(|k| touches(k, SPEED_LIMIT_KEY));
    if varied {
        let scenario = study.build(&plan.flight(flight).sets).ok()?;
        scenario.planner.map(|p| p.max_velocity_mps)
    } else {
        study.base.planner.as_ref().map(|p| p.max_velocity_mps)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_that_set_a_target() {
        assert!(touches("planner.sensing_radius_m", SENSING_RADIUS_KEY));
        assert!(touches("planner", SENSING_RADIUS_KEY));
        assert!(!touches("planner.sensing", SENSING_RADIUS_KEY));
        assert!(!touches("planner.sensing_radius_m2", SENSING_RADIUS_KEY));
    }

    #[test]
    fn split_pairs_the_two_flights_of_a_world() {
        let plan = StudyPlan {
            grids: vec![Grid::parse("world.random_forest.seed=[3,4]").unwrap()],
            samples: 2,
            ..StudyPlan::default()
        };
        let mut flown = plan.clone();
        flown
            .grids
            .push(Grid::parse("planner.sensing_radius_m=[5,60]").unwrap());
        let k = KnownWorld { flown };
        assert!(k.is_own_flight(0) && k.is_own_flight(1) && !k.is_own_flight(2));
        // Flown flight f is point f / 2 (2 samples), each point 2p (own) or 2p+1 (known).
        let (own, known) = k.split(&super::super::tests::two_samples_a_point(8));
        let ids = |v: &[Outcome]| v.iter().map(|o| (o.point, o.flight)).collect::<Vec<_>>();
        assert_eq!(ids(&own), [(0, 0), (0, 1), (1, 2), (1, 3)]);
        assert_eq!(ids(&known), ids(&own));
    }
}
