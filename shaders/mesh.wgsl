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
    let n = normalize(in.normal);
    let l = normalize(g.light_dir.xyz);
    let v = normalize(g.eye.xyz - in.world);
    let diffuse = max(dot(n, l), 0.0);
    let hemi = mix(g.ground.rgb, g.sky.rgb, 0.5 + 0.5 * n.y);
    let h = normalize(l + v);
    let spec = pow(max(dot(n, h), 0.0), 40.0) * 0.2;
    let rim = pow(1.0 - max(dot(n, v), 0.0), 3.0) * 0.12;
    // Darken what is close to the floor a little: cheap ambient occlusion.
    let ao = mix(0.75, 1.0, clamp((in.world.y - g.grid.w) / (g.grid.x * 4.0), 0.0, 1.0));
    let rgb = in.color.rgb * (hemi * 0.6 + vec3<f32>(diffuse * 0.7)) * ao + vec3<f32>(spec + rim);
    return vec4<f32>(rgb, in.color.a);
}
