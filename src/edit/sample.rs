//! Random motions from the prior: codes drawn where real motions' codes
//! lie (the fitted [`LatentPrior`](crate::model::latent_prior::LatentPrior))
//! or, for comparison, from N(0, I).

use candle_core::{Device, Tensor};
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};

use crate::model::prior::{Prior, PriorError};
use crate::motion::skeleton::Motion;

/// Where random codes come from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum SampleFrom {
    /// The Gaussian fitted to the training codes (N(0, I) when the model has none).
    #[default]
    Data,
    /// The VAE's prior N(0, I).
    Prior,
}

/// Codes drawn from `from`, seeded.
pub fn codes_from(prior: &Prior, n: usize, seed: u64, from: SampleFrom) -> candle_core::Result<(Tensor, Tensor)> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    if let (SampleFrom::Data, Some(l)) = (from, &prior.latent) {
        return l.sample(n, &mut rng);
    }
    let (zl, zg) = (prior.meta.config.z_local, prior.meta.config.z_global);
    let mut draw = |k: usize| -> Vec<f32> { (0..k).map(|_| StandardNormal.sample(&mut rng)).collect() };
    let l = Tensor::from_vec(draw(n * zl), (n, zl), &Device::Cpu)?;
    let g = Tensor::from_vec(draw(n * zg), (n, zg), &Device::Cpu)?;
    Ok((l, g))
}

/// Codes from the default source, seeded.
pub fn random_codes(prior: &Prior, n: usize, seed: u64) -> candle_core::Result<(Tensor, Tensor)> {
    codes_from(prior, n, seed, SampleFrom::Data)
}

/// One random motion of `frames` frames at `fps`, codes from `from`.
/// Longer than one model window, it is a chain of windows with a code
/// each, every window starting where the previous one stands, cross-faded
/// over a second.
pub fn sample_from(prior: &Prior, frames: usize, fps: f32, seed: u64, from: SampleFrom) -> Result<Motion, PriorError> {
    let per = prior.window_frames(fps) + 1;
    if frames <= per {
        let (zl, zg) = codes_from(prior, 1, seed, from)?;
        let d = prior.decode(&zl, &zg, frames, fps)?.remove(0);
        return Ok(d.to_motion(&prior.rest_template(), &prior.meta.features));
    }
    let overlap = (fps * crate::edit::chain::MIN_OVERLAP_S).round() as usize;
    let starts = crate::edit::chain::chain_starts(frames, per, overlap);
    let (zl, zg) = codes_from(prior, starts.len(), seed, from)?;
    let mut out: Option<Motion> = None;
    for (i, &s) in starts.iter().enumerate() {
        let d = prior.decode(&zl.narrow(0, i, 1)?, &zg.narrow(0, i, 1)?, per.min(frames - s), fps)?.remove(0);
        let piece = d.to_motion(&prior.rest_template(), &prior.meta.features);
        match &mut out {
            None => out = Some(piece),
            Some(o) => crate::edit::chain::chain(o, piece, s, &prior.meta.features),
        }
    }
    out.ok_or(PriorError::NonFinite)
}

/// One random motion of `frames` frames at `fps` (default source).
pub fn sample(prior: &Prior, frames: usize, fps: f32, seed: u64) -> Result<Motion, PriorError> {
    sample_from(prior, frames, fps, seed, SampleFrom::Data)
}
