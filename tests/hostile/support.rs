//! What every hostile-input test shares: the binary, a scratch folder, a folder's listing,
//! a copy of a shipped scenario, a short storyboard.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

pub use crate::common::{names as entries, squat, stderr};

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

/// A valid one-act storyboard of 1 s over the warehouse.
pub const SHORT: &str =
    "title = \"ok\"\nscenario = \"warehouse\"\n\n[[act]]\ntitle = \"short\"\nduration = 1.0\n";

/// Start `cmd`, wait (up to 60 s) until `ready()`, send `signal` (`-TERM`, `-INT`,
/// `-HUP`), and return its output and how long it took to exit after the signal.
/// Panics if it was never ready or exited before the signal.
pub fn signal_when(
    mut cmd: Command,
    signal: &str,
    ready: impl Fn() -> bool,
) -> (Output, std::time::Duration) {
    use std::time::{Duration, Instant};
    let mut child = cmd
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    while !ready() {
        if let Some(status) = child.try_wait().unwrap() {
            let out = child.wait_with_output().unwrap();
            panic!("exited ({status}) before it was ready: {}", stderr(&out));
        }
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "never ready in 60 s"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    let ok = Command::new("kill")
        .args([signal, &child.id().to_string()])
        .status()
        .unwrap();
    assert!(ok.success());
    let t1 = Instant::now();
    // Waiting for the exit, not for the pipes (a grandchild such as ffmpeg may hold them).
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        std::thread::sleep(Duration::from_millis(2));
    };
    let took = t1.elapsed();
    let mut out = child.wait_with_output().unwrap();
    out.status = status;
    (out, took)
}

/// The size of the largest file in `dir` whose name is not one of `except`.
pub fn largest_other(dir: &Path, except: &[&str]) -> u64 {
    std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| !except.contains(&e.file_name().to_string_lossy().as_ref()))
        .filter_map(|e| e.metadata().ok().map(|m| m.len()))
        .max()
        .unwrap_or(0)
}

/// Run `squat ARGS` in `dir` to its end and return its output and its peak resident
/// memory in bytes, as GNU time (`/usr/bin/time`, Debian package `time`) measures it:
/// squat is forked from that small process, so its `ru_maxrss` is its own (forked from
/// the test process, whose memory other tests share, it would start at that size).
/// Panics when GNU time is missing.
pub fn output_and_peak_rss(dir: &Path, args: &[&str]) -> (Output, u64) {
    let report = dir.join(format!("peak-rss-{}.txt", std::process::id()));
    let out = Command::new("/usr/bin/time")
        .arg("-o")
        .arg(&report)
        .args(["-f", "%M"])
        .arg(env!("CARGO_BIN_EXE_squat"))
        .args(args)
        .current_dir(dir)
        .output()
        .expect("GNU time (/usr/bin/time, Debian package `time`) runs squat");
    let text = std::fs::read_to_string(&report).unwrap();
    std::fs::remove_file(&report).unwrap();
    // With a non-zero exit GNU time writes "Command exited with non-zero status N" first.
    let kib: u64 = text
        .lines()
        .last()
        .and_then(|l| l.trim().parse().ok())
        .unwrap_or_else(|| panic!("GNU time reported {text:?}"));
    (out, kib * 1024)
}

/// A header and 48 MiB of newlines as `dir/nl.csv`; `run()` reads it and must refuse it
/// (exit 2) holding about the file's size (peak under 32 MiB + twice the file) and leave
/// no `output` behind. The peak is printed under `what`.
pub fn assert_newlines_refused_within_their_size(
    dir: &Path,
    header: &str,
    what: &str,
    output: &str,
    run: impl FnOnce() -> (Output, u64),
) {
    let newlines = 48 << 20;
    std::fs::write(
        dir.join("nl.csv"),
        format!("{header}\n{}", "\n".repeat(newlines)),
    )
    .unwrap();
    let (o, rss) = run();
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    eprintln!("{what} {newlines} newlines: peak {rss} bytes");
    assert!(rss < (32 << 20) + 2 * newlines as u64, "peak {rss} bytes");
    assert!(!dir.join(output).exists());
}
