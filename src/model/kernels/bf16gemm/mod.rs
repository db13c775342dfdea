//! y = x·Wᵀ with bf16 products and f32 sums, for [`crate::model::fastdec::Precision::Fast`]
//! decodes and optimisation steps. Where the CPU has AMX-BF16 the products
//! of 16 rows and more run on the tile unit ([`super::amx`], ~4× the vector
//! kernel); otherwise, and for the few rows of an optimisation step at the
//! keys, AVX512_BF16's `vdpbf16ps` (twice the multiply-adds of an f32 FMA per
//! instruction; on some cores, as Sapphire Rapids', no faster than the f32
//! kernel, so there the gain is halved weight traffic). Weights and
//! activations are rounded to 8 mantissa bits (round to nearest even) and
//! every sum is kept in f32; what that does to a decoded motion and to an
//! in-between is measured against f32 (README, "Decoding precision") and
//! tested in `fastdec` and `tests/shipped_model.rs`.

/// Columns per panel: two 16-lane accumulators per row.
const NR: usize = 32;
/// Rows per micro-tile (24 accumulators + 2 weight registers + 1 broadcast).
const MR: usize = 12;
/// Below this many rows a tile product uses tiles as many rows high
/// (`amx::few`): a block of 32 rows costs as much for 7 rows as for 32.
const FEW_ROWS: usize = 16;

/// The fewest rows worth a tile product: a one-row code projection is
/// quicker on the vector kernel (measured: 600 steps at 7 keys 474–488 ms
/// with one-row products on tiles, 430–475 without).
const FEW_MIN: usize = 2;

/// Whether the bf16 kernels run here ([`crate::model::kernels::simd::bf16`]).
pub fn available() -> bool {
    crate::model::kernels::simd::bf16()
}

/// f32 → bf16 bits, rounded to nearest even; NaN stays a (quiet) NaN.
pub fn to_bf16(v: f32) -> u16 {
    let b = v.to_bits();
    if v.is_nan() {
        return ((b >> 16) as u16) | 0x40;
    }
    let round = 0x7fff + ((b >> 16) & 1);
    (b.wrapping_add(round) >> 16) as u16
}

/// bf16 bits → f32 (exact).
pub fn from_bf16(h: u16) -> f32 {
    f32::from_bits((h as u32) << 16)
}

/// Two bf16 values in one 32-bit word, the first in the low half: the
/// operand layout of `vdpbf16ps` (lane i multiplies element pairs 2i, 2i+1).
fn pair(a: f32, b: f32) -> u32 {
    to_bf16(a) as u32 | (to_bf16(b) as u32) << 16
}

/// W (n_out × n_in) in bf16 as ⌈n_out/32⌉ panels; a panel holds, for each
/// pair of input depths (2q, 2q+1), 32 columns × 2 values: the two halves of
/// 16 columns each, every column's pair adjacent. Missing columns and an odd
/// last depth are zero.
pub struct PackedBf16 {
    pub n_out: usize,
    pub n_in: usize,
    /// ⌈n_in / 2⌉.
    pairs: usize,
    panels: Vec<u16>,
    /// The inputs are mostly a ReLU's zeros: the vector kernel's tiles sum
    /// over the depth pairs not zero in all their rows
    /// ([`PackedBf16::skipping_zero_inputs`]).
    sparse: bool,
}

impl PackedBf16 {
    pub fn new(w: &[f32], n_out: usize, n_in: usize) -> Self {
        assert_eq!(w.len(), n_out * n_in);
        let pairs = n_in.div_ceil(2);
        let np = n_out.div_ceil(NR);
        let mut panels = vec![0u16; np * pairs * 2 * NR];
        for o in 0..n_out {
            let (p, c) = (o / NR, o % NR);
            let (half, lane) = (c / 16, c % 16);
            for d in 0..n_in {
                let (q, j) = (d / 2, d % 2);
                panels[((p * pairs + q) * 2 + half) * 32 + lane * 2 + j] = to_bf16(w[o * n_in + d]);
            }
        }
        PackedBf16 { n_out, n_in, pairs, panels, sparse: false }
    }

