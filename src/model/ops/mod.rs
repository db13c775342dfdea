//! Differentiable rotation ops in candle, mirroring the glam versions in
//! `motion::rotation` (forward kinematics is `model::fk`), tiny batched
//! products, and the helpers the hand-written ops share.

use candle_core::{CpuStorage, CustomOp1, D, DType, Layout, Module, Result, Shape, Tensor};
use candle_nn::VarBuilder;

mod sixd;
pub(crate) use sixd::SixdFrame;
pub use sixd::sixd_to_mat;

/// arccos with a gradient; the input is clamped to (−1, 1) first so the
/// gradient −1/√(1−x²) stays finite ("safe arccos").
struct Acos;

impl CustomOp1 for Acos {
    fn name(&self) -> &'static str {
        "acos"
    }
    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        let Some((a, b)) = l.contiguous_offsets() else { candle_core::bail!("acos: input must be contiguous") };
        match s {
            CpuStorage::F32(v) => Ok((CpuStorage::F32(v[a..b].iter().map(|x| x.acos()).collect()), l.shape().clone())),
            CpuStorage::F64(v) => Ok((CpuStorage::F64(v[a..b].iter().map(|x| x.acos()).collect()), l.shape().clone())),
            _ => candle_core::bail!("acos: only f32/f64"),
        }
    }
    fn bwd(&self, arg: &Tensor, _res: &Tensor, grad: &Tensor) -> Result<Option<Tensor>> {
        let d = (1.0 - arg.sqr()?)?.sqrt()?.recip()?.neg()?;
        Ok(Some(grad.mul(&d)?))
    }
}

pub fn safe_acos(x: &Tensor) -> Result<Tensor> {
    x.clamp(-1.0 + 1e-6, 1.0 - 1e-6)?.contiguous()?.apply_op1(Acos)
}

/// A batch of tiny matrix products (…, M, K) · (…, K, N), M, K, N ≤ 4:
/// rotations and offsets in forward kinematics. candle runs a general
/// matrix product per batch item, whose fixed cost (~1 µs) made these
/// products most of a re-navigation step (thousands of 3×3 products).
struct SmallMatMul {
    m: usize,
    k: usize,
    n: usize,
}

/// The f32 values of a contiguous CPU tensor, for the hand-written ops;
/// `what` names the op in the error.
pub(crate) fn contiguous_f32<'a>(s: &'a CpuStorage, l: &Layout, what: &str) -> Result<&'a [f32]> {
    let Some((a, b)) = l.contiguous_offsets() else { candle_core::bail!("{what}: input must be contiguous") };
    match s {
        CpuStorage::F32(v) => Ok(&v[a..b]),
        _ => candle_core::bail!("{what}: only f32"),
    }
}

/// c[i] = a[i] · b[i] for row-major blocks; `ta`/`tb` read a block transposed.
#[allow(clippy::too_many_arguments)]
fn small_products(a: &[f32], b: &[f32], batch: usize, m: usize, k: usize, n: usize, ta: bool, tb: bool) -> Vec<f32> {
    // a block: m × k (stored k × m when ta); b block: k × n (stored n × k when tb).
    let mut c = vec![0f32; batch * m * n];
    for i in 0..batch {
        let (ab, bb, cb) = (&a[i * m * k..(i + 1) * m * k], &b[i * k * n..(i + 1) * k * n], &mut c[i * m * n..(i + 1) * m * n]);
        for r in 0..m {
            for col in 0..n {
                let mut acc = 0f32;
                for q in 0..k {
                    let x = if ta { ab[q * m + r] } else { ab[r * k + q] };
                    let y = if tb { bb[col * k + q] } else { bb[q * n + col] };
                    acc += x * y;
                }
                cb[r * n + col] = acc;
            }
        }
    }
    c
}

