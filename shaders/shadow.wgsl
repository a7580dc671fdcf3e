// The key light's depth pass: the shadow casters' instances drawn into the shadow map from
// the light (orthographic, fitted to the world). Depth only, no fragment stage.

// `Globals` and `globals` come from common.wgsl.

struct CasterIn {
    @location(0) position: vec3<f32>,
    // Model matrix columns (the same instance layout as mesh.wgsl).
    @location(2) m0: vec4<f32>,
    @location(3) m1: vec4<f32>,
    @location(4) m2: vec4<f32>,
    @location(5) m3: vec4<f32>,
};

@vertex
fn vs_main(v: CasterIn) -> @builtin(position) vec4<f32> {
    let model = mat4x4<f32>(v.m0, v.m1, v.m2, v.m3);
    return globals.light_view_proj * (model * vec4<f32>(v.position, 1.0));
}
