//! The project's clips as a list: adding one under a name of its own,
//! removing one with what is its own, renaming, and retiming a clip's keys
//! with their poses.

use std::path::PathBuf;
use std::sync::Arc;

use super::{Clip, Document, Shelved};
use crate::motion::Motion;

impl Document {
    /// Adds a clip under a name no other clip has ("walk", "walk (2)", …),
    /// so two files of the same name can be told apart.
    pub fn add_clip(&mut self, name: String, source: Option<PathBuf>, motion: Motion) -> usize {
        let taken = |n: &str| self.clips.iter().any(|c| c.name == n);
        let name = if taken(&name) { (2..).map(|k| format!("{name} ({k})")).find(|n| !taken(n)).expect("some number is free") } else { name };
        let motion = Arc::new(motion);
        self.clips.push(Clip { name, source, original: motion.clone(), motion, map: None, shelved: Shelved::default() });
        self.clips.len() - 1
    }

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

#[cfg(test)]
mod tests {
    use super::super::tests::clip;
    use super::*;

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
}
