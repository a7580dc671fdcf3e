//! Hostile inputs to `squat gui` (issue 26) refused before the window opens: `--set` and
//! `--preset` on a storyboard (accepted and ignored before, exit 0), as `squat render`
//! refuses them; a screenshot that is the scenario or the frame log.

use super::support::*;

use std::path::Path;

#[test]
fn set_and_preset_on_a_storyboard_are_refused_as_render_refuses_them() {
    let dir = scratch("gui", "storyboard");
    std::fs::write(dir.join("sb.toml"), SHORT).unwrap();
    for extra in [
        vec!["--set", "controller.kp=nan"],
        vec!["--preset", "nope"],
        vec!["--preset", "stable"],
        vec!["--compare-set", "controller.kp=50"],
    ] {
        for command in ["gui", "render"] {
            let mut args = vec![command, "sb.toml"];
            if command == "render" {
                args.extend(["--out", "x.gif"]);
            }
            args.extend(extra.iter().copied());
            let o = squat()
                .current_dir(&dir)
                .args(&args)
                // No display: had it not been refused, the window could not open either.
                .env_remove("DISPLAY")
                .env_remove("WAYLAND_DISPLAY")
                .output()
                .unwrap();
            let err = String::from_utf8_lossy(&o.stderr);
            assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
            assert!(
                err.contains("do not apply to a storyboard"),
                "{args:?}: {err}"
            );
        }
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[cfg(unix)]
#[test]
fn a_screenshot_onto_the_scenario_or_the_frame_log_is_refused() {
    let dir = scratch("gui", "screenshot");
    std::fs::copy(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/warehouse.toml"),
        dir.join("s.toml"),
    )
    .unwrap();
    std::os::unix::fs::symlink("s.toml", dir.join("s.png")).unwrap();
    std::os::unix::fs::symlink("a.png", dir.join("log.csv")).unwrap();
    let cases = [
        (
            vec![
                "gui",
                "s.toml",
                "--screenshot",
                "a.png",
                "--frame-log",
                "log.csv",
            ],
            "two outputs",
        ),
        (
            vec!["gui", "s.toml", "--screenshot", "s.png"],
            "also an input",
        ),
    ];
    for (args, says) in cases {
        let o = squat()
            .current_dir(&dir)
            .args(&args)
            .env_remove("DISPLAY")
            .env_remove("WAYLAND_DISPLAY")
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(says), "{args:?}: {err}");
    }
    assert!(
        std::fs::read_to_string(dir.join("s.toml"))
            .unwrap()
            .contains("[controller]")
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// Negative numbers to numeric flags name the flag, before the window opens.
#[test]
fn negative_numbers_name_their_flag() {
    for (args, flag) in [
        (vec!["gui", "--start-at", "-1"], "--start-at"),
        (vec!["gui", "--size", "-5x3"], "--size"),
        (vec!["gui", "--render-scale", "-0.5"], "--render-scale"),
        (vec!["gui", "--msaa", "-1"], "--msaa"),
        (
            vec!["gui", "--screenshot", "x.png", "--after-frames", "-1"],
            "--after-frames",
        ),
    ] {
        let o = squat()
            .args(&args)
            .env_remove("DISPLAY")
            .env_remove("WAYLAND_DISPLAY")
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(
            err.contains(flag) && !err.contains("unexpected argument"),
            "{args:?}: {err}"
        );
    }
}

/// Flight B of `gui --compare-set` is held to the recorded-step limit as flight A is,
/// before the window opens (it used to reach the window: exit 1 without a display).
#[test]
fn flight_b_past_the_recorded_step_limit_is_refused_before_the_window() {
    for sets in [
        ["--set", "sim.duration=600"],
        ["--compare-set", "sim.duration=600"],
    ] {
        let o = squat()
            .args(["gui", "warehouse"])
            .args(sets)
            .env_remove("DISPLAY")
            .env_remove("WAYLAND_DISPLAY")
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{sets:?}: {err}");
        assert!(err.contains("recorded controller steps"), "{sets:?}: {err}");
    }
}
