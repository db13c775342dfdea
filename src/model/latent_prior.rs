//! Where random codes come from. With the paper's small KL weight the
//! posteriors of real motions do not fill N(0, I), so codes drawn from it
//! decode to motions unlike the data. Instead the distribution of the
//! posterior means of the training windows is modelled — (z_l, z_g)
//! jointly, so the root-orientation code stays consistent with the local
//! one — either as one full-covariance Gaussian (μ + L·ε, L the Cholesky
//! factor of Σ) or as a kernel density: a training code picked at random
//! plus h·L·ε, a mixture of one Gaussian per window with the shared
//! covariance h²Σ. The data's codes form clusters (walks, runs, dances…)
//! that one Gaussian bridges with codes no real motion has; the kernel
//! density stays near them. Shipped beside the model as
//! `latent.safetensors` + `latent.json`.

use std::collections::HashMap;
use std::path::Path;

use candle_core::{Device, Tensor};
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use super::checkpoint::{self, WeightsError};

/// Covariance shrinkage toward its diagonal (keeps the factor well
/// conditioned in directions the training codes barely span).
pub const SHRINK: f64 = 0.02;

/// How the fit was made (the `.json` beside the weights).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct LatentMeta {
    pub z_local: usize,
    pub z_global: usize,
    /// Training windows whose posterior means were fitted.
    pub windows: usize,
    pub shrink: f64,
    /// The model's epoch the codes came from (must match the shipped model).
    pub model_epoch: usize,
    /// Kernel width h in units of the data's covariance; `None`: one Gaussian.
    #[serde(default)]
    pub bandwidth: Option<f64>,
}

/// A Gaussian over [z_l, z_g].
#[derive(Clone, Debug)]
pub struct LatentPrior {
    pub meta: LatentMeta,
    mean: Vec<f64>,
    /// Lower-triangular Cholesky factor of the covariance, row-major d × d.
    chol: Vec<f64>,
    /// The training codes (n × d), kernel centres when `meta.bandwidth` is set.
    centres: Vec<f32>,
}

impl checkpoint::CheckedMeta for LatentMeta {
    /// Sizes within the model limits, numbers finite (before the tensors are read).
    fn check(&self) -> Result<(), String> {
        use checkpoint::limits::MAX_CODE;
        for (f, v) in [("z_local", self.z_local), ("z_global", self.z_global)] {
            if v == 0 || v > MAX_CODE {
                return Err(format!("{f} = {v}, expected 1..={MAX_CODE}"));
            }
        }
        if self.windows > 10_000_000 {
            return Err(format!("windows = {}, expected at most 10000000", self.windows));
        }
        if !self.shrink.is_finite() || self.bandwidth.is_some_and(|h| !(h.is_finite() && h > 0.0)) {
            return Err("shrink and bandwidth must be finite (bandwidth positive)".into());
        }
        Ok(())
    }
}

#[derive(Debug, thiserror::Error)]
pub enum FitError {
    #[error("need at least 2 codes to fit, got {0}")]
    TooFew(usize),
    #[error("code {0} has {1} values, expected {2}")]
    Dimension(usize, usize, usize),
    #[error("the covariance is not positive definite (a code holds NaN or infinite values?)")]
    NotPositive,
}

impl LatentPrior {
    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// Fits mean and shrunk covariance to `codes` ([z_l | z_g] rows); with
    /// `bandwidth` h the codes are kept as kernel centres.
    pub fn fit(codes: &[Vec<f32>], z_local: usize, z_global: usize, model_epoch: usize, bandwidth: Option<f64>) -> Result<LatentPrior, FitError> {
        let d = z_local + z_global;
        let n = codes.len();
        if n < 2 {
            return Err(FitError::TooFew(n));
        }
        if let Some((i, c)) = codes.iter().enumerate().find(|(_, c)| c.len() != d) {
            return Err(FitError::Dimension(i, c.len(), d));
        }
        let mut mean = vec![0f64; d];
        for c in codes {
            for (m, &v) in mean.iter_mut().zip(c) {
                *m += v as f64 / n as f64;
            }
        }
        let mut cov = vec![0f64; d * d];
        let mut centred = vec![0f64; d];
        for c in codes {
            for (x, (&v, m)) in centred.iter_mut().zip(c.iter().zip(&mean)) {
                *x = v as f64 - m;
            }
            for i in 0..d {
                let xi = centred[i];
                let row = &mut cov[i * d..i * d + i + 1];
                for (r, &xj) in row.iter_mut().zip(&centred[..=i]) {
                    *r += xi * xj;
                }
            }
        }
        for i in 0..d {
            for j in 0..=i {
                let v = cov[i * d + j] / (n - 1) as f64 * if i == j { 1.0 } else { 1.0 - SHRINK };
                cov[i * d + j] = v;
                cov[j * d + i] = v;
            }
        }
        let chol = cholesky(&cov, d).ok_or(FitError::NotPositive)?;
        let centres = if bandwidth.is_some() { codes.iter().flatten().copied().collect() } else { Vec::new() };
        Ok(LatentPrior { meta: LatentMeta { z_local, z_global, windows: n, shrink: SHRINK, model_epoch, bandwidth }, mean, chol, centres })
    }

