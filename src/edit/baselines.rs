//! Classic in-betweening baselines, shown side by side with the prior.

use glam::Vec3;

use crate::motion::rotation::{quat_to_rotvec, rotvec_to_quat};
use crate::motion::skeleton::Motion;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BaselineError {
    #[error("need at least two keys, got {0}")]
    TooFewKeys(usize),
    #[error("key frame {0} is outside the clip (0..{1})")]
    KeyOutside(usize, usize),
    #[error("gap of {gap} frames after frame {start} does not fit in a clip of {frames} frames")]
    GapOutside { start: usize, gap: usize, frames: usize },
    #[error("transition needs at least 2 frames before the gap")]
    TooShort,
}

/// Per-joint quaternion SLERP and linear translations between the key frames
/// of `m` (the frames listed in `keys` are kept, everything between them is
/// replaced); frames outside the first and last key hold those keys.
pub fn slerp_inbetween(m: &Motion, keys: &[usize]) -> Result<Motion, BaselineError> {
    let mut keys = keys.to_vec();
    keys.sort_unstable();
    keys.dedup();
    if keys.len() < 2 {
        return Err(BaselineError::TooFewKeys(keys.len()));
    }
    let n = m.frames();
    if let Some(&k) = keys.iter().find(|&&k| k >= n) {
        return Err(BaselineError::KeyOutside(k, n));
    }
    Ok(crate::motion::interp::slerp_keys(m, &keys))
}

/// Bollo's (GDC 2016) quintic: decays offset `x0` with velocity `v0` to zero
/// value, velocity and acceleration at `t1`.
pub fn inertialize_scalar(x0: f32, v0: f32, t1: f32, t: f32) -> f32 {
    if t >= t1 || t1 <= 0.0 {
        return 0.0;
    }
    // Moving away from zero would overshoot: drop the velocity then.
    let v0 = if x0 != 0.0 && v0 * x0 > 0.0 { 0.0 } else { v0 };
    // Bollo bounds t1 so the curve does not overshoot.
    let t1 = if v0 != 0.0 && x0 != 0.0 { t1.min((-5.0 * x0 / v0).max(1e-3)) } else { t1 };
    if t >= t1 {
        return 0.0;
    }
    let a0 = (-8.0 * v0 * t1 - 20.0 * x0) / (t1 * t1);
    let a0 = if x0 >= 0.0 { a0.max(0.0) } else { a0.min(0.0) };
    let a = -(a0 * t1 * t1 + 6.0 * v0 * t1 + 12.0 * x0) / (2.0 * t1.powi(5));
    let b = (3.0 * a0 * t1 * t1 + 16.0 * v0 * t1 + 30.0 * x0) / (2.0 * t1.powi(4));
    let c = -(3.0 * a0 * t1 * t1 + 12.0 * v0 * t1 + 20.0 * x0) / (2.0 * t1.powi(3));
    a * t.powi(5) + b * t.powi(4) + c * t.powi(3) + 0.5 * a0 * t * t + v0 * t + x0
}

fn decay3(x0: Vec3, v0: Vec3, t1: f32, t: f32) -> Vec3 {
    Vec3::new(inertialize_scalar(x0.x, v0.x, t1, t), inertialize_scalar(x0.y, v0.y, t1, t), inertialize_scalar(x0.z, v0.z, t1, t))
}

/// Clip-to-clip transition by inertialization: the frames `start+1 ..=
/// start+gap` of `m` are replaced. Inside the gap the target is the first
/// frame after it (held), translations follow a straight line between the
/// two ends, and the offset of the source's last frame (value and velocity)
/// decays to zero with Bollo's quintic by the end of the gap.
pub fn inertialize_gap(m: &Motion, start: usize, gap: usize) -> Result<Motion, BaselineError> {
    let n = m.frames();
    let end = start + gap + 1;
    if end >= n {
        return Err(BaselineError::GapOutside { start, gap, frames: n });
    }
    if start < 1 {
        return Err(BaselineError::TooShort);
    }
    let nj = m.joints();
    let mut out = m.clone();
    let t1 = (gap + 1) as f32;
    for j in 0..nj {
        let (qa, qa_prev, qb) = (m.rot(start, j), m.rot(start - 1, j), m.rot(end, j));
        let x0 = quat_to_rotvec(qa * qb.inverse());
        let prev = quat_to_rotvec(qa_prev * qb.inverse());
        let v0 = x0 - prev;
        let (ta, ta_prev, tb) = (m.trans(start, j), m.trans(start - 1, j), m.trans(end, j));
        // Offset relative to the straight line from the source to the target.
        let line_v = (tb - ta) / t1;
        let tv0 = (ta - ta_prev) - line_v;
        for k in 1..=gap {
            let t = k as f32;
            let off = decay3(x0, v0, t1, t);
            out.rotations[(start + k) * nj + j] = (rotvec_to_quat(off) * qb).normalize();
            let line = ta.lerp(tb, t / t1);
            out.translations[(start + k) * nj + j] = line + decay3(Vec3::ZERO, tv0, t1, t);
        }
    }
    Ok(out)
}

