//! 6D rotations (two columns of the matrix) to matrices by Gram–Schmidt, as
//! one op with its gradient written out: the decoder's output is turned
//! into matrices at every optimisation step (128 frames × 22 joints in
//! re-navigation and the root stage), where the composition of candle ops
//! it replaces, kept here as its reference, cost a sixth of a step.

use candle_core::{CpuStorage, CustomOp1, D, DType, Layout, Result, Shape, Tensor};

use super::{contiguous_f32, cross};

/// 6D (…, 6) → rotation matrices (…, 3, 3) by Gram–Schmidt; columns x, y, z.
/// One op with its own gradient on the CPU in f32 (the composition of some
/// twenty candle ops, and twice as many in the backward pass, took a sixth
/// of a re-navigation step for 128 frames × 22 joints); the composition
/// otherwise.
pub fn sixd_to_mat(d: &Tensor) -> Result<Tensor> {
    if d.dtype() != DType::F32 || !d.device().is_cpu() || d.dims().last() != Some(&6) {
        return sixd_to_mat_composed(d);
    }
    d.contiguous()?.apply_op1(SixdToMat)
}

/// [`sixd_to_mat`] as candle ops: the reference of the fused op.
fn sixd_to_mat_composed(d: &Tensor) -> Result<Tensor> {
    let a = d.narrow(D::Minus1, 0, 3)?;
    let b = d.narrow(D::Minus1, 3, 3)?;
    let x = normalize(&a)?;
    let proj = (&x * (&x * &b)?.sum_keepdim(D::Minus1)?.broadcast_as(x.shape())?)?;
    let y = normalize(&(b - proj)?)?;
    let z = cross(&x, &y)?;
    // Stack as columns: m[..., r, c] = col_c[r].
    Tensor::stack(&[x, y, z], D::Minus1)
}

/// Gram–Schmidt of one 6D vector: the matrix (row-major, columns x, y, z)
/// and what its gradient needs. The fused [`sixd_to_mat`] and the
/// in-betweening's key energy both run on it.
#[derive(Clone, Copy)]
pub(crate) struct SixdFrame {
    x: glam::Vec3,
    y: glam::Vec3,
    /// |a| and |b − (x·b)x|, each with the composition's 1e-8 under the root.
    na: f32,
    nu: f32,
    /// x·b.
    p: f32,
    b: glam::Vec3,
}

impl SixdFrame {
    pub(crate) fn of(d: &[f32]) -> Self {
        let (a, b) = (glam::Vec3::new(d[0], d[1], d[2]), glam::Vec3::new(d[3], d[4], d[5]));
        let na = (a.length_squared() + 1e-8).sqrt();
        let x = a / na;
        let p = x.dot(b);
        let u = b - x * p;
        let nu = (u.length_squared() + 1e-8).sqrt();
        SixdFrame { x, y: u / nu, na, nu, p, b }
    }

    pub(crate) fn mat(&self) -> [f32; 9] {
        let z = self.x.cross(self.y);
        let (x, y) = (self.x, self.y);
        [x.x, y.x, z.x, x.y, y.y, z.y, x.z, y.z, z.z]
    }

    /// d(matrix) (row-major) → d(6D) in `out[..6]`.
    pub(crate) fn back(&self, dm: &[f32; 9], out: &mut [f32]) {
        let col = |c: usize| glam::Vec3::new(dm[c], dm[3 + c], dm[6 + c]);
        let (mut dx, mut dy, dz) = (col(0), col(1), col(2));
        // z = x × y.
        dx += self.y.cross(dz);
        dy += dz.cross(self.x);
        // y = u/|u|.
        let du = (dy - self.y * self.y.dot(dy)) / self.nu;
        // u = b − p x, p = x·b.
        let dp = -self.x.dot(du);
        dx += -du * self.p + self.b * dp;
        let db = du + self.x * dp;
        // x = a/|a|.
        let da = (dx - self.x * self.x.dot(dx)) / self.na;
        out[..3].copy_from_slice(&da.to_array());
        out[3..6].copy_from_slice(&db.to_array());
    }
}

/// The fused [`sixd_to_mat`].
struct SixdToMat;

impl CustomOp1 for SixdToMat {
    fn name(&self) -> &'static str {
        "sixd-to-mat"
    }
    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        let d = contiguous_f32(s, l, "6D to matrix")?;
        let mut out = Vec::with_capacity(d.len() / 6 * 9);
        for v in d.chunks_exact(6) {
            out.extend_from_slice(&SixdFrame::of(v).mat());
        }
        let mut dims = l.shape().dims().to_vec();
        dims.pop();
        dims.extend_from_slice(&[3, 3]);
        Ok((CpuStorage::F32(out), Shape::from(dims)))
    }
    fn bwd(&self, arg: &Tensor, _res: &Tensor, grad: &Tensor) -> Result<Option<Tensor>> {
        let d: Vec<f32> = arg.flatten_all()?.to_vec1()?;
        let g: Vec<f32> = grad.flatten_all()?.to_vec1()?;
        let mut out = vec![0f32; d.len()];
        // A window's joints (thousands of vectors) on both cores.
        let n = d.len() / 6;
        let threads = if n >= 1024 { crate::parallel::threads() } else { 1 };
        crate::parallel::for_row_blocks(&mut out, 6, threads, |block, v0| {
            for (o, i) in block.chunks_exact_mut(6).zip(v0..) {
                let dm: &[f32; 9] = g[i * 9..i * 9 + 9].try_into().expect("nine values a matrix");
                SixdFrame::of(&d[i * 6..i * 6 + 6]).back(dm, o);
            }
        });
        Ok(Some(Tensor::from_vec(out, arg.shape(), arg.device())?))
    }
}

