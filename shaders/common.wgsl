// Shared by mesh.wgsl, line.wgsl and shadow.wgsl (prepended to each by the renderer): the
// per-frame uniforms, the depth fade and the output colour encoding.

struct Globals {
    view_proj: mat4x4<f32>,
    // World → the key light's shadow-map clip space (x, y in [-1, 1], depth in [0, 1]).
    light_view_proj: mat4x4<f32>,
    // xyz: camera position (world).
    eye: vec4<f32>,
    // xyz: direction towards the key light (world, unit); w: the light's strength.
    light_dir: vec4<f32>,
    // x, y: viewport size in pixels; z: near plane distance; w: 1 when the shader encodes
    // its output to sRGB (see ENCODE_SRGB), 0 otherwise.
    viewport: vec4<f32>,
    // x: one shadow-map texel in uv; y: normal offset of a shadow lookup, m (about two
    // texels); z: how far apart the PCF taps are, in texels; w: pixels per metre at one
    // metre from the eye (ribbons with a width in metres).
    shadow: vec4<f32>,
    // x: distance at which the depth fade starts, m; y: where it reaches its full amount;
    // z: the full amount (0..1).
    fog: vec4<f32>,
    // rgb: what the depth fade fades to (the background, linear).
    fog_color: vec4<f32>,
    // rgb: ambient light from the sky (surfaces facing up), linear.
    sky: vec4<f32>,
    // rgb: ambient light from the ground (surfaces facing down), linear.
    ground: vec4<f32>,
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

// How much of the fog colour a point at `world` takes: nothing up to `fog.x` metres from the
// eye, `fog.z` from `fog.y` on (a depth cue: far things fade towards the background).
fn fog_amount(world: vec3<f32>) -> f32 {
    let d = distance(world, globals.eye.xyz);
    return globals.fog.z * smoothstep(globals.fog.x, globals.fog.y, d);
}

fn output(c: vec4<f32>) -> vec4<f32> {
    if ENCODE_SRGB {
        return vec4<f32>(encode_srgb(c.rgb), c.a);
    }
    return c;
}
