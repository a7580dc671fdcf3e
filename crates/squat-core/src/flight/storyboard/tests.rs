use super::*;

const GOOD: &str = r#"
title = "t"
scenario = "warehouse"
set = ["sim.duration=6"]

[[act]]
preset = "gentle"
duration = 5.0

[[act.event]]
t = 0.0
caption = "hello"
for = 2.0

[[act.event]]
t = 1.0
pause = 0.5

[[act.event]]
t = 2.0
speed = 0.5
for = 1.0

[[act.event]]
t = 2.5
camera = "follow"

[[act.event]]
t = 3.0
zoom = 2.0
over = 1.0

[[act.event]]
t = 3.0
set = ["controller.kp=20"]
"#;

fn err(text: &str) -> ScenarioError {
    Storyboard::from_toml(text, "sb.toml", None).unwrap_err()
}

#[test]
fn parses_and_directs() {
    let sb = Storyboard::from_toml(GOOD, "sb.toml", None).unwrap();
    let act = &sb.acts[0];
    assert_eq!(act.flight.scenario.controller.kp, 16.0, "preset applied");
    assert_eq!(act.flight.events.len(), 6);
    let mut d = Director::new(act);
    assert_eq!(d.captions_at(0.5), vec!["hello"]);
    assert!(d.captions_at(2.5).is_empty());
    // Playback 1 s → sim 1 s, then a 0.5 s pause holds it.
    let mut t = 0.0;
    for _ in 0..10 {
        t = d.advance(0.1);
    }
    assert!((t - 1.0).abs() < 1e-9, "{t}");
    for _ in 0..5 {
        assert!((d.advance(0.1) - 1.0).abs() < 1e-9);
    }
    // 1 s more at speed 1, then half speed from 2 s.
    for _ in 0..10 {
        t = d.advance(0.1);
    }
    assert!((t - 2.0).abs() < 1e-9, "{t}");
    // A pause that ends inside a frame plays the rest of that frame.
    let mut d = Director::new(act);
    for _ in 0..4 {
        d.advance(0.25);
    }
    assert!(
        (d.advance(0.3) - 1.0).abs() < 1e-9,
        "0.5 s of pause: 0.3 s held"
    );
    assert!(
        (d.advance(0.3) - 1.1).abs() < 1e-9,
        "0.2 s held, 0.1 s played"
    );
    assert_eq!(d.rate_at(2.2), 0.5);
    assert_eq!(d.rate_at(3.2), 1.0);
    assert_eq!(d.camera_at(1.0), (CameraMode::Fixed, 1.0));
    assert_eq!(d.camera_at(2.6).0, CameraMode::Follow);
    assert!((d.camera_at(3.5).1 - 2f64.powf(0.5)).abs() < 1e-12);
    assert_eq!(d.camera_at(4.5).1, 2.0);
}

#[test]
fn captions_stay_long_enough_to_read_and_the_old_speed_key_is_refused() {
    let sb = Storyboard::from_toml(GOOD, "sb.toml", None).unwrap();
    let mut d = Director::new(&sb.acts[0]);
    assert_eq!(caption_min_s("hello"), 3.25);
    assert_eq!(d.captions(), vec!["hello"]);
    // Its `for` is 2 s of sim time; at half speed from 2 s and after a 0.5 s pause,
    // sim time passes 2 s at about 2.5 s of playback; the caption is owed 3.25 s.
    for _ in 0..30 {
        d.advance(0.1);
    }
    assert!(d.time() > 2.0, "{}", d.time());
    assert!(d.captions_at(d.time()).is_empty(), "past its `for`");
    assert_eq!(d.captions(), vec!["hello"], "still owed playback time");
    assert!((d.caption_time_left_s() - 0.25).abs() < 1e-9);
    for _ in 0..3 {
        d.advance(0.1);
    }
    assert!(d.captions().is_empty());
    assert_eq!(d.caption_time_left_s(), 0.0);
    // A caption reaching the act's end: the last picture holds until it is read.
    let late = GOOD.replace("t = 0.0\ncaption", "t = 4.5\ncaption");
    let sb = Storyboard::from_toml(&late, "sb.toml", None).unwrap();
    let mut d = Director::new(&sb.acts[0]);
    while !d.at_end() {
        d.advance(0.05);
    }
    let left = d.caption_time_left_s();
    assert!(left > 2.0 && left < 3.25, "{left}");
    d.hold(left - 0.1);
    assert_eq!(d.captions(), vec!["hello"]);
    d.hold(0.2);
    assert!(d.captions().is_empty());
    // The old key, which meant a speed factor, says what to write.
    let e = err(&GOOD.replace("speed = 0.5", "slow_motion = 0.5"));
    assert_eq!(e.key.as_deref(), Some("act.0.event.2.slow_motion"), "{e}");
    assert!(e.to_string().contains("speed = 0.5"), "{e}");
}

#[test]
fn bad_storyboards_name_line_column_and_key() {
    let e = err(&GOOD.replace("for = 2.0", "for = 2.0\ncolour = 3"));
    assert_eq!(e.line, Some(14), "{e}");
    assert!(e.to_string().contains("colour"), "{e}");
    let e = err(&GOOD.replace("pause = 0.5", "pause = -1"));
    assert_eq!(e.key.as_deref(), Some("act.0.event.1.pause"), "{e}");
    assert_eq!(e.line, Some(17), "{e}");
    let e = err(&GOOD.replace("camera = \"follow\"", "camera = \"drone\""));
    assert!(e.line == Some(26) && e.to_string().contains("drone"), "{e}");
    let e = err(&GOOD.replace(
        "set = [\"controller.kp=20\"]",
        "set = [\"controller.kp=-2\"]",
    ));
    assert_eq!(e.key.as_deref(), Some("act.0.event.5.set"), "{e}");
    assert!(e.to_string().contains("controller.kp"), "{e}");
    let e = err(&GOOD.replace(
        "set = [\"controller.kp=20\"]",
        "set = [\"mission.goal=[1,1,1]\"]",
    ));
    assert!(
        e.to_string().contains("cannot change during a flight"),
        "{e}"
    );
    let e = err(&GOOD.replace("t = 2.5\ncamera", "t = 2.5\npreset = \"gentle\"\ncamera"));
    assert!(e.to_string().contains("one action per event"), "{e}");
    let e = err(&GOOD.replace("t = 3.0\nzoom", "t = 30.0\nzoom"));
    assert_eq!(e.key.as_deref(), Some("act.0.event.4.t"), "{e}");
    let e = err(&GOOD.replace("preset = \"gentle\"", "preset = \"nope\""));
    assert_eq!(e.key.as_deref(), Some("act.0.preset"), "{e}");
    let e = err(&GOOD.replace("scenario = \"warehouse\"", "scenario = \"nowhere.toml\""));
    assert!(e.to_string().contains("nowhere.toml"), "{e}");
    let e = err("scenario = \"warehouse\"\nact = []\n");
    assert_eq!(e.key.as_deref(), Some("act"), "{e}");
}

#[test]
fn a_saved_session_loads_back_with_the_same_events() {
    let sb = Storyboard::from_toml(GOOD, "sb.toml", None).unwrap();
    let f = &sb.acts[0].flight;
    let text = session_toml("warehouse", f, "session", 5.0).unwrap();
    let back = Storyboard::from_toml(&text, "s.toml", None).unwrap();
    assert_eq!(back.acts[0].flight.events, f.events);
}
