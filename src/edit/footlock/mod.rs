//! Foot-contact cleanup (the last step of every in-between): detect
//! contacts from height and speed, pin the ankle where each contact starts
//! (or along the keys it holds), and reach the pin with analytic two-bone IK
//! on hip–knee–ankle, blended in and out so the correction never pops; a
//! foot dragged along the floor beside the stance foot is lifted in a low
//! arc instead, so a shuffle steps. The foot keeps its world orientation;
//! a pin or lift that would snap the knee is dropped. Then a toe still on
//! the floor is held there by turning the ankle alone (`toes`). All of it
//! runs twice: the second pass finds the contacts the first one's changes
//! made.

use std::ops::Range;

use glam::Vec3;

use crate::motion::skeleton::{Motion, WorldPose};
use crate::rig::feet::FootConfig;

mod between_keys;
mod lift;
#[cfg(test)]
mod test_rigs;
mod toes;

pub use between_keys::{KEY_PLANT_CM, lock_between_keys};

#[derive(Clone, Debug)]
pub struct FootLockConfig {
    /// Horizontal speed below which a low foot counts as planted (cm/s).
    pub max_speed_cm_s: f32,
    /// Frames over which the pin fades in and out.
    pub blend_frames: usize,
    /// A foot this close to the floor (fraction of its contact height) is
    /// on it even when it slides faster than `max_speed_cm_s`, up to
    /// `max_slide_cm_s`: the skating this cleanup exists for.
    pub flat_fraction: f32,
    pub max_slide_cm_s: f32,
    /// A pin is dropped when it makes the knee accelerate more than this
    /// many times the fastest the clip's own knee ever does (a snap, not a step).
    pub max_snap: f32,
    /// ... or flexes the knee faster than this many times the fastest the
    /// clip's own knee does (or 450°/s, whichever is more).
    pub max_rate: f32,
    /// A foot dragged along the floor while the other stands (flat, not in
    /// contact, faster than `max_speed_cm_s`) is lifted in an arc peaking at
    /// this fraction of its contact height: the slide becomes a step (0: off).
    pub swing_lift: f32,
    /// Times the pins and lifts are applied, each detecting contacts anew
    /// on the last one's result (a lift or a pin moves the feet that the
    /// first pass classified), every pass judged against the knees of the
    /// clip given to [`clean`].
    pub passes: usize,
}

impl Default for FootLockConfig {
    fn default() -> Self {
        FootLockConfig {
            max_speed_cm_s: 40.0,
            blend_frames: 3,
            flat_fraction: 0.75,
            max_slide_cm_s: 200.0,
            max_snap: 1.25,
            max_rate: 1.1,
            swing_lift: 0.5,
            passes: 2,
        }
    }
}

/// One leg: ankle and its two parents.
struct Leg {
    hip: usize,
    knee: usize,
    ankle: usize,
    threshold_cm: f32,
    rest: f32,
}

/// The legs of `feet`'s ankles. A foot joint below another one is a toe
/// whatever its name (SMPL calls its toes `L_Foot`): bending "knee" and
/// "hip" there would pin the toe by turning the ankle and the shin.
fn legs(m: &Motion, feet: &FootConfig) -> Vec<Leg> {
    let mut out = Vec::new();
    for (k, &j) in feet.joints.iter().enumerate() {
        let n = m.skeleton.joints[j].name.to_ascii_lowercase();
        let below_a_foot = m.skeleton.joints[j].parent.is_some_and(|p| feet.joints.contains(&p));
        if n.contains("toe") || below_a_foot {
            continue;
        }
        let Some(knee) = m.skeleton.joints[j].parent else { continue };
        let Some(hip) = m.skeleton.joints[knee].parent else { continue };
        out.push(Leg { hip, knee, ankle: j, threshold_cm: feet.threshold_cm[k], rest: feet.rest_height[k] });
    }
    out
}

