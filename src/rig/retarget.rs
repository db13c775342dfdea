//! Motion between the user's skeleton and the prior's, through world-space
//! joint rotations relative to a reference pose in which both stand the same way.
//!
//! Joint frames differ between rigs (the training rig has every bone along
//! its joint's ±X with the pose in the rotations; Mixamo and CMU rigs have
//! world-aligned rests; some files rest in their first frame), so local
//! rotations cannot be copied. Instead:
//!
//! * **Reference pose.** The prior's is a standing frame of its training data
//!   ([`PRIOR_REFERENCE`]). The user's is derived: the most upright pose among
//!   the rig's rest and the clip's frames (spine up, legs down, arms down),
//!   turned to face the way the prior's faces, then every mapped bone swung
//!   (minimal rotation; hips and chest also by their left–right axis) so that
//!   it points where the prior's reference bone points. Twist about each
//!   bone cannot be read from positions: for a clip of at least a second it
//!   is chosen so the clip on the prior's skeleton turns its limbs the way
//!   the prior's data does on average ([`super::twist`]; thighs and upper
//!   arms also by how the knee and elbow hinge below them); for a pose or two
//!   (a character's rest) it comes from the user's own upright pose.
//! * **Transfer.** A mapped joint's world rotation relative to its reference
//!   (`W · W_ref⁻¹`) is the same on both skeletons; then a small swing makes
//!   each bone point exactly where the source bone points (extra joints in
//!   between, such as a fourth spine joint, would otherwise bend it away).
//!   Joints without a role keep the user's own local rotations (from a base
//!   motion the caller gives: the keys interpolated, the clip itself).
//! * **Root.** Scaled by the ratio of leg lengths about the origin, with the
//!   floor (lowest foot joint of the clip) mapped onto the prior's floor, so
//!   units and proportions can differ and the feet stay on the ground.

use std::collections::BTreeMap;

use glam::{Mat3, Quat, Vec3};

use super::RigError;
use super::map::JointMap;
use super::roles::Role;
use super::twist::Recentre;
use crate::motion::skeleton::{Motion, Skeleton};

/// The prior's reference pose: local rotations (x, y, z, w) of the training
/// rig's 22 joints in a standing frame of its data (the most upright frame,
/// by [`upright_score`], of `dataset-2_raise-up-both-hands_normal_001.bvh`,
/// heading removed; `rig::retarget::tests::print_prior_reference` regenerates it).
pub const PRIOR_REFERENCE: [[f32; 4]; 22] = [
    [0.000000, 0.000000, 0.000000, 1.000000],
    [0.001894, -0.001928, 0.700747, 0.713405],
    [0.708259, -0.016913, 0.018701, 0.705502],
    [0.003899, 0.002529, -0.017399, 0.999838],
    [-0.017076, 0.026004, 0.013042, 0.999431],
    [-0.001976, -0.025932, 0.037066, 0.998974],
    [-0.413204, -0.426844, -0.577960, 0.559491],
    [0.198247, -0.250265, -0.582558, 0.747456],
    [0.151768, -0.144173, 0.022382, 0.977589],
    [0.047206, -0.027826, 0.000371, 0.998497],
    [0.454685, -0.390708, 0.521633, 0.607048],
    [0.220420, -0.278451, -0.543444, 0.760624],
    [0.136319, -0.134599, 0.018691, 0.981301],
    [0.045927, 0.005605, 0.043843, 0.997967],
    [-0.033302, 0.078083, -0.996025, 0.026974],
    [0.001593, 0.134407, -0.000216, 0.990925],
    [0.030149, -0.517454, -0.019269, 0.854963],
    [-0.000000, -0.144177, 0.000000, 0.989552],
    [-0.995340, 0.006421, 0.014859, -0.095063],
    [0.001435, 0.109511, -0.000130, 0.993985],
    [0.064330, -0.510646, -0.022081, 0.857097],
    [-0.000598, -0.168180, 0.000051, 0.985756],
];

