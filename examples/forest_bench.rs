//! Fly forest worlds in batch and report the planner benchmark table.
//!
//! ```sh
//! nice cargo run --release --example forest_bench -- --seeds 0..100
//! nice cargo run --release --example forest_bench -- --seeds 0..100 --set sim.model_error=0.1
//! nice cargo run --release --example forest_bench -- --seeds 0..20 --model quadrotor \
//!     --set 'sim.wind=[1,0,0]' --set 'sim.gust=[0.5,0.5,0.2]' --csv flights.csv
//! ```
//!
//! Each flight is `squat run SCENARIO --set world.random_forest.seed=S --set
//! planner.model=M [--set ...]` (the scenario defaults to the built-in `forest`); flights
//! run in parallel (rayon, `--threads`), each one deterministic. Per model it prints:
//! success (reached the goal), collisions (sphere clearance < 0 at some step), the smallest
//! clearance, arrival time (first within 0.5 m of the goal) median / p90, average speed
//! (path to arrival ÷ arrival time) median / min, solve time median / p99 over every replan,
//! failed solves, saturated flights, largest tracking error and the tube radius.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use rayon::prelude::*;
use squat::scenario::Scenario;
use squat::sim::{Simulation, summary_quantile as quantile};

#[derive(Parser)]
#[command(about = "Fly forest seeds in batch and report success, clearance, speed and solve time")]
struct Args {
    /// Scenario (file or built-in name).
    #[arg(long, default_value = "forest")]
    scenario: PathBuf,
    /// Seeds as `A..B` (B excluded), at most 1000 flights per model.
    #[arg(long, default_value = "0..20")]
    seeds: String,
    /// `integrator`, `quadrotor` or `both`.
    #[arg(long, default_value = "both")]
    model: String,
    /// Extra overrides, applied after the seed and the model.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    sets: Vec<String>,
    /// Worker threads (1–64).
    #[arg(long, default_value_t = 2)]
    threads: usize,
    /// Write one line per flight as CSV.
    #[arg(long)]
    csv: Option<PathBuf>,
}

struct Flight {
    model: String,
    seed: u64,
    reached: bool,
    collided: bool,
    min_clearance_m: f64,
    arrival_s: Option<f64>,
    avg_speed_mps: Option<f64>,
    max_speed_mps: f64,
    saturated_fraction: f64,
    max_error_m: f64,
    failed_solves: usize,
    solve_ms: Vec<f64>,
    tube_m: f64,
}

fn fly(args: &Args, model: &str, seed: u64) -> Result<Flight, String> {
    let mut sets = vec![
        format!("world.random_forest.seed={seed}"),
        format!("planner.model={model}"),
    ];
    sets.extend(args.sets.iter().cloned());
    let sc = Scenario::load(&args.scenario, &sets).map_err(|e| e.to_string())?;
    let mut sim = Simulation::new(&sc).map_err(|e| e.to_string())?;
    sim.set_recording(false);
    sim.run_to_end();
    let s = sim.summary(0.0);
    let st = sim.planner_stats().unwrap_or_default();
    Ok(Flight {
        model: model.to_string(),
        seed,
        reached: s.reached_goal,
        collided: s.collided,
        min_clearance_m: s.min_clearance_m,
        arrival_s: s.arrival_time_s,
        avg_speed_mps: s.average_speed_mps,
        max_speed_mps: s.max_speed_mps,
        saturated_fraction: s.saturated_fraction,
        max_error_m: s.max_position_error_m,
        failed_solves: st.failed_solves,
        solve_ms: st.solve_ms,
        tube_m: st.tube_radius_m,
    })
}

fn parse_seeds(s: &str) -> Result<(u64, u64), String> {
    let (a, b) = s
        .split_once("..")
        .ok_or_else(|| format!("--seeds must be A..B (got {s:?})"))?;
    let a: u64 = a
        .trim()
        .parse()
        .map_err(|_| format!("--seeds: bad start {a:?}"))?;
    let b: u64 = b
        .trim()
        .parse()
        .map_err(|_| format!("--seeds: bad end {b:?}"))?;
    if b <= a || b - a > 1000 {
        return Err(format!("--seeds {s}: need A < B and at most 1000 seeds"));
    }
    Ok((a, b))
}

