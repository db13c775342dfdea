//! The one place actions change the studio: menu, shortcut and dialog
//! actions ([`AppAction`]) and the panels' own (timeline, latent, path),
//! each turned into document edits (with undo steps) and worker jobs. The
//! latent panel's and the path canvas's actions are `panel_actions`.

use std::path::PathBuf;

use super::StudioApp;
use super::playback::frame_at_rate;
use crate::app::timeline::TimelineAction;
use crate::app::viewport::Tool;
use crate::edit::inbetween::Key;

/// What the menu bar, the keyboard and the dialogs ask for.
#[derive(Clone, Debug, PartialEq)]
pub enum AppAction {
    Open,
    OpenRecent(PathBuf),
    Save,
    SaveAs,
    /// Export what is shown, as `glb` or `bvh`.
    Export(crate::io::ExportFormat),
    Undo,
    Redo,
    SolveNow,
    SetIterations(usize),
    SetAlternatives(usize),
    SetFootCleanup(bool),
    SetLearnedStart(bool),
    /// Edit → Reduce to keys: the active clip's fewest keys (a worker job).
    ReduceToKeys,
    /// Edit → Bake poses into the clip: the posed keys become the clip's original.
    BakePoses,
    SetKeyTolerance(f32),
    SetGhosts(crate::app::document::Ghosts),
    SetFollow(bool),
    /// View → Mesh / Bones / Both.
    SetShow(crate::render::figure::Show),
    SetTool(Tool),
    FrameSelected,
    ToggleHelp,
    CopyPose,
    PastePose,
    DismissError,
    /// Shift+I: a key of the selected joint's body part at the playhead.
    InsertPartKey,
    /// Edit → Pin here (P): the selected hand or foot held where it is now,
    /// over the selected keys' frames (else the play range, else ±10 frames).
    PinHere,
    /// View → Front / Side / Top (1 / 3 / 7), framing the whole motion.
    LookFrom(crate::render::StandardView),
    /// View → Frame all (A): the whole motion, whatever is selected.
    FrameAll,
    /// File → New (Ctrl+N): an empty document, asking first over unsaved work.
    New,
    /// Ctrl+Q (the window's close button asks the same).
    Quit,
    /// Answers to "unsaved changes": save then quit, quit without saving, stay.
    QuitSave,
    QuitDiscard,
    QuitCancel,
    /// Answers to the question before New or opening a project.
    ReplaceSave,
    ReplaceDiscard,
    ReplaceCancel,
    RestoreRecovery,
    DiscardRecovery,
    Timeline(TimelineAction),
}

impl StudioApp {
    /// A new joint map for the active clip: checked first (a map naming a
    /// missing joint or two roles on one joint changes nothing and says
    /// why), then stored with the clip as an undo step, then solved again.
    pub fn apply_rig(&mut self, a: crate::app::rig_panel::RigAction) {
        let map = match a {
            crate::app::rig_panel::RigAction::SetMap(map) => map,
            crate::app::rig_panel::RigAction::Onto(target) => return self.solve_retarget(target),
            crate::app::rig_panel::RigAction::Mirror => return self.solve_mirror(),
        };
        let Some(clip) = self.doc.active_clip() else { return };
        if let Err(e) = crate::rig::JointMap::resolve(&clip.motion.skeleton, map.as_ref()) {
            self.error = Some(format!("joint map of '{}': {e}", clip.name));
            return;
        }
        let i = self.doc.active;
        self.edit(|doc| doc.clips[i].map = map);
        self.notice = Some("joint map changed".into());
        if self.doc.keys.len() >= 2 {
            self.solve_inbetween();
        }
    }

    pub(super) fn apply_all(&mut self, actions: Vec<AppAction>) {
        for a in actions {
            self.apply(a);
        }
    }

