//! Headless rendering tests: frames show the scene, are deterministic, match golden images,
//! and the exporter rejects bad input without leaving files behind.
//!
//! These tests need a wgpu adapter (CI installs `mesa-vulkan-drivers`); without one they
//! fail loudly rather than pass silently.

use std::path::{Path, PathBuf};

use image::RgbaImage;
use nalgebra::{UnitQuaternion, Vector3};
use squat_core::world::{Axis, Obstacle, Shape};
use squat_render::{
    Camera, DronePose, Marker, OffscreenRenderer, Polyline, Scene, SceneObstacle, SensingSphere,
    palette,
};

fn renderer() -> OffscreenRenderer {
    match OffscreenRenderer::new() {
        Ok(r) => r,
        Err(e) => {
            panic!("headless rendering needs a wgpu adapter (install mesa-vulkan-drivers): {e}")
        }
    }
}

/// A hand-built scene: one box, one infinite cylinder, one ellipsoid, a tilted drone.
fn synthetic_scene() -> Scene {
    let mut s = Scene::new(Vector3::zeros(), Vector3::new(10.0, 10.0, 5.0));
    s.obstacles.push(SceneObstacle {
        obstacle: Obstacle {
            center: Vector3::new(5.0, 5.0, 2.5),
            shape: Shape::Box {
                half_extents: Vector3::new(0.5, 3.0, 2.5),
            },
        },
        known: true,
    });
    s.obstacles.push(SceneObstacle {
        obstacle: Obstacle {
            center: Vector3::new(2.0, 7.5, 0.0),
            shape: Shape::Cylinder {
                axis: Axis::Z,
                radius: 0.5,
                half_length: None,
            },
        },
        known: true,
    });
    s.obstacles.push(SceneObstacle {
        obstacle: Obstacle {
            center: Vector3::new(8.0, 7.0, 2.0),
            shape: Shape::Ellipsoid {
                semi_axes: Vector3::new(0.8, 1.2, 0.6),
            },
        },
        known: false,
    });
    s.drone = Some(DronePose {
        p: Vector3::new(2.5, 2.0, 2.0),
        q: UnitQuaternion::from_euler_angles(0.3, -0.2, 0.5),
        arm_length_m: 0.2,
        thrust_n: 5.0,
        mass_kg: 0.5,
        gravity_mps2: 9.81,
        collision_radius_m: 0.3,
    });
    s.polylines.push(Polyline {
        points: (0..50)
            .map(|i| {
                let t = i as f64 / 49.0;
                Vector3::new(1.0 + 8.0 * t, 1.0 + 0.5 * (t * 6.0).sin(), 1.0 + 3.0 * t)
            })
            .collect(),
        color: palette::REFERENCE,
        vertex_colors: None,
        width_px: 3.0,
        width_m: 0.0,
    });
    s.markers.push(Marker {
        position: Vector3::new(1.0, 1.0, 1.0),
        color: palette::START,
        radius_m: 0.15,
    });
    s.markers.push(Marker {
        position: Vector3::new(9.0, 1.0, 4.0),
        color: palette::GOAL,
        radius_m: 0.15,
    });
    s
}

fn variance(img: &RgbaImage) -> f64 {
    let n = (img.width() * img.height()) as f64;
    let lum: Vec<f64> = img
        .pixels()
        .map(|p| (p[0] as f64 + p[1] as f64 + p[2] as f64) / 3.0)
        .collect();
    let mean = lum.iter().sum::<f64>() / n;
    lum.iter().map(|l| (l - mean).powi(2)).sum::<f64>() / n
}

/// Whether any pixel within `radius` px of `at` is close to `rgb` (per channel within `tol`).
fn color_near(img: &RgbaImage, at: [f64; 2], radius: i64, rgb: [u8; 3], tol: i32) -> bool {
    let (cx, cy) = (at[0] as i64, at[1] as i64);
    for y in (cy - radius).max(0)..(cy + radius).min(img.height() as i64) {
        for x in (cx - radius).max(0)..(cx + radius).min(img.width() as i64) {
            let p = img.get_pixel(x as u32, y as u32);
            if (0..3).all(|c| (p[c] as i32 - rgb[c] as i32).abs() <= tol) {
                return true;
            }
        }
    }
    false
}

fn srgb8(c: [f32; 4]) -> [u8; 3] {
    [
        (c[0] * 255.0) as u8,
        (c[1] * 255.0) as u8,
        (c[2] * 255.0) as u8,
    ]
}

fn out_dir() -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join("render-tests");
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn synthetic_frame_shows_the_scene() {
    let mut r = renderer();
    let scene = synthetic_scene();
    let cam = Camera::framing(&scene.bounds_min, &scene.bounds_max);
    let size = [320, 180];
    let img = r.render(&scene, &cam, size).unwrap();
    img.save(out_dir().join("synthetic.png")).unwrap();
    assert_eq!(img.dimensions(), (320, 180));
    assert!(
        variance(&img) > 100.0,
        "frame looks blank: variance {}",
        variance(&img)
    );
    // Lit obstacle colour: some pixel is a shade of the obstacle orange (r > g > b).
    let orange = img
        .pixels()
        .filter(|p| p[0] as i32 > p[1] as i32 + 30 && p[1] as i32 > p[2] as i32 + 20)
        .count();
    assert!(orange > 200, "obstacle colour missing ({orange} px)");
    // Dark drone body or blue rotors near the projected drone position.
    let d = scene.drone.unwrap();
    let at = cam.project(&d.p, size).unwrap();
    let dark = color_near(&img, at, 8, [40, 45, 55], 30);
    let rotor = color_near(&img, at, 10, srgb8([0.20, 0.60, 0.95, 1.0]), 45);
    assert!(dark || rotor, "no drone pixels near {at:?}");
    // The goal marker is visible near its projection.
    let goal = cam.project(&Vector3::new(9.0, 1.0, 4.0), size).unwrap();
    assert!(
        color_near(&img, goal, 4, srgb8(palette::GOAL), 70),
        "goal marker missing near {goal:?}"
    );
}

#[test]
fn obstacles_between_the_camera_and_the_drone_go_see_through_when_asked() {
    let mut r = renderer();
    let mut scene = synthetic_scene();
    scene.obstacles.clear();
    scene.vehicle_scale = squat_render::VehicleScale::Quadruple;
    let cam = Camera::framing(&scene.bounds_min, &scene.bounds_max);
    let d = scene.drone.unwrap();
    // A box half way from the eye to the drone, hiding it.
    let mid = (cam.eye() + d.p) * 0.5;
    scene.obstacles.push(SceneObstacle {
        obstacle: Obstacle {
            center: mid,
            shape: Shape::Box {
                half_extents: Vector3::repeat(0.6),
            },
        },
        known: true,
    });
    let size = [320, 180];
    let at = cam.project(&d.p, size).unwrap();
    // Bluish pixels (the rotors, even seen through a translucent orange box) near the
    // drone; the box itself and the thrust arrow are orange.
    let bluish = |img: &RgbaImage| {
        let (cx, cy) = (at[0] as i64, at[1] as i64);
        (cy - 14..cy + 14)
            .flat_map(|y| (cx - 14..cx + 14).map(move |x| (x, y)))
            .filter(|&(x, y)| {
                let p = img.get_pixel(x.clamp(0, 319) as u32, y.clamp(0, 179) as u32);
                p[2] as i32 > p[0] as i32 + 10
            })
            .count()
    };
    let hidden = r.render(&scene, &cam, size).unwrap();
    scene.see_through_occluders = true;
    let shown = r.render(&scene, &cam, size).unwrap();
    let (h, s) = (bluish(&hidden), bluish(&shown));
    assert!(h < 3, "the opaque box hides the rotors: {h} bluish px");
    assert!(s >= 10, "the rotors show through the box: {s} bluish px");
}

