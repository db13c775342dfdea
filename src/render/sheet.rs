//! Offscreen rendering of motions to images: single frames, contact sheets
//! (a grid of tiles) and onion-skin pictures (poses over time in one view,
//! as in the NeMF paper's figures), each optionally with a second motion
//! (e.g. ground truth) overlaid in another colour.

use glam::{Vec2, Vec3};

use super::camera::OrbitCamera;
use super::figure::{self, FigureStyle, Show};
use super::scene::{Scene, palette};
use super::{Gpu, RenderError, RenderTarget, Renderer};
use crate::motion::skeleton::{Motion, WorldPose};

/// A motion with its forward kinematics, ready to draw.
pub struct Posed<'a> {
    pub motion: &'a Motion,
    pub world: WorldPose,
    pub height: f32,
    pub floor: f32,
    pub root: usize,
    /// The character's skinned body, drawn as `show` says.
    pub body: Option<std::sync::Arc<crate::motion::mesh::SkinnedMesh>>,
    pub show: Show,
}

impl<'a> Posed<'a> {
    pub fn new(motion: &'a Motion) -> Posed<'a> {
        let world = motion.fk();
        let height = figure::character_height(motion);
        let mut floor = f32::MAX;
        for f in 0..world.frames() {
            for p in world.frame_positions(f).iter().chain(&motion.end_site_positions(&world, f)) {
                floor = floor.min(p.y);
            }
        }
        if !floor.is_finite() {
            floor = 0.0;
        }
        Posed { motion, world, height, floor, root: figure::root_joint(motion), body: None, show: Show::Bones }
    }

    /// Drawn with this body, as `show` says.
    pub fn with_body(mut self, body: std::sync::Arc<crate::motion::mesh::SkinnedMesh>, show: Show) -> Posed<'a> {
        self.body = Some(body);
        self.show = show;
        self
    }

    fn add(&self, scene: &mut Scene, f: usize, style: &FigureStyle) {
        figure::add_character(scene, self.motion, &self.world, f.min(self.world.frames().saturating_sub(1)), self.height, style, self.body.as_ref(), self.show);
    }

    fn root(&self, f: usize) -> Vec3 {
        self.world.frame_positions(f.min(self.world.frames().saturating_sub(1)))[self.root]
    }
}

/// The headless GPU and the pipelines, built once and reused for every image.
pub struct Offscreen {
    pub gpu: Gpu,
    renderer: Renderer,
}

impl Offscreen {
    pub fn new() -> Result<Offscreen, RenderError> {
        let gpu = Gpu::headless()?;
        let renderer = Renderer::new(&gpu.device);
        Ok(Offscreen { gpu, renderer })
    }

    pub fn render(&mut self, scene: &Scene, width: u32, height: u32) -> Result<image::RgbaImage, RenderError> {
        let target = RenderTarget::new(&self.gpu.device, width, height)?;
        self.renderer.render(&self.gpu.device, &self.gpu.queue, &target, scene);
        target.read(&self.gpu.device, &self.gpu.queue)
    }
}

fn scene_for(cam: &OrbitCamera, aspect: f32, main: &Posed, center: Vec2) -> Scene {
    let mut scene = Scene::new(cam.matrices(aspect)).with_floor(center, main.height);
    if let Some(f) = scene.floor.as_mut() {
        f.height = main.floor;
    }
    scene
}

fn style(compare: bool, reference: bool) -> FigureStyle {
    match (compare, reference) {
        (false, _) => FigureStyle::default(),
        (true, false) => FigureStyle::tinted(palette::RESULT),
        (true, true) => FigureStyle::tinted(palette::REFERENCE),
    }
}

/// Points a camera must see for frame `f`: a body-sized box on the floor
/// around the root, so the scale stays the same from frame to frame.
fn body_box(p: &Posed, f: usize) -> [Vec3; 2] {
    let r = p.root(f);
    let h = p.height;
    [Vec3::new(r.x - 0.45 * h, p.floor, r.z - 0.45 * h), Vec3::new(r.x + 0.45 * h, p.floor + 1.05 * h, r.z + 0.45 * h)]
}

fn corners(b: [Vec3; 2]) -> impl Iterator<Item = Vec3> {
    (0..8).map(move |i| Vec3::new(if i & 1 == 0 { b[0].x } else { b[1].x }, if i & 2 == 0 { b[0].y } else { b[1].y }, if i & 4 == 0 { b[0].z } else { b[1].z }))
}

