//! The global motion predictor's side of training: per-frame root velocity
//! and height from local motion (optionally the VAE's reconstruction of it),
//! with L_vel + L_trans + height on real frames only.

use candle_core::{Device, Tensor};
use candle_nn::VarMap;
use rand_chacha::ChaCha8Rng;

use super::checkpoints::{State, restore, starting_point};
use super::epoch::{self, Terms, Trainee, Validation};
use super::{TrainArgs, TrainError};
use crate::model::adam::Adam;
use crate::model::checkpoint::{GmpMeta, ValMetrics};
use crate::model::data::{self, Prepared};
use crate::model::gmp::{Gmp, GmpConfig};
use crate::model::init;
use crate::motion::features::{GLOBAL_FEATURES, Normalizer};

/// Global features (N·T·4) → normalised targets; heading cos/sin come from
/// the root orientation so the velocity can be integrated in the floor plane.
struct GmpData {
    x: Tensor,
    valid: Vec<usize>,
    len: usize,
    dx: usize,
    /// (N, T, 2) heading as (cos, sin) of the yaw about up.
    yaw: Tensor,
    /// Raw global features (N, T, 4) in metres.
    raw: Tensor,
}

fn gmp_data(
    w: &crate::motion::dataset::Windows,
    x_norm: &crate::motion::features::Normalizer,
    cm: f32,
    fcfg: &crate::motion::features::FeatureConfig,
) -> candle_core::Result<GmpData> {
    let n = w.count();
    let t = w.len;
    let dx = w.x_dim();
    let mut x = w.x.clone();
    x_norm.apply(&mut x);
    let m = cm / 100.0;
    let raw: Vec<f32> = w.global.iter().map(|v| v * m).collect();
    let mut yaw = Vec::with_capacity(n * t * 2);
    for r in w.root_orient.chunks_exact(6) {
        let q = crate::motion::rotation::sixd_to_quat(r);
        let h = fcfg.heading(q, glam::Quat::IDENTITY);
        // Heading frame +Z maps to world (sin a, 0, cos a) for a yaw a about Y.
        let f = h * glam::Vec3::Z;
        yaw.push(f.z);
        yaw.push(f.x);
    }
    let dev = Device::Cpu;
    Ok(GmpData {
        x: Tensor::from_vec(x, (n, t * dx), &dev)?,
        valid: w.valid.clone(),
        len: t,
        dx,
        yaw: Tensor::from_vec(yaw, (n, t, 2), &dev)?,
        raw: Tensor::from_vec(raw, (n, t, GLOBAL_FEATURES), &dev)?,
    })
}

/// Integrates heading-frame velocities (B, T, 3) in metres/s into floor
/// positions (B, T, 2) by forward Euler, starting at the origin.
pub fn integrate(vel: &Tensor, yaw: &Tensor, dt: f64) -> candle_core::Result<Tensor> {
    let (c, s) = (yaw.narrow(2, 0, 1)?, yaw.narrow(2, 1, 1)?);
    let vx = vel.narrow(2, 0, 1)?;
    let vz = vel.narrow(2, 2, 1)?;
    // World x = cos·vx + sin·vz, world z = −sin·vx + cos·vz (rotation about Y).
    let wx = ((&c * &vx)? + (&s * &vz)?)?;
    let wz = ((&c * &vz)? - (&s * &vx)?)?;
    let w = Tensor::cat(&[wx, wz], 2)?;
    let steps = (w * dt)?.cumsum(1)?;
    // Position at t is the sum of steps before t.
    let (b, t, _) = steps.dims3()?;
    let zero = Tensor::zeros((b, 1, 2), steps.dtype(), steps.device())?;
    Tensor::cat(&[zero, steps.narrow(1, 0, t - 1)?], 1)
}

struct Predictor {
    model: Gmp,
    gcfg: GmpConfig,
    prep: Prepared,
    x_norm: Normalizer,
    g_norm: Normalizer,
    train: GmpData,
    val: GmpData,
    windows: usize,
    g_std: Tensor,
    g_mean: Tensor,
    m_per_unit: f64,
    dt: f64,
    fps: f32,
    /// [`super::TrainConfig::gmp_input_noise`].
    noise: f32,
}