impl candle_core::CustomOp2 for SmallMatMul {
    fn name(&self) -> &'static str {
        "small-matmul"
    }
    fn cpu_fwd(&self, s1: &CpuStorage, l1: &Layout, s2: &CpuStorage, l2: &Layout) -> Result<(CpuStorage, Shape)> {
        let (a, b) = (contiguous_f32(s1, l1, "small matmul")?, contiguous_f32(s2, l2, "small matmul")?);
        let batch = a.len() / (self.m * self.k);
        let mut dims = l1.shape().dims().to_vec();
        let nd = dims.len();
        dims[nd - 1] = self.n;
        Ok((CpuStorage::F32(small_products(a, b, batch, self.m, self.k, self.n, false, false)), Shape::from(dims)))
    }
    fn bwd(&self, a: &Tensor, b: &Tensor, _res: &Tensor, grad: &Tensor) -> Result<(Option<Tensor>, Option<Tensor>)> {
        let (av, bv): (Vec<f32>, Vec<f32>) = (a.flatten_all()?.to_vec1()?, b.flatten_all()?.to_vec1()?);
        let g: Vec<f32> = grad.flatten_all()?.to_vec1()?;
        let batch = av.len() / (self.m * self.k);
        // dA = G·Bᵀ (m × k), dB = Aᵀ·G (k × n).
        let da = small_products(&g, &bv, batch, self.m, self.n, self.k, false, true);
        let db = small_products(&av, &g, batch, self.k, self.m, self.n, true, false);
        Ok((Some(Tensor::from_vec(da, a.shape(), a.device())?), Some(Tensor::from_vec(db, b.shape(), b.device())?)))
    }
}

/// `a` (…, M, K) · `b` (…, K, N) with the same leading dimensions, for M,
/// K, N ≤ 4 (other sizes and dtypes go to candle's matmul).
pub fn small_matmul(a: &Tensor, b: &Tensor) -> Result<Tensor> {
    let (da, db) = (a.dims(), b.dims());
    let nd = da.len();
    let small = nd >= 2
        && db.len() == nd
        && da[..nd - 2] == db[..nd - 2]
        && da[nd - 1] == db[nd - 2]
        && da[nd - 2] <= 4
        && da[nd - 1] <= 4
        && db[nd - 1] <= 4
        && a.dtype() == DType::F32
        && b.dtype() == DType::F32
        && a.device().is_cpu();
    if !small {
        return a.matmul(b);
    }
    a.contiguous()?.apply_op2(&b.contiguous()?, SmallMatMul { m: da[nd - 2], k: da[nd - 1], n: db[nd - 1] })
}

/// Running sums down the rows of a (T, C) tensor, y[t] = Σ_{k≤t} x[k], as
/// one op on the CPU in f32: candle's cumsum builds a T × T triangle and
/// multiplies by it, each way, at every step of an optimisation that
/// integrates a root path. Other dtypes and devices take candle's.
pub fn cumsum_rows(x: &Tensor) -> Result<Tensor> {
    if x.dtype() != DType::F32 || !x.device().is_cpu() || x.rank() != 2 {
        return x.cumsum(0);
    }
    x.contiguous()?.apply_op1(CumsumRows)
}

struct CumsumRows;

impl CustomOp1 for CumsumRows {
    fn name(&self) -> &'static str {
        "cumsum-rows"
    }
    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        let x = contiguous_f32(s, l, "running sums")?;
        let c = l.shape().dims()[1];
        let mut y = x.to_vec();
        for t in 1..y.len() / c.max(1) {
            let (done, row) = y.split_at_mut(t * c);
            for (v, p) in row[..c].iter_mut().zip(&done[(t - 1) * c..]) {
                *v += p;
            }
        }
        Ok((CpuStorage::F32(y), l.shape().clone()))
    }
    fn bwd(&self, arg: &Tensor, _res: &Tensor, grad: &Tensor) -> Result<Option<Tensor>> {
        // dx[k] = Σ_{t≥k} dy[t]: running sums from the last row up.
        let mut g: Vec<f32> = grad.flatten_all()?.to_vec1()?;
        let c = arg.dim(1)?;
        let rows = g.len() / c.max(1);
        for t in (0..rows.saturating_sub(1)).rev() {
            let (row, after) = g.split_at_mut((t + 1) * c);
            for (v, n) in row[t * c..].iter_mut().zip(&after[..c]) {
                *v += n;
            }
        }
        Ok(Some(Tensor::from_vec(g, arg.shape(), arg.device())?))
    }
}

