//! Training loops for the VAE (`nemf train`) and the global motion predictor
//! (`nemf train-gmp`): CSV log, validation every epoch, atomic checkpoints
//! with optimiser moments, resumable after a kill, deterministic seeds.
//!
//! Checkpoints live in `OUT/epoch-NNNN/`; `OUT/latest` names the newest and is
//! replaced atomically only after the folder is complete, so a kill at any
//! moment leaves the previous checkpoint usable.

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context as _;
use candle_core::{Device, Tensor, D};
use candle_nn::VarMap;
use rand::{Rng, SeedableRng, seq::SliceRandom};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::adam::Adam;
use super::checkpoint::{self, GmpMeta, ModelMeta, ValMetrics};
use super::data::{self, Tensors};
use super::gmp::{Gmp, GmpConfig};
use super::init;
use super::loss::{self, Kinematics};
use super::nemf::{self, Config, Nemf};
use super::ops::{geodesic, sixd_to_mat};
use crate::motion::dataset::WindowConfig;
use crate::motion::features::{GLOBAL_FEATURES, JOINT_FEATURES};

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(default)]
pub struct TrainConfig {
    /// "cpu" (default) or "paper".
    pub preset: String,
    /// Overrides the preset entirely when given.
    pub model: Option<Config>,
    pub gmp: Option<GmpConfig>,
    pub epochs: usize,
    pub batch: usize,
    /// Decoder time samples per window and step (the decoder is continuous in t).
    pub frames_per_window: usize,
    pub lr: f64,
    pub weight_decay: f64,
    pub kl_min: f64,
    pub kl_max: f64,
    /// Cyclical KL annealing period; the weight ramps over its first half.
    pub kl_cycle_epochs: usize,
    pub seed: u64,
    pub window: WindowConfig,
    /// Use at most this many training windows (quick runs and tests).
    pub max_windows: Option<usize>,
    /// Global motion predictor only: also train (and validate) on the local
    /// motion this prior reconstructs, which is what the predictor sees at
    /// inference; trained on ground truth alone it drifted ~1 m per window.
    pub gmp_decoded_from: Option<PathBuf>,
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            preset: "cpu".into(),
            model: None,
            gmp: None,
            epochs: 1000,
            batch: 16,
            frames_per_window: 32,
            lr: 1e-4,
            weight_decay: 1e-4,
            kl_min: 1e-7,
            kl_max: 1e-5,
            kl_cycle_epochs: 50,
            seed: 1234,
            window: WindowConfig::default(),
            max_windows: None,
            gmp_decoded_from: None,
        }
    }
}

impl TrainConfig {
    pub fn load(path: Option<&Path>) -> anyhow::Result<Self> {
        match path {
            None => Ok(TrainConfig::default()),
            Some(p) => {
                let s = std::fs::read_to_string(p).with_context(|| format!("{}: cannot read", p.display()))?;
                serde_json::from_str(&s).with_context(|| format!("{}: invalid training config", p.display()))
            }
        }
    }

    fn kl_weight(&self, epoch_f: f64) -> f64 {
        let cycle = self.kl_cycle_epochs.max(1) as f64;
        let phase = (epoch_f % cycle) / (cycle * 0.5);
        self.kl_min + (self.kl_max - self.kl_min) * phase.min(1.0)
    }
}

pub struct TrainArgs {
    pub data: PathBuf,
    pub out: PathBuf,
    pub config: TrainConfig,
    pub resume: bool,
    /// Start from these weights (e.g. the shipped model) when not resuming.
    pub init: Option<PathBuf>,
    /// Stop after this many epochs in this run.
    pub run_epochs: Option<usize>,
}

#[derive(Serialize, Deserialize)]
struct State {
    epoch: usize,
    step: usize,
    best: Option<f32>,
}

fn latest(out: &Path) -> Option<PathBuf> {
    let name = std::fs::read_to_string(out.join("latest")).ok()?;
    let p = out.join(name.trim());
    p.is_dir().then_some(p)
}

