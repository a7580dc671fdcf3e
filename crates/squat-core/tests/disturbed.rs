//! The planner under the disturbances a scenario declares: formulation 2's plans
//! (`planner.model = "quadrotor"`) keep the whole tracking tube, and formulation 1 leaves a
//! start where the tube's limits leave little room.

mod support;

use nalgebra::Vector3;
use squat_core::planning::*;
use squat_core::scenario::Scenario;
use squat_core::sim::{planner_for, tube_for};

/// The forest with the `--set` lines `sets`.
fn load(sets: &[&str]) -> Scenario {
    support::load("forest", sets)
}

#[test]
fn plans_riding_the_keep_out_keep_the_whole_tube() {
    // Forest seed 14 in wind: the plans pass a trunk with the tube's keep-out active for
    // over a second. A start whose clearance was under the tube plus two margins used to
    // shrink the keep-out of the whole new plan, and the next start (on that plan) was closer
    // again: the keep-out ratcheted down to the bare collision radius and the vehicle, 6 mm
    // off its reference, touched the trunk by 4 mm.
    let sc = load(&[
        "world.random_forest.seed=14",
        "planner.model=quadrotor",
        "sim.wind=[1.0, 0.0, 0.0]",
        "sim.gust=[0.5, 0.5, 0.2]",
    ]);
    let vehicle = sc.vehicle_params();
    let tube = tube_for(&sc, &vehicle)
        .unwrap()
        .expect("wind declares a tube");
    let world = sc.world();
    let mut pl = planner_for(&sc).unwrap().unwrap();
    let flight = fly_planner_only(&mut pl, 0.01, 40.0);
    assert_eq!(flight.progress, Progress::Reached);
    let r = vehicle.collision_radius_m;
    let (worst_t, worst) = flight
        .samples
        .iter()
        .map(|(t, s)| (*t, world.nearest(&s.p).0 - r))
        .fold((0.0, f64::INFINITY), |a, b| if b.1 < a.1 { b } else { a });
    assert!(
        worst >= tube.radius_m - 2e-3,
        "the reference comes {worst:.4} m from the trunks at {worst_t:.2} s (tube {:.4} m); {} replans shrank the keep-out",
        tube.radius_m,
        pl.tube_shrunk_replans()
    );
}

#[test]
fn wind_flights_clip_no_command_with_the_thrust_rate_cost() {
    // In wind the position loop's correction (its integral holds ~0.5 m/s² against the
    // 1 N wind) tilts a small thrust more than a large one, so a plan whose thrust jumped
    // between steps (or from the input flown to a new plan's first) turned the desired
    // attitude at once and the attitude loop clipped the moment. Forest seeds 0–19 in
    // wind: all 20 flights saturated for 0.03–0.6 % of their steps without the cost, none
    // with `sqp_thrust_rate_weight = 50` (forest.toml).
    for seed in [3u64, 10, 11] {
        let fly = |weight: &str| {
            let sc = load(&[
                &format!("world.random_forest.seed={seed}"),
                "planner.model=quadrotor",
                "sim.wind=[1.0, 0.0, 0.0]",
                "sim.gust=[0.5, 0.5, 0.2]",
                &format!("planner.sqp_thrust_rate_weight={weight}"),
            ]);
            support::fly_summary(&sc)
        };
        let with = fly("50.0");
        assert!(
            with.reached_goal && !with.collided && with.saturated_fraction == 0.0,
            "seed {seed}: {}",
            with.human()
        );
        let without = fly("0.0");
        assert!(
            without.saturated_fraction > 0.0,
            "seed {seed} saturated without the cost too: {}",
            without.human()
        );
    }
}

#[test]
fn plans_riding_the_floor_bound_keep_flying() {
    // Forest seeds 6 and 56 under both disturbances: the plans dived to the floor bound
    // (shrunk by the 0.19 m tube) and the vehicle then hovered there, every replan
    // accepted and none moving, until the flight timed out. The SQP imposed the bound rows
    // exactly on the bound the dense check tests (a step riding the linearised row can sag
    // below it in the rollout); they are now imposed 2 cm inside, as the sensing ball is,
    // and both flights reach the goal.
    // Clearance floors about a fifth of what the flights keep (0.058 m and 0.222 m
    // measured when these floors were set), so a regression that eats the margin fails.
    for (seed, floor_m) in [(6u64, 0.01), (56, 0.04)] {
        let sc = load(&[
            &format!("world.random_forest.seed={seed}"),
            "planner.model=quadrotor",
            "sim.model_error=0.1",
            "sim.wind=[1.0, 0.0, 0.0]",
            "sim.gust=[0.5, 0.5, 0.2]",
        ]);
        let s = support::fly_summary(&sc);
        assert!(
            s.reached_goal && !s.collided && s.min_clearance_m > floor_m,
            "seed {seed}: {}",
            s.human()
        );
    }
}

