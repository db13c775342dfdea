//! Motion tasks with the shipped model: in-betweening hits its keys, bad
//! requests fail with clear errors, blending and swapping decode.

mod common;

use std::sync::atomic::AtomicBool;

use nemf::edit::inbetween::{InbetweenConfig, InbetweenError, Key};
use nemf::edit::tasks::inbetween;
use nemf::edit::tto::TtoConfig;
use nemf::model::prior::Prior;

fn quick() -> InbetweenConfig {
    InbetweenConfig { tto: TtoConfig { iters: 40, ..Default::default() }, root_iters: 5, alternatives: 2, ..Default::default() }
}

#[test]
fn inbetween_hits_every_key_and_splices() {
    let prior = Prior::load_default().unwrap();
    let clip = nemf::edit::sample::sample(&prior, 100, 30.0, 21).unwrap();
    let keys: Vec<Key> = [10, 30, 55, 90].into_iter().map(Key::full).collect();
    let mut reports = 0;
    let r = inbetween(&prior, &clip, None, &keys, &quick(), &AtomicBool::new(false), &mut |_| reports += 1).unwrap();
    assert!(reports >= 2);
    assert_eq!(r.solutions.len(), 2);
    assert!(r.solutions[0].energy <= r.solutions[1].energy, "ranked by energy");
    for s in &r.solutions {
        assert!(s.key_err_deg <= 0.1, "{}", s.key_err_deg);
        assert!(s.key_err_root * 10.0 <= 1.0, "root off by {} cm", s.key_err_root);
        assert!(s.key_err_deg_raw >= s.key_err_deg);
        assert_eq!(s.span.frames(), 81);
    }
    // The spliced clip keeps the frames outside the keys and hits the keys in world space.
    let out = r.splice(&clip, 0);
    assert_eq!(out.frames(), clip.frames());
    let (wo, wc) = (out.fk(), clip.fk());
    for f in [0, 5, 10, 30, 55, 90, 95, 99] {
        for (a, b) in wo.frame_positions(f).iter().zip(wc.frame_positions(f)) {
            assert!((*a - *b).length() < 0.05, "frame {f}: {a} vs {b}");
        }
    }
    // Between keys the motion is new, not the source clip.
    let mid: f32 = wo.frame_positions(42).iter().zip(wc.frame_positions(42)).map(|(a, b)| (*a - *b).length()).sum();
    assert!(mid > 0.0);

    // Same request at 60 fps: twice the frames, keys still exact.
    let cfg = InbetweenConfig { fps: 60.0, alternatives: 1, ..quick() };
    let r60 = inbetween(&prior, &clip, None, &keys, &cfg, &AtomicBool::new(false), &mut |_| {}).unwrap();
    assert_eq!(r60.solutions[0].span.frames(), 161);
    assert!(r60.solutions[0].key_err_deg <= 0.1);
}

#[test]
fn partial_keys_constrain_only_their_joints() {
    let prior = Prior::load_default().unwrap();
    let clip = nemf::edit::sample::sample(&prior, 60, 30.0, 5).unwrap();
    let keys = vec![Key::full(0), Key { frame: 30, joints: Some(vec![16, 20]), root: false }, Key::full(59)];
    let r = inbetween(&prior, &clip, None, &keys, &quick(), &AtomicBool::new(false), &mut |_| {}).unwrap();
    assert!(r.solutions[0].key_err_deg <= 0.1);
}

#[test]
fn bad_requests_are_errors() {
    let prior = Prior::load_default().unwrap();
    let clip = nemf::edit::sample::sample(&prior, 60, 30.0, 1).unwrap();
    let run = |keys: Vec<Key>| inbetween(&prior, &clip, None, &keys, &quick(), &AtomicBool::new(false), &mut |_| {}).err().expect("error");
    assert!(matches!(run(vec![Key::full(3)]), InbetweenError::TooFewKeys(1)));
    assert!(matches!(run(vec![Key::full(3), Key::full(3)]), InbetweenError::TooFewKeys(1)));
    assert!(matches!(run(vec![Key::full(0), Key::full(60)]), InbetweenError::KeyOutside(60, 60)));
    let e = run(vec![Key::full(0), Key { frame: 9, joints: Some(vec![40]), root: false }]);
    assert!(matches!(e, InbetweenError::BadJoint(9, 40, 22)), "{e}");
    let long = nemf::edit::sample::sample(&prior, 300, 30.0, 1).unwrap();
    // Keys 6.67 s apart (more than a window) are solved, not refused.
    let r = inbetween(&prior, &long, None, &[Key::full(0), Key::full(200)], &quick(), &AtomicBool::new(false), &mut |_| {}).unwrap();
    assert_eq!(r.solutions[0].span.frames(), 201);
    let other = common::walk(60, 30.0);
    let e = inbetween(&prior, &other, None, &[Key::full(0), Key::full(20)], &quick(), &AtomicBool::new(false), &mut |_| {}).err().unwrap();
    assert!(e.to_string().contains("skeleton"), "{e}");
    // A cancelled job stops at once with the start code's result.
    let r = inbetween(&prior, &clip, None, &[Key::full(0), Key::full(40)], &quick(), &AtomicBool::new(true), &mut |_| {}).unwrap();
    assert_eq!(r.solutions[0].iters, 0);
}

