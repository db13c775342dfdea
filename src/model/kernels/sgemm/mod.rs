//! y = x·Wᵀ for the decoder's fixed weights, with W packed once into
//! 32-column panels that a micro-kernel streams contiguously: AVX-512
//! (12 rows × 32 columns a tile), AVX2 + FMA and NEON (6 rows × 16 columns,
//! twice a panel), whichever [`crate::model::kernels::simd::level`] picks. The `gemm`
//! crate repacks W on every call — most of the cost of the few-row products
//! of an optimisation step — and only uses AVX-512 behind a nightly
//! feature. On the portable path the caller keeps the `gemm` products.

pub(crate) mod depth;
mod narrow;

use depth::{All, Gathered, Listed, gather, nonzero_columns, worth_listing};

/// Columns per panel: two 16-lane registers.
const NR: usize = 32;
/// Rows per micro-tile: 2·MR accumulators plus the panel and broadcast
/// registers stay within the 32 vector registers.
const MR: usize = 12;
/// Rows per micro-tile of the 16-register (AVX2) and 128-bit (NEON)
/// kernels, which cover a panel as two 16-column halves: 2·6 (AVX2) or 4·6
/// (NEON) accumulators plus the panel and broadcast registers fit.
const MR_NARROW: usize = 6;

/// Multiply-adds below which [`Packed::apply_small`] stays on one thread.
pub(crate) const SPLIT_MIN: usize = 1 << 18;

/// The output pointer shared by the two halves of a split product, which
/// write disjoint columns.
#[derive(Clone, Copy)]
pub(crate) struct SharedOut(pub(crate) *mut f32);

impl SharedOut {
    pub(crate) fn get(self) -> *mut f32 {
        self.0
    }
}

// SAFETY: the halves holding it write disjoint columns of one buffer that
// outlives them (see `Packed::apply_small`).
unsafe impl Send for SharedOut {}
// SAFETY: as above.
unsafe impl Sync for SharedOut {}

/// `$kernel::<R>(args…)` for the R = `$r` rows (1..=12) of a micro-tile:
/// the kernels take the row count as a constant so their accumulators stay
/// in registers. Only the AVX-512 kernels have 7..=12-row tiles.
#[cfg(target_arch = "x86_64")]
macro_rules! by_rows {
    ($r:expr, $($kernel:ident)::+ ($($arg:expr),* $(,)?)) => {
        match $r {
            12 => $($kernel)::+::<12>($($arg),*),
            11 => $($kernel)::+::<11>($($arg),*),
            10 => $($kernel)::+::<10>($($arg),*),
            9 => $($kernel)::+::<9>($($arg),*),
            8 => $($kernel)::+::<8>($($arg),*),
            7 => $($kernel)::+::<7>($($arg),*),
            r => $crate::model::kernels::sgemm::by_rows_narrow!(r, $($kernel)::+($($arg),*)),
        }
    };
}
#[cfg(target_arch = "x86_64")]
pub(crate) use by_rows;

/// [`by_rows!`] for the narrow kernels' 1..=6 rows (and its own 1..=6).
macro_rules! by_rows_narrow {
    ($r:expr, $($kernel:ident)::+ ($($arg:expr),* $(,)?)) => {
        match $r {
            6 => $($kernel)::+::<6>($($arg),*),
            5 => $($kernel)::+::<5>($($arg),*),
            4 => $($kernel)::+::<4>($($arg),*),
            3 => $($kernel)::+::<3>($($arg),*),
            2 => $($kernel)::+::<2>($($arg),*),
            _ => $($kernel)::+::<1>($($arg),*),
        }
    };
}
// Named by `by_rows!`'s expansion (the narrow kernels' own dispatch is in this module).
#[cfg(target_arch = "x86_64")]
pub(crate) use by_rows_narrow;

/// Whether this process runs the packed kernel (a vector path was chosen).
pub fn available() -> bool {
    crate::model::kernels::simd::level() != crate::model::kernels::simd::Simd::Portable
}

/// W (n_out × n_in, row-major) as ⌈n_out/32⌉ panels of n_in × 32, the
/// missing columns of the last panel zero.
pub struct Packed {
    pub n_out: usize,
    pub n_in: usize,
    panels: Vec<f32>,
    /// The vector path its products take (the process's, unless a test chose).
    simd: crate::model::kernels::simd::Simd,
    /// The inputs are mostly exact zeros (a ReLU's output): each micro-tile
    /// sums only over the input columns not zero in all its rows
    /// ([`Packed::skipping_zero_inputs`]).
    sparse: bool,
}