fn normalize(v: &Tensor) -> Result<Tensor> {
    let n = (v.sqr()?.sum_keepdim(D::Minus1)? + 1e-8)?.sqrt()?;
    v.broadcast_div(&n)
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;

    #[test]
    fn fused_sixd_matches_the_composition_in_values_and_gradients() {
        let dev = Device::Cpu;
        let mut d: Vec<f32> = Tensor::randn(0f32, 1.0, (4, 7, 6), &dev).unwrap().flatten_all().unwrap().to_vec1().unwrap();
        // Edge cases: a zero first column, b along a, tiny and huge scales.
        d[..6].copy_from_slice(&[0.0, 0.0, 0.0, 0.3, -0.2, 0.9]);
        d[6..12].copy_from_slice(&[1.0, 2.0, -1.0, 2.0, 4.0, -2.0 + 1e-3]);
        d[12..18].copy_from_slice(&[1e-3, 2e-3, -5e-4, 3e-3, 0.0, 1e-3]);
        d[18..24].copy_from_slice(&[300.0, -20.0, 7.0, 1.0, 500.0, 2.0]);
        let wide = candle_core::Var::from_vec(d, (4, 7, 6), &dev).unwrap();
        // A strided view: the fused op takes any layout.
        let v = wide.as_tensor().transpose(0, 1).unwrap();
        let w = Tensor::randn(0f32, 1.0, (7, 4, 3, 3), &dev).unwrap();
        let (got, want) = (sixd_to_mat(&v).unwrap(), sixd_to_mat_composed(&v).unwrap());
        assert_eq!(got.dims(), &[7, 4, 3, 3]);
        let dv = (&got - &want).unwrap().abs().unwrap().max_all().unwrap().to_scalar::<f32>().unwrap();
        assert!(dv < 1e-5, "values differ by {dv}");
        let gg = (got * &w).unwrap().sum_all().unwrap().backward().unwrap();
        let gw = (want * &w).unwrap().sum_all().unwrap().backward().unwrap();
        let (a, b): (Vec<f32>, Vec<f32>) = (
            gg.get(wide.as_tensor()).unwrap().flatten_all().unwrap().to_vec1().unwrap(),
            gw.get(wide.as_tensor()).unwrap().flatten_all().unwrap().to_vec1().unwrap(),
        );
        for (i, (x, y)) in a.iter().zip(&b).enumerate() {
            // Relative to the gradient's own size (the tiny vector's is ~10³).
            assert!((x - y).abs() <= 1e-4 * (1.0 + y.abs()), "gradient {i}: {x} against {y}");
        }
        // A window's worth, whose gradient is split over the cores.
        let big = candle_core::Var::from_tensor(&Tensor::randn(0f32, 1.0, (64, 22, 6), &dev).unwrap()).unwrap();
        let wb = Tensor::randn(0f32, 1.0, (64, 22, 3, 3), &dev).unwrap();
        let gg = (sixd_to_mat(big.as_tensor()).unwrap() * &wb).unwrap().sum_all().unwrap().backward().unwrap();
        let gw = (sixd_to_mat_composed(big.as_tensor()).unwrap() * &wb).unwrap().sum_all().unwrap().backward().unwrap();
        let (x, y) = (gg.get(big.as_tensor()).unwrap(), gw.get(big.as_tensor()).unwrap());
        let d = ((x - y).unwrap().abs().unwrap() / (y.abs().unwrap() + 1.0).unwrap()).unwrap().max_all().unwrap().to_scalar::<f32>().unwrap();
        assert!(d < 1e-4, "a window's gradients differ by {d} (relative)");
        // Other dtypes take the composition (compared away from the edge
        // cases, where f32 and f64 round apart).
        let plain = wide.as_tensor().narrow(0, 1, 3).unwrap();
        let m64 = sixd_to_mat(&plain.to_dtype(DType::F64).unwrap()).unwrap();
        assert_eq!(m64.dtype(), DType::F64);
        let d = (m64.to_dtype(DType::F32).unwrap() - sixd_to_mat(&plain).unwrap()).unwrap().abs().unwrap().max_all().unwrap().to_scalar::<f32>().unwrap();
        assert!(d < 1e-5);
    }
}
