//! The key encoder's side of training (`nemf train-keys`): every step draws a
//! fresh set of keys inside each training window — regular keys 5–120 frames
//! apart, irregular keys, clip contexts around a gap, some keys partial or
//! on the root alone —
//! builds the SLERP window the in-between starts from exactly as the solve
//! does, and trains the encoder so that the frozen prior's decoder, given its
//! codes, reproduces the real window (the VAE's reconstruction terms on
//! random frames) and its codes stay near the VAE's code of the real window.

use std::path::PathBuf;

use candle_core::{D, Device, Tensor};
use candle_nn::VarMap;
use rand::Rng;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::checkpoints::{State, restore, starting_point};
use super::epoch::{self, Terms, Trainee, Validation};
use super::{TrainArgs, TrainError};
use crate::model::adam::Adam;
use crate::model::checkpoint::{self, ValMetrics};
use crate::model::init;
use crate::model::keyenc::{self, KeyEncMeta, KeyEncoder, KeyMask, KeyVal};
use crate::model::loss::{self, Kinematics};
use crate::model::ops::sixd_to_mat;
use crate::model::prior::Prior;
use crate::motion::dataset::{self, WindowConfig};
use crate::motion::features::Decomposed;
use crate::motion::rotation::quat_to_6d;
use crate::motion::skeleton::Motion;

/// Weight of the code term (mean squared distance to the VAE's code of the
/// real window) beside the reconstruction terms.
const LAMBDA_CODE: f64 = 0.05;

/// One drawn set of keys inside a window: its length and, per key frame,
/// the joints it keys (None: all) and whether it keys the root orientation.
pub struct Pattern {
    pub len: usize,
    pub keys: Vec<(usize, Option<Vec<usize>>, bool)>,
}

impl Pattern {
    pub fn frames(&self) -> Vec<usize> {
        self.keys.iter().map(|k| k.0).collect()
    }
}

/// Keys inside the first `avail` (≥ 2) frames of a window; `root` is the
/// root joint (a key on it keys the root orientation, as in the solve).
/// `short`: gaps drawn log-uniformly (see `TrainConfig::keys_short_gaps`).
pub fn draw_pattern(avail: usize, joints: usize, root: usize, short: bool, rng: &mut impl Rng) -> Pattern {
    let avail = avail.max(2);
    let draw_gap = |lo: usize, hi: usize, rng: &mut dyn rand::RngCore| -> usize {
        if short && hi > lo {
            let (a, b) = ((lo as f64).ln(), (hi as f64 + 1.0).ln());
            ((rng.gen_range(a..b)).exp() as usize).clamp(lo, hi)
        } else {
            rng.gen_range(lo..=hi)
        }
    };
    let full = |f: usize| (f, None, true);
    let kind = rng.gen_range(0..10);
    let mut keys: Vec<(usize, Option<Vec<usize>>, bool)> = if kind < 5 || avail < 12 {
        // Regular keys `gap` apart.
        let gmax = (avail - 1).min(120);
        let gap = draw_gap(gmax.min(5), gmax, rng);
        let n = rng.gen_range(1..=((avail - 1) / gap).max(1));
        (0..=n).map(|i| full(i * gap)).collect()
    } else if kind < 7 {
        // Irregular: the ends and up to four keys between, at least 3 apart.
        let len = rng.gen_range(avail.min(20)..=avail);
        let mut f: Vec<usize> = vec![0, len - 1];
        for _ in 0..rng.gen_range(0..=4) {
            let c = rng.gen_range(0..len);
            if f.iter().all(|&k| k.abs_diff(c) >= 3) {
                f.push(c);
            }
        }
        f.sort_unstable();
        f.into_iter().map(full).collect()
    } else {
        // A clip in-between: context frames on both sides of a gap.
        let (c0, c1) = (rng.gen_range(1..=10usize), rng.gen_range(1..=10usize));
        let gmax = avail.saturating_sub(c0 + c1).min(120);
        if gmax < 5 {
            vec![full(0), full(avail - 1)]
        } else {
            let gap = draw_gap(5, gmax, rng);
            (0..c0).chain(c0 + gap..c0 + gap + c1).map(full).collect()
        }
    };
    // Some keys between the ends key a few joints only; a third of those
    // the root alone (its position and orientation: the guides that carry
    // a long gap, root constraints).
    let last = keys.len() - 1;
    for k in keys.iter_mut().take(last).skip(1) {
        if rng.gen_bool(0.15) {
            let js: Vec<usize> = if rng.gen_bool(1.0 / 3.0) { vec![root] } else { (0..joints).filter(|_| rng.gen_bool(0.4)).collect() };
            k.2 = js.contains(&root);
            k.1 = Some(js);
        }
    }
    let len = keys[last].0 + 1;
    Pattern { len, keys }
}

