//! The vector kernel of [`super::PackedBf16`]: f32 rows into bf16 pairs and
//! AVX512_BF16's `vdpbf16ps` over one 32-column weight panel, R rows at a
//! time (the tile unit's products are [`crate::model::kernels::amx`]).

use std::arch::x86_64::*;

/// `n` values (a multiple of 32) of `x` into n/2 bf16 pairs at `out`.
///
/// # Safety
/// The CPU has AVX-512F and AVX512_BF16; `x` points at `n` readable
/// f32s, `out` at n/2 writable u32s.
#[target_feature(enable = "avx512f,avx512bf16")]
pub unsafe fn convert(x: *const f32, n: usize, out: *mut u32) {
    // SAFETY: the reads stay below x + n and the writes below out + n/2
    // (see `# Safety`).
    unsafe {
        for i in (0..n).step_by(32) {
            let lo = _mm512_loadu_ps(x.add(i));
            let hi = _mm512_loadu_ps(x.add(i + 16));
            // Elements of the second operand go to the low half: x[i..i+16]
            // become bf16 elements 0..16, i.e. pairs in memory order.
            let v: __m512i = std::mem::transmute(_mm512_cvtne2ps_pbh(hi, lo));
            _mm512_storeu_si512(out.add(i / 2) as *mut __m512i, v);
        }
    }
}

/// R rows × up to 32 columns over the depth pairs `depth` (each below q):
/// y[r, c] (+)= Σ_d x[r, d] · W[c, d], products in bf16, sums in f32.
///
/// # Safety
/// * The CPU has AVX-512F and AVX512_BF16 ([`super::available`]).
/// * `x` points at R rows of at least `q` readable pairs (u32), row r at
///   `x + r·ldx`; `panel` at `q · 64` readable bf16 values (one panel);
///   every index of `depth` is below q (its input positions, `x_at`, too).
/// * `y` points at R rows of at least `cols` writable f32s, row r at
///   `y + r·ldy`, not aliasing `x` or `panel`; `cols ≤ 32`. Only the first
///   `cols` values of a row are read or written (masked).
#[target_feature(enable = "avx512f,avx512bf16")]
#[allow(clippy::too_many_arguments)]
pub unsafe fn tile<const R: usize>(
    x: *const u32,
    ldx: usize,
    panel: *const u16,
    depth: impl crate::model::kernels::sgemm::depth::Depth,
    y: *mut f32,
    ldy: usize,
    cols: usize,
    accumulate: bool,
) {
    let mut c0 = [_mm512_setzero_ps(); R];
    let mut c1 = [_mm512_setzero_ps(); R];
    // SAFETY: every load and store stays inside the regions of `# Safety`:
    // x rows up to q pairs, the panel up to q·64 values, y rows up to
    // `cols` through the masks.
    unsafe {
        for j in 0..depth.len() {
            let kk = depth.at(j);
            let w0: __m512bh = std::mem::transmute(_mm512_loadu_si512(panel.add(kk * 64) as *const __m512i));
            let w1: __m512bh = std::mem::transmute(_mm512_loadu_si512(panel.add(kk * 64 + 32) as *const __m512i));
            let xk = depth.x_at(j);
            for r in 0..R {
                let a: __m512bh = std::mem::transmute(_mm512_set1_epi32(*x.add(r * ldx + xk) as i32));
                c0[r] = _mm512_dpbf16_ps(c0[r], a, w0);
                c1[r] = _mm512_dpbf16_ps(c1[r], a, w1);
            }
        }
        crate::model::kernels::sgemm::avx512::store(&c0, &c1, y, ldy, cols, accumulate);
    }
}
