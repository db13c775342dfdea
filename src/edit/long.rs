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

use std::hash::{Hash, Hasher};
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};

use super::chain::{MAX_SPAN_S, MIN_OVERLAP_S, crossfade, in_window};
use super::inbetween::{Inbetween, InbetweenConfig, InbetweenError, Key, Solution, WindowCache, inbetween_window};
use super::tto::{Progress, WindowMark};
use crate::model::prior::Prior;
use crate::motion::skeleton::Motion;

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
        (cfg.root_iters, cfg.polish_root_iters, cfg.root_gradient_every),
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

/// In-betweening over windows (called by `edit::tasks::inbetween` when the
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
    let mut per_window: Vec<Option<Vec<Solution>>> = hashes.iter().map(|h| cache.lock().ok().and_then(|c| c.get(*h))).collect();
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
        inbetween_window(prior, clip, &keys[s..=e], &one, cancel, &mut |p| report(&in_window(p, mark))).map(|r| r.solutions)
    };
    // Windows from the cache count as done.
    let cached: Vec<usize> = (0..count).filter(|i| !todo.contains(i)).collect();
    let mut merged = crate::edit::chain::WindowsProgress::new(count, &cached);
    for (index, r) in crate::parallel::run_pieces(&todo, cancel, &mut |p| on_progress(&merged.merge(p)), &solve) {
        per_window[index] = Some(r?);
    }
    if cancel.load(std::sync::atomic::Ordering::Relaxed) || per_window.iter().any(Option::is_none) {
        let first = per_window.iter().flatten().next().cloned().unwrap_or_default();
        return Ok(Inbetween { solutions: first, first: k0, last: k0 });
    }
    if let Ok(mut c) = cache.lock() {
        // Room for all of this solve's windows at once, so none of them is
        // dropped by the others.
        c.make_room(count);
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
}