/// Height of the prior's lowest foot joint above its floor (cm): the median
/// over training clips of each clip's lowest foot/toe joint height.
pub const PRIOR_FLOOR: f32 = 4.25;

/// How the user's skeleton and the prior's correspond.
#[derive(Clone, Debug)]
pub struct Rig {
    /// The user's skeleton, returned unchanged with every result.
    pub user: Skeleton,
    pub map: JointMap,
    prior: Skeleton,
    /// Role → joint of the prior's skeleton.
    prior_roles: BTreeMap<Role, usize>,
    /// Per joint of each skeleton: its role.
    role_user: Vec<Option<Role>>,
    role_prior: Vec<Option<Role>>,
    /// Per role: the role its bone aims at and the left–right pair fixing its
    /// turn, both mapped on the user's side (the prior maps every role).
    aim: BTreeMap<Role, Role>,
    lateral: BTreeMap<Role, (Role, Role)>,
    /// World rotations of each skeleton's reference pose.
    ref_user: Vec<Quat>,
    ref_prior: Vec<Quat>,
    ref_prior_local: Vec<Quat>,
    /// Prior units per user unit, and the two floors.
    scale: f32,
    floor_user: f32,
    floor_prior: f32,
}

/// Position of joint `c` below `j`, given `j`'s world transform and the local
/// transforms of the joints in between.
fn chain_point(s: &Skeleton, j: usize, c: usize, wj: Quat, pj: Vec3, local: &dyn Fn(usize) -> Quat, trans: &dyn Fn(usize) -> Vec3) -> Vec3 {
    let mut path = vec![];
    let mut k = c;
    while k != j {
        path.push(k);
        match s.joints[k].parent {
            Some(p) => k = p,
            None => return pj,
        }
    }
    let (mut r, mut p) = (wj, pj);
    for (i, &k) in path.iter().rev().enumerate() {
        p += r * trans(k);
        if i + 1 < path.len() {
            r *= local(k);
        }
    }
    p
}

/// The rotation taking direction `d` (and, when given, the plane of `d` and
/// `l`) onto `d2` (and `l2`).
pub(super) fn align(d: Vec3, l: Option<Vec3>, d2: Vec3, l2: Option<Vec3>) -> Quat {
    let (a, b) = (d.normalize_or_zero(), d2.normalize_or_zero());
    if a == Vec3::ZERO || b == Vec3::ZERO {
        return Quat::IDENTITY;
    }
    let basis = |x: Vec3, l: Vec3| {
        let y = (l - x * x.dot(l)).normalize_or_zero();
        (y != Vec3::ZERO).then(|| Mat3::from_cols(x, y, x.cross(y)))
    };
    if let (Some(l), Some(l2)) = (l, l2)
        && let (Some(f), Some(f2)) = (basis(a, l), basis(b, l2))
    {
        return Quat::from_mat3(&(f2 * f.transpose())).normalize();
    }
    Quat::from_rotation_arc(a, b)
}

/// How upright a pose stands: spine up, legs down, arms hanging (higher is
/// more upright; 5 at most).
pub fn upright_score(p: &[Vec3], roles: &BTreeMap<Role, usize>) -> f32 {
    let dir = |a: Role, b: Role| match (roles.get(&a), roles.get(&b)) {
        (Some(&a), Some(&b)) => (p[b] - p[a]).normalize_or_zero().y,
        _ => 0.0,
    };
    let head = if roles.contains_key(&Role::Head) { Role::Head } else { Role::Neck };
    dir(Role::Hips, head)
        + dir(Role::FootL, Role::Hips)
        + dir(Role::FootR, Role::Hips)
        + 0.5 * dir(Role::HandL, Role::UpperArmL)
        + 0.5 * dir(Role::HandR, Role::UpperArmR)
}

