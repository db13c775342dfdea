//! Turns a BVH folder into normalised training tensors, shared by the VAE
//! and the global motion predictor.

use std::path::Path;

use candle_core::{Device, Tensor};
use glam::Vec3;

use super::train::TrainError;
use crate::motion::dataset::{self, WindowConfig, Windows};
use crate::motion::features::{FeatureConfig, JOINT_FEATURES, Normalizer};
use crate::motion::skeleton::Skeleton;
use crate::motion::units::units_to_cm;

pub struct Prepared {
    pub train: Windows,
    pub val: Windows,
    pub features: FeatureConfig,
    pub skeleton: Skeleton,
    pub cm_per_unit: f32,
    pub train_clips: usize,
    pub val_clips: usize,
}

pub fn prepare(dir: &Path, wcfg: &WindowConfig, features: Option<FeatureConfig>) -> Result<Prepared, TrainError> {
    prepare_with(dir, wcfg, features, Augment::default())
}

/// Extra training clips made from the real ones; validation clips stay as
/// they are.
#[derive(Clone, Copy, Debug, Default)]
pub struct Augment {
    /// Every training clip also played backwards (the data is mostly
    /// forward walking, and backward walks drifted).
    pub reversed: bool,
    /// Every training clip (and its reversal) also mirrored left for right
    /// ([`crate::rig::mirror`]).
    pub mirrored: bool,
}

/// [`prepare`] with the training clips augmented by `aug`.
pub fn prepare_with(dir: &Path, wcfg: &WindowConfig, features: Option<FeatureConfig>, aug: Augment) -> Result<Prepared, TrainError> {
    let mut set = dataset::load_dir(dir, true)?;
    for f in &set.failed {
        eprintln!("warning: skipped {f}");
    }
    dataset::check_skeletons(&set)?;
    let Some(first) = set.motions.first() else {
        return Err(TrainError::NoClips(dir.display().to_string()));
    };
    let features = features.unwrap_or_else(|| FeatureConfig::detect(first, Vec3::Y));
    let cm_per_unit = units_to_cm(first);
    let skeleton = first.skeleton.clone();
    let (mut tr, mut va) = (vec![], vec![]);
    for (i, n) in set.names.iter().enumerate() {
        if dataset::is_validation(n) { va.push(i) } else { tr.push(i) }
    }
    let train_clips = tr.len();
    if aug.reversed {
        for i in tr.clone() {
            let back = set.motions[i].reversed();
            set.motions.push(back);
            tr.push(set.motions.len() - 1);
        }
    }
    if aug.mirrored {
        let mirror = crate::rig::mirror::Mirror::for_clip(&set.motions[0], &crate::rig::JointMap::detect(&skeleton), &skeleton)
            .map_err(|e| TrainError::Mirror(format!("{}: {e}", set.names[0])))?;
        for i in tr.clone() {
            let m = mirror.apply(&set.motions[i]);
            set.motions.push(m);
            tr.push(set.motions.len() - 1);
        }
    }
    let train = dataset::build_windows(&set.motions, &tr, &features, wcfg);
    let vcfg = WindowConfig { stride: wcfg.len, ..wcfg.clone() };
    let val = dataset::build_windows(&set.motions, &va, &features, &vcfg);
    Ok(Prepared { train, val, features, skeleton, cm_per_unit, train_clips, val_clips: va.len() })
}

/// Statistics over the real (unpadded) frames only.
pub fn fit_norm(data: &[f32], valid: &[usize], len: usize, dim: usize) -> Normalizer {
    let mut rows = Vec::new();
    for (w, &v) in valid.iter().enumerate() {
        rows.extend_from_slice(&data[w * len * dim..(w * len + v) * dim]);
    }
    Normalizer::fit(&rows, dim)
}

/// Windows as tensors: normalised X (N, T·D), root 6D (N, T·6), the 6D
/// local rotations cut from the raw X (N, T·J·6) and the raw global features.
pub struct Tensors {
    pub x: Tensor,
    pub root: Tensor,
    pub rot: Tensor,
    pub global: Vec<f32>,
    pub valid: Vec<usize>,
    pub len: usize,
    pub joints: usize,
}

pub fn to_tensors(w: &Windows, norm: &Normalizer) -> candle_core::Result<Tensors> {
    let n = w.count();
    let (t, j) = (w.len, w.joints);
    let d = j * JOINT_FEATURES;
    let mut rot = Vec::with_capacity(n * t * j * 6);
    for row in w.x.chunks_exact(JOINT_FEATURES) {
        rot.extend_from_slice(&row[6..12]);
    }
    let mut x = w.x.clone();
    norm.apply(&mut x);
    let dev = Device::Cpu;
    Ok(Tensors {
        x: Tensor::from_vec(x, (n, t * d), &dev)?,
        root: Tensor::from_vec(w.root_orient.clone(), (n, t * 6), &dev)?,
        rot: Tensor::from_vec(rot, (n, t * j * 6), &dev)?,
        global: w.global.clone(),
        valid: w.valid.clone(),
        len: t,
        joints: j,
    })
}
