//! A recorded flight as an MCAP file, to open in Foxglove or PlotJuggler beside real logs.
//!
//! One file holds one flight, or two (run B of a comparison under the topic prefix
//! [`B_PREFIX`]); log time and publish time are sim time, in nanoseconds from the start.
//! Every message is JSON with a JSON Schema (the `jsonschema` encoding). The 3-D channels
//! use Foxglove's well-known schema names, which Foxglove's 3D panel draws:
//!
//! | topic | schema | what |
//! |---|---|---|
//! | `/tf` | `foxglove.FrameTransform` | the vehicle's pose, `world` → `base_link`, every step |
//! | `/trail` | `foxglove.PosesInFrame` | the path flown so far, every [`TRAIL_PERIOD_S`] |
//! | `/vehicle` | `foxglove.SceneUpdate` | arms, rotors and heading mark, locked to `base_link` |
//! | `/world` | `foxglove.SceneUpdate` | the flight bounds |
//! | `/obstacles` | `foxglove.SceneUpdate` | every obstacle, `known` (sensed by the planner) or not |
//! | `/plan` | `foxglove.SceneUpdate` | each published plan: curve, knots, guidance path |
//! | `/tube` | `foxglove.SceneUpdate` | the tracking tube around each plan (planners with a tube) |
//! | `/telemetry` | `squat.Telemetry` | errors, reference, thrust, moments, clearance (+ rotors, estimate) every step |
//! | `/planner/solves` | `squat.PlannerSolve` | each solve's wall time and interior-point iterations |
//! | `/planner/status` | `squat.PlannerStatus` | the planner's counters at each plan |
//!
//! The scenario (TOML) is attached as `scenario.toml`; a metadata record `squat` names
//! the scenario, the controller period and how the flight ended. The file is built in
//! memory (zstd chunks: about what the compressed file weighs) and written by the caller
//! through the usual staged output, so it is replaced only when the whole command succeeds.

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::io::Cursor;

use nalgebra::{UnitQuaternion, Vector3};
use serde_json::{Value, json};

use super::history::History;
use crate::trajectory::PlannerStats;
use crate::world::{Axis, Obstacle, Shape, World};

/// Topic prefix of run B in a file of two runs (run A has none).
pub const B_PREFIX: &str = "/b";

/// Sim time between two trail messages, s.
pub const TRAIL_PERIOD_S: f64 = 0.5;

/// Sim time between two poses of the trail, s.
pub const TRAIL_SPACING_S: f64 = 0.1;

/// Topic of the per-step telemetry (after the run's prefix).
pub const TELEMETRY_TOPIC: &str = "/telemetry";

/// Topic of the vehicle's pose (after the run's prefix).
pub const POSE_TOPIC: &str = "/tf";

/// One flight to write.
pub struct McapRun<'a> {
    /// Topic prefix: `""` for run A, [`B_PREFIX`] for run B.
    pub prefix: &'a str,
    /// Name of the run (the scenario file, or the comparison's label).
    pub label: &'a str,
    /// The recorded flight.
    pub history: &'a History,
    /// The planner's solve times, when the flight had a planner.
    pub planner: Option<&'a PlannerStats>,
}

/// The MCAP file of flown runs, each `(label, run)`: the first as run A, the second (if
/// any) as run B under [`B_PREFIX`].
pub fn encode_flown(runs: &[(&str, &super::FlightRun)]) -> anyhow::Result<Vec<u8>> {
    let stats: Vec<Option<PlannerStats>> =
        runs.iter().map(|(_, r)| r.sim().planner_stats()).collect();
    let runs: Vec<McapRun<'_>> = runs
        .iter()
        .zip(&stats)
        .enumerate()
        .map(|(i, ((label, run), stats))| McapRun {
            prefix: if i == 0 { "" } else { B_PREFIX },
            label,
            history: run.history(),
            planner: stats.as_ref(),
        })
        .collect();
    to_mcap(&runs)
}

/// Nanoseconds of sim time `t_s` (negative and non-finite times clamp to 0).
fn nanos(t_s: f64) -> u64 {
    if t_s.is_finite() && t_s > 0.0 {
        (t_s * 1e9).round() as u64
    } else {
        0
    }
}

