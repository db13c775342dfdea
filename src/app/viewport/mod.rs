//! The 3D viewport panel: draws the shared renderer's image, owns the
//! camera, picks joints and turns drags into pose edits for the studio.
//! What is under the cursor (joints, gizmo rings, points on the drag plane)
//! is `picking`.

use std::sync::Arc;

use egui::{Pos2, Rect, Sense, Vec2};
use glam::{Quat, Vec3};

use crate::motion::{Motion, WorldPose};
use crate::render::figure::{self, FigureStyle};
use crate::render::scene::{Scene, palette};
use crate::render::{Gpu, OrbitCamera, RenderTarget, Renderer};

mod picking;

/// How a left drag on the selected joint edits the pose (Blender: G / R).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Tool {
    /// Limb ends follow the mouse by two-bone IK; the root moves.
    Grab,
    /// Rotate the joint about the view axis.
    Rotate,
}

/// What the user did to the pose this frame.
#[derive(Clone, Debug, PartialEq)]
pub enum PoseEdit {
    Select(Option<usize>),
    /// The joint should reach this world point (IK for limbs, a move for the root).
    Reach {
        joint: usize,
        target: Vec3,
    },
    Rotate {
        joint: usize,
        delta: Quat,
    },
    /// The drag ended: one undo step is complete.
    Finished,
    /// The context menu's *Pin here*: hold the selected joint where it is.
    PinHere,
}

/// Everything the viewport draws this frame.
pub struct ViewInput<'a> {
    pub motion: &'a Motion,
    pub world: &'a WorldPose,
    pub frame: usize,
    /// Translucent poses (the keys), as (motion, world, frame).
    pub ghosts: Vec<(&'a Motion, &'a WorldPose, usize)>,
    pub selected: Option<usize>,
    /// The joint that carries the position (see `figure::root_joint`).
    pub root: usize,
    pub path: &'a [[f32; 2]],
    pub editable: bool,
    /// The character's skinned body (drawn as `Viewport::show` says).
    pub body: Option<Arc<crate::motion::mesh::SkinnedMesh>>,
    /// Which joints are the body's (a humanoid role or above one), so a
    /// click near a hand picks the hand, not a finger; `None`: all are.
    pub body_joints: Option<&'a [bool]>,
    /// Pins in the world, and whether each holds at this frame (drawn
    /// bright) or at others (dim).
    pub pins: Vec<(Vec3, bool)>,
}

/// A finger (or other joint below the body's) is picked itself only when
/// zoomed in this far: this many pixels from its body joint on screen.
const ZOOMED_IN_PX: f32 = 48.0;

enum Backend {
    /// eframe's own device: we draw into a texture egui samples directly.
    Shared { gpu: Gpu, egui: Arc<SharedEguiRenderer> },
    /// A headless device whose image is copied into an egui texture.
    Copy { gpu: Gpu, texture: Option<egui::TextureHandle> },
}

/// egui_wgpu's renderer behind its lock, as eframe shares it.
type SharedEguiRenderer = egui::mutex::RwLock<eframe::egui_wgpu::Renderer>;

pub struct Viewport {
    pub camera: OrbitCamera,
    pub follow: bool,
    /// View → Mesh / Bones / Both.
    pub show: figure::Show,
    pub tool: Tool,
    backend: Option<Backend>,
    renderer: Option<Renderer>,
    target: Option<RenderTarget>,
    native: Option<egui::TextureId>,
    pub error: Option<String>,
    framed: bool,
    dragging: Option<usize>,
    /// Rotate gizmo: the axis grabbed and the last pointer angle around the joint.
    gizmo: Option<(Vec3, f32)>,
    last_rect: Rect,
    last_frame_ms: f32,
}

impl Viewport {
    pub fn new(render_state: Option<&eframe::egui_wgpu::RenderState>) -> Viewport {
        let backend = match render_state {
            Some(rs) => Some(Backend::Shared {
                gpu: Gpu { device: rs.device.clone(), queue: rs.queue.clone(), adapter: format!("{:?}", rs.adapter.get_info().name) },
                egui: rs.renderer.clone(),
            }),
            None => Gpu::headless().ok().map(|gpu| Backend::Copy { gpu, texture: None }),
        };
        let error = backend.is_none().then(|| "no graphics adapter: the 3D view is off (install mesa-vulkan-drivers)".to_string());
        Viewport {
            camera: OrbitCamera::default(),
            follow: false,
            show: figure::Show::default(),
            tool: Tool::Grab,
            backend,
            renderer: None,
            target: None,
            native: None,
            error,
            framed: false,
            dragging: None,
            gizmo: None,
            last_rect: Rect::NOTHING,
            last_frame_ms: 0.0,
        }
    }

