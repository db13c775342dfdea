//! NeMF Studio: an animation editor built around a neural motion prior.
//!
//! Layers, each depending only on those above it in this list:
//! `atomic_file` (the one way files are replaced on disk); `motion`, the core
//! every other module reads (skeletons, rotations, BVH, features, datasets);
//! `model`, the candle networks and their training; `edit`, the editing
//! tasks (baselines and test-time optimisation); `eval`, metrics and
//! benchmarks; `io`, file formats above the core (glTF); `render`, the wgpu
//! renderer (no UI code); `worker`, the thread that runs model jobs for the
//! UI; `app`, the egui studio.

pub mod app;
pub mod atomic_file;
pub mod edit;
pub mod eval;
pub mod io;
pub mod model;
pub mod motion;
pub mod render;
pub mod worker;

/// The text of a caught panic's payload (for the places that isolate one:
/// file loads and worker jobs).
pub fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    payload.downcast_ref::<&str>().map(|s| s.to_string()).or_else(|| payload.downcast_ref::<String>().cloned()).unwrap_or_else(|| "unknown panic".into())
}
