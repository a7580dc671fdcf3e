//! The scenario files of the GUI: the picker's catalog (built-ins and `*.toml` files), the
//! paths typed into "open file", "save as" and "save session", and the writing of a
//! scenario or a session (storyboard) to them.

use std::path::{Path, PathBuf};

use super::live::LiveFlight;
use squat_core::scenario::{BUILTIN, Scenario};

/// An I/O error as a status message naming `path`.
fn io_error(path: &Path) -> impl Fn(std::io::Error) -> String + '_ {
    move |e| format!("{}: {e}", path.display())
}

/// Where a scenario of the picker comes from.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ScenarioSource {
    /// Built into the binary, by name ([`BUILTIN`]).
    Builtin(String),
    /// A TOML file.
    File(PathBuf),
}

impl ScenarioSource {
    /// What the picker shows.
    pub fn label(&self) -> String {
        match self {
            ScenarioSource::Builtin(n) => format!("{n} (built-in)"),
            ScenarioSource::File(p) => p.display().to_string(),
        }
    }

    /// Load it (no overrides).
    pub fn load(&self) -> Result<Scenario, String> {
        match self {
            ScenarioSource::Builtin(n) => Scenario::builtin(n, &[]),
            ScenarioSource::File(p) => Scenario::load(p, &[]),
        }
        .map_err(|e| e.to_string())
    }
}

/// The scenarios the picker offers: every built-in, then every `*.toml` in `dir` (sorted)
/// when that folder exists.
fn scenario_catalog(dir: &Path) -> Vec<ScenarioSource> {
    let mut list: Vec<ScenarioSource> = BUILTIN
        .iter()
        .map(|(n, _)| ScenarioSource::Builtin(n.to_string()))
        .collect();
    if let Ok(entries) = std::fs::read_dir(dir) {
        let mut files: Vec<PathBuf> = entries
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.is_file() && p.extension().is_some_and(|x| x == "toml"))
            .collect();
        files.sort();
        list.extend(files.into_iter().map(ScenarioSource::File));
    }
    list
}

/// The picker and the typed paths.
#[derive(Clone, Debug)]
pub struct ScenarioFiles {
    /// Scenarios the picker offers.
    pub catalog: Vec<ScenarioSource>,
    /// Index of the catalog entry in use, if the scenario came from it.
    pub selected: Option<usize>,
    /// The path typed into "open file".
    pub open_path: String,
    /// The path typed into "save as".
    pub save_path: String,
    /// The path typed into "save session" (a storyboard).
    pub session_path: String,
}

impl ScenarioFiles {
    /// The picker listing the built-ins, `scenario_dir` and the current folder, with the
    /// entry `origin` (a scenario's [`Scenario::origin`]) selected when listed.
    pub fn new(scenario_dir: &Path, origin: &str) -> Self {
        let mut catalog = scenario_catalog(scenario_dir);
        // Scenarios of the current folder too (what "Save as scenario" writes by default).
        for src in scenario_catalog(Path::new(".")) {
            if !catalog.contains(&src) {
                catalog.push(src);
            }
        }
        let selected = catalog.iter().position(|c| match c {
            ScenarioSource::Builtin(n) => *n == origin,
            ScenarioSource::File(p) => p.display().to_string() == origin,
        });
        Self {
            catalog,
            selected,
            open_path: String::new(),
            save_path: "my_scenario.toml".into(),
            session_path: "session.toml".into(),
        }
    }

    /// The catalog entry for the path (or built-in name) `path`, if listed.
    pub fn position_of(&self, path: &str) -> Option<usize> {
        self.catalog.iter().position(|c| match c {
            ScenarioSource::File(p) => p == Path::new(path),
            ScenarioSource::Builtin(n) => *n == path,
        })
    }