    /// As [`super::sgemm::Packed::skipping_zero_inputs`], by pairs of input
    /// columns (a pair counts where either value is not zero), on the
    /// vector kernel; the tile unit's products run every pair.
    pub fn skipping_zero_inputs(mut self) -> Self {
        self.sparse = true;
        self
    }

    /// y (m × n_out) = x (m × n_in) · Wᵀ, or y += … when `accumulate`, on
    /// the calling thread (callers split rows over cores themselves).
    pub fn apply(&self, y: &mut [f32], accumulate: bool, x: &[f32], m: usize) {
        self.apply_strided(y, self.n_out, accumulate, x, self.n_in, m);
    }

    /// [`PackedBf16::apply`] with row r of x at `x[r·ldx ..]` (rows may
    /// overlap) and row r of y at `y[r·ldy ..]`, as
    /// [`super::sgemm::Packed::apply_strided`].
    pub fn apply_strided(&self, y: &mut [f32], ldy: usize, accumulate: bool, x: &[f32], ldx: usize, m: usize) {
        self.product(y, ldy, accumulate, x, ldx, m, super::amx::available());
    }

    /// [`PackedBf16::apply`] for the few rows of an optimisation step: the
    /// panels (output columns) split in two halves over this thread and
    /// [`crate::parallel::join`]'s helper, as
    /// [`super::sgemm::Packed::apply_small`]; every output is the same sum in
    /// the same order either way.
    pub fn apply_small(&self, y: &mut [f32], accumulate: bool, x: &[f32], m: usize) {
        assert!(x.len() >= m * self.n_in && y.len() >= m * self.n_out, "bf16 apply_small: short buffers");
        assert!(available(), "bf16 kernel needs AVX512_BF16");
        let np = self.n_out.div_ceil(NR);
        let amx = super::amx::available();
        if np < 2 || m * self.n_in * self.n_out < super::sgemm::SPLIT_MIN || crate::parallel::threads() < 2 {
            self.product(y, self.n_out, accumulate, x, self.n_in, m, amx);
            return;
        }
        // Both halves of the split run the same kernel (measured at the 7
        // keys on the tile unit: 600 steps 390–415 ms split, 465–475 not).
        let kernel = self.kernel(m, amx);
        let q = self.pairs;
        // Whole blocks of the tile unit's rows (zeros past m) for its blocks.
        let mut xq = vec![0u32; if kernel == Kernel::Blocks { m.next_multiple_of(super::amx::MB) } else { m } * q];
        for r in 0..m {
            convert_row(&x[r * self.n_in..(r + 1) * self.n_in], &mut xq[r * q..(r + 1) * q]);
        }
        let half = np / 2;
        let out = super::sgemm::SharedOut(y.as_mut_ptr());
        let xq = &xq;
        // `out` points at y, which holds m·n_out values (asserted above); the
        // halves write the disjoint columns of panels 0..half and half..np of
        // every row, and `join` returns only after both are done, while `y`
        // is still borrowed mutably here.
        crate::parallel::join(
            // SAFETY: see above (panels 0..half).
            || unsafe { self.panel_range(out.get(), accumulate, xq, m, 0..half, kernel) },
            // SAFETY: see above (panels half..np).
            || unsafe { self.panel_range(out.get(), accumulate, xq, m, half..np, kernel) },
        );
    }

