//! The editing tasks on clips of the user's own skeleton.
//!
//! A clip whose skeleton is not the prior's is carried onto the prior's
//! skeleton ([`crate::rig`]), solved there by the same code as any clip, and
//! carried back onto the user's skeleton. Joints the prior has no role for
//! (fingers, extra spine joints) take the user's own motion from a base: the
//! keys interpolated (in-betweening) or the clip itself (the other tasks).
//! In-betweens then get the same smooth residual correction as on the
//! prior's rig, on the user's joints, so every key is exact on every joint.

use std::sync::atomic::AtomicBool;

use glam::Vec3;

use super::baselines::slerp_inbetween;
use super::inbetween::{self, Inbetween, InbetweenConfig, InbetweenError, Key};
use super::renav::{self, Renav, RenavConfig, RenavError};
use super::tto::Progress;
use crate::eval::metrics::FootConfig;
use crate::model::prior::{Prior, PriorError};
use crate::motion::rotation::{geodesic, quat_to_rotvec, rotvec_to_quat};
use crate::motion::skeleton::Motion;
use crate::rig::{JointMap, MapFile, Rig, RigError};

/// True when `m` is not on the prior's own skeleton.
pub fn is_foreign(prior: &Prior, m: &Motion) -> bool {
    !m.skeleton.same_topology(&prior.meta.skeleton)
}

/// The rig relating `clip`'s skeleton to the prior's (auto-mapped, with the
/// roles of `map` overriding).
pub fn rig_for(prior: &Prior, clip: &Motion, map: Option<&MapFile>) -> Result<Rig, RigError> {
    let jm = JointMap::resolve(&clip.skeleton, map)?;
    Rig::new(clip, jm, &prior.meta.skeleton)
}

/// `clip` on the prior's skeleton with the rig that carried it there (None
/// when it already was).
pub fn onto_prior(prior: &Prior, clip: &Motion, map: Option<&MapFile>) -> Result<(Motion, Option<Rig>), RigError> {
    if !is_foreign(prior, clip) {
        // The training rig needs no map, but one given is still checked: a
        // map naming joints the clip lacks is a mistake the user should hear of.
        if map.is_some() {
            JointMap::resolve(&clip.skeleton, map)?;
        }
        return Ok((clip.clone(), None));
    }
    let rig = rig_for(prior, clip, map)?;
    Ok((rig.to_prior(clip), Some(rig)))
}

fn smoothstep(x: f32) -> f32 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

/// Makes `span` (frames of `clip` from key `first`, at `span.fps`) equal
/// `clip` at every key: per joint, the rotation and translation offsets at
/// the keys, blended between neighbouring keys with smoothstep weights.
fn exact_keys(span: &mut Motion, clip: &Motion, keys: &[Key], first: usize) {
    let nj = span.joints();
    let n = span.frames();
    if n == 0 || keys.is_empty() {
        return;
    }
    let at = |k: &Key| (((k.frame - first) as f32 / clip.fps * span.fps).round() as usize).min(n - 1);
    let idx: Vec<usize> = keys.iter().map(at).collect();
    // Offsets at each key (zero for joints a key leaves free).
    let offs: Vec<(Vec<Vec3>, Vec<Vec3>)> = keys
        .iter()
        .zip(&idx)
        .map(|(k, &f)| {
            let mut rot = vec![Vec3::ZERO; nj];
            let mut tr = vec![Vec3::ZERO; nj];
            for j in 0..nj {
                let keyed = k.joints.as_ref().is_none_or(|js| js.contains(&j));
                if keyed {
                    rot[j] = quat_to_rotvec(clip.rot(k.frame, j) * span.rot(f, j).inverse());
                }
                if keyed || (k.root && clip.skeleton.joints[j].parent.is_none()) {
                    tr[j] = clip.trans(k.frame, j) - span.trans(f, j);
                }
            }
            (rot, tr)
        })
        .collect();
    for f in 0..n {
        let seg = idx.windows(2).position(|w| f >= w[0] && f <= w[1]);
        let (a, b, w) = match seg {
            Some(s) => (s, s + 1, smoothstep((f - idx[s]) as f32 / (idx[s + 1] - idx[s]).max(1) as f32)),
            None if f < idx[0] => (0, 0, 0.0),
            None => (idx.len() - 1, idx.len() - 1, 0.0),
        };
        for j in 0..nj {
            let r = offs[a].0[j] * (1.0 - w) + offs[b].0[j] * w;
            let t = offs[a].1[j] * (1.0 - w) + offs[b].1[j] * w;
            let i = f * nj + j;
            span.rotations[i] = (rotvec_to_quat(r) * span.rotations[i]).normalize();
            span.translations[i] += t;
        }
    }
}

