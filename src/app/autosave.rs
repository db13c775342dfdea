//! Crash recovery: the project is written to a recovery file at most every
//! few seconds while it changes, and on exit. The file records whether the
//! session ended cleanly; if not, the next start offers to restore it.
//!
//! Writing happens on a thread of its own with a timer: a change is on disk
//! within [`INTERVAL`] even when no further input (and so no UI frame)
//! follows, and serialising a long project never stalls a frame. A failed
//! write is retried every [`INTERVAL`] until one succeeds, and the failure
//! stays visible ([`Autosave::failure`]) meanwhile.

use std::path::{Path, PathBuf};
use std::sync::mpsc::{Receiver, RecvTimeoutError, Sender, channel};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use super::document::{self, Document};

pub const INTERVAL: Duration = Duration::from_secs(3);

enum Msg {
    /// The document as of this generation (written within INTERVAL).
    Changed(Box<Document>),
    /// Write now, marked clean or dirty, then report back.
    Flush(Box<Document>, bool, Sender<Option<String>>),
}

pub struct Autosave {
    path: PathBuf,
    tx: Option<Sender<Msg>>,
    thread: Option<JoinHandle<()>>,
    sent_generation: u64,
    /// Why autosaving fails right now (cleared by the next good write).
    failure: Arc<Mutex<Option<String>>>,
    /// The failure of the latest explicit write ([`Autosave::tick`] with
    /// `force`, [`Autosave::finish`]), until the caller takes it.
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

/// Writes the recovery file; the error message names it.
fn write(path: &Path, doc: &Document, clean: bool) -> Option<String> {
    let body = format!("{}\n{}", if clean { "clean" } else { "dirty" }, document::to_json(doc));
    let r = std::fs::create_dir_all(path.parent().unwrap_or(Path::new("."))).and_then(|_| crate::atomic_file::write(path, body.as_bytes()));
    r.err().map(|e| format!("autosave to {} failed: {e} (it keeps trying)", path.display()))
}

/// Whether the recovery folder can be written: its failure, named, if not.
/// Checked at start so the warning shows before any work is at stake.
fn probe(dir: &Path) -> Option<String> {
    let test = dir.join(".nemf-write-test");
    let r = std::fs::create_dir_all(dir).and_then(|_| std::fs::write(&test, b"ok")).and_then(|_| std::fs::remove_file(&test));
    r.err().map(|e| format!("autosave folder {} is not writable: {e}; work is not autosaved until it is (it keeps trying)", dir.display()))
}

/// The writer thread: the newest pending document goes to disk once
/// INTERVAL has passed since the previous write.
fn run(path: PathBuf, rx: Receiver<Msg>, failure: Arc<Mutex<Option<String>>>) {
    let set = |e: Option<String>| *failure.lock().unwrap_or_else(|p| p.into_inner()) = e;
    let mut pending: Option<Box<Document>> = None;
    let mut last = Instant::now();
    loop {
        let msg = match &pending {
            Some(_) => rx.recv_timeout(INTERVAL.saturating_sub(last.elapsed())),
            None => rx.recv().map_err(|_| RecvTimeoutError::Disconnected),
        };
        match msg {
            Ok(Msg::Changed(doc)) => pending = Some(doc),
            Ok(Msg::Flush(doc, clean, reply)) => {
                pending = None;
                let e = write(&path, &doc, clean);
                set(e.clone());
                if e.is_some() && !clean {
                    pending = Some(doc);
                }
                last = Instant::now();
                let _ = reply.send(e);
                continue;
            }
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => return,
        }
        if last.elapsed() >= INTERVAL
            && let Some(doc) = pending.take()
        {
            let e = write(&path, &doc, false);
            if e.is_some() {
                // Kept, and written again after INTERVAL (or a newer one).
                pending = Some(doc);
            }
            set(e);
            last = Instant::now();
        }
    }
}

impl Autosave {
    pub fn new(dir: &Path) -> Autosave {
        let path = dir.join("recovery.nemf.json");
        let (tx, rx) = channel();
        let failure = Arc::new(Mutex::new(probe(dir)));
        let (p, e) = (path.clone(), failure.clone());
        let thread = std::thread::Builder::new().name("nemf-autosave".into()).spawn(move || run(p, rx, e)).ok();
        Autosave { path, tx: Some(tx), thread, sent_generation: 0, failure, last_error: None }
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Why work is not being autosaved right now, if it is not.
    pub fn failure(&self) -> Option<String> {
        self.failure.lock().unwrap_or_else(|p| p.into_inner()).clone()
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

    /// Hands the document to the writer when `generation` changed (cheap:
    /// the clips are shared, not copied); `force` writes now.
    pub fn tick(&mut self, doc: &Document, generation: u64, force: bool) {
        if force {
            self.flush(doc, false);
        } else if generation != self.sent_generation
            && let Some(tx) = &self.tx
        {
            let _ = tx.send(Msg::Changed(Box::new(doc.clone())));
        }
        self.sent_generation = generation;
    }

    /// Writes now and waits for it; the failure, if any, goes to `last_error`.
    fn flush(&mut self, doc: &Document, clean: bool) {
        let (reply, answer) = channel();
        let sent = self.tx.as_ref().is_some_and(|tx| tx.send(Msg::Flush(Box::new(doc.clone()), clean, reply)).is_ok());
        // Without the thread (it could not start), write here.
        let e = if sent {
            answer.recv().unwrap_or(None)
        } else {
            let e = write(&self.path, doc, clean);
            *self.failure.lock().unwrap_or_else(|p| p.into_inner()) = e.clone();
            e
        };
        self.last_error = e;
    }

    /// Final write on a confirmed exit (saved, discarded, or nothing to
    /// save): marked clean, so no restore is offered.
    pub fn finish(&mut self, doc: &Document) {
        self.flush(doc, true);
    }
}

impl Drop for Autosave {
    fn drop(&mut self) {
        self.tx = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_change_reaches_the_disk_without_further_ticks() {
        let dir = tempfile::tempdir().unwrap();
        let mut a = Autosave::new(dir.path());
        let mut doc = Document::default();
        a.tick(&doc, 1, false);
        doc.path = vec![[1.0, 2.0], [3.0, 4.0]];
        // A second change right after the first write, then no more ticks.
        std::thread::sleep(Duration::from_millis(50));
        a.tick(&doc, 2, false);
        std::thread::sleep(INTERVAL * 2 + Duration::from_millis(500));
        let text = std::fs::read_to_string(a.path()).unwrap();
        assert!(text.starts_with("dirty\n"), "{text}");
        assert_eq!(a.pending_recovery().unwrap().path, doc.path);
        a.finish(&doc);
        assert!(a.pending_recovery().is_none(), "a finished session offers no restore");
    }

    /// A file where the recovery folder should be: every write fails.
    fn blocked_home(dir: &tempfile::TempDir) -> PathBuf {
        let blocked = dir.path().join("home");
        std::fs::write(&blocked, "not a folder").unwrap();
        blocked
    }

    #[test]
    fn a_folder_that_cannot_be_written_warns_at_start_and_a_timed_write_retries_until_it_lands() {
        let dir = tempfile::tempdir().unwrap();
        let blocked = blocked_home(&dir);
        let mut a = Autosave::new(&blocked);
        assert!(a.failure().is_some_and(|e| e.contains("not writable") && e.contains("home")), "{:?}", a.failure());
        let doc = Document { path: vec![[5.0, 6.0], [7.0, 8.0]], ..Document::default() };
        a.tick(&doc, 1, false);
        std::thread::sleep(INTERVAL + Duration::from_millis(500));
        assert!(a.failure().is_some_and(|e| e.contains("recovery.nemf.json")), "{:?}", a.failure());
        // The folder becomes writable; no further tick: the retry writes it.
        std::fs::remove_file(&blocked).unwrap();
        std::fs::create_dir(&blocked).unwrap();
        std::thread::sleep(INTERVAL * 2 + Duration::from_millis(500));
        assert!(a.failure().is_none(), "{:?}", a.failure());
        assert_eq!(a.pending_recovery().unwrap().path, doc.path);
    }

    #[test]
    fn a_failing_write_is_reported_and_retried() {
        let dir = tempfile::tempdir().unwrap();
        let blocked = blocked_home(&dir);
        let mut a = Autosave::new(&blocked);
        a.tick(&Document::default(), 1, true);
        assert!(a.last_error.as_deref().is_some_and(|e| e.contains("recovery.nemf.json")), "{:?}", a.last_error);
        std::fs::remove_file(&blocked).unwrap();
        a.tick(&Document::default(), 2, true);
        assert!(a.last_error.is_none(), "{:?}", a.last_error);
    }
}
