//! After the optimisation: the predicted root path mapped onto the root
//! keys, and the smooth residual correction that makes every key exact
//! (offsets at the keys blended between neighbours with smoothstep weights,
//! zero slope at each key); plus the key errors before and after.

use glam::{Quat, Vec3};

use super::types::Key;
use crate::motion::features::Decomposed;
use crate::motion::interp::smoothstep;
use crate::motion::rotation::{geodesic as qgeo, quat_to_rotvec, rotvec_to_quat};

/// Offsets defined at sorted key times, blended between neighbours.
pub(super) fn blend(times: &[f32], offs: &[Vec3], t: f32) -> Vec3 {
    if t <= times[0] {
        return offs[0];
    }
    for k in 1..times.len() {
        if t <= times[k] {
            let w = smoothstep((t - times[k - 1]) / (times[k] - times[k - 1]).max(1e-9));
            return offs[k - 1] * (1.0 - w) + offs[k] * w;
        }
    }
    offs[offs.len() - 1]
}

/// Output frame nearest to a key time.
pub(super) fn frame_at(t: f32, fps: f32, frames: usize) -> usize {
    ((t * fps).round() as usize).min(frames - 1)
}

/// Largest rotation error (°) over keyed joints and root error over keyed roots.
#[allow(clippy::too_many_arguments)]
pub(super) fn key_errors(d: &Decomposed, gt: &Decomposed, keys: &[Key], idx: &[usize], times: &[f32], fps: f32, body: &[usize], root: usize) -> (f32, f32) {
    let nj = d.joints;
    let (mut deg, mut pos) = (0f32, 0f32);
    for (k, key) in keys.iter().enumerate() {
        let f = frame_at(times[k], fps, d.frames);
        let g = idx[k];
        let joints: Vec<usize> = key.joints.clone().unwrap_or_else(|| body.to_vec());
        for &j in &joints {
            if j == root {
                deg = deg.max(qgeo(d.root_orient[f], gt.root_orient[g]).to_degrees());
            }
            deg = deg.max(qgeo(d.local[f * nj + j], gt.local[g * nj + j]).to_degrees());
        }
        if key.root {
            pos = pos.max((d.root_pos[f] - gt.root_pos[g]).length());
        }
    }
    (deg, pos)
}

/// Between consecutive root keys, maps the predicted floor path onto the
/// keys with a similarity (rotation + scale about up) per segment, so the
/// path keeps its shape and speed profile instead of absorbing a large
/// constant offset that would make the feet slide. Segments where either
/// displacement is tiny (standing) are left to the offset correction.
pub(super) fn fit_root_path(d: &mut Decomposed, gt: &Decomposed, keys: &[Key], idx: &[usize], times: &[f32], up: Vec3) {
    let fps = d.fps;
    let flat = |v: Vec3| v - up * up.dot(v);
    let at = |t: f32| frame_at(t, fps, d.frames);
    let rooted: Vec<usize> = (0..keys.len()).filter(|&k| keys[k].root).collect();
    let orig = d.root_pos.clone();
    for w in rooted.windows(2) {
        let (ka, kb) = (w[0], w[1]);
        let (fa, fb) = (at(times[ka]), at(times[kb]));
        if fb <= fa {
            continue;
        }
        let (pa, pb) = (flat(orig[fa]), flat(orig[fb]));
        let (ta, tb) = (flat(gt.root_pos[idx[ka]]), flat(gt.root_pos[idx[kb]]));
        let (dp, dt) = (pb - pa, tb - ta);
        if dp.length() < 1.0 || dt.length() < 1.0 {
            continue;
        }
        let rot = Quat::from_rotation_arc(dp.normalize(), dt.normalize());
        let scale = (dt.length() / dp.length()).clamp(0.2, 5.0);
        for (p, &o) in d.root_pos[fa..=fb].iter_mut().zip(&orig[fa..=fb]) {
            *p = ta + rot * (flat(o) - pa) * scale + up * up.dot(o);
        }
    }
}

/// Smooth residual correction: per joint (and for the root orientation and
/// position) the offset needed at each key, blended between keys.
pub(super) fn correct(
    d: &mut Decomposed,
    gt: &Decomposed,
    keys: &[Key],
    idx: &[usize],
    times: &[f32],
    body: &[usize],
    fcfg: &crate::motion::features::FeatureConfig,
) {
    let nj = d.joints;
    let fps = d.fps;
    let keyed = |k: &Key, j: usize| k.joints.as_ref().is_none_or(|js| js.contains(&j));
    let at = |t: f32| frame_at(t, fps, d.frames);
    // Rotation offsets of every body joint.
    for &j in body {
        let offs: Vec<Vec3> = keys
            .iter()
            .enumerate()
            .map(|(k, key)| {
                if !keyed(key, j) {
                    return Vec3::ZERO;
                }
                let p = d.local[at(times[k]) * nj + j];
                quat_to_rotvec(gt.local[idx[k] * nj + j] * p.inverse())
            })
            .collect();
        for f in 0..d.frames {
            let o = blend(times, &offs, f as f32 / fps);
            d.local[f * nj + j] = (rotvec_to_quat(o) * d.local[f * nj + j]).normalize();
        }
    }
    let root = fcfg.root;
    let ooffs: Vec<Vec3> = keys
        .iter()
        .enumerate()
        .map(|(k, key)| if keyed(key, root) { quat_to_rotvec(gt.root_orient[idx[k]] * d.root_orient[at(times[k])].inverse()) } else { Vec3::ZERO })
        .collect();
    fit_root_path(d, gt, keys, idx, times, fcfg.up);
    let at = |t: f32| frame_at(t, fps, d.frames);
    let poffs: Vec<Vec3> = keys.iter().enumerate().map(|(k, key)| if key.root { gt.root_pos[idx[k]] - d.root_pos[at(times[k])] } else { Vec3::ZERO }).collect();
    let mut prev = Quat::IDENTITY;
    for f in 0..d.frames {
        let t = f as f32 / fps;
        d.root_orient[f] = (rotvec_to_quat(blend(times, &ooffs, t)) * d.root_orient[f]).normalize();
        d.root_pos[f] += blend(times, &poffs, t);
        let h = fcfg.heading(d.root_orient[f], prev);
        prev = h;
        d.heading[f] = h;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blend_hits_keys_with_zero_slope() {
        let times = [0.0, 1.0, 3.0];
        let offs = [Vec3::X, Vec3::ZERO, Vec3::Y * 2.0];
        assert_eq!(blend(&times, &offs, 0.0), Vec3::X);
        assert_eq!(blend(&times, &offs, 1.0), Vec3::ZERO);
        assert!((blend(&times, &offs, 3.0) - Vec3::Y * 2.0).length() < 1e-6);
        let h = 1e-3;
        let slope = (blend(&times, &offs, 1.0 + h) - blend(&times, &offs, 1.0)).length() / h;
        assert!(slope < 1e-2, "{slope}");
        assert!((blend(&times, &offs, 2.0) - Vec3::Y).length() < 1e-6);
    }
}