/// A Foxglove `time`: `{sec, nsec}`.
fn stamp(t_s: f64) -> Value {
    let ns = nanos(t_s);
    json!({ "sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000 })
}

/// A number JSON can carry: non-finite values become `null`.
fn num(x: f64) -> Value {
    if x.is_finite() { json!(x) } else { Value::Null }
}

fn vec3(v: &Vector3<f64>) -> Value {
    json!({ "x": num(v.x), "y": num(v.y), "z": num(v.z) })
}

fn quat(q: &UnitQuaternion<f64>) -> Value {
    let q = q.quaternion();
    json!({ "x": num(q.i), "y": num(q.j), "z": num(q.k), "w": num(q.w) })
}

fn pose(p: &Vector3<f64>, q: &UnitQuaternion<f64>) -> Value {
    json!({ "position": vec3(p), "orientation": quat(q) })
}

fn color(r: f64, g: f64, b: f64, a: f64) -> Value {
    json!({ "r": r, "g": g, "b": b, "a": a })
}

/// A scene entity with no primitives yet (`frame_locked` for those that ride a moving frame).
fn entity(t_s: f64, frame: &str, id: &str, frame_locked: bool) -> Value {
    json!({
        "timestamp": stamp(t_s),
        "frame_id": frame,
        "id": id,
        "lifetime": { "sec": 0, "nsec": 0 },
        "frame_locked": frame_locked,
        "metadata": [],
        "arrows": [], "cubes": [], "spheres": [], "cylinders": [],
        "lines": [], "triangles": [], "texts": [], "models": [],
    })
}

/// A line strip (`type` 0) through `points`, `thickness_m` wide in world units.
fn line_strip(points: &[Vector3<f64>], thickness_m: f64, rgba: Value) -> Value {
    json!({
        "type": 0,
        "pose": pose(&Vector3::zeros(), &UnitQuaternion::identity()),
        "thickness": thickness_m,
        "scale_invariant": false,
        "points": points.iter().map(vec3).collect::<Vec<_>>(),
        "color": rgba,
        "colors": [],
        "indices": [],
    })
}

/// Foxglove's cylinders stand along their z axis: the rotation that lays z along `axis`.
fn axis_rotation(axis: Axis) -> UnitQuaternion<f64> {
    match axis {
        Axis::Z => UnitQuaternion::identity(),
        Axis::X => UnitQuaternion::from_axis_angle(&Vector3::y_axis(), std::f64::consts::FRAC_PI_2),
        Axis::Y => {
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), -std::f64::consts::FRAC_PI_2)
        }
    }
}

/// The entity drawing obstacle `i`: solid orange once the planner knows it, faint grey
/// before (every obstacle is known in flights without a planner).
fn obstacle_entity(t_s: f64, i: usize, o: &Obstacle, world: &World, known: bool) -> Value {
    let mut e = entity(t_s, "world", &format!("obstacle-{i}"), false);
    let rgba = if known {
        color(0.93, 0.55, 0.2, 0.9)
    } else {
        color(0.6, 0.6, 0.6, 0.25)
    };
    e["metadata"] = json!([
        { "key": "kind", "value": o.kind_name() },
        { "key": "known", "value": known.to_string() },
    ]);
    let id = UnitQuaternion::identity();
    match &o.shape {
        Shape::Box { half_extents } => {
            e["cubes"] = json!([{
                "pose": pose(&o.center, &id),
                "size": vec3(&(half_extents * 2.0)),
                "color": rgba,
            }]);
        }
        Shape::Ellipsoid { semi_axes } => {
            e["spheres"] = json!([{
                "pose": pose(&o.center, &id),
                "size": vec3(&(semi_axes * 2.0)),
                "color": rgba,
            }]);
        }
        Shape::Cylinder {
            axis,
            radius,
            half_length,
        } => {
            let k = axis.index();
            let mut center = o.center;
            // An infinite cylinder is drawn across the flight bounds.
            let length = match half_length {
                Some(h) => 2.0 * h,
                None => {
                    center[k] = 0.5 * (world.bounds_min[k] + world.bounds_max[k]);
                    world.bounds_max[k] - world.bounds_min[k]
                }
            };
            e["cylinders"] = json!([{
                "pose": pose(&center, &axis_rotation(*axis)),
                "size": { "x": 2.0 * radius, "y": 2.0 * radius, "z": length },
                "bottom_scale": 1.0,
                "top_scale": 1.0,
                "color": rgba,
            }]);
        }
    }
    e
}

