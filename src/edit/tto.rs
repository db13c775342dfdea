//! The one optimisation engine behind every task (paper §3.3, supplement
//! §2.2): Adam on (z_l, z_g) with lr 0.1, ×0.7 at iterations 200 and 400,
//! 600 iterations, an energy made of named weighted terms, warm start,
//! progress callbacks and a cancel flag checked every iteration.

use std::sync::atomic::{AtomicBool, Ordering};

use candle_core::{Result, Tensor, Var};

use crate::model::adam::Adam;

/// Weight of root-translation terms (supplement §2.2).
pub const LAMBDA_TRANS: f64 = 1.0;

#[derive(Clone, Debug)]
pub struct TtoConfig {
    pub iters: usize,
    pub lr: f64,
    pub decay: f64,
    pub milestones: Vec<usize>,
    /// Report progress every this many iterations (and at the first and last).
    pub report_every: usize,
}

impl Default for TtoConfig {
    fn default() -> Self {
        TtoConfig { iters: 600, lr: 0.1, decay: 0.7, milestones: vec![200, 400], report_every: 20 }
    }
}

/// Iterations of the polish that follows the learned key encoder's start.
/// Chosen on 24 windows of 40 training-split clips (`nemf eval inbetween
/// --data DIR --gaps 10,20 --max-windows 24 --iters N`): position error at
/// gaps 10 / 20 1.22 / 2.13 cm at 25, 1.26 / 2.14 at 50, 1.34 / 2.22 at 100
/// (FID 8.69 / 14.53, 8.72 / 15.01, 8.77 / 15.30): past a few dozen the
/// keys are fitted more closely and the frames between drift. But the
/// fewer iterations, the more of a far key the correction must add near it:
/// a right arm raised 60° at a key (`tests/no_pops.rs`, six validation
/// walks) reaches the key at up to 1.55× the larger of the clip's and
/// SLERP's peak hand speed with 50, 1.42× with 100.
pub const POLISH_ITERS: usize = 100;

impl TtoConfig {
    /// The short schedule after the key encoder's start: the codes are near
    /// the answer already, so a smaller step that halves twice mostly fits the keys.
    pub fn polish(iters: usize) -> Self {
        TtoConfig { iters, lr: 0.05, decay: 0.5, milestones: vec![iters / 2, iters * 3 / 4], report_every: 10 }
    }

    pub fn lr_at(&self, it: usize) -> f64 {
        self.lr * self.decay.powi(self.milestones.iter().filter(|&&m| it >= m).count() as i32)
    }
}

/// One weighted term of an energy.
pub struct Term {
    pub name: &'static str,
    pub weight: f64,
    pub value: Tensor,
}

/// Which part of a task's solve a report belongs to, so the user sees
/// "root path 20/100 (answer 2/3)" and one progress bar over all of it.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Stage {
    /// e.g. "main solve", "root path", "re-navigation"; empty: one unnamed stage.
    pub name: &'static str,
    /// Iterations of this stage.
    pub iters: usize,
    /// Which answer (0-based) of how many a task computes.
    pub answer: usize,
    pub answers: usize,
    /// Iterations of the whole task before this stage, and in all.
    pub done_before: usize,
    pub total: usize,
    /// The model window being solved, on spans longer than one.
    pub window: Option<WindowMark>,
    /// Iterations of the whole task done at this report, where parts of it
    /// run at once (the answers of an in-between); None: those before this
    /// stage plus this stage's.
    pub done_all: Option<usize>,
    /// The clip is being solved played backwards
    /// (`edit::inbetween::reverse`): a code decodes to the span reversed.
    pub reversed: bool,
}

/// One model window of a long span: which of how many, and the clip frames it covers.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct WindowMark {
    pub index: usize,
    pub count: usize,
    pub first: usize,
    pub last: usize,
}

impl Stage {
    /// Fraction of the whole task done at iteration `iter` of this stage.
    pub fn fraction(&self, iter: usize) -> f32 {
        let done = self.done_all.unwrap_or(self.done_before + iter.min(self.iters));
        if self.total == 0 { 0.0 } else { (done as f32 / self.total as f32).min(1.0) }
    }

