//! One warm replan of benchmark problem A (`scenarios/bench_mpc.toml`): the planner is
//! flown (perfect tracking) for 1 s, then the 11th replan is timed from a clone each time.

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use nalgebra::Vector3;
use squat::dynamics::State;
use squat::planning::MpcPlanner;
use squat::scenario::Scenario;
use squat::trajectory::ReferenceSource;

fn warm_planner() -> (MpcPlanner, f64, State) {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/bench_mpc.toml");
    let sc = Scenario::load(&path, &[]).expect("bench_mpc loads");
    let mut pl = MpcPlanner::new(
        sc.planner.clone().expect("planner"),
        &sc.world(),
        Vector3::from(sc.mission.start),
        Vector3::from(sc.mission.goal),
        sc.vehicle.collision_radius,
    )
    .expect("planner builds");
    let mut state = State::at_rest(Vector3::from(sc.mission.start));
    // Replans at t = 0, 0.1, …, 0.9 s; stop just before the one at 1.0 s.
    for i in 0..10 {
        let r = pl.reference(i as f64 * 0.1, &state);
        state.p = r.p;
        state.v = r.v;
    }
    (pl, 1.0, state)
}

fn bench(c: &mut Criterion) {
    let (pl, t, state) = warm_planner();
    c.bench_function("mpc_warm_replan_bench_a", |b| {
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

criterion_group!(benches, bench);
criterion_main!(benches);
