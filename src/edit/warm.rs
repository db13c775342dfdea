//! A few iterations of the tasks the studio runs, once, right after the
//! model loads: the first edit of a process otherwise paid for the
//! allocator's fresh memory (the kernel backing it page by page), measured
//! as a first re-navigation result 70–190 ms late in about a third of fresh
//! processes against 20–50 ms in a process that had solved once. The
//! studio's worker does this while the user looks at the window, and the
//! benchmarks, which time an edit in a running studio, do it first too.

use std::sync::atomic::AtomicBool;

use crate::edit::inbetween::{InbetweenConfig, Key};
use crate::edit::renav::{RenavConfig, renavigate, tto_schedule};
use crate::edit::tasks::inbetween;
use crate::edit::tto::TtoConfig;
use crate::model::prior::Prior;

/// Runs a 4-iteration in-between and re-navigation of a sampled window;
/// what they return is dropped and a failure only skips the rest (the
/// task itself will report it when the user asks for it).
pub fn warm_up(prior: &Prior) {
    let cancel = AtomicBool::new(false);
    let Ok(clip) = crate::edit::sample::sample(prior, prior.window(), prior.meta.fps, 1) else { return };
    let keys: Vec<Key> = (0..clip.frames()).step_by(20).map(Key::full).collect();
    let cfg = InbetweenConfig { tto: TtoConfig { iters: 4, ..Default::default() }, root_iters: 2, ..Default::default() };
    let _ = inbetween(prior, &clip, None, &keys, &cfg, &cancel, &mut |_| {});
    if prior.gmp.is_some() {
        let w = clip.fk();
        let root = prior.meta.features.root;
        let (a, b) = (w.frame_positions(0)[root], w.frame_positions(clip.frames() - 1)[root]);
        let path = [[a.x, a.z], [b.x + 1.0, b.z + 1.0]];
        let cfg = RenavConfig { tto: tto_schedule(4), ..RenavConfig::default() };
        let _ = renavigate(prior, &clip, &path, &cfg, &cancel, &mut |_| {});
    }
}