#[test]
fn synthetic_frame_is_deterministic_and_size_independent_of_history() {
    let mut r = renderer();
    let scene = synthetic_scene();
    let cam = Camera::framing(&scene.bounds_min, &scene.bounds_max);
    let a = r.render(&scene, &cam, [200, 120]).unwrap();
    // Render another size in between: attachments are recreated, output must not change.
    let _ = r.render(&scene, &cam, [64, 64]).unwrap();
    let b = r.render(&scene, &cam, [200, 120]).unwrap();
    assert!(
        a.as_raw() == b.as_raw(),
        "two renders of the same scene differ"
    );
    // Odd width exercises the 256-byte row padding.
    let c = r.render(&scene, &cam, [101, 37]).unwrap();
    assert_eq!(c.dimensions(), (101, 37));
    assert!(variance(&c) > 10.0);
}

#[test]
fn planner_features_render() {
    // Sensing sphere, plan knots, see-through obstacles and the collision halo.
    let mut r = renderer();
    let mut scene = synthetic_scene();
    let cam = Camera::framing(&scene.bounds_min, &scene.bounds_max);
    let plain = r.render(&scene, &cam, [320, 180]).unwrap();
    scene.see_through = true;
    scene.collided = true;
    scene.sensing = Some(SensingSphere {
        center: scene.drone.unwrap().p,
        radius_m: 2.0,
    });
    scene.plan_knots = (0..6)
        .map(|i| Vector3::new(2.5 + i as f64 * 0.5, 2.0, 2.0))
        .collect();
    let full = r.render(&scene, &cam, [320, 180]).unwrap();
    full.save(out_dir().join("planner_features.png")).unwrap();
    let at = cam.project(&scene.drone.unwrap().p, [320, 180]).unwrap();
    // The collision ring is pure red near the drone.
    assert!(
        color_near(&full, at, 20, [255, 0, 0], 40),
        "no collision mark near {at:?}"
    );
    assert!(!color_near(&plain, at, 20, [255, 0, 0], 40));
    // See-through lets the floor grid show through the box: its pixels get lighter/greyer.
    let box_px = cam
        .project(&Vector3::new(5.0, 5.0, 1.0), [320, 180])
        .unwrap();
    let (a, b) = (
        plain.get_pixel(box_px[0] as u32, box_px[1] as u32),
        full.get_pixel(box_px[0] as u32, box_px[1] as u32),
    );
    assert!(a != b, "see-through changed nothing at {box_px:?}");
}

/// Mean luminance (0–255) of the 5 × 5 pixels around `at`.
fn luminance_at(img: &RgbaImage, at: [f64; 2]) -> f64 {
    let (cx, cy) = (at[0].round() as i64, at[1].round() as i64);
    let mut sum = 0.0;
    for y in cy - 2..=cy + 2 {
        for x in cx - 2..=cx + 2 {
            let p = img.get_pixel(x as u32, y as u32);
            sum += 0.2126 * p[0] as f64 + 0.7152 * p[1] as f64 + 0.0722 * p[2] as f64;
        }
    }
    sum / 25.0
}

#[test]
fn the_key_light_shadows_the_floor_under_an_obstacle_and_nowhere_else() {
    // One box floating 3 m above the floor of a 10 × 10 × 5 m world, no vehicle.
    let mut r = renderer();
    let mut scene = Scene::new(Vector3::zeros(), Vector3::new(10.0, 10.0, 5.0));
    let empty = scene.clone();
    let block = Obstacle {
        center: Vector3::new(5.0, 5.0, 3.0),
        shape: Shape::Box {
            half_extents: Vector3::new(1.0, 1.0, 0.25),
        },
    };
    scene.obstacles.push(SceneObstacle {
        obstacle: block.clone(),
        known: true,
    });
    let cam = Camera {
        target: Vector3::new(5.0, 5.0, 0.0),
        yaw: -2.2,
        pitch: 1.1,
        distance: 19.0,
        fov_y: 45f64.to_radians(),
    };
    let size = [480, 360];
    let lit = r.render(&empty, &cam, size).unwrap();
    let img = r.render(&scene, &cam, size).unwrap();
    img.save(out_dir().join("shadow.png")).unwrap();

    // Where the shadow falls: the box's bottom face moved along the key light's direction
    // down to the floor.
    let l = squat_render::key_light_direction();
    let bottom = block.center.z - 0.25;
    let shift = -l * (bottom / l.z);
    let shadow_center = block.center + Vector3::new(shift.x, shift.y, -block.center.z);
    // Floor points seen from the camera (the box not in the way), at grid-cell centres so
    // no grid line is sampled.
    let eye = cam.eye();
    let visible = |p: &Vector3<f64>| {
        (1..200).all(|i| block.signed_distance(&(eye + (p - eye) * (i as f64 / 200.0))) > 0.0)
    };
    let cell = |x: f64, y: f64| Vector3::new(x.floor() + 0.5, y.floor() + 0.5, 0.0);
    let mut inside = Vec::new();
    for (dx, dy) in [
        (-0.5, -0.5),
        (-0.5, 0.5),
        (0.5, -0.5),
        (0.5, 0.5),
        (0.0, 0.0),
    ] {
        let p = cell(shadow_center.x + dx, shadow_center.y + dy);
        // Well inside the shadow's square (half width 1 m, soft edges aside).
        if (p.x - shadow_center.x).abs() < 0.7 && (p.y - shadow_center.y).abs() < 0.7 && visible(&p)
        {
            inside.push(p);
        }
    }
    assert!(
        inside.len() >= 2,
        "too few visible floor cells in the shadow around {shadow_center:?}"
    );
    // Lit floor: cells at least 2.5 m from the shadow's square and the box's footprint.
    let mut outside = Vec::new();
    for x in 0..10 {
        for y in 0..10 {
            let p = cell(x as f64, y as f64);
            let far = |c: &Vector3<f64>| (p.x - c.x).abs().max((p.y - c.y).abs()) > 3.5;
            if far(&shadow_center) && far(&block.center) && visible(&p) {
                outside.push(p);
            }
        }
    }
    assert!(outside.len() >= 10, "{} lit cells", outside.len());
    let lum = |im: &RgbaImage, p: &Vector3<f64>| luminance_at(im, cam.project(p, size).unwrap());
    let mean = |pts: &[Vector3<f64>], im: &RgbaImage| {
        pts.iter().map(|p| lum(im, p)).sum::<f64>() / pts.len() as f64
    };
    let (shadowed, lit_floor) = (mean(&inside, &img), mean(&outside, &img));
    assert!(
        shadowed < 0.8 * lit_floor,
        "the floor in the shadow ({shadowed:.1}) is not darker than the lit floor ({lit_floor:.1})"
    );
    // The same cells without the box: lit, as bright as the rest of the floor.
    let unshadowed = mean(&inside, &lit);
    assert!(
        shadowed < unshadowed - 40.0,
        "the box darkens its shadow by only {:.1} (from {unshadowed:.1})",
        unshadowed - shadowed
    );
    assert!(
        (unshadowed - lit_floor).abs() < 15.0,
        "{unshadowed} vs {lit_floor}"
    );
    // Nowhere else: every lit cell is as bright with the box as without it.
    for p in &outside {
        let (a, b) = (lum(&img, p), lum(&lit, p));
        assert!(
            (a - b).abs() < 2.0,
            "floor at {p:?} changed from {b:.1} to {a:.1}"
        );
    }
}

#[test]
fn zero_size_is_an_error() {
    let mut r = renderer();
    let scene = synthetic_scene();
    let cam = Camera::default();
    assert!(r.render(&scene, &cam, [0, 10]).is_err());
    assert!(r.render(&scene, &cam, [10, 0]).is_err());
}

// ---------------------------------------------------------------------------------------
// Flights: scene from a simulation, golden images, exporter behaviour.

