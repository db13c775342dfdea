//! The in-between energy at the keys (λ_rot L_rot, λ_pos L_pos, λ_ori L_ori
//! of `super::inbetween_window`), forward and backward written out by hand
//! on host memory and exposed as one candle op on the decoder's output.
//! Through candle the same terms were ~150 small ops per iteration (6D to
//! matrices, forward kinematics a depth level at a time, geodesics, L1),
//! whose fixed cost was twice the decoder's arithmetic at 7 keys.
//! `reference_terms` is the plain candle version it is tested against.

use std::sync::Arc;

use candle_core::{CpuStorage, CustomOp1, Layout, Result, Shape, Tensor};
use glam::Vec3;

use crate::model::fk::Chain;
use crate::model::ops::SixdFrame;

/// Acos is clamped here, as `model::ops::safe_acos` does.
const ACOS_EDGE: f32 = 1.0 - 1e-6;

/// What the energy compares, per active key: targets and weights.
#[derive(Clone, Debug)]
pub struct KeyTargets {
    pub keys: usize,
    pub joints: usize,
    /// Parent of each joint (None at the top of the skeleton).
    pub parents: Vec<Option<usize>>,
    /// The joint forward kinematics starts from (placed at the origin).
    pub root: usize,
    /// Joints above the root: left at the origin, out of the energy.
    pub skip: Vec<bool>,
    /// Bone offsets, metres.
    pub offsets: Vec<Vec3>,
    /// (key, joint) target rotations, row-major 3×3.
    pub local: Vec<[f32; 9]>,
    /// (key, joint) target positions from forward kinematics, metres.
    pub pos: Vec<Vec3>,
    /// Per key target root orientation.
    pub orient: Vec<[f32; 9]>,
    /// (key, joint) weights of the rotation and position terms, and their sum.
    pub mask: Vec<f32>,
    pub msum: f32,
    /// Per key weight of the orientation term, and their sum (0: no term).
    pub ori_mask: Vec<f32>,
    pub osum: f32,
}

/// d|x|/dx, taken as 1 at 0 (as candle's abs).
fn sign(x: f32) -> f32 {
    if x >= 0.0 { 1.0 } else { -1.0 }
}

/// Geodesic angle between rotations and d(angle)/d(a) (= ∂/∂a of acos((Σ a∘b − 1)/2)).
fn geodesic(a: &[f32; 9], b: &[f32; 9]) -> (f32, f32) {
    let tr: f32 = a.iter().zip(b).map(|(x, y)| x * y).sum();
    let c = (tr - 1.0) * 0.5;
    if c.abs() >= ACOS_EDGE {
        return (c.clamp(-ACOS_EDGE, ACOS_EDGE).acos(), 0.0);
    }
    (c.acos(), -0.5 / (1.0 - c * c).sqrt())
}

impl KeyTargets {
    /// (terms [rot, pos, ori], gradient of Σ g_i·term_i at the decoder
    /// output) for decoder output `d` (keys × (J·6 + 6)), when `g` is given.
    fn eval(&self, d: &[f32], g: Option<[f32; 3]>) -> Result<([f32; 3], Vec<f32>)> {
        let nj = self.joints;
        let row = nj * 6 + 6;
        let offsets: Vec<f32> = self.offsets.iter().flat_map(|o| o.to_array()).collect();
        let chain = Chain::new(&self.parents, self.root, &self.skip, offsets)?;
        let mut terms = [0f64; 3];
        let mut grad = if g.is_some() { vec![0f32; d.len()] } else { Vec::new() };
        let (msum, osum) = (self.msum.max(1e-12), self.osum.max(1e-12));
        let mut frames = vec![None; nj];
        let mut world = vec![[0f32; 9]; nj];
        let mut pos = vec![[0f32; 3]; nj];
        let mut d_rot = vec![0f32; nj * 9];
        let mut d_pos = vec![[0f32; 3]; nj];
        for k in 0..self.keys {
            let dk = &d[k * row..(k + 1) * row];
            let mut mats = vec![[0f32; 9]; nj];
            for j in 0..nj {
                let f = SixdFrame::of(&dk[j * 6..j * 6 + 6]);
                mats[j] = f.mat();
                frames[j] = Some(f);
            }
            // Forward kinematics from the root at the origin (joints above
            // the root stay there, as their targets do).
            chain.forward(mats.as_flattened(), &mut world, &mut pos);
            d_rot.iter_mut().for_each(|v| *v = 0.0);
            d_pos.iter_mut().for_each(|v| *v = [0.0; 3]);
            for j in 0..nj {
                let w = self.mask[k * nj + j];
                if w == 0.0 {
                    continue;
                }
                let (angle, da) = geodesic(&mats[j], &self.local[k * nj + j]);
                terms[0] += (w * angle) as f64;
                let e = Vec3::from_array(pos[j]) - self.pos[k * nj + j];
                terms[1] += (w * (e.x.abs() + e.y.abs() + e.z.abs()) / 3.0) as f64;
                if let Some([gr, gp, _]) = g {
                    let s = gr * w * da / msum;
                    for (o, t) in d_rot[j * 9..j * 9 + 9].iter_mut().zip(&self.local[k * nj + j]) {
                        *o += s * t;
                    }
                    // (Joints above the root do not move: the backward ignores them.)
                    let sp = gp * w / (3.0 * msum);
                    d_pos[j] = [sign(e.x) * sp, sign(e.y) * sp, sign(e.z) * sp];
                }
            }
            let wo = self.ori_mask[k];
            let fo = SixdFrame::of(&dk[nj * 6..nj * 6 + 6]);
            let (angle, da) = geodesic(&fo.mat(), &self.orient[k]);
            if self.osum > 0.0 {
                terms[2] += (wo * angle) as f64;
            }
            let Some([_, _, go]) = g else { continue };
            chain.backward(mats.as_flattened(), &world, &mut d_pos, &mut d_rot);
            let gk = &mut grad[k * row..(k + 1) * row];
            for j in 0..nj {
                if let Some(f) = &frames[j] {
                    f.back(d_rot[j * 9..j * 9 + 9].try_into().expect("9 values"), &mut gk[j * 6..j * 6 + 6]);
                }
            }
            if self.osum > 0.0 && wo != 0.0 {
                let s = go * wo * da / osum;
                let dm: [f32; 9] = std::array::from_fn(|i| s * self.orient[k][i]);
                fo.back(&dm, &mut gk[nj * 6..nj * 6 + 6]);
            }
        }
        let out = [(terms[0] / msum as f64) as f32, (terms[1] / msum as f64) as f32, if self.osum > 0.0 { (terms[2] / osum as f64) as f32 } else { 0.0 }];
        Ok((out, grad))
    }
}

