//! The shortcut overlay (? or F1): every key the studio answers to.

/// Draws the shortcut table.
pub fn help_ui(ui: &mut egui::Ui) {
    egui::Grid::new("shortcuts").striped(true).show(ui, |ui| {
        for (k, what) in [
            ("Space", "play / pause"),
            ("Left / Right arrow", "previous / next frame"),
            ("Home / End", "first / last frame"),
            ("I", "insert a key at the playhead"),
            ("Shift+I", "key the selected joint's body part only"),
            ("P", "pin the selected hand or foot where it is, over the selected keys"),
            ("X / Delete", "delete selected keys"),
            ("Shift+click, drag box", "select several keys"),
            ("Ctrl+C / Ctrl+V", "copy / paste the pose"),
            ("G / R", "grab (IK) / rotate tool for the selected joint"),
            ("MMB or Alt+LMB", "orbit"),
            ("Shift+MMB, RMB", "pan"),
            ("Wheel", "zoom"),
            ("F", "frame selected joint (or the whole motion)"),
            ("A", "frame the whole motion"),
            ("1 / 3 / 7", "view from the front / side / top"),
            ("Ctrl+Z / Ctrl+Shift+Z, Ctrl+Y", "undo / redo"),
            ("Ctrl+O / Ctrl+S", "open / save project"),
            ("Ctrl+N", "new project (asks when changes are unsaved)"),
            ("Ctrl+Q", "quit (asks when changes are unsaved)"),
            ("? / F1", "this help"),
        ] {
            ui.monospace(k);
            ui.label(what);
            ui.end_row();
        }
    });
}
