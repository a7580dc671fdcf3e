//! Building a frame's draw lists from a [`Scene`]: instances of the meshes (opaque and
//! translucent, back to front, and the key light's shadow casters), line segments of
//! polylines, the vehicle, its contact shadow and its ghost; the key light's frame and the
//! depth fade.

use super::*;

impl SceneRenderer {
    /// Convert an sRGB scene colour to linear for shading. Shaders encode back to sRGB
    /// themselves when the target is not an sRGB format, so both kinds look the same.
    pub(super) fn color(&self, c: Rgba) -> [f32; 4] {
        [
            srgb_to_linear(c[0]),
            srgb_to_linear(c[1]),
            srgb_to_linear(c[2]),
            c[3],
        ]
    }

    /// The sphere mesh to use for a sphere instance `model`: the coarse one when its
    /// largest semi-axis projects to fewer than [`COARSE_SPHERE_MAX_PX`] pixels.
    fn sphere_lod(&self, kind: MeshKind, model: &Matrix4<f64>) -> MeshKind {
        if kind != MeshKind::Sphere {
            return kind;
        }
        let m3 = model.fixed_view::<3, 3>(0, 0);
        let r = (0..3).map(|c| m3.column(c).norm()).fold(0.0, f64::max);
        let center = Vector3::new(model[(0, 3)], model[(1, 3)], model[(2, 3)]);
        let dist = (center - self.build_eye).norm();
        // Inside or touching the sphere it fills the view: keep the fine mesh.
        let coarse = dist > r && r * self.px_per_m_at_1m < COARSE_SPHERE_MAX_PX * (dist - r);
        if coarse { MeshKind::SphereCoarse } else { kind }
    }

    /// An opaque instance, lit; with `cast` also a shadow caster.
    fn push_opaque(&mut self, kind: MeshKind, model: &Matrix4<f64>, color: Rgba, cast: bool) {
        let kind = self.sphere_lod(kind, model);
        let inst = instance(model, self.color(color), SHADE_LIT, self.mesh_fog);
        self.opaque[kind as usize].push(inst);
        if cast {
            self.casters[kind as usize].push(inst);
        }
    }

    /// A translucent instance shaded by `mode` (`SHADE_LIT` or `SHADE_CONTACT`), sorted by
    /// its centre's distance from the eye.
    fn push_translucent_shaded(
        &mut self,
        kind: MeshKind,
        model: &Matrix4<f64>,
        color: Rgba,
        eye: &Vector3<f64>,
        mode: f32,
    ) {
        let kind = self.sphere_lod(kind, model);
        let center = Vector3::new(model[(0, 3)], model[(1, 3)], model[(2, 3)]);
        let dist = (center - eye).norm() as f32;
        let inst = instance(model, self.color(color), mode, self.mesh_fog);
        self.translucent.push((dist, kind, inst));
    }

    /// A lit translucent instance that casts no shadow.
    fn push_translucent(
        &mut self,
        kind: MeshKind,
        model: &Matrix4<f64>,
        color: Rgba,
        eye: &Vector3<f64>,
    ) {
        self.push_translucent_shaded(kind, model, color, eye, SHADE_LIT);
    }

    /// An instance, translucent when `color` is; either way a shadow caster (a faded
    /// obstacle is still there).
    fn push_mesh(&mut self, kind: MeshKind, model: &Matrix4<f64>, color: Rgba, eye: &Vector3<f64>) {
        if color[3] < 0.999 {
            self.push_translucent(kind, model, color, eye);
            let kind = self.sphere_lod(kind, model);
            let inst = instance(model, self.color(color), SHADE_LIT, self.mesh_fog);
            self.casters[kind as usize].push(inst);
        } else {
            self.push_opaque(kind, model, color, true);
        }
    }

    /// A ribbon segment of the data drawn in the scene (paths, axes, arrows), taking
    /// [`DATA_FOG`] of the depth fade, or the vehicle's share while the vehicle is pushed.
    fn push_segment(
        &mut self,
        a: &Vector3<f64>,
        b: &Vector3<f64>,
        ca: Rgba,
        cb: Rgba,
        width_px: f32,
    ) {
        let fog = DATA_FOG.min(self.mesh_fog);
        self.push_segment_styled(a, b, [ca, cb], width_px, 0.0, fog);
    }

    /// A ribbon segment `width_px` pixels wide, or `width_m` metres where that is wider,
    /// taking `fog` of the depth fade.
    fn push_segment_styled(
        &mut self,
        a: &Vector3<f64>,
        b: &Vector3<f64>,
        [ca, cb]: [Rgba; 2],
        width_px: f32,
        width_m: f64,
        fog: f32,
    ) {
        let (ca, cb) = (self.color(ca), self.color(cb));
        self.segments.push(Segment {
            p0_width: [a.x as f32, a.y as f32, a.z as f32, width_px],
            p1: [b.x as f32, b.y as f32, b.z as f32, 0.0],
            c0: ca,
            c1: cb,
            style: [fog, width_m as f32, 0.0, 0.0],
        });
    }