    /// Check `edited` and write it as TOML to the "save as" path, atomically, with a header
    /// naming `based_on`; the file is read back through [`Scenario::load`] and offered by
    /// the picker. Returns the status message: `Ok` on success, `Err` on a failure.
    pub fn save_scenario(&mut self, edited: &Scenario, based_on: &str) -> Result<String, String> {
        let path = PathBuf::from(self.save_path.trim());
        if path.as_os_str().is_empty() {
            return Err("type a file name to save to".into());
        }
        if let Err((key, msg)) = edited.validate() {
            return Err(format!("not saved: {key} {msg}"));
        }
        let text = edited.to_toml().map_err(|e| format!("not saved: {e}"))?;
        let header = format!("# Saved from the SQuAT GUI (based on {based_on}).\n");
        let written = squat_core::util::write_atomic(&path, |w| {
            w.write_all(header.as_bytes())?;
            w.write_all(text.as_bytes())
        });
        match written
            .map_err(|e| e.to_string())
            .and_then(|()| Scenario::load(&path, &[]).map_err(|e| e.to_string()))
        {
            Ok(_) => {
                // The picker offers what was saved.
                let src = ScenarioSource::File(path.clone());
                if !self.catalog.contains(&src) {
                    self.catalog.push(src);
                }
                Ok(format!("saved {}", path.display()))
            }
            Err(e) => Err(format!("{}: {e}", path.display())),
        }
    }

    /// Save the flight of `sim` — its scenario and every recorded change — as a storyboard
    /// at the "save session" path, with the scenario beside it (`NAME.scenario.toml`) and
    /// the flight so far as MCAP (`NAME.mcap`, as `squat run --mcap` writes it). The three
    /// are written together (all or none replaced) and the storyboard is read back. Returns the status message:
    /// `Ok` on success, `Err` on a failure.
    pub fn save_session(&self, sim: &mut LiveFlight) -> Result<String, String> {
        let path = PathBuf::from(self.session_path.trim());
        if path.as_os_str().is_empty() {
            return Err("type a file name for the session".into());
        }
        sim.sync();
        let stem = path
            .file_stem()
            .map_or_else(|| "session".into(), |s| s.to_string_lossy().into_owned());
        let scenario_name = format!("{stem}.scenario.toml");
        let scenario_path = path.with_file_name(&scenario_name);
        let flight = sim.flight();
        let duration = sim.time().max(sim.period());
        let mcap_path = path.with_file_name(format!("{stem}.mcap"));
        let result = (|| -> Result<(), String> {
            let scenario_text = flight.scenario.to_toml().map_err(|e| e.to_string())?;
            let sb = squat_core::flight::storyboard::session_toml(
                &scenario_name,
                &flight,
                &format!("Session on {}", flight.scenario.name),
                duration,
            )?;
            // The flight so far as MCAP (Foxglove, PlotJuggler), beside the session.
            let stats = sim.planner_stats();
            let mcap = squat_core::flight::mcap::to_mcap(&[squat_core::flight::mcap::McapRun {
                prefix: "",
                label: &flight.scenario.name,
                history: sim.history(),
                planner: stats.as_ref(),
            }])
            .map_err(|e| format!("{}: {e:#}", mcap_path.display()))?;
            // The three files are written together: all or none replaced.
            let mut staging = squat_core::util::Staging::new();
            let tmp_scenario = staging
                .file(&scenario_path)
                .map_err(io_error(&scenario_path))?;
            let tmp_session = staging.file(&path).map_err(io_error(&path))?;
            let tmp_mcap = staging.file(&mcap_path).map_err(io_error(&mcap_path))?;
            squat_core::util::write_file(&tmp_scenario, |w| {
                w.write_all(b"# Scenario of a session saved from the SQuAT GUI.\n")?;
                w.write_all(scenario_text.as_bytes())
            })
            .map_err(io_error(&scenario_path))?;
            squat_core::util::write_file(&tmp_session, |w| {
                w.write_all(
                    b"# Session saved from the SQuAT GUI: squat render or squat gui it.\n",
                )?;
                w.write_all(sb.as_bytes())
            })
            .map_err(io_error(&path))?;
            squat_core::util::write_file(&tmp_mcap, |w| w.write_all(&mcap))
                .map_err(io_error(&mcap_path))?;
            staging.commit().map_err(io_error(&path))?;
            squat_core::flight::storyboard::Storyboard::load(&path)
                .map(|_| ())
                .map_err(|e| e.to_string())
        })();
        match result {
            Ok(()) => Ok(format!(
                "session saved: {} (flight: {})",
                path.display(),
                mcap_path.display()
            )),
            Err(e) => Err(format!("session not saved: {e}")),
        }
    }
}
