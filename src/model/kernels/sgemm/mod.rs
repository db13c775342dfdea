//! y = x·Wᵀ for the decoder's fixed weights, with W packed once into
//! 32-column panels that a micro-kernel streams contiguously: AVX-512
//! (12 rows × 32 columns a tile), AVX2 + FMA and NEON (6 rows × 16 columns,
//! twice a panel), whichever [`crate::model::kernels::simd::level`] picks. The `gemm`
//! crate repacks W on every call — most of the cost of the few-row products
//! of an optimisation step — and only uses AVX-512 behind a nightly
//! feature. On the portable path the caller keeps the `gemm` products.

pub(crate) mod depth;
mod narrow;
#[cfg(target_arch = "x86_64")]
pub(crate) use narrow::store_row;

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
pub(crate) mod avx512;

#[cfg(test)]
mod tests;

#[cfg(test)]
mod timing;