    fn push_polyline(&mut self, line: &Polyline) {
        let pts = &line.points;
        for i in 1..pts.len() {
            let (ca, cb) = match &line.vertex_colors {
                Some(c) if c.len() == pts.len() => (c[i - 1], c[i]),
                _ => (line.color, line.color),
            };
            if !(pts[i - 1].iter().all(|x| x.is_finite()) && pts[i].iter().all(|x| x.is_finite())) {
                continue;
            }
            self.push_segment_styled(
                &pts[i - 1],
                &pts[i],
                [ca, cb],
                line.width_px,
                line.width_m.max(0.0),
                DATA_FOG,
            );
        }
    }

    /// Turn the scene into instance and segment lists.
    pub(super) fn build(&mut self, scene: &Scene, camera: &Camera, size_px: [u32; 2]) {
        for l in self.opaque.iter_mut().chain(self.casters.iter_mut()) {
            l.clear();
        }
        self.translucent.clear();
        self.segments.clear();
        self.late_segments.clear();
        let eye = camera.eye();
        self.build_eye = eye;
        self.px_per_m_at_1m = size_px[1] as f64 / (2.0 * (camera.fov_y * 0.5).tan());
        let (bmin, bmax) = (scene.bounds_min, scene.bounds_max);
        let extent = bmax - bmin;
        let (light_view_proj, texel_m) = fit_key_light(&bmin, &bmax, &key_light_direction());
        self.light_view_proj = light_view_proj;
        self.shadow_texel_m = texel_m;
        self.fog = depth_fade(&bmin, &bmax, &eye);

        self.push_floor(bmin, bmax);
        self.push_obstacles(scene, &eye);

        // Polylines.
        for line in &scene.polylines {
            self.push_polyline(line);
        }

        // Markers and plan knots.
        for m in &scene.markers {
            let model = trs(
                &m.position,
                &Matrix3::identity(),
                &Vector3::repeat(m.radius_m),
            );
            self.push_mesh(MeshKind::Sphere, &model, m.color, &eye);
        }
        let knot_r = 0.012 * extent.max().max(1.0);
        for k in &scene.plan_knots {
            // A knot is 1.2 % of the world across, but never more than KNOT_MAX_PX on
            // screen: in a close view (follow, chase) full-size knots hide the vehicle.
            let max_r = KNOT_MAX_PX * (k - eye).norm() / self.px_per_m_at_1m;
            let model = trs(k, &Matrix3::identity(), &Vector3::repeat(knot_r.min(max_r)));
            // Plan knots cast no shadow: a row of dots on the floor would only be noise.
            self.push_opaque(MeshKind::Sphere, &model, palette::PLAN, false);
        }

        // Vehicle, and the comparison's ghost.
        if let Some(d) = &scene.drone {
            self.push_drone(d, camera, size_px, scene, &eye);
        }
        if let Some(g) = &scene.ghost {
            self.push_ghost(g, camera, size_px, &eye);
        }
        if let Some(e) = &scene.estimate {
            self.push_estimate(e, scene, camera, size_px, &eye);
        }

        // Sensing range.
        if let Some(s) = &scene.sensing
            && s.radius_m.is_finite()
            && s.radius_m > 0.0
        {
            let model = trs(
                &s.center,
                &Matrix3::identity(),
                &Vector3::repeat(s.radius_m),
            );
            self.push_translucent(MeshKind::Sphere, &model, palette::SENSING, &eye);
        }
    }

