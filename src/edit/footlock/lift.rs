//! The foot cleanup's second half: a foot dragged along the floor beside the
//! stance foot is lifted in a low arc, so a shuffle steps instead of sliding.

use std::ops::Range;

use glam::Vec3;

use super::{FootLockConfig, KneeMotion, Leg, knee_motion, runs, two_bone};
use crate::motion::skeleton::Motion;

/// The most a lift arc accelerates the foot (cm/s²; 1 cm/frame² at 30 fps,
/// about what the decoded swing feet do already).
const LIFT_ACCEL_CM_S2: f32 = 900.0;

/// Lifts the runs of frames where `leg` drags along the floor without being
/// the stance foot: an arc up to `cfg.swing_lift` of its contact height above
/// rest, through two-bone IK, never lowering a foot that is higher already,
/// faded out at the keys; an arc the knee would snap for is tried at half
/// and a quarter of its height, then dropped.
#[allow(clippy::too_many_arguments)]
pub(super) fn lift_swings(
    mut out: Motion,
    leg: &Leg,
    track: &[(f32, f32)],
    contact: &[bool],
    up: Vec3,
    cm: f32,
    cfg: &FootLockConfig,
    own: KneeMotion,
    key_weight: &dyn Fn(usize) -> f32,
) -> Motion {
    let n = track.len();
    let dragging = |f: usize| !contact[f] && track[f].0 < leg.threshold_cm * cfg.flat_fraction && track[f].1 > cfg.max_speed_cm_s;
    let peak = cfg.swing_lift * leg.threshold_cm;
    for Range { start: s, end: e } in runs(n, dragging) {
        if e - s < 2 {
            continue;
        }
        // An arc of height P over L + 1 frames accelerates the foot by up
        // to P (π / (L + 1))²: a short run gets a lower arc.
        let accel = LIFT_ACCEL_CM_S2 / (out.fps * out.fps);
        let peak = peak.min(accel * ((e - s + 1) as f32 / std::f32::consts::PI).powi(2));
        // The whole arc, else half or a quarter of it, else none.
        for peak in [peak, 0.5 * peak, 0.25 * peak] {
            let mut trial = out.clone();
            for g in s..e {
                let arc = peak * (std::f32::consts::PI * (g - s + 1) as f32 / (e - s + 1) as f32).sin();
                let now = trial.frame_world_positions(g)[leg.ankle];
                let h = (up.dot(now) - leg.rest) * cm;
                let dh = (arc - h).max(0.0) * key_weight(g);
                if dh > 0.0 {
                    two_bone(&mut trial, g, leg, now + up * (dh / cm));
                }
            }
            if knee_motion(&trial, leg, s.saturating_sub(2), (e + 2).min(n)).within(own, cfg, cm, out.fps) {
                out = trial;
                break;
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::super::test_rigs::shuffle_clip;
    use super::super::{FootLockConfig, clean};
    use crate::motion::skeleton::Motion;
    use crate::rig::feet::FootConfig;
    use glam::Vec3;

    /// The stance foot of a shuffle is pinned; the foot dragged along the
    /// floor beside it is lifted in an arc, only upward, keys untouched.
    #[test]
    fn a_dragged_foot_is_lifted_and_the_stance_foot_pinned() {
        let m = shuffle_clip();
        let feet = FootConfig::detect(&[&m], Vec3::Y);
        let keys = [0, 24];
        let out = clean(&m, &feet, 1.0, &FootLockConfig::default(), &keys);
        for &k in &keys {
            assert_eq!(out.frame_rotations(k), m.frame_rotations(k), "key {k} moved");
        }
        let (w0, w) = (m.fk(), out.fk());
        let rest = feet.rest_height[feet.joints.iter().position(|&j| j == 6).unwrap()];
        let mut highest = 0f32;
        for f in 0..25 {
            let (a, b) = (w0.frame_positions(f)[6], w.frame_positions(f)[6]);
            assert!(b.y >= a.y - 1e-3, "frame {f}: the dragged foot went down");
            assert!(Vec3::new(b.x - a.x, 0.0, b.z - a.z).length() < 1e-2, "frame {f}: the dragged foot moved sideways");
            highest = highest.max(b.y - rest);
        }
        assert!(highest > 3.0, "the dragged foot rose {highest} cm");
        // The left foot (the slower) goes from one key's spot to the other's.
        let (a, b) = (w0.frame_positions(0)[3], w0.frame_positions(24)[3]);
        for f in 5..20 {
            let off = w.frame_positions(f)[3] - a.lerp(b, f as f32 / 24.0);
            assert!(Vec3::new(off.x, 0.0, off.z).length() < 0.05, "frame {f}: {off}");
        }
        let k = feet.joints.iter().position(|&j| j == 6).unwrap();
        let right = FootConfig { joints: vec![6], threshold_cm: vec![feet.threshold_cm[k]], rest_height: vec![rest], up: Vec3::Y };
        let fs = |x: &Motion| crate::rig::feet::foot_skating(x, &right, 1.0);
        assert!(fs(&out) < 0.8 * fs(&m), "{} → {}", fs(&m), fs(&out));
        // With the lift off the dragged foot stays on the floor.
        let flat = clean(&m, &feet, 1.0, &FootLockConfig { swing_lift: 0.0, ..Default::default() }, &keys);
        assert!((0..25).all(|f| (flat.fk().frame_positions(f)[6].y - w0.frame_positions(f)[6].y).abs() < 1e-3));
    }
}
