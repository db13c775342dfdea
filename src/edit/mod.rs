//! Motion editing: the classic baselines (SLERP, inertialization), the
//! test-time optimisation engine (`tto`) and the tasks built on it
//! (in-betweening, re-navigation, blend/swap, sampling), plus clip joins
//! and foot-contact cleanup. `tasks` is the one entry of each task for a
//! clip of any rig (`foreign` carries the user's skeleton to the prior's
//! and back); the solvers below it never call back up.

pub mod baselines;
pub mod blend;
pub mod chain;
pub mod compose;
pub mod constraints;
pub mod footlock;
pub mod foreign;
pub mod gaps;
pub mod gmp_input;
pub mod inbetween;
pub mod long;
pub mod plant;
pub mod reduce;
pub mod renav;
pub mod root_path;
pub mod sample;
pub mod softdtw;
pub mod tasks;
pub mod tto;
pub mod warm;