/// Largest rotation error (°) over all joints and world position error (clip
/// units) over all joints at the keys.
fn key_errors(span: &Motion, clip: &Motion, keys: &[Key], first: usize) -> (f32, f32) {
    let n = span.frames();
    let (ws, wc) = (span.fk(), clip.fk());
    let (mut deg, mut pos) = (0f32, 0f32);
    for k in keys {
        let f = (((k.frame - first) as f32 / clip.fps * span.fps).round() as usize).min(n.saturating_sub(1));
        for j in 0..span.joints() {
            deg = deg.max(geodesic(span.rot(f, j), clip.rot(k.frame, j)).to_degrees());
            pos = pos.max((ws.frame_positions(f)[j] - wc.frame_positions(k.frame)[j]).length());
        }
    }
    (deg, pos)
}

/// [`inbetween`] as the studio runs it: the main answer alone first (on
/// every core), handed to `on_main` with the clip spliced, then its
/// alternatives — the same ones as in one run — all in the result.
#[allow(clippy::too_many_arguments)]
pub fn inbetween_main_first(
    prior: &Prior,
    clip: &Motion,
    map: Option<&MapFile>,
    keys: &[Key],
    cfg: &InbetweenConfig,
    cancel: &AtomicBool,
    on_progress: &mut dyn FnMut(&Progress),
    on_main: &mut dyn FnMut(&Inbetween),
) -> Result<Inbetween, InbetweenError> {
    let main_cfg = InbetweenConfig { alternatives: 1, first_answer: 0, ..cfg.clone() };
    let mut r = inbetween(prior, clip, map, keys, &main_cfg, cancel, on_progress)?;
    on_main(&r);
    if cfg.alternatives > 1 && !cancel.load(std::sync::atomic::Ordering::Relaxed) {
        let alt_cfg = InbetweenConfig { first_answer: 1, ..cfg.clone() };
        let alts = inbetween(prior, clip, map, keys, &alt_cfg, cancel, on_progress)?;
        r.solutions.extend(alts.solutions);
    }
    Ok(r)
}

/// In-betweening of a clip on any mapped skeleton; the result's spans are on
/// the clip's own skeleton, every key exact on every joint.
pub fn inbetween(
    prior: &Prior,
    clip: &Motion,
    map: Option<&MapFile>,
    keys: &[Key],
    cfg: &InbetweenConfig,
    cancel: &AtomicBool,
    on_progress: &mut dyn FnMut(&Progress),
) -> Result<Inbetween, InbetweenError> {
    if !is_foreign(prior, clip) {
        return inbetween::inbetween(prior, clip, keys, cfg, cancel, on_progress);
    }
    let mut keys = keys.to_vec();
    keys.sort_by_key(|k| k.frame);
    keys.dedup_by_key(|k| k.frame);
    if keys.len() < 2 {
        return Err(InbetweenError::TooFewKeys(keys.len()));
    }
    if let Some(k) = keys.iter().find(|k| k.frame >= clip.frames()) {
        return Err(InbetweenError::KeyOutside(k.frame, clip.frames()));
    }
    let rig = rig_for(prior, clip, map).map_err(PriorError::from)?;
    let on_prior = rig.to_prior(clip);
    let pkeys: Vec<Key> = keys
        .iter()
        .map(|k| Key { frame: k.frame, root: k.root, joints: k.joints.as_ref().map(|js| js.iter().filter_map(|&j| rig.prior_joint(j)).collect()) })
        .collect();
    // The foot cleanup runs once, on the user's legs below (on the prior's
    // side its pins would be moved again by the joints only the user has).
    let inner = InbetweenConfig { foot_cleanup: false, ..cfg.clone() };
    let mut r = inbetween::inbetween(prior, &on_prior, &pkeys, &inner, cancel, on_progress)?;
    let frames: Vec<usize> = keys.iter().map(|k| k.frame).collect();
    let (first, last) = (r.first, r.last);
    let base = slerp_inbetween(clip, &frames)?.slice(first, last + 1).resample(cfg.fps);
    // Again on the user's own legs (the same for every answer): joints the
    // prior does not have (a hip joint between pelvis and thigh) keep the
    // user's motion interpolated between keys, which moves the leg under a
    // foot the prior's side had pinned or re-timed.
    let feet = FootConfig::detect(&[clip], Vec3::Y);
    let cm = crate::motion::units::units_to_cm(clip);
    let body_root = crate::motion::features::FeatureConfig::detect(clip, Vec3::Y).root;
    let scale = cfg.fps / clip.fps;
    // Every answer spans the same frames (`to_user` keeps the count).
    let span_frames = r.solutions.first().map_or(0, |s| s.span.frames());
    let frames_of = |pick: fn(&Key) -> bool| -> Vec<usize> {
        keys.iter().filter(|k| pick(k)).map(|k| (((k.frame - first) as f32 * scale).round() as usize).min(span_frames.saturating_sub(1))).collect()
    };
    let (full, rooted, every) = (frames_of(|k| k.joints.is_none()), frames_of(|k| k.root), frames_of(|_| true));
    for s in &mut r.solutions {
        let mut span = rig.to_user(&s.span, &base);
        let (deg_raw, pos_raw) = key_errors(&span, clip, &keys, first);
        exact_keys(&mut span, clip, &keys, first);
        if cfg.plant_root {
            crate::edit::plant::plant_root(&mut span, body_root, &rooted, &feet, cm);
        }
        if cfg.lock_planted_feet {
            crate::edit::footlock::lock_between_keys(&mut span, &full, &feet, cm);
        }
        if cfg.foot_cleanup {
            span = crate::edit::footlock::clean(&span, &feet, cm, &Default::default(), &every);
        }
        let (deg, pos) = key_errors(&span, clip, &keys, first);
        s.span = span;
        (s.key_err_deg_raw, s.key_err_root_raw, s.key_err_deg, s.key_err_root) = (deg_raw, pos_raw, deg, pos);
    }
    Ok(r)
}

