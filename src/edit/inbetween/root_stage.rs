//! The second stage of a solve: the global motion predictor in the loop,
//! fitting the keyed root positions (L_trans).

use candle_core::{Device, Tensor, Var};

use super::types::{InbetweenError, Key};
use crate::edit::tto::Term;
use crate::model::prior::Prior;
use crate::motion::features::Decomposed;

/// L_trans: the predictor's root path (floor and height) at the keyed frames
/// against the keyed root positions, metres.
pub(super) struct RootStage<'a> {
    path: crate::edit::root_path::RootPath<'a>,
    times: Vec<f32>,
    frames: Tensor,
    target_floor: Tensor,
    target_height: Tensor,
}

impl<'a> RootStage<'a> {
    pub(super) fn new(prior: &'a Prior, gt: &Decomposed, keys: &[Key], idx: &[usize], key_t: &[f32]) -> Result<Self, InbetweenError> {
        let path = crate::edit::root_path::RootPath::new(prior).map_err(|e| InbetweenError::RootStage(Box::new(e)))?;
        let rate = prior.meta.fps;
        let last = key_t.last().copied().unwrap_or(0.0);
        let n = (last * rate).round() as usize + 1;
        let times: Vec<f32> = (0..n).map(|f| prior.t_of(f as f32 / rate)).collect();
        let up = prior.meta.features.up;
        let (mut fr, mut fl, mut ht) = (vec![], vec![], vec![]);
        for (k, key) in keys.iter().enumerate() {
            if !key.root {
                continue;
            }
            fr.push(((key_t[k] * rate).round() as usize).min(n - 1) as u32);
            let p = gt.root_pos[idx[k]];
            let flat = p - up * up.dot(p);
            fl.extend_from_slice(&[(flat.x as f64 * path.m) as f32, (flat.z as f64 * path.m) as f32]);
            ht.push((up.dot(p) as f64 * path.m) as f32);
        }
        let dev = Device::Cpu;
        let k = fr.len();
        Ok(RootStage {
            times,
            frames: Tensor::from_vec(fr, k, &dev)?,
            target_floor: Tensor::from_vec(fl, (k, 2), &dev)?,
            target_height: Tensor::from_vec(ht, (k, 1), &dev)?,
            path,
        })
    }

    pub(super) fn term(&self, zl: &Tensor, zg: &Tensor) -> candle_core::Result<Term> {
        let d = self.path.decode(&self.times, zl, zg)?;
        let floor = (d.floor.index_select(&self.frames, 0)? - &self.target_floor)?.abs()?.mean_all()?;
        let height = (d.height.index_select(&self.frames, 0)? - &self.target_height)?.abs()?.mean_all()?;
        Ok(Term { name: "trans", weight: crate::edit::tto::LAMBDA_TRANS, value: (floor + height)? })
    }
}

/// L_trans to first order about the codes it was taken at: its value there
/// plus its gradient's inner product with the step from them. The gradient
/// needs the decoder and the predictor over every frame, forward and
/// backward; the linear term costs nothing to evaluate, so a root stage can
/// take its few short steps on one such gradient.
pub(super) struct LinearTrans {
    z_l: Tensor,
    z_g: Tensor,
    value: Tensor,
    g_l: Tensor,
    g_g: Tensor,
}

impl RootStage<'_> {
    /// [`LinearTrans`] at (z_l, z_g).
    pub(super) fn linearise(&self, zl: &Tensor, zg: &Tensor) -> candle_core::Result<LinearTrans> {
        let (vl, vg) = (Var::from_tensor(&zl.detach())?, Var::from_tensor(&zg.detach())?);
        let t = self.term(vl.as_tensor(), vg.as_tensor())?;
        let grads = t.value.backward()?;
        let grad = |v: &Var| match grads.get(v.as_tensor()) {
            Some(g) => Ok(g.detach()),
            None => v.as_tensor().zeros_like(),
        };
        Ok(LinearTrans { g_l: grad(&vl)?, g_g: grad(&vg)?, value: t.value.detach(), z_l: vl.as_tensor().detach(), z_g: vg.as_tensor().detach() })
    }
}

impl LinearTrans {
    pub(super) fn term(&self, zl: &Tensor, zg: &Tensor) -> candle_core::Result<Term> {
        let step = (((zl - &self.z_l)? * &self.g_l)?.sum_all()? + ((zg - &self.z_g)? * &self.g_g)?.sum_all()?)?;
        Ok(Term { name: "trans", weight: crate::edit::tto::LAMBDA_TRANS, value: (&self.value + step)? })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn total(t: &Term) -> f32 {
        t.value.to_scalar::<f32>().unwrap()
    }

    /// The linear term is L_trans's value and gradient at the codes it was
    /// taken at: exact there, and off by a second-order amount a small step away.
    #[test]
    fn linear_trans_is_first_order_exact() {
        let mut prior = Prior::load_default().expect("shipped model");
        // f32 products, so a small step's change is not lost in rounding.
        prior.precision = crate::model::fastdec::Precision::Exact;
        let clip = crate::edit::sample::sample(&prior, 61, prior.meta.fps, 3).unwrap();
        let mut gt = Decomposed::from_motion(&clip, &prior.meta.features);
        gt.canonicalize(prior.meta.features.up);
        let keys = [Key::full(0), Key::full(30), Key::full(60)];
        let idx = [0, 30, 60];
        let key_t: Vec<f32> = idx.iter().map(|&i| i as f32 / clip.fps).collect();
        let stage = RootStage::new(&prior, &gt, &keys, &idx, &key_t).unwrap();
        let (zl, zg) = crate::edit::sample::random_codes(&prior, 1, 9).unwrap();
        let lin = stage.linearise(&zl, &zg).unwrap();
        let at0 = total(&stage.term(&zl, &zg).unwrap());
        assert!((total(&lin.term(&zl, &zg).unwrap()) - at0).abs() <= 1e-6 * at0.abs().max(1.0));
        // A step along the gradient: the linear term predicts the change.
        let step = |s: f64| {
            let (l, g) = ((&zl - lin.g_l.affine(s, 0.0).unwrap()).unwrap(), (&zg - lin.g_g.affine(s, 0.0).unwrap()).unwrap());
            (total(&stage.term(&l, &g).unwrap()), total(&lin.term(&l, &g).unwrap()))
        };
        let g2: f32 = [&lin.g_l, &lin.g_g].iter().map(|g| g.sqr().unwrap().sum_all().unwrap().to_scalar::<f32>().unwrap()).sum();
        assert!(g2 > 0.0, "no gradient through the predictor");
        let s = 1e-2 / g2.sqrt() as f64;
        let (exact, linear) = step(s);
        let change = at0 - exact;
        assert!(change > 0.0, "a step down the gradient lowers L_trans: {at0} → {exact}");
        assert!((exact - linear).abs() < 0.1 * change, "exact {exact}, linear {linear}, change {change}");
    }
}