impl Packed {
    pub fn new(w: &[f32], n_out: usize, n_in: usize) -> Self {
        Self::for_path(w, n_out, n_in, crate::model::kernels::simd::level())
    }

    /// Packed for a given vector path (the reference tests run each one the
    /// CPU supports); panics on a path without a kernel or unsupported here.
    pub fn for_path(w: &[f32], n_out: usize, n_in: usize, simd: crate::model::kernels::simd::Simd) -> Self {
        assert!(simd != crate::model::kernels::simd::Simd::Portable && simd.supported(), "no packed kernel for {simd:?} on this CPU");
        assert_eq!(w.len(), n_out * n_in);
        let np = n_out.div_ceil(NR);
        let mut panels = vec![0f32; np * n_in * NR];
        for o in 0..n_out {
            let (p, c) = (o / NR, o % NR);
            for i in 0..n_in {
                panels[(p * n_in + i) * NR + c] = w[o * n_in + i];
            }
        }
        Packed { n_out, n_in, panels, simd, sparse: false }
    }

    /// This map's inputs are a ReLU's outputs, mostly exact zeros: every
    /// micro-tile then lists the input columns that are not zero in at
    /// least one of its rows and sums over those alone. The result is the
    /// full product's (the same sums in the same order, less terms that
    /// are exactly 0·w); the work falls with the share of zeros that
    /// neighbouring rows have in common — consecutive frames of a decode.
    pub fn skipping_zero_inputs(mut self) -> Self {
        self.sparse = true;
        self
    }

    /// Packs Wᵀ, for products with W itself (dy·W in a backward pass).
    pub fn transposed(w: &[f32], n_out: usize, n_in: usize) -> Self {
        Self::transposed_for(w, n_out, n_in, crate::model::kernels::simd::level())
    }

    /// [`Packed::transposed`] for a given vector path.
    pub fn transposed_for(w: &[f32], n_out: usize, n_in: usize, simd: crate::model::kernels::simd::Simd) -> Self {
        let mut t = vec![0f32; w.len()];
        for o in 0..n_out {
            for i in 0..n_in {
                t[i * n_out + o] = w[o * n_in + i];
            }
        }
        Packed::for_path(&t, n_in, n_out, simd)
    }

    /// y (m × n_out) = x (m × n_in) · Wᵀ, or y += … when `accumulate`.
    /// Rows are split across `threads` scoped threads.
    pub fn apply(&self, y: &mut [f32], accumulate: bool, x: &[f32], m: usize, threads: usize) {
        assert!(x.len() >= m * self.n_in && y.len() >= m * self.n_out);
        assert!(available(), "packed kernel needs a vector path (NEMF_SIMD)");
        let threads = threads.clamp(1, m.div_ceil(MR).max(1));
        if threads == 1 {
            self.rows(&mut y[..m * self.n_out], accumulate, &x[..m * self.n_in], m);
            return;
        }
        // Whole micro-tiles per thread.
        let per = m.div_ceil(threads).div_ceil(MR) * MR;
        std::thread::scope(|s| {
            for (yc, xc) in y[..m * self.n_out].chunks_mut(per * self.n_out).zip(x[..m * self.n_in].chunks(per * self.n_in)) {
                let rows = xc.len() / self.n_in;
                s.spawn(move || self.rows(yc, accumulate, xc, rows));
            }
        });
    }

    /// [`Packed::apply`] for a few rows (a product inside one optimisation
    /// step): the panels (output columns) split in two halves, one on this
    /// thread and one on [`crate::parallel::join`]'s helper, when this
    /// thread may use two cores and the product is worth it; else on this
    /// thread alone. Same result as `apply` to the last bit (each output is
    /// the same sum in the same order).
    pub fn apply_small(&self, y: &mut [f32], accumulate: bool, x: &[f32], m: usize) {
        assert!(x.len() >= m * self.n_in && y.len() >= m * self.n_out);
        assert!(available(), "packed kernel needs a vector path (NEMF_SIMD)");
        let np = self.n_out.div_ceil(NR);
        if np < 2 || m * self.n_in * self.n_out < SPLIT_MIN || crate::parallel::threads() < 2 {
            self.rows(&mut y[..m * self.n_out], accumulate, &x[..m * self.n_in], m);
            return;
        }
        let half = np / 2;
        let out = SharedOut(y.as_mut_ptr());
        let x = &x[..m * self.n_in];
        // `out` points at y, which holds m·n_out values (asserted above); the
        // halves write the disjoint column ranges of panels 0..half and
        // half..np of every row, and `join` returns only after both are
        // done, while `y` is still borrowed mutably here.
        crate::parallel::join(
            // SAFETY: see above (panels 0..half).
            || unsafe { self.panel_rows(out.get(), self.n_out, accumulate, x, self.n_in, m, 0..half) },
            // SAFETY: see above (panels half..np).
            || unsafe { self.panel_rows(out.get(), self.n_out, accumulate, x, self.n_in, m, half..np) },
        );
    }

