//! In-betweening of spans longer than one model window.
//!
//! The decoder covers 128 frames at the model rate (4.23 s). A longer span
//! is covered by overlapping windows whose ends sit on keys: each window is
//! the ordinary one-window solve of the keys inside it, neighbouring windows
//! share the keys of their overlap (at least [`MIN_OVERLAP_S`] where the
//! keys allow), and the overlap is cross-faded with smoothstep weights
//! (rotations by SLERP, root and translations linearly), so the root path
//! stays continuous in position, heading and velocity. Both windows hit the
//! shared keys exactly, so the blend does too. Cost and memory grow linearly
//! with the number of windows; a window whose keys and frames did not change
//! since the last solve is taken from a [`WindowCache`] instead of solved
//! again, so an edit re-solves only the windows it touches.

use std::collections::HashMap;
use std::hash::{Hash, Hasher};
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};

use super::inbetween::{Inbetween, InbetweenConfig, InbetweenError, Key, Solution, WarmStart};
use super::tto::{Progress, WindowMark};
use crate::model::prior::Prior;
use crate::motion::rotation::slerp;
use crate::motion::skeleton::Motion;

/// Neighbouring windows overlap by at least this much where keys allow.
pub const MIN_OVERLAP_S: f32 = 1.0;

/// The longest span solved (10 minutes): memory and time grow with it.
pub const MAX_SPAN_S: f32 = 600.0;

/// Solutions of windows already solved, by a hash of everything they depend on.
#[derive(Default)]
pub struct WindowCache {
    map: HashMap<u64, Vec<Solution>>,
    /// The main answer's codes of the window last solved at each (first key
    /// frame, span): the warm start of that window when an edit changes it.
    warm: HashMap<(usize, usize), WarmStart>,
}

impl std::fmt::Debug for WindowCache {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "WindowCache({} windows)", self.map.len())
    }
}

impl WindowCache {
    /// The solutions of the window with this hash, if solved before.
    pub(crate) fn get(&self, hash: u64) -> Option<Vec<Solution>> {
        self.map.get(&hash).cloned()
    }

    /// Remembers a window's solutions (the whole cache is cleared when full)
    /// and, given the window's first key frame, its first answer's codes as
    /// that window's warm start.
    pub(crate) fn put(&mut self, hash: u64, warm_at: Option<usize>, solutions: Vec<Solution>) {
        if self.map.len() >= CACHE_WINDOWS {
            self.map.clear();
            self.warm.clear();
        }
        if let (Some(first), Some(s)) = (warm_at, solutions.first()) {
            self.warm.insert((first, s.codes.span_frames), s.codes.clone());
        }
        self.map.insert(hash, solutions);
    }

    /// The codes the window of clip frames `first..=last` was last solved
    /// from, if one was.
    pub(crate) fn warm_for(&self, first: usize, last: usize) -> Option<WarmStart> {
        self.warm.get(&(first, last - first)).cloned()
    }
}

/// Windows remembered at most (the oldest are dropped first is not needed:
/// the whole cache is cleared when it fills).
const CACHE_WINDOWS: usize = 256;

/// Key index ranges `[s, e]` of the windows covering sorted key frames `k`
/// (clip frames), each spanning at most `max_span` frames.
pub fn plan(k: &[usize], max_span: usize, min_overlap: usize) -> Result<Vec<(usize, usize)>, (usize, usize)> {
    let m = k.len() - 1;
    let mut out = vec![];
    let mut s = 0;
    loop {
        let mut e = s;
        while e < m && k[e + 1] - k[s] <= max_span {
            e += 1;
        }
        if e == s {
            return Err((k[s], k[s + 1]));
        }
        out.push((s, e));
        if e == m {
            return Ok(out);
        }
        // The next window starts at the latest key leaving the overlap long
        // enough, but always after this window's start.
        let next = (s + 1..e).rev().find(|&i| k[e] - k[i] >= min_overlap).unwrap_or(e - 1).max(s + 1);
        s = next;
    }
}

pub(crate) fn window_hash(prior: &Prior, clip: &Motion, keys: &[Key], cfg: &InbetweenConfig) -> u64 {
    let mut h = std::collections::hash_map::DefaultHasher::new();
    prior.path.hash(&mut h);
    prior.meta.epoch.hash(&mut h);
    let (a, b) = (keys[0].frame, keys[keys.len() - 1].frame);
    for k in keys {
        (k.frame - a).hash(&mut h);
        k.joints.hash(&mut h);
        k.root.hash(&mut h);
    }
    clip.fps.to_bits().hash(&mut h);
    for f in a..=b {
        for q in clip.frame_rotations(f) {
            q.to_array().map(f32::to_bits).hash(&mut h);
        }
        for t in clip.frame_translations(f) {
            t.to_array().map(f32::to_bits).hash(&mut h);
        }
    }
    (
        cfg.fps.to_bits(),
        cfg.alternatives,
        (cfg.tto.iters, cfg.polish.iters, cfg.start == crate::edit::inbetween::Start::Learned),
        cfg.root_iters,
        cfg.sigma.to_bits(),
        cfg.seed,
        cfg.first_answer,
        cfg.lock_planted_feet,
        cfg.plant_root,
        cfg.foot_cleanup,
        cfg.reverse_backward,
    )
        .hash(&mut h);
    // Placement in the clip matters for the splice only, not the solve.
    h.finish()
}

