//! Global motion predictor (supplement §1.1): local motion X → root velocity
//! (in the heading frame) and root height, per frame. Skeleton-convolution
//! residual blocks (no pooling, stride 1) then 1D residual blocks, kernel 15.

use candle_core::{Module, Result, Tensor};
use candle_nn::VarBuilder;
use serde::{Deserialize, Serialize};

use super::skelconv::{ConvResBlock, SkelResBlock, Topology};
use crate::motion::features::{GLOBAL_FEATURES, JOINT_FEATURES};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GmpConfig {
    pub joints: usize,
    pub parents: Vec<Option<usize>>,
    /// Channels per joint of the skeleton blocks.
    pub skel_channels: Vec<usize>,
    /// Channels of the 1D blocks.
    pub conv_channels: Vec<usize>,
    pub kernel: usize,
}

impl GmpConfig {
    pub fn cpu(joints: usize, parents: Vec<Option<usize>>) -> Self {
        GmpConfig { joints, parents, skel_channels: vec![8, 8, 8], conv_channels: vec![128, 128, 64, 64], kernel: 15 }
    }
}

pub struct Gmp {
    skel: Vec<SkelResBlock>,
    conv: Vec<ConvResBlock>,
    out: candle_nn::Linear,
}

impl Gmp {
    pub fn load(vb: VarBuilder, cfg: &GmpConfig) -> Result<Self> {
        let topo = Topology { parents: cfg.parents.clone() };
        let mut cin = JOINT_FEATURES;
        let mut skel = Vec::new();
        for (i, &c) in cfg.skel_channels.iter().enumerate() {
            skel.push(SkelResBlock::load(vb.pp(format!("skel{i}")), &topo, cin, c, cfg.kernel, 1, false)?);
            cin = c;
        }
        let mut cin = cin * cfg.joints;
        let mut conv = Vec::new();
        for (i, &c) in cfg.conv_channels.iter().enumerate() {
            conv.push(ConvResBlock::load(vb.pp(format!("conv{i}")), cin, c, cfg.kernel, 1)?);
            cin = c;
        }
        let out = candle_nn::linear(cin, GLOBAL_FEATURES, vb.pp("out"))?;
        Ok(Gmp { skel, conv, out })
    }

    pub fn parts(&self) -> (&[SkelResBlock], &[ConvResBlock], &candle_nn::Linear) {
        (&self.skel, &self.conv, &self.out)
    }

    /// `x`: (B, T, J·15), normalised → (B, T, 4), normalised.
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let mut h = x.clone();
        for b in &self.skel {
            h = b.forward(&h)?;
        }
        for b in &self.conv {
            h = b.forward(&h)?;
        }
        self.out.forward(&h)
    }
}