/// Height above `rest` (cm) and horizontal speed (cm/s) of joint `j` per
/// frame, from the clip's world pose `w` at `fps`.
fn joint_track(w: &WorldPose, fps: f32, j: usize, rest: f32, up: Vec3, cm: f32) -> Vec<(f32, f32)> {
    let n = w.frames();
    (0..n)
        .map(|f| {
            let p = w.frame_positions(f)[j];
            let h = (up.dot(p) - rest) * cm;
            let (a, b) = if f + 1 < n { (f, f + 1) } else { (f.saturating_sub(1), f) };
            let d = w.frame_positions(b)[j] - w.frame_positions(a)[j];
            (h, (d - up * up.dot(d)).length() * cm * fps)
        })
        .collect()
}

/// The maximal runs of frames in 0..n where `holds` is true.
fn runs(n: usize, holds: impl Fn(usize) -> bool) -> Vec<Range<usize>> {
    let mut out = Vec::new();
    let mut f = 0;
    while f < n {
        if !holds(f) {
            f += 1;
            continue;
        }
        let s = f;
        while f < n && holds(f) {
            f += 1;
        }
        out.push(s..f);
    }
    out
}

/// Contact frames of leg `i`: low and slow, or flat on the floor and sliding
/// along it no faster than every other flat foot (the stance foot of a
/// shuffle; the other one, sliding faster, is stepping). Without that second
/// condition a walk whose feet never leave the floor is one long contact per
/// foot, and its pin can only follow the keys.
fn contacts(tracks: &[Vec<(f32, f32)>], legs: &[Leg], i: usize, cfg: &FootLockConfig) -> Vec<bool> {
    let leg = &legs[i];
    let flat = |l: &Leg, (h, _): (f32, f32)| h < l.threshold_cm * cfg.flat_fraction;
    (0..tracks[i].len())
        .map(|f| {
            let (h, v) = tracks[i][f];
            let slower_than_others = (0..legs.len()).filter(|&k| k != i && flat(&legs[k], tracks[k][f])).all(|k| v <= tracks[k][f].1);
            (h < leg.threshold_cm && v < cfg.max_speed_cm_s) || (flat(leg, (h, v)) && v < cfg.max_slide_cm_s && slower_than_others)
        })
        .collect()
}

/// The keys inside the contact [s, e).
fn held_keys(keys: &[usize], s: usize, e: usize) -> Vec<usize> {
    keys.iter().copied().filter(|k| (s..e).contains(k)).collect()
}

/// Where a contact starting at `s` holds a joint (at `pos(frame)`) on
/// frame `g`: where the contact starts, or where the keys inside it
/// (`held`, sorted) have the joint, from one to the next between them.
fn pin_along(pos: &dyn Fn(usize) -> Vec3, s: usize, held: &[usize], g: usize) -> Vec3 {
    match (held.first(), held.last()) {
        (None, _) | (_, None) => pos(s),
        (Some(&a), _) if g <= a => pos(a),
        (_, Some(&b)) if g >= b => pos(b),
        _ => {
            let i = held.iter().rposition(|&k| k <= g).unwrap_or(0);
            let (a, b) = (held[i], held[(i + 1).min(held.len() - 1)]);
            pos(a).lerp(pos(b), if b > a { (g - a) as f32 / (b - a) as f32 } else { 0.0 })
        }
    }
}

/// A pin's weight on frame `g` for the contact `c`: rising over `before`
/// frames up to its start, 1 inside it, falling over `after` frames after.
fn fade_weight(g: usize, c: Range<usize>, before: usize, after: usize) -> f32 {
    if g < c.start {
        1.0 - (c.start - g) as f32 / (before + 1) as f32
    } else if g >= c.end {
        1.0 - (g + 1 - c.end) as f32 / (after + 1) as f32
    } else {
        1.0
    }
}

/// Rotates the leg so the ankle reaches `target` (clamped to the leg's reach).
fn two_bone(m: &mut Motion, f: usize, leg: &Leg, target: Vec3) {
    crate::motion::ik::two_bone(m, f, leg.hip, leg.knee, leg.ankle, target);
}

