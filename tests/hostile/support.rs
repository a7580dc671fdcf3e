//! What every hostile-input test shares: the binary, a scratch folder, a folder's listing,
//! a copy of a shipped scenario, a short storyboard.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The `squat` binary under test.
pub fn squat() -> Command {
    Command::new(env!("CARGO_BIN_EXE_squat"))
}

/// An empty scratch folder, `squat-hostile-GROUP-NAME-PID` in the temporary folder.
pub fn scratch(group: &str, name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!(
        "squat-hostile-{group}-{name}-{}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The names in `dir`, sorted (temporaries left behind would show here).
pub fn entries(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

/// A copy of the warehouse scenario as `dir/s.toml`.
pub fn scenario_in(dir: &Path) -> PathBuf {
    let s = dir.join("s.toml");
    std::fs::copy(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/warehouse.toml"),
        &s,
    )
    .unwrap();
    s
}

/// A command's standard error as text.
pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A valid one-act storyboard of 1 s over the warehouse.
pub const SHORT: &str =
    "title = \"ok\"\nscenario = \"warehouse\"\n\n[[act]]\ntitle = \"short\"\nduration = 1.0\n";
