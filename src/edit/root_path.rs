//! The root path of a decoded clip, differentiable in the decoder outputs,
//! for the energies that need it inside the optimisation (re-navigation and
//! in-betweening's root stage): local motion → features → the global motion
//! predictor → velocities turned by the decoded heading and integrated.

use candle_core::{Device, Tensor};

use crate::model::loss::Kinematics;
use crate::model::ops::sixd_to_mat;
use crate::model::prior::Prior;

/// Why the root path cannot be set up for a prior.
#[derive(Debug, thiserror::Error)]
pub enum RootPathError {
    #[error("global motion predictor missing beside the model")]
    NoPredictor,
    #[error(transparent)]
    Candle(#[from] candle_core::Error),
}

/// The root path of a decoded clip, differentiable in the decoder outputs:
/// local-motion features → global motion predictor → velocities turned by the
/// decoded heading and integrated (forward Euler) from the origin.
pub struct RootPath<'a> {
    prior: &'a Prior,
    kin: Kinematics,
    x_norm: std::sync::Arc<crate::motion::features::Normalizer>,
    g_mean: Tensor,
    g_std: Tensor,
    skip_mask: Tensor,
    identity: Tensor,
    base: glam::Vec2,
    fwd: Tensor,
    /// Metres per clip unit.
    pub m: f64,
}

/// Local rotations (as matrices), their forward kinematics, facing (unit
/// floor vector) and root path.
pub struct Decoded {
    pub rot: Tensor,
    /// (T, J, 3) root-relative joint positions, metres.
    pub pos: Tensor,
    pub facing: Tensor,
    /// (T, 2) floor positions, metres.
    pub floor: Tensor,
    /// (T, 1) root height, metres.
    pub height: Tensor,
}

impl<'a> RootPath<'a> {
    pub fn new(prior: &'a Prior) -> Result<Self, RootPathError> {
        let Some((_, gm)) = &prior.gmp else { return Err(RootPathError::NoPredictor) };
        let dev = Device::Cpu;
        let nj = prior.meta.config.joints;
        let fcfg = &prior.meta.features;
        let kin = Kinematics::new(&prior.meta.skeleton, fcfg, prior.meta.cm_per_unit)?;
        let v = |x: &[f32], n: usize| Tensor::from_vec(x.to_vec(), (1, n), &dev);
        let fwd = fcfg.forward;
        Ok(RootPath {
            prior,
            x_norm: std::sync::Arc::new(gm.x_norm.clone()),
            g_mean: v(&gm.g_norm.mean, 4)?,
            g_std: v(&gm.g_norm.std, 4)?,
            skip_mask: Tensor::from_vec((0..nj).flat_map(|j| if kin.skip[j] { [0f32; 6] } else { [1f32; 6] }).collect::<Vec<_>>(), (1, nj, 6), &dev)?,
            identity: Tensor::from_vec(
                (0..nj).flat_map(|j| if kin.skip[j] { [1f32, 0., 0., 0., 1., 0.] } else { [0f32; 6] }).collect::<Vec<_>>(),
                (1, nj, 6),
                &dev,
            )?,
            base: glam::Vec2::new(fwd.x, fwd.z).normalize_or_zero(),
            fwd: Tensor::from_vec(vec![fwd.x, fwd.y, fwd.z], (1, 3, 1), &dev)?,
            m: (prior.meta.cm_per_unit / 100.0) as f64,
            kin,
        })
    }

    pub fn kin(&self) -> &Kinematics {
        &self.kin
    }

    /// Decodes `times` (frames at the model rate) and places the root.
    pub fn decode(&self, times: &[f32], zl: &Tensor, zg: &Tensor) -> candle_core::Result<Decoded> {
        let t = times.len();
        let nj = self.prior.meta.config.joints;
        let fps = self.prior.meta.fps as f64;
        let (gmp, _) = self.prior.gmp.as_ref().expect("checked in new");
        let (local, orient) = self.prior.decode_for_optimisation(times, zl, zg)?;
        let local = (local.broadcast_mul(&self.skip_mask)? + self.identity.broadcast_as((t, nj, 6))?)?;
        let rot = sixd_to_mat(&local)?;
        // Predictor input in clip units, as it was trained.
        let pos = self.kin.positions(&rot)?;
        let x = crate::edit::gmp_input::features(&pos, &rot, fps, 1.0 / self.m, Some(&self.x_norm))?;
        let x = x.unsqueeze(0)?;
        let g = match &self.prior.fast_gmp {
            Some(f) => crate::model::fastgmp::forward(f, &x, self.prior.precision)?,
            None => gmp.forward(&x)?,
        };
        let g = g.squeeze(0)?.broadcast_mul(&self.g_std)?.broadcast_add(&self.g_mean)?;
        let ro = sixd_to_mat(&orient)?;
        let f = crate::model::ops::small_matmul(&ro, &self.fwd.broadcast_as((t, 3, 1))?)?.squeeze(2)?;
        let (fx, fz) = (f.narrow(1, 0, 1)?, f.narrow(1, 2, 1)?);
        let norm = (fx.sqr()? + fz.sqr()?)?.affine(1.0, 1e-8)?.sqrt()?;
        let (ux, uz) = ((fx / &norm)?, (fz / &norm)?);
        // Yaw of the heading frame: the rotation taking the rest facing
        // (the forward axis on the floor) to the current facing.
        let (bx, bz) = (self.base.x as f64, self.base.y as f64);
        let c = ((&ux * bx)? + (&uz * bz)?)?;
        let s = ((&ux * bz)? - (&uz * bx)?)?;
        let (vx, vz) = (g.narrow(1, 0, 1)?, g.narrow(1, 2, 1)?);
        let wx = ((&c * &vx)? + (&s * &vz)?)?;
        let wz = ((&c * &vz)? - (&s * &vx)?)?;
        let steps = crate::model::ops::cumsum_rows(&(Tensor::cat(&[wx, wz], 1)? * (self.m / fps))?)?;
        let floor = Tensor::cat(&[Tensor::zeros((1, 2), candle_core::DType::F32, &Device::Cpu)?, steps.narrow(0, 0, t - 1)?], 0)?;
        let height = (g.narrow(1, 3, 1)? * self.m)?;
        Ok(Decoded { rot, pos, facing: Tensor::cat(&[ux, uz], 1)?, floor, height })
    }
}
