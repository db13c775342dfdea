//! The timeline's contact and pin lanes: the contacts' header lane (a
//! click opens a lane per foot and hand), each effector's contacts — the
//! detected ones until the user edits any — with handles to resize them and
//! a menu to split, delete or add, and the pins lane.

use egui::{Color32, Pos2, Rect, Sense, Vec2};

use super::{Edge, LABEL_W, LANE_H, Timeline, TimelineAction, elide};
use crate::app::document::Document;
use crate::app::holds::{self, HoldLanes, Span};

/// Where the lanes are, for the lanes drawn outside `lanes_ui` (holds, clips).
pub(super) struct LaneGeometry<'a> {
    pub lane_rect: &'a dyn Fn(usize) -> Rect,
    pub to_x: &'a dyn Fn(f32) -> f32,
    pub to_frame: &'a dyn Fn(f32) -> usize,
    /// Where the frames start (right of the labels).
    pub x0: f32,
}

const CONTACT_COLOR: Color32 = Color32::from_rgb(90, 190, 120);
const PIN_COLOR: Color32 = Color32::from_rgb(220, 120, 200);

impl Timeline {
    /// The contacts' header lane (a click opens a lane per effector), the
    /// effectors' lanes with their contacts — the detected ones until the
    /// user edits any, then theirs — and the pins lane.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn holds_lanes_ui(
        &mut self,
        ui: &mut egui::Ui,
        g: &LaneGeometry,
        doc: &Document,
        frames: usize,
        holds: &HoldLanes,
        (header, pins_lane): (usize, usize),
        out: &mut Vec<TimelineAction>,
    ) {
        let painter = ui.painter().clone();
        let label_hit = Rect::from_min_size((g.lane_rect)(header).min, Vec2::new(LABEL_W, LANE_H));
        let r = ui.interact(label_hit, ui.scope_id().with("contacts toggle"), Sense::click()).on_hover_text("Show a contact lane per foot and hand");
        r.widget_info(|| egui::WidgetInfo::labeled(egui::Role::Button, true, "contact lanes"));
        if r.clicked() {
            self.contacts_open = !self.contacts_open;
        }
        let edited = doc.holds.contacts.is_some();
        let current: Vec<Span> = doc.holds.contacts.clone().unwrap_or_else(|| holds.detected.clone());
        let fill = if edited { CONTACT_COLOR } else { CONTACT_COLOR.gamma_multiply(0.55) };
        let last = frames.saturating_sub(1);
        // Closed: every effector's contacts in a thin row of the header lane.
        if !self.contacts_open {
            let r = (g.lane_rect)(header);
            let rows = holds.effectors.len().max(1) as f32;
            for (k, (joint, _)) in holds.effectors.iter().enumerate() {
                let top = r.top() + 3.0 + (LANE_H - 6.0) * k as f32 / rows;
                for c in current.iter().filter(|c| c.joint == *joint) {
                    let bar = Rect::from_min_max(
                        Pos2::new((g.to_x)(c.from as f32), top),
                        Pos2::new((g.to_x)(c.to as f32).max((g.to_x)(c.from as f32) + 2.0), top + (LANE_H - 6.0) / rows - 1.0),
                    );
                    painter.rect_filled(bar, 1.0, fill);
                }
            }
        }
        let whose = if edited { "yours" } else { "detected" };
        for (li, (joint, label)) in holds.effectors.iter().enumerate().filter(|_| self.contacts_open) {
            let r = (g.lane_rect)(header + 1 + li);
            let lane = ui.interact(Rect::from_min_max(Pos2::new(g.x0, r.top()), r.max), ui.scope_id().with(("contact lane", *joint)), Sense::click());
            let lane = lane.on_hover_text(format!("{label}: its contacts ({whose})\ndouble-click: add one · right-click: more"));
            lane.widget_info(|| egui::WidgetInfo::labeled(egui::Role::Button, true, format!("contacts {label}")));
            if let Some(p) = lane.interact_pointer_pos().filter(|_| lane.secondary_clicked() || lane.double_clicked()) {
                self.menu_frame = (g.to_frame)(p.x);
            }
            if lane.double_clicked() {
                out.push(TimelineAction::SetContacts(Some(holds::add(&current, *joint, self.menu_frame, frames))));
            }
            lane.context_menu(|ui| {
                if ui.button(format!("Add a contact at frame {}", self.menu_frame)).clicked() {
                    out.push(TimelineAction::SetContacts(Some(holds::add(&current, *joint, self.menu_frame, frames))));
                    ui.close();
                }
                if edited && ui.button("Use the detected contacts").on_hover_text("Forget your contacts: the cleanup finds them on every result").clicked() {
                    out.push(TimelineAction::SetContacts(None));
                    ui.close();
                }
            });
            for (i, c) in current.iter().enumerate().filter(|(_, c)| c.joint == *joint) {
                let (from, to) = match self.contact_drag {
                    Some((k, Edge::Start, f)) if k == i => (f.min(c.to), c.to),
                    Some((k, Edge::End, f)) if k == i => (c.from, f.max(c.from)),
                    _ => (c.from, c.to),
                };
                let bar = Rect::from_min_max(
                    Pos2::new((g.to_x)(from as f32), r.top() + 5.0),
                    Pos2::new((g.to_x)(to as f32).max((g.to_x)(from as f32) + 3.0), r.bottom() - 5.0),
                );
                painter.rect_filled(bar, 2.0, fill);
                let name = format!("contact {label} {}–{}", c.from, c.to);
                let body = ui.interact(bar, ui.scope_id().with(("contact", i)), Sense::click());
                let body = body
                    .on_hover_text(format!("{label} planted over frames {}–{} ({whose})\ndrag an end to move it · right-click: split or delete", c.from, c.to));
                body.widget_info(|| egui::WidgetInfo::labeled(egui::Role::Button, true, name.clone()));
                let playhead = self.frame;
                body.context_menu(|ui| {
                    if playhead > c.from && playhead <= c.to && ui.button(format!("Split at frame {playhead}")).clicked() {
                        out.push(TimelineAction::SetContacts(Some(holds::split(&current, i, playhead))));
                        ui.close();
                    }
                    if ui.button("Delete contact").clicked() {
                        let mut v = current.clone();
                        v.remove(i);
                        out.push(TimelineAction::SetContacts(Some(v)));
                        ui.close();
                    }
                    if edited && ui.button("Use the detected contacts").on_hover_text("Forget your contacts: the cleanup finds them on every result").clicked()
                    {
                        out.push(TimelineAction::SetContacts(None));
                        ui.close();
                    }
                });
                for (edge, x, end) in [(Edge::Start, bar.left(), "start"), (Edge::End, bar.right(), "end")] {
                    let hit = Rect::from_center_size(Pos2::new(x, r.center().y), Vec2::new(8.0, LANE_H - 6.0));
                    let e = ui.interact(hit, ui.scope_id().with(("contact edge", i, end)), Sense::drag()).on_hover_cursor(egui::CursorIcon::ResizeHorizontal);
                    e.widget_info(|| egui::WidgetInfo::labeled(egui::Role::Button, true, format!("{name} {end}")));
                    if let Some(p) = e.interact_pointer_pos().filter(|_| e.dragged()) {
                        self.contact_drag = Some((i, edge, (g.to_frame)(p.x).min(last)));
                    }
                    if e.drag_stopped()
                        && let Some((k, held, f)) = self.contact_drag.take()
                        && k == i
                    {
                        let (a, b) = if held == Edge::Start { (f.min(c.to), c.to) } else { (c.from, f.max(c.from)) };
                        if (a, b) != (c.from, c.to) {
                            out.push(TimelineAction::SetContacts(Some(holds::resize(&current, i, a, b, frames))));
                        }
                    }
                }
            }
        }
        // Pins: a bar per pin, named by its joint.
        let Some(clip) = doc.active_clip().filter(|_| !doc.holds.pins.is_empty()) else { return };
        let r = (g.lane_rect)(pins_lane);
        for (i, p) in doc.holds.pins.iter().enumerate() {
            let s = &p.span;
            let bar = Rect::from_min_max(
                Pos2::new((g.to_x)(s.from as f32), r.top() + 4.0),
                Pos2::new((g.to_x)(s.to as f32).max((g.to_x)(s.from as f32) + 3.0), r.bottom() - 4.0),
            );
            painter.rect_filled(bar, 2.0, PIN_COLOR);
            let joint = clip.motion.skeleton.joints.get(s.joint).map_or("?", |j| j.name.as_str());
            let font = egui::FontId::proportional(11.0);
            let inside = elide(ui, joint, &font, bar.width() - 6.0);
            painter.text(Pos2::new(bar.left() + 3.0, bar.center().y), egui::Align2::LEFT_CENTER, inside, font, Color32::from_gray(20));
            let resp = ui.interact(bar, ui.scope_id().with(("pin", i)), Sense::click());
            let [x, y, z] = p.position;
            let resp = resp.on_hover_text(format!("{joint} pinned at ({x:.1}, {y:.1}, {z:.1}) over frames {}–{}\nright-click: remove", s.from, s.to));
            resp.widget_info(|| egui::WidgetInfo::labeled(egui::Role::Button, true, format!("pin {joint} {}–{}", s.from, s.to)));
            resp.context_menu(|ui| {
                if ui.button("Remove pin").clicked() {
                    out.push(TimelineAction::RemovePin(i));
                    ui.close();
                }
            });
        }
    }
}
