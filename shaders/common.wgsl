// Shared by every pipeline: bind group 0 holds the frame's globals.
struct Globals {
    view_proj: mat4x4<f32>,
    eye: vec4<f32>,
    // xyz: direction towards the key light.
    light_dir: vec4<f32>,
    sky: vec4<f32>,
    ground: vec4<f32>,
    // x: cell size, y: cells per major line, z: fade radius, w: floor height.
    grid: vec4<f32>,
    // xy: floor centre (x, z), z: half extent of the floor quad.
    floor_center: vec4<f32>,
    // xy: viewport size in pixels.
    viewport: vec4<f32>,
};

@group(0) @binding(0) var<uniform> g: Globals;

// The lighting of every solid surface (bones, joints, bodies): hemisphere
// ambient, a key light, a specular highlight (`shininess`, `spec`), a rim
// (`rim`), and a little darkening near the floor (cheap ambient occlusion).
fn lit(base: vec3<f32>, normal: vec3<f32>, world: vec3<f32>, shininess: f32, spec_k: f32, rim_k: f32) -> vec3<f32> {
    let n = normalize(normal);
    let l = normalize(g.light_dir.xyz);
    let v = normalize(g.eye.xyz - world);
    let diffuse = max(dot(n, l), 0.0);
    let hemi = mix(g.ground.rgb, g.sky.rgb, 0.5 + 0.5 * n.y);
    let h = normalize(l + v);
    let spec = pow(max(dot(n, h), 0.0), shininess) * spec_k;
    let rim = pow(1.0 - max(dot(n, v), 0.0), 3.0) * rim_k;
    let ao = mix(0.75, 1.0, clamp((world.y - g.grid.w) / (g.grid.x * 4.0), 0.0, 1.0));
    return base * (hemi * 0.6 + vec3<f32>(diffuse * 0.7)) * ao + vec3<f32>(spec + rim);
}
