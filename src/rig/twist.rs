//! How far each bone of the user's reference pose is turned about itself.
//!
//! Twist is invisible in joint positions, so the reference pose derived in
//! [`super::retarget`] (the user's most upright frame, each bone swung to
//! point like the prior's) cannot say how far a limb is turned about its own
//! axis: that frame's twist is only that frame's. This module re-chooses it
//! against the prior's data, so the clip carried onto the prior moves its
//! joints the way the training clips do; it only ever changes the
//! reference, which both directions share, so round trips stay exact.

use std::collections::BTreeMap;

use glam::{Quat, Vec3};

use super::roles::Role;
use crate::motion::rotation::geodesic;
use crate::motion::skeleton::{Motion, Skeleton};

/// The prior's data's mean local rotation of each joint (x, y, z, w): the
/// sign-aligned average over every third frame of every fifth training clip
/// (`rig::twist::tests::print_prior_mean_pose` regenerates it). A user's
/// clip is carried onto the prior with its limbs turned about themselves to
/// move about it ([`Recentre::recentre`]).
pub const PRIOR_MEAN_POSE: [[f32; 4]; 22] = [
    [0.000000, 0.000000, 0.000000, 1.000000],
    [0.006006, 0.054076, 0.695707, 0.716262],
    [0.703888, -0.031541, 0.038718, 0.708553],
    [-0.006630, 0.010151, 0.031570, 0.999428],
    [-0.011941, 0.002895, 0.037024, 0.999239],
    [-0.008924, 0.001824, 0.000762, 0.999958],
    [-0.413837, -0.417467, -0.573228, 0.570850],
    [-0.058195, -0.223083, -0.454521, 0.860382],
    [0.131875, -0.404679, 0.068455, 0.902307],
    [0.041202, 0.010896, 0.146806, 0.988247],
    [0.442025, -0.417388, 0.546451, 0.576014],
    [-0.048186, -0.235130, -0.434904, 0.867900],
    [0.018030, -0.391148, 0.020241, 0.919928],
    [0.055856, -0.029080, 0.176091, 0.982358],
    [-0.065844, 0.071026, -0.994108, 0.048665],
    [0.000619, 0.272276, -0.000147, 0.962219],
    [0.029023, -0.537622, -0.024695, 0.842324],
    [-0.000464, -0.144641, -0.000097, 0.989484],
    [-0.991406, 0.012179, 0.052434, -0.119233],
    [0.000113, 0.257965, 0.000028, 0.966154],
    [0.042705, -0.534467, -0.007398, 0.844077],
    [-0.000727, -0.149617, -0.000105, 0.988744],
];

/// A clip shorter than this (seconds) keeps the twist of its upright pose: a
/// character's rest or a pose or two say too little about how it moves.
const RECENTRE_MIN_SECONDS: f32 = 1.0;
/// Frames of the clip the twists are chosen on (evenly spaced).
const RECENTRE_FRAMES: usize = 64;

/// What [`Recentre::recentre`] reads of the two skeletons.
pub(super) struct Recentre<'a> {
    pub user: &'a Skeleton,
    pub roles: &'a BTreeMap<Role, usize>,
    pub aim: &'a BTreeMap<Role, Role>,
    pub lateral: &'a BTreeMap<Role, (Role, Role)>,
    pub prior: &'a Skeleton,
    pub role_prior: &'a [Option<Role>],
}