#[test]
fn formulation_1_leaves_a_start_whose_guidance_path_dives_under_an_obstacle() {
    // Forest seed 61 with model error 0.1: the guidance path dives 1.75 m under an
    // ellipsoid right after the start, and the tube leaves formulation 1 only 0.56 m/s² of
    // vertical acceleration. The first plan's guess moved along the path at half the speed
    // limit, so the first QP's cuts (tangent planes of the ellipsoid above, linearised at
    // the guess's knots) asked for a descent no plan within that limit can make from rest:
    // every first-plan QP was infeasible (from that guess and from the hold, in turn) and
    // the vehicle never left its start, 1.3 m from any obstacle (16 infeasible solves in 3
    // s here). A third turn now starts from a guess paced within the axis limits.
    for sets in [
        &["sim.model_error=0.1"][..],
        &["sim.wind=[1.0, 0.0, 0.0]", "sim.gust=[0.5, 0.5, 0.2]"][..],
    ] {
        let mut all = vec!["world.random_forest.seed=61"];
        all.extend_from_slice(sets);
        let sc = load(&all);
        let vehicle = sc.vehicle_params();
        assert!(
            tube_for(&sc, &vehicle).unwrap().is_some(),
            "a disturbance declares a tube"
        );
        let world = sc.world();
        let start = Vector3::from(sc.mission.start);
        let mut pl = planner_for(&sc).unwrap().unwrap();
        let flight = fly_planner_only(&mut pl, 0.01, 3.0);
        let failures = pl.failure_counts();
        let moved = (flight.samples.last().unwrap().1.p - start).norm();
        assert!(
            failures.infeasible <= 2 && moved > 1.0,
            "{sets:?}: {} infeasible first plans, moved {moved:.3} m in 3 s",
            failures.infeasible
        );
        let r = vehicle.collision_radius_m;
        let worst = flight
            .samples
            .iter()
            .map(|(_, s)| world.nearest(&s.p).0 - r)
            .fold(f64::INFINITY, f64::min);
        // (Formulation 1 may keep less than the whole tube while riding on its keep-out.)
        assert!(
            worst > 0.0,
            "{sets:?}: the reference comes {worst:.4} m from the obstacles"
        );
    }
}

#[test]
fn formulation_2_guidance_paths_are_ways_its_plans_can_fly() {
    // Model error 0.1 (a 0.16 m tube), formulation 2. Seed 92 hovered for good in front of
    // a guidance path whose cells kept the keep-out but not the constraint margin the plans
    // also keep (the guidance grid now grows by both; with the keep-out alone it still
    // hovers). Seed 88 flew into a pocket through a gap its plans could pass but which the
    // keep-out-grown grid (conservative twice over) sealed, and stopped with "guidance
    // search exhausted"; the grid grown by the collision radius alone now finds the way out.
    // Clearance floors about a fifth of what the flights keep (0.180 m and 0.161 m).
    for (seed, floor_m) in [(92u64, 0.03), (88, 0.03)] {
        let sc = load(&[
            &format!("world.random_forest.seed={seed}"),
            "planner.model=quadrotor",
            "sim.model_error=0.1",
        ]);
        let s = support::fly_summary(&sc);
        let tube_m = s.planner.as_ref().map_or(0.0, |p| p.tube_radius_m);
        assert!(
            s.reached_goal
                && !s.collided
                && s.min_clearance_m > floor_m
                && s.max_position_error_m <= tube_m,
            "seed {seed}: {}",
            s.human()
        );
    }
}

/// With sensors (BMI088-class IMU noise, 100 Hz motion capture with 2 mm noise), 10 ms of
/// latency and the declared model error, wind and gusts, the forest still keeps 0
/// collisions: the tube includes the estimator's error (both models, seeds 0–3).
#[test]
fn forest_with_sensors_and_latency_keeps_clear() {
    for seed in 0..4 {
        for model in ["integrator", "quadrotor"] {
            let seed_set = format!("world.random_forest.seed={seed}");
            let model_set = format!("planner.model={model}");
            let sc = load(&[
                &seed_set,
                &model_set,
                "sensors.position_noise_m=0.002",
                "sensors.attitude_noise_rad=0.005",
                "sensors.gyro_noise_density=2.44e-4",
                "sensors.accel_noise_density=1.72e-3",
                "sensors.latency_s=0.01",
                "sim.model_error=0.05",
                "sim.wind=[0.5, 0.0, 0.0]",
                "sim.gust=[0.2, 0.2, 0.1]",
            ]);
            let vehicle = sc.vehicle_params();
            let tube = tube_for(&sc, &vehicle).unwrap().expect("a tube");
            let without = tube_for(
                &load(&[
                    &seed_set,
                    &model_set,
                    "sim.model_error=0.05",
                    "sim.wind=[0.5, 0.0, 0.0]",
                    "sim.gust=[0.2, 0.2, 0.1]",
                ]),
                &vehicle,
            )
            .unwrap()
            .unwrap();
            assert!(
                tube.radius_m > without.radius_m,
                "the estimator widens the tube"
            );
            let s = support::fly_summary(&sc);
            assert!(
                !s.collided && s.reached_goal,
                "seed {seed} {model}: collided {} goal {} clearance {:.4} m",
                s.collided,
                s.reached_goal,
                s.min_clearance_m
            );
            let real = s.real.expect("real-vehicle figures");
            assert!(real.estimator_rms_position_error_m < 5e-3, "{real:?}");
        }
    }
}