/// The vehicle drawn in its body frame: two arms of the X, four rotor discs and a heading
/// mark along body +x.
fn vehicle_entity(frame: &str, arm_m: f64, b_run: bool) -> Value {
    let mut e = entity(0.0, frame, "vehicle", true);
    let body = if b_run {
        color(0.55, 0.35, 0.85, 1.0)
    } else {
        color(0.15, 0.45, 0.9, 1.0)
    };
    let s = std::f64::consts::FRAC_1_SQRT_2 * arm_m;
    let arm = |angle: f64| {
        json!({
            "pose": pose(&Vector3::zeros(), &UnitQuaternion::from_axis_angle(&Vector3::z_axis(), angle)),
            "size": { "x": 2.0 * arm_m, "y": 0.12 * arm_m, "z": 0.06 * arm_m },
            "color": body,
        })
    };
    e["cubes"] = json!([
        arm(std::f64::consts::FRAC_PI_4),
        arm(-std::f64::consts::FRAC_PI_4)
    ]);
    let id = UnitQuaternion::identity();
    e["cylinders"] = [(s, s), (-s, s), (-s, -s), (s, -s)]
        .iter()
        .map(|&(x, y)| {
            json!({
                "pose": pose(&Vector3::new(x, y, 0.05 * arm_m), &id),
                "size": { "x": 0.9 * arm_m, "y": 0.9 * arm_m, "z": 0.03 * arm_m },
                "bottom_scale": 1.0,
                "top_scale": 1.0,
                "color": color(0.2, 0.2, 0.2, 0.6),
            })
        })
        .collect();
    e["arrows"] = json!([{
        "pose": pose(&Vector3::zeros(), &id),
        "shaft_length": 0.8 * arm_m,
        "shaft_diameter": 0.08 * arm_m,
        "head_length": 0.3 * arm_m,
        "head_diameter": 0.2 * arm_m,
        "color": color(0.9, 0.15, 0.15, 1.0),
    }]);
    e
}

/// The twelve edges of the flight bounds.
fn bounds_entity(world: &World) -> Value {
    let (lo, hi) = (world.bounds_min, world.bounds_max);
    let corner = |i: usize| {
        Vector3::new(
            if i & 1 == 0 { lo.x } else { hi.x },
            if i & 2 == 0 { lo.y } else { hi.y },
            if i & 4 == 0 { lo.z } else { hi.z },
        )
    };
    let mut points = Vec::new();
    for i in 0..8usize {
        for bit in [1usize, 2, 4] {
            if i & bit == 0 {
                points.push(vec3(&corner(i)));
                points.push(vec3(&corner(i | bit)));
            }
        }
    }
    let mut e = entity(0.0, "world", "bounds", false);
    e["lines"] = json!([{
        "type": 2,
        "pose": pose(&Vector3::zeros(), &UnitQuaternion::identity()),
        "thickness": 2.0,
        "scale_invariant": true,
        "points": points,
        "color": color(0.5, 0.5, 0.55, 1.0),
        "colors": [],
        "indices": [],
    }]);
    e
}

fn scene_update(entities: Vec<Value>) -> Value {
    json!({ "deletions": [], "entities": entities })
}

/// The channel ids of one run, by topic (without the run's prefix).
type Channels = BTreeMap<&'static str, u16>;

/// Writes messages, numbering them in the order written (the records' `sequence`).
struct Out {
    writer: mcap::Writer<Cursor<Vec<u8>>>,
    sequence: u32,
}

impl Out {
    fn write(&mut self, channel_id: u16, t_s: f64, msg: &Value) -> anyhow::Result<()> {
        let data = serde_json::to_vec(msg)?;
        let t = nanos(t_s);
        self.sequence = self.sequence.wrapping_add(1);
        self.writer.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id,
                sequence: self.sequence,
                log_time: t,
                publish_time: t,
            },
            &data,
        )?;
        Ok(())
    }
}