impl Recentre<'_> {
    /// World rotations of the prior's joints for one frame of the user's
    /// world rotations `wu`, carried through the references (no swings:
    /// they only correct small bends of joints in between).
    fn carried(&self, wu: &[Quat], ref_user: &[Quat], ref_prior: &[Quat], ref_prior_local: &[Quat]) -> Vec<Quat> {
        let mut w = vec![Quat::IDENTITY; self.prior.len()];
        for (j, joint) in self.prior.joints.iter().enumerate() {
            let parent = joint.parent.map_or(Quat::IDENTITY, |p| w[p]);
            w[j] = match self.role_prior[j].and_then(|r| self.roles.get(&r)) {
                Some(&k) => wu[k] * ref_user[k].inverse() * ref_prior[j],
                None => parent * ref_prior_local[j],
            };
        }
        w
    }

    /// The user's reference, re-chosen so that the clip on the prior's
    /// skeleton moves its joints about the way the prior's data does. Twist
    /// is invisible in joint positions, so the user's upright pose cannot
    /// say how far a limb is turned about itself (a clip of the training rig
    /// rebuilt as a foreign rig came out with upper arms turned 31–35° and
    /// thighs 10–15° from where they were, which the prior reads as another
    /// motion). Per mapped bone with an aim (its direction kept): the twist
    /// about it that brings its local rotations over the clip closest to
    /// [`PRIOR_MEAN_POSE`] — for a thigh or an upper arm also its child's,
    /// since the knee and the elbow are hinges whose axis turns with the bone
    /// above. Per end joint (head, hands, toes: nothing mapped below) the
    /// whole rotation, by averaging. Hips and chest keep theirs (fixed by
    /// their left–right pairs). Two sweeps, parents first. The same reference
    /// serves both directions, so round trips stay exact.
    pub fn recentre(&self, clip: &Motion, ref_user: &mut [Quat], ref_pos: &[Vec3], ref_prior: &[Quat], ref_prior_local: &[Quat]) {
        let n = clip.frames();
        let seconds = if clip.fps.is_finite() && clip.fps > 0.0 { n.saturating_sub(1) as f32 / clip.fps } else { 0.0 };
        if n < 2 || seconds < RECENTRE_MIN_SECONDS {
            return;
        }
        let count = RECENTRE_FRAMES.min(n);
        let wu: Vec<Vec<Quat>> =
            (0..count).map(|i| i * (n - 1) / (count - 1)).map(|f| self.user.pose_fk(clip.frame_rotations(f), clip.frame_translations(f)).0).collect();
        let mean: Vec<Quat> = PRIOR_MEAN_POSE.iter().map(|q| Quat::from_array(*q).normalize()).collect();
        for _sweep in 0..2 {
            for j in 0..self.prior.len() {
                let Some(r) = self.role_prior[j] else { continue };
                let Some(&k) = self.roles.get(&r) else { continue };
                if self.lateral.contains_key(&r) {
                    continue;
                }
                let parent = self.prior.joints[j].parent;
                let below: Vec<usize> =
                    self.prior.children(j).into_iter().filter(|&c| self.role_prior[c].is_some_and(|rc| self.roles.contains_key(&rc))).collect();
                let worlds = || -> Vec<Vec<Quat>> { wu.iter().map(|w| self.carried(w, ref_user, ref_prior, ref_prior_local)).collect() };
                match self.aim.get(&r) {
                    Some(a) => {
                        let d = (ref_pos[self.roles[a]] - ref_pos[k]).normalize_or_zero();
                        if d == Vec3::ZERO {
                            continue;
                        }
                        let worlds = worlds();
                        let hinge_below = matches!(r, Role::UpperArmL | Role::UpperArmR | Role::UpperLegL | Role::UpperLegR);
                        // Cost of turning the reference by θ about the bone.
                        let cost = |theta: f32| -> f32 {
                            let inv = (Quat::from_axis_angle(d, theta) * ref_user[k]).inverse();
                            let mut c = 0.0;
                            for (t, w) in worlds.iter().enumerate() {
                                let wj = wu[t][k] * inv * ref_prior[j];
                                let pw = parent.map_or(Quat::IDENTITY, |p| w[p]);
                                c += geodesic(pw.inverse() * wj, mean[j]);
                                if hinge_below {
                                    c += below.iter().map(|&ch| geodesic(wj.inverse() * w[ch], mean[ch])).sum::<f32>();
                                }
                            }
                            c
                        };
                        // Every 5°, then every 0.5° around the best.
                        let coarse = 5f32.to_radians();
                        let best = lowest(&cost, (1..72).map(|i| i as f32 * coarse), (cost(0.0), 0.0));
                        let best = lowest(&cost, (-10..=10).map(|i| best.1 + i as f32 * coarse / 10.0), best);
                        ref_user[k] = (Quat::from_axis_angle(d, best.1) * ref_user[k]).normalize();
                    }
                    None if below.is_empty() => {
                        // ref_user⁻¹ ≈ wu⁻¹ · parent · mean · ref_prior⁻¹ on every frame.
                        let mut acc = glam::Vec4::ZERO;
                        let mut first: Option<glam::Vec4> = None;
                        for (t, w) in worlds().iter().enumerate() {
                            let pw = parent.map_or(Quat::IDENTITY, |p| w[p]);
                            let y = glam::Vec4::from(wu[t][k].inverse() * pw * mean[j] * ref_prior[j].inverse());
                            let f0 = *first.get_or_insert(y);
                            acc += if y.dot(f0) < 0.0 { -y } else { y };
                        }
                        if acc.length() > 1e-6 {
                            ref_user[k] = Quat::from_vec4(acc).normalize().inverse();
                        }
                    }
                    None => {}
                }
            }
        }
    }
}

/// `best` (cost, θ) against every θ of `thetas`, the first lowest kept.
fn lowest(cost: &dyn Fn(f32) -> f32, thetas: impl Iterator<Item = f32>, mut best: (f32, f32)) -> (f32, f32) {
    for th in thetas {
        let c = cost(th);
        if c < best.0 {
            best = (c, th);
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use glam::Quat;

    use super::super::retarget::PRIOR_REFERENCE;

    /// Prints [`PRIOR_MEAN_POSE`] from the training clips:
    /// `NEMF_REF_DIR=data/train cargo test --release print_prior_mean_pose -- --ignored --nocapture`.
    #[test]
    #[ignore]
    fn print_prior_mean_pose() {
        let dir = std::path::PathBuf::from(std::env::var("NEMF_REF_DIR").expect("NEMF_REF_DIR"));
        let mut files: Vec<_> = super::super::retarget::tests::walk(&dir).into_iter().filter(|p| p.to_string_lossy().contains("dataset-")).collect();
        files.sort();
        let reference: Vec<glam::Vec4> = PRIOR_REFERENCE.iter().map(|q| glam::Vec4::from_array(*q)).collect();
        let mut sum = vec![glam::Vec4::ZERO; reference.len()];
        for f in files.iter().step_by(5) {
            let m = crate::motion::bvh::load(f).unwrap();
            for fr in (0..m.frames()).step_by(3) {
                for (j, acc) in sum.iter_mut().enumerate() {
                    let v = glam::Vec4::from(m.rot(fr, j));
                    *acc += if v.dot(reference[j]) < 0.0 { -v } else { v };
                }
            }
        }
        println!("pub const PRIOR_MEAN_POSE: [[f32; 4]; 22] = [");
        for acc in sum {
            let q = Quat::from_vec4(acc).normalize();
            println!("    [{:.6}, {:.6}, {:.6}, {:.6}],", q.x, q.y, q.z, q.w);
        }
        println!("];");
    }
}
