//! Hostile inputs to `squat plot` (issue 26): huge finite values and subnormals (which
//! used to spin for ever), an output that is one of the CSVs plotted, special outputs.

use super::support::*;

use std::path::Path;
use std::process::{Command, Output};
use std::time::Duration;

const HEADER: &str = "t_s,position_error_m,attitude_error_rad,thrust_n,mx_nm,my_nm,mz_nm";

/// Telemetry of `n` rows where column `col` (of [`HEADER`]) holds `value(i)`.
fn telemetry(n: usize, col: usize, value: impl Fn(usize) -> String) -> String {
    let mut s = format!("{HEADER}\n");
    for i in 0..n {
        let mut row: Vec<String> = vec![format!("{}", i as f64 * 1e-3)];
        row.extend(std::iter::repeat_n("0.5".to_string(), 6));
        row[col] = value(i);
        s.push_str(&row.join(","));
        s.push('\n');
    }
    s
}

/// `squat plot` with a deadline: a hang is a failure, not a stuck test run.
fn plot_within(dir: &Path, args: &[&str], limit: Duration) -> Output {
    let child = squat()
        .current_dir(dir)
        .arg("plot")
        .args(args)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let pid = child.id().to_string();
    let (tx, rx) = std::sync::mpsc::channel();
    // Read the pipes while waiting (a figure on standard output outgrows a pipe's buffer).
    std::thread::spawn(move || tx.send(child.wait_with_output().unwrap()));
    match rx.recv_timeout(limit) {
        Ok(out) => out,
        Err(_) => {
            Command::new("kill").args(["-KILL", &pid]).status().ok();
            panic!("squat plot {args:?} did not finish within {limit:?}");
        }
    }
}