/// Length from one joint down to another along the hierarchy (rest offsets).
fn chain_length(s: &Skeleton, top: usize, mut c: usize) -> f32 {
    let mut len = 0.0;
    while c != top {
        len += s.joints[c].offset.length();
        match s.joints[c].parent {
            Some(p) => c = p,
            None => break,
        }
    }
    len
}

fn leg_length(s: &Skeleton, roles: &BTreeMap<Role, usize>) -> f32 {
    let side = |u: Role, f: Role| match (roles.get(&u), roles.get(&f)) {
        (Some(&u), Some(&f)) => chain_length(s, u, f),
        _ => 0.0,
    };
    0.5 * (side(Role::UpperLegL, Role::FootL) + side(Role::UpperLegR, Role::FootR))
}

/// Lowest height of the mapped foot and toe joints over a clip.
fn floor_of(m: &Motion, roles: &BTreeMap<Role, usize>) -> f32 {
    let feet: Vec<usize> = [Role::FootL, Role::FootR, Role::ToesL, Role::ToesR].iter().filter_map(|r| roles.get(r).copied()).collect();
    let w = m.fk();
    let mut low = f32::INFINITY;
    for f in 0..w.frames() {
        let p = w.frame_positions(f);
        for &j in &feet {
            low = low.min(p[j].y);
        }
    }
    if low.is_finite() { low } else { 0.0 }
}

/// Facing direction (horizontal) of a pose: left hip → right hip crossed with up.
fn facing(p: &[Vec3], roles: &BTreeMap<Role, usize>) -> Vec3 {
    let (l, r) = (roles[&Role::UpperLegL], roles[&Role::UpperLegR]);
    let lat = p[l] - p[r];
    let f = lat.cross(Vec3::Y);
    let f = Vec3::new(f.x, 0.0, f.z);
    f.try_normalize().unwrap_or(Vec3::Z)
}

