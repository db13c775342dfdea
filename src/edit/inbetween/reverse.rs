//! Keys that walk backwards are solved played backwards.
//!
//! The prior learnt from data with 13 backward walks among 2785 clips: keys
//! of a backward walk decode to a body that barely steps, the predictor's
//! root path misses the root keys by tens of centimetres, and the correction
//! that makes the keys exact drags the feet (on the 12 backward walks of the
//! data, NeMF slid its feet more than SLERP did on 3 and its joints were
//! 1.2× as far from the real motion). Played backwards, a backward walk is a
//! forward walk — the planted foot stays planted, the body moves over it —
//! which the prior knows well. So when the keyed root travels against the
//! way the body faces, the clip and its keys are reversed in time, solved,
//! and the answers reversed back; the keys stay exact either way.

use std::sync::atomic::AtomicBool;

use glam::Vec3;

use super::{InbetweenConfig, InbetweenError, Key};
use crate::edit::tto::Progress;
use crate::model::prior::Prior;
use crate::motion::features::FeatureConfig;
use crate::motion::skeleton::Motion;

/// Slowest mean speed (cm/s) along the facing direction that counts as
/// walking backwards; a body turning on the spot or swaying stays below it.
const MIN_BACKWARD_CM_S: f32 = 20.0;
/// The travel must point this much against the facing (cosine): a sidestep
/// with a little backward drift is not a backward walk.
const MIN_BACKWARD_COS: f32 = 0.5;

/// Whether the root of `clip` (its root joint and facing as `cfg` says)
/// travels backwards between the key frames `frames` (sorted): along the
/// facing direction, the mean speed over the keyed span is below
/// −[`MIN_BACKWARD_CM_S`] and the path points within 60° of straight back.
pub fn travels_backward(clip: &Motion, cfg: &FeatureConfig, frames: &[usize]) -> bool {
    let n = clip.frames();
    let frames: Vec<usize> = frames.iter().copied().filter(|&f| f < n).collect();
    let (Some(&a), Some(&b)) = (frames.first(), frames.last()) else {
        return false;
    };
    let cm = crate::eval::metrics::units_to_cm(clip);
    let positive = |x: f32| x.is_finite() && x > 0.0;
    if b <= a || !positive(clip.fps) || !positive(cm) {
        return false;
    }
    if cfg.root >= clip.joints() {
        return false;
    }
    let up = cfg.up;
    let w = clip.fk();
    let flat = |v: Vec3| v - up * up.dot(v);
    let facing = |f: usize| {
        let h = crate::edit::compose::root_heading(clip, cfg, f);
        flat(h * cfg.forward)
    };
    let (mut along, mut travelled) = (0f32, 0f32);
    for pair in frames.windows(2) {
        let (p, q) = (pair[0], pair[1]);
        let step = flat(w.frame_positions(q)[cfg.root] - w.frame_positions(p)[cfg.root]);
        let dir = (facing(p) + facing(q)).normalize_or_zero();
        along += step.dot(dir);
        travelled += step.length();
    }
    let seconds = (b - a) as f32 / clip.fps;
    let speed = along * cm / seconds;
    speed < -MIN_BACKWARD_CM_S && travelled > 0.0 && along < -MIN_BACKWARD_COS * travelled
}

/// `solve` on `clip`, or on `clip` played backwards when its keys travel
/// backwards (and `cfg.reverse_backward`); the answers come back in the
/// clip's own time, and the progress reports say which way was solved.
pub fn solve_either_way(
    prior: &Prior,
    clip: &Motion,
    keys: &[Key],
    cfg: &InbetweenConfig,
    cancel: &AtomicBool,
    on_progress: &mut dyn FnMut(&Progress),
    solve: impl Fn(&Prior, &Motion, &[Key], &InbetweenConfig, &AtomicBool, &mut dyn FnMut(&Progress)) -> Result<super::Inbetween, InbetweenError>,
) -> Result<super::Inbetween, InbetweenError> {
    let n = clip.frames();
    let mut frames: Vec<usize> = keys.iter().filter(|k| k.root).map(|k| k.frame).collect();
    frames.sort_unstable();
    frames.dedup();
    let inside = keys.iter().all(|k| k.frame < n);
    if !cfg.reverse_backward || !inside || !travels_backward(clip, &prior.meta.features, &frames) {
        return solve(prior, clip, keys, cfg, cancel, on_progress);
    }
    let back = clip.reversed();
    let back_keys: Vec<Key> = keys.iter().map(|k| Key { frame: n - 1 - k.frame, ..k.clone() }).collect();
    let mut report = |p: &Progress| on_progress(&Progress { stage: crate::edit::tto::Stage { reversed: true, ..p.stage }, ..p.clone() });
    let mut r = solve(prior, &back, &back_keys, cfg, cancel, &mut report)?;
    for s in &mut r.solutions {
        s.span = s.span.reversed();
    }
    (r.first, r.last) = (n - 1 - r.last, n - 1 - r.first);
    Ok(r)
}
