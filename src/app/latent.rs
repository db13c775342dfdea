//! Latent panel: clip A and B, α_l / α_g blend sliders, z swap, random
//! samples, and the K alternative in-betweens as small previews to pick.

use std::sync::Arc;

use egui::{Color32, Pos2, Sense, Stroke, Vec2};

use super::document::{Document, LatentSettings};
use crate::motion::Motion;

#[derive(Clone, Debug, PartialEq)]
pub enum LatentAction {
    /// Settings changed while dragging (preview; no undo step yet).
    Blend(LatentSettings),
    /// A slider was released or a clip picked: one undo step.
    BlendCommitted(LatentSettings),
    Swap,
    Sample(u64),
    PickAlternative(usize),
    /// Clip in-betweening: A, then `gap` frames for the prior to fill, then B.
    JoinClips(usize),
    KeepResultAsClip,
}

pub struct LatentPanel {
    pub join_gap: usize,
}

impl Default for LatentPanel {
    fn default() -> Self {
        LatentPanel { join_gap: 20 }
    }
}

/// A side-view stick figure of the middle frame, for alternative previews.
fn thumbnail(ui: &mut egui::Ui, m: &Motion, selected: bool) -> egui::Response {
    let (rect, resp) = ui.allocate_exact_size(Vec2::new(72.0, 96.0), Sense::click());
    let painter = ui.painter_at(rect);
    painter.rect_filled(rect, 4.0, if selected { Color32::from_rgb(60, 70, 90) } else { Color32::from_rgb(32, 34, 40) });
    if m.frames() > 0 {
        let w = m.fk();
        let n = m.frames();
        let (lo, hi) = crate::render::figure::bounds(&w, 0..n);
        let span = (hi - lo).max_element().max(1e-3);
        for (k, f) in [n / 4, n / 2, 3 * n / 4].into_iter().enumerate() {
            let p = w.frame_positions(f);
            let to = |v: glam::Vec3| {
                Pos2::new(rect.left() + 6.0 + (v.x - lo.x) / span * (rect.width() - 12.0), rect.bottom() - 6.0 - (v.y - lo.y) / span * (rect.height() - 12.0))
            };
            let alpha = [90, 160, 255][k];
            for (j, joint) in m.skeleton.joints.iter().enumerate() {
                if let Some(q) = joint.parent {
                    painter.line_segment([to(p[q]), to(p[j])], Stroke::new(1.5, Color32::from_rgba_unmultiplied(230, 140, 60, alpha)));
                }
            }
        }
    }
    if selected {
        painter.rect_stroke(rect, 4.0, Stroke::new(1.5, Color32::from_rgb(255, 200, 60)), egui::StrokeKind::Inside);
    }
    resp
}

impl LatentPanel {
    pub fn ui(&mut self, ui: &mut egui::Ui, doc: &Document) -> Vec<LatentAction> {
        let mut out = Vec::new();
        let mut s = doc.latent.clone();
        if doc.clips.is_empty() {
            ui.label("Load clips to blend and swap their codes.");
        }
        let names: Vec<&str> = doc.clips.iter().map(|c| c.name.as_str()).collect();
        let mut picked = false;
        for (label, idx) in [("Clip A", &mut s.a), ("Clip B", &mut s.b)] {
            egui::ComboBox::from_label(label).selected_text(names.get(*idx).copied().unwrap_or("-")).show_ui(ui, |ui| {
                for (i, n) in names.iter().enumerate() {
                    picked |= ui.selectable_value(idx, i, *n).changed();
                }
            });
        }
        let mut dragging = false;
        let mut released = false;
        for (label, v, tip) in [
            ("α_l", &mut s.alpha_l, "Blend of the local motion code z_l (0 = A, 1 = B)"),
            ("α_g", &mut s.alpha_g, "Blend of the root orientation code z_g (0 = A, 1 = B)"),
        ] {
            let r = ui.add(egui::Slider::new(v, 0.0..=1.0).text(label)).on_hover_text(tip);
            dragging |= r.changed();
            released |= r.drag_stopped() || (r.changed() && !r.dragged());
        }
        if !doc.clips.is_empty() {
            if picked || released {
                out.push(LatentAction::BlendCommitted(s.clone()));
            } else if dragging {
                out.push(LatentAction::Blend(s.clone()));
            }
        }
        ui.horizontal(|ui| {
            if ui.add_enabled(!doc.clips.is_empty(), egui::Button::new("Swap: z_l of A + z_g of B")).clicked() {
                out.push(LatentAction::Swap);
            }
        });
        ui.horizontal(|ui| {
            let mut seed = doc.latent.seed;
            let l = ui.label("Seed");
            ui.add(egui::DragValue::new(&mut seed)).labelled_by(l.id);
            if ui.button("Sample a motion").on_hover_text("Codes drawn where real motions' codes lie (the fitted latent distribution)").clicked() {
                out.push(LatentAction::Sample(seed));
            }
        });
        ui.separator();
        ui.horizontal(|ui| {
            let l = ui.label("Clip in-between: gap");
            ui.add(egui::DragValue::new(&mut self.join_gap).range(5..=60).suffix(" frames")).labelled_by(l.id);
            if ui
                .add_enabled(!doc.clips.is_empty(), egui::Button::new("Join A then B"))
                .on_hover_text("A new clip: A, the gap filled by the prior, then B placed where A leaves off")
                .clicked()
            {
                out.push(LatentAction::JoinClips(self.join_gap));
            }
        });
        if let Some(r) = &doc.result
            && ui.button(format!("Keep the {} result as a clip", r.kind)).clicked()
        {
            out.push(LatentAction::KeepResultAsClip);
        }
        if let Some(r) = doc.result.as_ref().filter(|r| r.alternatives.len() > 1) {
            ui.separator();
            ui.label(format!("{} in-betweens, best energy first — click to pick", r.alternatives.len()));
            ui.horizontal_wrapped(|ui| {
                for (i, alt) in r.alternatives.iter().enumerate() {
                    let resp = thumbnail(ui, alt, Arc::ptr_eq(alt, &r.motion)).on_hover_text(format!("alternative {}", i + 1));
                    if resp.clicked() {
                        out.push(LatentAction::PickAlternative(i));
                    }
                }
            });
        }
        out
    }
}
