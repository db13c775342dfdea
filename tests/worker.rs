//! The worker protocol: streaming, cancellation of stale jobs, crash recovery.

use std::sync::Arc;
use std::time::Duration;

use nemf::edit::inbetween::{InbetweenConfig, Key};
use nemf::edit::tto::TtoConfig;
use nemf::model::prior::Prior;
use nemf::worker::{Event, Job, Worker};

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
    let slow = InbetweenConfig { tto: TtoConfig { iters: 5000, report_every: 5, ..Default::default() }, root_iters: 0, ..Default::default() };
    let first = w.submit("clip", Job::Inbetween { clip: clip.clone(), keys: keys.clone(), cfg: slow, map: None });
    // Let the first job start and stream, then replace it.
    let early = until(&w, |e| matches!(e, Event::Progress { .. }));
    assert!(early.iter().any(|e| matches!(e, Event::Started { id, .. } if *id == first)));
    let quick = InbetweenConfig { tto: TtoConfig { iters: 30, report_every: 10, ..Default::default() }, root_iters: 0, ..Default::default() };
    let second = w.submit("clip", Job::Inbetween { clip: clip.clone(), keys, cfg: quick, map: None });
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

#[test]
fn a_crash_is_reported_and_the_worker_keeps_serving() {
    let w = worker();
    let bad = w.submit("a", Job::Crash);
    let ev = until(&w, |e| matches!(e, Event::Failed { .. }));
    assert!(ev.iter().any(|e| matches!(e, Event::Failed { id, error, .. } if *id == bad && error.contains("crashed"))));
    let ok = w.submit("a", Job::Sample { frames: 30, fps: 30.0, seed: 1 });
    let ev = until(&w, |e| matches!(e, Event::Done { .. } | Event::Failed { .. }));
    assert!(ev.iter().any(|e| matches!(e, Event::Done { id, motion, .. } if *id == ok && motion.frames() == 30)));
    // Bad requests fail with a message, not a crash.
    let prior = Prior::load_default().unwrap();
    let clip = Arc::new(nemf::edit::sample::sample(&prior, 20, 30.0, 4).unwrap());
    let e = w.submit("b", Job::Inbetween { clip, keys: vec![Key::full(3)], cfg: InbetweenConfig::default(), map: None });
    let ev = until(&w, |x| matches!(x, Event::Failed { .. } | Event::Done { .. }));
    assert!(ev.iter().any(|x| matches!(x, Event::Failed { id, error, .. } if *id == e && error.contains("two keys"))));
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
