//! The shipped key encoder: its start is closer to real motion than the
//! VAE's code of a SLERP, and a missing, damaged or foreign encoder file is
//! a warning naming the file while in-betweening falls back to the full
//! schedule.

use std::path::Path;
use std::sync::atomic::AtomicBool;

use nemf::edit::inbetween::{InbetweenConfig, Key, Start};
use nemf::edit::tasks::inbetween;
use nemf::edit::tto::TtoConfig;
use nemf::model::prior::{KeyEncoderState, Prior};
use nemf::motion::Motion;

fn mean_error_cm(a: &Motion, b: &Motion) -> f32 {
    let (wa, wb) = (a.fk(), b.fk());
    wa.positions.iter().zip(&wb.positions).map(|(p, q)| (*p - *q).length()).sum::<f32>() / wa.positions.len() as f32
}

/// The in-between of keys every 20 frames of a motion the prior made, with
/// no optimisation at all: what each start gives by itself.
fn start_error(p: &Prior, clip: &Motion, start: Start) -> f32 {
    let keys: Vec<Key> = (0..clip.frames()).step_by(20).map(Key::full).collect();
    let cfg = InbetweenConfig {
        start,
        tto: TtoConfig { iters: 0, ..Default::default() },
        polish: TtoConfig::polish(0),
        root_iters: 0,
        polish_root_iters: 0,
        ..Default::default()
    };
    let r = inbetween(p, clip, None, &keys, &cfg, &AtomicBool::new(false), &mut |_| {}).unwrap();
    mean_error_cm(&r.splice(clip, 0), clip)
}

#[test]
fn the_learned_start_is_closer_to_the_motion_than_the_slerp_code() {
    let p = Prior::load_default().unwrap();
    assert!(matches!(p.keys(), KeyEncoderState::Ready(_)), "assets/keys.* ship beside the model: {:?}", p.keys().warning());
    let (mut learned, mut slerp) = (0.0, 0.0);
    for seed in [21, 22, 23] {
        let clip = nemf::edit::sample::sample(&p, 121, 30.0, seed).unwrap();
        learned += start_error(&p, &clip, Start::Learned);
        slerp += start_error(&p, &clip, Start::Slerp);
    }
    assert!(learned < 0.9 * slerp, "learned start {learned:.2} cm vs the SLERP's code {slerp:.2} cm (3 clips)");
}

/// A copy of the shipped assets in a temporary folder, `edit` applied to its key encoder files.
fn assets_with(edit: impl FnOnce(&Path)) -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    for f in std::fs::read_dir("assets").unwrap().flatten() {
        std::fs::copy(f.path(), dir.path().join(f.file_name())).unwrap();
    }
    edit(dir.path());
    dir
}

/// Iterations the main answer ran, with a 7-iteration full schedule and a 3-iteration polish.
fn iterations_run(p: &Prior) -> usize {
    let clip = nemf::edit::sample::sample(p, 61, 30.0, 5).unwrap();
    let keys = [Key::full(0), Key::full(30), Key::full(60)];
    let cfg = InbetweenConfig {
        tto: TtoConfig { iters: 7, ..Default::default() },
        polish: TtoConfig::polish(3),
        root_iters: 0,
        polish_root_iters: 0,
        ..Default::default()
    };
    let r = inbetween(p, &clip, None, &keys, &cfg, &AtomicBool::new(false), &mut |_| {}).unwrap();
    assert!(r.solutions[0].key_err_deg < 1e-3, "keys exact on the fallback too");
    r.solutions[0].iters
}

#[test]
fn the_shipped_encoder_runs_the_polish() {
    assert_eq!(iterations_run(&Prior::load_default().unwrap()), 3);
}

#[test]
fn a_missing_damaged_or_foreign_encoder_falls_back_to_the_full_schedule() {
    let missing = assets_with(|d| {
        std::fs::remove_file(d.join("keys.json")).unwrap();
        std::fs::remove_file(d.join("keys.safetensors")).unwrap();
    });
    let damaged = assets_with(|d| {
        let f = d.join("keys.safetensors");
        let bytes = std::fs::read(&f).unwrap();
        std::fs::write(&f, &bytes[..bytes.len() / 3]).unwrap();
    });
    let foreign = assets_with(|d| {
        let f = d.join("keys.json");
        let mut meta: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&f).unwrap()).unwrap();
        meta["prior_epoch"] = serde_json::json!(9999);
        std::fs::write(&f, meta.to_string()).unwrap();
    });
    let bad_json = assets_with(|d| std::fs::write(d.join("keys.json"), "{ not json").unwrap());
    for (dir, missing_file, says) in
        [(&missing, true, "keys.json"), (&damaged, false, "keys.safetensors"), (&foreign, false, "prior epoch 9999"), (&bad_json, false, "keys.json")]
    {
        let p = Prior::load(&dir.path().join("nemf.json")).expect("the prior itself loads");
        match (p.keys(), missing_file) {
            (KeyEncoderState::Missing(_), true) | (KeyEncoderState::Unusable(_), false) => {}
            _ => panic!("{says}: unexpected state {:?}", p.keys().warning()),
        }
        let w = p.keys().warning().expect("a warning for the user");
        assert!(w.contains(says), "warning names the problem: {w}");
        assert!(w.contains("full schedule"), "{w}");
        assert_eq!(iterations_run(&p), 7, "{says}: the full schedule from SLERP");
    }
}

