//! A redrawn path re-navigates from the walk it replaces: the warm start
//! is taken only where it fits the new path better than the steered start,
//! and it ends as close to the path as a fresh solve in fewer iterations.

use std::sync::atomic::AtomicBool;

use nemf::edit::renav::{RENAV_ITERS, RENAV_WARM_ITERS, RenavConfig, drag_end, renavigate};
use nemf::model::prior::Prior;

mod common;
use common::paths::{CHECK, CHOOSE, path, travel, validation_walk};

fn cm(p: &Prior, units: f32) -> f32 {
    units * p.meta.cm_per_unit
}

#[test]
fn a_redrawn_path_re_solves_from_the_walk_it_replaces() {
    let p = Prior::load_default().unwrap();
    let clip = nemf::edit::sample::sample(&p, 128, 30.0, 11).unwrap();
    let arc = path("arc", travel(&p, &clip));
    let cancel = AtomicBool::new(false);
    let cold = RenavConfig::default();
    let first = renavigate(&p, &clip, &arc, &cold, &cancel, &mut |_| {}).unwrap();
    let codes = first.codes[0].clone();
    assert_eq!((first.codes.len(), first.warm_started), (1, 0));
    // The user drags the end of the path aside.
    let edit = drag_end(&arc, 0.15);
    let fresh = renavigate(&p, &clip, &edit, &cold, &cancel, &mut |_| {}).unwrap();
    let warm = renavigate(&p, &clip, &edit, &RenavConfig { warm: vec![codes.clone()], ..cold.clone() }, &cancel, &mut |_| {}).unwrap();
    assert_eq!(warm.warm_started, 1, "the previous walk fits the dragged path better than the steered start");
    assert_eq!((warm.iters, fresh.iters), (RENAV_WARM_ITERS, RENAV_ITERS));
    let (w, f) = (cm(&p, warm.path_err), cm(&p, fresh.path_err));
    assert!(w <= 1.25 * f + 0.5, "warm start {w:.2} cm off the path against a fresh solve's {f:.2}");
    assert!(warm.energy <= fresh.energy + 0.01, "warm energy {} against fresh {}", warm.energy, fresh.energy);
    // Codes far from any walk fit worse than the steered start, alone or
    // with the steered z_g: not taken.
    let (zl, zg) = (codes.z_l.ones_like().unwrap() * 3.0, codes.z_g.ones_like().unwrap() * 3.0);
    let junk = nemf::edit::renav::RenavCodes { z_l: zl.unwrap(), z_g: zg.unwrap() };
    let not_taken = renavigate(&p, &clip, &edit, &RenavConfig { warm: vec![junk], ..cold }, &cancel, &mut |_| {}).unwrap();
    assert!(not_taken.warm_started == 0 && not_taken.iters == RENAV_ITERS);
}

/// A path longer than a window keeps each window's codes, and a redrawn one
/// re-solves each window from its own.
#[test]
fn a_long_redrawn_path_re_solves_each_window_warm() {
    let p = Prior::load_default().unwrap();
    let clip = nemf::edit::sample::sample(&p, 128, 30.0, 11).unwrap();
    let long = path("diag", 2.2 * travel(&p, &clip));
    let cancel = AtomicBool::new(false);
    let first = renavigate(&p, &clip, &long, &RenavConfig::default(), &cancel, &mut |_| {}).unwrap();
    let windows = first.codes.len();
    assert!(windows >= 2 && first.iters == windows * RENAV_ITERS, "{windows} windows, {} iterations", first.iters);
    // The studio's preview of every window's codes walks the result's floor
    // path (the foot cleanup leaves it alone); of the first window alone,
    // that window's.
    let all: Vec<Option<_>> = first.codes.iter().cloned().map(Some).collect();
    let preview = nemf::edit::renav::Preview::new(&p, &clip, &long).unwrap();
    let pv = preview.of(&p, &all, 30.0).unwrap().expect("codes for every window");
    assert_eq!(pv.frames(), first.motion.frames());
    let root = p.meta.features.root;
    let (nj, fj) = (pv.joints(), first.motion.joints());
    let floor = |v: glam::Vec3| glam::Vec2::new(v.x, v.z);
    let off = (0..pv.frames()).map(|f| (floor(pv.translations[f * nj + root]) - floor(first.motion.translations[f * fj + root])).length()).fold(0f32, f32::max);
    assert!(off < 1e-3 * travel(&p, &clip), "the preview's root is {off} from the result's");
    let one = preview.of(&p, &all[..1], 30.0).unwrap().expect("the first window's codes");
    assert_eq!(one.frames(), clip.frames().min(p.window()));
    assert!(preview.of(&p, &[None], 30.0).unwrap().is_none());
    let edit = drag_end(&long, 0.1);
    let warm = RenavConfig { warm: first.codes.clone(), ..RenavConfig::default() };
    let again = renavigate(&p, &clip, &edit, &warm, &cancel, &mut |_| {}).unwrap();
    assert_eq!(again.codes.len(), windows);
    assert!(again.warm_started >= 1 && again.iters < windows * RENAV_ITERS, "{} of {windows} windows warm, {} iterations", again.warm_started, again.iters);
    let fresh = renavigate(&p, &clip, &edit, &RenavConfig::default(), &cancel, &mut |_| {}).unwrap();
    let (w, f) = (cm(&p, again.path_err), cm(&p, fresh.path_err));
    eprintln!("{windows} windows: warm {} iterations, {w:.2} cm; fresh {} iterations, {f:.2} cm", again.iters, fresh.iters);
    assert!(w <= 1.25 * f + 0.5, "warm windows {w:.2} cm off the path against fresh {f:.2}");
}