impl Predictor {
    /// Window ids, local-motion input and real-frame mask of a batch.
    fn batch(&self, d: &GmpData, idx: &[usize]) -> candle_core::Result<(Tensor, Tensor, Tensor)> {
        let (b, t, dev) = (idx.len(), d.len, &Device::Cpu);
        let ids = Tensor::from_vec(idx.iter().map(|&i| i as u32).collect::<Vec<_>>(), b, dev)?;
        let x = d.x.index_select(&ids, 0)?.reshape((b, t, d.dx))?;
        let mask: Vec<f32> = idx.iter().flat_map(|&w| (0..t).map(move |f| if f < d.valid[w] { 1.0 } else { 0.0 })).collect();
        let mask = Tensor::from_vec(mask, (b, t, 1), dev)?;
        Ok((ids, x, mask))
    }

    /// The predictor's loss on a batch of `d`: (L_vel, L_trans, L_height),
    /// on real frames only.
    fn losses(&self, d: &GmpData, idx: &[usize], noise: Option<&mut ChaCha8Rng>) -> candle_core::Result<(Tensor, Tensor, Tensor)> {
        let (ids, x, mask) = self.batch(d, idx)?;
        let x = match noise {
            Some(rng) if self.noise > 0.0 => {
                use rand_distr::Distribution;
                let n: Vec<f32> = (0..x.elem_count()).map(|_| rand_distr::StandardNormal.sample(rng)).collect::<Vec<f32>>();
                let n = (Tensor::from_vec(n, x.shape(), x.device())? * self.noise as f64)?;
                (x + n)?
            }
            _ => x,
        };
        let pred = self.model.forward(&x)?.broadcast_mul(&self.g_std)?.broadcast_add(&self.g_mean)?;
        let pred = (pred * self.m_per_unit)?;
        let gt = d.raw.index_select(&ids, 0)?;
        let yaw = d.yaw.index_select(&ids, 0)?;
        let msum = mask.sum_all()?;
        let lv = (((pred.narrow(2, 0, 3)? - gt.narrow(2, 0, 3)?)?.abs()?.broadcast_mul(&mask)?.sum_all()? / 3.0)?.div(&msum))?;
        let pp = integrate(&pred.narrow(2, 0, 3)?, &yaw, self.dt)?;
        let gp = integrate(&gt.narrow(2, 0, 3)?, &yaw, self.dt)?;
        let lt = ((pp - gp)?.abs()?.broadcast_mul(&mask)?.sum_all()? / 2.0)?.div(&msum)?;
        let lh = (pred.narrow(2, 3, 1)? - gt.narrow(2, 3, 1)?)?.abs()?.broadcast_mul(&mask)?.sum_all()?.div(&msum)?;
        Ok((lv, lt, lh))
    }
}

impl Trainee for Predictor {
    const STEM: &'static str = "gmp";
    const LABEL: &'static str = "gmp epoch";
    const SEED_SALT: u64 = 7_000_003;
    const TERMS: &'static [&'static str] = &["train_loss", "vel", "trans", "height"];
    const VAL_COLUMNS: &'static [&'static str] = &["val_loss", "val_vel", "val_trans_m", "val_height_m"];
    type Meta = GmpMeta;

    fn windows(&self) -> usize {
        self.windows
    }

    fn loss(&self, idx: &[usize], _progress: f64, rng: &mut ChaCha8Rng) -> Result<(Tensor, Vec<f32>), TrainError> {
        let (lv, lt, lh) = self.losses(&self.train, idx, Some(rng))?;
        let total = ((&lv + &lt)? + &lh)?;
        let values = [&total, &lv, &lt, &lh].iter().map(|t| t.to_scalar::<f32>()).collect::<candle_core::Result<Vec<_>>>()?;
        Ok((total, values))
    }

    fn validate(&self, _epoch: usize, _train: &Terms) -> Result<Validation, TrainError> {
        // Means over windows (each batch weighted by its size).
        let (mut vel, mut trans, mut height, mut n) = (0f64, 0f64, 0f64, 0f64);
        for idx in (0..self.val.valid.len()).collect::<Vec<_>>().chunks(32) {
            let (lv, lt, lh) = self.losses(&self.val, idx, None)?;
            let w = idx.len() as f64;
            vel += lv.to_scalar::<f32>()? as f64 * w;
            trans += lt.to_scalar::<f32>()? as f64 * w;
            height += lh.to_scalar::<f32>()? as f64 * w;
            n += w;
        }
        let n = n.max(1.0);
        let (vel, trans, height) = (vel / n, trans / n, height / n);
        let loss = vel + trans + height;
        Ok(Validation {
            score: loss as f32,
            metrics: ValMetrics { loss: loss as f32, mpe_cm: (trans * 100.0) as f32, mre_deg: 0.0, moe_deg: 0.0 },
            columns: vec![loss, vel, trans, height],
            summary: format!("val vel {vel:.4} m/s, trans {trans:.4} m, height {height:.4} m"),
        })
    }

    fn meta(&self, epochs: usize, val: ValMetrics) -> GmpMeta {
        GmpMeta {
            config: self.gcfg.clone(),
            features: self.prep.features.clone(),
            x_norm: self.x_norm.clone(),
            g_norm: self.g_norm.clone(),
            skeleton: self.prep.skeleton.clone(),
            cm_per_unit: self.prep.cm_per_unit,
            fps: self.fps,
            epoch: epochs,
            val: Some(val),
            input_noise: self.noise,
        }
    }
}

