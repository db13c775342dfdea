//! Training of the VAE (`nemf train`) and the global motion predictor
//! (`nemf train-gmp`): one epoch loop for both ([`epoch`]), CSV log,
//! validation every epoch, atomic checkpoints with optimiser moments,
//! resumable after a kill, deterministic seeds.
//!
//! Checkpoints live in `OUT/epoch-NNNN/`; `OUT/latest` names the newest and is
//! replaced atomically only after the folder is complete, so a kill at any
//! moment leaves the previous checkpoint usable.

mod checkpoints;
mod epoch;
mod gmp;
mod keys;
mod profile;
mod vae;

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::checkpoint::{self, WeightsError};
use super::gmp::GmpConfig;
use super::nemf::{Config, Preset};
use super::prior::PriorError;
use crate::motion::dataset::{DatasetError, WindowConfig};

pub use gmp::{integrate, train_gmp};
pub use keys::{Pattern, draw_pattern, train_keys};
pub use profile::profile_step;
pub use vae::train;

/// Why training (or an export) stopped; file errors name the file.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    #[error("{path}:0: cannot {what}: {source}")]
    Io { path: String, what: &'static str, source: std::io::Error },
    #[error("{0}:{1}: invalid JSON: {2}")]
    Json(String, usize, serde_json::Error),
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    #[error(transparent)]
    Weights(#[from] WeightsError),
    #[error(transparent)]
    Prior(#[from] PriorError),
    #[error("computation failed: {0}")]
    Candle(#[from] candle_core::Error),
    #[error("{0}:0: no clip could be read")]
    NoClips(String),
    #[error("the loss diverged: {skipped} non-finite steps in epoch {epoch}; the last good checkpoint is kept")]
    Diverged { epoch: usize, skipped: usize },
    #[error("cannot mirror the training clips: {0}")]
    Mirror(String),
}

/// `map_err` helper: an I/O failure on `path` while trying to `what`.
fn io_err(path: &Path, what: &'static str) -> impl FnOnce(std::io::Error) -> TrainError {
    let path = path.display().to_string();
    move |source| TrainError::Io { path, what, source }
}

/// `map_err` helper: bad JSON in `path`.
fn json_err(path: &Path) -> impl FnOnce(serde_json::Error) -> TrainError {
    let path = path.display().to_string();
    move |e| TrainError::Json(path, e.line(), e)
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(default)]
pub struct TrainConfig {
    /// `cpu` (default) or `paper`.
    pub preset: Preset,
    /// Overrides the preset entirely when given.
    pub model: Option<Config>,
    pub gmp: Option<GmpConfig>,
    pub epochs: usize,
    pub batch: usize,
    /// Decoder time samples per window and step (the decoder is continuous in t).
    pub frames_per_window: usize,
    pub lr: f64,
    pub weight_decay: f64,
    pub kl_min: f64,
    pub kl_max: f64,
    /// Cyclical KL annealing period; the weight ramps over its first half.
    pub kl_cycle_epochs: usize,
    pub seed: u64,
    pub window: WindowConfig,
    /// Use at most this many training windows (quick runs and tests).
    pub max_windows: Option<usize>,
    /// Global motion predictor only: also train (and validate) on the local
    /// motion this prior reconstructs, which is what the predictor sees at
    /// inference; trained on ground truth alone it drifted ~1 m per window.
    pub gmp_decoded_from: Option<PathBuf>,
    /// Global motion predictor only: Gaussian noise of this standard
    /// deviation (normalised input units) added to every training input, so
    /// the predictor does not turn tiny changes of the local motion (bf16
    /// decodes, a small edit) into centimetres of root path. 0: none.
    pub gmp_input_noise: f32,
    /// Global motion predictor only: also train on every training clip
    /// played backwards (see [`crate::model::data::prepare_with`]).
    pub gmp_reversed: bool,
    /// Global motion predictor only: also train on every training clip
    /// mirrored left for right (see [`crate::model::data::Augment`]).
    pub gmp_mirrored: bool,
    /// Global motion predictor with `gmp_decoded_from` only: train on the
    /// reconstructions alone, not beside the ground truth (half the windows).
    pub gmp_decoded_only: bool,
    /// VAE only: also train on every training clip played backwards. The
    /// data holds 13 backward walks among 2785 clips; a forward walk played
    /// backwards keeps its contacts (a planted foot stays planted) and
    /// teaches the prior the backward step it otherwise barely knows.
    pub reversed: bool,
    /// Key encoder only: the prior whose codes it learns to produce (its
    /// decoder is frozen in the loss); default `--init`, else `assets/`.
    pub keys_prior: Option<PathBuf>,
    /// Key encoder only: a fresh run starts from the prior's VAE encoders
    /// even when a key encoder is shipped beside the prior.
    pub keys_from_vae: bool,
    /// Key encoder only: draw the gaps of regular keys and clip contexts
    /// log-uniformly over 5–120 frames (short gaps as often as long ones on
    /// a log scale) instead of uniformly; validation keeps the uniform draw.
    pub keys_short_gaps: bool,
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            preset: Preset::Cpu,
            model: None,
            gmp: None,
            epochs: 1000,
            batch: 16,
            frames_per_window: 32,
            lr: 1e-4,
            weight_decay: 1e-4,
            kl_min: 1e-7,
            kl_max: 1e-5,
            kl_cycle_epochs: 50,
            seed: 1234,
            window: WindowConfig::default(),
            max_windows: None,
            gmp_decoded_from: None,
            gmp_input_noise: 0.0,
            gmp_reversed: false,
            gmp_mirrored: false,
            gmp_decoded_only: false,
            reversed: false,
            keys_prior: None,
            keys_from_vae: false,
            keys_short_gaps: false,
        }
    }
}

impl TrainConfig {
    pub fn load(path: Option<&Path>) -> Result<Self, TrainError> {
        match path {
            None => Ok(TrainConfig::default()),
            Some(p) => {
                let s = std::fs::read_to_string(p).map_err(io_err(p, "read"))?;
                serde_json::from_str(&s).map_err(json_err(p))
            }
        }
    }

    fn kl_weight(&self, epoch_f: f64) -> f64 {
        let cycle = self.kl_cycle_epochs.max(1) as f64;
        let phase = (epoch_f % cycle) / (cycle * 0.5);
        self.kl_min + (self.kl_max - self.kl_min) * phase.min(1.0)
    }
}

pub struct TrainArgs {
    pub data: PathBuf,
    pub out: PathBuf,
    pub config: TrainConfig,
    pub resume: bool,
    /// Start from these weights (e.g. the shipped model) when not resuming.
    pub init: Option<PathBuf>,
    /// Stop after this many epochs in this run.
    pub run_epochs: Option<usize>,
}

/// Which network a checkpoint folder or an assets file holds: the stem of
/// its `STEM.safetensors` / `STEM.json`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Stem {
    /// The VAE (`nemf.*`).
    Nemf,
    /// The global motion predictor (`gmp.*`).
    Gmp,
    /// The key encoder (`keys.*`).
    Keys,
}

impl Stem {
    pub fn name(self) -> &'static str {
        match self {
            Stem::Nemf => "nemf",
            Stem::Gmp => "gmp",
            Stem::Keys => "keys",
        }
    }
}

/// Copies a checkpoint's weights (as f16) and description into `assets/`.
pub fn export(ckpt: &Path, assets: &Path, stem: Stem) -> Result<(), TrainError> {
    let stem = stem.name();
    let tensors = checkpoint::read_tensors(&ckpt.join(format!("{stem}.safetensors")))?;
    std::fs::create_dir_all(assets).map_err(io_err(assets, "create the folder"))?;
    let weights = assets.join(format!("{stem}.safetensors"));
    checkpoint::save_tensors(&tensors, &weights, true).map_err(io_err(&weights, "write"))?;
    let src = ckpt.join(format!("{stem}.json"));
    let meta = std::fs::read(&src).map_err(io_err(&src, "read"))?;
    let dst = assets.join(format!("{stem}.json"));
    crate::atomic_file::write(&dst, &meta).map_err(io_err(&dst, "write"))?;
    Ok(())
}
