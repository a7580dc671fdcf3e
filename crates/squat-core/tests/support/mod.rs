//! Set-up shared by `squat-core`'s integration tests.

#![allow(dead_code)]

use std::path::{Path, PathBuf};

/// A path inside the workspace root (where `scenarios/` lives), whatever the working
/// directory the test runs in.
pub fn repo(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .join(rel)
}

/// A path inside this crate (`tests/fuzz_corpus`).
pub fn krate(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
}

/// The shipped scenario `scenarios/NAME.toml` with the `--set` lines `sets` (panics with
/// the loader's message).
pub fn load(name: &str, sets: &[&str]) -> squat_core::scenario::Scenario {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    squat_core::scenario::Scenario::load(&repo(&format!("scenarios/{name}.toml")), &sets)
        .unwrap_or_else(|e| panic!("{name}: {e}"))
}

/// Fly `sc` to its end without recording telemetry; its summary.
pub fn fly_summary(sc: &squat_core::scenario::Scenario) -> squat_core::sim::Summary {
    let mut sim = squat_core::sim::Simulation::new(sc).unwrap_or_else(|e| panic!("{e}"));
    sim.set_recording(false);
    sim.run_to_end();
    sim.summary(0.0)
}
