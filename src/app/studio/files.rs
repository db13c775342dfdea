//! Files in the studio: opening clips and projects (menu, drop, recent
//! list, start-up file), saving projects, exporting what is shown, and the
//! recent-files list on disk. A bad file shows a message; nothing changes.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::mpsc::{Receiver, TryRecvError, channel};

use super::StudioApp;
use crate::app::document::{self, Document};
use crate::app::file_dialog::{self, Answer, PathDialog, Picked, Purpose};
use crate::motion::Motion;

/// Where the project is saved and what was opened lately.
pub(super) struct Files {
    pub recent: Vec<PathBuf>,
    recent_path: PathBuf,
    /// The project file the document was opened from or last saved to.
    project_path: Option<PathBuf>,
    /// Try the system file dialog first (else only the studio's own).
    native_dialogs: bool,
    /// The studio's own file dialog, while it is open.
    pub dialog: Option<PathDialog>,
    /// A large file being opened in the background.
    pub loading: Option<Loading>,
}

impl Files {
    /// A new document belongs to no project file.
    pub(super) fn forget_project(&mut self) {
        self.project_path = None;
    }

    /// Reads the recent-files list kept in `home`.
    pub fn load(home: &Path, native_dialogs: bool) -> Files {
        let recent_path = home.join("recent.json");
        let recent = std::fs::read_to_string(&recent_path).ok().and_then(|t| serde_json::from_str(&t).ok()).unwrap_or_default();
        Files { recent, recent_path, project_path: None, native_dialogs, dialog: None, loading: None }
    }

    fn push_recent(&mut self, path: &Path) {
        let p = std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf());
        self.recent.retain(|r| r != &p);
        self.recent.insert(0, p);
        self.recent.truncate(10);
        if let Ok(text) = serde_json::to_string(&self.recent) {
            let _ = std::fs::create_dir_all(self.recent_path.parent().unwrap_or(Path::new(".")));
            let _ = crate::atomic_file::write(&self.recent_path, text.as_bytes());
        }
    }
}

/// Files at least this large open on a thread of their own, with the status
/// bar saying so (a 10-minute 60 fps BVH is ~20 MB and parses in about a
/// second); smaller ones open at once.
pub const BACKGROUND_LOAD_BYTES: u64 = 4 << 20;

/// What a file held.
pub(super) enum Loaded {
    /// Each animation of the file, with its name in the file, and the
    /// character's mesh when the file has one.
    Clips(Vec<(String, Motion)>, Option<Arc<crate::motion::mesh::SkinnedMesh>>),
    Project(Box<Document>),
}

/// A file being read on its own thread.
pub(super) struct Loading {
    pub path: PathBuf,
    rx: Receiver<Result<Loaded, String>>,
}

fn is_project(path: &Path) -> bool {
    path.file_name().is_some_and(|n| n.to_string_lossy().ends_with(".json"))
}

/// Reads a clip or a project (both loads turn a reader's panic into an
/// error naming the file).
fn read_file(path: &Path) -> Result<Loaded, String> {
    if is_project(path) {
        return document::load(path).map(|d| Loaded::Project(Box::new(d))).map_err(|e| e.to_string());
    }
    let (clips, mesh) = crate::io::load_all_with_mesh(path, None).map_err(|e| e.to_string())?;
    if let Some((name, _)) = clips.iter().find(|(_, m)| m.frames() == 0) {
        return Err(format!("{}:0: animation '{name}' has no frames", path.display()));
    }
    // Without a mesh of its own the body is generated from the bones.
    Ok(Loaded::Clips(clips, mesh.map(Arc::new)))
}

impl StudioApp {
    /// Opens a clip (BVH/glTF) or a project; a bad file changes nothing.
    /// Large files are read off the UI thread ([`BACKGROUND_LOAD_BYTES`]).
    /// A project over unsaved work asks Save / Discard / Cancel first.
    pub fn open_path(&mut self, path: &Path) {
        if is_project(path) && self.dirty() {
            // A project that cannot be read is said at once, without asking
            // about the work it would not replace. (With nothing unsaved it
            // opens straight away, large ones off the UI thread, and says
            // its own errors.)
            if let Err(e) = document::load(path) {
                self.error = Some(e.to_string());
                return;
            }
            self.request_replace(super::Replace::Project(path.to_path_buf()));
        } else {
            self.open_path_now(path);
        }
    }

    /// [`Self::open_path`] without asking.
    pub(super) fn open_path_now(&mut self, path: &Path) {
        let bytes = std::fs::metadata(path).map(|m| m.len()).unwrap_or(0);
        if bytes >= BACKGROUND_LOAD_BYTES {
            let (tx, rx) = channel();
            let p = path.to_path_buf();
            let spawned = std::thread::Builder::new().name("nemf-open".into()).spawn(move || {
                let _ = tx.send(read_file(&p));
            });
            if spawned.is_ok() {
                self.notice = Some(format!("opening {} ({:.1} MB)…", path.display(), bytes as f64 / (1 << 20) as f64));
                self.files.loading = Some(Loading { path: path.to_path_buf(), rx });
                return;
            }
        }
        let r = read_file(path);
        self.apply_loaded(path, r);
    }