    /// The ground slab just under the floor, the grid on it and the bounds box.
    fn push_floor(&mut self, bmin: Vector3<f64>, bmax: Vector3<f64>) {
        let extent = bmax - bmin;
        // Ground slab just under the floor, then the grid and the bounds box.
        let ground_pad = 0.05 * extent.x.max(extent.y);
        let ground_t = 0.02 * extent.max().max(0.1);
        let ground_center = Vector3::new(
            (bmin.x + bmax.x) * 0.5,
            (bmin.y + bmax.y) * 0.5,
            bmin.z - ground_t * 0.5 - 1e-3,
        );
        let ground_size = Vector3::new(
            extent.x + 2.0 * ground_pad,
            extent.y + 2.0 * ground_pad,
            ground_t,
        );
        let colors = self.theme.colors();
        self.push_opaque(
            MeshKind::Cube,
            &trs(&ground_center, &Matrix3::identity(), &ground_size),
            colors.floor,
            false,
        );
        let spacing = grid_spacing(extent.x.max(extent.y));
        let grid_color = colors.grid;
        let grid = |r: &mut Self, a: Vector3<f64>, b: Vector3<f64>| {
            r.push_segment_styled(&a, &b, [grid_color; 2], 1.5, 0.0, 1.0);
        };
        let z = bmin.z + 1e-3 * extent.max().max(1.0);
        let mut x = (bmin.x / spacing).ceil() * spacing;
        while x <= bmax.x + 1e-9 {
            grid(self, Vector3::new(x, bmin.y, z), Vector3::new(x, bmax.y, z));
            x += spacing;
        }
        let mut y = (bmin.y / spacing).ceil() * spacing;
        while y <= bmax.y + 1e-9 {
            grid(self, Vector3::new(bmin.x, y, z), Vector3::new(bmax.x, y, z));
            y += spacing;
        }
        let box_color = colors.bounds;
        let corner = |i: usize| {
            Vector3::new(
                if i & 1 == 0 { bmin.x } else { bmax.x },
                if i & 2 == 0 { bmin.y } else { bmax.y },
                if i & 4 == 0 { bmin.z } else { bmax.z },
            )
        };
        for i in 0..8usize {
            for bit in [1usize, 2, 4] {
                if i & bit == 0 {
                    let (a, b) = (corner(i), corner(i | bit));
                    self.push_segment_styled(&a, &b, [box_color; 2], 2.0, 0.0, 1.0);
                }
            }
        }
    }

    /// The obstacles; those between the camera and the vehicle (within
    /// [`OCCLUDER_MARGIN`] of the line of sight) go translucent when asked.
    fn push_obstacles(&mut self, scene: &Scene, eye: &Vector3<f64>) {
        let (bmin, bmax) = (scene.bounds_min, scene.bounds_max);
        // Obstacles. Those between the camera and the vehicle go translucent when asked.
        let target = scene
            .drone
            .as_ref()
            .map(|d| d.p)
            .filter(|_| scene.see_through_occluders);
        for so in &scene.obstacles {
            // Within a margin of the line of sight (a tenth of its length): an obstacle
            // that grazes it, or stands just beside it near the camera, hides the drone
            // and what is around it as much as one it crosses.
            let occludes = target.is_some_and(|t| {
                let margin = OCCLUDER_MARGIN * (t - eye).norm();
                segment_hits(&so.obstacle.inflated(margin), eye, &t)
            });
            let base = if so.known {
                palette::OBSTACLE
            } else {
                palette::OBSTACLE_UNKNOWN
            };
            let alpha = if !so.known {
                UNKNOWN_ALPHA
            } else if scene.see_through || occludes {
                SEE_THROUGH_ALPHA
            } else {
                1.0
            };
            let color = [base[0], base[1], base[2], alpha];
            let o = &so.obstacle;
            let (kind, model) = match &o.shape {
                Shape::Box { half_extents } => (
                    MeshKind::Cube,
                    trs(&o.center, &Matrix3::identity(), &(half_extents * 2.0)),
                ),
                Shape::Ellipsoid { semi_axes } => (
                    MeshKind::Sphere,
                    trs(&o.center, &Matrix3::identity(), semi_axes),
                ),
                Shape::Cylinder {
                    axis,
                    radius,
                    half_length,
                } => {
                    let a = axis.index();
                    let (center, half) = match half_length {
                        Some(h) => (o.center, *h),
                        None => {
                            // Clip an infinite cylinder to the world bounds along its axis.
                            let mut c = o.center;
                            c[a] = (bmin[a] + bmax[a]) * 0.5;
                            (c, (bmax[a] - bmin[a]) * 0.5)
                        }
                    };
                    (
                        MeshKind::Cylinder,
                        trs(
                            &center,
                            &axis_rotation(*axis),
                            &Vector3::new(*radius, *radius, half),
                        ),
                    )
                }
            };
            self.push_mesh(kind, &model, color, eye);
        }
    }

    /// The ghost vehicle: body, arms and rotors translucent, no axes or arrows.
    fn push_ghost(
        &mut self,
        d: &crate::scene::DronePose,
        camera: &Camera,
        size_px: [u32; 2],
        eye: &Vector3<f64>,
    ) {
        let Some((px_per_m, min_arm_px)) = vehicle_pixels(&d.p, camera, size_px) else {
            return;
        };
        let arm = d.arm_length_m.max(1e-3).max(min_arm_px / px_per_m);
        self.push_translucent_vehicle(d, arm, palette::GHOST, eye);
    }

