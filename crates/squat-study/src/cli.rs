//! The command lines of `squat sweep`, `squat tune` and `squat plot`: flags, checks before
//! any work, and exit statuses (2 bad input, 1 failure after work started, 130 interrupted).

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};

use super::figure::{FigureSize, Format, plot_sweep};
use super::limits::MAX_SHARDS;
use super::resummary::read_study_csv;
use super::spec::{Grid, Vary};
use super::sweep::{
    FlightRecord, Outcome, PointStats, Reduced, StudyPlan, StudyScenario, best_point,
    outcome_stats, run_flights, summary_columns, write_csv,
};
use super::table::{markdown, table_rows};

/// How a study command ended.
#[derive(Debug)]
pub enum CliError {
    /// Bad flags or input, found before any work: exit status 2.
    Input(String),
    /// A failure after work started (an output that cannot be written): exit status 1.
    Failed(String),
    /// Ctrl-C: what was finished has been written; exit status 130.
    Interrupted(String),
}

/// Print the error (if any) and give the exit status.
pub fn exit_code(result: Result<(), CliError>) -> ExitCode {
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(CliError::Input(e)) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
        Err(CliError::Failed(e)) => {
            eprintln!("error: {e}");
            ExitCode::from(1)
        }
        Err(CliError::Interrupted(e)) => {
            eprintln!("interrupted: {e}");
            ExitCode::from(130)
        }
    }
}

/// The scenario options every study shares with `squat run`.
#[derive(Args, Clone, Debug)]
pub struct StudyScenarioArgs {
    /// Scenario file (TOML), or the name of a built-in scenario (`warehouse`, `forest`, …).
    #[arg(value_name = "SCENARIO")]
    pub scenario: PathBuf,
    /// Override a scenario key by its dotted path, e.g. `--set controller.kp=100`.
    /// May be repeated; applied in order, after any preset.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Apply a named gain preset (see `squat presets`).
    #[arg(long, value_name = "NAME")]
    pub preset: Option<String>,
}

impl StudyScenarioArgs {
    /// Load as `squat run` does.
    pub fn load(&self) -> Result<StudyScenario, CliError> {
        StudyScenario::load(&self.scenario, self.preset.as_deref(), &self.sets)
            .map_err(CliError::Input)
    }
}

/// The Monte Carlo options shared by `squat sweep` and `squat tune`.
#[derive(Args, Clone, Debug)]
pub struct MonteCarloArgs {
    /// Draw a scenario key from a distribution for every sample: `KEY=uniform(a,b)`,
    /// `KEY=normal(mean,sd)`, `KEY=choice(x,y,…)`; vectors for vector keys, e.g.
    /// `'sim.wind=normal([0,0,0],[0.3,0.3,0.1])'`. May be repeated.
    #[arg(long = "vary", value_name = "KEY=DIST")]
    pub varies: Vec<String>,
    /// Monte Carlo samples per grid point (per evaluation for `tune`).
    #[arg(long, value_name = "N", default_value_t = 1)]
    pub samples: usize,
    /// Seed of the Monte Carlo draws: sample s of every grid point draws the same values,
    /// from (seed, s) alone.
    #[arg(long, value_name = "S", default_value_t = 0)]
    pub seed: u64,
}

impl MonteCarloArgs {
    /// The parsed `--vary` flags.
    pub fn varies(&self) -> Result<Vec<Vary>, CliError> {
        self.varies
            .iter()
            .map(|a| Vary::parse(a).map_err(|e| CliError::Input(format!("--vary {a}: {e}"))))
            .collect()
    }
}

