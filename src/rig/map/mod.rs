//! Which joint of a user's skeleton plays which role of the prior's.
//!
//! Three sources, in order: a manual map (a file the user edits, the same
//! shape as `nemf map --json` prints), the name presets of common conventions,
//! and an automatic matcher that reads the hierarchy (the joint where two legs
//! and a spine branch off is the hips, the branch of two arms and a neck is
//! the chest, limb roles sit along the longest chains) with side markers in
//! the names deciding left from right.

use std::collections::BTreeMap;

use glam::Vec3;
use serde::{Deserialize, Serialize};

use super::RigError;
use super::roles::{Role, Side};
use crate::motion::skeleton::Skeleton;

/// Roles → joint indices of one skeleton.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct JointMap {
    /// The naming convention recognised, if any.
    pub preset: Option<String>,
    pub roles: BTreeMap<Role, usize>,
}

/// A map as a file holds it (and `nemf map --json` prints it).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MapFile {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub preset: Option<String>,
    /// Role name → joint name; `null` removes a role the matcher found.
    pub roles: BTreeMap<String, Option<String>>,
    #[serde(default)]
    pub unmapped: Vec<String>,
    #[serde(default)]
    pub coverage: f32,
}

/// The `--json` contract of `nemf map`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct MapJson {
    pub preset: Option<String>,
    pub roles: BTreeMap<String, String>,
    pub unmapped: Vec<String>,
    pub coverage: f32,
}

/// A joint name without namespaces (`mixamorig:`, `Armature|`), lower case,
/// letters and digits only.
pub fn normalise(name: &str) -> String {
    let base = name.rsplit([':', '|']).next().unwrap_or(name);
    base.chars().filter(|c| c.is_ascii_alphanumeric()).map(|c| c.to_ascii_lowercase()).collect()
}

/// The side a joint name marks: `Left…`/`…Right`, `L_…`, `…_l`, `….L`,
/// `LHipJoint`; None for centre joints or unmarked names.
pub fn side_of(name: &str) -> Option<Side> {
    let base = name.rsplit([':', '|']).next().unwrap_or(name);
    let lower = base.to_ascii_lowercase();
    if lower.contains("left") {
        return Some(Side::Left);
    }
    if lower.contains("right") {
        return Some(Side::Right);
    }
    // Tokens split at separators and lower→upper case changes.
    let mut tokens: Vec<String> = vec![String::new()];
    let chars: Vec<char> = base.chars().collect();
    for (i, &c) in chars.iter().enumerate() {
        let boundary = !c.is_ascii_alphanumeric() || (i > 0 && c.is_ascii_uppercase() && chars[i - 1].is_ascii_lowercase());
        if boundary && !tokens.last().is_some_and(|t| t.is_empty()) {
            tokens.push(String::new());
        }
        if c.is_ascii_alphanumeric()
            && let Some(t) = tokens.last_mut()
        {
            t.push(c);
        }
    }
    for t in &tokens {
        match t.to_ascii_lowercase().as_str() {
            "l" => return Some(Side::Left),
            "r" => return Some(Side::Right),
            _ => {}
        }
    }
    // `LHipJoint`, `RShoulder`: a capital L/R before another capital.
    let first = tokens.first().map(String::as_str).unwrap_or("");
    let b = first.as_bytes();
    if b.len() > 1 && b[1].is_ascii_uppercase() {
        match b[0] {
            b'L' => return Some(Side::Left),
            b'R' => return Some(Side::Right),
            _ => {}
        }
    }
    None
}

