// Shared by mesh.wgsl and line.wgsl (prepended to each by the renderer): the per-frame
// uniforms and the output colour encoding.

struct Globals {
    view_proj: mat4x4<f32>,
    // xyz: camera position (world).
    eye: vec4<f32>,
    // xyz: direction towards the light (world, unit).
    light_dir: vec4<f32>,
    // x, y: viewport size in pixels; z: near plane distance; w: 1 when the shader encodes
    // its output to sRGB (see ENCODE_SRGB), 0 otherwise.
    viewport: vec4<f32>,
};

@group(0) @binding(0) var<uniform> globals: Globals;

// Encode the output to sRGB in the shader (the target is not an sRGB format). A pipeline
// constant rather than a uniform test: a software rasteriser (llvmpipe) runs both sides of a
// branch on a uniform under a lane mask, so the encode would cost every fragment even on an
// sRGB target; a constant condition is folded away when the pipeline is compiled.
override ENCODE_SRGB: bool = true;

// Linear to sRGB transfer function, for targets that are not sRGB formats.
fn encode_srgb(c: vec3<f32>) -> vec3<f32> {
    let lo = c * 12.92;
    let hi = 1.055 * pow(max(c, vec3<f32>(0.0)), vec3<f32>(1.0 / 2.4)) - 0.055;
    return select(hi, lo, c <= vec3<f32>(0.0031308));
}

fn output(c: vec4<f32>) -> vec4<f32> {
    if ENCODE_SRGB {
        return vec4<f32>(encode_srgb(c.rgb), c.a);
    }
    return c;
}
