//! Skeleton convolution and skeleton pooling (Aberman et al. 2020), as used
//! by the paper's encoders: a temporal convolution whose weights only connect
//! a joint to its neighbours in the skeleton graph, and pooling that merges
//! pairs of joints along chains so deeper layers see coarser body parts.

use candle_core::{Device, Module, Result, Tensor};
use candle_nn::{Init, VarBuilder};

/// A skeleton graph at one level of pooling.
#[derive(Clone, Debug)]
pub struct Topology {
    pub parents: Vec<Option<usize>>,
}

impl Topology {
    pub fn len(&self) -> usize {
        self.parents.len()
    }
    pub fn is_empty(&self) -> bool {
        self.parents.is_empty()
    }
    fn children(&self, j: usize) -> Vec<usize> {
        (0..self.len()).filter(|&c| self.parents[c] == Some(j)).collect()
    }
    /// Each joint with itself, its parent and its children.
    pub fn neighbours(&self) -> Vec<Vec<usize>> {
        (0..self.len())
            .map(|j| {
                let mut n = vec![j];
                n.extend(self.parents[j]);
                n.extend(self.children(j));
                n
            })
            .collect()
    }
    /// Merges a joint with its only child when that child continues a chain
    /// (has at most one child itself). Returns the groups and the coarser graph.
    pub fn pool(&self) -> (Vec<Vec<usize>>, Topology) {
        let n = self.len();
        let mut group_of = vec![usize::MAX; n];
        let mut groups: Vec<Vec<usize>> = Vec::new();
        for j in 0..n {
            if group_of[j] != usize::MAX {
                continue;
            }
            let ch = self.children(j);
            let g = groups.len();
            group_of[j] = g;
            let mut members = vec![j];
            if ch.len() == 1 && group_of[ch[0]] == usize::MAX && self.children(ch[0]).len() <= 1 {
                group_of[ch[0]] = g;
                members.push(ch[0]);
            }
            groups.push(members);
        }
        let parents = groups.iter().map(|m| self.parents[m[0]].map(|p| group_of[p])).collect();
        (groups, Topology { parents })
    }
}

/// Mask (J·Cout, J·Cin) letting each joint read only its neighbours.
fn neighbour_mask(topo: &Topology, cin: usize, cout: usize) -> Vec<f32> {
    let j = topo.len();
    let mut m = vec![0f32; j * cout * j * cin];
    for (jo, nb) in topo.neighbours().iter().enumerate() {
        for co in 0..cout {
            let row = (jo * cout + co) * j * cin;
            for &ji in nb {
                for ci in 0..cin {
                    m[row + ji * cin + ci] = 1.0;
                }
            }
        }
    }
    m
}

/// Averaging matrix (J·C, G·C) for the pooling groups, applied on the right.
fn pool_matrix(groups: &[Vec<usize>], joints: usize, c: usize, dev: &Device) -> Result<Tensor> {
    let g = groups.len();
    let mut m = vec![0f32; joints * c * g * c];
    for (gi, members) in groups.iter().enumerate() {
        let w = 1.0 / members.len() as f32;
        for &j in members {
            for k in 0..c {
                m[(j * c + k) * g * c + gi * c + k] = w;
            }
        }
    }
    Tensor::from_vec(m, (joints * c, g * c), dev)
}

/// A 1D convolution over time-major activations (B, T, C), written as
/// im2col + one matmul: candle's native conv backward (a naive transposed
/// convolution on CPU) was the training bottleneck. An optional mask turns it
/// into a skeleton convolution.
pub struct Conv {
    /// (K·Cin, Cout), rows ordered [tap][channel].
    w: Tensor,
    b: Tensor,
    mask: Option<Tensor>,
    k: usize,
    stride: usize,
}

impl Conv {
    /// `mask`: (Cout, Cin) connectivity, shared by every tap.
    pub fn load(vb: VarBuilder, cin: usize, cout: usize, k: usize, stride: usize, mask: Option<Vec<f32>>) -> Result<Self> {
        let density = mask.as_ref().map_or(1.0, |m| m.iter().sum::<f32>() as f64 / m.len().max(1) as f64);
        let fan_in = (cin * k) as f64 * density;
        let bound = (3.0 / fan_in.max(1.0)).sqrt();
        let w = vb.get_with_hints((k * cin, cout), "weight", Init::Uniform { lo: -bound, up: bound })?;
        let b = vb.get_with_hints(cout, "bias", Init::Const(0.0))?;
        let mask = match mask {
            Some(m) => {
                // (Cout, Cin) → (K·Cin, Cout).
                let t = Tensor::from_vec(m, (cout, cin), vb.device())?.t()?;
                Some(Tensor::cat(&vec![t; k], 0)?.contiguous()?)
            }
            None => None,
        };
        Ok(Conv { w, b, mask, k, stride })
    }