fn main() -> ExitCode {
    let args = Args::parse();
    let (a, b) = match parse_seeds(&args.seeds) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    let models: Vec<&str> = match args.model.as_str() {
        "both" => vec!["integrator", "quadrotor"],
        "integrator" => vec!["integrator"],
        "quadrotor" => vec!["quadrotor"],
        m => {
            eprintln!("error: --model must be integrator, quadrotor or both (got {m:?})");
            return ExitCode::from(2);
        }
    };
    if !(1..=64).contains(&args.threads) {
        eprintln!("error: --threads must be 1–64");
        return ExitCode::from(2);
    }
    // Check the scenario and overrides once before any work.
    if let Err(e) = fly_check(&args, models[0], a) {
        eprintln!("error: {e}");
        return ExitCode::from(2);
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(args.threads)
        .build()
        .expect("thread pool");
    let jobs: Vec<(&str, u64)> = models
        .iter()
        .flat_map(|m| (a..b).map(move |s| (*m, s)))
        .collect();
    let clock = std::time::Instant::now();
    let flights: Vec<Result<Flight, String>> =
        pool.install(|| jobs.par_iter().map(|&(m, s)| fly(&args, m, s)).collect());
    let mut ok = Vec::new();
    for (f, (m, s)) in flights.into_iter().zip(&jobs) {
        match f {
            Ok(f) => ok.push(f),
            Err(e) => {
                eprintln!("error: {m} seed {s}: {e}");
                return ExitCode::from(1);
            }
        }
    }
    println!(
        "{} flights in {:.1} s wall; overrides: {}",
        ok.len(),
        clock.elapsed().as_secs_f64(),
        if args.sets.is_empty() {
            "none".to_string()
        } else {
            args.sets.join(" ")
        }
    );
    println!(
        "| model | success | collisions | min clearance | arrival median / p90 | avg speed median (min) | solve median / p99 | failed solves | saturated flights | max tracking error | tube |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    for m in &models {
        let fs: Vec<&Flight> = ok.iter().filter(|f| f.model == *m).collect();
        let n = fs.len();
        let reached = fs.iter().filter(|f| f.reached).count();
        let coll = fs.iter().filter(|f| f.collided).count();
        let minc = fs
            .iter()
            .map(|f| f.min_clearance_m)
            .fold(f64::INFINITY, f64::min);
        let arr: Vec<f64> = fs.iter().filter_map(|f| f.arrival_s).collect();
        let spd: Vec<f64> = fs.iter().filter_map(|f| f.avg_speed_mps).collect();
        let solve: Vec<f64> = fs.iter().flat_map(|f| f.solve_ms.iter().copied()).collect();
        let failed: usize = fs.iter().map(|f| f.failed_solves).sum();
        let sat = fs.iter().filter(|f| f.saturated_fraction > 0.0).count();
        let err = fs.iter().map(|f| f.max_error_m).fold(0.0, f64::max);
        let tube = fs.iter().map(|f| f.tube_m).fold(0.0, f64::max);
        let med = quantile(&arr, 0.5);
        println!(
            "| {m} | {reached}/{n} | {coll} | {minc:.3} m | {med:.1} / {:.1} s ({:.2}×) | {:.2} ({:.2}) m/s | {:.2} / {:.2} ms | {failed} | {sat} | {err:.3} m | {tube:.3} m |",
            quantile(&arr, 0.9),
            if med > 0.0 {
                quantile(&arr, 0.9) / med
            } else {
                0.0
            },
            quantile(&spd, 0.5),
            spd.iter().copied().fold(f64::INFINITY, f64::min),
            quantile(&solve, 0.5),
            quantile(&solve, 0.99),
        );
    }
    let bad: Vec<String> = ok
        .iter()
        .filter(|f| !f.reached || f.collided)
        .map(|f| {
            format!(
                "{} {} (reached {}, clearance {:.3})",
                f.model, f.seed, f.reached, f.min_clearance_m
            )
        })
        .collect();
    if !bad.is_empty() {
        println!("not reached or collided: {}", bad.join(", "));
    }
    if let Some(path) = &args.csv {
        let mut out = String::from(
            "model,seed,reached,collided,min_clearance_m,arrival_time_s,average_speed_mps,max_speed_mps,saturated_fraction,max_position_error_m,failed_solves,solve_ms_median,tube_radius_m\n",
        );
        let opt = |x: Option<f64>| x.map_or(String::new(), |v| format!("{v:.4}"));
        for f in &ok {
            out += &format!(
                "{},{},{},{},{:.4},{},{},{:.4},{:.5},{:.4},{},{:.4},{:.4}\n",
                f.model,
                f.seed,
                f.reached,
                f.collided,
                f.min_clearance_m,
                opt(f.arrival_s),
                opt(f.avg_speed_mps),
                f.max_speed_mps,
                f.saturated_fraction,
                f.max_error_m,
                f.failed_solves,
                quantile(&f.solve_ms, 0.5),
                f.tube_m
            );
        }
        if let Err(e) = squat::util::write_atomic(path, |w| w.write_all(out.as_bytes())) {
            eprintln!("error: {}: {e}", path.display());
            return ExitCode::from(1);
        }
    }
    ExitCode::SUCCESS
}

/// Load and build the first flight's scenario (no flying) so bad input fails before work.
fn fly_check(args: &Args, model: &str, seed: u64) -> Result<(), String> {
    let mut sets = vec![
        format!("world.random_forest.seed={seed}"),
        format!("planner.model={model}"),
    ];
    sets.extend(args.sets.iter().cloned());
    let sc = Scenario::load(&args.scenario, &sets).map_err(|e| e.to_string())?;
    Simulation::new(&sc).map(|_| ()).map_err(|e| e.to_string())
}
