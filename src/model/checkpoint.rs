//! Weights and their metadata on disk.
//!
//! A model is a pair `NAME.safetensors` (tensors, f32 or f16) and `NAME.json`
//! (network config, feature config, normalisation stats, skeleton). Loading
//! checks every tensor by name and shape so that a wrong file fails with a
//! message naming the file and the tensor instead of garbage motion.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use candle_core::{DType, Device, Tensor};
use candle_nn::VarMap;
use serde::{Deserialize, Serialize};

use super::gmp::GmpConfig;
use super::nemf::Config;
use crate::motion::features::{FeatureConfig, Normalizer};
use crate::motion::skeleton::Skeleton;

#[derive(Debug, thiserror::Error)]
pub enum WeightsError {
    #[error("{path}:0: cannot read: {msg}")]
    Io { path: String, msg: String },
    #[error("{path}:0: not a valid safetensors file: {msg}")]
    Format { path: String, msg: String },
    #[error("{path}:0: missing tensor '{name}'")]
    Missing { path: String, name: String },
    #[error("{path}:0: tensor '{name}' has shape {got:?}, the model expects {want:?}")]
    Shape { path: String, name: String, got: Vec<usize>, want: Vec<usize> },
    #[error("{path}:0: tensor '{name}' holds NaN or infinite values")]
    NonFinite { path: String, name: String },
    #[error("{path}:0: invalid model description: {msg}")]
    Meta { path: String, msg: String },
    #[error("{path}:0: cannot build the model: {msg}")]
    Build { path: String, msg: String },
}

/// Everything but the tensors of a trained NeMF.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ModelMeta {
    pub config: Config,
    pub features: FeatureConfig,
    pub x_norm: Normalizer,
    pub skeleton: Skeleton,
    pub cm_per_unit: f32,
    pub fps: f32,
    pub epoch: usize,
    #[serde(default)]
    pub val: Option<ValMetrics>,
}

/// Everything but the tensors of a trained global motion predictor.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct GmpMeta {
    pub config: GmpConfig,
    pub features: FeatureConfig,
    pub x_norm: Normalizer,
    pub g_norm: Normalizer,
    pub skeleton: Skeleton,
    pub cm_per_unit: f32,
    pub fps: f32,
    pub epoch: usize,
    #[serde(default)]
    pub val: Option<ValMetrics>,
    /// σ of the Gaussian noise added to the normalised inputs in training
    /// (`gmp_input_noise`); 0 for predictors trained without it.
    #[serde(default)]
    pub input_noise: f32,
}

#[derive(Clone, Copy, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct ValMetrics {
    pub loss: f32,
    pub mpe_cm: f32,
    pub mre_deg: f32,
    pub moe_deg: f32,
}

/// Bounds on a model description read from disk, checked before any tensor
/// is allocated: a hand-edited or damaged `.json` is refused with the field
/// it breaks, instead of a multi-gigabyte allocation or a panic in candle.
pub mod limits {
    pub const MAX_JOINTS: usize = 512;
    pub const MAX_WINDOW: usize = 4096;
    pub const MAX_CODE: usize = 4096;
    pub const MAX_CHANNELS: usize = 4096;
    pub const MAX_BLOCKS: usize = 16;
    pub const MAX_KERNEL: usize = 63;
    pub const MAX_WIDTH: usize = 8192;
    pub const MAX_LAYERS: usize = 64;
    pub const MAX_PE_FREQS: usize = 30;
}

fn in_range(field: &str, v: usize, lo: usize, hi: usize) -> Result<(), String> {
    if v < lo || v > hi { Err(format!("{field} = {v}, expected {lo}..={hi}")) } else { Ok(()) }
}

fn check_list(field: &str, v: &[usize], lo: usize) -> Result<(), String> {
    in_range(&format!("{field} (blocks)"), v.len(), lo, limits::MAX_BLOCKS)?;
    v.iter().enumerate().try_for_each(|(i, &c)| in_range(&format!("{field}[{i}]"), c, 1, limits::MAX_CHANNELS))
}

/// The joint count, parent list and skeleton agree, parents come first.
fn check_skeleton(joints: usize, parents: &[Option<usize>], skel: &Skeleton) -> Result<(), String> {
    in_range("config.joints", joints, 1, limits::MAX_JOINTS)?;
    if parents.len() != joints || skel.len() != joints {
        return Err(format!("config.joints = {joints}, config.parents has {}, skeleton has {} joints", parents.len(), skel.len()));
    }
    for (i, (p, j)) in parents.iter().zip(&skel.joints).enumerate() {
        if p.is_some_and(|p| p >= i) || (i > 0 && p.is_none()) || (i == 0 && p.is_some()) {
            return Err(format!("config.parents[{i}] = {p:?}: joint 0 is the one root and parents come before their children"));
        }
        if j.parent != *p {
            return Err(format!("skeleton joint {i} ('{}') has parent {:?}, config.parents says {p:?}", j.name, j.parent));
        }
        if !j.offset.is_finite() {
            return Err(format!("skeleton joint {i} ('{}') has a non-finite offset", j.name));
        }
    }
    Ok(())
}