/// Schemas: the Foxglove ones by their well-known names (Foxglove's panels recognise
/// them by name; the JSON Schema lists the fields SQuAT writes), SQuAT's own for the rest.
fn schemas() -> Vec<(&'static str, Value)> {
    let time = json!({ "type": "object", "properties": {
        "sec": { "type": "integer" }, "nsec": { "type": "integer" } } });
    let v3 = json!({ "type": "object", "properties": {
        "x": { "type": "number" }, "y": { "type": "number" }, "z": { "type": "number" } } });
    let q = json!({ "type": "object", "properties": {
        "x": { "type": "number" }, "y": { "type": "number" },
        "z": { "type": "number" }, "w": { "type": "number" } } });
    let pose = json!({ "type": "object", "properties": { "position": v3, "orientation": q } });
    let array = |items: Value| json!({ "type": "array", "items": items });
    let prim = json!({ "type": "object" });
    let n = |d: &str| json!({ "type": "number", "description": d });
    let n_or_null = |d: &str| json!({ "type": ["number", "null"], "description": d });
    vec![
        (
            "foxglove.FrameTransform",
            json!({ "title": "foxglove.FrameTransform", "type": "object", "properties": {
                "timestamp": time, "parent_frame_id": { "type": "string" },
                "child_frame_id": { "type": "string" }, "translation": v3, "rotation": q } }),
        ),
        (
            "foxglove.PosesInFrame",
            json!({ "title": "foxglove.PosesInFrame", "type": "object", "properties": {
                "timestamp": time, "frame_id": { "type": "string" }, "poses": array(pose) } }),
        ),
        (
            "foxglove.SceneUpdate",
            json!({ "title": "foxglove.SceneUpdate", "type": "object", "properties": {
                "deletions": array(json!({ "type": "object", "properties": {
                    "timestamp": time, "type": { "type": "integer" }, "id": { "type": "string" } } })),
                "entities": array(json!({ "type": "object", "properties": {
                    "timestamp": time, "frame_id": { "type": "string" }, "id": { "type": "string" },
                    "lifetime": time, "frame_locked": { "type": "boolean" },
                    "metadata": array(json!({ "type": "object", "properties": {
                        "key": { "type": "string" }, "value": { "type": "string" } } })),
                    "arrows": array(prim.clone()), "cubes": array(prim.clone()),
                    "spheres": array(prim.clone()), "cylinders": array(prim.clone()),
                    "lines": array(prim.clone()), "triangles": array(prim.clone()),
                    "texts": array(prim.clone()), "models": array(prim) } })) } }),
        ),
        (
            "squat.Telemetry",
            json!({ "title": "squat.Telemetry",
                "description": "One controller step of a SQuAT flight (world frame, SI units)",
                "type": "object", "properties": {
                "t_s": n("sim time at the start of the step, s"),
                "position_m": v3, "velocity_mps": v3,
                "reference_m": v3, "reference_velocity_mps": v3, "reference_acceleration_mps2": v3,
                "error_m": v3,
                "position_error_m": n("|p - p_ref|, m"),
                "attitude_error_rad": n("angle between q and the desired attitude, rad"),
                "omega_body_radps": v3,
                "thrust_cmd_n": n("commanded collective thrust, N"),
                "thrust_n": n("applied collective thrust, N"),
                "moment_body_nm": v3,
                "saturated": { "type": "boolean" },
                "clearance_m": n_or_null("distance from the collision sphere to the nearest obstacle, m (null: no obstacle)"),
                "rotor_speeds_radps": { "type": "array", "items": { "type": "number" } },
                "estimate_position_m": v3, "estimate_velocity_mps": v3 } }),
        ),
        (
            "squat.PlannerSolve",
            json!({ "title": "squat.PlannerSolve", "type": "object", "properties": {
                "t_s": n("sim time of the solve, s"),
                "solve_ms": n("wall time of the solve, ms"),
                "qp_iterations": { "type": "integer" } } }),
        ),
        (
            "squat.PlannerStatus",
            json!({ "title": "squat.PlannerStatus", "type": "object", "properties": {
                "t_s": n("sim time, s"),
                "replans": { "type": "integer" }, "failed_solves": { "type": "integer" },
                "late_solves": { "type": "integer" },
                "stop_reason": { "type": ["string", "null"] },
                "tube_radius_m": n("radius of the tracking tube, m") } }),
        ),
    ]
}

