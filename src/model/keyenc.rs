//! The learned key encoder (amortised inference): a set of keys → the codes
//! (z_l, z_g) whose decoded motion is close to the real motion between them.
//!
//! Test-time optimisation started from the VAE's encoding of a SLERP needs
//! hundreds of iterations per answer before the motion looks natural; started
//! from this encoder's codes a short schedule only polishes the keys.
//!
//! The input is what a solve already has: the SLERP in-between of the keys as
//! one canonical model window (the VAE's 15 features a joint, normalised as
//! the VAE's), one mask channel a joint (1 where that joint is keyed at that
//! frame: full, partial and clip-context keys alike) and one beside the root
//! orientation. The network is the VAE's two encoders widened by that channel
//! and initialised from the VAE's weights with the mask's weights at zero, so
//! before training it is exactly the VAE's encoder of the SLERP.

use std::collections::HashMap;

use candle_core::{D, Device, Result, Tensor};
use candle_nn::VarBuilder;
use serde::{Deserialize, Serialize};

use std::path::{Path, PathBuf};

use super::checkpoint::{self, CheckedMeta, ModelMeta, WeightsError};
use super::nemf::{Config, LocalEncoder, RootEncoder};
use crate::motion::features::{Decomposed, FeatureConfig, JOINT_FEATURES, Normalizer};
use crate::motion::skeleton::Skeleton;

/// File stem of the shipped weights and description (`keys.{safetensors,json}`).
pub const STEM: &str = "keys";

/// Channels a joint: the motion features and the key mask.
pub const PER_JOINT: usize = JOINT_FEATURES + 1;
/// Channels beside the root orientation: its 6D rotation and the key mask.
pub const ROOT_CHANNELS: usize = 7;

pub struct KeyEncoder {
    local: LocalEncoder,
    root: RootEncoder,
}

impl KeyEncoder {
    /// Weights under `enc_local.*` / `enc_root.*`, the VAE's names.
    pub fn load(vb: VarBuilder, cfg: &Config) -> Result<Self> {
        Ok(KeyEncoder {
            local: LocalEncoder::load_with(vb.pp("enc_local"), cfg, PER_JOINT)?,
            root: RootEncoder::load_with(vb.pp("enc_root"), cfg, ROOT_CHANNELS)?,
        })
    }

    /// x: (B, T, J·16), r: (B, T, 7) from [`input`] → codes (B, z_l), (B, z_g).
    pub fn forward(&self, x: &Tensor, r: &Tensor) -> Result<(Tensor, Tensor)> {
        Ok((self.local.forward(x)?.0, self.root.forward(r)?.0))
    }
}

/// What is saved beside the weights.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct KeyEncMeta {
    /// The prior's network configuration (the encoder has its encoders' shape).
    pub config: Config,
    /// The prior epoch whose codes it was trained to produce.
    pub prior_epoch: usize,
    pub epoch: usize,
    #[serde(default)]
    pub val: Option<KeyVal>,
}

/// Validation: mean joint position error over the in-between frames of
/// held-out windows (local motion, cm), decoded from the encoder's codes and
/// from the VAE's code of the SLERP, and SLERP's own.
#[derive(Clone, Copy, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct KeyVal {
    pub mpe_cm: f32,
    pub vae_of_slerp_mpe_cm: f32,
    pub slerp_mpe_cm: f32,
}

impl CheckedMeta for KeyEncMeta {
    fn check(&self) -> std::result::Result<(), String> {
        let c = &self.config;
        let lim = super::checkpoint::limits::MAX_CODE;
        if c.joints == 0 || c.parents.len() != c.joints || c.window < 2 || c.z_local == 0 || c.z_global == 0 || c.z_local > lim || c.z_global > lim {
            return Err(format!("config: {} joints, {} parents, window {}, codes {}/{}", c.joints, c.parents.len(), c.window, c.z_local, c.z_global));
        }
        Ok(())
    }
}

impl KeyEncMeta {
    /// Why this encoder cannot serve the prior `(config, epoch)`, if it cannot.
    pub fn mismatch(&self, config: &Config, epoch: usize) -> Option<String> {
        if &self.config != config {
            return Some("made for another network configuration than the prior's".into());
        }
        (self.prior_epoch != epoch).then(|| format!("trained for prior epoch {}, the prior is epoch {epoch}", self.prior_epoch))
    }
}

/// Whether in-betweening can start from the learned key encoder
/// ([`super::keyenc`]); without it the solve starts from the VAE's code of
/// the SLERP and runs the full schedule.
pub enum KeyEncoderState {
    Ready(std::sync::Arc<KeyEncoder>),
    /// No `keys.json` / `keys.safetensors` beside the prior.
    Missing(PathBuf),
    /// There, but damaged or made for another model: the message names the file.
    Unusable(String),
}