impl Rig {
    /// The correspondence between `clip`'s skeleton (mapped by `map`) and the
    /// prior's; `clip`'s frames give the user's upright pose and floor.
    pub fn new(clip: &Motion, map: JointMap, prior: &Skeleton) -> Result<Rig, RigError> {
        if clip.frames() == 0 {
            return Err(RigError::Empty);
        }
        let user = clip.skeleton.clone();
        map.validate(&user)?;
        let pm = JointMap::detect(prior);
        if pm.roles.len() != Role::ALL.len() || prior.len() != PRIOR_REFERENCE.len() {
            return Err(RigError::PriorUnmapped(format!("{} of {} roles found", pm.roles.len(), Role::ALL.len())));
        }
        let prior_roles = pm.roles;
        let mut role_user = vec![None; user.len()];
        for (&r, &j) in &map.roles {
            role_user[j] = Some(r);
        }
        let mut role_prior = vec![None; prior.len()];
        for (&r, &j) in &prior_roles {
            role_prior[j] = Some(r);
        }
        let mut aim = BTreeMap::new();
        let mut lateral = BTreeMap::new();
        for &r in map.roles.keys() {
            if let Some(&a) = r.aims().iter().find(|a| map.roles.contains_key(a)) {
                aim.insert(r, a);
            }
            if let Some(&pair) = r.lateral().iter().find(|(a, b)| map.roles.contains_key(a) && map.roles.contains_key(b)) {
                lateral.insert(r, pair);
            }
        }
        // The prior's reference pose.
        let ref_prior_local: Vec<Quat> = PRIOR_REFERENCE.iter().map(|q| Quat::from_array(*q).normalize()).collect();
        let prior_offsets: Vec<Vec3> = prior.joints.iter().map(|j| j.offset).collect();
        let (ref_prior, pos_prior) = prior.pose_fk(&ref_prior_local, &prior_offsets);

        // The user's most upright pose: the rest or a frame of the clip.
        let rest_rot = vec![Quat::IDENTITY; user.len()];
        let rest_trans: Vec<Vec3> = user.joints.iter().map(|j| j.offset).collect();
        let (_, rest_pos) = user.pose_fk(&rest_rot, &rest_trans);
        let (mut local, mut trans) = (rest_rot.clone(), rest_trans.clone());
        let mut best = upright_score(&rest_pos, &map.roles);
        let step = (clip.frames() / 200).max(1);
        for f in (0..clip.frames()).step_by(step) {
            let (_, p) = user.pose_fk(clip.frame_rotations(f), clip.frame_translations(f));
            let s = upright_score(&p, &map.roles);
            if s > best + 1e-3 {
                best = s;
                local = clip.frame_rotations(f).to_vec();
                trans = clip.frame_translations(f).to_vec();
            }
        }
        // Face the prior's way, then point every mapped bone like the prior's.
        let (_, p) = user.pose_fk(&local, &trans);
        let yaw = Quat::from_rotation_arc(facing(&p, &map.roles), facing(&pos_prior, &prior_roles));
        for k in 0..user.len() {
            if user.joints[k].parent.is_none() {
                local[k] = yaw * local[k];
                trans[k] = yaw * trans[k];
            }
        }
        for k in 0..user.len() {
            let Some(r) = role_user[k] else { continue };
            let Some(&a) = aim.get(&r) else { continue };
            let (w, p) = user.pose_fk(&local, &trans);
            let lat = lateral.get(&r);
            let d = p[map.roles[&a]] - p[k];
            let l = lat.map(|(x, y)| p[map.roles[x]] - p[map.roles[y]]);
            let d2 = pos_prior[prior_roles[&a]] - pos_prior[prior_roles[&r]];
            let l2 = lat.map(|(x, y)| pos_prior[prior_roles[x]] - pos_prior[prior_roles[y]]);
            let wk = align(d, l, d2, l2) * w[k];
            let wp = user.joints[k].parent.map(|q| w[q]).unwrap_or(Quat::IDENTITY);
            local[k] = (wp.inverse() * wk).normalize();
        }
        let (mut ref_user, ref_pos) = user.pose_fk(&local, &trans);
        let sides = Recentre { user: &user, roles: &map.roles, aim: &aim, lateral: &lateral, prior, role_prior: &role_prior };
        sides.recentre(clip, &mut ref_user, &ref_pos, &ref_prior, &ref_prior_local);

        let (leg_u, leg_p) = (leg_length(&user, &map.roles), leg_length(prior, &prior_roles));
        if leg_u <= 0.0 || !leg_u.is_finite() {
            return Err(RigError::ZeroBone(user.joints[map.roles[&Role::UpperLegL]].name.clone()));
        }
        let floor_user = floor_of(clip, &map.roles);
        Ok(Rig {
            user,
            map,
            prior: prior.clone(),
            prior_roles,
            role_user,
            role_prior,
            aim,
            lateral,
            ref_user,
            ref_prior,
            ref_prior_local,
            scale: leg_p / leg_u,
            floor_user,
            floor_prior: PRIOR_FLOOR,
        })
    }

    /// Local rotations of the user's reference pose: its mapped bones point
    /// as the prior's symmetric reference pose's do (what
    /// [`super::mirror::Mirror`] reflects about).
    pub fn user_reference(&self) -> Vec<Quat> {
        let w = &self.ref_user;
        (0..self.user.len())
            .map(|k| match self.user.joints[k].parent {
                Some(q) => (w[q].inverse() * w[k]).normalize(),
                None => w[k],
            })
            .collect()
    }

    /// Prior units per user unit.
    pub fn scale(&self) -> f32 {
        self.scale
    }

    /// A user-space point in the prior's space (root positions, path points).
    pub fn point_to_prior(&self, v: Vec3) -> Vec3 {
        Vec3::new(v.x * self.scale, (v.y - self.floor_user) * self.scale + self.floor_prior, v.z * self.scale)
    }

    pub fn point_to_user(&self, v: Vec3) -> Vec3 {
        Vec3::new(v.x / self.scale, (v.y - self.floor_prior) / self.scale + self.floor_user, v.z / self.scale)
    }

