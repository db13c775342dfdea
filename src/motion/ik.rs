//! Pose edits on one frame: analytic two-bone IK, world-space joint
//! rotation and root moves. Shared by foot cleanup and the studio's gizmos.

use glam::{Quat, Vec3};

use super::skeleton::Motion;

/// Rotates `top` and `mid` so that `end` reaches `target` (clamped to the
/// chain's reach). The end joint keeps its world orientation.
///
/// Computed in f64: for a nearly straight limb (a standing leg) the knee's
/// bend axis is the cross product of two almost parallel bones and its
/// angle an arccosine near −1, where f32 left a planted foot half a
/// millimetre off its pin on some frames.
pub fn two_bone(m: &mut Motion, f: usize, top: usize, mid: usize, end: usize, target: Vec3) {
    use glam::{DQuat, DVec3};
    let (p, r) = m.frame_world(f);
    let (a, b, c) = (p[top].as_dvec3(), p[mid].as_dvec3(), p[end].as_dvec3());
    let target = target.as_dvec3();
    let (l1, l2) = ((b - a).length(), (c - b).length());
    if l1 < 1e-6 || l2 < 1e-6 || !target.is_finite() {
        return;
    }
    let d = (target - a).length().clamp((l1 - l2).abs() + 1e-4, l1 + l2 - 1e-4);
    let cur = ((a - b).normalize()).dot((c - b).normalize()).clamp(-1.0, 1.0).acos();
    let want = ((l1 * l1 + l2 * l2 - d * d) / (2.0 * l1 * l2)).clamp(-1.0, 1.0).acos();
    let q64 = |q: Quat| q.as_dquat();
    let mut axis = (c - a).cross(b - a);
    let chain = c - a;
    if axis.length() < 1e-6 * chain.length().max(1e-6) * l1 {
        // A straight chain: bend about the top joint's own x axis (a knee's
        // hinge), unless that lies along the chain.
        axis = q64(r[top]) * DVec3::X;
        if axis.cross(chain).length() < 1e-3 * chain.length() {
            axis = chain.cross(target - a);
        }
        if axis.length() < 1e-9 {
            axis = chain.any_orthogonal_vector();
        }
        // Bend a straight chain the way it always bent (a knee forward).
        axis = -axis;
    }
    let axis = axis.normalize();
    // A positive turn about (c − a) × (b − a) opens the middle angle (moves
    // the lower bone away from the upper), so turning by want − cur gives
    // the angle `want`. (For a straight chain either sign bends it.)
    let dk = DQuat::from_axis_angle(axis, want - cur);
    let c2 = b + dk * (c - b);
    let dir = target - a;
    let dh = if dir.length() > 1e-9 { DQuat::from_rotation_arc((c2 - a).normalize(), dir.normalize()) } else { DQuat::IDENTITY };
    let parent_top = m.skeleton.joints[top].parent.map_or(DQuat::IDENTITY, |q| q64(r[q]));
    let (wt, wm, we) = (q64(r[top]), q64(r[mid]), q64(r[end]));
    let nj = m.joints();
    let wm_new = dh * dk * wm;
    let wt_new = dh * wt;
    m.rotations[f * nj + top] = (parent_top.inverse() * wt_new).normalize().as_quat();
    m.rotations[f * nj + mid] = (wt_new.inverse() * wm_new).normalize().as_quat();
    m.rotations[f * nj + end] = (wm_new.inverse() * we).normalize().as_quat();
}

/// Applies a world-space rotation `delta` to joint `j` at frame `f` (its children follow).
pub fn rotate_world(m: &mut Motion, f: usize, j: usize, delta: Quat) {
    let parent = m.skeleton.joints[j].parent.map_or(Quat::IDENTITY, |q| m.world_rotation(f, q));
    let world = m.world_rotation(f, j);
    let nj = m.joints();
    m.rotations[f * nj + j] = (parent.inverse() * delta * world).normalize();
}

/// Moves joint `j` (normally the root) by a world-space offset at frame `f`.
pub fn translate_world(m: &mut Motion, f: usize, j: usize, delta: Vec3) {
    let parent = m.skeleton.joints[j].parent.map_or(Quat::IDENTITY, |q| m.world_rotation(f, q));
    let nj = m.joints();
    m.translations[f * nj + j] += parent.inverse() * delta;
}

/// The two ancestors of `j` that an IK drag of `j` bends, when `j` ends a
/// limb (its parent has no other child, like elbow→wrist).
pub fn limb_chain(m: &Motion, j: usize) -> Option<(usize, usize)> {
    let mid = m.skeleton.joints[j].parent?;
    let top = m.skeleton.joints[mid].parent?;
    (m.skeleton.children(mid).len() == 1).then_some((top, mid))
}

