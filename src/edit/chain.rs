//! Windows joined into longer motions: where the windows of a long span
//! start, how each is placed where the motion before it stands and
//! cross-faded into it, and how a window's progress reports count in the
//! whole. Shared by the long in-betweens, re-navigation and blending, below
//! all of them.

use super::tto::{Progress, WindowMark};
use crate::motion::interp::smoothstep;
use crate::motion::rotation::slerp;
use crate::motion::skeleton::Motion;

/// Neighbouring windows overlap by at least this much where keys allow.
pub const MIN_OVERLAP_S: f32 = 1.0;

/// The longest span solved (10 minutes): memory and time grow with it.
pub const MAX_SPAN_S: f32 = 600.0;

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

/// Cross-fades `next` (starting at output frame `start`) into `out`, which
/// covers frames up to `out.frames()`; frames after the overlap are appended.
pub fn crossfade(out: &mut Motion, next: &Motion, start: usize) {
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

/// The reports of windows solved at once, merged for the one progress bar:
/// each report's `done_all` becomes the iterations done over all windows so
/// far. Without it a window's first report counts every window before it as
/// done (its `done_before`), and with all windows started together the bar
/// jumps to the last one's share at once.
pub struct WindowsProgress {
    done: Vec<usize>,
    /// Windows that need no solve (their answers are cached): counted as done.
    cached: Vec<bool>,
}

impl WindowsProgress {
    pub fn new(count: usize, cached: &[usize]) -> Self {
        WindowsProgress { done: vec![0; count], cached: (0..count).map(|i| cached.contains(&i)).collect() }
    }

    /// A report of one window ([`in_window`]'s marks), as the whole's.
    pub fn merge(&mut self, p: &Progress) -> Progress {
        let Some(w) = p.stage.window.filter(|w| w.index < self.done.len()) else { return p.clone() };
        let per = p.stage.total / w.count.max(1);
        // This window's own iterations: its `done_all` where its answers run
        // at once, else the stages before this one plus this one's.
        let own = p.stage.done_all.unwrap_or(p.stage.done_before.saturating_sub(w.index * per) + p.iter.min(p.stage.iters)).min(per);
        self.done[w.index] = self.done[w.index].max(own);
        let mut stage = p.stage;
        stage.done_all = Some(self.done.iter().zip(&self.cached).map(|(&d, &c)| if c { per } else { d }).sum());
        Progress { stage, ..p.clone() }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn windows_solved_at_once_count_each_windows_work() {
        use super::super::tto::Stage;
        let one = Stage { name: "re-navigation", iters: 100, answers: 1, total: 100, ..Default::default() };
        let report = |index: usize, iter: usize| {
            let z = candle_core::Tensor::zeros(1, candle_core::DType::F32, &candle_core::Device::Cpu).unwrap();
            let p = Progress { iter, loss: 0.0, terms: vec![], z_l: z.clone(), z_g: z, stage: one };
            in_window(&p, WindowMark { index, count: 4, first: 0, last: 0 })
        };
        let mut w = WindowsProgress::new(4, &[]);
        // The last window's first report: a 40th of its share, not three quarters.
        let p = w.merge(&report(3, 10));
        assert!((p.stage.fraction(p.iter) - 0.025).abs() < 1e-6, "{}", p.stage.fraction(p.iter));
        w.merge(&report(0, 50));
        // Window 1 comes from the cache.
        let mut w = WindowsProgress { cached: vec![false, true, false, false], ..w };
        let p = w.merge(&report(2, 99));
        // 10 + 50 + 100 (cached) + 99 of 400; a stale report moves nothing back.
        assert!((p.stage.fraction(p.iter) - 259.0 / 400.0).abs() < 1e-6);
        let p = w.merge(&report(0, 20));
        assert!((p.stage.fraction(p.iter) - 259.0 / 400.0).abs() < 1e-6);
        // Reports of no window pass through.
        let z = candle_core::Tensor::zeros(1, candle_core::DType::F32, &candle_core::Device::Cpu).unwrap();
        let plain = Progress { iter: 5, loss: 0.0, terms: vec![], z_l: z.clone(), z_g: z, stage: one };
        assert_eq!(w.merge(&plain).stage, one);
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
