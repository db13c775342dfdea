//! y = x·Wᵀ with bf16 products and f32 sums, for [`super::fastdec::Precision::Fast`]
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
/// Below this many rows a product stays on the vector kernel even where the
/// tile unit is: a tile block of 32 rows costs as much for 7 rows as for 32.
const FEW_ROWS: usize = 16;

/// Whether products of up to 16 rows use row-sized tiles (`amx::few`);
/// `NEMF_KEY_TILES=off` to time the vector kernel against them.
fn key_tiles() -> bool {
    static ON: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *ON.get_or_init(|| super::amx::available() && std::env::var("NEMF_KEY_TILES").map_or(true, |v| v != "off"))
}

/// The fewest rows worth a tile product: a one-row code projection is
/// quicker on the vector kernel (measured: 600 steps at 7 keys 474–488 ms
/// with one-row products on tiles, 430–475 without).
const FEW_MIN: usize = 2;

/// Whether this CPU has the instructions (AVX-512F and AVX512_BF16).
pub fn available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx512f") && std::arch::is_x86_feature_detected!("avx512bf16")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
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
        PackedBf16 { n_out, n_in, pairs, panels }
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
        // Below FEW_ROWS rows the tile path is amx::few (row-sized tiles),
        // taken inside `product` / `panel_range`; both halves of a split run
        // it (measured: 7 keys × 600 steps 390–415 ms split, 465–475 not).
        let amx = super::amx::available() && self.tiles_fit() && m >= FEW_ROWS;
        if np < 2 || m * self.n_in * self.n_out < super::sgemm::SPLIT_MIN || crate::parallel::threads() < 2 {
            self.product(y, self.n_out, accumulate, x, self.n_in, m, amx);
            return;
        }
        let q = self.pairs;
        // Whole blocks of the tile unit's rows (zeros past m) where it runs.
        let mut xq = vec![0u32; if amx { m.next_multiple_of(super::amx::MB) } else { m } * q];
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
            || unsafe { self.panel_range(out.get(), accumulate, xq, m, 0..half) },
            // SAFETY: see above (panels half..np).
            || unsafe { self.panel_range(out.get(), accumulate, xq, m, half..np) },
        );
    }

    /// Rows of bf16 pairs `xq` (m rows of q; for the tile path padded to
    /// whole blocks) times the panels `panels`, into y (m rows of n_out).
    ///
    /// # Safety
    /// `y` points at m·n_out writable f32s of which no other thread touches
    /// the columns of `panels` meanwhile; `xq` holds m·q pairs.
    unsafe fn panel_range(&self, y: *mut f32, accumulate: bool, xq: &[u32], m: usize, panels: std::ops::Range<usize>) {
        let q = self.pairs;
        assert!(xq.len() >= m * q && panels.end <= self.n_out.div_ceil(NR));
        #[cfg(target_arch = "x86_64")]
        if super::amx::available() && self.tiles_fit() && (FEW_MIN..=16).contains(&m) && key_tiles() {
            let (c0, c1) = (panels.start * NR, (panels.end * NR).min(self.n_out));
            let w = &self.panels[panels.start * q * 2 * NR..panels.end * q * 2 * NR];
            // SAFETY: the tile unit is there (checked); xq holds m ≤ 16 rows
            // of q pairs (asserted), q a multiple of 16 (tiles_fit); `w` is
            // the range's panels; y's m rows from column c0 hold c1 − c0
            // columns of the m·n_out values of `# Safety`, which no other
            // thread writes meanwhile.
            unsafe { super::amx::few(xq, q, w, c1 - c0, y.add(c0), self.n_out, m, accumulate) };
            return;
        }
        #[cfg(target_arch = "x86_64")]
        if super::amx::available() && self.tiles_fit() && m >= FEW_ROWS {
            use super::amx::MB;
            assert!(xq.len() >= m.next_multiple_of(MB) * q, "bf16 panel_range: tile rows not padded");
            let (c0, c1) = (panels.start * NR, (panels.end * NR).min(self.n_out));
            let w = &self.panels[panels.start * q * 2 * NR..panels.end * q * 2 * NR];
            for r0 in (0..m).step_by(MB) {
                // SAFETY: the tile unit is there (checked); xq holds whole
                // blocks of MB rows (asserted); `w` is the range's panels;
                // y's rows r0..r0+rows from column c0 hold c1 − c0 columns
                // of the m·n_out values of `# Safety`, which no other thread
                // writes meanwhile.
                unsafe { super::amx::block(&xq[r0 * q..(r0 + MB) * q], q, w, c1 - c0, y.add(r0 * self.n_out + c0), self.n_out, (m - r0).min(MB), accumulate) };
            }
            return;
        }
        for r0 in (0..m).step_by(MR) {
            let r = (m - r0).min(MR);
            for p in panels.clone() {
                let cols = (self.n_out - p * NR).min(NR);
                let panel = &self.panels[p * q * 2 * NR..(p + 1) * q * 2 * NR];
                #[cfg(target_arch = "x86_64")]
                // SAFETY: available() was asserted by the caller; rows r0..r0+r
                // of xq exist (asserted), the panel holds q·64 values, and y's
                // rows r0..r0+r at stride n_out from column p·32 are inside the
                // m·n_out values of `# Safety`, `cols` of them through masks.
                unsafe {
                    let (xp, wp, yp) = (xq.as_ptr().add(r0 * q), panel.as_ptr(), y.add(r0 * self.n_out + p * NR));
                    super::sgemm::by_rows!(r, avx512::tile(xp, q, wp, q, yp, self.n_out, cols, accumulate));
                }
                #[cfg(not(target_arch = "x86_64"))]
                {
                    let _ = (panel, cols, y, accumulate);
                    unreachable!("bf16 kernel needs AVX512_BF16");
                }
            }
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
        let q = self.pairs;
        let mut r0 = 0;
        #[cfg(target_arch = "x86_64")]
        if self.tiles_fit() && (FEW_MIN..FEW_ROWS).contains(&m) && key_tiles() {
            let mut xq = vec![0u32; m * q];
            for r in 0..m {
                fill(r, &mut xq[r * q..(r + 1) * q]);
            }
            // SAFETY: key_tiles() implies amx::available(); xq holds m < 16
            // rows of q pairs, q a multiple of 16 (tiles_fit); the panels
            // are ⌈n_out/32⌉ of q·64 values (asserted above); y's m rows
            // (stride ldy ≥ n_out) exist by the length assert.
            unsafe { super::amx::few(&xq, q, &self.panels, self.n_out, y.as_mut_ptr(), ldy, m, accumulate) };
            return;
        }
        #[cfg(target_arch = "x86_64")]
        if amx && self.tiles_fit() && m >= FEW_ROWS {
            use super::amx::MB;
            let mut xq = vec![0u32; MB * q];
            while r0 < m {
                let rows = (m - r0).min(MB);
                for rr in 0..rows {
                    fill(r0 + rr, &mut xq[rr * q..(rr + 1) * q]);
                }
                // A short last block: its missing rows are zeros (their
                // results are dropped).
                xq[rows * q..].fill(0);
                // SAFETY: amx is only passed true from amx::available() (or
                // by tests after checking it); xq holds MB rows of q pairs, q
                // a multiple of 16 (tiles_fit); the panels are ⌈n_out/32⌉
                // panels of q·64 values (asserted above); y rows r0..r0+rows
                // (stride ldy ≥ n_out) exist by the length assert.
                unsafe { super::amx::block(&xq, q, &self.panels, self.n_out, y[r0 * ldy..].as_mut_ptr(), ldy, rows, accumulate) };
                r0 += rows;
            }
        }
        // One micro-tile's rows in bf16 pairs, converted once and used for
        // every panel (12 rows × 256 pairs is 12 KB: stays in L1).
        let mut xq = vec![0u32; MR * q];
        while r0 < m {
            let r = (m - r0).min(MR);
            for rr in 0..r {
                fill(r0 + rr, &mut xq[rr * q..(rr + 1) * q]);
            }
            for p in 0..self.n_out.div_ceil(NR) {
                let cols = (self.n_out - p * NR).min(NR);
                let panel = &self.panels[p * q * 2 * NR..(p + 1) * q * 2 * NR];
                let row = &mut y[r0 * ldy + p * NR..];
                #[cfg(target_arch = "x86_64")]
                // SAFETY: available() is asserted above; xq holds r rows of q
                // pairs, the panel q·64 values, and y rows r0..r0+r (stride
                // ldy, asserted to hold them) from column p·32, of which the
                // kernel touches `cols` ≤ 32 per row through masks.
                unsafe {
                    let (xp, wp, yp) = (xq.as_ptr(), panel.as_ptr(), row.as_mut_ptr());
                    super::sgemm::by_rows!(r, avx512::tile(xp, q, wp, q, yp, ldy, cols, accumulate));
                }
                #[cfg(not(target_arch = "x86_64"))]
                {
                    let _ = (panel, row, cols);
                    unreachable!("bf16 kernel needs AVX512_BF16");
                }
            }
            r0 += r;
        }
    }
}

