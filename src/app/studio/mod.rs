//! The studio window: owns the document, history, worker and panels. Each
//! job lives in its own file: `jobs` (model jobs and their events), `files`
//! (open, save, export, recent files), `pose_edit` (viewport edits, pose
//! copy/paste), `actions` (applying menu, shortcut and timeline actions to
//! the document), `panel_actions` (the latent panel's and the path
//! canvas's), `menu` (menu bar and status bar), `dialogs` (messages, crash
//! recovery, help), `shortcuts` (keys to actions), `panels` (side panel and
//! viewport), `playback` (the clock, the playhead and the FK of what is
//! drawn). [`StudioApp::frame_ui`] only calls them in order.

mod actions;
mod derived;
pub use derived::body_joints;
mod dialogs;
mod files;
mod jobs;
mod menu;
mod panel_actions;
mod panels;
mod playback;
mod pose_edit;
mod shortcuts;

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

pub use actions::AppAction;
pub use files::BACKGROUND_LOAD_BYTES;
use playback::WorldCache;
pub use playback::{advance_in_range, advance_time};

use super::autosave::{self, Autosave};
use super::document::Document;
use super::history::History;
use super::latent::LatentPanel;
use super::monitor::JobMonitor;
use super::timeline::Timeline;
use super::trajectory::TrajectoryCanvas;
use super::viewport::Viewport;
use crate::motion::Motion;

pub struct StudioOptions {
    /// Folder of the recovery file and recent-files list.
    pub home: PathBuf,
    pub file: Option<PathBuf>,
    /// Model folder (assets) the worker loads.
    pub model: PathBuf,
    /// Try the system file dialog before the studio's own (off with
    /// `NEMF_FILE_DIALOG=builtin`).
    pub native_dialogs: bool,
    /// The model's arithmetic, where not the default (`NEMF_DECODE`): tests
    /// that compare pixels fix it to f32 so every CPU draws the same.
    pub precision: Option<crate::model::fastdec::Precision>,
}

impl Default for StudioOptions {
    fn default() -> Self {
        let native_dialogs = std::env::var_os("NEMF_FILE_DIALOG").is_none_or(|v| v != "builtin");
        StudioOptions { home: autosave::home(), file: None, model: crate::model::checkpoint::default_assets(), native_dialogs, precision: None }
    }
}

/// What waits on the "unsaved changes" question besides quitting: a new
/// document, or a project opened over the current one.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Replace {
    New,
    Project(PathBuf),
}

/// Where quitting stands.
#[derive(Clone, Copy, PartialEq, Eq, Debug, Default)]
pub enum Quit {
    #[default]
    No,
    /// Unsaved changes: the Save / Discard / Cancel question is open.
    Asking,
    /// Saved, discarded or nothing to lose: the window closes.
    Confirmed,
}

#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub enum SidePanel {
    Latent,
    Trajectory,
    Optimisation,
    Rig,
}

/// How often the window looks for a running job's news.
const BUSY_POLL: std::time::Duration = std::time::Duration::from_millis(100);

pub struct StudioApp {
    pub doc: Document,
    history: History,
    /// Bumped on every document change (autosave and caches key on it).
    generation: u64,
    /// `generation` when the document was last saved or opened as a project:
    /// anything else is unsaved work that quitting asks about.
    saved_generation: u64,
    quit: Quit,
    /// File → New or a project to open, waiting on Save / Discard / Cancel.
    replace: Option<Replace>,
    /// A file given at start-up while a recovery was pending: opened as a
    /// clip once the user restores or discards.
    open_after_recovery: Option<PathBuf>,
    jobs: jobs::Jobs,
    pub viewport: Viewport,
    pub timeline: Timeline,
    trajectory: TrajectoryCanvas,
    latent: LatentPanel,
    rig: crate::app::rig_panel::RigPanel,
    pub monitor: JobMonitor,
    pub side: SidePanel,
    autosave: Autosave,
    files: files::Files,
    pub error: Option<String>,
    pub notice: Option<String>,
    restore_offer: Option<Document>,
    show_help: bool,
    pub selected: Option<usize>,
    /// Playback time in seconds and when the last frame was drawn.
    time: f32,
    last_paint: Option<Instant>,
    frame_clock: crate::app::frame_clock::FrameClock,
    pose: pose_edit::PoseState,
    /// An undo step was recorded for the gesture that is still running.
    edit_recorded: bool,
    world_cache: WorldCache,
    /// Bodies drawn for skeletons, by a hash of the skeleton.
    bodies: std::collections::HashMap<u64, Arc<crate::motion::mesh::SkinnedMesh>>,
    /// Which joints are the body's, by skeleton (picking prefers them).
    body_joints: std::collections::HashMap<u64, Arc<Vec<bool>>>,
    /// Meshes of the characters opened from files, by skeleton.
    characters: std::collections::HashMap<u64, Arc<crate::motion::mesh::SkinnedMesh>>,
    /// The contact lanes of the take they were found on (by the clip's and
    /// the take's motions).
    hold_lanes: Option<((usize, usize), Arc<crate::app::holds::HoldLanes>)>,
}