    /// Contiguous rows on the calling thread.
    fn rows(&self, y: &mut [f32], accumulate: bool, x: &[f32], m: usize) {
        self.apply_strided(y, self.n_out, accumulate, x, self.n_in, m);
    }

    /// y (+)= X·Wᵀ on the calling thread, where row r of X is
    /// `x[r·ldx .. r·ldx + n_in]`: rows may overlap (`ldx < n_in`). A
    /// convolution over time is then one product: with frames of `c`
    /// channels stored one after another, `k` consecutive frames are one
    /// contiguous row of k·c values, and the next output's row starts `c`
    /// values later.
    ///
    /// Row r of y is `y[r·ldy .. r·ldy + n_out]` (ldy ≥ n_out: a block of
    /// columns of a wider output, written in place).
    pub fn apply_strided(&self, y: &mut [f32], ldy: usize, accumulate: bool, x: &[f32], ldx: usize, m: usize) {
        assert!(available(), "packed kernel needs a vector path (NEMF_SIMD)");
        assert!(ldx > 0 && ldy >= self.n_out, "apply_strided: ldx 0 or ldy below n_out");
        assert!(m == 0 || y.len() >= (m - 1) * ldy + self.n_out, "apply_strided: y shorter than its last row");
        assert!(m == 0 || x.len() >= (m - 1) * ldx + self.n_in, "apply_strided: x shorter than its last row");
        // SAFETY: y holds m rows of ldy ≥ n_out values (asserted) and is
        // borrowed mutably.
        unsafe { self.panel_rows(y.as_mut_ptr(), ldy, accumulate, x, ldx, m, 0..self.n_out.div_ceil(NR)) }
    }

    /// Rows 0..m of the output columns of panels `panels`; row r of x starts
    /// at r·ldx, row r of y at r·ldy.
    ///
    /// # Safety
    /// `y` points at m rows of `ldy` ≥ n_out writable `f32`s (the last row
    /// needs only n_out), and no other thread reads or writes the columns
    /// of these panels during the call.
    #[allow(clippy::too_many_arguments)]
    unsafe fn panel_rows(&self, y: *mut f32, ldy: usize, accumulate: bool, x: &[f32], ldx: usize, m: usize, panels: std::ops::Range<usize>) {
        assert!(m == 0 || x.len() >= (m - 1) * ldx + self.n_in, "rows: x shorter than m rows");
        assert_eq!(self.panels.len(), self.n_out.div_ceil(NR) * self.n_in * NR, "rows: panels do not match the shape");
        assert!(panels.end <= self.n_out.div_ceil(NR));
        use crate::model::kernels::simd::Simd;
        let simd = self.simd;
        let mr = if simd == Simd::Avx512 { MR } else { MR_NARROW };
        let k = self.n_in;
        let (mut listed, mut gathered) = (Vec::new(), Vec::new());
        let mut r0 = 0;
        while r0 < m {
            let r = (m - r0).min(mr);
            if self.sparse {
                nonzero_columns(&x[r0 * ldx..], ldx, r, k, &mut listed);
            }
            let sparse = self.sparse && worth_listing(&listed, k);
            // The twelve-row AVX-512 tiles read their listed columns copied
            // side by side ([`Gathered`]): indexing twelve rows through the
            // list spills registers. The six-row tiles index in place.
            let gathers = sparse && mr > MR_NARROW;
            if gathers {
                gather(&x[r0 * ldx..], ldx, r, &listed, &mut gathered);
            }
            for p in panels.clone() {
                let cols = (self.n_out - p * NR).min(NR);
                let panel = &self.panels[p * k * NR..(p + 1) * k * NR];
                // SAFETY: rows r0..r0+r of y (from r·ldy, this panel's cols
                // ≤ 32 from column p·32) are in bounds (the caller's
                // contract); x's rows and the panel as in `tile_at`.
                unsafe {
                    let yp = y.add(r0 * ldy + p * NR);
                    if gathers {
                        self.tile_at(&gathered, listed.len(), 0, r, panel, Gathered(&listed), yp, ldy, cols, accumulate);
                    } else if sparse {
                        self.tile_at(x, ldx, r0, r, panel, Listed(&listed), yp, ldy, cols, accumulate);
                    } else {
                        self.tile_at(x, ldx, r0, r, panel, All(k), yp, ldy, cols, accumulate);
                    }
                }
            }
            r0 += r;
        }
    }

