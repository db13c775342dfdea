//! Model jobs of the studio: what is submitted for the shown result (every
//! kind shares one worker target, so a newer job cancels the older), the
//! start-up sample, live re-solves while dragging, and the worker's events
//! turned into previews, results and status.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

use super::StudioApp;
use crate::app::document::ModelResult;
use crate::edit::inbetween::InbetweenConfig;
use crate::edit::inbetween::Key;
use crate::edit::renav::RenavConfig;
use crate::edit::tto::TtoConfig;
use crate::motion::Motion;
use crate::worker::{Event, Job, JobKind, Worker};

/// Every model job writes the one shown result, so they share a target:
/// a newer job of any kind cancels the older.
const RESULT: &str = "result";
/// The start-up sample has a target of its own (it never replaces a result).
const STARTUP: &str = "startup";
/// Minimum time between live re-submissions while the mouse drags.
const LIVE_INTERVAL: Duration = Duration::from_millis(120);
/// Polish iterations of a live re-solve while a key is dragged (the key
/// encoder's start is close already; the release polishes fully).
const LIVE_POLISH_ITERS: usize = 30;

/// The worker and the jobs the studio waits for.
pub(super) struct Jobs {
    worker: Worker,
    /// The job whose answer becomes the shown result, and what it does in
    /// words ("blend of 'walk' and 'run' (α_l 0.50, α_g 0.50)").
    pending: Option<(u64, JobKind, String)>,
    startup_sample: Option<u64>,
    /// The motion streamed by the running job, drawn until its result lands.
    pub preview: Option<Arc<Motion>>,
    last_live: Option<Instant>,
    waker_set: bool,
}

impl Jobs {
    /// Starts the worker; it loads the model in `model` on its own thread
    /// (in `precision` where given).
    pub fn spawn(model: PathBuf, precision: Option<crate::model::fastdec::Precision>) -> Jobs {
        let worker = Worker::spawn(move || {
            let mut prior = crate::model::prior::Prior::load(&model)?;
            if let Some(p) = precision {
                prior.precision = p;
            }
            Ok(prior)
        });
        Jobs { worker, pending: None, startup_sample: None, preview: None, last_live: None, waker_set: false }
    }

    /// Has the worker redraw `ctx` when a job ends or its main answer
    /// lands (once; the context lives as long as the window).
    pub fn wake(&mut self, ctx: &egui::Context) {
        if !self.waker_set {
            let ctx = ctx.clone();
            self.worker.set_waker(move || ctx.request_repaint());
            self.waker_set = true;
        }
    }

    pub fn busy(&self) -> bool {
        self.pending.is_some() || self.startup_sample.is_some()
    }

    /// Cancels the job for the shown result (undo, redo) and drops its
    /// preview; returns what it was doing, if it ran.
    pub fn cancel_result(&mut self) -> Option<String> {
        self.worker.cancel(RESULT);
        self.preview = None;
        self.pending.take().map(|p| p.2)
    }

    /// True at most every [`LIVE_INTERVAL`]: live solves while dragging.
    fn throttled(&mut self) -> bool {
        let now = Instant::now();
        if self.last_live.is_some_and(|t| now - t < LIVE_INTERVAL) {
            return false;
        }
        self.last_live = Some(now);
        true
    }
}

impl StudioApp {
    /// Samples a motion from the prior to show when there is nothing else.
    pub(super) fn start_sample(&mut self) {
        let id = self.jobs.worker.submit(STARTUP, Job::Sample { frames: 240, fps: 30.0, seed: 7 });
        self.jobs.startup_sample = Some(id);
        self.monitor.status = "sampling a motion from the prior…".into();
    }

    /// Sends `job` for the shown result; `what` says what it does, in words.
    pub(super) fn submit(&mut self, job: Job, what: String) {
        let kind = job.kind();
        self.notice = None;
        let id = self.jobs.worker.submit(RESULT, job);
        self.monitor.busy = true;
        self.monitor.progress = None;
        self.monitor.status = format!("{what}: queued");
        self.jobs.pending = Some((id, kind, what));
    }

    /// Stops the job for the shown result (undo, redo, its input went away);
    /// the status says so instead of a stale "working".
    pub(super) fn cancel_job(&mut self) {
        if let Some(what) = self.jobs.cancel_result() {
            self.monitor.finish(format!("{what}: cancelled"));
        }
    }

    fn clip_name(&self, i: usize) -> &str {
        self.doc.clips.get(i).map_or("?", |c| c.name.as_str())
    }

