//! Motion editing: classic baselines now, test-time optimisation tasks later.

pub mod baselines;
pub mod blend;
pub mod compose;
pub mod footlock;
pub mod inbetween;
pub mod renav;
pub mod sample;
pub mod softdtw;
pub mod tto;