    /// The estimated pose: a translucent vehicle as large as the drawn vehicle (a little
    /// larger, so that it shows around it when they coincide), its body axes, and a line
    /// from the true vehicle's centre to it.
    fn push_estimate(
        &mut self,
        d: &crate::scene::DronePose,
        scene: &Scene,
        camera: &Camera,
        size_px: [u32; 2],
        eye: &Vector3<f64>,
    ) {
        let Some((px_per_m, min_arm_px)) = vehicle_pixels(&d.p, camera, size_px) else {
            return;
        };
        let arm = 1.12
            * scene
                .vehicle_scale
                .drawn_arm(d.arm_length_m, px_per_m, min_arm_px);
        self.push_translucent_vehicle(d, arm, palette::ESTIMATE, eye);
        let c = palette::ESTIMATE;
        let solid = [c[0], c[1], c[2], 1.0];
        let rot: Matrix3<f64> = *d.q.to_rotation_matrix().matrix();
        for axis in [Vector3::x(), Vector3::y(), Vector3::z()] {
            let tip = d.p + rot * axis * (1.9 * arm);
            self.push_segment(&d.p, &tip, solid, solid, 1.5);
        }
        if let Some(truth) = &scene.drone
            && truth.p.iter().all(|x| x.is_finite())
            && (truth.p - d.p).norm() * px_per_m > 1.0
        {
            self.push_segment(&truth.p, &d.p, solid, solid, 1.5);
        }
    }

    /// Body, arms and rotors of a vehicle at `d` with arm `arm`, translucent in colour `c`.
    fn push_translucent_vehicle(
        &mut self,
        d: &crate::scene::DronePose,
        arm: f64,
        c: crate::scene::Rgba,
        eye: &Vector3<f64>,
    ) {
        let rot: Matrix3<f64> = *d.q.to_rotation_matrix().matrix();
        let model = |c: Vector3<f64>, r: Matrix3<f64>, s: Vector3<f64>| {
            trs(&(d.p + rot * c), &(rot * r), &s)
        };
        let body = model(
            Vector3::zeros(),
            Matrix3::identity(),
            Vector3::new(0.6, 0.6, 0.25) * arm,
        );
        self.push_translucent(MeshKind::Cube, &body, c, eye);
        for k in 0..2 {
            let yaw = std::f64::consts::FRAC_PI_4 + k as f64 * std::f64::consts::FRAC_PI_2;
            let r = *Rotation3::from_axis_angle(&Vector3::z_axis(), yaw).matrix();
            let m = model(
                Vector3::zeros(),
                r,
                Vector3::new(2.0 * arm, 0.12 * arm, 0.08 * arm),
            );
            self.push_translucent(MeshKind::Cube, &m, c, eye);
        }
        for k in 0..4 {
            let yaw = std::f64::consts::FRAC_PI_4 + k as f64 * std::f64::consts::FRAC_PI_2;
            let at = Vector3::new(yaw.cos(), yaw.sin(), 0.12) * arm;
            let m = model(
                at,
                Matrix3::identity(),
                Vector3::new(0.45 * arm, 0.45 * arm, 0.03 * arm),
            );
            self.push_translucent(MeshKind::Cylinder, &m, c, eye);
        }
    }

    /// The contact shadow: a soft dark disc on the floor under the vehicle, wider and
    /// fainter the higher the vehicle flies above it, so its height reads at a glance, and
    /// a plumb line down to it.
    fn push_contact_shadow(
        &mut self,
        d: &crate::scene::DronePose,
        arm: f64,
        scene: &Scene,
        eye: &Vector3<f64>,
    ) {
        let (bmin, bmax) = (scene.bounds_min, scene.bounds_max);
        let extent = bmax - bmin;
        let height = d.p.z - bmin.z;
        let pad = 0.05 * extent.x.max(extent.y);
        let over_floor = (bmin.x - pad..=bmax.x + pad).contains(&d.p.x)
            && (bmin.y - pad..=bmax.y + pad).contains(&d.p.y);
        if !(height > 0.0 && over_floor) {
            return;
        }
        let (radius, alpha) = contact_shadow_disc(height, extent.z, arm);
        let alpha = alpha as f32;
        let at = Vector3::new(d.p.x, d.p.y, bmin.z + 5e-4 * extent.max().max(1.0));
        let model = trs(
            &at,
            &Matrix3::identity(),
            &Vector3::new(radius, radius, 1.0),
        );
        let c = self.theme.colors().contact_shadow;
        self.push_translucent_shaded(
            MeshKind::Quad,
            &model,
            [c[0], c[1], c[2], alpha],
            eye,
            SHADE_CONTACT,
        );
        // A thin plumb line from the vehicle down to the disc's centre joins the two.
        let line = [c[0], c[1], c[2], 0.35];
        self.push_segment(&d.p, &at, line, line, 1.5);
    }

