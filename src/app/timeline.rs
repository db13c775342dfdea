//! The timeline: transport, a frame ruler with a playhead, and keyframe
//! lanes (pose keys, root constraints, one lane per clip). It only reports
//! what the user did; the studio applies it to the document.

use std::collections::BTreeSet;

use egui::{Color32, Pos2, Rect, Sense, Stroke, Vec2};

use super::document::{Document, RATES};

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
    /// Toggle the root constraint of the key at this frame.
    ToggleRoot(usize),
}

#[derive(Default)]
pub struct Timeline {
    pub frame: usize,
    pub playing: bool,
    pub selected: BTreeSet<usize>,
    drag_from: Option<f32>,
    drag_delta: i64,
    box_from: Option<Pos2>,
}

const LANE_H: f32 = 22.0;
const RULER_H: f32 = 18.0;
const LABEL_W: f32 = 96.0;

impl Timeline {
    pub fn ui(&mut self, ui: &mut egui::Ui, doc: &Document, frames: usize) -> Vec<TimelineAction> {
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
            let can_delete = !self.selected.is_empty();
            if ui.add_enabled(can_delete, egui::Button::new("Delete keys")).on_hover_text("Delete selected keys (X / Delete)").clicked() {
                out.push(TimelineAction::DeleteKeys(self.selected.iter().copied().collect()));
            }
        });
        let lanes = 2 + doc.clips.len();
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
        let lane_rect = |i: usize| Rect::from_min_size(Pos2::new(rect.left(), rect.top() + RULER_H + LANE_H * i as f32), Vec2::new(rect.width(), LANE_H));
        let names: Vec<String> =
            ["Pose keys".to_string(), "Root".to_string()].into_iter().chain(doc.clips.iter().map(|c| format!("Clip: {}", c.name))).collect();
        for (i, name) in names.iter().enumerate() {
            let r = lane_rect(i);
            if i % 2 == 0 {
                painter.rect_filled(r, 0.0, Color32::from_rgb(33, 35, 40));
            }
            painter.text(Pos2::new(r.left() + 6.0, r.center().y), egui::Align2::LEFT_CENTER, name, egui::FontId::proportional(12.0), Color32::LIGHT_GRAY);
        }
        // Clip lanes: a bar per clip over its duration (at the active clip's rate).
        let fps = doc.active_clip().map_or(30.0, |c| c.motion.fps);
        for (ci, clip) in doc.clips.iter().enumerate() {
            let r = lane_rect(2 + ci);
            let len = clip.motion.frames() as f32 / clip.motion.fps * fps;
            let bar = Rect::from_min_max(Pos2::new(to_x(0.0), r.top() + 4.0), Pos2::new(to_x(len.min(last as f32)).max(to_x(0.0) + 4.0), r.bottom() - 4.0));
            let color = if ci == doc.active { Color32::from_rgb(70, 110, 170) } else { Color32::from_rgb(60, 64, 72) };
            painter.rect_filled(bar, 3.0, color);
            let resp = ui.interact(r, ui.scope_id().with(("clip lane", ci)), Sense::click());
            if resp.clicked() && ci != doc.active {
                out.push(TimelineAction::ActivateClip(ci));
            }
        }
        // Keys: diamonds in the pose lane, squares in the root lane.
        let shift = ui.input(|i| i.modifiers.shift);
        let mut any_key_clicked = false;
        for k in &doc.keys {
            let selected = self.selected.contains(&k.frame);
            let shown = if selected && self.drag_from.is_some() { (k.frame as i64 + self.drag_delta).clamp(0, last as i64) as f32 } else { k.frame as f32 };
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
        out
    }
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