    /// The effective (masked) weight (K·Cin, Cout), bias, taps and stride.
    pub fn effective(&self) -> Result<(Tensor, &Tensor, usize, usize)> {
        let w = match &self.mask {
            Some(m) => self.w.mul(m)?,
            None => self.w.clone(),
        };
        Ok((w, &self.b, self.k, self.stride))
    }
}

impl Module for Conv {
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let (b, t, c) = x.dims3()?;
        let (k, s) = (self.k, self.stride);
        let t_out = t.div_ceil(s);
        // "Same" padding: output frame i reads input frames i·s − left + tap.
        let left = if s == 1 { k / 2 } else { k.saturating_sub(s) / 2 };
        let need = (t_out - 1) * s + k;
        let right = need.saturating_sub(t + left);
        let mut parts = Vec::new();
        if left > 0 {
            parts.push(Tensor::zeros((b, left, c), x.dtype(), x.device())?);
        }
        parts.push(x.clone());
        if right > 0 {
            parts.push(Tensor::zeros((b, right + s, c), x.dtype(), x.device())?);
        } else if s > 1 {
            parts.push(Tensor::zeros((b, s, c), x.dtype(), x.device())?);
        }
        let padded = Tensor::cat(&parts, 1)?;
        let mut cols = Vec::with_capacity(k);
        for tap in 0..k {
            let v = padded.narrow(1, tap, t_out * s)?;
            let v = if s > 1 { v.reshape((b, t_out, s, c))?.narrow(2, 0, 1)?.squeeze(2)? } else { v };
            cols.push(v);
        }
        let cols = if k > 1 { Tensor::cat(&cols, 2)? } else { cols.pop().expect("one tap") };
        let w = match &self.mask {
            Some(m) => self.w.mul(m)?,
            None => self.w.clone(),
        };
        let y = cols.reshape((b * t_out, k * c))?.matmul(&w)?;
        y.broadcast_add(&self.b)?.reshape((b, t_out, ()))
    }
}

/// GroupNorm over time-major (B, T, C): statistics per group over T and the
/// group's channels.
pub struct GroupNormT {
    groups: usize,
    w: Tensor,
    b: Tensor,
}

impl GroupNormT {
    pub fn load(vb: VarBuilder, groups: usize, channels: usize) -> Result<Self> {
        Ok(GroupNormT { groups, w: vb.get_with_hints(channels, "weight", Init::Const(1.0))?, b: vb.get_with_hints(channels, "bias", Init::Const(0.0))? })
    }
}

impl GroupNormT {
    pub fn params(&self) -> (usize, &Tensor, &Tensor) {
        (self.groups, &self.w, &self.b)
    }
}

impl Module for GroupNormT {
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let (b, t, c) = x.dims3()?;
        let g = self.groups;
        let v = x.reshape((b, t, g, c / g))?;
        let mean = v.mean_keepdim(3)?.mean_keepdim(1)?;
        let vc = v.broadcast_sub(&mean)?;
        let var = vc.sqr()?.mean_keepdim(3)?.mean_keepdim(1)?;
        let y = vc.broadcast_div(&(var + 1e-5)?.sqrt()?)?.reshape((b, t, c))?;
        y.broadcast_mul(&self.w)?.broadcast_add(&self.b)
    }
}

/// PReLU with one slope per channel of time-major input.
pub struct PReluT {
    a: Tensor,
}

impl PReluT {
    pub fn load(vb: VarBuilder, channels: usize) -> Result<Self> {
        Ok(PReluT { a: vb.get_with_hints(channels, "weight", Init::Const(0.25))? })
    }
}

impl PReluT {
    pub fn slopes(&self) -> &Tensor {
        &self.a
    }
}

impl Module for PReluT {
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let pos = x.relu()?;
        let neg = (x - &pos)?;
        pos + neg.broadcast_mul(&self.a)?
    }
}

/// Residual block on (B, T, J·C): skeleton conv → GroupNorm (one group per
/// joint) → PReLU, plus a masked 1×1 shortcut, then optional skeleton pooling.
pub struct SkelResBlock {
    conv: Conv,
    norm: GroupNormT,
    act: PReluT,
    skip: Conv,
    pool: Option<Tensor>,
    pub out_topology: Topology,
    pub out_channels: usize,
}

impl SkelResBlock {
    pub fn load(vb: VarBuilder, topo: &Topology, cin: usize, cout: usize, k: usize, stride: usize, pool: bool) -> Result<Self> {
        let j = topo.len();
        let mask = neighbour_mask(topo, cin, cout);
        let conv = Conv::load(vb.pp("conv"), j * cin, j * cout, k, stride, Some(mask.clone()))?;
        let norm = GroupNormT::load(vb.pp("norm"), j, j * cout)?;
        let act = PReluT::load(vb.pp("act"), j * cout)?;
        let skip = Conv::load(vb.pp("skip"), j * cin, j * cout, 1, stride, Some(mask))?;
        let (pool_m, out_topology) = if pool {
            let (groups, next) = topo.pool();
            (Some(pool_matrix(&groups, j, cout, vb.device())?), next)
        } else {
            (None, topo.clone())
        };
        Ok(SkelResBlock { conv, norm, act, skip, pool: pool_m, out_topology, out_channels: cout })
    }
}

