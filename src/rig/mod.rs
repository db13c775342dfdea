//! Bring your own skeleton: joint maps onto the prior's roles and
//! retargeting between the user's rig and the prior's.
//!
//! The prior only knows its training rig. A clip on any other humanoid rig is
//! mapped role by role ([`map`]), carried onto the prior's skeleton, solved
//! there, and carried back onto the user's own skeleton ([`retarget`]): same
//! joints, order, offsets, channels and units, with the joints the prior has
//! no role for keeping the user's own motion.

pub mod feet;
pub mod map;
pub mod mirror;
pub mod retarget;
pub mod roles;
pub mod synth;
pub mod twist;

pub use map::{JointMap, MapFile, MapJson};
pub use retarget::Rig;
pub use roles::{Role, Side};

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RigError {
    #[error(
        "joint map: '{0}' is not a role (roles: hips, spine, chest, neck, head, shoulder_l, upper_arm_l, lower_arm_l, hand_l, upper_leg_l, lower_leg_l, foot_l, toes_l and the _r ones)"
    )]
    UnknownRole(String),
    #[error("joint map: no joint named '{0}' (given for {1})")]
    NoSuchJoint(String, String),
    #[error("joint map: joint '{0}' is given two roles, {1} and {2}")]
    TwoRoles(String, String, String),
    #[error("cannot map this skeleton onto the prior: no joint for {0} (is it a humanoid? give the roles with --map MAP.json)")]
    Missing(String),
    #[error("joint map: joint '{0}' is not below joint '{1}' in the hierarchy")]
    NotBelow(String, String),
    #[error("joint map: the bone from joint '{0}' has zero length")]
    ZeroBone(String),
    #[error("the prior's own skeleton has no full joint map: {0}")]
    PriorUnmapped(String),
    #[error("the clip has no frames")]
    Empty,
}

/// Reads a joint map file (`nemf map --json` output, edited).
pub fn read_map_file(path: &std::path::Path) -> Result<MapFile, String> {
    let bytes = std::fs::read(path).map_err(|e| format!("{}:0: cannot read: {e}", path.display()))?;
    map_from_json(&bytes, &path.display().to_string())
}

/// Parses a joint map; `name` names the file in errors.
pub fn map_from_json(bytes: &[u8], name: &str) -> Result<MapFile, String> {
    serde_json::from_slice(bytes).map_err(|e| format!("{name}:{}: not a joint map ({{\"roles\": {{role: joint}}}}): {e}", e.line()))
}