/// How hard the knee moves over frames [a, b): its largest acceleration
/// (units/frame²) and its largest change of flexion angle (rad/frame).
#[derive(Clone, Copy, Debug)]
struct KneeMotion {
    accel: f32,
    rate: f32,
}

fn knee_motion(m: &Motion, leg: &Leg, a: usize, b: usize) -> KneeMotion {
    let w: Vec<[Vec3; 3]> = (a..b)
        .map(|f| {
            let p = m.frame_world_positions(f);
            [p[leg.hip], p[leg.knee], p[leg.ankle]]
        })
        .collect();
    let accel = w.windows(3).map(|w| (w[2][1] - 2.0 * w[1][1] + w[0][1]).length()).fold(0.0, f32::max);
    let flexion = |p: &[Vec3; 3]| (p[0] - p[1]).normalize_or_zero().dot((p[2] - p[1]).normalize_or_zero()).clamp(-1.0, 1.0).acos();
    let rate = w.windows(2).map(|w| (flexion(&w[1]) - flexion(&w[0])).abs()).fold(0.0, f32::max);
    KneeMotion { accel, rate }
}

impl KneeMotion {
    /// Whether `self` (a leg after a pin or a lift) stays within what the
    /// clip's own knee does (`own`), by `cfg`'s factors and the floors.
    fn within(self, own: KneeMotion, cfg: &FootLockConfig, cm: f32, fps: f32) -> bool {
        self.accel <= cfg.max_snap * own.accel + SNAP_FLOOR_CM / cm && self.rate <= (cfg.max_rate * own.rate).max(KNEE_RATE_OK_RAD_S / fps)
    }
}

/// A knee flexing at up to this rate (rad/s; 450°/s, a brisk walk's swing)
/// is never a snap, however still the clip's own knees are.
const KNEE_RATE_OK_RAD_S: f32 = 7.85;

/// Knee acceleration (cm/frame²) any pin may cause (a clip whose own knees
/// move uniformly has no snap to compare with).
const SNAP_FLOOR_CM: f32 = 1.0;

/// How fast (cm/frame) a released foot catches up with where the decoded
/// motion has it.
const CATCH_UP_CM_PER_FRAME: f32 = 3.0;
const MAX_RELEASE_FRAMES: usize = 12;
/// A pinned leg reaches at most this fraction of its length (knee ~170°).
const REACH_FRACTION: f32 = 0.995;

/// The contacts the cleanup would find on `m`: per ankle of `feet` (in
/// the order of [`FootConfig::joints`], toes left out), the frame ranges
/// where it is planted. The studio shows them in its contact lanes, where
/// the user takes them over to edit.
pub fn detect_contacts(m: &Motion, feet: &FootConfig, cm: f32, cfg: &FootLockConfig) -> Vec<(usize, Vec<Range<usize>>)> {
    let all = legs(m, feet);
    let w = m.fk();
    let tracks: Vec<Vec<(f32, f32)>> = all.iter().map(|l| joint_track(&w, m.fps, l.ankle, l.rest, feet.up, cm)).collect();
    (0..all.len())
        .map(|i| {
            let contact = contacts(&tracks, &all, i, cfg);
            (all[i].ankle, runs(m.frames(), |f| contact[f]))
        })
        .collect()
}

/// Pins planted feet; returns the cleaned clip. `keys`: frames that must
/// stay as they are (an in-between's keys): they are not touched, the pin
/// fades out over `blend_frames` before and after each, and a contact that
/// holds a key is pinned where the key has the foot.
pub fn clean(m: &Motion, feet: &FootConfig, cm: f32, cfg: &FootLockConfig, keys: &[usize]) -> Motion {
    let all = legs(m, feet);
    let own: Vec<KneeMotion> = all.iter().map(|l| knee_motion(m, l, 0, m.frames())).collect();
    let toes = toes::toes(m, feet, &all);
    let mut out = m.clone();
    for _ in 0..cfg.passes.max(1) {
        out = pass(&out, &all, &toes, &own, feet.up, cm, cfg, keys);
    }
    out
}

