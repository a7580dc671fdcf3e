//! `squat sweep`: its flags, the checks before any flight, the flights and the outputs.

use super::*;
use crate::sweep::{KnownWorld, planner_speed_limit};
use crate::table::{SpeedLimit, table_rows_known};
use squat_core::util::{Staging, write_file_even_if_interrupted as write};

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
    /// The price of not knowing: fly every flight a second time with the whole world known
    /// (`planner.sensing_radius_m=inf`, every other value the same) and add two columns to
    /// the table: per row, the median and p90 over the worlds where both flights arrived of
    /// arrival time ÷ the known world's arrival time (worlds counted, those left out
    /// counted), and the median average speed ÷ `planner.max_velocity_mps` (the known
    /// world's in brackets). Doubles the flights, within the same flight limit; the CSV holds
    /// both, told apart by a last grid column `planner.sensing_radius_m` (the scenario's
    /// radius, `inf`), so `--from` needs this flag again. The JSON and the figure show the
    /// scenario's flights only.
    #[arg(long)]
    pub known_ratio: bool,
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
    #[arg(
        long,
        value_name = "SIZE",
        default_value = "900x700",
        allow_hyphen_values = true
    )]
    pub plot_size: String,
    /// Dots per inch for `--plot-size` in inches or centimetres (PNG).
    #[arg(
        long,
        value_name = "DPI",
        default_value_t = 100.0,
        allow_negative_numbers = true
    )]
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
pub(super) fn check_metric(
    study: &StudyScenario,
    columns: &[String],
    metric: &str,
) -> Result<(), CliError> {
    let numeric = crate::sweep::numeric_summary_fields(study);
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

/// The outputs of a sweep, reserved before any flight: the temporaries of `--out`,
/// `--json`, `--table` and `--plot`, committed together.
struct SweepOutputs {
    staging: Staging,
    out: Option<PathBuf>,
    json: Option<PathBuf>,
    table: Option<PathBuf>,
    plot: Option<PathBuf>,
}

impl SweepOutputs {
    /// Reserve every output of `args` (exit 2 when one cannot be written, names an input
    /// — the scenario, `--from` — or another output).
    fn reserve(args: &SweepArgs) -> Result<Self, CliError> {
        let input = |f: squat_core::util::Failure| CliError::Input(f.message);
        let mut staging = Staging::new();
        staging
            .inputs(std::iter::once(args.scenario.scenario.as_path()).chain(args.from.as_deref()))
            .map_err(input)?;
        let mut reserve = |flag: &str, p: &Option<PathBuf>| {
            p.as_ref()
                .map(|p| staging.output(flag, p))
                .transpose()
                .map_err(input)
        };
        let out = reserve("--out", &args.out)?;
        let json = reserve("--json", &args.json)?;
        let table = reserve("--table", &args.table)?;
        let plot = reserve("--plot", &args.plot)?;
        Ok(Self {
            staging,
            out,
            json,
            table,
            plot,
        })
    }
}

/// `squat sweep`.
pub fn sweep(args: &SweepArgs) -> Result<(), CliError> {
    let figure_size = match &args.plot {
        Some(p) => {
            let format = Format::of("--plot", p).map_err(CliError::Input)?;
            Some(
                FigureSize::parse("--plot-size", &args.plot_size, args.dpi, format)
                    .map_err(CliError::Input)?,
            )
        }
        None => {
            // Checked even without a figure: a bad value is refused, not ignored.
            FigureSize::parse("--plot-size", &args.plot_size, args.dpi, Format::Png)
                .map_err(CliError::Input)?;
            None
        }
    };
    let prepared = prepare_sweep(
        &args.scenario,
        &args.grids,
        &args.monte_carlo,
        &args.metric,
        args.timings,
    )?;
    let plan = &prepared.plan;
    let known = args
        .known_ratio
        .then(|| KnownWorld::of(&prepared.study, plan))
        .transpose()
        .map_err(CliError::Input)?;
    // The plan flown and written to the CSV: the study's, or with the known world's flights.
    let flown_plan = known.as_ref().map_or(plan, |k| &k.flown);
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
    let outputs = SweepOutputs::reserve(args)?;
    if let Some(from) = &args.from {
        let back = read_study_csv("--from", from, &prepared.study, flown_plan).map_err(|e| {
            // The CSV of the other choice of --known-ratio: say so.
            let other = match &known {
                Some(_) => Some(plan.clone()),
                None => KnownWorld::of(&prepared.study, plan).ok().map(|k| k.flown),
            };
            let fits =
                other.is_some_and(|p| read_study_csv("--from", from, &prepared.study, &p).is_ok());
            CliError::Input(match (fits, &known) {
                (true, Some(_)) => format!("{e} (it was flown without --known-ratio)"),
                (true, None) => format!("{e} (it was flown with --known-ratio: give it again)"),
                _ => e,
            })
        })?;
        check_metric(&prepared.study, &back.columns, &args.metric)?;
        let report = write_sweep_outputs(
            args,
            &prepared,
            reduced.as_ref(),
            known.as_ref(),
            None,
            &back.outcomes,
            flown_plan.flights(),
            back.timings,
            outputs,
            figure_size.as_ref(),
        )?;
        if !args.quiet {
            let head = format!(
                "read {} of {} flights from {}\n",
                report.flown,
                report.asked,
                from.display()
            );
            print_out(
                &head,
                &print_report(&prepared, reduced.as_ref(), &report, &args.metric),
            )?;
        }
        return Ok(());
    }
    let range = match args.shard {
        Some((k, n)) => flown_plan.shard(k, n),
        None => 0..flown_plan.flights(),
    };
    let asked = range.len();
    if !args.quiet {
        let shape: Vec<String> = flown_plan
            .grids
            .iter()
            .map(|g| g.values.len().to_string())
            .collect();
        eprintln!(
            "sweep: {asked} flights{} ({} grid points × {} sample(s)) on {} threads",
            args.shard.map_or(String::new(), |(k, n)| format!(
                " of {}, shard {k}/{n}",
                flown_plan.flights()
            )),
            if shape.is_empty() {
                "1".to_string()
            } else {
                shape.join(" × ")
            },
            flown_plan.samples,
            rayon::current_num_threads()
        );
    }
    squat_core::util::install_interrupt_handler();
    let pb = progress(asked, args.quiet, "flights");
    let t0 = Instant::now();
    let records = run_flights(
        &prepared.study,
        flown_plan,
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
        known.as_ref(),
        Some(&records),
        &outcomes,
        asked,
        true,
        outputs,
        figure_size.as_ref(),
    )?;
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
        let head = format!(
            "flew {} flights in {wall:.3} s ({:.0} flights/s)\n",
            report.flown,
            report.flown as f64 / wall.max(1e-9)
        );
        print_out(
            &head,
            &print_report(&prepared, reduced.as_ref(), &report, &args.metric),
        )?;
    }
    Ok(())
}

