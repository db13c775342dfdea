//! The decoder's linear maps on host memory: W kept plain, packed for the
//! f32 kernels (W and Wᵀ, for the backward) and, for the hidden layers, in
//! the path's reduced arithmetic (bf16, or 16-bit integers on AVX2); each
//! product picks its path and its threads by size.

use candle_core::{Result, Tensor};

use crate::model::kernels::reduced::Reduced;
use crate::model::kernels::sgemm::{self, Packed};

/// The arithmetic of the decoder's products, in decodes and optimisation
/// steps alike.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Precision {
    /// f32 throughout (`NEMF_DECODE=exact`: bit-stable across CPUs).
    Exact,
    /// The hidden, code and joint-rotation products, and the predictor's
    /// convolutions, with bf16 operands and f32 sums where the CPU has
    /// AVX512_BF16 (on the tile unit where it has AMX), with 16-bit integer
    /// operands and exact 32-bit sums on the AVX2 path
    /// (`kernels::i16gemm`), f32 elsewhere (NEON); the first layer's
    /// encoding product, the root orientation's output (6 values) and the
    /// predictor's output stay f32.
    #[default]
    Fast,
}

/// A linear map on host memory, W (out, in) row-major. Small products run
/// on one core (at K ≈ 10 rows thread hand-off costs more than the
/// arithmetic); large ones (decoding thousands of frames) on all cores.
pub(super) struct Lin {
    w: Vec<f32>,
    pub(super) n_out: usize,
    pub(super) n_in: usize,
    pub(super) b: Option<Vec<f32>>,
    /// W and Wᵀ packed for the f32 kernels, where the CPU has one.
    packed: Option<(Packed, Packed)>,
    /// W in the path's reduced arithmetic (bf16 or 16-bit integers) for
    /// [`Precision::Fast`] decodes, where the path has one.
    fast: Option<Reduced>,
    /// Wᵀ the same way, for the backward of [`Precision::Fast`] optimisation steps.
    fast_t: Option<Reduced>,
}

/// Threads for a product of this size: one below ~4 MFLOP.
pub(super) fn threads_for(m: usize, n: usize, k: usize) -> usize {
    if m * n * k > (1 << 22) { crate::parallel::threads() } else { 1 }
}

/// y = x·Wᵀ through the packed kernel: large products split their rows over
/// the cores; the few rows of an optimisation step at the keys split their
/// columns over two cores (`Packed::apply_small`: a thread hand-off there
/// costs ~1 µs, a spawned thread tens). Decodes of 64 rows or more run in
/// blocks per core already (`op::row_blocks`) and stay on their thread.
fn packed_product(p: &Packed, y: &mut [f32], x: &[f32], k: usize) {
    let threads = threads_for(k, p.n_out, p.n_in);
    if threads == 1 && k < 64 {
        p.apply_small(y, false, x, k);
    } else {
        p.apply(y, false, x, k, threads);
    }
}

/// y = x·Wᵀ in reduced precision as [`packed_product`] splits it: the few
/// rows of an optimisation step by columns over two cores, long decodes by rows.
fn reduced_product(p: &Reduced, x: &[f32], k: usize) -> Vec<f32> {
    let (n_in, n_out) = p.dims();
    let mut y = vec![0f32; k * n_out];
    let threads = threads_for(k, n_out, n_in);
    if threads == 1 && k < 64 {
        p.apply_small(&mut y, false, x, k);
    } else {
        crate::parallel::for_row_blocks(&mut y, n_out, threads, |block, r0| {
            let n = block.len() / n_out;
            p.apply(block, false, &x[r0 * n_in..(r0 + n) * n_in], n);
        });
    }
    y
}

/// dst (m × n, row-major) = lhs (m × k) · rhs, or dst += lhs · rhs when
/// `accumulate`; rhs element (i, j) at rhs[i·rs + j·cs].
#[allow(clippy::too_many_arguments)]
fn gemm_into(dst: &mut [f32], accumulate: bool, lhs: &[f32], m: usize, k: usize, rhs: &[f32], n: usize, rs: isize, cs: isize, parallel: bool) {
    assert!(dst.len() >= m * n && lhs.len() >= m * k);
    assert!(rs >= 0 && cs >= 0, "gemm_into: negative rhs strides");
    assert!(m == 0 || n == 0 || k == 0 || (k - 1) * (rs as usize) + (n - 1) * (cs as usize) < rhs.len(), "gemm_into: rhs too short");
    // SAFETY: the asserts above: dst holds m·n, lhs m·k values (row-major),
    // and every rhs index (i·rs + j·cs for i < k, j < n) is in bounds.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst.as_mut_ptr(),
            1,
            n as isize,
            accumulate,
            lhs.as_ptr(),
            1,
            k as isize,
            rhs.as_ptr(),
            cs,
            rs,
            if accumulate { 1.0 } else { 0.0 },
            1.0,
            false,
            false,
            false,
            if parallel && threads_for(m, n, k) > 1 { gemm::Parallelism::Rayon(0) } else { gemm::Parallelism::None },
        );
    }
}

