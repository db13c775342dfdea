//! The root path between two root keys re-timed by the feet. The predictor's
//! root path, bent onto the keys by the residual correction, need not move
//! the body at the pace its feet step: where it runs ahead of or behind the
//! stance foot, that foot slides (a backward walk, which the predictor saw
//! little of, slid 1.5× the data's rate). Between each pair of root keys this
//! moves every frame's horizontal root displacement toward the one that
//! holds the stance foot still, and puts the rest of the way the keys demand
//! into the frames where no foot is on the floor; the key frames themselves,
//! and every joint's rotation, stay as they are.
//!
//! Per frame f (root displacement u_f now, d_f after), a low foot joint j
//! asks for t_fj, the displacement that keeps it where it was. Its weight
//! w_fj is the foot-skating measure's own height weight (2 − 2^(h/H) under
//! H), times how close it is to being the slowest low joint (the stance
//! foot: a foot lifting off or landing moves faster than the one standing)
//! and faded out for corrections beyond a walking pace (a slide too large to
//! be a mistake is kept). Minimising Σ_f Σ_j w_fj |d_f − t_fj|² +
//! λ |d_f − u_f|² with Σ_f d_f fixed by the keys is separable: d_f = s_f +
//! μ / (W_f + λ), s_f the weighted mean of the targets and u_f, μ the one
//! multiplier that makes the displacements add up.

use glam::Vec3;

use crate::motion::skeleton::Motion;
use crate::rig::feet::FootConfig;

/// Weight of keeping each frame's displacement as it was, against a stance
/// joint's weight of 1 (a stance foot's ankle and toes: 2). Chosen on the
/// training split with the foot cleanup after it (`nemf eval retarget --data
/// data/train --clips 60 --inbetween`: λ 1 / 0.25 / 0.1 → FS 0.587 / 0.560 /
/// 0.550, position error 2.21 / 2.42 / 2.53 cm on the native rig).
const LAMBDA: f32 = 0.25;
/// Speed (cm/s) by which a low joint may be faster than the slowest one and
/// still count as standing.
const STANCE_SPREAD_CM_S: f32 = 30.0;
/// Passes of [1 2 1] / 4 over the re-timed displacements.
const SMOOTH_PASSES: usize = 2;
/// Corrections beyond this speed (cm/s) fade out: not a slide to fix.
const MAX_CORRECTION_CM_S: f32 = 150.0;

