//! Latent panel: clip A and B, α_l / α_g blend sliders, z swap, random
//! samples, and the K alternative in-betweens as small previews to pick.

use std::sync::Arc;

use egui::{Color32, Pos2, Rect, Sense, Stroke, Vec2};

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
    /// Show take `i` of the active clip.
    PickTake(usize),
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

/// A side-view stick figure at a quarter, half and three quarters of the
/// motion, for alternative previews.
/// An alternative as three poses side by side, its rank written under them.
fn thumbnail(ui: &mut egui::Ui, m: &Motion, selected: bool, caption: &str) -> egui::Response {
    let (rect, resp) = ui.allocate_exact_size(Vec2::new(72.0, 110.0), Sense::click());
    let painter = ui.painter_at(rect);
    painter.rect_filled(rect, 4.0, if selected { Color32::from_rgb(60, 70, 90) } else { Color32::from_rgb(32, 34, 40) });
    let figures = Rect::from_min_max(rect.min, Pos2::new(rect.max.x, rect.max.y - 14.0));
    painter.text(
        Pos2::new(rect.center().x, rect.bottom() - 3.0),
        egui::Align2::CENTER_BOTTOM,
        caption,
        egui::FontId::proportional(11.0),
        Color32::from_gray(215),
    );
    let n = m.frames();
    if n > 0 {
        let frames = [n / 4, n / 2, 3 * n / 4];
        for (k, pts) in thumbnail_figures(&m.fk(), &frames, figures.shrink(6.0)).iter().enumerate() {
            let alpha = [90, 160, 255][k];
            for (j, joint) in m.skeleton.joints.iter().enumerate() {
                if let Some(q) = joint.parent {
                    painter.line_segment([pts[q], pts[j]], Stroke::new(1.5, Color32::from_rgba_unmultiplied(230, 140, 60, alpha)));
                }
            }
        }
    }
    if selected {
        painter.rect_stroke(rect, 4.0, Stroke::new(1.5, Color32::from_rgb(255, 200, 60)), egui::StrokeKind::Inside);
    }
    resp
}

/// Screen points of each frame's joints (world positions `w`), side view
/// (x across, up the y axis), each figure centred on its own joints so a
/// motion that travels still shows the whole figure, all figures scaled
/// together (aspect kept) to fill `rect` and centred in it.
fn thumbnail_figures(w: &crate::motion::skeleton::WorldPose, frames: &[usize], rect: egui::Rect) -> Vec<Vec<Pos2>> {
    let figs: Vec<Vec<glam::Vec2>> = frames
        .iter()
        .map(|&f| {
            let p = w.frame_positions(f.min(w.frames().saturating_sub(1)));
            let cx = p.iter().map(|v| v.x).sum::<f32>() / p.len().max(1) as f32;
            p.iter().map(|v| glam::Vec2::new(v.x - cx, v.y)).collect()
        })
        .collect();
    let (mut lo, mut hi) = (glam::Vec2::splat(f32::INFINITY), glam::Vec2::splat(f32::NEG_INFINITY));
    for v in figs.iter().flatten() {
        lo = lo.min(*v);
        hi = hi.max(*v);
    }
    if !lo.is_finite() || !hi.is_finite() {
        return figs.iter().map(|f| vec![rect.center(); f.len()]).collect();
    }
    let size = (hi - lo).max(glam::Vec2::splat(1e-6));
    let scale = (rect.width() / size.x).min(rect.height() / size.y);
    let mid = (lo + hi) * 0.5;
    figs.iter().map(|f| f.iter().map(|v| Pos2::new(rect.center().x + (v.x - mid.x) * scale, rect.center().y - (v.y - mid.y) * scale)).collect()).collect()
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
        if !doc.takes.is_empty() {
            ui.separator();
            ui.label("Takes of this clip (newest last) — click to show");
            ui.horizontal_wrapped(|ui| {
                for (i, t) in doc.takes.iter().enumerate() {
                    let shown = doc
                        .result
                        .as_ref()
                        .is_some_and(|r| Arc::ptr_eq(&r.motion, &t.motion) || r.alternatives.first().is_some_and(|a| Arc::ptr_eq(a, &t.motion)));
                    if ui.selectable_label(shown, format!("{} {}", i + 1, t.kind)).on_hover_text(format!("{} frames", t.motion.frames())).clicked() {
                        out.push(LatentAction::PickTake(i));
                    }
                }
            });
        }
        if let Some(r) = &doc.result
            && ui.button(format!("Duplicate the {} take as a clip", r.kind)).clicked()
        {
            out.push(LatentAction::KeepResultAsClip);
        }
        if let Some(r) = doc.result.as_ref().filter(|r| r.alternatives.len() > 1) {
            ui.separator();
            ui.label(format!("{} in-betweens, best fit first — click to pick", r.alternatives.len()));
            ui.horizontal_wrapped(|ui| {
                let best = &r.alternatives[0];
                for (i, alt) in r.alternatives.iter().enumerate() {
                    let apart = apart_cm(best, alt);
                    let caption = if i == 0 { "1 · best".to_string() } else { format!("{} · {apart:.0} cm off", i + 1) };
                    let how = if i == 0 { "the best fit".to_string() } else { format!("its joints are {apart:.1} cm from the best answer's on average") };
                    let resp = thumbnail(ui, alt, Arc::ptr_eq(alt, &r.motion), &caption).on_hover_text(format!(
                        "alternative {} of {}, ranked by how well it fits the keys and the prior: {how}",
                        i + 1,
                        r.alternatives.len()
                    ));
                    if resp.clicked() {
                        out.push(LatentAction::PickAlternative(i));
                    }
                }
            });
        }
        out
    }
}

