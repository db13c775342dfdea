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