use squat_core::scenario::Scenario;
use squat_core::sim::Simulation;
use squat_render::export::{self, CameraMode, RenderArgs};
use squat_render::{SceneBuilder, SceneOptions};

/// Mean absolute difference per channel (0–255) above which a golden comparison fails.
/// Frames here are bit-identical run to run; the margin absorbs other Mesa/LLVM versions.
const GOLDEN_TOLERANCE: f64 = 1.0;
/// A small object that moved (the drone, a marker) barely changes the mean, so the
/// comparison also fails when more than this fraction of pixels differ strongly (by more
/// than [`STRONG_DIFF`] in some channel); anti-aliasing differences stay below that.
const GOLDEN_STRONG_FRACTION: f64 = 0.001;
/// Channel difference counted as strong.
const STRONG_DIFF: i32 = 64;

fn scenario_path(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("scenarios")
        .join(format!("{name}.toml"))
}

fn golden_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests")
        .join("golden")
}

/// Fraction of pixels with a channel differing by more than [`STRONG_DIFF`].
fn strong_diff_fraction(a: &RgbaImage, b: &RgbaImage) -> f64 {
    let n = a
        .pixels()
        .zip(b.pixels())
        .filter(|(p, q)| (0..3).any(|c| (p[c] as i32 - q[c] as i32).abs() > STRONG_DIFF))
        .count();
    n as f64 / (a.width() * a.height()) as f64
}

fn mean_abs_diff(a: &RgbaImage, b: &RgbaImage) -> f64 {
    assert_eq!(a.dimensions(), b.dimensions());
    let sum: u64 = a
        .as_raw()
        .iter()
        .zip(b.as_raw())
        .map(|(x, y)| (*x as i32 - *y as i32).unsigned_abs() as u64)
        .sum();
    sum as f64 / a.as_raw().len() as f64
}

/// Compare with `tests/golden/NAME.png`; `UPDATE_GOLDEN=1` rewrites it. On failure,
/// `NAME.new.png` and `NAME.diff.png` (differences amplified 4×) are written beside it.
fn check_golden(name: &str, img: &RgbaImage) {
    let dir = golden_dir();
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(format!("{name}.png"));
    if std::env::var_os("UPDATE_GOLDEN").is_some_and(|v| v == "1") {
        img.save(&path).unwrap();
        return;
    }
    let golden = match image::open(&path) {
        Ok(g) => g.to_rgba8(),
        Err(e) => panic!(
            "missing golden image {} ({e}); create it with UPDATE_GOLDEN=1",
            path.display()
        ),
    };
    let new_path = dir.join(format!("{name}.new.png"));
    let diff_path = dir.join(format!("{name}.diff.png"));
    let (mad, strong) = if golden.dimensions() == img.dimensions() {
        (
            mean_abs_diff(&golden, img),
            strong_diff_fraction(&golden, img),
        )
    } else {
        (f64::INFINITY, 1.0)
    };
    if mad > GOLDEN_TOLERANCE || strong > GOLDEN_STRONG_FRACTION {
        img.save(&new_path).unwrap();
        if golden.dimensions() == img.dimensions() {
            let diff = RgbaImage::from_fn(img.width(), img.height(), |x, y| {
                let (p, q) = (img.get_pixel(x, y), golden.get_pixel(x, y));
                let d = |c: usize| ((p[c] as i32 - q[c] as i32).unsigned_abs() * 4).min(255) as u8;
                image::Rgba([d(0), d(1), d(2), 255])
            });
            diff.save(&diff_path).unwrap();
        }
        panic!(
            "{name}: mean absolute difference {mad:.3} (limit {GOLDEN_TOLERANCE}), {:.3} % of pixels \
             differ strongly (limit {:.3} %) against {}; see {} and {}",
            strong * 100.0,
            GOLDEN_STRONG_FRACTION * 100.0,
            path.display(),
            new_path.display(),
            diff_path.display()
        );
    }
    let _ = std::fs::remove_file(new_path);
    let _ = std::fs::remove_file(diff_path);
}

fn still(scenario: &str, at: f64, size: [u32; 2], camera: CameraMode, overlay: bool) -> RgbaImage {
    let mut args = RenderArgs::new(scenario_path(scenario), "unused.png");
    args.at = Some(at);
    args.size = size;
    args.camera = Some(camera);
    args.overlay = overlay;
    match export::render_still(&args) {
        Ok(img) => img,
        Err(e) => panic!("rendering {scenario} at {at} s failed: {e:#}"),
    }
}

#[test]
fn golden_warehouse() {
    check_golden(
        "warehouse_t12",
        &still("warehouse", 12.0, [320, 180], CameraMode::Fixed, false),
    );
    check_golden(
        "warehouse_end",
        &still("warehouse", 30.0, [320, 180], CameraMode::Fixed, false),
    );
    check_golden(
        "warehouse_follow_t20",
        &still("warehouse", 20.0, [320, 180], CameraMode::Follow, false),
    );
}

#[test]
fn golden_aggressive() {
    check_golden(
        "aggressive_orbit_t6",
        &still("aggressive", 6.0, [320, 180], CameraMode::Orbit, false),
    );
}

#[test]
fn golden_overlay() {
    check_golden(
        "warehouse_overlay_t12",
        &still("warehouse", 12.0, [480, 270], CameraMode::Fixed, true),
    );
}

#[test]
fn the_dark_theme_darkens_the_background_and_the_overlay_panels() {
    let render = |theme: squat_render::Theme| {
        let mut args = RenderArgs::new(scenario_path("warehouse"), "unused.png");
        args.at = Some(12.0);
        args.size = [480, 270];
        args.overlay = true;
        args.theme = theme;
        export::render_still(&args).unwrap()
    };
    let (light, dark) = (
        render(squat_render::Theme::Light),
        render(squat_render::Theme::Dark),
    );
    let lum = |img: &RgbaImage, x: u32, y: u32| {
        let p = img.get_pixel(x, y);
        (p[0] as f64 + p[1] as f64 + p[2] as f64) / 3.0
    };
    // The background (bottom-left corner) and the HUD's panel (between its lines of text).
    for (x, y, what) in [(4, 266, "background"), (70, 60, "HUD panel")] {
        let (l, d) = (lum(&light, x, y), lum(&dark, x, y));
        assert!(
            l > 200.0 && d < 80.0,
            "{what} at ({x}, {y}): light {l}, dark {d}"
        );
    }
    dark.save(out_dir().join("warehouse_dark.png")).unwrap();
}

/// Dark grey pixels: text on the overlay's light panels (the plot lines are coloured, the
/// grid light).
fn is_text(p: &image::Rgba<u8>) -> bool {
    let (r, g, b) = (p[0] as i32, p[1] as i32, p[2] as i32);
    (r + g + b) / 3 < 130 && (r - g).abs() < 28 && (g - b).abs() < 28
}

/// Runs of consecutive rows (`rows`) or columns that hold a text pixel inside the box
/// `x0..x1 × y0..y1`, as (first, last) index pairs; runs closer than `gap` merge.
fn text_runs(img: &RgbaImage, b: [u32; 4], rows: bool, gap: u32) -> Vec<(u32, u32)> {
    let [x0, y0, x1, y1] = b;
    let hit = |i: u32| {
        if rows {
            (x0..x1).any(|x| is_text(img.get_pixel(x, i)))
        } else {
            (y0..y1).any(|y| is_text(img.get_pixel(i, y)))
        }
    };
    let (a, z) = if rows { (y0, y1) } else { (x0, x1) };
    let mut runs: Vec<(u32, u32)> = Vec::new();
    for i in a..z {
        if hit(i) {
            match runs.last_mut() {
                Some(last) if i <= last.1 + gap => last.1 = i,
                _ => runs.push((i, i)),
            }
        }
    }
    runs
}

