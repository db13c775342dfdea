//! Foreign rigs made from a clip of the training rig, with the same world
//! motion: renamed, reordered, joints inserted, every joint's rest basis
//! changed, other units and channel orders. Tests build their rigs with it,
//! and `nemf eval retarget` measures round trips on real clips with it.

use glam::{Quat, Vec3};
use serde::{Deserialize, Serialize};

use crate::motion::rotation::Axis;
use crate::motion::skeleton::{Channel, EndSite, Joint, Motion, Skeleton};

/// The conventions a foreign rig imitates.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Style {
    /// `mixamorig:` names, an extra spine joint, fingers, rest = first frame, cm.
    Mixamo,
    /// CMU names with hip and neck joints inserted, inches, random rest bases.
    Cmu,
    /// SMPL names, joints in breadth-first order, metres, random rest bases.
    Smpl,
    /// Names with no convention (side markers only): the automatic matcher's case.
    Plain,
}

impl Style {
    pub const ALL: [Style; 4] = [Style::Mixamo, Style::Cmu, Style::Smpl, Style::Plain];
    pub fn name(self) -> &'static str {
        match self {
            Style::Mixamo => "mixamo",
            Style::Cmu => "cmu",
            Style::Smpl => "smpl",
            Style::Plain => "plain",
        }
    }
}

/// `m` with joint `j`'s transform folded into its children and `j` removed
/// (only for a root with one child, like the training rig's `joint_Root`).
fn drop_root(m: &Motion) -> Motion {
    let s = &m.skeleton;
    if s.joints.first().is_none_or(|r| r.parent.is_some()) || s.children(0).len() != 1 {
        return m.clone();
    }
    let child = s.children(0)[0];
    let keep: Vec<usize> = (1..s.len()).collect();
    let mut out = select(m, &keep);
    let nj = out.joints();
    let c = child - 1;
    for f in 0..m.frames() {
        let (rr, rt) = (m.rot(f, 0), m.trans(f, 0));
        let i = f * nj + c;
        out.translations[i] = rt + rr * m.trans(f, child);
        out.rotations[i] = rr * m.rot(f, child);
    }
    out.skeleton.joints[c].offset = s.joints[0].offset + s.joints[child].offset;
    out
}

/// The joints `keep` of `m` (parents among them), in that order.
fn select(m: &Motion, keep: &[usize]) -> Motion {
    let s = &m.skeleton;
    let new_of = |old: usize| keep.iter().position(|&k| k == old);
    let joints = keep
        .iter()
        .map(|&k| {
            let j = &s.joints[k];
            Joint { name: j.name.clone(), parent: j.parent.and_then(new_of), offset: j.offset, channels: j.channels.clone() }
        })
        .collect();
    let end_sites = s.end_sites.iter().filter_map(|e| new_of(e.parent).map(|p| EndSite { parent: p, offset: e.offset })).collect();
    let mut rotations = Vec::with_capacity(m.frames() * keep.len());
    let mut translations = Vec::with_capacity(m.frames() * keep.len());
    for f in 0..m.frames() {
        for &k in keep {
            rotations.push(m.rot(f, k));
            translations.push(m.trans(f, k));
        }
    }
    Motion { skeleton: Skeleton { joints, end_sites }, fps: m.fps, rotations, translations }
}

