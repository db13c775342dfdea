//! The paper's motion representation (§3.1): local motion X_t (J×15) with the
//! root's heading factored out, the root orientation in 6D, and the root's
//! velocity and height for the global motion predictor.
//!
//! Everything in X is a function of joint rotations alone (root at the
//! origin, fixed bone offsets), so X can be recomputed from what the decoder
//! predicts and fed to the global motion predictor.

use glam::{Quat, Vec3};
use serde::{Deserialize, Serialize};

use super::rotation::{heading, quat_to_6d, quat_to_rotvec};
use super::skeleton::{Motion, Skeleton};

/// Per-frame feature width per joint: position, velocity, 6D rotation, angular velocity.
pub const JOINT_FEATURES: usize = 15;
/// Root velocity (3, in the heading frame) and height (1).
pub const GLOBAL_FEATURES: usize = 4;

/// Which joint carries the root motion and how "facing" is measured.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FeatureConfig {
    /// World up axis (Y for BVH).
    pub up: Vec3,
    /// The joint whose world transform is the root transform (Hips in Bandai).
    pub root: usize,
    /// The root's facing direction, in the root joint's own frame.
    pub forward: Vec3,
}

impl FeatureConfig {
    /// Derives the root and facing axis from a clip. The root is the first
    /// joint below any static, single-child ancestors (Bandai's `joint_Root`
    /// never moves, `Hips` does). Facing comes from left/right joint pairs:
    /// forward = across × up, averaged over the clip in the root's frame.
    pub fn detect(m: &Motion, up: Vec3) -> Self {
        let skel = &m.skeleton;
        let mut root = 0;
        while skel.children(root).len() == 1 && is_static(m, root) {
            root = skel.children(root)[0];
        }
        let w = m.fk();
        let pairs = lr_pairs(skel);
        let mut acc = Vec3::ZERO;
        for f in 0..m.frames() {
            let p = w.frame_positions(f);
            let across: Vec3 = pairs.iter().map(|&(l, r)| p[l] - p[r]).sum();
            let across = across - up * up.dot(across);
            if across.length() > 1e-6 {
                let fwd = across.normalize().cross(up);
                acc += w.frame_rotations(f)[root].inverse() * fwd;
            }
        }
        let forward = if acc.length() > 1e-6 {
            acc.normalize()
        } else {
            let r0 = if m.frames() > 0 { w.frame_rotations(0)[root] } else { Quat::IDENTITY };
            (r0.inverse() * Vec3::Z).normalize()
        };
        FeatureConfig { up, root, forward }
    }

    /// Heading (rotation about up) of a root orientation; `prev` where undefined.
    pub fn heading(&self, root_world: Quat, prev: Quat) -> Quat {
        heading(root_world, self.forward, self.up).unwrap_or(prev)
    }
}

fn is_static(m: &Motion, j: usize) -> bool {
    (0..m.frames()).all(|f| super::rotation::geodesic(m.rot(f, j), Quat::IDENTITY) < 1e-4 && (m.trans(f, j) - m.trans(0, j)).length() < 1e-4)
}

/// Pairs of joints whose names differ only by a left/right marker.
pub fn lr_pairs(skel: &Skeleton) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    for (i, j) in skel.joints.iter().enumerate() {
        if let Some(other) = mirror_name(&j.name)
            && let Some(k) = skel.find(&other)
            && is_left(&j.name)
        {
            out.push((i, k));
        }
    }
    out
}

fn is_left(name: &str) -> bool {
    let l = name.to_ascii_lowercase();
    l.ends_with("_l") || l.starts_with("l_") || l.starts_with("left") || l.contains("left") || l.ends_with(".l")
}

/// The name with its left/right marker swapped, if it has one.
pub fn mirror_name(name: &str) -> Option<String> {
    let swaps: [(&str, &str); 8] =
        [("_L", "_R"), ("_R", "_L"), ("_l", "_r"), ("_r", "_l"), ("Left", "Right"), ("Right", "Left"), ("left", "right"), ("right", "left")];
    for (a, b) in swaps {
        if name.ends_with(a) && a.starts_with('_') {
            return Some(format!("{}{}", &name[..name.len() - a.len()], b));
        }
        if !a.starts_with('_') && name.contains(a) {
            return Some(name.replacen(a, b, 1));
        }
    }
    for (a, b) in [("L_", "R_"), ("R_", "L_"), ("l_", "r_"), ("r_", "l_")] {
        if let Some(rest) = name.strip_prefix(a) {
            return Some(format!("{b}{rest}"));
        }
    }
    None
}