    /// Re-solves the in-between for the current keys (needs two).
    pub fn solve_inbetween(&mut self) {
        self.solve_inbetween_with(false);
    }

    /// `live`: a quick solve while the mouse still drags (one answer, fewer
    /// iterations); the full solve with alternatives follows on release.
    pub(super) fn solve_inbetween_with(&mut self, live: bool) {
        let Some(clip) = self.doc.active_clip() else { return };
        if self.doc.keys.len() < 2 {
            self.notice = Some("add at least two keys to in-between".into());
            return;
        }
        let keys: Vec<_> = self.doc.keys.clone();
        let s = &self.doc.settings;
        let (alternatives, iters) = if live { (1, s.iterations.min(200)) } else { (s.alternatives.max(1), s.iterations) };
        // `iterations` is the full schedule's (from SLERP, where the model
        // has no key encoder); from the encoder's start the polish runs, a
        // shorter one while dragging.
        let tto = TtoConfig { iters, report_every: 10, milestones: vec![iters / 3, 2 * iters / 3], ..TtoConfig::default() };
        let polish = TtoConfig::polish(if live { LIVE_POLISH_ITERS } else { crate::edit::tto::POLISH_ITERS });
        // The main answer first, shown when solved, then its alternatives,
        // in one job (`edit::tasks::inbetween_main_first`); the viewport
        // streams the main answer meanwhile.
        let start = if s.learned_start { crate::edit::inbetween::Start::Learned } else { crate::edit::inbetween::Start::Slerp };
        // Contacts the user drew replace the detected ones (the cleanup's).
        let foot_cleanup = s.foot_cleanup && self.doc.holds.detected();
        let cfg = InbetweenConfig { fps: s.rate, alternatives, tto, polish, start, foot_cleanup, ..InbetweenConfig::default() };
        let what = format!("in-between of {} keys", self.doc.keys.len());
        let holds = self.doc.holds.constraints(&[]);
        let job = Job::Inbetween { clip: clip.motion.clone(), keys, cfg, map: clip.map.clone(), holds };
        self.submit(job, what);
    }

    /// Runs `solve` at most every [`LIVE_INTERVAL`]: the live re-solves while
    /// a pose, a path or a slider is dragged.
    pub(super) fn solve_live(&mut self, solve: fn(&mut StudioApp)) {
        if self.jobs.throttled() {
            solve(self);
        }
    }

    /// The quick in-between of a running drag (one answer, fewer iterations).
    pub(super) fn solve_inbetween_quick(&mut self) {
        self.solve_inbetween_with(true);
    }

    pub(super) fn solve_renav(&mut self) {
        let Some(clip) = self.doc.active_clip() else { return };
        if self.doc.path.len() < 2 {
            return;
        }
        let tto = crate::edit::renav::tto_schedule(self.doc.settings.iterations.min(crate::edit::renav::RENAV_ITERS));
        let cfg = RenavConfig { fps: self.doc.settings.rate, tto, foot_cleanup: self.doc.settings.foot_cleanup, ..RenavConfig::default() };
        let what = format!("re-navigation of '{}'", clip.name);
        let job = Job::Renavigate { reference: clip.motion.clone(), path: self.doc.path.clone(), cfg, map: clip.map.clone() };
        // The walk along the path is new motion: the clip's keys do not
        // constrain it. Say so, naming them, rather than drop them silently.
        let frames: Vec<String> = self.doc.keys.iter().map(|k| k.frame.to_string()).collect();
        self.submit(job, what);
        if !frames.is_empty() {
            self.notice = Some(format!(
                "re-navigation makes new motion along the path: the keys at frames {} are not applied to it (they stay for in-betweening)",
                frames.join(", ")
            ));
        }
    }

    pub(super) fn solve_blend(&mut self) {
        let l = &self.doc.latent;
        let (Some(a), Some(b)) = (self.doc.clips.get(l.a), self.doc.clips.get(l.b)) else { return };
        let (Some(ta), Some(tb)) = (self.doc.take_of(l.a), self.doc.take_of(l.b)) else { return };
        let what = format!("blend of '{}' and '{}' (α_l {:.2}, α_g {:.2})", a.name, b.name, l.alpha_l, l.alpha_g);
        let maps = [a.map.clone(), b.map.clone()];
        let job = Job::Blend { a: ta, b: tb, alpha_l: l.alpha_l, alpha_g: l.alpha_g, fps: self.doc.settings.rate, maps };
        self.submit(job, what);
    }

