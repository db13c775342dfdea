//! The VAE's side of training: batches of windows with random decoder time
//! samples, the reparameterised loss with cyclical KL weight, and validation
//! by decoding every frame with the posterior mean.

use candle_core::{D, Device, Tensor};
use candle_nn::VarMap;
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::checkpoints::{State, restore, starting_point};
use super::epoch::{self, Terms, Trainee, Validation};
use super::{TrainArgs, TrainConfig, TrainError};
use crate::model::adam::Adam;
use crate::model::checkpoint::{ModelMeta, ValMetrics};
use crate::model::data::{self, Prepared, Tensors};
use crate::model::init;
use crate::model::loss::{self, Kinematics};
use crate::model::nemf::{self, Config, Nemf};
use crate::model::ops::{geodesic, sixd_to_mat};
use crate::motion::features::{JOINT_FEATURES, Normalizer};

/// A batch: encoder inputs plus S decoder samples per window.
pub(super) struct Batch {
    pub x: Tensor,
    pub root: Tensor,
    pub t: Tensor,
    pub gt_local: Tensor,
    pub gt_orient: Tensor,
}

pub(super) fn make_batch(d: &Tensors, idx: &[usize], s: usize, rng: &mut ChaCha8Rng) -> candle_core::Result<Batch> {
    let (t, j) = (d.len, d.joints);
    let dx = j * JOINT_FEATURES;
    let b = idx.len();
    let ids = Tensor::from_vec(idx.iter().map(|&i| i as u32).collect::<Vec<_>>(), b, &Device::Cpu)?;
    let x = d.x.index_select(&ids, 0)?.reshape((b, t, dx))?;
    let root_rows = d.root.index_select(&ids, 0)?;
    let root = root_rows.reshape((b, t, 6))?;
    let mut flat = Vec::with_capacity(b * s);
    let mut times = Vec::with_capacity(b * s);
    for (k, &w) in idx.iter().enumerate() {
        let v = d.valid[w].max(1);
        for _ in 0..s {
            let f = rng.gen_range(0..v);
            flat.push((k * t + f) as u32);
            times.push(f as f32 / (t - 1) as f32);
        }
    }
    let flat = Tensor::from_vec(flat, b * s, &Device::Cpu)?;
    let gt_local = d.rot.index_select(&ids, 0)?.reshape((b * t, j * 6))?.index_select(&flat, 0)?.reshape((b * s, j, 6))?;
    let gt_orient = root_rows.reshape((b * t, 6))?.index_select(&flat, 0)?;
    let t = Tensor::from_vec(times, (b, s, 1), &Device::Cpu)?;
    Ok(Batch { x, root, t, gt_local, gt_orient })
}

fn noise(rng: &mut ChaCha8Rng, shape: (usize, usize)) -> candle_core::Result<Tensor> {
    let n = shape.0 * shape.1;
    // Box–Muller from the seeded generator.
    let v: Vec<f32> = (0..n)
        .map(|_| {
            let u1: f32 = rng.gen_range(1e-7..1.0);
            let u2: f32 = rng.r#gen();
            (-2.0 * u1.ln()).sqrt() * (std::f32::consts::TAU * u2).cos()
        })
        .collect();
    Tensor::from_vec(v, shape, &Device::Cpu)
}

