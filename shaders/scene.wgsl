// crowntwin rig scene: instanced unit meshes, hemisphere ambient + directional Lambert/Blinn-Phong,
// procedural floor grid. Output is linear RGB unless the target is not sRGB (viewport.z = 1),
// then the shader gamma-encodes itself.

struct Globals {
    view_proj: mat4x4<f32>,
    // Eye position (xyz), w unused.
    eye: vec4<f32>,
    // Unit vector towards the key light (xyz), w unused.
    light_dir: vec4<f32>,
    // Key light colour × intensity (rgb), w unused (the specular exponent is 32).
    light_color: vec4<f32>,
    // Hemisphere ambient: sky colour (rgb), w unused.
    sky: vec4<f32>,
    // Hemisphere ambient: ground colour (rgb), w unused.
    ground: vec4<f32>,
    // Fog / horizon colour (rgb), w: fog density per metre (floor only).
    fog: vec4<f32>,
    // Viewport width, height (px); z = 1 if this shader must encode sRGB; w unused.
    viewport: vec4<f32>,
};

@group(0) @binding(0) var<uniform> g: Globals;

struct VsIn {
    @location(0) pos: vec3<f32>,
    @location(1) normal: vec3<f32>,
    // Model matrix columns.
    @location(2) m0: vec4<f32>,
    @location(3) m1: vec4<f32>,
    @location(4) m2: vec4<f32>,
    @location(5) m3: vec4<f32>,
    // Normal matrix columns (xyz).
    @location(6) n0: vec4<f32>,
    @location(7) n1: vec4<f32>,
    @location(8) n2: vec4<f32>,
    // Base colour, linear RGB (a unused).
    @location(9) color: vec4<f32>,
    // x: material (0 lit, 1 floor grid), y: specular strength, z: emissive fraction.
    @location(10) params: vec4<f32>,
};

struct VsOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) color: vec3<f32>,
    @location(3) params: vec4<f32>,
};

@vertex
fn vs_main(v: VsIn) -> VsOut {
    let model = mat4x4<f32>(v.m0, v.m1, v.m2, v.m3);
    let nmat = mat3x3<f32>(v.n0.xyz, v.n1.xyz, v.n2.xyz);
    let world = model * vec4<f32>(v.pos, 1.0);
    var out: VsOut;
    out.clip = g.view_proj * world;
    out.world = world.xyz;
    out.normal = nmat * v.normal;
    out.color = v.color.rgb;
    out.params = v.params;
    return out;
}

// Anti-aliased grid line intensity (1 on a line, 0 between) for lines every `spacing` metres,
// `width_px` pixels wide.
fn grid(p: vec2<f32>, spacing: f32, width_px: f32) -> f32 {
    let q = p / spacing;
    let fw = max(fwidth(q), vec2<f32>(1e-6, 1e-6));
    let d = abs(fract(q - 0.5) - 0.5) / fw;
    return 1.0 - min(min(d.x, d.y) / width_px, 1.0);
}

fn linear_to_srgb(c: vec3<f32>) -> vec3<f32> {
    let lo = c * 12.92;
    let hi = 1.055 * pow(max(c, vec3<f32>(0.0)), vec3<f32>(1.0 / 2.4)) - 0.055;
    return select(hi, lo, c <= vec3<f32>(0.0031308));
}

@fragment
fn fs_main(in: VsOut) -> @location(0) vec4<f32> {
    // Derivatives must be taken in uniform control flow: compute the grid for every fragment.
    let minor = grid(in.world.xy, 0.25, 1.0);
    let major = grid(in.world.xy, 1.0, 1.5);
    let is_floor = in.params.x > 0.5;

    let n = normalize(in.normal);
    let l = normalize(g.light_dir.xyz);
    let to_eye = g.eye.xyz - in.world;
    let dist = length(to_eye);
    let v = to_eye / max(dist, 1e-6);

    var base = in.color;
    // Distance fade of grid and fog: a rational stand-in for exp(-k·d) (cheaper on software
    // rasterizers, same look).
    let fog_k = dist * g.fog.w;
    let fade = 1.0 / (1.0 + fog_k + 0.5 * fog_k * fog_k);
    if (is_floor) {
        base = base + (vec3<f32>(0.03) * minor + vec3<f32>(0.09) * major) * fade;
        // Soft contact shadow under the platform, ≈ 0.5·exp(−r²/2.2).
        let r2 = dot(in.world.xy, in.world.xy) / 2.2;
        base = base * (1.0 - 0.5 / (1.0 + r2 + 0.5 * r2 * r2));
    }

    let ndl = max(dot(n, l), 0.0);
    let hemi = mix(g.ground.rgb, g.sky.rgb, 0.5 + 0.5 * n.z);
    let fill = max(dot(n, normalize(vec3<f32>(0.6, 0.8, 0.2))), 0.0) * 0.15;
    let h = normalize(l + v);
    // Blinn-Phong lobe (n·h)^32 by repeated squaring.
    var s1 = max(dot(n, h), 0.0);
    s1 = s1 * s1;
    s1 = s1 * s1;
    s1 = s1 * s1;
    s1 = s1 * s1;
    s1 = s1 * s1;
    let spec = s1 * in.params.y * select(0.0, 1.0, ndl > 0.0);
    var c = base * (hemi + g.light_color.rgb * ndl + vec3<f32>(fill)) + g.light_color.rgb * spec + base * in.params.z;
    if (is_floor) {
        c = mix(c, g.fog.rgb, 1.0 - fade);
    }
    if (g.viewport.z > 0.5) {
        c = linear_to_srgb(c);
    }
    return vec4<f32>(c, 1.0);
}