impl KeyEncoderState {
    /// What the user should be told when the encoder cannot be used.
    pub fn warning(&self) -> Option<String> {
        match self {
            KeyEncoderState::Ready(_) => None,
            KeyEncoderState::Missing(p) => Some(format!("{}: no key encoder; in-betweening runs the full schedule", p.display())),
            KeyEncoderState::Unusable(m) => Some(format!("{m}; in-betweening runs the full schedule")),
        }
    }
}

/// The key encoder in `dir`, checked against the prior it must serve.
pub fn load_beside(dir: &Path, meta: &ModelMeta) -> KeyEncoderState {
    let (weights, json) = checkpoint::pair(&dir.join(format!("{STEM}.json")), STEM);
    if !json.exists() && !weights.exists() {
        return KeyEncoderState::Missing(json);
    }
    let load = || -> std::result::Result<KeyEncoder, WeightsError> {
        let km: KeyEncMeta = checkpoint::read_meta(&json)?;
        if let Some(why) = km.mismatch(&meta.config, meta.epoch) {
            return Err(WeightsError::Meta { path: json.display().to_string(), msg: why });
        }
        super::weights_in::build(&weights, &json, |vb| KeyEncoder::load(vb, &km.config))
    };
    match crate::catch_quietly(load) {
        Ok(Ok(e)) => KeyEncoderState::Ready(std::sync::Arc::new(e)),
        Ok(Err(e)) => KeyEncoderState::Unusable(e.to_string()),
        Err(panic) => KeyEncoderState::Unusable(format!("{}:0: cannot build the key encoder: {}", json.display(), crate::panic_message(panic.as_ref()))),
    }
}

/// Which joints each frame of a window keys.
#[derive(Clone, Debug, PartialEq)]
pub struct KeyMask {
    pub frames: usize,
    pub joints: usize,
    /// frames × joints, 1 where keyed.
    pub local: Vec<f32>,
    /// frames, 1 where the root orientation is keyed.
    pub root: Vec<f32>,
}

impl KeyMask {
    pub fn new(frames: usize, joints: usize) -> Self {
        KeyMask { frames, joints, local: vec![0.0; frames * joints], root: vec![0.0; frames] }
    }

    /// Marks frame `f` keyed: every joint (`None`) or those listed;
    /// `orient` keys the root orientation too. Frames past the window are ignored.
    pub fn key(&mut self, f: usize, joints: Option<&[usize]>, orient: bool) {
        if f >= self.frames {
            return;
        }
        let row = &mut self.local[f * self.joints..(f + 1) * self.joints];
        match joints {
            None => row.fill(1.0),
            Some(js) => {
                for &j in js {
                    if let Some(v) = row.get_mut(j) {
                        *v = 1.0;
                    }
                }
            }
        }
        if orient {
            self.root[f] = 1.0;
        }
    }
}

/// The encoder's input for one canonical window (`slerp`, `mask.frames`
/// frames): (T·J·16 local channels, T·7 root channels).
pub fn input(slerp: &Decomposed, mask: &KeyMask, skel: &Skeleton, fcfg: &FeatureConfig, x_norm: &Normalizer) -> (Vec<f32>, Vec<f32>) {
    let (t, j) = (slerp.frames, slerp.joints);
    let mut f = slerp.local_features(skel, fcfg);
    x_norm.apply(&mut f);
    let mut x = Vec::with_capacity(t * j * PER_JOINT);
    for (i, feat) in f.chunks_exact(JOINT_FEATURES).enumerate() {
        x.extend_from_slice(feat);
        x.push(mask.local.get(i).copied().unwrap_or(0.0));
    }
    let six = slerp.root_orient_6d();
    let mut r = Vec::with_capacity(t * ROOT_CHANNELS);
    for (i, o) in six.chunks_exact(6).enumerate() {
        r.extend_from_slice(o);
        r.push(mask.root.get(i).copied().unwrap_or(0.0));
    }
    (x, r)
}

/// The key encoder's starting weights from a VAE's (`enc_local.*`,
/// `enc_root.*`): the first block's convolution and shortcut get a zero row
/// for the mask channel of each joint (of the root), so the widened network
/// computes exactly what the VAE's encoder does.
pub fn widen_from_vae(vae: &HashMap<String, Tensor>, cfg: &Config) -> Result<HashMap<String, Tensor>> {
    let mut out = HashMap::new();
    for (name, t) in vae {
        if !(name.starts_with("enc_local.") || name.starts_with("enc_root.")) {
            continue;
        }
        let t = t.to_dtype(candle_core::DType::F32)?;
        let first = name.starts_with("enc_local.block0.") || name.starts_with("enc_root.block0.");
        let conv = name.ends_with("conv.weight") || name.ends_with("skip.weight");
        let t = if first && conv {
            let (groups, per) = if name.starts_with("enc_local.") { (cfg.joints, JOINT_FEATURES) } else { (1, 6) };
            widen_rows(&t, groups, per)?
        } else {
            t
        };
        out.insert(name.clone(), t);
    }
    Ok(out)
}

