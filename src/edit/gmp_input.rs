//! The global motion predictor's input — local-motion features X (T, J·15)
//! of decoded rotations — as one candle op with its backward written out.
//! The root stage of in-betweening and every re-navigation step build X
//! from the decoder's output at every frame; as candle ops (shifted copies,
//! column slices, 3×3 products and their backward passes) it was ~30 small
//! ops each way on tensors of 128 × 22 × 9. Same layout as
//! `motion::features::local_features`: per joint position, velocity
//! (forward difference), the first two rotation columns, and the angular
//! velocity by the small-angle vee map of R(t+1)R(t)ᵀ; normalised by the
//! predictor's statistics in the same pass (as two broadcast ops each way
//! they took as long as the rest of the op).

use std::sync::Arc;

use candle_core::{CpuStorage, CustomOp2, Layout, Result, Shape, Tensor};

use crate::motion::features::{JOINT_FEATURES, Normalizer};

#[derive(Clone, Copy)]
struct Scales {
    fps: f32,
    /// Positions are given in metres; X is in clip units.
    to_units: f32,
}

struct FeaturesOp {
    s: Scales,
    joints: usize,
    /// The predictor's per-column normalisation, (x − mean) / std.
    norm: Option<Arc<Normalizer>>,
}

/// The frame after and before `f` that a difference at `f` reads: forward
/// differences, the last frame repeating the one before it.
fn pair(f: usize, t: usize) -> (usize, usize) {
    if f + 1 < t { (f + 1, f) } else { (f, f - 1) }
}

