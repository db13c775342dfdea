//! The studio window: owns the document, history, worker and panels, and
//! turns panel actions into document edits and worker jobs. Drawing lives
//! in the panels; this file only wires them together.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

use glam::{Quat, Vec3};

use super::autosave::{self, Autosave};
use super::document::{self, Document, KeyMark};
use super::history::History;
use super::latent::{JobMonitor, LatentAction, LatentPanel};
use super::timeline::{Timeline, TimelineAction};
use super::trajectory::{PathAction, TrajectoryCanvas};
use super::viewport::{PoseEdit, Tool, ViewInput, Viewport};
use crate::edit::inbetween::InbetweenConfig;
use crate::edit::renav::RenavConfig;
use crate::edit::tto::TtoConfig;
use crate::motion::{Motion, WorldPose, ik};
use crate::worker::{Event, Job, Worker};

/// Every model job writes the one shown result, so they share a target:
/// a newer job of any kind cancels the older.
const RESULT: &str = "result";
/// Minimum time between live re-submissions while the mouse drags.
const LIVE_INTERVAL: Duration = Duration::from_millis(120);

pub struct StudioOptions {
    /// Folder of the recovery file and recent-files list.
    pub home: PathBuf,
    pub file: Option<PathBuf>,
    /// Model folder (assets) the worker loads.
    pub model: PathBuf,
}

impl Default for StudioOptions {
    fn default() -> Self {
        StudioOptions { home: autosave::home(), file: None, model: crate::model::checkpoint::default_assets() }
    }
}

#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub enum SidePanel {
    Latent,
    Trajectory,
    Optimisation,
}

pub struct StudioApp {
    pub doc: Document,
    history: History,
    generation: u64,
    worker: Worker,
    pending: Option<(u64, &'static str)>,
    startup_sample: Option<u64>,
    preview: Option<Arc<Motion>>,
    pub viewport: Viewport,
    pub timeline: Timeline,
    trajectory: TrajectoryCanvas,
    latent: LatentPanel,
    pub monitor: JobMonitor,
    pub side: SidePanel,
    autosave: Autosave,
    recent: Vec<PathBuf>,
    recent_path: PathBuf,
    pub error: Option<String>,
    pub notice: Option<String>,
    restore_offer: Option<Document>,
    show_help: bool,
    pub selected: Option<usize>,
    time: f32,
    clipboard: Option<(Vec<Quat>, Vec<Vec3>)>,
    edit_recorded: bool,
    pose_dragging: bool,
    last_live: Option<Instant>,
    /// FK of the motions drawn this frame (the shown one and the clip under
    /// it), so a playing frame does no full-clip FK.
    world_cache: Vec<(u64, Arc<Motion>, Arc<WorldPose>, usize)>,
    last_paint: Option<Instant>,
    project_path: Option<PathBuf>,
}

/// Advances playback time, wrapping or stopping at `duration`.
pub fn advance_time(time: f32, dt: f32, duration: f32, looping: bool) -> (f32, bool) {
    let t = time + dt;
    if t < duration {
        (t, true)
    } else if looping && duration > 0.0 {
        (t % duration, true)
    } else {
        (duration, false)
    }
}

impl StudioApp {
    pub fn new(cc: &eframe::CreationContext<'_>, opts: StudioOptions) -> StudioApp {
        cc.egui_ctx.set_visuals(egui::Visuals::dark());
        let model = opts.model.clone();
        let worker = Worker::spawn(move || crate::model::prior::Prior::load(&model));
        let autosave = Autosave::new(&opts.home);
        let recent_path = opts.home.join("recent.json");
        let recent = std::fs::read_to_string(&recent_path).ok().and_then(|t| serde_json::from_str(&t).ok()).unwrap_or_default();
        let mut app = StudioApp {
            doc: Document { model: opts.model.display().to_string(), ..Document::default() },
            history: History::default(),
            generation: 0,
            worker,
            pending: None,
            startup_sample: None,
            preview: None,
            viewport: Viewport::new(cc.wgpu_render_state.as_ref()),
            timeline: Timeline::default(),
            trajectory: TrajectoryCanvas::default(),
            latent: LatentPanel::default(),
            monitor: JobMonitor::new("ready"),
            side: SidePanel::Latent,
            autosave,
            recent,
            recent_path,
            error: None,
            notice: None,
            restore_offer: None,
            show_help: false,
            selected: None,
            time: 0.0,
            clipboard: None,
            edit_recorded: false,
            pose_dragging: false,
            last_live: None,
            world_cache: Vec::new(),
            last_paint: None,
            project_path: None,
        };
        app.restore_offer = app.autosave.pending_recovery();
        match opts.file {
            Some(f) => app.open_path(&f),
            None if app.restore_offer.is_none() => {
                // Never an empty window: start with a motion from the prior.
                let id = app.worker.submit("startup", Job::Sample { frames: 240, fps: 30.0, seed: 7 });
                app.startup_sample = Some(id);
                app.monitor.status = "sampling a motion from the prior…".into();
            }
            None => {}
        }
        app
    }

    fn changed(&mut self) {
        self.generation += 1;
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
        self.worker.cancel(RESULT);
        self.pending = None;
        self.preview = None;
        if self.history.undo(&mut self.doc) {
            self.changed();
            self.notice = Some("undone".into());
        }
    }

