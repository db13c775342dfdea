//! The decoder for test-time optimisation: one clip, a handful of time
//! samples, gradients only for z. Written out by hand — forward and backward
//! as a few matrix products plus fused LayerNorm/ReLU loops — and exposed as
//! one candle op, so the energies stay ordinary candle code. Through
//! autograd the same computation cost ~400 small ops per iteration, whose
//! fixed overhead (~25 µs each) dominated. This file is the decoder's
//! layers; `lin.rs` its linear maps, `norm.rs` the LayerNorm rows, `op.rs`
//! the candle op around it.

mod lin;
mod norm;
mod op;

use candle_core::Result;

pub use lin::Precision;
pub use op::{decode, decode_rows};

use lin::{Lin, threads_for};
use norm::{add_and_stats, column_sums, norm_relu};

use super::kernels::bf16gemm::{self, PackedBf16};
use super::kernels::i16gemm::{self, PackedI16};
use super::nemf::{Config, Decoder};

struct Layer {
    wh: Option<Lin>,
    wpe: Lin,
    /// [W_h | W_pe] in the path's reduced arithmetic for [`Precision::Fast`]
    /// decodes of the layers that read the trunk: one product per block of
    /// rows instead of an f32 pass for the encoding and a reduced one for
    /// the trunk.
    fused: Option<Fused>,
    gamma: Vec<f32>,
    beta: Vec<f32>,
}

/// A layer's [W_h | W_pe] in reduced precision.
enum Fused {
    /// Each row's two parts converted into one bf16 row.
    Bf16(PackedBf16),
    /// Each block's rows copied side by side first (h's width, the
    /// encoding's): the row's scale is then [h | encoding]'s.
    Int16(PackedI16, usize, usize),
}

impl Fused {
    /// a (n × out) = [h | pe] · Wᵀ for n rows; `both` is scratch.
    #[allow(clippy::too_many_arguments)]
    fn apply(&self, a: &mut [f32], h: &[f32], nh: usize, pe: &[f32], np: usize, n: usize, both: &mut Vec<f32>) {
        match self {
            Fused::Bf16(f) => f.apply_concat(a, false, h, nh, pe, np, n),
            Fused::Int16(f, n1, n2) => {
                assert!(*n1 == nh && *n2 == np, "fused map: widths");
                both.clear();
                for r in 0..n {
                    both.extend_from_slice(&h[r * nh..(r + 1) * nh]);
                    both.extend_from_slice(&pe[r * np..(r + 1) * np]);
                }
                f.apply(a, false, both, n);
            }
        }
    }
}

/// What one layer's backward needs from its forward.
struct Saved {
    xhat: Vec<f32>,
    inv: Vec<f32>,
    out: Vec<f32>,
}

pub struct FastDecoder {
    local: Vec<Layer>,
    local_out: Lin,
    global: Vec<Layer>,
    global_out: Lin,
    /// Every local layer's code projection W_z stacked into one map (and
    /// the global layers' into another): the code is the same for all of
    /// them, so one product gives every layer's term and one backward
    /// product sums every layer's dz — two hand-offs to the second core per
    /// step instead of one per layer and direction.
    local_z: Lin,
    global_z: Lin,
    cfg: Config,
}

/// Positional encoding (t, sin 2ᵏπt, cos 2ᵏπt) per sample; long decodes
/// compute the two halves on both cores (the sines are ~1 ms of 2400 frames).
fn pe(t: &[f32], freqs: usize) -> Vec<f32> {
    let w = 1 + 2 * freqs;
    let fill = |out: &mut [f32], t: &[f32]| {
        for (row, &x) in out.chunks_exact_mut(w).zip(t) {
            row[0] = x;
            for k in 0..freqs {
                let s = x as f64 * std::f64::consts::PI * (1u64 << k) as f64;
                row[1 + 2 * k] = s.sin() as f32;
                row[2 + 2 * k] = s.cos() as f32;
            }
        }
    };
    let mut v = vec![0f32; t.len() * w];
    let threads = if t.len() >= 512 { crate::parallel::threads().min(2) } else { 1 };
    crate::parallel::for_row_blocks(&mut v, w, threads, |block, r0| fill(block, &t[r0..]));
    v
}

