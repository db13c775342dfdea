//! The packed product's micro-kernels for 16 vector registers (AVX2 + FMA)
//! and for 128-bit NEON: a panel's 32 columns as two halves of 16, six rows
//! a tile. Their reference test is the packed product's (`super::tests`),
//! run on every path the CPU supports.

/// Adds (or writes) the first `n` values of `buf` to the `n` floats at `row`.
///
/// # Safety
/// `row` points at `n` ≤ 16 writable `f32`s.
#[inline(always)]
pub(crate) unsafe fn store_row(row: *mut f32, buf: &[f32; 16], n: usize, accumulate: bool) {
    for (c, &v) in buf.iter().enumerate().take(n) {
        // SAFETY: c < n and `row` holds n values (the caller's contract).
        unsafe {
            let p = row.add(c);
            *p = if accumulate { *p + v } else { v };
        }
    }
}

#[cfg(target_arch = "x86_64")]
pub(super) mod avx2 {
    use std::arch::x86_64::*;

    use super::super::depth::Depth;

    /// R (≤ 6) rows × up to 32 columns over the depth indices `depth`, as
    /// two 16-column halves: y[r, c] (+)= Σ_kk x[r, kk] · panel[kk, c] for
    /// r < R, c < `cols`, kk in `depth`. The same sums in the same order as
    /// the plain product, in f32 with fused multiply-adds.
    ///
    /// # Safety
    /// * The CPU supports AVX2 and FMA.
    /// * `x` points at R rows of at least `k` readable `f32`s, row r starting
    ///   at `x + r·ldx`, where every index of `depth` is below k.
    /// * `panel` points at `k · 32` readable `f32`s (one packed panel).
    /// * `y` points at R rows of at least `cols` writable `f32`s, row r
    ///   starting at `y + r·ldy`, not aliasing `x` or `panel`; `cols ≤ 32`.
    #[target_feature(enable = "avx2,fma")]
    #[allow(clippy::too_many_arguments)]
    pub unsafe fn tile<const R: usize>(
        x: *const f32,
        ldx: usize,
        panel: *const f32,
        depth: impl Depth,
        y: *mut f32,
        ldy: usize,
        cols: usize,
        accumulate: bool,
    ) {
        for c0 in [0, 16] {
            if c0 >= cols {
                break;
            }
            let mut a0 = [_mm256_setzero_ps(); R];
            let mut a1 = [_mm256_setzero_ps(); R];
            // SAFETY: the loads read x rows up to k and the panel up to k·32
            // (`# Safety`); the stores write `cols − c0` ≤ 16 values of each
            // row from column c0, inside the rows' `cols`.
            unsafe {
                for j in 0..depth.len() {
                    let kk = depth.at(j);
                    let w = panel.add(kk * 32 + c0);
                    let w0 = _mm256_loadu_ps(w);
                    let w1 = _mm256_loadu_ps(w.add(8));
                    let xk = depth.x_at(j);
                    for r in 0..R {
                        let a = _mm256_set1_ps(*x.add(r * ldx + xk));
                        a0[r] = _mm256_fmadd_ps(a, w0, a0[r]);
                        a1[r] = _mm256_fmadd_ps(a, w1, a1[r]);
                    }
                }
                let n = (cols - c0).min(16);
                for r in 0..R {
                    let row = y.add(r * ldy + c0);
                    if n == 16 {
                        // A whole half: two vector stores (after two loads).
                        let (mut v0, mut v1) = (a0[r], a1[r]);
                        if accumulate {
                            v0 = _mm256_add_ps(v0, _mm256_loadu_ps(row));
                            v1 = _mm256_add_ps(v1, _mm256_loadu_ps(row.add(8)));
                        }
                        _mm256_storeu_ps(row, v0);
                        _mm256_storeu_ps(row.add(8), v1);
                        continue;
                    }
                    let mut buf = [0f32; 16];
                    _mm256_storeu_ps(buf.as_mut_ptr(), a0[r]);
                    _mm256_storeu_ps(buf.as_mut_ptr().add(8), a1[r]);
                    super::store_row(row, &buf, n, accumulate);
                }
            }
        }
    }
}

#[cfg(target_arch = "aarch64")]
pub(super) mod neon {
    use std::arch::aarch64::*;

    use super::super::depth::Depth;

    /// [`super::avx2::tile`] with four 4-lane NEON accumulators a row-half.
    ///
    /// # Safety
    /// As [`super::avx2::tile`], with NEON in place of AVX2 and FMA.
    #[target_feature(enable = "neon")]
    #[allow(clippy::too_many_arguments)]
    pub unsafe fn tile<const R: usize>(
        x: *const f32,
        ldx: usize,
        panel: *const f32,
        depth: impl Depth,
        y: *mut f32,
        ldy: usize,
        cols: usize,
        accumulate: bool,
    ) {
        for c0 in [0, 16] {
            if c0 >= cols {
                break;
            }
            let mut acc = [[vdupq_n_f32(0.0); 4]; R];
            // SAFETY: as in the AVX2 kernel: reads inside x's rows and the
            // panel, writes `cols − c0` ≤ 16 values of each row from c0.
            unsafe {
                for j in 0..depth.len() {
                    let kk = depth.at(j);
                    let w = panel.add(kk * 32 + c0);
                    let wv = [vld1q_f32(w), vld1q_f32(w.add(4)), vld1q_f32(w.add(8)), vld1q_f32(w.add(12))];
                    let xk = depth.x_at(j);
                    for r in 0..R {
                        let a = vdupq_n_f32(*x.add(r * ldx + xk));
                        for q in 0..4 {
                            acc[r][q] = vfmaq_f32(acc[r][q], wv[q], a);
                        }
                    }
                }
                let n = (cols - c0).min(16);
                for r in 0..R {
                    let mut buf = [0f32; 16];
                    for q in 0..4 {
                        vst1q_f32(buf.as_mut_ptr().add(4 * q), acc[r][q]);
                    }
                    super::store_row(y.add(r * ldy + c0), &buf, n, accumulate);
                }
            }
        }
    }
}