/// Inserts a joint named `name` on the bone into `child`, `frac` of the way
/// along it, with no rotation of its own: world motion is unchanged.
pub fn split_bone(m: &Motion, child: usize, frac: f32, name: &str) -> Motion {
    let s = &m.skeleton;
    let n = s.len();
    // New order: the old joints with the new one just before `child`.
    let mut order: Vec<Option<usize>> = (0..n).map(Some).collect();
    order.insert(child, None);
    let pos_of_old = |old: usize| order.iter().position(|&o| o == Some(old)).unwrap_or(0);
    let mut joints = Vec::with_capacity(n + 1);
    for o in &order {
        match o {
            Some(k) => {
                let j = &s.joints[*k];
                let parent = if *k == child { Some(child) } else { j.parent.map(pos_of_old) };
                let offset = if *k == child { j.offset * (1.0 - frac) } else { j.offset };
                joints.push(Joint { name: j.name.clone(), parent, offset, channels: j.channels.clone() });
            }
            None => {
                let j = &s.joints[child];
                joints.push(Joint { name: name.to_string(), parent: j.parent.map(pos_of_old), offset: j.offset * frac, channels: j.channels.clone() });
            }
        }
    }
    let end_sites = s.end_sites.iter().map(|e| EndSite { parent: pos_of_old(e.parent), offset: e.offset }).collect();
    let mut rotations = Vec::with_capacity(m.frames() * (n + 1));
    let mut translations = Vec::with_capacity(m.frames() * (n + 1));
    for f in 0..m.frames() {
        for o in &order {
            match o {
                Some(k) if *k == child => {
                    rotations.push(m.rot(f, *k));
                    translations.push(m.trans(f, *k) * (1.0 - frac));
                }
                Some(k) => {
                    rotations.push(m.rot(f, *k));
                    translations.push(m.trans(f, *k));
                }
                None => {
                    rotations.push(Quat::IDENTITY);
                    translations.push(m.trans(f, child) * frac);
                }
            }
        }
    }
    Motion { skeleton: Skeleton { joints, end_sites }, fps: m.fps, rotations, translations }
}

/// Appends a leaf joint below `parent` whose local rotation at frame `f` is `rot(f)`.
pub fn add_leaf(m: &Motion, parent: usize, offset: Vec3, name: &str, rot: &dyn Fn(usize) -> Quat) -> Motion {
    let n = m.joints();
    let mut joints = m.skeleton.joints.clone();
    joints.push(Joint { name: name.into(), parent: Some(parent), offset, channels: m.skeleton.joints[parent].channels.clone() });
    let mut rotations = Vec::with_capacity(m.frames() * (n + 1));
    let mut translations = Vec::with_capacity(m.frames() * (n + 1));
    for f in 0..m.frames() {
        rotations.extend_from_slice(m.frame_rotations(f));
        rotations.push(rot(f));
        translations.extend_from_slice(m.frame_translations(f));
        translations.push(offset);
    }
    Motion { skeleton: Skeleton { joints, end_sites: m.skeleton.end_sites.clone() }, fps: m.fps, rotations, translations }
}

/// Changes every joint's rest basis by `b(j)` (the joint's frame turned by
/// it) keeping world motion identical: `L' = B_parent⁻¹ L B`, `t' = B_parent⁻¹ t`.
pub fn rebase(m: &Motion, b: &dyn Fn(usize) -> Quat) -> Motion {
    let s = &m.skeleton;
    let bs: Vec<Quat> = (0..s.len()).map(b).collect();
    let par = |j: usize| s.joints[j].parent.map(|p| bs[p]).unwrap_or(Quat::IDENTITY);
    let mut out = m.clone();
    let nj = s.len();
    for f in 0..m.frames() {
        for (j, b) in bs.iter().enumerate() {
            let i = f * nj + j;
            out.rotations[i] = (par(j).inverse() * m.rotations[i] * *b).normalize();
            out.translations[i] = par(j).inverse() * m.translations[i];
        }
    }
    for j in 0..nj {
        out.skeleton.joints[j].offset = par(j).inverse() * s.joints[j].offset;
    }
    for e in &mut out.skeleton.end_sites {
        e.offset = bs[e.parent].inverse() * e.offset;
    }
    out
}

/// Every length times `k` (other units).
pub fn scale_units(m: &Motion, k: f32) -> Motion {
    let mut out = m.clone();
    out.translations.iter_mut().for_each(|t| *t *= k);
    out.skeleton.joints.iter_mut().for_each(|j| j.offset *= k);
    out.skeleton.end_sites.iter_mut().for_each(|e| e.offset *= k);
    out
}

/// Joints in breadth-first order (parents still first).
fn breadth_first(m: &Motion) -> Motion {
    let s = &m.skeleton;
    let mut order: Vec<usize> = (0..s.len()).filter(|&j| s.joints[j].parent.is_none()).collect();
    let mut i = 0;
    while i < order.len() {
        order.extend(s.children(order[i]));
        i += 1;
    }
    select(m, &order)
}

/// Rotation channels in `order` (positions only on roots).
fn channels(m: &mut Motion, order: [Axis; 3]) {
    for j in &mut m.skeleton.joints {
        let mut c: Vec<Channel> =
            if j.parent.is_none() { vec![Channel::Position(Axis::X), Channel::Position(Axis::Y), Channel::Position(Axis::Z)] } else { vec![] };
        c.extend(order.iter().map(|&a| Channel::Rotation(a)));
        j.channels = c;
    }
}