/// The SLERP baseline for one gap, for symmetry with [`inertialize_gap`].
pub fn slerp_gap(m: &Motion, start: usize, gap: usize) -> Result<Motion, BaselineError> {
    let end = start + gap + 1;
    if end >= m.frames() {
        return Err(BaselineError::GapOutside { start, gap, frames: m.frames() });
    }
    let keys: Vec<usize> = (0..m.frames()).filter(|&f| f <= start || f >= end).collect();
    slerp_inbetween(m, &keys)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::motion::rotation::geodesic;
    use crate::motion::skeleton::{Joint, Skeleton};
    use glam::Quat;

    fn clip(frames: usize, f: impl Fn(usize) -> (Quat, Vec3)) -> Motion {
        let skeleton = Skeleton { joints: vec![Joint { name: "Hips".into(), parent: None, offset: Vec3::ZERO, channels: vec![] }], end_sites: vec![] };
        let (rotations, translations) = (0..frames).map(f).unzip();
        Motion { skeleton, fps: 30.0, rotations, translations }
    }

    #[test]
    fn slerp_interpolates_halfway() {
        let m = clip(11, |f| (Quat::from_rotation_y(f as f32 * 0.1), Vec3::new(f as f32, 0.0, 0.0)));
        let mut wild = m.clone();
        wild.rotations[5] = Quat::from_rotation_x(2.0);
        let out = slerp_inbetween(&wild, &[0, 10]).unwrap();
        assert!(geodesic(out.rot(5, 0), Quat::from_rotation_y(0.5)) < 1e-5);
        assert!((out.trans(5, 0).x - 5.0).abs() < 1e-5);
        assert!(geodesic(out.rot(10, 0), Quat::from_rotation_y(1.0)) < 1e-6);
    }

    #[test]
    fn slerp_rejects_bad_keys() {
        let m = clip(5, |_| (Quat::IDENTITY, Vec3::ZERO));
        assert_eq!(slerp_inbetween(&m, &[2]).unwrap_err(), BaselineError::TooFewKeys(1));
        assert_eq!(slerp_inbetween(&m, &[0, 9]).unwrap_err(), BaselineError::KeyOutside(9, 5));
    }

    #[test]
    fn quintic_reaches_zero_smoothly() {
        let (x0, v0, t1) = (1.0, -0.05, 10.0);
        assert!((inertialize_scalar(x0, v0, t1, 0.0) - x0).abs() < 1e-6);
        assert!(inertialize_scalar(x0, v0, t1, t1).abs() < 1e-6);
        let d = (inertialize_scalar(x0, v0, t1, 1e-3) - x0) / 1e-3;
        assert!((d - v0).abs() < 1e-2, "{d}");
        // Monotone decay, no overshoot.
        let vals: Vec<f32> = (0..=10).map(|t| inertialize_scalar(x0, v0, t1, t as f32)).collect();
        assert!(vals.windows(2).all(|w| w[1] <= w[0] + 1e-6), "{vals:?}");
    }

    #[test]
    fn inertialization_starts_at_source_and_lands_on_target() {
        // The source turns at 0.1 rad/frame, the target is a fixed pose.
        let m =
            clip(20, |f| if f <= 5 { (Quat::from_rotation_y(f as f32 * 0.1), Vec3::ZERO) } else { (Quat::from_rotation_y(1.0), Vec3::new(0.0, 0.0, 10.0)) });
        let out = inertialize_gap(&m, 5, 8).unwrap();
        // The first gap frame continues near the source's velocity.
        let a = geodesic(out.rot(6, 0), Quat::from_rotation_y(0.6));
        assert!(a < 0.05, "{a}");
        // The gap ends continuous with the target.
        assert!(geodesic(out.rot(13, 0), Quat::from_rotation_y(1.0)) < 0.02);
        assert!((out.trans(13, 0).z - 10.0).abs() < 1.5);
        assert!(inertialize_gap(&m, 15, 8).is_err());
    }
}