/// Window starts (model-rate frames) covering `n` frames with windows of
/// `w` frames overlapping by `overlap`: the last window ends on frame n − 1.
pub fn chain_starts(n: usize, w: usize, overlap: usize) -> Vec<usize> {
    if n <= w {
        return vec![0];
    }
    let step = (w - overlap.min(w - 1)).max(1);
    let mut s: Vec<usize> = (0..).map(|i| i * step).take_while(|&s| s + w < n).collect();
    s.push(n - w);
    s.dedup();
    s
}

/// Appends window `next` (its own frames, any placement) to `out` from
/// output frame `start`: `next` is first placed so that its first frame
/// stands where `out` is at `start` and faces the same way, then cross-faded.
pub fn chain(out: &mut Motion, mut next: Motion, start: usize, cfg: &crate::motion::features::FeatureConfig) {
    let start = start.min(out.frames().saturating_sub(1));
    let w = out.fk();
    let pos = w.frame_positions(start)[cfg.root];
    let heading = crate::edit::compose::root_heading(out, cfg, start);
    crate::edit::compose::place(&mut next, cfg, 0, pos, heading);
    crossfade(out, &next, start);
}

/// Marks a window's reports: which window, and its share of the whole.
pub fn in_window(p: &Progress, mark: WindowMark) -> Progress {
    let mut stage = p.stage;
    stage.window = Some(mark);
    stage.done_before += mark.index * stage.total;
    stage.total *= mark.count;
    Progress { stage, ..p.clone() }
}

fn smoothstep(x: f32) -> f32 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

/// Cross-fades `next` (starting at output frame `start`) into `out`, which
/// covers frames up to `out.frames()`; frames after the overlap are appended.
pub(crate) fn crossfade(out: &mut Motion, next: &Motion, start: usize) {
    let nj = out.joints();
    let end = out.frames();
    let overlap = end.saturating_sub(start);
    for i in 0..next.frames() {
        let f = start + i;
        if f < end {
            let w = if overlap > 1 { smoothstep(i as f32 / (overlap - 1) as f32) } else { 1.0 };
            for j in 0..nj {
                let o = f * nj + j;
                out.rotations[o] = slerp(out.rotations[o], next.rot(i, j), w);
                out.translations[o] = out.translations[o].lerp(next.trans(i, j), w);
            }
        } else {
            out.rotations.extend_from_slice(next.frame_rotations(i));
            out.translations.extend_from_slice(next.frame_translations(i));
        }
    }
}

