//! The predictor's convolutions on host memory: each convolution is a sum
//! over taps of products with a shifted view of the padded input (no
//! im2col copy), in blocks of output channels that read only the inputs
//! their weights touch, through the packed kernels (f32, or the path's
//! reduced arithmetic for `Precision::Fast`), rows split over the cores.

use candle_core::Result;

use crate::model::fastdec::Precision;
use crate::model::kernels::bf16gemm::{self, PackedBf16};
use crate::model::kernels::i16gemm::{self, PackedI16, quantise_all};
use crate::model::kernels::sgemm::Packed;
use crate::model::skelconv::Conv;

/// Cores to split a product of `rows` rows over (one below ~64 rows: the
/// hand-off costs more than it saves).
fn threads_for(rows: usize) -> usize {
    if rows < 64 { 1 } else { crate::parallel::threads() }
}

/// A convolution as blocks of output channels, each reading only the input
/// channels its weights touch: a skeleton convolution lets a joint read its
/// neighbours only, so a block of 32 output channels (four joints) reads
/// about a third of the input and the zeros of the mask are never
/// multiplied. Dense convolutions are one block per 32 outputs reading every input.
pub(super) struct FastConv {
    blocks: Vec<ConvBlock>,
    bias: Vec<f32>,
    pub(super) cin: usize,
    cout: usize,
    /// Zero frames before the first input frame (k/2 for a "same" convolution).
    left: usize,
    /// Taps.
    k: usize,
}

/// y[:, outs] += Σ_t x_padded[t.., ins]·W_t over the block's channels,
/// as one product: k consecutive padded frames are one contiguous row of
/// k·|ins| values ([`Packed::apply_strided`]), so the taps need no copy
/// and no pass per tap.
struct ConvBlock {
    ins: Vec<usize>,
    outs: Vec<usize>,
    /// (outs × k·ins), columns ordered [tap][input channel].
    w: Packed,
    /// The same in the path's reduced arithmetic for [`Precision::Fast`]
    /// (where it has one).
    wb: Option<FastWeights>,
    /// `outs` is first_out..first_out + |outs| (written in place).
    first_out: Option<usize>,
    /// `ins` is 0..cin: the padded input is read in place.
    all_inputs: bool,
}

/// A block's weights for [`Precision::Fast`], in the arithmetic the path has.
enum FastWeights {
    /// bf16, reading the f32 windows as the f32 kernel does.
    Bf16(PackedBf16),
    /// 16-bit integers over the convolution's input quantised once with one
    /// scale (the overlapping windows cannot each have their own), each
    /// tap's inputs padded to an even count, columns [tap][input, zero].
    Int16(PackedI16),
}

impl FastWeights {
    /// `w`: (n_out × k·ni), columns [tap][input].
    fn new(w: &[f32], n_out: usize, k: usize, ni: usize) -> Option<Self> {
        if bf16gemm::available() {
            return Some(FastWeights::Bf16(PackedBf16::new(w, n_out, k * ni)));
        }
        if !i16gemm::available() {
            return None;
        }
        let ne = ni.next_multiple_of(2);
        let mut padded = vec![0f32; n_out * k * ne];
        for o in 0..n_out {
            for t in 0..k {
                padded[(o * k + t) * ne..(o * k + t) * ne + ni].copy_from_slice(&w[(o * k + t) * ni..(o * k + t + 1) * ni]);
            }
        }
        Some(FastWeights::Int16(PackedI16::new(&padded, n_out, k * ne)))
    }
}

impl ConvBlock {
    /// `product(y, ldy, accumulate)` of this block's n rows summed into y's
    /// (n × cout) columns `outs`: in place where they are consecutive, else
    /// through `out`.
    fn add_into(&self, y: &mut [f32], out: &mut Vec<f32>, cout: usize, n: usize, product: impl Fn(&mut [f32], usize, bool)) {
        match self.first_out {
            // Consecutive output channels: summed into y in place.
            Some(o0) => product(&mut y[o0..], cout, true),
            None => {
                let no = self.outs.len();
                out.clear();
                out.resize(n * no, 0.0);
                product(out, no, false);
                for (r, o) in out.chunks_exact(no).enumerate() {
                    let yr = &mut y[r * cout..(r + 1) * cout];
                    for (&c, v) in self.outs.iter().zip(o) {
                        yr[c] += v;
                    }
                }
            }
        }
    }
}