    /// "main solve 340/600 (answer 2/3)".
    pub fn describe(&self, iter: usize) -> String {
        let mut s = format!("{} {iter}/{}", if self.name.is_empty() { "iteration" } else { self.name }, self.iters);
        if self.answers > 1 {
            s.push_str(&format!(" (answer {}/{})", self.answer + 1, self.answers));
        }
        if let Some(w) = self.window {
            s.push_str(&format!(", window {}/{} (frames {}–{})", w.index + 1, w.count, w.first, w.last));
        }
        s
    }
}

/// What the engine reports while it runs.
#[derive(Clone, Debug)]
pub struct Progress {
    pub iter: usize,
    pub loss: f32,
    pub terms: Vec<(&'static str, f32)>,
    pub z_l: Tensor,
    pub z_g: Tensor,
    /// Filled in by the task that runs the engine (the engine knows one stage).
    pub stage: Stage,
}

/// Forwards `on` with every report marked as `stage`.
pub fn in_stage<'a>(stage: Stage, on: &'a mut dyn FnMut(&Progress)) -> impl FnMut(&Progress) + 'a {
    move |p: &Progress| on(&Progress { stage, ..p.clone() })
}

#[derive(Debug)]
pub enum Outcome {
    Finished,
    Cancelled,
    /// The energy became NaN/inf at this iteration; the result is the last good z.
    NonFinite(usize),
}

impl Outcome {
    /// The iteration the energy stopped being finite at, if it did.
    pub fn non_finite_at(&self) -> Option<usize> {
        match self {
            Outcome::NonFinite(i) => Some(*i),
            _ => None,
        }
    }
}

pub struct TtoResult {
    pub z_l: Tensor,
    pub z_g: Tensor,
    pub loss: f32,
    pub iters: usize,
    pub outcome: Outcome,
    pub history: Vec<f32>,
}

fn finite(t: &Tensor) -> Result<bool> {
    Ok(t.flatten_all()?.to_vec1::<f32>()?.iter().all(|x| x.is_finite()))
}

/// The weighted sum of `energy`'s terms at (z_l, z_g), on the host.
pub fn value(energy: &dyn Fn(&Tensor, &Tensor) -> Result<Vec<Term>>, z_l: &Tensor, z_g: &Tensor) -> Result<f32> {
    let mut total = 0f32;
    for t in energy(z_l, z_g)? {
        total += (t.value.to_scalar::<f32>()? as f64 * t.weight) as f32;
    }
    Ok(total)
}

