// Thick lines of constant pixel width: each segment instance is expanded
// to a screen-space quad (root paths, drawn trajectories, axes).

struct VsOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) color: vec4<f32>,
};

@vertex
fn vs_main(
    @builtin(vertex_index) i: u32,
    // xyz: start, w: width in pixels.
    @location(0) a: vec4<f32>,
    // xyz: end.
    @location(1) b: vec4<f32>,
    @location(2) color: vec4<f32>,
) -> VsOut {
    var corners = array<vec2<f32>, 6>(
        vec2<f32>(0.0, -1.0), vec2<f32>(1.0, -1.0), vec2<f32>(1.0, 1.0),
        vec2<f32>(0.0, -1.0), vec2<f32>(1.0, 1.0), vec2<f32>(0.0, 1.0),
    );
    let k = corners[i];
    let ca = g.view_proj * vec4<f32>(a.xyz, 1.0);
    let cb = g.view_proj * vec4<f32>(b.xyz, 1.0);
    let half_vp = g.viewport.xy * 0.5;
    let sa = ca.xy / max(ca.w, 1e-6) * half_vp;
    let sb = cb.xy / max(cb.w, 1e-6) * half_vp;
    var dir = sb - sa;
    let len = length(dir);
    dir = select(vec2<f32>(1.0, 0.0), dir / len, len > 1e-6);
    let nrm = vec2<f32>(-dir.y, dir.x);
    let c = select(ca, cb, k.x > 0.5);
    // Extend by half a width along the segment so joined segments have no gaps.
    let along = select(-dir, dir, k.x > 0.5) * a.w * 0.5;
    let off = (nrm * k.y * a.w * 0.5 + along) / half_vp * c.w;
    var out: VsOut;
    out.clip = vec4<f32>(c.xy + off, c.z, c.w);
    out.color = color;
    return out;
}

@fragment
fn fs_main(in: VsOut) -> @location(0) vec4<f32> {
    return in.color;
}
