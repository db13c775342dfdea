//! Forward kinematics for the optimisations: one hand-written op
//! (`fk`, with its backward) over a parents-first chain (`Chain`, shared
//! with the in-between's key energy), and the plain candle version it is
//! tested against (`fk_levels`).

use candle_core::{CpuStorage, CustomOp1, DType, Layout, Result, Shape, Tensor};

use super::ops::{contiguous_f32, small_matmul};

/// Batched forward kinematics on rotation matrices.
///
/// `rot`: (N, J, 3, 3) local rotations; `offsets`: (J, 3) bone offsets (no
/// gradient); the root is placed at the origin and joints above it
/// (`skip`) are ignored (they stay at the origin). Returns positions (N, J, 3).
///
/// On f32 CPU tensors this is one op with its backward written out (a
/// joint at a time, parents first); through candle the same chain was ~80
/// small ops forward and as many backward per call, most of a
/// re-navigation step. [`fk_levels`] is the plain candle version.
pub fn fk(rot: &Tensor, offsets: &Tensor, parents: &[Option<usize>], root: usize, skip: &[bool]) -> Result<Tensor> {
    let nj = parents.len();
    if rot.dtype() != DType::F32 || !rot.device().is_cpu() || rot.rank() != 4 || rot.dim(1)? != nj || skip.len() != nj || root >= nj {
        return fk_levels(rot, offsets, parents, root, skip);
    }
    let off: Vec<f32> = offsets.to_dtype(DType::F32)?.flatten_all()?.to_vec1()?;
    if off.len() != nj * 3 {
        candle_core::bail!("fk: {} offsets for {nj} joints", off.len() / 3);
    }
    let chain = Chain::new(parents, root, skip, off)?;
    rot.contiguous()?.apply_op1(FkOp { chain: std::sync::Arc::new(chain) })
}

/// A skeleton below its root, parents before children: forward kinematics
/// of one frame and its backward, for the hand-written ops (this one and
/// the in-between's key energy).
pub(crate) struct Chain {
    /// (joint, parent) in an order where parents come first; the root has none.
    order: Vec<(usize, Option<usize>)>,
    offsets: Vec<f32>,
    joints: usize,
}

impl Chain {
    /// `offsets`: (J × 3) bone offsets, row-major.
    pub(crate) fn new(parents: &[Option<usize>], root: usize, skip: &[bool], offsets: Vec<f32>) -> Result<Self> {
        let nj = parents.len();
        let mut depth = vec![usize::MAX; nj];
        depth[root] = 0;
        // Parents may come after their children in joint order: settle depths by passes.
        for _ in 0..nj {
            let mut changed = false;
            for j in 0..nj {
                if j == root || skip[j] || depth[j] != usize::MAX {
                    continue;
                }
                let Some(p) = parents[j] else { candle_core::bail!("fk: joint {j} below the root has no parent") };
                if depth[p] != usize::MAX {
                    depth[j] = depth[p] + 1;
                    changed = true;
                }
            }
            if !changed {
                break;
            }
        }
        if let Some(j) = (0..nj).find(|&j| !skip[j] && depth[j] == usize::MAX) {
            candle_core::bail!("fk: joint {j} is not below the root");
        }
        let mut js: Vec<usize> = (0..nj).filter(|&j| depth[j] != usize::MAX).collect();
        js.sort_by_key(|&j| depth[j]);
        let order = js.into_iter().map(|j| (j, if j == root { None } else { parents[j] })).collect();
        Ok(Chain { order, offsets, joints: nj })
    }

    /// World rotations and positions of one frame's local rotations (row-major 3×3 each).
    pub(crate) fn forward(&self, r: &[f32], world: &mut [[f32; 9]], pos: &mut [[f32; 3]]) {
        for p in pos.iter_mut() {
            *p = [0.0; 3];
        }
        for &(j, parent) in &self.order {
            let rj: &[f32; 9] = r[j * 9..j * 9 + 9].try_into().expect("9 values");
            match parent {
                None => world[j] = *rj,
                Some(p) => {
                    let (wp, pp) = (world[p], pos[p]);
                    let o = &self.offsets[j * 3..j * 3 + 3];
                    for a in 0..3 {
                        pos[j][a] = pp[a] + wp[a * 3] * o[0] + wp[a * 3 + 1] * o[1] + wp[a * 3 + 2] * o[2];
                    }
                    world[j] = mat3_mul(&wp, rj);
                }
            }
        }
    }
}