/// `squat sweep`.
#[derive(Args, Clone, Debug)]
pub struct SweepArgs {
    #[command(flatten)]
    pub scenario: StudyScenarioArgs,
    /// A scenario key and its values: `KEY=a..b:n` (n points, linear), `KEY=log(a..b):n`,
    /// or a list `KEY=[1,2,5]` / `KEY=[integrator,quadrotor]`. May be repeated (one or two
    /// for a plot; more: CSV only).
    #[arg(long = "grid", value_name = "KEY=SPEC")]
    pub grids: Vec<String>,
    #[command(flatten)]
    pub monte_carlo: MonteCarloArgs,
    /// The summary field the JSON and the plot report (any numeric column of the CSV).
    #[arg(long, value_name = "FIELD", default_value = "rms_position_error_m")]
    pub metric: String,
    /// CSV, one row per flight: indices, grid values, sampled values, every summary field.
    #[arg(long, value_name = "FILE", required_unless_present = "from")]
    pub out: Option<PathBuf>,
    /// Fly nothing: read the flights from this CSV (the shards of this study concatenated
    /// under one header) and write the JSON, the figure and the table from it, exactly as
    /// the unsharded sweep would. Give the flags the sweep was flown with.
    #[arg(long, value_name = "FILE", conflicts_with_all = ["out", "shard", "timings"])]
    pub from: Option<PathBuf>,
    /// The benchmark table (Markdown) per group of flights: success, collisions, smallest
    /// clearance, arrival median / p90, average speed, solve times, failed solves, saturated
    /// flights. `-` prints it. Grids over a seed are aggregated over, as in the figure.
    #[arg(long, value_name = "FILE")]
    pub table: Option<PathBuf>,
    /// Per grid point: the metric's mean, median, p10, p90, worst, and the success rate.
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
    /// Figure of the metric (`.png` or `.svg`): a heatmap for two grids (cells where no
    /// flight succeeded crossed out, the best cell framed, the scenario's own values marked),
    /// a median line with its p10–p90 band and the success rate for one grid. A grid over a
    /// seed (`world.random_forest.seed`) holds replicate worlds: the figure aggregates over
    /// it, so seeds × models plots each model over all seeds.
    #[arg(long, value_name = "FILE")]
    pub plot: Option<PathBuf>,
    /// Logarithmic colour scale (heatmap) or y axis (line).
    #[arg(long)]
    pub log_scale: bool,
    /// Figure size: pixels `WxH`, or `7x5in` / `18x12cm` with `--dpi`.
    #[arg(long, value_name = "SIZE", default_value = "900x700")]
    pub plot_size: String,
    /// Dots per inch for `--plot-size` in inches or centimetres (PNG).
    #[arg(long, value_name = "DPI", default_value_t = 100.0)]
    pub dpi: f64,
    /// Fly only the K-th of N deterministic slices of the flights (1-based); the shards'
    /// rows, in order under one header, are the whole study's rows.
    #[arg(long, value_name = "K/N", value_parser = parse_shard)]
    pub shard: Option<(usize, usize)>,
    /// Also write the timing fields (wall time, real-time factor, solve times): they differ
    /// from run to run, so the CSV is then not reproducible bit for bit.
    #[arg(long)]
    pub timings: bool,
    /// No progress bar, no report; errors only.
    #[arg(long, short)]
    pub quiet: bool,
}

/// Parse `K/N` with 1 ≤ K ≤ N ≤ [`MAX_SHARDS`].
pub fn parse_shard(s: &str) -> Result<(usize, usize), String> {
    let (k, n) = s
        .split_once('/')
        .ok_or_else(|| format!("`{s}`: expected K/N, e.g. 3/8"))?;
    let k: usize = k
        .trim()
        .parse()
        .map_err(|_| format!("`{k}` is not a shard number"))?;
    let n: usize = n
        .trim()
        .parse()
        .map_err(|_| format!("`{n}` is not a number of shards"))?;
    if n == 0 || n > MAX_SHARDS || k == 0 || k > n {
        return Err(format!(
            "{k}/{n}: need 1 ≤ K ≤ N ≤ {MAX_SHARDS} (shards are numbered from 1)"
        ));
    }
    Ok((k, n))
}

/// Refuse an output whose folder does not exist, before any work.
pub fn check_output(flag: &str, path: &Path) -> Result<(), CliError> {
    let parent = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    if !parent.is_dir() {
        return Err(CliError::Input(format!(
            "{flag} {}: the folder {} does not exist",
            path.display(),
            parent.display()
        )));
    }
    if path.is_dir() {
        return Err(CliError::Input(format!(
            "{flag} {}: is a folder",
            path.display()
        )));
    }
    Ok(())
}

/// A progress bar on stderr with rate and ETA (hidden when `quiet` or not a terminal).
pub fn progress(len: usize, quiet: bool, what: &str) -> ProgressBar {
    if quiet {
        return ProgressBar::hidden();
    }
    let pb = ProgressBar::new(len as u64);
    let style = ProgressStyle::with_template(&format!(
        "{{elapsed_precise}} [{{bar:40}}] {{pos}}/{{len}} {what} ({{per_sec}}, ETA {{eta}})"
    ))
    .unwrap_or_else(|_| ProgressStyle::default_bar())
    .progress_chars("=> ");
    pb.set_style(style);
    pb
}