    /// The prior-skeleton joint that plays the role of user joint `j`, if any.
    pub fn prior_joint(&self, j: usize) -> Option<usize> {
        self.role_user.get(j).copied().flatten().map(|r| self.prior_roles[&r])
    }

    /// The two skeletons as source or target of a transfer.
    fn user_side(&self) -> Side<'_> {
        Side { skel: &self.user, roles: &self.map.roles, role_of: &self.role_user, reference: &self.ref_user }
    }

    fn prior_side(&self) -> Side<'_> {
        Side { skel: &self.prior, roles: &self.prior_roles, role_of: &self.role_prior, reference: &self.ref_prior }
    }

    /// One frame carried from `src` (its world rotations `ws` and positions
    /// `ps`) onto `dst`, whose `local`/`trans` start as the pose joints
    /// without a mapped role keep; `hips` is the target's hips position. The
    /// same code serves both directions.
    #[allow(clippy::too_many_arguments)]
    fn carry_frame(&self, src: &Side, ws: &[Quat], ps: &[Vec3], dst: &Side, local: &mut [Quat], trans: &mut [Vec3], hips: Vec3) {
        let n = dst.skel.len();
        let hips_dst = dst.roles[&Role::Hips];
        let (mut w, mut p) = (vec![Quat::IDENTITY; n], vec![Vec3::ZERO; n]);
        for k in 0..n {
            let (wpar, ppar) = match dst.skel.joints[k].parent {
                Some(q) => (w[q], p[q]),
                None => (Quat::IDENTITY, Vec3::ZERO),
            };
            if k == hips_dst {
                trans[k] = wpar.inverse() * (hips - ppar);
            }
            p[k] = ppar + wpar * trans[k];
            let Some(r) = dst.role_of[k].filter(|r| src.roles.contains_key(r)) else {
                w[k] = wpar * local[k];
                continue;
            };
            let i = src.roles[&r];
            let mut wk = ws[i] * src.reference[i].inverse() * dst.reference[k];
            if let Some(&a) = self.aim.get(&r) {
                // Joints between this one and the one it aims at are not
                // mapped: their pose is still the starting one.
                let at = |c: usize, wk: Quat| chain_point(dst.skel, k, c, wk, p[k], &|j| local[j], &|j| trans[j]);
                let d = at(dst.roles[&a], wk) - p[k];
                let d2 = ps[src.roles[&a]] - ps[i];
                let lat = self.lateral.get(&r);
                let l = lat.map(|(x, y)| at(dst.roles[x], wk) - at(dst.roles[y], wk));
                let l2 = lat.map(|(x, y)| ps[src.roles[x]] - ps[src.roles[y]]);
                wk = align(d, l, d2, l2) * wk;
            }
            local[k] = (wpar.inverse() * wk).normalize();
            w[k] = wk;
        }
    }

    /// `m` (on the user's skeleton) carried onto the prior's skeleton.
    pub fn to_prior(&self, m: &Motion) -> Motion {
        let np = self.prior.len();
        let offsets: Vec<Vec3> = self.prior.joints.iter().map(|j| j.offset).collect();
        let hips_u = self.map.roles[&Role::Hips];
        let (src, dst) = (self.user_side(), self.prior_side());
        let mut rotations = Vec::with_capacity(m.frames() * np);
        let mut translations = Vec::with_capacity(m.frames() * np);
        for f in 0..m.frames() {
            let (wu, pu) = m.skeleton.pose_fk(m.frame_rotations(f), m.frame_translations(f));
            let mut local = self.ref_prior_local.clone();
            let mut trans = offsets.clone();
            self.carry_frame(&src, &wu, &pu, &dst, &mut local, &mut trans, self.point_to_prior(pu[hips_u]));
            rotations.extend(local);
            translations.extend(trans);
        }
        Motion { skeleton: self.prior.clone(), fps: m.fps, rotations, translations }
    }

    /// `p` (on the prior's skeleton) carried onto the user's skeleton; joints
    /// without a role take their local rotation and translation from `base`
    /// (frame `f` of `base` for frame `f`, its last frame past its end).
    pub fn to_user(&self, p: &Motion, base: &Motion) -> Motion {
        let nu = self.user.len();
        let hips_p = self.prior_roles[&Role::Hips];
        let rest: Vec<Vec3> = self.user.joints.iter().map(|j| j.offset).collect();
        let (src, dst) = (self.prior_side(), self.user_side());
        let mut rotations = Vec::with_capacity(p.frames() * nu);
        let mut translations = Vec::with_capacity(p.frames() * nu);
        for f in 0..p.frames() {
            let (wp, pp) = p.skeleton.pose_fk(p.frame_rotations(f), p.frame_translations(f));
            let (mut local, mut trans) = if base.frames() > 0 && base.joints() == nu {
                let b = f.min(base.frames() - 1);
                (base.frame_rotations(b).to_vec(), base.frame_translations(b).to_vec())
            } else {
                (vec![Quat::IDENTITY; nu], rest.clone())
            };
            self.carry_frame(&src, &wp, &pp, &dst, &mut local, &mut trans, self.point_to_user(pp[hips_p]));
            rotations.extend(local);
            translations.extend(trans);
        }
        Motion { skeleton: self.user.clone(), fps: p.fps, rotations, translations }
    }
}

