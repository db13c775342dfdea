//! `nemf eval inbetween` and `nemf eval sample`: the paper's task
//! benchmarks (§4.3, supplement §2.4) on a folder of clips.
//!
//! In-betweening: each clip is resampled to the model's rate and cut into
//! non-overlapping 128-frame windows; up to `max_windows` windows are taken
//! round-robin over the clips (sorted by name). *Keyframe* mode keys every
//! `gap`-th frame from 0; *clip* mode removes `gap` frames from the middle of
//! the window and keys everything else. FID compares the feature statistics
//! of the results with those of the ground-truth windows; FS (cm/frame) is
//! measured over the in-between frames only (first to last key in keyframe
//! mode, the gap and its two bounding frames in clip mode).

use std::path::Path;
use std::sync::atomic::AtomicBool;

use serde::Serialize;

use super::fid::{self, Extractor};
use super::metrics::{self, FootConfig};
use crate::edit::baselines;
use crate::edit::inbetween::{InbetweenConfig, Key};
use crate::model::prior::Prior;
use crate::motion::{Motion, bvh, dataset};

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Mode {
    Keyframe,
    Clip,
}

pub use super::method::Method;

#[derive(Debug, Serialize, Clone)]
pub struct Row {
    pub method: Method,
    pub gap: usize,
    pub fid: f64,
    pub fs: f64,
    /// Mean per-joint world position error against the ground truth over
    /// the in-between frames (cm; keys included, where every method is exact).
    pub pos_err_cm: f64,
    pub windows: usize,
    /// 95 % bootstrap intervals of `fid` and `fs` (the windows resampled
    /// with replacement, results and ground truth together, 200 times).
    pub fid_ci: [f64; 2],
    pub fs_ci: [f64; 2],
    #[serde(skip_serializing_if = "Option::is_none")]
    pub key_err_deg_raw: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub key_err_deg: Option<f64>,
}

#[derive(Debug, Serialize)]
pub struct InbetweenReport {
    pub mode: &'static str,
    pub rows: Vec<Row>,
    /// FS of the ground truth over the same frames, for reference.
    pub fs_ground_truth: Vec<(usize, f64)>,
    /// Long mode (`span`): per gap, the largest frame-to-frame joint
    /// acceleration at window joins over the largest inside windows.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub seams: Vec<SeamRow>,
}

/// Window joins against window insides, per gap (long spans only).
#[derive(Debug, Serialize, Clone)]
pub struct SeamRow {
    pub gap: usize,
    pub windows_per_span: usize,
    pub nemf_ratio_mean: f64,
    pub nemf_ratio_max: f64,
    /// The same frames of the ground truth (how uneven real motion is there).
    pub truth_ratio_mean: f64,
}

/// Mean per-joint world distance between two clips of the same skeleton (clip units).
fn mean_position_error(a: &Motion, b: &Motion) -> f32 {
    let (wa, wb) = (a.fk(), b.fk());
    let n = wa.positions.len().min(wb.positions.len()).max(1);
    (0..wa.positions.len().min(wb.positions.len())).map(|i| (wa.positions[i] - wb.positions[i]).length()).sum::<f32>() / n as f32
}

/// Largest joint acceleration (world, per frame²) in the join frames
/// against the largest elsewhere.
fn seam_ratio(m: &Motion, joins: &[(usize, usize)]) -> f64 {
    let w = m.fk();
    let n = w.frames();
    let (mut at, mut inside) = (0f32, 0f32);
    for f in 1..n.saturating_sub(1) {
        let a =
            (0..m.joints()).map(|j| (w.frame_positions(f + 1)[j] - 2.0 * w.frame_positions(f)[j] + w.frame_positions(f - 1)[j]).length()).fold(0f32, f32::max);
        if joins.iter().any(|&(s, e)| f >= s && f <= e) {
            at = at.max(a);
        } else {
            inside = inside.max(a);
        }
    }
    if inside > 0.0 { (at / inside) as f64 } else { 0.0 }
}

