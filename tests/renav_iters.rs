//! Re-navigation's iteration count against its quality, on validation
//! walks: the energy's terms (style: soft-DTW to the reference's poses;
//! facing against the path), the root's distance from the drawn path, and
//! foot skating after the cleanup, for schedules of N iterations with the
//! root brought onto the path after the solve (`path_follow_s`) or not.
//! `cargo test --release --test renav_iters -- --ignored --nocapture`,
//! with `data/val` made (README). The first four walks choose; the other
//! four check.

use std::sync::atomic::AtomicBool;

use nemf::edit::renav::{RenavConfig, renavigate, tto_schedule};
use nemf::model::prior::Prior;
use nemf::motion::skeleton::Motion;

mod common;
use common::paths::{CHECK, CHOOSE, path, travel, validation_walk};

#[test]
#[ignore]
fn iterations_against_quality_on_validation_walks() {
    let p = Prior::load_default().unwrap();
    let iters: Vec<usize> =
        std::env::var("RENAV_ITERS_LIST").ok().map(|s| s.split(',').map(|x| x.trim().parse().unwrap()).collect()).unwrap_or_else(|| vec![60, 80, 100, 140]);
    let follows: Vec<f32> =
        std::env::var("RENAV_FOLLOW_LIST").ok().map(|s| s.split(',').map(|x| x.trim().parse().unwrap()).collect()).unwrap_or_else(|| vec![0.0, 0.5]);
    for (label, names) in [("chosen on", CHOOSE), ("checked on", CHECK)] {
        for &n in &iters {
            for &follow in &follows {
                measure(&p, label, &names, n, follow);
            }
        }
    }
}

fn measure(p: &Prior, label: &str, names: &[&str], iters: usize, follow: f32) {
    let cancel = AtomicBool::new(false);
    let cm = p.meta.cm_per_unit;
    let (mut k, mut sum) = (0usize, [0f32; 7]);
    let mut worst = 0f32;
    for name in names {
        let Some(clip) = validation_walk(name) else { continue };
        let feet = nemf::rig::feet::FootConfig::detect(&[&clip], glam::Vec3::Y);
        let clip_cm = nemf::motion::units::units_to_cm(&clip);
        for shape in ["arc", "s", "diag"] {
            let route = path(shape, travel(p, &clip));
            let cfg = RenavConfig { tto: tto_schedule(iters), path_follow_s: follow, ..RenavConfig::default() };
            let mut terms = Vec::new();
            let r = renavigate(p, &clip, &route, &cfg, &cancel, &mut |pr| terms = pr.terms.clone()).unwrap();
            let term = |n: &str| terms.iter().find(|t| t.0 == n).map_or(f32::NAN, |t| t.1);
            let fs = nemf::rig::feet::foot_skating(&r.motion, &feet, clip_cm);
            let facing = facing_error_deg(p, &clip, &r.motion, &route);
            let row = [r.energy, term("sim"), term("angle"), term("traj") * 100.0, r.path_err * cm, fs, facing];
            for (s, v) in sum.iter_mut().zip(row) {
                *s += v;
            }
            worst = worst.max(r.path_err * cm);
            k += 1;
        }
    }
    if k == 0 {
        return;
    }
    let m: Vec<f32> = sum.iter().map(|s| s / k as f32).collect();
    eprintln!(
        "{label}, {iters} iterations, follow {follow} s: energy {:.4}, sim {:.4}, angle {:.4}, traj {:.2} cm, path error {:.2} cm (max {worst:.2}), foot skating {:.3} cm/frame, facing {:.2}°",
        m[0], m[1], m[2], m[3], m[4], m[5], m[6]
    );
}

/// Mean |difference|, in degrees, between the result's facing relative to
/// the path's direction and the reference's facing relative to its own
/// direction of travel, frame by frame over the window (a walk that faces
/// where it goes as the reference did scores 0).
fn facing_error_deg(p: &Prior, clip: &Motion, result: &Motion, route: &[[f32; 2]]) -> f32 {
    let fcfg = &p.meta.features;
    let flat = |v: glam::Vec3| glam::Vec2::new(v.x, v.z).normalize_or_zero();
    let offsets = |m: &Motion, dir: &dyn Fn(usize, &nemf::motion::skeleton::WorldPose) -> glam::Vec2, n: usize| -> Vec<f32> {
        let w = m.fk();
        (0..n.min(w.frames()))
            .map(|f| {
                let face = flat(w.frame_rotations(f)[fcfg.root] * fcfg.forward);
                let d = dir(f, &w);
                d.perp_dot(face).atan2(d.dot(face))
            })
            .collect()
    };
    let n = p.window().min(result.frames());
    let pts = nemf::edit::renav::resample_path(route, n);
    let along = move |f: usize, _: &nemf::motion::skeleton::WorldPose| {
        let (a, b) = if f + 1 < n { (f, f + 1) } else { (f - 1, f) };
        glam::Vec2::new(pts[b][0] - pts[a][0], pts[b][1] - pts[a][1]).normalize_or_zero()
    };
    let travel = |f: usize, w: &nemf::motion::skeleton::WorldPose| {
        let (a, b) = (f.saturating_sub(4), (f + 4).min(w.frames() - 1));
        flat(w.frame_positions(b)[fcfg.root] - w.frame_positions(a)[fcfg.root])
    };
    let got = offsets(result, &along, n);
    let want = offsets(clip, &travel, n);
    let k = got.len().min(want.len());
    let wrap = |a: f32| (a + std::f32::consts::PI).rem_euclid(std::f32::consts::TAU) - std::f32::consts::PI;
    (0..k).map(|f| wrap(got[f] - want[f]).abs().to_degrees()).sum::<f32>() / k.max(1) as f32
}
