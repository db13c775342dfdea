//! File dialogs that always answer. The system dialog (rfd, through the
//! desktop portal) is tried first; where it cannot open (no portal running,
//! no display server support) rfd returns at once as if cancelled, so an
//! answer faster than a person could give counts as "unavailable" and the
//! studio's own dialog opens instead: a path field with the folder's
//! entries to click, never a silent no-op.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Faster than anyone can open a dialog and cancel it.
const NO_DIALOG: Duration = Duration::from_millis(250);

/// What a dialog is for; decides its filter and its answer's use.
#[derive(Clone, Debug, PartialEq)]
pub enum Purpose {
    Open,
    SaveProject,
    /// Export the shown motion.
    Export(crate::io::ExportFormat),
}

impl Purpose {
    fn title(&self) -> &'static str {
        match self {
            Purpose::Open => "Open BVH / glTF / FBX / project",
            Purpose::SaveProject => "Save project",
            Purpose::Export(f) => f.label(),
        }
    }

    fn extensions(&self) -> &'static [&'static str] {
        match self {
            Purpose::Open => &["bvh", "glb", "gltf", "fbx", "json"],
            Purpose::SaveProject => &["json"],
            Purpose::Export(crate::io::ExportFormat::Glb) => &["glb"],
            Purpose::Export(crate::io::ExportFormat::Bvh) => &["bvh"],
        }
    }

    /// The file types the studio's dialog lists, by name (the first is the
    /// default; `"project"` stands for our `.json` projects).
    pub fn types(&self) -> &'static [(&'static str, &'static [&'static str])] {
        match self {
            Purpose::Open => &[
                ("Motions and projects", &["bvh", "glb", "gltf", "fbx", "project"]),
                ("BVH (.bvh)", &["bvh"]),
                ("glTF (.glb, .gltf)", &["glb", "gltf"]),
                ("FBX (.fbx)", &["fbx"]),
                ("Projects (.json)", &["project"]),
            ],
            Purpose::SaveProject => &[("Projects (.json)", &["project"])],
            Purpose::Export(crate::io::ExportFormat::Glb) => &[("glTF (.glb)", &["glb"])],
            Purpose::Export(crate::io::ExportFormat::Bvh) => &[("BVH (.bvh)", &["bvh"])],
        }
    }

    fn default_name(&self) -> String {
        match self {
            Purpose::Open => String::new(),
            Purpose::SaveProject => "project.nemf.json".into(),
            Purpose::Export(f) => format!("motion.{}", f.extension()),
        }
    }

    pub fn saves(&self) -> bool {
        !matches!(self, Purpose::Open)
    }
}

/// The system dialog's answer.
pub enum Picked {
    Path(PathBuf),
    Cancelled,
    /// No system dialog could open.
    Unavailable,
}

/// Asks the system dialog (rfd).
pub fn pick_native(purpose: &Purpose) -> Picked {
    let t0 = Instant::now();
    let d = rfd::FileDialog::new().set_title(purpose.title()).add_filter(purpose.title(), purpose.extensions());
    let answer = if purpose.saves() { d.set_file_name(purpose.default_name()).save_file() } else { d.pick_file() };
    match answer {
        Some(p) => Picked::Path(p),
        None if t0.elapsed() < NO_DIALOG => Picked::Unavailable,
        None => Picked::Cancelled,
    }
}

/// The studio's own dialog: a folder listing and a path field, modal (the
/// editor behind it takes no clicks or keys), of a fixed size, listing the
/// folders and the files of the chosen type; typing a name narrows the
/// listing, typing a folder (or Enter on one) goes there.
pub struct PathDialog {
    pub purpose: Purpose,
    dir: PathBuf,
    /// The path being typed (absolute, or relative to `dir`).
    pub text: String,
    /// Why this dialog and not the system one, shown at the top.
    pub note: Option<String>,
    /// Which of the purpose's file types ([`Purpose::types`]) is listed.
    pub kind: usize,
    /// `dir`'s entries, read when the folder or the type changes.
    listing: Vec<Entry>,
    /// The text as the dialog itself last set it: until the user types, a
    /// save's default name does not narrow the listing.
    set_text: String,
    focused: bool,
    /// Why the last Enter or Open did not close the dialog (a path that is not there).
    problem: Option<String>,
}

/// One line of the listing.
#[derive(Clone, Debug)]
struct Entry {
    name: String,
    path: PathBuf,
    is_dir: bool,
}

/// What the user did with the dialog this frame.
#[derive(Debug, PartialEq)]
pub enum Answer {
    Open,
    Chosen(PathBuf),
    Cancelled,
}