/// Topics of a run after its prefix, with their schema names.
const TOPICS: [(&str, &str); 10] = [
    (POSE_TOPIC, "foxglove.FrameTransform"),
    ("/trail", "foxglove.PosesInFrame"),
    ("/vehicle", "foxglove.SceneUpdate"),
    ("/world", "foxglove.SceneUpdate"),
    ("/obstacles", "foxglove.SceneUpdate"),
    ("/plan", "foxglove.SceneUpdate"),
    ("/tube", "foxglove.SceneUpdate"),
    (TELEMETRY_TOPIC, "squat.Telemetry"),
    ("/planner/solves", "squat.PlannerSolve"),
    ("/planner/status", "squat.PlannerStatus"),
];

/// The MCAP file of `runs` (one, or A and B), as bytes.
pub fn to_mcap(runs: &[McapRun<'_>]) -> anyhow::Result<Vec<u8>> {
    let options = mcap::WriteOptions::new()
        .profile("")
        .library(concat!("squat ", env!("CARGO_PKG_VERSION")))
        .compression(Some(mcap::Compression::Zstd));
    let writer = options.create(Cursor::new(Vec::new()))?;
    let mut out = Out {
        writer,
        sequence: 0,
    };
    let mut schema_ids = BTreeMap::new();
    for (name, schema) in schemas() {
        let id = out
            .writer
            .add_schema(name, "jsonschema", &serde_json::to_vec(&schema)?)?;
        schema_ids.insert(name, id);
    }
    let mut channels = Vec::with_capacity(runs.len());
    for run in runs {
        let mut ch = Channels::new();
        for (topic, schema) in TOPICS {
            let planner_only = matches!(
                topic,
                "/plan" | "/tube" | "/planner/solves" | "/planner/status"
            );
            if planner_only && run.history.plans.is_empty() && run.planner.is_none() {
                continue;
            }
            let id = out.writer.add_channel(
                schema_ids[schema],
                &format!("{}{topic}", run.prefix),
                "json",
                &BTreeMap::new(),
            )?;
            ch.insert(topic, id);
        }
        channels.push(ch);
    }
    // The runs' messages merged in time order (run A first at equal times), so chunks
    // cover disjoint stretches of time and a player reads the file front to back.
    let mut streams = runs
        .iter()
        .zip(&channels)
        .map(|(run, ch)| RunMessages::new(run, ch))
        .collect::<Vec<_>>();
    loop {
        let mut best: Option<(usize, f64)> = None;
        for (i, s) in streams.iter_mut().enumerate() {
            if let Some(t) = s.peek_s()
                && best.is_none_or(|(_, b)| t < b)
            {
                best = Some((i, t));
            }
        }
        let Some((i, _)) = best else { break };
        if let Some((t, id, msg)) = streams[i].next() {
            out.write(id, t, &msg)?;
        }
    }
    for run in runs {
        let h = run.history;
        let mut meta = BTreeMap::new();
        meta.insert("label".into(), run.label.to_string());
        meta.insert("prefix".into(), run.prefix.to_string());
        meta.insert("scenario".into(), h.scenario.name.clone());
        meta.insert("origin".into(), h.scenario.origin.clone());
        meta.insert("period_s".into(), h.period_s.to_string());
        meta.insert("steps".into(), h.samples.len().to_string());
        meta.insert("stop".into(), format!("{:?}", h.stop));
        meta.insert(
            "first_collision_s".into(),
            h.first_collision_s.map_or("none".into(), |t| t.to_string()),
        );
        out.writer.write_metadata(&mcap::records::Metadata {
            name: format!("squat{}", run.prefix.replace('/', ".")),
            metadata: meta,
        })?;
        if let Ok(text) = h.scenario.to_toml() {
            let end = nanos(h.end_s());
            out.writer.attach(&mcap::Attachment {
                log_time: end,
                create_time: end,
                name: format!("scenario{}.toml", run.prefix.replace('/', ".")),
                media_type: "application/toml".into(),
                data: Cow::Owned(text.into_bytes()),
            })?;
        }
    }
    out.writer.finish()?;
    Ok(out.writer.into_inner().into_inner())
}

/// The messages of one run in time order: its sparse ones (scene, plans, solves) merged
/// with the per-step ones (pose, telemetry, trail) as they come due.
struct RunMessages<'a> {
    run: &'a McapRun<'a>,
    ch: &'a Channels,
    child: String,
    with_real: bool,
    /// Sparse messages, sorted by time (stable: written order within a time).
    sparse: std::vec::IntoIter<(f64, u16, Value)>,
    next_sparse: Option<(f64, u16, Value)>,
    /// Messages of the current step, in order.
    pending: std::collections::VecDeque<(f64, u16, Value)>,
    step: usize,
    trail: Vec<Value>,
    next_pose_s: f64,
    next_trail_s: f64,
}