/// One row of f32 into bf16 pairs (`out` holds ⌈len/2⌉ words; an odd last
/// value is paired with zero). 32 values per instruction where the CPU has
/// it; the same rounding (to nearest even) either way for normal numbers.
fn convert_row(x: &[f32], out: &mut [u32]) {
    assert_eq!(out.len(), x.len().div_ceil(2));
    let mut done = 0;
    #[cfg(target_arch = "x86_64")]
    if available() {
        done = x.len() - x.len() % 32;
        // SAFETY: available() checked; x holds `done` values read in blocks
        // of 32 and out ≥ done/2 words written in blocks of 16.
        unsafe { avx512::convert(x.as_ptr(), done, out.as_mut_ptr()) };
    }
    for (i, o) in out.iter_mut().enumerate().skip(done / 2) {
        *o = pair(x[2 * i], x.get(2 * i + 1).copied().unwrap_or(0.0));
    }
}

#[cfg(target_arch = "x86_64")]
mod avx512 {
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

    /// R rows × up to 32 columns over q depth pairs: y[r, c] (+)= Σ_d
    /// x[r, d] · W[c, d], products in bf16, sums in f32.
    ///
    /// # Safety
    /// * The CPU has AVX-512F and AVX512_BF16 ([`super::available`]).
    /// * `x` points at R rows of at least `q` readable pairs (u32), row r at
    ///   `x + r·ldx`; `panel` at `q · 64` readable bf16 values (one panel).
    /// * `y` points at R rows of at least `cols` writable f32s, row r at
    ///   `y + r·ldy`, not aliasing `x` or `panel`; `cols ≤ 32`. Only the first
    ///   `cols` values of a row are read or written (masked).
    #[target_feature(enable = "avx512f,avx512bf16")]
    #[allow(clippy::too_many_arguments)]
    pub unsafe fn tile<const R: usize>(x: *const u32, ldx: usize, panel: *const u16, q: usize, y: *mut f32, ldy: usize, cols: usize, accumulate: bool) {
        let mut c0 = [_mm512_setzero_ps(); R];
        let mut c1 = [_mm512_setzero_ps(); R];
        // SAFETY: every load and store stays inside the regions of `# Safety`:
        // x rows up to q pairs, the panel up to q·64 values, y rows up to
        // `cols` through the masks.
        unsafe {
            for kk in 0..q {
                let w0: __m512bh = std::mem::transmute(_mm512_loadu_si512(panel.add(kk * 64) as *const __m512i));
                let w1: __m512bh = std::mem::transmute(_mm512_loadu_si512(panel.add(kk * 64 + 32) as *const __m512i));
                for r in 0..R {
                    let a: __m512bh = std::mem::transmute(_mm512_set1_epi32(*x.add(r * ldx + kk) as i32));
                    c0[r] = _mm512_dpbf16_ps(c0[r], a, w0);
                    c1[r] = _mm512_dpbf16_ps(c1[r], a, w1);
                }
            }
            super::super::sgemm::avx512::store(&c0, &c1, y, ldy, cols, accumulate);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rnd(s: &mut u32) -> f32 {
        *s = s.wrapping_mul(1664525).wrapping_add(1013904223);
        (*s >> 8) as f32 / (1 << 24) as f32 - 0.5
    }

    #[test]
    fn rounding_is_to_nearest_even() {
        assert_eq!(to_bf16(1.0), 0x3f80);
        // 1 + 2⁻⁸ lies halfway between 1 and 1 + 2⁻⁷: ties go to the even one.
        assert_eq!(from_bf16(to_bf16(1.0 + 1.0 / 256.0)), 1.0);
        assert_eq!(from_bf16(to_bf16(1.0 + 3.0 / 256.0)), 1.0 + 4.0 / 256.0);
        assert_eq!(from_bf16(to_bf16(-2.5)), -2.5);
        assert!(from_bf16(to_bf16(f32::NAN)).is_nan());
        assert_eq!(from_bf16(to_bf16(f32::INFINITY)), f32::INFINITY);
        let mut s = 3;
        for _ in 0..1000 {
            let v = rnd(&mut s) * 100.0;
            let r = from_bf16(to_bf16(v));
            assert!((r - v).abs() <= v.abs() / 256.0, "{v} → {r}");
        }
    }

    #[test]
    fn vector_conversion_matches_the_scalar_one() {
        let mut s = 5;
        for n in [1usize, 31, 32, 33, 64, 100, 512] {
            let x: Vec<f32> = (0..n).map(|_| rnd(&mut s) * 10.0).collect();
            let mut got = vec![0u32; n.div_ceil(2)];
            convert_row(&x, &mut got);
            let want: Vec<u32> = (0..n.div_ceil(2)).map(|i| pair(x[2 * i], x.get(2 * i + 1).copied().unwrap_or(0.0))).collect();
            assert_eq!(got, want, "{n} values");
        }
    }

    /// Against the plain product of the bf16-rounded operands in f64: the
    /// kernel's only departure from it is the order of its f32 sums.
    #[test]
    fn matches_a_plain_product_of_the_rounded_values() {
        if !available() {
            eprintln!("no AVX512_BF16 here: the bf16 kernel is not used");
            return;
        }
        let mut s = 1;
        for (m, n_out, n_in) in [
            (1, 6, 15),
            (7, 132, 512),
            (12, 512, 512),
            (13, 33, 9),
            (50, 512, 100),
            (25, 31, 17),
            (32, 64, 32),
            (77, 512, 512),
            (96, 96, 64),
            (40, 32, 544),
            (70, 132, 512),
            (33, 6, 64),
        ] {
            let w: Vec<f32> = (0..n_out * n_in).map(|_| rnd(&mut s)).collect();
            let x: Vec<f32> = (0..m * n_in).map(|_| rnd(&mut s)).collect();
            let r = |v: f32| from_bf16(to_bf16(v)) as f64;
            let mut want = vec![0f32; m * n_out];
            let mut plain = vec![0f32; m * n_out];
            for i in 0..m {
                for o in 0..n_out {
                    want[i * n_out + o] = (0..n_in).map(|d| r(x[i * n_in + d]) * r(w[o * n_in + d])).sum::<f64>() as f32;
                    plain[i * n_out + o] = (0..n_in).map(|d| x[i * n_in + d] as f64 * w[o * n_in + d] as f64).sum::<f64>() as f32;
                }
            }
            let p = PackedBf16::new(&w, n_out, n_in);
            // The tile path where this CPU has it, and the vector kernel alone.
            for amx in [false, true] {
                if amx && !(crate::model::amx::available() && p.tiles_fit() && m >= FEW_ROWS) {
                    continue;
                }
                let mut y = vec![f32::NAN; m * n_out];
                p.product(&mut y, n_out, false, &x, n_in, m, amx);
                let d = y.iter().zip(&want).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
                assert!(d < 1e-4, "{m}×{n_in}·{n_in}×{n_out}, tiles {amx}: max error {d} against the rounded product");
                let mut y2 = vec![1f32; m * n_out];
                p.product(&mut y2, n_out, true, &x, n_in, m, amx);
                let d = y2.iter().zip(&y).map(|(a, b)| (a - 1.0 - b).abs()).fold(0.0, f32::max);
                assert!(d < 1e-5, "tiles {amx}: accumulate: max error {d}");
                // Rows of y further apart than its width: only the first
                // n_out of each row are written.
                let ldy = n_out + 7;
                let mut y5 = vec![-3f32; m * ldy];
                p.product(&mut y5, ldy, false, &x, n_in, m, amx);
                for i in 0..m {
                    assert!(y5[i * ldy..i * ldy + n_out].iter().zip(&y[i * n_out..(i + 1) * n_out]).all(|(a, b)| a == b), "tiles {amx}: row {i} strided");
                    assert!(y5[i * ldy + n_out..(i + 1) * ldy].iter().all(|&v| v == -3.0), "tiles {amx}: row {i} gap written");
                }
            }
            let mut y = vec![f32::NAN; m * n_out];
            p.apply(&mut y, false, &x, m);
            let d = y.iter().zip(&want).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
            assert!(d < 1e-4, "{m}×{n_in}·{n_in}×{n_out}: max error {d} against the rounded product");
            // Few rows (columns split over two threads, or the tile path):
            // the same sums as `apply`.
            let mut ys = vec![f32::NAN; m * n_out];
            p.apply_small(&mut ys, false, &x, m);
            let mut yv = vec![f32::NAN; m * n_out];
            p.product(&mut yv, n_out, false, &x, n_in, m, crate::model::amx::available());
            assert!(ys.iter().zip(&yv).all(|(a, b)| a.to_bits() == b.to_bits()), "{m}×{n_in}·{n_in}×{n_out}: apply_small differs");
            // And how far that is from the f32 product: bf16's 8 bits.
            let e = y.iter().zip(&plain).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
            assert!(e < 0.02 * (n_in as f32).sqrt() * 0.25, "{m}×{n_in}: {e} from the f32 product");
            // Overlapping rows: row r at r·3 (a convolution's frames).
            if n_in > 3 {
                let xo: Vec<f32> = (0..(m - 1) * 3 + n_in).map(|_| rnd(&mut s)).collect();
                let mut y3 = vec![f32::NAN; m * n_out];
                p.apply_strided(&mut y3, n_out, false, &xo, 3, m);
                let rows: Vec<f32> = (0..m).flat_map(|i| xo[i * 3..i * 3 + n_in].to_vec()).collect();
                let mut y4 = vec![f32::NAN; m * n_out];
                p.apply(&mut y4, false, &rows, m);
                assert!(y3.iter().zip(&y4).all(|(a, b)| a.to_bits() == b.to_bits()), "{m}×{n_in}: overlapping rows differ");
            }
            let mut y2 = vec![1f32; m * n_out];
            p.apply(&mut y2, true, &x, m);
            let d = y2.iter().zip(&y).map(|(a, b)| (a - 1.0 - b).abs()).fold(0.0, f32::max);
            assert!(d < 1e-5, "accumulate: max error {d}");
        }
    }

    /// Two inputs side by side give the product of the map made by
    /// `concat` on their concatenation, to the bit, on both paths.
    #[test]
    fn concatenated_inputs_match_one_wide_input() {
        if !available() {
            return;
        }
        let mut s = 11;
        for (m, n_out, n1, n2) in [(5, 64, 512, 15), (70, 512, 512, 15), (33, 96, 64, 40)] {
            let w1: Vec<f32> = (0..n_out * n1).map(|_| rnd(&mut s)).collect();
            let w2: Vec<f32> = (0..n_out * n2).map(|_| rnd(&mut s)).collect();
            let x1: Vec<f32> = (0..m * n1).map(|_| rnd(&mut s)).collect();
            let x2: Vec<f32> = (0..m * n2).map(|_| rnd(&mut s)).collect();
            let p = PackedBf16::concat(&w1, n1, &w2, n2, n_out);
            let wide = p.n_in;
            assert_eq!(wide % 32, 0);
            let x: Vec<f32> = (0..m)
                .flat_map(|r| {
                    x1[r * n1..(r + 1) * n1]
                        .iter()
                        .chain(&x2[r * n2..(r + 1) * n2])
                        .copied()
                        .chain(std::iter::repeat_n(0.0, wide - n1 - n2))
                        .collect::<Vec<_>>()
                })
                .collect();
            let mut want = vec![0f32; m * n_out];
            p.apply(&mut want, false, &x, m);
            let mut got = vec![f32::NAN; m * n_out];
            p.apply_concat(&mut got, false, &x1, n1, &x2, n2, m);
            assert!(got.iter().zip(&want).all(|(a, b)| a.to_bits() == b.to_bits()), "{m} rows, {n1} + {n2}");
            // And the rounded product of the two maps.
            let r = |v: f32| from_bf16(to_bf16(v)) as f64;
            for i in [0, m / 2, m - 1] {
                for o in [0, n_out - 1] {
                    let e: f64 = (0..n1).map(|d| r(x1[i * n1 + d]) * r(w1[o * n1 + d])).sum::<f64>()
                        + (0..n2).map(|d| r(x2[i * n2 + d]) * r(w2[o * n2 + d])).sum::<f64>();
                    assert!((got[i * n_out + o] as f64 - e).abs() < 1e-4, "row {i} column {o}");
                }
            }
        }
    }

    /// One thread, 2400 rows through a 512 × 512 map: the vector kernel and
    /// the tile path (`cargo test --release -- --ignored bf16_throughput
    /// --nocapture`).
    #[test]
    #[ignore]
    fn bf16_throughput() {
        if !available() {
            return;
        }
        let (m, n, k) = (2400, 512, 512);
        let mut s = 9;
        let w: Vec<f32> = (0..n * k).map(|_| rnd(&mut s)).collect();
        let x: Vec<f32> = (0..m * k).map(|_| rnd(&mut s)).collect();
        let p = PackedBf16::new(&w, n, k);
        let mut y = vec![0f32; m * n];
        for amx in [false, true] {
            if amx && !crate::model::amx::available() {
                continue;
            }
            let mut best = f64::INFINITY;
            for _ in 0..10 {
                let t = std::time::Instant::now();
                p.product(&mut y, n, false, &x, k, m, amx);
                best = best.min(t.elapsed().as_secs_f64());
            }
            eprintln!("tiles {amx}: {:.2} ms, {:.1} GFLOP/s", best * 1e3, 2.0 * (m * n * k) as f64 / best / 1e9);
        }
        // 7 rows through 16 different weights (an optimisation step's
        // products at the keys), streamed from memory as there.
        let ps: Vec<PackedBf16> = (0..16).map(|i| PackedBf16::new(&vec![0.01f32 * i as f32; n * k], n, k)).collect();
        let (x7, mut y7) = (vec![0.5f32; 7 * k], vec![0f32; 7 * n]);
        let mut best = f64::INFINITY;
        for _ in 0..20 {
            let t = std::time::Instant::now();
            for p in &ps {
                p.apply(&mut y7, false, &x7, 7);
            }
            best = best.min(t.elapsed().as_secs_f64());
        }
        eprintln!("7 rows, 16 weights streamed: {:.3} ms for 16 products, {:.1} GFLOP/s", best * 1e3, 16.0 * 2.0 * (7 * n * k) as f64 / best / 1e9);
    }
}
