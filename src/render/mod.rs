//! The 3D renderer shared by the studio's viewport and `nemf render`.
//!
//! Built like re_renderer: a CPU-side [`scene::Scene`] describes what to draw,
//! one pipeline per primitive (lit meshes, floor grid, contact shadows, thick
//! lines) turns it into draw calls, and [`target::RenderTarget`] is an
//! offscreen MSAA colour + depth target that the viewport shows as an egui
//! texture and the CLI reads back to a PNG. No UI code lives here.

pub mod camera;
pub mod figure;
pub mod gpu;
pub mod meshes;
pub mod pipelines;
pub mod renderer;
pub mod scene;
pub mod sheet;
pub mod target;

pub use camera::{OrbitCamera, StandardView};
pub use gpu::Gpu;
pub use renderer::Renderer;
pub use scene::Scene;
pub use target::RenderTarget;

#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    #[error("no graphics adapter: {0} (without a GPU, install Mesa's lavapipe: apt-get install mesa-vulkan-drivers)")]
    NoAdapter(String),
    #[error("could not open the graphics device: {0}")]
    Device(String),
    #[error("reading the image back from the GPU failed: {0}")]
    Readback(String),
    #[error("image size {0}×{1} is outside 1..={2}")]
    Size(u32, u32, u32),
}

/// Colour format of every offscreen target: sRGB so shaders work in linear light.
pub const COLOR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8UnormSrgb;
pub const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
/// MSAA sample count (4 is guaranteed by WebGPU for these formats).
pub const SAMPLES: u32 = 4;
