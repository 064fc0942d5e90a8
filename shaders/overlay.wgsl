// crowntwin screen-space overlay: background gradient and head-up display. Vertices are in
// pixels (origin top-left, y down) with straight alpha; their colours are already encoded for the
// target (linear for an sRGB target, sRGB otherwise), so the fragment stage is a pass-through
// (transcendentals per pixel are what costs most on a software rasterizer).

struct Globals {
    view_proj: mat4x4<f32>,
    eye: vec4<f32>,
    light_dir: vec4<f32>,
    light_color: vec4<f32>,
    sky: vec4<f32>,
    ground: vec4<f32>,
    fog: vec4<f32>,
    // Viewport width, height (px); z = 1 if the target is not sRGB; w unused.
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

fn to_clip(v: VsIn) -> VsOut {
    let size = max(g.viewport.xy, vec2<f32>(1.0, 1.0));
    let ndc = vec2<f32>(v.pos.x / size.x * 2.0 - 1.0, 1.0 - v.pos.y / size.y * 2.0);
    var out: VsOut;
    out.clip = vec4<f32>(ndc, 0.0, 1.0);
    out.color = v.color;
    return out;
}

@vertex
fn vs_main(v: VsIn) -> VsOut {
    return to_clip(v);
}

// The background gradient is drawn after the opaque scene at the far plane (depth 1) with a
// less-or-equal depth test, so only pixels the scene left empty are shaded.
@vertex
fn vs_background(v: VsIn) -> VsOut {
    var out = to_clip(v);
    out.clip.z = 1.0;
    return out;
}

@fragment
fn fs_main(in: VsOut) -> @location(0) vec4<f32> {
    // Colours arrive already in the target's encoding (the renderer converts them on the CPU).
    return in.color;
}