/// Re-navigation of a clip on any mapped skeleton along `path` (the clip's
/// units); the joints without a role keep the clip's own motion, their last
/// frame held past the clip's end.
pub fn renavigate(
    prior: &Prior,
    clip: &Motion,
    map: Option<&MapFile>,
    path: &[[f32; 2]],
    cfg: &RenavConfig,
    cancel: &AtomicBool,
    on_progress: &mut dyn FnMut(&Progress),
) -> Result<Renav, RenavError> {
    let (on_prior, rig) = onto_prior(prior, clip, map).map_err(PriorError::from)?;
    let Some(rig) = rig else {
        return renav::renavigate(prior, clip, path, cfg, cancel, on_progress);
    };
    let s = rig.scale();
    let scaled: Vec<[f32; 2]> = path.iter().map(|p| [p[0] * s, p[1] * s]).collect();
    // The cleanup once, on the user's own legs (as for in-betweens).
    let inner = RenavConfig { foot_cleanup: false, ..cfg.clone() };
    let mut r = renav::renavigate(prior, &on_prior, &scaled, &inner, cancel, on_progress)?;
    r.motion = rig.to_user(&r.motion, &clip.resample(cfg.fps));
    if cfg.foot_cleanup {
        let feet = FootConfig::detect(&[clip], Vec3::Y);
        r.motion = crate::edit::footlock::clean(&r.motion, &feet, crate::motion::units::units_to_cm(clip), &Default::default(), &[]);
    }
    r.path_err /= s;
    Ok(r)
}

/// Both clips onto the prior's skeleton; the result comes back on A's.
fn pair(prior: &Prior, a: &Motion, b: &Motion, maps: [Option<&MapFile>; 2]) -> Result<(Motion, Motion, Option<Rig>), PriorError> {
    let (pa, rig) = onto_prior(prior, a, maps[0])?;
    let (pb, _) = onto_prior(prior, b, maps[1])?;
    Ok((pa, pb, rig))
}

/// Latent blend of two clips of any mapped skeletons, on A's skeleton.
pub fn blend(prior: &Prior, a: &Motion, b: &Motion, maps: [Option<&MapFile>; 2], alpha_l: f32, alpha_g: f32, fps: f32) -> Result<Motion, PriorError> {
    let (pa, pb, rig) = pair(prior, a, b, maps)?;
    let m = super::blend::blend(prior, &pa, &pb, alpha_l, alpha_g, fps)?;
    Ok(match rig {
        Some(rig) => rig.to_user(&m, &a.resample(fps)),
        None => m,
    })
}

/// A's local motion with B's root orientation code, on A's skeleton.
pub fn swap(prior: &Prior, a: &Motion, b: &Motion, maps: [Option<&MapFile>; 2], fps: f32) -> Result<Motion, PriorError> {
    let (pa, pb, rig) = pair(prior, a, b, maps)?;
    let m = super::blend::swap(prior, &pa, &pb, fps)?;
    Ok(match rig {
        Some(rig) => rig.to_user(&m, &a.resample(fps)),
        None => m,
    })
}

/// A motion on the prior's skeleton carried onto `target`'s (its joints
/// without a role hold `target`'s first frame).
pub fn onto(prior: &Prior, m: &Motion, target: &Motion, map: Option<&MapFile>) -> Result<Motion, PriorError> {
    if !is_foreign(prior, target) {
        return Ok(m.clone());
    }
    let rig = rig_for(prior, target, map)?;
    Ok(rig.to_user(m, &target.slice(0, 1)))
}
