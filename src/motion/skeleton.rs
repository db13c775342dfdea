//! Skeleton topology, clips and forward kinematics.

use glam::{Quat, Vec3};
use serde::{Deserialize, Serialize};

use super::rotation::{Axis, EulerOrder};

/// A BVH channel: which quantity one column of a motion row drives.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Channel {
    Position(Axis),
    Rotation(Axis),
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Joint {
    pub name: String,
    /// Parents always come before their children.
    pub parent: Option<usize>,
    pub offset: Vec3,
    /// Channels in file order; kept so that export can reproduce them.
    pub channels: Vec<Channel>,
}

impl Joint {
    pub fn has_position(&self) -> bool {
        self.channels.iter().any(|c| matches!(c, Channel::Position(_)))
    }

    /// The Euler order of the rotation channels (ZXY when none are listed).
    pub fn rotation_order(&self) -> EulerOrder {
        let axes: Vec<Axis> = self
            .channels
            .iter()
            .filter_map(|c| match c {
                Channel::Rotation(a) => Some(*a),
                _ => None,
            })
            .collect();
        if axes.len() == 3 { EulerOrder([axes[0], axes[1], axes[2]]) } else { EulerOrder([Axis::Z, Axis::X, Axis::Y]) }
    }
}

/// A BVH `End Site`: a leaf with no channels, kept for drawing and export.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EndSite {
    pub parent: usize,
    pub offset: Vec3,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Skeleton {
    pub joints: Vec<Joint>,
    pub end_sites: Vec<EndSite>,
}

impl Skeleton {
    pub fn len(&self) -> usize {
        self.joints.len()
    }
    pub fn is_empty(&self) -> bool {
        self.joints.is_empty()
    }
    pub fn names(&self) -> Vec<String> {
        self.joints.iter().map(|j| j.name.clone()).collect()
    }
    /// World rotations and positions of one pose (local rotations and
    /// translations a joint, parents before children).
    pub fn pose_fk(&self, local: &[Quat], trans: &[Vec3]) -> (Vec<Quat>, Vec<Vec3>) {
        let n = self.len();
        let (mut w, mut p) = (vec![Quat::IDENTITY; n], vec![Vec3::ZERO; n]);
        for (k, j) in self.joints.iter().enumerate() {
            match j.parent {
                Some(q) => {
                    p[k] = p[q] + w[q] * trans[k];
                    w[k] = w[q] * local[k];
                }
                None => {
                    p[k] = trans[k];
                    w[k] = local[k];
                }
            }
        }
        (w, p)
    }

    pub fn find(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }
    pub fn parents(&self) -> Vec<Option<usize>> {
        self.joints.iter().map(|j| j.parent).collect()
    }
    pub fn children(&self, j: usize) -> Vec<usize> {
        (0..self.len()).filter(|&c| self.joints[c].parent == Some(j)).collect()
    }
    /// True when both skeletons have the same joints in the same order.
    pub fn same_topology(&self, other: &Skeleton) -> bool {
        self.len() == other.len() && self.joints.iter().zip(&other.joints).all(|(a, b)| a.name == b.name && a.parent == b.parent)
    }
}

/// A clip: per-frame local rotations and translations of every joint.
///
/// Translations are stored for every joint (the rest offset where the file
/// has no position channels), so clips whose joints translate round-trip.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Motion {
    pub skeleton: Skeleton,
    pub fps: f32,
    /// `frames × joints`, row-major by frame.
    pub rotations: Vec<Quat>,
    pub translations: Vec<Vec3>,
}

/// World transforms of a whole clip, `frames × joints`.
#[derive(Clone, Debug)]
pub struct WorldPose {
    pub joints: usize,
    pub positions: Vec<Vec3>,
    pub rotations: Vec<Quat>,
}

impl WorldPose {
    pub fn frame_positions(&self, f: usize) -> &[Vec3] {
        &self.positions[f * self.joints..(f + 1) * self.joints]
    }
    pub fn frame_rotations(&self, f: usize) -> &[Quat] {
        &self.rotations[f * self.joints..(f + 1) * self.joints]
    }
    pub fn frames(&self) -> usize {
        self.positions.len().checked_div(self.joints).unwrap_or(0)
    }
}

impl Motion {
    pub fn frames(&self) -> usize {
        self.rotations.len().checked_div(self.skeleton.len()).unwrap_or(0)
    }
    pub fn joints(&self) -> usize {
        self.skeleton.len()
    }
    pub fn rot(&self, f: usize, j: usize) -> Quat {
        self.rotations[f * self.joints() + j]
    }
    pub fn trans(&self, f: usize, j: usize) -> Vec3 {
        self.translations[f * self.joints() + j]
    }
    pub fn frame_rotations(&self, f: usize) -> &[Quat] {
        let j = self.joints();
        &self.rotations[f * j..(f + 1) * j]
    }
    pub fn frame_translations(&self, f: usize) -> &[Vec3] {
        let j = self.joints();
        &self.translations[f * j..(f + 1) * j]
    }

