//! Bad scenario input gets an error naming the origin, line and key.

mod support;

use std::path::Path;

use squat_core::scenario::Scenario;

const BASE: &str = include_str!("../../../scenarios/warehouse.toml");

fn err(text: &str, sets: &[&str]) -> String {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    Scenario::from_toml(text, "test.toml", &sets)
        .expect_err("should be refused")
        .to_string()
}

/// `test.toml:LINE:COLUMN:` of the first line starting with `line_start`, the column being
/// where `at` begins on that line (1-based).
fn position(text: &str, line_start: &str, at: &str) -> String {
    let (i, l) = text
        .lines()
        .enumerate()
        .find(|(_, l)| l.trim_start().starts_with(line_start))
        .unwrap_or_else(|| panic!("no line starting with {line_start}"));
    let col = l.find(at).unwrap_or_else(|| panic!("{at} not in {l}")) + 1;
    format!("test.toml:{}:{col}:", i + 1)
}

#[test]
fn unknown_key_names_line_and_key() {
    let text = BASE.replace("kp = 100.0", "kpp = 100.0");
    let e = err(&text, &[]);
    // The unknown key itself: line and column 1.
    assert!(e.starts_with(&position(&text, "kpp", "kpp")), "{e}");
    assert!(e.contains("kpp"), "{e}");
}

#[test]
fn wrong_type_is_refused() {
    let text = BASE.replace("mass = 0.25", "mass = \"heavy\"");
    let e = err(&text, &[]);
    // At the value.
    assert!(
        e.starts_with(&position(&text, "mass =", "\"heavy\"")),
        "{e}"
    );
    assert!(e.contains("mass"), "{e}");
}

#[test]
fn missing_required_key() {
    let e = err(&BASE.replace("goal = [9.0, 1.0, 4.0]", ""), &[]);
    assert!(e.contains("goal"), "{e}");
}

#[test]
fn syntax_error_has_line() {
    let text = BASE.replace("mass = 0.25", "mass = = 0.25");
    let e = err(&text, &[]);
    // At the second `=`.
    assert!(e.starts_with(&position(&text, "mass = =", "= 0.25")), "{e}");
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
        // Line and column of the value.
        let (name, value) = to.split_once(" = ").unwrap();
        let at = position(&text, &format!("{name} ="), value);
        assert!(e.contains(key), "{key}: {e}");
        assert!(e.starts_with(&at), "{key} at {at}: {e}");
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
        &support::repo("scenarios/warehouse.toml"),
        &["controller.kp=42".into()],
    )
    .unwrap();
    let text = s.to_toml().unwrap();
    let back = Scenario::from_toml(&text, "saved.toml", &[]).unwrap();
    assert_eq!(back.controller.kp, 42.0);
    assert_eq!(back.obstacles, s.obstacles);
}

#[test]
fn array_of_the_wrong_length_names_key_line_and_column() {
    let text = BASE.replace("[sim]", "[sim]\nwind = [1.0, 2.0, 3.0, 4.0]");
    let e = err(&text, &[]);
    assert!(
        e.starts_with(&position(&text, "wind =", "[1.0")) && e.contains("`sim.wind`"),
        "{e}"
    );
    let e = err(BASE, &["sim.wind=[1, 2, 3, 4]"]);
    assert!(
        e.starts_with("--set sim.wind=[1, 2, 3, 4]: `sim.wind`") && e.contains("length 4"),
        "{e}"
    );
}

#[test]
fn waypoints_are_checked_like_start_and_goal() {
    let e = err(BASE, &["mission.waypoints=[[50.0, 9.0, 2.5]]"]);
    assert!(
        e.contains("`mission.waypoints.0`") && e.contains("outside"),
        "{e}"
    );
    let e = err(BASE, &["mission.waypoints.0=[5.0, 4.0, 2.5]"]);
    assert!(
        e.contains("`mission.waypoints.0`") && e.contains("inside obstacle 0"),
        "{e}"
    );
    // In the file: line and column of the waypoint.
    let text = BASE.replace("[5.0, 9.9, 2.5]", "[5.0, 4.0, 2.5]");
    assert_ne!(text, BASE);
    let e = err(&text, &[]);
    assert!(
        e.starts_with(&position(&text, "waypoints =", "[5.0, 4.0")),
        "{e}"
    );
}

#[test]
fn control_characters_in_a_set_are_refused() {
    for s in [
        "sim.duration=1\nsim.dt=2",
        "sim.duration=1\r",
        "name=a\u{0}b",
    ] {
        let e = err(BASE, &[s]);
        assert!(e.contains("control character"), "{s:?}: {e}");
    }
}

#[test]
fn a_directory_named_like_a_builtin_is_refused_not_replaced_by_it() {
    let dir = std::env::temp_dir().join(format!("squat-builtin-dir-{}", std::process::id()));
    std::fs::create_dir_all(dir.join("warehouse")).unwrap();
    let e = Scenario::load(&dir.join("warehouse"), &[])
        .unwrap_err()
        .to_string();
    assert!(e.contains("is a directory"), "{e}");
    // A missing path with a built-in's name flies the built-in, and says so.
    let s = Scenario::load(Path::new("warehouse"), &[]).unwrap();
    assert!(s.is_builtin() && s.origin == "warehouse");
    let f = Scenario::load(&support::repo("scenarios/warehouse.toml"), &[]).unwrap();
    assert!(!f.is_builtin());
    std::fs::remove_dir_all(&dir).unwrap();
}
