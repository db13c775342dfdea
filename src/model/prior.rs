//! The trained prior as the rest of the program uses it: load (with checks),
//! encode clips, decode at any frame rate, place the root with the global
//! motion predictor.

use std::path::{Path, PathBuf};

use candle_core::{Device, Tensor};
use glam::{Quat, Vec3};

use super::checkpoint::{self, GmpMeta, ModelMeta, WeightsError};
use super::gmp::Gmp;
use super::nemf::Nemf;
use crate::motion::features::{Decomposed, GLOBAL_FEATURES, local_features};
use crate::motion::rotation::sixd_to_quat;
use crate::motion::skeleton::Motion;

#[derive(Debug, thiserror::Error)]
pub enum PriorError {
    #[error(transparent)]
    Weights(#[from] WeightsError),
    #[error("clip skeleton does not match the model's: {0}")]
    Skeleton(String),
    #[error("model computation failed: {0}")]
    Candle(#[from] candle_core::Error),
    #[error("the model produced NaN or infinite values")]
    NonFinite,
    /// A clip on another skeleton that could not be mapped onto the model's.
    #[error(transparent)]
    Rig(#[from] crate::rig::RigError),
}

/// Every `r`-th frame of `d` (n frames), as a clip at `fps`.
fn subsample(d: &Decomposed, r: usize, n: usize, fps: f32) -> Decomposed {
    let j = d.joints;
    Decomposed {
        frames: n,
        joints: j,
        fps,
        local: (0..n).flat_map(|i| d.local[i * r * j..(i * r + 1) * j].iter().copied()).collect(),
        root_orient: (0..n).map(|i| d.root_orient[i * r]).collect(),
        root_pos: (0..n).map(|i| d.root_pos[i * r]).collect(),
        heading: (0..n).map(|i| d.heading[i * r]).collect(),
    }
}

/// Frames `at..` of `d` as their own motion labelled `fps`; `d` keeps `..at`.
fn split_off(d: &mut Decomposed, at: usize, fps: f32) -> Decomposed {
    let j = d.joints;
    let e = Decomposed {
        frames: d.frames - at,
        joints: j,
        fps,
        local: d.local.split_off(at * j),
        root_orient: d.root_orient.split_off(at),
        root_pos: d.root_pos.split_off(at),
        heading: d.heading.split_off(at),
    };
    d.frames = at;
    e
}

/// Frames of `e` after those of `d` (same joints and rate).
fn append(d: &mut Decomposed, e: Decomposed) {
    d.frames += e.frames;
    d.local.extend(e.local);
    d.root_orient.extend(e.root_orient);
    d.root_pos.extend(e.root_pos);
    d.heading.extend(e.heading);
}

/// Catmull–Rom through `p` at fractional index `s` (clamped at the ends).
pub fn catmull_rom(p: &[Vec3], s: f32) -> Vec3 {
    let n = p.len();
    if n == 0 {
        return Vec3::ZERO;
    }
    let s = s.clamp(0.0, (n - 1) as f32);
    let i = (s.floor() as usize).min(n - 1);
    let t = s - i as f32;
    let at = |k: isize| p[k.clamp(0, n as isize - 1) as usize];
    let (p0, p1, p2, p3) = (at(i as isize - 1), at(i as isize), at(i as isize + 1), at(i as isize + 2));
    let (t2, t3) = (t * t, t * t * t);
    0.5 * ((2.0 * p1) + (p2 - p0) * t + (2.0 * p0 - 5.0 * p1 + 4.0 * p2 - p3) * t2 + (3.0 * p1 - p0 - 3.0 * p2 + p3) * t3)
}

pub struct Prior {
    pub model: Nemf,
    /// The decoder for optimising one clip's z (hand-written backward).
    pub fast: std::sync::Arc<super::fastdec::FastDecoder>,
    pub meta: ModelMeta,
    pub gmp: Option<(Gmp, GmpMeta)>,
    /// The predictor's host-memory inference path, where the CPU allows it.
    pub(crate) fast_gmp: Option<std::sync::Arc<super::fastgmp::FastGmp>>,
    /// The distribution of real motions' codes, for sampling (None: N(0, I)).
    pub latent: Option<super::latent_prior::LatentPrior>,
    pub path: PathBuf,
    /// Arithmetic of the decoder's products, in decodes and optimisation steps alike.
    pub precision: super::fastdec::Precision,
    /// The learned key encoder beside the weights, or why there is none:
    /// read on first use ([`Prior::keys`]), so the commands and jobs that
    /// do not in-between do not wait for it.
    keys: std::sync::OnceLock<KeyEncoderState>,
    dir: PathBuf,
}

pub use super::keyenc::KeyEncoderState;

/// `NEMF_DECODE=exact` decodes and optimises in f32 throughout (bit-stable
/// across CPUs with and without AVX512_BF16 / AMX); unset or `fast`:
/// [`Precision::Fast`].
fn precision_from_env() -> super::fastdec::Precision {
    use super::fastdec::Precision;
    match std::env::var("NEMF_DECODE").as_deref() {
        Ok("exact") => Precision::Exact,
        Ok("fast") | Err(_) => Precision::Fast,
        Ok(other) => {
            eprintln!("warning: NEMF_DECODE={}: expected `exact` or `fast`; decoding with `fast`", crate::escape_controls(other));
            Precision::Fast
        }
    }
}

impl Prior {
    /// `path`: a folder with `nemf.{json,safetensors}` (and optionally
    /// `gmp.{json,safetensors}`), or one of those files.
    /// Checked ([`checkpoint::CheckedMeta`]) before anything is built; a panic
    /// while building (ours or candle's) becomes [`WeightsError::Build`].
    pub fn load(path: &Path) -> Result<Self, WeightsError> {
        crate::catch_quietly(|| Self::load_unguarded(path))
            .unwrap_or_else(|panic| Err(WeightsError::Build { path: path.display().to_string(), msg: crate::panic_message(panic.as_ref()) }))
    }

    fn load_unguarded(path: &Path) -> Result<Self, WeightsError> {
        let (weights, json) = checkpoint::pair(path, "nemf");
        let meta: ModelMeta = checkpoint::read_meta(&json)?;
        let model = super::weights_in::build(&weights, &json, |vb| Nemf::load(vb, &meta.config))?;
        let dir = weights.parent().map(Path::to_path_buf).unwrap_or_default();
        let (gw, gj) = checkpoint::pair(&dir.join("gmp.json"), "gmp");
        let gmp = if gj.exists() {
            let gmeta: GmpMeta = checkpoint::read_meta(&gj)?;
            let g = super::weights_in::build(&gw, &gj, |vb| Gmp::load(vb, &gmeta.config))?;
            Some((g, gmeta))
        } else {
            None
        };
        let fast = std::sync::Arc::new(checkpoint::build(&json, super::fastdec::FastDecoder::new(&model.decoder))?);
        let fast_gmp = match &gmp {
            Some((g, _)) => checkpoint::build(&gj, super::fastgmp::FastGmp::new(g))?.map(std::sync::Arc::new),
            None => None,
        };
        // Fitted to this model's codes only: one from another epoch is ignored.
        let latent = super::latent_prior::LatentPrior::load(&dir)?.filter(|l| {
            let fits = l.meta.model_epoch == meta.epoch && l.meta.z_local == meta.config.z_local && l.meta.z_global == meta.config.z_global;
            if !fits {
                eprintln!(
                    "warning: {}: fitted to model epoch {}, not {}; sampling uses N(0, I)",
                    dir.join("latent.json").display(),
                    l.meta.model_epoch,
                    meta.epoch
                );
            }
            fits
        });
        Ok(Prior { model, fast, meta, gmp, fast_gmp, latent, path: weights, precision: precision_from_env(), keys: Default::default(), dir })
    }

    /// A one-frame rest pose on the model's skeleton, the template for
    /// motions the model makes up (sampling).
    pub fn rest_template(&self) -> Motion {
        let skel = self.meta.skeleton.clone();
        Motion { fps: self.meta.fps, rotations: vec![Quat::IDENTITY; skel.len()], translations: skel.joints.iter().map(|j| j.offset).collect(), skeleton: skel }
    }

    /// The model shipped in `assets/`.
    pub fn load_default() -> Result<Self, WeightsError> {
        Self::load(&checkpoint::default_assets())
    }

    /// Clips must have the model's joints, in its order, with its parents.
    pub fn check(&self, m: &Motion) -> Result<(), PriorError> {
        let want = &self.meta.skeleton;
        if m.skeleton.same_topology(want) {
            return Ok(());
        }
        let diff = if m.joints() != want.len() {
            format!("{} joints, the model has {}", m.joints(), want.len())
        } else {
            let k = (0..want.len())
                .find(|&k| m.skeleton.joints[k].name != want.joints[k].name || m.skeleton.joints[k].parent != want.joints[k].parent)
                .unwrap_or(0);
            format!("joint {k} is '{}', the model expects '{}'", m.skeleton.joints[k].name, want.joints[k].name)
        };
        Err(PriorError::Skeleton(diff))
    }

    /// Decodes one code at normalised times, differentiable in z:
    /// (local (K, J, 6), orient (K, 6)).
    pub fn decode_for_optimisation(&self, t: &[f32], z_l: &Tensor, z_g: &Tensor) -> candle_core::Result<(Tensor, Tensor)> {
        super::fastdec::decode(&self.fast, t, z_l, z_g, self.precision)
    }

    /// [`Prior::decode_for_optimisation`] as one (K, J·6 + 6) tensor (local 6D, then orientation 6D).
    pub fn decode_rows_for_optimisation(&self, t: &[f32], z_l: &Tensor, z_g: &Tensor) -> candle_core::Result<Tensor> {
        super::fastdec::decode_rows(&self.fast, t, z_l, z_g, self.precision)
    }

    pub fn window(&self) -> usize {
        self.meta.config.window
    }

    /// Seconds one model window covers (first to last frame at the model rate).
    pub fn window_seconds(&self) -> f32 {
        (self.window() - 1) as f32 / self.meta.fps
    }

    /// The most frames at `fps` one model window spans from first to last
    /// (4.23 s: 127 at 30 fps).
    pub fn window_frames(&self, fps: f32) -> usize {
        (self.window_seconds() * fps + 1e-3).floor() as usize
    }

    /// Normalised time of frame `i` at `fps` (the decoder's t = 1 is the last
    /// frame of a training window at the training rate).
    pub fn t_of(&self, seconds: f32) -> f32 {
        seconds * self.meta.fps / (self.window() - 1) as f32
    }

    /// Encodes canonical windows (each `window()` frames at the model rate)
    /// to the posterior means (B, z_l), (B, z_g).
    pub fn encode(&self, windows: &[Decomposed]) -> Result<(Tensor, Tensor), PriorError> {
        let t = self.window();
        let j = self.meta.config.joints;
        let mut x = Vec::with_capacity(windows.len() * t * j * 15);
        let mut r = Vec::with_capacity(windows.len() * t * 6);
        for d in windows {
            let mut f = d.local_features(&self.meta.skeleton, &self.meta.features);
            self.meta.x_norm.apply(&mut f);
            x.extend(f);
            r.extend(d.root_orient_6d());
        }
        let b = windows.len();
        let x = Tensor::from_vec(x, (b, t, j * 15), &Device::Cpu)?;
        let r = Tensor::from_vec(r, (b, t, 6), &Device::Cpu)?;
        let (ml, _, mg, _) = self.model.encode(&x, &r)?;
        Ok((ml, mg))
    }

    /// The learned key encoder beside the weights, or why there is none
    /// (read from disk by the first call).
    pub fn keys(&self) -> &KeyEncoderState {
        self.keys.get_or_init(|| super::keyenc::load_beside(&self.dir, &self.meta))
    }

    /// The learned key encoder's codes of a canonical SLERP window of the keys
    /// (`mask` says which joints each frame keys); None without an encoder.
    pub fn encode_keys(&self, slerp: &Decomposed, mask: &super::keyenc::KeyMask) -> Option<Result<(Tensor, Tensor), PriorError>> {
        let KeyEncoderState::Ready(enc) = self.keys() else { return None };
        let input = super::keyenc::input(slerp, mask, &self.meta.skeleton, &self.meta.features, &self.meta.x_norm);
        Some(super::keyenc::encode(enc, &[input], self.window(), self.meta.config.joints).map_err(PriorError::from))
    }

    /// Decodes `frames` frames at `fps` for each code (rows of z_l, z_g),
    /// in the canonical frame. Joint rotations and root orientation come from
    /// the continuous field at exactly those times. The root path comes from
    /// the global motion predictor, a frame-based network trained at the model
    /// rate: it runs on a decode at that rate and the path is interpolated
    /// (Catmull–Rom) to the requested times, so every rate gets the same path.
    pub fn decode(&self, z_l: &Tensor, z_g: &Tensor, frames: usize, fps: f32) -> Result<Vec<Decomposed>, PriorError> {
        if self.gmp.is_none() || frames == 0 {
            return self.decode_field(z_l, z_g, frames, fps);
        }
        let rate = self.meta.fps;
        // Model-rate frames covering the span; the predictor normalises over
        // time, so equal spans must give equal lengths at every rate.
        let span = (frames - 1) as f32 / fps * rate;
        let n = (span + 1e-3).floor() as usize + 1 + usize::from(span.fract() > 1e-3 && span.fract() < 1.0 - 1e-3);
        // At a whole multiple r of the model rate the model-rate frames are
        // decoded already (every r-th frame); those past the last one (a span
        // that is not a whole number of model frames) go in the same call.
        let ratio = fps / rate;
        let r = ratio.round() as usize;
        let whole = r >= 1 && (ratio - r as f32).abs() < 1e-4;
        let covered = if whole { ((frames - 1) / r + 1).min(n) } else { n };
        let seconds: Vec<f32> = (0..frames).map(|i| i as f32 / fps).chain((covered..n).map(|i| i as f32 / rate)).collect();
        // Every frame in the prior's precision, the predictor's input too:
        // the reduced products move the root path by a fraction of a
        // centimetre over the validation windows (docs/results.md,
        // "Decoding precision").
        let mut out = self.decode_at(z_l, z_g, &seconds, fps)?;
        let extra: Vec<Decomposed> = out.iter_mut().map(|d| split_off(d, frames, rate)).collect();
        if (fps - rate).abs() < 1e-3 && n == frames {
            for d in out.iter_mut() {
                self.place_root(d)?;
            }
            return Ok(out);
        }
        let coarse = if whole {
            let mut c: Vec<Decomposed> = out.iter().map(|d| subsample(d, r, covered, rate)).collect();
            for (c, e) in c.iter_mut().zip(extra) {
                append(c, e);
            }
            c
        } else {
            let seconds: Vec<f32> = (0..n).map(|i| i as f32 / rate).collect();
            self.decode_at(z_l, z_g, &seconds, rate)?
        };
        for (d, mut c) in out.iter_mut().zip(coarse) {
            self.place_root(&mut c)?;
            for f in 0..frames {
                d.root_pos[f] = catmull_rom(&c.root_pos, f as f32 / fps * rate);
            }
        }
        Ok(out)
    }

    /// The decoder alone: rotations at the requested times, root at the origin.
    fn decode_field(&self, z_l: &Tensor, z_g: &Tensor, frames: usize, fps: f32) -> Result<Vec<Decomposed>, PriorError> {
        let seconds: Vec<f32> = (0..frames).map(|i| i as f32 / fps).collect();
        self.decode_at(z_l, z_g, &seconds, fps)
    }

    /// The decoder at the given times (seconds) in [`Prior::precision`];
    /// `fps` labels the result.
    fn decode_at(&self, z_l: &Tensor, z_g: &Tensor, seconds: &[f32], fps: f32) -> Result<Vec<Decomposed>, PriorError> {
        let b = z_l.dim(0)?;
        let j = self.meta.config.joints;
        let frames = seconds.len();
        let times: Vec<f32> = seconds.iter().map(|&s| self.t_of(s)).collect();
        let (zl, zg): (Vec<f32>, Vec<f32>) = (z_l.flatten_all()?.to_vec1()?, z_g.flatten_all()?.to_vec1()?);
        let (nl, ng) = (self.meta.config.z_local, self.meta.config.z_global);
        let (mut local, mut orient) = (Vec::new(), Vec::new());
        for bi in 0..b {
            let (l, o) = self.fast.decode_with(&times, &zl[bi * nl..(bi + 1) * nl], &zg[bi * ng..(bi + 1) * ng], self.precision)?;
            local.extend(l);
            orient.extend(o);
        }
        if local.iter().chain(&orient).any(|v| !v.is_finite()) {
            return Err(PriorError::NonFinite);
        }
        let anc = crate::motion::features::ancestors(&self.meta.skeleton, self.meta.features.root);
        let mut res = Vec::with_capacity(b);
        for bi in 0..b {
            let mut d = Decomposed {
                frames,
                joints: j,
                fps,
                local: Vec::new(),
                root_orient: Vec::with_capacity(frames),
                root_pos: vec![Vec3::ZERO; frames],
                heading: Vec::with_capacity(frames),
            };
            // Joint rotations, by blocks of frames on both cores for long
            // decodes (each value depends on its own six numbers only).
            let code = &local[bi * frames * j * 6..(bi + 1) * frames * j * 6];
            d.local.resize(frames * j, Quat::IDENTITY);
            let threads = if frames >= 512 { crate::parallel::threads().min(2) } else { 1 };
            crate::parallel::for_row_blocks(&mut d.local, j, threads, |block, f0| {
                let six = &code[f0 * j * 6..];
                for (i, (q, v)) in block.iter_mut().zip(six.chunks_exact(6)).enumerate() {
                    *q = if anc.contains(&(i % j)) { Quat::IDENTITY } else { sixd_to_quat(v) };
                }
            });
            let mut prev = Quat::IDENTITY;
            for f in 0..frames {
                let o = (bi * frames + f) * 6;
                let ro = sixd_to_quat(&orient[o..o + 6]);
                let h = self.meta.features.heading(ro, prev);
                prev = h;
                d.root_orient.push(ro);
                d.heading.push(h);
            }
            res.push(d);
        }
        Ok(res)
    }

    /// Local motion features of the prior's reconstruction of each window
    /// (`x_raw`: N × T × J·15 unnormalised, `root6`: N × T × 6): what the
    /// global motion predictor sees at inference, used to train it.
    pub fn reconstructed_features(&self, x_raw: &[f32], root6: &[f32], n: usize) -> Result<Vec<f32>, PriorError> {
        let t = self.window();
        let j = self.meta.config.joints;
        let dx = j * 15;
        let mut out = Vec::with_capacity(x_raw.len());
        let times: Vec<f32> = (0..t).map(|i| self.t_of(i as f32 / self.meta.fps)).collect();
        for c in (0..n).collect::<Vec<_>>().chunks(32) {
            let b = c.len();
            let mut x = x_raw[c[0] * t * dx..(c[0] + b) * t * dx].to_vec();
            self.meta.x_norm.apply(&mut x);
            let xt = Tensor::from_vec(x, (b, t, dx), &Device::Cpu)?;
            let rt = Tensor::from_vec(root6[c[0] * t * 6..(c[0] + b) * t * 6].to_vec(), (b, t, 6), &Device::Cpu)?;
            let (ml, _, mg, _) = self.model.encode(&xt, &rt)?;
            let tt = Tensor::from_vec(times.repeat(b), (b, t, 1), &Device::Cpu)?;
            let local: Vec<f32> = self.model.decode(&tt, &ml, &mg)?.local.flatten_all()?.to_vec1()?;
            let anc = crate::motion::features::ancestors(&self.meta.skeleton, self.meta.features.root);
            for bi in 0..b {
                let q: Vec<Quat> =
                    (0..t * j).map(|i| if anc.contains(&(i % j)) { Quat::IDENTITY } else { sixd_to_quat(&local[(bi * t * j + i) * 6..][..6]) }).collect();
                out.extend(local_features(&q, t, self.meta.fps, &self.meta.skeleton, &self.meta.features));
            }
        }
        Ok(out)
    }

    /// Root height and floor path from the global motion predictor, starting
    /// above the origin; integrated by forward Euler in the heading frame.
    pub fn place_root(&self, d: &mut Decomposed) -> Result<(), PriorError> {
        let Some((gmp, gm)) = &self.gmp else {
            return Ok(());
        };
        let mut x = local_features(&d.local, d.frames, d.fps, &self.meta.skeleton, &gm.features);
        gm.x_norm.apply(&mut x);
        let dx = self.meta.config.joints * 15;
        let mut g: Vec<f32> = match &self.fast_gmp {
            Some(f) => f.forward(&x, d.frames, self.precision),
            None => gmp.forward(&Tensor::from_vec(x, (1, d.frames, dx), &Device::Cpu)?)?.flatten_all()?.to_vec1()?,
        };
        gm.g_norm.invert(&mut g);
        if g.iter().any(|v| !v.is_finite()) {
            return Err(PriorError::NonFinite);
        }
        let up = gm.features.up;
        let mut p = Vec3::ZERO;
        for f in 0..d.frames {
            let r = &g[f * GLOBAL_FEATURES..(f + 1) * GLOBAL_FEATURES];
            let flat = p - up * up.dot(p);
            d.root_pos[f] = flat + up * r[3];
            let v = d.heading[f] * Vec3::new(r[0], r[1], r[2]);
            p = flat + (v - up * up.dot(v)) / d.fps;
        }
        Ok(())
    }

    /// Reconstructs a clip window by window through the prior (encode with
    /// the posterior mean, decode at the clip's rate). Returns the motion in
    /// the clip's world frame with the root path from the predictor.
    /// `m` must be at the model's frame rate (see [`Motion::resample`]).
    pub fn reconstruct_window(&self, m: &Motion, start: usize, len: usize) -> Result<Motion, PriorError> {
        self.check(m)?;
        let fcfg = &self.meta.features;
        let end = (start + len).min(m.frames());
        let (d, _) = crate::motion::dataset::window(m, start, end, self.window(), fcfg);
        let w0 = Decomposed::from_motion(&m.slice(start, start + 1), fcfg);
        let (zl, zg) = self.encode(std::slice::from_ref(&d))?;
        let mut out = self.decode(&zl, &zg, end - start, m.fps)?.remove(0);
        if self.gmp.is_none() {
            out.root_pos = d.root_pos[..end - start].to_vec();
        }
        // Back from the canonical frame to the clip's.
        let h0 = w0.heading[0];
        let p0 = w0.root_pos[0] - fcfg.up * fcfg.up.dot(w0.root_pos[0]);
        for f in 0..out.frames {
            out.root_orient[f] = (h0 * out.root_orient[f]).normalize();
            out.heading[f] = (h0 * out.heading[f]).normalize();
            out.root_pos[f] = h0 * out.root_pos[f] + p0;
        }
        Ok(out.to_motion(&m.slice(start, end), fcfg))
    }
}