#[test]
fn blend_and_swap_decode_between_the_clips() {
    let prior = Prior::load_default().unwrap();
    let a = nemf::edit::sample::sample(&prior, 90, 30.0, 2).unwrap();
    let b = nemf::edit::sample::sample(&prior, 90, 30.0, 3).unwrap();
    let at = |alpha: f32| nemf::edit::blend::blend(&prior, &a, &b, alpha, alpha, 30.0).unwrap();
    let (b0, b5, b1) = (at(0.0), at(0.5), at(1.0));
    let dist = |x: &nemf::motion::Motion, y: &nemf::motion::Motion| -> f32 {
        let (wx, wy) = (x.fk(), y.fk());
        let n = wx.frames().min(wy.frames());
        (0..n).map(|f| nemf::motion::rotation::geodesic(x.rot(f, 7), y.rot(f, 7))).sum::<f32>() / n as f32
    };
    assert!(dist(&b0, &b5) > 1e-4 && dist(&b5, &b1) > 1e-4);
    assert!(dist(&b0, &b1) > dist(&b0, &b5), "halfway lies between");
    let s = nemf::edit::blend::swap(&prior, &a, &b, 60.0).unwrap();
    assert_eq!(s.fps, 60.0);
    assert!(s.rotations.iter().all(|q| q.is_finite()));
}

#[test]
fn renavigation_follows_the_drawn_path() {
    use nemf::edit::renav::{RenavConfig, RenavError, renavigate};
    let prior = Prior::load_default().unwrap();
    let clip = nemf::edit::sample::sample(&prior, 90, 30.0, 9).unwrap();
    let path = vec![[10.0f32, 20.0], [60.0, 120.0], [180.0, 200.0]];
    let run = |iters: usize, path_follow_s: f32| {
        let cfg = RenavConfig { tto: TtoConfig { iters, ..Default::default() }, path_follow_s, ..Default::default() };
        renavigate(&prior, &clip, &path, &cfg, &AtomicBool::new(false), &mut |_| {}).unwrap()
    };
    // The solve brings the walk to the path; the root then follows it closer.
    let (before, solved, after) = (run(0, 0.0), run(60, 0.0), run(60, nemf::edit::renav::PATH_FOLLOW_S));
    assert!(solved.path_err < 0.5 * before.path_err, "{} → {}", before.path_err, solved.path_err);
    assert!(after.path_err < solved.path_err, "{} → {}", solved.path_err, after.path_err);
    // The foot cleanup moves only the legs: the same path (each chained
    // window starts from the cleaned one before it, so nearly), and feet
    // that skate no more.
    let raw = {
        let cfg = RenavConfig { tto: TtoConfig { iters: 60, ..Default::default() }, foot_cleanup: false, ..Default::default() };
        renavigate(&prior, &clip, &path, &cfg, &AtomicBool::new(false), &mut |_| {}).unwrap()
    };
    assert!((raw.path_err - after.path_err).abs() < 0.02 * raw.path_err, "{} → {}", raw.path_err, after.path_err);
    let feet = nemf::eval::metrics::FootConfig::detect(&[&clip], glam::Vec3::Y);
    let fs = |m: &nemf::motion::skeleton::Motion| nemf::eval::metrics::foot_skating(m, &feet, 1.0);
    assert!(fs(&after.motion) <= fs(&raw.motion), "{} → {}", fs(&raw.motion), fs(&after.motion));
    assert_ne!(after.motion.rotations, raw.motion.rotations, "the cleanup changed nothing");
    // A path longer than the clip walks in its 90 frames gives a longer motion.
    assert!(after.motion.frames() >= 90, "{}", after.motion.frames());
    // It starts on the path's first point.
    let w = after.motion.fk();
    let root = w.frame_positions(0)[prior.meta.features.root];
    assert!((root.x - 10.0).abs() < 1.0 && (root.z - 20.0).abs() < 1.0, "{root}");
    let cfg = RenavConfig { tto: TtoConfig { iters: 2, ..Default::default() }, ..Default::default() };
    let err = |p: Vec<[f32; 2]>| renavigate(&prior, &clip, &p, &cfg, &AtomicBool::new(false), &mut |_| {}).err().expect("error");
    assert!(matches!(err(vec![[0.0, 0.0]]), RenavError::TooFewPoints(1)));
    assert!(matches!(err(vec![[0.0, 0.0], [f32::NAN, 1.0]]), RenavError::NonFinite(1)));
    assert!(matches!(err(vec![[1.0, 1.0], [1.0, 1.0]]), RenavError::ZeroLength));
    assert!(matches!(err(vec![[0.0, 0.0]; nemf::edit::renav::MAX_PATH_POINTS + 1]), RenavError::TooManyPoints(_)));
    assert!(matches!(err(vec![[0.0, 0.0], [3e38, 0.0]]), RenavError::TooFar(1, _)));
    // A path file: its name and line in the error.
    let e = nemf::edit::renav::path_from_json(b"[[0, 0],\n [1, \"x\"]]", "walk.json").unwrap_err().to_string();
    assert!(e.starts_with("walk.json:2:"), "{e}");
}