/// A clip split into the parts the model predicts.
#[derive(Clone, Debug)]
pub struct Decomposed {
    pub frames: usize,
    pub joints: usize,
    pub fps: f32,
    /// Local joint rotations; the root's is relative to its heading frame,
    /// and joints above the root are identity.
    pub local: Vec<Quat>,
    /// World rotation of the root joint (r^o).
    pub root_orient: Vec<Quat>,
    /// World position of the root joint.
    pub root_pos: Vec<Vec3>,
    pub heading: Vec<Quat>,
}

impl Decomposed {
    pub fn from_motion(m: &Motion, cfg: &FeatureConfig) -> Self {
        let (nf, nj) = (m.frames(), m.joints());
        let w = m.fk();
        let ancestors = ancestors(&m.skeleton, cfg.root);
        let mut local = m.rotations.clone();
        let mut root_orient = Vec::with_capacity(nf);
        let mut root_pos = Vec::with_capacity(nf);
        let mut headings = Vec::with_capacity(nf);
        let mut prev = Quat::IDENTITY;
        for f in 0..nf {
            let ro = w.frame_rotations(f)[cfg.root];
            let h = cfg.heading(ro, prev);
            prev = h;
            for &a in &ancestors {
                local[f * nj + a] = Quat::IDENTITY;
            }
            local[f * nj + cfg.root] = (h.inverse() * ro).normalize();
            root_orient.push(ro);
            root_pos.push(w.frame_positions(f)[cfg.root]);
            headings.push(h);
        }
        Decomposed { frames: nf, joints: nj, fps: m.fps, local, root_orient, root_pos, heading: headings }
    }

    /// Rotates and shifts the clip about up so that frame 0 faces the
    /// canonical direction with its root above the origin.
    pub fn canonicalize(&mut self, up: Vec3) {
        if self.frames == 0 {
            return;
        }
        let h0 = self.heading[0].inverse();
        let p0 = self.root_pos[0] - up * up.dot(self.root_pos[0]);
        for f in 0..self.frames {
            self.root_orient[f] = (h0 * self.root_orient[f]).normalize();
            self.heading[f] = (h0 * self.heading[f]).normalize();
            self.root_pos[f] = h0 * (self.root_pos[f] - p0);
        }
    }

    /// X: frames × joints × 15, from local rotations only.
    pub fn local_features(&self, skel: &Skeleton, cfg: &FeatureConfig) -> Vec<f32> {
        local_features(&self.local, self.frames, self.fps, skel, cfg)
    }

    /// Root velocity in the heading frame (units/s) and height, frames × 4.
    pub fn global_features(&self, up: Vec3) -> Vec<f32> {
        let mut out = Vec::with_capacity(self.frames * GLOBAL_FEATURES);
        for f in 0..self.frames {
            let v = if self.frames < 2 {
                Vec3::ZERO
            } else {
                let (a, b) = if f + 1 < self.frames { (f, f + 1) } else { (f - 1, f) };
                self.heading[f].inverse() * (self.root_pos[b] - self.root_pos[a]) * self.fps
            };
            out.extend_from_slice(&[v.x, v.y, v.z, up.dot(self.root_pos[f])]);
        }
        out
    }

    pub fn root_orient_6d(&self) -> Vec<f32> {
        self.root_orient.iter().flat_map(|q| quat_to_6d(*q)).collect()
    }

    /// Rebuilds a clip: ancestors of the root from `template`'s first frame,
    /// root from `root_orient`/`root_pos`, other joints from `local`.
    pub fn to_motion(&self, template: &Motion, cfg: &FeatureConfig) -> Motion {
        let nj = self.joints;
        let skel = template.skeleton.clone();
        let anc = ancestors(&skel, cfg.root);
        let mut rotations = Vec::with_capacity(self.frames * nj);
        let mut translations = Vec::with_capacity(self.frames * nj);
        let t0r: Vec<Quat> = if template.frames() > 0 { template.frame_rotations(0).to_vec() } else { vec![Quat::IDENTITY; nj] };
        let t0t: Vec<Vec3> = if template.frames() > 0 { template.frame_translations(0).to_vec() } else { skel.joints.iter().map(|j| j.offset).collect() };
        // World transform of the root's parent, fixed by the template.
        let (mut pr, mut pp) = (Quat::IDENTITY, Vec3::ZERO);
        for &a in anc.iter().rev() {
            pp += pr * t0t[a];
            pr *= t0r[a];
        }
        for f in 0..self.frames {
            for k in 0..nj {
                if k == cfg.root {
                    rotations.push((pr.inverse() * self.root_orient[f]).normalize());
                    translations.push(pr.inverse() * (self.root_pos[f] - pp));
                } else if anc.contains(&k) {
                    rotations.push(t0r[k]);
                    translations.push(t0t[k]);
                } else {
                    rotations.push(self.local[f * nj + k]);
                    translations.push(t0t[k]);
                }
            }
        }
        Motion { skeleton: skel, fps: self.fps, rotations, translations }
    }
}