impl StudioApp {
    pub fn new(cc: &eframe::CreationContext<'_>, opts: StudioOptions) -> StudioApp {
        cc.egui_ctx.set_visuals(egui::Visuals::dark());
        // Names and messages quote the user's files, which may hold any
        // character: one no font has is drawn as a box, never a panic
        // (egui_kittest asks for panics; a fuzzed BVH found it).
        cc.egui_ctx.set_missing_glyph_policy(egui::MissingGlyphPolicy::Tofu);
        let mut app = StudioApp {
            doc: Document { model: opts.model.display().to_string(), ..Document::default() },
            history: History::default(),
            generation: 0,
            saved_generation: 0,
            quit: Quit::No,
            replace: None,
            open_after_recovery: None,
            jobs: jobs::Jobs::spawn(opts.model.clone(), opts.precision),
            viewport: Viewport::new(cc.wgpu_render_state.as_ref()),
            timeline: Timeline::default(),
            trajectory: TrajectoryCanvas::default(),
            latent: LatentPanel::default(),
            rig: crate::app::rig_panel::RigPanel::default(),
            monitor: JobMonitor::new("ready"),
            side: SidePanel::Latent,
            autosave: Autosave::new(&opts.home),
            files: files::Files::load(&opts.home, opts.native_dialogs),
            error: None,
            notice: None,
            restore_offer: None,
            show_help: false,
            selected: None,
            time: 0.0,
            last_paint: None,
            frame_clock: Default::default(),
            pose: pose_edit::PoseState::default(),
            edit_recorded: false,
            world_cache: WorldCache::default(),
            bodies: Default::default(),
            characters: Default::default(),
            body_joints: Default::default(),
            hold_lanes: None,
        };
        app.restore_offer = app.autosave.pending_recovery();
        match (opts.file, app.restore_offer.is_some()) {
            // Both are kept: the file opens as a clip after Restore or Discard.
            (Some(f), true) => {
                app.notice = Some(format!("{} opens after you restore or discard the unsaved work", f.display()));
                app.open_after_recovery = Some(f);
            }
            (Some(f), false) => app.open_path(&f),
            // Never an empty window: start with a motion from the prior.
            (None, false) => app.start_sample(),
            (None, true) => {}
        }
        app
    }

    /// One UI frame; `pub` so tests drive it without a window.
    pub fn frame_ui(&mut self, root: &mut egui::Ui) {
        let ctx = &root.ctx().clone();
        let before = (self.generation, self.notice.clone(), self.doc.keys.len(), self.doc.clips.len());
        self.check_close(ctx);
        self.jobs.wake(ctx);
        self.handle_events();
        self.poll_loading(ctx);
        self.open_dropped(ctx);
        // A question or dialog open has the keyboard: nothing typed edits behind it.
        let keys = if self.modal_open() { Vec::new() } else { shortcuts::read(ctx, &self.timeline) };
        self.apply_all(keys);
        self.frame_clock.tick(Instant::now(), self.timeline.playing);
        self.advance_playback(ctx);
        let menu = egui::Panel::top("menu").show(root, |ui| menu::menu_bar(ui, &self.menu_state())).inner;
        self.apply_all(menu);
        let autosave_failure = self.autosave.failure();
        let status = menu::Status { notice: self.notice.as_deref(), loading: self.files.loading.is_some(), warning: autosave_failure.as_deref() };
        egui::Panel::bottom("status").show(root, |ui| menu::status_bar(ui, &self.monitor, &status, &self.doc));
        self.timeline_panel(root);
        self.side_panel(root);
        self.viewport_panel(root);
        let dialog = dialogs::show(ctx, self.error.as_deref(), self.restore_offer.is_some(), self.unsaved_question(), &mut self.show_help);
        self.apply_all(dialog);
        self.path_dialog(ctx);
        self.autosave.tick(&self.doc, self.generation, false);
        if let Some(e) = self.autosave.last_error.take() {
            self.monitor.last_error = Some(e);
        }
        // The status bar was drawn before the panels below it acted: one more
        // frame shows what they changed (the key count, the notice).
        if before != (self.generation, self.notice.clone(), self.doc.keys.len(), self.doc.clips.len()) {
            ctx.request_repaint();
        }
    }