/// How far an alternative is from the best answer: the mean distance of
/// their joints (cm) over up to 48 frames spread over the motion.
pub fn apart_cm(best: &Motion, alt: &Motion) -> f32 {
    let n = best.frames().min(alt.frames());
    if n == 0 || best.joints() != alt.joints() {
        return 0.0;
    }
    let k = n.min(48);
    let frames: Vec<usize> = (0..k).map(|i| if k == 1 { 0 } else { i * (n - 1) / (k - 1) }).collect();
    let sum: f32 =
        frames.iter().map(|&f| best.frame_world_positions(f).iter().zip(alt.frame_world_positions(f)).map(|(a, b)| a.distance(b)).sum::<f32>()).sum();
    sum / (frames.len() * best.joints()) as f32 * crate::motion::units::units_to_cm(best)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_alternative_is_scored_by_how_far_its_joints_are_from_the_best() {
        let best = crate::app::parts::tests_rig(100);
        assert_eq!(apart_cm(&best, &best), 0.0);
        let mut moved = best.clone();
        let cm = 1.0 / crate::motion::units::units_to_cm(&best);
        let n = moved.joints();
        for f in 0..100 {
            moved.translations[f * n] += glam::Vec3::X * 10.0 * cm;
        }
        assert!((apart_cm(&best, &moved) - 10.0).abs() < 1e-3, "{}", apart_cm(&best, &moved));
    }

    #[test]
    fn thumbnails_frame_the_whole_figure_of_a_travelling_motion() {
        // A 22-joint chain walking 6 units along x in 120 frames (taller than wide, 1.7 units high).
        let mut m = crate::eval::bench::synthetic_clip(120, 22);
        let nj = m.joints();
        for f in 0..m.frames() {
            m.translations[f * nj].x = f as f32 * 0.05;
        }
        let w = m.fk();
        let rect = egui::Rect::from_min_size(Pos2::new(10.0, 20.0), Vec2::new(60.0, 84.0));
        let figs = thumbnail_figures(&w, &[30, 60, 90], rect);
        let all: Vec<Pos2> = figs.iter().flatten().copied().collect();
        assert!(all.iter().all(|p| rect.expand(1e-3).contains(*p)), "a point outside the frame");
        let (lo, hi) = all.iter().fold((Pos2::new(f32::MAX, f32::MAX), Pos2::new(f32::MIN, f32::MIN)), |(a, b), p| (a.min(*p), b.max(*p)));
        // The figures fill the frame along one side and are centred along the other.
        let fill = ((hi.x - lo.x) / rect.width()).max((hi.y - lo.y) / rect.height());
        assert!(fill > 0.99, "figures fill {fill:.2} of the frame");
        assert!(((lo.x + hi.x) * 0.5 - rect.center().x).abs() < 0.5 && ((lo.y + hi.y) * 0.5 - rect.center().y).abs() < 0.5);
        // Each figure stays near the middle however far the motion has travelled.
        for f in &figs {
            let cx = f.iter().map(|p| p.x).sum::<f32>() / f.len() as f32;
            assert!((cx - rect.center().x).abs() < rect.width() * 0.3, "figure centred at {cx}");
        }
    }
}
