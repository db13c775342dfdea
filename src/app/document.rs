//! The edited session as data: clips, keys, the sketched path, latent
//! settings, the latest model result and playback settings. Everything an
//! undo step or a project file holds; no UI state, no GPU, no model.

use std::path::PathBuf;
use std::sync::Arc;

use serde::{Deserialize, Serialize};

use crate::edit::inbetween::Key;
use crate::motion::Motion;
use crate::worker::JobKind;

pub const PROJECT_VERSION: u32 = 1;
pub const RATES: [f32; 5] = [24.0, 30.0, 60.0, 120.0, 240.0];

#[derive(Clone, Debug, PartialEq)]
pub struct Clip {
    pub name: String,
    pub source: Option<PathBuf>,
    /// The clip as keyed: `original` with the posed keys' frames over it
    /// (what keys, solves and the viewport read).
    pub motion: Arc<Motion>,
    /// The clip as it came (from its file, a join, a kept result): poses are
    /// a layer over it, never written into it, until the user bakes them.
    pub original: Arc<Motion>,
    /// Roles the user set for a clip on another rig (None: detected).
    pub map: Option<crate::rig::MapFile>,
    /// Its keys, path and result while another clip is active.
    pub shelved: Shelved,
}

/// What belongs to a clip that is not the active one (the active clip's
/// live in [`Document`] itself): switching clips shelves them and back.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Shelved {
    pub keys: Vec<Key>,
    pub path: Vec<[f32; 2]>,
    pub result: Option<ModelResult>,
    pub takes: Vec<ModelResult>,
    pub holds: super::holds::Holds,
    /// Its solve and playback settings (None: it takes the ones in use when
    /// it first becomes active).
    pub settings: Option<Settings>,
}

/// Takes a clip remembers at most (the oldest go first).
pub const MAX_TAKES: usize = 16;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LatentSettings {
    pub a: usize,
    pub b: usize,
    pub alpha_l: f32,
    pub alpha_g: f32,
    pub seed: u64,
}

impl Default for LatentSettings {
    fn default() -> Self {
        LatentSettings { a: 0, b: 0, alpha_l: 0.5, alpha_g: 0.5, seed: 0 }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Settings {
    /// Playback and decode rate (fps).
    pub rate: f32,
    pub looping: bool,
    pub iterations: usize,
    pub alternatives: usize,
    /// In-betweens pin the stance foot and lift a dragged one
    /// (`edit::footlock::clean`); projects from before it was a setting: on.
    #[serde(default = "on")]
    pub foot_cleanup: bool,
    /// In-betweens start from the learned key encoder and polish briefly
    /// (off: the full schedule of `iterations` from SLERP); projects from
    /// before it was a setting: on.
    #[serde(default = "on")]
    pub learned_start: bool,
    /// Mean joint position error Edit → Reduce to keys allows (cm).
    #[serde(default = "two_cm")]
    pub key_tolerance_cm: f32,
    /// Which keys the viewport draws as ghosts.
    #[serde(default)]
    pub ghosts: Ghosts,
    /// Playback runs (and loops) over these frames only, first and last.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub play_range: Option<[usize; 2]>,
}

/// Which keys the viewport draws as ghosts (View → Ghosts).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Ghosts {
    #[default]
    All,
    Selected,
    None,
}

fn on() -> bool {
    true
}

fn two_cm() -> f32 {
    2.0
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            rate: 30.0,
            looping: true,
            iterations: 600,
            alternatives: 3,
            foot_cleanup: true,
            learned_start: true,
            key_tolerance_cm: 2.0,
            ghosts: Ghosts::All,
            play_range: None,
        }
    }
}

/// What the model made last, shown instead of the active clip.
#[derive(Clone, Debug, PartialEq)]
pub struct ModelResult {
    /// The job that made it (re-run at a new playback rate).
    pub kind: JobKind,
    pub motion: Arc<Motion>,
    /// Other in-betweens, ranked by energy (the first is `motion`).
    pub alternatives: Vec<Arc<Motion>>,
}

#[derive(Clone, Debug, Default, PartialEq)]
pub struct Document {
    pub clips: Vec<Clip>,
    pub active: usize,
    pub keys: Vec<Key>,
    /// Floor path for re-navigation, (x, z) in the clip's units.
    pub path: Vec<[f32; 2]>,
    pub latent: LatentSettings,
    pub settings: Settings,
    pub result: Option<ModelResult>,
    /// The active clip's finished solves, oldest first; `result` is the one shown.
    pub takes: Vec<ModelResult>,
    /// The active clip's contacts and pins.
    pub holds: super::holds::Holds,
    /// Where the model came from (shown, saved, checked on load).
    pub model: String,
}