impl FastDecoder {
    pub fn new(dec: &Decoder) -> Result<Self> {
        Self::build(dec, true)
    }

    /// `packed`: use the AVX-512 kernel where the CPU has it (false: the
    /// portable `gemm` path, which tests check against it).
    fn build(dec: &Decoder, packed: bool) -> Result<Self> {
        let conv = |l: &super::nemf::SkipLayer| -> Result<Layer> {
            let (wh, wpe, _, ln) = l.parts();
            let (g, b) = ln.params();
            let fused = match wh {
                Some(wh) if packed && (bf16gemm::available() || i16gemm::available()) => {
                    let (n_out, n1) = wh.weight().dims2()?;
                    let n2 = wpe.weight().dims2()?.1;
                    let (w1, w2): (Vec<f32>, Vec<f32>) = (wh.weight().flatten_all()?.to_vec1()?, wpe.weight().flatten_all()?.to_vec1()?);
                    // [h | encoding]: h is the previous layer's ReLU.
                    if bf16gemm::available() {
                        n1.is_multiple_of(2).then(|| Fused::Bf16(PackedBf16::concat(&w1, n1, &w2, n2, n_out).skipping_zero_inputs()))
                    } else {
                        let w: Vec<f32> = (0..n_out).flat_map(|o| w1[o * n1..(o + 1) * n1].iter().chain(&w2[o * n2..(o + 1) * n2]).copied()).collect();
                        Some(Fused::Int16(PackedI16::new(&w, n_out, n1 + n2).skipping_zero_inputs(), n1, n2))
                    }
                }
                _ => None,
            };
            Ok(Layer {
                wh: wh.map(|w| Lin::new(w.weight(), None, packed, true, true)).transpose()?,
                wpe: Lin::new(wpe.weight(), None, packed, false, false)?,
                fused,
                gamma: g.to_vec1()?,
                beta: b.to_vec1()?,
            })
        };
        let (local, lo, global, go, cfg) = dec.parts();
        let lid: Vec<f32> = [1f32, 0.0, 0.0, 0.0, 1.0, 0.0].repeat(cfg.joints);
        let mut local_out = Lin::new(lo.weight(), lo.bias(), packed, true, true)?;
        if let Some(b) = &mut local_out.b {
            for (v, i) in b.iter_mut().zip(&lid) {
                *v += i;
            }
        }
        let mut global_out = Lin::new(go.weight(), go.bias(), packed, false, true)?;
        if let Some(b) = &mut global_out.b {
            for (v, i) in b.iter_mut().zip([1f32, 0.0, 0.0, 0.0, 1.0, 0.0]) {
                *v += i;
            }
        }
        let stacked = |layers: &[super::nemf::SkipLayer]| -> Result<Lin> {
            let ws: Vec<&candle_core::Tensor> = layers.iter().map(|l| l.parts().2.weight()).collect();
            let bs: Option<Vec<&candle_core::Tensor>> = layers.iter().map(|l| l.parts().2.bias()).collect();
            let w = candle_core::Tensor::cat(&ws, 0)?;
            let b = bs.map(|bs| candle_core::Tensor::cat(&bs, 0)).transpose()?;
            Lin::new(&w, b.as_ref(), packed, true, false)
        };
        Ok(FastDecoder {
            local: local.iter().map(conv).collect::<Result<_>>()?,
            local_out,
            global: global.iter().map(conv).collect::<Result<_>>()?,
            global_out,
            local_z: stacked(local)?,
            global_z: stacked(global)?,
            cfg: cfg.clone(),
        })
    }

