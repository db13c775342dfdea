//! The packed product's AVX-512 micro-kernel: 12 rows × 32 columns a tile
//! (two 16-lane accumulators a row), and the masked store the bf16 kernel
//! shares.

use std::arch::x86_64::*;

/// R rows × up to 32 columns over the depth indices `depth`: y[r, c]
/// (+)= Σ_kk x[r, kk] · panel[kk, c] for r < R, c < `cols`, kk in
/// `depth`.
///
/// # Safety
/// * The CPU supports AVX-512F ([`super::available`]).
/// * `x` points at R rows of at least `k` readable `f32`s, row r starting
///   at `x + r·ldx`, where every index of `depth` is below k.
/// * `panel` points at `k · 32` readable `f32`s (one packed panel).
/// * `y` points at R rows of at least `cols` writable `f32`s, row r
///   starting at `y + r·ldy`, not aliasing `x` or `panel`; `cols ≤ 32`.
///   Only the first `cols` values of a row are read or written (masked).
#[target_feature(enable = "avx512f")]
#[allow(clippy::too_many_arguments)]
pub unsafe fn tile<const R: usize>(
    x: *const f32,
    ldx: usize,
    panel: *const f32,
    depth: impl super::depth::Depth,
    y: *mut f32,
    ldy: usize,
    cols: usize,
    accumulate: bool,
) {
    let mut c0 = [_mm512_setzero_ps(); R];
    let mut c1 = [_mm512_setzero_ps(); R];
    // SAFETY: every load and store below stays inside the regions the
    // caller guarantees (see `# Safety`): x rows up to k, the panel up to
    // k·32, y rows up to `cols` through the masks m0/m1.
    unsafe {
        for j in 0..depth.len() {
            let kk = depth.at(j);
            let w0 = _mm512_loadu_ps(panel.add(kk * 32));
            let w1 = _mm512_loadu_ps(panel.add(kk * 32 + 16));
            let xk = depth.x_at(j);
            for r in 0..R {
                let a = _mm512_set1_ps(*x.add(r * ldx + xk));
                c0[r] = _mm512_fmadd_ps(a, w0, c0[r]);
                c1[r] = _mm512_fmadd_ps(a, w1, c1[r]);
            }
        }
        store(&c0, &c1, y, ldy, cols, accumulate);
    }
}

/// Writes R rows of a tile's two 16-lane accumulators to y, the first
/// `cols` (≤ 32) values of each row through masks, added to what is
/// there when `accumulate`. Shared by the f32 and bf16 kernels.
///
/// # Safety
/// The CPU supports AVX-512F; `y` points at R rows of at least `cols`
/// writable `f32`s, row r starting at `y + r·ldy`.
#[target_feature(enable = "avx512f")]
#[inline]
pub unsafe fn store<const R: usize>(c0: &[__m512; R], c1: &[__m512; R], y: *mut f32, ldy: usize, cols: usize, accumulate: bool) {
    let m0: __mmask16 = if cols >= 16 { 0xffff } else { ((1u32 << cols) - 1) as u16 };
    let m1: __mmask16 = if cols >= 32 {
        0xffff
    } else if cols <= 16 {
        0
    } else {
        ((1u32 << (cols - 16)) - 1) as u16
    };
    // SAFETY: rows r < R of y hold `cols` values (see `# Safety`); the
    // masks touch no more.
    unsafe {
        for r in 0..R {
            let row = y.add(r * ldy);
            let (mut v0, mut v1) = (c0[r], c1[r]);
            if accumulate {
                v0 = _mm512_add_ps(v0, _mm512_maskz_loadu_ps(m0, row));
                v1 = _mm512_add_ps(v1, _mm512_maskz_loadu_ps(m1, row.add(16)));
            }
            _mm512_mask_storeu_ps(row, m0, v0);
            _mm512_mask_storeu_ps(row.add(16), m1, v1);
        }
    }
}