    pub fn redo(&mut self) {
        self.worker.cancel(RESULT);
        self.pending = None;
        self.preview = None;
        if self.history.redo(&mut self.doc) {
            self.changed();
        }
    }

    pub fn busy(&self) -> bool {
        self.pending.is_some() || self.startup_sample.is_some()
    }

    fn clip_fps(&self) -> f32 {
        self.doc.active_clip().map_or(30.0, |c| c.motion.fps)
    }

    fn clip_frames(&self) -> usize {
        self.doc.active_clip().map_or(0, |c| c.motion.frames())
    }

    /// The motion drawn now: a streaming preview, else the document's.
    pub fn shown_motion(&self) -> Option<Arc<Motion>> {
        self.preview.clone().or_else(|| self.doc.shown().cloned())
    }

    /// Opens a clip (BVH/glTF) or a project; a bad file changes nothing.
    pub fn open_path(&mut self, path: &Path) {
        let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        if name.ends_with(".json") {
            match document::load(path) {
                Ok(doc) => {
                    self.history.record(&self.doc);
                    self.doc = doc;
                    self.project_path = Some(path.to_path_buf());
                    self.after_load();
                    self.push_recent(path);
                    self.notice = Some(format!("opened project {name}"));
                }
                Err(e) => self.error = Some(e.to_string()),
            }
            return;
        }
        match crate::io::load_motion(path, self.doc.settings.rate) {
            Ok(m) if m.frames() == 0 => self.error = Some(format!("{}:0: the clip has no frames", path.display())),
            Ok(m) => {
                let stem = path.file_stem().map(|n| n.to_string_lossy().into_owned()).unwrap_or(name);
                self.edit(|d| {
                    let i = d.add_clip(stem, Some(path.to_path_buf()), m);
                    d.active = i;
                    d.keys.clear();
                    d.result = None;
                    if d.clips.len() >= 2 {
                        d.latent.b = i;
                    }
                });
                self.after_load();
                self.push_recent(path);
                self.notice = Some(format!("opened {}", path.display()));
            }
            Err(e) => self.error = Some(e.to_string()),
        }
    }

    fn after_load(&mut self) {
        self.time = 0.0;
        self.timeline.frame = 0;
        self.timeline.selected.clear();
        self.selected = None;
        self.preview = None;
        self.world_cache.clear();
        if let Some(m) = self.shown_motion() {
            self.frame_start(&m);
        }
    }

    /// Frames the character at the first frame and follows it.
    fn frame_start(&mut self, m: &Motion) {
        if m.frames() == 0 {
            return;
        }
        let w = m.fk();
        let root = w.frame_positions(0)[crate::render::figure::root_joint(m)];
        let floor = (0..w.frames()).flat_map(|f| w.frame_positions(f).iter().map(|p| p.y)).fold(f32::MAX, f32::min);
        self.viewport.frame_body(root, floor.min(root.y), crate::render::figure::character_height(m), 1.6);
        self.viewport.follow = true;
    }

    fn push_recent(&mut self, path: &Path) {
        let p = std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf());
        self.recent.retain(|r| r != &p);
        self.recent.insert(0, p);
        self.recent.truncate(10);
        if let Ok(text) = serde_json::to_string(&self.recent) {
            let _ = std::fs::create_dir_all(self.recent_path.parent().unwrap_or(Path::new(".")));
            let _ = crate::atomic_file::write(&self.recent_path, text.as_bytes());
        }
    }

    pub fn save_project(&mut self, path: &Path) {
        match document::save(&self.doc, path) {
            Ok(()) => {
                self.project_path = Some(path.to_path_buf());
                self.push_recent(path);
                self.notice = Some(format!("saved {}", path.display()));
            }
            Err(e) => self.error = Some(e.to_string()),
        }
    }

    fn export(&mut self, path: &Path) {
        let Some(m) = self.shown_motion() else {
            self.error = Some("nothing to export: open a clip first".into());
            return;
        };
        let ext = path.extension().map(|e| e.to_string_lossy().to_ascii_lowercase()).unwrap_or_default();
        let r = match ext.as_str() {
            "glb" => crate::io::gltf::save_glb(&m, crate::eval::metrics::units_to_cm(&m), path).map_err(|e| e.to_string()),
            "bvh" => crate::motion::bvh::save(&m, path, None).map_err(|e| format!("{}:0: {e}", path.display())),
            _ => Err(format!("{}:0: export as .glb or .bvh", path.display())),
        };
        match r {
            Ok(()) => self.notice = Some(format!("exported {}", path.display())),
            Err(e) => self.error = Some(e),
        }
    }

    fn submit(&mut self, kind: &'static str, job: Job) {
        self.notice = None;
        let id = self.worker.submit(RESULT, job);
        self.pending = Some((id, kind));
        self.monitor.busy = true;
        self.monitor.status = format!("{kind}: queued");
    }

    /// Re-solves the in-between for the current keys (needs two).
    pub fn solve_inbetween(&mut self) {
        self.solve_inbetween_with(false);
    }

