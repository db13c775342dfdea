// Linear-blend skinned meshes (a character's body): each vertex follows up
// to four joints by their skin matrices (joint world x inverse bind) from a
// storage buffer; lit like the bones, base colour x texture x tint.

struct Draw {
    // Linear RGBA: the material's base colour times the figure's tint.
    color: vec4<f32>,
};

@group(1) @binding(0) var<storage, read> skin: array<mat4x4<f32>>;
@group(1) @binding(1) var<uniform> draw: Draw;
@group(1) @binding(2) var base_tex: texture_2d<f32>;
@group(1) @binding(3) var base_sampler: sampler;

struct VsOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) uv: vec2<f32>,
};

@vertex
fn vs_main(
    @location(0) pos: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) uv: vec2<f32>,
    @location(3) joints: vec4<u32>,
    @location(4) weights: vec4<f32>,
) -> VsOut {
    // Weights are sorted, largest first: most vertices follow one or two joints.
    var m = skin[joints.x] * weights.x;
    if (weights.y > 0.0) {
        m += skin[joints.y] * weights.y;
        if (weights.z > 0.0) {
            m += skin[joints.z] * weights.z;
            if (weights.w > 0.0) {
                m += skin[joints.w] * weights.w;
            }
        }
    }
    let world = m * vec4<f32>(pos, 1.0);
    var out: VsOut;
    out.clip = g.view_proj * world;
    out.world = world.xyz;
    // Skin matrices are rigid (no scale): the normal turns with them.
    out.normal = (m * vec4<f32>(normal, 0.0)).xyz;
    out.uv = uv;
    return out;
}

@fragment
fn fs_main(in: VsOut, @builtin(front_facing) front: bool) -> @location(0) vec4<f32> {
    let n = select(-in.normal, in.normal, front);
    let base = draw.color * textureSample(base_tex, base_sampler, in.uv);
    return vec4<f32>(lit(base.rgb, n, in.world, 30.0, 0.12, 0.1), base.a);
}
