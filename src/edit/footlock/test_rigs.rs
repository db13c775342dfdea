//! Hand-built legs the foot cleanup's tests run on.

use glam::{Quat, Vec3};

use crate::motion::skeleton::{Joint, Motion, Skeleton};

/// Thigh, shin and ankle joints of a 90 cm leg hanging from joint 0 at `x`,
/// the thigh at index `first`.
fn leg(side: &str, x: f32, first: usize) -> [Joint; 3] {
    let j = |name: &str, parent: usize, off: Vec3| Joint { name: format!("{name}_{side}"), parent: Some(parent), offset: off, channels: vec![] };
    [j("UpperLeg", 0, Vec3::new(x, 0.0, 0.0)), j("LowerLeg", first, Vec3::new(0.0, -45.0, 0.0)), j("Foot", first + 1, Vec3::new(0.0, -45.0, 0.0))]
}

fn hips() -> Joint {
    Joint { name: "Hips".into(), parent: None, offset: Vec3::ZERO, channels: vec![] }
}

/// One left leg, the knee bent a little, the whole body sliding 0.3 cm/frame.
pub(super) fn leg_clip(frames: usize) -> Motion {
    let mut joints = vec![hips()];
    joints.extend(leg("L", 10.0, 1));
    let skel = Skeleton { joints, end_sites: vec![] };
    let mut rotations = vec![];
    let mut translations = vec![];
    for f in 0..frames {
        for k in 0..4 {
            rotations.push(if k == 2 { Quat::from_rotation_x(0.3) } else { Quat::IDENTITY });
            translations.push(if k == 0 { Vec3::new(0.3 * f as f32, 89.0, 0.0) } else { skel.joints[k].offset });
        }
    }
    Motion { skeleton: skel, fps: 30.0, rotations, translations }
}

/// Hips sliding 0.6 cm/frame on two 90 cm legs, knees slightly bent; the
/// right leg swings about the hip from −0.15 to 0.15 rad over 24 frames, its
/// foot dragged along the floor at ~50 cm/s (it rises under 1 cm).
pub(super) fn shuffle_clip() -> Motion {
    let mut joints = vec![hips()];
    joints.extend(leg("L", 10.0, 1));
    joints.extend(leg("R", -10.0, 4));
    let skel = Skeleton { joints, end_sites: vec![] };
    let frames = 25;
    let mut rotations = vec![];
    let mut translations = vec![];
    for f in 0..frames {
        let swing = -0.15 + 0.3 * f as f32 / 24.0;
        for k in 0..7 {
            // Knees bent a little (a straight knee has no bending plane).
            rotations.push(match k {
                4 => Quat::from_rotation_z(swing),
                2 | 5 => Quat::from_rotation_x(0.3),
                _ => Quat::IDENTITY,
            });
            translations.push(if k == 0 { Vec3::new(0.6 * f as f32, 89.0, 0.0) } else { skel.joints[k].offset });
        }
    }
    Motion { skeleton: skel, fps: 30.0, rotations, translations }
}

/// One still left leg whose foot (with a 12 cm toe) turns about the
/// vertical 0.02 rad a frame: the ankle stays, the toe sweeps along the
/// floor at ~7 cm/s.
pub(super) fn toe_sweep_clip(frames: usize) -> Motion {
    let mut joints = vec![hips()];
    joints.extend(leg("L", 10.0, 1));
    joints.push(Joint { name: "Toes_L".into(), parent: Some(3), offset: Vec3::new(0.0, -3.0, 12.0), channels: vec![] });
    let skel = Skeleton { joints, end_sites: vec![] };
    let mut rotations = vec![];
    let mut translations = vec![];
    for f in 0..frames {
        for k in 0..5 {
            rotations.push(match k {
                2 => Quat::from_rotation_x(0.3),
                // Undo the shin's tilt, then turn about the vertical.
                3 => Quat::from_rotation_x(-0.3) * Quat::from_rotation_y(0.02 * f as f32),
                _ => Quat::IDENTITY,
            });
            translations.push(if k == 0 { Vec3::new(0.0, 89.0, 0.0) } else { skel.joints[k].offset });
        }
    }
    Motion { skeleton: skel, fps: 30.0, rotations, translations }
}