    /// `live`: a quick solve while the mouse still drags (one answer, fewer
    /// iterations); the full solve with alternatives follows on release.
    fn solve_inbetween_with(&mut self, live: bool) {
        let Some(clip) = self.doc.active_clip() else { return };
        if self.doc.keys.len() < 2 {
            self.notice = Some("add at least two keys to in-between".into());
            return;
        }
        let keys = self.doc.keys.iter().map(KeyMark::to_key).collect();
        let s = &self.doc.settings;
        let (alternatives, iters) = if live { (1, s.iterations.min(200)) } else { (s.alternatives.max(1), s.iterations) };
        let tto = TtoConfig { iters, report_every: 10, milestones: vec![iters / 3, 2 * iters / 3], ..TtoConfig::default() };
        let cfg = InbetweenConfig { fps: s.rate, alternatives, tto, ..InbetweenConfig::default() };
        let job = Job::Inbetween { clip: clip.motion.clone(), keys, cfg };
        self.submit("in-between", job);
    }

    fn solve_renav(&mut self) {
        let Some(clip) = self.doc.active_clip() else { return };
        if self.doc.path.len() < 2 {
            return;
        }
        let cfg = RenavConfig { fps: self.doc.settings.rate, tto: TtoConfig { iters: self.doc.settings.iterations.min(300), report_every: 10, ..TtoConfig::default() }, ..RenavConfig::default() };
        let job = Job::Renavigate { reference: clip.motion.clone(), path: self.doc.path.clone(), cfg };
        self.submit("re-navigate", job);
    }

    fn solve_blend(&mut self) {
        let l = &self.doc.latent;
        let (Some(a), Some(b)) = (self.doc.clips.get(l.a), self.doc.clips.get(l.b)) else { return };
        let job = Job::Blend { a: a.motion.clone(), b: b.motion.clone(), alpha_l: l.alpha_l, alpha_g: l.alpha_g, fps: self.doc.settings.rate };
        self.submit("blend", job);
    }

    fn throttled(&mut self) -> bool {
        let now = Instant::now();
        if self.last_live.is_some_and(|t| now - t < LIVE_INTERVAL) {
            return false;
        }
        self.last_live = Some(now);
        true
    }

    fn handle_events(&mut self) {
        for e in self.worker.poll() {
            match e {
                Event::Started { id, what, .. } => {
                    if self.pending.is_some_and(|p| p.0 == id) {
                        self.monitor.status = format!("{what}: optimising…");
                        self.monitor.clear();
                    }
                }
                Event::Progress { id, iter, loss, motion, .. } => {
                    if self.pending.is_some_and(|p| p.0 == id) {
                        self.monitor.push(iter, loss);
                        self.monitor.status = format!("{}: iteration {iter}, energy {loss:.4}", self.pending.map_or("", |p| p.1));
                        if let Some(m) = motion {
                            self.preview = Some(m);
                        }
                    }
                }
                Event::Done { id, motion, loss, alternatives, .. } => {
                    if self.startup_sample == Some(id) {
                        self.startup_sample = None;
                        if self.doc.clips.is_empty() {
                            self.doc.add_clip("sample (from the prior)".into(), None, (*motion).clone());
                            self.after_load();
                            self.changed();
                            self.timeline.playing = true;
                        }
                        self.monitor.status = "ready".into();
                    } else if let Some((pid, kind)) = self.pending.filter(|p| p.0 == id) {
                        let _ = pid;
                        let mut alts = vec![motion.clone()];
                        alts.extend(alternatives);
                        self.doc.result = Some(document::Result { kind: kind.into(), motion, alternatives: alts });
                        self.pending = None;
                        self.preview = None;
                        self.monitor.busy = false;
                        self.monitor.status = format!("{kind}: done (energy {loss:.4})");
                        self.monitor.last_error = None;
                        self.changed();
                    }
                }
                Event::Cancelled { id, .. } => {
                    if self.startup_sample == Some(id) {
                        self.startup_sample = None;
                    }
                }
                Event::Failed { id, error, .. } => {
                    if self.startup_sample == Some(id) {
                        self.startup_sample = None;
                    }
                    if self.pending.is_some_and(|p| p.0 == id) || self.startup_sample.is_none() {
                        self.pending = None;
                        self.preview = None;
                        self.monitor.busy = false;
                        self.monitor.status = "the last job failed; the previous result is kept".into();
                        self.monitor.last_error = Some(error.clone());
                        self.error = Some(format!("model job failed: {error}"));
                    }
                }
                Event::ModelUnavailable { error } => {
                    self.monitor.last_error = Some(format!("model unavailable: {error}"));
                }
            }
        }
    }