/// Writes `OUT/epoch-N/` completely, then points `OUT/latest` at it and
/// removes older epoch folders.
fn commit_checkpoint(out: &Path, epoch: usize, write: impl FnOnce(&Path) -> anyhow::Result<()>) -> anyhow::Result<PathBuf> {
    let name = format!("epoch-{epoch:04}");
    let dir = out.join(&name);
    let tmp = out.join(format!(".{name}.tmp"));
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir_all(&tmp)?;
    write(&tmp)?;
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::rename(&tmp, &dir)?;
    crate::io::atomic_write(&out.join("latest"), name.as_bytes())?;
    for e in std::fs::read_dir(out)?.flatten() {
        let n = e.file_name().to_string_lossy().into_owned();
        if n.starts_with("epoch-") && n != name {
            let _ = std::fs::remove_dir_all(e.path());
        }
    }
    Ok(dir)
}

/// Where a run continues from: `OUT/latest` when resuming, and the
/// description of the weights it starts from (resumed or `--init`).
fn starting_point<M: for<'de> Deserialize<'de>>(args: &TrainArgs, stem: &str) -> anyhow::Result<(Option<PathBuf>, Option<M>)> {
    std::fs::create_dir_all(&args.out).with_context(|| format!("{}: cannot create", args.out.display()))?;
    let resume_dir = if args.resume { latest(&args.out) } else { None };
    let meta = match (&resume_dir, &args.init) {
        (Some(d), _) => Some(checkpoint::read_json(&d.join(format!("{stem}.json")))?),
        (None, Some(p)) => Some(checkpoint::read_json(&checkpoint::pair(p, stem).1)?),
        _ => None,
    };
    Ok((resume_dir, meta))
}

/// Loads weights, optimiser moments and counters from a checkpoint, or only
/// weights from `--init`.
fn restore(args: &TrainArgs, resume_dir: &Option<PathBuf>, stem: &str, varmap: &VarMap, opt: &mut Adam, state: &mut State) -> anyhow::Result<()> {
    if let Some(d) = resume_dir {
        checkpoint::load_into(varmap, &d.join(format!("{stem}.safetensors")))?;
        *state = serde_json::from_str(&std::fs::read_to_string(d.join("state.json"))?)?;
        opt.load_state(&checkpoint::read_tensors(&d.join("opt.safetensors"))?, state.step)?;
        eprintln!("resumed from {} (epoch {})", d.display(), state.epoch);
    } else if let Some(p) = &args.init {
        checkpoint::load_into(varmap, &checkpoint::pair(p, stem).0)?;
        eprintln!("initialised from {}", p.display());
    }
    Ok(())
}

/// Writes the epoch's checkpoint (and `OUT/best` when it improved).
fn save_epoch<M: Serialize>(out: &Path, stem: &str, varmap: &VarMap, opt: &Adam, meta: &M, state: &State, improved: bool) -> anyhow::Result<PathBuf> {
    let weights = format!("{stem}.safetensors");
    let json = format!("{stem}.json");
    let dir = commit_checkpoint(out, state.epoch, |d| {
        checkpoint::save_tensors(&checkpoint::varmap_tensors(varmap), &d.join(&weights), false)?;
        checkpoint::save_tensors(&opt.state(), &d.join("opt.safetensors"), false)?;
        checkpoint::write_json(&d.join(&json), meta)?;
        std::fs::write(d.join("state.json"), serde_json::to_string(state)?)?;
        Ok(())
    })?;
    if improved {
        let best = out.join("best");
        std::fs::create_dir_all(&best)?;
        checkpoint::save_tensors(&checkpoint::varmap_tensors(varmap), &best.join(&weights), false)?;
        checkpoint::write_json(&best.join(&json), meta)?;
    }
    Ok(dir)
}

fn append_csv(path: &Path, header: &str, row: &str) -> std::io::Result<()> {
    let new = !path.exists();
    let mut f = std::fs::OpenOptions::new().create(true).append(true).open(path)?;
    if new {
        writeln!(f, "{header}")?;
    }
    writeln!(f, "{row}")
}

