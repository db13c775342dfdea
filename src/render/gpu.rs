//! A device and queue, either borrowed from eframe or created headless.

use super::RenderError;

#[derive(Clone)]
pub struct Gpu {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    /// Adapter name and backend, for logs and benchmark reports.
    pub adapter: String,
}

impl Gpu {
    /// A device without any window, preferring a real GPU and falling back to
    /// software rasterisers (lavapipe) so CI and servers can render.
    pub fn headless() -> Result<Gpu, RenderError> {
        // Vulkan/Metal/DX12 first; GL only as a fallback (its EGL probing is noisy headless).
        let instance = |backends: wgpu::Backends| {
            let mut desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
            desc.backends = backends;
            wgpu::Instance::new(desc)
        };
        let primary = instance(wgpu::Backends::PRIMARY);
        let opts = wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            force_fallback_adapter: false,
            compatible_surface: None,
            ..Default::default()
        };
        let adapter = match pollster::block_on(primary.request_adapter(&opts)) {
            Ok(a) => a,
            Err(first) => {
                let gl = instance(wgpu::Backends::GL);
                pollster::block_on(gl.request_adapter(&opts)).map_err(|e| RenderError::NoAdapter(format!("{first}; GL: {e}")))?
            }
        };
        let info = adapter.get_info();
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("nemf-render"),
            required_limits: wgpu::Limits::downlevel_defaults().using_resolution(adapter.limits()),
            ..Default::default()
        }))
        .map_err(|e| RenderError::Device(e.to_string()))?;
        Ok(Gpu { device, queue, adapter: format!("{} ({:?})", info.name, info.backend) })
    }
}
