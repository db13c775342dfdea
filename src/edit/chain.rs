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

#[cfg(test)]
mod tests {
    use super::*;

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
