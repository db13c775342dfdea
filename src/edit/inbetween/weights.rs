//! What each key tells the solve: the key encoder's mask of keyed joints,
//! and how much each key weighs in the energy.

use super::types::Key;
use crate::model::prior::Prior;

/// Which joints each model-rate frame of the window keys (the key encoder's mask).
pub(super) fn key_mask(prior: &Prior, keys: &[Key], key_t: &[f32]) -> crate::model::keyenc::KeyMask {
    let root = prior.meta.features.root;
    let mut m = crate::model::keyenc::KeyMask::new(prior.window(), prior.meta.config.joints);
    for (k, &t) in keys.iter().zip(key_t) {
        let f = (t * prior.meta.fps).round() as usize;
        let orient = k.joints.as_ref().is_none_or(|js| js.contains(&root));
        m.key(f, k.joints.as_deref(), orient);
    }
    m
}

/// Frames over which a key's weight falls by e, counted from the gap.
const KEY_FALLOFF: f32 = 2.0;

/// exp(−(d − 1)/falloff) for a key d frames from the nearest unkeyed frame
/// of the span (1 when every frame is keyed).
pub(super) fn key_weights(idx: &[usize], frames: usize) -> Vec<f32> {
    let keyed: std::collections::HashSet<usize> = idx.iter().copied().collect();
    let free: Vec<usize> = (0..frames).filter(|f| !keyed.contains(f)).collect();
    idx.iter()
        .map(|&k| match free.iter().map(|&f| f.abs_diff(k)).min() {
            Some(d) => (-((d as f32 - 1.0) / KEY_FALLOFF)).exp(),
            None => 1.0,
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_next_to_the_gap_weigh_most() {
        // Sparse keys: every key borders unkeyed frames.
        assert!(key_weights(&[0, 10, 20], 21).iter().all(|&w| w == 1.0));
        // A clip in-between: context 0..=9 and 20..=29 around a 10-frame gap.
        let idx: Vec<usize> = (0..10).chain(20..30).collect();
        let w = key_weights(&idx, 30);
        assert_eq!(w[9], 1.0);
        assert_eq!(w[10], 1.0);
        assert!(w[0] < w[5] && w[5] < w[9], "{w:?}");
        assert!(w[19] < w[15] && w[15] < w[10], "{w:?}");
        assert!((w[8] - (-1.0 / KEY_FALLOFF).exp()).abs() < 1e-6);
        // Every frame keyed: nothing to favour.
        assert!(key_weights(&[0, 1, 2], 3).iter().all(|&w| w == 1.0));
    }
}