    /// Where a world point appeared in the last drawn frame (for tests and overlays).
    pub fn screen_of(&self, p: Vec3) -> Option<Pos2> {
        self.project(self.last_rect, p)
    }

    pub fn frame_time_ms(&self) -> f32 {
        self.last_frame_ms
    }

    /// Frames the camera on the whole motion (F with nothing selected, or a new clip).
    pub fn frame_motion(&mut self, world: &WorldPose) {
        if world.frames() == 0 {
            return;
        }
        let (lo, hi) = figure::bounds(world, 0..world.frames());
        self.camera.frame(lo, hi);
        self.framed = true;
    }

    /// Frames a body-sized box around `root` (a new clip: the character fills the view).
    pub fn frame_body(&mut self, root: Vec3, floor: f32, height: f32, aspect: f32) {
        let lo = Vec3::new(root.x - 0.6 * height, floor, root.z - 0.6 * height);
        let hi = Vec3::new(root.x + 0.6 * height, floor + 1.1 * height, root.z + 0.6 * height);
        let corners: Vec<Vec3> = (0..8)
            .map(|i| Vec3::new(if i & 1 == 0 { lo.x } else { hi.x }, if i & 2 == 0 { lo.y } else { hi.y }, if i & 4 == 0 { lo.z } else { hi.z }))
            .collect();
        self.camera.fit_points(&corners, aspect);
        self.framed = true;
    }

    /// View → Front / Side / Top: the standard directions, framing the
    /// whole motion from there.
    pub fn look_from(&mut self, view: crate::render::StandardView, world: &WorldPose) {
        self.camera.look_from(view);
        self.frame_motion(world);
    }

    pub fn frame_point(&mut self, p: Vec3, radius: f32) {
        self.camera.frame(p - Vec3::splat(radius), p + Vec3::splat(radius));
    }

    pub fn needs_framing(&self) -> bool {
        !self.framed
    }

    fn scene(&self, input: &ViewInput, aspect: f32) -> Scene {
        let height = figure::character_height(input.motion);
        let root = input.world.frame_positions(input.frame)[input.root];
        let mut scene = Scene::new(self.camera.matrices(aspect)).with_floor(glam::Vec2::new(root.x, root.z), height);
        if let Some(f) = scene.floor.as_mut() {
            f.center = glam::Vec2::new(self.camera.target.x, self.camera.target.z);
        }
        let lift = height * 2e-3;
        scene.polyline(&figure::root_path(input.world, input.root, 0..input.world.frames(), lift), 2.0, palette::PATH);
        let sketch: Vec<Vec3> = input.path.iter().map(|p| Vec3::new(p[0], lift * 2.0, p[1])).collect();
        scene.polyline(&sketch, 3.0, palette::SKETCH);
        let body = input.body.as_ref();
        figure::add_character(
            &mut scene,
            input.motion,
            input.world,
            input.frame,
            height,
            &FigureStyle { selected: input.selected, ..FigureStyle::default() },
            body,
            self.show,
        );
        for (m, w, f) in &input.ghosts {
            // A ghost is drawn with the body only when it is on the body's skeleton.
            let b = body.filter(|b| b.inverse_bind.len() == m.joints());
            figure::add_character(&mut scene, m, w, *f, height, &FigureStyle::ghost(palette::KEY_GHOST), b, self.show);
        }
        scene
    }

