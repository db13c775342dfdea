//! Skinned meshes (a character's body), skinned on the GPU: the mesh's
//! vertices and textures are uploaded once and kept while the mesh is drawn;
//! every frame each body brings its skin matrices (a storage buffer) and
//! tint. Opaque bodies are drawn with the solid figures, translucent ones
//! (key ghosts) with the ghosts.

use std::collections::HashMap;
use std::sync::Arc;

use bytemuck::{Pod, Zeroable};
use wgpu::util::DeviceExt;

use super::PipelineContext;
use crate::motion::mesh::{SkinnedMesh, Texture};
use crate::render::scene::Body;

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
struct GpuVertex {
    position: [f32; 3],
    normal: [f32; 3],
    uv: [f32; 2],
    joints: [u32; 4],
    weights: [f32; 4],
}

struct GpuPart {
    indices: wgpu::Buffer,
    count: u32,
    color: [f32; 4],
    texture: wgpu::TextureView,
}

/// A mesh on the GPU, kept while bodies draw it.
struct GpuMesh {
    vertices: wgpu::Buffer,
    parts: Vec<GpuPart>,
    used: bool,
}

/// One body-part draw of this frame.
struct Drawn {
    mesh: usize,
    part: usize,
    group: wgpu::BindGroup,
    translucent: bool,
}

pub struct SkinnedPipeline {
    opaque: wgpu::RenderPipeline,
    translucent: wgpu::RenderPipeline,
    layout: wgpu::BindGroupLayout,
    sampler: wgpu::Sampler,
    /// The texture of parts without one (made on the first frame).
    white: Option<wgpu::TextureView>,
    /// By the address of the mesh's `Arc` (the scene holds it while drawn).
    meshes: HashMap<usize, (Arc<SkinnedMesh>, GpuMesh)>,
    draws: Vec<Drawn>,
}

fn upload_texture(device: &wgpu::Device, queue: &wgpu::Queue, t: &Texture) -> wgpu::TextureView {
    let tex = device.create_texture_with_data(
        queue,
        &wgpu::TextureDescriptor {
            label: Some("base colour"),
            size: wgpu::Extent3d { width: t.width.max(1), height: t.height.max(1), depth_or_array_layers: 1 },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: wgpu::TextureFormat::Rgba8UnormSrgb,
            usage: wgpu::TextureUsages::TEXTURE_BINDING,
            view_formats: &[],
        },
        wgpu::util::TextureDataOrder::LayerMajor,
        &t.rgba,
    );
    tex.create_view(&Default::default())
}

