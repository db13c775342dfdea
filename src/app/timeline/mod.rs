//! The timeline: transport, a frame ruler with a playhead, and keyframe
//! lanes (pose keys, root constraints, one lane per clip). It only reports
//! what the user did; the studio applies it to the document. The contact
//! and pin lanes are `holds_lanes`, the clip lanes `clip_lanes`, the
//! arithmetic of scaling a key selection `retime`.

use std::collections::BTreeSet;

use egui::{Color32, Pos2, Rect, Sense, Stroke, Vec2};

use super::document::{Document, RATES};
use super::holds::{HoldLanes, Span};
use super::parts::Part;

mod clip_lanes;
mod holds_lanes;
mod retime;
use holds_lanes::LaneGeometry;
pub use retime::{Edge, scaled_frames};

#[derive(Clone, Debug, PartialEq)]
pub enum TimelineAction {
    Seek(usize),
    TogglePlay,
    Step(i64),
    SetRate(f32),
    SetLooping(bool),
    InsertKey,
    DeleteKeys(Vec<usize>),
    /// Keys at these frames move by `delta` frames (on release).
    MoveKeys {
        frames: Vec<usize>,
        delta: i64,
    },
    ActivateClip(usize),
    /// Keys go from the first frame of each pair to the second (a selection
    /// scaled by its edges), their poses with them.
    RetimeKeys(Vec<(usize, usize)>),
    /// Playback over these frames only (None: the whole motion).
    SetPlayRange(Option<[usize; 2]>),
    /// The clip lane's menu: remove the clip, or give it a new name.
    RemoveClip(usize),
    RenameClip(usize, String),
    /// Toggle the root constraint of the key at this frame.
    ToggleRoot(usize),
    /// The contact lanes edited: the user's contacts from now on (None:
    /// back to the detected ones).
    SetContacts(Option<Vec<Span>>),
    RemovePin(usize),
}

#[derive(Default)]
pub struct Timeline {
    pub frame: usize,
    pub playing: bool,
    pub selected: BTreeSet<usize>,
    drag_from: Option<f32>,
    drag_delta: i64,
    box_from: Option<Pos2>,
    /// The name being typed in a clip lane's menu.
    rename: String,
    /// An edge of the key selection being dragged (scaling it in time) and
    /// the frame it is at now.
    scaling: Option<(Edge, usize)>,
    /// The body-part lanes are open, and the part whose joints are.
    pub parts_open: bool,
    pub part_open: Option<Part>,
    /// The contact lanes are open (one per foot and hand).
    pub contacts_open: bool,
    /// A contact's end being dragged: its index, which end, the frame it is at.
    contact_drag: Option<(usize, Edge, usize)>,
    /// The frame a lane's menu was opened at.
    menu_frame: usize,
}

/// A lane below the pose keys and root lanes.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Lane {
    Part(Part),
    Joint(usize),
}

const LANE_H: f32 = 22.0;
const RULER_H: f32 = 18.0;
const LABEL_W: f32 = 96.0;
/// Lanes shown before the timeline scrolls (the key and root lanes and
/// three clips).
const MAX_LANES_SHOWN: f32 = 5.0;

