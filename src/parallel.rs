//! How many threads a computation may use, decided in one place. Tasks
//! that solve independent pieces on all cores (the answers of an
//! in-between, the windows of a long shot) run each piece on one thread, so
//! the matrix products inside a piece do not spawn threads of their own and
//! two levels of threads do not fight over two cores.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

use crate::edit::tto::Progress;

thread_local! {
    /// On the threads of [`run_pieces`]: how many of its pieces are running.
    static RUNNING: std::cell::RefCell<Option<Arc<AtomicUsize>>> = const { std::cell::RefCell::new(None) };
}

/// Cores this process may use (at most 8), asked of the system once: the
/// query reads the scheduler's affinity and cgroup limits, a cost that
/// showed in every optimisation step when asked per product.
fn cores() -> usize {
    static CORES: std::sync::OnceLock<usize> = std::sync::OnceLock::new();
    *CORES.get_or_init(|| std::thread::available_parallelism().map_or(1, |n| n.get()).min(8))
}

/// Threads this thread's products may split over: every core (at most 8),
/// or inside a piece of [`run_pieces`] its share of them (one while the
/// pieces outnumber the cores; the last piece running gets them all).
pub fn threads() -> usize {
    RUNNING.with_borrow(|r| match r {
        Some(n) => (cores() / n.load(Ordering::Relaxed).max(1)).max(1),
        None => cores(),
    })
}

/// A piece of work: `solve(i, report)`.
pub type PieceSolve<'a, R> = &'a (dyn Fn(usize, &mut dyn FnMut(&Progress)) -> R + Sync);

/// Runs `solve(i, report)` for every `i` in `todo`, on [`threads`]
/// threads (all pieces at once when there are at most twice as many), passing each thread's progress reports on to `on_progress` from
/// this thread (the caller's callback need not be thread-safe). Pieces not
/// started when `cancel` is set are skipped. Results come back by index, in
/// the order they finished. One piece, or a caller that is itself a piece,
/// runs on this thread.
pub fn run_pieces<R: Send>(todo: &[usize], cancel: &AtomicBool, on_progress: &mut dyn FnMut(&Progress), solve: PieceSolve<R>) -> Vec<(usize, R)> {
    // A few more pieces than cores all start at once, sharing the cores:
    // in rounds of one piece per core the last round would leave cores idle
    // (three answers on two cores: 2 rounds, 1.5 would do).
    let free = threads();
    let threads = if todo.len() <= 2 * free && free > 1 { todo.len() } else { free.min(todo.len()) }.max(1);
    if threads == 1 {
        let mut out = Vec::new();
        for &i in todo {
            if cancel.load(Ordering::Relaxed) {
                break;
            }
            out.push((i, solve(i, on_progress)));
        }
        return out;
    }
    let next = AtomicUsize::new(0);
    let running = Arc::new(AtomicUsize::new(0));
    let done: Mutex<Vec<(usize, R)>> = Mutex::new(Vec::new());
    let (tx, rx) = std::sync::mpsc::channel::<Progress>();
    std::thread::scope(|scope| {
        for _ in 0..threads {
            let tx = tx.clone();
            let (next, done, running) = (&next, &done, running.clone());
            scope.spawn(move || {
                RUNNING.set(Some(running.clone()));
                loop {
                    let k = next.fetch_add(1, Ordering::Relaxed);
                    let Some(&i) = todo.get(k) else { break };
                    if cancel.load(Ordering::Relaxed) {
                        break;
                    }
                    running.fetch_add(1, Ordering::Relaxed);
                    let r = solve(i, &mut |p: &Progress| {
                        let _ = tx.send(p.clone());
                    });
                    running.fetch_sub(1, Ordering::Relaxed);
                    if let Ok(mut v) = done.lock() {
                        v.push((i, r));
                    }
                }
            });
        }
        drop(tx);
        for p in rx.iter() {
            on_progress(&p);
        }
    });
    done.into_inner().unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::{Duration, Instant};

    #[test]
    fn pieces_run_once_each_and_share_the_cores() {
        let cancel = AtomicBool::new(false);
        let todo = [3, 1, 4, 0, 2];
        let solve = |i: usize, report: &mut dyn FnMut(&Progress)| {
            let _ = report;
            i * 10
        };
        let mut r = run_pieces(&todo, &cancel, &mut |_| {}, &solve);
        r.sort_by_key(|x| x.0);
        assert_eq!(r, vec![(0, 0), (1, 10), (2, 20), (3, 30), (4, 40)]);
        // A set cancel flag starts nothing.
        cancel.store(true, Ordering::Relaxed);
        assert!(run_pieces(&todo, &cancel, &mut |_| {}, &solve).is_empty());
        if cores() < 2 {
            eprintln!("one core: pieces run one after another on the caller's thread");
            return;
        }
        // Two pieces at once get half the cores each; the one left running gets them all.
        cancel.store(false, Ordering::Relaxed);
        let started = AtomicUsize::new(0);
        let read = AtomicUsize::new(0);
        let finished = AtomicUsize::new(0);
        let wait = |what: &AtomicUsize, n: usize| {
            let t = Instant::now();
            while what.load(Ordering::SeqCst) < n && t.elapsed() < Duration::from_secs(10) {
                std::thread::yield_now();
            }
        };
        let solve = |i: usize, _: &mut dyn FnMut(&Progress)| {
            started.fetch_add(1, Ordering::SeqCst);
            wait(&started, 2);
            let together = threads();
            read.fetch_add(1, Ordering::SeqCst);
            wait(&read, 2);
            if i == 1 {
                wait(&finished, 1);
            }
            let alone = threads();
            finished.fetch_add(1, Ordering::SeqCst);
            (together, alone)
        };
        let mut r = run_pieces(&[0, 1], &cancel, &mut |_| {}, &solve);
        r.sort_by_key(|x| x.0);
        assert_eq!(r[0].1.0, cores() / 2, "{r:?}");
        assert_eq!(r[1].1, (cores() / 2, cores()), "{r:?}");
    }
}