/// A parsed, checked sweep, ready to fly.
pub struct PreparedSweep {
    /// The scenario.
    pub study: StudyScenario,
    /// Grids and samples.
    pub plan: StudyPlan,
    /// Summary columns of the CSV.
    pub columns: Vec<String>,
}

/// Parse and check everything a sweep needs, flying nothing.
pub fn prepare_sweep(
    scenario: &StudyScenarioArgs,
    grids: &[String],
    mc: &MonteCarloArgs,
    metric: &str,
    timings: bool,
) -> Result<PreparedSweep, CliError> {
    let grids = grids
        .iter()
        .map(|a| Grid::parse(a).map_err(|e| CliError::Input(format!("--grid {a}: {e}"))))
        .collect::<Result<Vec<_>, _>>()?;
    let varies = mc.varies()?;
    let study = scenario.load()?;
    let plan = StudyPlan {
        grids,
        varies,
        samples: mc.samples,
        seed: mc.seed,
    };
    plan.check(&study).map_err(CliError::Input)?;
    let columns = summary_columns(&study, timings).map_err(CliError::Input)?;
    check_metric(&study, &columns, metric)?;
    Ok(PreparedSweep {
        study,
        plan,
        columns,
    })
}

/// The metric must be a numeric summary column.
fn check_metric(study: &StudyScenario, columns: &[String], metric: &str) -> Result<(), CliError> {
    let numeric = super::sweep::numeric_summary_fields(study);
    if !columns.iter().any(|c| c == metric) || !numeric.iter().any(|c| c == metric) {
        return Err(CliError::Input(format!(
            "--metric {metric}: not a numeric summary field (one of: {})",
            numeric
                .iter()
                .filter(|c| columns.contains(c))
                .cloned()
                .collect::<Vec<_>>()
                .join(", ")
        )));
    }
    Ok(())
}

/// What a sweep wrote and found.
pub struct SweepReport {
    /// Flights flown (finished), or read back.
    pub flown: usize,
    /// Flights asked for (this shard's).
    pub asked: usize,
    /// Per grid point.
    pub stats: Vec<PointStats>,
    /// Per group (grid point aggregated over the seed grids), when there are seed grids.
    pub groups: Option<Vec<PointStats>>,
}

