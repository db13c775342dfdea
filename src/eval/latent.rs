//! Fits the sampling distribution ([`LatentPrior`]) to a model's codes of
//! real motions: every whole training window of a clip folder (validation
//! clips are left out, as in training), encoded with the posterior mean.

use std::path::Path;

use crate::model::latent_prior::{self, LatentPrior};
use crate::model::prior::{Prior, PriorError};
use crate::motion::dataset::{self, DatasetError, WindowConfig};

#[derive(Debug, thiserror::Error)]
pub enum LatentFitError {
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    #[error("{0}:0: {1}")]
    Prior(String, PriorError),
    #[error("{0}:0: {1}")]
    Fit(String, latent_prior::FitError),
}

/// `bandwidth`: kernel width (see [`LatentPrior`]); `None` fits one Gaussian.
pub fn fit(prior: &Prior, dir: &Path, bandwidth: Option<f64>, progress: bool) -> Result<LatentPrior, LatentFitError> {
    let set = dataset::load_dir(dir, true)?;
    let name = dir.display().to_string();
    let cfg = WindowConfig { fps: prior.meta.fps, len: prior.window(), ..WindowConfig::default() };
    let fcfg = &prior.meta.features;
    let mut windows = Vec::new();
    for (clip, m) in set.names.iter().zip(&set.motions) {
        if dataset::is_validation(clip) {
            continue;
        }
        if let Err(e) = prior.check(m) {
            eprintln!("warning: skipped {clip}: {e}");
            continue;
        }
        let m = if (m.fps - cfg.fps).abs() > 1e-3 { m.resample(cfg.fps) } else { m.clone() };
        if m.frames() < 2 {
            continue;
        }
        for s in dataset::window_starts(m.frames(), &cfg) {
            let (w, valid) = dataset::window(&m, s, (s + cfg.len).min(m.frames()), cfg.len, fcfg);
            // Only whole windows: a short clip's code holds its last pose for
            // the rest of the window (training pads it so), and a sample must
            // move for as long as it is decoded.
            if valid == cfg.len {
                windows.push(w);
            }
        }
    }
    let bar = if progress { indicatif::ProgressBar::new(windows.len() as u64) } else { indicatif::ProgressBar::hidden() };
    let (zl, zg) = (prior.meta.config.z_local, prior.meta.config.z_global);
    let mut codes = Vec::with_capacity(windows.len());
    for batch in windows.chunks(64) {
        let (l, g) = prior.encode(batch).map_err(|e| LatentFitError::Prior(name.clone(), e))?;
        let to_rows = |t: candle_core::Tensor| t.to_vec2::<f32>().map_err(|e| LatentFitError::Prior(name.clone(), PriorError::Candle(e)));
        for (mut a, b) in to_rows(l)?.into_iter().zip(to_rows(g)?) {
            a.extend(b);
            codes.push(a);
        }
        bar.inc(batch.len() as u64);
    }
    bar.finish_and_clear();
    LatentPrior::fit(&codes, zl, zg, prior.meta.epoch, bandwidth).map_err(|e| LatentFitError::Fit(name, e))
}
