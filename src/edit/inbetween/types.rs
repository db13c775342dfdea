//! What an in-between is made of: keys, the answers (with the codes each
//! decodes from), the result over the keyed span and the errors; every
//! other part of the in-betweening reads these.

use candle_core::Tensor;

use crate::model::prior::PriorError;
use crate::motion::skeleton::Motion;

#[derive(Debug, thiserror::Error)]
pub enum InbetweenError {
    #[error("need at least two keys, got {0}")]
    TooFewKeys(usize),
    #[error("key frame {0} is outside the clip (0..{1})")]
    KeyOutside(usize, usize),
    #[error("keys span {0:.2} s; at most {1:.0} s can be in-betweened at once")]
    SpanTooLong(f32, f32),
    #[error("keys at frames {0} and {1} are {2:.2} s apart; neighbouring keys may be at most {3:.2} s apart (one model window)")]
    GapTooLong(usize, usize, f32, f32),
    #[error("key frame {0} lists joint {1}, the skeleton has {2}")]
    BadJoint(usize, usize, usize),
    #[error(transparent)]
    Prior(#[from] PriorError),
    /// The SLERP in-between the solve starts from could not be built.
    #[error("SLERP start: {0}")]
    Start(#[from] crate::edit::baselines::BaselineError),
    /// The root stage (global motion predictor in the loop) failed.
    #[error("root stage: {0}")]
    RootStage(#[source] Box<crate::edit::root_path::RootPathError>),
}

impl From<candle_core::Error> for InbetweenError {
    fn from(e: candle_core::Error) -> Self {
        InbetweenError::Prior(PriorError::Candle(e))
    }
}

/// A key on frame `frame` of the clip: the full pose, or only some joints
/// (`joints`) and/or the root position (`root`). The studio's document and
/// project files hold keys as this type too.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Key {
    pub frame: usize,
    /// Only these joints are constrained (None: all).
    #[serde(default)]
    pub joints: Option<Vec<usize>>,
    /// The root position is constrained too (lane "root").
    #[serde(default = "yes")]
    pub root: bool,
}

fn yes() -> bool {
    true
}

impl Key {
    pub fn full(frame: usize) -> Self {
        Key { frame, joints: None, root: true }
    }
}

/// One in-between over the keyed span.
#[derive(Clone, Debug)]
pub struct Solution {
    /// The keyed span `[first key, last key]`, at the requested rate, in the clip's world frame.
    pub span: Motion,
    pub energy: f32,
    pub iters: usize,
    /// Largest per-joint rotation error at the keys (°) before/after correction.
    pub key_err_deg_raw: f32,
    pub key_err_deg: f32,
    /// Largest root position error at the keys (clip units) before/after correction.
    pub key_err_root_raw: f32,
    pub key_err_root: f32,
    pub history: Vec<f32>,
    /// The energy became NaN/inf at this iteration (counted over both
    /// stages): the solution is the last good code's.
    pub non_finite_at: Option<usize>,
    /// The codes it decodes from (a later edit's warm start).
    pub codes: WarmStart,
    /// Whether it started from [`super::InbetweenConfig::warm`].
    pub warm_started: bool,
}

/// Solutions sorted by energy (best first).
pub struct Inbetween {
    pub solutions: Vec<Solution>,
    /// First and last key frame of the clip.
    pub first: usize,
    pub last: usize,
}

impl Inbetween {
    /// The clip at `fps` with the keyed span replaced by solution `i`.
    pub fn splice(&self, clip: &Motion, i: usize) -> Motion {
        let span = &self.solutions[i].span;
        splice_span(clip, self.first, self.last, span, span.fps)
    }

    /// The frames of a spliced result (`spliced_frames` long, at any rate)
    /// that cover the keyed span of a clip of `clip_frames` frames.
    pub fn spliced_range(&self, clip_frames: usize, spliced_frames: usize) -> std::ops::Range<usize> {
        let per = |f: usize| f * spliced_frames / clip_frames.max(1);
        per(self.first)..spliced_frames.min(per(self.last + 1))
    }
}

/// `clip` resampled to `fps` with its frames `first..=last` (clip frames)
/// replaced by `span` (already at `fps`).
pub fn splice_span(clip: &Motion, first: usize, last: usize, span: &Motion, fps: f32) -> Motion {
    let r = clip.resample(fps);
    let scale = fps / clip.fps;
    let a = ((first as f32 * scale).round() as usize).min(r.frames());
    let b = ((last as f32 * scale).round() as usize + 1).min(r.frames());
    let mut out = r.slice(0, a);
    out.rotations.extend_from_slice(&span.rotations);
    out.translations.extend_from_slice(&span.translations);
    let tail = r.slice(b, r.frames());
    out.rotations.extend_from_slice(&tail.rotations);
    out.translations.extend_from_slice(&tail.translations);
    out
}

/// A previous answer's codes and the span they decode (clip frames between
/// its first and last key, and the rate of those frames).
#[derive(Clone, Debug)]
pub struct WarmStart {
    pub span_frames: usize,
    pub fps: f32,
    pub z_l: Tensor,
    pub z_g: Tensor,
}

impl Solution {
    /// Adds the next window's cost and keeps the worst of both key errors.
    pub(crate) fn absorb(&mut self, next: &Solution) {
        self.energy += next.energy;
        self.iters += next.iters;
        self.key_err_deg_raw = self.key_err_deg_raw.max(next.key_err_deg_raw);
        self.key_err_deg = self.key_err_deg.max(next.key_err_deg);
        self.key_err_root_raw = self.key_err_root_raw.max(next.key_err_root_raw);
        self.key_err_root = self.key_err_root.max(next.key_err_root);
        self.history.extend_from_slice(&next.history);
        self.non_finite_at = self.non_finite_at.or(next.non_finite_at);
        self.warm_started |= next.warm_started;
    }
}
