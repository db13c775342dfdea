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

mod long;
mod path;
mod steered;

pub use path::{MAX_PATH_COORD, MAX_PATH_POINTS, PathFileError, check_path, drag_end, path_from_json, resample_path, travel};

use super::root_path::RootPath;
use super::softdtw::{soft_dtw_pair, sq_dist};
use super::tto::{self, Progress, Term, TtoConfig};
use crate::model::loss::Kinematics;
use crate::model::ops::sixd_to_mat;
use crate::model::prior::{Prior, PriorError};
use crate::motion::skeleton::Motion;
use path::path_length;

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

/// Iterations of a re-navigation (the studio, the CLI and `bench renav`).
/// With the root then brought onto the path ([`PATH_FOLLOW_S`]), 100 end
/// as close to the path as 140 without it did, 0.7 of the time: on 4
/// validation walks × 3 paths as long as each walk, 1.65 cm mean (max 2.15)
/// against 1.71 (2.18), on 4 others 1.55 (1.72) against 1.58 (1.80); the
/// style term is level (−0.1634 / −0.1644 against −0.1635 / −0.1645), the
/// facing 0.13–0.17° further from the reference's, the feet skate no more
/// (1.02 / 1.09 cm a frame against 1.07 / 1.12; `tests/renav_iters.rs`).
pub const RENAV_ITERS: usize = 100;

/// Iterations from a warm start (the previous re-navigation of the same
/// clip, where it fits the new path better than the steered start): a
/// redrawn path differs from the one solved by the edit alone. On 4
/// validation walks × 3 paths, each path's end then dragged aside by 15 % of
/// its length (`tests/renav_warm.rs`), 60 from the warm start end at energy
/// −0.225 and 1.58 cm from the path (max 2.03) against a fresh solve's
/// −0.225 and 1.62 cm (max 2.08) in 100; 40 at −0.223 and 1.64 cm, 80 at
/// −0.226 and 1.52 cm.
pub const RENAV_WARM_ITERS: usize = 60;

/// Adam's schedule for re-navigation: lr 0.1, halved at 70 % and at 90 % of
/// `iters`, from the steered start ([`steered`]). Its iteration count
/// against the path, the style and the feet is in docs/results.md
/// (*Re-navigation*, `tests/renav_iters.rs`).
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
    /// Bring the root onto the drawn path after the solve: its offset from
    /// the path, smoothed over this many seconds (a Gaussian's σ), is added
    /// to the root, so the walk follows the path's line and keeps its own
    /// sway; 0 leaves the solve's root as it is ([`follow_path`]).
    pub path_follow_s: f32,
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
            path_follow_s: PATH_FOLLOW_S,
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
    if let Some(r) = long::long(prior, reference, path, cfg, cancel, on_progress)? {
        return Ok(r);
    }
    renavigate_window(prior, reference, path, cfg, cancel, on_progress)
}