impl<'a> RunMessages<'a> {
    fn new(run: &'a McapRun<'a>, ch: &'a Channels) -> Self {
        let h = run.history;
        let child = if run.prefix.is_empty() {
            "base_link".to_string()
        } else {
            format!("{}/base_link", run.prefix.trim_start_matches('/'))
        };
        let mut sparse = vec![
            (
                0.0,
                ch["/vehicle"],
                scene_update(vec![vehicle_entity(
                    &child,
                    h.vehicle.arm_length_m,
                    !run.prefix.is_empty(),
                )]),
            ),
            (
                0.0,
                ch["/world"],
                scene_update(vec![bounds_entity(&h.world)]),
            ),
        ];
        obstacle_messages(&mut sparse, ch["/obstacles"], h);
        if let Some(&plan_id) = ch.get("/plan") {
            plan_messages(
                &mut sparse,
                plan_id,
                ch.get("/tube").copied(),
                ch["/planner/status"],
                h,
            );
        }
        if let (Some(&id), Some(stats)) = (ch.get("/planner/solves"), run.planner) {
            for ((t, ms), it) in stats
                .solve_t_s
                .iter()
                .zip(&stats.solve_ms)
                .zip(&stats.qp_iterations)
            {
                sparse.push((
                    *t,
                    id,
                    json!({ "t_s": t, "solve_ms": num(*ms), "qp_iterations": it }),
                ));
            }
        }
        sparse.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut sparse = sparse.into_iter();
        Self {
            run,
            ch,
            child,
            with_real: !h.samples.is_empty() && h.real_samples.len() == h.samples.len(),
            next_sparse: sparse.next(),
            sparse,
            pending: Default::default(),
            step: 0,
            trail: Vec::new(),
            next_pose_s: 0.0,
            next_trail_s: 0.0,
        }
    }

    /// Time of the next message, if any.
    fn peek_s(&mut self) -> Option<f64> {
        if self.pending.is_empty() {
            self.fill_step();
        }
        match (&self.next_sparse, self.pending.front()) {
            (Some(s), Some(p)) => Some(s.0.min(p.0)),
            (Some(s), None) => Some(s.0),
            (None, Some(p)) => Some(p.0),
            (None, None) => None,
        }
    }

    fn next(&mut self) -> Option<(f64, u16, Value)> {
        self.peek_s()?;
        let sparse_first = match (&self.next_sparse, self.pending.front()) {
            (Some(s), Some(p)) => s.0 <= p.0,
            (Some(_), None) => true,
            _ => false,
        };
        if sparse_first {
            std::mem::replace(&mut self.next_sparse, self.sparse.next())
        } else {
            self.pending.pop_front()
        }
    }

