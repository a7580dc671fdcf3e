//! One replan of the receding-horizon planner on the forest scenario (seed 000's world,
//! 15 steps over 3 s), for both prediction models: `planner.model = "quadrotor"` (full
//! dynamics, SQP) and `"integrator"` (chain of integrators, SCP), at the same instants of
//! the same flight setup. The planner is flown with perfect tracking up to just before a
//! scheduled replan, cloned, and the replan itself is timed.
//!
//! `cargo bench --bench fdmpc`

use std::path::Path;

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use nalgebra::Vector3;
use squat::dynamics::State;
use squat::planning::MpcPlanner;
use squat::scenario::Scenario;
use squat::trajectory::ReferenceSource;

/// The forest planner with `model`, flown with perfect tracking until `t_s` (exclusive),
/// and the state at that time.
fn planner_before(model: &str, t_s: f64) -> (MpcPlanner, State) {
    let sets = vec![format!("planner.model={model}")];
    let s = Scenario::load(Path::new("scenarios/forest.toml"), &sets).expect("forest scenario");
    let world = s.world();
    let vehicle = s.vehicle_params();
    let cfg = s.planner.clone().expect("forest has a planner");
    let start = Vector3::from(s.mission.start);
    let goal = Vector3::from(s.mission.goal);
    let mut pl = MpcPlanner::with_vehicle(cfg, &world, start, goal, &vehicle).expect("planner");
    let mut state = State::at_rest(start);
    let dt = 0.01;
    let mut i = 0u64;
    while (i as f64) * dt < t_s - 1e-9 {
        let r = pl.reference(i as f64 * dt, &state);
        state.p = r.p;
        state.v = r.v;
        i += 1;
    }
    (pl, state)
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("forest_replan");
    g.sample_size(30);
    for model in ["quadrotor", "integrator"] {
        for t in [5.0, 10.0, 15.0] {
            let (pl, state) = planner_before(model, t);
            g.bench_function(format!("{model}_t{t}"), |b| {
                b.iter_batched(
                    || pl.clone(),
                    |mut p| {
                        p.replan(t, &state);
                        p
                    },
                    BatchSize::SmallInput,
                )
            });
        }
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
