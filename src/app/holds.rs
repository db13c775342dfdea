//! Contacts and pins a clip's solves honour, as the document keeps them:
//! plain data (the clip's joints and frames) that undo steps and projects
//! hold, turned into the solver's [`Constraints`] for each job. Contacts
//! left alone are the foot cleanup's, detected on every result; edited,
//! the user's list replaces them.

use serde::{Deserialize, Serialize};

use crate::edit::constraints::{Constraints, Contact, Pin};
use crate::edit::inbetween::Key;
use crate::motion::Motion;

/// An end effector held over frames `from..=to` of the clip.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Span {
    pub joint: usize,
    pub from: usize,
    pub to: usize,
}

/// A pin: an effector held at `position` (world, clip units) over its span.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PinAt {
    #[serde(flatten)]
    pub span: Span,
    pub position: [f32; 3],
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Holds {
    /// None: the contacts the foot cleanup detects (the default); Some: the
    /// user's, held instead of the cleanup's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub contacts: Option<Vec<Span>>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub pins: Vec<PinAt>,
}

/// What the contact lanes show beside the document: the effectors with a
/// lane and the contacts detected on the shown take (the studio finds them
/// once per take, not every frame).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct HoldLanes {
    /// Joint and lane label of each foot and hand.
    pub effectors: Vec<(usize, String)>,
    /// The cleanup's contacts, shown while the document has none of the user's.
    pub detected: Vec<Span>,
}

/// Shortest contact the lanes make (frames): one drawn by a click.
pub const NEW_CONTACT_FRAMES: usize = 10;

impl Holds {
    pub fn is_empty(&self) -> bool {
        self.contacts.is_none() && self.pins.is_empty()
    }

    /// Whether the foot cleanup runs: only while the contacts are its own.
    pub fn detected(&self) -> bool {
        self.contacts.is_none()
    }

    /// The solver's constraints for these holds and `keys`.
    pub fn constraints(&self, keys: &[Key]) -> Constraints {
        Constraints {
            keys: keys.to_vec(),
            pins: self
                .pins
                .iter()
                .map(|p| Pin { joint: p.span.joint, from: p.span.from, to: p.span.to, path: vec![glam::Vec3::from(p.position); p.span.to - p.span.from + 1] })
                .collect(),
            contacts: self.contacts.iter().flatten().map(|c| Contact { joint: c.joint, from: c.from, to: c.to }).collect(),
        }
    }

    /// Why these holds do not fit clip `m` (a joint it lacks, a joint that
    /// ends no limb, frames outside it, a span running backwards, a pin
    /// not at a finite place), naming the hold; None when they fit.
    pub fn check(&self, m: &Motion) -> Option<String> {
        let n = m.frames();
        let span = |what: String, s: &Span| -> Option<String> {
            if s.joint >= m.joints() {
                return Some(format!("{what}: joint {} of a clip with {}", s.joint, m.joints()));
            }
            if !crate::edit::constraints::ends_limb(m, s.joint) {
                return Some(format!("{what}: joint '{}' does not end a two-bone limb", m.skeleton.joints[s.joint].name));
            }
            if s.from > s.to || s.to >= n {
                return Some(format!("{what}: frames {}–{} are not inside the clip (0–{})", s.from, s.to, n.saturating_sub(1)));
            }
            None
        };
        for (i, c) in self.contacts.iter().flatten().enumerate() {
            if let Some(e) = span(format!("contact {i}"), c) {
                return Some(e);
            }
        }
        for (i, p) in self.pins.iter().enumerate() {
            if let Some(e) = span(format!("pin {i}"), &p.span) {
                return Some(e);
            }
            if !p.position.iter().all(|v| v.is_finite()) {
                return Some(format!("pin {i}: its position is not finite"));
            }
        }
        None
    }
}

