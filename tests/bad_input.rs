//! Bad scenario input gets an error naming the origin, line and key.

use std::path::Path;

use squat::scenario::Scenario;

const BASE: &str = include_str!("../scenarios/warehouse.toml");

fn err(text: &str, sets: &[&str]) -> String {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    Scenario::from_toml(text, "test.toml", &sets)
        .expect_err("should be refused")
        .to_string()
}

#[test]
fn unknown_key_names_line_and_key() {
    let text = BASE.replace("kp = 100.0", "kpp = 100.0");
    let e = err(&text, &[]);
    let line = text.lines().position(|l| l.starts_with("kpp")).unwrap() + 1;
    assert!(e.contains(&format!("test.toml:{line}:")), "{e}");
    assert!(e.contains("kpp"), "{e}");
}

#[test]
fn wrong_type_is_refused() {
    let e = err(&BASE.replace("mass = 0.25", "mass = \"heavy\""), &[]);
    assert!(e.contains("test.toml:") && e.contains("mass"), "{e}");
}

#[test]
fn missing_required_key() {
    let e = err(&BASE.replace("goal = [9.0, 1.0, 4.0]", ""), &[]);
    assert!(e.contains("goal"), "{e}");
}

#[test]
fn syntax_error_has_line() {
    let e = err(&BASE.replace("mass = 0.25", "mass = = 0.25"), &[]);
    let line = BASE
        .lines()
        .position(|l| l.starts_with("mass = 0.25"))
        .unwrap()
        + 1;
    assert!(e.contains(&format!("test.toml:{line}:")), "{e}");
}

#[test]
fn impossible_values() {
    for (from, to, key) in [
        ("mass = 0.25", "mass = -1.0", "vehicle.mass"),
        ("mass = 0.25", "mass = nan", "vehicle.mass"),
        (
            "inertia = [2.5e-4, 2.5e-4, 4.5e-4]",
            "inertia = [2.5e-4, -2.5e-4, 4.5e-4]",
            "vehicle.inertia",
        ),
        (
            "inertia = [2.5e-4, 2.5e-4, 4.5e-4]",
            "inertia = [[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 1.0]]",
            "vehicle.inertia",
        ),
        ("dt = 0.001", "dt = 0.0", "sim.dt"),
        (
            "start = [1.0, 1.0, 1.0]",
            "start = [5.0, 4.0, 2.5]",
            "mission.start",
        ),
        (
            "goal = [9.0, 1.0, 4.0]",
            "goal = [19.0, 1.0, 4.0]",
            "mission.goal",
        ),
        (
            "durations = [15.0, 15.0]",
            "durations = [15.0]",
            "trajectory.durations",
        ),
        ("thrust_max = 6.0", "thrust_max = 1.0", "vehicle.thrust_max"),
    ] {
        let text = BASE.replace(from, to);
        assert_ne!(text, BASE, "{from}");
        let e = err(&text, &[]);
        let line = text
            .lines()
            .position(|l| l.trim_start().starts_with(to.split(" =").next().unwrap()))
            .unwrap()
            + 1;
        assert!(e.contains(key), "{key}: {e}");
        assert!(
            e.contains(&format!("test.toml:{line}:")),
            "{key} at line {line}: {e}"
        );
    }
}

#[test]
fn bad_set_is_attributed_to_the_set() {
    let e = err(BASE, &["vehicle.mass=-2"]);
    assert!(
        e.contains("--set vehicle.mass=-2") && e.contains("vehicle.mass"),
        "{e}"
    );
    let e = err(BASE, &["controller.kpp=3"]);
    assert!(
        e.contains("--set")
            && e.contains("kpp")
            && e.contains("expected one of")
            && e.contains("lambda"),
        "{e}"
    );
    let e = err(BASE, &["controller.kind=fuzzy"]);
    assert!(e.contains("fuzzy"), "{e}");
    let e = err(BASE, &["noequals"]);
    assert!(e.contains("KEY=VALUE"), "{e}");
}

#[test]
fn missing_file_names_it() {
    let e = Scenario::load(Path::new("no/such/file.toml"), &[])
        .unwrap_err()
        .to_string();
    assert!(e.contains("no/such/file.toml"), "{e}");
}

#[test]
fn round_trip_through_toml() {
    let s = Scenario::load(
        Path::new("scenarios/warehouse.toml"),
        &["controller.kp=42".into()],
    )
    .unwrap();
    let text = s.to_toml().unwrap();
    let back = Scenario::from_toml(&text, "saved.toml", &[]).unwrap();
    assert_eq!(back.controller.kp, 42.0);
    assert_eq!(back.obstacles, s.obstacles);
}
