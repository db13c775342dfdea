//! Latent blending and composition (paper §4.3, supplement §3.2–3.3):
//! z = lerp(z_a, z_b, α) with separate α for z_l and z_g; swapping z_g.
//!
//! Clips longer than one model window are blended window by window: both
//! clips are cut into the same overlapping windows (they are time-aligned
//! frame by frame at the model rate and the result is as long as the
//! shorter clip), each pair of codes is blended and decoded, and every window
//! is placed where the previous one stands at its first frame and
//! cross-faded into it (`edit::chain::chain`).

use candle_core::Tensor;

use crate::model::prior::{Prior, PriorError};
use crate::motion::features::Decomposed;
use crate::motion::skeleton::Motion;

/// A clip's code: the posterior mean of its first window, with what is
/// needed to put a decode back into the clip's world frame.
pub struct Code {
    pub z_l: Tensor,
    pub z_g: Tensor,
    /// Duration covered, seconds.
    pub seconds: f32,
    start: Decomposed,
    template: Motion,
}

pub fn encode(prior: &Prior, m: &Motion) -> Result<Code, PriorError> {
    prior.check(m)?;
    let m30 = at_model_rate(prior, m);
    if m30.frames() < 2 {
        return Err(PriorError::Skeleton(format!("clip has {} frames; at least 2 are needed", m30.frames())));
    }
    encode_range(prior, &m30, 0, m30.frames().min(prior.window()))
}

fn at_model_rate(prior: &Prior, m: &Motion) -> Motion {
    if (m.fps - prior.meta.fps).abs() > 1e-3 { m.resample(prior.meta.fps) } else { m.clone() }
}

/// The code of frames `s..e` of a clip already at the model's rate.
fn encode_range(prior: &Prior, m30: &Motion, s: usize, e: usize) -> Result<Code, PriorError> {
    let (w, _) = crate::motion::dataset::window(m30, s, e, prior.window(), &prior.meta.features);
    let (z_l, z_g) = prior.encode(std::slice::from_ref(&w))?;
    Ok(Code {
        z_l,
        z_g,
        seconds: (e - s - 1) as f32 / prior.meta.fps,
        start: Decomposed::from_motion(&m30.slice(s, s + 1), &prior.meta.features),
        template: m30.slice(s, s + 1),
    })
}

/// The codes of one window pair: (z_l, z_g) from A's and B's codes.
type CodePick<'a> = &'a dyn Fn(&Code, &Code) -> candle_core::Result<(Tensor, Tensor)>;

/// Frames of overlap between neighbouring windows of whole-clip edits (model rate).
const OVERLAP: usize = 32;

/// Both clips window by window: `codes(a_window, b_window)` gives the code to
/// decode; windows chained and cross-faded, as long as the shorter clip.
fn whole(prior: &Prior, a: &Motion, b: &Motion, fps: f32, codes: CodePick) -> Result<Motion, PriorError> {
    prior.check(a)?;
    prior.check(b)?;
    let (a30, b30) = (at_model_rate(prior, a), at_model_rate(prior, b));
    let n = a30.frames().min(b30.frames());
    if n < 2 {
        return Err(PriorError::Skeleton(format!("clip has {n} frames; at least 2 are needed")));
    }
    let mut out: Option<Motion> = None;
    for s in crate::edit::chain::chain_starts(n, prior.window(), OVERLAP) {
        let e = (s + prior.window()).min(n);
        let (ca, cb) = (encode_range(prior, &a30, s, e)?, encode_range(prior, &b30, s, e)?);
        let (zl, zg) = codes(&ca, &cb)?;
        let piece = decode_at(prior, &zl, &zg, ca.seconds, fps, &ca)?;
        match &mut out {
            None => out = Some(piece),
            Some(o) => crate::edit::chain::chain(o, piece, (s as f32 * fps / prior.meta.fps).round() as usize, &prior.meta.features),
        }
    }
    out.ok_or(PriorError::NonFinite)
}

/// Decodes (z_l, z_g) over `seconds` at `fps`, placed where `frame` starts.
pub fn decode_at(prior: &Prior, z_l: &Tensor, z_g: &Tensor, seconds: f32, fps: f32, frame: &Code) -> Result<Motion, PriorError> {
    let frames = (seconds * fps + 1e-3).floor() as usize + 1;
    let mut d = prior.decode(z_l, z_g, frames, fps)?.remove(0);
    let f = &prior.meta.features;
    let h0 = frame.start.heading[0];
    let p0 = frame.start.root_pos[0] - f.up * f.up.dot(frame.start.root_pos[0]);
    for i in 0..d.frames {
        d.root_orient[i] = (h0 * d.root_orient[i]).normalize();
        d.heading[i] = (h0 * d.heading[i]).normalize();
        d.root_pos[i] = h0 * d.root_pos[i] + p0;
    }
    Ok(d.to_motion(&frame.template, f))
}

fn lerp(a: &Tensor, b: &Tensor, t: f64) -> candle_core::Result<Tensor> {
    a.affine(1.0 - t, 0.0)? + b.affine(t, 0.0)?
}

/// Blend of A and B: α_l for the local code, α_g for the root orientation code.
pub fn blend(prior: &Prior, a: &Motion, b: &Motion, alpha_l: f32, alpha_g: f32, fps: f32) -> Result<Motion, PriorError> {
    if a.frames().min(b.frames()) as f32 / a.fps.min(b.fps) > prior.window() as f32 / prior.meta.fps {
        return whole(prior, a, b, fps, &|ca, cb| Ok((lerp(&ca.z_l, &cb.z_l, alpha_l as f64)?, lerp(&ca.z_g, &cb.z_g, alpha_g as f64)?)));
    }
    let (ca, cb) = (encode(prior, a)?, encode(prior, b)?);
    let zl = lerp(&ca.z_l, &cb.z_l, alpha_l as f64)?;
    let zg = lerp(&ca.z_g, &cb.z_g, alpha_g as f64)?;
    let secs = ca.seconds + (cb.seconds - ca.seconds) * alpha_l;
    decode_at(prior, &zl, &zg, secs, fps, &ca)
}

/// A's local motion with B's root orientation code.
pub fn swap(prior: &Prior, a: &Motion, b: &Motion, fps: f32) -> Result<Motion, PriorError> {
    if a.frames().min(b.frames()) as f32 / a.fps.min(b.fps) > prior.window() as f32 / prior.meta.fps {
        return whole(prior, a, b, fps, &|ca, cb| Ok((ca.z_l.clone(), cb.z_g.clone())));
    }
    let (ca, cb) = (encode(prior, a)?, encode(prior, b)?);
    decode_at(prior, &ca.z_l, &cb.z_g, ca.seconds.min(cb.seconds), fps, &ca)
}
