//! Traps the receding-horizon planner must leave whenever a way out exists (issue 25 §1):
//! a pocket resting on the floor, one hanging from the ceiling, a dead-end corridor longer
//! than the sensing range, and a wall across the straight line with the whole map known
//! (the local minimum of the pull towards the goal). Each world is built here; every flight
//! is the full rigid body under the forest's PD controller, planned with both models, and
//! must arrive without touching anything at sensing radii 3, 5, 10, 20 and 60 m (the whole
//! map). A goal walled in ends as "goal unreachable".
//!
//! On the build before issue 25's fix (23eebb6) all four traps were left at 3 and 5 m and
//! none at 20 or 60 m: with that much known, the guidance's intermediate goal lay at the far
//! end of its path (the goal itself) and the vehicle hovered in the trap to the end of the
//! flight (the pockets also held formulation 1 at 10 m).

mod support;

use squat_core::scenario::Scenario;
use squat_core::sim::{StopReason, Summary};

/// Seed 000's vehicle, the forest's controller and planner (its cost, limits and timing),
/// the flight bounds `[lo, hi]`, start, goal, the sensing radius and the obstacles
/// (`[[obstacles]]` tables).
fn world(
    lo: [f64; 3],
    hi: [f64; 3],
    start: [f64; 3],
    goal: [f64; 3],
    sensing_m: f64,
    obstacles: &str,
) -> String {
    format!(
        r#"
name = "Trap test"
description = "A trap built by tests/traps.rs."

[world]
bounds_min = {lo:?}
bounds_max = {hi:?}

{obstacles}

[mission]
start = {start:?}
goal = {goal:?}
goal_tolerance = 0.3

[vehicle]
mass = 2.0
inertia = [0.0125, 0.0125, 0.025]
collision_radius = 0.5
thrust_min = 3.92266
thrust_max = 25.497290
moment_max = [0.382459, 0.382459, 0.382459]
arm_length = 0.2
gravity = 9.80665

[controller]
kind = "pd"
kp = 25.0
kd = 10.0
ki = 15.0
kp_att = 1250.0
kd_att = 50.0
feedforward = true

[planner]
kind = "mpc"
sensing_radius_m = {sensing_m:?}
replan_period_s = 0.2
position_weight = 100.0
snap_weight = 0.0001
max_velocity_mps = 4.0
max_acceleration_mps2 = 3.0
max_vertical_acceleration_mps2 = 2.0
max_jerk_mps3 = 20.0
constraint_margin_m = 0.03
stall_replans = 3
plan_thrust_headroom = 0.05
plan_moment_fraction = 0.75
moment_weight = 2000.0
terminal_yaw_rad = 0.0
sqp_thrust_rate_weight = 50.0
sqp_solver_gap_tolerance = 1e-4
sqp_solver_retry_gap_tolerance = 1e-5
sqp_retry_check_margin_m = 0.005
sqp_stuck_iterations = 4

[sim]
dt = 0.001
controller_rate_hz = 100.0
duration = 90.0
integrator = "rk4"
"#
    )
}

/// A box obstacle `[[obstacles]]` table.
fn block(center: [f64; 3], half: [f64; 3]) -> String {
    format!("[[obstacles]]\nshape = \"box\"\ncenter = {center:?}\nhalf_extents = {half:?}\n\n")
}

/// A cup of five 0.2 m plates between `x0..x1`, `y0..y1`, `z0..z1`, open towards −y
/// (towards the start): back wall, two side walls, bottom and top.
fn cup(x: (f64, f64), y: (f64, f64), z: (f64, f64)) -> String {
    let (cx, cy, cz) = (0.5 * (x.0 + x.1), 0.5 * (y.0 + y.1), 0.5 * (z.0 + z.1));
    let (hx, hy, hz) = (0.5 * (x.1 - x.0), 0.5 * (y.1 - y.0), 0.5 * (z.1 - z.0));
    let t = 0.1;
    [
        block([cx, y.1 - t, cz], [hx, t, hz]),
        block([x.0 + t, cy, cz], [t, hy, hz]),
        block([x.1 - t, cy, cz], [t, hy, hz]),
        block([cx, cy, z.0 + t], [hx, hy, t]),
        block([cx, cy, z.1 - t], [hx, hy, t]),
    ]
    .concat()
}

