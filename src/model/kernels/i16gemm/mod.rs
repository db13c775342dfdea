//! y = x·Wᵀ with 16-bit integer operands and exact 32-bit sums, for
//! [`crate::model::fastdec::Precision::Fast`] on the AVX2 path, which has no
//! bf16 product: `vpmaddwd` multiplies 16 pairs of 16-bit values and adds
//! each pair, so a tile does twice the multiply-adds of an f32 FMA per
//! instruction (measured on one core of a Zen 5 EPYC: 110–120 against 66–69
//! G multiply-adds a second). Each weight column is scaled to integers in
//! ±M by its largest magnitude and each input row by its own, M =
//! ⌊√((2³¹ − 1) / depth)⌋, so that no sum can overflow: 2047 (11 bits) for a
//! 512-deep layer, a grid as fine as bf16's 8-bit mantissa for the values
//! near a row's largest and finer than bf16 for every value within an
//! eighth of it. A tile lists the input columns not zero in all its rows
//! (a ReLU's zeros, as the f32 kernel does) and takes them two at a time,
//! interleaving the two weight rows in registers; the integer sums make
//! the listed and the full product equal to the bit. What the rounding does
//! to a decode and to an in-between is measured against f32 (docs/results.md,
//! "Decoding precision"; `nemf eval precision`).

/// Columns per panel: two 8-lane accumulators a row.
const NR: usize = 16;
/// Rows per micro-tile (12 accumulators + 2 weight registers + 1 broadcast).
const MR: usize = 6;

/// Whether the 16-bit products run here: on the AVX2 path
/// ([`crate::model::kernels::simd::int16`]).
pub fn available() -> bool {
    crate::model::kernels::simd::int16()
}

/// Whether this CPU can run the kernel (the reference tests run it on any
/// AVX2 CPU, whichever path the process takes).
fn cpu_has_it() -> bool {
    super::simd::Simd::Avx2.supported()
}

/// The largest integer magnitude of both operands for sums over `depth`
/// terms: depth · M² stays within an `i32`.
fn range_for(depth: usize) -> i32 {
    (((i32::MAX as f64) / depth.max(1) as f64).sqrt().floor() as i32).min(i16::MAX as i32)
}

/// Stored position → column within a panel: the AVX2 unpacks of two rows
/// take positions 0..4 and 8..12 (low) and 4..8 and 12..16 (high) into
/// columns 0..8 and 8..16.
const ORDER: [usize; NR] = [0, 1, 2, 3, 8, 9, 10, 11, 4, 5, 6, 7, 12, 13, 14, 15];

/// W (n_out × n_in) as 16-bit integers, ⌈n_out/16⌉ panels of `depth` rows
/// (n_in rounded up to even, the extra row zero) × 16 columns in [`ORDER`],
/// with each column's scale.
pub struct PackedI16 {
    pub n_out: usize,
    pub n_in: usize,
    depth: usize,
    panels: Vec<i16>,
    /// w[o, i] ≈ q[o, i] · scale[o] (0 for a zero column); whole panels.
    scale: Vec<f32>,
    /// M of [`range_for`].
    range: i32,
    /// The inputs are mostly a ReLU's zeros ([`PackedI16::skipping_zero_inputs`]).
    sparse: bool,
}

/// One micro-tile's inputs as the kernel reads them: 16-bit pairs (row after
/// row, `words` a row), the depth rows they pair (`listed`, or every row),
/// and each row's scale.
#[derive(Default)]
struct Tile {
    rows: usize,
    words: usize,
    xq: Vec<u32>,
    listed: Vec<u32>,
    sparse: bool,
    scale: [f32; MR],
    /// f32 staging for a tile's listed values.
    staged: Vec<f32>,
}

impl PackedI16 {
    pub fn new(w: &[f32], n_out: usize, n_in: usize) -> Self {
        assert_eq!(w.len(), n_out * n_in);
        let depth = n_in.next_multiple_of(2);
        let range = range_for(depth);
        let np = n_out.div_ceil(NR);
        let mut panels = vec![0i16; np * depth * NR];
        let mut scale = vec![0f32; np * NR];
        let mut q = Vec::new();
        for o in 0..n_out {
            let col = &w[o * n_in..(o + 1) * n_in];
            let (inv, s) = scale_to(col, range);
            scale[o] = s;
            if inv == 0.0 {
                continue;
            }
            let (p, c) = (o / NR, o % NR);
            let pos = ORDER.iter().position(|&k| k == c).expect("ORDER holds every column");
            // The rounding of the inputs' (ties to even; |v·inv| ≤ range),
            // vectorised where the CPU can (a plain `round_ties_even` is a
            // library call a value: most of a model's load on this path).
            q.resize(n_in.next_multiple_of(2), 0);
            quantise_into(col, inv, &mut q);
            for (d, v) in q[..n_in].iter().enumerate() {
                panels[(p * depth + d) * NR + pos] = *v;
            }
        }
        PackedI16 { n_out, n_in, depth, panels, scale, range, sparse: false }
    }

