//! Constraints beyond whole-pose keys, one model for the CLI, the studio and
//! projects: *partial keys* (some joints' rotations at a frame, handed to the
//! solver as [`Key`]s), *pins* (an end effector held at a world position, or
//! along a given path, over a frame range) and *contacts* (an end effector
//! planted where it stands over a range: a foot, toe or hand on the floor).
//!
//! The solver makes the keys exact; pins and contacts are then held by
//! two-bone IK on the effector's limb (the effector keeps its world
//! orientation), entered and left through a ramp that adds the offset
//! smoothly over enough frames that the limb never jumps, and that ends on
//! any key holding the limb so every key stays exact. Contacts the user does
//! not give are the foot cleanup's, detected from the feet's height and
//! speed (the default, `footlock`); given ones are held in addition.

use glam::Vec3;
use serde::Deserialize;

use super::inbetween::Key;
use crate::motion::ik;
use crate::motion::interp::smoothstep;
use crate::motion::skeleton::Motion;

/// Why a constraints file cannot be used; every message names the file and
/// the line or field.
#[derive(Debug, thiserror::Error)]
pub enum ConstraintError {
    #[error("{0}:0: cannot read: {1}")]
    Io(String, String),
    #[error("{0}:{1}: {2}")]
    Json(String, usize, String),
    /// A field that names what the clip does not have (a joint, frames).
    #[error("{0}:0: {1}: {2}")]
    Field(String, String, String),
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileSpec {
    #[serde(default)]
    keys: Vec<KeySpec>,
    #[serde(default)]
    pins: Vec<PinSpec>,
    #[serde(default)]
    contacts: Vec<ContactSpec>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct KeySpec {
    frame: usize,
    /// Only these joints (names of the clip); absent: the whole pose.
    joints: Option<Vec<String>>,
    /// Whether the root position is keyed too (default: for whole poses).
    root: Option<bool>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PinSpec {
    joint: String,
    from: usize,
    to: usize,
    position: Option<[f32; 3]>,
    /// One world position per frame `from..=to`.
    path: Option<Vec<[f32; 3]>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ContactSpec {
    joint: String,
    from: usize,
    to: usize,
}

/// An end effector held at world positions (clip units) over the clip's
/// frames `from..=to`: one position for every frame, or one for all.
#[derive(Clone, Debug, PartialEq)]
pub struct Pin {
    pub joint: usize,
    pub from: usize,
    pub to: usize,
    pub path: Vec<Vec3>,
}

/// An end effector planted where it stands over the clip's frames `from..=to`.
#[derive(Clone, Debug, PartialEq)]
pub struct Contact {
    pub joint: usize,
    pub from: usize,
    pub to: usize,
}

/// Keys, pins and contacts on one clip (its frames and joints).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Constraints {
    pub keys: Vec<Key>,
    pub pins: Vec<Pin>,
    pub contacts: Vec<Contact>,
}

/// How far a motion is from its pins and contacts (clip units).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct Fit {
    /// The largest distance of a pinned effector from its pin.
    pub pin_err: f32,
    /// The largest distance a planted effector moves from where its contact starts.
    pub contact_drift: f32,
}

impl Constraints {
    /// Reads a constraints file (`{"keys": [...], "pins": [...], "contacts":
    /// [...]}`) for clip `m`: joint names and frames are the clip's.
    pub fn load(path: &std::path::Path, m: &Motion) -> Result<Constraints, ConstraintError> {
        let p = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| ConstraintError::Io(p.clone(), e.to_string()))?;
        Constraints::parse(&text, &p, m)
    }

    /// [`Constraints::load`] from the file's text; `p` names it in errors.
    pub fn parse(text: &str, p: &str, m: &Motion) -> Result<Constraints, ConstraintError> {
        let spec: FileSpec = serde_json::from_str(text).map_err(|e| ConstraintError::Json(p.to_string(), e.line(), e.to_string()))?;
        let field = |f: String, why: String| ConstraintError::Field(p.to_string(), f, why);
        let n = m.frames();
        let joint = |f: String, name: &str| {
            m.skeleton.find(name).ok_or_else(|| field(f, format!("no joint '{name}' in the clip (it has {})", m.skeleton.names().join(", "))))
        };
        let frame = |f: String, k: usize| if k < n { Ok(k) } else { Err(field(f, format!("frame {k} is outside the clip (0..{})", n - 1))) };
        let range = |f: String, a: usize, b: usize| {
            if a > b {
                return Err(field(f, format!("'from' {a} is after 'to' {b}")));
            }
            frame(format!("{f}.from"), a)?;
            frame(format!("{f}.to"), b).map(|_| ())
        };
        let limb = |f: String, j: usize| {
            ends_limb(m, j).then_some(j).ok_or_else(|| {
                field(f, format!("joint '{}' does not end a two-bone limb (a hand, foot or toe), so it cannot be held", m.skeleton.joints[j].name))
            })
        };
        let mut out = Constraints::default();
        for (i, k) in spec.keys.iter().enumerate() {
            let at = format!("keys[{i}]");
            frame(format!("{at}.frame"), k.frame)?;
            let joints = match &k.joints {
                None => None,
                Some(names) if names.is_empty() => return Err(field(format!("{at}.joints"), "an empty list keys nothing".into())),
                Some(names) => Some(names.iter().enumerate().map(|(q, name)| joint(format!("{at}.joints[{q}]"), name)).collect::<Result<Vec<_>, _>>()?),
            };
            let root = k.root.unwrap_or(joints.is_none());
            out.keys.push(Key { frame: k.frame, joints, root });
        }
        for (i, s) in spec.pins.iter().enumerate() {
            let at = format!("pins[{i}]");
            let j = limb(format!("{at}.joint"), joint(format!("{at}.joint"), &s.joint)?)?;
            range(at.clone(), s.from, s.to)?;
            let len = s.to - s.from + 1;
            let path: Vec<Vec3> = match (&s.position, &s.path) {
                (Some(q), None) => vec![Vec3::from(*q); len],
                (None, Some(v)) if v.len() == len => v.iter().map(|q| Vec3::from(*q)).collect(),
                (None, Some(v)) => return Err(field(format!("{at}.path"), format!("{} positions for the {len} frames {}..={}", v.len(), s.from, s.to))),
                _ => return Err(field(at, "give either 'position' or 'path'".into())),
            };
            if path.iter().any(|q| !q.is_finite()) {
                return Err(field(format!("{at}.position"), "not a finite position".into()));
            }
            out.pins.push(Pin { joint: j, from: s.from, to: s.to, path });
        }
        for (i, c) in spec.contacts.iter().enumerate() {
            let at = format!("contacts[{i}]");
            let j = limb(format!("{at}.joint"), joint(format!("{at}.joint"), &c.joint)?)?;
            range(at, c.from, c.to)?;
            out.contacts.push(Contact { joint: j, from: c.from, to: c.to });
        }
        Ok(out)
    }

    /// Whether there is anything beyond keys to hold.
    pub fn holds_anything(&self) -> bool {
        !self.pins.is_empty() || !self.contacts.is_empty()
    }

    /// Holds the pins and contacts on `m`, a result of the clip they were
    /// given for, at `m.fps` (`clip_fps`: the clip's rate; frames scale
    /// between them). A contact plants where the effector is at the middle of
    /// its range; the body moves where a limb cannot reach; keys stay exact.
    pub fn hold(&self, m: &mut Motion, clip_fps: f32) {
        let scale = m.fps / clip_fps;
        let last = m.frames().saturating_sub(1);
        let to_out = |f: usize| ((f as f32 * scale).round() as usize).min(last);
        let keyed: Vec<(usize, Option<Vec<usize>>)> = self.keys.iter().map(|k| (to_out(k.frame), k.joints.clone())).collect();
        let w = m.fk();
        // Every hold as (effector, first and last output frame, a target per frame).
        let mut holds: Vec<(usize, usize, usize, Vec<Vec3>)> = self
            .contacts
            .iter()
            .map(|c| {
                let (a, b) = (to_out(c.from), to_out(c.to));
                (c.joint, a, b, vec![w.frame_positions((a + b) / 2)[c.joint]; b - a + 1])
            })
            .collect();
        for pin in &self.pins {
            let (a, b) = (to_out(pin.from), to_out(pin.to));
            let path = &pin.path;
            let at = |f: usize| {
                // The clip-rate path at an output frame, linearly between its positions.
                let t = (f as f32 / scale - pin.from as f32).clamp(0.0, (path.len() - 1) as f32);
                let i = (t.floor() as usize).min(path.len() - 1);
                let k = (i + 1).min(path.len() - 1);
                path[i].lerp(path[k], t - i as f32)
            };
            holds.push((pin.joint, a, b, (a..=b).map(at).collect()));
        }
        let root_keys: Vec<usize> = self.keys.iter().filter(|k| k.root).map(|k| to_out(k.frame)).collect();
        bring_within_reach(m, &holds, &root_keys);
        for (j, a, b, targets) in &holds {
            hold_range(m, *j, *a, *b, &|f| targets[f.clamp(*a, *b) - a], &keyed);
        }
    }

    /// How far `m` (at `m.fps`, the clip at `clip_fps`) is from the pins and contacts.
    pub fn fit(&self, m: &Motion, clip_fps: f32) -> Fit {
        let scale = m.fps / clip_fps;
        let to_out = |f: usize| ((f as f32 * scale).round() as usize).min(m.frames().saturating_sub(1));
        let w = m.fk();
        let mut fit = Fit::default();
        for c in &self.contacts {
            let (a, b) = (to_out(c.from), to_out(c.to));
            let start = w.frame_positions(a)[c.joint];
            for f in a..=b {
                fit.contact_drift = fit.contact_drift.max((w.frame_positions(f)[c.joint] - start).length());
            }
        }
        for pin in &self.pins {
            for (k, q) in pin.path.iter().enumerate() {
                let f = to_out(pin.from + k);
                fit.pin_err = fit.pin_err.max((w.frame_positions(f)[pin.joint] - *q).length());
            }
        }
        fit
    }
}

/// Whether joint `j` ends a two-bone limb that can hold it (a hand, foot or
/// toe): the limb's top joint (a shoulder's upper arm, a hip's thigh) has
/// the limb alone below it, since bending a spine to reach would turn the head.
pub fn ends_limb(m: &Motion, j: usize) -> bool {
    ik::limb_chain(m, j).is_some_and(|(top, _)| m.skeleton.children(top).len() == 1)
}

/// Moves the whole body (the root's translation) where a held limb cannot
/// reach its target from where the body is: by what the limb lacks,
/// spread over the neighbouring frames so the body does not jolt, and
/// faded to nothing at the root keys (which stay exact).
fn bring_within_reach(m: &mut Motion, holds: &[(usize, usize, usize, Vec<Vec3>)], root_keys: &[usize]) {
    let n = m.frames();
    let Some(root) = (0..m.joints()).find(|&j| m.skeleton.joints[j].parent.is_none()) else { return };
    let w = m.fk();
    let mut need = vec![Vec3::ZERO; n];
    for (j, a, b, targets) in holds {
        let (j, a, b) = (*j, *a, *b);
        let Some((top, mid)) = ik::limb_chain(m, j) else { continue };
        for (f, slot) in need.iter_mut().enumerate().take(b + 1).skip(a) {
            let p = w.frame_positions(f);
            let reach = 0.995 * ((p[mid] - p[top]).length() + (p[j] - p[mid]).length());
            let d = targets[f - a] - p[top];
            if d.length() > reach && d.length() > 1e-6 {
                let lack = d * (1.0 - reach / d.length());
                if lack.length() > slot.length() {
                    *slot = lack;
                }
            }
        }
    }
    if need.iter().all(|v| *v == Vec3::ZERO) {
        return;
    }
    // Widen each need over ±2 frames (the largest), then average over ±3,
    // so the move starts before the frames that need it and eases out.
    let wide: Vec<Vec3> =
        (0..n).map(|f| (f.saturating_sub(2)..(f + 3).min(n)).map(|k| need[k]).fold(Vec3::ZERO, |a, v| if v.length() > a.length() { v } else { a })).collect();
    let smooth: Vec<Vec3> = (0..n)
        .map(|f| {
            let r = f.saturating_sub(3)..(f + 4).min(n);
            let len = r.len() as f32;
            r.map(|k| wide[k]).sum::<Vec3>() / len
        })
        .collect();
    for (f, delta) in smooth.into_iter().enumerate() {
        // Nothing at a root key, all of it from 6 frames away.
        let fade = root_keys.iter().map(|&k| smoothstep(f.abs_diff(k) as f32 / 6.0)).fold(1.0, f32::min);
        if fade > 0.0 && delta != Vec3::ZERO {
            ik::translate_world(m, f, root, delta * fade);
        }
    }
}

/// The added speed a ramp may give the effector, in centimetres a frame.
const RAMP_CM_PER_FRAME: f32 = 2.0;
/// The shortest and longest ramps (frames).
const RAMP_MIN: usize = 4;
const RAMP_MAX: usize = 30;

/// Frames a ramp needs to add `offset_cm` without a jump: smoothstep's
/// steepest slope is 1.5 × offset / length.
fn ramp_frames(offset_cm: f32) -> usize {
    ((1.5 * offset_cm / RAMP_CM_PER_FRAME).ceil() as usize).clamp(RAMP_MIN, RAMP_MAX)
}

/// Whether a key at an output frame holds one of these joints.
fn holds_limb(key: &Option<Vec<usize>>, limb: &[usize]) -> bool {
    key.as_ref().is_none_or(|js| js.iter().any(|j| limb.contains(j)))
}

/// Holds effector `j` of `m` at `target(f)` on the frames `a..=b` by two-bone
/// IK, ramping the entry and exit offsets in and out over the frames around
/// them; a ramp stops short of the nearest key that holds the limb (and
/// is zero on it), so that key stays as it is.
fn hold_range(m: &mut Motion, j: usize, a: usize, b: usize, target: &dyn Fn(usize) -> Vec3, keys: &[(usize, Option<Vec<usize>>)]) {
    let Some((top, mid)) = ik::limb_chain(m, j) else { return };
    let limb = [top, mid, j];
    let n = m.frames();
    let cm = crate::motion::units::units_to_cm(m);
    let w = m.fk();
    let entry = target(a) - w.frame_positions(a)[j];
    let exit = target(b) - w.frame_positions(b)[j];
    // The nearest limb key outside the range on each side bounds the ramp.
    let before = keys.iter().filter(|(f, js)| *f < a && holds_limb(js, &limb)).map(|(f, _)| *f).max();
    let after = keys.iter().filter(|(f, js)| *f > b && holds_limb(js, &limb)).map(|(f, _)| *f).min();
    // A ramp of length l weighs frame d away from the range smoothstep(1 − d/l):
    // 0 at d = l, which is the key's frame when it reaches one.
    let l_in = ramp_frames(entry.length() * cm).min(before.map_or(a, |k| a - k));
    let l_out = ramp_frames(exit.length() * cm).min(after.map_or(n - 1 - b, |k| k - b));
    let mut goals: Vec<(usize, Vec3)> = Vec::new();
    for d in 1..l_in {
        let f = a - d;
        goals.push((f, w.frame_positions(f)[j] + entry * smoothstep(1.0 - d as f32 / l_in as f32)));
    }
    for f in a..=b {
        goals.push((f, target(f)));
    }
    for d in 1..l_out {
        let f = b + d;
        goals.push((f, w.frame_positions(f)[j] + exit * smoothstep(1.0 - d as f32 / l_out as f32)));
    }
    for (f, goal) in goals {
        // A key holding the limb inside the range stays as keyed.
        let keyed = keys.iter().any(|(k, js)| *k == f && holds_limb(js, &limb));
        if goal.is_finite() && !keyed {
            reach(m, f, (top, mid, j), goal);
        }
    }
}

/// The most a limb's own parent (a clavicle) turns to bring a goal within
/// the limb's reach (radians).
const MAX_CLAVICLE_TURN: f32 = 0.6;

/// Two-bone IK of `limb` (top, mid, end) to `goal` at frame `f`; a goal
/// out of the limb's reach first turns the top's parent toward it when that
/// parent carries the limb alone (a shoulder: the clavicle), not a hip.
fn reach(m: &mut Motion, f: usize, (top, mid, j): (usize, usize, usize), goal: Vec3) {
    ik::two_bone(m, f, top, mid, j, goal);
    let p = m.frame_world_positions(f);
    let miss = (p[j] - goal).length() * crate::motion::units::units_to_cm(m);
    let Some(up) = m.skeleton.joints[top].parent.filter(|&q| m.skeleton.children(q).len() == 1 && m.skeleton.joints[q].parent.is_some()) else { return };
    if miss < 0.05 {
        return;
    }
    let (from, to) = ((p[j] - p[up]).normalize_or_zero(), (goal - p[up]).normalize_or_zero());
    if from == Vec3::ZERO || to == Vec3::ZERO {
        return;
    }
    let turn = glam::Quat::from_rotation_arc(from, to);
    let (axis, angle) = turn.to_axis_angle();
    ik::rotate_world(m, f, up, glam::Quat::from_axis_angle(axis, angle.min(MAX_CLAVICLE_TURN)));
    ik::two_bone(m, f, top, mid, j, goal);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ramps_are_long_enough_not_to_jump() {
        assert_eq!(ramp_frames(0.0), RAMP_MIN);
        // 25 cm at 1.5 × 25 / L ≤ 2 cm a frame.
        assert!(1.5 * 25.0 / ramp_frames(25.0) as f32 <= RAMP_CM_PER_FRAME + 1e-6);
        assert_eq!(ramp_frames(1e6), RAMP_MAX);
    }
}