impl SkinnedPipeline {
    pub fn new(cx: &PipelineContext) -> SkinnedPipeline {
        let device = cx.device;
        let module = cx.shader("skinned.wgsl", include_str!("../../../shaders/skinned.wgsl"));
        let entry = |binding: u32, ty: wgpu::BindingType, visibility: wgpu::ShaderStages| wgpu::BindGroupLayoutEntry { binding, visibility, ty, count: None };
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("skinned draw"),
            entries: &[
                entry(
                    0,
                    wgpu::BindingType::Buffer { ty: wgpu::BufferBindingType::Storage { read_only: true }, has_dynamic_offset: false, min_binding_size: None },
                    wgpu::ShaderStages::VERTEX,
                ),
                entry(
                    1,
                    wgpu::BindingType::Buffer { ty: wgpu::BufferBindingType::Uniform, has_dynamic_offset: false, min_binding_size: None },
                    wgpu::ShaderStages::FRAGMENT,
                ),
                entry(
                    2,
                    wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Float { filterable: true },
                        view_dimension: wgpu::TextureViewDimension::D2,
                        multisampled: false,
                    },
                    wgpu::ShaderStages::FRAGMENT,
                ),
                entry(3, wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering), wgpu::ShaderStages::FRAGMENT),
            ],
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("skinned"),
            bind_group_layouts: &[Some(cx.globals_layout), Some(&layout)],
            immediate_size: 0,
        });
        let attrs = wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3, 2 => Float32x2, 3 => Uint32x4, 4 => Float32x4];
        let buffers =
            [Some(wgpu::VertexBufferLayout { array_stride: size_of::<GpuVertex>() as u64, step_mode: wgpu::VertexStepMode::Vertex, attributes: &attrs })];
        let make = |label: &str, translucent: bool| {
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(label),
                layout: Some(&pipeline_layout),
                vertex: wgpu::VertexState { module: &module, entry_point: Some("vs_main"), buffers: &buffers, compilation_options: Default::default() },
                // Front faces wind counter-clockwise (glTF's convention, and the
                // generated body's); back faces are not drawn.
                primitive: wgpu::PrimitiveState { cull_mode: Some(wgpu::Face::Back), ..Default::default() },
                depth_stencil: cx.depth(!translucent),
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
        let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("base colour"),
            address_mode_u: wgpu::AddressMode::Repeat,
            address_mode_v: wgpu::AddressMode::Repeat,
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            ..Default::default()
        });
        SkinnedPipeline {
            opaque: make("skinned opaque", false),
            translucent: make("skinned translucent", true),
            layout,
            sampler,
            white: None,
            meshes: HashMap::new(),
            draws: Vec::new(),
        }
    }

    fn upload(&self, device: &wgpu::Device, queue: &wgpu::Queue, mesh: &SkinnedMesh, white: &wgpu::TextureView) -> GpuMesh {
        let mut verts: Vec<GpuVertex> = mesh
            .vertices
            .iter()
            .map(|v| GpuVertex { position: v.position.into(), normal: v.normal.into(), uv: v.uv.into(), joints: v.joints, weights: v.weights })
            .collect();
        if verts.is_empty() {
            verts.push(GpuVertex::zeroed());
        }
        let vertices = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("skinned vertices"),
            contents: bytemuck::cast_slice(&verts),
            usage: wgpu::BufferUsages::VERTEX,
        });
        let parts = mesh
            .parts
            .iter()
            .map(|p| GpuPart {
                indices: device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: Some("skinned indices"),
                    contents: bytemuck::cast_slice(if p.indices.is_empty() { &[0u32][..] } else { &p.indices }),
                    usage: wgpu::BufferUsages::INDEX,
                }),
                count: p.indices.len() as u32,
                color: p.base_color,
                texture: p.texture.as_ref().map_or_else(|| white.clone(), |t| upload_texture(device, queue, t)),
            })
            .collect();
        GpuMesh { vertices, parts, used: true }
    }

    pub fn prepare(&mut self, device: &wgpu::Device, queue: &wgpu::Queue, bodies: &[Body]) {
        self.draws.clear();
        self.meshes.values_mut().for_each(|m| m.1.used = false);
        let white = self.white.get_or_insert_with(|| upload_texture(device, queue, &Texture { width: 1, height: 1, rgba: vec![255; 4] })).clone();
        for body in bodies {
            if body.mesh.vertices.is_empty() || body.skin.is_empty() {
                continue;
            }
            let key = Arc::as_ptr(&body.mesh) as usize;
            // A mesh freed and another allocated at the same address is a new mesh.
            if self.meshes.get(&key).is_none_or(|(m, _)| !Arc::ptr_eq(m, &body.mesh)) {
                let gpu = self.upload(device, queue, &body.mesh, &white);
                self.meshes.insert(key, (body.mesh.clone(), gpu));
            }
            let gpu = &mut self.meshes.get_mut(&key).expect("inserted above").1;
            gpu.used = true;
            let skin: Vec<[[f32; 4]; 4]> = body.skin.iter().map(|m| m.to_cols_array_2d()).collect();
            let skin_buf = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("skin matrices"),
                contents: bytemuck::cast_slice(&skin),
                usage: wgpu::BufferUsages::STORAGE,
            });
            for (i, part) in gpu.parts.iter().enumerate() {
                let color = [part.color[0] * body.tint[0], part.color[1] * body.tint[1], part.color[2] * body.tint[2], part.color[3] * body.tint[3]];
                let uniform = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: Some("skinned draw"),
                    contents: bytemuck::cast_slice(&color),
                    usage: wgpu::BufferUsages::UNIFORM,
                });
                let group = device.create_bind_group(&wgpu::BindGroupDescriptor {
                    label: Some("skinned draw"),
                    layout: &self.layout,
                    entries: &[
                        wgpu::BindGroupEntry { binding: 0, resource: skin_buf.as_entire_binding() },
                        wgpu::BindGroupEntry { binding: 1, resource: uniform.as_entire_binding() },
                        wgpu::BindGroupEntry { binding: 2, resource: wgpu::BindingResource::TextureView(&part.texture) },
                        wgpu::BindGroupEntry { binding: 3, resource: wgpu::BindingResource::Sampler(&self.sampler) },
                    ],
                });
                self.draws.push(Drawn { mesh: key, part: i, group, translucent: color[3] < 0.999 });
            }
        }
        // Meshes no body drew this frame are let go.
        self.meshes.retain(|_, m| m.1.used);
    }

    pub fn draw_opaque(&self, pass: &mut wgpu::RenderPass<'_>) {
        self.draw(pass, false);
    }

    pub fn draw_translucent(&self, pass: &mut wgpu::RenderPass<'_>) {
        self.draw(pass, true);
    }

    fn draw(&self, pass: &mut wgpu::RenderPass<'_>, translucent: bool) {
        let mut set = false;
        for d in self.draws.iter().filter(|d| d.translucent == translucent) {
            let Some((_, mesh)) = self.meshes.get(&d.mesh) else { continue };
            let part = &mesh.parts[d.part];
            if part.count == 0 {
                continue;
            }
            if !set {
                pass.set_pipeline(if translucent { &self.translucent } else { &self.opaque });
                set = true;
            }
            pass.set_bind_group(1, &d.group, &[]);
            pass.set_vertex_buffer(0, mesh.vertices.slice(..));
            pass.set_index_buffer(part.indices.slice(..), wgpu::IndexFormat::Uint32);
            pass.draw_indexed(0..part.count, 0, 0..1);
        }
    }
}