    fn changed(&mut self) {
        self.generation += 1;
    }

    /// Unsaved work: changes since the last save (an empty document has none).
    pub fn dirty(&self) -> bool {
        self.generation != self.saved_generation && !self.doc.clips.is_empty()
    }

    /// The document as it is now counts as saved.
    fn mark_saved(&mut self) {
        self.saved_generation = self.generation;
    }

    /// A dialog or question is open (the editor behind takes no keys).
    pub fn modal_open(&self) -> bool {
        self.files.dialog.is_some() || self.restore_offer.is_some() || self.unsaved_question().is_some()
    }

    /// The "unsaved changes" question to ask, if one is open.
    fn unsaved_question(&self) -> Option<dialogs::Unsaved> {
        match (&self.replace, self.quit) {
            (Some(Replace::New), _) => Some(dialogs::Unsaved::Replace("starting a new project".into())),
            (Some(Replace::Project(p)), _) => {
                let name = p.file_name().map_or_else(|| p.display().to_string(), |n| n.to_string_lossy().into_owned());
                Some(dialogs::Unsaved::Replace(format!("opening {name}")))
            }
            (None, Quit::Asking) => Some(dialogs::Unsaved::Quit),
            (None, _) => None,
        }
    }

    pub fn quit_state(&self) -> Quit {
        self.quit
    }

    /// Ctrl+Q or the window's close button: asks first when work is unsaved.
    pub fn request_quit(&mut self) {
        self.quit = if self.dirty() { Quit::Asking } else { Quit::Confirmed };
    }

    /// Holds a close request while the question is open, and closes the
    /// window once quitting is confirmed.
    fn check_close(&mut self, ctx: &egui::Context) {
        if ctx.input(|i| i.viewport().close_requested()) && self.quit != Quit::Confirmed {
            self.request_quit();
            if self.quit == Quit::Asking {
                ctx.send_viewport_cmd(egui::ViewportCommand::CancelClose);
            }
        }
        if self.quit == Quit::Confirmed {
            ctx.send_viewport_cmd(egui::ViewportCommand::Close);
        }
    }

    /// Records an undo step, then lets `f` edit the document.
    fn edit(&mut self, f: impl FnOnce(&mut Document)) {
        self.history.record(&self.doc);
        f(&mut self.doc);
        self.changed();
    }

    /// One undo step for a continuous gesture: recorded at its first change,
    /// closed when the gesture ends (`edit_recorded = false`).
    fn record_once(&mut self) {
        if !self.edit_recorded {
            self.history.record(&self.doc);
            self.edit_recorded = true;
        }
    }

    pub fn undo(&mut self) {
        self.cancel_job();
        if self.history.undo(&mut self.doc) {
            self.changed();
            self.keep_playhead_inside();
            self.notice = Some("undone".into());
        }
    }

    pub fn redo(&mut self) {
        self.cancel_job();
        if self.history.redo(&mut self.doc) {
            self.changed();
            self.keep_playhead_inside();
            self.notice = Some("redone".into());
        }
    }

    /// File → New, or a project opened over the document: asks first when
    /// work is unsaved, else goes ahead.
    pub fn request_replace(&mut self, r: Replace) {
        if self.dirty() {
            self.replace = Some(r);
        } else {
            self.replace_now(r);
        }
    }

    /// What the "unsaved changes" question waits on (New or a project), if anything.
    pub fn replace_pending(&self) -> Option<&Replace> {
        self.replace.as_ref()
    }

