//! Top-down sketch canvas for re-navigation: draw a floor path with the
//! mouse (smoothed and resampled), see the reference clip's root path
//! beside it, drag points to edit, clear. Reports changes; the studio runs
//! re-navigation on them (throttled while drawing, so it updates live).

use egui::{Color32, Pos2, Sense, Stroke, Vec2};

#[derive(Clone, Debug, PartialEq)]
pub enum PathAction {
    /// The path changed while the mouse is still down (live preview).
    Changed(Vec<[f32; 2]>),
    /// A stroke or point drag ended: one undo step.
    Committed(Vec<[f32; 2]>),
    Clear,
}

#[derive(Default)]
pub struct TrajectoryCanvas {
    stroke: Vec<[f32; 2]>,
    drawing: bool,
    editing: Option<usize>,
    edited: Vec<[f32; 2]>,
    pub edit_mode: bool,
}

/// Moving-average smoothing, then resampling to even arc-length spacing.
pub fn smooth_and_resample(points: &[[f32; 2]], spacing: f32) -> Vec<[f32; 2]> {
    let pts: Vec<[f32; 2]> = points.iter().copied().filter(|p| p[0].is_finite() && p[1].is_finite()).collect();
    if pts.len() < 2 || spacing <= 0.0 {
        return pts;
    }
    let n = pts.len();
    let smooth: Vec<[f32; 2]> = (0..n)
        .map(|i| {
            if i == 0 || i == n - 1 {
                return pts[i];
            }
            let (a, b) = (i.saturating_sub(2), (i + 2).min(n - 1));
            let k = (b - a + 1) as f32;
            let s = pts[a..=b].iter().fold([0.0, 0.0], |s, p| [s[0] + p[0], s[1] + p[1]]);
            [s[0] / k, s[1] / k]
        })
        .collect();
    let mut out = vec![smooth[0]];
    let mut carry = 0.0f32;
    for w in smooth.windows(2) {
        let d = Vec2::new(w[1][0] - w[0][0], w[1][1] - w[0][1]);
        let len = d.length();
        let mut t = spacing - carry;
        while t <= len {
            let f = t / len;
            out.push([w[0][0] + d.x * f, w[0][1] + d.y * f]);
            t += spacing;
        }
        carry = (carry + len) % spacing;
    }
    let last = *smooth.last().expect("two or more points");
    if out.last().is_some_and(|p| (p[0] - last[0]).hypot(p[1] - last[1]) > spacing * 0.25) {
        out.push(last);
    }
    out
}