/// Fly `text` with `planner.model = model` (and `more` overrides) to its end.
fn fly(text: &str, model: &str, more: &[&str]) -> Summary {
    let mut sets = vec![format!("planner.model={model}")];
    sets.extend(more.iter().map(|s| s.to_string()));
    let sc = Scenario::from_toml(text, "trap test", &sets).expect("trap scenario loads");
    support::fly_summary(&sc)
}

/// Sensing radii every trap is flown at, m: more knowledge must never hurt (60 m knows the
/// whole map from the start).
const SENSING_M: [f64; 5] = [3.0, 5.0, 10.0, 20.0, 60.0];

/// Both models arrive at the goal at every sensing radius of `radii_m` without touching
/// anything (clearance measured from the vehicle's sphere to the true surfaces, every step).
fn assert_arrives(name: &str, text: &str, radii_m: &[f64]) {
    use rayon::prelude::*;
    let flights: Vec<(f64, &str)> = radii_m
        .iter()
        .flat_map(|&r| ["integrator", "quadrotor"].map(|m| (r, m)))
        .collect();
    let failures: Vec<String> = flights
        .into_par_iter()
        .filter_map(|(r, model)| {
            let set = format!("planner.sensing_radius_m={r}");
            let s = fly(text, model, &[&set]);
            let ok = s.reached_goal
                && !s.collided
                && !s.diverged
                && s.min_clearance_m > 0.0
                && s.stop_reason == StopReason::Completed;
            (!ok).then(|| format!("{name}, {model}, sensing {r} m:\n{}", s.human()))
        })
        .collect();
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// A pocket 4 m deep from the floor (`on_floor`) or hanging from the ceiling of an 8 m
/// room, straight between start and goal, both 1.2 m from that floor or ceiling: the
/// vehicle flies into its mouth and must back out, then over (under) or around it.
fn pocket(on_floor: bool) -> String {
    let (z, cup_z) = if on_floor {
        (1.2, (0.0, 4.0))
    } else {
        (6.8, (4.0, 8.0))
    };
    world(
        [-6.0, -4.0, 0.0],
        [16.0, 24.0, 8.0],
        [5.0, 0.0, z],
        [5.0, 18.0, z],
        5.0,
        &cup((1.5, 8.5), (3.0, 8.0), cup_z),
    )
}

/// A corridor from floor to ceiling, 3 m wide and 12 m long (more than twice the sensing
/// range), closed at its far end; the start is in its mouth and the goal beyond its end.
fn dead_end_corridor() -> String {
    let walls = [
        block([3.4, 7.0, 4.0], [0.2, 6.0, 4.0]),
        block([6.6, 7.0, 4.0], [0.2, 6.0, 4.0]),
        block([5.0, 13.2, 4.0], [1.8, 0.2, 4.0]),
    ]
    .concat();
    world(
        [-6.0, -4.0, 0.0],
        [16.0, 24.0, 8.0],
        [5.0, 1.5, 4.0],
        [5.0, 20.0, 4.0],
        5.0,
        &walls,
    )
}

/// A 10 m high room whose `obstacles` are all known from the start (60 m sensing), start
/// and goal 18 m apart at 5 m.
fn known_room(obstacles: &str) -> String {
    world(
        [-6.0, -4.0, 0.0],
        [16.0, 24.0, 10.0],
        [5.0, 0.0, 5.0],
        [5.0, 18.0, 5.0],
        60.0,
        obstacles,
    )
}

/// A wall 9 m wide across the straight line, the whole map known from the start: the pull
/// towards the goal holds the plans against its middle.
fn known_wall() -> String {
    known_room(&block([5.0, 8.0, 5.0], [4.5, 0.2, 5.0]))
}

#[test]
fn a_floor_pocket_is_left() {
    assert_arrives("floor pocket", &pocket(true), &SENSING_M);
}

#[test]
fn a_ceiling_pocket_is_left() {
    assert_arrives("ceiling pocket", &pocket(false), &SENSING_M);
}

#[test]
fn a_dead_end_corridor_is_backed_out_of() {
    assert_arrives("dead-end corridor", &dead_end_corridor(), &SENSING_M);
}

#[test]
fn a_known_wall_is_flown_around() {
    assert_arrives("known wall", &known_wall(), &SENSING_M);
}

#[test]
fn a_walled_in_goal_ends_as_goal_unreachable() {
    // The goal inside a closed box, the whole map known: the planner flies until it stalls
    // at the box, finds no path and brings the vehicle to rest.
    let box_walls = [
        block([5.0, 16.0, 5.0], [2.2, 0.2, 2.2]),
        block([5.0, 20.0, 5.0], [2.2, 0.2, 2.2]),
        block([3.0, 18.0, 5.0], [0.2, 2.2, 2.2]),
        block([7.0, 18.0, 5.0], [0.2, 2.2, 2.2]),
        block([5.0, 18.0, 3.0], [2.2, 2.2, 0.2]),
        block([5.0, 18.0, 7.0], [2.2, 2.2, 0.2]),
    ]
    .concat();
    let text = known_room(&box_walls);
    for model in ["integrator", "quadrotor"] {
        let s = fly(&text, model, &[]);
        assert!(
            !s.reached_goal
                && !s.collided
                && s.min_clearance_m > 0.0
                && s.stop_reason == StopReason::GoalUnreachable
                && s.sim_time_s < 60.0,
            "{model}:\n{}",
            s.human()
        );
        let why = s
            .planner
            .as_ref()
            .and_then(|p| p.planner_stop_reason.clone());
        assert!(why.is_some_and(|w| w.contains("no path")), "{model}");
    }
}

/// A Poisson forest (`[world.poisson_forest]`) of `density` trees per m² over 10 × 30 m,
/// half of them with canopies, between a start and a goal 36 m apart at 2 m.
fn poisson_forest(density: f64, seed: u64) -> String {
    world(
        [-5.0, -5.0, 0.0],
        [15.0, 41.0, 12.0],
        [5.0, 0.0, 2.0],
        [5.0, 36.0, 2.0],
        5.0,
        &format!(
            "[world.poisson_forest]\ndensity_per_m2 = {density:?}\nseed = {seed}\n\
             area_min = [0.0, 3.0]\narea_max = [10.0, 33.0]\ncanopy_probability = 0.5\n"
        ),
    )
}

#[test]
fn a_poisson_forest_is_seeded_flown_and_bounded() {
    let load = |text: &str, sets: &[&str]| {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        Scenario::from_toml(text, "poisson test", &sets)
    };
    let text = poisson_forest(0.08, 7);
    let sc = load(&text, &[]).expect("loads");
    let w = sc.world();
    // 0.08 × 300 m²: 24 trees on average, each a trunk and maybe a canopy.
    assert!(
        w.obstacles.len() > 10 && w.obstacles.len() < 80,
        "{}",
        w.obstacles.len()
    );
    assert_eq!(w.obstacles, load(&text, &[]).unwrap().world().obstacles);
    let other = load(&text, &["world.poisson_forest.seed=8"]).unwrap();
    assert_ne!(w.obstacles, other.world().obstacles);
    // Flown at 5 m and with the whole forest known, both models arrive untouched.
    assert_arrives("Poisson forest", &text, &[5.0, 60.0]);
    // Bad values and too many trees are refused, naming the key.
    for (set, key) in [
        (
            "world.poisson_forest.density_per_m2=-0.1",
            "world.poisson_forest.density_per_m2",
        ),
        (
            "world.poisson_forest.density_per_m2=4.0",
            "world.poisson_forest.density_per_m2",
        ),
        (
            "world.poisson_forest.canopy_probability=2",
            "world.poisson_forest.canopy_probability",
        ),
        (
            "world.poisson_forest.trunk_height_range=[3.0, 1.0]",
            "world.poisson_forest.trunk_height_range",
        ),
    ] {
        let e = load(&text, &[set]).expect_err(set).to_string();
        assert!(e.contains(key), "{set}: {e}");
    }
    let e = load(&text, &["world.poisson_forest.density_per_m2=4.0"])
        .unwrap_err()
        .to_string();
    assert!(e.contains("expected Poisson-forest trees"), "{e}");
}

/// Seeded pockets (`[world.pockets]`), the benchmark's world (`benchmarks/pockets.toml`):
/// four cups resting on the floor or hanging from the ceiling of an 8 m hall, open towards
/// the start, tall enough that the straight line at 4 m runs into their mouths.
fn pockets(seed: u64) -> String {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../benchmarks/pockets.toml"
    ))
    .expect("benchmarks/pockets.toml");
    // Fails loudly, not by flying seed 0, if the file stops writing its seed this way.
    assert!(
        text.contains("seed = 0"),
        "benchmarks/pockets.toml: no `seed = 0`"
    );
    text.replace("seed = 0", &format!("seed = {seed}"))
}

