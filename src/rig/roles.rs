//! The prior's joint roles: what a joint of any humanoid rig is mapped onto.
//!
//! The roles are the training rig's 21 body joints (its `joint_Root` above the
//! hips is a fixed origin and has no role). Each role knows which roles it
//! aims at (the bone whose direction it carries), so that retargeting can
//! match bone directions between skeletons whose joint frames differ.

use serde::{Deserialize, Serialize};

/// Body side of a limb role.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Side {
    Left,
    Right,
}

/// One joint role of the prior's skeleton.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Role {
    Hips,
    Spine,
    Chest,
    Neck,
    Head,
    ShoulderL,
    UpperArmL,
    LowerArmL,
    HandL,
    ShoulderR,
    UpperArmR,
    LowerArmR,
    HandR,
    UpperLegL,
    LowerLegL,
    FootL,
    ToesL,
    UpperLegR,
    LowerLegR,
    FootR,
    ToesR,
}

use Role::*;

impl Role {
    pub const ALL: [Role; 21] = [
        Hips, Spine, Chest, Neck, Head, ShoulderL, UpperArmL, LowerArmL, HandL, ShoulderR, UpperArmR, LowerArmR, HandR, UpperLegL, LowerLegL, FootL, ToesL,
        UpperLegR, LowerLegR, FootR, ToesR,
    ];

    /// Without these a rig cannot carry the prior's motion (legs, arms, a
    /// spine and a head); one of each `REQUIRED_ANY` group is needed too.
    pub const REQUIRED: [Role; 13] = [Hips, UpperArmL, LowerArmL, HandL, UpperArmR, LowerArmR, HandR, UpperLegL, LowerLegL, FootL, UpperLegR, LowerLegR, FootR];
    pub const REQUIRED_ANY: [[Role; 2]; 2] = [[Spine, Chest], [Neck, Head]];

    /// The name in map files and `nemf map --json` (`upper_arm_l`, …).
    pub fn name(self) -> &'static str {
        match self {
            Hips => "hips",
            Spine => "spine",
            Chest => "chest",
            Neck => "neck",
            Head => "head",
            ShoulderL => "shoulder_l",
            UpperArmL => "upper_arm_l",
            LowerArmL => "lower_arm_l",
            HandL => "hand_l",
            ShoulderR => "shoulder_r",
            UpperArmR => "upper_arm_r",
            LowerArmR => "lower_arm_r",
            HandR => "hand_r",
            UpperLegL => "upper_leg_l",
            LowerLegL => "lower_leg_l",
            FootL => "foot_l",
            ToesL => "toes_l",
            UpperLegR => "upper_leg_r",
            LowerLegR => "lower_leg_r",
            FootR => "foot_r",
            ToesR => "toes_r",
        }
    }

    /// Words for error messages ("left lower leg").
    pub fn describe(self) -> String {
        let base = self.name().trim_end_matches("_l").trim_end_matches("_r").replace('_', " ");
        match self.side() {
            Some(Side::Left) => format!("left {base}"),
            Some(Side::Right) => format!("right {base}"),
            None => base,
        }
    }

    pub fn parse(s: &str) -> Option<Role> {
        Role::ALL.iter().copied().find(|r| r.name() == s)
    }

    pub fn side(self) -> Option<Side> {
        match self {
            ShoulderL | UpperArmL | LowerArmL | HandL | UpperLegL | LowerLegL | FootL | ToesL => Some(Side::Left),
            ShoulderR | UpperArmR | LowerArmR | HandR | UpperLegR | LowerLegR | FootR | ToesR => Some(Side::Right),
            _ => None,
        }
    }

    /// The same role on the other side (itself on the centre line).
    pub fn mirror(self) -> Role {
        let i = Role::ALL.iter().position(|&r| r == self).unwrap_or(0);
        match self.side() {
            Some(Side::Left) => Role::ALL[i + 4],
            Some(Side::Right) => Role::ALL[i - 4],
            None => self,
        }
    }

    /// Roles this joint's bone points at, nearest first: the first one a rig
    /// has gives the bone direction matched between skeletons.
    pub fn aims(self) -> &'static [Role] {
        match self {
            Hips => &[Spine, Chest, Neck, Head],
            Spine => &[Chest, Neck, Head],
            Chest => &[Neck, Head],
            Neck => &[Head],
            ShoulderL => &[UpperArmL],
            UpperArmL => &[LowerArmL],
            LowerArmL => &[HandL],
            ShoulderR => &[UpperArmR],
            UpperArmR => &[LowerArmR],
            LowerArmR => &[HandR],
            UpperLegL => &[LowerLegL],
            LowerLegL => &[FootL],
            FootL => &[ToesL],
            UpperLegR => &[LowerLegR],
            LowerLegR => &[FootR],
            FootR => &[ToesR],
            Head | HandL | HandR | ToesL | ToesR => &[],
        }
    }

    /// A left/right pair below this joint that fixes its turn about the bone
    /// (the hips by the legs, the chest by the shoulders or arms).
    pub fn lateral(self) -> &'static [(Role, Role)] {
        match self {
            Hips => &[(UpperLegL, UpperLegR)],
            Chest => &[(ShoulderL, ShoulderR), (UpperArmL, UpperArmR)],
            _ => &[],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_mirror() {
        for r in Role::ALL {
            assert_eq!(Role::parse(r.name()), Some(r));
            assert_eq!(r.mirror().mirror(), r);
            assert_eq!(r.mirror().side().is_some(), r.side().is_some());
        }
        assert_eq!(UpperArmL.mirror(), UpperArmR);
        assert_eq!(ToesR.mirror(), ToesL);
        assert_eq!(LowerLegL.describe(), "left lower leg");
    }
}