    pub(super) fn solve_swap(&mut self) {
        let l = &self.doc.latent;
        if let (Some(a), Some(b), Some(ta), Some(tb)) = (self.doc.clips.get(l.a), self.doc.clips.get(l.b), self.doc.take_of(l.a), self.doc.take_of(l.b)) {
            let what = format!("swap: local motion of '{}' with the root orientation of '{}'", self.clip_name(l.a), self.clip_name(l.b));
            let maps = [a.map.clone(), b.map.clone()];
            let job = Job::Swap { a: ta, b: tb, fps: self.doc.settings.rate, maps };
            self.submit(job, what);
        }
    }

    /// The active clip's motion onto clip `target`'s skeleton, as a result
    /// (keep it as a clip to key and solve on it; its glTF export goes into
    /// the character's file).
    pub(super) fn solve_retarget(&mut self, target: usize) {
        let (Some(a), Some(t)) = (self.doc.active_clip(), self.doc.clips.get(target)) else { return };
        if target == self.doc.active {
            return;
        }
        let what = format!("retarget of '{}' onto '{}'", a.name, t.name);
        let Some(take) = self.doc.take_of(self.doc.active) else { return };
        let job = Job::Retarget { clip: take, map: a.map.clone(), target: t.motion.clone(), target_map: t.map.clone() };
        self.submit(job, what);
    }

    /// The active clip mirrored left for right, as a result to look at and
    /// keep as a clip.
    pub(super) fn solve_mirror(&mut self) {
        let Some(a) = self.doc.active_clip() else { return };
        let what = format!("mirror of '{}'", a.name);
        let Some(take) = self.doc.take_of(self.doc.active) else { return };
        let job = Job::Mirror { clip: take, map: a.map.clone() };
        self.submit(job, what);
    }

    /// Edit → Reduce to keys: the active clip's fewest keys, found in the
    /// worker with the studio's in-between settings; they replace the keys
    /// (one undo step) when found.
    pub(super) fn solve_reduce(&mut self) {
        let Some(clip) = self.doc.active_clip() else { return };
        let s = &self.doc.settings;
        let start = if s.learned_start { crate::edit::inbetween::Start::Learned } else { crate::edit::inbetween::Start::Slerp };
        let inbetween = InbetweenConfig { start, foot_cleanup: s.foot_cleanup && self.doc.holds.detected(), ..InbetweenConfig::default() };
        let cfg = crate::edit::reduce::ReduceConfig { tolerance_cm: s.key_tolerance_cm, max_gap: None, inbetween };
        let what = format!("reduce '{}' to keys", clip.name);
        let job = Job::ReduceKeys { clip: clip.motion.clone(), map: clip.map.clone(), cfg };
        self.submit(job, what);
    }

    /// Model results are decoded again at a new playback rate, not resampled.
    pub(super) fn resolve_at_rate(&mut self) {
        match self.doc.result.as_ref().map(|r| r.kind) {
            Some(JobKind::Inbetween) => self.solve_inbetween(),
            Some(JobKind::Renavigate) => self.solve_renav(),
            Some(JobKind::Blend) => self.solve_blend(),
            _ => {}
        }
    }

    fn is_pending(&self, id: u64) -> bool {
        self.jobs.pending.as_ref().is_some_and(|p| p.0 == id)
    }

