//! Keys further apart than one model window (4.23 s at the model rate).
//!
//! The decoder covers one window; a gap longer than that is crossed by
//! windows solved one after another. Each window ends on a key — a real
//! one, or a *guide* at the next stride whose root stands on the straight
//! line from where the motion is to the next real key (its pose the SLERP
//! of the two, only its root position and orientation constrained) — and
//! starts with the last [`CONTEXT_S`] of the motion the previous window
//! made, as full keys, so the motion goes on with its pose and velocity
//! and needs no cross-fade. The prior fills everything else: no pop at a
//! join, the root continuous, the real keys exact. A window whose keys and
//! frames did not change is taken from the [`WindowCache`], so an edit late
//! in a long shot re-solves the windows from the edit on.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

use super::chain::in_window;
use super::inbetween::{Inbetween, InbetweenConfig, InbetweenError, Key, Solution, WindowCache, inbetween_window};
use super::long::window_hash;
use super::tto::{Progress, WindowMark};
use crate::model::prior::Prior;
use crate::motion::rotation::slerp;
use crate::motion::skeleton::Motion;

/// How much of the motion so far each following window is keyed on (5
/// frames at 30 fps): enough for its velocity, little of its window.
pub const CONTEXT_S: f32 = 1.0 / 6.0;

/// One window of a chain: clip frames `from..=end`; frames `from..start`
/// (none in the first window) are the previous window's, keyed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Link {
    pub from: usize,
    pub start: usize,
    pub end: usize,
    /// `end` is a guide, not a real key.
    pub guide: bool,
}

/// Whether sorted key frames `k` have neighbours more than `max_span` frames apart.
pub fn needs_chain(k: &[usize], max_span: usize) -> bool {
    k.windows(2).any(|w| w[1] - w[0] > max_span)
}

/// The windows of a chain over sorted key frames `k`: every window at most
/// `max_span` frames, each after the first keyed on `context` frames of the
/// one before; a window reaches the farthest real key it can, or, where the
/// next key is out of reach, ends on a guide that splits the rest of the gap
/// into equal strides.
pub fn plan(k: &[usize], max_span: usize, context: usize) -> Vec<Link> {
    let (k0, k1) = (k[0], k[k.len() - 1]);
    let context = context.min(max_span / 2);
    let stride = (max_span - context).max(1);
    let mut out = vec![];
    let mut s = k0;
    while s < k1 {
        let from = if out.is_empty() { s } else { s.saturating_sub(context).max(k0) };
        let reach = from + max_span;
        match k.iter().copied().filter(|&f| f > s && f <= reach).max() {
            Some(e) => {
                out.push(Link { from, start: s, end: e, guide: false });
                s = e;
            }
            None => {
                let b = k.iter().copied().find(|&f| f > s).unwrap_or(k1);
                let n = (b - s).div_ceil(stride).max(2);
                let g = s + ((b - s) as f32 / n as f32).round().max(1.0) as usize;
                out.push(Link { from, start: s, end: g, guide: true });
                s = g;
            }
        }
    }
    out
}

/// In-betweening of keys some of which are more than a window apart (called
/// by `edit::tasks::inbetween`): one chain per answer asked for.
pub fn inbetween(
    prior: &Prior,
    clip: &Motion,
    keys: &[Key],
    cfg: &InbetweenConfig,
    cancel: &AtomicBool,
    on_progress: &mut dyn FnMut(&Progress),
) -> Result<Inbetween, InbetweenError> {
    let frames: Vec<usize> = keys.iter().map(|k| k.frame).collect();
    let (k0, k1, max_span) = super::long::checked_span(prior, clip, &frames)?;
    let context = ((CONTEXT_S * clip.fps).round() as usize).max(2);
    let links = plan(&frames, max_span, context);
    let cache = cfg.cache.clone().unwrap_or_else(|| Arc::new(Mutex::new(WindowCache::default())));
    let mut solutions = vec![];
    for rank in cfg.first_answer..cfg.alternatives.max(1) {
        match chain(prior, clip, keys, &links, rank, cfg, &cache, cancel, on_progress)? {
            Some(s) => solutions.push(s),
            None => return Ok(Inbetween { solutions, first: k0, last: k0 }),
        }
    }
    Ok(Inbetween { solutions, first: k0, last: k1 })
}