/// `squat sweep`.
pub fn sweep(args: &SweepArgs) -> Result<(), CliError> {
    if let Some(p) = &args.out {
        check_output("--out", p)?;
    }
    if let Some(p) = &args.json {
        check_output("--json", p)?;
    }
    if let Some(p) = args.table.as_ref().filter(|p| p.as_os_str() != "-") {
        check_output("--table", p)?;
    }
    let figure_size = match &args.plot {
        Some(p) => {
            check_output("--plot", p)?;
            let format = Format::of("--plot", p).map_err(CliError::Input)?;
            Some(
                FigureSize::parse("--plot-size", &args.plot_size, args.dpi, format)
                    .map_err(CliError::Input)?,
            )
        }
        None => None,
    };
    let prepared = prepare_sweep(
        &args.scenario,
        &args.grids,
        &args.monte_carlo,
        &args.metric,
        args.timings,
    )?;
    let plan = &prepared.plan;
    let reduced = Reduced::of(plan);
    if let Some(p) = &args.plot {
        let n = reduced
            .as_ref()
            .map_or(plan.grids.len(), |r| r.plan.grids.len());
        if !(1..=2).contains(&n) {
            return Err(CliError::Input(format!(
                "--plot {}: a figure needs one or two --grid besides seed grids, got {n} (use the CSV)",
                p.display()
            )));
        }
    }
    if let (Some(r), false) = (&reduced, args.quiet) {
        eprintln!(
            "figure, table and JSON groups aggregate over {} ({} flights per group)",
            r.over.join(", "),
            r.plan.samples
        );
    }
    if let Some(from) = &args.from {
        let back =
            read_study_csv("--from", from, &prepared.study, plan).map_err(CliError::Input)?;
        check_metric(&prepared.study, &back.columns, &args.metric)?;
        let report = write_sweep_outputs(
            args,
            &prepared,
            reduced.as_ref(),
            None,
            &back.outcomes,
            plan.flights(),
            back.timings,
        )?;
        if let (Some(path), Some(size)) = (&args.plot, &figure_size) {
            plot(path, size, args, &prepared, reduced.as_ref(), &report)?;
        }
        if !args.quiet {
            println!(
                "read {} of {} flights from {}",
                report.flown,
                report.asked,
                from.display()
            );
            print_report(&prepared, reduced.as_ref(), &report, &args.metric);
        }
        return Ok(());
    }
    let range = match args.shard {
        Some((k, n)) => plan.shard(k, n),
        None => 0..plan.flights(),
    };
    let asked = range.len();
    if !args.quiet {
        let shape: Vec<String> = plan
            .grids
            .iter()
            .map(|g| g.values.len().to_string())
            .collect();
        eprintln!(
            "sweep: {asked} flights{} ({} grid points × {} sample(s)) on {} threads",
            args.shard.map_or(String::new(), |(k, n)| format!(
                " of {}, shard {k}/{n}",
                plan.flights()
            )),
            if shape.is_empty() {
                "1".to_string()
            } else {
                shape.join(" × ")
            },
            plan.samples,
            rayon::current_num_threads()
        );
    }
    squat_core::util::install_interrupt_handler();
    let pb = progress(asked, args.quiet, "flights");
    let t0 = Instant::now();
    let records = run_flights(
        &prepared.study,
        plan,
        range,
        &squat_core::util::interrupted,
        &|_| pb.inc(1),
    );
    let wall = t0.elapsed().as_secs_f64();
    pb.finish_and_clear();
    let interrupted = squat_core::util::interrupted();
    let outcomes: Vec<Outcome> = records.iter().map(Outcome::of_record).collect();
    let report = write_sweep_outputs(
        args,
        &prepared,
        reduced.as_ref(),
        Some(&records),
        &outcomes,
        asked,
        true,
    )?;
    if let (Some(path), Some(size)) = (&args.plot, &figure_size) {
        plot(path, size, args, &prepared, reduced.as_ref(), &report)?;
    }
    let out = args.out.as_deref().unwrap_or(Path::new("-"));
    if interrupted {
        return Err(CliError::Interrupted(format!(
            "wrote the {} of {} flights that had finished to {}",
            report.flown,
            report.asked,
            out.display()
        )));
    }
    if !args.quiet {
        println!(
            "flew {} flights in {wall:.3} s ({:.0} flights/s)",
            report.flown,
            report.flown as f64 / wall.max(1e-9)
        );
        print_report(&prepared, reduced.as_ref(), &report, &args.metric);
    }
    Ok(())
}

/// The figure: of the groups when the sweep has seed grids, else of the grid points.
fn plot(
    path: &Path,
    size: &FigureSize,
    args: &SweepArgs,
    prepared: &PreparedSweep,
    reduced: Option<&Reduced>,
    report: &SweepReport,
) -> Result<(), CliError> {
    let (plan, stats) = match (reduced, &report.groups) {
        (Some(r), Some(g)) => (&r.plan, g.as_slice()),
        _ => (&prepared.plan, report.stats.as_slice()),
    };
    plot_sweep(
        path,
        size,
        plan,
        stats,
        &args.metric,
        args.log_scale,
        Some(&prepared.study),
    )
    .map_err(CliError::Failed)
}

