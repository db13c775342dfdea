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

    fn default_name(&self) -> String {
        match self {
            Purpose::Open => String::new(),
            Purpose::SaveProject => "project.nemf.json".into(),
            Purpose::Export(f) => format!("motion.{}", f.extension()),
        }
    }

    fn saves(&self) -> bool {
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

/// The studio's own dialog: a folder listing and a path field.
pub struct PathDialog {
    pub purpose: Purpose,
    dir: PathBuf,
    /// The path being typed (absolute, or relative to `dir`).
    pub text: String,
    /// Why this dialog and not the system one, shown at the top.
    pub note: Option<String>,
}

/// What the user did with the dialog this frame.
#[derive(Debug, PartialEq)]
pub enum Answer {
    Open,
    Chosen(PathBuf),
    Cancelled,
}

impl PathDialog {
    pub fn new(purpose: Purpose, start: &Path, note: Option<String>) -> PathDialog {
        let dir = if start.is_dir() { start.to_path_buf() } else { start.parent().map(Path::to_path_buf).unwrap_or_else(|| PathBuf::from(".")) };
        let text = dir.join(purpose.default_name()).display().to_string();
        PathDialog { purpose, dir, text, note }
    }

    /// The path the field names (relative paths are taken in the folder shown).
    fn chosen(&self) -> PathBuf {
        let p = PathBuf::from(self.text.trim());
        if p.is_absolute() { p } else { self.dir.join(p) }
    }

    /// Folders first, then files with a matching extension, sorted by name.
    fn entries(&self) -> Vec<(String, PathBuf, bool)> {
        let exts = self.purpose.extensions();
        let mut out: Vec<(String, PathBuf, bool)> = std::fs::read_dir(&self.dir)
            .map(|rd| {
                rd.flatten()
                    .filter_map(|e| {
                        let p = e.path();
                        let is_dir = p.is_dir();
                        let name = e.file_name().to_string_lossy().into_owned();
                        let ext = p.extension().map(|x| x.to_string_lossy().to_ascii_lowercase()).unwrap_or_default();
                        (!name.starts_with('.') && (is_dir || exts.contains(&ext.as_str()))).then_some((name, p, is_dir))
                    })
                    .collect()
            })
            .unwrap_or_default();
        out.sort_by(|a, b| b.2.cmp(&a.2).then(a.0.cmp(&b.0)));
        out
    }

    pub fn show(&mut self, ctx: &egui::Context) -> Answer {
        let mut answer = Answer::Open;
        let title = self.purpose.title();
        egui::Window::new(title).collapsible(false).resizable(true).default_width(520.0).anchor(egui::Align2::CENTER_CENTER, [0.0, 0.0]).show(ctx, |ui| {
            if let Some(n) = &self.note {
                ui.colored_label(egui::Color32::from_rgb(230, 190, 90), n);
            }
            ui.label(format!("Folder: {}", self.dir.display()));
            let mut go_to = None;
            egui::ScrollArea::vertical().max_height(220.0).show(ui, |ui| {
                if let Some(parent) = self.dir.parent()
                    && ui.selectable_label(false, "..").clicked()
                {
                    go_to = Some(parent.to_path_buf());
                }
                for (name, path, is_dir) in self.entries() {
                    let label = if is_dir { format!("{name}/") } else { name };
                    if ui.selectable_label(false, label).clicked() {
                        if is_dir {
                            go_to = Some(path);
                        } else {
                            self.text = path.display().to_string();
                        }
                    }
                }
            });
            if let Some(d) = go_to {
                let name = Path::new(self.text.trim()).file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
                self.text = d.join(if self.purpose.saves() { name } else { String::new() }).display().to_string();
                self.dir = d;
            }
            let field = ui.horizontal(|ui| {
                let l = ui.label("Path");
                ui.add(egui::TextEdit::singleline(&mut self.text).desired_width(420.0)).labelled_by(l.id)
            });
            let enter = field.inner.lost_focus() && ui.input(|i| i.key_pressed(egui::Key::Enter));
            ui.horizontal(|ui| {
                let ok = if self.purpose.saves() { "Save here" } else { "Open this file" };
                if ui.button(ok).clicked() || enter {
                    answer = Answer::Chosen(self.chosen());
                }
                if ui.button("Cancel").clicked() {
                    answer = Answer::Cancelled;
                }
            });
        });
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

    #[test]
    fn the_listing_shows_folders_and_matching_files_only() {
        let dir = tempfile::tempdir().unwrap();
        for f in ["walk.bvh", "notes.txt", "scene.glb", ".hidden.bvh"] {
            std::fs::write(dir.path().join(f), "x").unwrap();
        }
        std::fs::create_dir(dir.path().join("takes")).unwrap();
        let names: Vec<String> = PathDialog::new(Purpose::Open, dir.path(), None).entries().into_iter().map(|e| e.0).collect();
        assert_eq!(names, ["takes", "scene.glb", "walk.bvh"]);
        let names: Vec<String> = PathDialog::new(Purpose::Export(crate::io::ExportFormat::Bvh), dir.path(), None).entries().into_iter().map(|e| e.0).collect();
        assert_eq!(names, ["takes", "walk.bvh"]);
    }
}
