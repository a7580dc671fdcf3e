//! `squat`: fly, plan, show and render quadrotor scenarios.
//!
//! With no subcommand it opens the GUI on the built-in warehouse scenario.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

mod analyse;

use clap::{Args, Parser, Subcommand};
use squat_core::scenario::{PRESETS, Scenario, overrides_with_preset};
use squat_core::sim::{RealSample, Sample, Simulation, write_csv_rows};
use squat_core::util::{EXIT_STATUS_HELP, Failure, Staging, install_interrupt_handler, write_file};
use squat_study::cli::StudyScenarioArgs;

/// Smooth QUadrotor Agile Trajectory planning.
#[derive(Parser)]
#[command(name = "squat", version, about, long_about = None, after_help = EXIT_STATUS_HELP)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Fly a scenario headlessly and print a summary.
    #[command(after_help = EXIT_STATUS_HELP)]
    Run(RunArgs),
    /// List the named gain presets.
    Presets,
    /// Open the interactive window (the default with no subcommand).
    #[command(after_help = EXIT_STATUS_HELP)]
    Gui(GuiArgs),
    /// Render a still PNG, a GIF / MP4 animation or PNG frames of a flight, headlessly.
    #[command(after_help = EXIT_STATUS_HELP)]
    Render(squat_render::export::RenderArgs),
    /// Linearise the closed loop and say whether (and why) a gain set is stable.
    #[command(alias = "analyze")]
    Analyse(analyse::AnalyseArgs),
    /// Fly a grid of scenario values × Monte Carlo samples in parallel; CSV, JSON, plot.
    Sweep(squat_study::cli::SweepArgs),
    /// Tune scenario values (gains) by derivative-free optimisation; writes tuned.toml.
    Tune(squat_study::cli::TuneArgs),
    /// Publication figure of `squat run --csv` telemetry: error, attitude, moment, thrust.
    Plot(squat_study::telemetry_plot::PlotArgs),
}

#[derive(Args)]
struct RunArgs {
    #[command(flatten)]
    scenario: StudyScenarioArgs,
    /// Write every controller step as CSV (t, p, v, q, ω, reference, errors, T, M).
    #[arg(long, value_name = "FILE")]
    csv: Option<PathBuf>,
    /// Write the summary as JSON.
    #[arg(long, value_name = "FILE")]
    summary_json: Option<PathBuf>,
    /// Write the flight as MCAP (FILE.mcap): pose, trail, obstacles (known or not), plans,
    /// tube and telemetry on Foxglove / PlotJuggler channels; with a flight B, B's channels
    /// under /b. See docs/mcap.md.
    #[arg(long, value_name = "FILE.mcap")]
    mcap: Option<PathBuf>,
    /// Print nothing but errors.
    #[arg(long, short)]
    quiet: bool,
    /// Also fly flight B: this scenario with these overrides after its own (repeatable);
    /// both summaries are printed side by side and written to --summary-json.
    #[arg(long = "compare-set", value_name = "KEY=VALUE")]
    compare_set: Vec<String>,
    /// Also fly flight B from another scenario file (with only the --compare-set lines).
    #[arg(long, value_name = "OTHER")]
    compare: Option<PathBuf>,
}