fn rename(m: &mut Motion, f: &dyn Fn(&str) -> Option<String>) {
    for j in &mut m.skeleton.joints {
        if let Some(n) = f(&j.name) {
            j.name = n;
        }
    }
}

/// A deterministic "random" rotation per joint (up to ~±90° about a tilted axis).
fn scrambled(j: usize) -> Quat {
    let h = |k: u32| ((j as u32).wrapping_mul(2654435761).wrapping_add(k.wrapping_mul(40503)) % 1000) as f32 / 1000.0;
    let axis = Vec3::new(h(1) - 0.5, h(2) - 0.5, h(3) - 0.5).try_normalize().unwrap_or(Vec3::Y);
    Quat::from_axis_angle(axis, (h(4) - 0.5) * 3.0)
}

/// Finger-like leaves under both hands, moving on their own.
fn fingers(m: &Motion, names: [[&str; 2]; 2]) -> Motion {
    let mut out = m.clone();
    for (side, [a, b]) in ["Hand_L", "Hand_R"].iter().zip(names) {
        let Some(h) = out.skeleton.find(side) else { continue };
        let dir = out.skeleton.end_sites.iter().find(|e| e.parent == h).map(|e| e.offset).unwrap_or(Vec3::X * 5.0).normalize_or_zero();
        out = add_leaf(&out, h, dir * 4.0, a, &|f| Quat::from_rotation_z(0.4 * (f as f32 * 0.2).sin()));
        out = add_leaf(&out, h, dir * 3.0 + Vec3::Z * 1.5, b, &|f| Quat::from_rotation_y(0.3 * (f as f32 * 0.13).cos()));
    }
    out
}

/// The limb names Mixamo and CMU share (`LeftForeArm`, `RightUpLeg`, …) for
/// the training rig's; other names unchanged.
fn limb_name(n: &str) -> &str {
    match n {
        "Shoulder_L" => "LeftShoulder",
        "UpperArm_L" => "LeftArm",
        "LowerArm_L" => "LeftForeArm",
        "Hand_L" => "LeftHand",
        "UpperLeg_L" => "LeftUpLeg",
        "LowerLeg_L" => "LeftLeg",
        "Foot_L" => "LeftFoot",
        "Toes_L" => "LeftToeBase",
        "Shoulder_R" => "RightShoulder",
        "UpperArm_R" => "RightArm",
        "LowerArm_R" => "RightForeArm",
        "Hand_R" => "RightHand",
        "UpperLeg_R" => "RightUpLeg",
        "LowerLeg_R" => "RightLeg",
        "Foot_R" => "RightFoot",
        "Toes_R" => "RightToeBase",
        other => other,
    }
}

