//! Replan timing on a shared machine: flies a planner-only closed loop of a scenario
//! (default `scenarios/bench_mpc.toml`), re-solving every warm replan `REPS` times from a
//! clone and keeping the fastest (the least disturbed by other processes).
//!
//! `cargo run --release --example mpc_timing [-- SCENARIO [REPS] [--set KEY=VALUE]…]`, e.g.
//! `-- scenarios/forest.toml 3 --set planner.model=quadrotor` for formulation 2 on the forest.

use std::time::Instant;

use nalgebra::Vector3;
use squat_core::dynamics::State;
use squat_core::scenario::Scenario;
use squat_core::trajectory::ReferenceSource;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut sets = Vec::new();
    let mut pos = Vec::new();
    let mut it = args.iter();
    while let Some(a) = it.next() {
        if a == "--set" {
            sets.push(it.next().expect("--set KEY=VALUE").clone());
        } else {
            pos.push(a.clone());
        }
    }
    let path = pos
        .first()
        .cloned()
        .unwrap_or_else(|| "scenarios/bench_mpc.toml".into());
    let reps: usize = pos
        .get(1)
        .map_or(15, |s| s.parse().expect("REPS is a number"));
    let sc = Scenario::load(std::path::Path::new(&path), &sets).expect("scenario loads");
    let cfg = sc.planner.clone().expect("scenario has a [planner]");
    // The planner a flight of the scenario flies: its vehicle (collision radius, formulation
    // 2's prediction model) and the tube of the disturbances it declares.
    let mut pl = squat_core::sim::planner_for(&sc)
        .expect("planner builds")
        .expect("scenario has a [planner]");
    let mut state = State::at_rest(Vector3::from(sc.mission.start));
    let mut best_ms = Vec::new();
    let mut qps = Vec::new();
    let mut iters = Vec::new();
    let mut k = 0u64;
    while !pl.finished() && k < 2000 {
        let t = k as f64 * cfg.replan_period_s;
        let mut best = f64::INFINITY;
        if k > 0 {
            for _ in 0..reps {
                let mut c = pl.clone();
                let clock = Instant::now();
                c.replan(t, &state);
                best = best.min(clock.elapsed().as_secs_f64() * 1e3);
            }
        }
        let before = pl.qps_per_replan().len();
        let r = pl.reference(t, &state);
        state.p = r.p;
        state.v = r.v;
        if k > 0 && pl.qps_per_replan().len() > before {
            best_ms.push(best);
            qps.push(*pl.qps_per_replan().last().unwrap() as f64);
            iters.push(*pl.stats().unwrap().qp_iterations.last().unwrap() as f64);
        }
        k += 1;
    }
    let q = |v: &[f64], p: f64| {
        let mut s = v.to_vec();
        s.sort_by(f64::total_cmp);
        s[((p * (s.len() - 1) as f64).round() as usize).min(s.len() - 1)]
    };
    println!(
        "{path}: {:?} after {} replans",
        pl.progress(),
        pl.stats().unwrap().replans
    );
    println!(
        "failed replans {} ({:?})",
        pl.stats().unwrap().failed_solves,
        pl.failure_counts()
    );
    if std::env::var_os("MPC_TIMING_VERBOSE").is_some() {
        for (i, ((ms, q), it)) in best_ms.iter().zip(&qps).zip(&iters).enumerate() {
            println!(
                "  replan {:3}: {ms:7.3} ms, {q} QPs, {it} iterations",
                i + 2
            );
        }
    }
    println!(
        "warm replans: {} — best-of-{reps} wall time median {:.3} ms, p90 {:.3} ms, p99 {:.3} ms, max {:.3} ms",
        best_ms.len(),
        q(&best_ms, 0.5),
        q(&best_ms, 0.9),
        q(&best_ms, 0.99),
        q(&best_ms, 1.0)
    );
    println!(
        "QPs per replan median {} (max {}), interior-point iterations per replan median {} (p90 {})",
        q(&qps, 0.5),
        q(&qps, 1.0),
        q(&iters, 0.5),
        q(&iters, 0.9)
    );
    let (reused, built) = pl.qp_counts();
    println!(
        "QPs solved in place (same sparsity as the one before) {reused}, by a new solver {built}"
    );
}
