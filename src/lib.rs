//! NeMF Studio: an animation editor built around a neural motion prior.
//!
//! Layers, each depending only on those before it in this list:
//! `atomic_file` (the one way files are replaced on disk) and `parallel`
//! (how many threads a computation may use, pieces of work on them);
//! `motion`, the core every other module reads (skeletons, rotations, BVH,
//! features, datasets, units, SLERP between keys, skinned meshes); `io`
//! (glTF, FBX), `rig` (joint maps, feet, retargeting, mirroring) and
//! `render` (the wgpu renderer, no UI code); `model`, the candle networks,
//! their hand-written kernels (`model::kernels`) and training; `edit`, the
//! editing tasks (`edit::tasks`, one entry each for any rig; baselines and
//! test-time optimisation below it); `eval`, metrics and benchmarks, and
//! `worker`, the thread that runs model jobs for the UI; `app`, the egui
//! studio; `readers`, every reader of user bytes by kind of file (what the
//! fuzz targets call). No module imports one after it in this list, and no
//! two files import each other, directly or round a circle.

pub mod app;
pub mod atomic_file;
pub mod edit;
pub mod eval;
pub mod io;
pub mod model;
pub mod motion;
pub mod parallel;
pub mod readers;
pub mod render;
pub mod rig;
pub mod worker;

/// `s` with its control characters escaped (`\n`, `\u{1d}`): text quoted
/// from a damaged file stays one printable line in a message.
pub fn escape_controls(s: &str) -> String {
    s.chars().map(|c| if c.is_control() { c.escape_default().to_string() } else { c.to_string() }).collect()
}

/// The text of a caught panic's payload (for the places that isolate one:
/// file loads and worker jobs).
pub fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    payload.downcast_ref::<&str>().map(|s| s.to_string()).or_else(|| payload.downcast_ref::<String>().cloned()).unwrap_or_else(|| "unknown panic".into())
}

thread_local! {
    /// Set while [`catch_quietly`] runs on this thread.
    static QUIET: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Runs `f`, turning a panic into `Err` without the panic message and
/// backtrace the default hook prints: a panic there is reported as a typed
/// error by the caller (a file that could not be read), not as a crash.
/// Other threads' panics still print as usual.
pub fn catch_quietly<T>(f: impl FnOnce() -> T + std::panic::UnwindSafe) -> std::thread::Result<T> {
    static HOOK: std::sync::Once = std::sync::Once::new();
    HOOK.call_once(|| {
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if !QUIET.with(|q| q.get()) {
                previous(info);
            }
        }));
    });
    let was = QUIET.with(|q| q.replace(true));
    let r = std::panic::catch_unwind(f);
    QUIET.with(|q| q.set(was));
    r
}