    /// Rows of bf16 pairs `xq` (m rows of q; padded to whole blocks for
    /// [`Kernel::Blocks`]) times the panels `panels`, into y (m rows of n_out).
    ///
    /// # Safety
    /// `y` points at m·n_out writable f32s of which no other thread touches
    /// the columns of `panels` meanwhile; `kernel` is [`PackedBf16::kernel`]'s
    /// choice for m rows.
    unsafe fn panel_range(&self, y: *mut f32, accumulate: bool, xq: &[u32], m: usize, panels: std::ops::Range<usize>, kernel: Kernel) {
        let q = self.pairs;
        let chunk = if kernel == Kernel::Blocks { super::amx::MB } else { m.max(1) };
        assert!(xq.len() >= m.next_multiple_of(chunk) * q, "bf16 panel_range: xq holds too few rows");
        for r0 in (0..m).step_by(chunk) {
            // SAFETY: rows r0.. of xq hold a whole chunk (asserted); y's rows
            // r0..r0 + rows are inside the m·n_out values of `# Safety`, whose
            // columns of `panels` no other thread writes.
            unsafe {
                self.converted(y.add(r0 * self.n_out), self.n_out, accumulate, &xq[r0 * q..(r0 + chunk) * q], (m - r0).min(chunk), panels.clone(), kernel)
            };
        }
    }

    /// Which kernel takes a product of m rows (`amx`: the tile unit may).
    fn kernel(&self, m: usize, amx: bool) -> Kernel {
        if amx && self.tiles_fit() && (FEW_MIN..FEW_ROWS).contains(&m) {
            Kernel::Few
        } else if amx && self.tiles_fit() && m >= FEW_ROWS {
            Kernel::Blocks
        } else {
            Kernel::Vector
        }
    }