/// Re-navigation within one model window.
pub(super) fn renavigate_window(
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
    let zg0 = prior.encode(std::slice::from_ref(&steered::steered(&d_ref, t, &tang, fcfg)))?.1;
    let tang = Tensor::from_vec(tang, (t, 2), &dev)?;
    let times: Vec<f32> = (0..t).map(|f| prior.t_of(f as f32 / rate)).collect();
    let rp = RootPath::new(prior)?;
    let gamma = cfg.gamma;
    let energy = |zl: &Tensor, zg: &Tensor| -> candle_core::Result<Vec<Term>> {
        let dec = rp.decode(&times, zl, zg)?;
        let pos = dec.pos.reshape((t, nj * 3))?;
        let sim_cost = (sq_dist(&pos, &ref_pos)? / nj as f64)?;
        let traj = (&dec.floor - &target)?.abs()?.mean_all()?;
        // Facing (sin, cos of the yaw) against the drawn tangent, as (cos, sin) of the difference.
        let face = &dec.facing;
        let (tx, tz) = (tang.narrow(1, 0, 1)?, tang.narrow(1, 1, 1)?);
        let cosd = ((face.narrow(1, 0, 1)? * &tx)? + (face.narrow(1, 1, 1)? * &tz)?)?;
        let sind = ((face.narrow(1, 1, 1)? * &tx)? - (face.narrow(1, 0, 1)? * &tz)?)?;
        let ang = Tensor::cat(&[cosd, sind], 1)?;
        // Both alignments at once, one on each core.
        let both = (soft_dtw_pair(&sim_cost, &sq_dist(&ang, &ref_ang)?, gamma)? / t as f64)?;
        let (sim, angle) = (both.get(0)?, both.get(1)?);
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
    let (mut motion, path_err) = place(prior, &r30, &pts, start, &r.z_l, &r.z_g, cfg.fps, cfg.path_follow_s)?;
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

/// The default of [`RenavConfig::path_follow_s`]: a quarter second keeps
/// about 70 % of a 1 Hz hip sway and takes out what changes slower. On the
/// first 4 walks of [`RENAV_ITERS`] after 100 iterations the root's mean
/// distance from the path is 1.65 cm with it, 1.89 without, 1.82 and 1.86
/// with a half and a whole second, the feet skating alike (1.02–1.03 cm a
/// frame). A tenth of a second (0.81 cm) would take out 80 % of the sway:
/// hips gliding along the line.
pub const PATH_FOLLOW_S: f32 = 0.25;

/// The motion of one window's codes along `pts` (the path resampled to the
/// window's frames, starting at `start`) at `fps`, on the reference's
/// skeleton, its root brought onto the path over `follow_s` seconds
/// ([`follow_path`]), and the mean floor distance of its root from the path.
#[allow(clippy::too_many_arguments)]
fn place(
    prior: &Prior,
    r30: &Motion,
    pts: &[[f32; 2]],
    start: [f32; 2],
    z_l: &Tensor,
    z_g: &Tensor,
    fps: f32,
    follow_s: f32,
) -> Result<(Motion, f32), RenavError> {
    let rate = prior.meta.fps;
    let t = pts.len();
    let frames = ((t - 1) as f32 / rate * fps + 1e-3).floor() as usize + 1;
    let mut d = prior.decode(z_l, z_g, frames, fps)?.remove(0);
    let origin = Vec3::new(start[0], 0.0, start[1]);
    for p in &mut d.root_pos {
        *p += origin;
    }
    // The path at each output frame (linear between the model's frames).
    let on_path: Vec<glam::Vec2> = (0..d.frames)
        .map(|f| {
            let u = (f as f32 / fps * rate).clamp(0.0, (t - 1) as f32);
            let (i, w) = ((u.floor() as usize).min(t - 1), u - u.floor());
            let (a, b) = (pts[i], pts[(i + 1).min(t - 1)]);
            glam::Vec2::new(a[0] + (b[0] - a[0]) * w, a[1] + (b[1] - a[1]) * w)
        })
        .collect();
    if follow_s > 0.0 {
        follow_path(&mut d.root_pos, &on_path, follow_s * fps, FOLLOW_MAX_CM / prior.meta.cm_per_unit);
    }
    let err: f32 = d.root_pos.iter().zip(&on_path).map(|(r, p)| glam::Vec2::new(r.x - p.x, r.z - p.y).length()).sum();
    Ok((d.to_motion(&r30.slice(0, 1), &prior.meta.features), err / d.frames as f32))
}

/// The most [`follow_path`] moves the root: a converged solve is within a
/// few centimetres of the path; one that is not is shown as it is rather
/// than dragged along it with its feet sliding.
pub const FOLLOW_MAX_CM: f32 = 5.0;

/// Moves the root's floor position by its offset from the path smoothed
/// over time (a Gaussian of σ = `sigma` frames, normalised where it runs
/// past either end), at most `max_shift` a frame, faded in over the first
/// 2σ frames so that the walk still starts where it stood (on the path's
/// first point, or where the window before it ended): what the solve left
/// of a slow drift off the drawn line goes, the stepping sway around it
/// (faster than σ) stays. The offset changes slowly, so the feet slide by
/// at most its rate of change, which the foot cleanup then pins.
pub fn follow_path(root: &mut [Vec3], path: &[glam::Vec2], sigma: f32, max_shift: f32) {
    let n = root.len().min(path.len());
    if n == 0 || !sigma.is_finite() || sigma <= 0.0 || max_shift.is_nan() || max_shift <= 0.0 {
        return;
    }
    let off: Vec<glam::Vec2> = (0..n).map(|f| path[f] - glam::Vec2::new(root[f].x, root[f].z)).collect();
    let reach = (3.0 * sigma).ceil() as usize;
    let weights: Vec<f32> = (0..=reach).map(|k| (-0.5 * (k as f32 / sigma).powi(2)).exp()).collect();
    for f in 0..n {
        let (a, b) = (f.saturating_sub(reach), (f + reach).min(n - 1));
        let (mut sum, mut wsum) = (glam::Vec2::ZERO, 0f32);
        for (g, o) in off.iter().enumerate().take(b + 1).skip(a) {
            let w = weights[f.abs_diff(g)];
            sum += *o * w;
            wsum += w;
        }
        let u = (f as f32 / (2.0 * sigma)).min(1.0);
        let s = (sum / wsum).clamp_length_max(max_shift) * (u * u * (3.0 - 2.0 * u));
        root[f].x += s.x;
        root[f].z += s.y;
    }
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

/// What a re-navigation's codes so far look like along its path (no foot
/// cleanup): the studio streams these while the solve runs. Set up once per
/// job (the reference at the model's rate, the window plan), decoded at
/// every preview.
pub struct Preview {
    r30: Motion,
    t: usize,
    plan: Option<long::Plan>,
    path: Vec<[f32; 2]>,
    follow_s: f32,
}

impl Preview {
    pub fn new(prior: &Prior, reference: &Motion, path: &[[f32; 2]]) -> Result<Self, RenavError> {
        check_path(path)?;
        let (r30, t) = window_of(prior, reference)?;
        let plan = long::Plan::of(prior, &r30, t, path)?;
        Ok(Preview { r30, t, plan, path: path.to_vec(), follow_s: PATH_FOLLOW_S })
    }

    /// Previews with the result's [`RenavConfig::path_follow_s`].
    pub fn following(self, follow_s: f32) -> Self {
        Preview { follow_s, ..self }
    }

    /// How many model windows the re-navigation solves (1 where the path fits one).
    pub fn windows(&self) -> usize {
        self.plan.as_ref().map_or(1, |p| p.count)
    }

    /// The walk at `fps` of `codes[i]`, window i's latest codes: on a path
    /// of one window its codes', on a longer path the windows reported so
    /// far from the first, each along its stretch, chained as the result
    /// is. None until the first window has codes.
    pub fn of(&self, prior: &Prior, codes: &[Option<RenavCodes>], fps: f32) -> Result<Option<Motion>, RenavError> {
        let Some(plan) = &self.plan else {
            let Some(Some(c)) = codes.first() else { return Ok(None) };
            return Ok(Some(place(prior, &self.r30, &resample_path(&self.path, self.t), self.path[0], &c.z_l, &c.z_g, fps, self.follow_s)?.0));
        };
        let mut out: Option<Motion> = None;
        for (i, c) in codes.iter().take(plan.count).enumerate() {
            let Some(c) = c else { break };
            let sub = plan.stretch(&self.path, i);
            let m = place(prior, &self.r30, &resample_path(&sub, self.t), sub[0], &c.z_l, &c.z_g, fps, self.follow_s)?.0;
            match &mut out {
                None => out = Some(m),
                Some(o) => crate::edit::chain::chain(o, m, plan.start(i, fps), &prior.meta.features),
            }
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::follow_path;
    use glam::{Vec2, Vec3};

    /// A root a constant step beside a curved path, plus a sway of period
    /// 1 s (30 frames) across it: the step goes, most of the sway stays.
    #[test]
    fn following_the_path_takes_out_drift_and_keeps_the_sway() {
        let n = 150;
        let path: Vec<Vec2> = (0..n).map(|f| Vec2::new(f as f32 * 2.0, (f as f32 * 0.03).sin() * 40.0)).collect();
        let sway = |f: usize| (f as f32 * std::f32::consts::TAU / 30.0).sin() * 3.0;
        let mut root: Vec<Vec3> = path.iter().enumerate().map(|(f, p)| Vec3::new(p.x + 10.0, 90.0, p.y - 6.0 + sway(f))).collect();
        follow_path(&mut root, &path, 7.5, 20.0);
        for f in 30..n - 30 {
            let off = Vec2::new(root[f].x, root[f].z) - path[f];
            // What remains across the path is the sway, attenuated by the
            // Gaussian's response at 1 Hz (exp(−(2π·7.5/30)²/2) ≈ 0.29 taken out).
            assert!(off.x.abs() < 0.05, "frame {f}: {off}");
            assert!((off.y - sway(f) * (1.0 - 0.292)).abs() < 0.25, "frame {f}: {off} against sway {}", sway(f));
            assert_eq!(root[f].y, 90.0);
        }
        // A constant offset goes from 2σ on, the end included; the first
        // frame stays where it stood and the correction fades in.
        let mut root: Vec<Vec3> = path.iter().map(|p| Vec3::new(p.x - 4.0, 0.0, p.y + 4.0)).collect();
        follow_path(&mut root, &path, 7.5, 20.0);
        let off: Vec<f32> = root.iter().zip(&path).map(|(r, p)| (Vec2::new(r.x, r.z) - *p).length()).collect();
        assert!(off[15..].iter().all(|d| *d < 1e-3), "{off:?}");
        assert!((off[0] - 32f32.sqrt()).abs() < 1e-4 && off[..15].windows(2).all(|w| w[1] <= w[0]), "{off:?}");
        // A root far off (an unconverged solve) moves by the cap, no more.
        let mut root: Vec<Vec3> = path.iter().map(|p| Vec3::new(p.x + 30.0, 0.0, p.y + 40.0)).collect();
        follow_path(&mut root, &path, 7.5, 5.0);
        assert!(root.iter().zip(&path).skip(15).all(|(r, p)| ((Vec2::new(r.x, r.z) - *p).length() - 45.0).abs() < 1e-3));
        let mut root = vec![Vec3::ZERO; 4];
        follow_path(&mut root, &path, 2.0, 0.0);
        assert!(root.iter().all(|r| *r == Vec3::ZERO), "no shift allowed");
    }

    #[test]
    fn no_smoothing_or_no_frames_leaves_the_root() {
        let path = vec![Vec2::new(1.0, 1.0); 4];
        let mut root = vec![Vec3::ZERO; 4];
        for sigma in [0.0, -1.0, f32::NAN] {
            follow_path(&mut root, &path, sigma, 1.0);
            assert!(root.iter().all(|r| *r == Vec3::ZERO));
        }
        follow_path(&mut [], &path, 5.0, 1.0);
    }
}
