//! Motion feature extractor for FID and Diversity (supplement §2.4): an
//! autoencoder over 64-frame windows of local *and* global motion (the VAE's
//! features plus root orientation and root velocity/height), whose bottleneck
//! is the feature vector. Its weights, input normaliser and the feature
//! statistics of the training set ship in `assets/fid.*`, so `eval sample`
//! needs no data.

use std::path::{Path, PathBuf};

use candle_core::{DType, Device, Module, Tensor};
use candle_nn::{Linear, VarBuilder, VarMap};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use serde::{Deserialize, Serialize};

use crate::model::adam::Adam;
use crate::model::checkpoint::{self, WeightsError};
use crate::model::init;
use crate::model::skelconv::{Conv, ConvResBlock};
use crate::motion::Motion;
use crate::motion::dataset::{self, WindowConfig, Windows};
use crate::motion::features::{FeatureConfig, Normalizer, STD_FLOOR};
use crate::motion::skeleton::Skeleton;

pub const WINDOW: usize = 64;

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct FidConfig {
    pub dim_in: usize,
    pub channels: usize,
    pub feature: usize,
}

/// Three stride-2 residual conv blocks (64 → 8 frames), a linear bottleneck,
/// and the mirror image with nearest-neighbour upsampling.
pub struct FidAe {
    enc: Vec<ConvResBlock>,
    fc_e: Linear,
    fc_d: Linear,
    dec: Vec<ConvResBlock>,
    out: Conv,
    cfg: FidConfig,
}

const LEVELS: usize = 3;

impl FidAe {
    pub fn load(vb: VarBuilder, cfg: &FidConfig) -> candle_core::Result<FidAe> {
        let c = cfg.channels;
        let t = WINDOW >> LEVELS;
        let mut enc = Vec::new();
        let mut dec = Vec::new();
        for i in 0..LEVELS {
            enc.push(ConvResBlock::load(vb.pp(format!("enc.{i}")), if i == 0 { cfg.dim_in } else { c }, c, 4, 2)?);
            dec.push(ConvResBlock::load(vb.pp(format!("dec.{i}")), c, c, 3, 1)?);
        }
        Ok(FidAe {
            enc,
            fc_e: candle_nn::linear(t * c, cfg.feature, vb.pp("fc_e"))?,
            fc_d: candle_nn::linear(cfg.feature, t * c, vb.pp("fc_d"))?,
            dec,
            out: Conv::load(vb.pp("out"), c, cfg.dim_in, 1, 1, None)?,
            cfg: cfg.clone(),
        })
    }

    /// (B, 64, D) normalised windows → (B, F) features.
    pub fn encode(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        let mut h = x.clone();
        for b in &self.enc {
            h = b.forward(&h)?;
        }
        self.fc_e.forward(&h.flatten_from(1)?)
    }

    pub fn decode(&self, z: &Tensor) -> candle_core::Result<Tensor> {
        let b = z.dim(0)?;
        let (t, c) = (WINDOW >> LEVELS, self.cfg.channels);
        let mut h = self.fc_d.forward(z)?.reshape((b, t, c))?;
        for (i, blk) in self.dec.iter().enumerate() {
            let len = t << (i + 1);
            h = h.unsqueeze(2)?.repeat((1, 1, 2, 1))?.reshape((b, len, c))?;
            h = blk.forward(&h)?;
        }
        self.out.forward(&h)
    }

