//! Body parts: the timeline's lanes and Shift+I key a part of the body —
//! root, spine and head, each arm, each leg — so the joints of a part are
//! found from the rig's humanoid roles, whatever the joints are called.

use crate::motion::Skeleton;
use crate::rig::{JointMap, Role};

/// A part of the body, as the timeline shows it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Part {
    Root,
    SpineHead,
    ArmL,
    ArmR,
    LegL,
    LegR,
}

impl Part {
    pub const ALL: [Part; 6] = [Part::Root, Part::SpineHead, Part::ArmL, Part::ArmR, Part::LegL, Part::LegR];

    pub fn label(self) -> &'static str {
        match self {
            Part::Root => "Root",
            Part::SpineHead => "Spine / head",
            Part::ArmL => "Left arm",
            Part::ArmR => "Right arm",
            Part::LegL => "Left leg",
            Part::LegR => "Right leg",
        }
    }

    fn of_role(r: Role) -> Part {
        use Role::*;
        match r {
            Hips => Part::Root,
            Spine | Chest | Neck | Head => Part::SpineHead,
            ShoulderL | UpperArmL | LowerArmL | HandL => Part::ArmL,
            ShoulderR | UpperArmR | LowerArmR | HandR => Part::ArmR,
            UpperLegL | LowerLegL | FootL | ToesL => Part::LegL,
            UpperLegR | LowerLegR | FootR | ToesR => Part::LegR,
        }
    }
}

/// The part of each joint: that of the nearest joint at or above it with a
/// role (a finger goes with its hand, a spine joint the map skipped with
/// the spine); joints above the hips, and every joint of a rig without
/// roles, are the root's.
pub fn parts_of(s: &Skeleton) -> Vec<Part> {
    let map = JointMap::detect(s);
    let role_of: std::collections::HashMap<usize, Role> = map.roles.iter().map(|(r, j)| (*j, *r)).collect();
    (0..s.joints.len())
        .map(|j| {
            let mut a = Some(j);
            while let Some(k) = a {
                if let Some(r) = role_of.get(&k) {
                    return Part::of_role(*r);
                }
                a = s.joints[k].parent;
            }
            Part::Root
        })
        .collect()
}

/// The joints of `part`, in order.
pub fn joints_of(parts: &[Part], part: Part) -> Vec<usize> {
    parts.iter().enumerate().filter(|(_, p)| **p == part).map(|(j, _)| j).collect()
}

/// The end effectors a contact lane is shown for: the feet and the hands
/// the rig's roles find, with their lane labels.
pub fn contact_joints(s: &Skeleton) -> Vec<(usize, &'static str)> {
    let map = JointMap::detect(s);
    [(Role::FootL, "Left foot"), (Role::FootR, "Right foot"), (Role::HandL, "Left hand"), (Role::HandR, "Right hand")]
        .into_iter()
        .filter_map(|(r, label)| map.roles.iter().find(|(q, _)| **q == r).map(|(_, j)| (*j, label)))
        .collect()
}

/// The training rig's joints and hierarchy standing still for `frames`
/// frames at 30 fps, with a finger on the right hand (unit tests of the app).
#[cfg(test)]
pub(crate) fn tests_rig(frames: usize) -> crate::motion::Motion {
    let skeleton = tests::rig();
    let n = skeleton.joints.len();
    let translations =
        (0..frames).flat_map(|_| skeleton.joints.iter().map(|j| j.offset + if j.parent.is_none() { glam::Vec3::Y * 90.0 } else { glam::Vec3::ZERO })).collect();
    crate::motion::Motion { skeleton, fps: 30.0, rotations: vec![glam::Quat::IDENTITY; frames * n], translations }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The training rig's joints and hierarchy, with a finger on the right hand.
    pub(super) fn rig() -> Skeleton {
        let names = [
            ("Hips", None),
            ("Spine", Some(0)),
            ("Chest", Some(1)),
            ("Neck", Some(2)),
            ("Head", Some(3)),
            ("Shoulder_L", Some(2)),
            ("UpperArm_L", Some(5)),
            ("LowerArm_L", Some(6)),
            ("Hand_L", Some(7)),
            ("Shoulder_R", Some(2)),
            ("UpperArm_R", Some(9)),
            ("LowerArm_R", Some(10)),
            ("Hand_R", Some(11)),
            ("UpperLeg_L", Some(0)),
            ("LowerLeg_L", Some(13)),
            ("Foot_L", Some(14)),
            ("Toes_L", Some(15)),
            ("UpperLeg_R", Some(0)),
            ("LowerLeg_R", Some(17)),
            ("Foot_R", Some(18)),
            ("Toes_R", Some(19)),
            ("RightHandIndex1", Some(12)),
        ];
        let offset = |name: &str| {
            let x = if name.ends_with("_L") {
                10.0
            } else if name.ends_with("_R") || name.starts_with("Right") {
                -10.0
            } else {
                0.0
            };
            let y = if name.contains("Leg") || name.contains("Foot") || name.contains("Arm") || name.contains("Hand") { -30.0 } else { 12.0 };
            glam::Vec3::new(x, y, if name.starts_with("Toes") { 12.0 } else { 0.0 })
        };
        let joints = names.iter().map(|(n, p)| crate::motion::Joint { name: n.to_string(), parent: *p, offset: offset(n), channels: vec![] }).collect();
        Skeleton { joints, end_sites: vec![] }
    }

    #[test]
    fn every_joint_goes_with_its_body_part_fingers_with_their_hand() {
        let s = rig();
        let parts = parts_of(&s);
        let part = |name: &str| parts[s.joints.iter().position(|j| j.name == name).unwrap()];
        assert_eq!(part("Hips"), Part::Root);
        assert_eq!(part("Head"), Part::SpineHead);
        assert_eq!(part("Shoulder_L"), Part::ArmL);
        assert_eq!(part("RightHandIndex1"), Part::ArmR);
        assert_eq!(part("Toes_R"), Part::LegR);
        assert_eq!(joints_of(&parts, Part::LegL).len(), 4);
        for p in Part::ALL {
            assert!(!joints_of(&parts, p).is_empty(), "{p:?} has joints");
        }
        let lanes: Vec<(&str, &str)> = contact_joints(&s).iter().map(|(j, l)| (s.joints[*j].name.as_str(), *l)).collect();
        assert_eq!(lanes, [("Foot_L", "Left foot"), ("Foot_R", "Right foot"), ("Hand_L", "Left hand"), ("Hand_R", "Right hand")]);
    }
}
