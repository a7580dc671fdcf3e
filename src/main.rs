//! `squat`: fly, plan, show and render quadrotor scenarios.
//!
//! With no subcommand it opens the GUI on the built-in warehouse scenario.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use clap::{Args, Parser, Subcommand};
use squat::scenario::{PRESETS, Scenario, preset};
use squat::sim::{Simulation, write_csv};

/// Smooth QUadrotor Agile Trajectory planning.
#[derive(Parser)]
#[command(name = "squat", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Fly a scenario headlessly and print a summary.
    Run(RunArgs),
    /// List the named gain presets.
    Presets,
    /// Render a still PNG, a GIF / MP4 animation or PNG frames of a flight, headlessly.
    Render(squat::export::RenderArgs),
}

/// Options shared by every command that loads a scenario.
#[derive(Args, Clone, Debug)]
pub struct ScenarioArgs {
    /// Scenario file (TOML), or the name of a built-in scenario (`warehouse`, `aggressive`).
    #[arg(value_name = "SCENARIO")]
    scenario: PathBuf,
    /// Override a scenario key by its dotted path, e.g. `--set controller.kp=100`.
    /// May be repeated; applied in order, after any preset.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    sets: Vec<String>,
    /// Apply a named gain preset (see `squat presets`).
    #[arg(long, value_name = "NAME")]
    preset: Option<String>,
}

impl ScenarioArgs {
    fn load(&self) -> Result<Scenario, String> {
        let mut sets = Vec::new();
        if let Some(name) = &self.preset {
            let p = preset(name).ok_or_else(|| {
                let names: Vec<_> = PRESETS.iter().map(|p| p.name).collect();
                format!(
                    "--preset {name}: no such preset (known: {})",
                    names.join(", ")
                )
            })?;
            sets.extend(p.sets.iter().map(|s| s.to_string()));
        }
        sets.extend(self.sets.iter().cloned());
        Scenario::load(&self.scenario, &sets).map_err(|e| e.to_string())
    }
}

#[derive(Args)]
struct RunArgs {
    #[command(flatten)]
    scenario: ScenarioArgs,
    /// Write every controller step as CSV (t, p, v, q, ω, reference, errors, T, M).
    #[arg(long, value_name = "FILE")]
    csv: Option<PathBuf>,
    /// Write the summary as JSON.
    #[arg(long, value_name = "FILE")]
    summary_json: Option<PathBuf>,
    /// Print nothing but errors.
    #[arg(long, short)]
    quiet: bool,
}

fn run(args: &RunArgs) -> Result<(), String> {
    let scenario = args.scenario.load()?;
    let mut sim = Simulation::new(&scenario).map_err(|e| e.to_string())?;
    sim.set_recording(args.csv.is_some());
    let t0 = Instant::now();
    sim.run_to_end();
    let wall = t0.elapsed().as_secs_f64();
    let summary = sim.summary(wall);
    if !args.quiet {
        print!("{}", summary.human());
    }
    if let Some(path) = &args.csv {
        write_csv(path, sim.telemetry())
            .map_err(|e| format!("{}: cannot write CSV: {e}", path.display()))?;
    }
    if let Some(path) = &args.summary_json {
        let json = serde_json::to_string_pretty(&summary).map_err(|e| e.to_string())?;
        squat::util::write_atomic(path, |w| w.write_all(json.as_bytes()))
            .map_err(|e| format!("{}: cannot write summary: {e}", path.display()))?;
    }
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Some(Command::Run(args)) => run(&args),
        Some(Command::Render(args)) => squat::export::run(&args).map_err(|e| format!("{e:#}")),
        Some(Command::Presets) => {
            for p in PRESETS {
                println!("{:<18} {}", p.name, p.description);
                println!(
                    "{:<18} {}",
                    "",
                    p.sets
                        .iter()
                        .map(|s| format!("--set {s}"))
                        .collect::<Vec<_>>()
                        .join(" ")
                );
            }
            Ok(())
        }
        None => Err("the GUI is not built yet: use `squat run SCENARIO`".to_string()),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
    }
}