    /// `zt`: this layer's code term (its slice of the stacked projection).
    fn layer_fwd(&self, l: &Layer, h: Option<&[f32]>, pe: &[f32], zt: &[f32], k: usize, precision: Precision) -> Result<Saved> {
        let w = self.cfg.width;
        let mut a = l.wpe.apply(pe, k)?;
        if let (Some(wh), Some(h)) = (&l.wh, h) {
            for (x, y) in a.iter_mut().zip(wh.apply_with(h, k, precision)?) {
                *x += y;
            }
        }
        let mut xhat = vec![0f32; k * w];
        let mut inv = vec![0f32; k];
        let mut out = vec![0f32; k * w];
        let norm_rows = |a: &mut [f32], xhat: &mut [f32], inv: &mut [f32], out: &mut [f32]| {
            for r in 0..inv.len() {
                let row = &mut a[r * w..(r + 1) * w];
                let (mean, iv) = add_and_stats(row, zt);
                inv[r] = iv;
                for c in 0..w {
                    let xh = (row[c] - mean) * iv;
                    xhat[r * w + c] = xh;
                    out[r * w + c] = (xh * l.gamma[c] + l.beta[c]).max(0.0);
                }
            }
        };
        // Long decodes split the rows across cores.
        let threads = if k >= 256 { crate::parallel::threads() } else { 1 };
        let rows = k.div_ceil(threads);
        if threads == 1 {
            norm_rows(&mut a, &mut xhat, &mut inv, &mut out);
            return Ok(Saved { xhat, inv, out });
        }
        std::thread::scope(|s| {
            for (((a, x), i), o) in a.chunks_mut(rows * w).zip(xhat.chunks_mut(rows * w)).zip(inv.chunks_mut(rows)).zip(out.chunks_mut(rows * w)) {
                let f = &norm_rows;
                s.spawn(move || f(a, x, i, o));
            }
        });
        Ok(Saved { xhat, inv, out })
    }

    /// Inference-only layer: the same maths as `layer_fwd` with nothing kept
    /// for a backward pass (long display decodes). Long decodes give each
    /// core a block of rows and run the whole layer there — products,
    /// LayerNorm, ReLU — so a layer costs one thread hand-off, not three.
    #[allow(clippy::too_many_arguments)]
    fn layer_infer(&self, l: &Layer, h: Option<&[f32]>, pe: &[f32], zt: &[f32], k: usize, a: &mut [f32], precision: Precision) -> Result<()> {
        let w = self.cfg.width;
        let np = pe.len() / k.max(1);
        let nh = h.map_or(0, |h| h.len() / k.max(1));
        let a = &mut a[..k * w];
        // By blocks of a micro-tile's rows (12 × 512 values fit in L1; the
        // tile unit's blocks are 32 rows): the products and the
        // normalisation of a block run while it is hot, not one pass over
        // megabytes each.
        let block =
            if precision == Precision::Fast && l.fused.is_some() && crate::model::kernels::amx::available() { crate::model::kernels::amx::MB } else { 12 };
        let rows = |a: &mut [f32], pe: &[f32], h: Option<&[f32]>| {
            let mut both = Vec::new();
            for (i, a) in a.chunks_mut(block * w).enumerate() {
                let n = a.len() / w;
                let pe = &pe[i * block * np..(i * block + n) * np];
                match (&l.fused, &l.wh, h) {
                    (Some(f), _, Some(h)) if precision == Precision::Fast => f.apply(a, &h[i * block * nh..(i * block + n) * nh], nh, pe, np, n, &mut both),
                    (_, Some(wh), Some(h)) => {
                        l.wpe.apply_into(a, false, pe, n, Precision::Exact);
                        wh.apply_into(a, true, &h[i * block * nh..(i * block + n) * nh], n, precision);
                    }
                    _ => l.wpe.apply_into(a, false, pe, n, Precision::Exact),
                }
                for row in a.chunks_exact_mut(w) {
                    norm_relu(row, zt, &l.gamma, &l.beta);
                }
            }
        };
        crate::parallel::for_row_blocks(a, w, threads_for(k, w, nh.max(np)), |chunk, r0| {
            let n = chunk.len() / w;
            rows(chunk, &pe[r0 * np..(r0 + n) * np], h.map(|h| &h[r0 * nh..(r0 + n) * nh]));
        });
        Ok(())
    }