/// The contacts the foot cleanup finds on `take` (a result of `clip`, or
/// the clip itself), in `clip`'s frames: what the contact lanes show until
/// the user edits them.
pub fn detected(clip: &Motion, take: &Motion) -> Vec<Span> {
    let feet = crate::rig::feet::FootConfig::detect(&[clip], glam::Vec3::Y);
    let cm = crate::motion::units::units_to_cm(clip);
    let scale = clip.fps / take.fps;
    let last = clip.frames().saturating_sub(1);
    let to_clip = |f: usize| ((f as f32 * scale).round() as usize).min(last);
    let found = crate::edit::footlock::detect_contacts(take, &feet, cm, &crate::edit::footlock::FootLockConfig::default());
    let spans = found.into_iter().flat_map(|(joint, runs)| runs.into_iter().filter(|r| !r.is_empty()).map(move |r| (joint, r)));
    merged(spans.map(|(joint, r)| Span { joint, from: to_clip(r.start), to: to_clip(r.end - 1) }).collect())
}

/// `contacts` with the one at `i` given new frames (kept inside `0..frames`
/// and at least one frame long), merged with any of the same joint it now
/// overlaps.
pub fn resize(contacts: &[Span], i: usize, from: usize, to: usize, frames: usize) -> Vec<Span> {
    let mut out = contacts.to_vec();
    let last = frames.saturating_sub(1);
    if let Some(c) = out.get_mut(i) {
        c.from = from.min(last);
        c.to = to.clamp(c.from, last);
    }
    merged(out)
}

/// `contacts` with the one at `i` split at frame `at` (the first part ends
/// before it, the second starts there); unchanged where `at` is not inside it.
pub fn split(contacts: &[Span], i: usize, at: usize) -> Vec<Span> {
    let mut out = contacts.to_vec();
    if let Some(c) = out.get(i).cloned()
        && at > c.from
        && at <= c.to
    {
        out[i].to = at - 1;
        out.insert(i + 1, Span { joint: c.joint, from: at, to: c.to });
    }
    out
}

/// `contacts` with a new one for `joint` about frame `at` (trimmed to the
/// neighbours of its joint and to the clip; none where `at` is in one).
pub fn add(contacts: &[Span], joint: usize, at: usize, frames: usize) -> Vec<Span> {
    let last = frames.saturating_sub(1);
    let at = at.min(last);
    let same = || contacts.iter().filter(|c| c.joint == joint);
    if same().any(|c| (c.from..=c.to).contains(&at)) {
        return contacts.to_vec();
    }
    let half = NEW_CONTACT_FRAMES / 2;
    let from = same().filter(|c| c.to < at).map(|c| c.to + 1).fold(at.saturating_sub(half), usize::max);
    let to = same().filter(|c| c.from > at).map(|c| c.from - 1).fold((at + half).min(last), usize::min);
    let mut out = contacts.to_vec();
    out.push(Span { joint, from, to });
    merged(out)
}