/// The figure: of the groups when the sweep has seed grids, else of the grid points.
fn plot(
    path: &Path,
    into: &Path,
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
        into,
        size,
        plan,
        stats,
        &args.metric,
        args.log_scale,
        Some(&prepared.study),
    )
    .map_err(CliError::Failed)
}

/// Write the CSV (when `records` are given: a sweep just flown), the JSON, the table and
/// the figure of a (possibly partial) sweep into their reserved temporaries, and move them
/// into place together. `outcomes` are those of the plan flown: with `known`, the
/// scenario's flights and the known world's, split here (the table gets both).
#[allow(clippy::too_many_arguments)]
fn write_sweep_outputs(
    args: &SweepArgs,
    prepared: &PreparedSweep,
    reduced: Option<&Reduced>,
    known: Option<&KnownWorld>,
    records: Option<&[FlightRecord]>,
    outcomes: &[Outcome],
    asked: usize,
    timings: bool,
    outputs: SweepOutputs,
    figure_size: Option<&FigureSize>,
) -> Result<SweepReport, CliError> {
    let plan = &prepared.plan;
    // The outputs are moved into place together, after an interrupt too (the flights
    // finished so far are the point of a partial sweep).
    let failed = |path: &std::path::Path, what: &str, e: std::io::Error| {
        CliError::Failed(format!("{}: cannot write {what}: {e}", path.display()))
    };
    if let (Some(out), Some(tmp), Some(records)) = (&args.out, &outputs.out, records) {
        let flown_plan = known.map_or(plan, |k| &k.flown);
        write(tmp, |w| {
            write_csv(w, flown_plan, &prepared.columns, records)
        })
        .map_err(|e| failed(out, "CSV", e))?;
    }
    let flown = outcomes.len();
    // The scenario's own flights asked for (with --known-ratio every other grid point of
    // the flown plan is the known world's).
    let own_asked = match (known, args.shard) {
        (None, _) => asked,
        (Some(k), Some((i, n))) => k.flown.shard(i, n).filter(|&f| k.is_own_flight(f)).count(),
        (Some(_), None) => plan.flights(),
    };
    // The known world's flights go to the table only; the rest shows the scenario's.
    // Without the known world the outcomes are used as they are (a copy of 100 000 would
    // double the memory `--from` holds).
    let (outcomes, known_outcomes) = match known {
        Some(k) => {
            let (own, known) = k.split(outcomes);
            (std::borrow::Cow::Owned(own), Some(known))
        }
        None => (std::borrow::Cow::Borrowed(outcomes), None),
    };
    let outcomes: &[Outcome] = &outcomes;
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
            "higher_is_better": crate::sweep::higher_is_better(&args.metric),
            "grids": plan.grids.iter().map(|g| g.key.clone()).collect::<Vec<_>>(),
            "varies": plan.varies.iter().map(|v| v.key.clone()).collect::<Vec<_>>(),
            "samples": plan.samples,
            "seed": plan.seed,
            "flights": outcomes.len(),
            "flights_asked": own_asked,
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
        if let Some(tmp) = &outputs.json {
            write(tmp, |w| w.write_all(text.as_bytes())).map_err(|e| failed(path, "JSON", e))?;
        }
    }
    if let Some(path) = &args.table {
        let (tplan, toutcomes) = match (reduced, &regrouped) {
            (Some(r), Some(o)) => (&r.plan, o.as_slice()),
            _ => (plan, outcomes),
        };
        let known_t = known_outcomes
            .as_ref()
            .map(|k| reduced.map_or_else(|| k.clone(), |r| r.regroup(k)));
        let limit = |flight: usize| planner_speed_limit(&prepared.study, plan, flight);
        let rows = table_rows_known(
            tplan,
            toutcomes,
            known_t.as_deref().map(|k| (k, &limit as SpeedLimit<'_>)),
        );
        let text = markdown(tplan, &rows, timings);
        if let Some(tmp) = &outputs.table {
            write(tmp, |w| w.write_all(text.as_bytes())).map_err(|e| failed(path, "table", e))?;
        }
    }
    let report = SweepReport {
        flown,
        asked,
        stats,
        groups,
    };
    if let (Some(path), Some(tmp), Some(size)) = (&args.plot, &outputs.plot, figure_size) {
        plot(path, tmp, size, args, prepared, reduced, &report)?;
    }
    outputs
        .staging
        .commit_even_if_interrupted()
        .map_err(|e| CliError::Failed(format!("cannot write the outputs: {e}")))?;
    Ok(report)
}

/// Print `head` and `report` on standard output: a reader that has gone is a failure.
fn print_out(head: &str, report: &str) -> Result<(), CliError> {
    squat_core::util::print_out(&format!("{head}{report}")).map_err(|f| CliError::Failed(f.message))
}

fn print_report(
    prepared: &PreparedSweep,
    reduced: Option<&Reduced>,
    report: &SweepReport,
    metric: &str,
) -> String {
    use std::fmt::Write as _;
    let mut out = String::new();
    let successes: f64 = report
        .stats
        .iter()
        .map(|p| p.success_rate * p.flights as f64)
        .sum();
    // The scenario's flights (with --known-ratio, the known world's are not counted).
    let own: usize = report.stats.iter().map(|p| p.flights).sum();
    let _ = writeln!(
        out,
        "success: {:.0} of {} flights ({} grid points)",
        successes,
        own,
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
            let _ = writeln!(
                out,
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
    out
}