    pub fn apply(&mut self, a: AppAction) {
        match a {
            AppAction::Open => self.choose_file(crate::app::file_dialog::Purpose::Open),
            AppAction::OpenRecent(p) => self.open_path(&p),
            AppAction::Save => self.save(),
            AppAction::SaveAs => self.save_as(),
            AppAction::Export(f) => self.choose_file(crate::app::file_dialog::Purpose::Export(f)),
            AppAction::Undo => self.undo(),
            AppAction::Redo => self.redo(),
            AppAction::SolveNow => self.solve_inbetween(),
            AppAction::SetIterations(n) => self.doc.settings.iterations = n,
            AppAction::SetAlternatives(k) => self.doc.settings.alternatives = k,
            AppAction::SetFootCleanup(on) => self.doc.settings.foot_cleanup = on,
            AppAction::ReduceToKeys => self.solve_reduce(),
            AppAction::BakePoses => {
                self.edit(crate::app::document::Document::bake);
                self.notice = Some("the posed keys are baked into the clip".into());
            }
            AppAction::SetKeyTolerance(cm) => self.doc.settings.key_tolerance_cm = cm,
            AppAction::SetGhosts(g) => self.doc.settings.ghosts = g,
            AppAction::SetLearnedStart(on) => self.doc.settings.learned_start = on,
            AppAction::SetFollow(f) => self.viewport.follow = f,
            AppAction::SetShow(show) => self.viewport.show = show,
            AppAction::SetTool(t) => self.viewport.tool = t,
            AppAction::FrameSelected => self.frame_selected(),
            AppAction::InsertPartKey => self.insert_part_key(),
            AppAction::PinHere => self.pin_here(),
            AppAction::FrameAll => {
                if let Some(m) = self.shown_motion() {
                    self.viewport.frame_motion(&m.fk());
                }
            }
            AppAction::LookFrom(v) => {
                if let Some(m) = self.shown_motion() {
                    self.viewport.look_from(v, &m.fk());
                }
            }
            AppAction::ToggleHelp => self.show_help = !self.show_help,
            AppAction::CopyPose => self.copy_pose(),
            AppAction::PastePose => self.paste_pose(),
            AppAction::DismissError => self.error = None,
            AppAction::New => self.request_replace(super::Replace::New),
            AppAction::Quit => self.request_quit(),
            // As for quitting: a save that goes through goes ahead (`save_project`).
            AppAction::ReplaceSave => self.save(),
            AppAction::ReplaceDiscard => {
                if let Some(r) = self.replace.take() {
                    self.replace_now(r);
                }
            }
            AppAction::ReplaceCancel => self.replace = None,
            // A save that goes through confirms the quit (`save_project`); a
            // cancelled dialog keeps the question open.
            AppAction::QuitSave => self.save(),
            AppAction::QuitDiscard => self.quit = super::Quit::Confirmed,
            AppAction::QuitCancel => self.quit = super::Quit::No,
            AppAction::RestoreRecovery => {
                if let Some(doc) = self.restore_offer.take() {
                    self.history.record(&self.doc);
                    self.doc = doc;
                    self.after_load();
                    self.changed();
                }
                if let Some(f) = self.open_after_recovery.take() {
                    self.open_path(&f);
                }
            }
            AppAction::DiscardRecovery => {
                self.restore_offer = None;
                match self.open_after_recovery.take() {
                    Some(f) => self.open_path(&f),
                    None => self.start_sample(),
                }
            }
            AppAction::Timeline(t) => self.apply_timeline(t),
        }
    }

    /// Keys the body part of the selected joint at the playhead (what is on
    /// screen there becomes the key), the rest of the pose left to the
    /// prior; a partial key there gains the part, a full key stays.
    fn insert_part_key(&mut self) {
        let f = self.timeline.frame;
        let Some(clip) = self.doc.active_clip() else { return };
        if f >= clip.motion.frames() {
            return;
        }
        let parts = crate::app::parts::parts_of(&clip.motion.skeleton);
        let Some(part) = self.selected.and_then(|j| parts.get(j).copied()) else {
            self.notice = Some("select a joint first: Shift+I keys its body part".into());
            return;
        };
        if self.doc.key_at(f).is_some_and(|i| self.doc.keys[i].joints.is_none()) {
            self.notice = Some(format!("frame {f} has a full key already"));
            return;
        }
        let joints = crate::app::parts::joints_of(&parts, part);
        let root = part == crate::app::parts::Part::Root;
        let shown = self.doc.result.as_ref().map(|r| r.motion.clone());
        let fps = self.clip_fps();
        self.edit(|d| {
            if let (Some(s), Some(m)) = (shown, d.active_motion_mut()) {
                m.copy_frame_from(f, &s, frame_at_rate(f, fps, s.fps));
            }
            match d.key_at(f) {
                Some(i) => {
                    let k = &mut d.keys[i];
                    let mut js = k.joints.take().unwrap_or_default();
                    js.extend(&joints);
                    js.sort_unstable();
                    js.dedup();
                    k.joints = Some(js);
                    k.root |= root;
                }
                None => {
                    d.keys.push(Key { frame: f, joints: Some(joints), root });
                    d.keys.sort_by_key(|k| k.frame);
                }
            }
        });
        self.notice = Some(format!("keyed the {} at frame {f}", part.label().to_lowercase()));
        self.timeline.selected = [f].into();
        self.solve_inbetween();
    }

