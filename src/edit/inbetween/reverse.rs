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

use glam::{Quat, Vec3};

use super::config::InbetweenConfig;
use super::types::{Inbetween, Key};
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
    let cm = crate::motion::units::units_to_cm(clip);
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
    // The heading from the FK above (`compose::root_heading` would run the
    // clip's FK again for every key).
    let facing = |f: usize| flat(cfg.heading(w.frame_rotations(f)[cfg.root], Quat::IDENTITY) * cfg.forward);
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

/// The request played backwards — the clip reversed in time and each key
/// on its mirrored frame — when its root keys travel backwards and
/// `cfg.reverse_backward`; None: solve it as it is.
pub fn played_backwards(prior: &Prior, clip: &Motion, keys: &[Key], cfg: &InbetweenConfig) -> Option<(Motion, Vec<Key>)> {
    let n = clip.frames();
    if !cfg.reverse_backward || keys.iter().any(|k| k.frame >= n) {
        return None;
    }
    let mut frames: Vec<usize> = keys.iter().filter(|k| k.root).map(|k| k.frame).collect();
    frames.sort_unstable();
    frames.dedup();
    if !travels_backward(clip, &prior.meta.features, &frames) {
        return None;
    }
    Some((clip.reversed(), keys.iter().map(|k| Key { frame: n - 1 - k.frame, ..k.clone() }).collect()))
}

/// A progress report of a solve played backwards, marked so (a preview
/// decodes its code to the span reversed).
pub fn marked(p: &Progress) -> Progress {
    Progress { stage: crate::edit::tto::Stage { reversed: true, ..p.stage }, ..p.clone() }
}

/// The answers of a solve played backwards, back in the time of the clip
/// of `frames` frames.
pub fn forwards_again(r: &mut Inbetween, frames: usize) {
    for s in &mut r.solutions {
        s.span = s.span.reversed();
    }
    (r.first, r.last) = (frames - 1 - r.last, frames - 1 - r.first);
}
