//! The one public entry of each editing task, for a clip of any rig: a clip
//! on the prior's own skeleton goes straight to the solver; a clip of the
//! user's skeleton is carried onto the prior's (`foreign`), solved by the
//! same code, and carried back. The solvers below never call back up here.

use std::sync::atomic::{AtomicBool, Ordering};

use super::foreign::{self, KeysOnPrior, is_foreign, onto_prior};
use super::inbetween::{Inbetween, InbetweenConfig, InbetweenError, Key, inbetween_window};
use super::renav::{Renav, RenavConfig, RenavError};
use super::tto::Progress;
use crate::model::prior::{Prior, PriorError};
use crate::motion::skeleton::Motion;
use crate::rig::MapFile;

/// In-betweening of `clip` between `keys` (any span up to ten minutes, keys
/// any distance apart) on any mapped skeleton (`map` overrides the roles
/// found); the result's spans are on the clip's own skeleton, every key
/// exact on every joint.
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
        return on_prior_skeleton(prior, clip, keys, cfg, cancel, on_progress);
    }
    let on = KeysOnPrior::new(prior, clip, map, keys)?;
    let r = on_prior_skeleton(prior, &on.clip, &on.keys, &KeysOnPrior::inner(cfg), cancel, on_progress)?;
    on.back(clip, cfg, r)
}

/// The in-between of a clip on the prior's skeleton: one window, windows
/// overlapping on keys (`long`), or a chain across gaps longer than a window
/// (`gaps`).
fn on_prior_skeleton(
    prior: &Prior,
    clip: &Motion,
    keys: &[Key],
    cfg: &InbetweenConfig,
    cancel: &AtomicBool,
    on_progress: &mut dyn FnMut(&Progress),
) -> Result<Inbetween, InbetweenError> {
    let mut sorted = keys.to_vec();
    sorted.sort_by_key(|k| k.frame);
    sorted.dedup_by_key(|k| k.frame);
    if let (Some(a), Some(b)) = (sorted.first(), sorted.last())
        && b.frame < clip.frames()
        && (b.frame - a.frame) as f32 / clip.fps > prior.window_seconds() + 1e-4
    {
        prior.check(clip)?;
        let frames: Vec<usize> = sorted.iter().map(|k| k.frame).collect();
        if super::gaps::needs_chain(&frames, prior.window_frames(clip.fps)) {
            return super::gaps::inbetween(prior, clip, &sorted, cfg, cancel, on_progress);
        }
        return super::long::inbetween(prior, clip, &sorted, cfg, cancel, on_progress);
    }
    inbetween_window(prior, clip, keys, cfg, cancel, on_progress)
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
    if cfg.alternatives > 1 && !cancel.load(Ordering::Relaxed) {
        let alt_cfg = InbetweenConfig { first_answer: 1, ..cfg.clone() };
        let alts = inbetween(prior, clip, map, keys, &alt_cfg, cancel, on_progress)?;
        r.solutions.extend(alts.solutions);
    }
    Ok(r)
}

/// The streamed previews of a running re-navigation of a clip on any
/// mapped skeleton: the reported codes decoded along the path and carried
/// onto the clip's own rig (no foot cleanup; the result has it).
pub struct RenavPreview {
    /// The walk on the prior's skeleton, along the path in its units.
    walk: super::renav::Preview,
    /// A foreign clip's rig, and the clip at the preview's rate (for the
    /// joints without a role).
    rig: Option<(crate::rig::Rig, Motion)>,
    fps: f32,
}

impl RenavPreview {
    pub fn new(prior: &Prior, clip: &Motion, map: Option<&MapFile>, path: &[[f32; 2]], cfg: &super::renav::RenavConfig) -> Result<Self, RenavError> {
        let fps = cfg.fps;
        let (on_prior, rig) = onto_prior(prior, clip, map).map_err(PriorError::from)?;
        let path = match &rig {
            Some(rig) => foreign::path_onto_prior(rig, path),
            None => path.to_vec(),
        };
        let walk = super::renav::Preview::new(prior, &on_prior, &path)?.following(cfg.path_follow_s);
        let rig = rig.map(|r| (r, clip.resample(fps)));
        Ok(RenavPreview { walk, rig, fps })
    }

    /// The motion of the windows' latest codes (`codes[i]`: window i's, from
    /// the reports of the solve; [`super::renav::Preview::of`]), None until
    /// the first window has codes.
    pub fn of(&self, prior: &Prior, codes: &[Option<super::renav::RenavCodes>]) -> Result<Option<Motion>, RenavError> {
        let Some(m) = self.walk.of(prior, codes, self.fps)? else { return Ok(None) };
        Ok(Some(match &self.rig {
            Some((rig, base)) => rig.to_user(&m, base),
            None => m,
        }))
    }

    /// Windows the solve runs (1 where the path fits one).
    pub fn windows(&self) -> usize {
        self.walk.windows()
    }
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
        return super::renav::renavigate(prior, clip, path, cfg, cancel, on_progress);
    };
    let path = foreign::path_onto_prior(&rig, path);
    let r = super::renav::renavigate(prior, &on_prior, &path, &foreign::renav_inner(cfg), cancel, on_progress)?;
    Ok(foreign::renav_back(&rig, clip, cfg, r))
}

/// Both clips onto the prior's skeleton; the result comes back on A's.
fn pair(prior: &Prior, a: &Motion, b: &Motion, maps: [Option<&MapFile>; 2]) -> Result<(Motion, Motion, Option<crate::rig::Rig>), PriorError> {
    let (pa, rig) = onto_prior(prior, a, maps[0])?;
    let (pb, _) = onto_prior(prior, b, maps[1])?;
    Ok((pa, pb, rig))
}

/// Latent blend of two clips of any mapped skeletons (α_l for the local
/// code, α_g for the root orientation code), on A's skeleton.
pub fn blend(prior: &Prior, a: &Motion, b: &Motion, maps: [Option<&MapFile>; 2], alpha_l: f32, alpha_g: f32, fps: f32) -> Result<Motion, PriorError> {
    let (pa, pb, rig) = pair(prior, a, b, maps)?;
    let m = super::blend::blend(prior, &pa, &pb, alpha_l, alpha_g, fps)?;
    Ok(foreign::back_onto(rig, m, a, fps))
}

/// A's local motion with B's root orientation code, on A's skeleton.
pub fn swap(prior: &Prior, a: &Motion, b: &Motion, maps: [Option<&MapFile>; 2], fps: f32) -> Result<Motion, PriorError> {
    let (pa, pb, rig) = pair(prior, a, b, maps)?;
    let m = super::blend::swap(prior, &pa, &pb, fps)?;
    Ok(foreign::back_onto(rig, m, a, fps))
}
