//! What the UI asks the worker for ([`Job`], by [`JobKind`]) and what the
//! worker answers ([`Event`], failures as [`JobError`]): the messages of the
//! channel, apart from the thread that serves them.

use std::sync::Arc;

use serde::{Deserialize, Serialize};

use crate::edit::inbetween::{InbetweenConfig, InbetweenError, Key};
use crate::edit::renav::{RenavConfig, RenavError};
use crate::edit::tto::Stage;
use crate::model::prior::PriorError;
use crate::motion::skeleton::Motion;
use crate::rig::MapFile;

/// What the UI asks for.
#[derive(Clone)]
pub enum Job {
    Inbetween {
        clip: Arc<Motion>,
        keys: Vec<Key>,
        cfg: InbetweenConfig,
        /// The clip's joint map when it is not on the prior's skeleton.
        map: Option<MapFile>,
        /// Pins and contacts held on every answer after its solve (the
        /// clip's joints and frames; its keys are `keys`).
        holds: crate::edit::constraints::Constraints,
    },
    Renavigate {
        reference: Arc<Motion>,
        path: Vec<[f32; 2]>,
        cfg: RenavConfig,
        map: Option<MapFile>,
    },
    Blend {
        a: Arc<Motion>,
        b: Arc<Motion>,
        alpha_l: f32,
        alpha_g: f32,
        fps: f32,
        maps: [Option<MapFile>; 2],
    },
    Swap {
        a: Arc<Motion>,
        b: Arc<Motion>,
        fps: f32,
        maps: [Option<MapFile>; 2],
    },
    Sample {
        frames: usize,
        fps: f32,
        seed: u64,
    },
    /// `clip` put onto `target`'s skeleton (a user's character).
    Retarget {
        clip: Arc<Motion>,
        map: Option<MapFile>,
        target: Arc<Motion>,
        target_map: Option<MapFile>,
    },
    /// `clip` mirrored left for right on its own skeleton.
    Mirror {
        clip: Arc<Motion>,
        map: Option<MapFile>,
    },
    /// The fewest keys of `clip` from which in-betweening gives it back
    /// within the tolerance (`edit::reduce`).
    ReduceKeys {
        clip: Arc<Motion>,
        map: Option<MapFile>,
        cfg: crate::edit::reduce::ReduceConfig,
    },
    /// Fault injection: panics inside the worker. Unit tests only, never
    /// in a build a user runs.
    #[cfg(test)]
    Crash,
}

/// What kind of job made a result. The serde names are stable: project
/// files store them, and files written before this type existed hold the
/// same strings.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum JobKind {
    #[serde(rename = "in-between")]
    Inbetween,
    #[serde(rename = "re-navigate")]
    Renavigate,
    #[serde(rename = "blend")]
    Blend,
    #[serde(rename = "swap")]
    Swap,
    #[serde(rename = "sample")]
    Sample,
    #[serde(rename = "retarget")]
    Retarget,
    #[serde(rename = "mirror")]
    Mirror,
    #[serde(rename = "reduce to keys")]
    ReduceKeys,
    #[cfg(test)]
    #[serde(rename = "crash")]
    Crash,
}

impl JobKind {
    /// The name shown to the user (and stored in project files).
    pub fn name(self) -> &'static str {
        match self {
            JobKind::Inbetween => "in-between",
            JobKind::Renavigate => "re-navigate",
            JobKind::Blend => "blend",
            JobKind::Swap => "swap",
            JobKind::Sample => "sample",
            JobKind::Retarget => "retarget",
            JobKind::Mirror => "mirror",
            JobKind::ReduceKeys => "reduce to keys",
            #[cfg(test)]
            JobKind::Crash => "crash",
        }
    }
}

/// Compares with the stored name, e.g. `kind == "in-between"`.
impl PartialEq<&str> for JobKind {
    fn eq(&self, other: &&str) -> bool {
        self.name() == *other
    }
}

impl std::fmt::Display for JobKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl Job {
    pub fn kind(&self) -> JobKind {
        match self {
            Job::Inbetween { .. } => JobKind::Inbetween,
            Job::Renavigate { .. } => JobKind::Renavigate,
            Job::Blend { .. } => JobKind::Blend,
            Job::Swap { .. } => JobKind::Swap,
            Job::Sample { .. } => JobKind::Sample,
            Job::Retarget { .. } => JobKind::Retarget,
            Job::Mirror { .. } => JobKind::Mirror,
            Job::ReduceKeys { .. } => JobKind::ReduceKeys,
            #[cfg(test)]
            Job::Crash => JobKind::Crash,
        }
    }
}

/// Why a job failed (sent to the UI as its message).
#[derive(Debug, thiserror::Error)]
pub enum JobError {
    #[error(transparent)]
    Prior(#[from] PriorError),
    #[error(transparent)]
    Inbetween(#[from] InbetweenError),
    #[error(transparent)]
    Renavigate(#[from] RenavError),
    #[error(transparent)]
    Reduce(#[from] crate::edit::reduce::ReduceError),
}

/// What the worker reports. `target` is the UI element the job belongs to.
#[derive(Clone)]
pub enum Event {
    Started {
        id: u64,
        target: String,
        what: JobKind,
    },
    Progress {
        id: u64,
        target: String,
        iter: usize,
        loss: f32,
        /// Which part of the job this is (name, answer, share of the whole).
        stage: Stage,
        motion: Option<Arc<Motion>>,
    },
    /// The result: the motion (for in-betweening, the keyed span spliced into the clip).
    Done {
        id: u64,
        target: String,
        motion: Arc<Motion>,
        loss: f32,
        alternatives: Vec<Arc<Motion>>,
        /// Something the user should know about the result (the energy
        /// became NaN and the last good result was kept).
        note: Option<String>,
    },
    Cancelled {
        id: u64,
        target: String,
    },
    Failed {
        id: u64,
        target: String,
        error: String,
    },
    /// The keys a [`Job::ReduceKeys`] found.
    KeysFound {
        id: u64,
        target: String,
        reduction: crate::edit::reduce::Reduction,
    },
    /// The model could not be (re)loaded; jobs fail until it can.
    ModelUnavailable {
        error: String,
    },
    /// The model loaded without a part it can do without (the key
    /// encoder): what the user should know.
    ModelWarning {
        warning: String,
    },
}
