//! SLERP between key frames: the in-between every solve starts from (and
//! the baseline it is measured against), in the motion core so training and
//! editing build it the same way.

use super::rotation::slerp;
use super::skeleton::Motion;

/// Per-joint quaternion SLERP and linear translations between the key frames
/// of `m`; frames outside the first and last key hold those keys. `keys`:
/// sorted, distinct frames of `m`, at least one.
pub fn slerp_keys(m: &Motion, keys: &[usize]) -> Motion {
    assert!(!keys.is_empty() && keys.windows(2).all(|w| w[0] < w[1]) && keys[keys.len() - 1] < m.frames(), "slerp_keys: keys {keys:?}");
    let n = m.frames();
    let nj = m.joints();
    let mut out = m.clone();
    for f in 0..n {
        let seg = keys.windows(2).find(|w| f >= w[0] && f <= w[1]);
        let (a, b, t) = match seg {
            Some(w) => (w[0], w[1], (f - w[0]) as f32 / (w[1] - w[0]) as f32),
            None if f < keys[0] => (keys[0], keys[0], 0.0),
            None => (keys[keys.len() - 1], keys[keys.len() - 1], 0.0),
        };
        for j in 0..nj {
            out.rotations[f * nj + j] = slerp(m.rot(a, j), m.rot(b, j), t);
            out.translations[f * nj + j] = m.trans(a, j).lerp(m.trans(b, j), t);
        }
    }
    out
}

/// 3x² − 2x³ on [0, 1] (clamped): the weight of every blend between keys and
/// windows, with zero slope at both ends, so a blend starts and ends without
/// a kink.
pub fn smoothstep(x: f32) -> f32 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}