    /// As [`super::sgemm::Packed::skipping_zero_inputs`]: each tile sums over
    /// the input columns not zero in all its rows.
    pub fn skipping_zero_inputs(mut self) -> Self {
        self.sparse = true;
        self
    }

    /// y (m × n_out) = x (m × n_in) · Wᵀ, or y += … when `accumulate`, on
    /// the calling thread (callers split rows over cores themselves).
    pub fn apply(&self, y: &mut [f32], accumulate: bool, x: &[f32], m: usize) {
        self.apply_strided(y, self.n_out, accumulate, x, self.n_in, m);
    }

    /// [`PackedI16::apply`] with row r of x at `x[r·ldx ..]` (rows may
    /// overlap) and row r of y at `y[r·ldy ..]`.
    pub fn apply_strided(&self, y: &mut [f32], ldy: usize, accumulate: bool, x: &[f32], ldx: usize, m: usize) {
        self.check(y, ldy, x, ldx, m);
        let mut t = Tile::default();
        for r0 in (0..m).step_by(MR) {
            self.prepare(&x[r0 * ldx..], ldx, (m - r0).min(MR), &mut t);
            // SAFETY: AVX2 is there (`check`); y's rows r0.. (stride ldy ≥ n_out)
            // exist by `check` and are borrowed mutably here.
            unsafe { self.panel_range(y[r0 * ldy..].as_mut_ptr(), ldy, accumulate, &t, 0..self.n_out.div_ceil(NR)) };
        }
    }

    /// [`PackedI16::apply`] for the few rows of an optimisation step: the
    /// panels split in two halves over this thread and
    /// [`crate::parallel::join`]'s helper (each output the same sum either way).
    pub fn apply_small(&self, y: &mut [f32], accumulate: bool, x: &[f32], m: usize) {
        self.check(y, self.n_out, x, self.n_in, m);
        let np = self.n_out.div_ceil(NR);
        if np < 2 || m * self.n_in * self.n_out < super::sgemm::SPLIT_MIN || crate::parallel::threads() < 2 {
            self.apply(y, accumulate, x, m);
            return;
        }
        let tiles: Vec<Tile> = (0..m)
            .step_by(MR)
            .map(|r0| {
                let mut t = Tile::default();
                self.prepare(&x[r0 * self.n_in..], self.n_in, (m - r0).min(MR), &mut t);
                t
            })
            .collect();
        let (half, n, out) = (np / 2, self.n_out, super::sgemm::SharedOut(y.as_mut_ptr()));
        let run = |panels: std::ops::Range<usize>| {
            for (i, t) in tiles.iter().enumerate() {
                // SAFETY: `out` points at y, which holds m·n_out values
                // (checked); the halves write the disjoint columns of panels
                // 0..half and half..np of tile i's rows, and `join` returns
                // only after both are done, while y is borrowed mutably here.
                unsafe { self.panel_range(out.get().add(i * MR * n), n, accumulate, t, panels.clone()) };
            }
        };
        crate::parallel::join(|| run(0..half), || run(half..np));
    }

    fn check(&self, y: &[f32], ldy: usize, x: &[f32], ldx: usize, m: usize) {
        assert!(cpu_has_it(), "16-bit kernel needs AVX2");
        assert!(ldx > 0 && ldy >= self.n_out, "i16 apply: strides");
        assert!(m == 0 || x.len() >= (m - 1) * ldx + self.n_in, "i16 apply: x shorter than its last row");
        assert!(m == 0 || y.len() >= (m - 1) * ldy + self.n_out, "i16 apply: y shorter than its last row");
    }

