// Lit, instanced meshes: bones (octahedra) and joints (spheres).
// Each instance carries its model matrix and a linear RGBA colour.

struct VsOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) color: vec4<f32>,
};

@vertex
fn vs_main(
    @location(0) pos: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) m0: vec4<f32>,
    @location(3) m1: vec4<f32>,
    @location(4) m2: vec4<f32>,
    @location(5) m3: vec4<f32>,
    @location(6) color: vec4<f32>,
) -> VsOut {
    let m = mat4x4<f32>(m0, m1, m2, m3);
    let world = m * vec4<f32>(pos, 1.0);
    // M = T R S, so M S^-2 n = R S^-1 n: the inverse transpose without an inverse.
    let s2 = vec3<f32>(dot(m0.xyz, m0.xyz), dot(m1.xyz, m1.xyz), dot(m2.xyz, m2.xyz));
    let n = (m * vec4<f32>(normal / max(s2, vec3<f32>(1e-12)), 0.0)).xyz;
    var out: VsOut;
    out.clip = g.view_proj * world;
    out.world = world.xyz;
    out.normal = n;
    out.color = color;
    return out;
}

@fragment
fn fs_main(in: VsOut) -> @location(0) vec4<f32> {
    return vec4<f32>(lit(in.color.rgb, in.normal, in.world, 40.0, 0.2, 0.12), in.color.a);
}