/// One training or validation example: the encoder's input and the real window.
struct Example {
    input: (Vec<f32>, Vec<f32>),
    gt: Decomposed,
    /// The SLERP window (validation compares against it).
    slerp: Decomposed,
    pattern: Pattern,
}

struct KeyData<'a> {
    prior: &'a Prior,
    clips: Vec<Motion>,
    /// (clip, first frame) of every window.
    windows: Vec<(usize, usize)>,
    /// Draw gaps log-uniformly (training only).
    short_gaps: bool,
}

impl KeyData<'_> {
    fn example(&self, w: usize, rng: &mut impl Rng) -> Result<Example, TrainError> {
        let (c, s) = self.windows[w];
        let m = &self.clips[c];
        let t = self.prior.window();
        let fcfg = &self.prior.meta.features;
        let avail = (m.frames() - s).min(t);
        let pattern = draw_pattern(avail, m.joints(), fcfg.root, self.short_gaps, rng);
        let seg = m.slice(s, s + pattern.len);
        let slerp_m = crate::motion::interp::slerp_keys(&seg, &pattern.frames());
        let (gt, _) = dataset::window(&seg, 0, pattern.len, t, fcfg);
        let (slerp, _) = dataset::window(&slerp_m, 0, pattern.len, t, fcfg);
        let mut mask = KeyMask::new(t, m.joints());
        for (f, js, orient) in &pattern.keys {
            mask.key(*f, js.as_deref(), *orient);
        }
        let input = keyenc::input(&slerp, &mask, &self.prior.meta.skeleton, fcfg, &self.prior.meta.x_norm);
        Ok(Example { input, gt, slerp, pattern })
    }
}

struct Keys<'a> {
    data: KeyData<'a>,
    val: KeyData<'a>,
    enc: KeyEncoder,
    kin: Kinematics,
    frames_per_window: usize,
    val_seed: u64,
    /// The latest validation, for the checkpoint's description.
    last_val: std::cell::Cell<KeyVal>,
}

fn six_rows(d: &Decomposed, frames: &[usize]) -> (Vec<f32>, Vec<f32>) {
    let j = d.joints;
    let local = frames.iter().flat_map(|&f| (0..j).flat_map(move |k| quat_to_6d(d.local[f * j + k]))).collect();
    let orient = frames.iter().flat_map(|&f| quat_to_6d(d.root_orient[f])).collect();
    (local, orient)
}