    /// `rows` (≤ [`MR`]) rows of x (row i at `x[i·ldx]`) into `t`: each row
    /// scaled to ±M by its largest magnitude, over the listed columns
    /// where the map skips zeros and that pays. A row with a NaN or an
    /// infinity gets NaN outputs.
    fn prepare(&self, x: &[f32], ldx: usize, rows: usize, t: &mut Tile) {
        use super::sgemm::depth::{nonzero_columns, worth_listing};
        let n = self.n_in;
        t.rows = rows;
        t.sparse = false;
        if self.sparse {
            nonzero_columns(x, ldx, rows, n, &mut t.listed);
            t.sparse = worth_listing(&t.listed, n);
        }
        let real = t.listed.len();
        let width = if t.sparse { real.next_multiple_of(2) } else { self.depth };
        if t.sparse && real % 2 == 1 {
            // The pad pairs the last listed row again, with an input of zero.
            t.listed.push(t.listed[real - 1]);
        }
        t.words = width / 2;
        t.xq.clear();
        t.xq.resize(rows * t.words, 0);
        t.staged.resize(width, 0.0);
        for r in 0..rows {
            let row = &x[r * ldx..r * ldx + n];
            let src: &[f32] = if t.sparse {
                for (s, &c) in t.staged.iter_mut().zip(&t.listed[..real]) {
                    *s = row[c as usize];
                }
                t.staged[real..].fill(0.0);
                &t.staged[..width]
            } else {
                row
            };
            let (inv, scale) = scale_to(src, self.range);
            t.scale[r] = scale;
            let out = t.xq[r * t.words..].as_mut_ptr() as *mut i16;
            // SAFETY: AVX2 is there (`check`, called first by every entry); `src` holds
            // src.len() ≤ 2·words values and row r of xq 2·words i16s; every
            // |v·inv| ≤ M ≤ 32767 (inv scales the row's largest to M).
            unsafe { avx2_quantise(src, inv, out) };
        }
    }

    /// The prepared tile `t` times the panels `panels` into y (t.rows rows,
    /// stride ldy).
    ///
    /// # Safety
    /// The CPU has AVX2; `y` points at t.rows rows of at least n_out f32s
    /// (stride `ldy` ≥ n_out) whose columns of `panels` no other thread
    /// touches meanwhile.
    unsafe fn panel_range(&self, y: *mut f32, ldy: usize, accumulate: bool, t: &Tile, panels: std::ops::Range<usize>) {
        let listed = t.sparse.then_some(&t.listed[..]);
        // SAFETY: the tile holds t.rows rows of t.words words pairing the
        // listed rows (or every row); the rest is the caller's contract.
        unsafe { self.run_panels(t.xq.as_ptr(), t.words, t.rows, listed, &t.scale, y, ldy, accumulate, panels) }
    }