impl FastConv {
    /// The forward convolution and its transpose (input gradient: the taps
    /// reversed, each Wᵀ, padded on the other side).
    pub(super) fn new(c: &Conv) -> Result<(Self, Self)> {
        let (w, b, k, stride) = c.effective()?;
        if stride != 1 {
            candle_core::bail!("fast predictor: stride {stride} convolutions are not supported");
        }
        let (rows, cout) = w.dims2()?;
        let cin = rows / k;
        let w: Vec<f32> = w.flatten_all()?.to_vec1()?;
        // Weight of input channel i → output o at tap t (rows ordered [tap][channel]).
        let at = |t: usize, i: usize, o: usize| w[(t * cin + i) * cout + o];
        let mut fwd_blocks = Vec::new();
        let mut bwd_blocks = Vec::new();
        for o0 in (0..cout).step_by(32) {
            let outs: Vec<usize> = (o0..(o0 + 32).min(cout)).collect();
            let ins: Vec<usize> = (0..cin).filter(|&i| (0..k).any(|t| outs.iter().any(|&o| at(t, i, o) != 0.0))).collect();
            if ins.is_empty() {
                continue;
            }
            // Output o reads tap t, input i at column t·|ins| + i.
            let (ir, or) = (&ins, &outs);
            let fw: Vec<f32> = or.iter().flat_map(|&o| (0..k).flat_map(move |t| ir.iter().map(move |&i| at(t, i, o)))).collect();
            // dx[s] = Σ_t dy[s + k/2 − t]·W_t: a convolution whose tap t′
            // is tap k−1−t′'s weight transposed (ins ← outs).
            let bw: Vec<f32> = ir.iter().flat_map(|&i| (0..k).flat_map(move |tb| or.iter().map(move |&o| at(k - 1 - tb, i, o)))).collect();
            let all_inputs = ins.len() == cin;
            let w = Packed::new(&fw, outs.len(), k * ins.len());
            let back = Packed::new(&bw, ins.len(), k * outs.len());
            let consecutive = |v: &[usize]| v.windows(2).all(|p| p[1] == p[0] + 1).then_some(v[0]);
            let (wb, backb) = (FastWeights::new(&fw, outs.len(), k, ins.len()), FastWeights::new(&bw, ins.len(), k, outs.len()));
            fwd_blocks.push(ConvBlock { first_out: consecutive(&outs), ins: ins.clone(), outs: outs.clone(), w, wb, all_inputs });
            bwd_blocks.push(ConvBlock { first_out: consecutive(&ins), all_inputs: outs.len() == cout, ins: outs, outs: ins, w: back, wb: backb });
        }
        let fwd = FastConv { blocks: fwd_blocks, bias: b.to_vec1()?, cin, cout, left: k / 2, k };
        let bwd = FastConv { blocks: bwd_blocks, bias: vec![0.0; cin], cin: cout, cout: cin, left: k - 1 - k / 2, k };
        Ok((fwd, bwd))
    }

    /// x (T × Cin) → (T × Cout), zero padding; reduced-precision products
    /// for [`Precision::Fast`] where the blocks have them.
    pub(super) fn apply(&self, x: &[f32], t: usize, precision: Precision) -> Vec<f32> {
        let k = self.k;
        // An even count for the 16-bit pairs (the extra value zero).
        let mut padded = vec![0f32; ((t + k - 1) * self.cin).next_multiple_of(2)];
        padded[self.left * self.cin..(self.left + t) * self.cin].copy_from_slice(&x[..t * self.cin]);
        // The 16-bit blocks read the padded input quantised once, with one
        // scale, to the narrowest range of its blocks.
        let int16 = (precision == Precision::Fast)
            .then(|| self.blocks.iter().filter_map(|b| if let Some(FastWeights::Int16(p)) = &b.wb { Some(p.range()) } else { None }).min())
            .flatten()
            .map(|range| {
                let mut words = Vec::new();
                let scale = quantise_all(&padded, range, &mut words);
                (words, scale, range)
            });
        let mut y = Vec::with_capacity(t * self.cout);
        for _ in 0..t {
            y.extend_from_slice(&self.bias);
        }
        // Output rows r0..r0+n (read padded rows r0..r0+n+k−1).
        let rows = |y: &mut [f32], r0: usize| {
            let n = y.len() / self.cout;
            let mut gathered = Vec::new();
            let mut gathered_q = Vec::new();
            let mut out = Vec::new();
            for b in &self.blocks {
                let ni = b.ins.len();
                if let (Some(FastWeights::Int16(p)), Some((words, scale, range))) = (&b.wb, &int16) {
                    let cin = self.cin;
                    let (src, ldq): (&[u32], usize) = if b.all_inputs && cin.is_multiple_of(2) {
                        (&words[r0 * cin / 2..], cin / 2)
                    } else {
                        // Each frame's inputs, paired, the odd last one with zero.
                        // SAFETY: the words' storage read as its 16-bit halves,
                        // low half first (both targets are little-endian): u16
                        // needs no more alignment than u32, every bit pattern
                        // is a u16, and the length covers the same bytes.
                        let q: &[u16] = unsafe { std::slice::from_raw_parts(words.as_ptr() as *const u16, words.len() * 2) };
                        let (pairs, odd) = (b.ins.chunks_exact(2), b.ins.len() % 2 == 1);
                        gathered_q.clear();
                        for r in r0..r0 + n + k - 1 {
                            let row = &q[r * cin..(r + 1) * cin];
                            gathered_q.extend(pairs.clone().map(|c| row[c[0]] as u32 | (row[c[1]] as u32) << 16));
                            if odd {
                                gathered_q.push(row[b.ins[ni - 1]] as u32);
                            }
                        }
                        (&gathered_q[..], ni.div_ceil(2))
                    };
                    let product = |y: &mut [f32], ldy: usize, acc: bool| p.apply_quantised(y, ldy, acc, src, ldq, n, *scale, *range);
                    b.add_into(y, &mut out, self.cout, n, product);
                    continue;
                }
                let src: &[f32] = if b.all_inputs {
                    &padded[r0 * self.cin..(r0 + n + k - 1) * self.cin]
                } else {
                    gathered.clear();
                    for r in r0..r0 + n + k - 1 {
                        let row = &padded[r * self.cin..(r + 1) * self.cin];
                        gathered.extend(b.ins.iter().map(|&i| row[i]));
                    }
                    &gathered
                };
                let product = |y: &mut [f32], ldy: usize, acc: bool| match b.wb.as_ref().filter(|_| precision == Precision::Fast) {
                    Some(FastWeights::Bf16(wb)) => wb.apply_strided(y, ldy, acc, src, ni, n),
                    _ => b.w.apply_strided(y, ldy, acc, src, ni, n),
                };
                b.add_into(y, &mut out, self.cout, n, product);
            }
        };
        crate::parallel::for_row_blocks(&mut y, self.cout, threads_for(t), rows);
        y
    }
}
