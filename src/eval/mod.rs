//! Evaluation: metrics and benchmarks.

pub mod bench;
pub mod metrics;
pub mod recon;
