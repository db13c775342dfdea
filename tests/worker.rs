//! The worker protocol: streaming, cancellation of stale jobs, crash recovery.

use std::sync::Arc;
use std::time::Duration;

use nemf::edit::inbetween::{InbetweenConfig, Key};
use nemf::edit::tto::TtoConfig;
use nemf::model::prior::Prior;
use nemf::worker::{Event, Job, Worker};

mod common;

fn worker() -> Worker {
    Worker::spawn(Prior::load_default)
}

/// Collects events until `done` says stop (or 120 s pass).
fn until(w: &Worker, mut done: impl FnMut(&Event) -> bool) -> Vec<Event> {
    let mut out = vec![];
    let start = std::time::Instant::now();
    while start.elapsed() < Duration::from_secs(120) {
        if let Some(e) = w.wait(Duration::from_millis(200)) {
            let stop = done(&e);
            out.push(e);
            if stop {
                break;
            }
        }
    }
    out
}

#[test]
fn newer_job_cancels_older_and_progress_streams() {
    let w = worker();
    let prior = Prior::load_default().unwrap();
    let clip = Arc::new(nemf::edit::sample::sample(&prior, 80, 30.0, 4).unwrap());
    let keys: Vec<Key> = [0, 40, 79].into_iter().map(Key::full).collect();
    let slow = InbetweenConfig {
        tto: TtoConfig { iters: 5000, report_every: 5, ..Default::default() },
        start: nemf::edit::inbetween::Start::Slerp,
        root_iters: 0,
        ..Default::default()
    };
    let first = w.submit("clip", Job::Inbetween { clip: clip.clone(), keys: keys.clone(), cfg: slow, map: None, holds: Default::default() });
    // Let the first job start and stream, then replace it.
    let early = until(&w, |e| matches!(e, Event::Progress { .. }));
    assert!(early.iter().any(|e| matches!(e, Event::Started { id, .. } if *id == first)));
    let quick = InbetweenConfig { tto: TtoConfig { iters: 30, report_every: 10, ..Default::default() }, root_iters: 0, ..Default::default() };
    let second = w.submit("clip", Job::Inbetween { clip: clip.clone(), keys, cfg: quick, map: None, holds: Default::default() });
    let events = until(&w, |e| matches!(e, Event::Done { id, .. } if *id == second));
    assert!(events.iter().any(|e| matches!(e, Event::Cancelled { id, .. } if *id == first)), "the stale job is cancelled");
    let done = events.iter().find_map(|e| match e {
        Event::Done { id, motion, .. } if *id == second => Some(motion.clone()),
        _ => None,
    });
    let m = done.expect("the newer job finishes");
    assert_eq!(m.frames(), clip.frames());
    assert!(!events.iter().any(|e| matches!(e, Event::Done { id, .. } if *id == first)));
    // Progress carried decoded motion.
    assert!(early.iter().chain(&events).any(|e| matches!(e, Event::Progress { motion: Some(_), .. })));
}

// The crash of a job inside the worker is tested in `src/worker/tests.rs`
// (fault injection exists in test builds only).

#[test]
fn a_bad_request_fails_with_a_message_and_the_worker_keeps_serving() {
    let w = worker();
    let prior = Prior::load_default().unwrap();
    let clip = Arc::new(nemf::edit::sample::sample(&prior, 20, 30.0, 4).unwrap());
    let e = w.submit("b", Job::Inbetween { clip, keys: vec![Key::full(3)], cfg: InbetweenConfig::default(), map: None, holds: Default::default() });
    let ev = until(&w, |x| matches!(x, Event::Failed { .. } | Event::Done { .. }));
    assert!(ev.iter().any(|x| matches!(x, Event::Failed { id, error, .. } if *id == e && error.contains("two keys"))));
    let ok = w.submit("a", Job::Sample { frames: 30, fps: 30.0, seed: 1 });
    let ev = until(&w, |e| matches!(e, Event::Done { .. } | Event::Failed { .. }));
    assert!(ev.iter().any(|e| matches!(e, Event::Done { id, motion, .. } if *id == ok && motion.frames() == 30)));
}