    /// Pose edits from the viewport, applied to the active clip at the playhead.
    fn apply_pose_edit(&mut self, e: PoseEdit) {
        let frame = self.timeline.frame;
        match e {
            PoseEdit::Select(j) => self.selected = j,
            PoseEdit::Finished => {
                self.edit_recorded = false;
                self.pose_dragging = false;
                self.solve_inbetween();
            }
            PoseEdit::Reach { .. } | PoseEdit::Rotate { .. } => {
                if frame >= self.clip_frames() {
                    return;
                }
                if !self.edit_recorded {
                    self.history.record(&self.doc);
                    self.edit_recorded = true;
                    // Start from what the user sees at this frame (the result, if any).
                    if let Some(shown) = self.doc.result.as_ref().map(|r| r.motion.clone()) {
                        let fps = self.clip_fps();
                        if let Some(m) = self.doc.active_motion_mut() {
                            copy_pose(&shown, ((frame as f32 / fps) * shown.fps).round() as usize, m, frame);
                        }
                    }
                    if self.doc.key_at(frame).is_none() {
                        self.doc.insert_key(frame);
                        self.notice = Some(format!("key inserted at frame {frame}"));
                    }
                }
                self.pose_dragging = true;
                let Some(m) = self.doc.active_motion_mut() else { return };
                match e {
                    PoseEdit::Reach { joint, target } => {
                        let cur = m.fk().frame_positions(frame)[joint];
                        match (m.skeleton.joints[joint].parent, ik::limb_chain(m, joint)) {
                            (None, _) => ik::translate_world(m, frame, joint, target - cur),
                            (Some(_), Some((top, mid))) => ik::two_bone(m, frame, top, mid, joint, target),
                            (Some(p), None) => {
                                let pp = m.fk().frame_positions(frame)[p];
                                let (a, b) = ((cur - pp).normalize_or_zero(), (target - pp).normalize_or_zero());
                                if a != Vec3::ZERO && b != Vec3::ZERO {
                                    ik::rotate_world(m, frame, p, Quat::from_rotation_arc(a, b));
                                }
                            }
                        }
                    }
                    PoseEdit::Rotate { joint, delta } => ik::rotate_world(m, frame, joint, delta),
                    _ => {}
                }
                self.world_cache.clear();
                self.changed();
                if self.throttled() {
                    self.solve_inbetween_with(true);
                }
            }
        }
    }