/// The overlay's plots column as `overlay_layout` places it: points per pixel, the view's
/// width in points and the column's width in points.
fn plots_column(size: [u32; 2]) -> (f32, f32, f32) {
    let ppp = (size[1] as f32 / 540.0).clamp(0.6, 2.0);
    let w_pts = size[0] as f32 / ppp;
    (ppp, w_pts, (w_pts * 0.34).max(120.0))
}

#[test]
fn overlay_tick_labels_are_there_at_1280x720_and_960x540() {
    for size in [[1280, 720], [960, 540]] {
        let img = still("warehouse", 12.0, size, CameraMode::Fixed, true);
        check_golden(&format!("warehouse_overlay_{}x{}", size[0], size[1]), &img);
        // The attitude indicator under the HUD: sky and ground of the artificial horizon
        // (nearly level at t = 12 s: about half each).
        let count = |rgb: [i32; 3]| {
            (0..size[0] / 4)
                .flat_map(|x| (0..size[1] / 3).map(move |y| (x, y)))
                .filter(|&(x, y)| {
                    let p = img.get_pixel(x, y);
                    (0..3).all(|c| (p[c] as i32 - rgb[c]).abs() < 12)
                })
                .count()
        };
        let (sky, ground) = (count([90, 160, 230]), count([150, 105, 60]));
        assert!(
            sky > 300 && ground > 300,
            "{size:?}: sky {sky} px, ground {ground} px"
        );
        let ratio = sky as f64 / ground as f64;
        assert!((0.6..1.6).contains(&ratio), "{size:?}: sky/ground {ratio}");
        let (ppp, w_pts, width) = plots_column(size);
        let px = |v: f32| (v * ppp).round() as u32;
        let x0 = px(w_pts - width - 8.0 + 6.0);
        let x1 = px(w_pts - 8.0 - 6.0);
        let (y0, y1) = (px(14.0), size[1] - px(10.0));
        // Left strip (y tick labels and the start of each caption): the 4 captions and at
        // least two tick labels per plot.
        let strip = text_runs(&img, [x0, y0, x0 + px(24.0), y1], true, 1);
        assert!(
            strip.len() >= 12,
            "{size:?}: only {} text rows in the y-label strip: {strip:?}",
            strip.len()
        );
        // Under the bottom plot: the x tick labels (at least three), then `t [s]`.
        let rows = text_runs(&img, [x0 + px(26.0), y0, x1, y1], true, 1);
        // The lowest full-height text row (digits are ~11 px at 1280×720; the small
        // `t [s]` below them breaks into thinner runs).
        let ticks = *rows
            .iter()
            .rev()
            .find(|r| r.1 - r.0 >= px(7.0))
            .unwrap_or_else(|| panic!("{size:?}: no text rows {rows:?}"));
        let labels = text_runs(
            &img,
            [x0 + px(26.0), ticks.0, x1, ticks.1 + 1],
            false,
            px(4.0),
        );
        assert!(
            labels.len() >= 3,
            "{size:?}: {} x tick labels under the bottom plot ({labels:?}; text rows {rows:?})",
            labels.len()
        );
    }
}

#[test]
fn flight_frame_shows_obstacle_and_drone() {
    let scenario = Scenario::load(&scenario_path("warehouse"), &[]).unwrap();
    let mut sim = Simulation::new(&scenario).unwrap();
    sim.run_until(8.0);
    let scene = SceneBuilder::new().build(&sim, &SceneOptions::default());
    let cam = Camera::framing(&scene.bounds_min, &scene.bounds_max);
    let size = [320, 180];
    let img = renderer().render(&scene, &cam, size).unwrap();
    assert!(variance(&img) > 100.0, "frame looks blank");
    let orange = img
        .pixels()
        .filter(|p| p[0] as i32 > p[1] as i32 + 30 && p[1] as i32 > p[2] as i32 + 20)
        .count();
    assert!(orange > 1000, "shelf colour missing ({orange} px)");
    let at = cam.project(&sim.state().p, size).unwrap();
    let dark = color_near(&img, at, 6, [40, 45, 55], 30);
    let rotor = color_near(&img, at, 8, srgb8([0.20, 0.60, 0.95, 1.0]), 45);
    assert!(dark || rotor, "no drone pixels near its projection {at:?}");
    // Far from the drone (top-left corner: background) there are none.
    assert!(!color_near(&img, [5.0, 5.0], 4, [40, 45, 55], 30));
}

#[test]
fn stills_are_deterministic() {
    let a = still("aggressive", 3.3, [160, 90], CameraMode::Follow, true);
    let b = still("aggressive", 3.3, [160, 90], CameraMode::Follow, true);
    assert!(
        a.as_raw() == b.as_raw(),
        "two renders of the same flight differ"
    );
}