    /// `rows` rows of bf16 pairs (`xq`, q a row; [`Kernel::Blocks`]: a whole
    /// block of `amx::MB` rows, the missing ones zero) times the panels
    /// `panels` into y's rows (stride `ldy`), by `kernel`: ≤ 15 rows for
    /// [`Kernel::Few`], ≤ `amx::MB` for [`Kernel::Blocks`], any for
    /// [`Kernel::Vector`].
    ///
    /// # Safety
    /// The kernel's instructions are there (`kernel` came from
    /// [`PackedBf16::kernel`], whose tile kernels need `amx::available`, and
    /// [`available`] holds); `y` points at `rows` rows of at least n_out
    /// f32s (stride `ldy` ≥ n_out) whose columns of `panels` no other thread
    /// touches meanwhile.
    #[allow(clippy::too_many_arguments)]
    unsafe fn converted(&self, y: *mut f32, ldy: usize, accumulate: bool, xq: &[u32], rows: usize, panels: std::ops::Range<usize>, kernel: Kernel) {
        let q = self.pairs;
        assert!(xq.len() >= rows * q && panels.end <= self.n_out.div_ceil(NR) && ldy >= self.n_out);
        let (c0, c1) = (panels.start * NR, (panels.end * NR).min(self.n_out));
        let w = &self.panels[panels.start * q * 2 * NR..panels.end * q * 2 * NR];
        #[cfg(target_arch = "x86_64")]
        match kernel {
            // SAFETY: the tile unit is there (`# Safety`); xq holds `rows`
            // ≤ 15 rows of q pairs, q a multiple of 16 (tiles_fit); `w` is
            // the range's panels; y's rows from column c0 hold c1 − c0 columns.
            Kernel::Few => unsafe { super::amx::few(xq, q, w, c1 - c0, y.add(c0), ldy, rows, accumulate) },
            // SAFETY: as above, with xq holding a whole block of amx::MB rows.
            Kernel::Blocks => unsafe { super::amx::block(xq, q, w, c1 - c0, y.add(c0), ldy, rows, accumulate) },
            Kernel::Vector => {
                use super::sgemm::depth::{All, Gathered, gather, nonzero_words, worth_listing};
                let (mut listed, mut gathered) = (Vec::new(), Vec::new());
                for r0 in (0..rows).step_by(MR) {
                    let r = (rows - r0).min(MR);
                    if self.sparse {
                        nonzero_words(&xq[r0 * q..], q, r, q, |w| w, 0x7fff_7fff, &mut listed);
                    }
                    let sparse = self.sparse && worth_listing(&listed, q);
                    // The tile's listed pairs side by side, row after row.
                    let nl = listed.len();
                    if sparse {
                        gather(&xq[r0 * q..], q, r, &listed, &mut gathered);
                    }
                    for p in panels.clone() {
                        let cols = (self.n_out - p * NR).min(NR);
                        let panel = &self.panels[p * q * 2 * NR..(p + 1) * q * 2 * NR];
                        // SAFETY: available() holds (`# Safety`); rows
                        // r0..r0+r of xq exist (asserted), the panel holds
                        // q·64 values, and y's rows r0..r0+r from column p·32
                        // are y's (`# Safety`), `cols` of them through masks.
                        unsafe {
                            let (xp, wp, yp) = (xq.as_ptr().add(r0 * q), panel.as_ptr(), y.add(r0 * ldy + p * NR));
                            if sparse {
                                // SAFETY: `gathered` holds r rows of nl pairs.
                                let gp = gathered.as_ptr();
                                super::sgemm::by_rows!(r, avx512::tile(gp, nl, wp, Gathered(&listed), yp, ldy, cols, accumulate));
                            } else {
                                super::sgemm::by_rows!(r, avx512::tile(xp, q, wp, All(q), yp, ldy, cols, accumulate));
                            }
                        }
                    }
                }
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            let _ = (y, accumulate, kernel, c0, c1, w);
            unreachable!("bf16 kernel needs AVX512_BF16");
        }
    }

    /// Whether the tile path can take this map's products: depths in steps
    /// of 32 (the tile unit's depth).
    pub fn tiles_fit(&self) -> bool {
        self.pairs.is_multiple_of(16) && self.pairs > 0
    }

    /// `apply_strided` with the AMX tile path when `amx` (and the depth fits
    /// it: blocks of 32 rows, a short last one padded with zero rows), else
    /// the vector kernel.
    #[allow(clippy::too_many_arguments)]
    fn product(&self, y: &mut [f32], ldy: usize, accumulate: bool, x: &[f32], ldx: usize, m: usize, amx: bool) {
        assert!(ldx > 0, "bf16 apply: ldx 0");
        assert!(m == 0 || x.len() >= (m - 1) * ldx + self.n_in, "bf16 apply: x shorter than its last row");
        let n_in = self.n_in;
        self.product_rows(y, ldy, accumulate, m, amx, &|r, out| convert_row(&x[r * ldx..r * ldx + n_in], out));
    }

    /// W = [W₁ | W₂] (n_out × (n₁ + n₂)) for products with two inputs side
    /// by side ([`PackedBf16::apply_concat`]); n₂ is padded with zero
    /// columns to a multiple of 32 so the tile path can take it, and n₁ must
    /// be even (a pair never straddles the two inputs).
    pub fn concat(w1: &[f32], n1: usize, w2: &[f32], n2: usize, n_out: usize) -> Self {
        assert!(n1.is_multiple_of(2) && w1.len() == n_out * n1 && w2.len() == n_out * n2, "bf16 concat: shapes");
        let n2p = n2.next_multiple_of(32);
        let mut w = vec![0f32; n_out * (n1 + n2p)];
        for o in 0..n_out {
            w[o * (n1 + n2p)..o * (n1 + n2p) + n1].copy_from_slice(&w1[o * n1..(o + 1) * n1]);
            w[o * (n1 + n2p) + n1..o * (n1 + n2p) + n1 + n2].copy_from_slice(&w2[o * n2..(o + 1) * n2]);
        }
        PackedBf16::new(&w, n_out, n1 + n2p)
    }

    /// y (+)= [x₁ | x₂] · Wᵀ for a map made by [`PackedBf16::concat`]: x₁
    /// (m × n₁) and x₂ (m × n₂) are never copied side by side in f32; each
    /// row's two parts are converted into one bf16 row.
    #[allow(clippy::too_many_arguments)]
    pub fn apply_concat(&self, y: &mut [f32], accumulate: bool, x1: &[f32], n1: usize, x2: &[f32], n2: usize, m: usize) {
        assert!(n1.is_multiple_of(2) && n1 + n2.next_multiple_of(32) == self.n_in, "bf16 concat apply: widths {n1} + {n2} against {}", self.n_in);
        assert!(x1.len() >= m * n1 && x2.len() >= m * n2, "bf16 concat apply: inputs shorter than {m} rows");
        let h = n1 / 2;
        self.product_rows(y, self.n_out, accumulate, m, super::amx::available(), &|r, out| {
            convert_row(&x1[r * n1..(r + 1) * n1], &mut out[..h]);
            let tail = n2.div_ceil(2);
            convert_row(&x2[r * n2..(r + 1) * n2], &mut out[h..h + tail]);
            out[h + tail..].fill(0);
        });
    }

    /// The product over m rows whose bf16 pairs `fill(r, out)` writes (q
    /// words a row); y rows at stride `ldy`.
    fn product_rows(&self, y: &mut [f32], ldy: usize, accumulate: bool, m: usize, amx: bool, fill: &dyn Fn(usize, &mut [u32])) {
        assert!(ldy >= self.n_out, "bf16 apply: ldy below n_out");
        assert!(m == 0 || y.len() >= (m - 1) * ldy + self.n_out, "bf16 apply: y shorter than its last row");
        assert!(available(), "bf16 kernel needs AVX512_BF16");
        assert_eq!(self.panels.len(), self.n_out.div_ceil(NR) * self.pairs * 2 * NR);
        let (q, kernel) = (self.pairs, self.kernel(m, amx));
        // Rows converted at a time and used for every panel: the tile unit's
        // block, a few rows' product whole, or the vector kernel's micro-tile
        // (12 rows × 256 pairs is 12 KB: stays in L1).
        let chunk = match kernel {
            Kernel::Few => m,
            Kernel::Blocks => super::amx::MB,
            Kernel::Vector => MR,
        };
        let mut xq = vec![0u32; chunk * q];
        for r0 in (0..m).step_by(chunk.max(1)) {
            let rows = (m - r0).min(chunk);
            for rr in 0..rows {
                fill(r0 + rr, &mut xq[rr * q..(rr + 1) * q]);
            }
            // A short last tile block: its missing rows are zeros (their
            // results are dropped).
            xq[rows * q..].fill(0);
            // SAFETY: `kernel` is `kernel`'s choice (its tile kernels only
            // with `amx`, which callers pass from amx::available() or, in
            // tests, after checking it; available() asserted above); y's rows
            // r0..r0+rows (stride ldy ≥ n_out) exist by the length assert and
            // are borrowed mutably here.
            unsafe { self.converted(y[r0 * ldy..].as_mut_ptr(), ldy, accumulate, &xq, rows, 0..self.n_out.div_ceil(NR), kernel) };
        }
    }
}

/// Which of the three product kernels takes a product.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Kernel {
    /// Tiles as many rows high as the product has (2–15 rows).
    Few,
    /// Blocks of 32 rows, 2 × 2 tiles.
    Blocks,
    /// `vdpbf16ps`, 12 rows × 32 columns at a time.
    Vector,
}

/// One row of f32 into bf16 pairs (`out` holds ⌈len/2⌉ words; an odd last
/// value is paired with zero). 32 values per instruction where the CPU has
/// it; the same rounding (to nearest even) either way for normal numbers.
fn convert_row(x: &[f32], out: &mut [u32]) {
    assert_eq!(out.len(), x.len().div_ceil(2));
    #[cfg(target_arch = "x86_64")]
    let done = if available() {
        let done = x.len() - x.len() % 32;
        // SAFETY: available() checked; x holds `done` values read in blocks
        // of 32 and out ≥ done/2 words written in blocks of 16.
        unsafe { avx512::convert(x.as_ptr(), done, out.as_mut_ptr()) };
        done
    } else {
        0
    };
    #[cfg(not(target_arch = "x86_64"))]
    let done = 0;
    for (i, o) in out.iter_mut().enumerate().skip(done / 2) {
        *o = pair(x[2 * i], x.get(2 * i + 1).copied().unwrap_or(0.0));
    }
}

#[cfg(target_arch = "x86_64")]
mod avx512;
#[cfg(test)]
mod tests;
