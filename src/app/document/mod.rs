//! The edited session as data: clips, keys, the sketched path, latent
//! settings, the latest model result and playback settings. Everything an
//! undo step or a project file holds; no UI state, no GPU, no model.

use std::path::PathBuf;
use std::sync::Arc;

use serde::{Deserialize, Serialize};

use crate::edit::inbetween::Key;
use crate::motion::Motion;
use crate::worker::JobKind;

mod clips;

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

    pub(super) fn clip() -> Motion {
        let text = "HIERARCHY\nROOT hips\n{\n  OFFSET 0 0 0\n  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n  End Site\n  {\n    OFFSET 0 10 0\n  }\n}\nMOTION\nFrames: 2\nFrame Time: 0.0333333\n0 90 0 0 0 0\n1 90 0 0 10 0\n";
        bvh::parse_bytes(text.as_bytes()).unwrap()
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
