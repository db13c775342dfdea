//! The keyboard: every shortcut of the studio read from one frame's input
//! and turned into actions (nothing is applied here).

use egui::{Key, KeyboardShortcut, Modifiers};

use super::AppAction;
use crate::app::timeline::{Timeline, TimelineAction};
use crate::app::viewport::Tool;

/// The actions this frame's keys ask for, in the order they apply. None
/// while a text field has the keyboard.
pub(super) fn read(ctx: &egui::Context, timeline: &Timeline) -> Vec<AppAction> {
    if ctx.egui_wants_keyboard_input() {
        return Vec::new();
    }
    let mut out = Vec::new();
    let (undo, redo, save, open, quit, new) = ctx.input_mut(|i| {
        let redo = i.consume_shortcut(&KeyboardShortcut::new(Modifiers::COMMAND | Modifiers::SHIFT, Key::Z))
            || i.consume_shortcut(&KeyboardShortcut::new(Modifiers::COMMAND, Key::Y));
        let undo = i.consume_shortcut(&KeyboardShortcut::new(Modifiers::COMMAND, Key::Z));
        let save = i.consume_shortcut(&KeyboardShortcut::new(Modifiers::COMMAND, Key::S));
        let open = i.consume_shortcut(&KeyboardShortcut::new(Modifiers::COMMAND, Key::O));
        let quit = i.consume_shortcut(&KeyboardShortcut::new(Modifiers::COMMAND, Key::Q));
        let new = i.consume_shortcut(&KeyboardShortcut::new(Modifiers::COMMAND, Key::N));
        (undo, redo, save, open, quit, new)
    });
    if new {
        out.push(AppAction::New);
    }
    if quit {
        out.push(AppAction::Quit);
    }
    if redo {
        out.push(AppAction::Redo);
    } else if undo {
        out.push(AppAction::Undo);
    }
    ctx.input(|i| {
        let plain = !i.modifiers.command && !i.modifiers.alt;
        let mut timeline_action = |a| out.push(AppAction::Timeline(a));
        if plain && i.key_pressed(Key::Space) {
            timeline_action(TimelineAction::TogglePlay);
        }
        // Held or fast-repeated arrows step once per press, even within one frame.
        let (back, fwd) = (i.num_presses(Key::ArrowLeft) as i64, i.num_presses(Key::ArrowRight) as i64);
        if plain && fwd != back {
            timeline_action(TimelineAction::Step(fwd - back));
        }
        if i.key_pressed(Key::Home) {
            timeline_action(TimelineAction::Seek(0));
        }
        if i.key_pressed(Key::End) {
            timeline_action(TimelineAction::Seek(usize::MAX));
        }
        if plain && !i.modifiers.shift && i.key_pressed(Key::I) {
            timeline_action(TimelineAction::InsertKey);
        }
        if plain && (i.key_pressed(Key::X) || i.key_pressed(Key::Delete)) {
            timeline_action(TimelineAction::DeleteKeys(timeline.selected.iter().copied().collect()));
        }
        // Shift+I keys the selected joint's body part only.
        if plain && i.modifiers.shift && i.key_pressed(Key::I) {
            out.push(AppAction::InsertPartKey);
        }
        if plain && i.key_pressed(Key::P) {
            out.push(AppAction::PinHere);
        }
        if plain && i.key_pressed(Key::G) {
            out.push(AppAction::SetTool(Tool::Grab));
        }
        if plain && i.key_pressed(Key::R) {
            out.push(AppAction::SetTool(Tool::Rotate));
        }
        if i.key_pressed(Key::F1) || i.events.iter().any(|e| matches!(e, egui::Event::Text(t) if t == "?")) {
            out.push(AppAction::ToggleHelp);
        }
        if plain && i.key_pressed(Key::F) {
            out.push(AppAction::FrameSelected);
        }
        if plain && i.key_pressed(Key::A) {
            out.push(AppAction::FrameAll);
        }
        // Blender's numpad views, on the number row.
        for (k, v) in
            [(Key::Num1, crate::render::StandardView::Front), (Key::Num3, crate::render::StandardView::Side), (Key::Num7, crate::render::StandardView::Top)]
        {
            if plain && i.key_pressed(k) {
                out.push(AppAction::LookFrom(v));
            }
        }
        if save {
            out.push(AppAction::Save);
        }
        if open {
            out.push(AppAction::Open);
        }
        if i.events.iter().any(|e| matches!(e, egui::Event::Copy)) || i.modifiers.command && i.key_pressed(Key::C) {
            out.push(AppAction::CopyPose);
        }
        if i.events.iter().any(|e| matches!(e, egui::Event::Paste(_))) || i.modifiers.command && i.key_pressed(Key::V) {
            out.push(AppAction::PastePose);
        }
    });
    out
}