    fn push_drone(
        &mut self,
        d: &crate::scene::DronePose,
        camera: &Camera,
        size_px: [u32; 2],
        scene: &Scene,
        eye: &Vector3<f64>,
    ) {
        if !d.p.iter().all(|x| x.is_finite()) {
            return;
        }
        if scene.show_collision_sphere && d.collision_radius_m > 0.0 {
            let model = trs(
                &d.p,
                &Matrix3::identity(),
                &Vector3::repeat(d.collision_radius_m),
            );
            self.push_translucent(MeshKind::Sphere, &model, palette::COLLISION_SPHERE, eye);
        }
        self.mesh_fog = VEHICLE_FOG;
        self.push_vehicle(d, camera, size_px, scene, eye);
        self.mesh_fog = 1.0;
    }

    /// The vehicle's meshes, axes, thrust arrow, contact shadow and collision halo.
    fn push_vehicle(
        &mut self,
        d: &crate::scene::DronePose,
        camera: &Camera,
        size_px: [u32; 2],
        scene: &Scene,
        eye: &Vector3<f64>,
    ) {
        let collided = scene.collided;
        // Never draw the model smaller than a few pixels: scale the arm up when far away.
        let Some((px_per_m, min_arm_px)) = vehicle_pixels(&d.p, camera, size_px) else {
            return;
        };
        let arm = scene
            .vehicle_scale
            .drawn_arm(d.arm_length_m, px_per_m, min_arm_px);
        let rot: Matrix3<f64> = *d.q.to_rotation_matrix().matrix();
        let body_model =
            |local_center: Vector3<f64>, local_rot: Matrix3<f64>, scale: Vector3<f64>| {
                let c = d.p + rot * local_center;
                trs(&c, &(rot * local_rot), &scale)
            };
        self.push_contact_shadow(d, arm, scene, eye);
        let body = [0.18, 0.20, 0.24, 1.0];
        let arm_color = [0.30, 0.32, 0.36, 1.0];
        self.push_opaque(
            MeshKind::Cube,
            &body_model(
                Vector3::zeros(),
                Matrix3::identity(),
                Vector3::new(0.6, 0.6, 0.25) * arm,
            ),
            body,
            true,
        );
        // The heading mark: a bright nose on the body's +x face (with the two front rotors
        // coloured apart from the rear ones, the heading reads at any zoom).
        self.push_opaque(
            MeshKind::Cube,
            &body_model(
                Vector3::new(0.42, 0.0, 0.02) * arm,
                Matrix3::identity(),
                Vector3::new(0.34, 0.22, 0.16) * arm,
            ),
            palette::VEHICLE_FRONT,
            true,
        );
        for k in 0..2 {
            let yaw = std::f64::consts::FRAC_PI_4 + k as f64 * std::f64::consts::FRAC_PI_2;
            let r = *Rotation3::from_axis_angle(&Vector3::z_axis(), yaw).matrix();
            self.push_opaque(
                MeshKind::Cube,
                &body_model(
                    Vector3::zeros(),
                    r,
                    Vector3::new(2.0 * arm, 0.12 * arm, 0.08 * arm),
                ),
                arm_color,
                true,
            );
        }
        for k in 0..4 {
            let yaw = std::f64::consts::FRAC_PI_4 + k as f64 * std::f64::consts::FRAC_PI_2;
            let c = Vector3::new(yaw.cos(), yaw.sin(), 0.12) * arm;
            // Motor under the rotor, then the rotor disc; rotors 0 and 3 are the front pair
            // (body +x).
            self.push_opaque(
                MeshKind::Cylinder,
                &body_model(
                    Vector3::new(c.x, c.y, 0.04 * arm),
                    Matrix3::identity(),
                    Vector3::new(0.11 * arm, 0.11 * arm, 0.08 * arm),
                ),
                body,
                true,
            );
            let rotor = if k == 0 || k == 3 {
                palette::ROTOR_FRONT
            } else {
                palette::ROTOR
            };
            self.push_opaque(
                MeshKind::Cylinder,
                &body_model(
                    c,
                    Matrix3::identity(),
                    Vector3::new(0.45 * arm, 0.45 * arm, 0.03 * arm),
                ),
                rotor,
                true,
            );
        }
        // Body axes (x red, y green, z blue) and the thrust arrow.
        let axes = [
            (Vector3::x(), [0.9, 0.15, 0.15, 1.0]),
            (Vector3::y(), [0.15, 0.75, 0.2, 1.0]),
            (Vector3::z(), [0.15, 0.3, 0.95, 1.0]),
        ];
        for (axis, c) in axes {
            let tip = d.p + rot * axis * (1.6 * arm);
            self.push_segment(&d.p, &tip, c, c, 2.5);
        }
        let weight = d.mass_kg * d.gravity_mps2;
        if weight > 0.0 && d.thrust_n.is_finite() && d.thrust_n > 0.0 {
            let len = 2.5 * arm * d.thrust_n / weight;
            let dir = rot * Vector3::z();
            let base = d.p + dir * (0.2 * arm);
            let tip = base + dir * len;
            let c = [0.98, 0.55, 0.05, 1.0];
            self.push_segment(&base, &tip, c, c, 4.0);
            // Arrow head: a short cone approximated by a thin sphere at the tip.
            let head = trs(&tip, &rot, &Vector3::new(0.18 * arm, 0.18 * arm, 0.3 * arm));
            self.push_opaque(MeshKind::Sphere, &head, c, false);
        }
        if collided {
            let halo = trs(&d.p, &Matrix3::identity(), &Vector3::repeat(2.2 * arm));
            self.push_translucent(MeshKind::Sphere, &halo, palette::COLLISION, eye);
            let ring = [1.0, 0.0, 0.0, 1.0];
            let r = 2.4 * arm;
            let n = 32;
            for i in 0..n {
                let a0 = i as f64 / n as f64 * std::f64::consts::TAU;
                let a1 = (i + 1) as f64 / n as f64 * std::f64::consts::TAU;
                let p0 = d.p + Vector3::new(a0.cos(), a0.sin(), 0.0) * r;
                let p1 = d.p + Vector3::new(a1.cos(), a1.sin(), 0.0) * r;
                self.push_segment(&p0, &p1, ring, ring, 4.0);
                let seg = self.segments.pop().expect("just pushed");
                self.late_segments.push(seg);
            }
        }
    }
}