/// A fresh, empty directory for one test's outputs.
fn scratch(name: &str) -> PathBuf {
    let d = out_dir().join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn entries(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

fn anim_args(dir: &Path, file: &str) -> RenderArgs {
    let mut args = RenderArgs::new(scenario_path("warehouse"), dir.join(file));
    args.size = [96, 64];
    args.fps = 10.0;
    args.duration = Some(1.0);
    args
}

#[test]
fn animations_are_written_atomically_and_deterministically() {
    let dir = scratch("anim");
    let mut args = anim_args(&dir, "a.gif");
    export::run(&args).unwrap();
    let first = std::fs::read(dir.join("a.gif")).unwrap();
    assert_eq!(&first[..6], b"GIF89a");
    let mut opts = gif::DecodeOptions::new();
    opts.set_color_output(gif::ColorOutput::RGBA);
    let mut dec = opts
        .read_info(std::fs::File::open(dir.join("a.gif")).unwrap())
        .unwrap();
    assert_eq!((dec.width(), dec.height()), (96, 64));
    let mut n = 0;
    while dec.read_next_frame().unwrap().is_some() {
        n += 1;
    }
    assert_eq!(n, 11, "frames at t = 0, 0.1, …, 1.0");
    args.out = dir.join("b.gif");
    export::run(&args).unwrap();
    assert!(
        first == std::fs::read(dir.join("b.gif")).unwrap(),
        "GIF export is not deterministic"
    );

    args.out = dir.join("frames/");
    export::run(&args).unwrap();
    let frames = entries(&dir.join("frames"));
    assert_eq!(frames.len(), 11, "{frames:?}"); // t = 0, 0.1, …, 1.0
    assert_eq!(frames[0], "frame_00000.png");
    // Only the outputs, no temporaries.
    assert_eq!(entries(&dir), ["a.gif", "b.gif", "frames"]);
}

#[test]
fn mp4_export_or_clear_ffmpeg_error() {
    let dir = scratch("mp4");
    // Odd size: the encoder pads to even dimensions for yuv420p.
    let mut args = anim_args(&dir, "a.mp4");
    args.size = [95, 63];
    match export::find_on_path("ffmpeg") {
        Some(_) => {
            export::run(&args).unwrap();
            let bytes = std::fs::read(dir.join("a.mp4")).unwrap();
            assert!(bytes.len() > 1000 && &bytes[4..8] == b"ftyp", "not an MP4");
            export::check_mp4(&dir.join("a.mp4")).unwrap();
        }
        None => {
            // CI installs ffmpeg (.ci/packages.txt): there, its absence is a failure.
            assert!(
                std::env::var_os("CI").is_none(),
                "ffmpeg is missing in CI (it is in .ci/packages.txt)"
            );
            let e = export::run(&args).unwrap_err().to_string();
            assert!(e.contains("ffmpeg"), "{e}");
            assert!(entries(&dir).is_empty());
        }
    }
}

/// An encoder that exits 0 but writes nothing, or a truncated file: exit 1, the old file
/// stays, no temporary is left.
#[test]
fn an_mp4_encoder_that_writes_nothing_or_too_little_fails_and_keeps_the_old_file() {
    let dir = scratch("mp4-fake");
    let bin = dir.join("bin");
    std::fs::create_dir_all(&bin).unwrap();
    let out = dir.join("a.mp4");
    for (script, says) in [
        ("cat > /dev/null\nexit 0\n", "empty file"),
        (
            // A file that starts like an MP4 and stops in the middle of its first box.
            "cat > /dev/null\nfor a; do last=$a; done\nprintf '\\000\\000\\000\\040ftypisom' > \"$last\"\nexit 0\n",
            "truncated",
        ),
    ] {
        let ffmpeg = bin.join("ffmpeg");
        std::fs::write(&ffmpeg, format!("#!/bin/sh\n{script}")).unwrap();
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&ffmpeg, std::fs::Permissions::from_mode(0o755)).unwrap();
        std::fs::write(&out, b"old").unwrap();
        let path = format!(
            "{}:{}",
            bin.display(),
            std::env::var("PATH").unwrap_or_default()
        );
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_squat"))
            .args([
                "render",
                scenario_path("warehouse").to_str().unwrap(),
                "--out",
            ])
            .arg(&out)
            .args([
                "--size",
                "64x48",
                "--duration",
                "0.2",
                "--fps",
                "10",
                "--quiet",
            ])
            .env("PATH", path)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{stderr}");
        assert!(stderr.contains(says), "{says}: {stderr}");
        assert_eq!(std::fs::read(&out).unwrap(), b"old");
        assert_eq!(entries(&dir), ["a.mp4", "bin"], "a temporary was left");
    }
}

/// Without `--at`, a still shows the end of the flight as flown: a planner flight ends at
/// its goal, long before its 60 s duration hint.
#[test]
fn a_still_defaults_to_the_end_of_the_flight_as_flown() {
    let dir = scratch("still-end");
    let mut args = RenderArgs::new("forest", dir.join("f.png"));
    args.size = [160, 90];
    args.msaa = 1;
    export::run(&args).unwrap_or_else(|e| panic!("{e:#}"));
    let img = image::open(dir.join("f.png")).unwrap();
    assert_eq!((img.width(), img.height()), (160, 90));
    assert_eq!(entries(&dir), ["f.png"]);
}

#[test]
fn bad_input_is_an_error_and_leaves_no_file() {
    let dir = scratch("bad");
    let cases: Vec<(RenderArgs, &str)> = vec![
        (
            {
                let mut a = anim_args(&dir, "zero.png");
                a.duration = None;
                a.size = [0, 180];
                a
            },
            "at least 1 pixel",
        ),
        (anim_args(&dir, "clip.webm"), "unknown output extension"),
        (
            {
                let mut a = anim_args(&dir, "late.png");
                a.duration = None;
                a.at = Some(1000.0);
                a
            },
            "past the end",
        ),
        (
            {
                let mut a = anim_args(&dir, "x.png");
                a.duration = None;
                a.out = dir.join("no-such-dir").join("x.png");
                a
            },
            "cannot write",
        ),
        (
            {
                let mut a = anim_args(&dir, "x.png");
                a.duration = None;
                a.scenario = dir.join("missing.toml");
                a
            },
            "missing.toml",
        ),
    ];
    for (args, expect) in cases {
        let e = match export::run(&args) {
            Ok(()) => panic!("{:?} should fail", args.out),
            Err(e) => format!("{e:#}"),
        };
        assert!(
            e.contains(expect),
            "error for {:?} should mention `{expect}`: {e}",
            args.out
        );
        assert!(entries(&dir).is_empty(), "left behind: {:?}", entries(&dir));
    }
}

#[test]
fn ctrl_c_aborts_and_deletes_the_temporary_file() {
    let dir = scratch("ctrlc");
    let out = dir.join("long.gif");
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_squat"))
        .args([
            "render",
            scenario_path("warehouse").to_str().unwrap(),
            "--out",
        ])
        .arg(&out)
        .args(["--size", "640x360", "--quiet"])
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // Wait until the temporary output exists (rendering has started), then interrupt.
    let t0 = std::time::Instant::now();
    while entries(&dir).is_empty() && t0.elapsed().as_secs() < 20 {
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    assert!(!entries(&dir).is_empty(), "the export never started");
    std::thread::sleep(std::time::Duration::from_millis(300));
    let status = std::process::Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    let exit = child.wait().unwrap();
    assert!(!exit.success(), "an interrupted export must fail");
    assert!(entries(&dir).is_empty(), "left behind: {:?}", entries(&dir));
}

#[test]
fn missing_adapter_is_a_clear_error_not_a_panic() {
    let dir = scratch("noadapter");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_squat"))
        .args([
            "render",
            scenario_path("warehouse").to_str().unwrap(),
            "--out",
        ])
        .arg(dir.join("x.png"))
        .args(["--size", "64x64"])
        // Vulkan only, with no driver to load.
        .env("WGPU_BACKEND", "vulkan")
        .env("VK_ICD_FILENAMES", "/nonexistent/icd.json")
        .env("VK_DRIVER_FILES", "/nonexistent/icd.json")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    // Not bad input: the machine cannot render (exit 1).
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("no graphics adapter"), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(entries(&dir).is_empty(), "left behind: {:?}", entries(&dir));
}

/// A `size` texture of `format` to render into and copy out of, as a window's surface is.
fn target_texture(
    device: &wgpu::Device,
    format: wgpu::TextureFormat,
    size: [u32; 2],
) -> wgpu::Texture {
    device.create_texture(&wgpu::TextureDescriptor {
        label: None,
        size: wgpu::Extent3d {
            width: size[0],
            height: size[1],
            depth_or_array_layers: 1,
        },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format,
        usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
        view_formats: &[],
    })
}

/// Render with [`squat_render::SceneRenderer`] directly into a caller-owned texture of
/// `format`, as a window host does, and read it back.
fn render_with_scene_renderer(
    scene: &Scene,
    cam: &Camera,
    size: [u32; 2],
    format: wgpu::TextureFormat,
) -> RgbaImage {
    let instance = wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle());
    let adapter =
        pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions::default()))
            .expect("a wgpu adapter (install mesa-vulkan-drivers)");
    let (device, queue) =
        pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor::default())).unwrap();
    let mut sr = squat_render::SceneRenderer::new(&device, format, 4);
    let texture = target_texture(&device, format, size);
    let view = texture.create_view(&Default::default());
    let row = (size[0] * 4).div_ceil(256) * 256;
    let buffer = device.create_buffer(&wgpu::BufferDescriptor {
        label: None,
        size: (row * size[1]) as u64,
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let mut encoder = device.create_command_encoder(&Default::default());
    sr.render(&device, &queue, &mut encoder, &view, size, scene, cam);
    encoder.copy_texture_to_buffer(
        texture.as_image_copy(),
        wgpu::TexelCopyBufferInfo {
            buffer: &buffer,
            layout: wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(row),
                rows_per_image: None,
            },
        },
        texture.size(),
    );
    queue.submit([encoder.finish()]);
    buffer.map_async(wgpu::MapMode::Read, .., |r| r.unwrap());
    device.poll(wgpu::PollType::wait_indefinitely()).unwrap();
    let data = buffer.get_mapped_range(..).unwrap();
    let mut px = Vec::new();
    for y in 0..size[1] as usize {
        px.extend_from_slice(&data[y * row as usize..y * row as usize + size[0] as usize * 4]);
    }
    RgbaImage::from_raw(size[0], size[1], px).unwrap()
}