impl Timeline {
    pub fn ui(&mut self, ui: &mut egui::Ui, doc: &Document, frames: usize, holds: &HoldLanes) -> Vec<TimelineAction> {
        let mut out = Vec::new();
        let last = frames.saturating_sub(1);
        ui.horizontal(|ui| {
            if ui.button("|<").on_hover_text("First frame (Home)").clicked() {
                out.push(TimelineAction::Seek(0));
            }
            if ui.button("<").on_hover_text("Previous frame (Left arrow)").clicked() {
                out.push(TimelineAction::Step(-1));
            }
            let play = if self.playing { "Pause" } else { "Play" };
            if ui.button(play).on_hover_text("Play / pause (Space)").clicked() {
                out.push(TimelineAction::TogglePlay);
            }
            if ui.button(">").on_hover_text("Next frame (Right arrow)").clicked() {
                out.push(TimelineAction::Step(1));
            }
            if ui.button(">|").on_hover_text("Last frame (End)").clicked() {
                out.push(TimelineAction::Seek(last));
            }
            let mut looping = doc.settings.looping;
            if ui.checkbox(&mut looping, "Loop").changed() {
                out.push(TimelineAction::SetLooping(looping));
            }
            egui::ComboBox::from_label("Rate")
                .selected_text(format!("{} fps", doc.settings.rate))
                .show_ui(ui, |ui| {
                    for r in RATES {
                        if ui.selectable_label(doc.settings.rate == r, format!("{r} fps")).clicked() {
                            out.push(TimelineAction::SetRate(r));
                        }
                    }
                })
                .response
                .on_hover_text("Playback rate: model results are decoded at this rate");
            ui.separator();
            let clip_fps = doc.active_clip().map_or(doc.settings.rate, |c| c.motion.fps);
            ui.label(counter_text(self.frame, last, clip_fps, doc.settings.rate));
            ui.separator();
            if ui.button("Insert key").on_hover_text("Key the pose at the playhead (I)").clicked() {
                out.push(TimelineAction::InsertKey);
            }
            let range = doc.settings.play_range;
            if self.selected.len() >= 2 {
                let (a, b) = (*self.selected.first().expect("two"), *self.selected.last().expect("two"));
                if ui.button("Play range: selected keys").on_hover_text(format!("Play and loop frames {a}–{b} only")).clicked() {
                    out.push(TimelineAction::SetPlayRange(Some([a, b])));
                }
            }
            if let Some([a, b]) = range
                && ui.button(format!("Clear play range {a}–{b}")).clicked()
            {
                out.push(TimelineAction::SetPlayRange(None));
            }
            let can_delete = !self.selected.is_empty();
            if ui.add_enabled(can_delete, egui::Button::new("Delete keys")).on_hover_text("Delete selected keys (X / Delete)").clicked() {
                out.push(TimelineAction::DeleteKeys(self.selected.iter().copied().collect()));
            }
        });
        // Many clips scroll in their lanes rather than push the viewport up.
        let lanes = self.lanes_height(doc, holds);
        egui::ScrollArea::vertical()
            .id_salt("timeline lanes")
            .max_height(lanes)
            .min_scrolled_height(lanes)
            .show(ui, |ui| self.lanes_ui(ui, doc, frames, holds, &mut out));
        out
    }

    /// The lanes there are now: pose keys and root, the open body parts
    /// (and a part's joints), the contacts' header and open effectors, the
    /// pins, the clips.
    fn lane_count(&self, doc: &Document, holds: &HoldLanes) -> usize {
        let body = match doc.active_clip().filter(|_| self.parts_open) {
            Some(c) => {
                let parts = crate::app::parts::parts_of(&c.motion.skeleton);
                Part::ALL.len() + self.part_open.map_or(0, |p| crate::app::parts::joints_of(&parts, p).len())
            }
            None => 0,
        };
        let effectors = if self.contacts_open { holds.effectors.len() } else { 0 };
        2 + body + 1 + effectors + usize::from(!doc.holds.pins.is_empty()) + doc.clips.len()
    }

    /// How tall the lanes' area is: every lane, up to as many as the open
    /// body parts and contacts need (then they scroll).
    fn lanes_height(&self, doc: &Document, holds: &HoldLanes) -> f32 {
        let cap = MAX_LANES_SHOWN + if self.parts_open { 4.0 } else { 0.0 } + if self.contacts_open { 4.0 } else { 0.0 };
        RULER_H + LANE_H * (self.lane_count(doc, holds) as f32).min(cap) + 4.0
    }

    /// The height the timeline panel asks for: the transport row and the
    /// lanes (a panel sized by its last frame would hide lanes just opened).
    pub fn wanted_height(&self, doc: &Document, holds: &HoldLanes, spacing: &egui::style::Spacing) -> f32 {
        spacing.interact_size.y + 2.0 * spacing.item_spacing.y + self.lanes_height(doc, holds) + 2.0 * 8.0
    }

