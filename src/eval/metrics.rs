//! Metrics of the paper (§4, supplement §2.4) and of the LAFAN1 benchmark.
//!
//! All take a ground truth and a prediction of the same length on the same
//! skeleton. Lengths are converted to centimetres with `cm` (the skeleton's
//! unit in cm: 1 for Bandai's centimetre BVH, 100 for metres).

use glam::Quat;

use crate::motion::features::{Decomposed, FeatureConfig, Normalizer, ancestors};
use crate::motion::rotation::geodesic;
use crate::motion::skeleton::Motion;

pub use crate::motion::units::units_to_cm;
pub use crate::rig::feet::{FootConfig, foot_skating, foot_skating_world};

/// Reconstruction errors of one clip.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct Recon {
    pub mre_deg: f32,
    pub mpe_cm: f32,
    pub moe_deg: f32,
    pub mte_cm: f32,
    pub fde_cm: f32,
}

/// MRE over local rotations of the joints below the root, MOE over the
/// root's world rotation, MPE over root-aligned world positions, MTE over
/// root positions, FDE over world positions of the last frame.
pub fn recon(gt: &Motion, pred: &Motion, fcfg: &FeatureConfig, cm: f32) -> Recon {
    let n = gt.frames().min(pred.frames());
    if n == 0 {
        return Recon::default();
    }
    let (dg, dp) = (Decomposed::from_motion(gt, fcfg), Decomposed::from_motion(pred, fcfg));
    let (wg, wp) = (gt.fk(), pred.fk());
    let anc = ancestors(&gt.skeleton, fcfg.root);
    let nj = gt.joints();
    let body: Vec<usize> = (0..nj).filter(|&j| j != fcfg.root && !anc.contains(&j)).collect();
    let mut r = Recon::default();
    let (mut rot, mut pos) = (0f64, 0f64);
    for f in 0..n {
        for &j in &body {
            rot += geodesic(dg.local[f * nj + j], dp.local[f * nj + j]) as f64;
        }
        let (pg, pp) = (wg.frame_positions(f), wp.frame_positions(f));
        let (rg, rp) = (pg[fcfg.root], pp[fcfg.root]);
        for &j in &body {
            pos += ((pg[j] - rg) - (pp[j] - rp)).length() as f64;
        }
        r.moe_deg += geodesic(dg.root_orient[f], dp.root_orient[f]).to_degrees();
        r.mte_cm += (rg - rp).length() * cm;
    }
    let cnt = (n * body.len().max(1)) as f64;
    r.mre_deg = (rot / cnt).to_degrees() as f32;
    r.mpe_cm = (pos / cnt) as f32 * cm;
    r.moe_deg /= n as f32;
    r.mte_cm /= n as f32;
    let (pg, pp) = (wg.frame_positions(n - 1), wp.frame_positions(n - 1));
    r.fde_cm = pg.iter().zip(pp).map(|(a, b)| (*a - *b).length()).sum::<f32>() / nj as f32 * cm;
    r
}

/// LAFAN1's L2P: L2 norm over all global joint coordinates per frame
/// (normalised by dataset statistics when given), averaged over frames.
pub fn l2p(gt: &Motion, pred: &Motion, norm: Option<&Normalizer>) -> f32 {
    let (wg, wp) = (gt.fk(), pred.fk());
    let n = wg.frames().min(wp.frames());
    let mut total = 0f64;
    for f in 0..n {
        let mut a: Vec<f32> = wg.frame_positions(f).iter().flat_map(|p| p.to_array()).collect();
        let mut b: Vec<f32> = wp.frame_positions(f).iter().flat_map(|p| p.to_array()).collect();
        if let Some(nm) = norm {
            nm.apply(&mut a);
            nm.apply(&mut b);
        }
        total += a.iter().zip(&b).map(|(x, y)| ((x - y) * (x - y)) as f64).sum::<f64>().sqrt();
    }
    (total / n.max(1) as f64) as f32
}