    /// Pins the selected effector where the shown motion has it at the
    /// playhead, over the selected keys' frames (or the play range, or 10
    /// frames either side), then solves.
    fn pin_here(&mut self) {
        let Some(clip) = self.doc.active_clip() else { return };
        let (Some(j), Some(shown)) = (self.selected, self.doc.shown().cloned()) else {
            self.notice = Some("select a hand or a foot first: Pin here holds it where it is".into());
            return;
        };
        let frames = clip.motion.frames();
        let f = self.timeline.frame.min(frames.saturating_sub(1));
        let (from, to) = match (self.timeline.selected.first(), self.timeline.selected.last(), self.doc.settings.play_range) {
            (Some(&a), Some(&b), _) if a < b => (a, b),
            (_, _, Some([a, b])) => (a, b),
            _ => (f.saturating_sub(10), (f + 10).min(frames.saturating_sub(1))),
        };
        let at = frame_at_rate(f, clip.motion.fps, shown.fps).min(shown.frames().saturating_sub(1));
        let p = shown.frame_world_positions(at)[j];
        let mut holds = self.doc.holds.clone();
        holds
            .pins
            .push(crate::app::holds::PinAt { span: crate::app::holds::Span { joint: j, from, to: to.min(frames.saturating_sub(1)) }, position: p.to_array() });
        let name = clip.motion.skeleton.joints[j].name.clone();
        self.set_holds(holds, format!("pinned {name} over frames {from}–{to}"));
    }

    /// New contacts and pins for the active clip, one undo step, then
    /// solved; holds that do not fit the clip: a message, nothing changed.
    pub(super) fn set_holds(&mut self, holds: crate::app::holds::Holds, notice: String) {
        let Some(clip) = self.doc.active_clip() else { return };
        if let Some(e) = holds.check(&clip.motion) {
            self.error = Some(format!("cannot hold that: {e}"));
            return;
        }
        if holds == self.doc.holds {
            return;
        }
        self.edit(|d| d.holds = holds);
        self.notice = Some(notice);
        if self.doc.keys.len() >= 2 {
            self.solve_inbetween();
        }
    }

    /// Keys moved in time (slid or scaled), one undo step, then solved at
    /// the new timing; two keys on one frame: a message, nothing changed.
    fn retime(&mut self, moves: &[(usize, usize)]) {
        if moves.iter().all(|(a, b)| a == b) {
            return;
        }
        let mut next = self.doc.clone();
        match next.retime_keys(moves) {
            Ok(()) => {
                self.edit(|d| *d = next);
                self.world_cache.clear();
                self.timeline.selected = moves.iter().map(|m| m.1).collect();
                self.solve_inbetween();
            }
            Err(e) => self.error = Some(format!("cannot move the keys: {e}")),
        }
    }

    fn frame_selected(&mut self) {
        let Some(m) = self.shown_motion() else { return };
        let w = m.fk();
        match self.selected {
            Some(j) if j < m.joints() => {
                let f = self.display_frame(&m);
                let h = crate::render::figure::character_height(&m);
                self.viewport.frame_point(w.frame_positions(f)[j], h * 0.3);
            }
            _ => self.viewport.frame_motion(&w),
        }
    }