/// README's "where the density stops having a way": the Poisson benchmark world
/// (`benchmarks/poisson.toml`) still has a way for its 0.5 m collision radius at the
/// densest density tried, 1.2 trees/m² (seeds 0–3 here; README's claim covers 0–19).
#[test]
fn the_densest_poisson_benchmark_world_still_has_a_way() {
    use squat_core::planning::way::{Way, way_through};
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../benchmarks/poisson.toml"
    ))
    .expect("benchmarks/poisson.toml");
    for seed in 0..4 {
        let sets = vec![
            "world.poisson_forest.density_per_m2=1.2".to_string(),
            format!("world.poisson_forest.seed={seed}"),
        ];
        let s = Scenario::from_toml(&text, "poisson", &sets).expect("loads");
        let (a, b) = (s.mission.start.into(), s.mission.goal.into());
        let way = way_through(&s.world(), &a, &b, s.vehicle.collision_radius, 0.5);
        assert_eq!(way, Way::Found, "seed {seed}");
    }
}

#[test]
fn generated_pockets_are_seeded_bounded_and_left() {
    let load = |text: &str, sets: &[&str]| {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        Scenario::from_toml(text, "pockets test", &sets)
    };
    let text = pockets(1);
    let w = load(&text, &[]).expect("loads").world();
    // Five plates a pocket, each resting on the floor (z 0) or against the ceiling (8 m).
    assert!(!w.obstacles.is_empty() && w.obstacles.len() % 5 == 0);
    for cup in w.obstacles.chunks(5) {
        let (lo, hi) = cup
            .iter()
            .map(|o| o.aabb())
            .reduce(|(a, b), (c, d)| (a.inf(&c), b.sup(&d)))
            .unwrap();
        assert!(
            lo.z.abs() < 1e-12 || (hi.z - 8.0).abs() < 1e-12,
            "{lo} {hi}"
        );
    }
    let other = load(&text, &["world.pockets.seed=2"]).unwrap().world();
    assert_ne!(w.obstacles, other.obstacles);
    assert_arrives("pockets seed 1", &text, &SENSING_M);
    let e = load(&text, &["world.pockets.count=201"])
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("world.pockets.count") && e.contains("pockets"),
        "{e}"
    );
    let e = load(&text, &["world.pockets.height_range=[0.3, 1.0]"])
        .unwrap_err()
        .to_string();
    assert!(e.contains("world.pockets.height_range"), "{e}");
}
