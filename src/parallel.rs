//! How many threads a computation may use, decided in one place. Tasks
//! that solve independent pieces on all cores (the answers of an
//! in-between, the windows of a long shot) run each piece on one thread, so
//! the matrix products inside a piece do not spawn threads of their own and
//! two levels of threads do not fight over two cores.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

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

/// A piece of work: `solve(i, report)`, reporting progress of type `P`.
pub type PieceSolve<'a, R, P> = &'a (dyn Fn(usize, &mut dyn FnMut(&P)) -> R + Sync);

/// Runs `solve(i, report)` for every `i` in `todo`, on [`threads`]
/// threads (all pieces at once when there are at most twice as many), passing each thread's progress reports on to `on_progress` from
/// this thread (the caller's callback need not be thread-safe). Pieces not
/// started when `cancel` is set are skipped. Results come back by index, in
/// the order they finished. One piece, or a caller that is itself a piece,
/// runs on this thread.
pub fn run_pieces<R: Send, P: Clone + Send>(todo: &[usize], cancel: &AtomicBool, on_progress: &mut dyn FnMut(&P), solve: PieceSolve<R, P>) -> Vec<(usize, R)> {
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
    let (tx, rx) = std::sync::mpsc::channel::<P>();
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
                    let r = solve(i, &mut |p: &P| {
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

/// A job handed to the helper thread by [`join`]: the closure, with its
/// lifetime erased, and what became of it (0 pending, 1 done, 2 panicked).
struct Handoff {
    f: *const (dyn Fn() + Sync + 'static),
    state: std::sync::atomic::AtomicU8,
}

/// One helper thread that runs the second half of a [`join`]: it spins
/// 1 ms after each job (the products of an optimisation step come every
/// few microseconds), then parks; a caller that finds its half not taken
/// runs it itself, so a parked helper never makes anyone wait.
struct Helper {
    /// The job waiting for the helper, or null.
    slot: std::sync::atomic::AtomicPtr<Handoff>,
    /// A caller holds the helper (one join at a time; others run inline).
    claimed: AtomicBool,
    parked: AtomicBool,
    thread: std::thread::Thread,
}

fn helper() -> Option<&'static Helper> {
    static HELPER: std::sync::OnceLock<Option<&'static Helper>> = std::sync::OnceLock::new();
    *HELPER.get_or_init(|| {
        if cores() < 2 {
            return None;
        }
        let (tx, rx) = std::sync::mpsc::channel::<&'static Helper>();
        let spawned = std::thread::Builder::new().name("nemf-join".into()).spawn(move || {
            let Ok(h) = rx.recv() else { return };
            let mut idle = std::time::Instant::now();
            loop {
                let p = h.slot.swap(std::ptr::null_mut(), Ordering::AcqRel);
                if !p.is_null() {
                    // SAFETY: a non-null slot is a `Handoff` on the stack of
                    // a caller of `join`, which does not return (or unwind)
                    // before `state` leaves 0, so it and the closure it
                    // points at are alive until the store below.
                    let job = unsafe { &*p };
                    // SAFETY: as above, the closure outlives this call.
                    let f = unsafe { &*job.f };
                    let ok = std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)).is_ok();
                    job.state.store(if ok { 1 } else { 2 }, Ordering::Release);
                    idle = std::time::Instant::now();
                } else if idle.elapsed() > std::time::Duration::from_micros(1000) {
                    h.parked.store(true, Ordering::SeqCst);
                    if h.slot.load(Ordering::SeqCst).is_null() {
                        std::thread::park_timeout(std::time::Duration::from_millis(100));
                    }
                    h.parked.store(false, Ordering::SeqCst);
                    idle = std::time::Instant::now();
                } else {
                    std::hint::spin_loop();
                }
            }
        });
        let handle = spawned.ok()?;
        let h: &'static Helper = Box::leak(Box::new(Helper {
            slot: std::sync::atomic::AtomicPtr::new(std::ptr::null_mut()),
            claimed: AtomicBool::new(false),
            parked: AtomicBool::new(false),
            thread: handle.thread().clone(),
        }));
        tx.send(h).ok()?;
        Some(h)
    })
}

