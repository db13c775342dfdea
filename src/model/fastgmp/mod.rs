//! The global motion predictor on host memory, forward and backward: its
//! convolutions (`conv.rs`) and its group norms with PReLU, each
//! convolution's rows split over the cores once. Display decodes run the
//! forward on every edit; the root stage of in-betweening and
//! re-navigation differentiates through it every iteration, where candle's
//! convolution backward cost ~50 ms a step on a 128-frame window.

use std::sync::{Arc, Mutex};

use candle_core::{CpuStorage, CustomOp1, Layout, Result, Shape, Tensor};

use super::fastdec::Precision;
use super::gmp::Gmp;
use super::kernels::sgemm::{self, Packed};
use super::skelconv::{Conv, GroupNormT, PReluT};

mod conv;

use conv::FastConv;

struct Norm {
    groups: usize,
    w: Vec<f32>,
    b: Vec<f32>,
    slope: Vec<f32>,
}

impl Norm {
    fn new(n: &GroupNormT, a: &PReluT) -> Result<Self> {
        let (groups, w, b) = n.params();
        Ok(Norm { groups, w: w.to_vec1()?, b: b.to_vec1()?, slope: a.slopes().to_vec1()? })
    }

    /// GroupNorm over time and each group's channels, then PReLU, in place.
    fn apply(&self, x: &mut [f32], t: usize) {
        self.run(x, t, None);
    }

    /// The same, keeping the normalised values and each group's 1/σ for the backward.
    fn apply_saving(&self, x: &mut [f32], t: usize) -> NormSaved {
        let mut saved = NormSaved { xhat: vec![0.0; x.len()], inv: vec![0.0; self.groups] };
        self.run(x, t, Some(&mut saved));
        saved
    }

    /// Row by row (the rows are contiguous; a group's channels are not):
    /// one pass for every group's sums, one to normalise. Each row's group
    /// is a contiguous run of channels, summed in eight f32 lanes (then f64
    /// across rows) and normalised in one loop per run, so both passes
    /// vectorise.
    fn run(&self, x: &mut [f32], t: usize, mut keep: Option<&mut NormSaved>) {
        let c = self.w.len();
        let per = c / self.groups;
        let (mut s, mut s2) = (vec![0f64; self.groups], vec![0f64; self.groups]);
        for row in x[..t * c].chunks_exact(c) {
            for (g, ch) in row.chunks_exact(per).enumerate() {
                let (a, b) = lane_sums(ch, ch);
                s[g] += a as f64;
                s2[g] += b as f64;
            }
        }
        let n = (t * per) as f64;
        let stats: Vec<(f32, f32)> = (0..self.groups)
            .map(|g| {
                let mean = s[g] / n;
                let var = (s2[g] / n - mean * mean).max(0.0);
                (mean as f32, (1.0 / (var + 1e-5).sqrt()) as f32)
            })
            .collect();
        if let Some(k) = keep.as_deref_mut() {
            for (g, st) in stats.iter().enumerate() {
                k.inv[g] = st.1;
            }
        }
        for (r, row) in x[..t * c].chunks_exact_mut(c).enumerate() {
            for (g, run) in row.chunks_exact_mut(per).enumerate() {
                let (mean, iv) = stats[g];
                let ch = g * per..(g + 1) * per;
                let (w, b, slope) = (&self.w[ch.clone()], &self.b[ch.clone()], &self.slope[ch]);
                let act = |xh: f32, w: f32, b: f32, a: f32| {
                    let y = xh * w + b;
                    y * prelu_slope(y, a)
                };
                match keep.as_deref_mut() {
                    Some(k) => {
                        let xhat = &mut k.xhat[r * c + g * per..r * c + (g + 1) * per];
                        for ((((v, xo), &w), &b), &a) in run.iter_mut().zip(xhat).zip(w).zip(b).zip(slope) {
                            let xh = (*v - mean) * iv;
                            *xo = xh;
                            *v = act(xh, w, b, a);
                        }
                    }
                    None => {
                        for (((v, &w), &b), &a) in run.iter_mut().zip(w).zip(b).zip(slope) {
                            *v = act((*v - mean) * iv, w, b, a);
                        }
                    }
                }
            }
        }
    }