    /// Replaces the pose of frame `f`; ignored unless `f` is a frame and the
    /// pose has one entry per joint.
    pub fn set_frame(&mut self, f: usize, rotations: &[Quat], translations: &[Vec3]) {
        let j = self.joints();
        if f < self.frames() && rotations.len() == j && translations.len() == j {
            self.rotations[f * j..(f + 1) * j].copy_from_slice(rotations);
            self.translations[f * j..(f + 1) * j].copy_from_slice(translations);
        }
    }

    /// Copies frame `from` of `src` onto frame `f` (same skeleton; otherwise nothing).
    pub fn copy_frame_from(&mut self, f: usize, src: &Motion, from: usize) {
        if from < src.frames() {
            self.set_frame(f, src.frame_rotations(from), src.frame_translations(from));
        }
    }

    /// World rotation of joint `j` at frame `f`, the same product of local
    /// rotations from the root down as [`Motion::fk`] forms, without the FK
    /// of the whole clip (one-frame edits).
    pub fn world_rotation(&self, f: usize, j: usize) -> Quat {
        let nj = self.joints();
        let (mut chain, mut k) = (vec![j], j);
        while let Some(p) = self.skeleton.joints[k].parent {
            chain.push(p);
            k = p;
        }
        let mut down = chain.iter().rev().map(|&i| self.rotations[f * nj + i]);
        let root = down.next().unwrap_or(Quat::IDENTITY);
        down.fold(root, |q, l| q * l)
    }

    /// Forward kinematics for every frame. Parents precede children, so one
    /// pass per frame suffices.
    pub fn fk(&self) -> WorldPose {
        let j = self.joints();
        let n = self.rotations.len();
        let mut positions = vec![Vec3::ZERO; n];
        let mut rotations = vec![Quat::IDENTITY; n];
        let parents = self.skeleton.parents();
        for f in 0..self.frames() {
            self.fk_into(f, &parents, &mut positions[f * j..(f + 1) * j], &mut rotations[f * j..(f + 1) * j]);
        }
        WorldPose { joints: j, positions, rotations }
    }

    /// World positions of one frame's joints (FK of that frame alone).
    pub fn frame_world_positions(&self, f: usize) -> Vec<Vec3> {
        self.frame_world(f).0
    }

    /// World positions and rotations of one frame's joints.
    pub fn frame_world(&self, f: usize) -> (Vec<Vec3>, Vec<Quat>) {
        let j = self.joints();
        let (mut p, mut r) = (vec![Vec3::ZERO; j], vec![Quat::IDENTITY; j]);
        self.fk_into(f, &self.skeleton.parents(), &mut p, &mut r);
        (p, r)
    }

    fn fk_into(&self, f: usize, parents: &[Option<usize>], positions: &mut [Vec3], rotations: &mut [Quat]) {
        let base = f * self.joints();
        for (k, parent) in parents.iter().enumerate() {
            let lr = self.rotations[base + k];
            let lt = self.translations[base + k];
            match parent {
                Some(p) => {
                    let pr = rotations[*p];
                    positions[k] = positions[*p] + pr * lt;
                    rotations[k] = pr * lr;
                }
                None => {
                    positions[k] = lt;
                    rotations[k] = lr;
                }
            }
        }
    }

    /// World positions of the End Sites for one frame, given that frame's FK.
    pub fn end_site_positions(&self, world: &WorldPose, f: usize) -> Vec<Vec3> {
        let p = world.frame_positions(f);
        let r = world.frame_rotations(f);
        self.skeleton.end_sites.iter().map(|e| p[e.parent] + r[e.parent] * e.offset).collect()
    }

    /// A sub-range of frames `[start, end)`.
    pub fn slice(&self, start: usize, end: usize) -> Motion {
        let j = self.joints();
        Motion {
            skeleton: self.skeleton.clone(),
            fps: self.fps,
            rotations: self.rotations[start * j..end * j].to_vec(),
            translations: self.translations[start * j..end * j].to_vec(),
        }
    }

    /// The clip played backwards (frame order reversed; a forward walk
    /// becomes a plausible backward one, feet planted as before).
    pub fn reversed(&self) -> Motion {
        let j = self.joints().max(1);
        let rev = |v: &[Quat]| v.chunks_exact(j).rev().flatten().copied().collect::<Vec<_>>();
        let tr = self.translations.chunks_exact(j).rev().flatten().copied().collect();
        Motion { skeleton: self.skeleton.clone(), fps: self.fps, rotations: rev(&self.rotations), translations: tr }
    }

