//! The studio's working area: the timeline below, the side panel (latent,
//! trajectory, optimisation tabs) and the viewport, each panel's actions
//! applied right after it is drawn.

use super::{SidePanel, StudioApp};
use crate::app::viewport::ViewInput;

impl StudioApp {
    pub(super) fn timeline_panel(&mut self, root: &mut egui::Ui) {
        let frames = self.timeline_frames();
        let holds = self.hold_lanes();
        let height = self.timeline.wanted_height(&self.doc, &holds, &root.style().spacing);
        let actions =
            egui::Panel::bottom("timeline").resizable(false).exact_size(height).show(root, |ui| self.timeline.ui(ui, &self.doc, frames, &holds)).inner;
        for a in actions {
            self.apply_timeline(a);
        }
    }

    pub(super) fn side_panel(&mut self, root: &mut egui::Ui) {
        let side = egui::Panel::right("side").default_size(330.0).show(root, |ui| {
            ui.horizontal(|ui| {
                ui.selectable_value(&mut self.side, SidePanel::Latent, "Latent");
                ui.selectable_value(&mut self.side, SidePanel::Trajectory, "Trajectory");
                ui.selectable_value(&mut self.side, SidePanel::Optimisation, "Optimisation");
                ui.selectable_value(&mut self.side, SidePanel::Rig, "Rig");
            });
            ui.separator();
            match self.side {
                SidePanel::Latent => (self.latent.ui(ui, &self.doc), Vec::new(), Vec::new()),
                SidePanel::Trajectory => {
                    let reference = self.reference_path();
                    let spacing = self.doc.active_clip().map_or(5.0, |c| crate::render::figure::character_height(&c.motion) / 34.0);
                    (Vec::new(), self.trajectory.ui(ui, &reference, &self.doc.path, spacing), Vec::new())
                }
                SidePanel::Optimisation => {
                    self.monitor.ui(ui);
                    ui.label(format!("{} · viewport draw {:.1} ms", self.frame_clock.text(), self.viewport.frame_time_ms()));
                    (Vec::new(), Vec::new(), Vec::new())
                }
                SidePanel::Rig => {
                    let others: Vec<(usize, String)> =
                        self.doc.clips.iter().enumerate().filter(|(i, _)| *i != self.doc.active).map(|(i, c)| (i, c.name.clone())).collect();
                    (Vec::new(), Vec::new(), self.rig.ui(ui, self.doc.active_clip(), &others))
                }
            }
        });
        let (latent_actions, path_actions, rig_actions) = side.inner;
        for a in rig_actions {
            self.apply_rig(a);
        }
        for a in latent_actions {
            self.apply_latent(a);
        }
        for a in path_actions {
            self.apply_path(a);
        }
    }

    /// The active clip's root path on the floor, (x, z) per frame.
    fn reference_path(&mut self) -> Vec<[f32; 2]> {
        let Some(clip) = self.doc.active_clip().map(|c| c.motion.clone()) else { return Vec::new() };
        let (w, r) = self.world_of(&clip);
        (0..w.frames()).map(|f| [w.frame_positions(f)[r].x, w.frame_positions(f)[r].z]).collect()
    }

    pub(super) fn viewport_panel(&mut self, root: &mut egui::Ui) {
        egui::CentralPanel::no_frame().show(root, |ui| {
            let edits = match self.shown_motion() {
                Some(m) => {
                    let m = self.with_dragged_pose(m);
                    if self.viewport.needs_framing() {
                        self.frame_start(&m);
                    }
                    let (world, own_root) = self.world_of(&m);
                    let clip = self.doc.active_clip().map(|c| c.motion.clone());
                    let clip_world = clip.as_ref().map(|c| self.world_of(c));
                    // The root is the clip's: a decoded motion moves every joint a
                    // little (its static top joint too), and detecting the root on
                    // it would put the camera and the root path on the wrong joint.
                    let root = clip_world.as_ref().map_or(own_root, |(_, r)| *r);
                    let clip_world = clip_world.map(|(w, _)| w);
                    let frame = self.display_frame(&m);
                    let mut ghosts = Vec::new();
                    if let (Some(c), Some(w)) = (clip.as_deref(), clip_world.as_deref()) {
                        let shown = |f: usize| match self.doc.settings.ghosts {
                            crate::app::document::Ghosts::All => true,
                            crate::app::document::Ghosts::Selected => self.timeline.selected.contains(&f),
                            crate::app::document::Ghosts::None => false,
                        };
                        for k in &self.doc.keys {
                            if k.frame != self.timeline.frame && k.frame < c.frames() && shown(k.frame) {
                                ghosts.push((c, w, k.frame));
                            }
                        }
                    }
                    let body = Some(self.body_of(&m));
                    let body_joints = self.body_joints_of(&m);
                    let input = ViewInput {
                        motion: &m,
                        world: &world,
                        frame,
                        ghosts,
                        selected: self.selected,
                        root,
                        path: &self.doc.path,
                        editable: clip.is_some(),
                        body,
                        body_joints: Some(&body_joints),
                        pins: self
                            .doc
                            .holds
                            .pins
                            .iter()
                            .map(|p| (glam::Vec3::from(p.position), (p.span.from..=p.span.to).contains(&self.timeline.frame)))
                            .collect(),
                    };
                    self.viewport.ui(ui, Some(&input))
                }
                None => self.viewport.ui(ui, None),
            };
            // Nothing of the user's yet: no clip from a file (the start-up
            // sample at most) and no key.
            // (Not over a question such as the restore offer: nothing plays yet.)
            if !self.modal_open() && self.doc.keys.is_empty() && self.doc.clips.len() <= 1 && self.doc.clips.iter().all(|c| c.source.is_none()) {
                first_start_hint(ui);
            }
            for e in edits {
                self.apply_pose_edit(e);
            }
        });
    }
}

/// What to do first, over the viewport while no clip is open (the motion
/// playing is a sample of the prior).
pub(super) const FIRST_START_HINT: &str = "A motion sampled from the model. Open a clip (File > Open, Ctrl+O) or drop a BVH, glTF or FBX file here, then press I to key the frame under the playhead: the model fills the frames between keys.";

fn first_start_hint(ui: &egui::Ui) {
    let rect = ui.min_rect();
    let width = (rect.width() - 60.0).clamp(200.0, 640.0);
    egui::Area::new(egui::Id::unique("first-start-hint"))
        .order(egui::Order::Middle)
        .fixed_pos(rect.center_top() + egui::vec2(-width / 2.0, 14.0))
        .interactable(false)
        .show(ui.ctx(), |ui| {
            egui::Frame::new().fill(egui::Color32::from_black_alpha(170)).corner_radius(6.0).inner_margin(8.0).show(ui, |ui| {
                ui.set_width(width);
                ui.label(egui::RichText::new(FIRST_START_HINT).color(egui::Color32::from_gray(225)));
            });
        });
}