    /// Forward without saved activations: what `decode` uses for display.
    fn infer(&self, t: &[f32], zl: &[f32], zg: &[f32], precision: Precision) -> Result<(Vec<f32>, Vec<f32>)> {
        let k = t.len();
        let p = pe(t, self.cfg.pe_freqs);
        let zlg: Vec<f32> = zl.iter().chain(zg).copied().collect();
        // Two buffers in turn: fresh multi-megabyte allocations per layer
        // cost page faults on every call.
        let w = self.cfg.width;
        let (mut h, mut next) = (vec![0f32; k * w], vec![0f32; k * w]);
        let (zt_l, zt_g) = (self.local_z.apply(zl, 1)?, self.global_z.apply(&zlg, 1)?);
        for (i, (l, zt)) in self.local.iter().zip(zt_l.chunks_exact(w)).enumerate() {
            self.layer_infer(l, (i > 0).then_some(&h[..]), &p, zt, k, &mut next, precision)?;
            std::mem::swap(&mut h, &mut next);
        }
        let local = self.local_out.apply_with(&h, k, precision)?;
        for (l, zt) in self.global.iter().zip(zt_g.chunks_exact(w)) {
            self.layer_infer(l, Some(&h), &p, zt, k, &mut next, precision)?;
            std::mem::swap(&mut h, &mut next);
        }
        let orient = self.global_out.apply(&h, k)?;
        Ok((local, orient))
    }

    /// dy of a layer's output → dA (pre-LayerNorm), in place of `dy`.
    fn layer_bwd(&self, l: &Layer, s: &Saved, dy: &mut [f32], k: usize) {
        // Sums in 16 lanes so they vectorise (as `add_and_stats`).
        const L: usize = 16;
        let w = self.cfg.width;
        let split = w - w % L;
        for r in 0..k {
            let (xh, out, d) = (&s.xhat[r * w..(r + 1) * w], &s.out[r * w..(r + 1) * w], &mut dy[r * w..(r + 1) * w]);
            let (mut m1, mut m2) = ([0f32; L], [0f32; L]);
            // Fixed-size chunks (no bounds checks) and the ReLU's gate as a
            // bit mask rather than a branch, so the lanes vectorise: the
            // indexed, branching loop compiled to scalar code, ~9 % of an
            // optimisation step.
            let lanes = d[..split].chunks_exact_mut(L).zip(out[..split].chunks_exact(L)).zip(xh[..split].chunks_exact(L)).zip(l.gamma[..split].chunks_exact(L));
            for (((dc, oc), xc), gc) in lanes {
                for i in 0..L {
                    let gate = if oc[i] > 0.0 { u32::MAX } else { 0 };
                    let g = f32::from_bits((dc[i] * gc[i]).to_bits() & gate);
                    dc[i] = g;
                    m1[i] += g;
                    m2[i] += g * xc[i];
                }
            }
            let (mut t1, mut t2) = (0f32, 0f32);
            for c in split..w {
                let g = if out[c] > 0.0 { d[c] * l.gamma[c] } else { 0.0 };
                d[c] = g;
                t1 += g;
                t2 += g * xh[c];
            }
            let m1 = (m1.iter().sum::<f32>() + t1) / w as f32;
            let m2 = (m2.iter().sum::<f32>() + t2) / w as f32;
            let iv = s.inv[r];
            for (dc, x) in d.iter_mut().zip(xh) {
                *dc = iv * (*dc - m1 - x * m2);
            }
        }
    }