/// Minimises `energy(z_l, z_g)` from the warm start (z_l0, z_g0).
pub fn optimise(
    z_l0: &Tensor,
    z_g0: &Tensor,
    cfg: &TtoConfig,
    energy: &dyn Fn(&Tensor, &Tensor) -> Result<Vec<Term>>,
    cancel: &AtomicBool,
    on_progress: &mut dyn FnMut(&Progress),
) -> Result<TtoResult> {
    let zl = Var::from_tensor(&z_l0.detach())?;
    let zg = Var::from_tensor(&z_g0.detach())?;
    let mut opt = Adam::new(vec![("z_g".into(), zg.clone()), ("z_l".into(), zl.clone())], cfg.lr, 0.0)?;
    let (mut best_l, mut best_g) = (z_l0.detach(), z_g0.detach());
    let mut last = f32::INFINITY;
    let mut history = Vec::with_capacity(cfg.iters);
    for it in 0..cfg.iters {
        if cancel.load(Ordering::Relaxed) {
            return Ok(TtoResult { z_l: best_l, z_g: best_g, loss: last, iters: it, outcome: Outcome::Cancelled, history });
        }
        opt.lr = cfg.lr_at(it);
        let terms = energy(zl.as_tensor(), zg.as_tensor())?;
        let mut total = terms[0].value.affine(terms[0].weight, 0.0)?;
        for t in &terms[1..] {
            total = (total + t.value.affine(t.weight, 0.0)?)?;
        }
        let loss = total.to_scalar::<f32>()?;
        // A NaN code can decode to a finite energy (ReLU's max(0, NaN) is
        // 0), so the code itself is checked too.
        if !loss.is_finite() || !finite(zl.as_tensor())? || !finite(zg.as_tensor())? {
            return Ok(TtoResult { z_l: best_l, z_g: best_g, loss: last, iters: it, outcome: Outcome::NonFinite(it), history });
        }
        // The z that produced this (finite) energy is the last good one.
        best_l = zl.as_tensor().detach().copy()?;
        best_g = zg.as_tensor().detach().copy()?;
        last = loss;
        history.push(loss);
        if it % cfg.report_every.max(1) == 0 || it + 1 == cfg.iters {
            let named = terms.iter().map(|t| Ok((t.name, t.value.to_scalar::<f32>()?))).collect::<Result<Vec<_>>>()?;
            let stage = Stage { iters: cfg.iters, answers: 1, total: cfg.iters, ..Stage::default() };
            on_progress(&Progress { iter: it, loss, terms: named, z_l: best_l.clone(), z_g: best_g.clone(), stage });
        }
        opt.apply(&total.backward()?)?;
    }
    // Score the final step too.
    let total = value(energy, zl.as_tensor(), zg.as_tensor())?;
    if total.is_finite() && total <= last && finite(zl.as_tensor())? && finite(zg.as_tensor())? {
        best_l = zl.as_tensor().detach().copy()?;
        best_g = zg.as_tensor().detach().copy()?;
        last = total;
    }
    Ok(TtoResult { z_l: best_l, z_g: best_g, loss: last, iters: cfg.iters, outcome: Outcome::Finished, history })
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;

    fn quad(zl: &Tensor, zg: &Tensor) -> Result<Vec<Term>> {
        let t = Tensor::new(&[[1.0f32, -2.0]], &Device::Cpu)?;
        Ok(vec![Term { name: "l", weight: 1.0, value: (zl - &t)?.sqr()?.sum_all()? }, Term { name: "g", weight: 0.5, value: zg.sqr()?.sum_all()? }])
    }

    #[test]
    fn converges_reports_and_cancels() {
        let z0 = Tensor::zeros((1, 2), candle_core::DType::F32, &Device::Cpu).unwrap();
        let g0 = Tensor::ones((1, 3), candle_core::DType::F32, &Device::Cpu).unwrap();
        let mut reports = vec![];
        let cancel = AtomicBool::new(false);
        let r = optimise(&z0, &g0, &TtoConfig::default(), &quad, &cancel, &mut |p| reports.push(p.iter)).unwrap();
        assert!(matches!(r.outcome, Outcome::Finished));
        assert!(r.loss < 1e-3, "{}", r.loss);
        assert_eq!(reports.first(), Some(&0));
        assert_eq!(reports.last(), Some(&599));
        assert_eq!(reports.len(), 31);
        let zl: Vec<f32> = r.z_l.flatten_all().unwrap().to_vec1().unwrap();
        assert!((zl[0] - 1.0).abs() < 0.03 && (zl[1] + 2.0).abs() < 0.03, "{zl:?}");
        let cfg = TtoConfig::default();
        assert!((cfg.lr_at(0) - 0.1).abs() < 1e-12 && (cfg.lr_at(200) - 0.07).abs() < 1e-12 && (cfg.lr_at(599) - 0.049).abs() < 1e-12);
        // A set cancel flag stops before the first step.
        cancel.store(true, Ordering::Relaxed);
        let r = optimise(&z0, &g0, &cfg, &quad, &cancel, &mut |_| {}).unwrap();
        assert!(matches!(r.outcome, Outcome::Cancelled) && r.iters == 0);
    }

    #[test]
    fn nan_stops_with_last_good_code() {
        let z0 = Tensor::zeros((1, 2), candle_core::DType::F32, &Device::Cpu).unwrap();
        let bad = |zl: &Tensor, _: &Tensor| -> Result<Vec<Term>> {
            // Finite until z_l[0] passes 0.25, then NaN.
            let v: f32 = zl.flatten_all()?.to_vec1::<f32>()?[0];
            let e = (zl - 1.0)?.sqr()?.sum_all()?;
            let e = if v > 0.25 { (e * f64::NAN)? } else { e };
            Ok(vec![Term { name: "e", weight: 1.0, value: e }])
        };
        let r = optimise(&z0, &z0, &TtoConfig::default(), &bad, &AtomicBool::new(false), &mut |_| {}).unwrap();
        assert!(matches!(r.outcome, Outcome::NonFinite(_)));
        let v: Vec<f32> = r.z_l.flatten_all().unwrap().to_vec1().unwrap();
        assert!(v.iter().all(|x| x.is_finite() && *x <= 0.25 + 1e-6), "{v:?}");
    }
}