/// Whether a file can be created in `dir` (tried, not guessed from modes).
pub fn writable(dir: &Path) -> bool {
    let probe = dir.join(format!(".nemf-write-check-{}", std::process::id()));
    match std::fs::OpenOptions::new().write(true).create_new(true).open(&probe) {
        Ok(_) => {
            let _ = std::fs::remove_file(&probe);
            true
        }
        Err(_) => false,
    }
}

/// A `.json` file that is one of our projects (the data sets' label
/// sidecars are JSON too): named `*.nemf.json`, or starting as a project does.
fn is_project_file(path: &Path) -> bool {
    let name = path.file_name().map(|n| n.to_string_lossy().to_ascii_lowercase()).unwrap_or_default();
    if name.ends_with(".nemf.json") {
        return true;
    }
    if !name.ends_with(".json") {
        return false;
    }
    let mut head = [0u8; 64];
    let n = std::fs::File::open(path).and_then(|mut f| std::io::Read::read(&mut f, &mut head)).unwrap_or(0);
    let text: String = String::from_utf8_lossy(&head[..n]).chars().filter(|c| !c.is_whitespace()).collect();
    text.starts_with("{\"version\":")
}

/// Whether `path` is a file of the type `exts` (extensions without the dot;
/// `"project"` for our projects).
fn of_type(path: &Path, exts: &[&str]) -> bool {
    let ext = path.extension().map(|x| x.to_string_lossy().to_ascii_lowercase()).unwrap_or_default();
    exts.iter().any(|e| if *e == "project" { ext == "json" && is_project_file(path) } else { *e == ext })
}

impl PathDialog {
    pub fn new(purpose: Purpose, start: &Path, note: Option<String>) -> PathDialog {
        let dir = if start.is_dir() {
            start.to_path_buf()
        } else {
            start.parent().filter(|p| !p.as_os_str().is_empty()).map(Path::to_path_buf).unwrap_or_else(|| PathBuf::from("."))
        };
        let text = dir.join(purpose.default_name()).display().to_string();
        let mut d = PathDialog { purpose, dir, set_text: text.clone(), text, note, kind: 0, listing: Vec::new(), focused: false, problem: None };
        d.reload();
        d
    }

    /// The folder listed.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The path the field names (relative paths are taken in the folder shown).
    fn chosen(&self) -> PathBuf {
        let p = PathBuf::from(self.text.trim());
        if p.is_absolute() { p } else { self.dir.join(p) }
    }

    /// Reads the folder: folders first, then files of the chosen type, by name.
    fn reload(&mut self) {
        let exts = self.purpose.types()[self.kind.min(self.purpose.types().len() - 1)].1;
        let mut out: Vec<Entry> = std::fs::read_dir(&self.dir)
            .map(|rd| {
                rd.flatten()
                    .filter_map(|e| {
                        let path = e.path();
                        let is_dir = path.is_dir();
                        let name = e.file_name().to_string_lossy().into_owned();
                        (!name.starts_with('.') && (is_dir || of_type(&path, exts))).then_some(Entry { name, path, is_dir })
                    })
                    .collect()
            })
            .unwrap_or_default();
        out.sort_by(|a, b| b.is_dir.cmp(&a.is_dir).then_with(|| a.name.to_lowercase().cmp(&b.name.to_lowercase())));
        self.listing = out;
    }

    /// Lists `dir` with `name` in the field (a save keeps its file name).
    fn go_to(&mut self, dir: PathBuf) {
        let name = if self.purpose.saves() {
            Path::new(self.text.trim()).file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default()
        } else {
            String::new()
        };
        let mut text = dir.join(name).display().to_string();
        if !self.purpose.saves() && !text.ends_with(std::path::MAIN_SEPARATOR) {
            text.push(std::path::MAIN_SEPARATOR);
        }
        self.dir = dir;
        self.text = text.clone();
        self.set_text = text;
        self.reload();
    }

    /// What the typed name narrows the listing to (empty: everything).
    fn typed_name(&self) -> String {
        if self.text == self.set_text && self.purpose.saves() {
            return String::new();
        }
        let t = self.text.trim();
        if t.ends_with('/') || t.ends_with(std::path::MAIN_SEPARATOR) {
            return String::new();
        }
        let p = self.chosen();
        match (p.parent(), p.file_name()) {
            (Some(parent), Some(n)) if parent == self.dir => n.to_string_lossy().to_lowercase(),
            _ => String::new(),
        }
    }

