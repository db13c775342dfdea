//! Which joints are feet and when a foot is on the floor: the contact
//! thresholds and resting heights every foot pass (cleanup, locks, root
//! re-timing) and the foot-skating metric share. With the rig because a rig
//! whose joint names say nothing finds its feet through its joint map.

use glam::Vec3;

use super::roles::Role;
use crate::motion::skeleton::{Motion, WorldPose};

/// Foot joints with their contact threshold H (cm) and resting height.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct FootConfig {
    pub joints: Vec<usize>,
    pub threshold_cm: Vec<f32>,
    /// Height of each joint when it rests on the floor, skeleton units.
    pub rest_height: Vec<f32>,
    pub up: Vec3,
}

impl FootConfig {
    /// Ankles (`foot`/`ankle` in the name, H = 8 cm) and toes (`toe`,
    /// H = 4 cm); on rigs with other names, the joints mapped as feet and toes. The resting height is the 5th percentile of each joint's
    /// height over the reference clips: the paper's thresholds were set for
    /// SMPL, whose joints sit near the floor, while a BVH ankle stands ~12 cm up.
    pub fn detect(reference: &[&Motion], up: Vec3) -> Self {
        let Some(first) = reference.first() else {
            return FootConfig { joints: vec![], threshold_cm: vec![], rest_height: vec![], up };
        };
        let skel = &first.skeleton;
        let mut joints = Vec::new();
        let mut threshold_cm = Vec::new();
        for (i, j) in skel.joints.iter().enumerate() {
            let n = j.name.to_ascii_lowercase();
            if n.contains("toe") {
                joints.push(i);
                threshold_cm.push(4.0);
            } else if n.contains("foot") || n.contains("ankle") {
                joints.push(i);
                threshold_cm.push(8.0);
            }
        }
        // A rig whose names say nothing: its mapped feet and toes.
        if joints.is_empty() {
            let map = super::JointMap::detect(skel);
            for (r, h) in [(Role::FootL, 8.0), (Role::FootR, 8.0), (Role::ToesL, 4.0), (Role::ToesR, 4.0)] {
                if let Some(&j) = map.roles.get(&r) {
                    joints.push(j);
                    threshold_cm.push(h);
                }
            }
        }
        let mut heights: Vec<Vec<f32>> = vec![Vec::new(); joints.len()];
        for m in reference {
            let w = m.fk();
            for f in 0..w.frames() {
                let p = w.frame_positions(f);
                for (k, &j) in joints.iter().enumerate() {
                    heights[k].push(up.dot(p[j]));
                }
            }
        }
        let rest_height = heights
            .into_iter()
            .map(|mut h| {
                if h.is_empty() {
                    return 0.0;
                }
                h.sort_by(|a, b| a.total_cmp(b));
                h[h.len() / 20]
            })
            .collect();
        FootConfig { joints, threshold_cm, rest_height, up }
    }
}

/// Foot skating (cm per frame): for every foot joint and frame, the
/// horizontal displacement v weighted by s = v·(2 − 2^(h/H)) while the
/// height h above rest is under H; averaged over joints and frames.
pub fn foot_skating(m: &Motion, feet: &FootConfig, cm: f32) -> f32 {
    let w = m.fk();
    foot_skating_world(&w, feet, cm)
}

pub fn foot_skating_world(w: &WorldPose, feet: &FootConfig, cm: f32) -> f32 {
    let n = w.frames();
    if n < 2 || feet.joints.is_empty() {
        return 0.0;
    }
    let up = feet.up;
    let mut total = 0f64;
    for f in 1..n {
        let (a, b) = (w.frame_positions(f - 1), w.frame_positions(f));
        for (k, &j) in feet.joints.iter().enumerate() {
            let d = b[j] - a[j];
            let v = (d - up * up.dot(d)).length() * cm;
            let h = ((up.dot(b[j]) - feet.rest_height[k]) * cm).max(0.0);
            let hh = feet.threshold_cm[k];
            if h < hh {
                total += (v * (2.0 - 2f32.powf(h / hh))) as f64;
            }
        }
    }
    (total / ((n - 1) * feet.joints.len()) as f64) as f32
}
