//! The "Rig" tab: how the active clip's joints map onto the prior's roles
//! (a preset, or the hierarchy matcher), with a menu per role to change it.
//! The change is an action; the studio checks the map, stores it with the
//! clip (and the project) and solves again.

use crate::app::document::Clip;
use crate::rig::{JointMap, MapFile, Role};

/// What the rig tab asks the studio to do.
#[derive(Clone, Debug, PartialEq)]
pub enum RigAction {
    /// Replace the clip's joint map (None: back to the detected roles).
    SetMap(Option<MapFile>),
    /// Put the clip's motion onto the skeleton of the project's clip with
    /// this index (the user's character, e.g. a Mixamo glTF in T-pose).
    Onto(usize),
    /// A new result: the clip mirrored left for right on its own skeleton.
    Mirror,
}

#[derive(Default)]
pub struct RigPanel {
    /// The clip chosen to put this motion onto.
    onto: Option<usize>,
}

impl RigPanel {
    /// `others`: the project's other clips (index, name), targets for
    /// putting this clip's motion onto their skeleton.
    pub fn ui(&mut self, ui: &mut egui::Ui, clip: Option<&Clip>, others: &[(usize, String)]) -> Vec<RigAction> {
        let mut out = Vec::new();
        let Some(clip) = clip else {
            ui.label("Open a clip to see its joint map.");
            return out;
        };
        let skel = &clip.motion.skeleton;
        let (map, problem) = match JointMap::resolve(skel, clip.map.as_ref()) {
            Ok(m) => (m, None),
            Err(e) => (JointMap::detect(skel), Some(e.to_string())),
        };
        let how = match (&clip.map, &map.preset) {
            (Some(_), _) => "your own map".to_string(),
            (None, Some(p)) => format!("preset: {p}"),
            (None, None) => "matched by hierarchy".to_string(),
        };
        ui.label(format!("{} joints · {} · {} of {} roles", skel.len(), how, map.roles.len(), Role::ALL.len()));
        if map.preset.as_deref() == Some("bandai") && skel.len() == 22 {
            ui.label("This clip is on the prior's own skeleton: it is used as it is.");
        } else {
            ui.label("Solved on the prior's skeleton and brought back onto this rig; joints without a role keep their own motion.");
        }
        if let Some(p) = problem {
            ui.colored_label(ui.visuals().error_fg_color, p);
        }
        if clip.map.is_some() && ui.button("Use the detected roles").clicked() {
            out.push(RigAction::SetMap(None));
        }
        if ui
            .button("Mirror left/right")
            .on_hover_text("A new result: this clip with its left and right swapped (a turn to the left becomes one to the right), on its own skeleton")
            .clicked()
        {
            out.push(RigAction::Mirror);
        }
        if !others.is_empty() {
            ui.horizontal(|ui| {
                ui.label("Put this motion onto");
                let shown = others.iter().find(|(i, _)| Some(*i) == self.onto).or(others.first());
                let mut pick = shown.map(|(i, _)| *i);
                egui::ComboBox::from_id_salt("rig-onto").selected_text(shown.map_or("", |(_, n)| n.as_str())).width(140.0).show_ui(ui, |ui| {
                    for (i, n) in others {
                        ui.selectable_value(&mut pick, Some(*i), n);
                    }
                });
                self.onto = pick;
                if let Some(i) = pick
                    && ui
                        .button("Retarget")
                        .on_hover_text(
                            "A new result on that clip's skeleton (your character); export it as glTF to get that character's file back with the motion",
                        )
                        .clicked()
                {
                    out.push(RigAction::Onto(i));
                }
            });
        }
        egui::ScrollArea::vertical().show(ui, |ui| {
            egui::Grid::new("rig-roles").striped(true).show(ui, |ui| {
                for role in Role::ALL {
                    ui.label(role.describe());
                    let current = map.roles.get(&role).map(|&j| skel.joints[j].name.clone());
                    let mut chosen = current.clone();
                    egui::ComboBox::from_id_salt(("role", role.name())).selected_text(current.as_deref().unwrap_or("(none)")).width(160.0).show_ui(ui, |ui| {
                        ui.selectable_value(&mut chosen, None, "(none)");
                        for j in &skel.joints {
                            ui.selectable_value(&mut chosen, Some(j.name.clone()), &j.name);
                        }
                    });
                    if chosen != current {
                        let mut file = clip.map.clone().unwrap_or_default();
                        file.roles.insert(role.name().to_string(), chosen);
                        out.push(RigAction::SetMap(Some(file)));
                    }
                    ui.end_row();
                }
            });
        });
        out
    }
}
