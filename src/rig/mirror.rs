//! Left–right mirroring of a clip on its own skeleton: the training data's
//! augmentation for the root predictor (a walk turning left becomes one
//! turning right, a side step to the left one to the right), which doubles
//! what the predictor sees without making up motion no one could perform.
//!
//! The mirror is a reflection `M` across a vertical plane along the body's
//! facing direction. World positions map as `p'ₛ₍ⱼ₎ = M pⱼ` (`s` swaps
//! each joint with its other-side partner). Joint frames are not symmetric
//! (the training rig has every bone along its joint's ±X, left and right
//! alike), so a world rotation cannot simply be reflected: each joint's
//! mirrored rotation is `W'ₛ₍ⱼ₎ = (M Wⱼ M) Cⱼ`, where the convention `Cⱼ`
//! turns the partner's frame into the reflected one. `Cⱼ` is chosen so that
//! `Cⱼ oₛ₍c₎ = M o_c` for every child `c` — the partner's bones land where the
//! reflected ones were, so positions mirror exactly on a symmetric skeleton —
//! and so that mirroring twice gives the clip back (`Cₛ₍ⱼ₎ = (M Cⱼ M)⁻¹`; on
//! the centre line `M Cⱼ` is the joint's own left–right reflection). A
//! reference pose in which the body stands roughly symmetrically gives the
//! plane and the roll of bones their children do not fix. Bone lengths stay
//! the skeleton's, so on an asymmetric body the mirrored positions are `M p`
//! up to that asymmetry.

use glam::{Mat3, Quat, Vec3};

use super::RigError;
use super::map::{self, JointMap};
use super::retarget::{PRIOR_REFERENCE, Rig, align};
use super::roles::{Role, Side};
use crate::motion::skeleton::{Motion, Skeleton};

/// The mirror of one skeleton.
#[derive(Clone, Debug)]
pub struct Mirror {
    /// Each joint's other-side partner (itself on the centre line).
    pub swap: Vec<usize>,
    /// Unit normal of the mirror plane (the body's left–right axis).
    normal: Vec3,
    /// Per joint `j`: `Cⱼ`, the rotation from the reflected frame of `j` to
    /// its partner's (see the module's doc).
    convention: Vec<Quat>,
}

/// A rotation seen in the mirror: `M R M` for the reflection `M` across the
/// plane with unit normal `n` (the axis reflects, the angle changes sign).
fn reflect_rotation(q: Quat, n: Vec3) -> Quat {
    let v = Vec3::new(q.x, q.y, q.z);
    let mv = v - 2.0 * v.dot(n) * n;
    Quat::from_xyzw(-mv.x, -mv.y, -mv.z, q.w)
}

fn reflect_point(p: Vec3, n: Vec3) -> Vec3 {
    p - 2.0 * p.dot(n) * n
}

/// Each joint's partner: mapped roles by their mirrored role, other joints
/// by name (the other side's marker), else by their rank among the partner
/// parent's children (with the other side's marker when they have one).
fn partners(s: &Skeleton, map: &JointMap) -> Vec<usize> {
    let n = s.len();
    let mut swap: Vec<Option<usize>> = vec![None; n];
    for (&r, &j) in &map.roles {
        swap[j] = map.roles.get(&r.mirror()).copied();
    }
    let mapped: Vec<bool> = (0..n).map(|j| swap[j].is_some()).collect();
    for j in 0..n {
        if swap[j].is_some() {
            continue;
        }
        let Some(p) = s.joints[j].parent else {
            swap[j] = Some(j);
            continue;
        };
        if let Some(k) = crate::motion::features::mirror_name(&s.joints[j].name).and_then(|n| s.find(&n)).filter(|&k| !mapped[k]) {
            swap[j] = Some(k);
            continue;
        }
        let sp = swap[p].unwrap_or(p);
        let side = map::side_of(&s.joints[j].name);
        let free = |k: usize| !mapped[k] && s.joints[k].parent == Some(p);
        let free_there = |k: usize| !mapped[k] && s.joints[k].parent == Some(sp);
        let partner = match side {
            Some(side) => {
                // The same rank among the other side's marked children.
                let here: Vec<usize> = (0..n).filter(|&k| free(k) && map::side_of(&s.joints[k].name) == Some(side)).collect();
                let other = if side == Side::Left { Side::Right } else { Side::Left };
                let there: Vec<usize> = (0..n).filter(|&k| free_there(k) && map::side_of(&s.joints[k].name) == Some(other)).collect();
                here.iter().position(|&k| k == j).and_then(|i| there.get(i).copied())
            }
            None if sp != p => {
                let here: Vec<usize> = (0..n).filter(|&k| free(k)).collect();
                let there: Vec<usize> = (0..n).filter(|&k| free_there(k)).collect();
                here.iter().position(|&k| k == j).and_then(|i| there.get(i).copied())
            }
            None => Some(j),
        };
        swap[j] = partner.or(Some(j));
    }
    let swap: Vec<usize> = swap.into_iter().enumerate().map(|(j, k)| k.unwrap_or(j)).collect();
    // Partners come in pairs; a joint whose partner pairs elsewhere stays
    // on its own side as if on the centre line.
    (0..n).map(|j| if swap[swap[j]] == j { swap[j] } else { j }).collect()
}