/// (K·G·per, C) → (K·G·(per+1), C): a zero row after each group's `per` rows.
fn widen_rows(w: &Tensor, groups: usize, per: usize) -> Result<Tensor> {
    let (rows, c) = w.dims2()?;
    let taps = rows / (groups * per);
    if taps * groups * per != rows {
        candle_core::bail!("weight of {rows} rows is not taps × {groups} × {per}");
    }
    let w = w.reshape((taps * groups, per, c))?;
    let z = Tensor::zeros((taps * groups, 1, c), w.dtype(), w.device())?;
    Tensor::cat(&[&w, &z], D::Minus2)?.reshape((taps * groups * (per + 1), c))
}

/// The codes of a batch of inputs built by [`input`].
pub fn encode(enc: &KeyEncoder, inputs: &[(Vec<f32>, Vec<f32>)], frames: usize, joints: usize) -> Result<(Tensor, Tensor)> {
    let b = inputs.len();
    let x: Vec<f32> = inputs.iter().flat_map(|(x, _)| x.iter().copied()).collect();
    let r: Vec<f32> = inputs.iter().flat_map(|(_, r)| r.iter().copied()).collect();
    let x = Tensor::from_vec(x, (b, frames, joints * PER_JOINT), &Device::Cpu)?;
    let r = Tensor::from_vec(r, (b, frames, ROOT_CHANNELS), &Device::Cpu)?;
    enc.forward(&x, &r)
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::DType;
    use candle_nn::VarMap;

    #[test]
    fn widened_weights_compute_the_vae_encoder_whatever_the_mask() {
        let cfg = Config::cpu(3, vec![None, Some(0), Some(1)]);
        let cfg = Config { window: 16, enc_channels: vec![4, 8], root_channels: vec![8, 8], z_local: 5, z_global: 3, ..cfg };
        let vm = VarMap::new();
        let vae = super::super::nemf::Nemf::load(super::super::init::seeded(&vm, 3), &cfg).unwrap();
        let tensors = super::super::checkpoint::varmap_tensors(&vm);
        let wide = widen_from_vae(&tensors, &cfg).unwrap();
        let enc = KeyEncoder::load(VarBuilder::from_tensors(wide, DType::F32, &Device::Cpu), &cfg).unwrap();
        let (t, j) = (cfg.window, cfg.joints);
        let x: Vec<f32> = (0..t * j * JOINT_FEATURES).map(|i| ((i * 37 % 101) as f32 / 50.0) - 1.0).collect();
        let r: Vec<f32> = (0..t * 6).map(|i| ((i * 13 % 29) as f32 / 14.0) - 1.0).collect();
        let (ml, _, mg, _) = vae
            .encode(&Tensor::from_vec(x.clone(), (1, t, j * 15), &Device::Cpu).unwrap(), &Tensor::from_vec(r.clone(), (1, t, 6), &Device::Cpu).unwrap())
            .unwrap();
        // Any mask: its weights start at zero.
        let xw: Vec<f32> = x.chunks_exact(15).enumerate().flat_map(|(i, c)| c.iter().copied().chain([(i % 2) as f32])).collect();
        let rw: Vec<f32> = r.chunks_exact(6).enumerate().flat_map(|(i, c)| c.iter().copied().chain([(i % 3 == 0) as u8 as f32])).collect();
        let (kl, kg) = encode(&enc, &[(xw, rw)], t, j).unwrap();
        let d = |a: &Tensor, b: &Tensor| (a - b).unwrap().abs().unwrap().max_all().unwrap().to_scalar::<f32>().unwrap();
        assert!(d(&ml, &kl) < 1e-5, "{}", d(&ml, &kl));
        assert!(d(&mg, &kg) < 1e-5, "{}", d(&mg, &kg));
    }

    #[test]
    fn a_mask_keys_what_it_is_told() {
        let mut m = KeyMask::new(4, 3);
        m.key(0, None, true);
        m.key(2, Some(&[1, 7]), false);
        m.key(9, None, true);
        assert_eq!(m.local, vec![1., 1., 1., 0., 0., 0., 0., 1., 0., 0., 0., 0.]);
        assert_eq!(m.root, vec![1., 0., 0., 0.]);
    }
}
