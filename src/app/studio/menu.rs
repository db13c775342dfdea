//! The window's chrome: the menu bar (returns actions) and the status bar.

use std::path::PathBuf;

use super::{AppAction, StudioApp};
use crate::app::document::Document;
use crate::app::monitor::JobMonitor;
use crate::app::viewport::Tool;

/// What the menu shows.
pub(super) struct MenuState<'a> {
    pub recent: &'a [PathBuf],
    pub can_undo: bool,
    pub can_redo: bool,
    pub iterations: usize,
    pub alternatives: usize,
    pub foot_cleanup: bool,
    pub learned_start: bool,
    pub key_tolerance_cm: f32,
    pub ghosts: crate::app::document::Ghosts,
    pub has_clip: bool,
    pub follow: bool,
    pub show: crate::render::figure::Show,
    pub tool: Tool,
}

impl StudioApp {
    pub(super) fn menu_state(&self) -> MenuState<'_> {
        MenuState {
            recent: &self.files.recent,
            can_undo: self.history.can_undo(),
            can_redo: self.history.can_redo(),
            iterations: self.doc.settings.iterations,
            alternatives: self.doc.settings.alternatives,
            foot_cleanup: self.doc.settings.foot_cleanup,
            learned_start: self.doc.settings.learned_start,
            key_tolerance_cm: self.doc.settings.key_tolerance_cm,
            ghosts: self.doc.settings.ghosts,
            has_clip: self.doc.active_clip().is_some(),
            follow: self.viewport.follow,
            show: self.viewport.show,
            tool: self.viewport.tool,
        }
    }
}

pub(super) fn menu_bar(ui: &mut egui::Ui, s: &MenuState<'_>) -> Vec<AppAction> {
    let mut out = Vec::new();
    egui::MenuBar::new().ui(ui, |ui| {
        ui.menu_button("File", |ui| file_menu(ui, s, &mut out));
        ui.menu_button("Edit", |ui| edit_menu(ui, s, &mut out));
        ui.menu_button("View", |ui| {
            use crate::render::figure::Show;
            let mut show = s.show;
            let a =
                ui.radio_value(&mut show, Show::Mesh, "Mesh").on_hover_text("the character's skinned body (a generated one for rigs without a mesh)").changed();
            let b = ui.radio_value(&mut show, Show::Bones, "Bones").changed();
            let c = ui.radio_value(&mut show, Show::Both, "Both").on_hover_text("the bones drawn over the body").changed();
            if a || b || c {
                out.push(AppAction::SetShow(show));
            }
            ui.separator();
            let mut follow = s.follow;
            if ui.checkbox(&mut follow, "Follow character").changed() {
                out.push(AppAction::SetFollow(follow));
            }
            if ui.button("Frame selected (F)").clicked() {
                out.push(AppAction::FrameSelected);
            }
            if ui.button("Frame all (A)").clicked() {
                out.push(AppAction::FrameAll);
            }
            {
                use crate::render::StandardView;
                for (label, v) in [("Front (1)", StandardView::Front), ("Side (3)", StandardView::Side), ("Top (7)", StandardView::Top)] {
                    if ui.button(label).clicked() {
                        out.push(AppAction::LookFrom(v));
                    }
                }
            }
            ui.menu_button("Key ghosts", |ui| {
                use crate::app::document::Ghosts;
                let mut g = s.ghosts;
                let a = ui.radio_value(&mut g, Ghosts::All, "All keys").changed();
                let b = ui.radio_value(&mut g, Ghosts::Selected, "Selected keys").changed();
                let c = ui.radio_value(&mut g, Ghosts::None, "None").changed();
                if a || b || c {
                    out.push(AppAction::SetGhosts(g));
                }
            });
            let mut tool = s.tool;
            let grab = ui.radio_value(&mut tool, Tool::Grab, "Grab / IK tool (G)").changed();
            let rotate = ui.radio_value(&mut tool, Tool::Rotate, "Rotate tool (R)").changed();
            if grab || rotate {
                out.push(AppAction::SetTool(tool));
            }
        });
        if ui.button("Help (?)").clicked() {
            out.push(AppAction::ToggleHelp);
        }
    });
    out
}

fn file_menu(ui: &mut egui::Ui, s: &MenuState<'_>, out: &mut Vec<AppAction>) {
    // Each entry closes the menu before its dialog opens.
    let mut item = |ui: &mut egui::Ui, label: &str, a: AppAction| {
        if ui.button(label).clicked() {
            ui.close();
            out.push(a);
        }
    };
    item(ui, "New  (Ctrl+N)", AppAction::New);
    item(ui, "Open BVH / glTF / FBX / project…  (Ctrl+O)", AppAction::Open);
    ui.menu_button("Open recent", |ui| {
        if s.recent.is_empty() {
            ui.label("(none)");
        }
        for p in s.recent {
            item(ui, &p.display().to_string(), AppAction::OpenRecent(p.clone()));
        }
    });
    ui.separator();
    item(ui, "Save project  (Ctrl+S)", AppAction::Save);
    item(ui, "Save project as…", AppAction::SaveAs);
    ui.separator();
    for f in [crate::io::ExportFormat::Glb, crate::io::ExportFormat::Bvh] {
        item(ui, &format!("{}…", f.label()), AppAction::Export(f));
    }
    ui.separator();
    item(ui, "Quit  (Ctrl+Q)", AppAction::Quit);
}

