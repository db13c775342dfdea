//! The timeline's clip lanes: a bar per clip of the project over its
//! duration, named in full on hover; a click makes it the edited clip, its
//! menu renames or removes it.

use egui::{Color32, Pos2, Rect, Sense};

use super::holds_lanes::LaneGeometry;
use super::{Timeline, TimelineAction, elide};
use crate::app::document::Document;

impl Timeline {
    /// Lanes `first..` for the clips, `last` the ruler's last frame.
    pub(super) fn clip_lanes_ui(&mut self, ui: &mut egui::Ui, g: &LaneGeometry, doc: &Document, last: usize, first: usize, out: &mut Vec<TimelineAction>) {
        let painter = ui.painter().clone();
        let font = egui::FontId::proportional(12.0);
        let fps = doc.active_clip().map_or(30.0, |c| c.motion.fps);
        for (ci, clip) in doc.clips.iter().enumerate() {
            let r = (g.lane_rect)(first + ci);
            let len = clip.motion.frames() as f32 / clip.motion.fps * fps;
            let bar = Rect::from_min_max(
                Pos2::new((g.to_x)(0.0), r.top() + 4.0),
                Pos2::new((g.to_x)(len.min(last as f32)).max((g.to_x)(0.0) + 4.0), r.bottom() - 4.0),
            );
            let color = if ci == doc.active { Color32::from_rgb(70, 110, 170) } else { Color32::from_rgb(60, 64, 72) };
            painter.rect_filled(bar, 3.0, color);
            // The whole name in its bar where it fits, always on hover.
            let inside = elide(ui, &clip.name, &font, bar.width() - 8.0);
            if !inside.is_empty() {
                painter.text(Pos2::new(bar.left() + 4.0, bar.center().y), egui::Align2::LEFT_CENTER, inside, font.clone(), Color32::from_gray(235));
            }
            let resp = ui.interact(r, ui.scope_id().with(("clip lane", ci)), Sense::click());
            let from = clip.source.as_ref().map(|p| format!("\n{}", p.display())).unwrap_or_default();
            let resp = resp.on_hover_text(format!(
                "{} — {} frames at {} fps{from}\nclick: edit this clip · right-click: rename or remove",
                clip.name,
                clip.motion.frames(),
                clip.motion.fps
            ));
            resp.widget_info(|| egui::WidgetInfo::labeled(egui::Role::Button, true, format!("clip {}", clip.name)));
            if resp.clicked() && ci != doc.active {
                out.push(TimelineAction::ActivateClip(ci));
            }
            if resp.secondary_clicked() {
                self.rename = clip.name.clone();
            }
            resp.context_menu(|ui| {
                let field = ui.horizontal(|ui| {
                    let l = ui.label("Name");
                    ui.text_edit_singleline(&mut self.rename).labelled_by(l.id)
                });
                let enter = field.inner.lost_focus() && ui.input(|i| i.key_pressed(egui::Key::Enter));
                if ui.button("Rename").clicked() || enter {
                    out.push(TimelineAction::RenameClip(ci, self.rename.clone()));
                    ui.close();
                }
                if ui.button("Remove clip").on_hover_text("The clip, its keys and takes leave the project (undo brings them back)").clicked() {
                    out.push(TimelineAction::RemoveClip(ci));
                    ui.close();
                }
            });
        }
    }
}
