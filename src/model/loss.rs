//! The reconstruction energy shared by training, single-motion fitting and
//! test-time optimisation: geodesic rotation and orientation terms and an L1
//! term on FK positions (metres, as in the paper where λ_pos = 10).

use candle_core::{Device, Result, Tensor};

use super::fk::fk;
use super::ops::{geodesic, l1, sixd_to_mat};
use crate::motion::features::{FeatureConfig, ancestors};
use crate::motion::skeleton::Skeleton;

pub const LAMBDA_ROT: f64 = 1.0;
pub const LAMBDA_ORI: f64 = 1.0;
pub const LAMBDA_POS: f64 = 10.0;

/// Skeleton data the losses need, as tensors.
pub struct Kinematics {
    pub offsets: Tensor,
    pub parents: Vec<Option<usize>>,
    pub root: usize,
    pub skip: Vec<bool>,
    /// Joints the rotation loss covers: the root and everything below it.
    pub body: Tensor,
    pub body_idx: Vec<usize>,
}

impl Kinematics {
    pub fn new(skel: &Skeleton, features: &FeatureConfig, cm_per_unit: f32) -> Result<Self> {
        let anc = ancestors(skel, features.root);
        let m = cm_per_unit / 100.0;
        let off: Vec<f32> = skel.joints.iter().flat_map(|j| (j.offset * m).to_array()).collect();
        let skip: Vec<bool> = (0..skel.len()).map(|j| anc.contains(&j)).collect();
        let body_idx: Vec<usize> = (0..skel.len()).filter(|j| !skip[*j]).collect();
        let dev = Device::Cpu;
        Ok(Kinematics {
            offsets: Tensor::from_vec(off, (skel.len(), 3), &dev)?,
            parents: skel.parents(),
            root: features.root,
            body: Tensor::from_vec(body_idx.iter().map(|&i| i as u32).collect::<Vec<_>>(), body_idx.len(), &dev)?,
            body_idx,
            skip,
        })
    }

    /// Local FK positions (N, J, 3) in metres from (N, J, 3, 3) rotations.
    pub fn positions(&self, rot: &Tensor) -> Result<Tensor> {
        fk(rot, &self.offsets, &self.parents, self.root, &self.skip)
    }
}

/// The three reconstruction terms, each a mean.
pub struct Terms {
    pub rot: Tensor,
    pub ori: Tensor,
    pub pos: Tensor,
}

impl Terms {
    pub fn total(&self) -> Result<Tensor> {
        ((&self.rot * LAMBDA_ROT)? + (&self.ori * LAMBDA_ORI)?)? + (&self.pos * LAMBDA_POS)?
    }
}

/// `pred_local`, `gt_local`: (N, J, 6); `pred_orient`, `gt_orient`: (N, 6).
/// `gt_pos`: precomputed FK of the target, if the caller has it.
pub fn terms(kin: &Kinematics, pred_local: &Tensor, gt_local: &Tensor, pred_orient: &Tensor, gt_orient: &Tensor, gt_pos: Option<&Tensor>) -> Result<Terms> {
    let pr = sixd_to_mat(pred_local)?;
    let gr = sixd_to_mat(gt_local)?;
    let rot = geodesic(&pr.index_select(&kin.body, 1)?, &gr.index_select(&kin.body, 1)?)?.mean_all()?;
    let ori = geodesic(&sixd_to_mat(pred_orient)?, &sixd_to_mat(gt_orient)?)?.mean_all()?;
    let pp = kin.positions(&pr)?;
    let gp = match gt_pos {
        Some(p) => p.clone(),
        None => kin.positions(&gr)?.detach(),
    };
    let pos = l1(&pp.index_select(&kin.body, 1)?, &gp.index_select(&kin.body, 1)?)?;
    Ok(Terms { rot, ori, pos })
}
