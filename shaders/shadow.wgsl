// Soft contact shadows: a blurred disc on the floor under each joint,
// darker and tighter the closer the joint is to the ground.

struct VsOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) uv: vec2<f32>,
    @location(1) strength: f32,
};

@vertex
fn vs_main(
    @builtin(vertex_index) i: u32,
    // xyz: centre on the floor, w: radius.
    @location(0) disc: vec4<f32>,
    // x: opacity at the centre.
    @location(1) params: vec4<f32>,
) -> VsOut {
    var corners = array<vec2<f32>, 6>(
        vec2<f32>(-1.0, -1.0), vec2<f32>(1.0, -1.0), vec2<f32>(1.0, 1.0),
        vec2<f32>(-1.0, -1.0), vec2<f32>(1.0, 1.0), vec2<f32>(-1.0, 1.0),
    );
    let uv = corners[i];
    let world = vec3<f32>(disc.x + uv.x * disc.w, disc.y, disc.z + uv.y * disc.w);
    var out: VsOut;
    out.clip = g.view_proj * vec4<f32>(world, 1.0);
    out.uv = uv;
    out.strength = params.x;
    return out;
}

@fragment
fn fs_main(in: VsOut) -> @location(0) vec4<f32> {
    let r2 = dot(in.uv, in.uv);
    let a = in.strength * exp(-4.0 * r2) * (1.0 - smoothstep(0.7, 1.0, sqrt(r2)));
    return vec4<f32>(0.0, 0.0, 0.0, a);
}