/// Joints above `root`, nearest first.
pub fn ancestors(skel: &Skeleton, root: usize) -> Vec<usize> {
    let mut out = Vec::new();
    let mut p = skel.joints[root].parent;
    while let Some(a) = p {
        out.push(a);
        p = skel.joints[a].parent;
    }
    out
}

/// Root-relative FK in the heading frame: positions and local rotations.
pub fn local_positions(local: &[Quat], frames: usize, skel: &Skeleton, cfg: &FeatureConfig) -> Vec<Vec3> {
    let nj = skel.len();
    let anc = ancestors(skel, cfg.root);
    let mut pos = vec![Vec3::ZERO; frames * nj];
    let mut rot = vec![Quat::IDENTITY; nj];
    for f in 0..frames {
        let b = f * nj;
        for k in 0..nj {
            if k == cfg.root || anc.contains(&k) {
                rot[k] = if k == cfg.root { local[b + k] } else { Quat::IDENTITY };
                pos[b + k] = Vec3::ZERO;
                continue;
            }
            let Some(p) = skel.joints[k].parent else {
                rot[k] = Quat::IDENTITY;
                continue;
            };
            pos[b + k] = pos[b + p] + rot[p] * skel.joints[k].offset;
            rot[k] = rot[p] * local[b + k];
        }
    }
    pos
}

pub fn local_features(local: &[Quat], frames: usize, fps: f32, skel: &Skeleton, cfg: &FeatureConfig) -> Vec<f32> {
    let nj = skel.len();
    let pos = local_positions(local, frames, skel, cfg);
    let mut out = Vec::with_capacity(frames * nj * JOINT_FEATURES);
    for f in 0..frames {
        let (a, b) = if frames < 2 {
            (f, f)
        } else if f + 1 < frames {
            (f, f + 1)
        } else {
            (f - 1, f)
        };
        for k in 0..nj {
            let p = pos[f * nj + k];
            let v = (pos[b * nj + k] - pos[a * nj + k]) * fps;
            let r = quat_to_6d(local[f * nj + k]);
            let w = quat_to_rotvec(local[b * nj + k] * local[a * nj + k].inverse()) * fps;
            out.extend_from_slice(&[p.x, p.y, p.z, v.x, v.y, v.z]);
            out.extend_from_slice(&r);
            out.extend_from_slice(&[w.x, w.y, w.z]);
        }
    }
    out
}

/// The smallest standard deviation a [`Normalizer`] divides by.
pub const STD_FLOOR: f32 = 1e-3;

/// Per-dimension mean and standard deviation (std floored so constant
/// features do not blow up).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Normalizer {
    pub mean: Vec<f32>,
    pub std: Vec<f32>,
}