#[derive(Args, Default)]
struct GuiArgs {
    /// Scenario file (TOML), or the name of a built-in scenario; default: the built-in
    /// `warehouse`.
    #[arg(value_name = "SCENARIO")]
    scenario: Option<PathBuf>,
    /// Override a scenario key by its dotted path, e.g. `--set controller.kp=100`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    sets: Vec<String>,
    /// Apply a named gain preset (see `squat presets`).
    #[arg(long, value_name = "NAME")]
    preset: Option<String>,
    /// Save what the window shows as PNG (FILE.png) after `--after-frames` frames, then exit.
    #[arg(long, value_name = "FILE")]
    screenshot: Option<PathBuf>,
    /// Frames to fly before the screenshot.
    #[arg(
        long,
        value_name = "N",
        default_value_t = 60,
        allow_negative_numbers = true
    )]
    after_frames: u64,
    /// With `--screenshot`: also write a per-frame log (FILE.csv: each frame's interval and
    /// its CPU time by thread, the UI thread's split into user and kernel time).
    #[arg(long, value_name = "FILE")]
    frame_log: Option<PathBuf>,
    /// Window size in logical pixels, WIDTHxHEIGHT.
    #[arg(long, value_name = "WxH", default_value = "1280x720", value_parser = parse_size, allow_hyphen_values = true)]
    size: [u32; 2],
    /// Fly this many sim seconds before the window opens.
    #[arg(
        long,
        value_name = "SECONDS",
        default_value_t = 0.0,
        allow_negative_numbers = true
    )]
    start_at: f64,
    /// MSAA samples of the 3-D view: 1 or 4.
    #[arg(long, default_value_t = 1, value_parser = parse_msaa, allow_hyphen_values = true)]
    msaa: u32,
    /// Fixed resolution of the 3-D view relative to the window, 0.25–1 (default: adapt to
    /// the frame time).
    #[arg(long, value_name = "SCALE", allow_negative_numbers = true)]
    render_scale: Option<f32>,
    /// Fly a reference run A with these overrides after the others (repeatable) before the
    /// window opens, pinned: its ghost flies beside the live flight.
    #[arg(long = "compare-set", value_name = "KEY=VALUE")]
    compare_set: Vec<String>,
    /// What the plots column opens with: `tracking` (the errors, moment and thrust) or,
    /// for a planner scenario, `plan` (the plan's states and inputs against their limits;
    /// a scenario without a planner shows the tracking plots).
    #[arg(long, value_enum, value_name = "WHICH", default_value_t = squat_render::export::PlotsArg::Tracking)]
    plots: squat_render::export::PlotsArg,
    /// Colours of the window and the 3-D view (switchable in View): `light` or `dark`.
    #[arg(long, value_enum, default_value_t = squat_render::Theme::Light)]
    theme: squat_render::Theme,
}

fn parse_msaa(s: &str) -> Result<u32, String> {
    match s.trim() {
        "1" => Ok(1),
        "4" => Ok(4),
        _ => Err(format!("`{s}`: MSAA must be 1 or 4")),
    }
}

fn parse_size(s: &str) -> Result<[u32; 2], String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("`{s}`: expected WIDTHxHEIGHT, e.g. 1280x720"))?;
    let w: u32 = w
        .trim()
        .parse()
        .map_err(|_| format!("`{w}` is not a width in pixels"))?;
    let h: u32 = h
        .trim()
        .parse()
        .map_err(|_| format!("`{h}` is not a height in pixels"))?;
    if !(320..=8192).contains(&w) || !(240..=8192).contains(&h) {
        return Err(format!(
            "{w}x{h}: width must be 320–8192 and height 240–8192"
        ));
    }
    Ok([w, h])
}

/// Refuse `path` given to `flag` unless it ends in `.ext` (any case): `why` says what is
/// written there.
fn check_extension(flag: &str, path: &Path, ext: &str, why: &str) -> Result<(), Failure> {
    let got = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase());
    if got.as_deref() == Some(ext) {
        return Ok(());
    }
    Err(Failure::bad_input(format!(
        "{flag} {}: {why}; name the file FILE.{ext}",
        path.display()
    )))
}

/// Check the flags of `squat gui` that the window itself does not: `--start-at`,
/// `--screenshot`, `--after-frames`, `--render-scale`.
fn check_gui_flags(args: &GuiArgs) -> Result<(), Failure> {
    if !(args.start_at.is_finite() && args.start_at >= 0.0) {
        return Err(Failure::bad_input(format!(
            "--start-at {}: must be a finite number of seconds ≥ 0",
            args.start_at
        )));
    }
    if let Some(path) = &args.screenshot {
        check_extension(
            "--screenshot",
            path,
            "png",
            "screenshots are written as PNG",
        )?;
        squat_core::limits::FRAMES
            .check(
                "--after-frames",
                args.after_frames,
                args.after_frames as f64,
            )
            .map_err(Failure::bad_input)?;
    }
    if let Some(path) = &args.frame_log {
        if args.screenshot.is_none() {
            return Err(Failure::bad_input(
                "--frame-log needs --screenshot: the log covers a screenshot run's frames"
                    .to_string(),
            ));
        }
        check_extension("--frame-log", path, "csv", "the log is written as CSV")?;
    }
    if let Some(r) = args.render_scale
        && !(r.is_finite() && (0.25..=1.0).contains(&r))
    {
        return Err(Failure::bad_input(format!(
            "--render-scale {r}: must lie in 0.25–1"
        )));
    }
    Ok(())
}