#[test]
fn an_edited_key_resolves_warm_from_the_answer_it_changes() {
    let p = Prior::load_default().unwrap();
    let clip = nemf::edit::sample::sample(&p, 121, 30.0, 8).unwrap();
    let keys: Vec<Key> = (0..=120).step_by(20).map(Key::full).collect();
    let cfg = InbetweenConfig { alternatives: 1, ..Default::default() };
    let cancel = AtomicBool::new(false);
    let first = inbetween(&p, &clip, None, &keys, &cfg, &cancel, &mut |_| {}).unwrap();
    assert!(!first.solutions[0].warm_started);
    // The middle key takes a nearby frame's pose: the previous answer is close.
    let mut edited = clip.clone();
    edited.copy_frame_from(60, &clip, 63);
    let warm = InbetweenConfig { warm: Some(first.solutions[0].codes.clone()), ..cfg.clone() };
    let r = inbetween(&p, &edited, None, &keys, &warm, &cancel, &mut |_| {}).unwrap();
    let s = &r.solutions[0];
    assert!(s.warm_started, "the previous answer fits the edited keys better than a fresh start");
    assert_eq!(s.iters, warm.warm_polish.iters + warm.polish_root_iters);
    assert!(s.key_err_deg < 1e-3 && s.key_err_root < 1e-3, "keys exact from a warm start");
    // Codes of another span are not a start for this one.
    let shorter: Vec<Key> = (0..=100).step_by(20).map(Key::full).collect();
    let r = inbetween(&p, &edited, None, &shorter, &warm, &cancel, &mut |_| {}).unwrap();
    assert!(!r.solutions[0].warm_started);
}

#[test]
fn training_keys_include_root_only_keys_marked_as_the_solve_marks_them() {
    use rand::SeedableRng;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let (mut root_only, mut partial) = (0, 0);
    for _ in 0..3000 {
        let p = nemf::model::train::draw_pattern(128, 22, 1, false, &mut rng);
        let frames = p.frames();
        assert!(frames.windows(2).all(|w| w[0] < w[1]) && *frames.last().unwrap() < p.len && p.len <= 128, "{frames:?}");
        for (_, joints, orient) in &p.keys {
            if let Some(js) = joints {
                partial += 1;
                // The root orientation is keyed exactly when the root joint is, as in the solve.
                assert_eq!(*orient, js.contains(&1), "{js:?}");
                root_only += usize::from(js.as_slice() == [1]);
            }
        }
    }
    assert!(partial > 100 && root_only * 5 > partial && root_only * 2 < partial, "{root_only} root-only of {partial} partial keys");
}

/// `keys_short_gaps` draws short gaps as often as long ones on a log scale:
/// regular keys 5–15 frames apart become about as common as 40–120 apart.
#[test]
fn short_gap_training_draws_favour_short_gaps() {
    use rand::SeedableRng;
    let share = |short: bool| {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let (mut few, mut all) = (0usize, 0usize);
        for _ in 0..4000 {
            let p = nemf::model::train::draw_pattern(128, 22, 1, short, &mut rng);
            let f = p.frames();
            // The regular patterns: all gaps equal.
            let gaps: Vec<usize> = f.windows(2).map(|w| w[1] - w[0]).collect();
            if !gaps.is_empty() && gaps.iter().all(|&g| g == gaps[0]) && gaps[0] >= 5 {
                all += 1;
                few += usize::from(gaps[0] <= 15);
            }
        }
        few as f64 / all.max(1) as f64
    };
    let (uniform, log) = (share(false), share(true));
    assert!(uniform < 0.15 && log > 0.25, "gaps of 5–15 frames: {uniform:.2} of regular patterns uniformly, {log:.2} log-uniformly");
}
