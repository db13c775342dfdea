//! NeMF Studio: an animation editor built around a neural motion prior.
//!
//! `motion` is the core every other module reads; `model` holds the candle
//! networks; `edit` the tasks; `eval` metrics and benchmarks; `io` file formats.

pub mod edit;
pub mod eval;
pub mod io;
pub mod model;
pub mod app;
pub mod motion;
pub mod render;
pub mod worker;
