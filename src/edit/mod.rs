//! Motion editing: classic baselines now, test-time optimisation tasks later.

pub mod baselines;
pub mod sample;
