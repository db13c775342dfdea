//! Mocap to keys: the fewest key frames from which in-betweening gives the
//! clip back within a tolerance, so dense capture becomes editable — pose
//! any key and the motion re-solves around it.
//!
//! Greedy from the first frame: each next key is the farthest frame (within
//! `max_gap`) whose in-between from the current key (and the key before it,
//! for the motion's velocity) stays within the tolerance (mean joint position error over the
//! gap's frames), found by doubling the gap and then halving the interval.
//! The keys are then solved together as the studio solves them; while the
//! clip's mean error is above the tolerance, the gap with the worst error
//! gets a key at its worst frame.

use std::sync::atomic::{AtomicBool, Ordering};

use super::inbetween::{InbetweenConfig, InbetweenError, Key};
use crate::model::prior::Prior;
use crate::motion::skeleton::Motion;
use crate::rig::MapFile;

#[derive(Debug, thiserror::Error)]
pub enum ReduceError {
    #[error("tolerance {0} cm: it must be a positive number of centimetres")]
    Tolerance(f32),
    #[error("max gap {0}: at least 2 frames")]
    MaxGap(usize),
    #[error("the clip has {0} frame(s); at least 2 are needed")]
    TooShort(usize),
    #[error("cancelled")]
    Cancelled,
    #[error(transparent)]
    Inbetween(#[from] InbetweenError),
}

#[derive(Clone, Debug)]
pub struct ReduceConfig {
    /// Mean joint position error allowed (cm).
    pub tolerance_cm: f32,
    /// Longest gap between two keys (clip frames; None: one model window).
    pub max_gap: Option<usize>,
    /// The solve used to search and to check (the studio's defaults).
    pub inbetween: InbetweenConfig,
}

impl Default for ReduceConfig {
    fn default() -> Self {
        ReduceConfig { tolerance_cm: 2.0, max_gap: None, inbetween: InbetweenConfig::default() }
    }
}

/// Rounds of adding a key where the keys solved together miss the tolerance.
const REPAIR_ROUNDS: usize = 32;

#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Reduction {
    /// Key frames, sorted, first and last frame included.
    pub keys: Vec<usize>,
    /// Mean joint position error of the in-between from these keys (cm).
    pub mean_err_cm: f32,
    /// Largest joint position error on any frame (cm).
    pub max_err_cm: f32,
}

/// Per-frame mean and largest joint position error (cm) of `span` (clip
/// frames `first..`) against the clip.
fn frame_errors(clip: &Motion, span: &Motion, first: usize, cm: f32) -> Vec<(f32, f32)> {
    let (a, b) = (clip.fk(), span.fk());
    let nj = clip.joints().max(1);
    (0..span.frames().min(clip.frames() - first))
        .map(|i| {
            let (p, q) = (a.frame_positions(first + i), b.frame_positions(i));
            let d: Vec<f32> = p.iter().zip(q).map(|(x, y)| (*x - *y).length() * cm).collect();
            (d.iter().sum::<f32>() / nj as f32, d.iter().copied().fold(0.0, f32::max))
        })
        .collect()
}

/// The fewest keys (see the module doc) for `clip`, any mapped rig.
pub fn reduce(
    prior: &Prior,
    clip: &Motion,
    map: Option<&MapFile>,
    cfg: &ReduceConfig,
    cancel: &AtomicBool,
    on_progress: &mut dyn FnMut(usize, usize),
) -> Result<Reduction, ReduceError> {
    if !(cfg.tolerance_cm.is_finite() && cfg.tolerance_cm > 0.0) {
        return Err(ReduceError::Tolerance(cfg.tolerance_cm));
    }
    let n = clip.frames();
    if n < 2 {
        return Err(ReduceError::TooShort(n));
    }
    let window = prior.window_frames(clip.fps);
    let max_gap = cfg.max_gap.unwrap_or(window).min(window);
    if max_gap < 2 {
        return Err(ReduceError::MaxGap(cfg.max_gap.unwrap_or(0)));
    }
    let cm = crate::motion::units::units_to_cm(clip);
    let solve_cfg = InbetweenConfig { fps: clip.fps, alternatives: 1, first_answer: 0, warm: None, ..cfg.inbetween.clone() };
    let solve = |keys: &[usize]| -> Result<Vec<(f32, f32)>, ReduceError> {
        let keys: Vec<Key> = keys.iter().copied().map(Key::full).collect();
        let r = super::tasks::inbetween(prior, clip, map, &keys, &solve_cfg, cancel, &mut |_| {})?;
        if cancel.load(Ordering::Relaxed) || r.solutions.is_empty() {
            return Err(ReduceError::Cancelled);
        }
        Ok(frame_errors(clip, &r.solutions[0].span, r.first, cm))
    };
    let mean = |e: &[(f32, f32)]| e.iter().map(|x| x.0).sum::<f32>() / e.len().max(1) as f32;
    // A gap a..b in-betweened after the key before a (its velocity, as the
    // keys solved together have it), its error over a..=b.
    let fits = |before: Option<usize>, a: usize, b: usize| -> Result<bool, ReduceError> {
        if b <= a + 1 {
            return Ok(true);
        }
        let keys: Vec<usize> = before.into_iter().chain([a, b]).collect();
        let e = solve(&keys)?;
        Ok(mean(&e[a - keys[0]..]) <= cfg.tolerance_cm)
    };

    // Greedy: the farthest next key whose two-key in-between fits.
    let mut keys = vec![0];
    let mut a = 0;
    while a < n - 1 {
        on_progress(a, n);
        let before = keys.len().checked_sub(2).map(|i| keys[i]);
        let limit = (a + max_gap).min(n - 1).min(before.map_or(usize::MAX, |p| p + window)).max(a + 1);
        let (mut good, mut bad) = (a + 1, None);
        let mut step = 8;
        while good < limit {
            let b = (a + step).min(limit);
            if fits(before, a, b)? {
                good = b;
                step *= 2;
            } else {
                bad = Some(b);
                break;
            }
        }
        if let Some(mut hi) = bad {
            while hi - good > 1 {
                let mid = (good + hi) / 2;
                if fits(before, a, mid)? { good = mid } else { hi = mid }
            }
        }
        keys.push(good);
        a = good;
    }

    // The keys solved together, repaired where they miss.
    let mut errors = solve(&keys)?;
    for _ in 0..REPAIR_ROUNDS {
        if mean(&errors) <= cfg.tolerance_cm {
            break;
        }
        let worst = keys
            .windows(2)
            .filter(|w| w[1] > w[0] + 1)
            .max_by(|x, y| mean(&errors[x[0]..=x[1]]).total_cmp(&mean(&errors[y[0]..=y[1]])))
            .map(|w| (w[0]..=w[1]).max_by(|&p, &q| errors[p].0.total_cmp(&errors[q].0)).unwrap_or(w[0]));
        let Some(frame) = worst else { break };
        let at = keys.partition_point(|&k| k < frame);
        if keys.get(at) == Some(&frame) {
            break;
        }
        keys.insert(at, frame);
        errors = solve(&keys)?;
    }
    on_progress(n, n);
    Ok(Reduction { mean_err_cm: mean(&errors), max_err_cm: errors.iter().map(|e| e.1).fold(0.0, f32::max), keys })
}
