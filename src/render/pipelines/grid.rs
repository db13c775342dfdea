//! The floor: a single procedural quad, no vertex buffers.

use super::PipelineContext;

pub struct GridPipeline {
    pipeline: wgpu::RenderPipeline,
}

impl GridPipeline {
    pub fn new(cx: &PipelineContext) -> GridPipeline {
        let module = cx.shader("grid.wgsl", include_str!("../../../shaders/grid.wgsl"));
        let layout = cx.layout("grid");
        let pipeline = cx.device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("grid"),
            layout: Some(&layout),
            vertex: wgpu::VertexState { module: &module, entry_point: Some("vs_main"), buffers: &[], compilation_options: Default::default() },
            primitive: wgpu::PrimitiveState::default(),
            depth_stencil: cx.depth(true),
            multisample: cx.multisample(),
            fragment: Some(wgpu::FragmentState {
                module: &module,
                entry_point: Some("fs_main"),
                targets: &cx.target(true),
                compilation_options: Default::default(),
            }),
            multiview_mask: None,
            cache: None,
        });
        GridPipeline { pipeline }
    }

    pub fn draw(&self, pass: &mut wgpu::RenderPass<'_>) {
        pass.set_pipeline(&self.pipeline);
        pass.draw(0..6, 0..1);
    }
}