#[test]
fn srgb_and_plain_targets_look_the_same() {
    // A window surface is often `Bgra8Unorm` / `Rgba8Unorm` (not sRGB): the shaders encode
    // to sRGB themselves there, so the GUI shows what the exporter writes.
    let scene = synthetic_scene();
    let cam = Camera::framing(&scene.bounds_min, &scene.bounds_max);
    let size = [200, 120];
    let srgb = render_with_scene_renderer(&scene, &cam, size, wgpu::TextureFormat::Rgba8UnormSrgb);
    let plain = render_with_scene_renderer(&scene, &cam, size, wgpu::TextureFormat::Rgba8Unorm);
    let offscreen = renderer().render(&scene, &cam, size).unwrap();
    assert!(
        srgb.as_raw() == offscreen.as_raw(),
        "SceneRenderer into an sRGB texture differs from OffscreenRenderer"
    );
    // Blending and anti-aliasing happen in different spaces, so allow small differences.
    let mad = mean_abs_diff(&srgb, &plain);
    assert!(
        mad < 1.5,
        "plain target differs from the sRGB one by {mad:.2} on average"
    );
}

/// `--compare-set`: flight B is drawn as a translucent ghost with a faded trail.
fn compare_still(size: [u32; 2], overlay: bool, compare: bool) -> RgbaImage {
    let mut args = RenderArgs::new(scenario_path("warehouse"), "unused.png");
    args.at = Some(8.0);
    args.size = size;
    args.overlay = overlay;
    if compare {
        args.compare_set = vec!["trajectory.durations=[11.0, 11.0]".to_string()];
    }
    export::render_still(&args).unwrap()
}

#[test]
fn golden_compare_ghost() {
    check_golden(
        "warehouse_compare_t8",
        &compare_still([480, 270], true, true),
    );
}

#[test]
fn compare_still_draws_the_ghost_where_flight_b_is() {
    let size = [640, 360];
    let with = compare_still(size, false, true);
    let without = compare_still(size, false, false);
    let b = Scenario::load(
        &scenario_path("warehouse"),
        &["trajectory.durations=[11.0, 11.0]".to_string()],
    )
    .unwrap();
    let mut sim = Simulation::new(&b).unwrap();
    sim.run_until(8.0);
    let world = sim.world();
    let cam = Camera::framing(&world.bounds_min, &world.bounds_max);
    let at = cam.project(&sim.state().p, size).unwrap();
    // Ghost purple blended over the light background: red and blue above green.
    let purple = |img: &RgbaImage| {
        let (cx, cy) = (at[0] as i64, at[1] as i64);
        let mut n = 0;
        for y in (cy - 10).max(0)..(cy + 10).min(size[1] as i64) {
            for x in (cx - 10).max(0)..(cx + 10).min(size[0] as i64) {
                let p = img.get_pixel(x as u32, y as u32);
                if p[2] as i32 > p[1] as i32 + 40 && p[0] as i32 > p[1] as i32 + 15 {
                    n += 1;
                }
            }
        }
        n
    };
    assert!(
        purple(&with) >= 6,
        "no ghost near {at:?}: {}",
        purple(&with)
    );
    assert_eq!(purple(&without), 0, "purple without a comparison");
}

/// Ctrl-C during the long seek before a still: exit 130 at once, no file left.
#[test]
fn ctrl_c_during_the_seek_of_a_still_is_honoured() {
    let dir = scratch("ctrlc-seek");
    let out = dir.join("late.png");
    // 450 s at 1 kHz with 100 plant steps each: several seconds of seeking.
    let child = std::process::Command::new(env!("CARGO_BIN_EXE_squat"))
        .args(["render", "warehouse", "--out"])
        .arg(&out)
        .args(["--size", "64x48", "--quiet", "--at", "449"])
        .args(["--set", "sim.duration=450", "--set", "sim.dt=1e-5"])
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let t0 = std::time::Instant::now();
    while entries(&dir).is_empty() && t0.elapsed().as_secs() < 20 {
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    assert!(!entries(&dir).is_empty(), "the render never started");
    std::thread::sleep(std::time::Duration::from_millis(300));
    std::process::Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    let exit = child.wait_with_output().unwrap();
    assert_eq!(exit.status.code(), Some(130));
    // Stopped by the seek loop itself (which reports it), not by the signal thread's
    // fallback (which exits without a word).
    let stderr = String::from_utf8_lossy(&exit.stderr);
    assert!(stderr.contains("interrupted"), "{stderr}");
    assert!(entries(&dir).is_empty(), "left behind: {:?}", entries(&dir));
}

/// A storyboard renders its acts in turn with captions, deterministically.
#[test]
fn storyboard_renders_captions_and_is_deterministic() {
    let dir = scratch("storyboard");
    let sb = dir.join("sb.toml");
    std::fs::write(
        &sb,
        r#"
scenario = "warehouse"
[[act]]
duration = 2.0
hold = 0.5
[[act.event]]
t = 0.0
caption = "first"
for = 1.0
[[act]]
preset = "gentle"
duration = 1.0
hold = 0.0
compare_set = ["controller.kp=4"]
[[act.event]]
t = 0.5
camera = "follow"
"#,
    )
    .unwrap();
    let render = |out: &str| {
        let mut args = RenderArgs::new(&sb, dir.join(out));
        args.size = [160, 90];
        args.fps = 4.0;
        args.msaa = 1;
        export::run(&args).unwrap();
        let mut frames: Vec<RgbaImage> = Vec::new();
        for name in entries(&dir.join(out)) {
            frames.push(image::open(dir.join(out).join(name)).unwrap().to_rgba8());
        }
        frames
    };
    let a = render("a/");
    let b = render("b/");
    // Act 1: 2 s at 4 FPS = frames for t = 0 … 2 (9), then its last picture held until
    // the caption has had its 3.25 s of reading time (1.25 s: 5 frames, more than the
    // act's 0.5 s `hold`); act 2: 5 frames.
    assert_eq!(a.len(), 9 + 5 + 5);
    assert!(a.iter().zip(&b).all(|(x, y)| x.as_raw() == y.as_raw()));
    // The caption's dark band shows past its 1 s `for` (owed reading time), not in act 2.
    let dark = |img: &RgbaImage| {
        img.pixels()
            .filter(|p| p[0] < 90 && p[1] < 90 && p[2] < 100)
            .count()
    };
    assert!(dark(&a[0]) > 100, "{}", dark(&a[0]));
    assert!(
        dark(&a[12]) > dark(&a[0]) / 2,
        "{} vs {}",
        dark(&a[12]),
        dark(&a[0])
    );
    assert!(
        dark(&a[15]) < dark(&a[0]) / 4,
        "{} vs {}",
        dark(&a[15]),
        dark(&a[0])
    );
    // A still of a storyboard is refused (bad input), nothing written.
    let mut still = RenderArgs::new(&sb, dir.join("s.png"));
    still.size = [160, 90];
    assert!(export::run(&still).is_err());
    assert!(!dir.join("s.png").exists());
}

/// A horizontal grey ramp (0 to 255 over `W` pixels, `H` rows) drawn by egui-wgpu's own
/// pipeline into an `Rgba8Unorm` target (the GUI's kind: egui's gamma-framebuffer shader),
/// with `dithering` on or off; the pixels read back, row by row.
fn egui_ramp(dithering: bool) -> Vec<Vec<[u8; 4]>> {
    const W: u32 = 256;
    const H: u32 = 16;
    let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
    desc.flags = wgpu::InstanceFlags::empty();
    let instance = wgpu::Instance::new(desc);
    let adapter = pollster::block_on(instance.request_adapter(&Default::default()))
        .expect("a wgpu adapter (install mesa-vulkan-drivers)");
    let (device, queue) =
        pollster::block_on(adapter.request_device(&Default::default())).expect("a wgpu device");
    let format = wgpu::TextureFormat::Rgba8Unorm;
    let mut renderer = egui_wgpu::Renderer::new(
        &device,
        format,
        egui_wgpu::RendererOptions {
            dithering,
            predictable_texture_filtering: false,
            ..Default::default()
        },
    );
    let white = egui::ColorImage::new([1, 1], vec![egui::Color32::WHITE]);
    renderer.update_texture(
        &device,
        &queue,
        egui::TextureId::default(),
        &egui::epaint::ImageDelta::full(white, egui::TextureOptions::LINEAR),
    );
    let mut mesh = egui::epaint::Mesh::default();
    let (w, h) = (W as f32, H as f32);
    for (x, c) in [(0.0, 0u8), (w, 255u8)] {
        for y in [0.0, h] {
            mesh.vertices.push(egui::epaint::Vertex {
                pos: egui::pos2(x, y),
                uv: egui::pos2(0.5, 0.5),
                color: egui::Color32::from_gray(c),
            });
        }
    }
    mesh.indices = vec![0, 1, 2, 2, 1, 3];
    let prims = [egui::epaint::ClippedPrimitive {
        clip_rect: egui::Rect::from_min_size(egui::Pos2::ZERO, egui::vec2(w, h)),
        primitive: egui::epaint::Primitive::Mesh(mesh),
    }];
    let screen = egui_wgpu::ScreenDescriptor {
        size_in_pixels: [W, H],
        pixels_per_point: 1.0,
    };
    let texture = target_texture(&device, format, [W, H]);
    let view = texture.create_view(&Default::default());
    let readback = device.create_buffer(&wgpu::BufferDescriptor {
        label: None,
        size: u64::from(W * 4 * H),
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let mut encoder = device.create_command_encoder(&Default::default());
    let user = renderer.update_buffers(&device, &queue, &mut encoder, &prims, &screen);
    {
        let mut pass = encoder
            .begin_render_pass(&wgpu::RenderPassDescriptor {
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: &view,
                    resolve_target: None,
                    depth_slice: None,
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(wgpu::Color::BLACK),
                        store: wgpu::StoreOp::Store,
                    },
                })],
                ..Default::default()
            })
            .forget_lifetime();
        renderer.render(&mut pass, &prims, &screen);
    }
    encoder.copy_texture_to_buffer(
        texture.as_image_copy(),
        wgpu::TexelCopyBufferInfo {
            buffer: &readback,
            layout: wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(W * 4),
                rows_per_image: Some(H),
            },
        },
        texture.size(),
    );
    queue.submit(user.into_iter().chain([encoder.finish()]));
    let slice = readback.slice(..);
    slice.map_async(wgpu::MapMode::Read, |r| r.expect("readback maps"));
    device
        .poll(wgpu::PollType::wait_indefinitely())
        .expect("the GPU finishes");
    let data = slice.get_mapped_range().expect("mapped");
    data.chunks_exact((W * 4) as usize)
        .map(|row| {
            row.chunks_exact(4)
                .map(|p| [p[0], p[1], p[2], p[3]])
                .collect()
        })
        .collect()
}