#[derive(Debug, thiserror::Error)]
pub enum TaskEvalError {
    #[error(transparent)]
    Dataset(#[from] dataset::DatasetError),
    #[error("{0}")]
    Fid(#[from] fid::FidError),
    #[error("{0}:0: {1}")]
    Clip(String, String),
    #[error("{0}:0: no clip of at least {1} frames (at the model's rate) to evaluate")]
    Nothing(String, usize),
    #[error("--gaps: {0}")]
    Gap(String),
}

pub struct InbetweenArgs {
    pub mode: Mode,
    pub gaps: Vec<usize>,
    pub max_windows: usize,
    /// None: each start's own schedule.
    pub iters: Option<usize>,
    pub start: crate::edit::inbetween::Start,
    /// None: each start's own.
    pub root_iters: Option<usize>,
    /// None: [`crate::edit::inbetween::ROOT_GRADIENT_EVERY`].
    pub root_gradient_every: Option<usize>,
    /// Re-time the root path by the stance foot (`edit::plant`).
    pub plant_root: bool,
    /// [`crate::edit::inbetween::InbetweenConfig::foot_cleanup`].
    pub foot_cleanup: bool,
    /// [`crate::edit::inbetween::InbetweenConfig::reverse_backward`].
    pub reverse_backward: bool,
    /// Long spans of this many frames (keyframe mode), else one window.
    pub span: Option<usize>,
}

/// Every readable clip of `dir` (sorted by name) at the model's rate.
fn clips(prior: &Prior, dir: &Path) -> Result<Vec<(String, Motion)>, TaskEvalError> {
    let mut files = dataset::list_bvh(dir)?;
    files.sort();
    let mut out = Vec::new();
    for f in &files {
        let m = match bvh::load(f) {
            Ok(m) => m,
            Err(e) => {
                eprintln!("warning: skipped {e}");
                continue;
            }
        };
        prior.check(&m).map_err(|e| TaskEvalError::Clip(f.display().to_string(), e.to_string()))?;
        let m = if (m.fps - prior.meta.fps).abs() > 1e-3 { m.resample(prior.meta.fps) } else { m };
        let name = f.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        out.push((name, m));
    }
    Ok(out)
}

/// Loads the clips of `dir` at the model's rate and picks the windows.
fn windows(prior: &Prior, dir: &Path, len: usize, max: usize) -> Result<Vec<(String, Motion)>, TaskEvalError> {
    let out = pick_windows(&clips(prior, dir)?, len, max);
    if out.is_empty() {
        return Err(TaskEvalError::Nothing(dir.display().to_string(), len));
    }
    Ok(out)
}

/// Non-overlapping `len`-frame windows, up to `max`, taken round-robin over the clips.
fn pick_windows<'a>(clips: impl IntoIterator<Item = &'a (String, Motion)>, len: usize, max: usize) -> Vec<(String, Motion)> {
    let per_clip: Vec<Vec<(String, Motion)>> =
        clips.into_iter().map(|(name, m)| (0..m.frames() / len).map(|k| (format!("{name}@{}", k * len), m.slice(k * len, (k + 1) * len))).collect()).collect();
    let mut out = Vec::new();
    let mut round = 0;
    while out.len() < max && per_clip.iter().any(|c| c.len() > round) {
        for c in &per_clip {
            if let Some(w) = c.get(round)
                && out.len() < max
            {
                out.push(w.clone());
            }
        }
        round += 1;
    }
    out
}

/// Bootstrap replicates behind `fid_ci` / `fs_ci`.
const BOOTSTRAP: usize = 200;

/// The 2.5th and 97.5th percentiles of `values`, moved by `shift`.
fn interval(mut values: Vec<f64>, shift: f64) -> [f64; 2] {
    values.sort_by(f64::total_cmp);
    let at = |q: f64| values.get(((values.len().saturating_sub(1)) as f64 * q).round() as usize).copied().unwrap_or(f64::NAN);
    [(at(0.025) - shift).max(0.0), at(0.975) - shift]
}

/// The median of `values`.
fn median(values: &[f64]) -> f64 {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

/// FID(results, truth) with 95 % bootstrap intervals of it and of the mean
/// of `fs_each`, resampling windows (each result with its ground truth). A
/// resampled set repeats windows, which biases a finite-sample FID upward
/// (the percentiles of the replicates can miss the estimate itself), so the
/// FID interval is the replicates' spread moved to centre on the estimate:
/// their percentiles less (their median − the estimate).
fn fid_with_intervals(ex: &Extractor, results: &[Motion], truth: &[Motion], fs_each: &[f64], seed: u64) -> Result<(f64, [f64; 2], [f64; 2]), TaskEvalError> {
    use rand::{Rng, SeedableRng};
    // Each motion's window features, once: the estimate and every replicate draw from them.
    let per = |ms: &[Motion]| -> Result<Vec<Vec<Vec<f64>>>, TaskEvalError> { ms.iter().map(|m| Ok(ex.features(&[m])?)).collect() };
    let (fr, ft) = (per(results)?, per(truth)?);
    let fid_of = |idx: &mut dyn Iterator<Item = usize>| {
        let (mut a, mut b) = (Vec::new(), Vec::new());
        for i in idx {
            a.extend(fr[i].iter().cloned());
            b.extend(ft[i].iter().cloned());
        }
        fid::distance(&a, &b)
    };
    let n = results.len();
    let fid = fid_of(&mut (0..n));
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let (mut fids, mut fss) = (Vec::with_capacity(BOOTSTRAP), Vec::with_capacity(BOOTSTRAP));
    for _ in 0..BOOTSTRAP {
        let idx: Vec<usize> = (0..n).map(|_| rng.gen_range(0..n)).collect();
        fids.push(fid_of(&mut idx.iter().copied()));
        fss.push(idx.iter().map(|&i| fs_each[i]).sum::<f64>() / n.max(1) as f64);
    }
    let shift = median(&fids) - fid;
    Ok((fid, interval(fids, shift), interval(fss, 0.0)))
}

pub fn inbetween(prior: &Prior, ex: &Extractor, dir: &Path, args: &InbetweenArgs, progress: bool) -> Result<InbetweenReport, TaskEvalError> {
    let len = args.span.map_or(prior.window(), |s| s + 1);
    if args.span.is_some() && args.mode == Mode::Clip {
        return Err(TaskEvalError::Gap("--span is for keyframe mode".into()));
    }
    for &g in &args.gaps {
        let ok = match args.mode {
            Mode::Keyframe => g >= 1 && g < len,
            Mode::Clip => g >= 1 && g + 4 <= len,
        };
        if !ok {
            return Err(TaskEvalError::Gap(format!("{g} frames does not fit a {len}-frame window")));
        }
    }
    let wins = windows(prior, dir, len, args.max_windows)?;
    let refs: Vec<&Motion> = wins.iter().map(|w| &w.1).collect();
    let feet = FootConfig::detect(&refs, prior.meta.features.up);
    let cm = metrics::units_to_cm(&wins[0].1);
    let cancel = AtomicBool::new(false);
    let bar = if progress { indicatif::ProgressBar::new((wins.len() * args.gaps.len()) as u64) } else { indicatif::ProgressBar::hidden() };
    let mut rows = Vec::new();
    let mut fs_gt = Vec::new();
    let mut seams = Vec::new();
    let methods: &[Method] = match args.mode {
        Mode::Keyframe => &[Method::Nemf, Method::Slerp],
        Mode::Clip => &[Method::Nemf, Method::Slerp, Method::Inertialization],
    };
    for &gap in &args.gaps {
        let mut results: Vec<Vec<Motion>> = vec![Vec::new(); methods.len()];
        let mut fs: Vec<f64> = vec![0.0; methods.len()];
        let mut fs_each: Vec<Vec<f64>> = vec![Vec::new(); methods.len()];
        let mut pos: Vec<f64> = vec![0.0; methods.len()];
        let mut truth = Vec::new();
        let (mut kraw, mut kfix, mut gt_fs) = (0.0, 0.0, 0.0);
        let mut ratios: Vec<(f64, f64)> = Vec::new();
        let mut per_span = 1;
        for (name, w) in &wins {
            bar.inc(1);
            let (keys, span): (Vec<usize>, (usize, usize)) = match args.mode {
                Mode::Keyframe => {
                    let keys: Vec<usize> = (0..len).step_by(gap).collect();
                    let last = *keys.last().expect("frame 0 is a key");
                    (keys, (0, last))
                }
                Mode::Clip => {
                    let s = (len - gap) / 2;
                    ((0..s).chain(s + gap..len).collect(), (s - 1, s + gap))
                }
            };
            let end = keys[keys.len() - 1] + 1;
            let gt = w.slice(0, end);
            let cfg = InbetweenConfig {
                fps: prior.meta.fps,
                alternatives: 1,
                start: args.start,
                plant_root: args.plant_root,
                foot_cleanup: args.foot_cleanup,
                reverse_backward: args.reverse_backward,
                ..InbetweenConfig::default()
            }
            .iterations(args.iters)
            .root_iterations(args.root_iters)
            .root_gradient(args.root_gradient_every);
            let kk: Vec<Key> = keys.iter().map(|&f| Key::full(f)).collect();
            let r = crate::edit::tasks::inbetween(prior, &gt, None, &kk, &cfg, &cancel, &mut |_| {})
                .map_err(|e| TaskEvalError::Clip(name.clone(), e.to_string()))?;
            kraw += r.solutions[0].key_err_deg_raw as f64;
            kfix += r.solutions[0].key_err_deg as f64;
            let nemf = r.splice(&gt, 0);
            if args.span.is_some() {
                let max_span = prior.window() - 1;
                let overlap = (crate::edit::chain::MIN_OVERLAP_S * prior.meta.fps).round() as usize;
                if let Ok(plan) = crate::edit::long::plan(&keys, max_span, overlap) {
                    per_span = plan.len();
                    let joins: Vec<(usize, usize)> = plan.windows(2).map(|p| (keys[p[1].0], keys[p[0].1])).collect();
                    ratios.push((seam_ratio(&nemf, &joins), seam_ratio(&gt, &joins)));
                }
            }
            let slerp = match args.mode {
                Mode::Keyframe => baselines::slerp_inbetween(&gt, &keys),
                Mode::Clip => baselines::slerp_gap(&gt, span.0, gap),
            }
            .map_err(|e| TaskEvalError::Clip(name.clone(), e.to_string()))?;
            let mut outs = vec![nemf, slerp];
            if args.mode == Mode::Clip {
                outs.push(baselines::inertialize_gap(&gt, span.0, gap).map_err(|e| TaskEvalError::Clip(name.clone(), e.to_string()))?);
            }
            for (i, m) in outs.into_iter().enumerate() {
                let f = metrics::foot_skating(&m.slice(span.0, span.1 + 1), &feet, cm) as f64;
                fs[i] += f;
                fs_each[i].push(f);
                pos[i] += mean_position_error(&m.slice(span.0, span.1 + 1), &gt.slice(span.0, span.1 + 1)) as f64 * cm as f64;
                results[i].push(m);
            }
            gt_fs += metrics::foot_skating(&gt.slice(span.0, span.1 + 1), &feet, cm) as f64;
            truth.push(gt);
        }
        let n = wins.len() as f64;
        for (i, &method) in methods.iter().enumerate() {
            let (fid, fid_ci, fs_ci) = fid_with_intervals(ex, &results[i], &truth, &fs_each[i], gap as u64)?;
            let (raw, fixed) = if method == Method::Nemf { (Some(kraw / n), Some(kfix / n)) } else { (None, None) };
            rows.push(Row {
                method,
                gap,
                fid,
                fs: fs[i] / n,
                pos_err_cm: pos[i] / n,
                windows: wins.len(),
                fid_ci,
                fs_ci,
                key_err_deg_raw: raw,
                key_err_deg: fixed,
            });
        }
        fs_gt.push((gap, gt_fs / n));
        if !ratios.is_empty() {
            let k = ratios.len() as f64;
            seams.push(SeamRow {
                gap,
                windows_per_span: per_span,
                nemf_ratio_mean: ratios.iter().map(|r| r.0).sum::<f64>() / k,
                nemf_ratio_max: ratios.iter().map(|r| r.0).fold(0.0, f64::max),
                truth_ratio_mean: ratios.iter().map(|r| r.1).sum::<f64>() / k,
            });
        }
    }
    bar.finish_and_clear();
    Ok(InbetweenReport { mode: if args.mode == Mode::Keyframe { "keyframe" } else { "clip" }, rows, fs_ground_truth: fs_gt, seams })
}

#[derive(Debug, Serialize)]
pub struct SampleReport {
    pub n: usize,
    pub frames: usize,
    pub fid: f64,
    pub diversity: f64,
    pub fs: f64,
    /// The same measures for the real windows the FID is taken against
    /// (the shipped training-set statistics, or `--data`).
    pub reference: &'static str,
    /// With `--data`: FID between the two clip halves of DIR with the same
    /// sample sizes as `fid` (the floor a perfect model would reach).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub data_fid: Option<f64>,
    /// With `--data`: the real windows' foot skating (same contacts as `fs`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub data_fs: Option<f64>,
    /// With `--data`: the diversity of DIR's own 128-frame windows.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub data_diversity: Option<f64>,
}

/// Component-wise mean of feature vectors.
fn mean(v: &[Vec<f64>]) -> Vec<f64> {
    let d = v.first().map_or(0, |f| f.len());
    (0..d).map(|k| v.iter().map(|f| f[k]).sum::<f64>() / v.len() as f64).collect()
}

/// How many samples of what length, from which codes.
pub struct SampleArgs {
    pub n: usize,
    pub frames: usize,
    pub seed: u64,
    pub from: crate::edit::sample::SampleFrom,
}

/// Frames between the starts of the overlapping 64-frame windows FID is taken over.
pub const FID_STRIDE: usize = 16;

/// FID, Diversity and FS of random samples.
///
/// FID is taken over the 64-frame windows starting every [`FID_STRIDE`]
/// frames of every sample. With `data`, its reference is DIR's own clips,
/// split by clip (alternately, in name order) into halves A and B, with the
/// same number of windows on the compared side: `fid` is the mean of
/// FID(samples, B) and FID(other samples, A), and `data_fid` is the mean of
/// FID(A, B) and FID(B, A) — so the floor is measured between real motions
/// that share no clip, with the same sample sizes (a finite-sample FID is
/// biased upward, by the same amount for both). Without `data`, FID is
/// against the shipped training-set statistics (non-overlapping windows).
/// Diversity as in the paper: 20 rounds of 100 samples (fewer when `n` <
/// 100), a sample's feature being the mean of its windows'; FS over all
/// samples, with foot contacts measured from each foot's resting height in
/// the real windows (`data`) or, without them, in the samples.
pub fn sample(prior: &Prior, ex: &Extractor, args: &SampleArgs, data: Option<&Path>, progress: bool) -> Result<SampleReport, TaskEvalError> {
    let SampleArgs { n, frames, seed, from } = *args;
    use rand::SeedableRng;
    use rand::seq::SliceRandom;
    let bar = if progress { indicatif::ProgressBar::new(n as u64) } else { indicatif::ProgressBar::hidden() };
    let mut motions = Vec::with_capacity(n);
    for i in 0..n {
        bar.inc(1);
        motions.push(
            crate::edit::sample::sample_from(prior, frames, prior.meta.fps, seed.wrapping_mul(1_000_003).wrapping_add(i as u64), from)
                .map_err(|e| TaskEvalError::Clip("sample".into(), e.to_string()))?,
        );
    }
    bar.finish_and_clear();
    let refs: Vec<&Motion> = motions.iter().collect();
    let data_clips = match data {
        Some(dir) => {
            let c = clips(prior, dir)?;
            if c.iter().all(|(_, m)| m.frames() < frames) {
                return Err(TaskEvalError::Nothing(dir.display().to_string(), frames));
            }
            Some(c)
        }
        None => None,
    };
    let real_windows = data_clips.as_deref().map(|c| pick_windows(c, frames, usize::MAX));
    let real_motions: Vec<&Motion> = real_windows.iter().flatten().map(|(_, m)| m).collect();
    // The feet's resting heights come from real motion (the model's rest
    // template has the training rig's bind pose, not a standing one).
    let feet = FootConfig::detect(if real_motions.is_empty() { &refs } else { &real_motions }, prior.meta.features.up);
    let cm = prior.meta.cm_per_unit;
    let mean_fs = |ms: &[&Motion]| ms.iter().map(|m| metrics::foot_skating(m, &feet, cm) as f64).sum::<f64>() / ms.len().max(1) as f64;
    let fs = mean_fs(&refs);
    let data_fs = (!real_motions.is_empty()).then(|| mean_fs(&real_motions));
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    // Diversity over per-motion features (the mean of a motion's windows).
    let per_motion: Vec<Vec<f64>> = refs.iter().map(|m| ex.features(&[*m]).map(|w| mean(&w))).collect::<Result<_, _>>()?;
    let diversity_of = |feats: &[Vec<f64>], rng: &mut rand_chacha::ChaCha8Rng, salt: u64| {
        let per = feats.len().min(100);
        let rounds = 20;
        let mut d = 0.0;
        for r in 0..rounds {
            let mut idx: Vec<usize> = (0..feats.len()).collect();
            idx.shuffle(rng);
            let pick: Vec<Vec<f64>> = idx[..per].iter().map(|&i| feats[i].clone()).collect();
            d += fid::diversity(&pick, 1, seed.wrapping_add(salt + r as u64));
        }
        d / rounds as f64
    };
    let diversity = diversity_of(&per_motion, &mut rng, 0);
    let mut sample_windows = ex.features_every(&refs, FID_STRIDE)?;
    sample_windows.shuffle(&mut rng);
    let (fid, reference, data_fid, data_diversity) = match &data_clips {
        Some(c) => {
            // Real motions in the samples' unit: `frames`-frame windows of
            // the clips, each clip's windows all in one half.
            let half = |parity: usize| -> Result<Vec<Vec<f64>>, TaskEvalError> {
                let wins = pick_windows(c.iter().skip(parity).step_by(2), frames, usize::MAX);
                Ok(ex.features_every(&wins.iter().map(|(_, m)| m).collect::<Vec<_>>(), FID_STRIDE)?)
            };
            let (mut a, mut b) = (half(0)?, half(1)?);
            if a.len() < 2 || b.len() < 2 || sample_windows.len() < 4 {
                return Err(TaskEvalError::Nothing(data.map(|d| d.display().to_string()).unwrap_or_default(), 2 * crate::eval::fid::WINDOW));
            }
            a.shuffle(&mut rng);
            b.shuffle(&mut rng);
            // The compared side has as many windows as the smaller of the
            // half and half the samples, for samples and data alike.
            let m = a.len().min(b.len()).min(sample_windows.len() / 2);
            let (s1, s2) = sample_windows.split_at(sample_windows.len() / 2);
            let fid = 0.5 * (fid::distance(&s1[..m], &b) + fid::distance(&s2[..m], &a));
            let data_fid = 0.5 * (fid::distance(&a[..m], &b) + fid::distance(&b[..m], &a));
            let real: Vec<Vec<f64>> = real_motions.iter().map(|m| ex.features(&[*m]).map(|w| mean(&w))).collect::<Result<_, _>>()?;
            let data_div = (real.len() >= 4).then(|| diversity_of(&real, &mut rng, 100));
            (fid, "data (clip halves)", Some(data_fid), data_div)
        }
        None => {
            let (mu, cov) = fid::stats(&ex.features_every(&refs, fid::WINDOW)?);
            (fid::frechet(&mu, &cov, &ex.meta.reference_mean, &ex.meta.reference_cov), "shipped training-set statistics (64-frame windows)", None, None)
        }
    };
    Ok(SampleReport { n, frames, fid, diversity, fs, reference, data_fid, data_diversity, data_fs })
}