/// Validation: encode with μ, decode every frame, average over real frames.
fn validate(model: &Nemf, kin: &Kinematics, d: &Tensors) -> candle_core::Result<ValMetrics> {
    let n = d.valid.len();
    let t = d.len;
    let j = d.joints;
    let (mut pos, mut rot, mut ori, mut loss, mut cnt) = (0f64, 0f64, 0f64, 0f64, 0f64);
    let times: Vec<f32> = (0..t).map(|f| f as f32 / (t - 1) as f32).collect();
    let body_below: Vec<u32> = kin.body_idx.iter().filter(|&&k| k != kin.root).map(|&k| k as u32).collect();
    let below = Tensor::from_vec(body_below.clone(), body_below.len(), &Device::Cpu)?;
    for chunk in (0..n).collect::<Vec<_>>().chunks(32) {
        let b = chunk.len();
        let ids = Tensor::from_vec(chunk.iter().map(|&i| i as u32).collect::<Vec<_>>(), b, &Device::Cpu)?;
        let x = d.x.index_select(&ids, 0)?.reshape((b, t, j * JOINT_FEATURES))?;
        let rr = d.root.index_select(&ids, 0)?;
        let root = rr.reshape((b, t, 6))?;
        let (ml, _, mg, _) = model.encode(&x, &root)?;
        let tt = Tensor::from_vec(times.repeat(b), (b, t, 1), &Device::Cpu)?;
        let out = model.decode(&tt, &ml, &mg)?;
        let pl = out.local.reshape((b * t, j, 6))?;
        let gl = d.rot.index_select(&ids, 0)?.reshape((b * t, j, 6))?;
        let (pr, gr) = (sixd_to_mat(&pl)?, sixd_to_mat(&gl)?);
        let pp = kin.positions(&pr)?.index_select(&kin.body, 1)?;
        let gp = kin.positions(&gr)?.index_select(&kin.body, 1)?;
        // Per-frame means, so padding can be masked out on the host.
        let e_pos: Vec<f32> = (pp - &gp)?.sqr()?.sum(D::Minus1)?.sqrt()?.mean(D::Minus1)?.to_vec1()?;
        let e_l1: Vec<f32> = {
            let pp2 = kin.positions(&pr)?.index_select(&kin.body, 1)?;
            (pp2 - &gp)?.abs()?.mean(D::Minus1)?.mean(D::Minus1)?.to_vec1()?
        };
        let e_rot: Vec<f32> = geodesic(&pr.index_select(&below, 1)?, &gr.index_select(&below, 1)?)?.mean(D::Minus1)?.to_vec1()?;
        let e_rot_all: Vec<f32> = geodesic(&pr.index_select(&kin.body, 1)?, &gr.index_select(&kin.body, 1)?)?.mean(D::Minus1)?.to_vec1()?;
        let po = sixd_to_mat(&out.orient.reshape((b * t, 6))?)?;
        let go = sixd_to_mat(&rr.reshape((b * t, 6))?)?;
        let e_ori: Vec<f32> = geodesic(&po, &go)?.to_vec1()?;
        for (k, &w) in chunk.iter().enumerate() {
            for f in 0..d.valid[w] {
                let i = k * t + f;
                pos += e_pos[i] as f64;
                rot += e_rot[i] as f64;
                ori += e_ori[i] as f64;
                loss += (e_rot_all[i] + e_ori[i] + 10.0 * e_l1[i]) as f64;
                cnt += 1.0;
            }
        }
    }
    let c = cnt.max(1.0);
    Ok(ValMetrics { loss: (loss / c) as f32, mpe_cm: (pos / c * 100.0) as f32, mre_deg: (rot / c).to_degrees() as f32, moe_deg: (ori / c).to_degrees() as f32 })
}

struct Vae<'a> {
    cfg: &'a TrainConfig,
    model: Nemf,
    mcfg: Config,
    kin: Kinematics,
    prep: Prepared,
    x_norm: Normalizer,
    train: Tensors,
    val: Tensors,
    windows: usize,
}

