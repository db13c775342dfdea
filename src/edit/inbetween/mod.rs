//! Sparse-keyframe in-betweening by test-time optimisation of z.
//!
//! Energy (paper §3.3): λ_rot L_rot + λ_ori L_ori + λ_pos L_pos on the keyed
//! times only — the decoder is continuous in t, so each iteration evaluates
//! it at the K keys, not at every frame. The global motion predictor stays
//! out of the loop: after optimising, the full motion is decoded once, the
//! predictor gives the root path, and a smooth residual correction makes
//! every key exact (rotations and root positions blended between keys with
//! smoothstep weights, so the correction has zero slope at each key: no pops).

use std::sync::atomic::AtomicBool;

use candle_core::{Device, Tensor};
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};

pub mod cache;
mod config;
mod correct;
mod key_energy;
pub mod reverse;
mod root_stage;
mod types;
mod weights;

pub use cache::WindowCache;
pub use config::{InbetweenConfig, POLISH_ROOT_ITERS, ROOT_GRADIENT_EVERY, ROOT_ITERS, Start, WARM_ITERS};
use correct::{correct, key_errors};
use root_stage::RootStage;
pub use types::{Inbetween, InbetweenError, Key, Solution, WarmStart, splice_span};
use weights::{key_mask, key_weights};

use crate::edit::baselines::slerp_inbetween;
use crate::edit::tto::{self, Progress, Stage, Term, TtoConfig};
use crate::model::loss::Kinematics;
use crate::model::ops::sixd_to_mat;
use crate::model::prior::Prior;
use crate::motion::features::{Decomposed, ancestors};
use crate::motion::rotation::quat_to_6d;
use crate::motion::skeleton::Motion;

/// In-betweening of one model window (the keys span at most 4.23 s) on the
/// prior's own skeleton; `edit::tasks::inbetween` is the entry for any span
/// and any rig.
pub fn inbetween_window(
    prior: &Prior,
    clip: &Motion,
    keys: &[Key],
    cfg: &InbetweenConfig,
    cancel: &AtomicBool,
    on_progress: &mut dyn FnMut(&Progress),
) -> Result<Inbetween, InbetweenError> {
    if let Some((back, back_keys)) = reverse::played_backwards(prior, clip, keys, cfg) {
        let mut r = solve_window(prior, &back, &back_keys, cfg, cancel, &mut |p| on_progress(&reverse::marked(p)))?;
        reverse::forwards_again(&mut r, clip.frames());
        return Ok(r);
    }
    solve_window(prior, clip, keys, cfg, cancel, on_progress)
}