/// Sorted by joint and frame, overlapping spans of one joint joined.
fn merged(mut v: Vec<Span>) -> Vec<Span> {
    v.sort_by_key(|c| (c.joint, c.from));
    let mut out: Vec<Span> = Vec::with_capacity(v.len());
    for c in v {
        match out.last_mut() {
            Some(p) if p.joint == c.joint && c.from <= p.to + 1 => p.to = p.to.max(c.to),
            _ => out.push(c),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(joint: usize, from: usize, to: usize) -> Span {
        Span { joint, from, to }
    }

    #[test]
    fn contacts_are_resized_split_and_added_without_overlapping() {
        let v = vec![s(3, 10, 20), s(3, 40, 50), s(7, 0, 5)];
        // Extending the first into the second joins them; another joint's stays.
        assert_eq!(resize(&v, 0, 10, 42, 100), vec![s(3, 10, 50), s(7, 0, 5)]);
        // Frames stay inside the clip and the span one frame at least.
        assert_eq!(resize(&v, 1, 45, 200, 60), vec![s(3, 10, 20), s(3, 45, 59), s(7, 0, 5)]);
        assert_eq!(resize(&v, 0, 15, 12, 100)[0], s(3, 15, 15));
        // A split at 15 makes 10–14 and 15–20; at its first frame it does nothing.
        assert_eq!(split(&v, 0, 15)[..2], [s(3, 10, 14), s(3, 15, 20)]);
        assert_eq!(split(&v, 0, 10), v);
        // A new one between two stops short of both; inside one, none.
        let a = add(&v, 3, 30, 100);
        assert_eq!(a, vec![s(3, 10, 20), s(3, 25, 35), s(3, 40, 50), s(7, 0, 5)]);
        assert_eq!(add(&v, 3, 22, 100)[0], s(3, 10, 27), "a new contact touching one joins it");
        assert_eq!(add(&v, 3, 12, 100), v);
    }

    #[test]
    fn the_lanes_show_where_each_foot_stands_in_the_clips_frames() {
        let mut m = crate::app::parts::tests_rig(30);
        let (foot_l, foot_r, thigh) = (m.skeleton.find("Foot_L").unwrap(), m.skeleton.find("Foot_R").unwrap(), m.skeleton.find("UpperLeg_L").unwrap());
        // The left leg swings up over frames 10–19; the right one stands.
        let n = m.joints();
        for f in 10..20 {
            m.rotations[f * n + thigh] = glam::Quat::from_rotation_x(-1.2);
        }
        let spans = |take: &Motion| -> Vec<(usize, usize, usize)> { detected(&m, take).iter().map(|c| (c.joint, c.from, c.to)).collect() };
        let at_30 = spans(&m);
        assert!(at_30.contains(&(foot_r, 0, 29)), "the standing foot: {at_30:?}");
        let left: Vec<_> = at_30.iter().filter(|c| c.0 == foot_l).collect();
        assert_eq!(left.len(), 2, "the left foot stands before and after its swing: {at_30:?}");
        assert!(left[0].2 < 12 && left[1].1 > 17 && left[0].1 == 0 && left[1].2 == 29, "{left:?}");
        // A take decoded at 60 fps shows in the clip's own frames.
        let at_60 = spans(&m.resample(60.0));
        assert!(at_60.contains(&(foot_r, 0, 29)), "{at_60:?}");
    }

    #[test]
    fn holds_become_the_solvers_constraints_and_bad_ones_are_named() {
        let m = crate::app::parts::tests_rig(30);
        let hand = m.skeleton.find("Hand_R").unwrap();
        let h =
            Holds { contacts: Some(vec![s(m.skeleton.find("Foot_L").unwrap(), 2, 8)]), pins: vec![PinAt { span: s(hand, 5, 9), position: [1.0, 2.0, 3.0] }] };
        assert_eq!(h.check(&m), None);
        let c = h.constraints(&[Key::full(0), Key::full(29)]);
        assert_eq!((c.keys.len(), c.contacts.len(), c.pins.len()), (2, 1, 1));
        assert_eq!(c.pins[0].path.len(), 5, "one position for every pinned frame");
        assert!(!h.detected());
        let outside = Holds { pins: vec![PinAt { span: s(hand, 5, 30), ..h.pins[0].clone() }], ..Holds::default() };
        assert!(outside.check(&m).unwrap().contains("pin 0: frames 5–30"), "{:?}", outside.check(&m));
        let spine = Holds { contacts: Some(vec![s(m.skeleton.find("Spine").unwrap(), 0, 3)]), ..Holds::default() };
        assert!(spine.check(&m).unwrap().contains("'Spine' does not end a two-bone limb"));
        let nan = Holds { pins: vec![PinAt { position: [f32::NAN, 0.0, 0.0], ..h.pins[0].clone() }], ..Holds::default() };
        assert!(nan.check(&m).unwrap().contains("not finite"));
    }
}