impl Document {
    pub fn active_clip(&self) -> Option<&Clip> {
        self.clips.get(self.active)
    }

    /// The motion on screen: the latest result, else the active clip.
    pub fn shown(&self) -> Option<&Arc<Motion>> {
        self.result.as_ref().map(|r| &r.motion).or_else(|| self.active_clip().map(|c| &c.motion))
    }

    /// A private copy of the active clip to edit (other undo steps keep theirs).
    pub fn active_motion_mut(&mut self) -> Option<&mut Motion> {
        let i = self.active;
        self.clips.get_mut(i).map(|c| Arc::make_mut(&mut c.motion))
    }

    /// Makes clip `i` active: the active clip's keys, path and result are
    /// shelved with it, clip `i`'s taken off its shelf.
    pub fn switch_to(&mut self, i: usize) {
        if i >= self.clips.len() || i == self.active {
            self.active = i.min(self.clips.len().saturating_sub(1));
            return;
        }
        let current = Shelved {
            keys: std::mem::take(&mut self.keys),
            path: std::mem::take(&mut self.path),
            result: self.result.take(),
            takes: std::mem::take(&mut self.takes),
            holds: std::mem::take(&mut self.holds),
            settings: Some(self.settings.clone()),
        };
        if let Some(c) = self.clips.get_mut(self.active) {
            c.shelved = current;
        }
        self.active = i;
        let next = std::mem::take(&mut self.clips[i].shelved);
        (self.keys, self.path, self.result, self.takes, self.holds) = (next.keys, next.path, next.result, next.takes, next.holds);
        if let Some(s) = next.settings {
            self.settings = s;
        }
    }

    /// A finished solve: shown, and remembered as the active clip's newest take.
    /// Older takes keep their main answer only (a 10-minute shot's motion is
    /// ~11 MB; all its alternatives in every take would be too many).
    pub fn add_take(&mut self, r: ModelResult) {
        if self.takes.len() >= MAX_TAKES {
            self.takes.remove(0);
        }
        for t in &mut self.takes {
            t.alternatives.truncate(1);
        }
        self.takes.push(r.clone());
        self.result = Some(r);
    }

    /// Frames `frames` of the active clip back to the original where no key
    /// stands on them now (a deleted or moved key takes its pose along).
    pub fn unpose(&mut self, frames: &[usize]) {
        let free: Vec<usize> = frames.iter().copied().filter(|&f| self.key_at(f).is_none()).collect();
        let Some(c) = self.clips.get_mut(self.active) else { return };
        if free.iter().all(|&f| f >= c.motion.frames() || frame_equal(&c.motion, &c.original, f)) {
            return;
        }
        let original = c.original.clone();
        let m = Arc::make_mut(&mut c.motion);
        for f in free {
            m.copy_frame_from(f, &original, f);
        }
    }

    /// Bakes the active clip's posed keys into it: what it is now becomes its original.
    pub fn bake(&mut self) {
        if let Some(c) = self.clips.get_mut(self.active) {
            c.original = c.motion.clone();
        }
    }

    /// Clip `i` as tasks that read it see it: its in-between (the keys solved
    /// into it) where it has one, else the clip as keyed.
    pub fn take_of(&self, i: usize) -> Option<Arc<Motion>> {
        let c = self.clips.get(i)?;
        let result = if i == self.active { self.result.as_ref() } else { c.shelved.result.as_ref() };
        Some(result.filter(|r| r.kind == JobKind::Inbetween).map_or_else(|| c.motion.clone(), |r| r.motion.clone()))
    }

    pub fn key_at(&self, frame: usize) -> Option<usize> {
        self.keys.iter().position(|k| k.frame == frame)
    }

    /// Adds (or keeps) a key; returns its index. Keys stay sorted by frame.
    pub fn insert_key(&mut self, frame: usize) -> usize {
        if let Some(i) = self.key_at(frame) {
            return i;
        }
        self.keys.push(Key::full(frame));
        self.keys.sort_by_key(|k| k.frame);
        self.key_at(frame).expect("just inserted")
    }