/// Runs `a` here and `b` on the helper thread at once, returning when both
/// are done: two halves of one small matrix product, where spawning a thread
/// (tens of microseconds) would cost more than the half it saves. Runs both
/// here, one after the other, on one core or while another caller holds the
/// helper. A panic in either is re-raised here after both have finished.
pub fn join(a: impl FnOnce(), b: impl Fn() + Sync) {
    let Some(h) = helper().filter(|h| !h.claimed.swap(true, Ordering::Acquire)) else {
        a();
        b();
        return;
    };
    let f: &(dyn Fn() + Sync) = &b;
    // SAFETY: only the lifetime is erased. This function does not return or
    // unwind until the helper has set `state` (the wait below runs whether
    // or not `a` panics), so `b` outlives every use the helper makes of it.
    let f: *const (dyn Fn() + Sync + 'static) = unsafe { std::mem::transmute(f) };
    let job = Handoff { f, state: std::sync::atomic::AtomicU8::new(0) };
    h.slot.store(&job as *const Handoff as *mut Handoff, Ordering::SeqCst);
    if h.parked.load(Ordering::SeqCst) {
        h.thread.unpark();
    }
    let mine = std::panic::catch_unwind(std::panic::AssertUnwindSafe(a));
    // Not taken yet (the helper was parked or slow to wake): take it back
    // and run it here rather than wait.
    let job_ptr = &job as *const Handoff as *mut Handoff;
    if h.slot.compare_exchange(job_ptr, std::ptr::null_mut(), Ordering::AcqRel, Ordering::Acquire).is_ok() {
        let ok = std::panic::catch_unwind(std::panic::AssertUnwindSafe(&b)).is_ok();
        job.state.store(if ok { 1 } else { 2 }, Ordering::Release);
    }
    let mut spins = 0u32;
    while job.state.load(Ordering::Acquire) == 0 {
        spins += 1;
        if spins < 1 << 16 {
            std::hint::spin_loop();
        } else {
            std::thread::yield_now();
        }
    }
    h.claimed.store(false, Ordering::Release);
    if let Err(p) = mine {
        std::panic::resume_unwind(p);
    }
    assert_eq!(job.state.load(Ordering::Acquire), 1, "parallel::join: the helper's half panicked");
}

/// Marks this thread as running one of the pieces counted by `running`
/// until dropped (then the count drops by one and the mark is undone), as
/// [`run_pieces`] marks its threads.
struct PieceMark(Option<Arc<AtomicUsize>>, Arc<AtomicUsize>);

impl PieceMark {
    fn new(running: &Arc<AtomicUsize>) -> Self {
        PieceMark(RUNNING.replace(Some(running.clone())), running.clone())
    }
}

impl Drop for PieceMark {
    fn drop(&mut self) {
        self.1.fetch_sub(1, Ordering::Relaxed);
        RUNNING.set(self.0.take());
    }
}

/// [`run_pieces`] for two pieces without spawning a thread: `a` here and
/// `b` on [`join`]'s helper, each marked as one of two pieces running, so
/// the products inside either see half the cores (and do not split again)
/// and the one left running sees them all. An optimisation step decodes
/// its two blocks of rows this way, where two spawned threads per pass cost
/// tens of microseconds and two context switches each.
pub fn join_pieces<A: Send, B: Send>(a: impl FnOnce() -> A, b: impl Fn() -> B + Sync) -> (A, B) {
    let running = Arc::new(AtomicUsize::new(2));
    let mut out_a = None;
    let out_b = Mutex::new(None);
    join(
        || {
            let _mark = PieceMark::new(&running);
            out_a = Some(a());
        },
        || {
            let _mark = PieceMark::new(&running);
            let r = b();
            *out_b.lock().unwrap_or_else(|e| e.into_inner()) = Some(r);
        },
    );
    let b = out_b.into_inner().unwrap_or_else(|e| e.into_inner());
    // `join` returns only after both ran (or re-raises a panic of either).
    (out_a.expect("join ran a"), b.expect("join ran b"))
}

/// Rows at which two threads share a product's rows in chunks taken in
/// turn rather than in two fixed halves.
const SHARED_FROM: usize = 512;

/// `f(block, first_row)` over contiguous blocks of whole rows of `data`
/// (rows of `row_len` values) on `threads` threads at once; `f` may be
/// called more than once per thread. Two threads go through [`join`] (no
/// thread spawned: a long decode does this once per layer): two halves,
/// or from [`SHARED_FROM`] rows chunks of about a sixteenth (a multiple
/// of 96 rows: whole tiles of every kernel, the tile unit's 32 included)
/// that each takes as it finishes the last, so a core the system takes
/// away for a while holds up one chunk, not half the product. More
/// threads go through scoped threads; one runs here.
pub fn for_row_blocks<T: Send>(data: &mut [T], row_len: usize, threads: usize, f: impl Fn(&mut [T], usize) + Sync) {
    let rows = data.len() / row_len.max(1);
    let threads = threads.clamp(1, rows.max(1));
    if threads == 1 {
        f(data, 0);
        return;
    }
    let per = rows.div_ceil(threads);
    if threads == 2 {
        let chunk = if rows >= SHARED_FROM { (rows / 16).next_multiple_of(96) } else { per };
        let chunks: Vec<Mutex<Option<&mut [T]>>> = data.chunks_mut(chunk * row_len).map(|c| Mutex::new(Some(c))).collect();
        let next = AtomicUsize::new(0);
        // Both threads take the next chunk until none is left (two halves:
        // one each, or both here while the helper is slow to start).
        let work = || {
            loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some(c) = chunks.get(i) else { break };
                // Each index is handed out once, so each chunk is taken once.
                if let Some(block) = c.lock().unwrap_or_else(|e| e.into_inner()).take() {
                    f(block, i * chunk);
                }
            }
        };
        join(work, work);
        return;
    }
    std::thread::scope(|s| {
        for (i, chunk) in data.chunks_mut(per * row_len).enumerate() {
            let f = &f;
            s.spawn(move || f(chunk, i * per));
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::{Duration, Instant};

    #[test]
    fn join_runs_both_halves_and_reports_a_panic_in_either() {
        for n in [0usize, 1, 1000] {
            let (left, right) = (AtomicUsize::new(0), AtomicUsize::new(0));
            let mut out = vec![0u64; n];
            let (lo, hi) = out.split_at_mut(n / 2);
            let hi = Mutex::new(hi);
            join(
                || {
                    lo.iter_mut().enumerate().for_each(|(i, v)| *v = i as u64);
                    left.fetch_add(1, Ordering::SeqCst);
                },
                || {
                    let mut hi = hi.lock().unwrap();
                    let base = n / 2;
                    hi.iter_mut().enumerate().for_each(|(i, v)| *v = (base + i) as u64);
                    right.fetch_add(1, Ordering::SeqCst);
                },
            );
            assert_eq!((left.load(Ordering::SeqCst), right.load(Ordering::SeqCst)), (1, 1));
            assert!(out.iter().enumerate().all(|(i, &v)| v == i as u64));
        }
        // Both halves count once into `c`.
        let count_twice = |c: &AtomicUsize| {
            join(
                || {
                    c.fetch_add(1, Ordering::SeqCst);
                },
                || {
                    c.fetch_add(1, Ordering::SeqCst);
                },
            )
        };
        // Many joins in a row (the helper spins, parks and wakes).
        let total = AtomicUsize::new(0);
        for k in 0..2000 {
            if k == 1000 {
                std::thread::sleep(Duration::from_millis(5));
            }
            count_twice(&total);
        }
        assert_eq!(total.load(Ordering::SeqCst), 4000);
        let r = std::panic::catch_unwind(|| join(|| {}, || panic!("right half")));
        assert!(r.is_err(), "a panic in the helper's half reaches the caller");
        let r = std::panic::catch_unwind(|| join(|| panic!("left half"), || {}));
        assert!(r.is_err());
        // The helper still works after both.
        let after = AtomicUsize::new(0);
        count_twice(&after);
        assert_eq!(after.load(Ordering::SeqCst), 2);
    }

    #[test]
    fn pieces_run_once_each_and_share_the_cores() {
        let cancel = AtomicBool::new(false);
        let todo = [3, 1, 4, 0, 2];
        let solve = |i: usize, report: &mut dyn FnMut(&u32)| {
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
        let solve = |i: usize, _: &mut dyn FnMut(&u32)| {
            started.fetch_add(1, Ordering::SeqCst);
            wait(&started, 2);
            let together = threads();
            read.fetch_add(1, Ordering::SeqCst);
            wait(&read, 2);
            if i == 1 {
                wait(&finished, 1);
                // The other piece counts itself out after its `solve`
                // returns, a moment after `finished` moved: wait for that.
                let t = Instant::now();
                while threads() < cores() && t.elapsed() < Duration::from_secs(10) {
                    std::thread::yield_now();
                }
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

    #[test]
    fn joined_pieces_return_both_results_and_share_the_cores() {
        let (a, b) = join_pieces(|| (1, threads()), || (2, threads()));
        assert_eq!((a.0, b.0), (1, 2));
        // Each saw half the cores while the other was (or may have been) running.
        assert!(a.1 >= (cores() / 2).max(1) && a.1 <= cores(), "{a:?}");
        assert!(b.1 >= (cores() / 2).max(1) && b.1 <= cores(), "{b:?}");
        // The mark is undone afterwards.
        assert_eq!(threads(), cores());
        let r = std::panic::catch_unwind(|| join_pieces(|| 0, || -> i32 { panic!("b") }));
        assert!(r.is_err());
        assert_eq!(threads(), cores());
    }

    #[test]
    fn row_blocks_cover_every_row_once_with_its_index() {
        // Below and above the rows shared in chunks, and a last chunk short.
        for rows in [7, super::SHARED_FROM, 2400, 2401] {
            for threads in [1, 2, 3, 8] {
                let mut data = vec![0f32; rows * 3];
                super::for_row_blocks(&mut data, 3, threads, |block, first| {
                    for (i, row) in block.chunks_mut(3).enumerate() {
                        for v in row {
                            *v += (first + i) as f32 + 1.0;
                        }
                    }
                });
                let want: Vec<f32> = (0..rows).flat_map(|r| [r as f32 + 1.0; 3]).collect();
                assert_eq!(data, want, "{rows} rows, {threads} threads");
            }
        }
    }
}