    pub(super) fn apply_timeline(&mut self, a: TimelineAction) {
        // Keys stay on the clip's frames; the playhead goes wherever the shown result does.
        let frames = self.clip_frames();
        let span = self.timeline_frames();
        let fps = self.clip_fps();
        match a {
            TimelineAction::Seek(f) => self.seek(f.min(span.saturating_sub(1))),
            TimelineAction::Step(d) => {
                self.timeline.playing = false;
                self.seek((self.timeline.frame as i64 + d).clamp(0, span.saturating_sub(1) as i64) as usize);
            }
            TimelineAction::TogglePlay => self.timeline.playing = !self.timeline.playing,
            TimelineAction::SetRate(r) => {
                self.edit(|d| d.settings.rate = r);
                self.resolve_at_rate();
            }
            TimelineAction::SetLooping(l) => self.edit(|d| d.settings.looping = l),
            TimelineAction::InsertKey => {
                let f = self.timeline.frame;
                if f < frames && self.doc.key_at(f).is_none() {
                    let shown = self.doc.result.as_ref().map(|r| r.motion.clone());
                    self.edit(|d| {
                        // Key what is on screen: a result's pose becomes the clip's pose here.
                        if let (Some(s), Some(m)) = (shown, d.active_motion_mut()) {
                            m.copy_frame_from(f, &s, frame_at_rate(f, fps, s.fps));
                        }
                        d.insert_key(f);
                    });
                    self.timeline.selected = [f].into();
                    self.solve_inbetween();
                }
            }
            TimelineAction::DeleteKeys(fs) => {
                if !fs.is_empty() {
                    self.edit(|d| {
                        d.keys.retain(|k| !fs.contains(&k.frame));
                        d.unpose(&fs);
                    });
                    self.timeline.selected.clear();
                    if self.doc.keys.len() >= 2 {
                        self.solve_inbetween();
                    } else {
                        // Too few keys left for the running in-between to mean anything.
                        self.cancel_job();
                    }
                }
            }
            TimelineAction::MoveKeys { frames: fs, delta } => {
                let last = frames.saturating_sub(1) as i64;
                let moves: Vec<(usize, usize)> = fs.iter().map(|&f| (f, (f as i64 + delta).clamp(0, last) as usize)).collect();
                self.retime(&moves);
            }
            TimelineAction::RetimeKeys(moves) => {
                let last = frames.saturating_sub(1);
                let moves: Vec<(usize, usize)> = moves.into_iter().map(|(a, b)| (a, b.min(last))).collect();
                self.retime(&moves);
            }
            TimelineAction::SetPlayRange(r) => {
                self.edit(|d| d.settings.play_range = r.filter(|[a, b]| a < b));
                self.notice = Some(match self.doc.settings.play_range {
                    Some([a, b]) => format!("playing frames {a}–{b}"),
                    None => "playing the whole motion".into(),
                });
            }
            TimelineAction::ActivateClip(i) => {
                if i == self.doc.active {
                    return;
                }
                self.cancel_job();
                self.edit(|d| d.switch_to(i));
                let name = self.doc.active_clip().map_or_else(String::new, |c| c.name.clone());
                self.notice = Some(format!("switched to '{name}' (its keys and result come with it)"));
                self.timeline.selected.clear();
                self.after_load();
            }
            TimelineAction::RemoveClip(i) => {
                let Some(name) = self.doc.clips.get(i).map(|c| c.name.clone()) else { return };
                let was_active = i == self.doc.active;
                if was_active {
                    self.cancel_job();
                }
                self.edit(|d| d.remove_clip(i));
                self.world_cache.clear();
                self.notice = Some(format!("removed clip '{name}' (Ctrl+Z brings it back)"));
                if was_active {
                    self.timeline.selected.clear();
                    self.after_load();
                }
            }
            TimelineAction::RenameClip(i, name) => {
                let mut probe = self.doc.clone();
                match probe.rename_clip(i, &name) {
                    Ok(()) if probe.clips == self.doc.clips => {}
                    Ok(()) => {
                        self.edit(|d| *d = probe);
                        self.notice = Some(format!("renamed the clip '{}'", name.trim()));
                    }
                    Err(e) => self.error = Some(format!("cannot rename the clip: {e}")),
                }
            }
            TimelineAction::SetContacts(contacts) => {
                let notice = match &contacts {
                    None => "contacts: the detected ones again".to_string(),
                    Some(v) => format!("{} contact{} of yours held", v.len(), if v.len() == 1 { "" } else { "s" }),
                };
                let holds = crate::app::holds::Holds { contacts, ..self.doc.holds.clone() };
                self.set_holds(holds, notice);
            }
            TimelineAction::RemovePin(i) => {
                let mut holds = self.doc.holds.clone();
                if i < holds.pins.len() {
                    let p = holds.pins.remove(i);
                    let name = self.doc.active_clip().and_then(|c| c.motion.skeleton.joints.get(p.span.joint)).map_or_else(String::new, |j| j.name.clone());
                    self.set_holds(holds, format!("removed the pin of {name}"));
                }
            }
            TimelineAction::ToggleRoot(f) => {
                self.edit(|d| {
                    if let Some(i) = d.key_at(f) {
                        d.keys[i].root = !d.keys[i].root;
                    }
                });
                self.solve_inbetween();
            }
        }
    }
}
