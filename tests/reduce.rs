//! Mocap to keys (`edit::reduce`): the keys found reproduce the clip within
//! the tolerance when in-betweened, and bad requests are refused clearly.

use std::sync::atomic::AtomicBool;

use nemf::edit::inbetween::{InbetweenConfig, Key};
use nemf::edit::reduce::{ReduceConfig, ReduceError, reduce};
use nemf::edit::tasks::inbetween;
use nemf::model::prior::Prior;

#[test]
fn keys_found_reproduce_the_clip_within_the_tolerance() {
    let p = Prior::load_default().unwrap();
    let clip = nemf::edit::sample::sample(&p, 128, 30.0, 5).unwrap();
    let cfg = ReduceConfig { tolerance_cm: 2.0, ..Default::default() };
    let mut seen = 0;
    let r = reduce(&p, &clip, None, &cfg, &AtomicBool::new(false), &mut |a, _| seen = seen.max(a)).unwrap();
    assert_eq!(seen, clip.frames());
    assert_eq!(r.keys[0], 0);
    assert_eq!(*r.keys.last().unwrap(), clip.frames() - 1);
    assert!(r.keys.windows(2).all(|w| w[0] < w[1]), "{:?}", r.keys);
    assert!(r.mean_err_cm <= 2.0 && r.max_err_cm >= r.mean_err_cm, "{r:?}");
    // Fewer keys than frames: the prior fills what it can.
    assert!(r.keys.len() * 4 <= clip.frames(), "{} keys for {} frames", r.keys.len(), clip.frames());
    // In-betweening from exactly these keys gives the same error back.
    let keys: Vec<Key> = r.keys.iter().copied().map(Key::full).collect();
    let s = inbetween(&p, &clip, None, &keys, &InbetweenConfig::default(), &AtomicBool::new(false), &mut |_| {}).unwrap();
    let (a, b) = (clip.fk(), s.solutions[0].span.fk());
    let cm = nemf::motion::units::units_to_cm(&clip);
    let mut sum = 0.0;
    for f in 0..clip.frames() {
        for j in 0..clip.joints() {
            sum += (a.frame_positions(f)[j] - b.frame_positions(f)[j]).length() * cm;
        }
    }
    let mean = sum / (clip.frames() * clip.joints()) as f32;
    assert!((mean - r.mean_err_cm).abs() < 0.05, "{mean} vs {}", r.mean_err_cm);
}

#[test]
fn bad_requests_are_refused_clearly() {
    let p = Prior::load_default().unwrap();
    let clip = nemf::edit::sample::sample(&p, 16, 30.0, 5).unwrap();
    let run = |clip: &nemf::motion::Motion, cfg: ReduceConfig| reduce(&p, clip, None, &cfg, &AtomicBool::new(false), &mut |_, _| {}).err().unwrap();
    for t in [0.0, -1.0, f32::NAN] {
        let e = run(&clip, ReduceConfig { tolerance_cm: t, ..Default::default() });
        assert!(matches!(e, ReduceError::Tolerance(_)) && e.to_string().contains("tolerance"), "{e}");
    }
    let e = run(&clip.slice(0, 1), ReduceConfig::default());
    assert!(matches!(e, ReduceError::TooShort(1)), "{e}");
    let e = run(&clip, ReduceConfig { max_gap: Some(1), ..Default::default() });
    assert!(matches!(e, ReduceError::MaxGap(1)), "{e}");
}