impl CustomOp2 for FeaturesOp {
    fn name(&self) -> &'static str {
        "predictor-input"
    }

    fn cpu_fwd(&self, s1: &CpuStorage, l1: &Layout, s2: &CpuStorage, l2: &Layout) -> Result<(CpuStorage, Shape)> {
        let f = |s, l| crate::model::ops::contiguous_f32(s, l, "predictor input");
        let (pos, rot) = (f(s1, l1)?, f(s2, l2)?);
        let nj = self.joints;
        let t = pos.len() / (nj * 3);
        if t < 2 || rot.len() != t * nj * 9 {
            candle_core::bail!("predictor input: {t} frames of positions, {} rotations", rot.len() / 9);
        }
        let Scales { fps, to_units } = self.s;
        let mut x = vec![0f32; t * nj * JOINT_FEATURES];
        for f in 0..t {
            let (n, p) = pair(f, t);
            for j in 0..nj {
                let o = &mut x[(f * nj + j) * JOINT_FEATURES..(f * nj + j + 1) * JOINT_FEATURES];
                let at = |g: usize, c: usize| pos[(g * nj + j) * 3 + c];
                for c in 0..3 {
                    o[c] = at(f, c) * to_units;
                    o[3 + c] = (at(n, c) - at(p, c)) * to_units * fps;
                }
                let r = &rot[(f * nj + j) * 9..(f * nj + j) * 9 + 9];
                for c in 0..3 {
                    o[6 + c] = r[c * 3];
                    o[9 + c] = r[c * 3 + 1];
                }
                let (a, b) = (&rot[(n * nj + j) * 9..(n * nj + j) * 9 + 9], &rot[(p * nj + j) * 9..(p * nj + j) * 9 + 9]);
                // rel = A·Bᵀ: rel[r][c] = Σ_k A[r][k]·B[c][k].
                let rel = |r: usize, c: usize| a[r * 3] * b[c * 3] + a[r * 3 + 1] * b[c * 3 + 1] + a[r * 3 + 2] * b[c * 3 + 2];
                let h = 0.5 * fps;
                o[12] = (rel(2, 1) - rel(1, 2)) * h;
                o[13] = (rel(0, 2) - rel(2, 0)) * h;
                o[14] = (rel(1, 0) - rel(0, 1)) * h;
            }
        }
        if let Some(n) = &self.norm {
            for row in x.chunks_exact_mut(nj * JOINT_FEATURES) {
                for ((v, m), s) in row.iter_mut().zip(&n.mean).zip(&n.std) {
                    *v = (*v - m) / s;
                }
            }
        }
        Ok((CpuStorage::F32(x), Shape::from((t, nj * JOINT_FEATURES))))
    }

    fn bwd(&self, pos: &Tensor, rot: &Tensor, _res: &Tensor, grad: &Tensor) -> Result<(Option<Tensor>, Option<Tensor>)> {
        let rv: Vec<f32> = rot.flatten_all()?.to_vec1()?;
        let mut g: Vec<f32> = grad.flatten_all()?.to_vec1()?;
        let nj = self.joints;
        if let Some(n) = &self.norm {
            for row in g.chunks_exact_mut(nj * JOINT_FEATURES) {
                for (v, s) in row.iter_mut().zip(&n.std) {
                    *v /= s;
                }
            }
        }
        let t = rv.len() / (nj * 9);
        let Scales { fps, to_units } = self.s;
        let mut dpos = vec![0f32; t * nj * 3];
        let mut drot = vec![0f32; t * nj * 9];
        for f in 0..t {
            let (n, p) = pair(f, t);
            for j in 0..nj {
                let o = &g[(f * nj + j) * JOINT_FEATURES..(f * nj + j + 1) * JOINT_FEATURES];
                for c in 0..3 {
                    dpos[(f * nj + j) * 3 + c] += o[c] * to_units;
                    dpos[(n * nj + j) * 3 + c] += o[3 + c] * to_units * fps;
                    dpos[(p * nj + j) * 3 + c] -= o[3 + c] * to_units * fps;
                    drot[(f * nj + j) * 9 + c * 3] += o[6 + c];
                    drot[(f * nj + j) * 9 + c * 3 + 1] += o[9 + c];
                }
                // d rel from the vee map, then rel = A·Bᵀ: dA = d rel·B, dB = d relᵀ·A.
                let h = 0.5 * fps;
                let mut dr = [0f32; 9];
                dr[2 * 3 + 1] += o[12] * h;
                dr[3 + 2] -= o[12] * h;
                dr[2] += o[13] * h;
                dr[2 * 3] -= o[13] * h;
                dr[3] += o[14] * h;
                dr[1] -= o[14] * h;
                let (ia, ib) = ((n * nj + j) * 9, (p * nj + j) * 9);
                let a: [f32; 9] = std::array::from_fn(|i| rv[ia + i]);
                let b: [f32; 9] = std::array::from_fn(|i| rv[ib + i]);
                for r in 0..3 {
                    for k in 0..3 {
                        drot[ia + r * 3 + k] += dr[r * 3] * b[k] + dr[r * 3 + 1] * b[3 + k] + dr[r * 3 + 2] * b[6 + k];
                        drot[ib + r * 3 + k] += dr[r] * a[k] + dr[3 + r] * a[3 + k] + dr[6 + r] * a[6 + k];
                    }
                }
            }
        }
        Ok((Some(Tensor::from_vec(dpos, pos.shape(), pos.device())?), Some(Tensor::from_vec(drot, rot.shape(), rot.device())?)))
    }
}