    /// Adds a clip under a name no other clip has ("walk", "walk (2)", …),
    /// so two files of the same name can be told apart.
    pub fn add_clip(&mut self, name: String, source: Option<PathBuf>, motion: Motion) -> usize {
        let taken = |n: &str| self.clips.iter().any(|c| c.name == n);
        let name = if taken(&name) { (2..).map(|k| format!("{name} ({k})")).find(|n| !taken(n)).expect("some number is free") } else { name };
        let motion = Arc::new(motion);
        self.clips.push(Clip { name, source, original: motion.clone(), motion, map: None, shelved: Shelved::default() });
        self.clips.len() - 1
    }
}

impl Document {
    /// Removes clip `i` with what is its own (keys, path, takes); the clip
    /// after it (else before) becomes active when it was; clip references
    /// (blend's A and B) follow the clips they named.
    pub fn remove_clip(&mut self, i: usize) {
        if i >= self.clips.len() {
            return;
        }
        if i == self.active {
            self.keys.clear();
            self.path.clear();
            self.result = None;
            self.takes.clear();
            self.holds = Default::default();
            self.clips.remove(i);
            if !self.clips.is_empty() {
                let next = i.min(self.clips.len() - 1);
                let shelf = std::mem::take(&mut self.clips[next].shelved);
                (self.keys, self.path, self.result, self.takes, self.holds) = (shelf.keys, shelf.path, shelf.result, shelf.takes, shelf.holds);
                if let Some(st) = shelf.settings {
                    self.settings = st;
                }
                self.active = next;
            } else {
                self.active = 0;
            }
        } else {
            self.clips.remove(i);
            if self.active > i {
                self.active -= 1;
            }
        }
        let last = self.clips.len().saturating_sub(1);
        for r in [&mut self.latent.a, &mut self.latent.b] {
            if *r > i {
                *r -= 1;
            }
            *r = (*r).min(last);
        }
    }

    /// Moves keys in time: the key at each `from` goes to its `to`, its
    /// posed frame with it (frames left behind show the clip as it came).
    /// Refused, changing nothing, where two keys would share a frame.
    pub fn retime_keys(&mut self, moves: &[(usize, usize)]) -> Result<(), String> {
        let target = |f: usize| moves.iter().find(|m| m.0 == f).map_or(f, |m| m.1);
        let mut landed = std::collections::BTreeMap::new();
        for k in &self.keys {
            if let Some(other) = landed.insert(target(k.frame), k.frame) {
                return Err(format!("the keys at frames {other} and {} would both land on frame {}", k.frame, target(k.frame)));
            }
        }
        let mut keys = std::mem::take(&mut self.keys);
        if let Some(m) = self.active_motion_mut() {
            let src = m.clone();
            let last = m.frames().saturating_sub(1);
            for k in &mut keys {
                let to = target(k.frame).min(last);
                if to != k.frame {
                    m.copy_frame_from(to, &src, k.frame);
                }
            }
        }
        let left: Vec<usize> = keys.iter().map(|k| k.frame).collect();
        for k in &mut keys {
            k.frame = target(k.frame);
        }
        keys.sort_by_key(|k| k.frame);
        self.keys = keys;
        self.unpose(&left);
        Ok(())
    }

    /// Renames clip `i` (trimmed); an empty name or one another clip has is refused.
    pub fn rename_clip(&mut self, i: usize, name: &str) -> Result<(), String> {
        let name = name.trim();
        if name.is_empty() {
            return Err("a clip needs a name".into());
        }
        if self.clips.iter().enumerate().any(|(k, c)| k != i && c.name == name) {
            return Err(format!("another clip is called '{name}'"));
        }
        let c = self.clips.get_mut(i).ok_or_else(|| format!("no clip {i}"))?;
        c.name = name.to_string();
        Ok(())
    }
}

/// Whether frame `f` of `a` and `b` (same skeleton) hold the same pose.
pub(crate) fn frame_equal(a: &Motion, b: &Motion, f: usize) -> bool {
    f < b.frames() && a.frame_rotations(f) == b.frame_rotations(f) && a.frame_translations(f) == b.frame_translations(f)
}

pub use super::project::{ProjectError, from_json, load, save, to_json};

#[cfg(test)]
mod tests {
    use super::*;
    use crate::motion::bvh;

    fn clip() -> Motion {
        let text = "HIERARCHY\nROOT hips\n{\n  OFFSET 0 0 0\n  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n  End Site\n  {\n    OFFSET 0 10 0\n  }\n}\nMOTION\nFrames: 2\nFrame Time: 0.0333333\n0 90 0 0 0 0\n1 90 0 0 10 0\n";
        bvh::parse_bytes(text.as_bytes()).unwrap()
    }

