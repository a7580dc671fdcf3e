//! Warm replans of benchmark problem A (`scenarios/bench_mpc.toml`), planner only (perfect
//! tracking): single replans at t = 1.0 s (among the cylinders) and t = 3.0 s (past them),
//! each timed from a clone of the planner flown up to just before it, and the whole
//! closed loop (cold start and every warm replan until the goal).

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use nalgebra::Vector3;
use squat_core::dynamics::State;
use squat_core::planning::{MpcPlanner, fly_planner_only};
use squat_core::scenario::Scenario;
use squat_core::trajectory::ReferenceSource;

fn fresh() -> MpcPlanner {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/bench_mpc.toml");
    let sc = Scenario::load(&path, &[]).expect("bench_mpc loads");
    MpcPlanner::new(
        sc.planner.clone().expect("planner"),
        &sc.world(),
        Vector3::from(sc.mission.start),
        Vector3::from(sc.mission.goal),
        sc.vehicle.collision_radius,
    )
    .expect("planner builds")
}

/// The planner flown through the replans before `replans` (at t = 0, 0.1, …).
fn warm(replans: usize) -> (MpcPlanner, f64, State) {
    let mut pl = fresh();
    let mut state = State::at_rest(pl.plan_at(0.0).start_position());
    for i in 0..replans {
        let r = pl.reference(i as f64 * 0.1, &state);
        state.p = r.p;
        state.v = r.v;
    }
    (pl, replans as f64 * 0.1, state)
}

fn bench(c: &mut Criterion) {
    for k in [10, 30] {
        let (pl, t, state) = warm(k);
        c.bench_function(&format!("mpc_warm_replan_{}", k + 1), |b| {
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
    c.bench_function("mpc_closed_loop_52_replans", |b| {
        b.iter_batched(
            fresh,
            |mut p| {
                let f = fly_planner_only(&mut p, 0.1, 12.0);
                assert!(f.finished_s.is_some());
                p
            },
            BatchSize::SmallInput,
        )
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
