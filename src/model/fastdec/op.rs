//! The fast decoder as one candle op: the forward keeps its activations for
//! the backward that follows it in every optimisation step, and long decodes
//! run whole blocks of rows per core.

use std::sync::Arc;

use candle_core::{CpuStorage, CustomOp2, Layout, Result, Shape, Tensor};

use super::{FastDecoder, Precision, Saved};

struct DecodeOp {
    dec: Arc<FastDecoder>,
    t: Vec<f32>,
    /// The arithmetic of the products (forward and backward alike).
    precision: Precision,
    /// The forward's activations, for the backward that follows it in every
    /// optimisation step (candle calls them separately): (z_l, z_g, saved).
    saved: std::sync::Mutex<Option<SavedForward>>,
}

/// What a forward keeps for its backward: (z_l, z_g, the blocks of rows
/// and each block's per-layer activations).
type SavedForward = (Vec<f32>, Vec<f32>, Blocks);

type Blocks = Vec<(std::ops::Range<usize>, Vec<Saved>)>;

/// Blocks of rows decoded on their own cores. The rows of the decoder are
/// independent (LayerNorm is per row), so a long decode with gradients (a
/// root-stage or re-navigation step: 128 frames) runs whole blocks end to
/// end on each core — one hand-off per pass instead of one per product.
fn row_blocks(k: usize) -> Vec<std::ops::Range<usize>> {
    let threads = if k >= 64 { crate::parallel::threads() } else { 1 };
    let per = k.div_ceil(threads.max(1)).max(1);
    (0..k).step_by(per).map(|a| a..(a + per).min(k)).collect()
}

/// `solve(i)` for the blocks `todo` on their own cores: two on the join
/// helper (no thread spawned; a 128-frame optimisation step does this twice),
/// more through [`crate::parallel::run_pieces`].
fn on_cores<R: Send>(todo: &[usize], solve: crate::parallel::PieceSolve<R, ()>) -> Vec<(usize, R)> {
    match todo {
        [a, b] => {
            let (ra, rb) = crate::parallel::join_pieces(|| solve(*a, &mut |_| {}), || solve(*b, &mut |_| {}));
            vec![(*a, ra), (*b, rb)]
        }
        _ => crate::parallel::run_pieces(todo, &std::sync::atomic::AtomicBool::new(false), &mut |_| {}, solve),
    }
}

impl DecodeOp {
    fn forward(&self, zl: &[f32], zg: &[f32]) -> Result<(Vec<f32>, Blocks)> {
        let blocks = row_blocks(self.t.len());
        if blocks.len() == 1 {
            let (out, saved) = self.dec.forward(&self.t, zl, zg, true, self.precision)?;
            return Ok((out, vec![(0..self.t.len(), saved)]));
        }
        let todo: Vec<usize> = (0..blocks.len()).collect();
        let solve = |i: usize, _: &mut dyn FnMut(&())| self.dec.forward(&self.t[blocks[i].clone()], zl, zg, true, self.precision);
        let mut done = on_cores(&todo, &solve);
        done.sort_by_key(|d| d.0);
        let (mut out, mut saved) = (Vec::new(), Vec::new());
        for (i, r) in done {
            let (o, s) = r?;
            out.extend(o);
            saved.push((blocks[i].clone(), s));
        }
        Ok((out, saved))
    }

    /// The backward over the forward's own blocks of rows.
    fn backward(&self, saved: &Blocks, grad: &[f32]) -> Result<(Vec<f32>, Vec<f32>)> {
        let row = self.dec.cfg.joints * 6 + 6;
        if let [(b, s)] = saved.as_slice() {
            return self.dec.backward(s, &grad[b.start * row..b.end * row], b.len(), self.precision);
        }
        let todo: Vec<usize> = (0..saved.len()).collect();
        let solve = |i: usize, _: &mut dyn FnMut(&())| {
            let (b, s) = &saved[i];
            self.dec.backward(s, &grad[b.start * row..b.end * row], b.len(), self.precision)
        };
        let (mut dl, mut dg) = (vec![0f32; self.dec.cfg.z_local], vec![0f32; self.dec.cfg.z_global]);
        let done = on_cores(&todo, &solve);
        for (_, r) in done {
            let (a, b) = r?;
            dl.iter_mut().zip(a).for_each(|(x, y)| *x += y);
            dg.iter_mut().zip(b).for_each(|(x, y)| *x += y);
        }
        Ok((dl, dg))
    }
}

impl CustomOp2 for DecodeOp {
    fn name(&self) -> &'static str {
        "nemf-fast-decode"
    }
    fn cpu_fwd(&self, s1: &CpuStorage, l1: &Layout, s2: &CpuStorage, l2: &Layout) -> Result<(CpuStorage, Shape)> {
        let f32s = |s, l| crate::model::ops::contiguous_f32(s, l, "fast decoder").map(<[f32]>::to_vec);
        let (zl, zg) = (f32s(s1, l1)?, f32s(s2, l2)?);
        let (out, saved) = self.forward(&zl, &zg)?;
        *self.saved.lock().unwrap_or_else(|e| e.into_inner()) = Some((zl, zg, saved));
        let k = self.t.len();
        Ok((CpuStorage::F32(out), Shape::from((k, self.dec.cfg.joints * 6 + 6))))
    }
    fn bwd(&self, zl: &Tensor, zg: &Tensor, _res: &Tensor, grad: &Tensor) -> Result<(Option<Tensor>, Option<Tensor>)> {
        let zlv: Vec<f32> = zl.flatten_all()?.to_vec1()?;
        let zgv: Vec<f32> = zg.flatten_all()?.to_vec1()?;
        let cached = self.saved.lock().unwrap_or_else(|e| e.into_inner()).take();
        let saved = match cached {
            Some((a, b, saved)) if a == zlv && b == zgv => saved,
            _ => self.forward(&zlv, &zgv)?.1,
        };
        let g: Vec<f32> = grad.flatten_all()?.to_vec1()?;
        let (dl, dg) = self.backward(&saved, &g)?;
        Ok((Some(Tensor::from_vec(dl, zl.shape(), zl.device())?), Some(Tensor::from_vec(dg, zg.shape(), zg.device())?)))
    }
}

/// Decodes one clip's code at normalised times `t`: (local (K, J, 6), orient (K, 6)),
/// differentiable with respect to z_l (1, Z_l) and z_g (1, Z_g), with the
/// products in `precision` (forward and backward).
pub fn decode(dec: &Arc<FastDecoder>, t: &[f32], z_l: &Tensor, z_g: &Tensor, precision: Precision) -> Result<(Tensor, Tensor)> {
    let out = decode_rows(dec, t, z_l, z_g, precision)?;
    let (k, j6) = (t.len(), dec.cfg.joints * 6);
    let local = out.narrow(1, 0, j6)?.reshape((k, dec.cfg.joints, 6))?;
    let orient = out.narrow(1, j6, 6)?;
    Ok((local, orient))
}

/// The same as one (K, J·6 + 6) tensor: each row the local 6D rotations, then the orientation's.
pub fn decode_rows(dec: &Arc<FastDecoder>, t: &[f32], z_l: &Tensor, z_g: &Tensor, precision: Precision) -> Result<Tensor> {
    z_l.contiguous()?.apply_op2(&z_g.contiguous()?, DecodeOp { dec: dec.clone(), t: t.to_vec(), precision, saved: Default::default() })
}