    /// Gradient at the output → gradient at the input, in place, row by
    /// row as the forward (each group's sums in f32 lanes per row, f64
    /// across rows).
    fn backward(&self, dy: &mut [f32], s: &NormSaved, t: usize) {
        let c = self.w.len();
        let per = c / self.groups;
        // Through PReLU and the affine map: d x̂, and per group Σ d x̂ and Σ d x̂·x̂.
        let (mut m1, mut m2) = (vec![0f64; self.groups], vec![0f64; self.groups]);
        for (row, xrow) in dy[..t * c].chunks_exact_mut(c).zip(s.xhat.chunks_exact(c)) {
            for (g, (run, xh)) in row.chunks_exact_mut(per).zip(xrow.chunks_exact(per)).enumerate() {
                let ch = g * per..(g + 1) * per;
                let (w, b, slope) = (&self.w[ch.clone()], &self.b[ch.clone()], &self.slope[ch]);
                for ((((d, &xh), &w), &b), &a) in run.iter_mut().zip(xh).zip(w).zip(b).zip(slope) {
                    let y = xh * w + b;
                    *d = *d * prelu_slope(y, a) * w;
                }
                let (a, b) = lane_sums(run, xh);
                m1[g] += a as f64;
                m2[g] += b as f64;
            }
        }
        let n = (t * per) as f64;
        let coef: Vec<(f32, f32, f32)> = (0..self.groups).map(|g| ((m1[g] / n) as f32, (m2[g] / n) as f32, s.inv[g])).collect();
        for (row, xrow) in dy[..t * c].chunks_exact_mut(c).zip(s.xhat.chunks_exact(c)) {
            for (g, (run, xh)) in row.chunks_exact_mut(per).zip(xrow.chunks_exact(per)).enumerate() {
                let (m1, m2, iv) = coef[g];
                for (d, &xh) in run.iter_mut().zip(xh) {
                    *d = iv * (*d - m1 - xh * m2);
                }
            }
        }
    }
}

/// PReLU's slope at y: 1 where y ≥ 0, else `a` (NaN included, as a branch
/// `if y >= 0.0` would), chosen by a bit mask so that the loops around it
/// vectorise; y·1 = y, so the values are the branch's.
#[inline(always)]
fn prelu_slope(y: f32, a: f32) -> f32 {
    let neg = 0u32.wrapping_sub(u32::from(y < 0.0 || y.is_nan()));
    f32::from_bits((a.to_bits() & neg) | (1f32.to_bits() & !neg))
}

/// (Σ a, Σ a·b) over a run, in eight f32 lanes (so the loop vectorises)
/// added up at the end.
fn lane_sums(a: &[f32], b: &[f32]) -> (f32, f32) {
    let (mut s, mut s2) = ([0f32; 8], [0f32; 8]);
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for l in 0..8 {
            s[l] += x[l];
            s2[l] += x[l] * y[l];
        }
    }
    let (mut a, mut b) = (s.iter().sum::<f32>(), s2.iter().sum::<f32>());
    for (x, y) in ra.iter().zip(rb) {
        a += x;
        b += x * y;
    }
    (a, b)
}

/// What a group norm's backward needs from its forward.
struct NormSaved {
    xhat: Vec<f32>,
    inv: Vec<f32>,
}

struct Block {
    conv: FastConv,
    norm: Norm,
    skip: FastConv,
    conv_back: FastConv,
    skip_back: FastConv,
}

impl Block {
    fn new(c: &Conv, n: &GroupNormT, a: &PReluT, s: &Conv) -> Result<Self> {
        let (conv, conv_back) = FastConv::new(c)?;
        let (skip, skip_back) = FastConv::new(s)?;
        Ok(Block { conv, norm: Norm::new(n, a)?, skip, conv_back, skip_back })
    }

    fn apply(&self, x: &[f32], t: usize, keep: Option<&mut Vec<NormSaved>>, precision: Precision) -> Vec<f32> {
        let mut h = self.conv.apply(x, t, precision);
        match keep {
            Some(k) => k.push(self.norm.apply_saving(&mut h, t)),
            None => self.norm.apply(&mut h, t),
        }
        for (a, b) in h.iter_mut().zip(self.skip.apply(x, t, precision)) {
            *a += b;
        }
        h
    }

    /// Gradient at the block's output → at its input.
    fn backward(&self, mut dh: Vec<f32>, s: &NormSaved, t: usize, precision: Precision) -> Vec<f32> {
        let mut dx = self.skip_back.apply(&dh, t, precision);
        self.norm.backward(&mut dh, s, t);
        for (a, b) in dx.iter_mut().zip(self.conv_back.apply(&dh, t, precision)) {
            *a += b;
        }
        dx
    }
}

pub struct FastGmp {
    blocks: Vec<Block>,
    out: Packed,
    out_back: Packed,
    out_bias: Vec<f32>,
    /// Input channels (J·15).
    n_in: usize,
}

/// A forward's activations, for the backward.
pub struct Saved {
    norms: Vec<NormSaved>,
    t: usize,
    /// The forward's precision, which the backward keeps.
    precision: Precision,
}