#[test]
fn alternatives_asked_for_after_the_main_answer_are_the_same_answers() {
    let prior = Prior::load_default().unwrap();
    let clip = nemf::edit::sample::sample(&prior, 70, 30.0, 31).unwrap();
    let keys: Vec<Key> = [0, 30, 60].into_iter().map(Key::full).collect();
    let run = |cfg: InbetweenConfig| {
        let r = inbetween(&prior, &clip, None, &keys, &cfg, &AtomicBool::new(false), &mut |_| {}).unwrap();
        r.solutions.iter().map(|s| s.energy).collect::<Vec<f32>>()
    };
    let all = InbetweenConfig { alternatives: 3, ..quick() };
    let mut whole = run(all.clone());
    let mut split = run(InbetweenConfig { alternatives: 1, ..all.clone() });
    let later = run(InbetweenConfig { first_answer: 1, ..all });
    assert_eq!(later.len(), 2, "answers 1 and 2 only");
    split.extend(later);
    whole.sort_by(f32::total_cmp);
    split.sort_by(f32::total_cmp);
    for (a, b) in whole.iter().zip(&split) {
        assert!((a - b).abs() <= 1e-4 * a.abs().max(1e-3), "{whole:?} vs {split:?}");
    }
}

/// Keys whose root walks backwards are solved played backwards (where they
/// are a forward walk) and come back in the clip's own time, keys exact;
/// keys walking forwards, sideways or on the spot are solved as they are.
#[test]
fn keys_that_walk_backwards_are_solved_played_backwards() {
    use nemf::edit::inbetween::reverse::travels_backward;
    use nemf::motion::features::FeatureConfig;
    let fwd = common::walk(121, 30.0);
    let cfg = FeatureConfig::detect(&fwd, glam::Vec3::Y);
    let frames: Vec<usize> = (0..=120).step_by(20).collect();
    assert!(!travels_backward(&fwd, &cfg, &frames), "a forward walk");
    let back = fwd.reversed();
    assert!(travels_backward(&back, &cfg, &frames), "a forward walk played backwards");
    // The same steps with the root carried sideways or kept on the spot.
    let moved = |f: &dyn Fn(glam::Vec3) -> glam::Vec3| {
        let mut m = back.clone();
        let nj = m.joints();
        for fr in 0..m.frames() {
            m.translations[fr * nj] = f(m.translations[fr * nj]);
        }
        m
    };
    assert!(!travels_backward(&moved(&|t| glam::Vec3::new(-t.z, t.y, 0.0)), &cfg, &frames), "sideways");
    assert!(!travels_backward(&moved(&|t| glam::Vec3::new(t.x, t.y, 0.0)), &cfg, &frames), "on the spot");
    assert!(!travels_backward(&back, &cfg, &frames[..1]), "one key");

    // On the prior's skeleton: a sample carried along (or against) the way
    // it faces at 1 m/s.
    let prior = Prior::load_default().unwrap();
    let pcfg = &prior.meta.features;
    let carried = |sign: f32| common::carried(&prior, 121, 21, sign * 100.0);
    let (ahead, back) = (carried(1.0), carried(-1.0));
    assert!(travels_backward(&back, pcfg, &frames) && !travels_backward(&ahead, pcfg, &frames));
    let keys: Vec<Key> = frames.iter().map(|&f| Key::full(f)).collect();
    let solve = |clip: &nemf::motion::Motion, reverse_backward: bool| {
        let mut reversed = false;
        let cfg = InbetweenConfig { reverse_backward, alternatives: 1, ..quick() };
        let r = inbetween(&prior, clip, None, &keys, &cfg, &AtomicBool::new(false), &mut |p| reversed |= p.stage.reversed).unwrap();
        (r, reversed)
    };
    let (r, reversed) = solve(&back, true);
    assert!(reversed, "the progress reports do not say the span was solved backwards");
    assert_eq!((r.first, r.last), (0, 120));
    let s = &r.solutions[0];
    assert!(s.key_err_deg <= 0.1 && s.key_err_root <= 0.1, "keys off by {}° / {}", s.key_err_deg, s.key_err_root);
    let (out, wc) = (r.splice(&back, 0).fk(), back.fk());
    for &f in &frames {
        for (a, b) in out.frame_positions(f).iter().zip(wc.frame_positions(f)) {
            assert!((*a - *b).length() < 0.1, "key frame {f}: {a} vs {b}");
        }
    }
    let (plain, was) = solve(&back, false);
    assert!(!was);
    assert_ne!(plain.solutions[0].span.rotations, s.span.rotations, "played backwards or not, the same answer");
    // A forward walk is solved as it is: the same answer with the switch on or off.
    let ((a, ra), (b, _)) = (solve(&ahead, true), solve(&ahead, false));
    assert!(!ra);
    assert_eq!(a.solutions[0].span.rotations, b.solutions[0].span.rotations);
}