    pub fn ui(&mut self, ui: &mut egui::Ui, input: Option<&ViewInput>) -> Vec<PoseEdit> {
        let mut edits = Vec::new();
        let size = ui.available_size().max(Vec2::splat(32.0));
        let (rect, resp) = ui.allocate_exact_size(size, Sense::click_and_drag());
        self.last_rect = rect;

        let (alt, shift) = ui.input(|i| (i.modifiers.alt, i.modifiers.shift));
        // Camera.
        let mmb = resp.dragged_by(egui::PointerButton::Middle);
        let lmb = resp.dragged_by(egui::PointerButton::Primary);
        let d = resp.drag_delta();
        if (mmb && shift) || resp.dragged_by(egui::PointerButton::Secondary) {
            self.camera.pan(d.x, d.y, rect.height());
        } else if mmb || (lmb && alt) {
            self.camera.orbit(d.x, d.y);
        }
        if resp.hovered() {
            let scroll = ui.input(|i| i.smooth_scroll_delta.y);
            if scroll != 0.0 {
                self.camera.zoom(scroll / 50.0);
            }
        }
        if let Some(input) = input {
            if self.follow {
                let root = input.world.frame_positions(input.frame)[input.root];
                self.camera.target = Vec3::new(root.x, self.camera.target.y, root.z);
            }
            // Never from under the floor (it would hide the character).
            self.camera.keep_above(0.0, figure::character_height(input.motion) * 0.02);
            // Selection and pose edits with the left button (no Alt).
            if resp.clicked()
                && !alt
                && let Some(pos) = resp.interact_pointer_pos()
            {
                edits.push(PoseEdit::Select(self.pick(rect, input, pos)));
            }
            // A drag grabs the joint under the press, not under the pointer
            // once it has moved past egui's drag threshold.
            if input.editable
                && resp.drag_started_by(egui::PointerButton::Primary)
                && !alt
                && let Some(pos) = ui.input(|i| i.pointer.press_origin()).or_else(|| resp.interact_pointer_pos())
            {
                let j = self.pick(rect, input, pos).or(input.selected);
                if let Some(j) = j {
                    self.dragging = Some(j);
                    if input.selected != Some(j) {
                        edits.push(PoseEdit::Select(Some(j)));
                    }
                }
            }
            if let (Some(j), true) = (self.dragging, lmb && !alt) {
                let anchor = input.world.frame_positions(input.frame)[j];
                if let Some(pos) = resp.interact_pointer_pos() {
                    match self.tool {
                        Tool::Grab => {
                            if let Some(target) = self.unproject_on_plane(rect, pos, anchor) {
                                edits.push(PoseEdit::Reach { joint: j, target });
                            }
                        }
                        Tool::Rotate => {
                            if let Some(c) = self.project(rect, anchor) {
                                let angle = (pos.y - c.y).atan2(pos.x - c.x);
                                let to_viewer = (self.camera.eye() - anchor).normalize_or_zero();
                                let (axis, last) = match self.gizmo {
                                    Some(g) => g,
                                    None => (self.grab_ring(rect, input, j, pos).unwrap_or(to_viewer), angle),
                                };
                                let mut delta = angle - last;
                                if delta > std::f32::consts::PI {
                                    delta -= std::f32::consts::TAU;
                                } else if delta < -std::f32::consts::PI {
                                    delta += std::f32::consts::TAU;
                                }
                                // Screen angles grow clockwise (y down); a positive turn about an
                                // axis facing the viewer looks counter-clockwise.
                                let sign = if axis.dot(to_viewer) >= 0.0 { -1.0 } else { 1.0 };
                                if delta != 0.0 {
                                    edits.push(PoseEdit::Rotate { joint: j, delta: Quat::from_axis_angle(axis, sign * delta) });
                                }
                                self.gizmo = Some((axis, angle));
                            }
                        }
                    }
                }
            }
            if resp.drag_stopped() {
                self.gizmo = None;
            }
            // Right-click (without dragging, which pans): the selected joint's menu.
            if let Some(j) = input.selected.filter(|_| input.editable) {
                let name = &input.motion.skeleton.joints[j].name;
                resp.context_menu(|ui| {
                    if ui.button(format!("Pin {name} here  (P)")).on_hover_text("Hold it where it is over the selected keys' frames").clicked() {
                        edits.push(PoseEdit::PinHere);
                        ui.close();
                    }
                });
            }
            if resp.drag_stopped() && self.dragging.take().is_some() {
                edits.push(PoseEdit::Finished);
            }
        }
        self.paint(ui, rect, input);
        edits
    }