    /// One micro-tile: rows r0..r0 + r of x against one panel, over `depth`.
    ///
    /// # Safety
    /// Rows r0..r0 + r of x hold n_in values from r·ldx each (`x` is a
    /// slice: checked by the caller's assert); `panel` holds n_in·32 values;
    /// every index of `depth` is below n_in; `y` points at r rows of `cols`
    /// (≤ 32) writable values, row i from `y + i·ldy`.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    unsafe fn tile_at(
        &self,
        x: &[f32],
        ldx: usize,
        r0: usize,
        r: usize,
        panel: &[f32],
        depth: impl depth::Depth,
        yp: *mut f32,
        ldy: usize,
        cols: usize,
        accumulate: bool,
    ) {
        use crate::model::kernels::simd::Simd;
        // SAFETY: the path is supported (checked in `for_path`); the rest is
        // this function's contract, which is each kernel's.
        unsafe {
            let xp = x.as_ptr().add(r0 * ldx);
            match self.simd {
                #[cfg(target_arch = "x86_64")]
                Simd::Avx512 => by_rows!(r, avx512::tile(xp, ldx, panel.as_ptr(), depth, yp, ldy, cols, accumulate)),
                #[cfg(target_arch = "x86_64")]
                Simd::Avx2 => by_rows_narrow!(r, narrow::avx2::tile(xp, ldx, panel.as_ptr(), depth, yp, ldy, cols, accumulate)),
                #[cfg(target_arch = "aarch64")]
                Simd::Neon => by_rows_narrow!(r, narrow::neon::tile(xp, ldx, panel.as_ptr(), depth, yp, ldy, cols, accumulate)),
                _ => {
                    let _ = (xp, yp, depth, cols, accumulate);
                    unreachable!("packed kernel without a vector path")
                }
            }
        }
    }
}

#[cfg(target_arch = "x86_64")]
pub(crate) mod avx512 {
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
}

#[cfg(test)]
mod tests {
    use super::*;

    fn reference(w: &[f32], n_out: usize, n_in: usize, x: &[f32], m: usize) -> Vec<f32> {
        let mut y = vec![0f32; m * n_out];
        for r in 0..m {
            for o in 0..n_out {
                y[r * n_out + o] = (0..n_in).map(|i| x[r * n_in + i] as f64 * w[o * n_in + i] as f64).sum::<f64>() as f32;
            }
        }
        y
    }

    /// Every vector path this CPU supports (AVX-512, AVX2, NEON), each
    /// against the plain product.
    #[test]
    fn matches_a_plain_product_at_ragged_sizes() {
        use crate::model::kernels::simd::Simd;
        let paths: Vec<Simd> = [Simd::Avx512, Simd::Avx2, Simd::Neon].into_iter().filter(|p| p.supported()).collect();
        if paths.is_empty() {
            eprintln!("no vector path here: the packed kernel is not used");
        }
        for path in paths {
            matches_a_plain_product_on(path);
        }
    }