#[test]
fn a_missing_model_is_reported_to_the_ui() {
    let w = Worker::spawn(|| Prior::load(std::path::Path::new("/nonexistent/assets")));
    let id = w.submit("x", Job::Sample { frames: 10, fps: 30.0, seed: 0 });
    let ev = until(&w, |e| matches!(e, Event::Failed { .. }));
    assert!(ev.iter().any(|e| matches!(e, Event::ModelUnavailable { .. })));
    assert!(ev.iter().any(|e| matches!(e, Event::Failed { id: i, .. } if *i == id)));
    assert!(w.poll().is_empty(), "poll never blocks");
}

#[test]
fn an_energy_that_becomes_nan_keeps_the_last_good_result_and_says_so() {
    let w = worker();
    let prior = Prior::load_default().unwrap();
    let clip = Arc::new(nemf::edit::sample::sample(&prior, 40, 30.0, 5).unwrap());
    // A NaN step size: the first step makes the code NaN, so the energy is.
    let mut cfg = InbetweenConfig { alternatives: 1, ..InbetweenConfig::default() };
    cfg.tto.lr = f64::NAN;
    cfg.polish.lr = f64::NAN;
    let id = w.submit("a", Job::Inbetween { clip: clip.clone(), keys: vec![Key::full(0), Key::full(30)], cfg, map: None, holds: Default::default() });
    let ev = until(&w, |e| matches!(e, Event::Done { .. } | Event::Failed { .. }));
    let (motion, note, loss) = ev
        .iter()
        .find_map(|e| match e {
            Event::Done { id: i, motion, note, loss, .. } if *i == id => Some((motion.clone(), note.clone(), *loss)),
            _ => None,
        })
        .unwrap_or_else(|| panic!("no result: {:?}", failures(&ev)));
    let energies: Vec<f32> = ev.iter().filter_map(|e| if let Event::Progress { loss, .. } = e { Some(*loss) } else { None }).collect();
    assert!(note.as_deref().is_some_and(|n| n.contains("NaN")), "{note:?}, energy {loss}, reported {energies:?}");
    let w0 = motion.fk();
    assert!((0..motion.frames()).all(|f| w0.frame_positions(f).iter().all(|p| p.is_finite())), "the kept result is finite");
}

#[test]
fn the_weights_file_removed_while_the_studio_runs_changes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let assets = nemf::model::checkpoint::default_assets();
    for f in std::fs::read_dir(&assets).unwrap().flatten() {
        std::fs::copy(f.path(), dir.path().join(f.file_name())).unwrap();
    }
    let path = dir.path().to_path_buf();
    let w = Worker::spawn(move || Prior::load(&path));
    let first = w.submit("a", Job::Sample { frames: 20, fps: 30.0, seed: 3 });
    let ev = until(&w, |e| matches!(e, Event::Done { .. } | Event::Failed { .. }));
    assert!(ev.iter().any(|e| matches!(e, Event::Done { id, .. } if *id == first)), "{:?}", failures(&ev));
    // The weights vanish (a branch switch, a cleanup): the loaded model keeps serving.
    drop(dir);
    let second = w.submit("a", Job::Sample { frames: 20, fps: 30.0, seed: 4 });
    let ev = until(&w, |e| matches!(e, Event::Done { .. } | Event::Failed { .. }));
    assert!(ev.iter().any(|e| matches!(e, Event::Done { id, motion, .. } if *id == second && motion.frames() == 20)), "{:?}", failures(&ev));
}

/// The failure messages among `ev` (for assertion messages).
fn failures(ev: &[Event]) -> Vec<String> {
    ev.iter()
        .filter_map(|e| match e {
            Event::Failed { error, .. } => Some(error.clone()),
            _ => None,
        })
        .collect()
}

