//! Clips of the user's own skeleton to the prior's and back, for the tasks
//! (`edit::tasks` runs each task through these; nothing here runs a task).
//!
//! A clip whose skeleton is not the prior's is carried onto the prior's
//! skeleton ([`crate::rig`]), solved there by the same code as any clip, and
//! carried back onto the user's skeleton. Joints the prior has no role for
//! (fingers, extra spine joints) take the user's own motion from a base: the
//! keys interpolated (in-betweening) or the clip itself (the other tasks).
//! In-betweens then get the same smooth residual correction as on the
//! prior's rig, on the user's joints, so every key is exact on every joint.

use glam::Vec3;

use super::baselines::slerp_inbetween;
use super::inbetween::{Inbetween, InbetweenConfig, InbetweenError, Key};
use super::renav::{Renav, RenavConfig};
use crate::model::prior::{Prior, PriorError};
use crate::motion::interp::smoothstep;
use crate::motion::rotation::{geodesic, quat_to_rotvec, rotvec_to_quat};
use crate::motion::skeleton::Motion;
use crate::rig::feet::FootConfig;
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

/// Keys of a clip on the user's skeleton carried onto the prior's: the clip
/// and keys the prior solves, and the rig that brings the answers back.
pub struct KeysOnPrior {
    pub clip: Motion,
    pub keys: Vec<Key>,
    rig: Rig,
    /// The user's keys, sorted, one a frame.
    user_keys: Vec<Key>,
}

impl KeysOnPrior {
    /// Checks the keys (at least two distinct frames, all inside the clip)
    /// and carries them and the clip onto the prior's skeleton.
    pub fn new(prior: &Prior, clip: &Motion, map: Option<&MapFile>, keys: &[Key]) -> Result<Self, InbetweenError> {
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
        Ok(KeysOnPrior { clip: on_prior, keys: pkeys, rig, user_keys: keys })
    }

    /// The solve's config on the prior's side: the foot cleanup runs once,
    /// on the user's legs in [`KeysOnPrior::back`] (on the prior's side its
    /// pins would be moved again by the joints only the user has).
    pub fn inner(cfg: &InbetweenConfig) -> InbetweenConfig {
        InbetweenConfig { foot_cleanup: false, ..cfg.clone() }
    }

    /// The prior's answers `r` back on `clip`'s skeleton, every key exact on
    /// every joint, with the root and foot passes of `cfg` on the user's legs.
    pub fn back(&self, clip: &Motion, cfg: &InbetweenConfig, mut r: Inbetween) -> Result<Inbetween, InbetweenError> {
        let (rig, keys) = (&self.rig, &self.user_keys);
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
            let (deg_raw, pos_raw) = key_errors(&span, clip, keys, first);
            exact_keys(&mut span, clip, keys, first);
            if cfg.plant_root {
                crate::edit::plant::plant_root(&mut span, body_root, &rooted, &feet, cm);
            }
            if cfg.lock_planted_feet {
                crate::edit::footlock::lock_between_keys(&mut span, &full, &feet, cm);
            }
            if cfg.foot_cleanup {
                span = crate::edit::footlock::clean(&span, &feet, cm, &Default::default(), &every);
            }
            let (deg, pos) = key_errors(&span, clip, keys, first);
            s.span = span;
            (s.key_err_deg_raw, s.key_err_root_raw, s.key_err_deg, s.key_err_root) = (deg_raw, pos_raw, deg, pos);
        }
        Ok(r)
    }
}

/// A path on the user's floor (their units) on the prior's.
pub fn path_onto_prior(rig: &Rig, path: &[[f32; 2]]) -> Vec<[f32; 2]> {
    let s = rig.scale();
    path.iter().map(|p| [p[0] * s, p[1] * s]).collect()
}

/// The config of a re-navigation on the prior's side (the cleanup runs
/// once, on the user's legs, as for in-betweens).
pub fn renav_inner(cfg: &RenavConfig) -> RenavConfig {
    RenavConfig { foot_cleanup: false, ..cfg.clone() }
}

/// A re-navigation on the prior's skeleton back on `clip`'s: the joints
/// without a role keep the clip's own motion, their last frame held past
/// the clip's end.
pub fn renav_back(rig: &Rig, clip: &Motion, cfg: &RenavConfig, mut r: Renav) -> Renav {
    r.motion = rig.to_user(&r.motion, &clip.resample(cfg.fps));
    if cfg.foot_cleanup {
        let feet = FootConfig::detect(&[clip], Vec3::Y);
        r.motion = crate::edit::footlock::clean(&r.motion, &feet, crate::motion::units::units_to_cm(clip), &Default::default(), &[]);
    }
    r.path_err /= rig.scale();
    r
}

/// A result on the prior's skeleton back on A's (at `fps`), when A is
/// foreign (`rig`).
pub fn back_onto(rig: Option<Rig>, m: Motion, a: &Motion, fps: f32) -> Motion {
    match rig {
        Some(rig) => rig.to_user(&m, &a.resample(fps)),
        None => m,
    }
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
