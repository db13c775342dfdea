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
}

#[derive(Clone, Copy, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct ValMetrics {
    pub loss: f32,
    pub mpe_cm: f32,
    pub mre_deg: f32,
    pub moe_deg: f32,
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
    candle_core::safetensors::load_buffer(&bytes, &Device::Cpu).map_err(|e| WeightsError::Format { path: p, msg: e.to_string() })
}

/// Copies the file's tensors into every variable of `varmap`, converting to
/// f32; every variable must be present with its exact shape.
pub fn load_into(varmap: &VarMap, path: &Path) -> Result<(), WeightsError> {
    let p = path.display().to_string();
    let tensors = read_tensors(path)?;
    let data = varmap.data().lock().unwrap_or_else(|e| e.into_inner());
    let mut names: Vec<&String> = data.keys().collect();
    names.sort();
    for name in names {
        let var = &data[name];
        let Some(t) = tensors.get(name) else {
            return Err(WeightsError::Missing { path: p, name: name.clone() });
        };
        if t.dims() != var.dims() {
            return Err(WeightsError::Shape { path: p, name: name.clone(), got: t.dims().to_vec(), want: var.dims().to_vec() });
        }
        let t = t.to_dtype(DType::F32).map_err(|e| WeightsError::Format { path: p.clone(), msg: e.to_string() })?;
        let finite = t.flatten_all().and_then(|f| f.to_vec1::<f32>()).map(|v| v.iter().all(|x| x.is_finite())).unwrap_or(false);
        if !finite {
            return Err(WeightsError::NonFinite { path: p, name: name.clone() });
        }
        var.set(&t).map_err(|e| WeightsError::Format { path: p.clone(), msg: e.to_string() })?;
    }
    Ok(())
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