/// A span solved played backwards (keys walking backwards) previews in the
/// clip's own time: the preview walks from the first key to the last like
/// the final answer, not away from it.
#[test]
fn a_span_solved_backwards_previews_forwards_in_time() {
    let w = worker();
    let prior = Prior::load_default().unwrap();
    let clip = Arc::new(common::carried(&prior, 121, 21, -100.0));
    let keys: Vec<Key> = (0..=120).step_by(20).map(Key::full).collect();
    let cfg = InbetweenConfig { tto: TtoConfig { iters: 60, report_every: 10, ..Default::default() }, root_iters: 0, alternatives: 1, ..Default::default() };
    let id = w.submit("clip", Job::Inbetween { clip: clip.clone(), keys, cfg, map: None, holds: Default::default() });
    let events = until(&w, |e| matches!(e, Event::Done { id: d, .. } if *d == id));
    let preview = events
        .iter()
        .rev()
        .find_map(|e| match e {
            Event::Progress { stage, motion: Some(m), .. } => Some((stage.reversed, m.clone())),
            _ => None,
        })
        .expect("a preview");
    assert!(preview.0, "the span was not solved backwards");
    let root = prior.meta.features.root;
    let (p, c) = (preview.1.fk(), clip.fk());
    // The keys travel 4 m backwards; the preview (the raw code, before the
    // keys are made exact) travels the same way from the first key.
    let flat = |v: glam::Vec3| glam::Vec3::new(v.x, 0.0, v.z);
    let (dp, dc) = (flat(p.frame_positions(120)[root] - p.frame_positions(0)[root]), flat(c.frame_positions(120)[root] - c.frame_positions(0)[root]));
    let cos = dp.normalize_or_zero().dot(dc.normalize_or_zero());
    assert!(cos > 0.7 && dp.length() > 50.0, "the preview travels {dp} against the keys' {dc}");
}

/// A re-navigation streams the walk as it converges, and a redrawn path on
/// the same target starts from the walk it replaces (the shorter schedule).
#[test]
fn a_re_navigation_streams_its_walk_and_a_redrawn_path_starts_warm() {
    use nemf::edit::renav::{RENAV_ITERS, RENAV_WARM_ITERS, RenavConfig};
    let w = worker();
    let prior = Prior::load_default().unwrap();
    let clip = Arc::new(nemf::edit::sample::sample(&prior, 128, 30.0, 11).unwrap());
    // A quarter circle as long as the clip's own walk: one window.
    let travel = nemf::edit::renav::travel(&clip, clip.frames(), prior.meta.features.root);
    let r = travel.max(50.0) / std::f32::consts::FRAC_PI_2;
    let arc: Vec<[f32; 2]> = (0..=20).map(|i| i as f32 / 20.0 * std::f32::consts::FRAC_PI_2).map(|a| [r * (1.0 - a.cos()), r * a.sin()]).collect();
    let solve = |path: Vec<[f32; 2]>| {
        let id = w.submit("path", Job::Renavigate { reference: clip.clone(), path, cfg: RenavConfig::default(), map: None });
        let ev = until(&w, |e| matches!(e, Event::Done { id: d, .. } | Event::Failed { id: d, .. } if *d == id));
        assert!(ev.iter().any(|e| matches!(e, Event::Done { id: d, .. } if *d == id)), "{:?}", failures(&ev));
        let previews = ev.iter().filter(|e| matches!(e, Event::Progress { motion: Some(m), .. } if m.frames() > 100)).count();
        let iters = ev.iter().filter_map(|e| if let Event::Progress { stage, .. } = e { Some(stage.iters) } else { None }).max().unwrap_or(0);
        (previews, iters)
    };
    let (previews, iters) = solve(arc.clone());
    assert!(previews >= 2, "{previews} previews of the walk while it was solved");
    assert_eq!(iters, RENAV_ITERS);
    // The end of the path dragged aside.
    let (_, iters) = solve(nemf::edit::renav::drag_end(&arc, 0.15));
    assert_eq!(iters, RENAV_WARM_ITERS, "the redrawn path re-solves warm");
}

