// The ground: one quad under the character with an anti-aliased grid
// (minor and major lines) that fades out with distance from the centre.

struct VsOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
};

@vertex
fn vs_main(@builtin(vertex_index) i: u32) -> VsOut {
    var corners = array<vec2<f32>, 6>(
        vec2<f32>(-1.0, -1.0), vec2<f32>(1.0, -1.0), vec2<f32>(1.0, 1.0),
        vec2<f32>(-1.0, -1.0), vec2<f32>(1.0, 1.0), vec2<f32>(-1.0, 1.0),
    );
    let c = corners[i] * g.floor_center.z + g.floor_center.xy;
    let world = vec3<f32>(c.x, g.grid.w, c.y);
    var out: VsOut;
    out.clip = g.view_proj * vec4<f32>(world, 1.0);
    out.world = world;
    return out;
}

fn line_strength(coord: vec2<f32>) -> f32 {
    let d = max(fwidth(coord), vec2<f32>(1e-6));
    let dist = abs(fract(coord - 0.5) - 0.5) / d;
    return 1.0 - min(min(dist.x, dist.y), 1.0);
}

@fragment
fn fs_main(in: VsOut) -> @location(0) vec4<f32> {
    let p = in.world.xz;
    let minor = line_strength(p / g.grid.x);
    let major = line_strength(p / (g.grid.x * g.grid.y));
    let axis_x = 1.0 - min(abs(p.y) / max(fwidth(p.y), 1e-6), 1.0);
    let axis_z = 1.0 - min(abs(p.x) / max(fwidth(p.x), 1e-6), 1.0);
    var rgb = g.ground.rgb * 0.55;
    rgb = mix(rgb, rgb * 1.4 + vec3<f32>(0.015), minor * 0.35);
    rgb = mix(rgb, rgb * 1.8 + vec3<f32>(0.04), major * 0.8);
    rgb = mix(rgb, vec3<f32>(0.55, 0.12, 0.12), axis_x * 0.8);
    rgb = mix(rgb, vec3<f32>(0.12, 0.18, 0.6), axis_z * 0.8);
    let r = length(p - g.floor_center.xy);
    let fade = 1.0 - smoothstep(g.grid.z * 0.45, g.grid.z, r);
    return vec4<f32>(rgb, fade);
}
