//! The global motion predictor for inference on one clip, on host memory:
//! each convolution is a sum over taps of products with a shifted view of
//! the padded input (no im2col copy), through the packed AVX-512 kernel.
//! Display decodes run it on every edit; through candle it was a third of
//! the 2400-frame decode.

use candle_core::Result;

use super::gmp::Gmp;
use super::sgemm::{self, Packed};
use super::skelconv::{Conv, GroupNormT, PReluT};

struct FastConv {
    /// One packed (Cout × Cin) weight per tap.
    taps: Vec<Packed>,
    bias: Vec<f32>,
    cin: usize,
    cout: usize,
}

impl FastConv {
    fn new(c: &Conv) -> Result<Self> {
        let (w, b, k, stride) = c.effective()?;
        if stride != 1 {
            candle_core::bail!("fast predictor: stride {stride} convolutions are not supported");
        }
        let (rows, cout) = w.dims2()?;
        let cin = rows / k;
        let w: Vec<f32> = w.flatten_all()?.to_vec1()?;
        // Tap t's (Cin × Cout) block is W_tᵀ of y = x·W_tᵀ.
        let taps = (0..k).map(|t| Packed::transposed(&w[t * cin * cout..(t + 1) * cin * cout], cin, cout)).collect();
        Ok(FastConv { taps, bias: b.to_vec1()?, cin, cout })
    }

    /// x (T × Cin) → (T × Cout), "same" zero padding.
    fn apply(&self, x: &[f32], t: usize) -> Vec<f32> {
        let k = self.taps.len();
        let left = k / 2;
        let mut padded = vec![0f32; (t + k - 1) * self.cin];
        padded[left * self.cin..(left + t) * self.cin].copy_from_slice(&x[..t * self.cin]);
        let mut y = Vec::with_capacity(t * self.cout);
        for _ in 0..t {
            y.extend_from_slice(&self.bias);
        }
        for (tap, p) in self.taps.iter().enumerate() {
            p.apply(&mut y, true, &padded[tap * self.cin..(tap + t) * self.cin], t, 1);
        }
        y
    }
}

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
        let c = self.w.len();
        let per = c / self.groups;
        for g in 0..self.groups {
            let (mut s, mut s2) = (0f64, 0f64);
            for r in 0..t {
                for &v in &x[r * c + g * per..r * c + (g + 1) * per] {
                    s += v as f64;
                    s2 += v as f64 * v as f64;
                }
            }
            let n = (t * per) as f64;
            let mean = s / n;
            let var = (s2 / n - mean * mean).max(0.0);
            let (mean, iv) = (mean as f32, (1.0 / (var + 1e-5).sqrt()) as f32);
            for r in 0..t {
                for ch in g * per..(g + 1) * per {
                    let v = &mut x[r * c + ch];
                    let y = (*v - mean) * iv * self.w[ch] + self.b[ch];
                    *v = if y >= 0.0 { y } else { y * self.slope[ch] };
                }
            }
        }
    }
}

struct Block {
    conv: FastConv,
    norm: Norm,
    skip: FastConv,
}

impl Block {
    fn apply(&self, x: &[f32], t: usize) -> Vec<f32> {
        let mut h = self.conv.apply(x, t);
        self.norm.apply(&mut h, t);
        for (a, b) in h.iter_mut().zip(self.skip.apply(x, t)) {
            *a += b;
        }
        h
    }
}

pub struct FastGmp {
    blocks: Vec<Block>,
    out: Packed,
    out_bias: Vec<f32>,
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
            blocks.push(Block { conv: FastConv::new(c)?, norm: Norm::new(n, a)?, skip: FastConv::new(s)? });
        }
        for b in conv {
            let (c, n, a, s) = b.parts();
            blocks.push(Block { conv: FastConv::new(c)?, norm: Norm::new(n, a)?, skip: FastConv::new(s)? });
        }
        let (n_out, n_in) = out.weight().dims2()?;
        let w: Vec<f32> = out.weight().flatten_all()?.to_vec1()?;
        let out_bias = match out.bias() {
            Some(b) => b.to_vec1()?,
            None => vec![0.0; n_out],
        };
        Ok(Some(FastGmp { blocks, out: Packed::new(&w, n_out, n_in), out_bias }))
    }

    /// x (T × J·15), normalised → (T × 4), normalised: `Gmp::forward` for one clip.
    pub fn forward(&self, x: &[f32], t: usize) -> Vec<f32> {
        let mut h = x.to_vec();
        for b in &self.blocks {
            h = b.apply(&h, t);
        }
        let mut y = Vec::with_capacity(t * self.out.n_out);
        for _ in 0..t {
            y.extend_from_slice(&self.out_bias);
        }
        self.out.apply(&mut y, true, &h, t, 1);
        y
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::gmp::GmpConfig;
    use candle_core::{Device, Tensor};

    /// Both paths on the same input, for tests.
    fn compare(g: &Gmp, x: &Tensor) -> Result<Option<f32>> {
        let Some(f) = FastGmp::new(g)? else { return Ok(None) };
        let (_, t, _) = x.dims3()?;
        let want: Vec<f32> = g.forward(x)?.flatten_all()?.to_vec1()?;
        let got = f.forward(&x.flatten_all()?.to_vec1()?, t);
        Ok(Some(want.iter().zip(&got).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max)))
    }

    #[test]
    fn matches_the_candle_predictor() {
        let parents = vec![None, Some(0), Some(1), Some(1), Some(0)];
        let mut cfg = GmpConfig::cpu(5, parents);
        cfg.conv_channels = vec![24, 16];
        cfg.kernel = 5;
        let vm = candle_nn::VarMap::new();
        let g = Gmp::load(crate::model::init::seeded(&vm, 3), &cfg).unwrap();
        let x = Tensor::randn(0f32, 1.0, (1, 37, 5 * 15), &Device::Cpu).unwrap();
        match compare(&g, &x).unwrap() {
            Some(d) => assert!(d < 1e-3, "predictor outputs differ by {d}"),
            None => eprintln!("no AVX-512 here: the candle predictor is used"),
        }
    }
}