/// One naming convention: role → candidate names (normalised; `{side}`-style
/// placeholders `{Left}`, `{L}` expand to the side's word or letter).
struct Preset {
    name: &'static str,
    roles: &'static [(Role, &'static [&'static str])],
}

use Role::*;

const PRESETS: &[Preset] = &[
    Preset {
        name: "bandai",
        roles: &[
            (Hips, &["hips"]),
            (Spine, &["spine"]),
            (Chest, &["chest"]),
            (Neck, &["neck"]),
            (Head, &["head"]),
            (ShoulderL, &["shoulder{l}"]),
            (UpperArmL, &["upperarm{l}"]),
            (LowerArmL, &["lowerarm{l}"]),
            (HandL, &["hand{l}"]),
            (UpperLegL, &["upperleg{l}"]),
            (LowerLegL, &["lowerleg{l}"]),
            (FootL, &["foot{l}"]),
            (ToesL, &["toes{l}"]),
        ],
    },
    Preset {
        name: "cmu",
        roles: &[
            (Hips, &["hips"]),
            (Spine, &["lowerback"]),
            (Chest, &["spine1"]),
            (Neck, &["neck"]),
            (Head, &["head"]),
            (ShoulderL, &["{left}shoulder"]),
            (UpperArmL, &["{left}arm"]),
            (LowerArmL, &["{left}forearm"]),
            (HandL, &["{left}hand"]),
            (UpperLegL, &["{left}upleg"]),
            (LowerLegL, &["{left}leg"]),
            (FootL, &["{left}foot"]),
            (ToesL, &["{left}toebase"]),
        ],
    },
    Preset {
        name: "mixamo",
        roles: &[
            (Hips, &["hips"]),
            (Spine, &["spine"]),
            (Chest, &["spine2", "spine1"]),
            (Neck, &["neck"]),
            (Head, &["head"]),
            (ShoulderL, &["{left}shoulder"]),
            (UpperArmL, &["{left}arm"]),
            (LowerArmL, &["{left}forearm"]),
            (HandL, &["{left}hand"]),
            (UpperLegL, &["{left}upleg"]),
            (LowerLegL, &["{left}leg"]),
            (FootL, &["{left}foot"]),
            (ToesL, &["{left}toebase"]),
        ],
    },
    Preset {
        name: "smpl",
        roles: &[
            (Hips, &["pelvis"]),
            (Spine, &["spine1"]),
            (Chest, &["spine3"]),
            (Neck, &["neck"]),
            (Head, &["head"]),
            (ShoulderL, &["{l}collar", "{left}collar"]),
            (UpperArmL, &["{l}shoulder", "{left}shoulder"]),
            (LowerArmL, &["{l}elbow", "{left}elbow"]),
            (HandL, &["{l}wrist", "{left}wrist"]),
            (UpperLegL, &["{l}hip", "{left}hip"]),
            (LowerLegL, &["{l}knee", "{left}knee"]),
            (FootL, &["{l}ankle", "{left}ankle"]),
            (ToesL, &["{l}foot", "{left}foot"]),
        ],
    },
    Preset {
        name: "unreal",
        roles: &[
            (Hips, &["pelvis"]),
            (Spine, &["spine01"]),
            (Chest, &["spine05", "spine03", "spine02"]),
            (Neck, &["neck01"]),
            (Head, &["head"]),
            (ShoulderL, &["clavicle{l}"]),
            (UpperArmL, &["upperarm{l}"]),
            (LowerArmL, &["lowerarm{l}"]),
            (HandL, &["hand{l}"]),
            (UpperLegL, &["thigh{l}"]),
            (LowerLegL, &["calf{l}"]),
            (FootL, &["foot{l}"]),
            (ToesL, &["ball{l}"]),
        ],
    },
];

fn expand(pattern: &str, side: Side) -> String {
    let (word, letter) = match side {
        Side::Left => ("left", "l"),
        Side::Right => ("right", "r"),
    };
    pattern.replace("{left}", word).replace("{l}", letter)
}

impl Preset {
    /// The roles this convention finds in `names` (normalised).
    fn find(&self, names: &[String]) -> BTreeMap<Role, usize> {
        let mut out = BTreeMap::new();
        for &(role, patterns) in self.roles {
            for r in [role, role.mirror()] {
                let side = r.side().unwrap_or(Side::Left);
                if let Some(j) = patterns.iter().find_map(|p| {
                    let want = expand(p, side);
                    names.iter().position(|n| *n == want)
                }) {
                    out.insert(r, j);
                }
                if role.side().is_none() {
                    break;
                }
            }
        }
        out
    }
}

/// True when every required role (and one of each required group) is mapped.
pub fn complete(roles: &BTreeMap<Role, usize>) -> bool {
    Role::REQUIRED.iter().all(|r| roles.contains_key(r)) && Role::REQUIRED_ANY.iter().all(|g| g.iter().any(|r| roles.contains_key(r)))
}

/// The roles a map lacks, in words.
pub fn missing(roles: &BTreeMap<Role, usize>) -> Vec<String> {
    let mut out: Vec<String> = Role::REQUIRED.iter().filter(|r| !roles.contains_key(r)).map(|r| r.describe()).collect();
    for g in Role::REQUIRED_ANY {
        if !g.iter().any(|r| roles.contains_key(r)) {
            out.push(format!("{} or {}", g[0].describe(), g[1].describe()));
        }
    }
    out
}

/// Rest-pose world positions (offsets only, no rotations).
fn rest_positions(s: &Skeleton) -> Vec<Vec3> {
    let mut p = vec![Vec3::ZERO; s.len()];
    for (i, j) in s.joints.iter().enumerate() {
        p[i] = match j.parent {
            Some(q) => p[q] + j.offset,
            None => j.offset,
        };
    }
    p
}

/// A leaf whose name marks it as an end marker rather than a body part.
fn is_end_marker(s: &Skeleton, j: usize) -> bool {
    let n = normalise(&s.joints[j].name);
    s.children(j).is_empty() && (n.contains("end") || n.contains("top") || n.contains("nub") || n.contains("site") || n.contains("tip"))
}

/// A twist/roll helper in a limb chain (not a body segment of its own).
fn is_helper(s: &Skeleton, j: usize) -> bool {
    let n = normalise(&s.joints[j].name);
    n.contains("twist") || n.contains("roll")
}

/// The hierarchy matcher: roles from the shape of the skeleton.
fn automatic(s: &Skeleton) -> BTreeMap<Role, usize> {
    let n = s.len();
    let children: Vec<Vec<usize>> = (0..n).map(|j| s.children(j)).collect();
    let mut size = vec![1usize; n];
    let mut height = vec![0usize; n];
    for j in (0..n).rev() {
        for &c in &children[j] {
            size[j] += size[c];
            height[j] = height[j].max(height[c] + 1);
        }
    }
    let depth = |mut j: usize| {
        let mut d = 0;
        while let Some(p) = s.joints[j].parent {
            d += 1;
            j = p;
        }
        d
    };
    let mut roles = BTreeMap::new();
    // Hips: the shallowest joint with three subtrees at least two deep.
    let Some(hips) = (0..n).filter(|&j| children[j].iter().filter(|&&c| height[c] >= 1).count() >= 3).min_by_key(|&j| depth(j)) else {
        return roles;
    };
    roles.insert(Hips, hips);
    let mut subs: Vec<usize> = children[hips].iter().copied().filter(|&c| height[c] >= 1).collect();
    subs.sort_by_key(|&c| std::cmp::Reverse(size[c]));
    let spine_root = subs[0];
    let legs = [subs[1], subs[2]];
    // The longest path down from `j`, helpers and end markers left out.
    let longest = |mut j: usize| {
        let mut path = vec![j];
        while let Some(&c) = children[j].iter().max_by_key(|&&c| (height[c], size[c])) {
            path.push(c);
            j = c;
        }
        path.into_iter().filter(|&j| !is_helper(s, j) && !is_end_marker(s, j)).collect::<Vec<_>>()
    };
    let pos = rest_positions(s);
    let len = |a: usize, b: usize| (pos[b] - pos[a]).length();
    let sides = |pair: [usize; 2]| -> [usize; 2] {
        match (side_of(&s.joints[pair[0]].name), side_of(&s.joints[pair[1]].name)) {
            (Some(Side::Right), _) | (_, Some(Side::Left)) => [pair[1], pair[0]],
            (Some(Side::Left), _) | (_, Some(Side::Right)) => pair,
            // Unmarked: the character's left is +X when it faces +Z.
            _ if pos[pair[0]].x >= pos[pair[1]].x => pair,
            _ => [pair[1], pair[0]],
        }
    };
    // Legs: thigh and shin are the two longest consecutive bones.
    for (leg, side) in sides(legs).into_iter().zip([Side::Left, Side::Right]) {
        let path = longest(leg);
        if path.len() < 3 {
            continue;
        }
        let i = (0..path.len() - 2).max_by(|&a, &b| {
            let la = len(path[a], path[a + 1]) + len(path[a + 1], path[a + 2]);
            let lb = len(path[b], path[b + 1]) + len(path[b + 1], path[b + 2]);
            la.total_cmp(&lb)
        });
        let Some(i) = i else { continue };
        let pick = |r: Role| if side == Side::Left { r } else { r.mirror() };
        roles.insert(pick(UpperLegL), path[i]);
        roles.insert(pick(LowerLegL), path[i + 1]);
        roles.insert(pick(FootL), path[i + 2]);
        if let Some(&t) = path.get(i + 3) {
            roles.insert(pick(ToesL), t);
        }
    }
    // Spine: down to the branch of two arms and a neck.
    let mut j = spine_root;
    let mut chain = vec![];
    let chest = loop {
        let big: Vec<usize> = children[j].iter().copied().filter(|&c| height[c] >= 1 || !is_end_marker(s, c)).collect();
        if big.len() >= 3 {
            break Some(j);
        }
        chain.push(j);
        match children[j].iter().max_by_key(|&&c| size[c]) {
            Some(&c) => j = c,
            None => break None,
        }
    };
    let Some(chest) = chest else { return roles };
    if let Some(&first) = chain.first() {
        roles.insert(Spine, first);
    }
    roles.insert(Chest, chest);
    let mut branch: Vec<usize> = children[chest].clone();
    branch.sort_by_key(|&c| std::cmp::Reverse(size[c]));
    let arms = [branch[0], branch[1]];
    let neck_path = longest(branch[2]);
    match neck_path.len() {
        0 => {}
        1 => {
            roles.insert(Head, neck_path[0]);
        }
        k => {
            roles.insert(Neck, neck_path[0]);
            roles.insert(Head, neck_path[k - 1]);
        }
    }
    // Arms: out to the hand (the first joint where fingers branch).
    for (arm, side) in sides(arms).into_iter().zip([Side::Left, Side::Right]) {
        let mut path = vec![arm];
        let mut a = arm;
        while children[a].len() == 1 {
            a = children[a][0];
            path.push(a);
        }
        let path: Vec<usize> = path.into_iter().filter(|&j| !is_helper(s, j) && !is_end_marker(s, j)).collect();
        let pick = |r: Role| if side == Side::Left { r } else { r.mirror() };
        let k = path.len();
        if k < 3 {
            continue;
        }
        roles.insert(pick(HandL), path[k - 1]);
        roles.insert(pick(LowerArmL), path[k - 2]);
        roles.insert(pick(UpperArmL), path[k - 3]);
        if k >= 4 {
            roles.insert(pick(ShoulderL), path[k - 4]);
        }
    }
    roles
}

impl JointMap {
    /// A preset when one names every required role, else the hierarchy matcher.
    pub fn detect(s: &Skeleton) -> JointMap {
        let names: Vec<String> = s.joints.iter().map(|j| normalise(&j.name)).collect();
        // The first convention finding the most roles (ties: the earlier, so
        // CMU's `LowerBack` wins over Mixamo's names it shares).
        let mut best: Option<(&Preset, BTreeMap<Role, usize>)> = None;
        for p in PRESETS {
            let r = p.find(&names);
            if complete(&r) && best.as_ref().is_none_or(|(_, b)| r.len() > b.len()) {
                best = Some((p, r));
            }
        }
        if let Some((p, roles)) = best {
            return JointMap { preset: Some(p.name.to_string()), roles };
        }
        JointMap { preset: None, roles: automatic(s) }
    }