    pub fn forward(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        self.decode(&self.encode(x)?)
    }
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct FidMeta {
    pub config: FidConfig,
    pub features: FeatureConfig,
    pub norm: Normalizer,
    pub skeleton: Skeleton,
    pub fps: f32,
    pub epoch: usize,
    pub val_loss: f32,
    /// Feature statistics of the training windows (FID's reference set).
    pub reference_mean: Vec<f64>,
    pub reference_cov: Vec<f64>,
    pub reference_windows: usize,
}

fn window_cfg(stride: usize, fps: f32) -> WindowConfig {
    WindowConfig { len: WINDOW, stride, min_len: WINDOW, fps }
}

/// Per-frame rows [local J×15 | root 6D | root velocity + height] of every window.
fn rows(w: &Windows) -> Vec<f32> {
    let n = w.count();
    let dl = w.x.len() / (n * WINDOW).max(1);
    let mut out = Vec::with_capacity(n * WINDOW * (dl + 10));
    for i in 0..n * WINDOW {
        out.extend_from_slice(&w.x[i * dl..(i + 1) * dl]);
        out.extend_from_slice(&w.root_orient[i * 6..(i + 1) * 6]);
        out.extend_from_slice(&w.global[i * 4..(i + 1) * 4]);
    }
    out
}

/// Normalises rows for the extractor, with every feature that is constant in
/// the training data (its std at the normaliser's floor: the hips' own
/// channels, the off-axis components of the rig's hinge knees and elbows) set
/// to zero. The extractor only ever saw them constant, so they tell it
/// nothing; divided by the floor, a decoder's sub-degree off-axis knee
/// rotation became tens of standard deviations and doubled a sample set's
/// FID (41 → 21 on the validation clips, the real clips' own floor unchanged).
fn normalise(norm: &Normalizer, rows: &mut [f32]) {
    norm.apply(rows);
    let constant: Vec<usize> = norm.std.iter().enumerate().filter(|(_, s)| **s <= STD_FLOOR * 1.0001).map(|(i, _)| i).collect();
    for r in rows.chunks_exact_mut(norm.std.len().max(1)) {
        for &i in &constant {
            r[i] = 0.0;
        }
    }
}

fn encode_windows(ae: &FidAe, norm: &Normalizer, w: &Windows) -> candle_core::Result<Vec<Vec<f64>>> {
    let n = w.count();
    let d = ae.cfg.dim_in;
    let mut r = rows(w);
    normalise(norm, &mut r);
    let mut out = Vec::with_capacity(n);
    for start in (0..n).step_by(256) {
        let b = (n - start).min(256);
        let x = Tensor::from_slice(&r[start * WINDOW * d..(start + b) * WINDOW * d], (b, WINDOW, d), &Device::Cpu)?;
        out.extend(ae.encode(&x)?.to_dtype(DType::F64)?.to_vec2::<f64>()?);
    }
    Ok(out)
}

/// Mean and (unbiased) covariance of feature vectors.
pub fn stats(feats: &[Vec<f64>]) -> (Vec<f64>, Vec<f64>) {
    let n = feats.len();
    let d = feats.first().map_or(0, |f| f.len());
    let mut mu = vec![0.0; d];
    for f in feats {
        for (m, v) in mu.iter_mut().zip(f) {
            *m += v / n as f64;
        }
    }
    let mut cov = vec![0.0; d * d];
    for f in feats {
        for i in 0..d {
            let a = f[i] - mu[i];
            for j in i..d {
                cov[i * d + j] += a * (f[j] - mu[j]);
            }
        }
    }
    let denom = (n.max(2) - 1) as f64;
    for i in 0..d {
        for j in i..d {
            let v = cov[i * d + j] / denom;
            cov[i * d + j] = v;
            cov[j * d + i] = v;
        }
    }
    (mu, cov)
}

/// Eigen-decomposition of a symmetric matrix by cyclic Jacobi rotations:
/// (eigenvalues, eigenvectors as columns of a row-major matrix).
pub fn sym_eig(a: &[f64], n: usize) -> (Vec<f64>, Vec<f64>) {
    let mut a = a.to_vec();
    let mut v = vec![0.0; n * n];
    for i in 0..n {
        v[i * n + i] = 1.0;
    }
    let scale: f64 = a.iter().map(|x| x * x).sum::<f64>().sqrt().max(1e-300);
    for _sweep in 0..60 {
        let off: f64 = (0..n).flat_map(|i| (0..n).filter(move |&j| j != i).map(move |j| (i, j))).map(|(i, j)| a[i * n + j] * a[i * n + j]).sum::<f64>().sqrt();
        if off <= 1e-13 * scale {
            break;
        }
        for p in 0..n {
            for q in p + 1..n {
                let apq = a[p * n + q];
                if apq.abs() < 1e-300 {
                    continue;
                }
                let theta = (a[q * n + q] - a[p * n + p]) / (2.0 * apq);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let t = if theta == 0.0 { 1.0 } else { t };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for k in 0..n {
                    let (akp, akq) = (a[k * n + p], a[k * n + q]);
                    a[k * n + p] = c * akp - s * akq;
                    a[k * n + q] = s * akp + c * akq;
                }
                for k in 0..n {
                    let (apk, aqk) = (a[p * n + k], a[q * n + k]);
                    a[p * n + k] = c * apk - s * aqk;
                    a[q * n + k] = s * apk + c * aqk;
                }
                for k in 0..n {
                    let (vkp, vkq) = (v[k * n + p], v[k * n + q]);
                    v[k * n + p] = c * vkp - s * vkq;
                    v[k * n + q] = s * vkp + c * vkq;
                }
            }
        }
    }
    ((0..n).map(|i| a[i * n + i]).collect(), v)
}

fn sqrt_psd(a: &[f64], n: usize) -> Vec<f64> {
    let (vals, vecs) = sym_eig(a, n);
    let mut out = vec![0.0; n * n];
    for (k, &l) in vals.iter().enumerate() {
        let s = l.max(0.0).sqrt();
        for i in 0..n {
            let vik = vecs[i * n + k] * s;
            for j in 0..n {
                out[i * n + j] += vik * vecs[j * n + k];
            }
        }
    }
    out
}

fn matmul(a: &[f64], b: &[f64], n: usize) -> Vec<f64> {
    let mut out = vec![0.0; n * n];
    for i in 0..n {
        for k in 0..n {
            let aik = a[i * n + k];
            for j in 0..n {
                out[i * n + j] += aik * b[k * n + j];
            }
        }
    }
    out
}

/// Fréchet distance between two Gaussians:
/// |μ₁−μ₂|² + tr(Σ₁ + Σ₂ − 2 (Σ₁^½ Σ₂ Σ₁^½)^½).
pub fn frechet(mu1: &[f64], c1: &[f64], mu2: &[f64], c2: &[f64]) -> f64 {
    let n = mu1.len();
    let d2: f64 = mu1.iter().zip(mu2).map(|(a, b)| (a - b) * (a - b)).sum();
    let s1 = sqrt_psd(c1, n);
    let m = matmul(&matmul(&s1, c2, n), &s1, n);
    let (vals, _) = sym_eig(&m, n);
    let tr_sqrt: f64 = vals.iter().map(|l| l.max(0.0).sqrt()).sum();
    let tr: f64 = (0..n).map(|i| c1[i * n + i] + c2[i * n + i]).sum();
    (d2 + tr - 2.0 * tr_sqrt).max(0.0)
}

/// FID between two sets of feature vectors: the Fréchet distance of their
/// means and covariances.
pub fn distance(a: &[Vec<f64>], b: &[Vec<f64>]) -> f64 {
    let ((ma, ca), (mb, cb)) = (stats(a), stats(b));
    frechet(&ma, &ca, &mb, &cb)
}

/// Mean distance between two random halves of the set, averaged over `rounds` splits.
pub fn diversity(feats: &[Vec<f64>], rounds: usize, seed: u64) -> f64 {
    let half = feats.len() / 2;
    if half == 0 {
        return 0.0;
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut total = 0.0;
    for _ in 0..rounds.max(1) {
        let mut idx: Vec<usize> = (0..feats.len()).collect();
        idx.shuffle(&mut rng);
        let d: f64 = (0..half).map(|i| feats[idx[i]].iter().zip(&feats[idx[half + i]]).map(|(a, b)| (a - b) * (a - b)).sum::<f64>().sqrt()).sum();
        total += d / half as f64;
    }
    total / rounds.max(1) as f64
}

#[derive(Debug, thiserror::Error)]
pub enum FidError {
    #[error(transparent)]
    Weights(#[from] WeightsError),
    #[error("{0}")]
    Candle(#[from] candle_core::Error),
    #[error("{0}: the motion's skeleton ({1} joints) is not the feature extractor's ({2} joints)")]
    Skeleton(String, usize, usize),
    #[error(transparent)]
    Dataset(#[from] dataset::DatasetError),
    #[error("{0}:0: cannot write: {1}")]
    Write(String, std::io::Error),
    #[error("{0}:0: no clip could be read")]
    NoClips(String),
    #[error("--epochs: no epoch was trained")]
    NoEpoch,
}

/// A loaded extractor: features of any motion on its skeleton.
pub struct Extractor {
    ae: FidAe,
    pub meta: FidMeta,
}

impl Extractor {
    pub fn load(path: &Path) -> Result<Extractor, FidError> {
        let (weights, json) = checkpoint::pair(path, "fid");
        let meta: FidMeta = checkpoint::read_json(&json)?;
        let varmap = VarMap::new();
        let ae = FidAe::load(init::seeded(&varmap, 0), &meta.config)?;
        checkpoint::load_into(&varmap, &weights)?;
        Ok(Extractor { ae, meta })
    }

    pub fn load_default() -> Result<Extractor, FidError> {
        Self::load(&checkpoint::default_assets())
    }

    /// One feature vector per non-overlapping 64-frame window of each motion
    /// (resampled to the extractor's rate; clips shorter than a window skipped).
    pub fn features(&self, motions: &[&Motion]) -> Result<Vec<Vec<f64>>, FidError> {
        self.features_every(motions, WINDOW)
    }

    /// One feature vector per 64-frame window starting every `stride` frames
    /// (at the extractor's rate) of each motion: overlapping windows use all
    /// of a clip's frames, not only those of whole non-overlapping windows.
    pub fn features_every(&self, motions: &[&Motion], stride: usize) -> Result<Vec<Vec<f64>>, FidError> {
        let owned: Vec<Motion> = motions.iter().map(|m| (*m).clone()).collect();
        for (i, m) in owned.iter().enumerate() {
            if !m.skeleton.same_topology(&self.meta.skeleton) {
                return Err(FidError::Skeleton(format!("motion {i}"), m.joints(), self.meta.skeleton.len()));
            }
        }
        let idx: Vec<usize> = (0..owned.len()).collect();
        let w = dataset::build_windows(&owned, &idx, &self.meta.features, &window_cfg(stride.max(1), self.meta.fps));
        self.window_features(&w)
    }

    fn window_features(&self, w: &Windows) -> Result<Vec<Vec<f64>>, FidError> {
        Ok(encode_windows(&self.ae, &self.meta.norm, w)?)
    }

    /// FID of `feats` against the training set's feature statistics.
    pub fn fid_to_reference(&self, feats: &[Vec<f64>]) -> f64 {
        let (mu, cov) = stats(feats);
        frechet(&mu, &cov, &self.meta.reference_mean, &self.meta.reference_cov)
    }
}

pub struct FidTrainArgs {
    pub data: PathBuf,
    pub out: PathBuf,
    pub epochs: usize,
    pub seed: u64,
    pub max_windows: Option<usize>,
}

/// Trains the extractor on the training split of `data` and writes
/// `OUT/fid.safetensors` + `OUT/fid.json` (best validation loss).
pub fn train(args: &FidTrainArgs) -> Result<FidMeta, FidError> {
    let set = dataset::load_dir(&args.data, true)?;
    dataset::check_skeletons(&set)?;
    let first = set.motions.first().ok_or_else(|| FidError::NoClips(args.data.display().to_string()))?;
    let features = FeatureConfig::detect(first, glam::Vec3::Y);
    let (mut tr, mut va) = (vec![], vec![]);
    for (i, n) in set.names.iter().enumerate() {
        if dataset::is_validation(n) { va.push(i) } else { tr.push(i) }
    }
    let fps = 30.0;
    let train_w = dataset::build_windows(&set.motions, &tr, &features, &window_cfg(WINDOW / 2, fps));
    let val_w = dataset::build_windows(&set.motions, &va, &features, &window_cfg(WINDOW, fps));
    let mut train_rows = rows(&train_w);
    let d = train_rows.len() / (train_w.count() * WINDOW).max(1);
    let norm = Normalizer::fit(&train_rows, d);
    normalise(&norm, &mut train_rows);
    let mut val_rows = rows(&val_w);
    normalise(&norm, &mut val_rows);
    let mut n_train = train_w.count();
    if let Some(m) = args.max_windows {
        n_train = n_train.min(m);
    }
    let n_val = val_w.count().min(512);
    let config = FidConfig { dim_in: d, channels: 256, feature: 64 };
    let varmap = VarMap::new();
    let ae = FidAe::load(init::seeded(&varmap, args.seed), &config)?;
    let mut opt = Adam::new(init::named_vars(&varmap), 1e-3, 0.0)?;
    let dev = Device::Cpu;
    let xt = Tensor::from_slice(&train_rows[..n_train * WINDOW * d], (n_train, WINDOW, d), &dev)?;
    let xv = Tensor::from_slice(&val_rows[..n_val * WINDOW * d], (n_val, WINDOW, d), &dev)?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(args.seed);
    let write_err = |p: &std::path::Path| {
        let p = p.display().to_string();
        move |e| FidError::Write(p, e)
    };
    std::fs::create_dir_all(&args.out).map_err(write_err(&args.out))?;
    eprintln!("feature extractor: {n_train} training windows, {n_val} validation windows, {d} features per frame");
    let mut best = f32::INFINITY;
    let mut meta = None;
    for epoch in 1..=args.epochs {
        let t0 = std::time::Instant::now();
        let mut order: Vec<u32> = (0..n_train as u32).collect();
        order.shuffle(&mut rng);
        let mut sum = 0.0;
        let batches = order.chunks(32).count();
        for chunk in order.chunks(32) {
            let ids = Tensor::from_slice(chunk, chunk.len(), &dev)?;
            let xb = xt.index_select(&ids, 0)?;
            // Small input noise keeps the features smooth around real motions.
            let noise = Tensor::randn(0f32, 0.05, xb.shape(), &dev)?;
            let loss = ae.forward(&(&xb + noise)?)?.sub(&xb)?.sqr()?.mean_all()?;
            sum += loss.to_scalar::<f32>()?;
            opt.apply(&loss.backward()?)?;
        }
        let val = ae.forward(&xv)?.sub(&xv)?.sqr()?.mean_all()?.to_scalar::<f32>()?;
        eprintln!("fid epoch {epoch}: train {:.4}, val {val:.4} ({:.0} s)", sum / batches as f32, t0.elapsed().as_secs_f32());
        if val < best {
            best = val;
            let all = dataset::build_windows(&set.motions, &tr, &features, &window_cfg(WINDOW, fps));
            let feats = encode_windows(&ae, &norm, &all)?;
            let (mu, cov) = stats(&feats);
            let m = FidMeta {
                config: config.clone(),
                features: features.clone(),
                norm: norm.clone(),
                skeleton: first.skeleton.clone(),
                fps,
                epoch,
                val_loss: val,
                reference_mean: mu,
                reference_cov: cov,
                reference_windows: feats.len(),
            };
            let (weights, json) = (args.out.join("fid.safetensors"), args.out.join("fid.json"));
            checkpoint::save_tensors(&checkpoint::varmap_tensors(&varmap), &weights, true).map_err(write_err(&weights))?;
            checkpoint::write_json(&json, &m).map_err(write_err(&json))?;
            meta = Some(m);
        }
    }
    meta.ok_or(FidError::NoEpoch)
}

#[cfg(test)]
mod tests;