    /// `rows` (≤ [`MR`]) rows of 16-bit pairs (row r at `xq + r·ldq`,
    /// pairing the `listed` depth rows two by two, or every row) times the
    /// panels `panels`, scaled by each row's `scale`, into y.
    ///
    /// # Safety
    /// The CPU has AVX2; each row of xq holds `listed.len() / 2` (or
    /// depth / 2) readable words of values within ±`range`, and `listed`
    /// (even) indexes rows below n_in; `y` as in [`PackedI16::panel_range`].
    #[allow(clippy::too_many_arguments)]
    unsafe fn run_panels(
        &self,
        xq: *const u32,
        ldq: usize,
        rows: usize,
        listed: Option<&[u32]>,
        scale: &[f32; MR],
        y: *mut f32,
        ldy: usize,
        accumulate: bool,
        panels: std::ops::Range<usize>,
    ) {
        #[cfg(target_arch = "x86_64")]
        {
            use super::sgemm::depth::{All, Listed};
            let d = self.depth;
            for p in panels {
                let cols = (self.n_out - p * NR).min(NR);
                let panel = self.panels[p * d * NR..(p + 1) * d * NR].as_ptr();
                let cs = self.scale[p * NR..].as_ptr();
                // SAFETY: the words pair listed rows below n_in (or every
                // row below `depth`) of a panel of depth·16 values; 16
                // scales from p·16 exist (whole panels); y's rows from
                // column p·16 hold `cols` values; the range bound keeps
                // every sum within an i32 (`# Safety`).
                unsafe {
                    let yp = y.add(p * NR);
                    macro_rules! run {
                        ($r:literal) => {{
                            let s: &[f32; $r] = scale[..$r].try_into().expect("a tile's scales");
                            match listed {
                                Some(l) => avx2::tile::<$r>(xq, ldq, panel, Listed(l), yp, ldy, cols, s, cs, accumulate),
                                None => avx2::tile::<$r>(xq, ldq, panel, All(d), yp, ldy, cols, s, cs, accumulate),
                            }
                        }};
                    }
                    match rows {
                        6 => run!(6),
                        5 => run!(5),
                        4 => run!(4),
                        3 => run!(3),
                        2 => run!(2),
                        1 => run!(1),
                        _ => {}
                    }
                }
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            let _ = (xq, ldq, rows, listed, scale, y, ldy, accumulate, panels, &self.panels, &self.scale);
            unreachable!("16-bit kernel needs AVX2");
        }
    }

    /// The largest integer magnitude this map's inputs may take.
    pub fn range(&self) -> i32 {
        self.range
    }

    /// y (+)= X·Wᵀ for rows already in 16-bit integers ([`quantise_all`]
    /// to at most this map's [`PackedI16::range`], one `x_scale` for all):
    /// row r is the n_in values (n_in even) from word r·ldq of xq, so a
    /// convolution's overlapping windows are read in place.
    #[allow(clippy::too_many_arguments)]
    pub fn apply_quantised(&self, y: &mut [f32], ldy: usize, accumulate: bool, xq: &[u32], ldq: usize, m: usize, x_scale: f32, x_range: i32) {
        assert!(cpu_has_it(), "16-bit kernel needs AVX2");
        assert!(self.n_in.is_multiple_of(2) && x_range <= self.range, "i16 apply_quantised: odd depth or inputs past the range");
        assert!(ldy >= self.n_out && (m == 0 || y.len() >= (m - 1) * ldy + self.n_out), "i16 apply_quantised: y");
        assert!(m == 0 || xq.len() >= (m - 1) * ldq + self.n_in / 2, "i16 apply_quantised: xq shorter than its last row");
        let scale = [x_scale; MR];
        for r0 in (0..m).step_by(MR) {
            // SAFETY: AVX2 (asserted); rows r0.. of xq hold n_in/2 words
            // within the range (asserted; `quantise_all`'s contract); y's
            // rows r0.. exist (asserted) and are borrowed mutably here.
            unsafe {
                self.run_panels(
                    xq[r0 * ldq..].as_ptr(),
                    ldq,
                    (m - r0).min(MR),
                    None,
                    &scale,
                    y[r0 * ldy..].as_mut_ptr(),
                    ldy,
                    accumulate,
                    0..self.n_out.div_ceil(NR),
                )
            };
        }
    }
}

/// x (even length) as 16-bit integers within ±`range`, two to a word (the
/// first in the low half), with one scale for all: x ≈ q·scale. The scale
/// is 0 for all zeros and NaN where x has a NaN or an infinity (the
/// values are then zero, and every output NaN).
pub fn quantise_all(x: &[f32], range: i32, out: &mut Vec<u32>) -> f32 {
    assert!(x.len().is_multiple_of(2) && (1..=i16::MAX as i32).contains(&range), "quantise_all: odd length or bad range");
    assert!(cpu_has_it(), "16-bit kernel needs AVX2");
    out.clear();
    out.resize(x.len() / 2, 0);
    let (inv, scale) = scale_to(x, range);
    if inv != 0.0 {
        // SAFETY: AVX2 (asserted); out holds x.len() i16s; |x·inv| ≤ range.
        unsafe { avx2_quantise(x, inv, out.as_mut_ptr() as *mut i16) };
    }
    scale
}

/// The factor that takes x's largest magnitude to ±`range`, and back:
/// (range / max|x|, max|x| / range); (0, 0) for all zeros and (0, NaN)
/// where x has a NaN or an infinity (its values then quantise to zero and
/// every output is NaN). The largest magnitude is taken on the bit
/// patterns, where a NaN or an infinity is above every finite value.
fn scale_to(x: &[f32], range: i32) -> (f32, f32) {
    let top = f32::from_bits(x.iter().fold(0u32, |m, v| m.max(v.to_bits() & 0x7fff_ffff)));
    if !top.is_finite() {
        (0.0, f32::NAN)
    } else if top == 0.0 {
        (0.0, 0.0)
    } else {
        (range as f32 / top, top / range as f32)
    }
}

/// `x` · inv rounded to the nearest integer (ties to even) into `out`
/// (x.len() rounded up to even values, the extra one zero): on AVX2 where
/// the CPU has it, else value by value, with the same results.
fn quantise_into(x: &[f32], inv: f32, out: &mut [i16]) {
    assert!(out.len() >= x.len().next_multiple_of(2));
    if cpu_has_it() {
        // SAFETY: AVX2 is there; out holds x.len() rounded up to even i16s;
        // the callers keep |x·inv| within ±32767.
        unsafe { avx2_quantise(x, inv, out.as_mut_ptr()) };
        return;
    }
    for (o, v) in out.iter_mut().zip(x) {
        *o = (v * inv).round_ties_even() as i16;
    }
    if x.len() % 2 == 1 {
        out[x.len()] = 0;
    }
}

/// [`avx2::quantise`] of `src` into `out`, zero-filled to an even count.
///
/// # Safety
/// As [`avx2::quantise`]; `out` holds src.len() rounded up to even `i16`s.
unsafe fn avx2_quantise(src: &[f32], inv: f32, out: *mut i16) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: the caller's contract.
    unsafe {
        avx2::quantise(src.as_ptr(), src.len(), inv, out);
        if src.len() % 2 == 1 {
            *out.add(src.len()) = 0;
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let _ = (src, inv, out);
        unreachable!("16-bit kernel needs AVX2");
    }
}

#[cfg(target_arch = "x86_64")]
mod avx2;
#[cfg(test)]
mod tests;
