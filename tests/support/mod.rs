//! What the root test binaries share: the `squat` binary, a scratch folder, a run that
//! must succeed or must be refused, and files read back (text, JSON, a folder's names).
//! Each binary uses a part of it (`mod support;`), hence `dead_code` is allowed.
#![allow(dead_code)]

use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The `squat` binary under test.
pub fn squat() -> Command {
    Command::new(env!("CARGO_BIN_EXE_squat"))
}

/// Run `squat` with `args` (flags and paths) and return what it did.
pub fn squat_with(args: &[&dyn AsRef<OsStr>]) -> Output {
    squat()
        .args(args.iter().map(|a| a.as_ref()))
        .output()
        .unwrap()
}

/// An empty scratch folder, `squat-BINARY-NAME-PID` in the temporary folder (emptied if
/// an earlier run left it).
pub fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!(
        "squat-{}-{name}-{}",
        env!("CARGO_CRATE_NAME"),
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A command's standard output as text.
pub fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// A command's standard error as text.
pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// `out`, once asserted that its command succeeded (its output shown when not).
pub fn ok(out: Output) -> Output {
    assert!(
        out.status.success(),
        "status {:?}\n{}\n{}",
        out.status,
        stdout(&out),
        stderr(&out)
    );
    out
}

/// Assert that `out` is a refusal as bad input (exit 2) whose error names `needle`;
/// `what` says which case it was. Returns the error text.
pub fn refused(out: &Output, needle: &str, what: &dyn std::fmt::Debug) -> String {
    let err = stderr(out);
    assert_eq!(out.status.code(), Some(2), "{what:?}: {err}");
    assert!(err.contains(needle), "{what:?}: {err}");
    err
}

/// A file's text (panics naming the file).
pub fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// A JSON file's document (panics naming the file).
pub fn read_json(p: &Path) -> serde_json::Value {
    serde_json::from_str(&read(p)).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// The names in `dir`, sorted (temporaries left behind would show here).
pub fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

/// Assert that no temporary (a name with `.tmp` in it) is left in `dir`.
pub fn assert_no_temporaries(dir: &Path) {
    let left: Vec<String> = names(dir)
        .into_iter()
        .filter(|n| n.contains(".tmp"))
        .collect();
    assert!(
        left.is_empty(),
        "temporaries left in {}: {left:?}",
        dir.display()
    );
}