/// One pass of [`clean`] over `m`: contacts detected on `m` itself, every
/// pin and lift checked against the knees of the clip given to `clean`
/// (`own`, per leg), then the toes pinned.
#[allow(clippy::too_many_arguments)]
fn pass(m: &Motion, all: &[Leg], toes: &[toes::Toe], own: &[KneeMotion], up: Vec3, cm: f32, cfg: &FootLockConfig, keys: &[usize]) -> Motion {
    let mut out = m.clone();
    let n = m.frames();
    let bl = cfg.blend_frames;
    // 0 at a key, rising to 1 at blend_frames + 1 frames from it.
    let key_weight = |g: usize| -> f32 {
        let d = keys.iter().map(|&k| k.abs_diff(g)).min().unwrap_or(usize::MAX);
        (d as f32 / (bl + 1) as f32).min(1.0)
    };
    let w = m.fk();
    let tracks: Vec<Vec<(f32, f32)>> = all.iter().map(|l| joint_track(&w, m.fps, l.ankle, l.rest, up, cm)).collect();
    for (i, leg) in all.iter().enumerate() {
        let contact = contacts(&tracks, all, i, cfg);
        let own = own[i];
        // Contact segments [s, e).
        for Range { start: s, end: e } in runs(n, |f| contact[f]) {
            let held = held_keys(keys, s, e);
            let pin_at = |g: usize| pin_along(&|k| w.frame_positions(k)[leg.ankle], s, &held, g);
            let flat = |v: Vec3| v - up * up.dot(v);
            // Fade in only where the pin is not where the foot arrives (a key
            // holds it elsewhere), fade out after; each over as many frames
            // as the foot needs to cover the difference at a walking pace, in
            // the air, so it never snaps.
            let gap_at = |g: usize| flat(pin_at(g) - w.frame_positions(g)[leg.ankle]).length() * cm;
            let fade = |gap: f32| bl.max((gap / CATCH_UP_CM_PER_FRAME).ceil() as usize).min(MAX_RELEASE_FRAMES);
            let before = if gap_at(s) > 0.5 { fade(gap_at(s)) } else { 0 };
            let after = fade(gap_at(e - 1));
            let (lo, hi) = (s.saturating_sub(before), (e + after).min(n));
            // The whole pin, else half of it (half the slide), else none.
            for strength in [1.0, 0.5] {
                let mut trial = out.clone();
                for g in lo..hi {
                    let weight = fade_weight(g, s..e, before, after) * key_weight(g) * strength;
                    if weight <= 0.0 {
                        continue;
                    }
                    let world = trial.frame_world_positions(g);
                    let now = world[leg.ankle];
                    let pin = pin_at(g);
                    // Keep the current height; pin only the floor position.
                    let flat_pin = pin - up * up.dot(pin) + up * up.dot(now);
                    let mut target = now.lerp(flat_pin, weight);
                    // Never past the leg's reach: a pin the hips have moved away
                    // from would snap the knee straight. Go from the foot toward
                    // the pin only as far as the leg reaches.
                    let hip = world[leg.hip];
                    let reach = REACH_FRACTION * ((world[leg.knee] - hip).length() + (now - world[leg.knee]).length());
                    if (target - hip).length() > reach && (now - hip).length() < reach {
                        let (d, o) = (target - now, now - hip);
                        // |o + t d| = reach, the root in (0, 1).
                        let (a, b, c) = (d.length_squared(), 2.0 * o.dot(d), o.length_squared() - reach * reach);
                        let t = (-b + (b * b - 4.0 * a * c).max(0.0).sqrt()) / (2.0 * a).max(1e-12);
                        target = now + d * t.clamp(0.0, 1.0);
                    } else if (target - hip).length() > reach {
                        target = now;
                    }
                    two_bone(&mut trial, g, leg, target);
                }
                // Keep the pin only if the leg does not snap for it.
                if knee_motion(&trial, leg, lo.saturating_sub(2), (hi + 2).min(n)).within(own, cfg, cm, m.fps) {
                    out = trial;
                    break;
                }
            }
        }
        if cfg.swing_lift > 0.0 {
            out = lift::lift_swings(out, leg, &tracks[i], &contact, up, cm, cfg, own, &key_weight);
        }
    }
    for toe in toes {
        out = toes::pin_toe(out, toe, up, cm, cfg, keys, &key_weight);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::test_rigs::leg_clip;
    use super::*;

    #[test]
    fn pins_a_sliding_planted_foot() {
        let m = leg_clip(20);
        let feet = FootConfig::detect(&[&m], Vec3::Y);
        let before = crate::rig::feet::foot_skating(&m, &feet, 1.0);
        let out = clean(&m, &feet, 1.0, &FootLockConfig::default(), &[]);
        let after = crate::rig::feet::foot_skating(&out, &feet, 1.0);
        assert!(before > 0.2, "{before}");
        assert!(after < 0.3 * before, "{before} → {after}");
        // Bones keep their lengths and the hips stay where they were.
        let (wa, wb) = (m.fk(), out.fk());
        for f in 0..20 {
            assert!((wa.frame_positions(f)[0] - wb.frame_positions(f)[0]).length() < 1e-5);
            let p = wb.frame_positions(f);
            assert!(((p[2] - p[1]).length() - 45.0).abs() < 1e-3 && ((p[3] - p[2]).length() - 45.0).abs() < 1e-3);
        }
    }

    /// A foot flat on the floor sliding at 45 cm/s (faster than a planted
    /// foot's 40) is still on the floor: pinned.
    #[test]
    fn pins_a_foot_sliding_fast_along_the_floor() {
        let mut m = leg_clip(7);
        for f in 0..7 {
            m.translations[f * 4].x = 1.5 * f as f32;
        }
        let feet = FootConfig::detect(&[&m], Vec3::Y);
        let out = clean(&m, &feet, 1.0, &FootLockConfig::default(), &[]);
        let (w0, w) = (m.fk(), out.fk());
        let pin = w0.frame_positions(0)[3];
        for f in 1..7 {
            let off = w.frame_positions(f)[3] - pin;
            assert!(Vec3::new(off.x, 0.0, off.z).length() < 0.05, "frame {f}: {off}");
        }
    }

    #[test]
    fn cleanup_leaves_key_frames_as_they_are() {
        let m = leg_clip(20);
        let feet = FootConfig::detect(&[&m], Vec3::Y);
        let flat = |v: Vec3| Vec3::new(v.x, 0.0, v.z);
        // One key in the contact: away from it the sliding foot is pinned
        // where the key has it.
        let out = clean(&m, &feet, 1.0, &FootLockConfig::default(), &[0]);
        assert_eq!(out.frame_rotations(0), m.frame_rotations(0), "the key moved");
        let (w0, w) = (m.fk(), out.fk());
        let pin = w0.frame_positions(0)[3];
        for f in 5..14 {
            let (was, now) = (flat(w0.frame_positions(f)[3] - pin).length(), flat(w.frame_positions(f)[3] - pin).length());
            assert!(now < 0.05 && was > 1.0, "frame {f}: {was} → {now}");
        }
        // Two keys in one contact with the foot 5.7 cm apart: the foot goes
        // from one key's spot to the other's, and both keys stay as they are
        // (pinned at the first, it would have to snap to the second).
        let keys = [0, 19];
        let out = clean(&m, &feet, 1.0, &FootLockConfig::default(), &keys);
        for &k in &keys {
            assert_eq!(out.frame_rotations(k), m.frame_rotations(k), "key {k} moved");
        }
        let w = out.fk();
        let (a, b) = (w0.frame_positions(0)[3], w0.frame_positions(19)[3]);
        for f in 1..19 {
            let want = a.lerp(b, f as f32 / 19.0);
            assert!(flat(w.frame_positions(f)[3] - want).length() < 0.05, "frame {f}");
        }
    }
}
