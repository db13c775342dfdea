//! What an in-between is asked for: where its optimisation starts, the
//! schedules from each start, the root stage, alternatives and the passes
//! after the solve.

use super::cache::WindowCache;
use super::types::WarmStart;
use crate::edit::tto::{self, TtoConfig};

/// Iterations of the root stage by default. Measured on the validation
/// clips (keys every 20 frames, `nemf eval inbetween --gaps 20 --root-iters
/// N`): 20 iterations gave the foot skating and position error of 100
/// (FS 1.15 vs 1.16 cm/frame, 2.53 vs 2.48 cm; none: 1.22, 2.93) at a fifth
/// of the cost.
pub const ROOT_ITERS: usize = 20;

/// Root-stage iterations after the key encoder's start. Measured on 24
/// validation windows (`nemf eval inbetween --data data/val --gaps 10,20
/// --max-windows 24 --root-iters N`): position error at gap 20 2.33 / 2.27
/// / 2.22 cm with 0 / 5 / 20 (SLERP 5.00). With the predictor's gradient
/// taken at every second of them ([`ROOT_GRADIENT_EVERY`]), 6 cost what 3
/// exact ones do.
pub const POLISH_ROOT_ITERS: usize = 6;

/// The root stage takes the predictor's gradient (the decoder and the
/// predictor over every frame, forward and backward: ~10 polish
/// iterations' cost) at every this many of its iterations and holds
/// L_trans linear between. On the tuning split (`nemf eval inbetween --data
/// data/tune --mode keyframe|clip --root-iters R --root-gradient-every N`)
/// 6 iterations at every 2nd leave FID, foot skating and position error
/// level with 5 exact ones (within 2.5 % at every gap of both modes), 5 at
/// every 5th (one gradient) do not (FID 8.1 against 5.2 at keyframe gap 20).
pub const ROOT_GRADIENT_EVERY: usize = 2;

/// Where the optimisation of an in-between starts.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Start {
    /// The learned key encoder's codes, then [`InbetweenConfig::polish`];
    /// a prior without a usable encoder runs [`InbetweenConfig::tto`] from the SLERP.
    #[default]
    Learned,
    /// The VAE's code of the SLERP in-between, then [`InbetweenConfig::tto`].
    Slerp,
}

#[derive(Clone, Debug)]
pub struct InbetweenConfig {
    pub fps: f32,
    pub alternatives: usize,
    /// The full schedule, from the SLERP's code.
    pub tto: TtoConfig,
    /// The short schedule, from the key encoder's codes.
    pub polish: TtoConfig,
    pub start: Start,
    /// Iterations of a second stage that adds λ_trans L_trans on the keyed
    /// root positions, with the global motion predictor in the loop (about
    /// 10× the cost of a first-stage iteration; 0 turns it off).
    pub root_iters: usize,
    /// The root stage's iterations after the key encoder's start (the main
    /// answer only; its codes are close, and the stage costs ~10 polish
    /// iterations each).
    pub polish_root_iters: usize,
    /// The root stage's predictor gradient is taken at every this many of
    /// its iterations, L_trans held linear about it between (0 or 1: the
    /// exact term at each; [`ROOT_GRADIENT_EVERY`]).
    pub root_gradient_every: usize,
    /// Spread of the perturbed starts for alternatives.
    pub sigma: f32,
    pub seed: u64,
    /// Skip the answers before this one (the studio shows answer 0 first and
    /// asks for the alternatives 1.. in a second job; they come out the same
    /// as in one run, the perturbations being drawn in answer order).
    pub first_answer: usize,
    /// Keep a foot that two neighbouring full keys show planted on one spot
    /// planted between them (`edit::footlock::lock_between_keys`).
    pub lock_planted_feet: bool,
    /// Re-time the root path between root keys by the stance foot
    /// (`edit::plant::plant_root`), so the body moves at the pace its feet step.
    pub plant_root: bool,
    /// Pin the stance foot and lift a foot dragged along the floor
    /// (`edit::footlock::clean`, the key frames untouched), last.
    pub foot_cleanup: bool,
    /// Solve keys that walk backwards played backwards
    /// ([`super::reverse::travels_backward`]), where they are a forward walk.
    pub reverse_backward: bool,
    /// The codes of the result this solve replaces (an edited key): tried
    /// beside the fresh start, and used with [`InbetweenConfig::warm_polish`]
    /// where they fit the new keys better. One model window only.
    pub warm: Option<WarmStart>,
    /// The schedule from a warm start.
    pub warm_polish: TtoConfig,
    /// Windows of long spans solved before (the studio's worker keeps one, so
    /// an edit re-solves only the windows it touches); None: none kept.
    pub cache: Option<std::sync::Arc<std::sync::Mutex<WindowCache>>>,
}

impl Default for InbetweenConfig {
    fn default() -> Self {
        InbetweenConfig {
            fps: 30.0,
            alternatives: 1,
            tto: TtoConfig::default(),
            polish: TtoConfig::polish(tto::POLISH_ITERS),
            start: Start::Learned,
            root_iters: ROOT_ITERS,
            polish_root_iters: POLISH_ROOT_ITERS,
            root_gradient_every: ROOT_GRADIENT_EVERY,
            sigma: 0.5,
            seed: 0,
            first_answer: 0,
            lock_planted_feet: true,
            plant_root: true,
            foot_cleanup: true,
            reverse_backward: true,
            warm: None,
            warm_polish: TtoConfig::polish(WARM_ITERS),
            cache: None,
        }
    }
}

/// Polish iterations from a warm start: the previous answer differs from
/// the new one by the edit alone.
pub const WARM_ITERS: usize = 40;

impl InbetweenConfig {
    /// `iters` root-stage iterations whichever start runs (None: each's own).
    pub fn root_iterations(mut self, iters: Option<usize>) -> Self {
        if let Some(n) = iters {
            self.root_iters = n;
            self.polish_root_iters = n;
        }
        self
    }

    /// The root stage's predictor gradient at every `n`th iteration (None: [`ROOT_GRADIENT_EVERY`]).
    pub fn root_gradient(mut self, n: Option<usize>) -> Self {
        if let Some(n) = n {
            self.root_gradient_every = n;
        }
        self
    }

    /// `iters` iterations whichever start runs (None: each schedule's own).
    pub fn iterations(mut self, iters: Option<usize>) -> Self {
        if let Some(n) = iters {
            self.tto.iters = n;
            self.polish = TtoConfig { report_every: self.polish.report_every, ..TtoConfig::polish(n) };
        }
        self
    }
}
