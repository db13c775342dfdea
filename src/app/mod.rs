//! The studio UI (egui_demo_lib style: one struct per panel with
//! `ui(&mut self, ui)`, document state apart from drawing). Panels report
//! actions; [`studio::StudioApp`] applies them and talks to the worker.

pub mod autosave;
pub mod document;
pub mod file_dialog;
pub mod frame_clock;
pub mod help;
pub mod history;
pub mod holds;
pub mod latent;
pub mod monitor;
pub mod parts;
pub mod project;
pub mod rig_panel;
pub mod studio;
pub mod timeline;
pub mod trajectory;
pub mod viewport;

use std::path::PathBuf;

pub use studio::{StudioApp, StudioOptions};

#[derive(Debug, thiserror::Error)]
pub enum StudioError {
    #[error("could not open the studio window: {0} (no display? `nemf render` draws without one)")]
    Window(String),
}

/// Opens the studio window (blocks until it closes).
pub fn run_studio(file: Option<PathBuf>) -> Result<(), StudioError> {
    let options = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default().with_title("NeMF Studio").with_inner_size([1440.0, 900.0]).with_drag_and_drop(true),
        renderer: eframe::Renderer::Wgpu,
        ..Default::default()
    };
    let opts = StudioOptions { file, ..StudioOptions::default() };
    eframe::run_native("NeMF Studio", options, Box::new(move |cc| Ok(Box::new(StudioApp::new(cc, opts))))).map_err(|e| StudioError::Window(e.to_string()))
}