/// Largest on-screen radius of a plan knot, pixels.
const KNOT_MAX_PX: f64 = 8.0;

/// How far from the line of sight, as a share of its length, an obstacle still counts as
/// hiding the vehicle (`Scene::see_through_occluders`).
const OCCLUDER_MARGIN: f64 = 0.1;

/// Shading modes of an instance (`n0.w` in `shaders/mesh.wgsl`).
const SHADE_LIT: f32 = 0.0;
/// The contact shadow's soft disc.
const SHADE_CONTACT: f32 = 2.0;

/// How much of the depth fade the scene's data lines take (the floor grid and the bounds
/// take all of it): enough to place them in depth, not so much that a far path goes pale.
const DATA_FOG: f32 = 0.6;

/// How much of the depth fade the vehicle's meshes and lines take: it is what a picture is
/// about.
const VEHICLE_FOG: f32 = 0.25;

/// Darkness of the contact shadow at the centre of its disc when the vehicle sits on the
/// floor; a vehicle at the world's height gets a quarter of it.
const CONTACT_SHADOW_ALPHA: f64 = 0.55;

/// Radius (m) and centre alpha of the contact shadow of a vehicle drawn with arm `arm_m`
/// flying `height_m` above the floor of a world `world_height_m` high: 1.5 arms and
/// [`CONTACT_SHADOW_ALPHA`] on the floor, growing linearly to 3 arms and falling to a quarter
/// of the alpha at the world's height.
fn contact_shadow_disc(height_m: f64, world_height_m: f64, arm_m: f64) -> (f64, f64) {
    let rel = height_m.max(0.0) / world_height_m.max(1.0);
    let radius = arm_m * (1.5 + 1.5 * rel);
    let alpha = CONTACT_SHADOW_ALPHA / (1.0 + 3.0 * rel);
    (radius, alpha)
}

/// The key light's orthographic view fitted to the world: the bounds, the ground slab
/// around them and room above them (a vehicle flying over the top still casts a shadow).
/// Returns world → shadow-map clip space (x, y in `[-1, 1]`, depth in `[0, 1]`, the light's
/// side at 0) and the size of one shadow-map texel, m. `to_light` is a unit vector.
pub(super) fn fit_key_light(
    bmin: &Vector3<f64>,
    bmax: &Vector3<f64>,
    to_light: &Vector3<f64>,
) -> (Matrix4<f64>, f64) {
    let extent = bmax - bmin;
    let span = extent.max().max(1.0);
    let pad = 0.05 * extent.x.max(extent.y) + 0.01 * span;
    let lo = Vector3::new(bmin.x - pad, bmin.y - pad, bmin.z - 0.03 * span);
    let hi = Vector3::new(bmax.x + pad, bmax.y + pad, bmax.z + 0.5 * span);
    // Light frame: `f` along the light's travel, `r` and `u` across it.
    let f = -to_light;
    let r = f
        .cross(&Vector3::z())
        .try_normalize(1e-9)
        .unwrap_or_else(Vector3::x);
    let u = r.cross(&f);
    let (mut min, mut max) = (
        Vector3::repeat(f64::INFINITY),
        Vector3::repeat(f64::NEG_INFINITY),
    );
    for i in 0..8 {
        let p = Vector3::new(
            if i & 1 == 0 { lo.x } else { hi.x },
            if i & 2 == 0 { lo.y } else { hi.y },
            if i & 4 == 0 { lo.z } else { hi.z },
        );
        let q = Vector3::new(r.dot(&p), u.dot(&p), f.dot(&p));
        min = min.inf(&q);
        max = max.sup(&q);
    }
    let c = (min + max) * 0.5;
    let h = ((max - min) * 0.5).map(|v| v.max(1e-6));
    let depth = max.z - min.z;
    #[rustfmt::skip]
    let m = Matrix4::new(
        r.x / h.x, r.y / h.x, r.z / h.x, -c.x / h.x,
        u.x / h.y, u.y / h.y, u.z / h.y, -c.y / h.y,
        f.x / depth, f.y / depth, f.z / depth, -min.z / depth,
        0.0, 0.0, 0.0, 1.0,
    );
    let texel_m = 2.0 * h.x.max(h.y) / SHADOW_MAP_PX as f64;
    (m, texel_m)
}