impl Keys<'_> {
    /// The VAE's code of each real window (no gradient).
    fn vae_codes(&self, gts: &[&Decomposed]) -> candle_core::Result<(Tensor, Tensor)> {
        let windows: Vec<Decomposed> = gts.iter().map(|d| (*d).clone()).collect();
        self.data.prior.encode(&windows).map_err(|e| candle_core::Error::Msg(e.to_string()))
    }

    /// Mean joint position error (cm) over the unkeyed frames of each example,
    /// for the decode of `codes` (B, z) and for the examples' SLERP windows.
    fn in_between_errors(&self, ex: &[Example], zl: &Tensor, zg: &Tensor) -> candle_core::Result<(Vec<f64>, Vec<f64>)> {
        let t = self.data.prior.window();
        let j = self.data.prior.meta.config.joints;
        let b = ex.len();
        let times: Vec<f32> = (0..t).map(|f| f as f32 / (t - 1) as f32).collect();
        let tt = Tensor::from_vec(times.repeat(b), (b, t, 1), &Device::Cpu)?;
        let out = self.data.prior.model.decode(&tt, zl, zg)?;
        let pred = sixd_to_mat(&out.local.reshape((b * t, j, 6))?)?;
        let all: Vec<usize> = (0..t).collect();
        let (mut gl, mut sl) = (Vec::new(), Vec::new());
        for e in ex {
            gl.extend(six_rows(&e.gt, &all).0);
            sl.extend(six_rows(&e.slerp, &all).0);
        }
        let pos = |six: Vec<f32>| -> candle_core::Result<Tensor> {
            let m = sixd_to_mat(&Tensor::from_vec(six, (b * t, j, 6), &Device::Cpu)?)?;
            self.kin.positions(&m)?.index_select(&self.kin.body, 1)
        };
        let gp = pos(gl)?;
        let err = |p: &Tensor| -> candle_core::Result<Vec<f32>> { (p - &gp)?.sqr()?.sum(D::Minus1)?.sqrt()?.mean(D::Minus1)?.to_vec1() };
        let e_pred = err(&self.kin.positions(&pred)?.index_select(&self.kin.body, 1)?)?;
        let e_slerp = err(&pos(sl)?)?;
        let (mut a, mut s) = (Vec::new(), Vec::new());
        for (i, e) in ex.iter().enumerate() {
            let keyed: std::collections::HashSet<usize> = e.pattern.keys.iter().filter(|k| k.1.is_none()).map(|k| k.0).collect();
            for f in (0..e.pattern.len).filter(|f| !keyed.contains(f)) {
                a.push(e_pred[i * t + f] as f64 * 100.0);
                s.push(e_slerp[i * t + f] as f64 * 100.0);
            }
        }
        Ok((a, s))
    }
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