    /// Queue the next step's pose, telemetry and (when due) trail.
    fn fill_step(&mut self) {
        let h = self.run.history;
        let Some(s) = h.samples.get(self.step) else {
            return;
        };
        let k = self.step;
        self.step += 1;
        let st = &s.state;
        self.pending.push_back((
            s.t_s,
            self.ch[POSE_TOPIC],
            json!({
                "timestamp": stamp(s.t_s),
                "parent_frame_id": "world",
                "child_frame_id": self.child,
                "translation": vec3(&st.p),
                "rotation": quat(&st.q),
            }),
        ));
        let r = &s.reference;
        let mut msg = json!({
            "t_s": s.t_s,
            "position_m": vec3(&st.p),
            "velocity_mps": vec3(&st.v),
            "reference_m": vec3(&r.p),
            "reference_velocity_mps": vec3(&r.v),
            "reference_acceleration_mps2": vec3(&r.a),
            "error_m": vec3(&(st.p - r.p)),
            "position_error_m": num(s.position_error_m),
            "attitude_error_rad": num(s.attitude_error_rad),
            "omega_body_radps": vec3(&st.omega_body),
            "thrust_cmd_n": num(s.command.thrust_n),
            "thrust_n": num(s.input.thrust_n),
            "moment_body_nm": vec3(&s.input.moment_body_nm),
            "saturated": s.saturated,
            "clearance_m": num(s.clearance_m),
        });
        if let Some(rs) = h.real_samples.get(k).filter(|_| self.with_real) {
            msg["rotor_speeds_radps"] = rs.rotor_speeds_radps.iter().map(|w| num(*w)).collect();
            msg["estimate_position_m"] = vec3(&rs.estimate.p);
            msg["estimate_velocity_mps"] = vec3(&rs.estimate.v);
        }
        self.pending
            .push_back((s.t_s, self.ch[TELEMETRY_TOPIC], msg));
        let last = k + 1 == h.samples.len();
        if s.t_s >= self.next_pose_s - 1e-9 || last {
            self.trail.push(pose(&st.p, &st.q));
            self.next_pose_s += TRAIL_SPACING_S;
        }
        if s.t_s >= self.next_trail_s - 1e-9 || last {
            self.pending.push_back((
                s.t_s,
                self.ch["/trail"],
                json!({ "timestamp": stamp(s.t_s), "frame_id": "world", "poses": self.trail }),
            ));
            self.next_trail_s += TRAIL_PERIOD_S;
        }
    }
}

/// The obstacles at t = 0 (known or not as the first plan saw them), then each obstacle
/// again whenever the planner comes to know it.
fn obstacle_messages(into: &mut Vec<(f64, u16, Value)>, id: u16, h: &History) {
    let known_at = |r: usize, i: usize| {
        h.plans
            .get(r)
            .is_none_or(|p| p.preview.known_obstacles.get(i).copied().unwrap_or(true))
    };
    let all = h
        .world
        .obstacles
        .iter()
        .enumerate()
        .map(|(i, o)| obstacle_entity(0.0, i, o, &h.world, known_at(0, i)))
        .collect();
    into.push((0.0, id, scene_update(all)));
    for r in 1..h.plans.len() {
        if std::sync::Arc::ptr_eq(
            &h.plans[r].preview.known_obstacles,
            &h.plans[r - 1].preview.known_obstacles,
        ) {
            continue;
        }
        let t = h.plans[r].from_step as f64 * h.period_s;
        let changed: Vec<Value> = h
            .world
            .obstacles
            .iter()
            .enumerate()
            .filter(|&(i, _)| known_at(r, i) != known_at(r - 1, i))
            .map(|(i, o)| obstacle_entity(t, i, o, &h.world, known_at(r, i)))
            .collect();
        if !changed.is_empty() {
            into.push((t, id, scene_update(changed)));
        }
    }
}

