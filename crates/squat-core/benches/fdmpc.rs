//! One replan of the receding-horizon planner on the forest scenario (seed 000's world,
//! 15 steps over 3 s), for both prediction models: `planner.model = "quadrotor"` (full
//! dynamics, SQP) and `"integrator"` (chain of integrators, SCP), at the same instants of
//! the same flight setup. The planner is flown with perfect tracking up to just before a
//! scheduled replan, cloned, and the replan itself is timed.
//!
//! Before criterion runs, every replan of whole planner-only flights (perfect tracking) over
//! forest seeds 0–9 and the city is timed for both models: wall time (median, p90), and the
//! mean on-CPU time of the thread (Linux `/proc/thread-self/schedstat`, which may advance in
//! scheduler ticks, hence only its mean is meaningful per replan; on a shared machine wall
//! time also counts the time other processes held the core), with the SQP/SCP iterations
//! (QPs), interior-point iterations per replan and the QPs clarabel solved in place (same
//! sparsity as the QP before them). `FDMPC_SKIP_FLIGHTS=1` skips it.
//!
//! `cargo bench --bench fdmpc`

use std::path::Path;

use criterion::{BatchSize, Criterion, criterion_group};
use nalgebra::Vector3;
use squat_core::dynamics::State;
use squat_core::planning::MpcPlanner;
use squat_core::scenario::Scenario;
use squat_core::sim::planner_for;
use squat_core::trajectory::ReferenceSource;

/// The forest planner with `model`, flown with perfect tracking until `t_s` (exclusive),
/// and the state at that time.
fn planner_before(model: &str, t_s: f64) -> (MpcPlanner, State) {
    let sets = vec![format!("planner.model={model}")];
    let s = Scenario::load(
        &Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../")
            .join("scenarios/forest.toml"),
        &sets,
    )
    .expect("forest scenario");
    let start = Vector3::from(s.mission.start);
    let mut pl = planner_for(&s)
        .expect("planner")
        .expect("forest has a planner");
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
        for t in [4.0, 8.0, 12.0] {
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

/// On-CPU time of this thread, ns (Linux only).
fn thread_cpu_ns() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    s.split_whitespace().next()?.parse().ok()
}

fn percentile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    if v.is_empty() {
        return f64::NAN;
    }
    v[((v.len() - 1) as f64 * q).round() as usize]
}

/// Every replan of planner-only flights over forest seeds 0–9 and the city.
fn flight_stats(model: &str) {
    let mut wall = Vec::new();
    let mut forest_wall = Vec::new();
    let mut first = Vec::new();
    let mut cpu = Vec::new();
    let mut qps = Vec::new();
    let mut ipm = Vec::new();
    let (mut in_place, mut built) = (0, 0);
    let mut runs: Vec<(&str, Vec<String>)> = (0..10)
        .map(|s| ("forest", vec![format!("world.random_forest.seed={s}")]))
        .collect();
    runs.push(("city", vec![]));
    for (name, mut sets) in runs {
        sets.push(format!("planner.model={model}"));
        let s = Scenario::load(
            &Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("../../")
                .join(format!("scenarios/{name}.toml")),
            &sets,
        )
        .expect("scenario");
        let mut pl = planner_for(&s).expect("planner").expect("a [planner]");
        let mut state = State::at_rest(Vector3::from(s.mission.start));
        let dt = 0.01;
        let mut planned = 0;
        for i in 0..9000u64 {
            let t = i as f64 * dt;
            let replans = !pl.finished() && t + 1e-9 >= pl.next_replan_s();
            let (c0, w0) = (thread_cpu_ns(), std::time::Instant::now());
            let r = pl.reference(t, &state);
            if replans {
                let ms = w0.elapsed().as_secs_f64() * 1e3;
                planned += 1;
                // The first plan of a flight is a cold start with its own iteration budget
                // (`sqp_first_iterations`): kept apart from the warm replans.
                if planned == 1 {
                    first.push(ms);
                } else {
                    wall.push(ms);
                    if name == "forest" {
                        forest_wall.push(ms);
                    }
                    if let (Some(a), Some(b)) = (c0, thread_cpu_ns()) {
                        cpu.push((b - a) as f64 * 1e-6);
                    }
                }
            }
            state.p = r.p;
            state.v = r.v;
            if pl.finished() {
                break;
            }
        }
        let (a, b) = pl.qp_counts();
        in_place += a;
        built += b;
        qps.extend(pl.qps_per_replan().iter().map(|&q| q as f64));
        ipm.extend(
            pl.stats()
                .expect("stats")
                .qp_iterations
                .iter()
                .map(|&q| q as f64),
        );
    }
    let cpu_mean = cpu.iter().sum::<f64>() / cpu.len().max(1) as f64;
    println!(
        "{model:>10}: {} warm replans; wall median {:.2} ms p90 {:.2} ms p99 {:.2} ms (forest only: median {:.2} ms p99 {:.2} ms); first plans median {:.2} ms max {:.2} ms; on-CPU mean {cpu_mean:.2} ms; QPs per replan median {} max {}; IPM iterations per replan median {}; QPs solved in place {in_place} of {}",
        wall.len(),
        percentile(&mut wall, 0.5),
        percentile(&mut wall, 0.9),
        percentile(&mut wall, 0.99),
        percentile(&mut forest_wall, 0.5),
        percentile(&mut forest_wall, 0.99),
        percentile(&mut first, 0.5),
        percentile(&mut first, 1.0),
        percentile(&mut qps, 0.5),
        percentile(&mut qps, 1.0),
        percentile(&mut ipm, 0.5),
        in_place + built,
    );
}

criterion_group!(benches, bench);

fn main() {
    if std::env::var("FDMPC_SKIP_FLIGHTS").is_err() && !std::env::args().any(|a| a == "--list") {
        println!("replans of planner-only flights, forest seeds 0-9 and city:");
        for model in ["quadrotor", "integrator"] {
            flight_stats(model);
        }
    }
    benches();
    Criterion::default().configure_from_args().final_summary();
}
