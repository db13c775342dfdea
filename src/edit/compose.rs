//! Placing and joining clips: turn a clip about the up axis and move it on
//! the floor so a given frame's root stands at a given place and heading,
//! and lay two clips end to end with a gap for clip in-betweening.

use glam::{Quat, Vec3};

use crate::motion::Motion;
use crate::motion::features::FeatureConfig;
use crate::motion::rotation::heading;

/// The root's heading (rotation about up) at frame `f`.
pub fn root_heading(m: &Motion, cfg: &FeatureConfig, f: usize) -> Quat {
    heading(m.fk().frame_rotations(f)[cfg.root], cfg.forward, cfg.up).unwrap_or(Quat::IDENTITY)
}

/// Rotates and translates the whole clip so that frame `f`'s root has
/// heading `to_heading` and stands over `to_pos` (height kept). The feature
/// root (the hips) is moved in its parent's frame, so a fixed origin joint
/// above it (the training rig's `joint_Root`) stays where it is, as the
/// model and the data expect.
pub fn place(m: &mut Motion, cfg: &FeatureConfig, f: usize, to_pos: Vec3, to_heading: Quat) {
    if f >= m.frames() || cfg.root >= m.joints() {
        return;
    }
    let up = cfg.up;
    let turn = to_heading * root_heading(m, cfg, f).inverse();
    let w = m.fk();
    let pivot = w.frame_positions(f)[cfg.root];
    let shift = to_pos - pivot;
    let shift = shift - up * up.dot(shift);
    let nj = m.joints();
    let r = cfg.root;
    let parent = m.skeleton.joints[r].parent;
    for k in 0..m.frames() {
        let (pw, pp) = match parent {
            Some(p) => (w.frame_rotations(k)[p], w.frame_positions(k)[p]),
            None => (Quat::IDENTITY, Vec3::ZERO),
        };
        let world_rot = (turn * w.frame_rotations(k)[r]).normalize();
        let world_pos = turn * (w.frame_positions(k)[r] - pivot) + pivot + shift;
        let i = k * nj + r;
        m.rotations[i] = (pw.inverse() * world_rot).normalize();
        m.translations[i] = pw.inverse() * (world_pos - pp);
    }
}

/// A then B with `gap` empty frames between (held poses, to be in-betweened):
/// B is resampled to A's rate and placed where A's root would be after the
/// gap at A's final velocity, facing A's final heading. Returns the clip and
/// the frame range of the gap.
pub fn join(a: &Motion, b: &Motion, gap: usize, cfg: &FeatureConfig) -> Option<(Motion, std::ops::Range<usize>)> {
    if !a.skeleton.same_topology(&b.skeleton) || a.frames() < 2 || b.frames() < 1 {
        return None;
    }
    let mut b = if (b.fps - a.fps).abs() > 1e-3 { b.resample(a.fps) } else { b.clone() };
    let n = a.frames();
    let wa = a.fk();
    let (p1, p0) = (wa.frame_positions(n - 1)[cfg.root], wa.frame_positions(n - 2)[cfg.root]);
    let vel = p1 - p0;
    let vel = vel - cfg.up * cfg.up.dot(vel);
    place(&mut b, cfg, 0, p1 + vel * (gap + 1) as f32, root_heading(a, cfg, n - 1));
    let nj = a.joints();
    let mut out = a.clone();
    let last_r = a.frame_rotations(n - 1).to_vec();
    let last_t = a.frame_translations(n - 1).to_vec();
    for _ in 0..gap {
        out.rotations.extend_from_slice(&last_r);
        out.translations.extend_from_slice(&last_t);
    }
    out.rotations.extend_from_slice(&b.rotations);
    out.translations.extend_from_slice(&b.translations);
    debug_assert_eq!(out.rotations.len(), out.frames() * nj);
    Some((out, n..n + gap))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::motion::rotation::Axis;
    use crate::motion::skeleton::{Channel, Joint, Skeleton};

    fn walker(frames: usize, speed: f32, yaw: f32) -> Motion {
        let rot = vec![Channel::Rotation(Axis::Z), Channel::Rotation(Axis::X), Channel::Rotation(Axis::Y)];
        let mut pos = vec![Channel::Position(Axis::X), Channel::Position(Axis::Y), Channel::Position(Axis::Z)];
        pos.extend(rot.clone());
        let joints = vec![
            Joint { name: "Hips".into(), parent: None, offset: Vec3::ZERO, channels: pos },
            Joint { name: "UpperLeg_L".into(), parent: Some(0), offset: Vec3::new(10.0, 0.0, 0.0), channels: rot.clone() },
            Joint { name: "UpperLeg_R".into(), parent: Some(0), offset: Vec3::new(-10.0, 0.0, 0.0), channels: rot },
        ];
        let q = Quat::from_rotation_y(yaw);
        let mut m = Motion { skeleton: Skeleton { joints, end_sites: vec![] }, fps: 30.0, rotations: vec![], translations: vec![] };
        for f in 0..frames {
            m.rotations.extend([q, Quat::IDENTITY, Quat::IDENTITY]);
            m.translations.extend([q * Vec3::new(0.0, 90.0, f as f32 * speed), Vec3::new(10.0, 0.0, 0.0), Vec3::new(-10.0, 0.0, 0.0)]);
        }
        m
    }

    #[test]
    fn joined_clip_continues_where_a_ends_facing_the_same_way() {
        let a = walker(20, 2.0, 0.0);
        let b = walker(15, 2.0, 1.2);
        let cfg = FeatureConfig::detect(&a, Vec3::Y);
        let (j, gap) = join(&a, &b, 10, &cfg).unwrap();
        assert_eq!(j.frames(), 45);
        assert_eq!(gap, 20..30);
        let w = j.fk();
        // A is untouched; B's first frame lies 11 steps of A's final velocity on.
        assert!((w.frame_positions(19)[0] - a.fk().frame_positions(19)[0]).length() < 1e-4);
        let expect = a.fk().frame_positions(19)[0] + Vec3::new(0.0, 0.0, 2.0 * 11.0);
        assert!((w.frame_positions(30)[0] - expect).length() < 1e-3, "{} vs {expect}", w.frame_positions(30)[0]);
        // B keeps walking straight, now along A's heading (+z).
        let d = w.frame_positions(44)[0] - w.frame_positions(30)[0];
        assert!(d.x.abs() < 1e-3 && (d.z - 28.0).abs() < 1e-3, "{d}");
        assert!(join(&a, &walker(1, 1.0, 0.0), 5, &cfg).is_some());
    }
}