    /// Inputs with a ReLU's zeros: the tiles that skip them give the full
    /// product's result bit for bit, whether a tile's list is short (rows
    /// sharing their zeros), too long to use (scattered zeros) or empty.
    #[test]
    fn skipping_zero_inputs_changes_no_bit() {
        use crate::model::kernels::simd::Simd;
        let mut s = 7u32;
        let mut rnd = || {
            s = s.wrapping_mul(1664525).wrapping_add(1013904223);
            (s >> 8) as f32 / (1 << 24) as f32 - 0.5
        };
        for path in [Simd::Avx512, Simd::Avx2, Simd::Neon].into_iter().filter(|p| p.supported()) {
            for (m, n_out, n_in) in [(40, 70, 512), (13, 33, 19), (7, 512, 512), (1, 6, 100)] {
                let w: Vec<f32> = (0..n_out * n_in).map(|_| rnd()).collect();
                let mut x = vec![0f32; m * n_in];
                for r in 0..m {
                    for c in 0..n_in {
                        let v = rnd();
                        // Rows 0..12: zero wherever the column's own draw says
                        // (mostly shared); rows 12..24: scattered zeros;
                        // rows 24..30 all zero; the rest dense.
                        x[r * n_in + c] = match r {
                            0..12 if (c * 7919) % 5 < 3 => 0.0,
                            12..24 if v < 0.0 => 0.0,
                            24..30 => 0.0,
                            _ => v,
                        };
                    }
                }
                let dense = Packed::for_path(&w, n_out, n_in, path);
                let sparse = Packed::for_path(&w, n_out, n_in, path).skipping_zero_inputs();
                let want = reference(&w, n_out, n_in, &x, m);
                let (mut a, mut b) = (vec![f32::NAN; m * n_out], vec![f32::NAN; m * n_out]);
                dense.apply(&mut a, false, &x, m, 1);
                sparse.apply(&mut b, false, &x, m, 2);
                assert!(a.iter().zip(&b).all(|(a, b)| a == b), "{path:?} {m}×{n_in}·{n_in}×{n_out}: sparse differs");
                let d = b.iter().zip(&want).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
                assert!(d < 1e-4, "{path:?}: max error {d}");
                let mut c = vec![1f32; m * n_out];
                sparse.apply_small(&mut c, true, &x, m);
                assert!(c.iter().zip(&a).all(|(c, a)| *c == a + 1.0), "{path:?}: accumulated sparse differs");
            }
        }
    }

    fn matches_a_plain_product_on(path: crate::model::kernels::simd::Simd) {
        let mut s = 1u32;
        let mut rnd = || {
            s = s.wrapping_mul(1664525).wrapping_add(1013904223);
            (s >> 8) as f32 / (1 << 24) as f32 - 0.5
        };
        for (m, n_out, n_in, threads) in [(1, 6, 15, 1), (7, 132, 512, 1), (7, 512, 512, 1), (13, 33, 9, 1), (50, 512, 100, 2), (25, 31, 17, 3)] {
            let w: Vec<f32> = (0..n_out * n_in).map(|_| rnd()).collect();
            let x: Vec<f32> = (0..m * n_in).map(|_| rnd()).collect();
            let want = reference(&w, n_out, n_in, &x, m);
            let p = Packed::for_path(&w, n_out, n_in, path);
            let mut y = vec![f32::NAN; m * n_out];
            p.apply(&mut y, false, &x, m, threads);
            let d = y.iter().zip(&want).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
            assert!(d < 1e-4, "{path:?} {m}×{n_in}·{n_in}×{n_out}: max error {d}");
            // Accumulating adds onto what is there.
            let mut y2 = vec![1f32; m * n_out];
            p.apply(&mut y2, true, &x, m, threads);
            let d = y2.iter().zip(&want).map(|(a, b)| (a - 1.0 - b).abs()).fold(0.0, f32::max);
            assert!(d < 1e-4, "accumulate: max error {d}");
            // Columns split over two cores: the same sums, bit for bit.
            let mut y3 = vec![f32::NAN; m * n_out];
            p.apply_small(&mut y3, false, &x, m);
            assert!(y3.iter().zip(&y).all(|(a, b)| a.to_bits() == b.to_bits()), "{m}×{n_in}·{n_in}×{n_out}: split columns differ");
            // Overlapping rows (a convolution's frames): row r at r·3.
            if n_in > 3 {
                let xo: Vec<f32> = (0..(m - 1) * 3 + n_in).map(|_| rnd()).collect();
                let rows: Vec<f32> = (0..m).flat_map(|r| xo[r * 3..r * 3 + n_in].to_vec()).collect();
                let want = reference(&w, n_out, n_in, &rows, m);
                // Written into columns 2.. of a wider output (row stride n_out + 5).
                let ldy = n_out + 5;
                let mut y4 = vec![7f32; m * ldy];
                p.apply_strided(&mut y4[2..], ldy, false, &xo, 3, m);
                let d =
                    (0..m).flat_map(|r| (0..n_out).map(move |c| (r, c))).map(|(r, c)| (y4[r * ldy + 2 + c] - want[r * n_out + c]).abs()).fold(0.0, f32::max);
                assert!(d < 1e-4, "overlapping rows: max error {d}");
                assert!(
                    (0..m).all(|r| y4[r * ldy..r * ldy + 2].iter().chain(&y4[r * ldy + 2 + n_out..(r + 1) * ldy]).all(|&v| v == 7.0)),
                    "wrote outside its columns"
                );
            }
            // The transposed packing multiplies by W itself.
            let dy: Vec<f32> = (0..m * n_out).map(|_| rnd()).collect();
            let mut wt = vec![0f32; w.len()];
            for o in 0..n_out {
                for i in 0..n_in {
                    wt[i * n_out + o] = w[o * n_in + i];
                }
            }
            let want = reference(&wt, n_in, n_out, &dy, m);
            let mut y3 = vec![0f32; m * n_in];
            Packed::transposed_for(&w, n_out, n_in, path).apply(&mut y3, false, &dy, m, threads);
            let d = y3.iter().zip(&want).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
            assert!(d < 1e-4, "transposed: max error {d}");
        }
    }
}