/// Write the CSV (when `records` are given: a sweep just flown), the JSON and the table of
/// a (possibly partial) sweep, atomically and together.
fn write_sweep_outputs(
    args: &SweepArgs,
    prepared: &PreparedSweep,
    reduced: Option<&Reduced>,
    records: Option<&[FlightRecord]>,
    outcomes: &[Outcome],
    asked: usize,
    timings: bool,
) -> Result<SweepReport, CliError> {
    let plan = &prepared.plan;
    // The outputs are staged and moved into place together, after an interrupt too (the
    // flights finished so far are the point of a partial sweep).
    let mut staging = squat_core::util::Staging::new();
    let failed = |path: &std::path::Path, what: &str, e: std::io::Error| {
        CliError::Failed(format!("{}: cannot write {what}: {e}", path.display()))
    };
    if let (Some(out), Some(records)) = (&args.out, records) {
        let csv_tmp = staging.file(out).map_err(|e| failed(out, "CSV", e))?;
        squat_core::util::write_file(&csv_tmp, |w| write_csv(w, plan, &prepared.columns, records))
            .map_err(|e| failed(out, "CSV", e))?;
    }
    let stats = outcome_stats(plan, outcomes, &args.metric);
    let regrouped = reduced.map(|r| r.regroup(outcomes));
    let groups = reduced
        .zip(regrouped.as_ref())
        .map(|(r, o)| outcome_stats(&r.plan, o, &args.metric));
    if let Some(path) = &args.json {
        let best = best_point(&stats, &args.metric).map(|p| p.grid_point);
        let mut doc = serde_json::json!({
            "scenario": prepared.study.base.name,
            "metric": args.metric,
            "higher_is_better": super::sweep::higher_is_better(&args.metric),
            "grids": plan.grids.iter().map(|g| g.key.clone()).collect::<Vec<_>>(),
            "varies": plan.varies.iter().map(|v| v.key.clone()).collect::<Vec<_>>(),
            "samples": plan.samples,
            "seed": plan.seed,
            "flights": outcomes.len(),
            "flights_asked": asked,
            "best_grid_point": best,
            "points": stats,
        });
        if let (Some(r), Some(g)) = (reduced, &groups) {
            doc["aggregated_over"] = serde_json::json!(r.over);
            doc["group_grids"] = serde_json::json!(
                r.plan
                    .grids
                    .iter()
                    .map(|g| g.key.clone())
                    .collect::<Vec<_>>()
            );
            doc["best_group"] =
                serde_json::json!(best_point(g, &args.metric).map(|p| p.grid_point));
            doc["groups"] = serde_json::json!(g);
        }
        let text =
            serde_json::to_string_pretty(&doc).map_err(|e| CliError::Failed(e.to_string()))?;
        let tmp = staging.file(path).map_err(|e| failed(path, "JSON", e))?;
        squat_core::util::write_file(&tmp, |w| w.write_all(text.as_bytes()))
            .map_err(|e| failed(path, "JSON", e))?;
    }
    if let Some(path) = &args.table {
        let (tplan, toutcomes) = match (reduced, &regrouped) {
            (Some(r), Some(o)) => (&r.plan, o.as_slice()),
            _ => (plan, outcomes),
        };
        let text = markdown(tplan, &table_rows(tplan, toutcomes), timings);
        if path.as_os_str() == "-" {
            print!("{text}");
        } else {
            let tmp = staging.file(path).map_err(|e| failed(path, "table", e))?;
            squat_core::util::write_file(&tmp, |w| w.write_all(text.as_bytes()))
                .map_err(|e| failed(path, "table", e))?;
        }
    }
    staging
        .commit_even_if_interrupted()
        .map_err(|e| failed(args.out.as_deref().unwrap_or(Path::new(".")), "outputs", e))?;
    Ok(SweepReport {
        flown: outcomes.len(),
        asked,
        stats,
        groups,
    })
}

fn print_report(
    prepared: &PreparedSweep,
    reduced: Option<&Reduced>,
    report: &SweepReport,
    metric: &str,
) {
    let successes: f64 = report
        .stats
        .iter()
        .map(|p| p.success_rate * p.flights as f64)
        .sum();
    println!(
        "success: {:.0} of {} flights ({} grid points)",
        successes,
        report.flown,
        report.stats.len()
    );
    let (plan, stats, what) = match (reduced, &report.groups) {
        (Some(r), Some(g)) => (&r.plan, g.as_slice(), "group"),
        _ => (&prepared.plan, report.stats.as_slice(), "grid point"),
    };
    if let Some(best) = best_point(stats, metric) {
        let values: Vec<String> = plan
            .grids
            .iter()
            .zip(plan.point_values(best.grid_point))
            .map(|(g, v)| format!("{}={}", g.key, v.text))
            .collect();
        if let Some(m) = &best.metric {
            println!(
                "best {what} {}: {} — mean {metric} {:.4e}, p90 {:.4e}, success {:.0} %",
                best.grid_point,
                if values.is_empty() {
                    "(no grid)".to_string()
                } else {
                    values.join(" ")
                },
                m.mean,
                m.p90,
                100.0 * best.success_rate
            );
        }
    }
}

