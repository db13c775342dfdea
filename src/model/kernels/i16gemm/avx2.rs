//! The AVX2 micro-kernel of the 16-bit products and its row conversion.

use std::arch::x86_64::*;

use super::super::sgemm::depth::Depth;

/// R (≤ 6) rows × up to 16 columns: y[r, c] (+)= (Σ_p xq[r, p] · panel pair p)
/// · row_scale[r] · col_scale[c], where pair p of the depth indices `depth`
/// (`depth.at(2p)`, `depth.at(2p + 1)`) is multiplied by row r's 32-bit
/// word p, two 16-bit values (the first in the low half). The sums are
/// exact 32-bit integers (`vpmaddwd`, then `vpaddd`); the scaling is f32.
///
/// # Safety
/// * The CPU supports AVX2.
/// * `depth.len()` is even; every index of `depth` is below the panel's depth k.
/// * `xq` points at R rows of at least `depth.len() / 2` readable words,
///   row r at `xq + r·ldq`.
/// * `panel` points at `k · 16` readable `i16`s (one packed panel).
/// * `col_scale` points at 16 readable `f32`s.
/// * `y` points at R rows of at least `cols` writable `f32`s, row r at
///   `y + r·ldy`, not aliasing the inputs; `cols ≤ 16`.
/// * No sum over a row and column can leave the range of an `i32` (the
///   packing's range bound).
#[target_feature(enable = "avx2")]
#[allow(clippy::too_many_arguments)]
pub unsafe fn tile<const R: usize>(
    xq: *const u32,
    ldq: usize,
    panel: *const i16,
    depth: impl Depth,
    y: *mut f32,
    ldy: usize,
    cols: usize,
    row_scale: &[f32; R],
    col_scale: *const f32,
    accumulate: bool,
) {
    let mut a0 = [_mm256_setzero_si256(); R];
    let mut a1 = [_mm256_setzero_si256(); R];
    // SAFETY: the loads read depth rows of the panel, R rows of xq up to
    // len/2 words and 16 column scales; the stores write `cols` values of
    // each of y's R rows (`# Safety`).
    unsafe {
        for p in 0..depth.len() / 2 {
            let (k1, k2) = (depth.at(2 * p), depth.at(2 * p + 1));
            let r1 = _mm256_loadu_si256(panel.add(k1 * 16) as *const __m256i);
            let r2 = _mm256_loadu_si256(panel.add(k2 * 16) as *const __m256i);
            // The panel's column order makes these columns 0..8 and 8..16,
            // each 32-bit lane a column's (k1, k2) pair.
            let w0 = _mm256_unpacklo_epi16(r1, r2);
            let w1 = _mm256_unpackhi_epi16(r1, r2);
            for r in 0..R {
                let a = _mm256_set1_epi32(*xq.add(r * ldq + p) as i32);
                a0[r] = _mm256_add_epi32(a0[r], _mm256_madd_epi16(a, w0));
                a1[r] = _mm256_add_epi32(a1[r], _mm256_madd_epi16(a, w1));
            }
        }
        let (c0, c1) = (_mm256_loadu_ps(col_scale), _mm256_loadu_ps(col_scale.add(8)));
        for r in 0..R {
            let s = _mm256_set1_ps(row_scale[r]);
            let mut v0 = _mm256_mul_ps(_mm256_cvtepi32_ps(a0[r]), _mm256_mul_ps(c0, s));
            let mut v1 = _mm256_mul_ps(_mm256_cvtepi32_ps(a1[r]), _mm256_mul_ps(c1, s));
            let row = y.add(r * ldy);
            if cols == 16 {
                if accumulate {
                    v0 = _mm256_add_ps(v0, _mm256_loadu_ps(row));
                    v1 = _mm256_add_ps(v1, _mm256_loadu_ps(row.add(8)));
                }
                _mm256_storeu_ps(row, v0);
                _mm256_storeu_ps(row.add(8), v1);
                continue;
            }
            let mut buf = [0f32; 16];
            _mm256_storeu_ps(buf.as_mut_ptr(), v0);
            _mm256_storeu_ps(buf.as_mut_ptr().add(8), v1);
            crate::model::kernels::sgemm::store_row(row, &buf, cols, accumulate);
        }
    }
}

/// out[i] = x[i] · inv rounded to the nearest integer (ties to even) as
/// `i16`, for i < n, 16 at a time. The caller keeps |x·inv| within
/// ±32767 (a row scaled to its range).
///
/// # Safety
/// The CPU supports AVX2; `x` holds n readable `f32`s and `out` n writable `i16`s.
#[target_feature(enable = "avx2")]
pub unsafe fn quantise(x: *const f32, n: usize, inv: f32, out: *mut i16) {
    let s = _mm256_set1_ps(inv);
    let done = n - n % 16;
    // SAFETY: reads and writes below n (`# Safety`).
    unsafe {
        for i in (0..done).step_by(16) {
            let a = _mm256_cvtps_epi32(_mm256_mul_ps(_mm256_loadu_ps(x.add(i)), s));
            let b = _mm256_cvtps_epi32(_mm256_mul_ps(_mm256_loadu_ps(x.add(i + 8)), s));
            // packs works per 128-bit lane: [a0..4 b0..4 a4..8 b4..8] → in order.
            let p = _mm256_permute4x64_epi64(_mm256_packs_epi32(a, b), 0b11_01_10_00);
            _mm256_storeu_si256(out.add(i) as *mut __m256i, p);
        }
        for i in done..n {
            *out.add(i) = (*x.add(i) * inv).round_ties_even() as i16;
        }
    }
}
