//! A key far from where the motion was going is reached smoothly: raise the
//! right arm 60° at the middle key of a 181-frame shot (keys every 30
//! frames) and the hand's peak speed between that key's neighbours stays
//! within 1.5× the larger of the clip's own peak and SLERP's.

use std::sync::atomic::AtomicBool;

use glam::{Quat, Vec3};
use nemf::edit::inbetween::{InbetweenConfig, Key};
use nemf::edit::tasks::inbetween;
use nemf::model::prior::Prior;
use nemf::motion::Motion;

/// `clip` with joint `arm` at frame `f` turned so the limb below it rises by
/// `deg` degrees (about the horizontal axis across the limb, in the world).
fn raise(clip: &Motion, f: usize, arm: usize, hand: usize, deg: f32) -> Motion {
    let mut m = clip.clone();
    let w = clip.fk();
    let (s, h) = (w.frame_positions(f)[arm], w.frame_positions(f)[hand]);
    let d = (h - s).normalize();
    let axis = d.cross(Vec3::Y).normalize();
    let parent = clip.skeleton.joints[arm].parent.map_or(Quat::IDENTITY, |p| clip.world_rotation(f, p));
    let turn = Quat::from_axis_angle(axis, deg.to_radians());
    let nj = clip.joints();
    m.rotations[f * nj + arm] = (parent.inverse() * turn * parent * clip.rot(f, arm)).normalize();
    m
}

/// Largest frame-to-frame speed of joint `j` over frames `range` (clip units a frame).
fn peak_speed(m: &Motion, j: usize, range: std::ops::Range<usize>) -> f32 {
    let w = m.fk();
    range.filter(|&f| f + 1 < m.frames()).map(|f| (w.frame_positions(f + 1)[j] - w.frame_positions(f)[j]).length()).fold(0.0, f32::max)
}

/// The hand's peak speed near the raised key over the larger of the clip's
/// own and SLERP's, for each clip (the 181-frame cut from frame 0).
fn pop_ratios(p: &Prior, clips: &[Motion]) -> Vec<f32> {
    let (arm, hand) = (p.meta.skeleton.find("UpperArm_R").unwrap(), p.meta.skeleton.find("Hand_R").unwrap());
    let mut ratios = Vec::new();
    for (seed, clip) in clips.iter().enumerate() {
        let clip = clip.slice(0, 181);
        let edited = raise(&clip, 90, arm, hand, 60.0);
        let raised = edited.fk().frame_positions(90)[hand].y - clip.fk().frame_positions(90)[hand].y;
        assert!(raised > 10.0, "the edit raises the hand ({raised:.1} cm)");
        let frames: Vec<usize> = (0..=180).step_by(30).collect();
        let keys: Vec<Key> = frames.iter().map(|&f| Key::full(f)).collect();
        let cfg = InbetweenConfig { alternatives: 1, ..Default::default() };
        let r = inbetween(p, &edited, None, &keys, &cfg, &AtomicBool::new(false), &mut |_| {}).unwrap();
        let out = r.splice(&edited, 0);
        let slerp = nemf::edit::baselines::slerp_inbetween(&edited, &frames).unwrap();
        let near = 60..120;
        let (ours, s, own) = (peak_speed(&out, hand, near.clone()), peak_speed(&slerp, hand, near), peak_speed(&clip, hand, 0..181));
        let ratio = ours / own.max(s);
        eprintln!("clip {seed}: hand peak {ours:.2} cm/frame near the key; clip {own:.2}, SLERP {s:.2}: {ratio:.2}×");
        // The key itself is met.
        let at = (out.fk().frame_positions(90)[hand] - edited.fk().frame_positions(90)[hand]).length();
        assert!(at < 0.5, "the hand at the key is {at:.2} cm off");
        ratios.push(ratio);
    }
    ratios
}

#[test]
fn a_raised_arm_is_reached_without_a_pop() {
    let p = Prior::load_default().unwrap();
    let clips: Vec<Motion> = [31, 32].iter().map(|&s| nemf::edit::sample::sample(&p, 181, 30.0, s).unwrap()).collect();
    let worst = pop_ratios(&p, &clips).into_iter().fold(0.0, f32::max);
    assert!(worst <= 1.5, "the hand's peak speed near the raised key is {worst:.2}× the larger of the clip's and SLERP's");
}

/// The same on the first six validation walks of at least 181 frames, where
/// `data/val` has been made (README, *Data and licence*).
#[test]
fn a_raised_arm_on_real_walks_when_available() {
    let dir = std::path::Path::new("data/val");
    if !dir.exists() {
        eprintln!("data/val not present: skipped");
        return;
    }
    let p = Prior::load_default().unwrap();
    let mut files: Vec<_> = std::fs::read_dir(dir).unwrap().flatten().map(|e| e.path()).filter(|f| f.to_string_lossy().contains("walk")).collect();
    files.sort();
    let clips: Vec<Motion> = files.iter().filter_map(|f| nemf::motion::bvh::load(f).ok()).filter(|m| m.frames() >= 181 && m.fps == 30.0).take(6).collect();
    assert_eq!(clips.len(), 6);
    let ratios = pop_ratios(&p, &clips);
    let worst = ratios.iter().copied().fold(0.0, f32::max);
    assert!(worst <= 1.5, "peak-speed ratios {ratios:?}");
}