    /// The entries shown: those whose name holds the typed name, those
    /// starting with it first.
    fn shown(&self) -> Vec<&Entry> {
        let typed = self.typed_name();
        let mut v: Vec<&Entry> = self.listing.iter().filter(|e| e.name.to_lowercase().contains(&typed)).collect();
        v.sort_by_key(|e| !e.name.to_lowercase().starts_with(&typed));
        v
    }

    /// The field changed: a typed folder is listed at once.
    fn follow_text(&mut self) {
        let t = self.text.trim().to_string();
        let p = self.chosen();
        let folder = if t.ends_with('/') || t.ends_with(std::path::MAIN_SEPARATOR) { Some(p.clone()) } else { p.parent().map(Path::to_path_buf) };
        if let Some(f) = folder
            && f != self.dir
            && f.is_dir()
        {
            self.dir = f;
            self.reload();
        }
    }

    /// Enter in the field or the button: a folder is opened, a name that
    /// narrows an Open to one file picks it, else the path is the answer.
    fn confirm(&mut self) -> Answer {
        let p = self.chosen();
        if p.is_dir() {
            self.go_to(p);
            return Answer::Open;
        }
        if !self.purpose.saves() && !p.exists() {
            let files: Vec<&Entry> = self.shown().into_iter().filter(|e| !e.is_dir).collect();
            if let [only] = files.as_slice() {
                return Answer::Chosen(only.path.clone());
            }
            // Nothing there to open: say so here, and stay.
            self.problem = Some(format!("no file or folder '{}'", p.display()));
            return Answer::Open;
        }
        self.problem = None;
        Answer::Chosen(p)
    }