/// A skeleton with its roles and reference pose, as one end of a transfer.
struct Side<'a> {
    skel: &'a Skeleton,
    roles: &'a BTreeMap<Role, usize>,
    role_of: &'a [Option<Role>],
    reference: &'a [Quat],
}

#[cfg(test)]
pub(super) mod tests {
    use super::*;

    /// Regenerates [`PRIOR_REFERENCE`] and [`PRIOR_FLOOR`] from training
    /// clips: `NEMF_REF_DIR=data/train cargo test --release print_prior_reference -- --ignored --nocapture`.
    #[test]
    #[ignore]
    fn print_prior_reference() {
        let dir = std::path::PathBuf::from(std::env::var("NEMF_REF_DIR").expect("NEMF_REF_DIR"));
        let clip = crate::motion::bvh::load(&dir.join("dataset-2/dataset-2_raise-up-both-hands_normal_001.bvh")).unwrap();
        let map = JointMap::detect(&clip.skeleton);
        let mut best = (f32::MIN, 0);
        let w = clip.fk();
        for f in 0..clip.frames() {
            let s = upright_score(w.frame_positions(f), &map.roles);
            if s > best.0 {
                best = (s, f);
            }
        }
        let mut local = clip.frame_rotations(best.1).to_vec();
        let hips = map.roles[&Role::Hips];
        let p = w.frame_positions(best.1);
        let yaw = Quat::from_rotation_arc(facing(p, &map.roles), Vec3::Z);
        local[hips] = yaw * local[hips];
        println!("frame {} score {}", best.1, best.0);
        println!("pub const PRIOR_REFERENCE: [[f32; 4]; 22] = [");
        for q in &local {
            println!("    [{:.6}, {:.6}, {:.6}, {:.6}],", q.x, q.y, q.z, q.w);
        }
        println!("];");
        let mut floors = vec![];
        let mut files: Vec<_> = walk(&dir);
        files.sort();
        for f in files.iter().step_by((files.len() / 200).max(1)) {
            if let Ok(m) = crate::motion::bvh::load(f) {
                floors.push(floor_of(&m, &map.roles));
            }
        }
        floors.sort_by(f32::total_cmp);
        println!("PRIOR_FLOOR {} over {} clips", floors[floors.len() / 2], floors.len());
    }

    pub(in crate::rig) fn walk(d: &std::path::Path) -> Vec<std::path::PathBuf> {
        let mut out = vec![];
        for e in std::fs::read_dir(d).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                out.extend(walk(&p));
            } else if p.extension().is_some_and(|x| x == "bvh") {
                out.push(p);
            }
        }
        out
    }
}
