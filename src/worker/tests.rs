//! A job that panics inside the worker (fault injection, test builds only):
//! reported as failed, and the worker goes on serving.

use std::time::Duration;

use super::{Event, Job, Worker};
use crate::model::prior::Prior;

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
fn a_crash_is_reported_and_the_worker_keeps_serving() {
    let w = Worker::spawn(Prior::load_default);
    let bad = w.submit("a", Job::Crash);
    let ev = until(&w, |e| matches!(e, Event::Failed { .. }));
    assert!(ev.iter().any(|e| matches!(e, Event::Failed { id, error, .. } if *id == bad && error.contains("crashed"))));
    let ok = w.submit("a", Job::Sample { frames: 30, fps: 30.0, seed: 1 });
    let ev = until(&w, |e| matches!(e, Event::Done { .. } | Event::Failed { .. }));
    assert!(ev.iter().any(|e| matches!(e, Event::Done { id, motion, .. } if *id == ok && motion.frames() == 30)));
}
