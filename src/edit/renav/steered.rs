//! Where re-navigation's global code starts: the reference turned along
//! the drawn path.

use glam::{Quat, Vec3};

use crate::motion::features::{Decomposed, FeatureConfig};

/// The reference window turned to walk the drawn path: each frame's root
/// orientation yawed by the angle from the reference's direction of travel
/// (smoothed over ±8 frames; its facing where it hardly moves) to the path's
/// tangent there, unwrapped and smoothed over time. Its global code is where
/// the optimisation of z_g starts: the prior's own orientation track for a
/// body that already turns with the path, so the solve refines the turn
/// instead of discovering it from the mean (z_g = 0).
pub(super) fn steered(d: &Decomposed, t: usize, tang: &[f32], fcfg: &FeatureConfig) -> Decomposed {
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
