//! The foot cleanup's third part: a toe on the floor stays where it landed
//! while the heel above it rises (toe-off) or comes down (a step that lands
//! toe first, as backward walking does), by turning the ankle alone. The leg
//! pins hold the ankle; without this the toe, carried rigidly by an ankle
//! whose own contact has not begun or has already ended, slides under it.

use std::ops::Range;

use glam::{Quat, Vec3};

use super::{FootLockConfig, Leg, fade_weight, held_keys, joint_track, pin_along, runs};
use crate::motion::skeleton::Motion;
use crate::rig::feet::FootConfig;

/// The largest turn of the ankle a toe pin may make on any frame (rad,
/// 30°): more would fold the foot; such a pin is dropped.
const MAX_TURN_RAD: f32 = 0.52;

/// The largest change of that turn from one frame to the next (rad, 15°): a
/// pin entering or leaving faster would flick the foot.
const MAX_TURN_STEP_RAD: f32 = 0.26;

/// A toe joint under the ankle of one of the legs.
pub(super) struct Toe {
    joint: usize,
    ankle: usize,
    threshold_cm: f32,
    rest: f32,
}

/// The toes of `feet` whose parent is the ankle of a leg in `legs`.
pub(super) fn toes(m: &Motion, feet: &FootConfig, legs: &[Leg]) -> Vec<Toe> {
    feet.joints
        .iter()
        .enumerate()
        .filter_map(|(k, &j)| {
            let ankle = m.skeleton.joints[j].parent?;
            legs.iter().any(|l| l.ankle == ankle).then(|| Toe { joint: j, ankle, threshold_cm: feet.threshold_cm[k], rest: feet.rest_height[k] })
        })
        .collect()
}

/// The turn (about the ankle) that puts the toe at `pin` seen from above,
/// its height the nearest to where it is that the foot's length allows
/// (beyond its reach: level with the ankle, toward the pin); None for a
/// pin straight above or below the ankle or a zero-length foot.
fn turn_to(ankle: Vec3, toe: Vec3, pin: Vec3, up: Vec3) -> Option<Quat> {
    let flat = |v: Vec3| v - up * up.dot(v);
    let len = (toe - ankle).length();
    let across = flat(pin - ankle);
    let h2 = len * len - across.length_squared();
    if len < 1e-6 || across.length_squared() < 1e-12 {
        return None;
    }
    if h2 < 0.0 {
        // Beyond the foot's reach: as near as it goes, level with the ankle.
        return Some(Quat::from_rotation_arc((toe - ankle).normalize(), across.normalize()));
    }
    // Two heights put the toe at the pin's spot: above or below the ankle.
    let now = up.dot(toe - ankle);
    let dh = if (h2.sqrt() - now).abs() < (-h2.sqrt() - now).abs() { h2.sqrt() } else { -h2.sqrt() };
    let want = across + up * dh;
    Some(Quat::from_rotation_arc((toe - ankle).normalize(), want.normalize()))
}