    /// `n` codes μ + L·ε, as (z_l (n × z_local), z_g (n × z_global)).
    pub fn sample(&self, n: usize, rng: &mut impl rand::Rng) -> candle_core::Result<(Tensor, Tensor)> {
        let d = self.dim();
        let (dl, dg) = (self.meta.z_local, self.meta.z_global);
        let (mut zl, mut zg) = (Vec::with_capacity(n * dl), Vec::with_capacity(n * dg));
        let mut eps = vec![0f64; d];
        let mut centre = self.mean.clone();
        let scale = self.meta.bandwidth.unwrap_or(1.0);
        let windows = self.centres.len() / d.max(1);
        for _ in 0..n {
            if self.meta.bandwidth.is_some() && windows > 0 {
                let k = rng.gen_range(0..windows);
                for (c, &v) in centre.iter_mut().zip(&self.centres[k * d..(k + 1) * d]) {
                    *c = v as f64;
                }
            }
            for e in eps.iter_mut() {
                *e = StandardNormal.sample(rng);
            }
            for i in 0..d {
                let row = &self.chol[i * d..i * d + i + 1];
                let v = centre[i] + scale * row.iter().zip(&eps[..=i]).map(|(l, e)| l * e).sum::<f64>();
                if i < dl { zl.push(v as f32) } else { zg.push(v as f32) }
            }
        }
        Ok((Tensor::from_vec(zl, (n, dl), &Device::Cpu)?, Tensor::from_vec(zg, (n, dg), &Device::Cpu)?))
    }

    /// Writes `DIR/latent.safetensors` and `DIR/latent.json`.
    pub fn save(&self, dir: &Path) -> std::io::Result<()> {
        let d = self.dim();
        let dev = Device::Cpu;
        let to = |v: &[f64], shape: Vec<usize>| Tensor::from_vec(v.iter().map(|&x| x as f32).collect::<Vec<_>>(), shape, &dev).map_err(std::io::Error::other);
        let mut tensors = HashMap::from([("mean".to_string(), to(&self.mean, vec![d])?), ("chol".to_string(), to(&self.chol, vec![d, d])?)]);
        if !self.centres.is_empty() {
            let c = Tensor::from_vec(self.centres.clone(), (self.centres.len() / d, d), &dev).map_err(std::io::Error::other)?;
            tensors.insert("centres".into(), c);
        }
        // f16 halves the file; sampling noise does not need more digits.
        checkpoint::save_tensors(&tensors, &dir.join("latent.safetensors"), true)?;
        checkpoint::write_json(&dir.join("latent.json"), &self.meta)
    }

    /// Reads what [`LatentPrior::save`] wrote; `Ok(None)` when `dir` has none.
    pub fn load(dir: &Path) -> Result<Option<LatentPrior>, WeightsError> {
        let (w, j) = (dir.join("latent.safetensors"), dir.join("latent.json"));
        if !w.exists() && !j.exists() {
            return Ok(None);
        }
        let meta: LatentMeta = checkpoint::read_meta(&j)?;
        let t = checkpoint::read_tensors(&w)?;
        let path = w.display().to_string();
        let d = meta.z_local + meta.z_global;
        let get = |name: &str, want: Vec<usize>| -> Result<Vec<f32>, WeightsError> {
            checkpoint::checked_f32(&t, name, Some(&want), &path)?
                .flatten_all()
                .and_then(|f| f.to_vec1())
                .map_err(|e| WeightsError::Format { path: path.clone(), msg: e.to_string() })
        };
        let wide = |v: Vec<f32>| v.into_iter().map(f64::from).collect();
        let centres = if meta.bandwidth.is_some() { get("centres", vec![meta.windows, d])? } else { Vec::new() };
        Ok(Some(LatentPrior { mean: wide(get("mean", vec![d])?), chol: wide(get("chol", vec![d, d])?), centres, meta }))
    }
}