#[test]
fn huge_finite_values_and_subnormals_are_drawn_not_looped_on() {
    let dir = scratch("plot", "huge");
    let cases: Vec<(&str, String)> = vec![
        (
            "huge.csv",
            telemetry(50, 1, |i| {
                if i == 3 {
                    "1.7e308".into()
                } else {
                    "0.1".into()
                }
            }),
        ),
        (
            "both.csv",
            telemetry(50, 3, |i| {
                if i % 2 == 0 {
                    "1.7e308".into()
                } else {
                    "-1.7e308".into()
                }
            }),
        ),
        ("max.csv", telemetry(50, 4, |_| format!("{:e}", f64::MAX))),
        (
            "sub.csv",
            telemetry(50, 2, |i| {
                if i % 2 == 0 {
                    "5e-324".into()
                } else {
                    "0".into()
                }
            }),
        ),
        ("flat_sub.csv", telemetry(50, 5, |_| "2.2e-308".into())),
        ("time.csv", {
            let mut s = format!("{HEADER}\n");
            for t in ["0", "1.6e308", "1.7e308"] {
                s.push_str(&format!("{t},0.1,0.1,0.1,0.1,0.1,0.1\n"));
            }
            s
        }),
    ];
    for (name, text) in &cases {
        std::fs::write(dir.join(name), text).unwrap();
        let png = format!("{name}.png");
        // Generous: a drawing takes well under a second; the bug spun for ever.
        let o = plot_within(&dir, &[name, "--out", &png], Duration::from_secs(120));
        assert!(
            o.status.success(),
            "{name}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let bytes = std::fs::read(dir.join(&png)).unwrap();
        assert!(bytes.starts_with(b"\x89PNG"), "{name}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn an_output_that_is_a_plotted_csv_is_refused_and_kept() {
    let dir = scratch("plot", "same");
    let text = telemetry(20, 1, |_| "0.2".into());
    std::fs::write(dir.join("a.png"), &text).unwrap();
    std::fs::write(dir.join("b.csv"), &text).unwrap();
    for args in [
        vec!["a.png", "--out", "a.png"],
        vec!["b.csv", "a.png", "--out", "./a.png"],
    ] {
        let o = plot_within(&dir, &args, Duration::from_secs(120));
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(
            err.contains("also an input") && err.contains("--out"),
            "{err}"
        );
        assert_eq!(std::fs::read_to_string(dir.join("a.png")).unwrap(), text);
    }
    // Unwritable: refused before reading anything, exit 2.
    let o = plot_within(
        &dir,
        &["b.csv", "--out", "/proc/p.png"],
        Duration::from_secs(120),
    );
    assert_eq!(o.status.code(), Some(2));
    assert_eq!(entries(&dir), ["a.png", "b.csv"]);
    std::fs::remove_dir_all(&dir).ok();
}

/// The figure's name must say its format, so standard output and devices are reached
/// through a link named `.png`: written in place, the link and the device kept.
#[cfg(unix)]
#[test]
fn a_link_to_standard_output_or_a_device_is_written_in_place() {
    let dir = scratch("plot", "stdout");
    std::fs::write(dir.join("b.csv"), telemetry(20, 1, |_| "0.2".into())).unwrap();
    std::os::unix::fs::symlink("/dev/stdout", dir.join("out.png")).unwrap();
    std::os::unix::fs::symlink("/dev/null", dir.join("null.png")).unwrap();
    let o = plot_within(
        &dir,
        &["b.csv", "--out", "out.png"],
        Duration::from_secs(120),
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(o.stdout.starts_with(b"\x89PNG"));
    let o = plot_within(
        &dir,
        &["b.csv", "--out", "null.png"],
        Duration::from_secs(120),
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for link in ["out.png", "null.png"] {
        let m = std::fs::symlink_metadata(dir.join(link)).unwrap();
        assert!(m.file_type().is_symlink(), "{link} was replaced");
    }
    use std::os::unix::fs::FileTypeExt;
    assert!(
        std::fs::metadata("/dev/null")
            .unwrap()
            .file_type()
            .is_char_device()
    );
    assert_eq!(entries(&dir), ["b.csv", "null.png", "out.png"]);
    std::fs::remove_dir_all(&dir).ok();
}

/// An endless device and a file longer than any recorded flight are refused, not read
/// until memory runs out.
#[test]
fn endless_and_overlong_inputs_are_refused_within_their_limits() {
    let dir = scratch("plot", "bounded");
    let mut long = format!("{HEADER}\n");
    for i in 0..500_002 {
        long.push_str(&format!("{i},0,0,0,0,0,0\n"));
    }
    std::fs::write(dir.join("long.csv"), long).unwrap();
    let o = plot_within(
        &dir,
        &["long.csv", "--out", "l.png"],
        Duration::from_secs(300),
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("long.csv:500003") && err.contains("rows"),
        "{err}"
    );
    #[cfg(unix)]
    {
        let o = plot_within(
            &dir,
            &["/dev/zero", "--out", "z.png"],
            Duration::from_secs(300),
        );
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(
            err.contains("/dev/zero") && err.contains("at most"),
            "{err}"
        );
    }
    assert_eq!(entries(&dir), ["long.csv"]);
    std::fs::remove_dir_all(&dir).ok();
}

/// SIGTERM, SIGINT or SIGHUP while eight 500 000-row files are read: exit 130 within
/// 0.5 s, nothing written, no temporary (`plot` used to have no handler at all).
#[test]
fn a_signal_while_reading_exits_130_within_half_a_second() {
    let dir = scratch("plot", "signal");
    std::fs::write(
        dir.join("big.csv"),
        telemetry(500_000, 1, |i| format!("{i}")),
    )
    .unwrap();
    for signal in ["-TERM", "-INT", "-HUP"] {
        let mut c = squat();
        c.current_dir(&dir)
            .arg("plot")
            .args(std::iter::repeat_n("big.csv", 8))
            .args(["--out", "p.png"]);
        // Ready once the figure is reserved: the files are being read.
        let (o, took) = signal_when(c, signal, || entries(&dir).len() == 2);
        assert_eq!(o.status.code(), Some(130), "{signal}: {}", stderr(&o));
        assert!(took < Duration::from_millis(500), "{signal}: {took:?}");
        assert_eq!(entries(&dir), ["big.csv"], "{signal}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// Negative numbers to `plot`'s numeric flags name the flag.
#[test]
fn negative_numbers_name_their_flag() {
    let dir = scratch("plot", "negative");
    std::fs::write(dir.join("t.csv"), telemetry(10, 1, |_| "0.1".into())).unwrap();
    for (args, flag) in [
        (vec!["--dpi", "-3"], "--dpi"),
        (vec!["--size", "-3x5in"], "--size"),
        (vec!["--size", "-640x480"], "--size"),
    ] {
        let mut all = vec!["t.csv", "--out", "p.png"];
        all.extend(args.iter().copied());
        let o = plot_within(&dir, &all, Duration::from_secs(30));
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(
            err.contains(flag) && !err.contains("unexpected argument"),
            "{args:?}: {err}"
        );
        assert_eq!(entries(&dir), ["t.csv"], "{args:?}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// Eight files of 100 000 rows are held as 7 numbers a row, one file's text at a time:
/// peak memory stays under the bound README states (64 MiB + twice the largest file +
/// 112 bytes a row); a file of 48 MB of newlines takes about its own size. (Measured:
/// 76 MB and 58 MB; eight large files each under the size limit used to take 3.7 GB.)
#[cfg(unix)]
#[test]
fn peak_memory_stays_within_the_stated_bound() {
    let dir = scratch("plot", "memory");
    let text = telemetry(100_000, 1, |i| format!("{}", (i as f64 * 1e-3).sin()));
    std::fs::write(dir.join("t.csv"), &text).unwrap();
    let mut args = vec!["plot"];
    args.extend(["t.csv"; 8]);
    args.extend(["--out", "t.png"]);
    let (o, rss) = output_and_peak_rss(&dir, &args);
    assert!(o.status.success(), "{}", stderr(&o));
    let bound = (64 << 20) + 2 * text.len() as u64 + 112 * 8 * 100_000;
    eprintln!("plot 8 × 100 000 rows: peak {rss} bytes (bound {bound})");
    assert!(rss < bound, "peak {rss} bytes, bound {bound}");

    assert_newlines_refused_within_their_size(&dir, HEADER, "plot", "nl.png", || {
        output_and_peak_rss(&dir, &["plot", "nl.csv", "--out", "nl.png"])
    });
    std::fs::remove_dir_all(&dir).ok();
}