/// `m` (on the training rig) rebuilt in `style`, with identical world motion
/// of the joints the two share (lengths in the style's units).
pub fn foreign(m: &Motion, style: Style) -> Motion {
    let find = |m: &Motion, n: &str| m.skeleton.find(n).unwrap_or(0);
    let mut out = drop_root(m);
    match style {
        Style::Mixamo => {
            out = fingers(&out, [["LeftHandIndex1", "LeftHandThumb1"], ["RightHandIndex1", "RightHandThumb1"]]);
            out = split_bone(&out, find(&out, "Chest"), 0.5, "Spine1");
            rename(&mut out, &|n| {
                let t = match n {
                    "Chest" => "Spine2",
                    other => limb_name(other),
                };
                Some(format!("mixamorig:{t}"))
            });
            // World-aligned frames in the first frame's pose: that frame is the rest.
            let w = out.fk();
            let first: Vec<Quat> = w.frame_rotations(0).to_vec();
            out = rebase(&out, &|j| first[j].inverse());
            channels(&mut out, [Axis::Z, Axis::X, Axis::Y]);
        }
        Style::Cmu => {
            out = fingers(&out, [["LeftFingerBase", "LThumb"], ["RightFingerBase", "RThumb"]]);
            out = split_bone(&out, find(&out, "UpperLeg_L"), 0.6, "LHipJoint");
            out = split_bone(&out, find(&out, "UpperLeg_R"), 0.6, "RHipJoint");
            out = split_bone(&out, find(&out, "Chest"), 0.5, "MidSpine");
            out = split_bone(&out, find(&out, "Head"), 0.5, "Neck1");
            rename(&mut out, &|n| {
                Some(
                    match n {
                        "Spine" => "LowerBack",
                        "MidSpine" => "Spine",
                        "Chest" => "Spine1",
                        other => limb_name(other),
                    }
                    .to_string(),
                )
            });
            out = rebase(&out, &scrambled);
            out = scale_units(&out, 1.0 / 2.54);
            channels(&mut out, [Axis::Z, Axis::Y, Axis::X]);
        }
        Style::Smpl => {
            out = split_bone(&out, find(&out, "Chest"), 0.5, "Spine2");
            out = add_leaf(&out, find(&out, "Hand_L"), Vec3::X * 8.0, "L_Hand", &|_| Quat::IDENTITY);
            out = add_leaf(&out, find(&out, "Hand_R"), -Vec3::X * 8.0, "R_Hand", &|_| Quat::IDENTITY);
            rename(&mut out, &|n| {
                Some(
                    match n {
                        "Hips" => "Pelvis",
                        "Spine" => "Spine1",
                        "Chest" => "Spine3",
                        "Shoulder_L" => "L_Collar",
                        "UpperArm_L" => "L_Shoulder",
                        "LowerArm_L" => "L_Elbow",
                        "Hand_L" => "L_Wrist",
                        "UpperLeg_L" => "L_Hip",
                        "LowerLeg_L" => "L_Knee",
                        "Foot_L" => "L_Ankle",
                        "Toes_L" => "L_Foot",
                        "Shoulder_R" => "R_Collar",
                        "UpperArm_R" => "R_Shoulder",
                        "LowerArm_R" => "R_Elbow",
                        "Hand_R" => "R_Wrist",
                        "UpperLeg_R" => "R_Hip",
                        "LowerLeg_R" => "R_Knee",
                        "Foot_R" => "R_Ankle",
                        "Toes_R" => "R_Foot",
                        other => other,
                    }
                    .to_string(),
                )
            });
            out = breadth_first(&out);
            out = rebase(&out, &|j| scrambled(j + 7));
            out = scale_units(&out, 0.01);
            channels(&mut out, [Axis::X, Axis::Y, Axis::Z]);
        }
        Style::Plain => {
            out = split_bone(&out, find(&out, "Neck"), 0.5, "LowerNeck");
            rename(&mut out, &|n| {
                let side = if n.ends_with("_L") {
                    "_L"
                } else if n.ends_with("_R") {
                    "_R"
                } else {
                    ""
                };
                let i =
                    ["Hips", "Spine", "LowerNeck", "Chest", "Neck", "Head", "Shoulder", "UpperArm", "LowerArm", "Hand", "UpperLeg", "LowerLeg", "Foot", "Toes"]
                        .iter()
                        .position(|b| n.trim_end_matches(side) == *b)?;
                Some(format!("bone{i:02}{side}"))
            });
            out = rebase(&out, &|j| scrambled(j + 3));
            channels(&mut out, [Axis::Y, Axis::X, Axis::Z]);
        }
    }
    out
}

/// Other proportions: leg bones times `legs`, arm bones times `arms`, and
/// the root's path times `legs` (a longer-legged character covers more
/// ground with the same steps).
pub fn proportions(m: &Motion, legs: f32, arms: f32) -> Motion {
    let mut out = m.clone();
    let nj = m.joints();
    let k: Vec<f32> = m
        .skeleton
        .joints
        .iter()
        .map(|j| {
            let n = j.name.to_ascii_lowercase();
            let is = |w: &[&str]| w.iter().any(|x| n.contains(x));
            if is(&["leg", "knee", "ankle", "foot", "toe", "calf", "thigh"]) {
                legs
            } else if is(&["arm", "elbow", "wrist", "hand"]) {
                arms
            } else {
                1.0
            }
        })
        .collect();
    for (j, joint) in out.skeleton.joints.iter_mut().enumerate() {
        if joint.parent.is_some() {
            joint.offset *= k[j];
        }
    }
    for f in 0..m.frames() {
        for (j, &kj) in k.iter().enumerate() {
            let s = if m.skeleton.joints[j].parent.is_some() { kj } else { legs };
            out.translations[f * nj + j] *= s;
        }
    }
    out
}
