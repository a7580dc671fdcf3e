// Lit, instanced triangle meshes (obstacles, drone parts, markers, spheres).
// Lighting: a hemisphere ambient (sky above, ground below), one directional key light whose
// shadow map (soft-edged by percentage-closer filtering) darkens what lies in its shadow, a
// weak headlight so faces turned from the key light keep their shape; then the depth fade.
// Shading mode 2 is the contact shadow under the vehicle: a soft dark disc, no lighting.

// `Globals`, `globals`, `fog_amount` and `output` come from common.wgsl.

@group(0) @binding(1) var shadow_map: texture_depth_2d;
@group(0) @binding(2) var shadow_sampler: sampler_comparison;

struct VertexIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    // Model matrix columns.
    @location(2) m0: vec4<f32>,
    @location(3) m1: vec4<f32>,
    @location(4) m2: vec4<f32>,
    @location(5) m3: vec4<f32>,
    // Normal matrix columns (inverse transpose of the model's 3x3); n0.w: shading mode
    // (0 lit, 1 unlit, 2 contact shadow); n1.w: share of the depth fade.
    @location(6) n0: vec4<f32>,
    @location(7) n1: vec4<f32>,
    @location(8) n2: vec4<f32>,
    @location(9) color: vec4<f32>,
};

struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) normal: vec3<f32>,
    @location(1) color: vec4<f32>,
    @location(2) world: vec3<f32>,
    @location(3) mode: f32,
    // Position in the unit mesh (the contact shadow's disc coordinates).
    @location(4) local: vec3<f32>,
    @location(5) fog: f32,
    // The point in the shadow map's clip space (moved off the surface along its normal by
    // the normal offset): the light's projection is affine, so it interpolates exactly.
    @location(6) light_clip: vec3<f32>,
};

@vertex
fn vs_main(v: VertexIn) -> VertexOut {
    let model = mat4x4<f32>(v.m0, v.m1, v.m2, v.m3);
    let normal_m = mat3x3<f32>(v.n0.xyz, v.n1.xyz, v.n2.xyz);
    let world = model * vec4<f32>(v.position, 1.0);
    var out: VertexOut;
    out.clip = globals.view_proj * world;
    out.normal = normal_m * v.normal;
    out.color = v.color;
    out.world = world.xyz;
    out.mode = v.n0.w;
    out.local = v.position;
    out.fog = v.n1.w;
    let lifted = world.xyz + normalize(out.normal) * globals.shadow.y;
    out.light_clip = (globals.light_view_proj * vec4<f32>(lifted, 1.0)).xyz;
    return out;
}

// The fraction of the key light reaching the point `p` (shadow-map clip space): four taps
// of the shadow map a texel and a half apart, each a bilinear 2 × 2 comparison, so shadow
// edges are soft (a tent about 3.5 texels wide; on a software rasteriser every tap costs,
// and nine cost lavapipe twice what four do). Outside the map (nothing there casts a
// shadow) the light is full. `textureSampleCompareLevel` needs no uniform control flow, so
// this may run under the shading-mode branch.
fn key_light(p: vec3<f32>) -> f32 {
    let uv = vec2<f32>(p.x * 0.5 + 0.5, 0.5 - p.y * 0.5);
    let d = globals.shadow.x * globals.shadow.z;
    var lit = textureSampleCompareLevel(shadow_map, shadow_sampler, uv + vec2<f32>(-d, -d), p.z);
    lit += textureSampleCompareLevel(shadow_map, shadow_sampler, uv + vec2<f32>(d, -d), p.z);
    lit += textureSampleCompareLevel(shadow_map, shadow_sampler, uv + vec2<f32>(-d, d), p.z);
    lit += textureSampleCompareLevel(shadow_map, shadow_sampler, uv + vec2<f32>(d, d), p.z);
    let inside = all(uv > vec2<f32>(0.0)) && all(uv < vec2<f32>(1.0)) && p.z < 1.0;
    return select(1.0, lit * 0.25, inside);
}

// One `output` call at the end: with an early return for unlit fragments, llvmpipe (which
// runs both sides of a branch under a lane mask) encoded every fragment twice.
@fragment
fn fs_main(in: VertexOut, @builtin(front_facing) front: bool) -> @location(0) vec4<f32> {
    var c = in.color;
    if in.mode < 0.5 {
        var n = normalize(in.normal);
        if !front {
            n = -n;
        }
        let to_eye = normalize(globals.eye.xyz - in.world);
        let l = globals.light_dir.xyz;
        let facing = dot(n, l);
        var sun = 0.0;
        if facing > 0.0 {
            sun = facing * key_light(in.light_clip);
        }
        let ambient = mix(globals.ground.rgb, globals.sky.rgb, 0.5 + 0.5 * n.z);
        let head = max(dot(n, to_eye), 0.0);
        let light = ambient + vec3<f32>(globals.light_dir.w * sun + 0.18 * head);
        c = vec4<f32>(in.color.rgb * light, in.color.a);
    } else if in.mode > 1.5 {
        // Contact shadow: a disc of radius 1 in the mesh's xy, darkest at its centre.
        let r2 = dot(in.local.xy, in.local.xy);
        let falloff = exp(-3.0 * r2) * clamp(1.0 - r2, 0.0, 1.0);
        c = vec4<f32>(in.color.rgb, in.color.a * falloff);
    }
    c = vec4<f32>(mix(c.rgb, globals.fog_color.rgb, in.fog * fog_amount(in.world)), c.a);
    return output(c);
}
