//! The only protocol between the UI and the model: a background thread that
//! owns the prior and runs jobs sent over a channel.
//!
//! * A newer job for the same target cancels the older one (its flag is set;
//!   the engine checks it every iteration), and queued jobs that have been
//!   superseded are skipped.
//! * Long jobs stream [`Event::Progress`] with the motion decoded at the
//!   current code, so the UI can redraw while the user drags.
//! * A panic inside a job is caught: the UI gets [`Event::Failed`], the
//!   worker drops its model state, reloads it and keeps serving.
//! * The UI never blocks: [`Worker::poll`] only drains what has arrived.

use std::collections::HashMap;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, Sender, TryRecvError, channel};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;

use crate::edit::inbetween::InbetweenConfig;
use crate::edit::renav::RenavConfig;
use crate::model::checkpoint::WeightsError;
use crate::model::prior::{Prior, PriorError};

mod jobs;
mod output;
pub use jobs::{Event, Job, JobError, JobKind};
use output::{Output, non_finite_note, preview};

struct Request {
    id: u64,
    target: String,
    job: Job,
    cancel: Arc<AtomicBool>,
}

/// Latest job id and cancel flag per target, shared with the thread.
type Latest = Arc<Mutex<HashMap<String, (u64, Arc<AtomicBool>)>>>;

type Loader = Box<dyn Fn() -> Result<Prior, WeightsError> + Send>;

/// What the worker calls when a job ends or its main answer lands (the
/// window redraws then, not at its next poll); shared with the thread.
type Waker = Arc<Mutex<Option<Box<dyn Fn() + Send>>>>;

fn wake(w: &Waker) {
    if let Some(f) = w.lock().unwrap_or_else(|e| e.into_inner()).as_ref() {
        f();
    }
}

pub struct Worker {
    tx: Option<Sender<Request>>,
    rx: Receiver<Event>,
    next: AtomicU64,
    /// Latest job id and cancel flag per target.
    latest: Latest,
    waker: Waker,
    handle: Option<JoinHandle<()>>,
}

impl Worker {
    /// Starts the thread; `load` builds the prior there (and again after a crash).
    pub fn spawn(load: impl Fn() -> Result<Prior, WeightsError> + Send + 'static) -> Worker {
        let (tx, req_rx) = channel::<Request>();
        let (ev_tx, rx) = channel::<Event>();
        let latest: Latest = Arc::default();
        let l2 = latest.clone();
        let load: Loader = Box::new(load);
        let waker: Waker = Arc::default();
        let w2 = waker.clone();
        let handle = std::thread::Builder::new().name("nemf-worker".into()).spawn(move || run(load, req_rx, ev_tx, l2, w2)).expect("spawn worker thread");
        Worker { tx: Some(tx), rx, next: AtomicU64::new(1), latest, waker, handle: Some(handle) }
    }

    /// `f` is called (on the worker's thread) whenever a job ends — done,
    /// failed or cancelled — and when an in-between's main answer lands:
    /// the window's repaint, so the result shows at once rather than at the
    /// next poll of a running job.
    pub fn set_waker(&self, f: impl Fn() + Send + 'static) {
        *self.waker.lock().unwrap_or_else(|e| e.into_inner()) = Some(Box::new(f));
    }

    /// Queues a job for `target`, cancelling the one that was running or
    /// waiting for it. Returns the job's id.
    pub fn submit(&self, target: &str, job: Job) -> u64 {
        let id = self.next.fetch_add(1, Ordering::Relaxed);
        let cancel = Arc::new(AtomicBool::new(false));
        {
            let mut l = self.latest.lock().unwrap_or_else(|e| e.into_inner());
            if let Some((_, old)) = l.insert(target.to_string(), (id, cancel.clone())) {
                old.store(true, Ordering::Relaxed);
            }
        }
        if let Some(tx) = &self.tx {
            let _ = tx.send(Request { id, target: target.to_string(), job, cancel });
        }
        id
    }

    /// Cancels whatever runs or waits for `target` (e.g. on undo).
    pub fn cancel(&self, target: &str) {
        let mut l = self.latest.lock().unwrap_or_else(|e| e.into_inner());
        if let Some((_, flag)) = l.remove(target) {
            flag.store(true, Ordering::Relaxed);
        }
    }

    /// Everything that arrived since the last call; never blocks.
    pub fn poll(&self) -> Vec<Event> {
        let mut out = Vec::new();
        loop {
            match self.rx.try_recv() {
                Ok(e) => out.push(e),
                Err(TryRecvError::Empty) | Err(TryRecvError::Disconnected) => return out,
            }
        }
    }