/// X (T, J·15) in clip units from root-relative positions `pos_m` (T, J, 3,
/// metres) and local rotations `rot` (T, J, 3, 3), normalised by `norm`
/// where given (J·15 means and deviations); T ≥ 2.
pub fn features(pos_m: &Tensor, rot: &Tensor, fps: f64, to_units: f64, norm: Option<&Arc<Normalizer>>) -> Result<Tensor> {
    let joints = rot.dim(1)?;
    if let Some(n) = norm {
        let c = joints * JOINT_FEATURES;
        if n.mean.len() != c || n.std.len() != c {
            candle_core::bail!("predictor input: {c} columns, normalised by {} means and {} deviations", n.mean.len(), n.std.len());
        }
    }
    let op = FeaturesOp { s: Scales { fps: fps as f32, to_units: to_units as f32 }, joints, norm: norm.cloned() };
    pos_m.contiguous()?.apply_op2_arc(&rot.contiguous()?, Arc::new(Box::new(op)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{D, Device, Var};

    /// The same features as candle ops, which the op replaces.
    fn reference(pos_m: &Tensor, rot: &Tensor, fps: f64, to_units: f64) -> Result<Tensor> {
        let (t, j) = (rot.dim(0)?, rot.dim(1)?);
        let pos = (pos_m * to_units)?;
        let next = |x: &Tensor| -> Result<Tensor> { Tensor::cat(&[x.narrow(0, 1, t - 1)?, x.narrow(0, t - 1, 1)?], 0) };
        let prev = |x: &Tensor| -> Result<Tensor> { Tensor::cat(&[x.narrow(0, 0, t - 1)?, x.narrow(0, t - 2, 1)?], 0) };
        let vel = ((next(&pos)? - prev(&pos)?)? * fps)?;
        let col = |c: usize| rot.narrow(D::Minus1, c, 1).and_then(|x| x.squeeze(D::Minus1));
        let six = Tensor::cat(&[col(0)?, col(1)?], D::Minus1)?;
        let rel = next(rot)?.matmul(&prev(rot)?.transpose(2, 3)?.contiguous()?)?;
        let e = |r: usize, c: usize| rel.narrow(2, r, 1).and_then(|x| x.narrow(3, c, 1)).and_then(|x| x.squeeze(3));
        let w = (Tensor::cat(&[(e(2, 1)? - e(1, 2)?)?, (e(0, 2)? - e(2, 0)?)?, (e(1, 0)? - e(0, 1)?)?], D::Minus1)? * (0.5 * fps))?;
        Tensor::cat(&[pos, vel, six, w], D::Minus1)?.reshape((t, j * JOINT_FEATURES))
    }

    #[test]
    fn matches_the_candle_features_values_and_gradients() {
        let dev = Device::Cpu;
        let (t, j) = (9, 4);
        let c = j * JOINT_FEATURES;
        let pos = Var::from_tensor(&Tensor::randn(0f32, 1.0, (t, j, 3), &dev).unwrap()).unwrap();
        let six = Tensor::randn(0f32, 1.0, (t, j, 6), &dev).unwrap();
        let rot = Var::from_tensor(&crate::model::ops::sixd_to_mat(&six).unwrap()).unwrap();
        let w = Tensor::randn(0f32, 1.0, (t, c), &dev).unwrap();
        let norm = Arc::new(Normalizer { mean: (0..c).map(|i| (i as f32 * 0.37).sin() * 50.0).collect(), std: (0..c).map(|i| 0.2 + (i % 7) as f32).collect() });
        let (mean, std) = (Tensor::from_slice(&norm.mean, (1, c), &dev).unwrap(), Tensor::from_slice(&norm.std, (1, c), &dev).unwrap());
        for normalised in [false, true] {
            let mut a = reference(pos.as_tensor(), rot.as_tensor(), 30.0, 100.0).unwrap();
            if normalised {
                a = a.broadcast_sub(&mean).unwrap().broadcast_div(&std).unwrap();
            }
            let b = features(pos.as_tensor(), rot.as_tensor(), 30.0, 100.0, normalised.then_some(&norm)).unwrap();
            let scale = a.abs().unwrap().max_all().unwrap().to_scalar::<f32>().unwrap();
            let d = (&a - &b).unwrap().abs().unwrap().max_all().unwrap().to_scalar::<f32>().unwrap();
            assert!(d < 1e-5 * scale, "normalised {normalised}: features differ by {d} (scale {scale})");
            let ga = (a * &w).unwrap().sum_all().unwrap().backward().unwrap();
            let gb = (b * &w).unwrap().sum_all().unwrap().backward().unwrap();
            for v in [&pos, &rot] {
                let (x, y) = (ga.get(v.as_tensor()).unwrap(), gb.get(v.as_tensor()).unwrap());
                let s = x.abs().unwrap().max_all().unwrap().to_scalar::<f32>().unwrap();
                let d = (x - y).unwrap().abs().unwrap().max_all().unwrap().to_scalar::<f32>().unwrap();
                assert!(s > 1.0 && d < 1e-4 * s, "normalised {normalised}: gradients differ by {d} (scale {s})");
            }
        }
        // Statistics of another width: an error, not a panic.
        let short = Arc::new(Normalizer { mean: vec![0.0; c - 1], std: vec![1.0; c - 1] });
        assert!(features(pos.as_tensor(), rot.as_tensor(), 30.0, 100.0, Some(&short)).is_err());
    }
}