/// Each joint's convention `Cⱼ` (see the module's doc), starting from the
/// one the reference pose `w` (world rotations) implies and corrected so
/// that the children's offsets mirror exactly.
fn conventions(s: &Skeleton, swap: &[usize], w: &[Quat], n: Vec3, sided_half_turn: bool) -> Vec<Quat> {
    let m = reflection(n);
    let mirrored = |v: Vec3| m * v;
    let mut c: Vec<Quat> = (0..s.len()).map(|j| (reflect_rotation(w[j], n).inverse() * w[swap[j]]).normalize()).collect();
    if sided_half_turn {
        for j in 0..s.len() {
            if swap[j] != j {
                c[j] = Quat::from_axis_angle(n, std::f32::consts::PI);
            }
        }
    }
    for j in 0..s.len() {
        let k = swap[j];
        if k < j {
            continue;
        }
        // Children placed by their own reflected position (centre joints
        // with position channels: a hips joint below a floor-level root)
        // are not bones of this joint.
        let placed = |ch: usize| swap[ch] == ch && s.joints[ch].has_position();
        let kids: Vec<usize> = s
            .children(j)
            .into_iter()
            .filter(|&ch| !placed(ch) && s.joints[ch].offset.length_squared() > 1e-12 && s.joints[swap[ch]].parent == Some(k))
            .collect();
        if k == j {
            // On the centre line `M Cⱼ` reflects the joint's own frame: across
            // the plane between a pair of sided children, else across the
            // reference's plane turned to hold the centre children.
            let pair = kids.iter().find(|&&ch| swap[ch] != ch).map(|&ch| s.joints[ch].offset - s.joints[swap[ch]].offset);
            let mut normal = pair.and_then(|v| v.try_normalize()).unwrap_or_else(|| reflection_normal(m * Mat3::from_quat(c[j])));
            if pair.is_none()
                && let Some(&ch) = kids.iter().find(|&&ch| swap[ch] == ch)
            {
                let o = s.joints[ch].offset.normalize();
                normal = (normal - o * normal.dot(o)).try_normalize().unwrap_or(normal);
            }
            c[j] = Quat::from_mat3(&(m * reflection(normal))).normalize();
            continue;
        }
        // A sided joint: turn the partner's bones onto the reflected ones
        // (the first child exactly, the second's plane), then the partner's
        // convention is this one's inverse reflection.
        let off = |ch: usize| (c[j] * s.joints[swap[ch]].offset, mirrored(s.joints[ch].offset));
        let fix = match kids.as_slice() {
            [] => Quat::IDENTITY,
            [a] => {
                let (d, d2) = off(*a);
                Quat::from_rotation_arc(d.normalize(), d2.normalize())
            }
            [a, b, ..] => {
                let ((d, d2), (l, l2)) = (off(*a), off(*b));
                align(d, Some(l), d2, Some(l2))
            }
        };
        c[j] = (fix * c[j]).normalize();
        c[k] = reflect_rotation(c[j], n).inverse().normalize();
    }
    c
}

/// The reflection across the plane through the origin with unit normal `n`.
fn reflection(n: Vec3) -> Mat3 {
    Mat3::IDENTITY - 2.0 * Mat3::from_cols(n * n.x, n * n.y, n * n.z)
}

