//! Adam with L2 weight decay (PyTorch's `Adam(weight_decay=…)`, as the paper
//! used), written out so its moments can be checkpointed and resumed.
//!
//! The update runs as one fused loop over host slices, split across cores:
//! the same update as a chain of candle tensor ops cost ~140 ns per parameter
//! (a dozen full-size temporaries), more than the backward pass itself.

use std::collections::HashMap;

use candle_core::{Device, Result, Tensor, Var, backprop::GradStore};

pub struct Adam {
    pub vars: Vec<(String, Var)>,
    m: Vec<Vec<f32>>,
    v: Vec<Vec<f32>>,
    pub step: usize,
    pub lr: f64,
    pub beta1: f64,
    pub beta2: f64,
    pub eps: f64,
    pub weight_decay: f64,
}

impl Adam {
    pub fn new(mut vars: Vec<(String, Var)>, lr: f64, weight_decay: f64) -> Result<Self> {
        vars.sort_by(|a, b| a.0.cmp(&b.0));
        let m = vars.iter().map(|(_, v)| vec![0f32; v.elem_count()]).collect();
        let v = vars.iter().map(|(_, v)| vec![0f32; v.elem_count()]).collect();
        Ok(Adam { vars, m, v, step: 0, lr, beta1: 0.9, beta2: 0.999, eps: 1e-8, weight_decay })
    }

    pub fn apply(&mut self, grads: &GradStore) -> Result<()> {
        self.step += 1;
        let (b1, b2) = (self.beta1 as f32, self.beta2 as f32);
        let c1 = 1.0 - self.beta1.powi(self.step as i32);
        let c2 = 1.0 - self.beta2.powi(self.step as i32);
        // lr·m̂/(√v̂+ε) = (lr/c1)·m/(√v/√c2 + ε).
        let step_size = (self.lr / c1) as f32;
        let inv_sqrt_c2 = (1.0 / c2.sqrt()) as f32;
        let (eps, wd) = (self.eps as f32, self.weight_decay as f32);
        let threads = crate::parallel::threads();
        for (i, (_, var)) in self.vars.iter().enumerate() {
            let Some(g) = grads.get(var.as_tensor()) else { continue };
            let g: Vec<f32> = g.flatten_all()?.to_vec1()?;
            let mut p: Vec<f32> = var.as_tensor().flatten_all()?.to_vec1()?;
            let (m, v) = (&mut self.m[i], &mut self.v[i]);
            let update = |p: &mut [f32], g: &[f32], m: &mut [f32], v: &mut [f32]| {
                for k in 0..p.len() {
                    let gk = g[k] + wd * p[k];
                    m[k] = b1 * m[k] + (1.0 - b1) * gk;
                    v[k] = b2 * v[k] + (1.0 - b2) * gk * gk;
                    p[k] -= step_size * m[k] / (v[k].sqrt() * inv_sqrt_c2 + eps);
                }
            };
            if p.len() < 65_536 || threads < 2 {
                update(&mut p, &g, m, v);
            } else {
                let chunk = p.len().div_ceil(threads);
                std::thread::scope(|s| {
                    for (((pc, gc), mc), vc) in p.chunks_mut(chunk).zip(g.chunks(chunk)).zip(m.chunks_mut(chunk)).zip(v.chunks_mut(chunk)) {
                        s.spawn(move || update(pc, gc, mc, vc));
                    }
                });
            }
            var.set(&Tensor::from_vec(p, var.shape(), var.device())?)?;
        }
        Ok(())
    }

    /// Moments keyed `m.NAME` / `v.NAME`, for checkpoints.
    pub fn state(&self) -> HashMap<String, Tensor> {
        let mut h = HashMap::new();
        for (i, (n, var)) in self.vars.iter().enumerate() {
            for (key, data) in [("m", &self.m[i]), ("v", &self.v[i])] {
                if let Ok(t) = Tensor::from_vec(data.clone(), var.shape(), &Device::Cpu) {
                    h.insert(format!("{key}.{n}"), t);
                }
            }
        }
        h
    }

    /// Restores moments saved by [`Adam::state`]; missing or mis-shaped ones start at zero.
    pub fn load_state(&mut self, state: &HashMap<String, Tensor>, step: usize) -> Result<()> {
        for (i, (n, var)) in self.vars.iter().enumerate() {
            if let (Some(m), Some(v)) = (state.get(&format!("m.{n}")), state.get(&format!("v.{n}")))
                && m.shape() == var.shape()
                && v.shape() == var.shape()
            {
                self.m[i] = m.flatten_all()?.to_vec1()?;
                self.v[i] = v.flatten_all()?.to_vec1()?;
            }
        }
        self.step = step;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn minimises_a_quadratic() {
        let x = Var::new(&[3.0f32, -2.0], &Device::Cpu).unwrap();
        let mut opt = Adam::new(vec![("x".into(), x.clone())], 0.1, 0.0).unwrap();
        for _ in 0..300 {
            let l = x.as_tensor().sqr().unwrap().sum_all().unwrap();
            opt.apply(&l.backward().unwrap()).unwrap();
        }
        let v: Vec<f32> = x.as_tensor().to_vec1().unwrap();
        assert!(v.iter().all(|a| a.abs() < 0.05), "{v:?}");
        // The first step moves each coordinate by lr, whatever the gradient scale.
        let y = Var::new(&[100.0f32], &Device::Cpu).unwrap();
        let mut o = Adam::new(vec![("y".into(), y.clone())], 0.1, 0.0).unwrap();
        let l = (y.as_tensor() * 1000.0).unwrap().sum_all().unwrap();
        o.apply(&l.backward().unwrap()).unwrap();
        assert!((y.as_tensor().to_vec1::<f32>().unwrap()[0] - 99.9).abs() < 1e-3);
    }
}