impl Trainee for Vae<'_> {
    const STEM: &'static str = "nemf";
    const LABEL: &'static str = "epoch";
    const SEED_SALT: u64 = 1_000_003;
    const TERMS: &'static [&'static str] = &["train_loss", "rot", "ori", "pos", "kl"];
    const VAL_COLUMNS: &'static [&'static str] = &["kl_weight", "val_loss", "val_mpe_cm", "val_mre_deg", "val_moe_deg"];
    type Meta = ModelMeta;

    fn windows(&self) -> usize {
        self.windows
    }

    fn loss(&self, idx: &[usize], progress: f64, rng: &mut ChaCha8Rng) -> Result<(Tensor, Vec<f32>), TrainError> {
        let kl_w = self.cfg.kl_weight(progress);
        let s = self.cfg.frames_per_window;
        let batch = make_batch(&self.train, idx, s, rng)?;
        let b = idx.len();
        let (ml, ll, mg, lg) = self.model.encode(&batch.x, &batch.root)?;
        let zl = (&ml + (ll.affine(0.5, 0.0)?.exp()? * noise(rng, (b, self.mcfg.z_local))?)?)?;
        let zg = (&mg + (lg.affine(0.5, 0.0)?.exp()? * noise(rng, (b, self.mcfg.z_global))?)?)?;
        let out = self.model.decode(&batch.t, &zl, &zg)?;
        let terms = loss::terms(
            &self.kin,
            &out.local.reshape((b * s, self.mcfg.joints, 6))?,
            &batch.gt_local,
            &out.orient.reshape((b * s, 6))?,
            &batch.gt_orient,
            None,
        )?;
        let klv = (nemf::kl(&ml, &ll)? + nemf::kl(&mg, &lg)?)?;
        let total = (terms.total()? + (&klv * kl_w)?)?;
        let values = [&total, &terms.rot, &terms.ori, &terms.pos, &klv].iter().map(|t| t.to_scalar::<f32>()).collect::<candle_core::Result<Vec<_>>>()?;
        Ok((total, values))
    }

    fn validate(&self, epoch: usize, train: &Terms) -> Result<Validation, TrainError> {
        let per_epoch = self.windows.div_ceil(self.cfg.batch).max(1);
        let kl_w = self.cfg.kl_weight(epoch as f64 + (per_epoch - 1) as f64 / per_epoch as f64);
        let (metrics, score) = if self.val.valid.is_empty() {
            // No validation clips (tiny data sets): rank checkpoints by training loss.
            let loss = train.mean("train_loss") as f32;
            (ValMetrics { loss, ..Default::default() }, loss)
        } else {
            let v = validate(&self.model, &self.kin, &self.val)?;
            (v, v.mpe_cm)
        };
        Ok(Validation {
            score,
            metrics,
            columns: vec![kl_w, metrics.loss as f64, metrics.mpe_cm as f64, metrics.mre_deg as f64, metrics.moe_deg as f64],
            summary: format!("val MPE {:.2} cm, MRE {:.2}°, MOE {:.2}°", metrics.mpe_cm, metrics.mre_deg, metrics.moe_deg),
        })
    }

    fn meta(&self, epochs: usize, val: ValMetrics) -> ModelMeta {
        ModelMeta {
            config: self.mcfg.clone(),
            features: self.prep.features.clone(),
            x_norm: self.x_norm.clone(),
            skeleton: self.prep.skeleton.clone(),
            cm_per_unit: self.prep.cm_per_unit,
            fps: self.cfg.window.fps,
            epoch: epochs,
            val: Some(val),
        }
    }

    fn progress(&self, terms: &Terms) -> String {
        format!("loss {:.4} pos {:.4}", terms.mean("train_loss"), terms.mean("pos"))
    }
}

pub fn train(args: TrainArgs) -> Result<(), TrainError> {
    let cfg = &args.config;
    let (resume_dir, init_meta) = starting_point::<ModelMeta>(&args, "nemf")?;
    let prep =
        data::prepare_with(&args.data, &cfg.window, init_meta.as_ref().map(|m| m.features.clone()), data::Augment { reversed: cfg.reversed, mirrored: false })?;
    let dx = prep.train.x_dim();
    let x_norm = match &init_meta {
        Some(m) => m.x_norm.clone(),
        None => data::fit_norm(&prep.train.x, &prep.train.valid, cfg.window.len, dx),
    };
    let mut train_t = data::to_tensors(&prep.train, &x_norm)?;
    let val_t = data::to_tensors(&prep.val, &x_norm)?;
    let mut n_train = prep.train.count();
    if let Some(m) = cfg.max_windows {
        n_train = n_train.min(m);
    }
    train_t.valid.truncate(n_train);
    let parents = prep.skeleton.parents();
    let mcfg = match (&init_meta, &cfg.model) {
        (Some(m), _) => m.config.clone(),
        (None, Some(c)) => c.clone(),
        (None, None) => cfg.preset.config(prep.skeleton.len(), parents),
    };
    let varmap = VarMap::new();
    let model = Nemf::load(init::seeded(&varmap, cfg.seed), &mcfg)?;
    let mut opt = Adam::new(init::named_vars(&varmap), cfg.lr, cfg.weight_decay)?;
    let mut state = State { epoch: 0, step: 0, best: None };
    restore(&args, &resume_dir, "nemf", &varmap, &mut opt, &mut state)?;
    let kin = Kinematics::new(&prep.skeleton, &prep.features, prep.cm_per_unit)?;
    eprintln!(
        "training on {} windows from {} clips, validating on {} windows from {} clips; config {:?}",
        n_train,
        prep.train_clips,
        prep.val.count(),
        prep.val_clips,
        mcfg
    );
    let vae = Vae { cfg, model, mcfg, kin, prep, x_norm, train: train_t, val: val_t, windows: n_train };
    epoch::run(&vae, &args, &varmap, &mut opt, &mut state)
}