    /// Resample to another frame rate: SLERP rotations, lerp translations.
    /// The duration `(frames - 1) / fps` is kept.
    pub fn resample(&self, fps: f32) -> Motion {
        let n = self.frames();
        if n == 0 || (fps - self.fps).abs() < 1e-6 {
            let mut m = self.clone();
            m.fps = fps;
            return m;
        }
        let duration = (n - 1) as f64 / self.fps as f64;
        let out_n = (duration * fps as f64 + 1e-6).floor() as usize + 1;
        let j = self.joints();
        let mut rotations = Vec::with_capacity(out_n * j);
        let mut translations = Vec::with_capacity(out_n * j);
        for i in 0..out_n {
            let src = (i as f64 / fps as f64) * self.fps as f64;
            let f0 = (src.floor() as usize).min(n - 1);
            let f1 = (f0 + 1).min(n - 1);
            let t = (src - f0 as f64) as f32;
            for k in 0..j {
                rotations.push(super::rotation::slerp(self.rot(f0, k), self.rot(f1, k), t));
                translations.push(self.trans(f0, k).lerp(self.trans(f1, k), t));
            }
        }
        Motion { skeleton: self.skeleton.clone(), fps, rotations, translations }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn chain() -> Motion {
        let skel = Skeleton {
            joints: vec![
                Joint { name: "root".into(), parent: None, offset: Vec3::ZERO, channels: vec![] },
                Joint { name: "a".into(), parent: Some(0), offset: Vec3::new(0.0, 10.0, 0.0), channels: vec![] },
                Joint { name: "b".into(), parent: Some(1), offset: Vec3::new(0.0, 5.0, 0.0), channels: vec![] },
            ],
            end_sites: vec![EndSite { parent: 2, offset: Vec3::new(1.0, 0.0, 0.0) }],
        };
        Motion {
            fps: 30.0,
            rotations: vec![Quat::IDENTITY, Quat::from_rotation_z(std::f32::consts::FRAC_PI_2), Quat::IDENTITY],
            translations: vec![Vec3::new(1.0, 2.0, 3.0), skel.joints[1].offset, skel.joints[2].offset],
            skeleton: skel,
        }
    }

    #[test]
    fn fk_matches_hand_computation() {
        let m = chain();
        let w = m.fk();
        // Joint a sits 10 up from the root; its 90° Z turn sends b's +Y offset to -X.
        assert!((w.positions[1] - Vec3::new(1.0, 12.0, 3.0)).length() < 1e-5);
        assert!((w.positions[2] - Vec3::new(-4.0, 12.0, 3.0)).length() < 1e-5);
        let e = m.end_site_positions(&w, 0);
        assert!((e[0] - Vec3::new(-4.0, 13.0, 3.0)).length() < 1e-5);
    }

    #[test]
    fn one_joints_world_rotation_is_the_fks_bit_for_bit() {
        let mut m = chain();
        m.rotations = vec![Quat::from_rotation_y(0.3), Quat::from_euler(glam::EulerRot::ZXY, 0.7, -0.2, 1.1), Quat::from_rotation_x(-0.4)];
        let w = m.fk();
        for j in 0..3 {
            assert_eq!(m.world_rotation(0, j).to_array().map(f32::to_bits), w.frame_rotations(0)[j].to_array().map(f32::to_bits), "joint {j}");
        }
    }

    #[test]
    fn reversed_plays_the_frames_backwards() {
        let mut m = chain();
        // Three frames: the root moves along x, joint a turns.
        let f = |k: usize| (Vec3::new(k as f32, 2.0, 0.0), Quat::from_rotation_z(0.2 * k as f32));
        m.rotations.clear();
        m.translations.clear();
        for k in 0..3 {
            let (t, r) = f(k);
            m.rotations.extend([Quat::IDENTITY, r, Quat::IDENTITY]);
            m.translations.extend([t, m.skeleton.joints[1].offset, m.skeleton.joints[2].offset]);
        }
        let r = m.reversed();
        assert_eq!(r.frames(), 3);
        for k in 0..3 {
            assert_eq!(r.trans(k, 0), f(2 - k).0);
            assert_eq!(r.rot(k, 1), f(2 - k).1);
        }
        assert_eq!(r.reversed().rotations, m.rotations);
        assert_eq!(r.reversed().translations, m.translations);
    }

    #[test]
    fn resample_keeps_duration() {
        let mut m = chain();
        let one = m.clone();
        for _ in 0..9 {
            m.rotations.extend_from_slice(&one.rotations);
            m.translations.extend_from_slice(&one.translations);
        }
        let r = m.resample(60.0);
        assert_eq!(r.frames(), 19);
        let r = m.resample(15.0);
        assert_eq!(r.frames(), 5);
    }
}
