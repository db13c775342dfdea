//! Offscreen render target: MSAA colour + depth, resolved into a texture
//! that egui can show and the CLI can read back.

use super::{COLOR_FORMAT, DEPTH_FORMAT, RenderError, SAMPLES};

pub const MAX_SIZE: u32 = 8192;

pub struct RenderTarget {
    pub width: u32,
    pub height: u32,
    msaa: wgpu::TextureView,
    depth: wgpu::TextureView,
    pub resolved: wgpu::Texture,
    pub resolved_view: wgpu::TextureView,
    /// The same texels viewed as plain `Rgba8Unorm`: egui samples textures
    /// as gamma-encoded values, which is what the sRGB target stores.
    pub gamma_view: wgpu::TextureView,
}

impl RenderTarget {
    pub fn new(device: &wgpu::Device, width: u32, height: u32) -> Result<RenderTarget, RenderError> {
        let limit = device.limits().max_texture_dimension_2d.min(MAX_SIZE);
        if width == 0 || height == 0 || width > limit || height > limit {
            return Err(RenderError::Size(width, height, limit));
        }
        let size = wgpu::Extent3d { width, height, depth_or_array_layers: 1 };
        let tex = |label, format, samples, usage, view_formats: &[wgpu::TextureFormat]| {
            device.create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size,
                mip_level_count: 1,
                sample_count: samples,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage,
                view_formats,
            })
        };
        let msaa = tex("viewport msaa", COLOR_FORMAT, SAMPLES, wgpu::TextureUsages::RENDER_ATTACHMENT, &[]).create_view(&Default::default());
        let depth = tex("viewport depth", DEPTH_FORMAT, SAMPLES, wgpu::TextureUsages::RENDER_ATTACHMENT, &[]).create_view(&Default::default());
        let usage = wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_SRC;
        // A second view format is a downlevel feature some GL drivers lack:
        // there the plain view stands in (egui then shows the colours
        // gamma-encoded twice, lighter) rather than the driver's validation
        // error ending the program.
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let two_views = tex("viewport colour", COLOR_FORMAT, 1, usage, &[wgpu::TextureFormat::Rgba8Unorm]);
        let (resolved, gamma) = match pollster::block_on(scope.pop()) {
            None => (two_views, Some(wgpu::TextureFormat::Rgba8Unorm)),
            Some(_) => (tex("viewport colour", COLOR_FORMAT, 1, usage, &[]), None),
        };
        let resolved_view = resolved.create_view(&Default::default());
        let gamma_view = resolved.create_view(&wgpu::TextureViewDescriptor { format: gamma, ..Default::default() });
        Ok(RenderTarget { width, height, msaa, depth, resolved, resolved_view, gamma_view })
    }

    pub fn color_attachment(&self, clear: [f32; 4]) -> wgpu::RenderPassColorAttachment<'_> {
        wgpu::RenderPassColorAttachment {
            view: &self.msaa,
            resolve_target: Some(&self.resolved_view),
            ops: wgpu::Operations {
                load: wgpu::LoadOp::Clear(wgpu::Color { r: clear[0] as f64, g: clear[1] as f64, b: clear[2] as f64, a: clear[3] as f64 }),
                store: wgpu::StoreOp::Discard,
            },
            depth_slice: None,
        }
    }

    pub fn depth_attachment(&self) -> wgpu::RenderPassDepthStencilAttachment<'_> {
        wgpu::RenderPassDepthStencilAttachment {
            view: &self.depth,
            depth_ops: Some(wgpu::Operations { load: wgpu::LoadOp::Clear(1.0), store: wgpu::StoreOp::Discard }),
            stencil_ops: None,
        }
    }

    /// Copies the resolved image to the CPU (blocks until the GPU is done).
    pub fn read(&self, device: &wgpu::Device, queue: &wgpu::Queue) -> Result<image::RgbaImage, RenderError> {
        let unpadded = self.width * 4;
        let padded = unpadded.div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT) * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size: padded as u64 * self.height as u64,
            usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
            mapped_at_creation: false,
        });
        let mut enc = device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("readback") });
        enc.copy_texture_to_buffer(
            self.resolved.as_image_copy(),
            wgpu::TexelCopyBufferInfo { buffer: &buffer, layout: wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(padded), rows_per_image: None } },
            wgpu::Extent3d { width: self.width, height: self.height, depth_or_array_layers: 1 },
        );
        let index = queue.submit(Some(enc.finish()));
        let slice = buffer.slice(..);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        device
            .poll(wgpu::PollType::Wait { submission_index: Some(index), timeout: Some(std::time::Duration::from_secs(60)) })
            .map_err(|e| RenderError::Readback(e.to_string()))?;
        rx.recv().map_err(|e| RenderError::Readback(e.to_string()))?.map_err(|e| RenderError::Readback(e.to_string()))?;
        let data = slice.get_mapped_range().map_err(|e| RenderError::Readback(e.to_string()))?;
        let mut pixels = Vec::with_capacity((unpadded * self.height) as usize);
        for row in data.chunks(padded as usize) {
            pixels.extend_from_slice(&row[..unpadded as usize]);
        }
        drop(data);
        buffer.unmap();
        image::RgbaImage::from_raw(self.width, self.height, pixels).ok_or_else(|| RenderError::Readback("short buffer".into()))
    }
}