/// The warm start on validation walks, each along 3 paths, each path's end
/// then dragged aside by 15 % of its length: fresh 140 iterations against
/// warm starts of N. The first 4 walks chose [`RENAV_WARM_ITERS`]; the
/// others check it (`cargo test --release --test renav_warm -- --ignored
/// --nocapture`, with `data/val` made).
#[test]
#[ignore]
fn warm_start_on_validation_walks() {
    let p = Prior::load_default().unwrap();
    measure(&p, "chosen on", &CHOOSE);
    measure(&p, "checked on", &CHECK);
}

fn measure(p: &Prior, label: &str, names: &[&str]) {
    let cancel = AtomicBool::new(false);
    let lens = [40usize, 60, 80];
    let (mut fresh_sum, mut warm_sum) = ((0f32, 0f32, 0f32, 0f32), vec![(0f32, 0f32, 0f32, 0f32); lens.len()]);
    let mut n = 0;
    for name in names {
        let Some(clip) = validation_walk(name) else { continue };
        for shape in ["arc", "s", "diag"] {
            let before = path(shape, travel(p, &clip));
            let first = renavigate(p, &clip, &before, &RenavConfig::default(), &cancel, &mut |_| {}).unwrap();
            let edit = drag_end(&before, 0.15);
            let t = std::time::Instant::now();
            let fresh = renavigate(p, &clip, &edit, &RenavConfig::default(), &cancel, &mut |_| {}).unwrap();
            let fresh_ms = t.elapsed().as_secs_f32() * 1e3;
            let mut row = format!("{name} {shape}: fresh {:.3} {:.2} cm {fresh_ms:.0} ms", fresh.energy, cm(p, fresh.path_err));
            for (k, &iters) in lens.iter().enumerate() {
                let cfg = RenavConfig { warm: first.codes.clone(), warm_iters: iters, ..RenavConfig::default() };
                let t = std::time::Instant::now();
                let w = renavigate(p, &clip, &edit, &cfg, &cancel, &mut |_| {}).unwrap();
                let ms = t.elapsed().as_secs_f32() * 1e3;
                row.push_str(&format!(
                    " | warm {iters}{} {:.3} {:.2} cm {ms:.0} ms",
                    if w.warm_started > 0 { "" } else { " (cold)" },
                    w.energy,
                    cm(p, w.path_err)
                ));
                let s = &mut warm_sum[k];
                *s = (s.0 + w.energy, s.1 + cm(p, w.path_err), s.2.max(cm(p, w.path_err)), s.3 + ms);
            }
            let f = &mut fresh_sum;
            *f = (f.0 + fresh.energy, f.1 + cm(p, fresh.path_err), f.2.max(cm(p, fresh.path_err)), f.3 + fresh_ms);
            n += 1;
            eprintln!("{row}");
        }
    }
    if n == 0 {
        return;
    }
    let k = n as f32;
    let f = fresh_sum;
    eprintln!("{label}: fresh {RENAV_ITERS}: energy {:.3}, path error {:.2} cm (max {:.2}), {:.0} ms", f.0 / k, f.1 / k, f.2, f.3 / k);
    for (i, s) in warm_sum.iter().enumerate() {
        eprintln!("{label}: warm {}: energy {:.3}, path error {:.2} cm (max {:.2}), {:.0} ms", lens[i], s.0 / k, s.1 / k, s.2, s.3 / k);
    }
}