#[cfg(test)]
mod timing {
    #[test]
    #[ignore]
    fn throughput_few_rows() {
        if !super::available() {
            return;
        }
        // 7 rows through 16 different 512 × 512 weights (the decoder at the keys).
        let (m, n, k) = (7, 512, 512);
        let ps: Vec<super::Packed> = (0..16).map(|i| super::Packed::new(&vec![0.01f32 * i as f32; n * k], n, k)).collect();
        let x = vec![0.5f32; m * k];
        let mut y = vec![0f32; m * n];
        for (label, count) in [("one weight (cache)", 1), ("16 weights (streamed)", 16)] {
            let mut best = f64::INFINITY;
            for _ in 0..20 {
                let t = std::time::Instant::now();
                for _ in 0..16 / count {
                    for p in &ps[..count] {
                        p.apply(&mut y, false, &x, m, 1);
                    }
                }
                best = best.min(t.elapsed().as_secs_f64());
            }
            eprintln!("{label}: {:.3} ms for 16 products, {:.1} GFLOP/s", best * 1e3, 16.0 * 2.0 * (m * n * k) as f64 / best / 1e9);
        }
    }

    /// 2400 rows of a ReLU-like input (half the columns zero, mostly the
    /// same ones in neighbouring rows) on one core, every column against
    /// skipping the zeros, on each vector path the CPU has:
    /// `cargo test --release --lib sgemm::timing::sparse_throughput -- --ignored --nocapture`.
    #[test]
    #[ignore]
    fn sparse_throughput() {
        use crate::model::kernels::simd::Simd;
        let (m, n, k) = (2400, 512, 512);
        let w: Vec<f32> = (0..n * k).map(|i| ((i * 7919) % 1000) as f32 / 1000.0 - 0.5).collect();
        let x: Vec<f32> = (0..m * k).map(|i| if ((i % k) * 7919 + (i / k) / 40) % 2 == 0 { 0.0 } else { ((i * 31) % 97) as f32 / 97.0 }).collect();
        let mut y = vec![0f32; m * n];
        for path in [Simd::Avx512, Simd::Avx2, Simd::Neon].into_iter().filter(|p| p.supported()) {
            let dense = super::Packed::for_path(&w, n, k, path);
            let sparse = super::Packed::for_path(&w, n, k, path).skipping_zero_inputs();
            for _ in 0..2 {
                for (label, p) in [("every column", &dense), ("skipping zeros", &sparse)] {
                    let mut best = f64::INFINITY;
                    for _ in 0..10 {
                        let t = std::time::Instant::now();
                        p.apply(&mut y, false, &x, m, 1);
                        best = best.min(t.elapsed().as_secs_f64());
                    }
                    eprintln!("{path:?} {label}: {:.2} ms", best * 1e3);
                }
            }
        }
    }

    #[test]
    #[ignore]
    fn throughput() {
        if !super::available() {
            return;
        }
        let (m, n, k) = (2400, 512, 512);
        let w = vec![0.01f32; n * k];
        let x = vec![0.5f32; m * k];
        let p = super::Packed::new(&w, n, k);
        let mut y = vec![0f32; m * n];
        for threads in [1, 2] {
            let mut best = f64::INFINITY;
            for _ in 0..10 {
                let t = std::time::Instant::now();
                p.apply(&mut y, false, &x, m, threads);
                best = best.min(t.elapsed().as_secs_f64());
            }
            eprintln!("{threads} threads: {:.2} ms, {:.1} GFLOP/s", best * 1e3, 2.0 * (m * n * k) as f64 / best / 1e9);
        }
    }
}