fn bar(n: usize, what: &str) -> indicatif::ProgressBar {
    let b = indicatif::ProgressBar::new(n as u64);
    b.set_style(
        indicatif::ProgressStyle::with_template(&format!("{what} {{bar:30}} {{pos}}/{{len}} [{{elapsed}}<{{eta}}] {{msg}}"))
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    b
}

/// A batch: encoder inputs plus S decoder samples per window.
struct Batch {
    x: Tensor,
    root: Tensor,
    t: Tensor,
    gt_local: Tensor,
    gt_orient: Tensor,
}

fn make_batch(d: &Tensors, idx: &[usize], s: usize, rng: &mut ChaCha8Rng) -> candle_core::Result<Batch> {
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
    Ok(ValMetrics {
        loss: (loss / c) as f32,
        mpe_cm: (pos / c * 100.0) as f32,
        mre_deg: (rot / c).to_degrees() as f32,
        moe_deg: (ori / c).to_degrees() as f32,
    })
}

/// Copies a checkpoint's weights (as f16) and description into `assets/`.
pub fn export(ckpt: &Path, assets: &Path, stem: &str) -> anyhow::Result<()> {
    let tensors = checkpoint::read_tensors(&ckpt.join(format!("{stem}.safetensors")))?;
    std::fs::create_dir_all(assets)?;
    checkpoint::save_tensors(&tensors, &assets.join(format!("{stem}.safetensors")), true)?;
    let meta = std::fs::read(ckpt.join(format!("{stem}.json")))?;
    crate::io::atomic_write(&assets.join(format!("{stem}.json")), &meta)?;
    Ok(())
}

pub fn train(args: TrainArgs) -> anyhow::Result<()> {
    let cfg = &args.config;
    let (resume_dir, init_meta) = starting_point::<ModelMeta>(&args, "nemf")?;
    let prep = data::prepare(&args.data, &cfg.window, init_meta.as_ref().map(|m| m.features.clone()))?;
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
        (None, None) if cfg.preset == "paper" => Config::paper(prep.skeleton.len(), parents),
        (None, None) => Config::cpu(prep.skeleton.len(), parents),
    };
    let varmap = VarMap::new();
    let model = Nemf::load(init::seeded(&varmap, cfg.seed), &mcfg)?;
    let mut opt = Adam::new(init::named_vars(&varmap), cfg.lr, cfg.weight_decay)?;
    let mut state = State { epoch: 0, step: 0, best: None };
    restore(&args, &resume_dir, "nemf", &varmap, &mut opt, &mut state)?;
    let kin = Kinematics::new(&prep.skeleton, &prep.features, prep.cm_per_unit)?;
    let csv = args.out.join("log.csv");
    let header = "epoch,step,train_loss,rot,ori,pos,kl,kl_weight,val_loss,val_mpe_cm,val_mre_deg,val_moe_deg,windows_per_s,epoch_s,skipped";
    eprintln!(
        "training on {} windows from {} clips, validating on {} windows from {} clips; config {:?}",
        n_train, prep.train_clips, prep.val.count(), prep.val_clips, mcfg
    );
    let batches_per_epoch = n_train.div_ceil(cfg.batch);
    let mut ran = 0;
    while state.epoch < cfg.epochs && args.run_epochs.is_none_or(|r| ran < r) {
        let epoch = state.epoch;
        let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed.wrapping_mul(1_000_003).wrapping_add(epoch as u64));
        let mut order: Vec<usize> = (0..n_train).collect();
        order.shuffle(&mut rng);
        let pb = bar(batches_per_epoch, &format!("epoch {epoch}"));
        let t0 = Instant::now();
        let mut sums = [0f64; 5];
        let (mut used, mut skipped) = (0usize, 0usize);
        let mut kl_w = 0.0;
        for (bi, idx) in order.chunks(cfg.batch).enumerate() {
            kl_w = cfg.kl_weight(epoch as f64 + bi as f64 / batches_per_epoch as f64);
            let batch = make_batch(&train_t, idx, cfg.frames_per_window, &mut rng)?;
            let b = idx.len();
            let (ml, ll, mg, lg) = model.encode(&batch.x, &batch.root)?;
            let zl = (&ml + (ll.affine(0.5, 0.0)?.exp()? * noise(&mut rng, (b, mcfg.z_local))?)?)?;
            let zg = (&mg + (lg.affine(0.5, 0.0)?.exp()? * noise(&mut rng, (b, mcfg.z_global))?)?)?;
            let out = model.decode(&batch.t, &zl, &zg)?;
            let s = cfg.frames_per_window;
            let terms = loss::terms(
                &kin,
                &out.local.reshape((b * s, mcfg.joints, 6))?,
                &batch.gt_local,
                &out.orient.reshape((b * s, 6))?,
                &batch.gt_orient,
                None,
            )?;
            let klv = (nemf::kl(&ml, &ll)? + nemf::kl(&mg, &lg)?)?;
            let total = (terms.total()? + (&klv * kl_w)?)?;
            let tv = total.to_scalar::<f32>()?;
            if !tv.is_finite() {
                skipped += 1;
                eprintln!("{}", format!("warning: non-finite loss at epoch {epoch} batch {bi}: step skipped (rot {:?} ori {:?} pos {:?} kl {:?})", terms.rot.to_scalar::<f32>(), terms.ori.to_scalar::<f32>(), terms.pos.to_scalar::<f32>(), klv.to_scalar::<f32>()));
                if skipped > 20 {
                    anyhow::bail!("loss diverged (more than 20 non-finite steps in epoch {epoch}); the last good checkpoint is kept");
                }
                continue;
            }
            let grads = total.backward()?;
            opt.apply(&grads)?;
            state.step += 1;
            used += 1;
            for (k, v) in [tv, terms.rot.to_scalar::<f32>()?, terms.ori.to_scalar::<f32>()?, terms.pos.to_scalar::<f32>()?, klv.to_scalar::<f32>()?].iter().enumerate() {
                sums[k] += *v as f64;
            }
            pb.inc(1);
            if bi % 10 == 0 {
                pb.set_message(format!("loss {:.4} pos {:.4}", sums[0] / used as f64, sums[3] / used as f64));
            }
        }
        pb.finish_and_clear();
        let train_s = t0.elapsed().as_secs_f64();
        let u = used.max(1) as f64;
        let val = if val_t.valid.is_empty() {
            // No validation clips (tiny data sets): rank checkpoints by training loss.
            ValMetrics { loss: (sums[0] / u) as f32, ..Default::default() }
        } else {
            validate(&model, &kin, &val_t)?
        };
        let epoch_s = t0.elapsed().as_secs_f64();
        let wps = n_train as f64 / train_s;
        state.epoch += 1;
        let score = if val_t.valid.is_empty() { val.loss } else { val.mpe_cm };
        let improved = state.best.is_none_or(|b| score < b);
        if improved {
            state.best = Some(score);
        }
        let meta = ModelMeta {
            config: mcfg.clone(),
            features: prep.features.clone(),
            x_norm: x_norm.clone(),
            skeleton: prep.skeleton.clone(),
            cm_per_unit: prep.cm_per_unit,
            fps: cfg.window.fps,
            epoch: state.epoch,
            val: Some(val),
        };
        let dir = save_epoch(&args.out, "nemf", &varmap, &opt, &meta, &state, improved)?;
        let row = format!(
            "{},{},{:.5},{:.5},{:.5},{:.5},{:.3},{:.3e},{:.5},{:.3},{:.3},{:.3},{:.2},{:.1},{}",
            state.epoch, state.step, sums[0] / u, sums[1] / u, sums[2] / u, sums[3] / u, sums[4] / u, kl_w,
            val.loss, val.mpe_cm, val.mre_deg, val.moe_deg, wps, epoch_s, skipped
        );
        append_csv(&csv, header, &row)?;
        eprintln!(
            "epoch {} done in {:.0}s ({:.1} windows/s): train {:.4}, val MPE {:.2} cm, MRE {:.2}°, MOE {:.2}°{} → {}",
            state.epoch, epoch_s, wps, sums[0] / u, val.mpe_cm, val.mre_deg, val.moe_deg,
            if improved { " (best)" } else { "" }, dir.display()
        );
        ran += 1;
    }
    Ok(())
}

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