impl Trainee for Keys<'_> {
    const STEM: &'static str = keyenc::STEM;
    const LABEL: &'static str = "keys epoch";
    const SEED_SALT: u64 = 2_000_029;
    const TERMS: &'static [&'static str] = &["train_loss", "rot", "ori", "pos", "code"];
    const VAL_COLUMNS: &'static [&'static str] = &["val_mpe_cm", "val_vae_of_slerp_mpe_cm", "val_slerp_mpe_cm", "val_ratio"];
    type Meta = KeyEncMeta;

    fn windows(&self) -> usize {
        self.data.windows.len()
    }

    fn loss(&self, idx: &[usize], _progress: f64, rng: &mut ChaCha8Rng) -> Result<(Tensor, Vec<f32>), TrainError> {
        let prior = self.data.prior;
        let (t, j) = (prior.window(), prior.meta.config.joints);
        let s = self.frames_per_window;
        let ex: Vec<Example> = idx.iter().map(|&w| self.data.example(w, rng)).collect::<Result<_, _>>()?;
        let b = ex.len();
        let inputs: Vec<(Vec<f32>, Vec<f32>)> = ex.iter().map(|e| e.input.clone()).collect();
        let (zl, zg) = keyenc::encode(&self.enc, &inputs, t, j)?;
        let (mut times, mut gl, mut go) = (Vec::new(), Vec::new(), Vec::new());
        for e in &ex {
            let frames: Vec<usize> = (0..s).map(|_| rng.gen_range(0..e.pattern.len)).collect();
            times.extend(frames.iter().map(|&f| f as f32 / (t - 1) as f32));
            let (l, o) = six_rows(&e.gt, &frames);
            gl.extend(l);
            go.extend(o);
        }
        let dev = Device::Cpu;
        let tt = Tensor::from_vec(times, (b, s, 1), &dev)?;
        let out = prior.model.decode(&tt, &zl, &zg)?;
        let terms = loss::terms(
            &self.kin,
            &out.local.reshape((b * s, j, 6))?,
            &Tensor::from_vec(gl, (b * s, j, 6), &dev)?,
            &out.orient.reshape((b * s, 6))?,
            &Tensor::from_vec(go, (b * s, 6), &dev)?,
            None,
        )?;
        let (vl, vg) = self.vae_codes(&ex.iter().map(|e| &e.gt).collect::<Vec<_>>())?;
        let code = ((&zl - vl.detach())?.sqr()?.mean_all()? + (&zg - vg.detach())?.sqr()?.mean_all()?)?;
        let total = (terms.total()? + (&code * LAMBDA_CODE)?)?;
        let values = [&total, &terms.rot, &terms.ori, &terms.pos, &code].iter().map(|t| t.to_scalar::<f32>()).collect::<candle_core::Result<Vec<_>>>()?;
        Ok((total, values))
    }

    fn validate(&self, _epoch: usize, train: &Terms) -> Result<Validation, TrainError> {
        let n = self.val.windows.len();
        if n == 0 {
            let loss = train.mean("train_loss") as f32;
            return Ok(Validation {
                score: loss,
                metrics: ValMetrics { loss, ..Default::default() },
                columns: vec![0.0; 4],
                summary: "no validation windows".into(),
            });
        }
        let prior = self.val.prior;
        let (t, j) = (prior.window(), prior.meta.config.joints);
        // The same keys every epoch.
        let mut rng = ChaCha8Rng::seed_from_u64(self.val_seed);
        let (mut enc_e, mut vae_e, mut slerp_e) = (Vec::new(), Vec::new(), Vec::new());
        for chunk in (0..n).collect::<Vec<_>>().chunks(32) {
            let ex: Vec<Example> = chunk.iter().map(|&w| self.val.example(w, &mut rng)).collect::<Result<_, _>>()?;
            let inputs: Vec<(Vec<f32>, Vec<f32>)> = ex.iter().map(|e| e.input.clone()).collect();
            let (zl, zg) = keyenc::encode(&self.enc, &inputs, t, j)?;
            let (a, s) = self.in_between_errors(&ex, &zl.detach(), &zg.detach())?;
            let slerps: Vec<Decomposed> = ex.iter().map(|e| e.slerp.clone()).collect();
            let (vl, vg) = prior.encode(&slerps)?;
            let (v, _) = self.in_between_errors(&ex, &vl, &vg)?;
            enc_e.extend(a);
            slerp_e.extend(s);
            vae_e.extend(v);
        }
        let (a, v, s) = (mean(&enc_e), mean(&vae_e), mean(&slerp_e));
        let ratio = a / s.max(1e-9);
        self.last_val.set(KeyVal { mpe_cm: a as f32, vae_of_slerp_mpe_cm: v as f32, slerp_mpe_cm: s as f32 });
        let metrics = ValMetrics { loss: ratio as f32, mpe_cm: a as f32, ..Default::default() };
        Ok(Validation {
            score: ratio as f32,
            metrics,
            columns: vec![a, v, s, ratio],
            summary: format!("val in-between MPE {a:.2} cm (VAE of SLERP {v:.2}, SLERP {s:.2}; {ratio:.3}× SLERP)"),
        })
    }

    fn meta(&self, epochs: usize, _val: ValMetrics) -> KeyEncMeta {
        let p = &self.data.prior.meta;
        KeyEncMeta { config: p.config.clone(), prior_epoch: p.epoch, epoch: epochs, val: Some(self.last_val.get()) }
    }

    fn progress(&self, terms: &Terms) -> String {
        format!("loss {:.4} pos {:.4} code {:.3}", terms.mean("train_loss"), terms.mean("pos"), terms.mean("code"))
    }
}

/// Windows of `clips` (first frames every `stride`; a clip's tail too).
fn windows_of(clips: &[Motion], t: usize, stride: usize, min_len: usize) -> Vec<(usize, usize)> {
    let cfg = WindowConfig { len: t, stride, min_len, fps: 30.0 };
    clips.iter().enumerate().flat_map(|(c, m)| dataset::window_starts(m.frames(), &cfg).into_iter().map(move |s| (c, s))).collect()
}

