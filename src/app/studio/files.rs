//! Files in the studio: opening clips and projects (menu, drop, recent
//! list, start-up file), saving projects, exporting what is shown, and the
//! recent-files list on disk. A bad file shows a message; nothing changes.

use std::path::{Path, PathBuf};

use super::StudioApp;
use crate::app::document;
use crate::motion::Motion;

/// Where the project is saved and what was opened lately.
pub(super) struct Files {
    pub recent: Vec<PathBuf>,
    recent_path: PathBuf,
    /// The project file the document was opened from or last saved to.
    project_path: Option<PathBuf>,
}

impl Files {
    /// Reads the recent-files list kept in `home`.
    pub fn load(home: &Path) -> Files {
        let recent_path = home.join("recent.json");
        let recent = std::fs::read_to_string(&recent_path).ok().and_then(|t| serde_json::from_str(&t).ok()).unwrap_or_default();
        Files { recent, recent_path, project_path: None }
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

/// The save dialog for one kind of file.
fn pick_save(filter: &str, ext: &str, name: &str) -> Option<PathBuf> {
    rfd::FileDialog::new().add_filter(filter, &[ext]).set_file_name(name).save_file()
}

impl StudioApp {
    /// Opens a clip (BVH/glTF) or a project; a bad file changes nothing.
    pub fn open_path(&mut self, path: &Path) {
        let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        if name.ends_with(".json") {
            match document::load(path) {
                Ok(doc) => {
                    self.history.record(&self.doc);
                    self.doc = doc;
                    self.files.project_path = Some(path.to_path_buf());
                    self.after_load();
                    self.files.push_recent(path);
                    self.notice = Some(format!("opened project {name}"));
                }
                Err(e) => self.error = Some(e.to_string()),
            }
            return;
        }
        match crate::io::load_motion(path, self.doc.settings.rate) {
            Ok(m) if m.frames() == 0 => self.error = Some(format!("{}:0: the clip has no frames", path.display())),
            Ok(m) => {
                let stem = path.file_stem().map(|n| n.to_string_lossy().into_owned()).unwrap_or(name);
                self.edit(|d| {
                    let i = d.add_clip(stem, Some(path.to_path_buf()), m);
                    d.active = i;
                    d.keys.clear();
                    d.result = None;
                    if d.clips.len() >= 2 {
                        d.latent.b = i;
                    }
                });
                self.after_load();
                self.files.push_recent(path);
                self.notice = Some(format!("opened {}", path.display()));
            }
            Err(e) => self.error = Some(e.to_string()),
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
                self.files.project_path = Some(path.to_path_buf());
                self.files.push_recent(path);
                self.notice = Some(format!("saved {}", path.display()));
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
        if let Some(p) = pick_save("NeMF project", "json", "project.nemf.json") {
            self.save_project(&p);
        }
    }

    pub(super) fn open_dialog(&mut self) {
        if let Some(p) = rfd::FileDialog::new().add_filter("Motion or project", &["bvh", "glb", "gltf", "json"]).pick_file() {
            self.open_path(&p);
        }
    }

    /// Asks where to export the shown motion as `ext` (glb or bvh).
    pub(super) fn export_dialog(&mut self, ext: &str) {
        if let Some(p) = pick_save(ext, ext, &format!("motion.{ext}")) {
            self.export(&p);
        }
    }

    fn export(&mut self, path: &Path) {
        let Some(m) = self.shown_motion() else {
            self.error = Some("nothing to export: open a clip first".into());
            return;
        };
        let ext = path.extension().map(|e| e.to_string_lossy().to_ascii_lowercase()).unwrap_or_default();
        let r = match ext.as_str() {
            "glb" => crate::io::gltf::save_glb(&m, crate::eval::metrics::units_to_cm(&m), path).map_err(|e| e.to_string()),
            "bvh" => crate::motion::bvh::save(&m, path, None).map_err(|e| format!("{}:0: {e}", path.display())),
            _ => Err(format!("{}:0: export as .glb or .bvh", path.display())),
        };
        match r {
            Ok(()) => self.notice = Some(format!("exported {}", path.display())),
            Err(e) => self.error = Some(e),
        }
    }
}