/// `squat tune`.
#[derive(Args, Clone, Debug)]
pub struct TuneArgs {
    #[command(flatten)]
    pub scenario: StudyScenarioArgs,
    /// The scenario keys to tune, comma-separated, e.g.
    /// `controller.kp,controller.kd,controller.lambda,controller.k`.
    #[arg(long, value_name = "KEYS", value_delimiter = ',', required = true)]
    pub params: Vec<String>,
    /// Bounds of a parameter, `KEY=lo..hi` (default: the scenario's value ÷ 10 to × 10).
    /// May be repeated.
    #[arg(long = "bounds", value_name = "KEY=LO..HI")]
    pub bounds: Vec<String>,
    /// Objective evaluations at most (each flies `--samples` flights).
    #[arg(long, value_name = "N", default_value_t = 300)]
    pub budget: usize,
    #[command(flatten)]
    pub monte_carlo: MonteCarloArgs,
    /// The summary field minimised.
    #[arg(long, value_name = "FIELD", default_value = "rms_position_error_m")]
    pub metric: String,
    /// Minimise the mean of the metric over the samples, or its 90th percentile.
    #[arg(long, value_enum, default_value = "mean")]
    pub objective: super::tune::Objective,
    /// The scenario with the tuned values, as TOML that `squat run` flies.
    #[arg(long, value_name = "FILE", default_value = "tuned.toml")]
    pub out: PathBuf,
    /// Print nothing but errors.
    #[arg(long, short)]
    pub quiet: bool,
}

fn parse_bounds(arg: &str) -> Result<(String, f64, f64), String> {
    let (key, range) = arg
        .split_once('=')
        .ok_or_else(|| format!("--bounds {arg}: expected KEY=lo..hi"))?;
    let (lo, hi) = range
        .split_once("..")
        .ok_or_else(|| format!("--bounds {arg}: expected KEY=lo..hi"))?;
    let num = |t: &str| {
        t.trim()
            .parse::<f64>()
            .ok()
            .filter(|x| x.is_finite())
            .ok_or_else(|| format!("--bounds {arg}: `{}` is not a finite number", t.trim()))
    };
    let (lo, hi) = (num(lo)?, num(hi)?);
    if lo >= hi {
        return Err(format!("--bounds {arg}: {lo} must be below {hi}"));
    }
    Ok((key.trim().to_string(), lo, hi))
}