/// First and last key frame of sorted `frames` and the most clip frames one
/// window covers; spans over [`MAX_SPAN_S`] are refused.
pub(crate) fn checked_span(prior: &Prior, clip: &Motion, frames: &[usize]) -> Result<(usize, usize, usize), InbetweenError> {
    let (k0, k1) = (frames[0], frames[frames.len() - 1]);
    let span_s = (k1 - k0) as f32 / clip.fps;
    if span_s > MAX_SPAN_S {
        return Err(InbetweenError::SpanTooLong(span_s, MAX_SPAN_S));
    }
    Ok((k0, k1, prior.window_frames(clip.fps)))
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

/// In-betweening over windows (called by `inbetween::inbetween` when the
/// keys span more than one window).
pub fn inbetween(
    prior: &Prior,
    clip: &Motion,
    keys: &[Key],
    cfg: &InbetweenConfig,
    cancel: &AtomicBool,
    on_progress: &mut dyn FnMut(&Progress),
) -> Result<Inbetween, InbetweenError> {
    let frames: Vec<usize> = keys.iter().map(|k| k.frame).collect();
    let (k0, k1, max_span) = checked_span(prior, clip, &frames)?;
    let max_s = prior.window_seconds();
    let overlap = (MIN_OVERLAP_S * clip.fps).round() as usize;
    let plan = plan(&frames, max_span, overlap).map_err(|(a, b)| InbetweenError::GapTooLong(a, b, (b - a) as f32 / clip.fps, max_s))?;
    let cache = cfg.cache.clone().unwrap_or_else(|| Arc::new(Mutex::new(WindowCache::default())));
    let count = plan.len();
    let hashes: Vec<u64> = plan.iter().map(|&(s, e)| window_hash(prior, clip, &keys[s..=e], cfg)).collect();
    let mut per_window: Vec<Option<Vec<Solution>>> = hashes.iter().map(|h| cache.lock().ok().and_then(|c| c.map.get(h).cloned())).collect();
    // The windows to solve, on up to as many threads as there are cores
    // (windows are independent; one window's solve is mostly one core's work).
    let todo: Vec<usize> = (0..count).filter(|&i| per_window[i].is_none()).collect();
    let solve = |index: usize, report: &mut dyn FnMut(&Progress)| {
        let (s, e) = plan[index];
        let mark = WindowMark { index, count, first: frames[s], last: frames[e] };
        // The warm start of a window is the codes it was last solved from
        // (for the main answer's solve; a job of alternatives alone starts
        // fresh, as one window's does).
        let warm = if cfg.first_answer == 0 { cache.lock().ok().and_then(|c| c.warm_for(frames[s], frames[e])) } else { None };
        let one = InbetweenConfig { cache: None, warm, ..cfg.clone() };
        super::inbetween::inbetween_window(prior, clip, &keys[s..=e], &one, cancel, &mut |p| report(&in_window(p, mark))).map(|r| r.solutions)
    };
    for (index, r) in crate::parallel::run_pieces(&todo, cancel, on_progress, &solve) {
        per_window[index] = Some(r?);
    }
    if cancel.load(std::sync::atomic::Ordering::Relaxed) || per_window.iter().any(Option::is_none) {
        let first = per_window.iter().flatten().next().cloned().unwrap_or_default();
        return Ok(Inbetween { solutions: first, first: k0, last: k0 });
    }
    if let Ok(mut c) = cache.lock() {
        // Room for all of this solve's windows at once, so none of them is
        // dropped by the others.
        if c.map.len() + count > CACHE_WINDOWS {
            c.map.clear();
            c.warm.clear();
        }
        for ((h, sols), &(s, _)) in hashes.iter().zip(&per_window).zip(&plan) {
            c.put(*h, (cfg.first_answer == 0).then_some(frames[s]), sols.clone().unwrap_or_default());
        }
    }
    let per_window: Vec<Vec<Solution>> = per_window.into_iter().flatten().collect();
    // Rank r of every window, cross-faded.
    let answers = per_window.iter().map(Vec::len).min().unwrap_or(0);
    let scale = cfg.fps / clip.fps;
    let mut solutions = Vec::with_capacity(answers);
    for r in 0..answers {
        let mut sol = per_window[0][r].clone();
        let mut out = sol.span.clone();
        for (sols, &(s, _)) in per_window.iter().zip(&plan).skip(1) {
            let start = ((frames[s] - k0) as f32 * scale).round() as usize;
            let next = &sols[r];
            crossfade(&mut out, &next.span, start);
            sol.absorb(next);
        }
        sol.span = out;
        solutions.push(sol);
    }
    Ok(Inbetween { solutions, first: k0, last: k1 })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn windows_end_on_keys_and_overlap() {
        let k: Vec<usize> = (0..=240).step_by(20).collect();
        let p = plan(&k, 126, 30).unwrap();
        assert_eq!(p, vec![(0, 6), (4, 10), (8, 12)]);
        for w in p.windows(2) {
            assert!(k[w[0].1] - k[w[1].0] >= 30, "overlap {:?}", w);
        }
        // One window when it fits.
        assert_eq!(plan(&[0, 60, 120], 126, 30).unwrap(), vec![(0, 2)]);
        // Sparse keys: windows still advance, sharing at least one key.
        let p = plan(&[0, 100, 200, 300], 126, 30).unwrap();
        assert_eq!(p, vec![(0, 1), (1, 2), (2, 3)]);
        // A gap no window covers.
        assert_eq!(plan(&[0, 50, 300], 126, 30), Err((50, 300)));
    }

    #[test]
    fn crossfade_starts_on_the_old_and_ends_on_the_new() {
        use crate::motion::skeleton::{Joint, Skeleton};
        use glam::{Quat, Vec3};
        let skel = Skeleton { joints: vec![Joint { name: "r".into(), parent: None, offset: Vec3::ZERO, channels: vec![] }], end_sites: vec![] };
        let mk = |n: usize, x: f32| Motion { skeleton: skel.clone(), fps: 30.0, rotations: vec![Quat::IDENTITY; n], translations: vec![Vec3::X * x; n] };
        let mut a = mk(10, 0.0);
        crossfade(&mut a, &mk(10, 1.0), 6);
        assert_eq!(a.frames(), 16);
        assert_eq!(a.trans(5, 0).x, 0.0);
        assert_eq!(a.trans(6, 0).x, 0.0);
        assert_eq!(a.trans(9, 0).x, 1.0);
        assert!(a.trans(7, 0).x > 0.0 && a.trans(8, 0).x < 1.0);
        assert_eq!(a.trans(15, 0).x, 1.0);
    }
}