fn gmp_data(w: &crate::motion::dataset::Windows, x_norm: &crate::motion::features::Normalizer, cm: f32, fcfg: &crate::motion::features::FeatureConfig) -> candle_core::Result<GmpData> {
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

/// Loss of the predictor: L_vel + L_trans (+ height), on real frames only.
fn gmp_loss(pred_norm: &Tensor, d: &GmpData, ids: &Tensor, mask: &Tensor, g_norm: &Tensor, g_mean: &Tensor, m_per_unit: f64, dt: f64) -> candle_core::Result<(Tensor, Tensor, Tensor)> {
    let pred = pred_norm.broadcast_mul(g_norm)?.broadcast_add(g_mean)?;
    let pred = (pred * m_per_unit)?;
    let gt = d.raw.index_select(ids, 0)?;
    let yaw = d.yaw.index_select(ids, 0)?;
    let msum = mask.sum_all()?;
    let lv = (((pred.narrow(2, 0, 3)? - gt.narrow(2, 0, 3)?)?.abs()?.broadcast_mul(mask)?.sum_all()? / 3.0)?.div(&msum))?;
    let pp = integrate(&pred.narrow(2, 0, 3)?, &yaw, dt)?;
    let gp = integrate(&gt.narrow(2, 0, 3)?, &yaw, dt)?;
    let lt = ((pp - gp)?.abs()?.broadcast_mul(mask)?.sum_all()? / 2.0)?.div(&msum)?;
    let lh = (pred.narrow(2, 3, 1)? - gt.narrow(2, 3, 1)?)?.abs()?.broadcast_mul(mask)?.sum_all()?.div(&msum)?;
    Ok((lv, lt, lh))
}

pub fn train_gmp(args: TrainArgs) -> anyhow::Result<()> {
    let cfg = &args.config;
    let (resume_dir, init_meta) = starting_point::<GmpMeta>(&args, "gmp")?;
    let prep = data::prepare(&args.data, &cfg.window, init_meta.as_ref().map(|m| m.features.clone()))?;
    let dx = prep.train.x_dim();
    let (x_norm, g_norm) = match &init_meta {
        Some(m) => (m.x_norm.clone(), m.g_norm.clone()),
        None => (
            data::fit_norm(&prep.train.x, &prep.train.valid, cfg.window.len, dx),
            data::fit_norm(&prep.train.global, &prep.train.valid, cfg.window.len, GLOBAL_FEATURES),
        ),
    };
    let mut prep = prep;
    if let Some(p) = &cfg.gmp_decoded_from {
        let prior = super::prior::Prior::load(p)?;
        eprintln!("reconstructing the windows through {} for the predictor's inputs", p.display());
        let w = &mut prep.train;
        let rec = prior.reconstructed_features(&w.x, &w.root_orient, w.count())?;
        // Ground truth and reconstruction side by side: same targets twice.
        w.x.extend(rec);
        w.root_orient.extend(w.root_orient.clone());
        w.global.extend(w.global.clone());
        w.valid.extend(w.valid.clone());
        w.clip.extend(w.clip.clone());
        let v = &mut prep.val;
        v.x = prior.reconstructed_features(&v.x, &v.root_orient, v.count())?;
    }
    let tr = gmp_data(&prep.train, &x_norm, prep.cm_per_unit, &prep.features)?;
    let va = gmp_data(&prep.val, &x_norm, prep.cm_per_unit, &prep.features)?;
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
    let mpu = prep.cm_per_unit as f64 / 100.0;
    let dt = 1.0 / cfg.window.fps as f64;
    let t = tr.len;
    let batch_of = |d: &GmpData, idx: &[usize]| -> candle_core::Result<(Tensor, Tensor, Tensor)> {
        let b = idx.len();
        let ids = Tensor::from_vec(idx.iter().map(|&i| i as u32).collect::<Vec<_>>(), b, &dev)?;
        let x = d.x.index_select(&ids, 0)?.reshape((b, t, d.dx))?;
        let mask: Vec<f32> = idx.iter().flat_map(|&w| (0..t).map(move |f| if f < d.valid[w] { 1.0 } else { 0.0 })).collect();
        let mask = Tensor::from_vec(mask, (b, t, 1), &dev)?;
        Ok((ids, x, mask))
    };
    let csv = args.out.join("log.csv");
    let header = "epoch,step,train_loss,vel,trans,height,val_loss,val_vel,val_trans_m,val_height_m,windows_per_s,epoch_s";
    eprintln!("training the global motion predictor on {n_train} windows; config {gcfg:?}");
    let mut ran = 0;
    while state.epoch < cfg.epochs && args.run_epochs.is_none_or(|r| ran < r) {
        let epoch = state.epoch;
        let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed.wrapping_mul(7_000_003).wrapping_add(epoch as u64));
        let mut order: Vec<usize> = (0..n_train).collect();
        order.shuffle(&mut rng);
        let nb = n_train.div_ceil(cfg.batch);
        let pb = bar(nb, &format!("gmp epoch {epoch}"));
        let t0 = Instant::now();
        let mut sums = [0f64; 4];
        let mut used = 0usize;
        for idx in order.chunks(cfg.batch) {
            let (ids, x, mask) = batch_of(&tr, idx)?;
            let pred = model.forward(&x)?;
            let (lv, lt, lh) = gmp_loss(&pred, &tr, &ids, &mask, &g_std, &g_mean, mpu, dt)?;
            let total = ((&lv + &lt)? + &lh)?;
            let tv = total.to_scalar::<f32>()?;
            if !tv.is_finite() {
                pb.println(format!("warning: non-finite loss at epoch {epoch}: step skipped"));
                continue;
            }
            opt.apply(&total.backward()?)?;
            state.step += 1;
            used += 1;
            for (k, v) in [tv, lv.to_scalar::<f32>()?, lt.to_scalar::<f32>()?, lh.to_scalar::<f32>()?].iter().enumerate() {
                sums[k] += *v as f64;
            }
            pb.inc(1);
        }
        pb.finish_and_clear();
        let train_s = t0.elapsed().as_secs_f64();
        let mut vs = [0f64; 4];
        let mut vn = 0f64;
        for idx in (0..va.valid.len()).collect::<Vec<_>>().chunks(32) {
            let (ids, x, mask) = batch_of(&va, idx)?;
            let pred = model.forward(&x)?;
            let (lv, lt, lh) = gmp_loss(&pred, &va, &ids, &mask, &g_std, &g_mean, mpu, dt)?;
            let w = idx.len() as f64;
            vs[1] += lv.to_scalar::<f32>()? as f64 * w;
            vs[2] += lt.to_scalar::<f32>()? as f64 * w;
            vs[3] += lh.to_scalar::<f32>()? as f64 * w;
            vn += w;
        }
        for v in vs.iter_mut().skip(1) {
            *v /= vn.max(1.0);
        }
        vs[0] = vs[1] + vs[2] + vs[3];
        state.epoch += 1;
        let improved = state.best.is_none_or(|b| (vs[0] as f32) < b);
        if improved {
            state.best = Some(vs[0] as f32);
        }
        let val = ValMetrics { loss: vs[0] as f32, mpe_cm: (vs[2] * 100.0) as f32, mre_deg: 0.0, moe_deg: 0.0 };
        let meta = GmpMeta {
            config: gcfg.clone(),
            features: prep.features.clone(),
            x_norm: x_norm.clone(),
            g_norm: g_norm.clone(),
            skeleton: prep.skeleton.clone(),
            cm_per_unit: prep.cm_per_unit,
            fps: cfg.window.fps,
            epoch: state.epoch,
            val: Some(val),
        };
        save_epoch(&args.out, "gmp", &varmap, &opt, &meta, &state, improved)?;
        let u = used.max(1) as f64;
        let epoch_s = t0.elapsed().as_secs_f64();
        append_csv(&csv, header, &format!(
            "{},{},{:.5},{:.5},{:.5},{:.5},{:.5},{:.5},{:.5},{:.5},{:.2},{:.1}",
            state.epoch, state.step, sums[0] / u, sums[1] / u, sums[2] / u, sums[3] / u, vs[0], vs[1], vs[2], vs[3], n_train as f64 / train_s, epoch_s
        ))?;
        eprintln!(
            "gmp epoch {} in {:.0}s: train {:.4}, val vel {:.4} m/s, trans {:.4} m, height {:.4} m{}",
            state.epoch, epoch_s, sums[0] / u, vs[1], vs[2], vs[3], if improved { " (best)" } else { "" }
        );
        ran += 1;
    }
    Ok(())
}

