//! What is under the cursor in the viewport: a world point's place on
//! screen and back onto the drag plane, the rotation gizmo's rings, and the
//! joint a click picks (the body's joints first).

use egui::{Pos2, Rect};
use glam::Vec3;

use super::{ViewInput, Viewport, ZOOMED_IN_PX};
use crate::render::figure;

impl Viewport {
    /// Screen position of a world point inside `rect`, if in front of the camera.
    pub(super) fn project(&self, rect: Rect, p: Vec3) -> Option<Pos2> {
        let m = self.camera.matrices(rect.aspect_ratio());
        let c = m.view_proj * p.extend(1.0);
        if c.w <= 1e-6 {
            return None;
        }
        let n = c.truncate() / c.w;
        Some(Pos2::new(rect.left() + (n.x * 0.5 + 0.5) * rect.width(), rect.top() + (0.5 - n.y * 0.5) * rect.height()))
    }

    /// The point on the plane through `anchor` facing the camera under the cursor.
    pub(super) fn unproject_on_plane(&self, rect: Rect, pos: Pos2, anchor: Vec3) -> Option<Vec3> {
        let m = self.camera.matrices(rect.aspect_ratio());
        let inv = m.view_proj.inverse();
        let nx = (pos.x - rect.left()) / rect.width() * 2.0 - 1.0;
        let ny = 1.0 - (pos.y - rect.top()) / rect.height() * 2.0;
        let near = inv.project_point3(Vec3::new(nx, ny, 0.0));
        let far = inv.project_point3(Vec3::new(nx, ny, 1.0));
        let dir = (far - near).normalize_or_zero();
        let normal = (self.camera.target - m.eye).normalize_or_zero();
        let denom = dir.dot(normal);
        if denom.abs() < 1e-6 {
            return None;
        }
        let t = (anchor - near).dot(normal) / denom;
        Some(near + dir * t)
    }

    /// Gizmo ring radius in world units for the selected joint.
    pub(super) fn ring_radius(input: &ViewInput) -> f32 {
        figure::character_height(input.motion) * 0.12
    }

    /// The three world-axis rings around joint `j`, as screen polylines.
    pub(super) fn rings(&self, rect: Rect, input: &ViewInput, j: usize) -> Vec<(Vec3, Vec<Pos2>)> {
        let c = input.world.frame_positions(input.frame)[j];
        let r = Self::ring_radius(input);
        [Vec3::X, Vec3::Y, Vec3::Z]
            .into_iter()
            .map(|axis| {
                let (u, v) = axis.any_orthonormal_pair();
                let pts = (0..=48).filter_map(|k| {
                    let t = k as f32 / 48.0 * std::f32::consts::TAU;
                    self.project(rect, c + (u * t.cos() + v * t.sin()) * r)
                });
                (axis, pts.collect())
            })
            .collect()
    }

    /// The axis whose ring passes within 8 px of `pos`, if any.
    pub(super) fn grab_ring(&self, rect: Rect, input: &ViewInput, j: usize, pos: Pos2) -> Option<Vec3> {
        let dist = |a: Pos2, b: Pos2| {
            let ab = b - a;
            let t = ((pos - a).dot(ab) / ab.length_sq().max(1e-6)).clamp(0.0, 1.0);
            (a + ab * t).distance(pos)
        };
        self.rings(rect, input, j)
            .into_iter()
            .filter_map(|(axis, pts)| pts.windows(2).map(|w| dist(w[0], w[1])).min_by(f32::total_cmp).map(|d| (axis, d)))
            .filter(|(_, d)| *d < 8.0)
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(a, _)| a)
    }

    /// The joint under `pos`: the nearest within 14 px, except that a joint
    /// below the body's (a finger) stands for its body joint (the hand) until
    /// zoomed in far enough to tell them apart ([`ZOOMED_IN_PX`]).
    pub(super) fn pick(&self, rect: Rect, input: &ViewInput, pos: Pos2) -> Option<usize> {
        let pts = input.world.frame_positions(input.frame);
        let j = pts
            .iter()
            .enumerate()
            .filter_map(|(j, p)| self.project(rect, *p).map(|s| (j, s.distance(pos))))
            .filter(|(_, d)| *d < 14.0)
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(j, _)| j)?;
        let Some(body) = input.body_joints.filter(|b| b.len() == pts.len()) else { return Some(j) };
        if body[j] {
            return Some(j);
        }
        let joints = &input.motion.skeleton.joints;
        let mut a = joints[j].parent;
        while let Some(p) = a.filter(|&p| !body[p]) {
            a = joints[p].parent;
        }
        match (a, self.project(rect, pts[j])) {
            (Some(a), Some(sj)) if self.project(rect, pts[a]).is_some_and(|sa| sa.distance(sj) < ZOOMED_IN_PX) => Some(a),
            _ => Some(j),
        }
    }
}