fn check_norm(field: &str, n: &Normalizer, dim: usize) -> Result<(), String> {
    if n.mean.len() != dim || n.std.len() != dim {
        return Err(format!("{field}: mean has {}, std {} values, the features have {dim}", n.mean.len(), n.std.len()));
    }
    if n.mean.iter().chain(&n.std).any(|v| !v.is_finite()) || n.std.iter().any(|&s| s <= 0.0) {
        return Err(format!("{field}: values must be finite and std positive"));
    }
    Ok(())
}

fn check_common(features: &FeatureConfig, joints: usize, cm_per_unit: f32, fps: f32) -> Result<(), String> {
    if features.root >= joints {
        return Err(format!("features.root = {}, the skeleton has {joints} joints", features.root));
    }
    for (name, v) in [("features.up", features.up), ("features.forward", features.forward)] {
        if !v.is_finite() || v.length() < 1e-6 {
            return Err(format!("{name} is not a direction"));
        }
    }
    if !(cm_per_unit.is_finite() && cm_per_unit > 0.0) {
        return Err(format!("cm_per_unit = {cm_per_unit}, expected a positive number"));
    }
    if !(fps.is_finite() && fps > 0.0 && fps <= 1000.0) {
        return Err(format!("fps = {fps}, expected 0 < fps <= 1000"));
    }
    Ok(())
}

/// A description read from disk (`nemf.json`, `gmp.json`, `latent.json`)
/// that checks itself before anything is built from it.
pub trait CheckedMeta: for<'de> Deserialize<'de> {
    /// Every size within [`limits`], and the parts consistent with each
    /// other; the field at fault when not.
    fn check(&self) -> Result<(), String>;
}

impl CheckedMeta for ModelMeta {
    fn check(&self) -> Result<(), String> {
        let c = &self.config;
        check_skeleton(c.joints, &c.parents, &self.skeleton)?;
        in_range("config.window", c.window, 2, limits::MAX_WINDOW)?;
        in_range("config.z_local", c.z_local, 1, limits::MAX_CODE)?;
        in_range("config.z_global", c.z_global, 1, limits::MAX_CODE)?;
        check_list("config.enc_channels", &c.enc_channels, 1)?;
        check_list("config.root_channels", &c.root_channels, 1)?;
        in_range("config.kernel", c.kernel, 1, limits::MAX_KERNEL)?;
        in_range("config.width", c.width, 1, limits::MAX_WIDTH)?;
        in_range("config.local_layers", c.local_layers, 1, limits::MAX_LAYERS)?;
        in_range("config.global_layers", c.global_layers, 1, limits::MAX_LAYERS)?;
        in_range("config.pe_freqs", c.pe_freqs, 0, limits::MAX_PE_FREQS)?;
        check_norm("x_norm", &self.x_norm, c.x_dim())?;
        check_common(&self.features, c.joints, self.cm_per_unit, self.fps)
    }
}

impl CheckedMeta for GmpMeta {
    fn check(&self) -> Result<(), String> {
        let c = &self.config;
        check_skeleton(c.joints, &c.parents, &self.skeleton)?;
        check_list("config.skel_channels", &c.skel_channels, 1)?;
        check_list("config.conv_channels", &c.conv_channels, 1)?;
        in_range("config.kernel", c.kernel, 1, limits::MAX_KERNEL)?;
        // Their sizes come from the data: mean and std only have to agree.
        for (field, n) in [("x_norm", &self.x_norm), ("g_norm", &self.g_norm)] {
            check_norm(field, n, n.mean.len())?;
        }
        check_common(&self.features, c.joints, self.cm_per_unit, self.fps)
    }
}

/// Parses and checks a description; `name` names its file in errors.
pub fn meta_from_json<T: CheckedMeta>(bytes: &[u8], name: &str) -> Result<T, WeightsError> {
    let meta: T = serde_json::from_slice(bytes).map_err(|e| WeightsError::Meta { path: name.into(), msg: e.to_string() })?;
    meta.check().map_err(|msg| WeightsError::Meta { path: name.into(), msg })?;
    Ok(meta)
}

/// [`meta_from_json`] of the file at `path`.
pub fn read_meta<T: CheckedMeta>(path: &Path) -> Result<T, WeightsError> {
    let bytes = std::fs::read(path).map_err(|e| WeightsError::Io { path: path.display().to_string(), msg: e.to_string() })?;
    meta_from_json(&bytes, &path.display().to_string())
}

/// The `.json` beside a `.safetensors` (or the reverse); a folder means
/// `DIR/nemf.safetensors`.
pub fn pair(path: &Path, default_stem: &str) -> (PathBuf, PathBuf) {
    let base = if path.is_dir() { path.join(default_stem) } else { path.with_extension("") };
    (base.with_extension("safetensors"), base.with_extension("json"))
}

/// Where the shipped weights live: `assets/` of the source tree, or of the
/// working directory for an installed binary.
pub fn default_assets() -> PathBuf {
    let built = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets");
    if built.join("nemf.json").exists() { built } else { PathBuf::from("assets") }
}

