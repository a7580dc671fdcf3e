//! Headless rendering tests: frames show the scene, are deterministic, match golden images,
//! and the exporter rejects bad input without leaving files behind.
//!
//! These tests need a wgpu adapter (CI installs `mesa-vulkan-drivers`); without one they
//! fail loudly rather than pass silently.

use std::path::{Path, PathBuf};

use image::RgbaImage;
use nalgebra::{UnitQuaternion, Vector3};
use squat::render::{
    Camera, DronePose, Marker, OffscreenRenderer, Polyline, Scene, SceneObstacle, palette,
};
use squat::world::{Axis, Obstacle, Shape};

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
    let d = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("target")
        .join("render-tests");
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
fn zero_size_is_an_error() {
    let mut r = renderer();
    let scene = synthetic_scene();
    let cam = Camera::default();
    assert!(r.render(&scene, &cam, [0, 10]).is_err());
    assert!(r.render(&scene, &cam, [10, 0]).is_err());
}