fn edit_menu(ui: &mut egui::Ui, s: &MenuState<'_>, out: &mut Vec<AppAction>) {
    if ui.add_enabled(s.can_undo, egui::Button::new("Undo  (Ctrl+Z)")).clicked() {
        out.push(AppAction::Undo);
    }
    if ui.add_enabled(s.can_redo, egui::Button::new("Redo  (Ctrl+Shift+Z)")).clicked() {
        out.push(AppAction::Redo);
    }
    ui.separator();
    if ui.button("Solve in-between now").clicked() {
        out.push(AppAction::SolveNow);
    }
    if ui
        .add_enabled(s.has_clip, egui::Button::new("Reduce to keys"))
        .on_hover_text("Replace the keys by the fewest key frames from which the in-between gives the clip back within the key tolerance")
        .clicked()
    {
        out.push(AppAction::ReduceToKeys);
    }
    if ui
        .add_enabled(s.has_clip, egui::Button::new("Bake poses into the clip"))
        .on_hover_text("Posed keys are a layer over the clip; baking writes them into it (saved and exported as the clip)")
        .clicked()
    {
        out.push(AppAction::BakePoses);
    }
    if ui
        .add_enabled(s.has_clip, egui::Button::new("Pin here  (P)"))
        .on_hover_text("Hold the selected hand or foot where it is now, over the selected keys' frames (else the play range, else 10 frames either side)")
        .clicked()
    {
        out.push(AppAction::PinHere);
    }
    ui.horizontal(|ui| {
        let l = ui.label("Key tolerance (cm)");
        let mut cm = s.key_tolerance_cm;
        if ui.add(egui::DragValue::new(&mut cm).range(0.1..=50.0).speed(0.1)).labelled_by(l.id).changed() {
            out.push(AppAction::SetKeyTolerance(cm));
        }
    });
    let mut learned = s.learned_start;
    if ui
        .checkbox(&mut learned, "Start from the key encoder")
        .on_hover_text("In-betweens start near the answer and polish briefly; off: the full schedule (Iterations) from SLERP")
        .changed()
    {
        out.push(AppAction::SetLearnedStart(learned));
    }
    ui.horizontal(|ui| {
        let l = ui.label("Iterations (full schedule)");
        let mut it = s.iterations;
        if ui.add(egui::DragValue::new(&mut it).range(10..=2000)).labelled_by(l.id).changed() {
            out.push(AppAction::SetIterations(it));
        }
    });
    ui.horizontal(|ui| {
        let l = ui.label("Alternatives");
        let mut k = s.alternatives;
        if ui.add(egui::DragValue::new(&mut k).range(1..=8)).labelled_by(l.id).changed() {
            out.push(AppAction::SetAlternatives(k));
        }
    });
    let mut clean = s.foot_cleanup;
    if ui
        .checkbox(&mut clean, "Detected contacts")
        .on_hover_text(
            "In-betweens hold the contacts detected on the feet (the contact lanes show them): the standing foot stays planted, a sliding one steps.\nContacts you edit in the lanes replace them; off: only those you draw.",
        )
        .changed()
    {
        out.push(AppAction::SetFootCleanup(clean));
    }
}

/// The studio's own lines in the status bar, beside the worker's.
pub(super) struct Status<'a> {
    pub notice: Option<&'a str>,
    /// A file is being opened in the background.
    pub loading: bool,
    /// A standing problem (autosave failing), shown until it is over.
    pub warning: Option<&'a str>,
}

/// What the worker does, the latest notice and error, and the document's size.
pub(super) fn status_bar(ui: &mut egui::Ui, monitor: &JobMonitor, status: &Status, doc: &Document) {
    ui.horizontal(|ui| {
        ui.label(if monitor.busy { "working" } else { "idle" });
        if let Some(p) = monitor.progress {
            ui.add(egui::ProgressBar::new(p).desired_width(120.0).show_percentage());
        }
        ui.label(&monitor.status);
        if let Some(n) = status.notice {
            ui.separator();
            if status.loading {
                ui.spinner();
            }
            ui.label(n);
        }
        if let Some(w) = status.warning {
            ui.separator();
            ui.colored_label(egui::Color32::YELLOW, format!("warning: {w}"));
        }
        if let Some(e) = &monitor.last_error {
            ui.separator();
            ui.colored_label(egui::Color32::LIGHT_RED, e);
        }
        ui.with_layout(egui::Layout::right_to_left(egui::Align::Center), |ui| {
            let (c, k) = (doc.clips.len(), doc.keys.len());
            ui.label(format!("{c} clip{} · {k} key{}", if c == 1 { "" } else { "s" }, if k == 1 { "" } else { "s" }));
        });
    });
}