/// The key encoder shipped beside the prior, when there is one: a fresh run
/// continues it (on a new machine the checkpoints are gone, the shipped
/// weights are not). `"keys_from_vae": true` in the config starts over.
fn shipped_encoder(prior: &std::path::Path) -> Option<PathBuf> {
    let (weights, meta) = checkpoint::pair(prior, keyenc::STEM);
    (weights.is_file() && meta.is_file()).then_some(weights)
}

/// Trains the key encoder of the prior at `config.keys_prior` (default: the
/// shipped one). A fresh run continues the key encoder shipped beside that
/// prior, or, without one, starts from the prior's VAE encoders, widened.
pub fn train_keys(args: TrainArgs) -> Result<(), TrainError> {
    let cfg = &args.config;
    let prior_path: PathBuf = cfg.keys_prior.clone().or_else(|| args.init.clone()).unwrap_or_else(checkpoint::default_assets);
    let prior = Prior::load(&prior_path)?;
    let (resume_dir, _meta) = starting_point::<KeyEncMeta>(&TrainArgs { init: None, ..clone_args(&args) }, keyenc::STEM)?;
    let set = dataset::load_dir(&args.data, true)?;
    for f in &set.failed {
        eprintln!("warning: skipped {f}");
    }
    let rate = prior.meta.fps;
    let (mut tr, mut va) = (Vec::new(), Vec::new());
    for (n, m) in set.names.iter().zip(set.motions) {
        if prior.check(&m).is_err() {
            eprintln!("warning: {n}: not on the prior's skeleton; skipped");
            continue;
        }
        let m = if (m.fps - rate).abs() > 1e-3 { m.resample(rate) } else { m };
        if dataset::is_validation(n) { va.push(m) } else { tr.push(m) }
    }
    if tr.is_empty() {
        return Err(TrainError::NoClips(args.data.display().to_string()));
    }
    let t = prior.window();
    let mut train_w = windows_of(&tr, t, 32, 16);
    if let Some(m) = cfg.max_windows {
        train_w.truncate(m);
    }
    let mut val_w = windows_of(&va, t, t, 16);
    val_w.truncate(400);
    let varmap = VarMap::new();
    let enc = KeyEncoder::load(init::seeded(&varmap, cfg.seed), &prior.meta.config)?;
    let mut opt = Adam::new(init::named_vars(&varmap), cfg.lr, cfg.weight_decay)?;
    let mut state = State { epoch: 0, step: 0, best: None };
    if resume_dir.is_some() {
        restore(&args, &resume_dir, keyenc::STEM, &varmap, &mut opt, &mut state)?;
    } else if let Some(shipped) = shipped_encoder(&prior_path).filter(|_| !cfg.keys_from_vae) {
        checkpoint::load_into(&varmap, &shipped)?;
        eprintln!("key encoder continued from {} (new optimiser state)", shipped.display());
    } else {
        let (weights, _) = checkpoint::pair(&prior_path, "nemf");
        let wide = keyenc::widen_from_vae(&checkpoint::read_tensors(&weights)?, &prior.meta.config)?;
        checkpoint::set_vars(&varmap, &wide, &weights.display().to_string())?;
        eprintln!("key encoder initialised from the VAE encoders of {}", weights.display());
    }
    let kin = Kinematics::new(&prior.meta.skeleton, &prior.meta.features, prior.meta.cm_per_unit)?;
    eprintln!("training the key encoder on {} windows of {} clips, validating on {} windows of {} clips", train_w.len(), tr.len(), val_w.len(), va.len());
    let keys = Keys {
        data: KeyData { prior: &prior, clips: tr, windows: train_w, short_gaps: cfg.keys_short_gaps },
        val: KeyData { prior: &prior, clips: va, windows: val_w, short_gaps: false },
        enc,
        kin,
        frames_per_window: cfg.frames_per_window,
        val_seed: cfg.seed ^ 0x5eed,
        last_val: Default::default(),
    };
    epoch::run(&keys, &args, &varmap, &mut opt, &mut state)
}

fn clone_args(a: &TrainArgs) -> TrainArgs {
    TrainArgs { data: a.data.clone(), out: a.out.clone(), config: a.config.clone(), resume: a.resume, init: a.init.clone(), run_epochs: a.run_epochs }
}