/// One frame, three-quarter view, framed on the body(ies), with the root path.
pub fn frame_scene(main: &Posed, compare: Option<&Posed>, f: usize, aspect: f32) -> Scene {
    let mut cam = OrbitCamera::default();
    let mut pts: Vec<Vec3> = corners(body_box(main, f)).collect();
    if let Some(c) = compare {
        pts.extend(corners(body_box(c, f.min(c.world.frames() - 1))));
    }
    cam.fit_points(&pts, aspect);
    let r = main.root(f);
    let mut scene = scene_for(&cam, aspect, main, Vec2::new(r.x, r.z));
    let lift = main.floor + main.height * 2e-3;
    scene.polyline(&figure::root_path(&main.world, main.root, 0..main.world.frames(), lift), 2.0, palette::PATH);
    if let Some(c) = compare {
        c.add(&mut scene, f, &style(true, true));
    }
    main.add(&mut scene, f, &style(compare.is_some(), false));
    scene
}

/// All `frames` in one picture, seen from the side of the overall travel
/// direction; older poses are darker, so time reads along the path.
pub fn onion_scene(main: &Posed, compare: Option<&Posed>, frames: &[usize], aspect: f32) -> Scene {
    let first = *frames.first().unwrap_or(&0);
    let last = *frames.last().unwrap_or(&0);
    let travel = main.root(last) - main.root(first);
    let mut cam = OrbitCamera { pitch: 0.15, ..OrbitCamera::default() };
    if Vec2::new(travel.x, travel.z).length() > main.height * 0.2 {
        cam.yaw = travel.x.atan2(travel.z) - std::f32::consts::FRAC_PI_2;
    }
    let mut pts: Vec<Vec3> = frames.iter().flat_map(|&f| corners(body_box(main, f))).collect();
    if let Some(c) = compare {
        pts.extend(frames.iter().flat_map(|&f| corners(body_box(c, f.min(c.world.frames() - 1)))));
    }
    cam.fit_points(&pts, aspect);
    let (lo, hi) = pts.iter().fold((Vec3::splat(f32::MAX), Vec3::splat(f32::MIN)), |(l, h), p| (l.min(*p), h.max(*p)));
    let extent = (hi - lo).length() * 0.5;
    let mid = (lo + hi) * 0.5;
    let mut scene = scene_for(&cam, aspect, main, Vec2::new(mid.x, mid.z));
    if let Some(fl) = scene.floor.as_mut() {
        fl.fade_radius = fl.fade_radius.max(extent * 1.5);
        fl.half_extent = fl.half_extent.max(extent * 3.0);
    }
    let n = frames.len().max(1) as f32;
    for (i, &f) in frames.iter().enumerate() {
        let t = (i as f32 + 1.0) / n;
        let fade = |c: [f32; 4]| [c[0] * (0.45 + 0.55 * t), c[1] * (0.45 + 0.55 * t), c[2] * (0.45 + 0.55 * t), 1.0];
        if let Some(c) = compare {
            let s = style(true, true);
            c.add(&mut scene, f, &FigureStyle { body: fade(s.body), joint: fade(s.joint), ..s });
        }
        let s = style(compare.is_some(), false);
        main.add(&mut scene, f, &FigureStyle { body: fade(s.body), joint: fade(s.joint), ..s });
    }
    scene
}

/// Tiles of `frames`, `columns` wide, each tile following the character.
pub fn contact_sheet(
    off: &mut Offscreen,
    main: &Posed,
    compare: Option<&Posed>,
    frames: &[usize],
    tile: (u32, u32),
    columns: usize,
) -> Result<image::RgbaImage, RenderError> {
    let columns = columns.max(1).min(frames.len().max(1));
    let rows = frames.len().div_ceil(columns).max(1);
    let mut sheet = image::RgbaImage::from_pixel(tile.0 * columns as u32, tile.1 * rows as u32, image::Rgba([14, 15, 18, 255]));
    let aspect = tile.0 as f32 / tile.1 as f32;
    let target = RenderTarget::new(&off.gpu.device, tile.0, tile.1)?;
    for (i, &f) in frames.iter().enumerate() {
        let scene = frame_scene(main, compare, f, aspect);
        off.renderer.render(&off.gpu.device, &off.gpu.queue, &target, &scene);
        let img = target.read(&off.gpu.device, &off.gpu.queue)?;
        image::imageops::replace(&mut sheet, &img, ((i % columns) as u32 * tile.0) as i64, ((i / columns) as u32 * tile.1) as i64);
    }
    Ok(sheet)
}

/// PNG bytes of an image (saved atomically by the caller).
pub fn encode_png(img: &image::RgbaImage) -> Result<Vec<u8>, image::ImageError> {
    let mut out = std::io::Cursor::new(Vec::new());
    img.write_to(&mut out, image::ImageFormat::Png)?;
    Ok(out.into_inner())
}