    /// Blocks until an event arrives or `timeout` passes (for tests and the CLI).
    pub fn wait(&self, timeout: std::time::Duration) -> Option<Event> {
        self.rx.recv_timeout(timeout).ok()
    }
}

impl Drop for Worker {
    fn drop(&mut self) {
        for (_, c) in self.latest.lock().unwrap_or_else(|e| e.into_inner()).values() {
            c.store(true, Ordering::Relaxed);
        }
        self.tx = None;
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

fn run(load: Loader, rx: Receiver<Request>, tx: Sender<Event>, latest: Latest, waker: Waker) {
    // Loaded at once, while the user looks at the window: the first edit
    // should not wait for it (~1 s). A failure is reported with the first
    // job, which tries again.
    let mut prior: Option<Prior> = load().ok();
    if let Some(p) = &prior {
        if let Some(warning) = p.keys().warning() {
            let _ = tx.send(Event::ModelWarning { warning });
        }
        crate::edit::warm::warm_up(p);
    }
    // Windows of long in-betweens already solved: an edit re-solves only those it touches.
    let cache = Arc::new(Mutex::new(crate::edit::inbetween::WindowCache::default()));
    let mut warm = WarmStarts::default();
    while let Ok(req) = rx.recv() {
        let current = latest.lock().unwrap_or_else(|e| e.into_inner()).get(&req.target).map(|(id, _)| *id);
        if current != Some(req.id) || req.cancel.load(Ordering::Relaxed) {
            let _ = tx.send(Event::Cancelled { id: req.id, target: req.target });
            wake(&waker);
            continue;
        }
        if prior.is_none() {
            match load() {
                Ok(p) => {
                    if let Some(warning) = p.keys().warning() {
                        let _ = tx.send(Event::ModelWarning { warning });
                    }
                    prior = Some(p)
                }
                Err(e) => {
                    let _ = tx.send(Event::ModelUnavailable { error: e.to_string() });
                    let _ = tx.send(Event::Failed { id: req.id, target: req.target, error: e.to_string() });
                    wake(&waker);
                    continue;
                }
            }
        }
        let p = prior.as_ref().expect("loaded above");
        let _ = tx.send(Event::Started { id: req.id, target: req.target.clone(), what: req.job.kind() });
        let outcome = catch_unwind(AssertUnwindSafe(|| execute(p, &req, &tx, &waker, &cache, &mut warm)));
        match outcome {
            Ok(Ok(Some(Output::Keys(reduction)))) => {
                let _ = tx.send(Event::KeysFound { id: req.id, target: req.target, reduction });
            }
            Ok(Ok(Some(Output::Motion { motion, loss, alternatives, note }))) => {
                let alternatives = alternatives.into_iter().map(Arc::new).collect();
                let _ = tx.send(Event::Done { id: req.id, target: req.target, motion: Arc::new(motion), loss, alternatives, note });
            }
            Ok(Ok(None)) => {
                let _ = tx.send(Event::Cancelled { id: req.id, target: req.target });
            }
            Ok(Err(e)) => {
                let _ = tx.send(Event::Failed { id: req.id, target: req.target, error: e.to_string() });
            }
            Err(panic) => {
                let msg = crate::panic_message(panic.as_ref());
                let _ = tx.send(Event::Failed { id: req.id, target: req.target, error: format!("the worker crashed ({msg}); it restarted") });
                // The model may hold half-updated state: rebuild it for the next job.
                prior = None;
                warm.clear();
            }
        }
        wake(&waker);
    }
}

/// Least time between two preview decodes of a running job: the studio
/// reads the worker's events every 100 ms while a job runs and draws the
/// latest preview only, so one decoded sooner is replaced unseen, and each
/// decode is taken from the solve (on two cores under a software renderer
/// 40 ms made a 0.13 s main answer take 0.44 s in the window).
const PREVIEW_INTERVAL: std::time::Duration = std::time::Duration::from_millis(100);

/// Runs one job; `Ok(None)` when it was cancelled.
/// The codes of each target's last in-between and last re-navigation (per
/// window), the warm starts of its next.
#[derive(Default)]
struct WarmStarts {
    inbetween: HashMap<String, crate::edit::inbetween::WarmStart>,
    renav: HashMap<String, Vec<crate::edit::renav::RenavCodes>>,
}

impl WarmStarts {
    fn clear(&mut self) {
        self.inbetween.clear();
        self.renav.clear();
    }
}

fn execute(
    p: &Prior,
    req: &Request,
    tx: &Sender<Event>,
    waker: &Waker,
    cache: &Arc<Mutex<crate::edit::inbetween::WindowCache>>,
    warm: &mut WarmStarts,
) -> Result<Option<Output>, JobError> {
    let cancel = &req.cancel;
    let (id, target) = (req.id, req.target.clone());
    match &req.job {
        #[cfg(test)]
        Job::Crash => panic!("fault injection"),
        Job::ReduceKeys { clip, map, cfg } => {
            let mut last = std::time::Instant::now();
            let r = crate::edit::reduce::reduce(p, clip, map.as_ref(), cfg, cancel, &mut |f, n| {
                if last.elapsed() >= PREVIEW_INTERVAL || f == n {
                    last = std::time::Instant::now();
                    let stage = crate::edit::tto::Stage { name: "reduce to keys", iters: n, total: n, answers: 1, ..Default::default() };
                    let _ = tx.send(Event::Progress { id, target: target.clone(), iter: f, loss: 0.0, stage, motion: None });
                }
            });
            match r {
                Err(crate::edit::reduce::ReduceError::Cancelled) => Ok(None),
                r => Ok(Some(Output::Keys(r?))),
            }
        }
        Job::Sample { frames, fps, seed } => Ok(Output::plain(crate::edit::sample::sample(p, *frames, *fps, *seed)?)),
        Job::Blend { a, b, alpha_l, alpha_g, fps, maps } => {
            Ok(Output::plain(crate::edit::tasks::blend(p, a, b, [maps[0].as_ref(), maps[1].as_ref()], *alpha_l, *alpha_g, *fps)?))
        }
        Job::Swap { a, b, fps, maps } => Ok(Output::plain(crate::edit::tasks::swap(p, a, b, [maps[0].as_ref(), maps[1].as_ref()], *fps)?)),
        Job::Retarget { clip, map, target, target_map } => {
            let (on_prior, _) = crate::edit::foreign::onto_prior(p, clip, map.as_ref()).map_err(PriorError::from)?;
            Ok(Output::plain(crate::edit::foreign::onto(p, &on_prior, target, target_map.as_ref())?))
        }
        Job::Mirror { clip, map } => {
            let mirrored = crate::rig::JointMap::resolve(&clip.skeleton, map.as_ref())
                .and_then(|jm| crate::rig::mirror::Mirror::for_clip(clip, &jm, &p.meta.skeleton))
                .map_err(PriorError::from)?
                .apply(clip);
            Ok(Output::plain(mirrored))
        }
        Job::Inbetween { clip, keys, cfg, map, holds } => {
            let holds = crate::edit::constraints::Constraints { keys: keys.clone(), ..holds.clone() };
            // Every answer as shown: spliced into the clip, pins and contacts held.
            let answer = |r: &crate::edit::inbetween::Inbetween, i: usize| {
                let mut m = r.splice(clip, i);
                if holds.holds_anything() {
                    holds.hold(&mut m, clip.fps);
                }
                m
            };
            let first = keys.iter().map(|k| k.frame).min().unwrap_or(0);
            let last = keys.iter().map(|k| k.frame).max().unwrap_or(0);
            // A clip on another rig previews on the prior's skeleton and
            // is carried back onto its own for display.
            let (on_prior, rig) = crate::edit::foreign::onto_prior(p, clip, map.as_ref()).map_err(crate::model::prior::PriorError::from)?;
            let base = rig.as_ref().map(|_| clip.resample(cfg.fps));
            let mut last_preview: Option<std::time::Instant> = None;
            // The latest stage reported, for the main answer's own report.
            let last_stage = std::cell::Cell::new(crate::edit::tto::Stage::default());
            let mut on = |pr: &crate::edit::tto::Progress| {
                last_stage.set(pr.stage);
                // On a long span the code being solved covers its own window only.
                let (first, last) = pr.stage.window.map_or((first, last), |w| (w.first, w.last));
                // Previews of the main answer only (the viewport shows no
                // other), at most every PREVIEW_INTERVAL and at each stage's
                // end: each is a decode on the thread the answers report to.
                // The last stage's end is not previewed: the answer itself follows.
                let stage_end = pr.iter + 1 >= pr.stage.iters && pr.stage.done_before + pr.stage.iters < pr.stage.total;
                let due = last_preview.is_none_or(|t| t.elapsed() >= PREVIEW_INTERVAL) || stage_end;
                let motion = if last > first && pr.stage.answer == 0 && due {
                    last_preview = Some(std::time::Instant::now());
                    preview(p, &on_prior, first, last, pr, cfg.fps).map(|m| match (&rig, &base) {
                        (Some(rig), Some(base)) => Arc::new(rig.to_user(&m, base)),
                        _ => Arc::new(m),
                    })
                } else {
                    None
                };
                let _ = tx.send(Event::Progress { id, target: target.clone(), iter: pr.iter, loss: pr.loss, stage: pr.stage, motion });
            };
            // An edit re-solves from the codes of the result it changes
            // (where they fit the new keys better than a fresh start).
            let cfg = &InbetweenConfig { cache: Some(cache.clone()), warm: cfg.warm.clone().or_else(|| warm.inbetween.get(&target).cloned()), ..cfg.clone() };
            // The main answer is shown as soon as it is solved; its
            // alternatives follow in the same job.
            let mut main_done = |r: &crate::edit::inbetween::Inbetween| {
                let stage = crate::edit::tto::Stage { name: "main answer", answers: cfg.alternatives.max(1), ..last_stage.get() };
                let motion = Some(Arc::new(answer(r, 0)));
                let _ = tx.send(Event::Progress { id, target: target.clone(), iter: stage.iters, loss: r.solutions[0].energy, stage, motion });
                wake(waker);
            };
            let r = crate::edit::tasks::inbetween_main_first(p, clip, map.as_ref(), keys, cfg, cancel, &mut on, &mut main_done)?;
            if cancel.load(Ordering::Relaxed) {
                return Ok(None);
            }
            warm.inbetween.insert(target.clone(), r.solutions[0].codes.clone());
            let loss = r.solutions[0].energy;
            let alternatives = (1..r.solutions.len()).map(|i| answer(&r, i)).collect();
            let note = non_finite_note(r.solutions[0].non_finite_at);
            Ok(Some(Output::Motion { motion: answer(&r, 0), loss, alternatives, note }))
        }
        Job::Renavigate { reference, path, cfg, map } => {
            // The walk as it converges: every window's latest codes, the
            // windows reported so far from the first joined along the path.
            let previews = crate::edit::tasks::RenavPreview::new(p, reference, map.as_ref(), path, cfg).ok();
            let windows = previews.as_ref().map_or(1, |v| v.windows());
            let mut last_preview: Option<std::time::Instant> = None;
            // The latest codes reported, per window: a job replaced while
            // the path is still being drawn hands them on to the next one.
            let mut reached: Vec<Option<crate::edit::renav::RenavCodes>> = vec![None; windows];
            let mut on = |pr: &crate::edit::tto::Progress| {
                let i = pr.stage.window.map_or(0, |w| w.index);
                if let Some(slot) = reached.get_mut(i) {
                    *slot = Some(crate::edit::renav::RenavCodes { z_l: pr.z_l.clone(), z_g: pr.z_g.clone() });
                }
                // Each preview decodes every window reported: spaced by
                // their number (up to 4), so they cost a long path no more
                // of the solve's time than a short one.
                let due = last_preview.is_none_or(|t| t.elapsed() >= PREVIEW_INTERVAL * windows.clamp(1, 4) as u32) || pr.iter + 1 >= pr.stage.iters;
                let motion = match &previews {
                    Some(v) if due => {
                        last_preview = Some(std::time::Instant::now());
                        v.of(p, &reached).ok().flatten().map(Arc::new)
                    }
                    _ => None,
                };
                let _ = tx.send(Event::Progress { id, target: target.clone(), iter: pr.iter, loss: pr.loss, stage: pr.stage, motion });
            };
            // A redrawn path re-solves from the walk it replaces (where that
            // fits the new path better than a fresh start).
            let earlier = if cfg.warm.is_empty() { warm.renav.get(&target).cloned().unwrap_or_default() } else { cfg.warm.clone() };
            let cfg = &RenavConfig { warm: earlier, ..cfg.clone() };
            let r = crate::edit::tasks::renavigate(p, reference, map.as_ref(), path, cfg, cancel, &mut on)?;
            if cancel.load(Ordering::Relaxed) {
                // The windows reached from the first (each window's warm
                // start is the code at its own index).
                let codes: Vec<_> = reached.into_iter().map_while(|c| c).collect();
                if !codes.is_empty() {
                    warm.renav.insert(target.clone(), codes);
                }
                return Ok(None);
            }
            warm.renav.insert(target.clone(), r.codes.clone());
            Ok(Some(Output::Motion { motion: r.motion, loss: r.energy, alternatives: Vec::new(), note: non_finite_note(r.non_finite_at) }))
        }
    }
}

#[cfg(test)]
mod tests;
