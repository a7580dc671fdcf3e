//! Hostile inputs to `squat render` (issue 26) that are refused before any rendering (no
//! graphics adapter needed): a storyboard act past the recorded-step limit (it used to
//! abort on a 7.7 GB allocation), an output that is the scenario or storyboard.

use super::support::*;

use std::path::Path;
use std::process::{Command, Output};

fn render(dir: &Path, args: &[&str]) -> Output {
    squat()
        .current_dir(dir)
        .arg("render")
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn a_storyboard_act_past_the_recorded_step_limit_is_refused_before_any_work() {
    let dir = scratch("render", "limit");
    for (name, text, key) in [
        (
            "rate.toml",
            "title = \"big\"\nscenario = \"warehouse\"\nset = [\"sim.controller_rate_hz=32000\", \"sim.dt=0.00003125\"]\n\n[[act]]\ntitle = \"long\"\nduration = 600.0\n",
            "act.0.duration",
        ),
        (
            "set.toml",
            "title = \"big\"\nscenario = \"warehouse\"\n\n[[act]]\ntitle = \"long\"\nset = [\"sim.controller_rate_hz=32000\", \"sim.dt=0.00003125\", \"sim.duration=600\"]\n",
            "act.0.set",
        ),
        (
            "ghost.toml",
            "title = \"big\"\nscenario = \"warehouse\"\n\n[[act]]\ntitle = \"ghost\"\nduration = 600.0\ncompare_set = [\"sim.controller_rate_hz=32000\", \"sim.dt=0.00003125\"]\n",
            "act.0.duration",
        ),
    ] {
        std::fs::write(dir.join(name), text).unwrap();
        let o = render(&dir, &[name, "--out", "x.gif"]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{name}: {err}");
        assert!(
            err.contains(key) && err.contains("recorded controller steps"),
            "{name}: {err}"
        );
        assert!(!dir.join("x.gif").exists());
        assert!(entries(&dir).iter().all(|n| !n.ends_with(".tmp")), "{name}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[cfg(unix)]
#[test]
fn an_output_that_is_the_scenario_or_the_storyboard_is_refused() {
    let dir = scratch("render", "same");
    std::fs::write(dir.join("sb.toml"), SHORT).unwrap();
    std::fs::copy(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/warehouse.toml"),
        dir.join("s.toml"),
    )
    .unwrap();
    std::os::unix::fs::symlink("sb.toml", dir.join("sb.gif")).unwrap();
    std::os::unix::fs::symlink("s.toml", dir.join("s.png")).unwrap();
    for args in [
        vec!["sb.toml", "--out", "sb.gif"],
        vec!["s.toml", "--out", "s.png"],
        vec!["s.toml", "--out", "s.png", "--at", "0.1"],
    ] {
        let o = render(&dir, &args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(
            err.contains("also an input") && err.contains("--out"),
            "{err}"
        );
    }
    assert_eq!(std::fs::read_to_string(dir.join("sb.toml")).unwrap(), SHORT);
    assert!(
        std::fs::read_to_string(dir.join("s.toml"))
            .unwrap()
            .contains("[controller]")
    );
    assert_eq!(entries(&dir), ["s.png", "s.toml", "sb.gif", "sb.toml"]);
    std::fs::remove_dir_all(&dir).ok();
}

/// A storyboard is read once within its limit; its `scenario` may not be a FIFO (each act
/// reads it again).
#[cfg(unix)]
#[test]
fn a_storyboard_is_bounded_and_its_scenario_must_be_a_file() {
    let dir = scratch("render", "bounded");
    assert!(
        Command::new("mkfifo")
            .arg(dir.join("fifo"))
            .status()
            .unwrap()
            .success()
    );
    std::fs::write(
        dir.join("sb.toml"),
        SHORT.replace("scenario = \"warehouse\"", "scenario = \"fifo\""),
    )
    .unwrap();
    let o = render(&dir, &["sb.toml", "--out", "x.gif"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("`scenario`") && err.contains("not a regular file"),
        "{err}"
    );
    // Over 4 MiB of storyboard (a long comment): refused by its size.
    let big = format!("{SHORT}#{}\n", "x".repeat(4 << 20));
    std::fs::write(dir.join("big.toml"), big).unwrap();
    let e = squat_core::flight::storyboard::Storyboard::load(&dir.join("big.toml")).unwrap_err();
    assert!(e.to_string().contains("at most 4194304"), "{e}");
    assert!(!dir.join("x.gif").exists());
    std::fs::remove_dir_all(&dir).ok();
}

/// Negative numbers to numeric flags name the flag.
#[test]
fn negative_numbers_name_their_flag() {
    let dir = scratch("render", "negative");
    for (args, flag) in [
        (vec!["warehouse", "--out", "x.gif", "--fps", "-2"], "--fps"),
        (vec!["warehouse", "--out", "x.png", "--at", "-1"], "--at"),
        (
            vec!["warehouse", "--out", "x.gif", "--duration", "-1"],
            "--duration",
        ),
        (
            vec!["warehouse", "--out", "x.png", "--size", "-3x5"],
            "--size",
        ),
        (
            vec!["warehouse", "--out", "x.png", "--msaa", "-4"],
            "--msaa",
        ),
    ] {
        let o = render(&dir, &args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(
            err.contains(flag) && !err.contains("unexpected argument"),
            "{args:?}: {err}"
        );
    }
    assert!(entries(&dir).is_empty());
    std::fs::remove_dir_all(&dir).ok();
}

/// SIGTERM, SIGINT or SIGHUP during an animation: exit 130 within 0.5 s, the old output
/// kept, no temporary.
#[test]
fn a_signal_during_an_animation_exits_130_within_half_a_second() {
    let dir = scratch("render", "signal");
    std::fs::write(dir.join("a.gif"), "old").unwrap();
    for signal in ["-TERM", "-INT", "-HUP"] {
        let mut c = squat();
        c.current_dir(&dir).args([
            "render",
            "warehouse",
            "--out",
            "a.gif",
            "--size",
            "96x64",
            "--duration",
            "30",
            "-q",
        ]);
        let (o, took) = signal_when(c, signal, || entries(&dir).len() == 2);
        assert_eq!(o.status.code(), Some(130), "{signal}: {}", stderr(&o));
        assert!(
            took < std::time::Duration::from_millis(500),
            "{signal}: {took:?}"
        );
        assert_eq!(entries(&dir), ["a.gif"], "{signal}");
        assert_eq!(std::fs::read_to_string(dir.join("a.gif")).unwrap(), "old");
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// A scenario past its size limit is refused by its size before it is read, by `render`
/// as by `run` (`render` used to read 68 MB whole twice, 1.7 GB and 5.8 s, first).
#[test]
fn a_scenario_past_its_size_limit_is_refused_before_it_is_read() {
    let dir = scratch("render", "big-scenario");
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/warehouse.toml"),
    )
    .unwrap();
    std::fs::write(
        dir.join("s.toml"),
        format!("{text}\n#{}\n", "x".repeat(64 << 20)),
    )
    .unwrap();
    for cmd in [
        vec!["render", "s.toml", "--out", "x.png"],
        vec!["run", "s.toml"],
    ] {
        let t0 = std::time::Instant::now();
        let o = squat().current_dir(&dir).args(&cmd).output().unwrap();
        let took = t0.elapsed();
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{cmd:?}: {err}");
        assert!(
            err.contains("MiB") || err.contains("bytes"),
            "{cmd:?}: {err}"
        );
        assert!(
            took < std::time::Duration::from_secs(1),
            "{cmd:?}: refused after {took:?}"
        );
    }
    assert_eq!(entries(&dir), ["s.toml"]);
    std::fs::remove_dir_all(&dir).ok();
}
