//! Windows solved before, kept by the studio's worker: an edit re-solves
//! only the windows of a long span it touches, and a changed window starts
//! from the codes it was last solved from.

use std::collections::HashMap;

use super::types::{Solution, WarmStart};

/// Solutions of windows already solved, by a hash of everything they depend on.
#[derive(Default)]
pub struct WindowCache {
    map: HashMap<u64, Vec<Solution>>,
    /// The main answer's codes of the window last solved at each (first key
    /// frame, span): the warm start of that window when an edit changes it.
    warm: HashMap<(usize, usize), WarmStart>,
}

impl std::fmt::Debug for WindowCache {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "WindowCache({} windows)", self.map.len())
    }
}

impl WindowCache {
    /// The solutions of the window with this hash, if solved before.
    pub fn get(&self, hash: u64) -> Option<Vec<Solution>> {
        self.map.get(&hash).cloned()
    }

    /// Remembers a window's solutions (the whole cache is cleared when full)
    /// and, given the window's first key frame, its first answer's codes as
    /// that window's warm start.
    pub fn put(&mut self, hash: u64, warm_at: Option<usize>, solutions: Vec<Solution>) {
        if self.map.len() >= CACHE_WINDOWS {
            self.map.clear();
            self.warm.clear();
        }
        if let (Some(first), Some(s)) = (warm_at, solutions.first()) {
            self.warm.insert((first, s.codes.span_frames), s.codes.clone());
        }
        self.map.insert(hash, solutions);
    }

    /// The codes the window of clip frames `first..=last` was last solved
    /// from, if one was.
    pub fn warm_for(&self, first: usize, last: usize) -> Option<WarmStart> {
        self.warm.get(&(first, last - first)).cloned()
    }
}

/// Windows remembered at most (the oldest are dropped first is not needed:
/// the whole cache is cleared when it fills).
const CACHE_WINDOWS: usize = 256;

impl WindowCache {
    /// Empties the cache when `n` more windows would not fit, so that all
    /// of one solve's windows are kept together.
    pub fn make_room(&mut self, n: usize) {
        if self.map.len() + n > CACHE_WINDOWS {
            self.map.clear();
            self.warm.clear();
        }
    }
}