impl SkelResBlock {
    /// (conv, norm, act, skip, whether it pools).
    pub fn parts(&self) -> (&Conv, &GroupNormT, &PReluT, &Conv, bool) {
        (&self.conv, &self.norm, &self.act, &self.skip, self.pool.is_some())
    }
}

impl Module for SkelResBlock {
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let h = self.act.forward(&self.norm.forward(&self.conv.forward(x)?)?)?;
        let y = (h + self.skip.forward(x)?)?;
        match &self.pool {
            Some(p) => y.broadcast_matmul(p),
            None => Ok(y),
        }
    }
}

/// Plain 1D residual block on (B, T, C): conv → GroupNorm → PReLU plus a
/// 1×1 shortcut. (The norm keeps activations bounded; without it the root
/// encoder's outputs reached 10³ at initialisation.)
pub struct ConvResBlock {
    conv: Conv,
    norm: GroupNormT,
    act: PReluT,
    skip: Conv,
}

impl ConvResBlock {
    pub fn load(vb: VarBuilder, cin: usize, cout: usize, k: usize, stride: usize) -> Result<Self> {
        let groups = (1..=8).rev().find(|g| cout.is_multiple_of(*g)).unwrap_or(1);
        Ok(ConvResBlock {
            conv: Conv::load(vb.pp("conv"), cin, cout, k, stride, None)?,
            norm: GroupNormT::load(vb.pp("norm"), groups, cout)?,
            act: PReluT::load(vb.pp("act"), cout)?,
            skip: Conv::load(vb.pp("skip"), cin, cout, 1, stride, None)?,
        })
    }
}

impl ConvResBlock {
    pub fn parts(&self) -> (&Conv, &GroupNormT, &PReluT, &Conv) {
        (&self.conv, &self.norm, &self.act, &self.skip)
    }
}

impl Module for ConvResBlock {
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        self.act.forward(&self.norm.forward(&self.conv.forward(x)?)?)? + self.skip.forward(x)?
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pooling_merges_chains() {
        // 0 → 1 → 2 → 3 (a chain) and 0 → 4.
        let t = Topology { parents: vec![None, Some(0), Some(1), Some(2), Some(0)] };
        let (groups, next) = t.pool();
        assert_eq!(groups, vec![vec![0], vec![1, 2], vec![3], vec![4]]);
        assert_eq!(next.parents, vec![None, Some(0), Some(1), Some(0)]);
        assert_eq!(t.neighbours()[0], vec![0, 1, 4]);
    }

    #[test]
    fn mask_blocks_far_joints() {
        let t = Topology { parents: vec![None, Some(0), Some(1)] };
        let v = neighbour_mask(&t, 1, 1);
        // Joint 0 sees 0 and 1 but not 2.
        assert_eq!(&v[0..3], &[1.0, 1.0, 0.0]);
        assert_eq!(&v[3..6], &[1.0, 1.0, 1.0]);
    }

    #[test]
    fn im2col_conv_matches_direct_sum() {
        use candle_nn::VarMap;
        let vm = VarMap::new();
        let vb = VarBuilder::from_varmap(&vm, candle_core::DType::F32, &Device::Cpu);
        let conv = Conv::load(vb, 2, 3, 4, 2, None).unwrap();
        let (b, t, c) = (2, 9, 2);
        let xs: Vec<f32> = (0..b * t * c).map(|i| ((i * 37) % 11) as f32 - 5.0).collect();
        let x = Tensor::from_vec(xs.clone(), (b, t, c), &Device::Cpu).unwrap();
        let y = conv.forward(&x).unwrap();
        assert_eq!(y.dims(), &[2, 5, 3]);
        let w: Vec<f32> = conv.w.flatten_all().unwrap().to_vec1().unwrap();
        let yv: Vec<f32> = y.flatten_all().unwrap().to_vec1().unwrap();
        // Output i reads frames 2i − 1 + tap (zero outside the clip).
        for bi in 0..b {
            for i in 0..5 {
                for co in 0..3 {
                    let mut acc = 0.0;
                    for tap in 0..4 {
                        let f = (2 * i + tap) as i64 - 1;
                        if f < 0 || f >= t as i64 {
                            continue;
                        }
                        for ci in 0..c {
                            acc += xs[(bi * t + f as usize) * c + ci] * w[(tap * c + ci) * 3 + co];
                        }
                    }
                    let got = yv[(bi * 5 + i) * 3 + co];
                    assert!((got - acc).abs() < 1e-4, "{got} {acc}");
                }
            }
        }
    }
}