/// Times the parts of one training step (for `nemf bench train-step`).
pub fn profile_step(data: &Path, batch: usize, frames: usize, preset: &str) -> anyhow::Result<serde_json::Value> {
    let wcfg = WindowConfig::default();
    let prep = data::prepare(data, &wcfg, None)?;
    let dx = prep.train.x_dim();
    let norm = data::fit_norm(&prep.train.x, &prep.train.valid, wcfg.len, dx);
    let d = data::to_tensors(&prep.train, &norm)?;
    let mcfg = if preset == "paper" { Config::paper(prep.skeleton.len(), prep.skeleton.parents()) } else { Config::cpu(prep.skeleton.len(), prep.skeleton.parents()) };
    let varmap = VarMap::new();
    let model = Nemf::load(init::seeded(&varmap, 1), &mcfg)?;
    let kin = Kinematics::new(&prep.skeleton, &prep.features, prep.cm_per_unit)?;
    let mut opt = Adam::new(init::named_vars(&varmap), 1e-4, 1e-4)?;
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut times = [0f64; 6];
    let reps = 6;
    let mut mags = serde_json::Map::new();
    for r in 0..reps {
        let idx: Vec<usize> = (r * batch..(r + 1) * batch).collect();
        let t = Instant::now();
        let bt = make_batch(&d, &idx, frames, &mut rng)?;
        let t1 = t.elapsed().as_secs_f64();
        let (ml, ll, mg, lg) = model.encode(&bt.x, &bt.root)?;
        let t2 = t.elapsed().as_secs_f64();
        let out = model.decode(&bt.t, &ml, &mg)?;
        let t3 = t.elapsed().as_secs_f64();
        let terms = loss::terms(&kin, &out.local.reshape((batch * frames, mcfg.joints, 6))?, &bt.gt_local, &out.orient.reshape((batch * frames, 6))?, &bt.gt_orient, None)?;
        let total = (terms.total()? + ((nemf::kl(&ml, &ll)? + nemf::kl(&mg, &lg)?)? * 1e-5)?)?;
        let _ = total.to_scalar::<f32>()?;
        let t4 = t.elapsed().as_secs_f64();
        let g = total.backward()?;
        let t5 = t.elapsed().as_secs_f64();
        opt.apply(&g)?;
        let t6 = t.elapsed().as_secs_f64();
        if r > 0 {
            for (k, v) in [t1, t2 - t1, t3 - t2, t4 - t3, t5 - t4, t6 - t5].iter().enumerate() {
                times[k] += v * 1e3 / (reps - 1) as f64;
            }
        }
        if r == reps - 1 {
            let t = Instant::now();
            let _ = (ml.sum_all()? + mg.sum_all()?)?.backward()?;
            mags.insert("enc_backward_ms".into(), serde_json::json!(t.elapsed().as_secs_f64() * 1e3));
            let (zl, zg) = (ml.detach(), mg.detach());
            let out = model.decode(&bt.t, &zl, &zg)?;
            let t = Instant::now();
            let _ = (out.local.sum_all()? + out.orient.sum_all()?)?.backward()?;
            mags.insert("dec_backward_ms".into(), serde_json::json!(t.elapsed().as_secs_f64() * 1e3));
            let terms = loss::terms(&kin, &out.local.reshape((batch * frames, mcfg.joints, 6))?.detach(), &bt.gt_local, &out.orient.reshape((batch * frames, 6))?, &bt.gt_orient, None)?;
            let lv = candle_core::Var::from_tensor(&out.local.reshape((batch * frames, mcfg.joints, 6))?.detach())?;
            let terms2 = loss::terms(&kin, lv.as_tensor(), &bt.gt_local, &out.orient.reshape((batch * frames, 6))?.detach(), &bt.gt_orient, None)?;
            let t = Instant::now();
            let _ = terms2.total()?.backward()?;
            mags.insert("loss_backward_ms".into(), serde_json::json!(t.elapsed().as_secs_f64() * 1e3));
            let _ = terms;
        }
        if r == 0 {
            for (n, x) in [("mu_l", &ml), ("logvar_l", &ll), ("mu_g", &mg), ("logvar_g", &lg)] {
                mags.insert(n.into(), serde_json::json!(x.abs()?.max_all()?.to_scalar::<f32>()?));
            }
        }
    }
    Ok(serde_json::json!({
        "batch": batch, "frames": frames,
        "ms": {"batch": times[0], "encode": times[1], "decode": times[2], "loss": times[3], "backward": times[4], "adam": times[5]},
        "windows_per_s": batch as f64 * 1e3 / times.iter().sum::<f64>(),
        "diagnostics": mags,
    }))
}