/// The vendored egui-wgpu (vendor/egui-wgpu, see its SQUAT_PATCH.md) chooses its dithering
/// branch by a pipeline constant set from `RendererOptions` rather than by a uniform: with
/// dithering off (the GUI's setting) a ramp is the same in every row and steps by at most one
/// level per pixel; switched on, the option still takes effect (rows differ by a level here
/// and there) and stays within a level of the plain ramp.
#[test]
fn egui_dithering_follows_its_renderer_option() {
    let plain = egui_ramp(false);
    let dithered = egui_ramp(true);
    for row in &plain {
        assert_eq!(row, &plain[0], "without dithering every row is the same");
    }
    for w in plain[0].windows(2) {
        assert!(w[1][0] >= w[0][0] && w[1][0] - w[0][0] <= 2, "{w:?}");
        assert_eq!(w[0][0], w[0][1]);
    }
    assert!(
        plain[0][0][0] <= 1 && plain[0][255][0] >= 253,
        "{:?}",
        (plain[0][0], plain[0][255])
    );
    let mut changed = 0;
    for (p, d) in plain.iter().flatten().zip(dithered.iter().flatten()) {
        assert!(
            p[0].abs_diff(d[0]) <= 1,
            "dithering moves a pixel by one level at most: {p:?} {d:?}"
        );
        changed += usize::from(p != d);
    }
    let n = plain.len() * plain[0].len();
    assert!(
        changed * 20 > n,
        "dithering on changes many pixels of a ramp: {changed} of {n}"
    );
}

/// Columns of runs of pixels near `rgb` in `region` ([x0, y0, x1, y1]): (first, last).
fn color_column_runs(img: &RgbaImage, region: [u32; 4], rgb: [u8; 3], tol: i32) -> Vec<(u32, u32)> {
    let [x0, y0, x1, y1] = region;
    let hit = |x: u32| {
        (y0..y1.min(img.height())).any(|y| {
            let p = img.get_pixel(x, y);
            (0..3).all(|c| (p[c] as i32 - rgb[c] as i32).abs() <= tol)
        })
    };
    let mut runs: Vec<(u32, u32)> = Vec::new();
    for x in x0..x1.min(img.width()) {
        if hit(x) {
            match runs.last_mut() {
                Some(r) if r.1 + 1 == x => r.1 = x,
                _ => runs.push((x, x)),
            }
        }
    }
    runs
}

/// The exported overlay's HUD shows the Crazyflie's four rotor speeds as four bars (the
/// HUD is the GUI's), and an ideal vehicle's none.
#[test]
fn an_exported_hud_shows_four_rotor_bars_for_a_vehicle_with_rotors() {
    let c = squat_render::overlay::ROTOR_COLOR;
    let green = [c.r(), c.g(), c.b()];
    let hud = [0, 0, 320, 300];
    let cf = still("crazyflie", 3.0, [1280, 720], CameraMode::Fixed, true);
    let runs = color_column_runs(&cf, hud, green, 12);
    assert_eq!(runs.len(), 4, "four rotor bars in the HUD: {runs:?}");
    // Of one width, side by side.
    let widths: Vec<u32> = runs.iter().map(|r| r.1 - r.0 + 1).collect();
    assert!(
        widths.iter().all(|w| (4..=14).contains(w))
            && widths.iter().max().unwrap() - widths.iter().min().unwrap() <= 2,
        "{widths:?}"
    );
    assert!(runs.windows(2).all(|w| w[1].0 - w[0].1 <= 12), "{runs:?}");
    let wh = still("warehouse", 3.0, [1280, 720], CameraMode::Fixed, true);
    assert!(
        color_column_runs(&wh, hud, green, 12).is_empty(),
        "no rotor bars for an ideal vehicle"
    );
}

/// The position-error line of the exported overlay (its blue, with anti-aliased edges
/// lighter) is one continuous stroke at 1280×720 and 960×540: no gaps where it is steep.
/// (egui_plot's "band" drawing of points denser than pixels broke steep stretches into
/// dashes.)
#[test]
fn overlay_plot_lines_are_continuous_where_steep() {
    for size in [[1280u32, 720u32], [960, 540]] {
        let img = still("forest", 9.0, size, CameraMode::Fixed, true);
        // The first plot of the plots column.
        let (ppp, w_pts, width) = plots_column(size);
        let px = |v: f32| (v * ppp).round() as u32;
        let (x0, x1) = (px(w_pts - width - 8.0), px(w_pts - 8.0));
        let (y0, y1) = (px(14.0), px(14.0) + (size[1] - px(24.0)) / 4);
        // The line's blue (40, 110, 230), core and fringe: blue well above red and green.
        let blue = |x: u32, y: u32| {
            let p = img.get_pixel(x, y);
            let (r, g, b) = (i32::from(p[0]), i32::from(p[1]), i32::from(p[2]));
            b > 150 && b - r > 60 && b - g > 30
        };
        let (w, h) = (x1 - x0, y1 - y0);
        let mut seen = vec![false; (w * h) as usize];
        let mut sizes = Vec::new();
        for sy in 0..h {
            for sx in 0..w {
                if seen[(sy * w + sx) as usize] || !blue(x0 + sx, y0 + sy) {
                    continue;
                }
                // Flood fill one 8-connected component.
                let mut stack = vec![(sx, sy)];
                seen[(sy * w + sx) as usize] = true;
                let mut n = 0;
                while let Some((x, y)) = stack.pop() {
                    n += 1;
                    for (dx, dy) in [
                        (-1i32, -1i32),
                        (0, -1),
                        (1, -1),
                        (-1, 0),
                        (1, 0),
                        (-1, 1),
                        (0, 1),
                        (1, 1),
                    ] {
                        let (nx, ny) = (x as i32 + dx, y as i32 + dy);
                        if nx < 0 || ny < 0 || nx >= w as i32 || ny >= h as i32 {
                            continue;
                        }
                        let (nx, ny) = (nx as u32, ny as u32);
                        let k = (ny * w + nx) as usize;
                        if !seen[k] && blue(x0 + nx, y0 + ny) {
                            seen[k] = true;
                            stack.push((nx, ny));
                        }
                    }
                }
                sizes.push(n);
            }
        }
        sizes.sort_unstable_by(|a, b| b.cmp(a));
        let total: usize = sizes.iter().sum();
        assert!(total > 200, "{size:?}: only {total} line pixels");
        // One stroke: the largest piece holds nearly every line pixel.
        assert!(
            sizes[0] as f64 >= 0.97 * total as f64,
            "{size:?}: the line is in {} pieces, largest {} of {total} px: {:?}",
            sizes.len(),
            sizes[0],
            &sizes[..sizes.len().min(12)]
        );
    }
}