pub fn cross(a: &Tensor, b: &Tensor) -> Result<Tensor> {
    let c = |t: &Tensor, i: usize| t.narrow(D::Minus1, i, 1);
    let (a0, a1, a2) = (c(a, 0)?, c(a, 1)?, c(a, 2)?);
    let (b0, b1, b2) = (c(b, 0)?, c(b, 1)?, c(b, 2)?);
    Tensor::cat(&[((&a1 * &b2)? - (&a2 * &b1)?)?, ((&a2 * &b0)? - (&a0 * &b2)?)?, ((&a0 * &b1)? - (&a1 * &b0)?)?], D::Minus1)
}

/// Geodesic angle (radians) between rotation matrices (…, 3, 3): arccos((tr(A Bᵀ) − 1)/2).
pub fn geodesic(a: &Tensor, b: &Tensor) -> Result<Tensor> {
    // tr(A Bᵀ) = Σ A∘B.
    let tr = (a * b)?.sum(D::Minus1)?.sum(D::Minus1)?;
    safe_acos(&((tr - 1.0)? * 0.5)?)
}

/// LayerNorm from basic ops (candle's fused kernel has no backward pass).
pub struct LayerNorm {
    w: Tensor,
    b: Tensor,
}

impl LayerNorm {
    pub fn load(vb: VarBuilder, dim: usize) -> Result<Self> {
        Ok(LayerNorm { w: vb.get_with_hints(dim, "weight", candle_nn::Init::Const(1.0))?, b: vb.get_with_hints(dim, "bias", candle_nn::Init::Const(0.0))? })
    }
}

impl LayerNorm {
    /// (γ, β).
    pub fn params(&self) -> (&Tensor, &Tensor) {
        (&self.w, &self.b)
    }

    /// Inference only: ReLU(LN(a + z)) in one pass over host memory, rows
    /// split across cores. `a`: (B, S, W); `z`: (B, 1, W). Chaining the same
    /// as a dozen candle ops cost ~2 ns per element per op in decoding.
    pub fn add_norm_relu(&self, a: &Tensor, z: &Tensor) -> Result<Tensor> {
        let (b, s, w) = a.dims3()?;
        let mut av: Vec<f32> = a.flatten_all()?.to_vec1()?;
        let zv: Vec<f32> = z.flatten_all()?.to_vec1()?;
        let gw: Vec<f32> = self.w.to_vec1()?;
        let gb: Vec<f32> = self.b.to_vec1()?;
        let row = |r: &mut [f32], zr: &[f32]| {
            let mut mean = 0f32;
            for k in 0..w {
                r[k] += zr[k];
                mean += r[k];
            }
            mean /= w as f32;
            let mut var = 0f32;
            for v in r.iter() {
                var += (v - mean) * (v - mean);
            }
            let inv = 1.0 / (var / w as f32 + 1e-5).sqrt();
            for k in 0..w {
                r[k] = ((r[k] - mean) * inv * gw[k] + gb[k]).max(0.0);
            }
        };
        let threads = crate::parallel::threads();
        let rows_per = (b * s).div_ceil(threads).max(1);
        std::thread::scope(|sc| {
            for (ci, chunk) in av.chunks_mut(rows_per * w).enumerate() {
                let zv = &zv;
                let row = &row;
                sc.spawn(move || {
                    for (ri, r) in chunk.chunks_mut(w).enumerate() {
                        let bi = (ci * rows_per + ri) / s;
                        row(r, &zv[bi * w..(bi + 1) * w]);
                    }
                });
            }
        });
        Tensor::from_vec(av, (b, s, w), a.device())
    }
}