impl Chain {
    /// Back through [`Chain::forward`] of local rotations `r` (whose world
    /// rotations are `world`): adds d(positions)·∂positions/∂R to `dr`
    /// (J × 9). `dpos` is used up (it collects the parents' gradients).
    pub(crate) fn backward(&self, r: &[f32], world: &[[f32; 9]], dpos: &mut [[f32; 3]], dr: &mut [f32]) {
        let mut dw = vec![[0f32; 9]; self.joints];
        // Children before parents.
        for &(j, parent) in self.order.iter().rev() {
            let Some(p) = parent else {
                // W_root = R_root (its position is fixed at the origin).
                for (d, w) in dr[j * 9..j * 9 + 9].iter_mut().zip(&dw[j]) {
                    *d += w;
                }
                continue;
            };
            let rj: &[f32; 9] = r[j * 9..j * 9 + 9].try_into().expect("9 values");
            let o = &self.offsets[j * 3..j * 3 + 3];
            let (wp, dwj, dpj) = (world[p], dw[j], dpos[j]);
            // pos_j = pos_p + W_p·o_j; W_j = W_p·R_j.
            for a in 0..3 {
                dpos[p][a] += dpj[a];
                for c in 0..3 {
                    // dW_p += dpos_j ⊗ o_j + dW_j·R_jᵀ.
                    dw[p][a * 3 + c] += dpj[a] * o[c] + dwj[a * 3] * rj[c * 3] + dwj[a * 3 + 1] * rj[c * 3 + 1] + dwj[a * 3 + 2] * rj[c * 3 + 2];
                    // dR_j += W_pᵀ·dW_j.
                    dr[j * 9 + a * 3 + c] += wp[a] * dwj[c] + wp[3 + a] * dwj[3 + c] + wp[6 + a] * dwj[6 + c];
                }
            }
        }
    }
}

fn mat3_mul(a: &[f32; 9], b: &[f32; 9]) -> [f32; 9] {
    std::array::from_fn(|i| {
        let (r, c) = (i / 3, i % 3);
        a[r * 3] * b[c] + a[r * 3 + 1] * b[3 + c] + a[r * 3 + 2] * b[6 + c]
    })
}

struct FkOp {
    chain: std::sync::Arc<Chain>,
}

impl CustomOp1 for FkOp {
    fn name(&self) -> &'static str {
        "fk"
    }
    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        let v = contiguous_f32(s, l, "fk")?;
        let nj = self.chain.joints;
        let n = v.len() / (nj * 9);
        let mut out = vec![0f32; n * nj * 3];
        let mut world = vec![[0f32; 9]; nj];
        let mut pos = vec![[0f32; 3]; nj];
        for f in 0..n {
            self.chain.forward(&v[f * nj * 9..(f + 1) * nj * 9], &mut world, &mut pos);
            out[f * nj * 3..(f + 1) * nj * 3].copy_from_slice(pos.as_flattened());
        }
        Ok((CpuStorage::F32(out), Shape::from((n, nj, 3))))
    }
    fn bwd(&self, arg: &Tensor, _res: &Tensor, grad: &Tensor) -> Result<Option<Tensor>> {
        let r: Vec<f32> = arg.flatten_all()?.to_vec1()?;
        let g: Vec<f32> = grad.flatten_all()?.to_vec1()?;
        let nj = self.chain.joints;
        let n = r.len() / (nj * 9);
        let mut dr = vec![0f32; r.len()];
        let mut world = vec![[0f32; 9]; nj];
        let mut pos = vec![[0f32; 3]; nj];
        let mut dp = vec![[0f32; 3]; nj];
        for f in 0..n {
            let rf = &r[f * nj * 9..(f + 1) * nj * 9];
            self.chain.forward(rf, &mut world, &mut pos);
            for (j, d) in dp.iter_mut().enumerate() {
                d.copy_from_slice(&g[(f * nj + j) * 3..(f * nj + j) * 3 + 3]);
            }
            self.chain.backward(rf, &world, &mut dp, &mut dr[f * nj * 9..(f + 1) * nj * 9]);
        }
        Ok(Some(Tensor::from_vec(dr, arg.shape(), arg.device())?))
    }
}

