//! Synthetic clips for tests: no test needs the shared data set.
#![allow(dead_code)]

pub mod fbx;
pub mod paths;

use glam::{Quat, Vec3};
use nemf::motion::rotation::{Axis, EulerOrder};
use nemf::motion::{Channel, EndSite, Joint, Motion, Skeleton};

/// A small humanoid (hips, spine, head, two arms, two legs with feet and
/// toes) whose joints use assorted channel orders.
pub fn humanoid() -> Skeleton {
    let rot = |o: &str| -> Vec<Channel> { EulerOrder::parse(o).unwrap().0.iter().map(|&a| Channel::Rotation(a)).collect() };
    let pos = vec![Channel::Position(Axis::X), Channel::Position(Axis::Y), Channel::Position(Axis::Z)];
    let mut root_ch = pos.clone();
    root_ch.extend(rot("ZXY"));
    let j = |name: &str, parent: Option<usize>, off: [f32; 3], ch: Vec<Channel>| Joint { name: name.into(), parent, offset: Vec3::from(off), channels: ch };
    Skeleton {
        joints: vec![
            j("Hips", None, [0.0, 90.0, 0.0], root_ch),
            j("Spine", Some(0), [0.0, 12.0, 0.0], rot("XYZ")),
            j("Head", Some(1), [0.0, 30.0, 2.0], rot("YZX")),
            j("UpperArm_L", Some(1), [18.0, 25.0, 0.0], rot("ZYX")),
            j("LowerArm_L", Some(3), [28.0, 0.0, 0.0], rot("XZY")),
            j("UpperArm_R", Some(1), [-18.0, 25.0, 0.0], rot("YXZ")),
            j("LowerArm_R", Some(5), [-28.0, 0.0, 0.0], rot("ZXY")),
            j("UpperLeg_L", Some(0), [9.0, -5.0, 0.0], rot("ZXY")),
            j("LowerLeg_L", Some(7), [0.0, -40.0, 0.0], rot("ZXY")),
            j("Foot_L", Some(8), [0.0, -33.0, 0.0], rot("ZXY")),
            j("Toes_L", Some(9), [0.0, -8.0, 12.0], rot("ZXY")),
            j("UpperLeg_R", Some(0), [-9.0, -5.0, 0.0], rot("ZXY")),
            j("LowerLeg_R", Some(11), [0.0, -40.0, 0.0], rot("ZXY")),
            j("Foot_R", Some(12), [0.0, -33.0, 0.0], rot("ZXY")),
            j("Toes_R", Some(13), [0.0, -8.0, 12.0], rot("ZXY")),
        ],
        end_sites: vec![
            EndSite { parent: 2, offset: Vec3::new(0.0, 15.0, 0.0) },
            EndSite { parent: 4, offset: Vec3::new(20.0, 0.0, 0.0) },
            EndSite { parent: 6, offset: Vec3::new(-20.0, 0.0, 0.0) },
            EndSite { parent: 10, offset: Vec3::new(0.0, 0.0, 5.0) },
            EndSite { parent: 14, offset: Vec3::new(0.0, 0.0, 5.0) },
        ],
    }
}

/// A walking-like clip: the root moves forward along +Z and sways, limbs
/// swing with phase offsets.
pub fn walk(frames: usize, fps: f32) -> Motion {
    let skel = humanoid();
    let nj = skel.len();
    let mut rotations = Vec::with_capacity(frames * nj);
    let mut translations = Vec::with_capacity(frames * nj);
    for f in 0..frames {
        let t = f as f32 / fps;
        let ph = t * std::f32::consts::TAU;
        for (k, j) in skel.joints.iter().enumerate() {
            let a = (ph + k as f32 * 0.7).sin();
            let q = match k {
                0 => Quat::from_rotation_y(0.2 * (ph * 0.25).sin()) * Quat::from_rotation_x(0.05 * a),
                7 | 11 => Quat::from_rotation_x(0.6 * a),
                8 | 12 => Quat::from_rotation_x(0.5 * (a + 1.0)),
                _ => Quat::from_euler(glam::EulerRot::ZXY, 0.3 * a, 0.2 * (ph * 0.5 + k as f32).cos(), 0.1 * a),
            };
            rotations.push(q);
            translations.push(if k == 0 { Vec3::new(3.0 * (ph * 0.5).sin(), 90.0 + 2.0 * a, 120.0 * t) } else { j.offset });
        }
    }
    Motion { skeleton: skel, fps, rotations, translations }
}

pub fn max_position_error(a: &Motion, b: &Motion) -> f32 {
    let (wa, wb) = (a.fk(), b.fk());
    assert_eq!(wa.positions.len(), wb.positions.len());
    wa.positions.iter().zip(&wb.positions).map(|(p, q)| (*p - *q).length()).fold(0.0, f32::max)
}

/// A sample of the shipped prior whose root is carried along the way it
/// faces at `cm_s` cm/s (backwards when negative), its own travel removed:
/// on the prior's skeleton, walking forwards or backwards by construction.
pub fn carried(prior: &nemf::model::prior::Prior, frames: usize, seed: u64, cm_s: f32) -> Motion {
    let cfg = &prior.meta.features;
    let mut m = nemf::edit::sample::sample(prior, frames, 30.0, seed).unwrap();
    let cm = nemf::eval::metrics::units_to_cm(&m);
    let (nj, root) = (m.joints(), cfg.root);
    let w = m.fk();
    let start = w.frame_positions(0)[root];
    let mut at = Vec3::new(start.x, 0.0, start.z);
    for f in 0..m.frames() {
        let p = w.frame_positions(f)[root];
        let delta = at - Vec3::new(p.x, 0.0, p.z);
        let to_local = m.skeleton.joints[root].parent.map_or(Quat::IDENTITY, |q| m.world_rotation(f, q).inverse());
        m.translations[f * nj + root] += to_local * delta;
        // Moving the root leaves the rotations, so the heading, as `w` has them.
        let facing = cfg.heading(w.frame_rotations(f)[root], Quat::IDENTITY) * cfg.forward;
        at += Vec3::new(facing.x, 0.0, facing.z).normalize() * cm_s / cm / m.fps;
    }
    m
}

/// Runs the Khronos glTF validator on a file (its report: `errors`,
/// `warnings`, `messages`); `None` when it is not installed here (`.ci/run`
/// installs it, and sets `NEMF_REQUIRE_GLTF_VALIDATOR`).
pub fn validate(path: &std::path::Path) -> Option<serde_json::Value> {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let modules = root.join(".ci/validator/node_modules");
    if !modules.join("gltf-validator").exists() {
        assert!(std::env::var("NEMF_REQUIRE_GLTF_VALIDATOR").is_err(), "gltf-validator is not installed (.ci/run installs it)");
        return None;
    }
    let out = std::process::Command::new("node").arg(root.join(".ci/gltf-validate.js")).arg(path).env("NODE_PATH", &modules).output().ok()?;
    Some(serde_json::from_slice(&out.stdout).unwrap_or_else(|_| panic!("validator said: {}", String::from_utf8_lossy(&out.stderr))))
}
