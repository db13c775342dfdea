//! Random motions from the prior: z ~ N(0, I).

use candle_core::{Device, Tensor};
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};

use crate::model::prior::{Prior, PriorError};
use crate::motion::skeleton::Motion;

/// Codes drawn from the prior, seeded.
pub fn random_codes(prior: &Prior, n: usize, seed: u64) -> candle_core::Result<(Tensor, Tensor)> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let (zl, zg) = (prior.meta.config.z_local, prior.meta.config.z_global);
    let mut draw = |k: usize| -> Vec<f32> { (0..k).map(|_| StandardNormal.sample(&mut rng)).collect() };
    let l = Tensor::from_vec(draw(n * zl), (n, zl), &Device::Cpu)?;
    let g = Tensor::from_vec(draw(n * zg), (n, zg), &Device::Cpu)?;
    Ok((l, g))
}

/// One random motion of `frames` frames at `fps`.
pub fn sample(prior: &Prior, frames: usize, fps: f32, seed: u64) -> Result<Motion, PriorError> {
    let (zl, zg) = random_codes(prior, 1, seed)?;
    let d = prior.decode(&zl, &zg, frames, fps)?.remove(0);
    Ok(d.to_motion(&prior.rest_template(), &prior.meta.features))
}
