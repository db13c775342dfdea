//! Dataset builder on a synthetic folder: windows, padding, split, cache.

mod common;

use glam::Vec3;
use nemf::motion::dataset::{self, WindowConfig};
use nemf::motion::features::{FeatureConfig, JOINT_FEATURES};

#[test]
fn folder_to_windows_through_the_cache() {
    let dir = tempfile::tempdir().unwrap();
    let long = common::walk(300, 30.0);
    let short = common::walk(50, 30.0);
    let tiny = common::walk(8, 30.0);
    let fast = common::walk(120, 60.0);
    dataset::write_dir(dir.path(), &[("long.bvh", &long), ("short.bvh", &short), ("tiny.bvh", &tiny), ("fast.bvh", &fast)]).unwrap();
    std::fs::write(dir.path().join("broken.bvh"), "HIERARCHY\nROOT\n").unwrap();
    let set = dataset::load_dir(dir.path(), false).unwrap();
    assert!(!set.from_cache);
    assert_eq!(set.motions.len(), 4);
    assert_eq!(set.failed.len(), 1);
    assert!(set.failed[0].contains("broken.bvh:2"), "{:?}", set.failed);
    let again = dataset::load_dir(dir.path(), false).unwrap();
    assert!(again.from_cache, "second load reads the cache");
    assert_eq!(again.names, set.names);
    for (a, b) in set.motions.iter().zip(&again.motions) {
        assert_eq!(a, b);
    }
    // Touching the folder invalidates the cache.
    dataset::write_dir(dir.path(), &[("extra.bvh", &short)]).unwrap();
    assert!(!dataset::load_dir(dir.path(), false).unwrap().from_cache);

    let fcfg = FeatureConfig::detect(&long, Vec3::Y);
    assert_eq!(fcfg.root, 0);
    let wcfg = WindowConfig::default();
    let idx: Vec<usize> = (0..set.motions.len()).collect();
    let w = dataset::build_windows(&set.motions, &idx, &fcfg, &wcfg);
    // fast (120 frames at 60 fps → 60 at 30), long (300: 0, 64, 128, 172), short (50), tiny skipped.
    assert_eq!(w.count(), 6, "{:?}", w.valid);
    assert_eq!(w.x.len(), 6 * 128 * 15 * JOINT_FEATURES);
    let mut valid = w.valid.clone();
    valid.sort();
    assert_eq!(valid, vec![50, 60, 128, 128, 128, 128]);
    // Padding holds the last pose: zero velocity after the real frames.
    let k = w.valid.iter().position(|&v| v == 50).unwrap();
    let row = |f: usize, j: usize| &w.x[((k * 128 + f) * 15 + j) * JOINT_FEATURES..][..JOINT_FEATURES];
    assert_eq!(row(100, 3)[0..3], row(60, 3)[0..3]);
    assert!(row(100, 3)[3..6].iter().all(|v| *v == 0.0));
    // Each window starts at the origin facing forward.
    let g = &w.global[k * 128 * 4..];
    assert!(g[3] > 80.0, "root height {}", g[3]);
}
