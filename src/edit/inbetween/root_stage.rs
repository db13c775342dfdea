//! The second stage of a solve: the global motion predictor in the loop,
//! fitting the keyed root positions (L_trans).

use candle_core::{Device, Tensor};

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
