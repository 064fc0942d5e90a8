// crowntwin screen-space overlay: background gradient and head-up display. Vertices are in
// pixels (origin top-left, y down) with sRGB colours and straight alpha.

struct Globals {
    view_proj: mat4x4<f32>,
    eye: vec4<f32>,
    light_dir: vec4<f32>,
    light_color: vec4<f32>,
    sky: vec4<f32>,
    ground: vec4<f32>,
    fog: vec4<f32>,
    // Viewport width, height (px); z = 1 if the target is not sRGB (colours pass through),
    // 0 if it is (colours are converted to linear and the hardware encodes them).
    viewport: vec4<f32>,
};

@group(0) @binding(0) var<uniform> g: Globals;

struct VsIn {
    @location(0) pos: vec2<f32>,
    @location(1) color: vec4<f32>,
};

struct VsOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) color: vec4<f32>,
};

@vertex
fn vs_main(v: VsIn) -> VsOut {
    let size = max(g.viewport.xy, vec2<f32>(1.0, 1.0));
    let ndc = vec2<f32>(v.pos.x / size.x * 2.0 - 1.0, 1.0 - v.pos.y / size.y * 2.0);
    var out: VsOut;
    out.clip = vec4<f32>(ndc, 0.0, 1.0);
    out.color = v.color;
    return out;
}

fn srgb_to_linear(c: vec3<f32>) -> vec3<f32> {
    let lo = c / 12.92;
    let hi = pow((max(c, vec3<f32>(0.0)) + 0.055) / 1.055, vec3<f32>(2.4));
    return select(hi, lo, c <= vec3<f32>(0.04045));
}

@fragment
fn fs_main(in: VsOut) -> @location(0) vec4<f32> {
    var c = in.color.rgb;
    if (g.viewport.z < 0.5) {
        c = srgb_to_linear(c);
    }
    return vec4<f32>(c, in.color.a);
}