/// Global quaternions with consistent signs along time (w ≥ 0 at frame 0,
/// then the sign closest to the previous frame), as LAFAN1 does.
fn global_quats(m: &Motion) -> Vec<Quat> {
    let w = m.fk();
    let nj = m.joints();
    let mut q = w.rotations;
    for f in 0..w.positions.len() / nj.max(1) {
        for j in 0..nj {
            let i = f * nj + j;
            let r = q[i];
            q[i] = if f == 0 {
                if r.w < 0.0 { -r } else { r }
            } else if r.dot(q[i - nj]) < 0.0 {
                -r
            } else {
                r
            };
        }
    }
    q
}

/// LAFAN1's L2Q: L2 norm over all global quaternion components per frame.
pub fn l2q(gt: &Motion, pred: &Motion) -> f32 {
    let (a, b) = (global_quats(gt), global_quats(pred));
    let nj = gt.joints();
    let n = (a.len().min(b.len())) / nj.max(1);
    let mut total = 0f64;
    for f in 0..n {
        let mut s = 0f64;
        for j in 0..nj {
            let (x, y) = (a[f * nj + j], b[f * nj + j]);
            // Pick the sign of y closest to x: both describe the same rotation.
            let y = if x.dot(y) < 0.0 { -y } else { y };
            s += (x - y).length_squared() as f64;
        }
        total += s.sqrt();
    }
    (total / n.max(1) as f64) as f32
}

/// Normalised Power Spectrum Similarity (Gopalakrishnan et al. 2019) on the
/// global quaternion channels: per channel the earth mover's distance between
/// normalised power spectra, averaged with weights of the ground truth's power.
pub fn npss(gt: &Motion, pred: &Motion) -> f32 {
    let (a, b) = (global_quats(gt), global_quats(pred));
    let nj = gt.joints();
    let n = (a.len().min(b.len())) / nj.max(1);
    let series = |q: &[Quat], j: usize, c: usize| -> Vec<f32> { (0..n).map(|f| q[f * nj + j].to_array()[c]).collect() };
    let mut num = 0f64;
    let mut den = 0f64;
    for j in 0..nj {
        for c in 0..4 {
            let pg = power_spectrum(&series(&a, j, c));
            let pp = power_spectrum(&series(&b, j, c));
            let (sg, sp): (f64, f64) = (pg.iter().sum(), pp.iter().sum());
            if sg <= 1e-12 {
                continue;
            }
            let (mut cg, mut cp, mut emd) = (0f64, 0f64, 0f64);
            for k in 0..pg.len() {
                cg += pg[k] / sg;
                cp += if sp > 1e-12 { pp[k] / sp } else { 0.0 };
                emd += (cg - cp).abs();
            }
            num += emd * sg;
            den += sg;
        }
    }
    if den > 0.0 { (num / den) as f32 } else { 0.0 }
}