fn gui(args: &GuiArgs) -> Result<(), Failure> {
    check_gui_flags(args)?;
    if let Some(p) = &args.scenario {
        squat_core::util::check_regular_input("scenario", p)?;
    }
    let storyboard = match &args.scenario {
        Some(p) if squat_core::flight::storyboard::is_storyboard(p) => {
            // As `squat render STORYBOARD` does: the acts set the scenario's values.
            if !args.sets.is_empty() || args.preset.is_some() || !args.compare_set.is_empty() {
                return Err(Failure::bad_input(format!(
                    "{}: --set, --preset and --compare-set do not apply to a storyboard: write them in its acts",
                    p.display()
                )));
            }
            Some(squat_core::flight::storyboard::Storyboard::load(p).map_err(Failure::bad_input)?)
        }
        _ => None,
    };
    let loaded = match &args.scenario {
        Some(_) if storyboard.is_some() => storyboard.as_ref().expect("checked").acts[0]
            .flight
            .scenario
            .clone(),
        Some(path) => StudyScenarioArgs {
            scenario: path.clone(),
            sets: args.sets.clone(),
            preset: args.preset.clone(),
        }
        .load_scenario()
        .map_err(Failure::bad_input)?,
        // The built-in, even when a file named `warehouse` lies in the current folder.
        None => {
            let sets = overrides_with_preset(args.preset.as_deref(), &args.sets)
                .map_err(Failure::bad_input)?;
            Scenario::builtin("warehouse", &sets).map_err(Failure::bad_input)?
        }
    };
    // The GUI keeps the whole telemetry of a flight for its plots.
    loaded.check_recordable().map_err(Failure::bad_input)?;
    if let Some(path) = &args.screenshot {
        // Fail before the window opens when the screenshot (or the log) cannot be written
        // or names the scenario or the other output (exit 2).
        let mut staging = Staging::new();
        staging.inputs(args.scenario.as_deref())?;
        staging.output("--screenshot", path)?;
        if let Some(log) = &args.frame_log {
            staging.output("--frame-log", log)?;
        }
    }
    let compare = if args.compare_set.is_empty() {
        None
    } else {
        let mut sets = overrides_with_preset(args.preset.as_deref(), &args.sets)
            .map_err(Failure::bad_input)?;
        sets.extend(args.compare_set.iter().cloned());
        let b = match &args.scenario {
            Some(p) => Scenario::load(p, &sets),
            None => Scenario::builtin("warehouse", &sets),
        }
        .map_err(Failure::bad_input)?;
        // Flight B is recorded whole too (its ghost and plots): the same limit as A's,
        // before the window opens.
        b.check_recordable().map_err(Failure::bad_input)?;
        Some(b)
    };
    let opts = squat::gui::GuiOptions {
        compare,
        storyboard,
        size: args.size,
        screenshot: args.screenshot.clone(),
        after_frames: args.after_frames,
        frame_log: args.frame_log.clone(),
        start_at_s: args.start_at,
        msaa: args.msaa,
        render_scale: args.render_scale,
        plots_plan: args.plots == squat_render::export::PlotsArg::Plan,
        theme: args.theme,
        ..Default::default()
    };
    squat::gui::run(loaded, opts).map_err(Failure::failed)
}