    /// The ruler, the key and root lanes and a lane per clip.
    fn lanes_ui(&mut self, ui: &mut egui::Ui, doc: &Document, frames: usize, holds: &HoldLanes, out: &mut Vec<TimelineAction>) {
        let last = frames.saturating_sub(1);
        // Body-part lanes (and a part's joints) open under the pose keys.
        let parts = doc.active_clip().filter(|_| self.parts_open).map(|c| crate::app::parts::parts_of(&c.motion.skeleton));
        let mut body: Vec<(String, Lane)> = Vec::new();
        if let (Some(parts), Some(clip)) = (parts.as_ref(), doc.active_clip()) {
            for p in Part::ALL {
                let open = self.part_open == Some(p);
                body.push((format!("{} {}", if open { "-" } else { "+" }, p.label()), Lane::Part(p)));
                if open {
                    for j in crate::app::parts::joints_of(parts, p) {
                        body.push((format!("   {}", clip.motion.skeleton.joints[j].name), Lane::Joint(j)));
                    }
                }
            }
        }
        // The contacts' header lane, a lane per foot and hand when open, a pins lane when there are pins.
        let contacts0 = 2 + body.len();
        let effectors: &[(usize, String)] = if self.contacts_open { &holds.effectors } else { &[] };
        let pins_lane = contacts0 + 1 + effectors.len();
        let clip0 = pins_lane + usize::from(!doc.holds.pins.is_empty());
        let lanes = clip0 + doc.clips.len();
        let height = RULER_H + LANE_H * lanes as f32 + 4.0;
        let (rect, bg) = ui.allocate_exact_size(Vec2::new(ui.available_width(), height), Sense::click_and_drag());
        let painter = ui.painter_at(rect);
        painter.rect_filled(rect, 2.0, Color32::from_rgb(28, 30, 34));
        let x0 = rect.left() + LABEL_W;
        let width = (rect.right() - x0 - 8.0).max(10.0);
        let to_x = |f: f32| x0 + f / last.max(1) as f32 * width;
        let to_frame = |x: f32| (((x - x0) / width) * last.max(1) as f32).round().clamp(0.0, last as f32) as usize;
        // Ruler.
        let step = [1usize, 2, 5, 10, 20, 50, 100, 200, 500, 1000].into_iter().find(|s| (*s as f32) / last.max(1) as f32 * width >= 40.0).unwrap_or(2000);
        for f in (0..=last).step_by(step) {
            let x = to_x(f as f32);
            painter.line_segment([Pos2::new(x, rect.top()), Pos2::new(x, rect.top() + 6.0)], Stroke::new(1.0, Color32::GRAY));
            painter.text(Pos2::new(x + 2.0, rect.top() + 2.0), egui::Align2::LEFT_TOP, f.to_string(), egui::FontId::monospace(10.0), Color32::GRAY);
        }
        if let Some([a, b]) = doc.settings.play_range {
            let r = Rect::from_min_max(Pos2::new(to_x(a as f32), rect.top()), Pos2::new(to_x(b as f32), rect.top() + RULER_H));
            painter.rect_filled(r, 0.0, Color32::from_rgba_unmultiplied(90, 160, 90, 60));
        }
        let lane_rect = |i: usize| Rect::from_min_size(Pos2::new(rect.left(), rect.top() + RULER_H + LANE_H * i as f32), Vec2::new(rect.width(), LANE_H));
        let keys_label = format!("{} Pose keys", if self.parts_open { "-" } else { "+" });
        let hold_names = std::iter::once(format!("{} Contacts", if self.contacts_open { "-" } else { "+" }))
            .chain(effectors.iter().map(|e| format!("   {}", e.1)))
            .chain((!doc.holds.pins.is_empty()).then(|| "Pins".to_string()));
        let names: Vec<String> = [keys_label, "Root".to_string()]
            .into_iter()
            .chain(body.iter().map(|b| b.0.clone()))
            .chain(hold_names)
            .chain(doc.clips.iter().map(|c| c.name.clone()))
            .collect();
        let font = egui::FontId::proportional(12.0);
        for (i, name) in names.iter().enumerate() {
            let r = lane_rect(i);
            if i % 2 == 0 {
                painter.rect_filled(r, 0.0, Color32::from_rgb(33, 35, 40));
            }
            let shown = elide(ui, name, &font, LABEL_W - 10.0);
            painter.text(Pos2::new(r.left() + 6.0, r.center().y), egui::Align2::LEFT_CENTER, shown, font.clone(), Color32::LIGHT_GRAY);
        }
        // A lane's name opens its body parts (the pose keys) or joints (a part).
        let label_hit = |i: usize| Rect::from_min_size(lane_rect(i).min, Vec2::new(LABEL_W, LANE_H));
        let r = ui.interact(label_hit(0), ui.scope_id().with("parts toggle"), Sense::click()).on_hover_text("Show the keys of each body part");
        r.widget_info(|| egui::WidgetInfo::labeled(egui::Role::Button, true, "body part lanes"));
        if r.clicked() {
            self.parts_open = !self.parts_open;
        }
        for (i, (_, lane)) in body.iter().enumerate() {
            match lane {
                Lane::Part(p) => {
                    let r = ui.interact(label_hit(2 + i), ui.scope_id().with(("part lane", *p)), Sense::click()).on_hover_text("Show this part's joints");
                    r.widget_info(|| egui::WidgetInfo::labeled(egui::Role::Button, true, format!("lane {}", p.label())));
                    if r.clicked() {
                        self.part_open = if self.part_open == Some(*p) { None } else { Some(*p) };
                    }
                }
                Lane::Joint(j) => {
                    let name = doc.active_clip().and_then(|c| c.motion.skeleton.joints.get(*j)).map_or("?", |jt| jt.name.as_str());
                    let r = ui
                        .interact(label_hit(2 + i), ui.scope_id().with(("joint lane", *j)), Sense::hover())
                        .on_hover_text(format!("The keys that hold {name}"));
                    r.widget_info(|| egui::WidgetInfo::labeled(egui::Role::Label, true, format!("lane {name}")));
                }
            }
        }
        // Which keys hold each body lane: full keys all, a partial key those with its joints.
        if let Some(parts) = parts.as_ref() {
            for (i, (_, lane)) in body.iter().enumerate() {
                let joints: Vec<usize> = match lane {
                    Lane::Part(p) => crate::app::parts::joints_of(parts, *p),
                    Lane::Joint(j) => vec![*j],
                };
                let c = lane_rect(2 + i).center().y;
                for k in &doc.keys {
                    let holds = k.joints.as_ref().is_none_or(|js| js.iter().any(|j| joints.contains(j)));
                    if !holds {
                        continue;
                    }
                    let x = to_x(k.frame as f32);
                    let fill = if k.joints.is_some() { Color32::from_rgb(160, 200, 255) } else { Color32::from_gray(190) };
                    let pts = vec![Pos2::new(x, c - 5.0), Pos2::new(x + 5.0, c), Pos2::new(x, c + 5.0), Pos2::new(x - 5.0, c)];
                    painter.add(egui::Shape::convex_polygon(pts, fill, Stroke::new(1.0, Color32::BLACK)));
                }
            }
        }
        self.holds_lanes_ui(ui, &LaneGeometry { lane_rect: &lane_rect, to_x: &to_x, to_frame: &to_frame, x0 }, doc, frames, holds, (contacts0, pins_lane), out);
        self.clip_lanes_ui(ui, &LaneGeometry { lane_rect: &lane_rect, to_x: &to_x, to_frame: &to_frame, x0 }, doc, last, clip0, out);
        // A selection of two keys or more has a handle at each end: drag one
        // to scale the selection in time about the other end.
        let sel: Vec<usize> = self.selected.iter().copied().collect();
        if sel.len() >= 2 && self.drag_from.is_none() {
            let y = lane_rect(0).bottom() - 2.0;
            let (a, b) = (sel[0], sel[sel.len() - 1]);
            let at = |scaling: Option<(Edge, usize)>, e: Edge| match (scaling, e) {
                (Some((held, f)), e) if held == e => f,
                (_, Edge::Start) => a,
                (_, Edge::End) => b,
            };
            painter.line_segment(
                [Pos2::new(to_x(at(self.scaling, Edge::Start) as f32), y), Pos2::new(to_x(at(self.scaling, Edge::End) as f32), y)],
                Stroke::new(1.5, Color32::from_rgb(255, 200, 60)),
            );
            for (edge, dx, name) in [(Edge::Start, -11.0, "scale selection start"), (Edge::End, 11.0, "scale selection end")] {
                let x = to_x(at(self.scaling, edge) as f32) + dx;
                let hit = Rect::from_center_size(Pos2::new(x, lane_rect(0).center().y), Vec2::new(8.0, LANE_H - 4.0));
                painter.rect_filled(hit.shrink2(Vec2::new(1.5, 2.0)), 1.0, Color32::from_rgb(255, 200, 60));
                let resp = ui.interact(hit, ui.scope_id().with(("scale", name)), Sense::drag()).on_hover_cursor(egui::CursorIcon::ResizeHorizontal);
                resp.widget_info(|| egui::WidgetInfo::labeled(egui::Role::Button, true, name));
                if let Some(p) = resp.interact_pointer_pos().filter(|_| resp.dragged()) {
                    self.scaling = Some((edge, to_frame(p.x - dx)));
                }
                if resp.drag_stopped()
                    && let Some((e, f)) = self.scaling.take()
                {
                    let moves = scaled_frames(&sel, e, f);
                    if moves.iter().any(|m| m.0 != m.1) {
                        out.push(TimelineAction::RetimeKeys(moves));
                    }
                }
            }
        }
        let scaled = self.scaling.map(|(e, f)| scaled_frames(&sel, e, f));
        // Keys: diamonds in the pose lane, squares in the root lane.
        let shift = ui.input(|i| i.modifiers.shift);
        let mut any_key_clicked = false;
        for k in &doc.keys {
            let selected = self.selected.contains(&k.frame);
            let shown = if selected && self.drag_from.is_some() {
                (k.frame as i64 + self.drag_delta).clamp(0, last as i64) as f32
            } else if let (true, Some(m)) = (selected, scaled.as_ref()) {
                m.iter().find(|p| p.0 == k.frame).map_or(k.frame, |p| p.1).min(last) as f32
            } else {
                k.frame as f32
            };
            let x = to_x(shown);
            let c = lane_rect(0).center().y;
            let fill = if selected {
                Color32::from_rgb(255, 200, 60)
            } else if k.joints.is_some() {
                Color32::from_rgb(160, 200, 255)
            } else {
                Color32::from_rgb(230, 230, 230)
            };
            let pts = vec![Pos2::new(x, c - 7.0), Pos2::new(x + 7.0, c), Pos2::new(x, c + 7.0), Pos2::new(x - 7.0, c)];
            painter.add(egui::Shape::convex_polygon(pts, fill, Stroke::new(1.0, Color32::BLACK)));
            if k.root {
                let rc = lane_rect(1).center().y;
                painter.rect_filled(Rect::from_center_size(Pos2::new(x, rc), Vec2::splat(9.0)), 1.0, Color32::from_rgb(240, 190, 70));
            }
            let hit = Rect::from_center_size(Pos2::new(x, c), Vec2::splat(16.0));
            let resp = ui.interact(hit, ui.scope_id().with(("key", k.frame)), Sense::click_and_drag());
            let frame = k.frame;
            resp.widget_info(|| egui::WidgetInfo::labeled(egui::Role::Button, true, format!("key {frame}")));
            let root_hit = ui.interact(
                Rect::from_center_size(Pos2::new(x, lane_rect(1).center().y), Vec2::splat(14.0)),
                ui.scope_id().with(("root", k.frame)),
                Sense::click(),
            );
            if root_hit.clicked() {
                out.push(TimelineAction::ToggleRoot(k.frame));
            }
            if resp.clicked() {
                any_key_clicked = true;
                if shift {
                    if !self.selected.remove(&k.frame) {
                        self.selected.insert(k.frame);
                    }
                } else {
                    self.selected = [k.frame].into();
                    out.push(TimelineAction::Seek(k.frame));
                }
            }
            if resp.drag_started() {
                if !selected {
                    if !shift {
                        self.selected.clear();
                    }
                    self.selected.insert(k.frame);
                }
                self.drag_from = resp.interact_pointer_pos().map(|p| p.x);
                self.drag_delta = 0;
            }
            if resp.dragged()
                && let (Some(from), Some(p)) = (self.drag_from, resp.interact_pointer_pos())
            {
                self.drag_delta = ((p.x - from) / width * last.max(1) as f32).round() as i64;
            }
            if resp.drag_stopped() {
                if self.drag_delta != 0 {
                    out.push(TimelineAction::MoveKeys { frames: self.selected.iter().copied().collect(), delta: self.drag_delta });
                    self.selected = self.selected.iter().map(|f| (*f as i64 + self.drag_delta).clamp(0, last as i64) as usize).collect();
                }
                self.drag_from = None;
                self.drag_delta = 0;
            }
        }
        // Background: click seeks, drag on the ruler scrubs, drag in lanes box-selects.
        if let Some(p) = bg.interact_pointer_pos() {
            let on_ruler = p.y < rect.top() + RULER_H + LANE_H * 0.0 + 2.0 || bg.dragged() && self.box_from.is_none() && p.y < rect.top() + RULER_H;
            if bg.drag_started() && !on_ruler {
                self.box_from = Some(p);
            }
            if (bg.clicked() || bg.dragged() && self.box_from.is_none()) && p.x >= x0 && !any_key_clicked {
                out.push(TimelineAction::Seek(to_frame(p.x)));
                if bg.clicked() && !shift {
                    self.selected.clear();
                }
            }
            if let Some(a) = self.box_from {
                let sel = Rect::from_two_pos(a, p);
                painter.rect_stroke(sel, 0.0, Stroke::new(1.0, Color32::from_rgb(255, 200, 60)), egui::StrokeKind::Inside);
                if bg.drag_stopped() {
                    if !shift {
                        self.selected.clear();
                    }
                    for k in &doc.keys {
                        if sel.x_range().contains(to_x(k.frame as f32)) {
                            self.selected.insert(k.frame);
                        }
                    }
                    self.box_from = None;
                }
            }
        }
        if !bg.dragged() {
            self.box_from = None;
        }
        let x = to_x(self.frame as f32);
        painter.line_segment([Pos2::new(x, rect.top()), Pos2::new(x, rect.bottom())], Stroke::new(2.0, Color32::from_rgb(230, 70, 60)));
    }
}