    #[test]
    fn clips_of_the_same_name_get_distinct_names() {
        let mut doc = Document::default();
        for _ in 0..3 {
            doc.add_clip("walk".into(), None, clip());
        }
        doc.add_clip("walk (2)".into(), None, clip());
        let names: Vec<&str> = doc.clips.iter().map(|c| c.name.as_str()).collect();
        assert_eq!(names, ["walk", "walk (2)", "walk (3)", "walk (2) (2)"]);
    }

    #[test]
    fn removing_a_clip_takes_its_keys_along_and_activates_its_neighbour() {
        let mut doc = Document::default();
        for n in ["a", "b", "c"] {
            doc.add_clip(n.into(), None, clip());
        }
        doc.switch_to(1);
        doc.insert_key(1);
        doc.switch_to(2);
        doc.insert_key(0);
        doc.latent.b = 2;
        // Removing an inactive clip before the active one keeps the active clip.
        doc.remove_clip(0);
        assert_eq!((doc.active, doc.clips[doc.active].name.as_str()), (1, "c"));
        assert_eq!(doc.latent.b, 1, "blend's B still names clip c");
        assert_eq!(doc.keys.iter().map(|k| k.frame).collect::<Vec<_>>(), [0]);
        // Removing the active one drops its keys and brings up its neighbour's.
        doc.remove_clip(1);
        assert_eq!((doc.active, doc.clips[0].name.as_str()), (0, "b"));
        assert_eq!(doc.keys.iter().map(|k| k.frame).collect::<Vec<_>>(), [1], "b's own keys came off its shelf");
        doc.remove_clip(0);
        assert!(doc.clips.is_empty() && doc.keys.is_empty() && doc.active == 0);
    }

    #[test]
    fn retiming_moves_keys_with_their_poses_and_refuses_collisions() {
        let mut doc = Document::default();
        doc.add_clip("a".into(), None, crate::eval::bench::synthetic_clip(40, 3));
        for f in [0, 10, 20] {
            doc.insert_key(f);
        }
        // Pose the key at 10 differently from the clip.
        let posed = glam::Quat::from_rotation_y(1.0);
        doc.active_motion_mut().unwrap().rotations[10 * 3 + 1] = posed;
        let before = doc.clone();
        let err = doc.retime_keys(&[(10, 20)]).unwrap_err();
        assert!(err.contains("frame 20"), "{err}");
        assert_eq!(doc, before, "a refused retime changes nothing");
        // Scale 0..20 to 0..30: 10 → 15, 20 → 30.
        doc.retime_keys(&[(10, 15), (20, 30)]).unwrap();
        assert_eq!(doc.keys.iter().map(|k| k.frame).collect::<Vec<_>>(), [0, 15, 30]);
        let m = &doc.clips[0].motion;
        assert_eq!(m.rotations[15 * 3 + 1], posed, "the pose went with its key");
        assert_eq!(m.rotations[10 * 3 + 1], doc.clips[0].original.rotations[10 * 3 + 1], "the frame left shows the clip again");
    }

    #[test]
    fn renaming_refuses_empty_and_taken_names() {
        let mut doc = Document::default();
        doc.add_clip("walk".into(), None, clip());
        doc.add_clip("run".into(), None, clip());
        assert!(doc.rename_clip(1, "  ").is_err());
        assert!(doc.rename_clip(1, "walk").unwrap_err().contains("walk"));
        doc.rename_clip(1, " sprint ").unwrap();
        assert_eq!(doc.clips[1].name, "sprint");
        doc.rename_clip(1, "sprint").unwrap();
    }

