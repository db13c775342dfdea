//! Drawn paths for the re-navigation tests on validation walks.

use nemf::model::prior::Prior;
use nemf::motion::skeleton::Motion;

/// The floor distance the clip's root covers over its first window (at
/// least 50 cm).
pub fn travel(p: &Prior, clip: &Motion) -> f32 {
    nemf::edit::renav::travel(clip, p.window(), p.meta.features.root).max(50.0 / p.meta.cm_per_unit)
}

/// A path of `length` from the origin: a quarter circle ("arc"), an S
/// ("s") or a straight diagonal (anything else).
pub fn path(shape: &str, length: f32) -> Vec<[f32; 2]> {
    let n = 40;
    match shape {
        "arc" => {
            let r = length / std::f32::consts::FRAC_PI_2;
            (0..=n).map(|i| i as f32 / n as f32 * std::f32::consts::FRAC_PI_2).map(|a| [r * (1.0 - a.cos()), r * a.sin()]).collect()
        }
        "s" => (0..=n).map(|i| i as f32 / n as f32).map(|u| [0.12 * length * (u * std::f32::consts::TAU).sin(), 0.95 * length * u]).collect(),
        _ => (0..=n).map(|i| i as f32 / n as f32 * length * std::f32::consts::FRAC_1_SQRT_2).map(|d| [d, d]).collect(),
    }
}

/// The validation walks that choose a re-navigation setting and those that
/// check it (`data/val`, README).
pub const CHOOSE: [&str; 4] = ["walk_active_013", "walk_elderly_005", "walk_masculine_025", "walk_normal_001"];
pub const CHECK: [&str; 4] = ["walk_exhausted_007", "walk_feminine_009", "walk_normal_003", "walk_youthful_011"];

/// The validation walk `data/val/dataset-2_{name}.bvh`, or None (said on
/// stderr) where the data set is not made.
pub fn validation_walk(name: &str) -> Option<Motion> {
    let file = std::path::PathBuf::from(format!("data/val/dataset-2_{name}.bvh"));
    let clip = nemf::motion::bvh::load(&file).ok();
    if clip.is_none() {
        eprintln!("{} not present: skipped", file.display());
    }
    clip
}