/// The normal of a reflection matrix `r` (`I − r = 2 m mᵀ`).
fn reflection_normal(r: Mat3) -> Vec3 {
    let d = Mat3::IDENTITY - r;
    [d.x_axis, d.y_axis, d.z_axis]
        .into_iter()
        .max_by(|a, b| a.length_squared().total_cmp(&b.length_squared()))
        .and_then(|v| v.try_normalize())
        .unwrap_or(Vec3::X)
}

impl Mirror {
    /// The mirror of `s` (its roles in `map`) about `reference` (local
    /// rotations, one per joint, the skeleton's offsets as translations): a
    /// pose that stands roughly symmetrically, which gives the mirror plane
    /// (the left–right axis of its thighs) and each bone's roll.
    pub fn new(s: &Skeleton, map: &JointMap, reference: &[Quat]) -> Result<Mirror, RigError> {
        Mirror::with(s, map, reference, false)
    }

    /// [`Mirror::new`]; with `sided_half_turn` every sided joint's frame
    /// starts as its partner's turned half a turn about the plane's normal
    /// (the training rig's convention, see [`Mirror::for_clip`]) instead of
    /// what the reference pose implies.
    fn with(s: &Skeleton, map: &JointMap, reference: &[Quat], sided_half_turn: bool) -> Result<Mirror, RigError> {
        if !map::complete(&map.roles) {
            return Err(RigError::Missing(map::missing(&map.roles).join(", ")));
        }
        if reference.len() != s.len() {
            return Err(RigError::Empty);
        }
        let offsets: Vec<Vec3> = s.joints.iter().map(|j| j.offset).collect();
        let (w, p) = s.pose_fk(reference, &offsets);
        let lat = p[map.roles[&Role::UpperLegL]] - p[map.roles[&Role::UpperLegR]];
        let normal = Vec3::new(lat.x, 0.0, lat.z).try_normalize().unwrap_or(Vec3::X);
        let swap = partners(s, map);
        let convention = conventions(s, &swap, &w, normal, sided_half_turn);
        Ok(Mirror { swap, normal, convention })
    }

    /// The mirror of a clip (its roles in `map`). On the training rig
    /// (`prior`'s skeleton) the plane comes from its reference pose
    /// ([`PRIOR_REFERENCE`]) and every sided joint's convention is a half
    /// turn: its left and right bones run along +X and −X, and its elbows
    /// and knees bend about the same local axis on both sides, which a half
    /// turn keeps (the reference pose's own frames, a recorded frame, made
    /// mirrored clips that the prior reconstructed at 12.1° mean rotation
    /// error against 3.1° for the clips themselves; the half turn, 6.8°).
    /// On any other mapped rig the roll comes from the pose in which its
    /// mapped bones point as that reference's do ([`Rig::user_reference`]).
    /// A rig's own rest or most upright frame is no mirror: a walking frame
    /// would turn every mirrored bone by its own asymmetry.
    pub fn for_clip(m: &Motion, map: &JointMap, prior: &Skeleton) -> Result<Mirror, RigError> {
        let reference = || PRIOR_REFERENCE.iter().map(|q| Quat::from_array(*q).normalize()).collect::<Vec<Quat>>();
        if m.skeleton.same_topology(prior) && map.preset.as_deref() == Some("bandai") {
            return Mirror::with(&m.skeleton, map, &reference(), true);
        }
        if !map::complete(&map.roles) {
            return Err(RigError::Missing(map::missing(&map.roles).join(", ")));
        }
        if prior.len() != PRIOR_REFERENCE.len() {
            return Err(RigError::PriorUnmapped(format!("{} joints, the training rig has {}", prior.len(), PRIOR_REFERENCE.len())));
        }
        let rig = Rig::new(m, map.clone(), prior)?;
        Mirror::new(&m.skeleton, map, &rig.user_reference())
    }

    /// How far the mirrored clip's mapped joints are from the reflected
    /// original ones (the body's own asymmetry, in the clip's units): the
    /// largest distance over the frames.
    pub fn asymmetry(&self, m: &Motion, mirrored: &Motion, map: &JointMap) -> f32 {
        let mut worst = 0f32;
        for f in 0..m.frames().min(mirrored.frames()) {
            let (p, q) = (m.frame_world_positions(f), mirrored.frame_world_positions(f));
            for &j in map.roles.values() {
                worst = worst.max((q[self.swap[j]] - reflect_point(p[j], self.normal)).length());
            }
        }
        worst
    }