/// Each plan: its curve, knots and guidance; the tube around it; the planner's counters.
fn plan_messages(
    into: &mut Vec<(f64, u16, Value)>,
    plan_id: u16,
    tube_id: Option<u16>,
    status_id: u16,
    h: &History,
) {
    let id = UnitQuaternion::identity();
    for rec in &h.plans {
        let t = rec.from_step as f64 * h.period_s;
        let p = &rec.preview;
        let mut plan = entity(t, "world", "plan", false);
        plan["lines"] = json!([line_strip(&p.curve, 0.04, color(0.1, 0.75, 0.95, 1.0))]);
        plan["spheres"] = p
            .knots
            .iter()
            .map(|k| {
                json!({ "pose": pose(k, &id), "size": { "x": 0.08, "y": 0.08, "z": 0.08 },
                        "color": color(0.1, 0.75, 0.95, 1.0) })
            })
            .collect();
        let mut guidance = entity(t, "world", "guidance", false);
        if !p.guidance_path.is_empty() {
            guidance["lines"] = json!([line_strip(
                &p.guidance_path,
                0.03,
                color(0.85, 0.3, 0.85, 0.8)
            )]);
        }
        if let Some(g) = p.guidance_goal {
            guidance["spheres"] = json!([{ "pose": pose(&g, &id),
                "size": { "x": 0.25, "y": 0.25, "z": 0.25 }, "color": color(0.85, 0.3, 0.85, 0.8) }]);
        }
        into.push((t, plan_id, scene_update(vec![plan, guidance])));
        if let Some(tube_id) = tube_id.filter(|_| p.tube_radius_m > 0.0) {
            let mut tube = entity(t, "world", "tube", false);
            tube["lines"] = json!([line_strip(
                &p.curve,
                2.0 * p.tube_radius_m,
                color(0.3, 0.8, 1.0, 0.2)
            )]);
            tube["metadata"] = json!([{ "key": "radius_m", "value": p.tube_radius_m.to_string() }]);
            into.push((t, tube_id, scene_update(vec![tube])));
        }
        let s = &rec.status;
        into.push((
            t,
            status_id,
            json!({ "t_s": t, "replans": s.replans, "failed_solves": s.failed_solves,
                    "late_solves": s.late_solves, "stop_reason": s.stop_reason,
                    "tube_radius_m": num(p.tube_radius_m) }),
        ));
    }
}

/// Most bytes the chunks of an MCAP file read back may decompress to.
pub const MAX_DECOMPRESSED_BYTES: u64 = 4 << 30;

/// The telemetry messages of an MCAP file written by [`to_mcap`], per run: `(prefix,
/// messages)`, run A first. Refused with a message when the file is not a whole MCAP file
/// (no summary), its chunks would decompress past [`MAX_DECOMPRESSED_BYTES`], a run holds
/// more than `max_messages` telemetry messages, or a message is not JSON.
pub fn read_telemetry(
    bytes: &[u8],
    max_messages: usize,
) -> Result<Vec<(String, Vec<Value>)>, String> {
    read_telemetry_within(bytes, max_messages, MAX_DECOMPRESSED_BYTES)
}

/// [`read_telemetry`] with `max_bytes` in place of [`MAX_DECOMPRESSED_BYTES`]: refused
/// when the summary's chunk sizes, or the messages actually read, pass it.
pub fn read_telemetry_within(
    bytes: &[u8],
    max_messages: usize,
    max_bytes: u64,
) -> Result<Vec<(String, Vec<Value>)>, String> {
    let summary = mcap::read::Summary::read(bytes)
        .map_err(|e| format!("not an MCAP file ({e})"))?
        .ok_or("an MCAP file without its summary (cut short?)")?;
    let unpacked: u64 = summary
        .chunk_indexes
        .iter()
        .map(|c| c.uncompressed_size)
        .sum();
    if unpacked > max_bytes {
        return Err(format!(
            "its chunks decompress to {unpacked} bytes; at most {max_bytes}"
        ));
    }
    let mut runs: Vec<(String, Vec<Value>)> = Vec::new();
    // The summary's sizes can lie, or be missing: the messages read are counted too, so
    // no file makes this decompress more than the limit, whatever its index says.
    let mut read: u64 = 0;
    for m in mcap::MessageStream::new(bytes).map_err(|e| e.to_string())? {
        let m = m.map_err(|e| e.to_string())?;
        read += m.data.len() as u64;
        if read > max_bytes {
            return Err(format!("its messages decompress past {max_bytes} bytes"));
        }
        let Some(prefix) = m.channel.topic.strip_suffix(TELEMETRY_TOPIC) else {
            continue;
        };
        let v: Value = serde_json::from_slice(&m.data).map_err(|e| {
            format!(
                "{}: message {}: not JSON ({e})",
                m.channel.topic, m.sequence
            )
        })?;
        let at = match runs.iter().position(|(p, _)| p == prefix) {
            Some(i) => i,
            None => {
                runs.push((prefix.to_string(), Vec::new()));
                runs.len() - 1
            }
        };
        if runs[at].1.len() >= max_messages {
            return Err(format!(
                "{}: more than {max_messages} messages",
                m.channel.topic
            ));
        }
        runs[at].1.push(v);
    }
    runs.sort_by_key(|(p, _)| !p.is_empty());
    Ok(runs)
}
