//! Re-navigation (paper §3.3): the reference motion walks a new floor path
//! in its own style. Energy = λ_sim soft-DTW between canonical joint
//! positions + λ_traj L1 between the root path and the drawn path + λ_angle
//! soft-DTW on the facing-vs-tangent angle (0.5, 1, 1). z_l starts from the
//! reference's code, z_g from the code of the reference turned along the
//! path (the paper starts it at zero); the root path comes from the global
//! motion predictor inside the loop, integrated differentiably.

use std::sync::atomic::AtomicBool;

use candle_core::{Device, Tensor};
use glam::{Quat, Vec3};

use super::root_path::RootPath;
use super::softdtw::{soft_dtw, sq_dist};
use super::tto::{self, Progress, Term, TtoConfig};
use crate::model::loss::Kinematics;
use crate::model::ops::sixd_to_mat;
use crate::model::prior::{Prior, PriorError};
use crate::motion::features::{Decomposed, FeatureConfig};
use crate::motion::skeleton::Motion;

#[derive(Debug, thiserror::Error)]
pub enum RenavError {
    #[error("path needs at least 2 points, got {0}")]
    TooFewPoints(usize),
    #[error("path point {0} is not finite")]
    NonFinite(usize),
    #[error("path has {0} points; at most {MAX_PATH_POINTS} are accepted")]
    TooManyPoints(usize),
    #[error("path point {0} is {1} units from the origin; at most {MAX_PATH_COORD} are accepted")]
    TooFar(usize, f32),
    #[error("path has zero length")]
    ZeroLength,
    #[error("global motion predictor missing beside the model: re-navigation needs it")]
    NoPredictor,
    #[error("the path needs {0} model windows; at most {1} (10 minutes) are solved at once")]
    TooLong(usize, usize),
    #[error(transparent)]
    Prior(#[from] PriorError),
}

impl From<super::root_path::RootPathError> for RenavError {
    fn from(e: super::root_path::RootPathError) -> Self {
        match e {
            super::root_path::RootPathError::NoPredictor => RenavError::NoPredictor,
            super::root_path::RootPathError::Candle(e) => RenavError::Prior(PriorError::Candle(e)),
        }
    }
}

impl From<candle_core::Error> for RenavError {
    fn from(e: candle_core::Error) -> Self {
        RenavError::Prior(PriorError::Candle(e))
    }
}

/// The most points a drawn or loaded path may have (a stroke sampled at
/// 1 kHz for 100 s).
pub const MAX_PATH_POINTS: usize = 100_000;
/// The farthest a path point may lie from the origin, in clip units (10 km in
/// centimetres): farther is a broken file, and lengths stay finite.
pub const MAX_PATH_COORD: f32 = 1e6;

/// Why a path file (`[[x, z], ...]`) was refused; names the file.
#[derive(Debug, thiserror::Error)]
pub enum PathFileError {
    #[error("{0}:{1}: expected [[x, z], ...]: {2}")]
    Json(String, usize, String),
    #[error("{0}:0: {1}")]
    Invalid(String, RenavError),
}

/// Parses and checks a path file; `name` names it in errors.
pub fn path_from_json(bytes: &[u8], name: &str) -> Result<Vec<[f32; 2]>, PathFileError> {
    let pts: Vec<[f32; 2]> = serde_json::from_slice(bytes).map_err(|e| PathFileError::Json(name.into(), e.line(), e.to_string()))?;
    check_path(&pts).map_err(|e| PathFileError::Invalid(name.into(), e))?;
    Ok(pts)
}

/// A path the solver accepts: 2 to [`MAX_PATH_POINTS`] finite points within
/// [`MAX_PATH_COORD`] of the origin.
pub fn check_path(path: &[[f32; 2]]) -> Result<(), RenavError> {
    if path.len() < 2 {
        return Err(RenavError::TooFewPoints(path.len()));
    }
    if path.len() > MAX_PATH_POINTS {
        return Err(RenavError::TooManyPoints(path.len()));
    }
    if let Some(i) = path.iter().position(|p| !(p[0].is_finite() && p[1].is_finite())) {
        return Err(RenavError::NonFinite(i));
    }
    if let Some(i) = path.iter().position(|p| p[0].abs().max(p[1].abs()) > MAX_PATH_COORD) {
        return Err(RenavError::TooFar(i, path[i][0].abs().max(path[i][1].abs())));
    }
    Ok(())
}

/// Iterations of a re-navigation (the studio, the CLI and `bench renav`).
pub const RENAV_ITERS: usize = 140;

/// Iterations from a warm start (the previous re-navigation of the same
/// clip, where it fits the new path better than the steered start): a
/// redrawn path differs from the one solved by the edit alone. On 4
/// validation walks × 3 paths, each path's end then dragged aside by 15 % of
/// its length (`tests/renav_warm.rs`), 80 from the warm start end at energy
/// −0.228 and 1.57 cm from the path (max 1.95) against a fresh solve's
/// −0.227 and 1.69 cm (max 2.13) in 140, in 0.6 of its time; 60 at −0.226
/// and 1.66 cm, 40 at −0.225 and 1.80 cm.
pub const RENAV_WARM_ITERS: usize = 80;

/// Adam's schedule for re-navigation: lr 0.1, halved at 70 % and at 90 % of
/// `iters`. From the steered start ([`steered`]), 140 iterations of it
/// against the earlier 200 from z_g = 0 (halved at half and three
/// quarters), 5 validation walks × 3 drawn paths not used to choose it:
/// energy −0.229 vs −0.213 (lower on 12 of 14), path error 1.10 vs 1.12 cm
/// (max 1.68 vs 2.27).
pub fn tto_schedule(iters: usize) -> TtoConfig {
    TtoConfig { iters, lr: 0.1, decay: 0.5, milestones: vec![iters * 7 / 10, iters * 9 / 10], report_every: 10 }
}

#[derive(Clone, Debug)]
pub struct RenavConfig {
    pub fps: f32,
    pub tto: TtoConfig,
    pub gamma: f64,
    pub lambda_sim: f64,
    pub lambda_traj: f64,
    pub lambda_angle: f64,
    /// Pin the stance foot and lift a dragged one in the result
    /// (`edit::footlock::clean`; the root path, and so `path_err`, untouched).
    pub foot_cleanup: bool,
    /// The codes of the re-navigation this one replaces, one per window:
    /// each window's start where they fit its stretch of the new path better
    /// than the steered start, then [`RenavConfig::warm_iters`] iterations.
    pub warm: Vec<RenavCodes>,
    pub warm_iters: usize,
}

/// The codes one window of a re-navigation ended at.
#[derive(Clone, Debug)]
pub struct RenavCodes {
    pub z_l: Tensor,
    pub z_g: Tensor,
}

impl Default for RenavConfig {
    fn default() -> Self {
        RenavConfig {
            fps: 30.0,
            tto: tto_schedule(RENAV_ITERS),
            gamma: 0.1,
            lambda_sim: 0.5,
            lambda_traj: 1.0,
            lambda_angle: 1.0,
            foot_cleanup: true,
            warm: Vec::new(),
            warm_iters: RENAV_WARM_ITERS,
        }
    }
}

pub struct Renav {
    pub motion: Motion,
    pub energy: f32,
    pub iters: usize,
    /// Mean floor distance between the result's root path and the drawn path (clip units).
    pub path_err: f32,
    /// The energy became NaN/inf at this iteration: the result is the last good code's.
    pub non_finite_at: Option<usize>,
    /// Each window's codes, in path order (the next edit's warm start).
    pub codes: Vec<RenavCodes>,
    /// Windows that started from [`RenavConfig::warm`].
    pub warm_started: usize,
}

/// `n` points spaced evenly along the polyline by arc length.
pub fn resample_path(p: &[[f32; 2]], n: usize) -> Vec<[f32; 2]> {
    let mut acc = vec![0f32];
    for w in p.windows(2) {
        let d = ((w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2)).sqrt();
        acc.push(acc.last().unwrap() + d);
    }
    let total = *acc.last().unwrap();
    (0..n)
        .map(|i| {
            let s = total * i as f32 / (n - 1).max(1) as f32;
            let k = acc.partition_point(|&a| a <= s).clamp(1, p.len() - 1);
            let seg = (acc[k] - acc[k - 1]).max(1e-9);
            let t = ((s - acc[k - 1]) / seg).clamp(0.0, 1.0);
            [p[k - 1][0] + (p[k][0] - p[k - 1][0]) * t, p[k - 1][1] + (p[k][1] - p[k - 1][1]) * t]
        })
        .collect()
}

/// Re-navigation of a clip on the prior's own skeleton;
/// `edit::tasks::renavigate` takes a clip of any rig.
pub fn renavigate(
    prior: &Prior,
    reference: &Motion,
    path: &[[f32; 2]],
    cfg: &RenavConfig,
    cancel: &AtomicBool,
    on_progress: &mut dyn FnMut(&Progress),
) -> Result<Renav, RenavError> {
    prior.check(reference)?;
    check_path(path)?;
    if let Some(r) = long(prior, reference, path, cfg, cancel, on_progress)? {
        return Ok(r);
    }
    renavigate_window(prior, reference, path, cfg, cancel, on_progress)
}

/// The floor distance `r30`'s root covers over its first `t` frames.
fn travel(r30: &Motion, t: usize, root: usize) -> f32 {
    let w = r30.fk();
    (1..t.min(w.frames()))
        .map(|f| {
            let (a, b) = (w.frame_positions(f - 1)[root], w.frame_positions(f)[root]);
            glam::Vec2::new(b.x - a.x, b.z - a.z).length()
        })
        .sum()
}

/// Length of a floor polyline.
fn path_length(p: &[[f32; 2]]) -> f32 {
    p.windows(2).map(|w| ((w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2)).sqrt()).sum()
}

/// The part of polyline `p` between arc lengths `a` and `b`.
fn sub_path(p: &[[f32; 2]], a: f32, b: f32) -> Vec<[f32; 2]> {
    let mut acc = 0f32;
    let mut out = vec![];
    let lerp = |u: [f32; 2], v: [f32; 2], t: f32| [u[0] + (v[0] - u[0]) * t, u[1] + (v[1] - u[1]) * t];
    for w in p.windows(2) {
        let d = ((w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2)).sqrt();
        let (s, e) = (acc, acc + d);
        if e >= a && s <= b && d > 0.0 {
            if out.is_empty() {
                out.push(lerp(w[0], w[1], ((a - s) / d).clamp(0.0, 1.0)));
            }
            if e <= b {
                out.push(w[1]);
            } else {
                out.push(lerp(w[0], w[1], ((b - s) / d).clamp(0.0, 1.0)));
            }
        }
        acc = e;
    }
    out
}

/// A path longer than the reference walks in one window (by a quarter):
/// windows chained along it, each re-navigating the reference along its
/// stretch, every window starting where the previous stands, cross-faded.
fn long(
    prior: &Prior,
    reference: &Motion,
    path: &[[f32; 2]],
    cfg: &RenavConfig,
    cancel: &AtomicBool,
    on_progress: &mut dyn FnMut(&Progress),
) -> Result<Option<Renav>, RenavError> {
    let rate = prior.meta.fps;
    let r30 = if (reference.fps - rate).abs() > 1e-3 { reference.resample(rate) } else { reference.clone() };
    let t = r30.frames().min(prior.window());
    // A clip that hardly moves still walks at least a metre per window (a
    // slow walk), so a long path does not become hundreds of windows.
    let per = travel(&r30, t, prior.meta.features.root).max(100.0 / prior.meta.cm_per_unit);
    let length = path_length(path);
    if t < 4 || length <= 1.25 * per {
        return Ok(None);
    }
    let overlap = (crate::edit::chain::MIN_OVERLAP_S * rate).round() as usize;
    let frac = overlap as f32 / (t - 1) as f32;
    let count = ((length / per - frac) / (1.0 - frac)).ceil().max(2.0) as usize;
    let limit = (crate::edit::chain::MAX_SPAN_S * rate) as usize / (t - overlap);
    if count > limit {
        return Err(RenavError::TooLong(count, limit));
    }
    let seg = length / (count as f32 - (count - 1) as f32 * frac);
    let step = seg * (1.0 - frac);
    let todo: Vec<usize> = (0..count).collect();
    let solve = |i: usize, report: &mut dyn FnMut(&Progress)| {
        let sub = sub_path(path, i as f32 * step, i as f32 * step + seg);
        let mark = crate::edit::tto::WindowMark { index: i, count, first: i * (t - 1 - overlap), last: i * (t - 1 - overlap) + t - 1 };
        // Each window from its own earlier codes (where they still fit).
        let cfg = RenavConfig { warm: cfg.warm.get(i).cloned().into_iter().collect(), ..cfg.clone() };
        renavigate_window(prior, reference, &sub, &cfg, cancel, &mut |p| report(&crate::edit::chain::in_window(p, mark)))
    };
    let mut parts: Vec<Option<Renav>> = (0..count).map(|_| None).collect();
    for (i, r) in crate::parallel::run_pieces(&todo, cancel, on_progress, &solve) {
        parts[i] = Some(r?);
    }
    let parts: Vec<Renav> = parts.into_iter().flatten().collect();
    if parts.len() < count {
        // Cancelled: what was solved, the caller discards it.
        return Ok(parts.into_iter().next());
    }
    let mut out = parts[0].motion.clone();
    let (mut energy, mut iters, mut err) = (0.0, 0, 0.0);
    for (i, r) in parts.iter().enumerate() {
        if i > 0 {
            let start = ((i * (t - 1 - overlap)) as f32 * cfg.fps / rate).round() as usize;
            crate::edit::chain::chain(&mut out, r.motion.clone(), start, &prior.meta.features);
        }
        energy += r.energy;
        iters += r.iters;
        err += r.path_err / count as f32;
    }
    let non_finite_at = parts.iter().find_map(|r| r.non_finite_at);
    let codes = parts.iter().flat_map(|r| r.codes.iter().cloned()).collect();
    let warm_started = parts.iter().map(|r| r.warm_started).sum();
    Ok(Some(Renav { motion: out, energy, iters, path_err: err, non_finite_at, codes, warm_started }))
}

/// Re-navigation within one model window.
fn renavigate_window(
    prior: &Prior,
    reference: &Motion,
    path: &[[f32; 2]],
    cfg: &RenavConfig,
    cancel: &AtomicBool,
    on_progress: &mut dyn FnMut(&Progress),
) -> Result<Renav, RenavError> {
    // The path's points were checked by `renavigate`; stretches of it are too.
    if prior.gmp.is_none() {
        return Err(RenavError::NoPredictor);
    }
    let rate = prior.meta.fps;
    let (r30, t) = window_of(prior, reference)?;
    let length = path_length(path);
    if length <= 1e-6 {
        return Err(RenavError::ZeroLength);
    }
    let fcfg = &prior.meta.features;
    let (d_ref, _) = crate::motion::dataset::window(&r30, 0, t, prior.window(), fcfg);
    let (zl0, _) = prior.encode(std::slice::from_ref(&d_ref))?;
    let dev = Device::Cpu;
    let nj = prior.meta.config.joints;
    let m = (prior.meta.cm_per_unit / 100.0) as f64;
    let kin = Kinematics::new(&prior.meta.skeleton, fcfg, prior.meta.cm_per_unit)?;

    // Reference: canonical joint positions (metres) and facing-vs-tangent.
    let ref_local: Vec<f32> = d_ref.local[..t * nj].iter().flat_map(|q| crate::motion::rotation::quat_to_6d(*q)).collect();
    let ref_rot = sixd_to_mat(&Tensor::from_vec(ref_local, (t, nj, 6), &dev)?)?;
    let ref_pos = kin.positions(&ref_rot)?.reshape((t, nj * 3))?;
    let facing = |q: Quat| -> Vec3 {
        let f = q * fcfg.forward;
        (f - fcfg.up * fcfg.up.dot(f)).normalize_or_zero()
    };
    let mut ref_ang = Vec::with_capacity(t * 2);
    for f in 0..t {
        let (a, b) = if f + 1 < t { (f, f + 1) } else { (f - 1, f) };
        let v = d_ref.root_pos[b] - d_ref.root_pos[a];
        let v = (v - fcfg.up * fcfg.up.dot(v)).normalize_or_zero();
        let fa = facing(d_ref.root_orient[f]);
        // Moving too slowly to have a direction: count as walking forward.
        let (c, s) = if v == Vec3::ZERO { (1.0, 0.0) } else { (fa.dot(v), fa.cross(v).dot(fcfg.up)) };
        ref_ang.extend_from_slice(&[c, s]);
    }
    let ref_ang = Tensor::from_vec(ref_ang, (t, 2), &dev)?;

    // Drawn path relative to its start, metres, one point per frame.
    let start = path[0];
    let pts = resample_path(path, t);
    let target: Vec<f32> = pts.iter().flat_map(|p| [((p[0] - start[0]) as f64 * m) as f32, ((p[1] - start[1]) as f64 * m) as f32]).collect();
    let target = Tensor::from_vec(target, (t, 2), &dev)?;
    let mut tang = Vec::with_capacity(t * 2);
    for f in 0..t {
        let (a, b) = if f + 1 < t { (f, f + 1) } else { (f - 1, f) };
        let d = glam::Vec2::new(pts[b][0] - pts[a][0], pts[b][1] - pts[a][1]).normalize_or_zero();
        tang.extend_from_slice(&[d.x, d.y]);
    }
    let zg0 = prior.encode(std::slice::from_ref(&steered(&d_ref, t, &tang, fcfg)))?.1;
    let tang = Tensor::from_vec(tang, (t, 2), &dev)?;
    let times: Vec<f32> = (0..t).map(|f| prior.t_of(f as f32 / rate)).collect();
    let rp = RootPath::new(prior)?;
    let gamma = cfg.gamma;
    let energy = |zl: &Tensor, zg: &Tensor| -> candle_core::Result<Vec<Term>> {
        let dec = rp.decode(&times, zl, zg)?;
        let pos = dec.pos.reshape((t, nj * 3))?;
        let sim = (soft_dtw(&(sq_dist(&pos, &ref_pos)? / nj as f64)?, gamma)? / t as f64)?;
        let traj = (&dec.floor - &target)?.abs()?.mean_all()?;
        // Facing (sin, cos of the yaw) against the drawn tangent, as (cos, sin) of the difference.
        let face = &dec.facing;
        let (tx, tz) = (tang.narrow(1, 0, 1)?, tang.narrow(1, 1, 1)?);
        let cosd = ((face.narrow(1, 0, 1)? * &tx)? + (face.narrow(1, 1, 1)? * &tz)?)?;
        let sind = ((face.narrow(1, 1, 1)? * &tx)? - (face.narrow(1, 0, 1)? * &tz)?)?;
        let ang = Tensor::cat(&[cosd, sind], 1)?;
        let angle = (soft_dtw(&sq_dist(&ang, &ref_ang)?, gamma)? / t as f64)?;
        Ok(vec![
            Term { name: "sim", weight: cfg.lambda_sim, value: sim },
            Term { name: "traj", weight: cfg.lambda_traj, value: traj },
            Term { name: "angle", weight: cfg.lambda_angle, value: angle },
        ])
    };
    // The previous answer's codes, or its gait (z_l) turned along this path
    // (the steered z_g), where either fits this path better than the steered
    // start: a redrawn path, most of the walk solved already.
    let warm = match cfg.warm.first() {
        Some(w) if w.z_l.dims() == zl0.dims() && w.z_g.dims() == zg0.dims() => {
            let e0 = tto::value(&energy, &zl0, &zg0)?;
            let mut best: Option<(f32, RenavCodes)> = None;
            for c in [w.clone(), RenavCodes { z_l: w.z_l.clone(), z_g: zg0.clone() }] {
                let e = tto::value(&energy, &c.z_l, &c.z_g)?;
                if e.is_finite() && e < e0 && best.as_ref().is_none_or(|b| e < b.0) {
                    best = Some((e, c));
                }
            }
            best.map(|b| b.1)
        }
        _ => None,
    };
    let warm_started = usize::from(warm.is_some());
    let (zl0, zg0, schedule) = match warm {
        Some(w) => (w.z_l, w.z_g, warm_schedule(cfg.warm_iters.min(cfg.tto.iters))),
        None => (zl0, zg0, cfg.tto.clone()),
    };
    let stage = tto::Stage { name: "re-navigation", iters: schedule.iters, answers: 1, total: schedule.iters, ..Default::default() };
    let r = tto::optimise(&zl0, &zg0, &schedule, &energy, cancel, &mut tto::in_stage(stage, on_progress))?;
    let (mut motion, path_err) = place(prior, &r30, &pts, start, &r.z_l, &r.z_g, cfg.fps)?;
    if cfg.foot_cleanup {
        let feet = crate::rig::feet::FootConfig::detect(&[reference], Vec3::Y);
        motion = crate::edit::footlock::clean(&motion, &feet, crate::motion::units::units_to_cm(reference), &Default::default(), &[]);
    }
    let codes = vec![RenavCodes { z_l: r.z_l.clone(), z_g: r.z_g.clone() }];
    Ok(Renav { motion, energy: r.loss, iters: r.iters, path_err, non_finite_at: r.outcome.non_finite_at(), codes, warm_started })
}

/// The schedule from a warm start: half [`tto_schedule`]'s step, halved at
/// 70 % and 90 % (the codes are near the answer; a full step would first
/// undo part of the walk already solved).
pub fn warm_schedule(iters: usize) -> TtoConfig {
    TtoConfig { lr: 0.05, ..tto_schedule(iters) }
}

/// The motion of one window's codes along `pts` (the path resampled to the
/// window's frames, starting at `start`) at `fps`, on the reference's
/// skeleton, and the mean floor distance of its root from the path.
fn place(prior: &Prior, r30: &Motion, pts: &[[f32; 2]], start: [f32; 2], z_l: &Tensor, z_g: &Tensor, fps: f32) -> Result<(Motion, f32), RenavError> {
    let rate = prior.meta.fps;
    let t = pts.len();
    let frames = ((t - 1) as f32 / rate * fps + 1e-3).floor() as usize + 1;
    let mut d = prior.decode(z_l, z_g, frames, fps)?.remove(0);
    let origin = Vec3::new(start[0], 0.0, start[1]);
    let mut err = 0f32;
    for f in 0..d.frames {
        d.root_pos[f] += origin;
        let p = pts[((f as f32 / fps * rate).round() as usize).min(t - 1)];
        err += glam::Vec2::new(d.root_pos[f].x - p[0], d.root_pos[f].z - p[1]).length();
    }
    Ok((d.to_motion(&r30.slice(0, 1), &prior.meta.features), err / d.frames as f32))
}

/// The reference at the model's rate and the frames of it one window
/// re-navigates (at least 4).
fn window_of(prior: &Prior, reference: &Motion) -> Result<(Motion, usize), RenavError> {
    let rate = prior.meta.fps;
    let r30 = if (reference.fps - rate).abs() > 1e-3 { reference.resample(rate) } else { reference.clone() };
    let t = r30.frames().min(prior.window());
    if t < 4 {
        return Err(RenavError::Prior(PriorError::Skeleton(format!("reference has {} frames; at least 4 are needed", r30.frames()))));
    }
    Ok((r30, t))
}

/// What a one-window re-navigation's codes look like along `path` at `fps`
/// (no foot cleanup): the studio streams these while the solve runs.
pub fn preview(prior: &Prior, reference: &Motion, path: &[[f32; 2]], codes: &RenavCodes, fps: f32) -> Result<Motion, RenavError> {
    check_path(path)?;
    let (r30, t) = window_of(prior, reference)?;
    Ok(place(prior, &r30, &resample_path(path, t), path[0], &codes.z_l, &codes.z_g, fps)?.0)
}

/// The reference window turned to walk the drawn path: each frame's root
/// orientation yawed by the angle from the reference's direction of travel
/// (smoothed over ±8 frames; its facing where it hardly moves) to the path's
/// tangent there, unwrapped and smoothed over time. Its global code is where
/// the optimisation of z_g starts: the prior's own orientation track for a
/// body that already turns with the path, so the solve refines the turn
/// instead of discovering it from the mean (z_g = 0).
fn steered(d: &Decomposed, t: usize, tang: &[f32], fcfg: &FeatureConfig) -> Decomposed {
    let up = fcfg.up;
    let flat = |v: Vec3| (v - up * up.dot(v)).normalize_or_zero();
    let signed = |a: Vec3, b: Vec3| a.cross(b).dot(up).atan2(a.dot(b));
    let mut delta = Vec::with_capacity(t);
    for f in 0..t {
        let (a, b) = (f.saturating_sub(8), (f + 8).min(t - 1));
        let travel = flat(d.root_pos[b] - d.root_pos[a]);
        let moving = (d.root_pos[b] - d.root_pos[a]).length() > 1e-6 && travel != Vec3::ZERO;
        let from = if moving { travel } else { flat(d.root_orient[f] * fcfg.forward) };
        let to = flat(Vec3::new(tang[2 * f], 0.0, tang[2 * f + 1]));
        let mut a = if from == Vec3::ZERO || to == Vec3::ZERO { 0.0 } else { signed(from, to) };
        if let Some(&p) = delta.last() {
            let p: f32 = p;
            a = p + (a - p + std::f32::consts::PI).rem_euclid(std::f32::consts::TAU) - std::f32::consts::PI;
        }
        delta.push(a);
    }
    let smooth: Vec<f32> = (0..t)
        .map(|f| {
            let (a, b) = (f.saturating_sub(4), (f + 4).min(t - 1));
            delta[a..=b].iter().sum::<f32>() / (b - a + 1) as f32
        })
        .collect();
    let mut out = d.clone();
    for (f, a) in smooth.iter().enumerate() {
        out.root_orient[f] = Quat::from_axis_angle(up, *a) * d.root_orient[f];
    }
    out
}

#[cfg(test)]
mod tests {
    use super::resample_path;

    #[test]
    fn resampling_spaces_points_by_arc_length() {
        // An L of legs 3 and 1: 5 points land every unit of length.
        let p = resample_path(&[[0.0, 0.0], [3.0, 0.0], [3.0, 1.0]], 5);
        let want = [[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [3.0, 0.0], [3.0, 1.0]];
        for (a, b) in p.iter().zip(want) {
            assert!((a[0] - b[0]).abs() < 1e-5 && (a[1] - b[1]).abs() < 1e-5, "{a:?} vs {b:?}");
        }
    }
}