impl Normalizer {
    pub fn fit(rows: &[f32], dim: usize) -> Self {
        let n = rows.len() / dim.max(1);
        let mut mean = vec![0f64; dim];
        let mut sq = vec![0f64; dim];
        for r in rows.chunks_exact(dim) {
            for (i, &v) in r.iter().enumerate() {
                mean[i] += v as f64;
                sq[i] += (v as f64) * (v as f64);
            }
        }
        let nf = n.max(1) as f64;
        let mean: Vec<f32> = mean.iter().map(|m| (m / nf) as f32).collect();
        let std = sq.iter().zip(&mean).map(|(s, &m)| ((s / nf - (m as f64) * (m as f64)).max(0.0).sqrt() as f32).max(STD_FLOOR)).collect();
        Normalizer { mean, std }
    }
    pub fn apply(&self, rows: &mut [f32]) {
        let d = self.mean.len();
        for r in rows.chunks_exact_mut(d) {
            for ((v, m), s) in r.iter_mut().zip(&self.mean).zip(&self.std) {
                *v = (*v - m) / s;
            }
        }
    }
    pub fn invert(&self, rows: &mut [f32]) {
        let d = self.mean.len();
        for r in rows.chunks_exact_mut(d) {
            for ((v, m), s) in r.iter_mut().zip(&self.mean).zip(&self.std) {
                *v = *v * s + m;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::motion::bvh;

    const WALK: &str = "HIERARCHY
ROOT Base
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Hips
  {
    OFFSET 0 90 0
    CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
    JOINT Leg_L
    {
      OFFSET 10 0 0
      CHANNELS 3 Zrotation Xrotation Yrotation
      End Site
      {
        OFFSET 0 -80 0
      }
    }
    JOINT Leg_R
    {
      OFFSET -10 0 0
      CHANNELS 3 Zrotation Xrotation Yrotation
      End Site
      {
        OFFSET 0 -80 0
      }
    }
  }
}
MOTION
Frames: 3
Frame Time: 0.0333333
0 0 0 0 0 0 0 90 0 0 0 90 0 0 0 0 0 0
0 0 0 0 0 0 3 90 0 0 0 90 10 0 0 0 0 0
0 0 0 0 0 0 6 91 0 0 0 90 20 0 0 0 0 0
";

    #[test]
    fn detects_root_and_facing() {
        let m = bvh::parse(WALK).unwrap();
        let cfg = FeatureConfig::detect(&m, Vec3::Y);
        assert_eq!(cfg.root, 1, "the static Base is skipped");
        // Rotated 90° about Y, with left at +X in the root frame the
        // forward axis is +Z in the root frame.
        assert!((cfg.forward - Vec3::Z).length() < 1e-4, "{:?}", cfg.forward);
        let d = Decomposed::from_motion(&m, &cfg);
        // The world heading is the 90° yaw, the root's local is identity.
        assert!(crate::motion::rotation::geodesic(d.heading[0], Quat::from_rotation_y(90f32.to_radians())) < 1e-4);
        assert!(crate::motion::rotation::geodesic(d.local[1], Quat::IDENTITY) < 1e-4);
        // The root faces world +X and walks 3 units per frame along it:
        // 90 units/s straight ahead (+Z) in the heading frame.
        let g = d.global_features(Vec3::Y);
        assert!((g[2] - 90.0).abs() < 1e-2 && g[0].abs() < 1e-2, "{g:?}");
        assert!((g[3] - 90.0).abs() < 1e-4);
        assert!((g[11] - 91.0).abs() < 1e-4);
    }

    #[test]
    fn decompose_round_trips() {
        let m = bvh::parse(WALK).unwrap();
        let cfg = FeatureConfig::detect(&m, Vec3::Y);
        let d = Decomposed::from_motion(&m, &cfg);
        let back = d.to_motion(&m, &cfg);
        let (a, b) = (m.fk(), back.fk());
        for (p, q) in a.positions.iter().zip(&b.positions) {
            assert!((*p - *q).length() < 1e-3);
        }
        let x = d.local_features(&m.skeleton, &cfg);
        assert_eq!(x.len(), 3 * 4 * JOINT_FEATURES);
        // Leg_L sits at +10 x in the root frame, left of a +Z-facing root.
        assert!((x[2 * 15] - 10.0).abs() < 1e-4);
        // Leg_L turns 10° per frame about Z: angular velocity 300°/s.
        let w = &x[2 * 15 + 12..2 * 15 + 15];
        assert!((w[2].to_degrees() - 300.0).abs() < 0.5, "{w:?}");
    }

    #[test]
    fn canonical_frame_faces_forward() {
        let m = bvh::parse(WALK).unwrap();
        let cfg = FeatureConfig::detect(&m, Vec3::Y);
        let mut d = Decomposed::from_motion(&m, &cfg);
        d.canonicalize(Vec3::Y);
        assert!(crate::motion::rotation::geodesic(d.heading[0], Quat::IDENTITY) < 1e-4);
        assert!(d.root_pos[0].x.abs() < 1e-5 && (d.root_pos[0].y - 90.0).abs() < 1e-5);
        // The world +X walk becomes +Z after undoing the 90° heading.
        assert!((d.root_pos[2].z - 6.0).abs() < 1e-3 && d.root_pos[2].x.abs() < 1e-3, "{:?}", d.root_pos[2]);
    }

    #[test]
    fn mirror_names() {
        assert_eq!(mirror_name("UpperLeg_L").as_deref(), Some("UpperLeg_R"));
        assert_eq!(mirror_name("LeftUpLeg").as_deref(), Some("RightUpLeg"));
        assert_eq!(mirror_name("Spine"), None);
    }

    #[test]
    fn normalizer_round_trip() {
        let mut rows = vec![1.0, 5.0, 3.0, 5.0];
        let n = Normalizer::fit(&rows, 2);
        assert_eq!(n.mean, vec![2.0, 5.0]);
        assert!((n.std[0] - 1.0).abs() < 1e-6 && n.std[1] == 1e-3);
        n.apply(&mut rows);
        assert_eq!(rows[0], -1.0);
        n.invert(&mut rows);
        assert!((rows[2] - 3.0).abs() < 1e-6);
    }
}