    #[test]
    fn result_kinds_keep_their_stored_names() {
        let mut doc = Document::default();
        doc.add_clip("walk".into(), None, clip());
        doc.result = Some(ModelResult { kind: JobKind::Renavigate, motion: doc.clips[0].motion.clone(), alternatives: vec![] });
        let text = to_json(&doc);
        assert!(text.contains(r#""kind":"re-navigate""#), "{text}");
        assert_eq!(from_json(&text, "p.json").unwrap().result.unwrap().kind, JobKind::Renavigate);
    }

    #[test]
    fn project_files_written_with_string_kinds_still_load() {
        let mut doc = Document::default();
        doc.add_clip("walk".into(), None, clip());
        doc.result = Some(ModelResult { kind: JobKind::Inbetween, motion: doc.clips[0].motion.clone(), alternatives: vec![] });
        // The layout files had before the kind was a type: the same string.
        let old = to_json(&doc);
        for (name, kind) in [("in-between", JobKind::Inbetween), ("blend", JobKind::Blend), ("swap", JobKind::Swap), ("sample", JobKind::Sample)] {
            let text = old.replace(r#""kind":"in-between""#, &format!(r#""kind":"{name}""#));
            assert_eq!(from_json(&text, "old.json").unwrap().result.unwrap().kind, kind);
        }
        let bad = old.replace(r#""kind":"in-between""#, r#""kind":"teleport""#);
        assert!(matches!(from_json(&bad, "bad.json"), Err(ProjectError::Json(..))));
    }

    #[test]
    fn the_foot_cleanup_setting_is_saved_and_on_in_older_projects() {
        let mut doc = Document::default();
        doc.add_clip("walk".into(), None, clip());
        doc.settings.foot_cleanup = false;
        let text = to_json(&doc);
        assert!(!from_json(&text, "p.json").unwrap().settings.foot_cleanup);
        let old = text.replace(r#","foot_cleanup":false"#, "");
        assert_ne!(old, text, "{text}");
        assert!(from_json(&old, "old.json").unwrap().settings.foot_cleanup);
    }

    #[test]
    fn the_learned_start_setting_is_saved_and_on_in_older_projects() {
        let mut doc = Document::default();
        doc.add_clip("walk".into(), None, clip());
        doc.settings.learned_start = false;
        let text = to_json(&doc);
        assert!(!from_json(&text, "p.json").unwrap().settings.learned_start);
        let old = text.replace(r#","learned_start":false"#, "");
        assert_ne!(old, text, "{text}");
        assert!(from_json(&old, "old.json").unwrap().settings.learned_start);
    }

    #[test]
    fn each_clip_keeps_its_keys_path_and_result_across_switches_and_saves() {
        let mut doc = Document::default();
        doc.add_clip("a".into(), None, clip());
        doc.keys = vec![Key::full(0), Key::full(1)];
        doc.path = vec![[0.0, 0.0], [1.0, 2.0]];
        doc.result = Some(ModelResult { kind: JobKind::Inbetween, motion: doc.clips[0].motion.clone(), alternatives: vec![] });
        let b = doc.add_clip("b".into(), None, clip());
        doc.switch_to(b);
        assert!(doc.keys.is_empty() && doc.path.is_empty() && doc.result.is_none(), "b starts with its own (none)");
        doc.keys = vec![Key::full(1)];
        // Saved and opened again with b active: a's are on its shelf.
        let back = from_json(&to_json(&doc), "p.json").unwrap();
        assert_eq!(back.keys, doc.keys);
        assert_eq!(back.clips[0].shelved.keys, vec![Key::full(0), Key::full(1)]);
        assert_eq!(back.clips[0].shelved.path, vec![[0.0, 0.0], [1.0, 2.0]]);
        assert_eq!(back.clips[0].shelved.result.as_ref().map(|r| r.kind), Some(JobKind::Inbetween));
        let mut back = back;
        back.switch_to(0);
        assert_eq!(back.keys, vec![Key::full(0), Key::full(1)]);
        assert!(back.result.is_some());
        assert_eq!(back.clips[1].shelved.keys, vec![Key::full(1)]);
        // A shelved key outside its clip is refused, naming the clip.
        let mut bad = back.clone();
        bad.clips[1].shelved.keys = vec![Key::full(7)];
        let e = from_json(&to_json(&bad), "p.json").unwrap_err().to_string();
        assert!(e.contains("clip 'b'") && e.contains("frame 7"), "{e}");
    }

    #[test]
    fn a_project_from_before_clips_kept_their_keys_gives_its_keys_to_the_active_clip() {
        let mut doc = Document::default();
        doc.add_clip("a".into(), None, clip());
        doc.add_clip("b".into(), None, clip());
        doc.active = 1;
        doc.keys = vec![Key::full(0), Key::full(1)];
        // The old layout: no per-clip fields at all.
        let text = to_json(&doc);
        assert!(!text.contains(r#""keys":[],"#) && text.matches(r#""keys""#).count() == 1, "{text}");
        let mut old = from_json(&text, "old.json").unwrap();
        assert_eq!((old.active, old.keys.len()), (1, 2));
        old.switch_to(0);
        assert!(old.keys.is_empty());
        old.switch_to(1);
        assert_eq!(old.keys.len(), 2);
    }
}