fn run(args: &RunArgs) -> Result<(), Failure> {
    if let Some(other) = &args.compare {
        squat_core::util::check_regular_input("--compare scenario", other)?;
    }
    let scenario = args.scenario.load_scenario().map_err(Failure::bad_input)?;
    if args.csv.is_some() {
        scenario.check_recordable().map_err(Failure::bad_input)?;
    }
    let compare = squat_core::flight::compare::CompareSpec {
        sets: args.compare_set.clone(),
        other: args.compare.clone(),
    };
    // Every output is reserved before the flight (an unwritable one, or one that names an
    // input or another output, is refused now with exit 2) and moved into place only once
    // all are written: none is replaced unless the command succeeds.
    let mut staging = Staging::new();
    staging
        .inputs(std::iter::once(args.scenario.scenario.as_path()).chain(args.compare.as_deref()))?;
    let csv = args
        .csv
        .as_ref()
        .map(|p| staging.output("--csv", p))
        .transpose()?;
    let json = args
        .summary_json
        .as_ref()
        .map(|p| staging.output("--summary-json", p))
        .transpose()?;
    if let Some(p) = &args.mcap {
        check_extension("--mcap", p, "mcap", "the flight is written as MCAP")?;
        scenario.check_recordable().map_err(Failure::bad_input)?;
    }
    let mcap = args
        .mcap
        .as_ref()
        .map(|p| staging.output("--mcap", p))
        .transpose()?;
    if compare.is_active() {
        let sets = overrides_with_preset(args.scenario.preset.as_deref(), &args.scenario.sets)
            .map_err(Failure::bad_input)?;
        let b = compare
            .load_b(&args.scenario.scenario, &sets)
            .map_err(Failure::bad_input)?;
        if args.csv.is_some() || args.mcap.is_some() {
            b.check_recordable().map_err(Failure::bad_input)?;
        }
        let csv_b = match &args.csv {
            Some(p) if p.as_os_str() == "-" => {
                return Err(Failure::bad_input(
                    "--csv -: with --compare-set or --compare, flight B's CSV is written beside \
                     flight A's (FILE.b.csv); give a file",
                ));
            }
            Some(p) => Some(staging.output("--csv (flight B's, FILE.b.csv)", &b_csv_path(p))?),
            None => None,
        };
        install_interrupt_handler();
        return run_compare(
            args,
            &scenario,
            &b,
            &compare.label(),
            staging,
            [csv, csv_b, json, mcap],
        );
    }
    if let (Some(tmp), Some(path)) = (&mcap, &args.mcap) {
        install_interrupt_handler();
        let (run, wall) =
            squat_core::flight::fly_recorded(&scenario, squat_core::util::interrupted)
                .map_err(Failure::bad_input)?
                .ok_or_else(Failure::interrupted)?;
        let summary = run.summary(wall);
        print_summary(args, &scenario, &summary)?;
        let h = run.history();
        let label = args.scenario.scenario.display().to_string();
        let bytes = squat_core::flight::mcap::encode_flown(&[(&label, &run)]).map_err(|e| {
            Failure::failed(format!("{}: cannot encode MCAP: {e:#}", path.display()))
        })?;
        write_outputs(args, &summary, (&csv, &h.samples, &h.real_samples), &json)?;
        write_file(tmp, |w| w.write_all(&bytes))
            .map_err(|e| Failure::failed(format!("{}: cannot write MCAP: {e}", path.display())))?;
        return staging.commit().map_err(Failure::failed);
    }
    let mut sim = Simulation::new(&scenario).map_err(Failure::bad_input)?;
    install_interrupt_handler();
    sim.set_recording(csv.is_some());
    sim.set_summary_only(csv.is_none());
    let t0 = Instant::now();
    if !sim.run_until_unless(f64::INFINITY, squat_core::util::interrupted) {
        return Err(Failure::interrupted());
    }
    let wall = t0.elapsed().as_secs_f64();
    let summary = sim.summary(wall);
    print_summary(args, &scenario, &summary)?;
    write_outputs(
        args,
        &summary,
        (&csv, sim.telemetry(), sim.real_telemetry()),
        &json,
    )?;
    staging.commit().map_err(Failure::failed)
}

/// Print a flight's summary (unless `--quiet`), headed by where its scenario came from.
fn print_summary(
    args: &RunArgs,
    scenario: &Scenario,
    summary: &squat_core::sim::Summary,
) -> Result<(), Failure> {
    if args.quiet {
        return Ok(());
    }
    let source = if scenario.is_builtin() {
        format!("built-in scenario `{}`", scenario.origin)
    } else {
        scenario.origin.clone()
    };
    squat_core::util::print_out(&format!(
        "source                 {source}\n{}",
        summary.human()
    ))
}

/// Write one flight's reserved CSV (its steps) and summary JSON.
fn write_outputs(
    args: &RunArgs,
    summary: &squat_core::sim::Summary,
    (csv, samples, real): (&Option<PathBuf>, &[Sample], &[RealSample]),
    json: &Option<PathBuf>,
) -> Result<(), Failure> {
    if let (Some(tmp), Some(path)) = (csv, &args.csv) {
        write_csv(tmp, samples, real, &path.display().to_string())?;
    }
    if let (Some(tmp), Some(path)) = (json, &args.summary_json) {
        let text = serde_json::to_string_pretty(summary).map_err(Failure::failed)?;
        write_file(tmp, |w| w.write_all(text.as_bytes())).map_err(|e| {
            Failure::failed(format!("{}: cannot write summary: {e}", path.display()))
        })?;
    }
    Ok(())
}

/// Write a flight's steps as CSV into the reserved `tmp`; errors name `what`.
fn write_csv(
    tmp: &Path,
    samples: &[Sample],
    real: &[RealSample],
    what: &str,
) -> Result<(), Failure> {
    write_file(tmp, |w| write_csv_rows(w, samples, real))
        .map_err(|e| Failure::failed(format!("{what}: cannot write CSV: {e}")))
}

/// Where `squat run --csv FILE` with a flight B writes B's CSV: `FILE.b.csv` (the
/// extension replaced: `t.csv` → `t.b.csv`).
fn b_csv_path(csv: &Path) -> PathBuf {
    csv.with_extension("b.csv")
}

