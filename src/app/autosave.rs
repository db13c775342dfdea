//! Crash recovery: the project is written to a recovery file every few
//! seconds while it changes and on exit. The file records whether the
//! session ended cleanly; if not, the next start offers to restore it.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use super::document::{self, Document};

pub const INTERVAL: Duration = Duration::from_secs(3);

pub struct Autosave {
    path: PathBuf,
    last: Instant,
    saved_generation: u64,
    pub last_error: Option<String>,
}

/// Where the studio keeps its recovery file and recent-files list.
pub fn home() -> PathBuf {
    if let Some(h) = std::env::var_os("NEMF_STUDIO_HOME") {
        return PathBuf::from(h);
    }
    let base = std::env::var_os("XDG_DATA_HOME").map(PathBuf::from).or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".local/share")));
    base.unwrap_or_else(std::env::temp_dir).join("nemf-studio")
}

impl Autosave {
    pub fn new(dir: &Path) -> Autosave {
        Autosave { path: dir.join("recovery.nemf.json"), last: Instant::now(), saved_generation: 0, last_error: None }
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The recovered document if the last session did not end cleanly.
    pub fn pending_recovery(&self) -> Option<Document> {
        let text = std::fs::read_to_string(&self.path).ok()?;
        let (clean, body) = text.split_once('\n')?;
        if clean.trim() == "clean" {
            return None;
        }
        document::from_json(body, &self.path.display().to_string()).ok()
    }

    /// Writes if `generation` changed and the interval passed (or `force`).
    pub fn tick(&mut self, doc: &Document, generation: u64, force: bool) {
        if !force && (generation == self.saved_generation || self.last.elapsed() < INTERVAL) {
            return;
        }
        self.write(doc, false);
        self.saved_generation = generation;
        self.last = Instant::now();
    }

    /// Final write on a normal exit: marked clean, so no restore is offered.
    pub fn finish(&mut self, doc: &Document) {
        self.write(doc, true);
    }

    fn write(&mut self, doc: &Document, clean: bool) {
        let body = format!("{}\n{}", if clean { "clean" } else { "dirty" }, document::to_json(doc));
        let r = std::fs::create_dir_all(self.path.parent().unwrap_or(Path::new("."))).and_then(|_| crate::atomic_file::write(&self.path, body.as_bytes()));
        self.last_error = r.err().map(|e| format!("autosave to {} failed: {e}", self.path.display()));
    }
}