    /// Outputs (k, J·6 + 6): local 6D rotations then root orientation.
    fn forward(&self, t: &[f32], zl: &[f32], zg: &[f32], keep: bool, precision: Precision) -> Result<(Vec<f32>, Vec<Saved>)> {
        let k = t.len();
        let p = pe(t, self.cfg.pe_freqs);
        let zlg: Vec<f32> = zl.iter().chain(zg).copied().collect();
        let mut saved = Vec::new();
        let mut h: Option<Vec<f32>> = None;
        let w = self.cfg.width;
        let (zt_l, zt_g) = (self.local_z.apply_with(zl, 1, precision)?, self.global_z.apply_with(&zlg, 1, precision)?);
        for (l, zt) in self.local.iter().zip(zt_l.chunks_exact(w)) {
            let s = self.layer_fwd(l, h.as_deref(), &p, zt, k, precision)?;
            h = Some(s.out.clone());
            saved.push(s);
        }
        let h = h.expect("local layers");
        let local = self.local_out.apply_with(&h, k, precision)?;
        let mut g = h;
        for (l, zt) in self.global.iter().zip(zt_g.chunks_exact(w)) {
            let s = self.layer_fwd(l, Some(&g), &p, zt, k, precision)?;
            g = s.out.clone();
            saved.push(s);
        }
        let orient = self.global_out.apply(&g, k)?;
        let j6 = self.cfg.joints * 6;
        let mut out = Vec::with_capacity(k * (j6 + 6));
        for r in 0..k {
            out.extend_from_slice(&local[r * j6..(r + 1) * j6]);
            out.extend_from_slice(&orient[r * 6..(r + 1) * 6]);
        }
        if !keep {
            saved.clear();
        }
        Ok((out, saved))
    }

    fn backward(&self, saved: &[Saved], grad: &[f32], k: usize, precision: Precision) -> Result<(Vec<f32>, Vec<f32>)> {
        let (j6, w) = (self.cfg.joints * 6, self.cfg.width);
        let (zl_n, zg_n) = (self.cfg.z_local, self.cfg.z_global);
        let mut d_local = Vec::with_capacity(k * j6);
        let mut d_orient = Vec::with_capacity(k * 6);
        for r in 0..k {
            d_local.extend_from_slice(&grad[r * (j6 + 6)..r * (j6 + 6) + j6]);
            d_orient.extend_from_slice(&grad[r * (j6 + 6) + j6..(r + 1) * (j6 + 6)]);
        }
        let (nl, ng) = (self.local.len(), self.global.len());
        // Each layer's Σ over rows of dA, in the stacked projections' order:
        // dz is then one product per stack.
        let (mut sums_l, mut sums_g) = (vec![0f32; nl * w], vec![0f32; ng * w]);
        let mut dg = self.global_out.back(&d_orient, k)?;
        for (i, l) in self.global.iter().enumerate().rev() {
            self.layer_bwd(l, &saved[nl + i], &mut dg, k);
            sums_g[i * w..(i + 1) * w].copy_from_slice(&column_sums(&dg, w));
            dg = l.wh.as_ref().expect("global layers read the trunk").back_with(&dg, k, precision)?;
        }
        let mut dh = self.local_out.back_with(&d_local, k, precision)?;
        for (a, b) in dh.iter_mut().zip(&dg) {
            *a += b;
        }
        for (i, l) in self.local.iter().enumerate().rev() {
            self.layer_bwd(l, &saved[i], &mut dh, k);
            sums_l[i * w..(i + 1) * w].copy_from_slice(&column_sums(&dh, w));
            if let Some(wh) = &l.wh {
                dh = wh.back_with(&dh, k, precision)?;
            }
        }
        let mut dzl = self.local_z.back_with(&sums_l, 1, precision)?;
        let dz = self.global_z.back_with(&sums_g, 1, precision)?;
        for (a, b) in dzl.iter_mut().zip(&dz[..zl_n]) {
            *a += b;
        }
        Ok((dzl, dz[zl_n..zl_n + zg_n].to_vec()))
    }
}

impl FastDecoder {
    /// Plain decoding (no gradient) of one code at normalised times:
    /// (K·J·6 local 6D, K·6 orientation 6D), in f32.
    pub fn decode(&self, t: &[f32], z_l: &[f32], z_g: &[f32]) -> Result<(Vec<f32>, Vec<f32>)> {
        self.infer(t, z_l, z_g, Precision::Exact)
    }

    /// [`FastDecoder::decode`] at the given precision.
    pub fn decode_with(&self, t: &[f32], z_l: &[f32], z_g: &[f32], precision: Precision) -> Result<(Vec<f32>, Vec<f32>)> {
        self.infer(t, z_l, z_g, precision)
    }
}

#[cfg(test)]
mod tests;

#[cfg(test)]
mod timing;