/// Moves joint `j` of frame `f` toward the world point `target` the way a
/// drag in the viewport should: the root translates, the end of a limb
/// bends its two ancestors (two-bone IK), any other joint swings its parent.
pub fn reach(m: &mut Motion, f: usize, j: usize, target: Vec3) {
    let w = m.fk();
    let cur = w.frame_positions(f)[j];
    match (m.skeleton.joints[j].parent, limb_chain(m, j)) {
        (None, _) => translate_world(m, f, j, target - cur),
        (Some(_), Some((top, mid))) => two_bone(m, f, top, mid, j, target),
        (Some(p), None) => {
            let pp = w.frame_positions(f)[p];
            let (a, b) = ((cur - pp).normalize_or_zero(), (target - pp).normalize_or_zero());
            if a != Vec3::ZERO && b != Vec3::ZERO {
                rotate_world(m, f, p, Quat::from_rotation_arc(a, b));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::motion::rotation::Axis;
    use crate::motion::skeleton::{Joint, Skeleton};

    fn arm() -> Motion {
        let ch = vec![
            crate::motion::skeleton::Channel::Rotation(Axis::Z),
            crate::motion::skeleton::Channel::Rotation(Axis::X),
            crate::motion::skeleton::Channel::Rotation(Axis::Y),
        ];
        let mut joints = vec![Joint { name: "root".into(), parent: None, offset: Vec3::ZERO, channels: ch.clone() }];
        for (i, n) in ["shoulder", "elbow", "wrist"].iter().enumerate() {
            joints.push(Joint {
                name: n.to_string(),
                parent: Some(i),
                offset: if i == 0 { Vec3::ZERO } else { Vec3::new(10.0, 0.0, 0.0) },
                channels: ch.clone(),
            });
        }
        let translations = joints.iter().map(|j| j.offset).collect();
        let skeleton = Skeleton { joints, end_sites: vec![] };
        Motion { skeleton, fps: 30.0, rotations: vec![Quat::IDENTITY; 4], translations }
    }

    #[test]
    fn two_bone_reaches_a_reachable_target_and_keeps_the_hand() {
        let mut m = arm();
        let target = Vec3::new(8.0, 9.0, 3.0);
        let hand = m.fk().frame_rotations(0)[3];
        two_bone(&mut m, 0, 1, 2, 3, target);
        let w = m.fk();
        assert!((w.frame_positions(0)[3] - target).length() < 1e-3, "{:?}", w.frame_positions(0)[3]);
        assert!(w.frame_rotations(0)[3].angle_between(hand) < 1e-4);
        // Bone lengths are untouched.
        assert!(((w.frame_positions(0)[2] - w.frame_positions(0)[1]).length() - 10.0).abs() < 1e-4);
    }

    #[test]
    fn two_bone_reaches_from_a_slightly_bent_chain_both_ways() {
        for bend in [0.05f32, -0.05, 0.6, -0.6] {
            for target in [Vec3::new(8.0, 9.0, 3.0), Vec3::new(15.0, -4.0, 2.0), Vec3::new(2.0, 3.0, -6.0)] {
                let mut m = arm();
                m.rotations[2] = Quat::from_rotation_z(bend);
                two_bone(&mut m, 0, 1, 2, 3, target);
                let p = m.fk().frame_positions(0)[3];
                assert!((p - target).length() < 1e-3, "bend {bend}, target {target}: reached {p}");
            }
        }
    }

    #[test]
    fn unreachable_targets_stretch_towards_them_and_nan_is_ignored() {
        let mut m = arm();
        two_bone(&mut m, 0, 1, 2, 3, Vec3::new(0.0, 100.0, 0.0));
        let p = m.fk().frame_positions(0)[3];
        assert!((p - Vec3::new(0.0, 20.0, 0.0)).length() < 0.1, "{p}");
        let before = m.rotations.clone();
        two_bone(&mut m, 0, 1, 2, 3, Vec3::NAN);
        assert_eq!(before, m.rotations);
    }

    #[test]
    fn world_rotation_and_translation_edits() {
        let mut m = arm();
        rotate_world(&mut m, 0, 2, Quat::from_rotation_z(std::f32::consts::FRAC_PI_2));
        let p = m.fk().frame_positions(0)[3];
        assert!((p - Vec3::new(10.0, 10.0, 0.0)).length() < 1e-4, "{p}");
        translate_world(&mut m, 0, 0, Vec3::new(1.0, 2.0, 3.0));
        assert!((m.fk().frame_positions(0)[0] - Vec3::new(1.0, 2.0, 3.0)).length() < 1e-5);
        assert_eq!(limb_chain(&m, 3), Some((1, 2)));
    }
}