    /// The file being opened in the background, if any.
    pub fn loading(&self) -> Option<&Path> {
        self.files.loading.as_ref().map(|l| l.path.as_path())
    }

    /// Takes the background read's result when it has arrived.
    pub(super) fn poll_loading(&mut self, ctx: &egui::Context) {
        let Some(l) = &self.files.loading else { return };
        let r = match l.rx.try_recv() {
            Ok(r) => r,
            Err(TryRecvError::Empty) => {
                ctx.request_repaint_after(std::time::Duration::from_millis(50));
                return;
            }
            Err(TryRecvError::Disconnected) => Err(format!("{}:0: the reader stopped without an answer", l.path.display())),
        };
        let path = l.path.clone();
        self.files.loading = None;
        self.apply_loaded(&path, r);
    }

    fn apply_loaded(&mut self, path: &Path, r: Result<Loaded, String>) {
        let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        match r {
            Ok(Loaded::Project(doc)) => {
                self.history.record(&self.doc);
                self.doc = *doc;
                self.files.project_path = Some(path.to_path_buf());
                self.after_load();
                self.changed();
                self.mark_saved();
                self.files.push_recent(path);
                self.notice = Some(format!("opened project {name}"));
            }
            Ok(Loaded::Clips(clips, mesh)) => {
                if let (Some(mesh), Some((_, m))) = (mesh, clips.first())
                    && mesh.inverse_bind.len() == m.joints()
                {
                    self.characters.insert(skeleton_key(&m.skeleton), mesh);
                }
                let stem = path.file_stem().map(|n| n.to_string_lossy().into_owned()).unwrap_or(name);
                let count = clips.len();
                // A file of several animations opens each as a clip, the first shown.
                self.edit(|d| {
                    let mut first = None;
                    for (anim, m) in clips {
                        let label = if count > 1 { format!("{stem}: {anim}") } else { stem.clone() };
                        let i = d.add_clip(label, Some(path.to_path_buf()), m);
                        first.get_or_insert(i);
                    }
                    if let Some(i) = first {
                        d.switch_to(i);
                        if d.clips.len() >= 2 {
                            d.latent.b = i;
                        }
                    }
                });
                self.after_load();
                self.files.push_recent(path);
                self.notice = Some(if count > 1 {
                    format!("opened {} ({count} animations, one clip each)", path.display())
                } else {
                    format!("opened {}", path.display())
                });
            }
            Err(e) => {
                self.notice = None;
                self.error = Some(e);
            }
        }
    }

    /// Files dropped onto the window.
    pub(super) fn open_dropped(&mut self, ctx: &egui::Context) {
        let dropped: Vec<PathBuf> = ctx.input(|i| i.raw.dropped_files.iter().map(|f| f.path().to_path_buf()).filter(|p| !p.as_os_str().is_empty()).collect());
        for p in dropped {
            self.open_path(&p);
        }
    }

    /// Resets playback and selection for a newly opened document or clip.
    pub(super) fn after_load(&mut self) {
        self.time = 0.0;
        self.timeline.frame = 0;
        self.timeline.selected.clear();
        self.selected = None;
        self.jobs.preview = None;
        self.world_cache.clear();
        if let Some(m) = self.shown_motion() {
            self.frame_start(&m);
        }
    }

    /// Frames the character at the first frame and follows it.
    pub(super) fn frame_start(&mut self, m: &Motion) {
        if m.frames() == 0 {
            return;
        }
        let w = m.fk();
        let root = w.frame_positions(0)[crate::render::figure::root_joint(m)];
        let floor = (0..w.frames()).flat_map(|f| w.frame_positions(f).iter().map(|p| p.y)).fold(f32::MAX, f32::min);
        self.viewport.frame_body(root, floor.min(root.y), crate::render::figure::character_height(m), 1.6);
        self.viewport.follow = true;
    }

    pub fn save_project(&mut self, path: &Path) {
        match document::save(&self.doc, path) {
            Ok(()) => {
                self.mark_saved();
                // "Save" in the quit question may have waited for this dialog.
                if self.quit == super::Quit::Asking {
                    self.quit = super::Quit::Confirmed;
                }
                self.files.project_path = Some(path.to_path_buf());
                self.files.push_recent(path);
                self.notice = Some(format!("saved {}", path.display()));
                // ... and so does "Save" before New or opening a project.
                if let Some(r) = self.replace.take() {
                    self.replace_now(r);
                }
            }
            Err(e) => self.error = Some(e.to_string()),
        }
    }