    /// `detect`, then the roles a map file names replace the detected ones
    /// (`null` removes one); then the checks of [`JointMap::validate`].
    pub fn resolve(s: &Skeleton, file: Option<&MapFile>) -> Result<JointMap, RigError> {
        let mut m = JointMap::detect(s);
        if let Some(f) = file {
            for (role, joint) in &f.roles {
                let r = Role::parse(role).ok_or_else(|| RigError::UnknownRole(role.clone()))?;
                match joint {
                    Some(name) => {
                        let j = s.find(name).ok_or_else(|| RigError::NoSuchJoint(name.clone(), r.name().into()))?;
                        m.roles.insert(r, j);
                    }
                    None => {
                        m.roles.remove(&r);
                    }
                }
            }
            if !f.roles.is_empty() {
                m.preset = None;
            }
        }
        m.validate(s)?;
        Ok(m)
    }

    /// Every required role present, no joint with two roles, and no bone of
    /// zero length between a role and the role it aims at.
    pub fn validate(&self, s: &Skeleton) -> Result<(), RigError> {
        let mut seen: BTreeMap<usize, Role> = BTreeMap::new();
        for (&r, &j) in &self.roles {
            if j >= s.len() {
                return Err(RigError::NoSuchJoint(format!("#{j}"), r.name().into()));
            }
            if let Some(other) = seen.insert(j, r) {
                return Err(RigError::TwoRoles(s.joints[j].name.clone(), other.name().into(), r.name().into()));
            }
        }
        if !complete(&self.roles) {
            return Err(RigError::Missing(missing(&self.roles).join(", ")));
        }
        let pos = rest_positions(s);
        for (&r, &j) in &self.roles {
            if let Some(&c) = r.aims().iter().find_map(|a| self.roles.get(a)) {
                if !is_descendant(s, c, j) {
                    return Err(RigError::NotBelow(s.joints[c].name.clone(), s.joints[j].name.clone()));
                }
                if (pos[c] - pos[j]).length() < 1e-6 {
                    return Err(RigError::ZeroBone(s.joints[j].name.clone()));
                }
            }
        }
        Ok(())
    }

    pub fn to_json(&self, s: &Skeleton) -> MapJson {
        let roles = self.roles.iter().map(|(r, &j)| (r.name().to_string(), s.joints[j].name.clone())).collect();
        let mapped: std::collections::BTreeSet<usize> = self.roles.values().copied().collect();
        let unmapped = (0..s.len()).filter(|j| !mapped.contains(j)).map(|j| s.joints[j].name.clone()).collect();
        MapJson { preset: self.preset.clone(), roles, unmapped, coverage: self.roles.len() as f32 / Role::ALL.len() as f32 }
    }
}

/// True when `c` lies below `j` in the hierarchy.
pub fn is_descendant(s: &Skeleton, mut c: usize, j: usize) -> bool {
    while let Some(p) = s.joints[c].parent {
        if p == j {
            return true;
        }
        c = p;
    }
    false
}

#[cfg(test)]
mod tests;