impl TrajectoryCanvas {
    /// `reference`: the clip's root path (x, z); `path`: the current sketch;
    /// `spacing`: resampling distance in clip units.
    pub fn ui(&mut self, ui: &mut egui::Ui, reference: &[[f32; 2]], path: &[[f32; 2]], spacing: f32) -> Vec<PathAction> {
        let mut out = Vec::new();
        ui.horizontal(|ui| {
            ui.selectable_value(&mut self.edit_mode, false, "Draw");
            ui.selectable_value(&mut self.edit_mode, true, "Edit points");
            if ui.button("Clear").clicked() {
                out.push(PathAction::Clear);
            }
        });
        ui.label(egui::RichText::new("Blue: the clip's root path · green: your path (drawing re-navigates live)").small().weak());
        let side = ui.available_width().min(ui.available_height()).max(120.0);
        let (rect, resp) = ui.allocate_exact_size(Vec2::splat(side), Sense::click_and_drag());
        let painter = ui.painter_at(rect);
        painter.rect_filled(rect, 4.0, Color32::from_rgb(24, 26, 30));
        // View: fit the reference and the sketch, square, with a margin.
        let shown: &[[f32; 2]] = if self.drawing {
            &self.stroke
        } else if self.editing.is_some() {
            &self.edited
        } else {
            path
        };
        let (mut lo, mut hi) = (Vec2::splat(f32::MAX), Vec2::splat(f32::MIN));
        for p in reference.iter().chain(shown).chain(path) {
            lo = lo.min(Vec2::new(p[0], p[1]));
            hi = hi.max(Vec2::new(p[0], p[1]));
        }
        if lo.x > hi.x {
            lo = Vec2::splat(-300.0);
            hi = Vec2::splat(300.0);
        }
        let span = (hi - lo).max_elem().max(spacing * 20.0).max(1e-3) * 1.3;
        let mid = (lo + hi) * 0.5;
        // x to the right, z down the screen (top-down view with −z forward up).
        let to_screen = |p: [f32; 2]| Pos2::new(rect.center().x + (p[0] - mid.x) / span * side, rect.center().y + (p[1] - mid.y) / span * side);
        let to_world = |s: Pos2| [mid.x + (s.x - rect.center().x) / side * span, mid.y + (s.y - rect.center().y) / side * span];
        // One metre grid when the units look like centimetres.
        let cell = spacing * 20.0;
        let mut g = ((mid.x - span) / cell).floor() * cell;
        while g < mid.x + span {
            let x = to_screen([g, 0.0]).x;
            painter.line_segment([Pos2::new(x, rect.top()), Pos2::new(x, rect.bottom())], Stroke::new(0.5, Color32::from_gray(45)));
            g += cell;
        }
        let mut g = ((mid.y - span) / cell).floor() * cell;
        while g < mid.y + span {
            let y = to_screen([0.0, g]).y;
            painter.line_segment([Pos2::new(rect.left(), y), Pos2::new(rect.right(), y)], Stroke::new(0.5, Color32::from_gray(45)));
            g += cell;
        }
        let line = |pts: &[[f32; 2]], color: Color32, width: f32| {
            if pts.len() >= 2 {
                painter.add(egui::Shape::line(pts.iter().map(|p| to_screen(*p)).collect(), Stroke::new(width, color)));
            }
        };
        line(reference, Color32::from_rgb(70, 120, 220), 2.0);
        if let Some(p) = reference.first() {
            painter.circle_filled(to_screen(*p), 4.0, Color32::from_rgb(70, 120, 220));
        }
        line(shown, Color32::from_rgb(60, 220, 120), 2.5);
        if self.edit_mode {
            for p in shown {
                painter.circle_stroke(to_screen(*p), 3.0, Stroke::new(1.0, Color32::from_rgb(60, 220, 120)));
            }
        }
        let pos = resp.interact_pointer_pos();
        if !self.edit_mode {
            // The stroke starts where the button went down, and takes every
            // position the pointer passed this frame, not only the last: a
            // slow frame (the solver busy, drawing in software) must not cut
            // the stroke's start or its corners.
            let mut passed: Vec<Pos2> = Vec::new();
            if resp.drag_started() {
                self.drawing = true;
                self.stroke.clear();
                passed.extend(ui.input(|i| i.pointer.press_origin()));
            }
            if self.drawing {
                ui.input(|i| {
                    passed.extend(i.events.iter().filter_map(|e| match e {
                        egui::Event::PointerMoved(p) => Some(*p),
                        _ => None,
                    }))
                });
                passed.extend(pos);
                let before = self.stroke.len();
                for p in passed {
                    let w = to_world(p);
                    if self.stroke.last().is_none_or(|l| (l[0] - w[0]).hypot(l[1] - w[1]) > spacing * 0.25) {
                        self.stroke.push(w);
                    }
                }
                if self.stroke.len() > before {
                    let s = smooth_and_resample(&self.stroke, spacing);
                    if s.len() >= 2 {
                        out.push(PathAction::Changed(s));
                    }
                }
                if resp.drag_stopped() {
                    self.drawing = false;
                    let s = smooth_and_resample(&self.stroke, spacing);
                    if s.len() >= 2 {
                        out.push(PathAction::Committed(s));
                    }
                }
            }
        } else {
            if resp.drag_started()
                && let Some(p) = pos
            {
                self.editing = path
                    .iter()
                    .enumerate()
                    .map(|(i, q)| (i, to_screen(*q).distance(p)))
                    .filter(|(_, d)| *d < 10.0)
                    .min_by(|a, b| a.1.total_cmp(&b.1))
                    .map(|(i, _)| i);
                self.edited = path.to_vec();
            }
            if let (Some(i), Some(p)) = (self.editing, pos) {
                if resp.dragged() {
                    let w = to_world(p);
                    // Neighbours follow with a falloff so the edit stays smooth.
                    let old = self.edited[i];
                    let delta = [w[0] - old[0], w[1] - old[1]];
                    for (k, q) in self.edited.iter_mut().enumerate() {
                        let fall = (-((k as f32 - i as f32) / 3.0).powi(2)).exp();
                        q[0] += delta[0] * fall;
                        q[1] += delta[1] * fall;
                    }
                    out.push(PathAction::Changed(self.edited.clone()));
                }
                if resp.drag_stopped() {
                    out.push(PathAction::Committed(self.edited.clone()));
                    self.editing = None;
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resampling_spaces_points_evenly_and_keeps_the_ends() {
        let raw: Vec<[f32; 2]> = (0..=100).map(|i| [i as f32, 0.0]).collect();
        let s = smooth_and_resample(&raw, 10.0);
        assert_eq!(s.first(), Some(&[0.0, 0.0]));
        assert_eq!(s.last(), Some(&[100.0, 0.0]));
        for w in s.windows(2) {
            let d = (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]);
            assert!((d - 10.0).abs() < 0.5, "{d}");
        }
        assert!(smooth_and_resample(&[[0.0, 0.0], [f32::NAN, 1.0]], 1.0).len() == 1);
    }

    /// A stroke drawn while the window is slow: the press and a corner
    /// passed within one frame still shape the path (the start where the
    /// button went down, every position the pointer passed).
    #[test]
    fn a_stroke_keeps_its_start_and_corners_when_frames_are_slow() {
        use std::cell::RefCell;
        use std::rc::Rc;
        let actions: Rc<RefCell<Vec<PathAction>>> = Rc::default();
        let canvas = Rc::new(RefCell::new(TrajectoryCanvas::default()));
        let reference: Vec<[f32; 2]> = (0..=30).map(|i| [0.0, i as f32 * 10.0]).collect();
        let (a, c) = (actions.clone(), canvas.clone());
        let mut h = egui_kittest::Harness::builder().with_size(egui::vec2(600.0, 640.0)).build_ui(move |ui| {
            let out = c.borrow_mut().ui(ui, &reference, &[], 10.0);
            a.borrow_mut().extend(out);
        });
        let (p0, p1, p2) = (egui::pos2(150.0, 200.0), egui::pos2(420.0, 200.0), egui::pos2(150.0, 470.0));
        let button = |pos, pressed| egui::Event::PointerButton { pos, button: egui::PointerButton::Primary, pressed, modifiers: egui::Modifiers::NONE };
        h.input_mut().events.push(egui::Event::PointerMoved(p0));
        h.input_mut().events.push(button(p0, true));
        h.step();
        // One slow frame: the pointer went right along the top, then down to the lower left.
        for k in 1..=8 {
            h.input_mut().events.push(egui::Event::PointerMoved(p0 + (p1 - p0) * (k as f32 / 8.0)));
        }
        for k in 1..=8 {
            h.input_mut().events.push(egui::Event::PointerMoved(p1 + (p2 - p1) * (k as f32 / 8.0)));
        }
        h.step();
        h.input_mut().events.push(button(p2, false));
        h.step();
        let committed = actions.borrow().iter().rev().find_map(|a| if let PathAction::Committed(p) = a { Some(p.clone()) } else { None });
        let path = committed.expect("the stroke was committed");
        let (xs, ys): (Vec<f32>, Vec<f32>) = path.iter().map(|p| (p[0], p[1])).unzip();
        let extent = |v: &[f32]| v.iter().cloned().fold(f32::MIN, f32::max) - v.iter().cloned().fold(f32::MAX, f32::min);
        let (wx, wy) = (extent(&xs), extent(&ys));
        // The corner at the upper right is in the path (a stroke cut to the
        // frame's last position would run straight down the left side).
        assert!(wx > 0.6 * wy && wy > 0.0, "x extent {wx}, y extent {wy}: {path:?}");
        // It starts at the press: its first point is the leftmost and the topmost.
        let (x0, y0) = (path[0][0], path[0][1]);
        assert!(
            x0 <= xs.iter().cloned().fold(f32::MAX, f32::min) + 0.1 * wx && y0 <= ys.iter().cloned().fold(f32::MAX, f32::min) + 0.1 * wy,
            "starts at {:?}",
            path[0]
        );
    }
}