fn solve_window(
    prior: &Prior,
    clip: &Motion,
    keys: &[Key],
    cfg: &InbetweenConfig,
    cancel: &AtomicBool,
    on_progress: &mut dyn FnMut(&Progress),
) -> Result<Inbetween, InbetweenError> {
    prior.check(clip)?;
    let mut keys = keys.to_vec();
    keys.sort_by_key(|k| k.frame);
    keys.dedup_by_key(|k| k.frame);
    if keys.len() < 2 {
        return Err(InbetweenError::TooFewKeys(keys.len()));
    }
    let n = clip.frames();
    let nj = clip.joints();
    for k in &keys {
        if k.frame >= n {
            return Err(InbetweenError::KeyOutside(k.frame, n));
        }
        if let Some(js) = &k.joints
            && let Some(&bad) = js.iter().find(|&&j| j >= nj)
        {
            return Err(InbetweenError::BadJoint(k.frame, bad, nj));
        }
    }
    let (k0, k1) = (keys[0].frame, keys[keys.len() - 1].frame);
    let span_s = (k1 - k0) as f32 / clip.fps;
    let max_s = prior.window_seconds();
    if span_s > max_s + 1e-4 {
        return Err(InbetweenError::SpanTooLong(span_s, max_s));
    }
    let fcfg = &prior.meta.features;
    let up = fcfg.up;
    let seg = clip.slice(k0, k1 + 1);
    let mut gt = Decomposed::from_motion(&seg, fcfg);
    let world0 = Decomposed::from_motion(&seg.slice(0, 1), fcfg);
    gt.canonicalize(up);
    let key_idx: Vec<usize> = keys.iter().map(|k| k.frame - k0).collect();
    let key_t: Vec<f32> = key_idx.iter().map(|&i| i as f32 / clip.fps).collect();
    let anc = ancestors(&clip.skeleton, fcfg.root);
    let body: Vec<usize> = (0..nj).filter(|j| !anc.contains(j)).collect();

    // Initialisation: the key encoder's codes of the SLERP in-between of the
    // keys and where they are, or the VAE's code of that SLERP.
    let slerp = slerp_inbetween(&seg, &key_idx)?;
    let slerp30 = slerp.resample(prior.meta.fps);
    let (w, _) = crate::motion::dataset::window(&slerp30, 0, slerp30.frames(), prior.window(), fcfg);
    let learned = match cfg.start {
        Start::Learned => prior.encode_keys(&w, &key_mask(prior, &keys, &key_t)).transpose()?,
        Start::Slerp => None,
    };
    let from_encoder = learned.is_some();
    let (zl0, zg0, schedule) = match learned {
        Some((zl, zg)) => (zl, zg, &cfg.polish),
        None => {
            let (zl, zg) = prior.encode(std::slice::from_ref(&w))?;
            (zl, zg, &cfg.tto)
        }
    };

    // A key deep inside a run of keys (the given context of a clip
    // in-between) says little about the frames being filled: weight each
    // key by its distance to the nearest unkeyed frame of the span, so the
    // code spends its capacity on the context next to the gap. Sparse keys
    // all sit next to unkeyed frames and keep weight 1. Keys whose weight
    // is negligible leave the energy (the correction still hits them).
    let weights = key_weights(&key_idx, k1 - k0 + 1);
    let active: Vec<usize> = (0..keys.len()).filter(|&i| weights[i] >= 1e-3).collect();

    // Targets at the active keys, as tensors.
    let kk = active.len();
    let dev = Device::Cpu;
    let gl = &gt.local;
    let kl: Vec<f32> = active
        .iter()
        .flat_map(|&a| {
            let i = key_idx[a];
            (0..nj).flat_map(move |j| quat_to_6d(gl[i * nj + j]))
        })
        .collect();
    let ko: Vec<f32> = active.iter().flat_map(|&a| quat_to_6d(gt.root_orient[key_idx[a]])).collect();
    let key_local = sixd_to_mat(&Tensor::from_vec(kl, (kk, nj, 6), &dev)?)?;
    let key_orient = sixd_to_mat(&Tensor::from_vec(ko, (kk, 6), &dev)?)?;
    let kin = Kinematics::new(&clip.skeleton, fcfg, prior.meta.cm_per_unit)?;
    let key_pos = kin.positions(&key_local)?;
    // Weighted masks over (key, joint): which rotations/positions each key constrains.
    let mut mask = vec![0f32; kk * nj];
    let mut ori_mask = vec![0f32; kk];
    for (i, &a) in active.iter().enumerate() {
        let w = weights[a];
        match &keys[a].joints {
            None => {
                for &j in &body {
                    mask[i * nj + j] = w;
                }
                ori_mask[i] = w;
            }
            Some(js) => {
                for &j in js {
                    mask[i * nj + j] = w;
                    if j == fcfg.root {
                        ori_mask[i] = w;
                    }
                }
            }
        }
    }
    let msum = mask.iter().sum::<f32>().max(1.0);
    let osum = ori_mask.iter().sum::<f32>();
    let times: Vec<f32> = active.iter().map(|&a| prior.t_of(key_t[a])).collect();
    let rows = |t: &Tensor| -> candle_core::Result<Vec<[f32; 9]>> {
        let v: Vec<f32> = t.flatten_all()?.to_vec1()?;
        Ok(v.chunks_exact(9).map(|c| std::array::from_fn(|i| c[i])).collect())
    };
    let kp: Vec<f32> = key_pos.flatten_all()?.to_vec1()?;
    let kin_offsets: Vec<f32> = kin.offsets.flatten_all()?.to_vec1()?;
    let targets = std::sync::Arc::new(key_energy::KeyTargets {
        keys: kk,
        joints: nj,
        parents: kin.parents.clone(),
        root: kin.root,
        skip: kin.skip.clone(),
        offsets: kin_offsets.chunks_exact(3).map(|c| glam::Vec3::new(c[0], c[1], c[2])).collect(),
        local: rows(&key_local)?,
        pos: kp.chunks_exact(3).map(|c| glam::Vec3::new(c[0], c[1], c[2])).collect(),
        orient: rows(&key_orient)?,
        mask,
        msum,
        ori_mask,
        osum,
    });
    let energy = |zl: &Tensor, zg: &Tensor| -> candle_core::Result<Vec<Term>> {
        let t = key_energy::terms(&targets, &prior.decode_rows_for_optimisation(&times, zl, zg)?)?;
        let mut terms = vec![
            Term { name: "rot", weight: crate::model::loss::LAMBDA_ROT, value: t.get(0)? },
            Term { name: "pos", weight: crate::model::loss::LAMBDA_POS, value: t.get(1)? },
        ];
        if osum > 0.0 {
            terms.push(Term { name: "ori", weight: crate::model::loss::LAMBDA_ORI, value: t.get(2)? });
        }
        Ok(terms)
    };

    // A warm start (the codes of the answer this one replaces) where it fits
    // the new keys better than the fresh start.
    let warm = match &cfg.warm {
        Some(w) if w.span_frames == k1 - k0 && (w.fps - clip.fps).abs() < 1e-3 && w.z_l.dims() == zl0.dims() && w.z_g.dims() == zg0.dims() => {
            let (ew, e0) = (tto::value(&energy, &w.z_l, &w.z_g)?, tto::value(&energy, &zl0, &zg0)?);
            (ew.is_finite() && ew < e0).then(|| (w.z_l.clone(), w.z_g.clone()))
        }
        _ => None,
    };
    let warm_started = warm.is_some();
    let (zl0, zg0, schedule) = match warm {
        Some((zl, zg)) => (zl, zg, &cfg.warm_polish),
        None => (zl0, zg0, schedule),
    };
    let root_iters = if from_encoder || warm_started { cfg.polish_root_iters } else { cfg.root_iters };
    let root_stage =
        if root_iters > 0 && prior.gmp.is_some() && keys.iter().any(|k| k.root) { Some(RootStage::new(prior, &gt, &keys, &key_idx, &key_t)?) } else { None };
    // Feet planted on one spot at two neighbouring keys stay planted between them.
    let feet = crate::rig::feet::FootConfig::detect(&[&seg], up);
    let cm = crate::motion::units::units_to_cm(&seg);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(cfg.seed);
    let answers = cfg.alternatives.max(1);
    // At least the last answer runs.
    let first = cfg.first_answer.min(answers - 1);
    // Every answer's start, drawn in answer order (so a run that skips the
    // first answers gives the same alternatives as one that does not).
    let mut starts = Vec::with_capacity(answers);
    for a in 0..answers {
        starts.push(if a == 0 {
            (zl0.clone(), zg0.clone())
        } else {
            let mut noise = |t: &Tensor| -> candle_core::Result<Tensor> {
                let v: Vec<f32> = (0..t.elem_count()).map(|_| cfg.sigma * <StandardNormal as Distribution<f32>>::sample(&StandardNormal, &mut rng)).collect();
                t + Tensor::from_vec(v, t.shape(), &dev)?
            };
            (noise(&zl0)?, noise(&zg0)?)
        });
    }
    // From the key encoder's start the alternatives are refined briefly:
    // the polish alone, without the (ten times dearer) root stage; the key
    // correction still puts the root on its keys.
    let root_for = |a: usize| root_stage.as_ref().filter(|_| a == 0 || !(from_encoder || warm_started));
    let root_iters_of = |a: usize| if root_for(a).is_some() { root_iters } else { 0 };
    let per_answer = |a: usize| schedule.iters + root_iters_of(a);
    let before = |a: usize| (first..a).map(per_answer).sum::<usize>();
    let all_iters = before(answers);
    // One answer: main solve, root stage, decode at the requested rate, the
    // correction that makes the keys exact, back to the clip's world frame.
    let solve = |a: usize, on_progress: &mut dyn FnMut(&Progress)| -> Result<Solution, InbetweenError> {
        let (zl, zg) = &starts[a];
        let main = Stage { name: "main solve", iters: schedule.iters, answer: a, answers, done_before: before(a), total: all_iters, ..Stage::default() };
        let mut r = tto::optimise(zl, zg, schedule, &energy, cancel, &mut tto::in_stage(main, on_progress))?;
        let mut non_finite_at = r.outcome.non_finite_at();
        if let Some(stage2) = root_for(a).filter(|_| non_finite_at.is_none()) {
            let two = TtoConfig { iters: root_iters, lr: 0.02, milestones: vec![], ..schedule.clone() };
            // L_trans exact at every `every`th iteration, linear about it
            // between; the energy's calls count the iterations (the last
            // call, the final step's score, takes no new gradient).
            let every = cfg.root_gradient_every;
            let calls = std::cell::Cell::new(0usize);
            let linear = std::cell::RefCell::new(None::<root_stage::LinearTrans>);
            let energy2 = |zl: &Tensor, zg: &Tensor| -> candle_core::Result<Vec<Term>> {
                let mut t = energy(zl, zg)?;
                if every <= 1 {
                    t.push(stage2.term(zl, zg)?);
                    return Ok(t);
                }
                let c = calls.replace(calls.get() + 1);
                let mut held = linear.borrow_mut();
                let lin = match held.take() {
                    Some(l) if !c.is_multiple_of(every) || c >= root_iters => l,
                    _ => stage2.linearise(zl, zg)?,
                };
                t.push(lin.term(zl, zg)?);
                *held = Some(lin);
                Ok(t)
            };
            let root = Stage { name: "root path", iters: root_iters, done_before: main.done_before + schedule.iters, ..main };
            let r2 = tto::optimise(&r.z_l, &r.z_g, &two, &energy2, cancel, &mut tto::in_stage(root, on_progress))?;
            r.history.extend(r2.history);
            if let Some(i) = r2.outcome.non_finite_at() {
                non_finite_at = Some(schedule.iters + i);
            }
            r = tto::TtoResult { history: r.history, iters: r.iters + r2.iters, ..r2 };
        }
        let frames = (span_s * cfg.fps + 1e-3).floor() as usize + 1;
        let mut d = prior.decode(&r.z_l, &r.z_g, frames, cfg.fps)?.remove(0);
        let (raw_deg, raw_root) = key_errors(&d, &gt, &keys, &key_idx, &key_t, cfg.fps, &body, fcfg.root);
        correct(&mut d, &gt, &keys, &key_idx, &key_t, &body, fcfg);
        let (deg, root) = key_errors(&d, &gt, &keys, &key_idx, &key_t, cfg.fps, &body, fcfg.root);
        // Back to the clip's world frame.
        let h0 = world0.heading[0];
        let p0 = world0.root_pos[0] - up * up.dot(world0.root_pos[0]);
        for f in 0..d.frames {
            d.root_orient[f] = (h0 * d.root_orient[f]).normalize();
            d.heading[f] = (h0 * d.heading[f]).normalize();
            d.root_pos[f] = h0 * d.root_pos[f] + p0;
        }
        let mut span = d.to_motion(&seg, fcfg);
        // The frames of the keys `pick` chooses (the span's length never changes below).
        let nf = span.frames();
        let frames_of = |pick: fn(&Key) -> bool| -> Vec<usize> {
            keys.iter().zip(&key_t).filter(|(k, _)| pick(k)).map(|(_, &t)| correct::frame_at(t, cfg.fps, nf)).collect()
        };
        if cfg.plant_root {
            crate::edit::plant::plant_root(&mut span, fcfg.root, &frames_of(|k| k.root), &feet, cm);
        }
        if cfg.lock_planted_feet {
            crate::edit::footlock::lock_between_keys(&mut span, &frames_of(|k| k.joints.is_none()), &feet, cm);
        }
        if cfg.foot_cleanup {
            span = crate::edit::footlock::clean(&span, &feet, cm, &Default::default(), &frames_of(|_| true));
        }
        Ok(Solution {
            span,
            energy: r.loss,
            iters: r.iters,
            key_err_deg_raw: raw_deg,
            key_err_deg: deg,
            key_err_root_raw: raw_root,
            key_err_root: root,
            history: r.history,
            non_finite_at,
            codes: WarmStart { span_frames: k1 - k0, fps: clip.fps, z_l: r.z_l.clone(), z_g: r.z_g.clone() },
            warm_started,
        })
    };
    // The answers are independent: on all cores at once, with one progress
    // bar over all of them (each report says how far all answers are).
    let todo: Vec<usize> = (first..answers).collect();
    let mut progress = vec![0usize; answers];
    let mut merged = |p: &Progress| {
        let a = p.stage.answer.min(answers - 1);
        let base = before(a);
        progress[a] = p.stage.done_before.saturating_sub(base) + p.iter;
        let stage = Stage { done_all: Some(progress.iter().sum()), ..p.stage };
        on_progress(&Progress { stage, ..p.clone() });
    };
    let mut done = crate::parallel::run_pieces(&todo, cancel, &mut merged, &solve);
    if done.is_empty() {
        // Cancelled before any answer started: the start itself, decoded and corrected.
        done.push((first, solve(first, &mut merged)));
    }
    done.sort_by_key(|(a, _)| *a);
    let mut solutions = Vec::with_capacity(done.len());
    for (_, s) in done {
        solutions.push(s?);
    }
    solutions.sort_by(|a, b| a.energy.total_cmp(&b.energy));
    Ok(Inbetween { solutions, first: k0, last: k1 })
}
