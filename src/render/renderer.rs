//! Owns the pipelines and the frame's uniforms; draws a [`Scene`] into a [`RenderTarget`].

use glam::Vec3;
use wgpu::util::DeviceExt;

use super::pipelines::grid::GridPipeline;
use super::pipelines::line::LinePipeline;
use super::pipelines::mesh::MeshPipeline;
use super::pipelines::shadow::ShadowPipeline;
use super::pipelines::skinned::SkinnedPipeline;
use super::pipelines::{Globals, PipelineContext};
use super::scene::Scene;
use super::target::RenderTarget;
use super::{COLOR_FORMAT, SAMPLES};

pub struct Renderer {
    globals: wgpu::Buffer,
    globals_group: wgpu::BindGroup,
    mesh: MeshPipeline,
    skinned: SkinnedPipeline,
    grid: GridPipeline,
    shadow: ShadowPipeline,
    line: LinePipeline,
}

impl Renderer {
    pub fn new(device: &wgpu::Device) -> Renderer {
        let globals_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("globals"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::VERTEX | wgpu::ShaderStages::FRAGMENT,
                ty: wgpu::BindingType::Buffer { ty: wgpu::BufferBindingType::Uniform, has_dynamic_offset: false, min_binding_size: None },
                count: None,
            }],
        });
        let globals = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("globals"),
            contents: bytemuck::bytes_of(&bytemuck::Zeroable::zeroed() as &Globals),
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        });
        let globals_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("globals"),
            layout: &globals_layout,
            entries: &[wgpu::BindGroupEntry { binding: 0, resource: globals.as_entire_binding() }],
        });
        let cx = PipelineContext { device, globals_layout: &globals_layout, color_format: COLOR_FORMAT, samples: SAMPLES };
        Renderer {
            globals,
            globals_group,
            mesh: MeshPipeline::new(&cx),
            skinned: SkinnedPipeline::new(&cx),
            grid: GridPipeline::new(&cx),
            shadow: ShadowPipeline::new(&cx),
            line: LinePipeline::new(&cx),
        }
    }

    /// Records and submits one frame. Order: floor, shadows, solid figures
    /// and bodies, lines, ghosts, bones seen through bodies.
    pub fn render(&mut self, device: &wgpu::Device, queue: &wgpu::Queue, target: &RenderTarget, scene: &Scene) {
        let floor = scene.floor;
        let (grid, center) = match floor {
            Some(f) => ([f.cell, f.major_every, f.fade_radius, f.height], [f.center.x, f.center.y, f.half_extent, 0.0]),
            None => ([1.0, 10.0, 1.0, 0.0], [0.0; 4]),
        };
        let light = Vec3::new(0.45, 0.85, 0.35).normalize();
        let g = Globals {
            view_proj: scene.camera.view_proj.to_cols_array_2d(),
            eye: scene.camera.eye.extend(1.0).into(),
            light_dir: light.extend(0.0).into(),
            sky: [0.55, 0.6, 0.7, 1.0],
            ground: [0.18, 0.17, 0.16, 1.0],
            grid,
            floor_center: center,
            viewport: [target.width as f32, target.height as f32, 0.0, 0.0],
        };
        queue.write_buffer(&self.globals, 0, bytemuck::bytes_of(&g));
        self.mesh.prepare(device, queue, &scene.meshes, &scene.xray);
        self.skinned.prepare(device, queue, &scene.bodies);
        self.shadow.prepare(device, queue, &scene.shadows);
        self.line.prepare(device, queue, &scene.lines);

        let mut enc = device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("frame") });
        {
            let mut pass = enc.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("scene"),
                color_attachments: &[Some(target.color_attachment(scene.background))],
                depth_stencil_attachment: Some(target.depth_attachment()),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_bind_group(0, &self.globals_group, &[]);
            if floor.is_some() {
                self.grid.draw(&mut pass);
            }
            self.shadow.draw(&mut pass);
            self.mesh.draw_opaque(&mut pass);
            self.skinned.draw_opaque(&mut pass);
            self.line.draw(&mut pass);
            self.skinned.draw_translucent(&mut pass);
            self.mesh.draw_translucent(&mut pass);
            self.mesh.draw_xray(&mut pass);
        }
        queue.submit(Some(enc.finish()));
    }
}
