//! Windows over the studio: a problem message, the crash-recovery offer and
//! the shortcut help. They return actions; nothing is changed here.

use super::AppAction;

pub(super) fn show(ctx: &egui::Context, error: Option<&str>, restore_pending: bool, asking_quit: bool, show_help: &mut bool) -> Vec<AppAction> {
    let mut out = Vec::new();
    if asking_quit {
        egui::Window::new("Unsaved changes").collapsible(false).resizable(false).anchor(egui::Align2::CENTER_CENTER, [0.0, 0.0]).show(ctx, |ui| {
            ui.label("The project has changes that are not saved. Save them before quitting?");
            ui.horizontal(|ui| {
                if ui.button("Save").clicked() {
                    out.push(AppAction::QuitSave);
                }
                if ui.button("Discard").clicked() {
                    out.push(AppAction::QuitDiscard);
                }
                if ui.button("Cancel").clicked() {
                    out.push(AppAction::QuitCancel);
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