/// The depth fade seen from `eye` (`Globals::fog`): from the nearest to the farthest point
/// of the world's bounding sphere, up to an amount that grows with the world's size (a few
/// tens of percent: a cue, not a haze).
fn depth_fade(bmin: &Vector3<f64>, bmax: &Vector3<f64>, eye: &Vector3<f64>) -> [f32; 4] {
    let center = (bmin + bmax) * 0.5;
    let radius = ((bmax - bmin) * 0.5).norm().max(0.5);
    let d = (eye - center).norm();
    let (start, end) = ((d - radius).max(0.0), d + radius);
    // About nothing in a 10 m room, a third in a 50 m forest.
    let amount = ((radius - 5.0) / 70.0).clamp(0.0, 0.35);
    [start as f32, end as f32, amount as f32, 0.0]
}

/// A grid step of 1, 2 or 5 × 10ⁿ m giving about 10–25 lines across `extent`.
fn grid_spacing(extent: f64) -> f64 {
    if !(extent.is_finite() && extent > 0.0) {
        return 1.0;
    }
    let raw = extent / 12.0;
    let p = 10f64.powf(raw.log10().floor());
    let m = raw / p;
    let step = if m < 1.5 {
        1.0
    } else if m < 3.5 {
        2.0
    } else if m < 7.5 {
        5.0
    } else {
        10.0
    };
    step * p
}

/// Rotation taking the mesh z axis onto a world axis.
fn axis_rotation(axis: Axis) -> Matrix3<f64> {
    match axis {
        Axis::Z => Matrix3::identity(),
        Axis::X => {
            *UnitQuaternion::from_axis_angle(&Vector3::y_axis(), std::f64::consts::FRAC_PI_2)
                .to_rotation_matrix()
                .matrix()
        }
        Axis::Y => {
            *UnitQuaternion::from_axis_angle(&Vector3::x_axis(), -std::f64::consts::FRAC_PI_2)
                .to_rotation_matrix()
                .matrix()
        }
    }
}

/// Translation × rotation × scale.
fn trs(t: &Vector3<f64>, r: &Matrix3<f64>, s: &Vector3<f64>) -> Matrix4<f64> {
    let rs = r * Matrix3::from_diagonal(s);
    let mut m = Matrix4::identity();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&rs);
    m.fixed_view_mut::<3, 1>(0, 3).copy_from(t);
    m
}

/// An instance of a unit mesh: its model and normal matrices, colour, shading mode and
/// share of the depth fade.
fn instance(model: &Matrix4<f64>, color: [f32; 4], mode: f32, fog: f32) -> Instance {
    let m3: Matrix3<f64> = model.fixed_view::<3, 3>(0, 0).into_owned();
    let n = m3
        .try_inverse()
        .map(|i| i.transpose())
        .unwrap_or_else(Matrix3::identity);
    let mut normal = [[0.0f32; 4]; 3];
    for (c, col) in normal.iter_mut().enumerate() {
        for r in 0..3 {
            col[r] = n[(r, c)] as f32;
        }
    }
    normal[0][3] = mode;
    normal[1][3] = fog;
    Instance {
        model: to_f32_mat(model),
        normal,
        color,
    }
}

/// Column-major f32 copy of a matrix (WGSL's layout).
pub(super) fn to_f32_mat(m: &Matrix4<f64>) -> [[f32; 4]; 4] {
    let mut out = [[0.0f32; 4]; 4];
    for (c, col) in out.iter_mut().enumerate() {
        for (r, v) in col.iter_mut().enumerate() {
            *v = m[(r, c)] as f32;
        }
    }
    out
}

/// sRGB transfer function inverse.
fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