/// A planner scenario is chased by default (`--camera` not given): the same picture as
/// `--camera chase`, not the whole-world view; a scenario without a planner stays fixed.
#[test]
fn planner_scenarios_default_to_the_chase_camera() {
    let at = |scenario: &str, camera: Option<CameraMode>| {
        let mut args = RenderArgs::new(scenario_path(scenario), "unused.png");
        args.at = Some(6.0);
        args.size = [320, 180];
        args.camera = camera;
        export::render_still(&args).unwrap()
    };
    let forest = at("forest", None);
    assert!(forest == at("forest", Some(CameraMode::Chase)));
    assert!(forest != at("forest", Some(CameraMode::Fixed)));
    assert!(at("warehouse", None) == at("warehouse", Some(CameraMode::Fixed)));
}

/// A caption's text is drawn on its band: the same storyboard frame with a long caption
/// and with a one-letter caption differ in the pixels of the text's strokes (a band drawn
/// without its text would give two equal frames).
#[test]
fn storyboard_captions_draw_their_text() {
    let dir = scratch("caption-text");
    let frame = |caption: &str| {
        let sb = dir.join(format!("{}.toml", caption.len()));
        std::fs::write(
            &sb,
            format!(
                "scenario = \"warehouse\"\n[[act]]\nduration = 0.5\nhold = 0.0\n\
                 [[act.event]]\nt = 0.0\ncaption = \"{caption}\"\nfor = 0.5\n"
            ),
        )
        .unwrap();
        let out = dir.join(format!("f{}/", caption.len()));
        let mut args = RenderArgs::new(&sb, out.clone());
        args.size = [480, 270];
        args.fps = 2.0;
        args.msaa = 1;
        export::run(&args).unwrap();
        let first = entries(&out).into_iter().next().unwrap();
        image::open(out.join(first)).unwrap().to_rgba8()
    };
    // The frames are the same flight at the same instant: only the text differs (469
    // pixels by more than 60 levels at 480×270).
    let (short, long) = (frame("I"), frame("Every pole inside the unit circle WWWW"));
    let changed = short
        .pixels()
        .zip(long.pixels())
        .filter(|(a, b)| (0..3).any(|c| (a[c] as i32 - b[c] as i32).abs() > 60))
        .count();
    eprintln!("caption text: {changed} pixels differ");
    assert!(
        (150..2_000).contains(&changed),
        "{changed} pixels differ between the two captions"
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// `--plots plan`: the overlay's column shows the plan against its limits (dashed red
/// lines across every plot) for a planner scenario, and the tracking plots for a scenario
/// without a planner (the same picture as without the flag).
#[test]
fn the_overlay_can_show_the_plan_against_its_limits() {
    let dir = scratch("overlay-plan");
    let still = |scenario: &str, plots: export::PlotsArg, name: &str| {
        let mut args = RenderArgs::new(scenario, dir.join(name));
        args.size = [960, 540];
        args.at = Some(8.0);
        args.overlay = true;
        args.msaa = 1;
        args.plots = plots;
        export::run(&args).unwrap();
        image::open(dir.join(name)).unwrap().to_rgba8()
    };
    // Rows of the plots column (right third) where limit-red covers a quarter of it.
    let limit_rows = |img: &RgbaImage| {
        let (w, h) = img.dimensions();
        (0..h)
            .filter(|&y| {
                let red = (w * 2 / 3..w)
                    .filter(|&x| {
                        let p = img.get_pixel(x, y);
                        p[0] > 150 && p[1] < 90 && p[2] < 90
                    })
                    .count();
                red * 4 > (w / 3) as usize
            })
            .count()
    };
    let plan = still("forest", export::PlotsArg::Plan, "plan.png");
    let tracking = still("forest", export::PlotsArg::Tracking, "tracking.png");
    let (p, t) = (limit_rows(&plan), limit_rows(&tracking));
    eprintln!("limit rows: plan {p}, tracking {t}");
    assert!(p >= 6 && p > t + 4, "plan {p} rows, tracking {t}");
    let a = still("warehouse", export::PlotsArg::Plan, "w_plan.png");
    let b = still("warehouse", export::PlotsArg::Tracking, "w_tracking.png");
    assert!(a.as_raw() == b.as_raw(), "no planner: the tracking plots");
    std::fs::remove_dir_all(&dir).ok();
}

/// The contact shadow in pixels: the floor right under the vehicle is darker than the
/// same floor with the vehicle moved away, more so when it flies low than high (the disc
/// fades with height), and untouched at the floor a metre and a half aside. (Measured at
/// 480×270: floor luminance 214.6 bare, 159.9 under the vehicle at 0.4 m, 196.5 at 3.5 m.)
#[test]
fn the_contact_shadow_darkens_the_floor_under_the_vehicle_more_when_low() {
    let mut r = renderer();
    let mut scene = synthetic_scene();
    scene.obstacles.clear();
    scene.polylines.clear();
    let cam = Camera::framing(&scene.bounds_min, &scene.bounds_max);
    let size = [480, 270];
    let (x, y) = (3.0, 2.5);
    let under = cam.project(&Vector3::new(x, y, 0.0), size).unwrap();
    let aside = cam
        .project(&Vector3::new(x + 1.5, y - 1.5, 0.0), size)
        .unwrap();
    let mut floor_with_drone_at = |p: Option<Vector3<f64>>| {
        let mut s = scene.clone();
        match p {
            Some(p) => s.drone.as_mut().unwrap().p = p,
            None => s.drone = None,
        }
        let img = r.render(&s, &cam, size).unwrap();
        (luminance_at(&img, under), luminance_at(&img, aside))
    };
    let (bare, bare_aside) = floor_with_drone_at(None);
    let (low, low_aside) = floor_with_drone_at(Some(Vector3::new(x, y, 0.4)));
    let (high, _) = floor_with_drone_at(Some(Vector3::new(x, y, 3.5)));
    eprintln!("floor luminance under the vehicle: none {bare:.1}, low {low:.1}, high {high:.1}");
    assert!(bare - low > 30.0, "low: {bare:.1} -> {low:.1}");
    assert!(bare - high > 6.0, "high: {bare:.1} -> {high:.1}");
    assert!(
        bare - low > 2.0 * (bare - high),
        "low {low:.1}, high {high:.1}, bare {bare:.1}"
    );
    assert!(
        (bare_aside - low_aside).abs() < 2.0,
        "aside {bare_aside:.1} -> {low_aside:.1}"
    );
}