/// `squat tune`.
pub fn tune(args: &TuneArgs) -> Result<(), CliError> {
    use super::limits::{MAX_FLIGHTS, MAX_TUNE_BUDGET, MAX_TUNE_PARAMS};
    use super::tune::{Param, Problem, Scored};
    check_output("--out", &args.out)?;
    let bad = CliError::Input;
    if args.params.is_empty() || args.params.len() > MAX_TUNE_PARAMS {
        return Err(bad(format!(
            "--params: give 1–{MAX_TUNE_PARAMS} keys, got {}",
            args.params.len()
        )));
    }
    if args.budget < args.params.len() + 2 || args.budget > MAX_TUNE_BUDGET {
        return Err(bad(format!(
            "--budget {}: must lie in {}–{MAX_TUNE_BUDGET} (parameters + 2 at least)",
            args.budget,
            args.params.len() + 2
        )));
    }
    if args.budget.saturating_mul(args.monte_carlo.samples) > MAX_FLIGHTS {
        return Err(bad(format!(
            "--budget {} × --samples {} is more than {MAX_FLIGHTS} flights",
            args.budget, args.monte_carlo.samples
        )));
    }
    let bounds = args
        .bounds
        .iter()
        .map(|b| parse_bounds(b))
        .collect::<Result<Vec<_>, _>>()
        .map_err(bad)?;
    if let Some((k, _, _)) = bounds.iter().find(|(k, _, _)| !args.params.contains(k)) {
        return Err(bad(format!("--bounds {k}: `{k}` is not one of --params")));
    }
    let varies = args.monte_carlo.varies()?;
    let study = args.scenario.load()?;
    let mut params = Vec::new();
    for key in &args.params {
        let key = key.trim().to_string();
        if params.iter().any(|p: &Param| p.key == key) {
            return Err(bad(format!("--params: `{key}` is given twice")));
        }
        let value = study.number_at(&key).ok_or_else(|| {
            bad(format!(
                "--params {key}: not a number in the scenario (tune numeric keys such as controller.kp)"
            ))
        })?;
        if study.key_kind(&key) == super::sweep::KeyKind::Integer {
            return Err(bad(format!(
                "--params {key}: holds whole numbers; sweep it instead"
            )));
        }
        let (lo, hi) = match bounds.iter().find(|(k, _, _)| *k == key) {
            Some((_, lo, hi)) => (*lo, *hi),
            None if value > 0.0 => (value / 10.0, value * 10.0),
            None => {
                return Err(bad(format!(
                    "--params {key}: its value is {value}; give --bounds {key}=lo..hi"
                )));
            }
        };
        for v in [lo, hi] {
            study
                .build(&[format!("{key}={}", super::spec::format_number(v))])
                .map_err(|e| bad(format!("--bounds {key}={lo}..{hi}: {e}")))?;
        }
        params.push(Param {
            key,
            lo,
            hi,
            start: value.clamp(lo, hi),
        });
    }
    let plan = StudyPlan {
        grids: Vec::new(),
        varies: varies.clone(),
        samples: args.monte_carlo.samples,
        seed: args.monte_carlo.seed,
    };
    plan.check(&study).map_err(bad)?;
    let columns = summary_columns(&study, false).map_err(bad)?;
    check_metric(&study, &columns, &args.metric)?;
    squat_core::util::install_interrupt_handler();
    let problem = Problem {
        study: &study,
        params,
        varies,
        samples: args.monte_carlo.samples,
        seed: args.monte_carlo.seed,
        metric: args.metric.clone(),
        objective: args.objective,
        cancel: &squat_core::util::interrupted,
    };
    let describe = |s: &Scored| {
        let values: Vec<String> = problem
            .params
            .iter()
            .zip(&s.x)
            .map(|(p, v)| format!("{}={}", p.key, super::spec::format_number(*v)))
            .collect();
        format!(
            "{}\n  {:?} {} {}; feasible {:.0} %, success {:.0} %",
            values.join(" "),
            args.objective,
            args.metric,
            s.metric.map_or("—".to_string(), |m| format!("{m:.4e}")),
            100.0 * s.feasible_rate,
            100.0 * s.success_rate
        )
    };
    let t0 = Instant::now();
    let Some(result) = super::tune::tune(&problem, args.budget) else {
        return Err(CliError::Interrupted(
            "before the start was scored; nothing written".into(),
        ));
    };
    if !args.quiet {
        println!(
            "start:  {}{}",
            describe(&result.start),
            if result.start.feasible() {
                ""
            } else {
                " (infeasible)"
            }
        );
        println!(
            "result: {}{}",
            describe(&result.best),
            if result.best.feasible() {
                ""
            } else {
                " (infeasible)"
            }
        );
        println!(
            "{} evaluations × {} sample(s) in {:.2} s ({} Nelder–Mead run(s))",
            result.evaluations,
            args.monte_carlo.samples,
            t0.elapsed().as_secs_f64(),
            result.runs
        );
    }
    if !result.best.feasible() {
        return Err(CliError::Failed(format!(
            "no feasible values found within the bounds in {} evaluations; nothing written",
            result.evaluations
        )));
    }
    let scenario = study
        .build(&problem.sets(&result.best.x))
        .map_err(|e| CliError::Failed(e.to_string()))?;
    let mut text = format!(
        "# Tuned by `squat tune` ({:?} {} = {:.6e} over {} sample(s)) from {}.\n",
        args.objective,
        args.metric,
        result.best.metric.unwrap_or(f64::NAN),
        args.monte_carlo.samples,
        study.base.origin
    );
    text.push_str(
        &scenario
            .to_toml()
            .map_err(|e| CliError::Failed(e.to_string()))?,
    );
    // What is written must load as what was scored.
    let reloaded =
        squat_core::scenario::Scenario::from_toml(&text, &args.out.display().to_string(), &[])
            .map_err(|e| CliError::Failed(format!("tuned scenario does not reload: {e}")))?;
    if reloaded.controller != scenario.controller {
        return Err(CliError::Failed(
            "tuned scenario does not reload its gains".into(),
        ));
    }
    squat_core::util::write_atomic(&args.out, |w| w.write_all(text.as_bytes()))
        .map_err(|e| CliError::Failed(format!("{}: cannot write: {e}", args.out.display())))?;
    if !args.quiet {
        println!(
            "wrote {} (squat run {} flies it)",
            args.out.display(),
            args.out.display()
        );
    }
    if result.cancelled {
        return Err(CliError::Interrupted(format!(
            "stopped after {} evaluations; wrote the best so far to {}",
            result.evaluations,
            args.out.display()
        )));
    }
    Ok(())
}
