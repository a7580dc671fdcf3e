// Lit, instanced triangle meshes (obstacles, drone parts, markers, spheres).
// Lighting: Lambert from one directional light plus a weak headlight and ambient.

// `Globals`, `globals` and `output` come from common.wgsl.

struct VertexIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    // Model matrix columns.
    @location(2) m0: vec4<f32>,
    @location(3) m1: vec4<f32>,
    @location(4) m2: vec4<f32>,
    @location(5) m3: vec4<f32>,
    // Normal matrix columns (inverse transpose of the model's 3x3); n0.w = 1 for unlit.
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
    @location(3) unlit: f32,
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
    out.unlit = v.n0.w;
    return out;
}

// One `output` call at the end: with an early return for unlit fragments, llvmpipe (which
// runs both sides of a branch under a lane mask) encoded every fragment twice.
@fragment
fn fs_main(in: VertexOut, @builtin(front_facing) front: bool) -> @location(0) vec4<f32> {
    var c = in.color;
    if in.unlit <= 0.5 {
        var n = normalize(in.normal);
        if !front {
            n = -n;
        }
        let to_eye = normalize(globals.eye.xyz - in.world);
        let sun = max(dot(n, globals.light_dir.xyz), 0.0);
        let head = max(dot(n, to_eye), 0.0);
        let shade = 0.32 + 0.53 * sun + 0.20 * head;
        c = vec4<f32>(in.color.rgb * shade, in.color.a);
    }
    return output(c);
}