/// [`fk`] in candle ops, a depth level at a time (all joints of one depth
/// in one batched product): the reference for the hand-written op, and the
/// path for other dtypes and devices.
pub fn fk_levels(rot: &Tensor, offsets: &Tensor, parents: &[Option<usize>], root: usize, skip: &[bool]) -> Result<Tensor> {
    let n = rot.dim(0)?;
    let nj = parents.len();
    let dev = rot.device();
    // Depth of every body joint below the root; levels of joint indices.
    let mut depth = vec![usize::MAX; nj];
    depth[root] = 0;
    for j in 0..nj {
        if j == root || skip[j] {
            continue;
        }
        let p = parents[j].expect("a joint below the root has a parent");
        depth[j] = depth[p] + 1;
    }
    let max_d = depth.iter().filter(|&&d| d != usize::MAX).max().copied().unwrap_or(0);
    let levels: Vec<Vec<usize>> = (0..=max_d).map(|d| (0..nj).filter(|&j| depth[j] == d).collect()).collect();
    let idx = |v: &[usize]| Tensor::from_vec(v.iter().map(|&i| i as u32).collect::<Vec<_>>(), v.len(), dev);
    let rot = &rot.contiguous()?;
    let mut world = rot.narrow(1, root, 1)?.contiguous()?;
    let mut pos = Tensor::zeros((n, 1, 3), rot.dtype(), dev)?;
    let mut parts = vec![pos.clone()];
    for l in 1..levels.len() {
        let prev = &levels[l - 1];
        let cur = &levels[l];
        let at_prev: Vec<usize> = cur.iter().map(|&j| prev.iter().position(|&q| Some(q) == parents[j]).expect("parent one level up")).collect();
        let pi = idx(&at_prev)?;
        let pr = world.index_select(&pi, 1)?;
        let pp = pos.index_select(&pi, 1)?;
        let ci = idx(cur)?;
        let local = rot.index_select(&ci, 1)?;
        let off = offsets.index_select(&ci, 0)?.reshape((1, cur.len(), 3, 1))?.broadcast_as((n, cur.len(), 3, 1))?.contiguous()?;
        pos = (pp + small_matmul(&pr, &off)?.squeeze(3)?)?;
        world = small_matmul(&pr, &local)?;
        parts.push(pos.clone());
    }
    // Back to joint order; skipped joints at the origin.
    let mut order: Vec<usize> = levels.concat();
    let skipped: Vec<usize> = (0..nj).filter(|&j| depth[j] == usize::MAX).collect();
    if !skipped.is_empty() {
        parts.push(Tensor::zeros((n, skipped.len(), 3), rot.dtype(), dev)?);
        order.extend(&skipped);
    }
    let stacked = Tensor::cat(&parts, 1)?;
    let mut inv = vec![0usize; nj];
    for (k, &j) in order.iter().enumerate() {
        inv[j] = k;
    }
    stacked.index_select(&idx(&inv)?, 1)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::ops::sixd_to_mat;
    use crate::motion::rotation::quat_to_6d;
    use candle_core::Device;
    use glam::{Quat, Vec3};

    #[test]
    fn fk_matches_glam_on_a_branching_skeleton() {
        use crate::motion::features::{FeatureConfig, local_positions};
        // 0 is above the root 1; 1 branches into two chains.
        let parents = [None, Some(0), Some(1), Some(2), Some(1), Some(4), Some(5)];
        let skel = crate::motion::Skeleton {
            joints: parents
                .iter()
                .enumerate()
                .map(|(i, p)| crate::motion::Joint { name: format!("j{i}"), parent: *p, offset: Vec3::new(i as f32, 2.0, -1.0), channels: vec![] })
                .collect(),
            end_sites: vec![],
        };
        let cfg = FeatureConfig { up: Vec3::Y, root: 1, forward: Vec3::Z };
        let qs: Vec<Quat> = (0..14).map(|i| Quat::from_euler(glam::EulerRot::ZXY, 0.3 * i as f32, -0.2 * i as f32, 0.1)).collect();
        let want = local_positions(&qs, 2, &skel, &cfg);
        let d: Vec<f32> = qs.iter().flat_map(|q| quat_to_6d(*q)).collect();
        let rot = sixd_to_mat(&Tensor::from_vec(d, (2, 7, 6), &Device::Cpu).unwrap()).unwrap();
        let off: Vec<f32> = skel.joints.iter().flat_map(|j| j.offset.to_array()).collect();
        let offsets = Tensor::from_vec(off, (7, 3), &Device::Cpu).unwrap();
        let skip = [true, false, false, false, false, false, false];
        let got: Vec<f32> = fk(&rot, &offsets, &parents, 1, &skip).unwrap().flatten_all().unwrap().to_vec1().unwrap();
        for (k, w) in want.iter().enumerate() {
            let g = Vec3::new(got[k * 3], got[k * 3 + 1], got[k * 3 + 2]);
            assert!((g - *w).length() < 1e-4, "joint {}: {g} vs {w}", k % 7);
        }
    }

    #[test]
    fn fk_op_matches_the_level_version_values_and_gradients() {
        // Branching (three chains from the root) and a joint above the root.
        let parents = [None, Some(0), Some(1), Some(2), Some(1), Some(4), Some(1), Some(6)];
        let skip = [true, false, false, false, false, false, false, false];
        let dev = Device::Cpu;
        let offsets = Tensor::randn(0f32, 1.0, (8, 3), &dev).unwrap();
        let six = Tensor::randn(0f32, 1.0, (5, 8, 6), &dev).unwrap();
        let rot = candle_core::Var::from_tensor(&sixd_to_mat(&six).unwrap()).unwrap();
        let w = Tensor::randn(0f32, 1.0, (5, 8, 3), &dev).unwrap();
        let a = fk_levels(rot.as_tensor(), &offsets, &parents, 1, &skip).unwrap();
        let b = fk(rot.as_tensor(), &offsets, &parents, 1, &skip).unwrap();
        let d = (&a - &b).unwrap().abs().unwrap().max_all().unwrap().to_scalar::<f32>().unwrap();
        assert!(d < 1e-5, "positions differ by {d}");
        let ga = (a * &w).unwrap().sum_all().unwrap().backward().unwrap();
        let gb = (b * &w).unwrap().sum_all().unwrap().backward().unwrap();
        let (x, y) = (ga.get(rot.as_tensor()).unwrap(), gb.get(rot.as_tensor()).unwrap());
        let d = (x - y).unwrap().abs().unwrap().max_all().unwrap().to_scalar::<f32>().unwrap();
        let s = x.abs().unwrap().max_all().unwrap().to_scalar::<f32>().unwrap();
        assert!(s > 0.1 && d < 1e-4 * s, "gradients differ by {d} (scale {s})");
    }

    #[test]
    fn fk_matches_glam_chain() {
        let parents = [None, Some(0), Some(1)];
        let offsets = Tensor::from_vec(vec![0f32, 0.0, 0.0, 0.0, 10.0, 0.0, 0.0, 5.0, 0.0], (3, 3), &Device::Cpu).unwrap();
        let qs = [Quat::from_rotation_x(0.3), Quat::from_rotation_z(1.0), Quat::IDENTITY];
        let d: Vec<f32> = qs.iter().flat_map(|q| quat_to_6d(*q)).collect();
        let rot = sixd_to_mat(&Tensor::from_vec(d, (1, 3, 6), &Device::Cpu).unwrap()).unwrap();
        let p = fk(&rot, &offsets, &parents, 0, &[false; 3]).unwrap();
        let v: Vec<f32> = p.flatten_all().unwrap().to_vec1().unwrap();
        let w1 = qs[0] * Vec3::new(0.0, 10.0, 0.0);
        let w2 = w1 + qs[0] * qs[1] * Vec3::new(0.0, 5.0, 0.0);
        assert!((Vec3::new(v[3], v[4], v[5]) - w1).length() < 1e-4);
        assert!((Vec3::new(v[6], v[7], v[8]) - w2).length() < 1e-4);
    }
}