impl Module for LayerNorm {
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let mean = x.mean_keepdim(D::Minus1)?;
        let xc = x.broadcast_sub(&mean)?;
        let var = xc.sqr()?.mean_keepdim(D::Minus1)?;
        let y = xc.broadcast_div(&(var + 1e-5)?.sqrt()?)?;
        y.broadcast_mul(&self.w)?.broadcast_add(&self.b)
    }
}

/// GroupNorm over (B, C, T) from basic ops.
pub struct GroupNorm {
    groups: usize,
    w: Tensor,
    b: Tensor,
}

impl GroupNorm {
    pub fn load(vb: VarBuilder, groups: usize, channels: usize) -> Result<Self> {
        Ok(GroupNorm {
            groups,
            w: vb.get_with_hints(channels, "weight", candle_nn::Init::Const(1.0))?,
            b: vb.get_with_hints(channels, "bias", candle_nn::Init::Const(0.0))?,
        })
    }
}

impl Module for GroupNorm {
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let (b, c, t) = x.dims3()?;
        let g = x.reshape((b, self.groups, (c / self.groups) * t))?;
        let mean = g.mean_keepdim(D::Minus1)?;
        let gc = g.broadcast_sub(&mean)?;
        let var = gc.sqr()?.mean_keepdim(D::Minus1)?;
        let y = gc.broadcast_div(&(var + 1e-5)?.sqrt()?)?.reshape((b, c, t))?;
        y.broadcast_mul(&self.w.reshape((1, c, 1))?)?.broadcast_add(&self.b.reshape((1, c, 1))?)
    }
}

/// PReLU with one slope per channel of (B, C, T) input.
pub struct PRelu {
    a: Tensor,
}

impl PRelu {
    pub fn load(vb: VarBuilder, channels: usize) -> Result<Self> {
        Ok(PRelu { a: vb.get_with_hints(channels, "weight", candle_nn::Init::Const(0.25))? })
    }
}

impl Module for PRelu {
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let c = self.a.dim(0)?;
        let pos = x.relu()?;
        let neg = (x - &pos)?;
        pos + neg.broadcast_mul(&self.a.reshape((1, c, 1))?)?
    }
}

/// Mean L1 distance.
pub fn l1(a: &Tensor, b: &Tensor) -> Result<Tensor> {
    (a - b)?.abs()?.mean_all()
}

