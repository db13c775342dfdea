//! Screen-space thick lines, depth-tested (`shaders/line.wgsl`).

use super::{InstancedQuads, PipelineContext};
use crate::render::scene::LineInstance;

pub struct LinePipeline(InstancedQuads);

impl LinePipeline {
    pub fn new(cx: &PipelineContext) -> LinePipeline {
        let attrs = wgpu::vertex_attr_array![0 => Float32x4, 1 => Float32x4, 2 => Float32x4];
        LinePipeline(InstancedQuads::new(cx, "line", include_str!("../../../shaders/line.wgsl"), size_of::<LineInstance>(), &attrs))
    }

    pub fn prepare(&mut self, device: &wgpu::Device, queue: &wgpu::Queue, items: &[LineInstance]) {
        self.0.prepare(device, queue, items);
    }

    pub fn draw(&self, pass: &mut wgpu::RenderPass<'_>) {
        self.0.draw(pass);
    }
}