impl FastGmp {
    /// None where the packed kernel is unavailable (candle runs it then).
    pub fn new(g: &Gmp) -> Result<Option<Self>> {
        if !sgemm::available() {
            return Ok(None);
        }
        let (skel, conv, out) = g.parts();
        let mut blocks = Vec::new();
        for b in skel {
            let (c, n, a, s, pool) = b.parts();
            if pool {
                candle_core::bail!("fast predictor: pooling blocks are not supported");
            }
            blocks.push(Block::new(c, n, a, s)?);
        }
        for b in conv {
            let (c, n, a, s) = b.parts();
            blocks.push(Block::new(c, n, a, s)?);
        }
        let n_in = blocks.first().map_or(0, |b: &Block| b.conv.cin);
        let (n_out, n_hidden) = out.weight().dims2()?;
        let w: Vec<f32> = out.weight().flatten_all()?.to_vec1()?;
        let out_bias = match out.bias() {
            Some(b) => b.to_vec1()?,
            None => vec![0.0; n_out],
        };
        Ok(Some(FastGmp { blocks, out: Packed::new(&w, n_out, n_hidden), out_back: Packed::transposed(&w, n_out, n_hidden), out_bias, n_in }))
    }

    /// x (T × J·15), normalised → (T × 4), normalised: `Gmp::forward` for
    /// one clip, the convolutions' products in `precision`.
    pub fn forward(&self, x: &[f32], t: usize, precision: Precision) -> Vec<f32> {
        self.run(x, t, None, precision)
    }

    /// The forward, keeping what [`FastGmp::backward`] needs.
    pub fn forward_saving(&self, x: &[f32], t: usize, precision: Precision) -> (Vec<f32>, Saved) {
        let mut norms = Vec::with_capacity(self.blocks.len());
        let y = self.run(x, t, Some(&mut norms), precision);
        (y, Saved { norms, t, precision })
    }

    fn run(&self, x: &[f32], t: usize, mut keep: Option<&mut Vec<NormSaved>>, precision: Precision) -> Vec<f32> {
        let mut h = x.to_vec();
        for b in &self.blocks {
            h = b.apply(&h, t, keep.as_deref_mut(), precision);
        }
        let mut y = Vec::with_capacity(t * self.out.n_out);
        for _ in 0..t {
            y.extend_from_slice(&self.out_bias);
        }
        self.out.apply(&mut y, true, &h, t, 1);
        y
    }

    /// Gradient at the output (T × 4) → at the input (T × J·15).
    pub fn backward(&self, s: &Saved, dy: &[f32]) -> Vec<f32> {
        let t = s.t;
        let mut dh = vec![0f32; t * self.out_back.n_out];
        self.out_back.apply(&mut dh, false, dy, t, 1);
        for (b, n) in self.blocks.iter().zip(&s.norms).rev() {
            dh = b.backward(dh, n, t, s.precision);
        }
        dh
    }
}

/// The predictor as one candle op on (1, T, J·15) → (1, T, 4), with the
/// input gradient written out by hand.
struct GmpOp {
    gmp: Arc<FastGmp>,
    precision: Precision,
    /// The forward's input and activations, for the backward that follows it.
    saved: Mutex<Option<(Vec<f32>, Saved)>>,
}

impl CustomOp1 for GmpOp {
    fn name(&self) -> &'static str {
        "nemf-fast-gmp"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        let x = super::ops::contiguous_f32(s, l, "fast predictor")?.to_vec();
        let t = x.len() / self.gmp.n_in.max(1);
        let (y, saved) = self.gmp.forward_saving(&x, t, self.precision);
        *self.saved.lock().unwrap_or_else(|e| e.into_inner()) = Some((x, saved));
        Ok((CpuStorage::F32(y), Shape::from((1, t, self.gmp.out.n_out))))
    }

    fn bwd(&self, arg: &Tensor, _res: &Tensor, grad: &Tensor) -> Result<Option<Tensor>> {
        let x: Vec<f32> = arg.flatten_all()?.to_vec1()?;
        let t = x.len() / self.gmp.n_in.max(1);
        let cached = self.saved.lock().unwrap_or_else(|e| e.into_inner()).take();
        let saved = match cached {
            Some((a, s)) if a == x => s,
            _ => self.gmp.forward_saving(&x, t, self.precision).1,
        };
        let dy: Vec<f32> = grad.flatten_all()?.to_vec1()?;
        Ok(Some(Tensor::from_vec(self.gmp.backward(&saved, &dy), arg.shape(), arg.device())?))
    }
}

/// `Gmp::forward` of one clip's features x (1, T, J·15), differentiable in
/// x, the products in `precision`.
pub fn forward(gmp: &Arc<FastGmp>, x: &Tensor, precision: Precision) -> Result<Tensor> {
    let (b, _, c) = x.dims3()?;
    if b != 1 || c != gmp.n_in {
        candle_core::bail!("fast predictor: input (1, T, {}) expected, got {:?}", gmp.n_in, x.dims());
    }
    x.contiguous()?.apply_op1(GmpOp { gmp: gmp.clone(), precision, saved: Default::default() })
}

#[cfg(test)]
mod tests;