    /// `m` mirrored: the same skeleton, every frame reflected left for right.
    /// The root and centre-line joints with position channels (a hips joint
    /// animated below a floor-level root) take their reflected position;
    /// every other joint keeps its own translation, so bones keep their
    /// lengths (a glTF rig translates every joint).
    pub fn apply(&self, m: &Motion) -> Motion {
        let s = &m.skeleton;
        let n = s.len();
        let mut rotations = Vec::with_capacity(m.rotations.len());
        let mut translations = Vec::with_capacity(m.translations.len());
        let (mut world, mut pos) = (vec![Quat::IDENTITY; n], vec![Vec3::ZERO; n]);
        for f in 0..m.frames() {
            let (w, p) = s.pose_fk(m.frame_rotations(f), m.frame_translations(f));
            for ((wj, &k), c) in w.iter().zip(&self.swap).zip(&self.convention) {
                world[k] = (reflect_rotation(*wj, self.normal) * *c).normalize();
            }
            for k in 0..n {
                let (wp, pp) = match s.joints[k].parent {
                    Some(q) => (world[q], pos[q]),
                    None => (Quat::IDENTITY, Vec3::ZERO),
                };
                let t = if s.joints[k].parent.is_none() || (self.swap[k] == k && s.joints[k].has_position()) {
                    wp.inverse() * (reflect_point(p[self.swap[k]], self.normal) - pp)
                } else {
                    m.trans(f, k)
                };
                pos[k] = pp + wp * t;
                rotations.push((wp.inverse() * world[k]).normalize());
                translations.push(t);
            }
        }
        Motion { skeleton: s.clone(), fps: m.fps, rotations, translations }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::motion::rotation::Axis;
    use crate::motion::skeleton::{Channel, EndSite, Joint};

    /// A symmetric stick figure whose joint frames are not: every joint's
    /// rest carries its own arbitrary basis, as on the training rig.
    fn figure() -> (Skeleton, Vec<Quat>) {
        let names = [
            ("Hips", None, Vec3::new(0.0, 90.0, 0.0)),
            ("Spine", Some(0), Vec3::new(0.0, 10.0, 0.0)),
            ("Chest", Some(1), Vec3::new(0.0, 15.0, 0.0)),
            ("Neck", Some(2), Vec3::new(0.0, 20.0, 0.0)),
            ("Head", Some(3), Vec3::new(0.0, 8.0, 0.0)),
            ("Shoulder_L", Some(2), Vec3::new(5.0, 15.0, 0.0)),
            ("UpperArm_L", Some(5), Vec3::new(12.0, 0.0, 0.0)),
            ("LowerArm_L", Some(6), Vec3::new(0.0, -28.0, 0.0)),
            ("Hand_L", Some(7), Vec3::new(0.0, -25.0, 0.0)),
            ("Shoulder_R", Some(2), Vec3::new(-5.0, 15.0, 0.0)),
            ("UpperArm_R", Some(9), Vec3::new(-12.0, 0.0, 0.0)),
            ("LowerArm_R", Some(10), Vec3::new(0.0, -28.0, 0.0)),
            ("Hand_R", Some(11), Vec3::new(0.0, -25.0, 0.0)),
            ("UpperLeg_L", Some(0), Vec3::new(9.0, -5.0, 0.0)),
            ("LowerLeg_L", Some(13), Vec3::new(0.0, -40.0, 0.0)),
            ("Foot_L", Some(14), Vec3::new(0.0, -40.0, 0.0)),
            ("Toes_L", Some(15), Vec3::new(0.0, -5.0, 12.0)),
            ("UpperLeg_R", Some(0), Vec3::new(-9.0, -5.0, 0.0)),
            ("LowerLeg_R", Some(17), Vec3::new(0.0, -40.0, 0.0)),
            ("Foot_R", Some(18), Vec3::new(0.0, -40.0, 0.0)),
            ("Toes_R", Some(19), Vec3::new(0.0, -5.0, 12.0)),
            // An unmapped finger on each hand.
            ("Finger_L", Some(8), Vec3::new(0.0, -6.0, 1.0)),
            ("Finger_R", Some(12), Vec3::new(0.0, -6.0, 1.0)),
        ];
        // Rest bases: joint k's frame is turned by b(k); offsets are
        // expressed in the parent's turned frame so the rest shape stays.
        let b = |k: usize| Quat::from_euler(glam::EulerRot::XYZ, 0.3 * k as f32, -0.2 * k as f32 + 0.1, 0.15 * (k % 5) as f32);
        let pos = [Channel::Position(Axis::X), Channel::Position(Axis::Y), Channel::Position(Axis::Z)];
        let rot = [Channel::Rotation(Axis::Z), Channel::Rotation(Axis::X), Channel::Rotation(Axis::Y)];
        let joints: Vec<Joint> = names
            .iter()
            .map(|(name, parent, off)| Joint {
                name: name.to_string(),
                parent: *parent,
                offset: parent.map(|p| b(p).inverse() * *off).unwrap_or(*off),
                channels: if parent.is_none() { [pos.as_slice(), &rot].concat() } else { rot.to_vec() },
            })
            .collect();
        let s = Skeleton { joints, end_sites: vec![EndSite { parent: 4, offset: Vec3::new(0.0, 5.0, 0.0) }] };
        let reference: Vec<Quat> = (0..s.len())
            .map(|k| match s.joints[k].parent {
                Some(p) => b(p).inverse() * b(k),
                None => b(k),
            })
            .collect();
        (s, reference)
    }

    /// An asymmetric motion: the body turns, steps sideways and swings one
    /// arm and one leg more than the other.
    fn motion(s: &Skeleton, reference: &[Quat]) -> Motion {
        let frames = 30;
        let mut rotations = vec![];
        let mut translations = vec![];
        for f in 0..frames {
            let t = f as f32 / 10.0;
            for (k, j) in s.joints.iter().enumerate() {
                let wiggle =
                    Quat::from_euler(glam::EulerRot::XYZ, 0.4 * (t + k as f32).sin(), 0.3 * (1.3 * t).cos() * (k % 3) as f32, 0.2 * t * (k % 2) as f32);
                rotations.push(reference[k] * wiggle);
                translations.push(if j.parent.is_none() { Vec3::new(10.0 * t, 90.0 + t, -3.0 * t * t) } else { j.offset });
            }
        }
        Motion { skeleton: s.clone(), fps: 30.0, rotations, translations }
    }

    #[test]
    fn the_mirror_swaps_sides_and_reflects_world_positions() {
        let (s, reference) = figure();
        let mirror = Mirror::new(&s, &JointMap::detect(&s), &reference).unwrap();
        let name = |j: usize| s.joints[j].name.as_str();
        for (a, b) in [("UpperArm_L", "UpperArm_R"), ("Toes_R", "Toes_L"), ("Finger_L", "Finger_R"), ("Hips", "Hips"), ("Head", "Head")] {
            assert_eq!(name(mirror.swap[s.find(a).unwrap()]), b);
        }
        let m = motion(&s, &reference);
        let out = mirror.apply(&m);
        assert_eq!(out.rotations.len(), m.rotations.len());
        let n = mirror.normal;
        assert!((n.abs() - Vec3::X).length() < 1e-5, "the figure's left–right axis is X, got {n}");
        let mut worst = 0f32;
        for f in 0..m.frames() {
            let (p, po) = (m.frame_world_positions(f), out.frame_world_positions(f));
            for j in 0..s.len() {
                worst = worst.max((po[mirror.swap[j]] - reflect_point(p[j], n)).length());
            }
        }
        assert!(worst < 1e-3, "mirrored positions off by {worst}");
        assert!(mirror.asymmetry(&m, &out, &JointMap::detect(&s)) < 1e-3);
    }

    #[test]
    fn mirroring_twice_gives_the_clip_back() {
        let (s, reference) = figure();
        let mirror = Mirror::new(&s, &JointMap::detect(&s), &reference).unwrap();
        let m = motion(&s, &reference);
        let back = mirror.apply(&mirror.apply(&m));
        for (a, b) in m.rotations.iter().zip(&back.rotations) {
            assert!(a.dot(*b).abs() > 1.0 - 1e-5, "{a} vs {b}");
        }
        for (a, b) in m.translations.iter().zip(&back.translations) {
            assert!((*a - *b).length() < 1e-3);
        }
    }

    #[test]
    fn a_skeleton_without_legs_cannot_be_mirrored() {
        let (s, _) = figure();
        let arms = Skeleton { joints: s.joints[..13].to_vec(), end_sites: vec![] };
        let r = vec![Quat::IDENTITY; arms.len()];
        assert!(matches!(Mirror::new(&arms, &JointMap::detect(&arms), &r), Err(RigError::Missing(_))));
    }
}