/// Answer `rank` of every window along `links`; None when cancelled.
#[allow(clippy::too_many_arguments)]
fn chain(
    prior: &Prior,
    clip: &Motion,
    keys: &[Key],
    links: &[Link],
    rank: usize,
    cfg: &InbetweenConfig,
    cache: &Mutex<WindowCache>,
    cancel: &AtomicBool,
    on_progress: &mut dyn FnMut(&Progress),
) -> Result<Option<Solution>, InbetweenError> {
    let root = prior.meta.features.root.min(clip.joints().saturating_sub(1));
    let (k0, k1) = (keys[0].frame, keys[keys.len() - 1].frame);
    // The clip with the chain's frames written in as they are made (its
    // frames between keys are never read as constraints otherwise).
    let mut work = clip.clone();
    let one = InbetweenConfig { cache: None, fps: clip.fps, alternatives: rank + 1, first_answer: rank, ..cfg.clone() };
    let mut total: Option<Solution> = None;
    for (index, link) in links.iter().enumerate() {
        if link.guide {
            let next = keys.iter().find(|k| k.frame > link.start).map_or(k1, |k| k.frame);
            let u = (link.end - link.start) as f32 / (next - link.start).max(1) as f32;
            let pose: (Vec<_>, Vec<_>) = (0..clip.joints())
                .map(|j| (slerp(work.rot(link.start, j), clip.rot(next, j), u), work.trans(link.start, j).lerp(clip.trans(next, j), u)))
                .unzip();
            work.set_frame(link.end, &pose.0, &pose.1);
        }
        let mut window: Vec<Key> = (link.from..link.start).map(Key::full).collect();
        window.extend(keys.iter().filter(|k| k.frame >= link.start && k.frame <= link.end && (index == 0 || k.frame > link.start)).cloned());
        if index > 0 {
            // The previous window's last frame (a real key's frame too): all of it.
            window.insert(link.start - link.from, Key::full(link.start));
        }
        if link.guide {
            window.push(Key { frame: link.end, joints: Some(vec![root]), root: true });
        }
        let hash = window_hash(prior, &work, &window, &one);
        let cached = cache.lock().ok().and_then(|c| c.get(hash));
        let sol = match cached {
            Some(mut s) => s.remove(0),
            None => {
                let mark = WindowMark { index, count: links.len(), first: link.from, last: link.end };
                // The codes this window was last solved from (the main answer's).
                let warm = if rank == 0 { cache.lock().ok().and_then(|c| c.warm_for(link.from, link.end)) } else { None };
                let one = InbetweenConfig { warm, ..one.clone() };
                let mut r = inbetween_window(prior, &work, &window, &one, cancel, &mut |p| on_progress(&in_window(p, mark)))?;
                if cancel.load(Ordering::Relaxed) || r.solutions.is_empty() {
                    return Ok(None);
                }
                if let Ok(mut c) = cache.lock() {
                    c.put(hash, (rank == 0).then_some(link.from), vec![r.solutions[0].clone()]);
                }
                r.solutions.remove(0)
            }
        };
        for i in 0..sol.span.frames().min(link.end + 1 - link.from) {
            work.set_frame(link.from + i, sol.span.frame_rotations(i), sol.span.frame_translations(i));
        }
        total = Some(match total {
            None => sol,
            Some(mut t) => {
                t.absorb(&sol);
                t
            }
        });
    }
    Ok(total.map(|mut t| {
        t.span = work.slice(k0, k1 + 1).resample(cfg.fps);
        t.warm_started = false;
        t
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_long_gap_is_split_into_strides_each_keyed_on_the_last() {
        // Keys 0 and 300, windows of 127 frames, 5 frames of context.
        let p = plan(&[0, 300], 127, 5);
        assert!(p.iter().all(|l| l.end - l.from <= 127), "{p:?}");
        assert_eq!(p[0], Link { from: 0, start: 0, end: 100, guide: true });
        assert_eq!(p.last().unwrap().end, 300);
        assert!(!p.last().unwrap().guide);
        for w in p.windows(2) {
            assert_eq!(w[1].start, w[0].end);
            assert_eq!(w[1].from, w[0].end - 5);
        }
    }

    #[test]
    fn reachable_keys_are_windows_of_their_own_and_guides_fill_only_the_long_gaps() {
        let p = plan(&[0, 60, 120, 600, 640], 127, 5);
        assert_eq!(p[0], Link { from: 0, start: 0, end: 120, guide: false });
        let guides = p.iter().filter(|l| l.guide).count();
        assert!(guides >= 3, "{p:?}");
        assert_eq!(p.last().unwrap(), &Link { from: p.last().unwrap().start - 5, start: p.last().unwrap().start, end: 640, guide: false });
        assert!(p.iter().any(|l| l.end == 600));
        assert!(p.iter().all(|l| l.end - l.from <= 127), "{p:?}");
        assert!(!needs_chain(&[0, 60, 120], 127) && needs_chain(&[0, 128], 127));
    }
}