    pub fn show(&mut self, ctx: &egui::Context) -> Answer {
        let mut answer = Answer::Open;
        let modal = egui::Modal::new(egui::Id::unique("studio-file-dialog")).show(ctx, |ui| {
            ui.set_width(560.0);
            ui.heading(self.purpose.title());
            if let Some(n) = &self.note {
                ui.colored_label(egui::Color32::from_rgb(230, 190, 90), n);
            }
            if let Some(p) = &self.problem {
                ui.colored_label(egui::Color32::LIGHT_RED, p);
            }
            ui.horizontal(|ui| {
                ui.label("Folder:");
                ui.add(egui::Label::new(self.dir.display().to_string()).truncate());
            });
            let types = self.purpose.types();
            if types.len() > 1 {
                let before = self.kind;
                egui::ComboBox::from_label("Files of type").selected_text(types[self.kind].0).show_ui(ui, |ui| {
                    for (i, (label, _)) in types.iter().enumerate() {
                        ui.selectable_value(&mut self.kind, i, *label);
                    }
                });
                if self.kind != before {
                    self.reload();
                }
            }
            let mut go_to = None;
            let mut picked = None;
            egui::ScrollArea::vertical().auto_shrink([false, false]).max_height(260.0).show(ui, |ui| {
                if let Some(parent) = self.dir.parent()
                    && ui.selectable_label(false, "..").clicked()
                {
                    go_to = Some(parent.to_path_buf());
                }
                let shown: Vec<Entry> = self.shown().into_iter().cloned().collect();
                if shown.is_empty() {
                    ui.weak(if self.listing.is_empty() { "(no folders or files of this type here)" } else { "(nothing here starts with or holds that name)" });
                }
                for e in shown {
                    let label = if e.is_dir { format!("{}/", e.name) } else { e.name.clone() };
                    let r = ui.selectable_label(false, label);
                    if r.double_clicked() && !e.is_dir {
                        picked = Some(e.path);
                    } else if r.clicked() {
                        if e.is_dir {
                            go_to = Some(e.path);
                        } else {
                            self.text = e.path.display().to_string();
                        }
                    }
                }
            });
            if let Some(d) = go_to {
                self.go_to(d);
            }
            let field = ui.horizontal(|ui| {
                let l = ui.label("Path");
                ui.add(egui::TextEdit::singleline(&mut self.text).desired_width(480.0)).labelled_by(l.id)
            });
            if !self.focused {
                field.inner.request_focus();
                self.focused = true;
            }
            if field.inner.changed() {
                self.follow_text();
            }
            // Enter confirms from the field, or when nothing else has the keyboard.
            let nothing_focused = ui.ctx().memory(|m| m.focused().is_none());
            let enter = (field.inner.lost_focus() || field.inner.has_focus() || nothing_focused) && ui.input(|i| i.key_pressed(egui::Key::Enter));
            ui.horizontal(|ui| {
                let ok = if self.purpose.saves() { "Save here" } else { "Open this file" };
                if ui.button(ok).clicked() || enter {
                    answer = self.confirm();
                    if answer == Answer::Open {
                        field.inner.request_focus();
                    }
                }
                if ui.button("Cancel").clicked() {
                    answer = Answer::Cancelled;
                }
            });
            if let Some(p) = picked {
                answer = Answer::Chosen(p);
            }
        });
        // Escape cancels; a click beside the dialog does nothing (no typed path is lost).
        if modal.is_top_modal && ctx.input(|i| i.key_pressed(egui::Key::Escape)) {
            answer = Answer::Cancelled;
        }
        answer
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn relative_paths_are_taken_in_the_folder_shown() {
        let dir = tempfile::tempdir().unwrap();
        let mut d = PathDialog::new(Purpose::SaveProject, dir.path(), None);
        assert_eq!(d.chosen(), dir.path().join("project.nemf.json"));
        d.text = "shots/a.nemf.json".into();
        assert_eq!(d.chosen(), dir.path().join("shots/a.nemf.json"));
        d.text = "/tmp/b.nemf.json".into();
        assert_eq!(d.chosen(), PathBuf::from("/tmp/b.nemf.json"));
    }

    fn names(d: &PathDialog) -> Vec<String> {
        d.shown().into_iter().map(|e| e.name.clone()).collect()
    }

    #[test]
    fn the_listing_shows_folders_and_files_of_the_chosen_type_only() {
        let dir = tempfile::tempdir().unwrap();
        for f in ["walk.bvh", "notes.txt", "scene.glb", ".hidden.bvh", "take.nemf.json"] {
            std::fs::write(dir.path().join(f), "x").unwrap();
        }
        // A data set's label sidecar is JSON but not a project; an older project is.
        std::fs::write(dir.path().join("walk.json"), r#"{"content": 3, "style": 1}"#).unwrap();
        std::fs::write(dir.path().join("old.json"), "{\n  \"version\": 3, \"clips\": []}").unwrap();
        std::fs::create_dir(dir.path().join("takes")).unwrap();
        let mut d = PathDialog::new(Purpose::Open, dir.path(), None);
        assert_eq!(names(&d), ["takes", "old.json", "scene.glb", "take.nemf.json", "walk.bvh"]);
        d.kind = 1;
        d.reload();
        assert_eq!(names(&d), ["takes", "walk.bvh"]);
        let d = PathDialog::new(Purpose::Export(crate::io::ExportFormat::Bvh), dir.path(), None);
        assert_eq!(names(&d), ["takes", "walk.bvh"]);
        let d = PathDialog::new(Purpose::SaveProject, dir.path(), None);
        assert_eq!(names(&d), ["takes", "old.json", "take.nemf.json"]);
    }

    #[test]
    fn typing_narrows_the_listing_and_enter_opens_folders_or_the_one_match() {
        let dir = tempfile::tempdir().unwrap();
        for f in ["walk_a.bvh", "walk_b.bvh", "run.bvh", "sidewalk.bvh"] {
            std::fs::write(dir.path().join(f), "x").unwrap();
        }
        std::fs::create_dir_all(dir.path().join("takes/day2")).unwrap();
        std::fs::write(dir.path().join("takes/day2/jump.bvh"), "x").unwrap();
        let mut d = PathDialog::new(Purpose::Open, dir.path(), None);
        d.text = "WALK".into();
        assert_eq!(names(&d), ["walk_a.bvh", "walk_b.bvh", "sidewalk.bvh"], "prefix matches first, any case");
        d.text = "ru".into();
        assert_eq!(d.confirm(), Answer::Chosen(dir.path().join("run.bvh")), "one match: Enter opens it");
        // Enter on a folder lists it instead of trying to open it.
        d.text = "takes".into();
        assert_eq!(d.confirm(), Answer::Open);
        assert_eq!(d.dir(), dir.path().join("takes"));
        assert_eq!(names(&d), ["day2"]);
        // A folder typed with its separator is listed as it is typed.
        d.text = format!("{}/", dir.path().join("takes/day2").display());
        d.follow_text();
        assert_eq!(d.dir(), dir.path().join("takes/day2"));
        assert_eq!(names(&d), ["jump.bvh"]);
        // A save's own default name does not hide the folder's files.
        let d = PathDialog::new(Purpose::Export(crate::io::ExportFormat::Bvh), dir.path(), None);
        assert_eq!(names(&d).len(), 5);
    }

    #[test]
    fn a_folder_that_cannot_be_written_is_told_apart() {
        let dir = tempfile::tempdir().unwrap();
        assert!(writable(dir.path()));
        assert!(!writable(&dir.path().join("missing")));
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0, "the check leaves nothing behind");
    }
}