    fn apply_timeline(&mut self, a: TimelineAction) {
        let frames = self.clip_frames();
        let fps = self.clip_fps();
        match a {
            TimelineAction::Seek(f) => self.seek(f),
            TimelineAction::Step(d) => {
                self.timeline.playing = false;
                self.seek((self.timeline.frame as i64 + d).clamp(0, frames.saturating_sub(1) as i64) as usize);
            }
            TimelineAction::TogglePlay => self.timeline.playing = !self.timeline.playing,
            TimelineAction::SetRate(r) => {
                self.edit(|d| d.settings.rate = r);
                // Model results are decoded again at the new rate.
                match self.doc.result.as_ref().map(|r| r.kind.clone()).as_deref() {
                    Some("in-between") => self.solve_inbetween(),
                    Some("re-navigate") => self.solve_renav(),
                    Some("blend") => self.solve_blend(),
                    _ => {}
                }
            }
            TimelineAction::SetLooping(l) => self.edit(|d| d.settings.looping = l),
            TimelineAction::InsertKey => {
                let f = self.timeline.frame;
                if f < frames && self.doc.key_at(f).is_none() {
                    let shown = self.doc.result.as_ref().map(|r| r.motion.clone());
                    self.edit(|d| {
                        // Key what is on screen: a result's pose becomes the clip's pose here.
                        if let (Some(s), Some(m)) = (shown, d.active_motion_mut()) {
                            copy_pose(&s, ((f as f32 / fps) * s.fps).round() as usize, m, f);
                        }
                        d.insert_key(f);
                    });
                    self.timeline.selected = [f].into();
                    self.solve_inbetween();
                }
            }
            TimelineAction::DeleteKeys(fs) => {
                if !fs.is_empty() {
                    self.edit(|d| d.keys.retain(|k| !fs.contains(&k.frame)));
                    self.timeline.selected.clear();
                    if self.doc.keys.len() >= 2 {
                        self.solve_inbetween();
                    }
                }
            }
            TimelineAction::MoveKeys { frames: fs, delta } => {
                let last = frames.saturating_sub(1) as i64;
                self.edit(|d| {
                    // The pose moves with its key: copy it to the new frame.
                    let mut keys = std::mem::take(&mut d.keys);
                    if let Some(m) = d.active_motion_mut() {
                        let src = m.clone();
                        for k in keys.iter_mut().filter(|k| fs.contains(&k.frame)) {
                            let to = (k.frame as i64 + delta).clamp(0, last) as usize;
                            copy_pose(&src, k.frame, m, to);
                            k.frame = to;
                        }
                    }
                    d.keys = keys;
                    d.keys.sort_by_key(|k| k.frame);
                    d.keys.dedup_by_key(|k| k.frame);
                });
                self.solve_inbetween();
            }
            TimelineAction::ActivateClip(i) => {
                self.edit(|d| {
                    d.active = i;
                    d.keys.clear();
                    d.result = None;
                });
                self.notice = Some("switched clip (its keys start empty; Ctrl+Z goes back)".into());
                self.after_load();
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

    fn seek(&mut self, f: usize) {
        self.timeline.frame = f;
        self.time = f as f32 / self.clip_fps();
    }

    fn apply_latent(&mut self, a: LatentAction) {
        match a {
            LatentAction::Blend(s) => {
                self.record_once();
                self.doc.latent = s;
                self.changed();
                if self.throttled() {
                    self.solve_blend();
                }
            }
            LatentAction::BlendCommitted(s) => {
                self.record_once();
                self.edit_recorded = false;
                self.doc.latent = s;
                self.changed();
                self.solve_blend();
            }
            LatentAction::Swap => {
                let l = self.doc.latent.clone();
                if let (Some(a), Some(b)) = (self.doc.clips.get(l.a), self.doc.clips.get(l.b)) {
                    let job = Job::Swap { a: a.motion.clone(), b: b.motion.clone(), fps: self.doc.settings.rate };
                    self.submit("swap", job);
                }
            }
            LatentAction::Sample(seed) => {
                self.edit(|d| d.latent.seed = seed.wrapping_add(1));
                self.submit("sample", Job::Sample { frames: (8.0 * self.doc.settings.rate) as usize, fps: self.doc.settings.rate, seed });
            }
            LatentAction::PickAlternative(i) => {
                self.edit(|d| {
                    if let Some(r) = d.result.as_mut() {
                        if let Some(m) = r.alternatives.get(i) {
                            r.motion = m.clone();
                        }
                    }
                });
            }
            LatentAction::JoinClips(gap) => {
                let l = self.doc.latent.clone();
                let (Some(a), Some(b)) = (self.doc.clips.get(l.a).cloned(), self.doc.clips.get(l.b).cloned()) else { return };
                let cfg = crate::motion::features::FeatureConfig::detect(&a.motion, Vec3::Y);
                let Some((joined, span)) = crate::edit::compose::join(&a.motion, &b.motion, gap, &cfg) else {
                    self.error = Some(format!("cannot join '{}' and '{}': they need the same skeleton and at least 2 frames", a.name, b.name));
                    return;
                };
                // Context keys on both sides, within the model's window.
                let window = ((127.0 / 30.0) * joined.fps).floor() as usize;
                let ctx = ((window.saturating_sub(gap)) / 2).min((0.5 * joined.fps) as usize).max(1);
                let first = span.start.saturating_sub(ctx);
                let last = (span.end + ctx - 1).min(joined.frames() - 1);
                self.edit(|d| {
                    let i = d.add_clip(format!("{} + {}", a.name, b.name), None, joined);
                    d.active = i;
                    d.keys = (first..span.start).chain(span.end..=last).map(KeyMark::full).collect();
                    d.result = None;
                });
                self.after_load();
                self.seek(span.start);
                self.solve_inbetween();
            }
            LatentAction::KeepResultAsClip => {
                if let Some(r) = self.doc.result.clone() {
                    self.edit(|d| {
                        let n = d.clips.len();
                        let i = d.add_clip(format!("{} {n}", r.kind), None, (*r.motion).clone());
                        d.active = i;
                        d.keys.clear();
                        d.result = None;
                    });
                    self.after_load();
                }
            }
        }
    }

    fn apply_path(&mut self, a: PathAction) {
        match a {
            PathAction::Changed(p) => {
                self.record_once();
                self.doc.path = p;
                self.changed();
                if self.throttled() {
                    self.solve_renav();
                }
            }
            PathAction::Committed(p) => {
                self.record_once();
                self.edit_recorded = false;
                self.doc.path = p;
                self.changed();
                self.solve_renav();
            }
            PathAction::Clear => self.edit(|d| d.path.clear()),
        }
    }

    fn shortcuts(&mut self, ctx: &egui::Context) {
        if ctx.egui_wants_keyboard_input() {
            return;
        }
        use egui::{Key, KeyboardShortcut, Modifiers};
        let mut actions = Vec::new();
        let (undo, redo) = ctx.input_mut(|i| {
            let redo = i.consume_shortcut(&KeyboardShortcut::new(Modifiers::COMMAND | Modifiers::SHIFT, Key::Z)) || i.consume_shortcut(&KeyboardShortcut::new(Modifiers::COMMAND, Key::Y));
            let undo = i.consume_shortcut(&KeyboardShortcut::new(Modifiers::COMMAND, Key::Z));
            (undo, redo)
        });
        if redo {
            self.redo();
        } else if undo {
            self.undo();
        }
        let save = ctx.input_mut(|i| i.consume_shortcut(&KeyboardShortcut::new(Modifiers::COMMAND, Key::S)));
        let open = ctx.input_mut(|i| i.consume_shortcut(&KeyboardShortcut::new(Modifiers::COMMAND, Key::O)));
        let (copy, paste) = ctx.input(|i| {
            let copy = i.events.iter().any(|e| matches!(e, egui::Event::Copy)) || i.modifiers.command && i.key_pressed(Key::C);
            let paste = i.events.iter().any(|e| matches!(e, egui::Event::Paste(_))) || i.modifiers.command && i.key_pressed(Key::V);
            (copy, paste)
        });
        ctx.input(|i| {
            let plain = !i.modifiers.command && !i.modifiers.alt;
            if plain && i.key_pressed(Key::Space) {
                actions.push(TimelineAction::TogglePlay);
            }
            // Held or fast-repeated arrows step once per press, even within one frame.
            let (back, fwd) = (i.num_presses(Key::ArrowLeft) as i64, i.num_presses(Key::ArrowRight) as i64);
            if plain && fwd != back {
                actions.push(TimelineAction::Step(fwd - back));
            }
            if i.key_pressed(Key::Home) {
                actions.push(TimelineAction::Seek(0));
            }
            if i.key_pressed(Key::End) {
                actions.push(TimelineAction::Seek(usize::MAX / 2));
            }
            if plain && i.key_pressed(Key::I) {
                actions.push(TimelineAction::InsertKey);
            }
            if plain && (i.key_pressed(Key::X) || i.key_pressed(Key::Delete)) {
                actions.push(TimelineAction::DeleteKeys(self.timeline.selected.iter().copied().collect()));
            }
        });
        let (f, g, r, help) = ctx.input(|i| {
            let plain = !i.modifiers.command && !i.modifiers.alt;
            (plain && i.key_pressed(Key::F), plain && i.key_pressed(Key::G), plain && i.key_pressed(Key::R), i.key_pressed(Key::F1) || i.events.iter().any(|e| matches!(e, egui::Event::Text(t) if t == "?")))
        });
        for a in actions {
            let a = match a {
                TimelineAction::Seek(f) => TimelineAction::Seek(f.min(self.clip_frames().saturating_sub(1))),
                a => a,
            };
            self.apply_timeline(a);
        }
        if g {
            self.viewport.tool = Tool::Grab;
        }
        if r {
            self.viewport.tool = Tool::Rotate;
        }
        if help {
            self.show_help = !self.show_help;
        }
        if f {
            self.frame_selected();
        }
        if save {
            self.save_dialog();
        }
        if open {
            self.open_dialog();
        }
        if copy {
            self.copy_pose();
        }
        if paste {
            self.paste_pose();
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

    fn copy_pose(&mut self) {
        if let Some(m) = self.shown_motion() {
            let f = self.display_frame(&m);
            self.clipboard = Some((m.frame_rotations(f).to_vec(), m.frame_translations(f).to_vec()));
            self.notice = Some(format!("copied the pose at frame {}", self.timeline.frame));
        }
    }

    fn paste_pose(&mut self) {
        let Some((rot, trans)) = self.clipboard.clone() else { return };
        let f = self.timeline.frame;
        if f >= self.clip_frames() || self.doc.active_clip().is_some_and(|c| c.motion.joints() != rot.len()) {
            self.error = Some("the copied pose is from another skeleton".into());
            return;
        }
        self.edit(|d| {
            if let Some(m) = d.active_motion_mut() {
                let nj = m.joints();
                m.rotations[f * nj..(f + 1) * nj].copy_from_slice(&rot);
                m.translations[f * nj..(f + 1) * nj].copy_from_slice(&trans);
            }
            d.insert_key(f);
        });
        self.world_cache.clear();
        self.solve_inbetween();
    }

    fn open_dialog(&mut self) {
        if let Some(p) = rfd::FileDialog::new().add_filter("Motion or project", &["bvh", "glb", "gltf", "json"]).pick_file() {
            self.open_path(&p);
        }
    }

    fn save_dialog(&mut self) {
        let p = self.project_path.clone().or_else(|| rfd::FileDialog::new().add_filter("NeMF project", &["json"]).set_file_name("project.nemf.json").save_file());
        if let Some(p) = p {
            self.save_project(&p);
        }
    }

    fn display_frame(&self, m: &Motion) -> usize {
        ((self.time * m.fps).round() as usize).min(m.frames().saturating_sub(1))
    }

    fn menu(&mut self, ui: &mut egui::Ui) {
        egui::MenuBar::new().ui(ui, |ui| {
            ui.menu_button("File", |ui| {
                if ui.button("Open BVH / glTF / project…  (Ctrl+O)").clicked() {
                    ui.close();
                    self.open_dialog();
                }
                ui.menu_button("Open recent", |ui| {
                    if self.recent.is_empty() {
                        ui.label("(none)");
                    }
                    for p in self.recent.clone() {
                        if ui.button(p.display().to_string()).clicked() {
                            ui.close();
                            self.open_path(&p);
                        }
                    }
                });
                ui.separator();
                if ui.button("Save project  (Ctrl+S)").clicked() {
                    ui.close();
                    self.save_dialog();
                }
                if ui.button("Save project as…").clicked() {
                    ui.close();
                    if let Some(p) = rfd::FileDialog::new().add_filter("NeMF project", &["json"]).set_file_name("project.nemf.json").save_file() {
                        self.save_project(&p);
                    }
                }
                ui.separator();
                for (label, ext) in [("Export glTF (.glb)…", "glb"), ("Export BVH…", "bvh")] {
                    if ui.button(label).clicked() {
                        ui.close();
                        if let Some(p) = rfd::FileDialog::new().add_filter(ext, &[ext]).set_file_name(format!("motion.{ext}")).save_file() {
                            self.export(&p);
                        }
                    }
                }
            });
            ui.menu_button("Edit", |ui| {
                if ui.add_enabled(self.history.can_undo(), egui::Button::new("Undo  (Ctrl+Z)")).clicked() {
                    self.undo();
                }
                if ui.add_enabled(self.history.can_redo(), egui::Button::new("Redo  (Ctrl+Shift+Z)")).clicked() {
                    self.redo();
                }
                ui.separator();
                if ui.button("Solve in-between now").clicked() {
                    self.solve_inbetween();
                }
                ui.horizontal(|ui| {
                    let l = ui.label("Iterations");
                    let mut it = self.doc.settings.iterations;
                    if ui.add(egui::DragValue::new(&mut it).range(10..=2000)).labelled_by(l.id).changed() {
                        self.doc.settings.iterations = it;
                    }
                });
                ui.horizontal(|ui| {
                    let l = ui.label("Alternatives");
                    let mut k = self.doc.settings.alternatives;
                    if ui.add(egui::DragValue::new(&mut k).range(1..=8)).labelled_by(l.id).changed() {
                        self.doc.settings.alternatives = k;
                    }
                });
            });
            ui.menu_button("View", |ui| {
                ui.checkbox(&mut self.viewport.follow, "Follow character");
                if ui.button("Frame (F)").clicked() {
                    self.frame_selected();
                }
                ui.radio_value(&mut self.viewport.tool, Tool::Grab, "Grab / IK tool (G)");
                ui.radio_value(&mut self.viewport.tool, Tool::Rotate, "Rotate tool (R)");
            });
            if ui.button("Help (?)").clicked() {
                self.show_help = !self.show_help;
            }
        });
    }

    fn dialogs(&mut self, ctx: &egui::Context) {
        if let Some(e) = self.error.clone() {
            egui::Window::new("Problem").collapsible(false).resizable(false).anchor(egui::Align2::CENTER_TOP, [0.0, 40.0]).show(ctx, |ui| {
                ui.colored_label(egui::Color32::LIGHT_RED, &e);
                ui.label("Your work is unchanged.");
                if ui.button("OK").clicked() {
                    self.error = None;
                }
            });
        }
        if self.restore_offer.is_some() {
            egui::Window::new("Restore unsaved work?").collapsible(false).resizable(false).anchor(egui::Align2::CENTER_CENTER, [0.0, 0.0]).show(ctx, |ui| {
                ui.label("The last session ended without closing normally. Its autosaved state can be restored.");
                ui.horizontal(|ui| {
                    if ui.button("Restore").clicked() {
                        if let Some(doc) = self.restore_offer.take() {
                            self.history.record(&self.doc);
                            self.doc = doc;
                            self.after_load();
                            self.changed();
                        }
                    }
                    if ui.button("Discard").clicked() {
                        self.restore_offer = None;
                        let id = self.worker.submit("startup", Job::Sample { frames: 240, fps: 30.0, seed: 7 });
                        self.startup_sample = Some(id);
                    }
                });
            });
        }
        if self.show_help {
            let mut open = true;
            egui::Window::new("Shortcuts").open(&mut open).collapsible(false).show(ctx, super::latent::help_ui);
            self.show_help = open;
        }
    }

    /// Forward kinematics and root joint of the shown motion, cached per edit.
    fn world_of(&mut self, m: &Arc<Motion>) -> (Arc<WorldPose>, usize) {
        let g = self.generation;
        if let Some((_, _, w, root)) = self.world_cache.iter().find(|(cg, c, _, _)| *cg == g && Arc::ptr_eq(c, m)) {
            return (w.clone(), *root);
        }
        let w = Arc::new(m.fk());
        let root = crate::render::figure::root_joint(m);
        self.world_cache.retain(|(cg, ..)| *cg == g);
        if self.world_cache.len() >= 3 {
            self.world_cache.remove(0);
        }
        self.world_cache.push((g, m.clone(), w.clone(), root));
        (w, root)
    }

    /// One UI frame; `pub` so tests drive it without a window.
    pub fn frame_ui(&mut self, root: &mut egui::Ui) {
        let ctx = &root.ctx().clone();
        self.handle_events();
        let now = Instant::now();
        let dt = self.last_paint.map_or(0.0, |t| (now - t).as_secs_f32()).min(0.1);
        self.last_paint = Some(now);
        // Files dropped onto the window.
        let dropped: Vec<PathBuf> = ctx.input(|i| i.raw.dropped_files.iter().map(|f| f.path().to_path_buf()).filter(|p| !p.as_os_str().is_empty()).collect());
        for p in dropped {
            self.open_path(&p);
        }
        self.shortcuts(ctx);
        if self.timeline.playing {
            if let Some(m) = self.shown_motion() {
                let duration = (m.frames().saturating_sub(1)) as f32 / m.fps;
                let (t, playing) = advance_time(self.time, dt, duration, self.doc.settings.looping);
                self.time = t;
                self.timeline.playing = playing;
                self.timeline.frame = ((t * self.clip_fps()).round() as usize).min(self.clip_frames().saturating_sub(1));
            }
            ctx.request_repaint();
        }
        if self.busy() {
            ctx.request_repaint_after(Duration::from_millis(16));
        }
        egui::Panel::top("menu").show(root, |ui| self.menu(ui));
        egui::Panel::bottom("status").show(root, |ui| {
            ui.horizontal(|ui| {
                ui.label(if self.monitor.busy { "working" } else { "idle" });
                ui.label(&self.monitor.status);
                if let Some(n) = &self.notice {
                    ui.separator();
                    ui.label(n);
                }
                if let Some(e) = &self.monitor.last_error {
                    ui.separator();
                    ui.colored_label(egui::Color32::LIGHT_RED, e);
                }
                ui.with_layout(egui::Layout::right_to_left(egui::Align::Center), |ui| {
                    ui.label(format!("{} clips · {} keys", self.doc.clips.len(), self.doc.keys.len()));
                });
            });
        });
        let frames = self.clip_frames();
        let timeline_actions = egui::Panel::bottom("timeline").resizable(true).min_size(90.0).show(root, |ui| self.timeline.ui(ui, &self.doc, frames)).inner;
        for a in timeline_actions {
            self.apply_timeline(a);
        }
        let side = egui::Panel::right("side").default_size(330.0).show(root, |ui| {
            ui.horizontal(|ui| {
                ui.selectable_value(&mut self.side, SidePanel::Latent, "Latent");
                ui.selectable_value(&mut self.side, SidePanel::Trajectory, "Trajectory");
                ui.selectable_value(&mut self.side, SidePanel::Optimisation, "Optimisation");
            });
            ui.separator();
            match self.side {
                SidePanel::Latent => (self.latent.ui(ui, &self.doc), Vec::new()),
                SidePanel::Trajectory => {
                    let clip = self.doc.active_clip().map(|c| c.motion.clone());
                    let reference: Vec<[f32; 2]> = clip
                        .map(|c| {
                            let (w, r) = self.world_of(&c);
                            (0..w.frames()).map(|f| [w.frame_positions(f)[r].x, w.frame_positions(f)[r].z]).collect()
                        })
                        .unwrap_or_default();
                    let spacing = self.doc.active_clip().map_or(5.0, |c| crate::render::figure::character_height(&c.motion) / 34.0);
                    (Vec::new(), self.trajectory.ui(ui, &reference, &self.doc.path, spacing))
                }
                SidePanel::Optimisation => {
                    self.monitor.ui(ui);
                    ui.label(format!("viewport draw: {:.1} ms", self.viewport.frame_time_ms()));
                    (Vec::new(), Vec::new())
                }
            }
        });
        let (latent_actions, path_actions) = side.inner;
        for a in latent_actions {
            self.apply_latent(a);
        }
        for a in path_actions {
            self.apply_path(a);
        }
        egui::CentralPanel::no_frame().show(root, |ui| {
            let shown = self.shown_motion();
            let edits = match shown {
                Some(m) => {
                    // While a pose drag runs, the edited frame comes from the clip itself.
                    let m = match (self.pose_dragging, self.doc.active_clip()) {
                        (true, Some(c)) if !Arc::ptr_eq(&c.motion, &m) => {
                            let mut copy = (*m).clone();
                            let f = ((self.timeline.frame as f32 / c.motion.fps) * m.fps).round() as usize;
                            copy_pose(&c.motion, self.timeline.frame, &mut copy, f.min(m.frames().saturating_sub(1)));
                            Arc::new(copy)
                        }
                        _ => m,
                    };
                    if self.viewport.needs_framing() {
                        self.frame_start(&m);
                    }
                    let (world, root) = self.world_of(&m);
                    let clip = self.doc.active_clip().map(|c| c.motion.clone());
                    let clip_world = clip.as_ref().map(|c| self.world_of(c).0);
                    let frame = self.display_frame(&m);
                    let mut ghosts = Vec::new();
                    if let (Some(c), Some(w)) = (clip.as_deref(), clip_world.as_deref()) {
                        for k in &self.doc.keys {
                            if k.frame != self.timeline.frame && k.frame < c.frames() {
                                ghosts.push((c, w, k.frame));
                            }
                        }
                    }
                    let input = ViewInput { motion: &m, world: &world, frame, ghosts, selected: self.selected, root, path: &self.doc.path, editable: clip.is_some() };
                    self.viewport.ui(ui, Some(&input))
                }
                None => self.viewport.ui(ui, None),
            };
            for e in edits {
                self.apply_pose_edit(e);
            }
        });
        self.dialogs(ctx);
        self.autosave.tick(&self.doc, self.generation, false);
        if let Some(e) = self.autosave.last_error.take() {
            self.monitor.last_error = Some(e);
        }
    }

    pub fn autosave_path(&self) -> &Path {
        self.autosave.path()
    }

    pub fn shutdown(&mut self) {
        self.autosave.finish(&self.doc);
    }
}

/// Copies frame `from` of `src` onto frame `to` of `dst` (same skeleton).
fn copy_pose(src: &Motion, from: usize, dst: &mut Motion, to: usize) {
    let nj = dst.joints();
    if src.joints() != nj || from >= src.frames() || to >= dst.frames() {
        return;
    }
    dst.rotations[to * nj..(to + 1) * nj].copy_from_slice(src.frame_rotations(from));
    dst.translations[to * nj..(to + 1) * nj].copy_from_slice(src.frame_translations(from));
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
    use super::advance_time;

    #[test]
    fn playback_wraps_when_looping_and_stops_otherwise() {
        let (t, playing) = advance_time(0.95, 0.1, 1.0, true);
        assert!((t - 0.05).abs() < 1e-5 && playing);
        let (t, playing) = advance_time(0.95, 0.1, 1.0, false);
        assert_eq!((t, playing), (1.0, false));
    }
}
