//! Every reader of bytes a user can hand us, one function per kind of file,
//! from bytes to a typed result with the file's name in every error.
//!
//! The fuzz targets (`tests/fuzz`) and the replay of their corpus
//! (`tests/fuzz_corpus.rs`) call exactly these, so what is fuzzed is what the
//! CLI and the studio run. They are *not* guarded against panics (a fuzzer
//! must see them); the entry points that take user files are
//! ([`crate::io::load_motion`], [`crate::model::prior::Prior::load`],
//! the studio's project open).

use std::collections::HashMap;

use candle_core::{DType, Device, Tensor};
use candle_nn::VarMap;

use crate::motion::Skeleton;

/// The kinds of file a user opens, as the fuzz targets name them.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    Bvh,
    Gltf,
    Fbx,
    Project,
    ModelMeta,
    Weights,
    RenavPath,
    JointMap,
}

impl Kind {
    pub const ALL: [Kind; 8] = [Kind::Bvh, Kind::Gltf, Kind::Fbx, Kind::Project, Kind::ModelMeta, Kind::Weights, Kind::RenavPath, Kind::JointMap];

    /// The fuzz target's name (and its corpus folder).
    pub fn name(self) -> &'static str {
        match self {
            Kind::Bvh => "bvh",
            Kind::Gltf => "gltf",
            Kind::Fbx => "fbx",
            Kind::Project => "project",
            Kind::ModelMeta => "model_meta",
            Kind::Weights => "weights",
            Kind::RenavPath => "renav_path",
            Kind::JointMap => "joint_map",
        }
    }
}

/// A BVH clip.
pub fn bvh(bytes: &[u8], name: &str) -> Result<crate::motion::Motion, String> {
    crate::motion::bvh::parse_bytes(bytes).map_err(|e| format!("{name}:{}: {}", e.line, e.reason))
}

/// A .glb or .gltf clip (buffers embedded; external ones are refused here).
pub fn gltf(bytes: &[u8], name: &str) -> Result<crate::motion::Motion, String> {
    crate::io::gltf::parse_with_rate(bytes, name, None, None).map(|(m, _)| m).map_err(|e| e.to_string())
}

/// An FBX clip (its first animation), read by ufbx's C code.
pub fn fbx(bytes: &[u8], name: &str) -> Result<crate::motion::Motion, String> {
    crate::io::fbx::parse(bytes, name, None, &crate::io::AnimationPick::First).map_err(|e| e.to_string())
}

/// A studio project (`*.nemf.json`, clips embedded as BVH).
pub fn project(bytes: &[u8], name: &str) -> Result<crate::app::document::Document, String> {
    let text = std::str::from_utf8(bytes).map_err(|e| format!("{name}:0: not UTF-8 text: {e}"))?;
    crate::app::document::from_json(text, name).map_err(|e| e.to_string())
}

/// A model, predictor or latent-fit description (`nemf.json`, `gmp.json`,
/// `latent.json`): whichever of the three parses, checked as the loader
/// checks it before building anything.
pub fn model_meta(bytes: &[u8], name: &str) -> Result<(), String> {
    use crate::model::checkpoint::{GmpMeta, ModelMeta, meta_from_json};
    let model = meta_from_json::<ModelMeta>(bytes, name).map(drop);
    let gmp = || meta_from_json::<GmpMeta>(bytes, name).map(drop);
    let latent = || meta_from_json::<crate::model::latent_prior::LatentMeta>(bytes, name).map(drop);
    model.or_else(|_| gmp()).or_else(|_| latent()).map_err(|e| e.to_string())
}

/// The variables [`weights`] loads into: a few shapes and names like a
/// model's, so a fuzzed file can match, miss or mis-shape each.
pub fn weights_template() -> VarMap {
    let varmap = VarMap::new();
    let init = candle_nn::Init::Const(0.0);
    for (name, shape) in [("dec.l0.weight", vec![4usize, 3]), ("dec.l0.bias", vec![4]), ("enc.conv.weight", vec![2, 2, 3])] {
        // A fresh VarMap with fixed shapes cannot fail to create a variable.
        let _ = varmap.get(shape.as_slice(), name, init, DType::F32, &Device::Cpu);
    }
    varmap
}

/// A safetensors weights file, read into `into` as the model loader does
/// (every variable by name, shape checked, f16/bf16/f32 converted, finite).
pub fn weights(bytes: &[u8], name: &str, into: &VarMap) -> Result<HashMap<String, Tensor>, String> {
    use crate::model::checkpoint;
    let tensors = checkpoint::tensors_from_bytes(bytes, name).map_err(|e| e.to_string())?;
    checkpoint::set_vars(into, &tensors, name).map_err(|e| e.to_string())?;
    Ok(tensors)
}

/// A re-navigation path (`[[x, z], ...]`), checked as the solver checks it.
pub fn renav_path(bytes: &[u8], name: &str) -> Result<Vec<[f32; 2]>, String> {
    let pts = crate::edit::renav::path_from_json(bytes, name).map_err(|e| e.to_string())?;
    // What the solver does with it first: its length and an even resampling.
    let _ = crate::edit::renav::resample_path(&pts, 128);
    Ok(pts)
}

/// A joint map (`nemf map --json`, edited), resolved against `skel`.
pub fn joint_map(bytes: &[u8], name: &str, skel: &Skeleton) -> Result<crate::rig::JointMap, String> {
    let file = crate::rig::map_from_json(bytes, name)?;
    crate::rig::JointMap::resolve(skel, Some(&file)).map_err(|e| format!("{name}:0: {e}"))
}

/// What the readers that need more than bytes read against: the skeleton
/// joint maps are resolved on, the variables weights load into.
pub struct Context {
    pub skeleton: Skeleton,
    pub vars: VarMap,
}

impl Context {
    pub fn new(skeleton: Skeleton) -> Self {
        Context { skeleton, vars: weights_template() }
    }
}

/// Reads `bytes` as `kind`; the error text when refused.
pub fn read(kind: Kind, bytes: &[u8], name: &str, cx: &Context) -> Result<(), String> {
    match kind {
        Kind::Bvh => bvh(bytes, name).map(drop),
        Kind::Gltf => gltf(bytes, name).map(drop),
        Kind::Fbx => fbx(bytes, name).map(drop),
        Kind::Project => project(bytes, name).map(drop),
        Kind::ModelMeta => model_meta(bytes, name),
        Kind::Weights => weights(bytes, name, &cx.vars).map(drop),
        Kind::RenavPath => renav_path(bytes, name).map(drop),
        Kind::JointMap => joint_map(bytes, name, &cx.skeleton).map(drop),
    }
}
