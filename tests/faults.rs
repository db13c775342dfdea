//! Process and disk faults around the files the studio writes: a writer
//! killed (SIGKILL) at random moments leaves every project and recovery file
//! either the old or the new version, never torn; saving where nothing can
//! be written, or into a folder that vanished, is an error naming the file
//! and leaves the previous file as it was.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use nemf::app::autosave::Autosave;
use nemf::app::document::{self, Document};

/// Set for the child process: the folder it writes into.
const WRITER_ENV: &str = "NEMF_FAULTS_WRITER_DIR";

/// Version `k` of the document: a clip whose length follows `k`, and `k` in
/// the model field, so a loaded file can be checked for being whole.
fn version(k: usize) -> Document {
    let mut doc = Document::default();
    doc.add_clip(format!("clip {k}"), None, common::walk(200 + k % 97, 30.0));
    doc.model = format!("version {k}");
    doc
}

/// A loaded document is one whole version: its clip matches its number.
fn check_whole(doc: &Document, what: &Path) -> usize {
    let k: usize = doc.model.strip_prefix("version ").and_then(|s| s.parse().ok()).unwrap_or_else(|| panic!("{}: model field '{}'", what.display(), doc.model));
    assert_eq!(doc.clips.len(), 1, "{}", what.display());
    assert_eq!(doc.clips[0].motion.frames(), 200 + k % 97, "{}: version {k} has the wrong clip", what.display());
    assert_eq!(doc.clips[0].name, format!("clip {k}"), "{}", what.display());
    k
}

/// The child: saves projects and autosaves in a loop until it is killed.
/// Run only by [`a_writer_killed_at_random_moments_never_leaves_a_torn_file`].
#[test]
#[ignore]
fn writer_child() {
    let dir = PathBuf::from(std::env::var_os(WRITER_ENV).expect("run by the SIGKILL test"));
    let start: usize = std::fs::read_to_string(dir.join("next")).ok().and_then(|s| s.trim().parse().ok()).unwrap_or(0);
    let mut autosave = Autosave::new(&dir);
    for k in start.. {
        let doc = version(k);
        document::save(&doc, &dir.join("project.nemf.json")).unwrap();
        autosave.tick(&doc, k as u64 + 1, true);
        std::fs::write(dir.join("next"), format!("{}", k + 1)).unwrap();
    }
}

#[test]
fn a_writer_killed_at_random_moments_never_leaves_a_torn_file() {
    let dir = tempfile::tempdir().unwrap();
    let exe = std::env::current_exe().unwrap();
    let mut rng = 0x9e37_79b9_7f4a_7c15u64;
    let mut versions = Vec::new();
    for round in 0..50 {
        let mut child = Command::new(&exe)
            .args(["--ignored", "--exact", "writer_child", "--test-threads", "1"])
            .env(WRITER_ENV, dir.path())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        // Past the harness' start-up, then anywhere in the write loop.
        std::thread::sleep(Duration::from_millis(30 + rng % 250));
        child.kill().unwrap(); // SIGKILL on Unix
        child.wait().unwrap();
        let project = dir.path().join("project.nemf.json");
        if project.exists() {
            let doc = document::load(&project).unwrap_or_else(|e| panic!("round {round}: a torn project: {e}"));
            versions.push(check_whole(&doc, &project));
        }
        let recovery = Autosave::new(dir.path());
        if recovery.path().exists() {
            let doc = recovery.pending_recovery().unwrap_or_else(|| panic!("round {round}: the recovery file does not load"));
            check_whole(&doc, recovery.path());
        }
    }
    versions.dedup();
    assert!(versions.len() >= 10, "the writer hardly progressed between kills: {versions:?}");
}

#[test]
fn saving_into_a_folder_that_vanished_names_the_file_and_keeps_nothing_half_written() {
    let dir = tempfile::tempdir().unwrap();
    let gone = dir.path().join("gone");
    std::fs::create_dir(&gone).unwrap();
    std::fs::remove_dir(&gone).unwrap();
    let doc = version(1);
    let p = gone.join("shot.nemf.json");
    let e = document::save(&doc, &p).unwrap_err().to_string();
    assert!(e.contains("shot.nemf.json"), "{e}");
    let m = common::walk(10, 30.0);
    for name in ["out.bvh", "out.glb"] {
        let e = nemf::io::save_motion(&m, &gone.join(name), None).unwrap_err().to_string();
        assert!(e.contains(name), "{e}");
    }
    assert!(!gone.exists());
}

#[test]
fn a_failed_save_leaves_the_previous_file_and_no_temporary_files() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("shot.nemf.json");
    document::save(&version(1), &p).unwrap();
    let before = std::fs::read(&p).unwrap();
    // A path through a regular file: there is no folder to write into.
    let blocked = p.join("inner.nemf.json");
    assert!(document::save(&version(2), &blocked).unwrap_err().to_string().contains("inner.nemf.json"));
    assert!(nemf::io::save_motion(&common::walk(5, 30.0), &p.join("x.glb"), None).is_err());
    assert_eq!(std::fs::read(&p).unwrap(), before, "a failed save touched the file");
    let names: Vec<String> = std::fs::read_dir(dir.path()).unwrap().flatten().map(|e| e.file_name().to_string_lossy().into_owned()).collect();
    assert_eq!(names, vec!["shot.nemf.json".to_string()], "files left behind");
}
