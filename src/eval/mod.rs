//! Evaluation: metrics and benchmarks.

pub mod bench;
pub mod fid;
pub mod latent;
pub mod method;
pub mod metrics;
pub mod precision;
pub mod recon;
pub mod retarget;
pub mod tasks;