/// A path longer than one window streams its walk too: the windows
/// reported so far, joined along the path, grow to the whole result.
#[test]
fn a_long_re_navigation_streams_its_windows_joined() {
    use nemf::edit::renav::RenavConfig;
    let w = worker();
    let prior = Prior::load_default().unwrap();
    let clip = Arc::new(nemf::edit::sample::sample(&prior, 128, 30.0, 11).unwrap());
    let travel = nemf::edit::renav::travel(&clip, clip.frames(), prior.meta.features.root).max(50.0);
    let long: Vec<[f32; 2]> = (0..=40).map(|i| i as f32 / 40.0 * 2.2 * travel * std::f32::consts::FRAC_1_SQRT_2).map(|d| [d, d]).collect();
    let windows = nemf::edit::renav::Preview::new(&prior, &clip, &long).unwrap().windows();
    assert!(windows >= 2, "{windows} windows");
    let id = w.submit("path", Job::Renavigate { reference: clip.clone(), path: long.clone(), cfg: RenavConfig::default(), map: None });
    let ev = until(&w, |e| matches!(e, Event::Done { id: d, .. } | Event::Failed { id: d, .. } if *d == id));
    let done = ev.iter().find_map(|e| if let Event::Done { id: d, motion, .. } = e { (*d == id).then(|| motion.clone()) } else { None });
    let done = done.unwrap_or_else(|| panic!("{:?}", failures(&ev)));
    let previews: Vec<usize> = ev.iter().filter_map(|e| if let Event::Progress { motion: Some(m), .. } = e { Some(m.frames()) } else { None }).collect();
    assert!(previews.len() >= 2, "{previews:?}");
    let widest = previews.iter().copied().max().unwrap_or(0);
    assert!(widest > 150 && widest == done.frames(), "previews {previews:?} frames against the result's {}", done.frames());
    // The windows run at once; the progress counts all of their work (a
    // later window's first report is not its predecessors' share done).
    let fractions: Vec<f32> = ev.iter().filter_map(|e| if let Event::Progress { iter, stage, .. } = e { Some(stage.fraction(*iter)) } else { None }).collect();
    assert!(fractions[0] < 0.1 && fractions.iter().all(|f| *f <= 1.0), "{fractions:?}");
    let early_later_windows: Vec<f32> = ev
        .iter()
        .filter_map(|e| match e {
            Event::Progress { iter, stage, .. } if stage.window.is_some_and(|w| w.index >= 1) && *iter <= 10 => Some(stage.fraction(*iter)),
            _ => None,
        })
        .collect();
    assert!(!early_later_windows.is_empty() && early_later_windows.iter().all(|f| *f < 0.3), "{early_later_windows:?}");
    let running_max = fractions.iter().fold(0f32, |m, f| m.max(*f));
    assert!(running_max > 0.9, "{fractions:?}");
}

/// The window's waker runs when a job ends (and for its main answer), so
/// the result shows without waiting for the window's next poll.
#[test]
fn the_waker_runs_when_a_job_ends() {
    use std::sync::atomic::{AtomicUsize, Ordering};
    let w = worker();
    let woken = Arc::new(AtomicUsize::new(0));
    let count = woken.clone();
    w.set_waker(move || {
        count.fetch_add(1, Ordering::SeqCst);
    });
    let prior = Prior::load_default().unwrap();
    let clip = Arc::new(nemf::edit::sample::sample(&prior, 60, 30.0, 4).unwrap());
    let keys: Vec<Key> = [0, 59].into_iter().map(Key::full).collect();
    let quick = InbetweenConfig { tto: TtoConfig { iters: 10, report_every: 5, ..Default::default() }, root_iters: 0, alternatives: 1, ..Default::default() };
    let id = w.submit("clip", Job::Inbetween { clip, keys, cfg: quick, map: None, holds: Default::default() });
    let ev = until(&w, |e| matches!(e, Event::Done { id: d, .. } | Event::Failed { id: d, .. } if *d == id));
    assert!(ev.iter().any(|e| matches!(e, Event::Done { id: d, .. } if *d == id)), "{:?}", failures(&ev));
    let t = std::time::Instant::now();
    while woken.load(Ordering::SeqCst) < 2 && t.elapsed() < Duration::from_secs(5) {
        std::thread::sleep(Duration::from_millis(5));
    }
    // The main answer and the end of the job.
    assert!(woken.load(Ordering::SeqCst) >= 2, "woken {} times", woken.load(Ordering::SeqCst));
}
