//! Playback: the clock that moves the playhead (by the wall clock, inside
//! the play range), the frames the timeline spans, and the forward
//! kinematics of what is drawn, cached per edit so a playing frame does no
//! full-clip FK.

use std::sync::Arc;
use std::time::Instant;

use super::{BUSY_POLL, StudioApp};
use crate::motion::{Motion, WorldPose};

/// Advances playback time, wrapping or stopping at `duration`.
pub fn advance_time(time: f32, dt: f32, duration: f32, looping: bool) -> (f32, bool) {
    let t = time + dt;
    if t < duration {
        (t, true)
    } else if looping && duration > 0.0 {
        (t % duration, true)
    } else {
        (duration, false)
    }
}

/// Advances playback time inside `[start, end]` (seconds): from outside it,
/// playback jumps to its start; at its end it wraps or stops.
pub fn advance_in_range(time: f32, dt: f32, start: f32, end: f32, looping: bool) -> (f32, bool) {
    if !(start..=end).contains(&time) {
        return (start, true);
    }
    let (t, playing) = advance_time(time - start, dt, end - start, looping);
    (start + t, playing)
}

/// The frame of a `to_fps` motion at the time of frame `frame` of a `from_fps` one.
pub(super) fn frame_at_rate(frame: usize, from_fps: f32, to_fps: f32) -> usize {
    ((frame as f32 / from_fps) * to_fps).round() as usize
}

impl StudioApp {
    /// After undo or redo brought back a shorter clip or result, the playhead
    /// (and a key inserted there) stays on its frames.
    pub(super) fn keep_playhead_inside(&mut self) {
        let last = self.timeline_frames().saturating_sub(1);
        if self.timeline.frame > last {
            self.seek(last);
        }
    }

    pub(super) fn clip_fps(&self) -> f32 {
        self.doc.active_clip().map_or(30.0, |c| c.motion.fps)
    }

    pub(super) fn clip_frames(&self) -> usize {
        self.doc.active_clip().map_or(0, |c| c.motion.frames())
    }

    /// Frames (at the clip's rate) the timeline spans: the clip's, or more
    /// where the shown result is longer (a re-navigation along a longer
    /// path, a longer blend or sample), so it plays and scrubs to its end.
    pub fn timeline_frames(&self) -> usize {
        let clip = self.clip_frames();
        self.shown_motion().map_or(clip, |m| clip.max((m.frames().saturating_sub(1) as f32 / m.fps * self.clip_fps()).round() as usize + 1))
    }

    /// The motion drawn now: a streaming preview, else the document's.
    pub fn shown_motion(&self) -> Option<Arc<Motion>> {
        self.jobs.preview.clone().or_else(|| self.doc.shown().cloned())
    }

    pub(super) fn seek(&mut self, f: usize) {
        self.timeline.frame = f;
        self.time = f as f32 / self.clip_fps();
    }

    /// The frame of `m` at the playback time.
    pub(super) fn display_frame(&self, m: &Motion) -> usize {
        ((self.time * m.fps).round() as usize).min(m.frames().saturating_sub(1))
    }

    /// Playback follows the wall clock: on a slow or loaded machine frames
    /// are dropped, the motion does not slow down.
    pub(super) fn advance_playback(&mut self, ctx: &egui::Context) {
        let now = Instant::now();
        // Time since the previous frame, only while playing (starting to play
        // after a pause does not jump); a stall longer than a second is capped.
        let dt = if self.timeline.playing { self.last_paint.map_or(0.0, |t| (now - t).as_secs_f32()).min(1.0) } else { 0.0 };
        self.last_paint = self.timeline.playing.then_some(now);
        if self.timeline.playing {
            if let Some(m) = self.shown_motion() {
                let duration = (m.frames().saturating_sub(1)) as f32 / m.fps;
                let (t, playing) = match self.doc.settings.play_range {
                    Some([a, b]) => {
                        let fps = self.clip_fps();
                        advance_in_range(self.time, dt, (a as f32 / fps).min(duration), (b as f32 / fps).min(duration), self.doc.settings.looping)
                    }
                    None => advance_time(self.time, dt, duration, self.doc.settings.looping),
                };
                self.time = t;
                self.timeline.playing = playing;
                self.timeline.frame = ((t * self.clip_fps()).round() as usize).min(self.timeline_frames().saturating_sub(1));
            }
            ctx.request_repaint();
        }
        if self.busy() {
            // A running job is polled ten times a second: its progress and
            // streamed previews need no more, and each redraw takes CPU from
            // the solve on machines that render in software.
            ctx.request_repaint_after(BUSY_POLL);
        }
    }

    /// Forward kinematics and root joint of a drawn motion, cached per edit.
    pub(super) fn world_of(&mut self, m: &Arc<Motion>) -> (Arc<WorldPose>, usize) {
        self.world_cache.get(self.generation, m)
    }
}

/// FK of the motions drawn this frame (the shown one and the clip under
/// it), so a playing frame does no full-clip FK.
#[derive(Default)]
pub(super) struct WorldCache {
    entries: Vec<(u64, Arc<Motion>, Arc<WorldPose>, usize)>,
}

impl WorldCache {
    pub(super) fn get(&mut self, generation: u64, m: &Arc<Motion>) -> (Arc<WorldPose>, usize) {
        if let Some((_, _, w, root)) = self.entries.iter().find(|(g, c, _, _)| *g == generation && Arc::ptr_eq(c, m)) {
            return (w.clone(), *root);
        }
        let w = Arc::new(m.fk());
        let root = crate::render::figure::root_joint(m);
        self.entries.retain(|(g, ..)| *g == generation);
        if self.entries.len() >= 3 {
            self.entries.remove(0);
        }
        self.entries.push((generation, m.clone(), w.clone(), root));
        (w, root)
    }

    pub(super) fn clear(&mut self) {
        self.entries.clear();
    }
}
