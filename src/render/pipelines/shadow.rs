//! Blob contact shadows on the floor (`shaders/shadow.wgsl`).

use super::{InstancedQuads, PipelineContext};
use crate::render::scene::ShadowInstance;

pub struct ShadowPipeline(InstancedQuads);

impl ShadowPipeline {
    pub fn new(cx: &PipelineContext) -> ShadowPipeline {
        let attrs = wgpu::vertex_attr_array![0 => Float32x4, 1 => Float32x4];
        ShadowPipeline(InstancedQuads::new(cx, "shadow", include_str!("../../../shaders/shadow.wgsl"), size_of::<ShadowInstance>(), &attrs))
    }

    pub fn prepare(&mut self, device: &wgpu::Device, queue: &wgpu::Queue, items: &[ShadowInstance]) {
        self.0.prepare(device, queue, items);
    }

    pub fn draw(&self, pass: &mut wgpu::RenderPass<'_>) {
        self.0.draw(pass);
    }
}
