//! Windows over the studio: a problem message, the crash-recovery offer and
//! the shortcut help. They return actions; nothing is changed here.

use super::AppAction;

/// What the "unsaved changes" question is asked before.
pub(super) enum Unsaved {
    Quit,
    /// New, or opening a project (what, in words).
    Replace(String),
}

pub(super) fn show(ctx: &egui::Context, error: Option<&str>, restore_pending: bool, unsaved: Option<Unsaved>, show_help: &mut bool) -> Vec<AppAction> {
    let mut out = Vec::new();
    if let Some(u) = unsaved {
        let (before, [save, discard, cancel]) = match u {
            Unsaved::Quit => ("quitting".to_string(), [AppAction::QuitSave, AppAction::QuitDiscard, AppAction::QuitCancel]),
            Unsaved::Replace(what) => (what, [AppAction::ReplaceSave, AppAction::ReplaceDiscard, AppAction::ReplaceCancel]),
        };
        egui::Window::new("Unsaved changes").collapsible(false).resizable(false).anchor(egui::Align2::CENTER_CENTER, [0.0, 0.0]).show(ctx, |ui| {
            ui.label(format!("The project has changes that are not saved. Save them before {before}?"));
            ui.horizontal(|ui| {
                if ui.button("Save").clicked() {
                    out.push(save);
                }
                if ui.button("Discard").clicked() {
                    out.push(discard);
                }
                if ui.button("Cancel").clicked() {
                    out.push(cancel);
                }
            });
        });
    }
    if let Some(e) = error {
        egui::Window::new("Problem").collapsible(false).resizable(false).anchor(egui::Align2::CENTER_TOP, [0.0, 40.0]).show(ctx, |ui| {
            ui.colored_label(egui::Color32::LIGHT_RED, e);
            ui.label("Your work is unchanged.");
            if ui.button("OK").clicked() {
                out.push(AppAction::DismissError);
            }
        });
    }
    if restore_pending {
        egui::Window::new("Restore unsaved work?").collapsible(false).resizable(false).anchor(egui::Align2::CENTER_CENTER, [0.0, 0.0]).show(ctx, |ui| {
            ui.label("The last session ended without closing normally. Its autosaved state can be restored.");
            ui.horizontal(|ui| {
                if ui.button("Restore").clicked() {
                    out.push(AppAction::RestoreRecovery);
                }
                if ui.button("Discard").clicked() {
                    out.push(AppAction::DiscardRecovery);
                }
            });
        });
    }
    if *show_help {
        egui::Window::new("Shortcuts").open(show_help).collapsible(false).show(ctx, crate::app::help::help_ui);
    }
    out
}
