//! Lit instanced meshes (bones and joints), opaque and translucent passes.

use bytemuck::{Pod, Zeroable};
use wgpu::util::DeviceExt;

use super::{GrowBuffer, PipelineContext};
use crate::render::meshes::{self, Vertex};
use crate::render::scene::{MeshInstance, Shape};

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
struct GpuInstance {
    model: [[f32; 4]; 4],
    color: [f32; 4],
}

struct Shaped {
    vertices: wgpu::Buffer,
    count: u32,
    opaque: GrowBuffer,
    translucent: GrowBuffer,
    xray: GrowBuffer,
}

pub struct MeshPipeline {
    opaque: wgpu::RenderPipeline,
    translucent: wgpu::RenderPipeline,
    /// Bones over the body: no depth test, drawn last.
    xray: wgpu::RenderPipeline,
    bone: Shaped,
    sphere: Shaped,
}

impl MeshPipeline {
    pub fn new(cx: &PipelineContext) -> MeshPipeline {
        let module = cx.shader("mesh.wgsl", include_str!("../../../shaders/mesh.wgsl"));
        let layout = cx.layout("mesh");
        let attrs_v = wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3];
        let attrs_i = wgpu::vertex_attr_array![2 => Float32x4, 3 => Float32x4, 4 => Float32x4, 5 => Float32x4, 6 => Float32x4];
        let buffers = [
            Some(wgpu::VertexBufferLayout { array_stride: size_of::<Vertex>() as u64, step_mode: wgpu::VertexStepMode::Vertex, attributes: &attrs_v }),
            Some(wgpu::VertexBufferLayout { array_stride: size_of::<GpuInstance>() as u64, step_mode: wgpu::VertexStepMode::Instance, attributes: &attrs_i }),
        ];
        let make = |label: &str, translucent: bool, xray: bool| {
            cx.device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(label),
                layout: Some(&layout),
                vertex: wgpu::VertexState { module: &module, entry_point: Some("vs_main"), buffers: &buffers, compilation_options: Default::default() },
                primitive: wgpu::PrimitiveState { cull_mode: Some(wgpu::Face::Back), ..Default::default() },
                // Ghosts test against the solid figure but do not hide each other.
                depth_stencil: if xray {
                    Some(wgpu::DepthStencilState { depth_compare: Some(wgpu::CompareFunction::Always), ..cx.depth(false).expect("a depth state") })
                } else {
                    cx.depth(!translucent)
                },
                multisample: cx.multisample(),
                fragment: Some(wgpu::FragmentState {
                    module: &module,
                    entry_point: Some("fs_main"),
                    targets: &cx.target(translucent),
                    compilation_options: Default::default(),
                }),
                multiview_mask: None,
                cache: None,
            })
        };
        let shaped = |label: &'static str, verts: Vec<Vertex>| Shaped {
            vertices: cx.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents: bytemuck::cast_slice(&verts),
                usage: wgpu::BufferUsages::VERTEX,
            }),
            count: verts.len() as u32,
            opaque: GrowBuffer::new("mesh instances"),
            translucent: GrowBuffer::new("mesh ghost instances"),
            xray: GrowBuffer::new("mesh x-ray instances"),
        };
        MeshPipeline {
            opaque: make("mesh opaque", false, false),
            translucent: make("mesh translucent", true, false),
            xray: make("mesh x-ray", true, true),
            bone: shaped("bone mesh", meshes::bone()),
            sphere: shaped("sphere mesh", meshes::sphere(12, 18)),
        }
    }

    pub fn prepare(&mut self, device: &wgpu::Device, queue: &wgpu::Queue, items: &[MeshInstance], xray: &[MeshInstance]) {
        for (shape, target) in [(Shape::Bone, &mut self.bone), (Shape::Sphere, &mut self.sphere)] {
            let pick = |ghost: bool| -> Vec<GpuInstance> {
                items
                    .iter()
                    .filter(|m| m.shape == shape && (m.color[3] < 0.999) == ghost)
                    .map(|m| GpuInstance { model: m.model.to_cols_array_2d(), color: m.color })
                    .collect()
            };
            target.opaque.write(device, queue, &pick(false));
            target.translucent.write(device, queue, &pick(true));
            let over: Vec<GpuInstance> =
                xray.iter().filter(|m| m.shape == shape).map(|m| GpuInstance { model: m.model.to_cols_array_2d(), color: m.color }).collect();
            target.xray.write(device, queue, &over);
        }
    }

    pub fn draw_opaque(&self, pass: &mut wgpu::RenderPass<'_>) {
        self.draw(pass, false);
    }

    pub fn draw_translucent(&self, pass: &mut wgpu::RenderPass<'_>) {
        self.draw(pass, true);
    }

    pub fn draw_xray(&self, pass: &mut wgpu::RenderPass<'_>) {
        pass.set_pipeline(&self.xray);
        for s in [&self.bone, &self.sphere] {
            if let Some(inst) = s.xray.slice() {
                pass.set_vertex_buffer(0, s.vertices.slice(..));
                pass.set_vertex_buffer(1, inst);
                pass.draw(0..s.count, 0..s.xray.len);
            }
        }
    }

    fn draw(&self, pass: &mut wgpu::RenderPass<'_>, translucent: bool) {
        pass.set_pipeline(if translucent { &self.translucent } else { &self.opaque });
        for s in [&self.bone, &self.sphere] {
            let instances = if translucent { &s.translucent } else { &s.opaque };
            if let Some(inst) = instances.slice() {
                pass.set_vertex_buffer(0, s.vertices.slice(..));
                pass.set_vertex_buffer(1, inst);
                pass.draw(0..s.count, 0..instances.len);
            }
        }
    }
}
