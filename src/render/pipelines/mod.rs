//! One pipeline per primitive. Each owns its GPU buffers, is filled by
//! `prepare` from the scene and records its draws in `draw`.

pub mod grid;
pub mod line;
pub mod mesh;
pub mod shadow;
pub mod skinned;

use bytemuck::{Pod, Zeroable};

/// Uniforms shared by every pipeline (`shaders/common.wgsl`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct Globals {
    pub view_proj: [[f32; 4]; 4],
    pub eye: [f32; 4],
    pub light_dir: [f32; 4],
    pub sky: [f32; 4],
    pub ground: [f32; 4],
    pub grid: [f32; 4],
    pub floor_center: [f32; 4],
    pub viewport: [f32; 4],
}

/// Everything a pipeline needs to be built.
pub struct PipelineContext<'a> {
    pub device: &'a wgpu::Device,
    pub globals_layout: &'a wgpu::BindGroupLayout,
    pub color_format: wgpu::TextureFormat,
    pub samples: u32,
}

impl PipelineContext<'_> {
    /// Compiles `common.wgsl` followed by the pipeline's own shader.
    pub fn shader(&self, label: &str, source: &str) -> wgpu::ShaderModule {
        let code = format!("{}\n{}", include_str!("../../../shaders/common.wgsl"), source);
        self.device.create_shader_module(wgpu::ShaderModuleDescriptor { label: Some(label), source: wgpu::ShaderSource::Wgsl(code.into()) })
    }

    pub fn layout(&self, label: &str) -> wgpu::PipelineLayout {
        self.device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some(label),
            bind_group_layouts: &[Some(self.globals_layout)],
            immediate_size: 0,
        })
    }

    pub fn depth(&self, write: bool) -> Option<wgpu::DepthStencilState> {
        Some(wgpu::DepthStencilState {
            format: super::DEPTH_FORMAT,
            depth_write_enabled: Some(write),
            depth_compare: Some(wgpu::CompareFunction::LessEqual),
            stencil: wgpu::StencilState::default(),
            bias: wgpu::DepthBiasState::default(),
        })
    }

    pub fn multisample(&self) -> wgpu::MultisampleState {
        wgpu::MultisampleState { count: self.samples, mask: !0, alpha_to_coverage_enabled: false }
    }

    pub fn target(&self, blend: bool) -> [Option<wgpu::ColorTargetState>; 1] {
        [Some(wgpu::ColorTargetState {
            format: self.color_format,
            blend: blend.then_some(wgpu::BlendState::ALPHA_BLENDING),
            write_mask: wgpu::ColorWrites::ALL,
        })]
    }
}

/// A vertex/instance buffer that grows (never shrinks) to fit what it is given.
pub struct GrowBuffer {
    label: &'static str,
    buffer: Option<wgpu::Buffer>,
    pub len: u32,
}

impl GrowBuffer {
    pub fn new(label: &'static str) -> GrowBuffer {
        GrowBuffer { label, buffer: None, len: 0 }
    }

    pub fn write<T: Pod>(&mut self, device: &wgpu::Device, queue: &wgpu::Queue, items: &[T]) {
        self.len = items.len() as u32;
        if items.is_empty() {
            return;
        }
        let bytes: &[u8] = bytemuck::cast_slice(items);
        let need = bytes.len() as u64;
        if self.buffer.as_ref().is_none_or(|b| b.size() < need) {
            self.buffer = Some(device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(self.label),
                size: need.next_power_of_two().max(256),
                usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            }));
        }
        queue.write_buffer(self.buffer.as_ref().expect("allocated above"), 0, bytes);
    }

    pub fn slice(&self) -> Option<wgpu::BufferSlice<'_>> {
        if self.len == 0 { None } else { self.buffer.as_ref().map(|b| b.slice(..)) }
    }
}

/// A pipeline that expands each instance into one six-vertex quad in the
/// vertex shader (shadows, lines): no vertex buffer, blended, no depth writes.
pub struct InstancedQuads {
    pipeline: wgpu::RenderPipeline,
    instances: GrowBuffer,
}

impl InstancedQuads {
    pub fn new(cx: &PipelineContext, label: &'static str, source: &str, stride: usize, attributes: &[wgpu::VertexAttribute]) -> InstancedQuads {
        let module = cx.shader(label, source);
        let layout = cx.layout(label);
        let buffers = [Some(wgpu::VertexBufferLayout { array_stride: stride as u64, step_mode: wgpu::VertexStepMode::Instance, attributes })];
        let pipeline = cx.device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some(label),
            layout: Some(&layout),
            vertex: wgpu::VertexState { module: &module, entry_point: Some("vs_main"), buffers: &buffers, compilation_options: Default::default() },
            primitive: wgpu::PrimitiveState::default(),
            depth_stencil: cx.depth(false),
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
        InstancedQuads { pipeline, instances: GrowBuffer::new(label) }
    }

    pub fn prepare<T: Pod>(&mut self, device: &wgpu::Device, queue: &wgpu::Queue, items: &[T]) {
        self.instances.write(device, queue, items);
    }

    pub fn draw(&self, pass: &mut wgpu::RenderPass<'_>) {
        if let Some(inst) = self.instances.slice() {
            pass.set_pipeline(&self.pipeline);
            pass.set_vertex_buffer(0, inst);
            pass.draw(0..6, 0..self.instances.len);
        }
    }
}