/// Whether the segment from `a` to `b` passes through `o` (sampled every 1/64 of its
/// length, the last 5 % next to the vehicle left out so the obstacle the vehicle touches
/// stays opaque).
fn segment_hits(o: &squat_core::world::Obstacle, a: &Vector3<f64>, b: &Vector3<f64>) -> bool {
    (0..61).any(|i| {
        let p = a + (b - a) * (i as f64 / 64.0);
        o.signed_distance(&p) < 0.0
    })
}

/// How many pixels a metre at `p` spans in a `size_px` image from `camera`, and the
/// fewest pixels a vehicle's arm is drawn with (the vehicle, its ghost and its estimate
/// are never drawn smaller than a few pixels); None where `p` is not finite (nothing is
/// drawn there).
fn vehicle_pixels(p: &Vector3<f64>, camera: &Camera, size_px: [u32; 2]) -> Option<(f64, f64)> {
    if !p.iter().all(|x| x.is_finite()) {
        return None;
    }
    let h = size_px[1] as f64;
    let dist = (p - camera.eye()).norm().max(1e-6);
    let px_per_m = h / (2.0 * dist * (camera.fov_y * 0.5).tan());
    Some((px_per_m, (0.02 * h).clamp(4.0, 14.0)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_contact_shadow_widens_and_fades_with_height() {
        let (r0, a0) = contact_shadow_disc(0.0, 5.0, 0.2);
        assert!((r0 - 0.3).abs() < 1e-12 && (a0 - CONTACT_SHADOW_ALPHA).abs() < 1e-12);
        let mut last = (r0, a0);
        for h in [0.5, 1.0, 2.5, 5.0] {
            let (r, a) = contact_shadow_disc(h, 5.0, 0.2);
            assert!(r > last.0 && a < last.1, "{h} m: {r} m, alpha {a}");
            last = (r, a);
        }
        // At the world's height: twice as wide, a quarter as dark.
        assert!((last.0 - 2.0 * r0).abs() < 1e-12);
        assert!((last.1 - a0 / 4.0).abs() < 1e-12);
    }

    #[test]
    fn the_key_light_fit_holds_the_world_and_room_above_it() {
        let (bmin, bmax) = (
            Vector3::new(-10.0, -5.0, 0.0),
            Vector3::new(20.0, 45.0, 15.0),
        );
        let l = key_light_direction();
        let (m, texel) = fit_key_light(&bmin, &bmax, &l);
        let clip = |p: Vector3<f64>| m * p.push(1.0);
        for i in 0..8 {
            let p = Vector3::new(
                if i & 1 == 0 { bmin.x } else { bmax.x },
                if i & 2 == 0 { bmin.y } else { bmax.y },
                if i & 4 == 0 { bmin.z } else { bmax.z + 10.0 },
            );
            let c = clip(p);
            assert!(c.x.abs() <= 1.0 && c.y.abs() <= 1.0, "{p:?} → {c:?}");
            assert!((0.0..=1.0).contains(&c.z), "{p:?} → depth {}", c.z);
        }
        // Nearer the light is smaller depth; a texel is a few centimetres here.
        let a = Vector3::new(5.0, 20.0, 1.0);
        assert!(clip(a + l).z < clip(a).z);
        assert!(texel > 0.01 && texel < 0.1, "{texel}");
    }

    #[test]
    fn grid_spacing_is_round() {
        assert_eq!(grid_spacing(10.0), 1.0);
        assert_eq!(grid_spacing(30.0), 2.0);
        assert_eq!(grid_spacing(100.0), 10.0);
        assert_eq!(grid_spacing(f64::NAN), 1.0);
    }

    #[test]
    fn axis_rotation_maps_z_to_axis() {
        for (axis, e) in [
            (Axis::X, Vector3::x()),
            (Axis::Y, Vector3::y()),
            (Axis::Z, Vector3::z()),
        ] {
            assert!((axis_rotation(axis) * Vector3::z() - e).norm() < 1e-12);
        }
    }

    #[test]
    fn segment_hits_finds_the_occluder_only() {
        use squat_core::world::{Obstacle, Shape};
        let wall = Obstacle {
            center: Vector3::new(5.0, 0.0, 0.0),
            shape: Shape::Box {
                half_extents: Vector3::new(0.5, 2.0, 2.0),
            },
        };
        let eye = Vector3::new(0.0, 0.0, 0.0);
        assert!(segment_hits(&wall, &eye, &Vector3::new(10.0, 0.0, 0.0)));
        assert!(!segment_hits(&wall, &eye, &Vector3::new(10.0, 9.0, 0.0)));
        assert!(!segment_hits(&wall, &eye, &Vector3::new(3.0, 0.0, 0.0)));
    }
}