/// Lower-triangular L with L·Lᵀ = a (d × d, symmetric); None unless positive definite.
fn cholesky(a: &[f64], d: usize) -> Option<Vec<f64>> {
    let mut l = vec![0f64; d * d];
    for i in 0..d {
        for j in 0..=i {
            let s: f64 = (0..j).map(|k| l[i * d + k] * l[j * d + k]).sum();
            if i == j {
                let v = a[i * d + i] - s;
                if !(v > 0.0 && v.is_finite()) {
                    return None;
                }
                l[i * d + j] = v.sqrt();
            } else {
                l[i * d + j] = (a[i * d + j] - s) / l[j * d + j];
            }
        }
    }
    Some(l)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn cholesky_reproduces_the_matrix() {
        let a = [4.0, 2.0, 0.6, 2.0, 2.0, 0.5, 0.6, 0.5, 3.0];
        let l = cholesky(&a, 3).unwrap();
        for i in 0..3 {
            for j in 0..3 {
                let v: f64 = (0..3).map(|k| l[i * 3 + k] * l[j * 3 + k]).sum();
                assert!((v - a[i * 3 + j]).abs() < 1e-12);
            }
        }
        assert!(cholesky(&[1.0, 2.0, 2.0, 1.0], 2).is_none(), "indefinite");
    }

    #[test]
    fn samples_have_the_fitted_mean_and_correlation() {
        // Codes on a correlated 3-d Gaussian (z_l 2-d, z_g 1-d): z_g = z_l[0] + noise.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let codes: Vec<Vec<f32>> = (0..4000)
            .map(|_| {
                let a: f32 = StandardNormal.sample(&mut rng);
                let b: f32 = StandardNormal.sample(&mut rng);
                let c: f32 = StandardNormal.sample(&mut rng);
                vec![5.0 + a, -1.0 + 0.5 * b, a + 0.1 * c]
            })
            .collect();
        let p = LatentPrior::fit(&codes, 2, 1, 0, None).unwrap();
        let (zl, zg) = p.sample(4000, &mut rng).unwrap();
        let zl: Vec<Vec<f32>> = zl.to_vec2().unwrap();
        let zg: Vec<Vec<f32>> = zg.to_vec2().unwrap();
        let mean0 = zl.iter().map(|r| r[0] as f64).sum::<f64>() / 4000.0;
        let mean1 = zl.iter().map(|r| r[1] as f64).sum::<f64>() / 4000.0;
        assert!((mean0 - 5.0).abs() < 0.08 && (mean1 + 1.0).abs() < 0.05, "{mean0} {mean1}");
        // z_g follows z_l[0] (correlation ~0.99), which independent draws would lose.
        let cov = zl.iter().zip(&zg).map(|(l, g)| (l[0] as f64 - mean0) * g[0] as f64).sum::<f64>() / 4000.0;
        assert!(cov > 0.85, "cov {cov}");
    }

    #[test]
    fn fits_survive_a_save_and_load() {
        let codes: Vec<Vec<f32>> = (0..50).map(|i| vec![i as f32, (i * i % 7) as f32, (i % 3) as f32]).collect();
        let p = LatentPrior::fit(&codes, 2, 1, 4, Some(0.1)).unwrap();
        let dir = tempfile::tempdir().unwrap();
        p.save(dir.path()).unwrap();
        let q = LatentPrior::load(dir.path()).unwrap().unwrap();
        assert_eq!(q.meta.windows, 50);
        assert!(q.mean.iter().zip(&p.mean).all(|(a, b)| (a - b).abs() < 1e-2 * b.abs().max(1.0)));
        assert_eq!(q.centres.len(), 150);
        // Kernel samples stay near a training code.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let (zl, _) = q.sample(20, &mut rng).unwrap();
        for r in zl.to_vec2::<f32>().unwrap() {
            assert!(codes.iter().any(|c| (c[0] - r[0]).abs() < 3.0 && (c[1] - r[1]).abs() < 2.0), "{r:?}");
        }
        assert!(LatentPrior::load(&dir.path().join("none")).unwrap().is_none());
        assert!(matches!(LatentPrior::fit(&codes[..1], 2, 1, 0, None), Err(FitError::TooFew(1))));
    }
}
