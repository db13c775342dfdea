//! Undo/redo as whole-document snapshots: clips are shared `Arc`s, so a
//! snapshot costs a few pointers plus the small edited parts.

use super::document::Document;

pub const DEPTH: usize = 200;

#[derive(Default)]
pub struct History {
    past: Vec<Document>,
    future: Vec<Document>,
    /// Undo steps recorded so far (less those reverted).
    recorded: u64,
}

impl History {
    /// Call before changing `doc`.
    pub fn record(&mut self, doc: &Document) {
        self.past.push(doc.clone());
        self.recorded += 1;
        if self.past.len() > DEPTH {
            self.past.remove(0);
        }
        self.future.clear();
    }

    pub fn undo(&mut self, doc: &mut Document) -> bool {
        match self.past.pop() {
            Some(prev) => {
                self.future.push(std::mem::replace(doc, prev));
                true
            }
            None => false,
        }
    }

    pub fn redo(&mut self, doc: &mut Document) -> bool {
        match self.future.pop() {
            Some(next) => {
                self.past.push(std::mem::replace(doc, next));
                true
            }
            None => false,
        }
    }

    /// Takes back the last recorded step as if it had never been made (a
    /// gesture that changed nothing): `doc` returns to it, nothing to redo.
    pub fn revert(&mut self, doc: &mut Document) -> bool {
        match self.past.pop() {
            Some(prev) => {
                *doc = prev;
                self.recorded -= 1;
                true
            }
            None => false,
        }
    }

    pub fn can_undo(&self) -> bool {
        !self.past.is_empty()
    }

    pub fn can_redo(&self) -> bool {
        !self.future.is_empty()
    }

    /// How many undo steps have been recorded, less those reverted (the
    /// soak test tells from it which actions were edits).
    pub fn recorded(&self) -> u64 {
        self.recorded
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn undo_then_redo_restores_each_state() {
        let mut h = History::default();
        let mut d = Document::default();
        h.record(&d);
        d.insert_key(5);
        h.record(&d);
        d.insert_key(9);
        assert!(h.undo(&mut d));
        assert_eq!(d.keys.len(), 1);
        assert!(h.undo(&mut d));
        assert!(d.keys.is_empty());
        assert!(!h.undo(&mut d));
        assert!(h.redo(&mut d));
        assert!(h.redo(&mut d));
        assert_eq!(d.keys.iter().map(|k| k.frame).collect::<Vec<_>>(), vec![5, 9]);
        h.record(&d);
        assert!(!h.can_redo());
    }
}