pub fn f32_vec(t: &Tensor) -> Result<Vec<f32>> {
    t.to_dtype(DType::F32)?.flatten_all()?.to_vec1()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::motion::rotation::{geodesic as glam_geodesic, quat_to_6d};
    use candle_core::Device;
    use glam::{Mat3, Quat};

    #[test]
    fn sixd_and_geodesic_match_glam() {
        let qs = [Quat::from_rotation_y(0.3), Quat::from_euler(glam::EulerRot::ZXY, 0.4, -1.2, 2.0)];
        let d: Vec<f32> = qs.iter().flat_map(|q| quat_to_6d(*q)).collect();
        let t = Tensor::from_vec(d, (2, 6), &Device::Cpu).unwrap();
        let m = sixd_to_mat(&t).unwrap();
        let v: Vec<f32> = m.flatten_all().unwrap().to_vec1().unwrap();
        for (k, q) in qs.iter().enumerate() {
            let g = Mat3::from_quat(*q);
            for r in 0..3 {
                for c in 0..3 {
                    assert!((v[k * 9 + r * 3 + c] - g.col(c)[r]).abs() < 1e-5);
                }
            }
        }
        let a = m.narrow(0, 0, 1).unwrap();
        let b = m.narrow(0, 1, 1).unwrap();
        let ang: Vec<f32> = geodesic(&a, &b).unwrap().to_vec1().unwrap();
        assert!((ang[0] - glam_geodesic(qs[0], qs[1])).abs() < 1e-4);
    }

    #[test]
    fn running_sums_match_candle_in_values_and_gradients() {
        let dev = Device::Cpu;
        for (t, c) in [(1, 2), (2, 3), (37, 2)] {
            let x = candle_core::Var::from_tensor(&Tensor::randn(0f32, 1.0, (t, c), &dev).unwrap()).unwrap();
            let w = Tensor::randn(0f32, 1.0, (t, c), &dev).unwrap();
            let (want, got) = (x.as_tensor().cumsum(0).unwrap(), cumsum_rows(x.as_tensor()).unwrap());
            let d = (&want - &got).unwrap().abs().unwrap().max_all().unwrap().to_scalar::<f32>().unwrap();
            assert!(d < 1e-4, "{t}×{c}: values differ by {d}");
            let g1 = (want * &w).unwrap().sum_all().unwrap().backward().unwrap();
            let g2 = (got * &w).unwrap().sum_all().unwrap().backward().unwrap();
            let (a, b) = (g1.get(x.as_tensor()).unwrap(), g2.get(x.as_tensor()).unwrap());
            let d = (a - b).unwrap().abs().unwrap().max_all().unwrap().to_scalar::<f32>().unwrap();
            assert!(d < 1e-4, "{t}×{c}: gradients differ by {d}");
        }
    }

    #[test]
    fn small_matmul_matches_candle_values_and_gradients() {
        let dev = Device::Cpu;
        for (m, k, n) in [(3, 3, 3), (3, 3, 1), (2, 4, 3)] {
            let a = candle_core::Var::from_tensor(&Tensor::randn(0f32, 1.0, (5, 4, m, k), &dev).unwrap()).unwrap();
            let b = candle_core::Var::from_tensor(&Tensor::randn(0f32, 1.0, (5, 4, k, n), &dev).unwrap()).unwrap();
            let w = Tensor::randn(0f32, 1.0, (5, 4, m, n), &dev).unwrap();
            let want = a.as_tensor().matmul(b.as_tensor()).unwrap();
            // b as a transposed view: the op takes any layout.
            let bt = b.as_tensor().transpose(2, 3).unwrap().contiguous().unwrap().transpose(2, 3).unwrap();
            let got = small_matmul(a.as_tensor(), &bt).unwrap();
            let d = (&want - &got).unwrap().abs().unwrap().max_all().unwrap().to_scalar::<f32>().unwrap();
            assert!(d < 1e-5, "{m}×{k}·{k}×{n}: values differ by {d}");
            let g1 = (want * &w).unwrap().sum_all().unwrap().backward().unwrap();
            let g2 = (got * &w).unwrap().sum_all().unwrap().backward().unwrap();
            for v in [&a, &b] {
                let x = g1.get(v.as_tensor()).unwrap();
                let y = g2.get(v.as_tensor()).unwrap();
                let d = (x - y).unwrap().abs().unwrap().max_all().unwrap().to_scalar::<f32>().unwrap();
                assert!(d < 1e-4, "{m}×{k}·{k}×{n}: gradients differ by {d}");
            }
        }
    }

    #[test]
    fn acos_gradient_is_finite_and_correct() {
        let x = candle_core::Var::new(&[0.5f32, 1.0, -1.0], &Device::Cpu).unwrap();
        let y = safe_acos(x.as_tensor()).unwrap().sum_all().unwrap();
        let g = y.backward().unwrap();
        let gx: Vec<f32> = g.get(x.as_tensor()).unwrap().to_vec1().unwrap();
        assert!((gx[0] + 1.0 / 0.75f32.sqrt()).abs() < 1e-4);
        assert!(gx.iter().all(|v| v.is_finite()));
    }
}
