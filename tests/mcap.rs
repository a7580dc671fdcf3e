//! `squat run --mcap`: the file read back with the `mcap` crate — channels and schemas,
//! one pose and one telemetry message per recorded step, poses equal to the CSV's, the
//! obstacles' known flags, plans and tube, run B under its prefix; `squat plot` reads it.

mod support;

use std::collections::BTreeMap;
use std::path::Path;

use support::{ok, refused, scratch, squat_with};

/// Messages of one topic: (log time ns, JSON).
type Topic = Vec<(u64, serde_json::Value)>;

struct File {
    topics: BTreeMap<String, Topic>,
    /// Topic → (schema name, schema encoding, message encoding).
    channels: BTreeMap<String, (String, String, String)>,
}

fn read(path: &Path) -> File {
    let bytes = std::fs::read(path).unwrap();
    let mut f = File {
        topics: BTreeMap::new(),
        channels: BTreeMap::new(),
    };
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let schema = m
            .channel
            .schema
            .as_ref()
            .expect("every channel has a schema");
        f.channels.insert(
            m.channel.topic.clone(),
            (
                schema.name.clone(),
                schema.encoding.clone(),
                m.channel.message_encoding.clone(),
            ),
        );
        let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
        f.topics
            .entry(m.channel.topic.clone())
            .or_default()
            .push((m.log_time, v));
    }
    // The summary is there (Foxglove seeks with it) and counts every message.
    let summary = mcap::read::Summary::read(&bytes).unwrap().unwrap();
    let stats = summary.stats.unwrap();
    assert_eq!(
        stats.message_count as usize,
        f.topics.values().map(Vec::len).sum::<usize>()
    );
    f
}

/// Rows of a `squat run --csv` file: header and numbers.
fn csv(path: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap().split(',').map(String::from).collect();
    let rows = lines
        .map(|l| l.split(',').map(|c| c.parse().unwrap()).collect())
        .collect();
    (header, rows)
}

/// Pose of a FrameTransform: [px, py, pz, qw, qx, qy, qz].
fn tf_pose(v: &serde_json::Value) -> [f64; 7] {
    let t = &v["translation"];
    let r = &v["rotation"];
    [
        &t["x"], &t["y"], &t["z"], &r["w"], &r["x"], &r["y"], &r["z"],
    ]
    .map(|x| x.as_f64().unwrap())
}

fn csv_pose(header: &[String], row: &[f64]) -> [f64; 7] {
    ["px", "py", "pz", "qw", "qx", "qy", "qz"]
        .map(|c| row[header.iter().position(|h| h == c).unwrap()])
}

/// Whether obstacle entities of a SceneUpdate are known, by id.
fn known_flags(update: &serde_json::Value) -> Vec<(String, bool)> {
    update["entities"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| {
            let known = e["metadata"]
                .as_array()
                .unwrap()
                .iter()
                .find(|kv| kv["key"] == "known")
                .unwrap()["value"]
                == "true";
            (e["id"].as_str().unwrap().to_string(), known)
        })
        .collect()
}

