//! The offscreen render benchmark (`nemf bench render`): frames of a walk
//! with readback, and the same with a dense skinned body against its bones
//! alone; and that timed character, for timing the studio with it.

use std::time::Instant;

use super::synthetic_clip;
use crate::motion::skeleton::Motion;

#[derive(Debug, serde::Serialize)]
pub struct RenderBench {
    pub adapter: String,
    pub width: u32,
    pub height: u32,
    pub device_setup_ms: f64,
    /// Includes pipeline creation and shader compilation.
    pub first_frame_ms: f64,
    /// Median over the following frames: scene upload, draw, MSAA resolve, readback to the CPU.
    pub frame_ms_median: f64,
    /// The same without the readback (what the studio's viewport pays per frame).
    pub frame_ms_no_readback_median: f64,
    /// Vertices of the skinned body of the mesh frames.
    pub mesh_vertices: usize,
    /// Frames with that body skinned on the GPU, and with its bones alone
    /// (no readback; the body's frames include its shadows and picked joint).
    pub mesh_frame_ms_median: f64,
    pub bones_frame_ms_median: f64,
}

/// The clip `render` draws: the bundled model's rest template at 30 fps
/// (a synthetic clip without a model).
fn bench_clip() -> Motion {
    let m = crate::model::prior::Prior::load_default().map(|p| p.rest_template()).unwrap_or_else(|_| synthetic_clip(2, 22));
    let m = m.resample(30.0);
    if m.frames() < 2 { synthetic_clip(60, m.joints().max(2)) } else { m }
}

/// The skinned body of `render`'s mesh frames: the generated one, dense
/// (32 sides × 30 rings a bone: about 20 000 vertices).
fn dense_body(m: &Motion) -> crate::motion::mesh::SkinnedMesh {
    crate::motion::mesh::mannequin_with(m, 32, 30)
}

/// The character `render` times, clip and body, for timing the studio with it.
pub fn timed_character() -> (Motion, crate::motion::mesh::SkinnedMesh) {
    let m = bench_clip();
    let body = dense_body(&m);
    (m, body)
}

/// Renders frames of the bundled rest pose walking in place (the model's rest
/// template swung about the root), offscreen, like `nemf render`.
pub fn render(width: u32, height: u32, frames: usize) -> Result<RenderBench, crate::render::RenderError> {
    use crate::render::sheet::{self, Posed};
    let t = Instant::now();
    let gpu = crate::render::Gpu::headless()?;
    let setup = t.elapsed().as_secs_f64() * 1e3;
    let mut renderer = crate::render::Renderer::new(&gpu.device);
    let target = crate::render::RenderTarget::new(&gpu.device, width, height)?;
    let m = bench_clip();
    let posed = Posed::new(&m);
    let scene = sheet::frame_scene(&posed, None, 0, width as f32 / height as f32);
    let t = Instant::now();
    renderer.render(&gpu.device, &gpu.queue, &target, &scene);
    target.read(&gpu.device, &gpu.queue)?;
    let first = t.elapsed().as_secs_f64() * 1e3;
    let (mut with, mut without) = (Vec::new(), Vec::new());
    for i in 0..frames {
        let scene = sheet::frame_scene(&posed, None, i % m.frames(), width as f32 / height as f32);
        let t = Instant::now();
        renderer.render(&gpu.device, &gpu.queue, &target, &scene);
        let _ = gpu.device.poll(wgpu::PollType::Wait { submission_index: None, timeout: Some(std::time::Duration::from_secs(30)) });
        without.push(t.elapsed().as_secs_f64() * 1e3);
        let t = Instant::now();
        renderer.render(&gpu.device, &gpu.queue, &target, &scene);
        target.read(&gpu.device, &gpu.queue)?;
        with.push(t.elapsed().as_secs_f64() * 1e3);
    }
    // The same frames with a skinned body of about 20 000 vertices, and
    // with its bones alone, without readback: what the viewport draws.
    let body = std::sync::Arc::new(dense_body(&m));
    let dressed = Posed::new(&m).with_body(body.clone(), crate::render::figure::Show::Mesh);
    let (mut mesh, mut bones) = (Vec::new(), Vec::new());
    for i in 0..frames {
        for (posed, out) in [(&dressed, &mut mesh), (&posed, &mut bones)] {
            let scene = sheet::frame_scene(posed, None, i % m.frames(), width as f32 / height as f32);
            let t = Instant::now();
            renderer.render(&gpu.device, &gpu.queue, &target, &scene);
            let _ = gpu.device.poll(wgpu::PollType::Wait { submission_index: None, timeout: Some(std::time::Duration::from_secs(30)) });
            out.push(t.elapsed().as_secs_f64() * 1e3);
        }
    }
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    Ok(RenderBench {
        mesh_vertices: body.vertices.len(),
        mesh_frame_ms_median: median(&mut mesh),
        bones_frame_ms_median: median(&mut bones),
        adapter: gpu.adapter.clone(),
        width,
        height,
        device_setup_ms: setup,
        first_frame_ms: first,
        frame_ms_median: median(&mut with),
        frame_ms_no_readback_median: median(&mut without),
    })
}