/// |DFT|² of a real series, bins 0..=n/2 (direct DFT: windows are short).
fn power_spectrum(x: &[f32]) -> Vec<f64> {
    let n = x.len();
    (0..=n / 2)
        .map(|k| {
            let (mut re, mut im) = (0f64, 0f64);
            for (t, &v) in x.iter().enumerate() {
                let a = -2.0 * std::f64::consts::PI * (k * t) as f64 / n as f64;
                re += v as f64 * a.cos();
                im += v as f64 * a.sin();
            }
            re * re + im * im
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::motion::skeleton::{Joint, Skeleton};
    use glam::Vec3;

    fn skel() -> Skeleton {
        let j = |name: &str, parent: Option<usize>, off: Vec3| Joint { name: name.into(), parent, offset: off, channels: vec![] };
        Skeleton {
            joints: vec![
                j("Hips", None, Vec3::ZERO),
                j("Leg_L", Some(0), Vec3::new(10.0, 0.0, 0.0)),
                j("Leg_R", Some(0), Vec3::new(-10.0, 0.0, 0.0)),
                j("Foot_L", Some(1), Vec3::new(0.0, -50.0, 0.0)),
            ],
            end_sites: vec![],
        }
    }

    /// A standing person of `k` units per cm (head 170 cm up, arms out).
    fn person(k: f32, root: Quat) -> Motion {
        let j = |name: &str, parent: Option<usize>, off: Vec3| Joint { name: name.into(), parent, offset: off * k, channels: vec![] };
        let skeleton = Skeleton {
            joints: vec![
                j("Hips", None, Vec3::new(0.0, 95.0, 0.0)),
                j("Spine", Some(0), Vec3::new(0.0, 50.0, 0.0)),
                j("Head", Some(1), Vec3::new(0.0, 25.0, 0.0)),
                j("Arm_L", Some(1), Vec3::new(70.0, 0.0, 0.0)),
                j("Arm_R", Some(1), Vec3::new(-70.0, 0.0, 0.0)),
                j("Leg_L", Some(0), Vec3::new(10.0, -50.0, 0.0)),
                j("Foot_L", Some(5), Vec3::new(0.0, -45.0, 0.0)),
                j("Leg_R", Some(0), Vec3::new(-10.0, -50.0, 0.0)),
                j("Foot_R", Some(7), Vec3::new(0.0, -45.0, 0.0)),
            ],
            end_sites: vec![],
        };
        let n = skeleton.len();
        let mut rotations = vec![Quat::IDENTITY; n];
        rotations[0] = root;
        let translations = skeleton.joints.iter().map(|j| j.offset).collect();
        Motion { skeleton, fps: 30.0, rotations, translations }
    }

    #[test]
    fn units_are_guessed_from_height_and_size() {
        assert_eq!(units_to_cm(&person(1.0, Quat::IDENTITY)), 1.0);
        assert_eq!(units_to_cm(&person(0.01, Quat::IDENTITY)), 100.0);
        assert_eq!(units_to_cm(&person(10.0, Quat::IDENTITY)), 0.1);
        assert_eq!(units_to_cm(&person(1.0 / 2.54, Quat::IDENTITY)), 2.54, "a person in inches");
        // Leaning far over at frame 0, in centimetres: ~62 cm "tall", still 170+ across.
        let leaning = person(1.0, Quat::from_rotation_x(1.2));
        assert_eq!(units_to_cm(&leaning), 1.0);
        // Under 40 units tall: centimetres, as before (a small rig, or a
        // scaled export whose unit cannot be told).
        assert_eq!(units_to_cm(&person(0.2, Quat::IDENTITY)), 1.0);
    }

    fn clip(frames: usize, f: impl Fn(usize, usize) -> (Quat, Vec3)) -> Motion {
        let s = skel();
        let mut rotations = vec![];
        let mut translations = vec![];
        for fr in 0..frames {
            for j in 0..s.len() {
                let (q, t) = f(fr, j);
                rotations.push(q);
                translations.push(if j == 0 { t } else { s.joints[j].offset });
            }
        }
        Motion { skeleton: s, fps: 30.0, rotations, translations }
    }

    fn cfg() -> FeatureConfig {
        FeatureConfig { up: Vec3::Y, root: 0, forward: Vec3::Z }
    }

    #[test]
    fn recon_known_values() {
        let gt = clip(4, |_, _| (Quat::IDENTITY, Vec3::new(0.0, 60.0, 0.0)));
        // Leg_L bent by 30°, root shifted by 3 cm along X.
        let pred = clip(4, |_, j| {
            let q = if j == 1 { Quat::from_rotation_z(30f32.to_radians()) } else { Quat::IDENTITY };
            (q, Vec3::new(3.0, 60.0, 0.0))
        });
        let r = recon(&gt, &pred, &cfg(), 1.0);
        // MRE averages over the 3 body joints: 30° / 3.
        assert!((r.mre_deg - 10.0).abs() < 1e-3, "{r:?}");
        // Foot_L swings on a 50 cm leg: chord 2·50·sin 15°, averaged over 3 joints.
        let chord = 2.0 * 50.0 * 15f32.to_radians().sin();
        assert!((r.mpe_cm - chord / 3.0).abs() < 1e-3, "{r:?}");
        assert!(r.moe_deg.abs() < 1e-3);
        assert!((r.mte_cm - 3.0).abs() < 1e-4);
        // FDE over all 4 joints: three shift by 3, Foot_L by |3 + chord dir|.
        let foot = Vec3::new(10.0, -50.0, 0.0);
        let bent = Vec3::new(10.0, 0.0, 0.0) + Quat::from_rotation_z(30f32.to_radians()) * Vec3::new(0.0, -50.0, 0.0);
        let d = (bent + Vec3::new(3.0, 0.0, 0.0) - foot).length();
        assert!((r.fde_cm - (9.0 + d) / 4.0).abs() < 1e-3, "{r:?}");
        // The metric scales with the unit.
        assert!((recon(&gt, &pred, &cfg(), 100.0).mte_cm - 300.0).abs() < 1e-2);
    }

    #[test]
    fn moe_counts_root_rotation() {
        let gt = clip(2, |_, _| (Quat::IDENTITY, Vec3::ZERO));
        let pred = clip(2, |_, j| (if j == 0 { Quat::from_rotation_y(0.5) } else { Quat::IDENTITY }, Vec3::ZERO));
        let r = recon(&gt, &pred, &cfg(), 1.0);
        assert!((r.moe_deg - 0.5f32.to_degrees()).abs() < 1e-3);
        assert!(r.mre_deg.abs() < 1e-4, "the root's rotation is not part of MRE");
    }

    #[test]
    fn foot_skating_known_values() {
        // The foot slides 1 cm/frame while resting on the floor: s = v.
        let slide = clip(5, |f, _| (Quat::IDENTITY, Vec3::new(f as f32, 50.0, 0.0)));
        let feet = FootConfig { joints: vec![3], threshold_cm: vec![8.0], rest_height: vec![0.0], up: Vec3::Y };
        assert!((foot_skating(&slide, &feet, 1.0) - 1.0).abs() < 1e-5);
        // At h = H/2 the weight is 2 - √2.
        let half = FootConfig { rest_height: vec![-4.0], ..feet.clone() };
        assert!((foot_skating(&slide, &half, 1.0) - (2.0 - 2f32.sqrt())).abs() < 1e-4);
        // Above the threshold nothing counts.
        let high = FootConfig { rest_height: vec![-9.0], ..feet.clone() };
        assert_eq!(foot_skating(&slide, &high, 1.0), 0.0);
        // Vertical motion is not skating.
        let lift = clip(5, |f, _| (Quat::IDENTITY, Vec3::new(0.0, 50.0 + f as f32 * 0.01, 0.0)));
        assert!(foot_skating(&lift, &feet, 1.0) < 1e-6);
    }

    #[test]
    fn foot_config_finds_feet_and_rest_height() {
        let m = clip(3, |_, _| (Quat::IDENTITY, Vec3::new(0.0, 62.0, 0.0)));
        let fc = FootConfig::detect(&[&m], Vec3::Y);
        assert_eq!(fc.joints, vec![3]);
        assert_eq!(fc.threshold_cm, vec![8.0]);
        assert!((fc.rest_height[0] - 12.0).abs() < 1e-4);
    }

    #[test]
    fn lafan_metrics_known_values() {
        let gt = clip(3, |_, _| (Quat::IDENTITY, Vec3::ZERO));
        let shifted = clip(3, |_, _| (Quat::IDENTITY, Vec3::new(0.0, 0.0, 2.0)));
        // Every one of the 4 joints moves 2: √(4·4) = 4 per frame.
        assert!((l2p(&gt, &shifted, None) - 4.0).abs() < 1e-5);
        let norm = Normalizer { mean: vec![0.0; 12], std: vec![2.0; 12] };
        assert!((l2p(&gt, &shifted, Some(&norm)) - 2.0).abs() < 1e-5);
        assert!(l2q(&gt, &shifted).abs() < 1e-6);
        // A 180° root flip of the sign does not count; a real rotation does.
        let turned = clip(3, |_, j| (if j == 0 { Quat::from_rotation_y(1.0) } else { Quat::IDENTITY }, Vec3::ZERO));
        let e = (Quat::IDENTITY - Quat::from_rotation_y(1.0)).length();
        assert!((l2q(&gt, &turned) - (4.0 * e * e).sqrt()).abs() < 1e-5);
        assert!(npss(&gt, &gt).abs() < 1e-6);
    }

    #[test]
    fn npss_grows_with_spectral_difference() {
        let wave = |freq: f32| {
            clip(32, move |f, j| {
                let a = if j == 1 { (f as f32 * freq).sin() * 0.5 } else { 0.0 };
                (Quat::from_rotation_z(a), Vec3::ZERO)
            })
        };
        let base = wave(0.4);
        let near = npss(&base, &wave(0.45));
        let far = npss(&base, &wave(1.5));
        assert!(near < far, "{near} {far}");
        assert!(npss(&base, &base) < 1e-6);
    }
}