/// Re-times the horizontal path of `root` (the joint that carries the
/// body's position; a static reference node above it stays as it is) between
/// consecutive frames of `fixed` (root-keyed frames, left exactly where they are).
pub fn plant_root(m: &mut Motion, root: usize, fixed: &[usize], feet: &FootConfig, cm: f32) {
    let n = m.frames();
    let nj = m.joints();
    if root >= nj {
        return;
    }
    let positive = |x: f32| x.is_finite() && x > 0.0;
    if feet.joints.is_empty() || n < 3 || !positive(cm) || !positive(m.fps) {
        return;
    }
    let up = feet.up;
    let flat = |v: Vec3| v - up * up.dot(v);
    let w = m.fk();
    let root_at = |f: usize| flat(w.frame_positions(f)[root]);
    // Horizontal offset of each foot joint from the root, and its height.
    let offset = |f: usize, k: usize| flat(w.frame_positions(f)[feet.joints[k]] - w.frame_positions(f)[root]);
    let height = |f: usize, k: usize| ((up.dot(w.frame_positions(f)[feet.joints[k]]) - feet.rest_height[k]) * cm).max(0.0);
    let spread = STANCE_SPREAD_CM_S / m.fps;
    let cap = MAX_CORRECTION_CM_S / m.fps;
    let mut fixed: Vec<usize> = fixed.iter().copied().filter(|&f| f < n).collect();
    fixed.sort_unstable();
    fixed.dedup();
    let mut shift = vec![Vec3::ZERO; n];
    for pair in fixed.windows(2) {
        let (a, b) = (pair[0], pair[1]);
        if b < a + 2 {
            continue;
        }
        let mut s = Vec::with_capacity(b - a);
        let mut inv = Vec::with_capacity(b - a);
        let mut total = Vec3::ZERO;
        for f in a..b {
            let u = root_at(f + 1) - root_at(f);
            total += u;
            // (target, height weight, current speed cm/frame) of each low joint.
            let low: Vec<(Vec3, f32, f32)> = (0..feet.joints.len())
                .filter_map(|k| {
                    let h = 0.5 * (height(f, k) + height(f + 1, k));
                    let hh = feet.threshold_cm[k];
                    if h >= hh {
                        return None;
                    }
                    let t = -(offset(f + 1, k) - offset(f, k));
                    Some((t, 2.0 - 2f32.powf(h / hh), (u - t).length() * cm))
                })
                .collect();
            let slowest = low.iter().map(|l| l.2).fold(f32::INFINITY, f32::min);
            let (mut wsum, mut acc) = (0f32, Vec3::ZERO);
            for (t, c, v) in low {
                let stance = (-((v - slowest) / spread).powi(2)).exp();
                let plausible = 1.0 / (1.0 + (v / cap).powi(4));
                let wt = c * stance * plausible;
                wsum += wt;
                acc += t * wt;
            }
            s.push((acc + u * LAMBDA) / (wsum + LAMBDA));
            inv.push(1.0 / (wsum + LAMBDA));
        }
        let mu = (total - s.iter().copied().sum::<Vec3>()) / inv.iter().sum::<f32>();
        let mut d: Vec<Vec3> = s.iter().zip(&inv).map(|(&s, &i)| s + mu * i).collect();
        // The stance foot's pace changes from frame to frame more than a
        // body's does: smooth the displacements ([1 2 1] / 4, SMOOTH_PASSES
        // times, ends held), then give back what smoothing moved of the sum.
        for _ in 0..SMOOTH_PASSES {
            let prev = d.clone();
            for i in 0..d.len() {
                let (l, r) = (prev[i.saturating_sub(1)], prev[(i + 1).min(prev.len() - 1)]);
                d[i] = (l + 2.0 * prev[i] + r) * 0.25;
            }
            let fix = (total - d.iter().copied().sum::<Vec3>()) / d.len() as f32;
            d.iter_mut().for_each(|x| *x += fix);
        }
        let mut now = root_at(a);
        for (i, f) in (a + 1..b).enumerate() {
            now += d[i];
            shift[f] = now - root_at(f);
        }
    }
    let parent = m.skeleton.joints[root].parent;
    for (f, d) in shift.iter().enumerate() {
        if d.is_finite() && *d != Vec3::ZERO {
            // The shift is in world space; the root's translation in its parent's.
            let to_local = parent.map_or(glam::Quat::IDENTITY, |p| m.world_rotation(f, p).inverse());
            m.translations[f * nj + root] += to_local * *d;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::motion::skeleton::{Joint, Skeleton};
    use glam::Quat;

    /// Hips at x = `root(f)` with two straight 80 cm legs, each leaning
    /// forward by `lean(f)` radians (0: the ankle under its hip, on the floor).
    fn legs(frames: usize, root: impl Fn(usize) -> f32, lean: impl Fn(usize) -> [f32; 2]) -> Motion {
        let j = |name: &str, parent: Option<usize>, off: Vec3| Joint { name: name.into(), parent, offset: off, channels: vec![] };
        let skel = Skeleton {
            joints: vec![
                j("Hips", None, Vec3::ZERO),
                j("Leg_L", Some(0), Vec3::new(10.0, 0.0, 0.0)),
                j("Foot_L", Some(1), Vec3::new(0.0, -80.0, 0.0)),
                j("Leg_R", Some(0), Vec3::new(-10.0, 0.0, 0.0)),
                j("Foot_R", Some(3), Vec3::new(0.0, -80.0, 0.0)),
            ],
            end_sites: vec![],
        };
        let mut rotations = vec![];
        let mut translations = vec![];
        for f in 0..frames {
            let l = lean(f);
            for k in 0..5 {
                rotations.push(match k {
                    1 => Quat::from_rotation_z(l[0]),
                    3 => Quat::from_rotation_z(l[1]),
                    _ => Quat::IDENTITY,
                });
                translations.push(if k == 0 { Vec3::new(root(f), 80.0, 0.0) } else { skel.joints[k].offset });
            }
        }
        Motion { skeleton: skel, fps: 30.0, rotations, translations }
    }

    fn feet() -> FootConfig {
        FootConfig { joints: vec![2, 4], threshold_cm: vec![8.0, 8.0], rest_height: vec![0.0, 0.0], up: Vec3::Y }
    }

    #[test]
    fn a_root_drifting_off_the_stance_foot_is_held_over_it_and_the_keys_stay() {
        // The left foot stands under the hips, the right one swings high; the
        // hips drift 0.5 cm a frame and back, so the standing foot slides.
        let n = 21;
        let m = legs(n, |f| 0.5 * f.min(n - 1 - f) as f32, |f| [0.0, 1.0 + 0.1 * (f as f32 * 0.3).sin()]);
        let feet = feet();
        let before = crate::rig::feet::foot_skating(&m, &feet, 1.0);
        let mut out = m.clone();
        plant_root(&mut out, 0, &[0, n - 1], &feet, 1.0);
        let after = crate::rig::feet::foot_skating(&out, &feet, 1.0);
        // One standing joint of weight 1 against λ: the drift keeps λ / (1 + λ).
        let keep = LAMBDA / (1.0 + LAMBDA);
        assert!(before > 0.2 && (after - keep * before).abs() < 0.05 * before, "{before} → {after}, expected ×{keep}");
        let (w0, w) = (m.fk(), out.fk());
        for f in [0, n - 1] {
            assert_eq!(w.frame_positions(f), w0.frame_positions(f), "key frame {f} moved");
        }
        // Heights and rotations untouched: only the horizontal root moved.
        assert_eq!(out.rotations, m.rotations);
        for f in 0..n {
            assert!((w.frame_positions(f)[0].y - w0.frame_positions(f)[0].y).abs() < 1e-6);
        }
    }

    /// The same clip under a static reference node turned 90° (Bandai's
    /// joint_Root): the body moves the same way in the world, and the
    /// reference node keeps its own transform (the studio finds the root by
    /// which joint moves).
    #[test]
    fn a_reference_node_above_the_root_stays_as_it_is() {
        let n = 21;
        let m = legs(n, |f| 0.5 * f.min(n - 1 - f) as f32, |f| [0.0, 1.0 + 0.1 * (f as f32 * 0.3).sin()]);
        let turn = Quat::from_rotation_y(std::f32::consts::FRAC_PI_2);
        let mut skel = m.skeleton.clone();
        for j in &mut skel.joints {
            j.parent = Some(j.parent.map_or(0, |p| p + 1));
        }
        skel.joints.insert(0, Joint { name: "joint_Root".into(), parent: None, offset: Vec3::ZERO, channels: vec![] });
        let (mut rotations, mut translations) = (vec![], vec![]);
        for f in 0..n {
            rotations.push(turn);
            translations.push(Vec3::new(3.0, 0.0, 0.0));
            for k in 0..5 {
                rotations.push(if k == 0 { turn.inverse() * m.rotations[f * 5] } else { m.rotations[f * 5 + k] });
                let t = m.translations[f * 5 + k];
                translations.push(if k == 0 { turn.inverse() * (t - Vec3::new(3.0, 0.0, 0.0)) } else { t });
            }
        }
        let nested = Motion { skeleton: skel, fps: m.fps, rotations, translations };
        let feet_nested = FootConfig { joints: vec![3, 5], ..feet() };
        let (mut a, mut b) = (m.clone(), nested.clone());
        plant_root(&mut a, 0, &[0, n - 1], &feet(), 1.0);
        plant_root(&mut b, 1, &[0, n - 1], &feet_nested, 1.0);
        let (wa, wb) = (a.fk(), b.fk());
        for f in 0..n {
            assert_eq!(b.translations[f * 6], Vec3::new(3.0, 0.0, 0.0), "frame {f}: the reference node moved");
            for k in 0..5 {
                assert!((wa.frame_positions(f)[k] - wb.frame_positions(f)[k + 1]).length() < 1e-3, "frame {f} joint {k}");
            }
        }
        assert!((wb.frame_positions(10)[1] - nested.fk().frame_positions(10)[1]).length() > 1.0, "nothing was re-timed");
    }

    #[test]
    fn the_keys_distance_goes_into_the_frames_without_a_foot_down() {
        // The keys are 20 cm apart; the left foot stands (slipping) for the
        // first ten frames, then both feet are in the air. The standing frames
        // hold the hips over the foot, the airborne ones cover the distance.
        let n = 21;
        let mut m = legs(n, |f| f as f32, |f| if f < 10 { [0.0, 1.0] } else { [1.0, 1.0] });
        let feet = feet();
        let mut out = m.clone();
        plant_root(&mut out, 0, &[0, n - 1], &feet, 1.0);
        let (w0, w) = (m.fk(), out.fk());
        assert_eq!(w.frame_positions(n - 1), w0.frame_positions(n - 1));
        let x = |f: usize| w.frame_positions(f)[0].x;
        assert!(x(9) < 0.7 * 9.0, "the hips left the standing foot: {} cm (was 9)", x(9));
        let (stance, air) = (x(9) / 9.0, (x(n - 1) - x(10)) / (n - 11) as f32);
        assert!(air > 1.5 * stance, "stance {stance} cm/frame, airborne {air}");
        assert!((x(n - 1) - 20.0).abs() < 1e-4);
        // A body with no foot down keeps its path.
        for f in 0..n {
            m.translations[f * 5].y = 100.0;
        }
        let mut out = m.clone();
        plant_root(&mut out, 0, &[0, n - 1], &feet, 1.0);
        for (a, b) in out.translations.iter().zip(&m.translations) {
            assert!((*a - *b).length() < 1e-4);
        }
    }
}