    pub(super) fn handle_events(&mut self) {
        for e in self.jobs.worker.poll() {
            match e {
                Event::Started { id, what, .. } => {
                    if self.is_pending(id) {
                        self.monitor.status = format!("{what}: optimising…");
                        self.monitor.clear();
                    }
                }
                Event::Progress { id, iter, loss, stage, motion, .. } => {
                    if let Some((_, kind, what)) = self.jobs.pending.as_ref().filter(|p| p.0 == id) {
                        // A key search has no energy: how far along the clip it is.
                        self.monitor.status = match kind {
                            JobKind::ReduceKeys => format!("{what}: frame {iter} of {}", stage.total),
                            _ => format!("{what}: {}", stage.describe(iter)),
                        };
                        self.monitor.push(iter, loss, &stage);
                        // The viewport streams the main answer (the worker previews no other).
                        if let (Some(m), 0) = (motion, stage.answer) {
                            self.jobs.preview = Some(m);
                        }
                    }
                }
                Event::Done { id, motion, alternatives, note, .. } => {
                    if self.jobs.startup_sample == Some(id) {
                        self.jobs.startup_sample = None;
                        if self.doc.clips.is_empty() {
                            self.doc.add_clip("sample (from the prior)".into(), None, (*motion).clone());
                            self.after_load();
                            self.changed();
                            // Nothing of the user's yet: quitting need not ask.
                            self.mark_saved();
                            self.timeline.playing = true;
                        }
                        self.monitor.status = "ready".into();
                    } else if let Some((_, kind, what)) = self.jobs.pending.take_if(|p| p.0 == id) {
                        let mut alts = vec![motion.clone()];
                        alts.extend(alternatives);
                        let frames = motion.frames();
                        let answers = alts.len();
                        let fit =
                            (kind == JobKind::Inbetween).then(|| self.doc.active_clip().and_then(|c| key_fit_cm(&c.motion, &motion, &self.doc.keys))).flatten();
                        let result = ModelResult { kind, motion, alternatives: alts };
                        // A solve while a gesture runs is shown; the one after it is a take.
                        if self.edit_recorded || self.pose.dragging {
                            self.doc.result = Some(result);
                        } else {
                            self.doc.add_take(result);
                        }
                        self.jobs.preview = None;
                        // What a user can check: how close the keys are, how many answers.
                        let answers = if answers > 1 { format!(", {answers} answers") } else { String::new() };
                        self.monitor.finish(match fit {
                            Some(cm) => format!("{what}: done, keys within {cm:.1} cm{answers}"),
                            None => format!("{what}: done, {frames} frames{answers}"),
                        });
                        self.monitor.last_error = note.map(|n| format!("{what}: {n}"));
                        self.changed();
                    }
                }
                Event::Cancelled { id, .. } => {
                    if self.jobs.startup_sample == Some(id) {
                        self.jobs.startup_sample = None;
                    }
                    if let Some((_, _, what)) = self.jobs.pending.take_if(|p| p.0 == id) {
                        self.jobs.preview = None;
                        self.monitor.finish(format!("{what}: cancelled"));
                    }
                }
                Event::Failed { id, error, .. } => {
                    if self.jobs.startup_sample == Some(id) {
                        self.jobs.startup_sample = None;
                    }
                    if self.is_pending(id) || self.jobs.startup_sample.is_none() {
                        self.jobs.pending = None;
                        self.jobs.preview = None;
                        self.monitor.finish("the last job failed; the previous result is kept".into());
                        self.monitor.last_error = Some(error.clone());
                        self.error = Some(format!("model job failed: {error}"));
                    }
                }
                Event::KeysFound { id, reduction, .. } => {
                    if let Some((_, _, what)) = self.jobs.pending.take_if(|p| p.0 == id) {
                        let frames = self.doc.active_clip().map_or(0, |c| c.motion.frames());
                        self.edit(|doc| doc.keys = reduction.keys.iter().map(|&f| Key::full(f)).collect());
                        self.timeline.selected.clear();
                        let summary = format!(
                            "{what}: {} keys ({:.1} frames per key), mean error {:.2} cm",
                            reduction.keys.len(),
                            frames as f32 / reduction.keys.len().max(1) as f32,
                            reduction.mean_err_cm
                        );
                        self.monitor.finish(summary.clone());
                        // The in-between from the new keys, then what was found.
                        self.solve_inbetween();
                        self.notice = Some(summary);
                    }
                }
                Event::ModelUnavailable { error } => {
                    self.monitor.last_error = Some(format!("model unavailable: {error}"));
                }
                Event::ModelWarning { warning } => {
                    self.monitor.last_error = Some(warning);
                }
            }
        }
    }
}

/// How far the result's joints are from the clip's at the full keys (the
/// largest distance, in cm): what "keys exact" means to the user. `None`
/// without a full key on a frame both have.
pub(super) fn key_fit_cm(clip: &Motion, result: &Motion, keys: &[Key]) -> Option<f32> {
    if clip.joints() != result.joints() {
        return None;
    }
    let (wc, wr) = (clip.fk(), result.fk());
    let cm = crate::motion::units::units_to_cm(clip);
    let root = crate::render::figure::root_joint(clip);
    keys.iter()
        .filter(|k| k.joints.is_none() && k.frame < clip.frames())
        .filter_map(|k| {
            let t = k.frame as f32 / clip.fps;
            let f = (t * result.fps).round() as usize;
            // Only where the result has a frame at the key's time.
            ((f as f32 / result.fps - t).abs() < 1e-4 && f < result.frames()).then(|| {
                let (pc, pr) = (wc.frame_positions(k.frame), wr.frame_positions(f));
                // A key without its root position holds the pose about the root.
                let (oc, or) = if k.root { (glam::Vec3::ZERO, glam::Vec3::ZERO) } else { (pc[root], pr[root]) };
                pc.iter().zip(pr).map(|(a, b)| (*a - oc).distance(*b - or)).fold(0.0, f32::max) * cm
            })
        })
        .reduce(f32::max)
}