    /// Saves to the project's file, asking for one the first time.
    pub(super) fn save(&mut self) {
        match self.files.project_path.clone() {
            Some(p) => self.save_project(&p),
            None => self.save_as(),
        }
    }

    pub(super) fn save_as(&mut self) {
        self.choose_file(Purpose::SaveProject);
    }

    /// Asks for a path for `purpose`: the system dialog, or the studio's own
    /// when that one cannot open (or is switched off); never nothing.
    pub(super) fn choose_file(&mut self, purpose: Purpose) {
        if self.files.native_dialogs {
            match file_dialog::pick_native(&purpose) {
                Picked::Path(p) => return self.use_chosen(&purpose, &p),
                Picked::Cancelled => return,
                Picked::Unavailable => {
                    // Do not keep trying a dialog that is not there.
                    self.files.native_dialogs = false;
                    let note = "The system file dialog could not open (no desktop portal running?): type or pick a path here.";
                    self.open_path_dialog(purpose, Some(note.into()));
                    return;
                }
            }
        }
        self.open_path_dialog(purpose, None);
    }

    /// The studio's dialog, in the project's folder or the last file's; a
    /// save or export starts in the first of those (then the working folder,
    /// then home) it can write to, not in a read-only data folder.
    fn open_path_dialog(&mut self, purpose: Purpose, note: Option<String>) {
        let folder = |p: &PathBuf| if p.is_dir() { Some(p.clone()) } else { p.parent().map(Path::to_path_buf) };
        let candidates: Vec<PathBuf> =
            [self.files.project_path.as_ref().and_then(folder), self.files.recent.first().and_then(folder), std::env::current_dir().ok(), std::env::home_dir()]
                .into_iter()
                .flatten()
                .filter(|d| d.is_dir())
                .collect();
        let start = if purpose.saves() { candidates.iter().find(|d| file_dialog::writable(d)) } else { None }
            .or(candidates.first())
            .cloned()
            .unwrap_or_else(|| PathBuf::from("."));
        self.files.dialog = Some(PathDialog::new(purpose, &start, note));
    }

    /// Draws the studio's own file dialog while it is open and acts on its answer.
    pub(super) fn path_dialog(&mut self, ctx: &egui::Context) {
        let Some(d) = self.files.dialog.as_mut() else { return };
        match d.show(ctx) {
            Answer::Open => {}
            Answer::Cancelled => self.files.dialog = None,
            Answer::Chosen(p) => {
                let purpose = d.purpose.clone();
                self.files.dialog = None;
                self.use_chosen(&purpose, &p);
            }
        }
    }

    fn use_chosen(&mut self, purpose: &Purpose, path: &Path) {
        match purpose {
            Purpose::Open => self.open_path(path),
            Purpose::SaveProject => self.save_project(path),
            Purpose::Export(_) => self.export(path),
        }
    }

    fn export(&mut self, path: &Path) {
        let Some(m) = self.shown_motion() else {
            self.error = Some("nothing to export: open a clip first".into());
            return;
        };
        // A motion on the skeleton of a clip opened from the user's glTF
        // character goes back into that file (the active clip's first).
        let same_rig = |c: &&document::Clip| c.motion.skeleton.same_topology(&m.skeleton);
        let gltf = |c: &&document::Clip| c.source.as_deref().is_some_and(crate::io::is_gltf);
        let character = self
            .doc
            .active_clip()
            .filter(gltf)
            .filter(same_rig)
            .or_else(|| self.doc.clips.iter().find(|c| gltf(c) && same_rig(c)))
            .and_then(|c| c.source.clone());
        match crate::io::save_motion_on(&m, path, None, character.as_deref()) {
            Ok(crate::io::Saved::OnCharacter) => {
                let from = character.as_deref().and_then(Path::file_name).map(|f| f.to_string_lossy().into_owned()).unwrap_or_default();
                self.notice = Some(format!("exported {} (on {from}'s character)", path.display()));
            }
            Ok(crate::io::Saved::PlainBecause(why)) => self.notice = Some(format!("exported {} with the skeleton only: {why}", path.display())),
            Ok(crate::io::Saved::Plain) => self.notice = Some(format!("exported {}", path.display())),
            Err(e) => self.error = Some(e.to_string()),
        }
    }
}

/// A hash of a skeleton's joints (names, parents, offsets): which body a
/// motion is drawn with.
pub(super) fn skeleton_key(s: &crate::motion::Skeleton) -> u64 {
    use std::hash::{Hash, Hasher};
    let mut h = std::collections::hash_map::DefaultHasher::new();
    for j in &s.joints {
        (&j.name, j.parent, j.offset.to_array().map(f32::to_bits)).hash(&mut h);
    }
    h.finish()
}
