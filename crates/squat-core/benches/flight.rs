//! Warehouse flight: 30 s at a 1 kHz controller with RK4 (issue target: ≥ 5000× real time),
//! with the full telemetry recorded and summary-only (`Simulation::set_summary_only`, as
//! `squat run` without `--csv`).

use std::path::Path;

use criterion::{Criterion, criterion_group, criterion_main};
use squat_core::scenario::Scenario;
use squat_core::sim::Simulation;

fn warehouse(c: &mut Criterion) {
    let scenario = Scenario::load(
        &Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../")
            .join("scenarios/warehouse.toml"),
        &[],
    )
    .expect("warehouse scenario");
    let mut group = c.benchmark_group("flight");
    group.sample_size(20);
    group.bench_function("warehouse_30s_1kHz_rk4", |b| {
        b.iter(|| {
            let mut sim = Simulation::new(&scenario).expect("sim");
            sim.run_to_end();
            std::hint::black_box(sim.state().p)
        })
    });
    group.bench_function("warehouse_30s_1kHz_rk4_summary_only", |b| {
        b.iter(|| {
            let mut sim = Simulation::new(&scenario).expect("sim");
            sim.set_summary_only(true);
            sim.run_to_end();
            std::hint::black_box(sim.state().p)
        })
    });
    group.finish();
}

criterion_group!(benches, warehouse);
criterion_main!(benches);
