// Screen-space-width ribbons: six vertices per segment (the segment's data repeated in each),
// corner = vertex_index % 6.
// Each segment is expanded in pixels perpendicular to its projected direction and
// extended by half its width at both ends so that consecutive segments join without gaps.
// A ribbon with a width in metres (the tracking tube) is as wide as that width seen from the
// eye, never narrower than its width in pixels, so it still shows in an overview.

// `Globals`, `globals`, `fog_amount` and `output` come from common.wgsl.

struct SegmentIn {
    @builtin(vertex_index) vertex: u32,
    // xyz: first end (world); w: width in pixels (the least width when y of `style` is set).
    @location(0) p0: vec4<f32>,
    // xyz: second end (world).
    @location(1) p1: vec4<f32>,
    @location(2) c0: vec4<f32>,
    @location(3) c1: vec4<f32>,
    // x: how much of the depth fade the ribbon takes (1 for the floor grid and the bounds,
    // less for data); y: width in metres (0: the width is in pixels only).
    @location(4) style: vec4<f32>,
};

struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) color: vec4<f32>,
    @location(1) world: vec3<f32>,
    @location(2) fog: f32,
};

@vertex
fn vs_main(s: SegmentIn) -> VertexOut {
    var a = globals.view_proj * vec4<f32>(s.p0.xyz, 1.0);
    var b = globals.view_proj * vec4<f32>(s.p1.xyz, 1.0);
    let near = globals.viewport.z;
    var out: VertexOut;
    if a.w < near && b.w < near {
        // Entirely behind the camera: a degenerate triangle outside the view.
        out.clip = vec4<f32>(2.0, 2.0, 2.0, 1.0);
        out.color = vec4<f32>(0.0);
        out.world = s.p0.xyz;
        out.fog = 0.0;
        return out;
    }
    // Clip the segment to the near plane so the projection stays valid.
    if a.w < near {
        a = mix(a, b, (near - a.w) / (b.w - a.w));
    } else if b.w < near {
        b = mix(b, a, (near - b.w) / (a.w - b.w));
    }
    let half_vp = globals.viewport.xy * 0.5;
    let sa = a.xy / a.w * half_vp;
    let sb = b.xy / b.w * half_vp;
    var dir = sb - sa;
    let len = length(dir);
    if len < 1e-4 {
        dir = vec2<f32>(1.0, 0.0);
    } else {
        dir = dir / len;
    }
    let perp = vec2<f32>(-dir.y, dir.x);
    // Corner table: (end, side) for two triangles.
    var ends = array<f32, 6>(0.0, 0.0, 1.0, 1.0, 0.0, 1.0);
    var sides = array<f32, 6>(-1.0, 1.0, -1.0, -1.0, 1.0, 1.0);
    let corner = s.vertex % 6u;
    let end = ends[corner];
    let side = sides[corner];
    var clip = a;
    var color = s.c0;
    var world = s.p0.xyz;
    var sign = -1.0;
    if end > 0.5 {
        clip = b;
        color = s.c1;
        world = s.p1.xyz;
        sign = 1.0;
    }
    // clip.w is the distance along the view axis: a metre there spans shadow.w / w pixels.
    let half_w = 0.5 * max(s.p0.w, s.style.y * globals.shadow.w / max(clip.w, near));
    let offset_px = perp * side * half_w + dir * (sign * half_w);
    clip = vec4<f32>(clip.xy + offset_px / half_vp * clip.w, clip.z, clip.w);
    out.clip = clip;
    out.color = color;
    out.world = world;
    out.fog = s.style.x;
    return out;
}

@fragment
fn fs_main(in: VertexOut) -> @location(0) vec4<f32> {
    let f = in.fog * fog_amount(in.world);
    return output(vec4<f32>(mix(in.color.rgb, globals.fog_color.rgb, f), in.color.a));
}