/// Fly A and B, print them side by side and write the reserved outputs (A's CSV, B's CSV,
/// the JSON of both summaries), committed together.
fn run_compare(
    args: &RunArgs,
    a: &Scenario,
    b: &Scenario,
    label_b: &str,
    staging: Staging,
    [csv_a, csv_b, json, mcap]: [Option<PathBuf>; 4],
) -> Result<(), Failure> {
    use squat_core::flight::compare::{fly_pair, fly_pair_recorded, side_by_side, summaries_json};
    use squat_core::flight::mcap::encode_flown;
    let label_a = args.scenario.scenario.display().to_string();
    // With --mcap both flights are flown through `FlightRun` (their plans kept); the
    // flights are the same either way.
    let (summaries, mcap_bytes) = if mcap.is_some() {
        let [(run_a, wall_a), (run_b, wall_b)] =
            fly_pair_recorded(a, b, squat_core::util::interrupted)
                .map_err(Failure::failed)?
                .ok_or_else(Failure::interrupted)?;
        let bytes = encode_flown(&[(&label_a, &run_a), (label_b, &run_b)])
            .map_err(|e| Failure::failed(format!("--mcap: cannot encode MCAP: {e:#}")))?;
        for (tmp, run) in [(&csv_a, &run_a), (&csv_b, &run_b)] {
            if let Some(tmp) = tmp {
                let h = run.history();
                write_csv(tmp, &h.samples, &h.real_samples, "--csv")?;
            }
        }
        ((run_a.summary(wall_a), run_b.summary(wall_b)), Some(bytes))
    } else {
        let [(sim_a, wall_a), (sim_b, wall_b)] =
            fly_pair(a, b, csv_a.is_some()).map_err(Failure::failed)?;
        squat_core::util::check_interrupted()?;
        for (tmp, sim) in [(&csv_a, &sim_a), (&csv_b, &sim_b)] {
            if let Some(tmp) = tmp {
                write_csv(tmp, sim.telemetry(), sim.real_telemetry(), "--csv")?;
            }
        }
        ((sim_a.summary(wall_a), sim_b.summary(wall_b)), None)
    };
    let (sa, sb) = summaries;
    if !args.quiet {
        squat_core::util::print_out(&side_by_side(&sa, &sb, &label_a, label_b))?;
    }
    if let Some(tmp) = &json {
        let text = serde_json::to_string_pretty(&summaries_json(&sa, &sb, &label_a, label_b))
            .map_err(Failure::failed)?;
        write_file(tmp, |w| w.write_all(text.as_bytes()))
            .map_err(|e| Failure::failed(format!("--summary-json: cannot write summary: {e}")))?;
    }
    if let (Some(tmp), Some(bytes)) = (&mcap, &mcap_bytes) {
        write_file(tmp, |w| w.write_all(bytes))
            .map_err(|e| Failure::failed(format!("--mcap: cannot write MCAP: {e}")))?;
    }
    staging.commit().map_err(Failure::failed)
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Some(Command::Run(args)) => run(&args),
        Some(Command::Sweep(args)) => {
            return squat_study::cli::exit_code(squat_study::cli::sweep(&args));
        }
        Some(Command::Tune(args)) => {
            return squat_study::cli::exit_code(squat_study::cli::tune(&args));
        }
        Some(Command::Plot(args)) => {
            return squat_study::cli::exit_code(squat_study::telemetry_plot::plot(&args));
        }
        Some(Command::Render(args)) => squat_render::export::run(&args).map_err(|e| Failure {
            kind: Failure::kind_of(&e, squat_core::util::FailureKind::Failed),
            message: format!("{e:#}"),
        }),
        Some(Command::Presets) => {
            let list: String = PRESETS
                .iter()
                .map(|p| {
                    let sets: Vec<_> = p.sets.iter().map(|s| format!("--set {s}")).collect();
                    format!(
                        "{:<18} {}\n{:<18} {}\n",
                        p.name,
                        p.description,
                        "",
                        sets.join(" ")
                    )
                })
                .collect();
            squat_core::util::print_out(&list)
        }
        Some(Command::Gui(args)) => gui(&args),
        Some(Command::Analyse(args)) => return analyse::main(&args),
        None => gui(&GuiArgs {
            size: [1280, 720],
            after_frames: 60,
            msaa: 1,
            ..Default::default()
        }),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // An interrupt decides the status, whatever failed after it.
            let kind = if squat_core::util::interrupted() {
                squat_core::util::FailureKind::Interrupted
            } else {
                e.kind
            };
            eprintln!("error: {e}");
            ExitCode::from(kind.exit_code())
        }
    }
}