#[test]
fn a_planner_flight_opens_as_foxglove_channels_equal_to_its_csv() {
    let dir = scratch("forest");
    let (m, c) = (dir.join("f.mcap"), dir.join("f.csv"));
    ok(squat_with(&[
        &"run",
        &"forest",
        &"-q",
        &"--set",
        &"sim.model_error=0.1",
        &"--set",
        &"sim.wind=[1,0,0]",
        &"--mcap",
        &m,
        &"--csv",
        &c,
    ]));
    let f = read(&m);
    let expect = [
        ("/tf", "foxglove.FrameTransform"),
        ("/trail", "foxglove.PosesInFrame"),
        ("/vehicle", "foxglove.SceneUpdate"),
        ("/world", "foxglove.SceneUpdate"),
        ("/obstacles", "foxglove.SceneUpdate"),
        ("/plan", "foxglove.SceneUpdate"),
        ("/tube", "foxglove.SceneUpdate"),
        ("/telemetry", "squat.Telemetry"),
        ("/planner/solves", "squat.PlannerSolve"),
        ("/planner/status", "squat.PlannerStatus"),
    ];
    assert_eq!(f.channels.keys().cloned().collect::<Vec<_>>(), {
        let mut t: Vec<String> = expect.iter().map(|(t, _)| t.to_string()).collect();
        t.sort();
        t
    });
    for (topic, schema) in expect {
        let (name, enc, msg_enc) = &f.channels[topic];
        assert_eq!(
            (name.as_str(), enc.as_str(), msg_enc.as_str()),
            (schema, "jsonschema", "json")
        );
    }
    // One pose and one telemetry message per recorded step, at the step's sim time.
    let (header, rows) = csv(&c);
    let tf = &f.topics["/tf"];
    let tel = &f.topics["/telemetry"];
    assert_eq!(tf.len(), rows.len());
    assert_eq!(tel.len(), rows.len());
    for (k, ((t_ns, msg), row)) in tel.iter().zip(&rows).enumerate() {
        assert_eq!(*t_ns, (row[0] * 1e9).round() as u64, "step {k}");
        assert_eq!(msg["t_s"].as_f64().unwrap(), row[0]);
    }
    // First and last pose are the CSV's, to the bit.
    for (msg, row) in [
        (&tf[0].1, &rows[0]),
        (&tf[tf.len() - 1].1, &rows[rows.len() - 1]),
    ] {
        assert_eq!(tf_pose(msg), csv_pose(&header, row));
        assert_eq!(msg["parent_frame_id"], "world");
        assert_eq!(msg["child_frame_id"], "base_link");
    }
    // Obstacles: all drawn at t = 0, most still unknown (5 m sensing radius); later
    // updates turn obstacles known, never back.
    let obstacles = &f.topics["/obstacles"];
    let first = known_flags(&obstacles[0].1);
    assert!(first.len() >= 20, "{} obstacles", first.len());
    let unknown0 = first.iter().filter(|(_, k)| !k).count();
    assert!(
        unknown0 > first.len() / 2,
        "{unknown0} of {} unknown",
        first.len()
    );
    let mut learned = 0;
    for (_, u) in &obstacles[1..] {
        for (id, known) in known_flags(u) {
            assert!(known, "{id} forgotten");
            assert!(
                first.iter().any(|(i, k)| *i == id && !k),
                "{id} was already known"
            );
            learned += 1;
        }
    }
    assert!(learned >= 10, "{learned} obstacles learned");
    // One plan message per published plan, each a curve; the tube is twice its radius wide.
    let plans = &f.topics["/plan"];
    assert_eq!(plans.len(), f.topics["/planner/status"].len());
    assert!(plans.len() >= 50, "{} plans", plans.len());
    let points = |p: &serde_json::Value| {
        p["entities"][0]["lines"][0]["points"]
            .as_array()
            .unwrap()
            .len()
    };
    // The plan at t = 0 is the hover before the first solve (one point); every solved
    // plan is a curve.
    assert!(plans.iter().all(|(_, p)| points(p) >= 1));
    let short = plans.iter().filter(|(_, p)| points(p) < 10).count();
    assert!(short <= 2, "{short} plans under 10 points");
    let tube = &f.topics["/tube"];
    assert_eq!(tube.len(), plans.len());
    let status_r = f.topics["/planner/status"][0].1["tube_radius_m"]
        .as_f64()
        .unwrap();
    assert!(status_r > 0.0);
    let width = tube[0].1["entities"][0]["lines"][0]["thickness"]
        .as_f64()
        .unwrap();
    assert_eq!(width, 2.0 * status_r);
    // The trail grows to the last pose.
    let trail = &f.topics["/trail"].last().unwrap().1["poses"];
    let last = trail.as_array().unwrap().last().unwrap();
    assert_eq!(
        last["position"]["x"].as_f64().unwrap(),
        csv_pose(&header, &rows[rows.len() - 1])[0]
    );
    let solves = &f.topics["/planner/solves"];
    assert!(solves.len() + 5 >= plans.len(), "{} solves", solves.len());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_compared_flight_writes_run_b_under_its_prefix_and_plots_both() {
    let dir = scratch("compare");
    let (m, c) = (dir.join("c.mcap"), dir.join("c.csv"));
    ok(squat_with(&[
        &"run",
        &"crazyflie",
        &"-q",
        &"--compare-set",
        &"sim.model_error=0.05",
        &"--mcap",
        &m,
        &"--csv",
        &c,
    ]));
    let f = read(&m);
    for (csv_path, prefix, frame) in [
        (c.clone(), "", "base_link"),
        (dir.join("c.b.csv"), "/b", "b/base_link"),
    ] {
        let (header, rows) = csv(&csv_path);
        let tf = &f.topics[&format!("{prefix}/tf")];
        assert_eq!(tf.len(), rows.len(), "{prefix}");
        assert_eq!(f.topics[&format!("{prefix}/telemetry")].len(), rows.len());
        assert_eq!(tf[0].1["child_frame_id"], frame);
        let last = &tf[tf.len() - 1].1;
        assert_eq!(
            tf_pose(last),
            csv_pose(&header, &rows[rows.len() - 1]),
            "{prefix}"
        );
        // The crazyflie models its rotors: their speeds are in the telemetry, as in the CSV.
        let tel = &f.topics[&format!("{prefix}/telemetry")];
        let w = tel[tel.len() - 1].1["rotor_speeds_radps"]
            .as_array()
            .unwrap();
        let col = header.iter().position(|h| h == "rotor1_radps").unwrap();
        assert_eq!(w[0].as_f64().unwrap(), rows[rows.len() - 1][col]);
    }
    // The two runs differ (model error), so the overlay shows two paths.
    assert_ne!(
        tf_pose(&f.topics["/tf"].last().unwrap().1),
        tf_pose(&f.topics["/b/tf"].last().unwrap().1)
    );
    // `squat plot` reads both runs of the file.
    let png = dir.join("p.png");
    ok(squat_with(&[&"plot", &m, &"--out", &png]));
    assert!(image_size(&png) > (100, 100));
    std::fs::remove_dir_all(&dir).ok();
}

fn image_size(p: &Path) -> (u32, u32) {
    let bytes = std::fs::read(p).unwrap();
    assert_eq!(&bytes[1..4], b"PNG");
    let w = u32::from_be_bytes(bytes[16..20].try_into().unwrap());
    let h = u32::from_be_bytes(bytes[20..24].try_into().unwrap());
    (w, h)
}

#[test]
fn bad_mcap_outputs_and_inputs_are_refused_with_their_name() {
    let dir = scratch("bad");
    let out = squat_with(&[&"run", &"warehouse", &"-q", &"--mcap", &dir.join("f.txt")]);
    let err = refused(&out, "--mcap", &"--mcap f.txt");
    assert!(err.contains("f.txt"), "{err}");
    assert!(!dir.join("f.txt").exists());
    // A file cut short (no summary) is refused by `squat plot`, naming it; nothing written.
    let m = dir.join("w.mcap");
    ok(squat_with(&[
        &"run",
        &"warehouse",
        &"-q",
        &"--set",
        &"sim.duration=2",
        &"--mcap",
        &m,
    ]));
    let bytes = std::fs::read(&m).unwrap();
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let png = dir.join("p.png");
    let out = squat_with(&[&"plot", &cut, &"--out", &png]);
    refused(&out, "cut.mcap", &"a file cut short");
    assert!(!png.exists());
    // An existing output is kept when the flight is refused.
    std::fs::write(&m, b"keep").unwrap();
    let out = squat_with(&[
        &"run",
        &"warehouse",
        &"-q",
        &"--set",
        &"sim.duration=-1",
        &"--mcap",
        &m,
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert_eq!(std::fs::read(&m).unwrap(), b"keep");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn squat_render_writes_the_same_flight_as_mcap_beside_its_picture() {
    let dir = scratch("render");
    let (png, m, r) = (dir.join("f.png"), dir.join("f.mcap"), dir.join("r.mcap"));
    ok(squat_with(&[
        &"render",
        &"warehouse",
        &"-q",
        &"--size",
        &"320x180",
        &"--set",
        &"sim.duration=3",
        &"--out",
        &png,
        &"--mcap",
        &m,
    ]));
    assert_eq!(image_size(&png), (320, 180));
    ok(squat_with(&[
        &"run",
        &"warehouse",
        &"-q",
        &"--set",
        &"sim.duration=3",
        &"--mcap",
        &r,
    ]));
    let (a, b) = (read(&m), read(&r));
    assert_eq!(a.topics["/tf"].len(), 3000);
    assert_eq!(a.topics["/tf"], b.topics["/tf"]);
    assert_eq!(a.topics["/telemetry"], b.topics["/telemetry"]);
    // A storyboard is several flights: refused, nothing written.
    let out = squat_with(&[
        &"render",
        &"storyboards/forest.toml",
        &"--out",
        &dir.join("s.mp4"),
        &"--mcap",
        &dir.join("s.mcap"),
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(!dir.join("s.mcap").exists() && !dir.join("s.mp4").exists());
    std::fs::remove_dir_all(&dir).ok();
}

/// Reading back counts the bytes its messages decompress to, not only what the summary
/// says: under a limit between the two, the messages stop the read.
#[test]
fn reading_back_is_bounded_by_the_bytes_its_messages_decompress_to() {
    let dir = scratch("bounded");
    let m = dir.join("w.mcap");
    ok(squat_with(&[
        &"run",
        &"warehouse",
        &"-q",
        &"--set",
        &"sim.duration=2",
        &"--mcap",
        &m,
    ]));
    let bytes = std::fs::read(&m).unwrap();
    use squat_core::flight::mcap::{read_telemetry, read_telemetry_within};
    let all = read_telemetry(&bytes, 1_000_000).unwrap();
    assert_eq!(all.len(), 1);
    let summary = mcap::read::Summary::read(&bytes).unwrap().unwrap();
    let chunks: u64 = summary
        .chunk_indexes
        .iter()
        .map(|c| c.uncompressed_size)
        .sum();
    let err = read_telemetry_within(&bytes, 1_000_000, chunks - 1).unwrap_err();
    assert!(err.contains("chunks decompress"), "{err}");
    // The same messages in a file without chunks: its summary declares nothing to
    // decompress, and the messages read are what stops it.
    let mut unchunked = std::io::Cursor::new(Vec::new());
    let mut w = mcap::WriteOptions::new()
        .use_chunks(false)
        .create(&mut unchunked)
        .unwrap();
    let mut messages = 0u64;
    for msg in mcap::MessageStream::new(&bytes).unwrap() {
        let msg = msg.unwrap();
        messages += msg.data.len() as u64;
        w.write(&msg).unwrap();
    }
    w.finish().unwrap();
    drop(w);
    let plain = unchunked.into_inner();
    assert_eq!(read_telemetry(&plain, 1_000_000).unwrap(), all);
    let err = read_telemetry_within(&plain, 1_000_000, messages / 2).unwrap_err();
    assert!(err.contains("messages decompress past"), "{err}");
}
