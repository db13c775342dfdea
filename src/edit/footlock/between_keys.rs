//! A foot that two neighbouring keys show planted on one spot stays planted
//! between them (the in-between's first foot step, before the cleanup).

use glam::Vec3;

use super::{legs, two_bone};
use crate::motion::skeleton::Motion;
use crate::rig::feet::FootConfig;

/// Horizontal distance (cm) under which a foot at two neighbouring keys
/// counts as standing on the same spot.
pub const KEY_PLANT_CM: f32 = 2.0;

/// Keeps a foot planted between two neighbouring keys that both have it on
/// the floor at the same spot (within [`KEY_PLANT_CM`]): between them the
/// ankle follows the line from one key's position to the other's, by
/// two-bone IK on hip–knee–ankle, and the foot's world orientation and the
/// toes' rotations go from one key's to the other's. Where a planted leg
/// cannot reach its pin (a straight standing leg while the decoded hips rise
/// by a millimetre), the whole body is lowered by the least amount that lets
/// every planted leg reach. The keys' own frames are not touched, so they
/// stay exact. `keys`: frames of `m` that are keys, sorted.
pub fn lock_between_keys(m: &mut Motion, keys: &[usize], feet: &FootConfig, cm: f32) {
    let up = feet.up;
    let n = m.frames();
    let nj = m.joints();
    let legs = legs(m, feet);
    let w = m.fk();
    /// One leg's pin at one frame.
    struct Pin {
        leg: usize,
        target: Vec3,
        orient: glam::Quat,
        /// (key before, key after, fraction between them).
        span: (usize, usize, f32),
    }
    let mut pins: Vec<Vec<Pin>> = (0..n).map(|_| Vec::new()).collect();
    for (li, leg) in legs.iter().enumerate() {
        for pair in keys.windows(2) {
            let (a, b) = (pair[0], pair[1]);
            if b >= n || b <= a + 1 {
                continue;
            }
            let (pa, pb) = (w.frame_positions(a)[leg.ankle], w.frame_positions(b)[leg.ankle]);
            let low = |p: Vec3| (up.dot(p) - leg.rest) * cm < leg.threshold_cm;
            let d = pb - pa;
            let flat = (d - up * up.dot(d)).length() * cm;
            if !(low(pa) && low(pb) && flat < KEY_PLANT_CM) {
                continue;
            }
            let (qa, qb) = (w.frame_rotations(a)[leg.ankle], w.frame_rotations(b)[leg.ankle]);
            for (g, at) in pins.iter_mut().enumerate().take(b).skip(a + 1) {
                let t = (g - a) as f32 / (b - a) as f32;
                at.push(Pin { leg: li, target: pa.lerp(pb, t), orient: crate::motion::rotation::slerp(qa, qb, t), span: (a, b, t) });
            }
        }
    }
    let root = m.skeleton.joints.iter().position(|j| j.parent.is_none());
    for (g, at) in pins.iter().enumerate() {
        if at.is_empty() {
            continue;
        }
        // Lower the body until every planted leg reaches: for hip h, pin p,
        // reach L, the least δ ≥ 0 with |h − δ·up − p| ≤ L.
        if let Some(root) = root {
            let world = m.frame_world_positions(g);
            let mut drop = 0f32;
            for pin in at {
                let leg = &legs[pin.leg];
                let reach = (world[leg.knee] - world[leg.hip]).length() + (world[leg.ankle] - world[leg.knee]).length();
                // Just inside the IK's own clamp (1e-4 below full reach).
                let reach = reach - (reach * 1e-5).max(2e-4);
                let d = world[leg.hip] - pin.target;
                if d.length() <= reach {
                    continue;
                }
                let along = d.dot(up);
                let disc = along * along - d.length_squared() + reach * reach;
                // Out of reach sideways (no drop helps): leave it to the IK clamp.
                if disc >= 0.0 && along > 0.0 {
                    drop = drop.max(along - disc.sqrt());
                }
            }
            if drop > 0.0 {
                m.translations[g * nj + root] -= up * drop;
            }
        }
        for pin in at {
            let leg = &legs[pin.leg];
            two_bone(m, g, leg, pin.target);
            let parent_world = m.world_rotation(g, leg.knee);
            m.rotations[g * nj + leg.ankle] = (parent_world.inverse() * pin.orient).normalize();
            let (a, b, t) = pin.span;
            for &toe in feet.joints.iter().filter(|&&t| m.skeleton.joints[t].parent == Some(leg.ankle)) {
                let (ra, rb) = (m.rotations[a * nj + toe], m.rotations[b * nj + toe]);
                m.rotations[g * nj + toe] = crate::motion::rotation::slerp(ra, rb, t);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::test_rigs::leg_clip;
    use super::*;
    use glam::Quat;

    #[test]
    fn a_foot_planted_at_two_keys_stays_planted_between_them() {
        let m = leg_clip(21);
        let feet = FootConfig::detect(&[&m], Vec3::Y);
        // Keys where the sliding foot is (nearly) at one spot: pin it there.
        let mut still = m.clone();
        for f in 0..21 {
            still.translations[f * 4].x = 0.05 * f as f32;
        }
        let mut locked = still.clone();
        lock_between_keys(&mut locked, &[0, 20], &feet, 1.0);
        let (w0, w) = (still.fk(), locked.fk());
        let a = w0.frame_positions(0)[3];
        let b = w0.frame_positions(20)[3];
        for f in 1..20 {
            let want = a.lerp(b, f as f32 / 20.0);
            assert!((w.frame_positions(f)[3] - want).length() < 0.05, "frame {f}");
        }
        // The keys themselves are untouched.
        assert_eq!(locked.frame_rotations(0), still.frame_rotations(0));
        assert_eq!(locked.frame_rotations(20), still.frame_rotations(20));
        // A straight standing leg whose hips rise 2 mm between the keys cannot
        // reach its pin: the body comes down just enough that it does.
        let mut stand = m.clone();
        for f in 0..21 {
            stand.rotations[f * 4 + 2] = Quat::IDENTITY;
            let rise = 0.2 * (std::f32::consts::PI * f as f32 / 20.0).sin();
            stand.translations[f * 4] = Vec3::new(0.0, 90.0 + rise, 0.0);
        }
        let mut locked = stand.clone();
        lock_between_keys(&mut locked, &[0, 20], &feet, 1.0);
        let (w0, w) = (stand.fk(), locked.fk());
        let pin = w0.frame_positions(0)[3];
        for f in 1..20 {
            let miss = (w.frame_positions(f)[3] - pin).length();
            assert!(miss < 0.01, "frame {f}: the foot is {miss} cm from its pin");
            let dropped = w0.frame_positions(f)[0].y - w.frame_positions(f)[0].y;
            assert!((0.0..0.21).contains(&dropped), "frame {f}: hips lowered by {dropped}");
        }
        assert!(w0.frame_positions(10)[0].y - w.frame_positions(10)[0].y > 0.15, "the hips did not come down");
        // A foot that moves 6 cm between the keys is walking: left alone.
        let mut walk = m.clone();
        lock_between_keys(&mut walk, &[0, 20], &feet, 1.0);
        assert_eq!(walk, m);
    }
}