fn matmul(lhs: &[f32], m: usize, k: usize, rhs: &[f32], n: usize, rs: isize, cs: isize) -> Vec<f32> {
    let mut dst = vec![0f32; m * n];
    gemm_into(&mut dst, false, lhs, m, k, rhs, n, rs, cs, true);
    dst
}

impl Lin {
    /// y (+)= x·Wᵀ (no bias) on the calling thread; reduced-precision
    /// products when `precision` is Fast and this map has them.
    pub(super) fn apply_into(&self, y: &mut [f32], accumulate: bool, x: &[f32], k: usize, precision: Precision) {
        match (&self.packed, &self.fast) {
            (_, Some(b)) if precision == Precision::Fast => b.apply(y, accumulate, x, k),
            (Some((p, _)), _) => p.apply(y, accumulate, x, k, 1),
            _ => gemm_into(y, accumulate, x, k, self.n_in, &self.w, self.n_out, 1, self.n_in as isize, false),
        }
    }

    /// `reduced`: also pack W for reduced-precision products (the hidden
    /// layers; bf16 or 16-bit integers, [`Reduced`]).
    /// `relu_inputs`: x is a ReLU's output (the hidden and output layers),
    /// so the f32 products skip its zeros ([`Packed::skipping_zero_inputs`]).
    pub(super) fn new(w: &Tensor, b: Option<&Tensor>, packed: bool, reduced: bool, relu_inputs: bool) -> Result<Self> {
        let (n_out, n_in) = w.dims2()?;
        let w: Vec<f32> = w.flatten_all()?.to_vec1()?;
        let reduced = packed && reduced;
        let wt = || -> Vec<f32> { (0..n_in).flat_map(|i| (0..n_out).map(move |o| (o, i))).map(|(o, i)| w[o * n_in + i]).collect() };
        let fast_t = if reduced { Reduced::new(&wt(), n_in, n_out, false) } else { None };
        let fast = if reduced { Reduced::new(&w, n_out, n_in, relu_inputs) } else { None };
        let forward = |p: Packed| if relu_inputs { p.skipping_zero_inputs() } else { p };
        let packed = (packed && sgemm::available()).then(|| (forward(Packed::new(&w, n_out, n_in)), Packed::transposed(&w, n_out, n_in)));
        Ok(Lin { w, n_out, n_in, b: b.map(|b| b.to_vec1()).transpose()?, packed, fast, fast_t })
    }
    /// x (k, in) → x·Wᵀ + b (k, out).
    pub(super) fn apply(&self, x: &[f32], k: usize) -> Result<Vec<f32>> {
        let mut y = match &self.packed {
            Some((p, _)) => {
                let mut y = vec![0f32; k * self.n_out];
                packed_product(p, &mut y, x, k);
                y
            }
            None => matmul(x, k, self.n_in, &self.w, self.n_out, 1, self.n_in as isize),
        };
        if let Some(b) = &self.b {
            for r in y.chunks_mut(self.n_out) {
                for (v, bb) in r.iter_mut().zip(b) {
                    *v += bb;
                }
            }
        }
        Ok(y)
    }
    /// [`Lin::apply`] with reduced-precision products for [`Precision::Fast`]
    /// where this map has them (the rows split over the cores as the f32 path's).
    pub(super) fn apply_with(&self, x: &[f32], k: usize, precision: Precision) -> Result<Vec<f32>> {
        let Some(r) = self.fast.as_ref().filter(|_| precision == Precision::Fast) else {
            return self.apply(x, k);
        };
        let mut y = reduced_product(r, x, k);
        if let Some(b) = &self.b {
            for r in y.chunks_exact_mut(self.n_out) {
                for (v, bb) in r.iter_mut().zip(b) {
                    *v += bb;
                }
            }
        }
        Ok(y)
    }

    /// [`Lin::back`] with reduced-precision products for [`Precision::Fast`]
    /// where this map has them.
    pub(super) fn back_with(&self, dy: &[f32], k: usize, precision: Precision) -> Result<Vec<f32>> {
        match self.fast_t.as_ref().filter(|_| precision == Precision::Fast) {
            Some(r) => Ok(reduced_product(r, dy, k)),
            None => self.back(dy, k),
        }
    }

    /// dy (k, out) → dy·W (k, in).
    pub(super) fn back(&self, dy: &[f32], k: usize) -> Result<Vec<f32>> {
        if let Some((_, pt)) = &self.packed {
            let mut y = vec![0f32; k * self.n_in];
            packed_product(pt, &mut y, dy, k);
            return Ok(y);
        }
        Ok(matmul(dy, k, self.n_out, &self.w, self.n_in, self.n_in as isize, 1))
    }
}