struct KeyEnergyOp {
    targets: Arc<KeyTargets>,
}

impl CustomOp1 for KeyEnergyOp {
    fn name(&self) -> &'static str {
        "nemf-key-energy"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        let d = crate::model::ops::contiguous_f32(s, l, "key energy")?;
        if d.len() != self.targets.keys * (self.targets.joints * 6 + 6) {
            candle_core::bail!("key energy: {} values for {} keys of {} joints", d.len(), self.targets.keys, self.targets.joints);
        }
        Ok((CpuStorage::F32(self.targets.eval(d, None)?.0.to_vec()), Shape::from(3)))
    }

    fn bwd(&self, arg: &Tensor, _res: &Tensor, grad: &Tensor) -> Result<Option<Tensor>> {
        let d: Vec<f32> = arg.flatten_all()?.to_vec1()?;
        let g: Vec<f32> = grad.to_vec1()?;
        let (_, dd) = self.targets.eval(&d, Some([g[0], g[1], g[2]]))?;
        Ok(Some(Tensor::from_vec(dd, arg.shape(), arg.device())?))
    }
}

/// [L_rot, L_pos, L_ori] (3,) of the decoder output `out` (keys, J·6 + 6),
/// differentiable in `out`. L_ori is 0 when no key constrains the orientation.
pub fn terms(targets: &Arc<KeyTargets>, out: &Tensor) -> Result<Tensor> {
    out.contiguous()?.apply_op1(KeyEnergyOp { targets: targets.clone() })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::fk::fk;
    use crate::model::ops::{geodesic as geo, sixd_to_mat};
    use candle_core::{D, Device, Var};

    /// The plain candle energy the hand-written one replaces.
    #[allow(clippy::too_many_arguments)]
    fn reference_terms(
        out: &Tensor,
        nj: usize,
        offsets: &Tensor,
        parents: &[Option<usize>],
        root: usize,
        skip: &[bool],
        key_local: &Tensor,
        key_pos: &Tensor,
        key_orient: &Tensor,
        mask: &Tensor,
        msum: f64,
        ori: &Tensor,
        osum: f64,
    ) -> Result<[Tensor; 3]> {
        let k = out.dim(0)?;
        let local = out.narrow(1, 0, nj * 6)?.reshape((k, nj, 6))?;
        let orient = out.narrow(1, nj * 6, 6)?;
        let pr = sixd_to_mat(&local)?;
        let rot = (geo(&pr, key_local)? * mask)?.sum_all()?.affine(1.0 / msum, 0.0)?;
        let pp = fk(&pr, offsets, parents, root, skip)?;
        let pos = ((pp - key_pos)?.abs()?.sum(D::Minus1)?.affine(1.0 / 3.0, 0.0)? * mask)?.sum_all()?.affine(1.0 / msum, 0.0)?;
        let o = (geo(&sixd_to_mat(&orient)?, key_orient)? * ori)?.sum_all()?.affine(1.0 / osum, 0.0)?;
        Ok([rot, pos, o])
    }

    #[test]
    fn matches_the_candle_energy_values_and_gradients() {
        let dev = Device::Cpu;
        // Joint 0 sits above the root (joint 1), as joint_Root does on the training rig.
        let parents = vec![None, Some(0), Some(1), Some(2), Some(1), Some(4), Some(4)];
        let (nj, root, keys) = (parents.len(), 1, 4);
        let skip: Vec<bool> = (0..nj).map(|j| j == 0).collect();
        let mut s = 7u32;
        let mut rnd = || {
            s = s.wrapping_mul(1664525).wrapping_add(1013904223);
            (s >> 8) as f32 / (1 << 24) as f32 - 0.5
        };
        let offsets: Vec<Vec3> = (0..nj).map(|_| Vec3::new(rnd(), rnd(), rnd()) * 0.4).collect();
        let offsets_t = Tensor::from_vec(offsets.iter().flat_map(|v| v.to_array()).collect::<Vec<_>>(), (nj, 3), &dev).unwrap();
        let six = |n: usize, rnd: &mut dyn FnMut() -> f32| -> Tensor {
            let v: Vec<f32> = (0..n * 6).map(|i| if i % 6 == 0 || i % 6 == 4 { 1.0 + rnd() } else { rnd() }).collect();
            Tensor::from_vec(v, n * 6, &dev).unwrap()
        };
        let key_local = sixd_to_mat(&six(keys * nj, &mut rnd).reshape((keys, nj, 6)).unwrap()).unwrap();
        let key_orient = sixd_to_mat(&six(keys, &mut rnd).reshape((keys, 6)).unwrap()).unwrap();
        let key_pos = fk(&key_local, &offsets_t, &parents, root, &skip).unwrap();
        // Full keys, a partial key (two joints, one of them above the root) and weights below 1.
        let mut mask = vec![0f32; keys * nj];
        let mut ori = vec![0f32; keys];
        for k in 0..keys {
            for j in 0..nj {
                mask[k * nj + j] = match k {
                    1 => f32::from(j == 3 || j == 0),
                    2 => 0.4 * f32::from(!skip[j]),
                    _ => f32::from(!skip[j]),
                };
            }
            ori[k] = if k == 1 { 0.0 } else { 0.5 + k as f32 * 0.1 };
        }
        let msum = mask.iter().sum::<f32>();
        let osum = ori.iter().sum::<f32>();
        let rows = |t: &Tensor| -> Vec<[f32; 9]> {
            let v: Vec<f32> = t.flatten_all().unwrap().to_vec1().unwrap();
            v.chunks(9).map(|c| c.try_into().unwrap()).collect()
        };
        let kp: Vec<f32> = key_pos.flatten_all().unwrap().to_vec1().unwrap();
        let targets = Arc::new(KeyTargets {
            keys,
            joints: nj,
            parents: parents.clone(),
            root,
            skip: skip.clone(),
            offsets,
            local: rows(&key_local),
            pos: kp.chunks(3).map(|c| Vec3::new(c[0], c[1], c[2])).collect(),
            orient: rows(&key_orient),
            mask: mask.clone(),
            msum,
            ori_mask: ori.clone(),
            osum,
        });
        let mask_t = Tensor::from_vec(mask, (keys, nj), &dev).unwrap();
        let ori_t = Tensor::from_vec(ori, keys, &dev).unwrap();
        let out = Var::from_tensor(&six(keys * (nj + 1), &mut rnd).reshape((keys, nj * 6 + 6)).unwrap()).unwrap();
        let want = reference_terms(
            out.as_tensor(),
            nj,
            &offsets_t,
            &parents,
            root,
            &skip,
            &key_local,
            &key_pos,
            &key_orient,
            &mask_t,
            msum as f64,
            &ori_t,
            osum as f64,
        )
        .unwrap();
        let got = terms(&targets, out.as_tensor()).unwrap();
        let gv: Vec<f32> = got.to_vec1().unwrap();
        let wv: Vec<f32> = want.iter().map(|t| t.to_scalar::<f32>().unwrap()).collect();
        for (a, b) in gv.iter().zip(&wv) {
            assert!((a - b).abs() < 1e-4 * b.abs().max(1.0), "terms {gv:?} vs {wv:?}");
        }
        let weights = [1.3, 0.7, 0.4];
        let total_ref = ((want[0].affine(weights[0], 0.0).unwrap() + want[1].affine(weights[1], 0.0).unwrap()).unwrap()
            + want[2].affine(weights[2], 0.0).unwrap())
        .unwrap();
        let w = Tensor::from_vec(weights.iter().map(|&x| x as f32).collect::<Vec<_>>(), 3, &dev).unwrap();
        let total = (got * w).unwrap().sum_all().unwrap();
        let ga = total_ref.backward().unwrap().get(out.as_tensor()).unwrap().flatten_all().unwrap().to_vec1::<f32>().unwrap();
        let gb = total.backward().unwrap().get(out.as_tensor()).unwrap().flatten_all().unwrap().to_vec1::<f32>().unwrap();
        let scale = ga.iter().fold(0f32, |m, x| m.max(x.abs()));
        let d = ga.iter().zip(&gb).fold(0f32, |m, (a, b)| m.max((a - b).abs()));
        assert!(scale > 1e-2 && d < 1e-3 * scale, "gradients differ by {d} (scale {scale})");
    }
}
