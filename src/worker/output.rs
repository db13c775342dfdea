//! What a job hands back to the worker loop, and the previews a running
//! in-between streams: kept apart from the loop that sends them.

use crate::model::prior::Prior;
use crate::motion::skeleton::Motion;

/// What a finished job made: a motion (with its energy, alternatives and a
/// note for the user), or the keys a key search found.
pub(super) enum Output {
    Motion { motion: Motion, loss: f32, alternatives: Vec<Motion>, note: Option<String> },
    Keys(crate::edit::reduce::Reduction),
}

/// What the user is told when an optimisation's energy stopped being finite.
pub(super) fn non_finite_note(at: Option<usize>) -> Option<String> {
    at.map(|i| format!("the energy became NaN or infinite at iteration {i}: the result is the last good one"))
}

impl Output {
    pub(super) fn plain(motion: Motion) -> Option<Output> {
        Some(Output::Motion { motion, loss: 0.0, alternatives: Vec::new(), note: None })
    }
}

/// A preview of the current code during in-betweening: decoded in the
/// canonical frame, turned and moved so its first frame stands on the first
/// key's root, and spliced into the clip like the final result.
pub(super) fn preview(p: &Prior, clip: &Motion, first: usize, last: usize, pr: &crate::edit::tto::Progress, fps: f32) -> Option<Motion> {
    let span_s = (last - first) as f32 / clip.fps;
    let frames = ((span_s * fps).round() as usize + 1).max(2);
    let decoded = p.decode(&pr.z_l, &pr.z_g, frames, fps).ok()?.remove(0);
    let mut span = decoded.to_motion(&p.rest_template(), &p.meta.features);
    // A span solved played backwards decodes last frame first.
    if pr.stage.reversed {
        span = span.reversed();
    }
    let cfg = &p.meta.features;
    let root = clip.fk().frame_positions(first)[cfg.root];
    crate::edit::compose::place(&mut span, cfg, 0, root, crate::edit::compose::root_heading(clip, cfg, first));
    Some(crate::edit::inbetween::splice_span(clip, first, last, &span, fps))
}