    /// Starts the new document or opens the project, without asking (the
    /// old document stays one undo step away).
    fn replace_now(&mut self, r: Replace) {
        self.replace = None;
        match r {
            Replace::New => {
                self.cancel_job();
                self.history.record(&self.doc);
                self.doc = Document::default();
                self.files.forget_project();
                self.after_load();
                self.changed();
                self.mark_saved();
                self.notice = Some("new project".into());
            }
            Replace::Project(p) => self.open_path_now(&p),
        }
    }

    pub fn busy(&self) -> bool {
        self.jobs.busy()
    }

    /// Undo steps recorded since the studio started.
    pub fn edits_recorded(&self) -> u64 {
        self.history.recorded()
    }

    /// The motion the running job streams (drawn until its result lands).
    pub fn jobs_preview(&self) -> Option<&Arc<Motion>> {
        self.jobs.preview.as_ref()
    }

    /// Why work is not being autosaved, while it is not (shown in the status bar).
    pub fn autosave_failure(&self) -> Option<String> {
        self.autosave.failure()
    }

    pub fn autosave_path(&self) -> &Path {
        self.autosave.path()
    }

    pub fn shutdown(&mut self) {
        self.autosave.finish(&self.doc);
    }
}

impl eframe::App for StudioApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        self.frame_ui(ui);
    }

    fn on_exit(&mut self) {
        self.shutdown();
    }
}

#[cfg(test)]
mod tests {
    use super::playback::frame_at_rate;
    use super::{advance_in_range, advance_time};

    #[test]
    fn the_body_is_the_roles_and_what_is_above_them_not_the_fingers() {
        let m = crate::app::parts::tests_rig(2);
        let body = super::body_joints(&m.skeleton);
        let is = |n: &str| body[m.skeleton.find(n).unwrap()];
        assert!(is("Hand_R") && is("Hips") && is("Foot_L") && is("Head"));
        let roles: Vec<_> =
            crate::rig::JointMap::detect(&m.skeleton).roles.iter().map(|(r, j)| (format!("{r:?}"), m.skeleton.joints[*j].name.clone())).collect();
        assert!(!is("RightHandIndex1"), "a finger is not the body's: {roles:?}");
        // Mixamo's ring finger, three joints long, beside it.
        let mut m =
            crate::rig::synth::add_leaf(&m, m.skeleton.find("Hand_R").unwrap(), glam::Vec3::new(-3.0, -1.0, 0.0), "RightHandRing1", &|_| glam::Quat::IDENTITY);
        for k in 2..=3 {
            m = crate::rig::synth::add_leaf(&m, m.joints() - 1, glam::Vec3::new(-3.0, 0.0, 0.0), &format!("RightHandRing{k}"), &|_| glam::Quat::IDENTITY);
        }
        let body = super::body_joints(&m.skeleton);
        let roles: Vec<_> =
            crate::rig::JointMap::detect(&m.skeleton).roles.iter().map(|(r, j)| (format!("{r:?}"), m.skeleton.joints[*j].name.clone())).collect();
        for k in 1..=3 {
            assert!(!body[m.skeleton.find(&format!("RightHandRing{k}")).unwrap()], "ring {k}: {roles:?}");
        }
    }

    #[test]
    fn playback_in_a_range_starts_there_and_wraps_inside_it() {
        assert_eq!(advance_in_range(0.0, 0.1, 1.0, 2.0, true), (1.0, true), "from before the range: its start");
        let (t, p) = advance_in_range(1.9, 0.3, 1.0, 2.0, true);
        assert!(p && (t - 1.2).abs() < 1e-5, "{t}");
        assert_eq!(advance_in_range(1.9, 0.3, 1.0, 2.0, false), (2.0, false));
    }

    #[test]
    fn playback_wraps_when_looping_and_stops_otherwise() {
        let (t, playing) = advance_time(0.95, 0.1, 1.0, true);
        assert!((t - 0.05).abs() < 1e-5 && playing);
        let (t, playing) = advance_time(0.95, 0.1, 1.0, false);
        assert_eq!((t, playing), (1.0, false));
    }

    #[test]
    fn frames_convert_between_rates_by_time() {
        assert_eq!(frame_at_rate(30, 30.0, 60.0), 60);
        assert_eq!(frame_at_rate(45, 60.0, 30.0), 23);
        assert_eq!(frame_at_rate(7, 30.0, 30.0), 7);
    }
}