/// Pins `toe` during its contacts (low and slow by its own threshold)
/// where each contact starts or where the `keys` inside it have the toe,
/// fading out over `cfg.blend_frames` after it and at the keys
/// (`key_weight`); a contact whose pin would fold or flick the foot is left
/// as it was.
#[allow(clippy::too_many_arguments)]
pub(super) fn pin_toe(mut out: Motion, toe: &Toe, up: Vec3, cm: f32, cfg: &FootLockConfig, keys: &[usize], key_weight: &dyn Fn(usize) -> f32) -> Motion {
    let n = out.frames();
    let bl = cfg.blend_frames;
    let w = out.fk();
    let track = joint_track(&w, out.fps, toe.joint, toe.rest, up, cm);
    let contact = |f: usize| track[f].0 < toe.threshold_cm && track[f].1 < cfg.max_speed_cm_s;
    for Range { start: s, end: e } in runs(n, contact) {
        let held = held_keys(keys, s, e);
        let pin_at = |g: usize| pin_along(&|k| w.frame_positions(k)[toe.joint], s, &held, g);
        // Faded in where a key holds the toe elsewhere than where it
        // arrives, out after the contact, as the ankle's pins are.
        let flat = |v: Vec3| v - up * up.dot(v);
        let before = if flat(pin_at(s) - w.frame_positions(s)[toe.joint]).length() * cm > 0.5 { bl } else { 0 };
        let (lo, hi) = (s.saturating_sub(before), (e + bl).min(n));
        let mut trial = out.clone();
        let (mut ok, mut last) = (true, 0f32);
        for g in lo..hi {
            let weight = fade_weight(g, s..e, before, bl) * key_weight(g);
            let p = trial.frame_world_positions(g);
            let turn = if weight > 0.0 { turn_to(p[toe.ankle], p[toe.joint], pin_at(g), up) } else { Some(Quat::IDENTITY) };
            let Some(turn) = turn else {
                ok = false;
                break;
            };
            let turn = Quat::IDENTITY.slerp(turn, weight);
            let angle = turn.angle_between(Quat::IDENTITY);
            if angle > MAX_TURN_RAD || (angle - last).abs() > MAX_TURN_STEP_RAD {
                ok = false;
                break;
            }
            last = angle;
            crate::motion::ik::rotate_world(&mut trial, g, toe.ankle, turn);
        }
        if ok {
            out = trial;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::super::test_rigs::toe_sweep_clip;
    use super::*;

    fn flat(v: Vec3) -> Vec3 {
        Vec3::new(v.x, 0.0, v.z)
    }

    #[test]
    fn a_toe_sweeping_along_the_floor_stays_where_it_landed() {
        let m = toe_sweep_clip(20);
        let feet = FootConfig::detect(&[&m], Vec3::Y);
        assert_eq!(feet.joints, vec![3, 4]);
        let out = super::super::clean(&m, &feet, 1.0, &FootLockConfig::default(), &[]);
        let (w0, w) = (m.fk(), out.fk());
        let pin = w0.frame_positions(0)[4];
        for f in 1..20 {
            let (was, now) = (flat(w0.frame_positions(f)[4] - pin).length(), flat(w.frame_positions(f)[4] - pin).length());
            assert!(now < 0.02, "frame {f}: the toe is {now} cm off its spot (was {was})");
            // The ankle stays where it was; only the foot turned.
            assert!((w.frame_positions(f)[3] - w0.frame_positions(f)[3]).length() < 1e-3, "frame {f}: the ankle moved");
        }
        assert!(flat(w0.frame_positions(19)[4] - pin).length() > 4.0, "the test clip does not sweep");
        // Keys stay as they are, and between two keys the toe goes from
        // one's spot to the other's.
        let keys = [0, 12];
        let out = super::super::clean(&m, &feet, 1.0, &FootLockConfig::default(), &keys);
        for &k in &keys {
            assert_eq!(out.frame_rotations(k), m.frame_rotations(k), "key {k} moved");
        }
        let w = out.fk();
        let (a, b) = (w0.frame_positions(0)[4], w0.frame_positions(12)[4]);
        for f in 5..8 {
            let want = a.lerp(b, f as f32 / 12.0);
            assert!(flat(w.frame_positions(f)[4] - want).length() < 0.05, "frame {f}");
        }
    }

    #[test]
    fn the_turn_puts_the_toe_over_the_pin_at_the_foot_length() {
        let (ankle, toe) = (Vec3::new(0.0, 10.0, 0.0), Vec3::new(0.0, 2.0, 6.0));
        let pin = Vec3::new(0.0, 0.0, 4.0);
        let q = turn_to(ankle, toe, pin, Vec3::Y).unwrap();
        let moved = ankle + q * (toe - ankle);
        assert!((moved.x - pin.x).abs() < 1e-4 && (moved.z - pin.z).abs() < 1e-4, "{moved}");
        assert!(((moved - ankle).length() - 10.0).abs() < 1e-4);
        // Below the ankle (where the toe was), not above it.
        assert!(moved.y < ankle.y);
        // Out of the foot's reach: level with the ankle, pointing at the pin.
        let q = turn_to(ankle, toe, Vec3::new(0.0, 0.0, 20.0), Vec3::Y).unwrap();
        let moved = ankle + q * (toe - ankle);
        assert!((moved - Vec3::new(0.0, 10.0, 10.0)).length() < 1e-4, "{moved}");
    }
}
