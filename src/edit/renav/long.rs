//! Re-navigation of a path longer than the reference walks in one window:
//! windows chained along it, solved in parallel.

use std::sync::atomic::AtomicBool;

use super::path::{path_length, sub_path, travel};
use super::{Renav, RenavConfig, RenavError, renavigate_window, window_of};
use crate::edit::tto::Progress;
use crate::model::prior::Prior;
use crate::motion::skeleton::Motion;

/// How a path longer than the reference walks in one window (by a
/// quarter) is cut: `count` windows, each re-navigating the reference along
/// a stretch of `seg`, the next starting `step` further along the path so
/// consecutive windows overlap by [`crate::edit::chain::MIN_OVERLAP_S`].
pub(super) struct Plan {
    pub(super) count: usize,
    seg: f32,
    step: f32,
    /// Frames of one window at the model's rate, and of the overlap.
    t: usize,
    overlap: usize,
    rate: f32,
}

impl Plan {
    /// None: the path fits one window. `r30`, `t`: the reference at the
    /// model's rate and one window's frames of it (`window_of`).
    pub(super) fn of(prior: &Prior, r30: &Motion, t: usize, path: &[[f32; 2]]) -> Result<Option<Plan>, RenavError> {
        let rate = prior.meta.fps;
        // A clip that hardly moves still walks at least a metre per window
        // (a slow walk), so a long path does not become hundreds of windows.
        let per = travel(r30, t, prior.meta.features.root).max(100.0 / prior.meta.cm_per_unit);
        let length = path_length(path);
        if length <= 1.25 * per {
            return Ok(None);
        }
        let overlap = (crate::edit::chain::MIN_OVERLAP_S * rate).round() as usize;
        let frac = overlap as f32 / (t - 1) as f32;
        let count = ((length / per - frac) / (1.0 - frac)).ceil().max(2.0) as usize;
        let limit = (crate::edit::chain::MAX_SPAN_S * rate) as usize / (t - overlap);
        if count > limit {
            return Err(RenavError::TooLong(count, limit));
        }
        let seg = length / (count as f32 - (count - 1) as f32 * frac);
        Ok(Some(Plan { count, seg, step: seg * (1.0 - frac), t, overlap, rate }))
    }

    /// Window i's stretch of the path.
    pub(super) fn stretch(&self, path: &[[f32; 2]], i: usize) -> Vec<[f32; 2]> {
        sub_path(path, i as f32 * self.step, i as f32 * self.step + self.seg)
    }

    fn mark(&self, i: usize) -> crate::edit::tto::WindowMark {
        let first = i * (self.t - 1 - self.overlap);
        crate::edit::tto::WindowMark { index: i, count: self.count, first, last: first + self.t - 1 }
    }

    /// The output frame (at `fps`) window i starts at.
    pub(super) fn start(&self, i: usize, fps: f32) -> usize {
        ((i * (self.t - 1 - self.overlap)) as f32 * fps / self.rate).round() as usize
    }
}

/// A path longer than the reference walks in one window: windows chained
/// along it ([`Plan`]), each re-navigating the reference along its stretch,
/// every window starting where the previous stands, cross-faded.
pub(super) fn long(
    prior: &Prior,
    reference: &Motion,
    path: &[[f32; 2]],
    cfg: &RenavConfig,
    cancel: &AtomicBool,
    on_progress: &mut dyn FnMut(&Progress),
) -> Result<Option<Renav>, RenavError> {
    // A reference too short for a window: `renavigate_window` says so.
    let Ok((r30, t)) = window_of(prior, reference) else { return Ok(None) };
    let Some(plan) = Plan::of(prior, &r30, t, path)? else { return Ok(None) };
    let count = plan.count;
    let todo: Vec<usize> = (0..count).collect();
    let solve = |i: usize, report: &mut dyn FnMut(&Progress)| {
        let sub = plan.stretch(path, i);
        let mark = plan.mark(i);
        // Each window from its own earlier codes (where they still fit).
        let cfg = RenavConfig { warm: cfg.warm.get(i).cloned().into_iter().collect(), ..cfg.clone() };
        renavigate_window(prior, reference, &sub, &cfg, cancel, &mut |p| report(&crate::edit::chain::in_window(p, mark)))
    };
    let mut parts: Vec<Option<Renav>> = (0..count).map(|_| None).collect();
    let mut merged = crate::edit::chain::WindowsProgress::new(count, &[]);
    for (i, r) in crate::parallel::run_pieces(&todo, cancel, &mut |p| on_progress(&merged.merge(p)), &solve) {
        parts[i] = Some(r?);
    }
    let parts: Vec<Renav> = parts.into_iter().flatten().collect();
    if parts.len() < count {
        // Cancelled: what was solved, the caller discards it.
        return Ok(parts.into_iter().next());
    }
    let mut out = parts[0].motion.clone();
    let (mut energy, mut iters, mut err) = (0.0, 0, 0.0);
    for (i, r) in parts.iter().enumerate() {
        if i > 0 {
            crate::edit::chain::chain(&mut out, r.motion.clone(), plan.start(i, cfg.fps), &prior.meta.features);
        }
        energy += r.energy;
        iters += r.iters;
        err += r.path_err / count as f32;
    }
    let non_finite_at = parts.iter().find_map(|r| r.non_finite_at);
    let codes = parts.iter().flat_map(|r| r.codes.iter().cloned()).collect();
    let warm_started = parts.iter().map(|r| r.warm_started).sum();
    Ok(Some(Renav { motion: out, energy, iters, path_err: err, non_finite_at, codes, warm_started }))
}
