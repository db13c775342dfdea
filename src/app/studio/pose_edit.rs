//! Posing in the viewport: a drag or rotation edits the active clip at the
//! playhead (inserting a key there), the live in-between follows it, and
//! the pose can be copied and pasted between frames.

use std::sync::Arc;

use glam::{Quat, Vec3};

use super::StudioApp;
use super::playback::frame_at_rate;
use crate::app::viewport::PoseEdit;
use crate::motion::{Motion, ik};

/// The pose clipboard and whether a pose drag runs.
#[derive(Default)]
pub(super) struct PoseState {
    clipboard: Option<(Vec<Quat>, Vec<Vec3>)>,
    /// While a drag runs the edited frame is drawn from the clip itself.
    pub dragging: bool,
    /// The joints' world positions at the edited frame as shown when the
    /// gesture began: a gesture that ends where it began is no edit.
    before: Option<Vec<Vec3>>,
}

/// A gesture moving no joint farther than this fraction of the
/// character's height changed nothing.
const UNCHANGED: f32 = 1e-4;

impl StudioApp {
    /// Pose edits from the viewport, applied to the active clip at the playhead.
    pub(super) fn apply_pose_edit(&mut self, e: PoseEdit) {
        let frame = self.timeline.frame;
        match e {
            PoseEdit::Select(j) => self.selected = j,
            PoseEdit::PinHere => self.apply(super::actions::AppAction::PinHere),
            PoseEdit::Finished => {
                let unchanged = self.edit_recorded && self.pose_unchanged();
                self.edit_recorded = false;
                self.pose.dragging = false;
                self.pose.before = None;
                if unchanged {
                    // No undo step and no solve for a drag that moved nothing.
                    self.cancel_job();
                    self.history.revert(&mut self.doc);
                    self.world_cache.clear();
                    self.changed();
                    self.notice = Some("the drag changed nothing".into());
                } else {
                    self.solve_inbetween();
                }
            }
            PoseEdit::Reach { .. } | PoseEdit::Rotate { .. } => {
                if frame >= self.clip_frames() {
                    return;
                }
                if !self.edit_recorded {
                    self.pose.before = self.drawn_pose().map(|(m, f)| m.fk().frame_positions(f).to_vec());
                    self.begin_pose_edit(frame);
                }
                self.pose.dragging = true;
                let Some(m) = self.doc.active_motion_mut() else { return };
                match e {
                    PoseEdit::Reach { joint, target } => ik::reach(m, frame, joint, target),
                    PoseEdit::Rotate { joint, delta } => ik::rotate_world(m, frame, joint, delta),
                    PoseEdit::Select(_) | PoseEdit::Finished | PoseEdit::PinHere => {}
                }
                self.world_cache.clear();
                self.changed();
                self.solve_live(StudioApp::solve_inbetween_quick);
            }
        }
    }

    /// The first change of a pose gesture: one undo step, the pose the user
    /// sees (the result's, if any) copied into the clip, a key if none.
    fn begin_pose_edit(&mut self, frame: usize) {
        self.history.record(&self.doc);
        self.edit_recorded = true;
        if let Some(shown) = self.doc.result.as_ref().map(|r| r.motion.clone()) {
            let fps = self.clip_fps();
            if let Some(m) = self.doc.active_motion_mut() {
                m.copy_frame_from(frame, &shown, frame_at_rate(frame, fps, shown.fps));
            }
        }
        if self.doc.key_at(frame).is_none() {
            self.doc.insert_key(frame);
            self.notice = Some(format!("key inserted at frame {frame}"));
        }
    }

    /// Whether the pose drawn now is the one the gesture began on.
    fn pose_unchanged(&self) -> bool {
        let (Some(before), Some((m, f))) = (self.pose.before.as_ref(), self.drawn_pose()) else { return false };
        let now = m.fk();
        let now = now.frame_positions(f);
        let tol = crate::render::figure::character_height(&m) * UNCHANGED;
        now.len() == before.len() && now.iter().zip(before).all(|(a, b)| a.distance(*b) <= tol)
    }

    /// What the viewport draws during a pose drag: `m` with the edited clip
    /// frame in place of its own, so the joint follows the pointer at once.
    pub(super) fn with_dragged_pose(&self, m: Arc<Motion>) -> Arc<Motion> {
        match (self.pose.dragging, self.doc.active_clip()) {
            (true, Some(c)) if !Arc::ptr_eq(&c.motion, &m) => {
                let mut copy = (*m).clone();
                let f = frame_at_rate(self.timeline.frame, c.motion.fps, m.fps).min(m.frames().saturating_sub(1));
                copy.copy_frame_from(f, &c.motion, self.timeline.frame);
                Arc::new(copy)
            }
            _ => m,
        }
    }

    /// What the viewport draws now and at which of its frames (tests
    /// compare joints on screen with the pointer).
    pub fn drawn_pose(&self) -> Option<(Arc<Motion>, usize)> {
        let m = self.with_dragged_pose(self.shown_motion()?);
        let f = self.display_frame(&m);
        Some((m, f))
    }

    pub(super) fn copy_pose(&mut self) {
        if let Some(m) = self.shown_motion() {
            let f = self.display_frame(&m);
            self.pose.clipboard = Some((m.frame_rotations(f).to_vec(), m.frame_translations(f).to_vec()));
            self.notice = Some(format!("copied the pose at frame {}", self.timeline.frame));
        }
    }

    pub(super) fn paste_pose(&mut self) {
        let Some((rot, trans)) = self.pose.clipboard.clone() else { return };
        let f = self.timeline.frame;
        if f >= self.clip_frames() || self.doc.active_clip().is_some_and(|c| c.motion.joints() != rot.len()) {
            self.error = Some("the copied pose is from another skeleton".into());
            return;
        }
        self.edit(|d| {
            if let Some(m) = d.active_motion_mut() {
                m.set_frame(f, &rot, &trans);
            }
            d.insert_key(f);
        });
        self.world_cache.clear();
        self.solve_inbetween();
    }
}