    fn paint(&mut self, ui: &mut egui::Ui, rect: Rect, input: Option<&ViewInput>) {
        let painter = ui.painter_at(rect);
        painter.rect_filled(rect, 0.0, egui::Color32::from_rgb(20, 22, 26));
        let ppp = ui.ctx().pixels_per_point();
        let (w, h) = (((rect.width() * ppp) as u32).clamp(1, 4096), ((rect.height() * ppp) as u32).clamp(1, 4096));
        let Some(input) = input else {
            painter.text(
                rect.center(),
                egui::Align2::CENTER_CENTER,
                "Open a BVH, glTF or FBX clip (File > Open, or drop it here)",
                egui::FontId::proportional(16.0),
                egui::Color32::GRAY,
            );
            return;
        };
        let scene = self.scene(input, w as f32 / h as f32);
        let t0 = std::time::Instant::now();
        let Some(backend) = self.backend.as_mut() else {
            if let Some(e) = &self.error {
                painter.text(rect.center(), egui::Align2::CENTER_CENTER, e, egui::FontId::proportional(14.0), egui::Color32::LIGHT_RED);
            }
            return;
        };
        let gpu = match backend {
            Backend::Shared { gpu, .. } | Backend::Copy { gpu, .. } => gpu.clone(),
        };
        let renderer = self.renderer.get_or_insert_with(|| Renderer::new(&gpu.device));
        let resized = self.target.as_ref().is_none_or(|t| t.width != w || t.height != h);
        if resized {
            match RenderTarget::new(&gpu.device, w, h) {
                Ok(t) => self.target = Some(t),
                Err(e) => {
                    self.error = Some(e.to_string());
                    return;
                }
            }
        }
        let target = self.target.as_ref().expect("created above");
        renderer.render(&gpu.device, &gpu.queue, target, &scene);
        let uv = Rect::from_min_max(Pos2::ZERO, Pos2::new(1.0, 1.0));
        match backend {
            Backend::Shared { egui, .. } => {
                let mut r = egui.write();
                let id = match (self.native, resized) {
                    (Some(id), true) => {
                        r.update_egui_texture_from_wgpu_texture(&gpu.device, &target.gamma_view, wgpu::FilterMode::Linear, id);
                        id
                    }
                    (Some(id), false) => id,
                    (None, _) => r.register_native_texture(&gpu.device, &target.gamma_view, wgpu::FilterMode::Linear),
                };
                self.native = Some(id);
                painter.image(id, rect, uv, egui::Color32::WHITE);
            }
            Backend::Copy { texture, .. } => match target.read(&gpu.device, &gpu.queue) {
                Ok(img) => {
                    let ci = egui::ColorImage::from_rgba_unmultiplied([img.width() as usize, img.height() as usize], img.as_raw());
                    let tex = texture.get_or_insert_with(|| ui.ctx().load_texture("viewport", ci.clone(), egui::TextureOptions::LINEAR));
                    tex.set(ci, egui::TextureOptions::LINEAR);
                    painter.image(tex.id(), rect, uv, egui::Color32::WHITE);
                }
                Err(e) => self.error = Some(e.to_string()),
            },
        }
        self.last_frame_ms = t0.elapsed().as_secs_f32() * 1e3;
        // Rotate gizmo: world X/Y/Z rings (grab one to turn about it; elsewhere turns about the view axis).
        if let (Tool::Rotate, Some(j)) = (self.tool, input.selected) {
            for (axis, pts) in self.rings(rect, input, j) {
                let color = if axis == Vec3::X {
                    egui::Color32::from_rgb(230, 80, 80)
                } else if axis == Vec3::Y {
                    egui::Color32::from_rgb(90, 210, 90)
                } else {
                    egui::Color32::from_rgb(90, 130, 240)
                };
                let active = self.gizmo.is_some_and(|(a, _)| a == axis);
                painter.add(egui::Shape::line(pts, egui::Stroke::new(if active { 3.0 } else { 1.5 }, color)));
            }
        }
        // How to move the camera, in a corner (a tooltip would cover the
        // joint names and show over dialogs).
        painter.text(
            rect.left_bottom() + Vec2::new(8.0, -6.0),
            egui::Align2::LEFT_BOTTOM,
            "MMB / Alt+LMB orbit · Shift+MMB pan · wheel zoom · F frame · 1 / 3 / 7 views",
            egui::FontId::proportional(11.0),
            egui::Color32::from_gray(120),
        );
        // Pins: a ring where each holds its effector.
        for (p, now) in &input.pins {
            if let Some(c) = self.project(rect, *p) {
                let color = if *now { egui::Color32::from_rgb(240, 130, 220) } else { egui::Color32::from_rgba_unmultiplied(240, 130, 220, 90) };
                painter.circle_stroke(c, 7.0, egui::Stroke::new(2.0, color));
                painter.line_segment([c - Vec2::new(0.0, 11.0), c + Vec2::new(0.0, 11.0)], egui::Stroke::new(1.0, color));
            }
        }
        // Joint names on hover help picking.
        if let Some(pos) = ui.input(|i| i.pointer.hover_pos()).filter(|p| rect.contains(*p))
            && let Some(j) = self.pick(rect, input, pos)
        {
            painter.text(
                pos + Vec2::new(12.0, -12.0),
                egui::Align2::LEFT_BOTTOM,
                &input.motion.skeleton.joints[j].name,
                egui::FontId::proportional(13.0),
                egui::Color32::from_rgb(255, 200, 90),
            );
        }
    }
}