pub fn train_gmp(args: TrainArgs) -> Result<(), TrainError> {
    let cfg = &args.config;
    let (resume_dir, init_meta) = starting_point::<GmpMeta>(&args, "gmp")?;
    let aug = data::Augment { reversed: cfg.gmp_reversed, mirrored: cfg.gmp_mirrored };
    let mut prep = data::prepare_with(&args.data, &cfg.window, init_meta.as_ref().map(|m| m.features.clone()), aug)?;
    let dx = prep.train.x_dim();
    let (x_norm, g_norm) = match &init_meta {
        Some(m) => (m.x_norm.clone(), m.g_norm.clone()),
        None => (
            data::fit_norm(&prep.train.x, &prep.train.valid, cfg.window.len, dx),
            data::fit_norm(&prep.train.global, &prep.train.valid, cfg.window.len, GLOBAL_FEATURES),
        ),
    };
    if let Some(p) = &cfg.gmp_decoded_from {
        let prior = crate::model::prior::Prior::load(p)?;
        eprintln!("reconstructing the windows through {} for the predictor's inputs", p.display());
        let w = &mut prep.train;
        let rec = prior.reconstructed_features(&w.x, &w.root_orient, w.count())?;
        if cfg.gmp_decoded_only {
            w.x = rec;
        } else {
            // Ground truth and reconstruction side by side: same targets twice.
            w.x.extend(rec);
            w.root_orient.extend(w.root_orient.clone());
            w.global.extend(w.global.clone());
            w.valid.extend(w.valid.clone());
            w.clip.extend(w.clip.clone());
        }
        let v = &mut prep.val;
        v.x = prior.reconstructed_features(&v.x, &v.root_orient, v.count())?;
    }
    let train = gmp_data(&prep.train, &x_norm, prep.cm_per_unit, &prep.features)?;
    let val = gmp_data(&prep.val, &x_norm, prep.cm_per_unit, &prep.features)?;
    let mut n_train = prep.train.count();
    if let Some(m) = cfg.max_windows {
        n_train = n_train.min(m);
    }
    let gcfg = match (&init_meta, &cfg.gmp) {
        (Some(m), _) => m.config.clone(),
        (None, Some(c)) => c.clone(),
        (None, None) => GmpConfig::cpu(prep.skeleton.len(), prep.skeleton.parents()),
    };
    let varmap = VarMap::new();
    let model = Gmp::load(init::seeded(&varmap, cfg.seed), &gcfg)?;
    let mut opt = Adam::new(init::named_vars(&varmap), cfg.lr, cfg.weight_decay)?;
    let mut state = State { epoch: 0, step: 0, best: None };
    restore(&args, &resume_dir, "gmp", &varmap, &mut opt, &mut state)?;
    let dev = Device::Cpu;
    let g_std = Tensor::from_vec(g_norm.std.clone(), (1, 1, GLOBAL_FEATURES), &dev)?;
    let g_mean = Tensor::from_vec(g_norm.mean.clone(), (1, 1, GLOBAL_FEATURES), &dev)?;
    eprintln!("training the global motion predictor on {n_train} windows; config {gcfg:?}");
    let m_per_unit = prep.cm_per_unit as f64 / 100.0;
    let fps = cfg.window.fps;
    let p = Predictor {
        model,
        gcfg,
        prep,
        x_norm,
        g_norm,
        train,
        val,
        windows: n_train,
        g_std,
        g_mean,
        m_per_unit,
        dt: 1.0 / fps as f64,
        fps,
        noise: cfg.gmp_input_noise,
    };
    epoch::run(&p, &args, &varmap, &mut opt, &mut state)
}