pub fn read_json<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<T, WeightsError> {
    let p = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| WeightsError::Io { path: p.clone(), msg: e.to_string() })?;
    serde_json::from_str(&text).map_err(|e| WeightsError::Meta { path: p, msg: e.to_string() })
}

pub fn write_json<T: Serialize>(path: &Path, v: &T) -> std::io::Result<()> {
    let s = serde_json::to_string_pretty(v).map_err(std::io::Error::other)?;
    crate::atomic_file::write(path, s.as_bytes())
}

/// Reads a safetensors file into tensors on the CPU.
pub fn read_tensors(path: &Path) -> Result<HashMap<String, Tensor>, WeightsError> {
    let p = path.display().to_string();
    if !path.exists() {
        return Err(WeightsError::Io { path: p, msg: "no such file".into() });
    }
    let bytes = std::fs::read(path).map_err(|e| WeightsError::Io { path: p.clone(), msg: e.to_string() })?;
    tensors_from_bytes(&bytes, &p)
}

/// Parses safetensors bytes; `name` names the file in errors.
pub fn tensors_from_bytes(bytes: &[u8], name: &str) -> Result<HashMap<String, Tensor>, WeightsError> {
    candle_core::safetensors::load_buffer(bytes, &Device::Cpu).map_err(|e| WeightsError::Format { path: name.into(), msg: e.to_string() })
}

/// Copies the file's tensors into every variable of `varmap`, converting to
/// f32; every variable must be present with its exact shape.
pub fn load_into(varmap: &VarMap, path: &Path) -> Result<(), WeightsError> {
    set_vars(varmap, &read_tensors(path)?, &path.display().to_string())
}

/// [`load_into`] from tensors already read; `p` names their file in errors.
pub fn set_vars(varmap: &VarMap, tensors: &HashMap<String, Tensor>, p: &str) -> Result<(), WeightsError> {
    let p = p.to_string();
    let data = varmap.data().lock().unwrap_or_else(|e| e.into_inner());
    let mut names: Vec<&String> = data.keys().collect();
    names.sort();
    for name in names {
        let var = &data[name];
        let t = checked_f32(tensors, name, Some(var.dims()), &p)?;
        var.set(&t).map_err(|e| WeightsError::Format { path: p.clone(), msg: e.to_string() })?;
    }
    Ok(())
}

/// The file's tensor `name` as f32, checked: present, of shape `want` (any
/// where None) and finite; `p` names the file in errors.
pub fn checked_f32(tensors: &HashMap<String, Tensor>, name: &str, want: Option<&[usize]>, p: &str) -> Result<Tensor, WeightsError> {
    let Some(t) = tensors.get(name) else {
        return Err(WeightsError::Missing { path: p.into(), name: name.into() });
    };
    if let Some(want) = want
        && t.dims() != want
    {
        return Err(WeightsError::Shape { path: p.into(), name: name.into(), got: t.dims().to_vec(), want: want.to_vec() });
    }
    let t = t.to_dtype(DType::F32).map_err(|e| WeightsError::Format { path: p.into(), msg: e.to_string() })?;
    let finite = t.flatten_all().and_then(|f| f.to_vec1::<f32>()).map(|v| v.iter().all(|x| x.is_finite())).unwrap_or(false);
    if !finite {
        return Err(WeightsError::NonFinite { path: p.into(), name: name.into() });
    }
    Ok(t)
}

/// Writes tensors atomically, optionally as f16 (half the size on disk).
pub fn save_tensors(tensors: &HashMap<String, Tensor>, path: &Path, f16: bool) -> std::io::Result<()> {
    let conv: HashMap<String, Tensor> = tensors
        .iter()
        .map(|(k, v)| {
            let t = if f16 { v.to_dtype(DType::F16) } else { Ok(v.clone()) };
            t.map(|t| (k.clone(), t))
        })
        .collect::<candle_core::Result<_>>()
        .map_err(std::io::Error::other)?;
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let tmp = path.with_file_name(format!(".{name}.{}.tmp", std::process::id()));
    candle_core::safetensors::save(&conv, &tmp).map_err(std::io::Error::other)?;
    std::fs::rename(&tmp, path)
}

pub fn varmap_tensors(varmap: &VarMap) -> HashMap<String, Tensor> {
    let data = varmap.data().lock().unwrap_or_else(|e| e.into_inner());
    data.iter().map(|(k, v)| (k.clone(), v.as_tensor().clone())).collect()
}

/// The checked weights as plain tensors: optimising z then computes no
/// gradients for the ~8 M weights (the backward pass was 7× the forward).
pub fn frozen(varmap: &VarMap) -> candle_nn::VarBuilder<'static> {
    let t = varmap_tensors(varmap).into_iter().map(|(k, v)| (k, v.detach())).collect();
    candle_nn::VarBuilder::from_tensors(t, DType::F32, &Device::Cpu)
}

pub fn build<T>(path: &Path, r: candle_core::Result<T>) -> Result<T, WeightsError> {
    r.map_err(|e| WeightsError::Build { path: path.display().to_string(), msg: e.to_string() })
}