/// `text` cut to `width` points with an ellipsis (empty when not even
/// that fits).
fn elide(ui: &egui::Ui, text: &str, font: &egui::FontId, width: f32) -> String {
    let fits = |t: &str| ui.ctx().fonts_mut(|f| f.layout_no_wrap(t.to_string(), font.clone(), Color32::WHITE).size().x) <= width;
    if fits(text) {
        return text.to_string();
    }
    let chars: Vec<char> = text.chars().collect();
    (1..chars.len()).rev().map(|n| chars[..n].iter().collect::<String>() + "…").find(|t| fits(t)).unwrap_or_default()
}

/// The playhead as the user counts it: frames at the playback rate (the
/// ruler itself runs over the clip's own frames) and seconds.
pub fn counter_text(frame: usize, last: usize, clip_fps: f32, rate: f32) -> String {
    let at = |f: usize| ((f as f32 / clip_fps) * rate).round() as usize;
    format!("frame {} / {} at {rate} fps · {:.2} s", at(frame), at(last), frame as f32 / clip_fps)
}

#[cfg(test)]
mod tests {
    use super::counter_text;

    #[test]
    fn the_counter_counts_at_the_playback_rate() {
        assert_eq!(counter_text(30, 206, 30.0, 30.0), "frame 30 / 206 at 30 fps · 1.00 s");
        assert_eq!(counter_text(30, 206, 30.0, 120.0), "frame 120 / 824 at 120 fps · 1.00 s");
        assert_eq!(counter_text(45, 90, 30.0, 24.0), "frame 36 / 72 at 24 fps · 1.50 s");
    }
}
