//! Shots longer than one model window: in-betweening over overlapping
//! windows, cross-faded, keys exact, only touched windows solved again.

use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};

use nemf::edit::inbetween::WindowCache;
use nemf::edit::inbetween::{InbetweenConfig, InbetweenError, Key};
use nemf::edit::tasks::inbetween;
use nemf::edit::tto::TtoConfig;
use nemf::model::prior::Prior;
use nemf::motion::Motion;
use nemf::motion::rotation::geodesic;

fn prior() -> Prior {
    Prior::load_default().expect("shipped model")
}

/// `frames` frames: samples of the prior end to end.
fn long_clip(p: &Prior, frames: usize) -> Motion {
    let mut clip = nemf::edit::sample::sample(p, 128, 30.0, 11).unwrap();
    let mut seed = 12;
    while clip.frames() < frames {
        let more = nemf::edit::sample::sample(p, (frames - clip.frames()).min(128), 30.0, seed).unwrap();
        clip.rotations.extend(more.rotations);
        clip.translations.extend(more.translations);
        seed += 1;
    }
    clip
}

fn quick() -> InbetweenConfig {
    InbetweenConfig { tto: TtoConfig { iters: 40, ..Default::default() }, root_iters: 5, ..Default::default() }
}

#[test]
fn a_241_frame_span_is_solved_over_windows_with_every_key_exact() {
    let p = prior();
    let clip = long_clip(&p, 250);
    let keys: Vec<Key> = (0..=240).step_by(20).map(Key::full).collect();
    let mut windows = std::collections::BTreeSet::new();
    let r = inbetween(&p, &clip, None, &keys, &quick(), &AtomicBool::new(false), &mut |pr| {
        if let Some(w) = pr.stage.window {
            windows.insert((w.index, w.count, w.first, w.last));
        }
    })
    .unwrap();
    assert_eq!(windows.len(), 3, "{windows:?}");
    let span = &r.solutions[0].span;
    assert_eq!(span.frames(), 241);
    let (ws, wc) = (span.fk(), clip.fk());
    for k in (0..=240).step_by(20) {
        for j in 0..clip.joints() {
            let d = (ws.frame_positions(k)[j] - wc.frame_positions(k)[j]).length();
            assert!(d < 0.5, "key {k} joint {j} missed by {d} cm");
            assert!(geodesic(span.rot(k, j), clip.rot(k, j)) < 1e-3);
        }
    }
    assert!(span.rotations.iter().all(|q| q.is_finite()) && span.translations.iter().all(|t| t.is_finite()));
    // The spliced clip keeps its length.
    assert_eq!(r.splice(&clip, 0).frames(), clip.frames());
}

#[test]
fn an_edit_solves_again_only_the_windows_holding_the_changed_key() {
    let p = prior();
    let clip = long_clip(&p, 250);
    let keys: Vec<Key> = (0..=240).step_by(20).map(Key::full).collect();
    let cache = Arc::new(Mutex::new(WindowCache::default()));
    let cfg = InbetweenConfig { cache: Some(cache), ..quick() };
    let solve = |clip: &Motion| {
        let mut w = std::collections::BTreeSet::new();
        let r = inbetween(&p, clip, None, &keys, &cfg, &AtomicBool::new(false), &mut |pr| {
            if let Some(m) = pr.stage.window {
                w.insert(m.index);
            }
        })
        .unwrap();
        (w, r.solutions[0].warm_started)
    };
    let solved = |clip: &Motion| solve(clip).0;
    assert_eq!(solve(&clip), ([0, 1, 2].into_iter().collect(), false));
    assert!(solved(&clip).is_empty(), "nothing changed: every window from the cache");
    // Key 20 lies in the first window only, which starts from the codes it
    // was solved from before (its pose barely moved).
    let mut edited = clip.clone();
    edited.copy_frame_from(20, &clip, 21);
    assert_eq!(solve(&edited), ([0].into_iter().collect(), true));
}

#[test]
fn keys_ten_seconds_apart_are_crossed_by_a_chain_of_windows_without_pops() {
    let p = prior();
    let clip = long_clip(&p, 400);
    let keys = [Key::full(0), Key::full(50), Key::full(350)];
    let r = inbetween(&p, &clip, None, &keys, &quick(), &AtomicBool::new(false), &mut |_| {}).unwrap();
    let span = &r.solutions[0].span;
    assert_eq!(span.frames(), 351);
    assert!(span.rotations.iter().all(|q| q.is_finite()) && span.translations.iter().all(|t| t.is_finite()));
    let (ws, wc) = (span.fk(), clip.fk());
    for k in [0, 50, 350] {
        for j in 0..clip.joints() {
            let d = (ws.frame_positions(k)[j] - wc.frame_positions(k)[j]).length();
            assert!(d < 0.5, "key {k} joint {j} missed by {d} cm");
        }
    }
    // The joins (where a window keyed on the one before takes over) are
    // no faster than the windows' own motion: no pop, no teleport.
    let links = nemf::edit::gaps::plan(&[0, 50, 350], 127, 5);
    assert!(links.len() >= 3, "{links:?}");
    let speed = |f: usize| (0..clip.joints()).map(|j| (ws.frame_positions(f)[j] - ws.frame_positions(f - 1)[j]).length()).fold(0.0, f32::max);
    let join = |f: usize| links.iter().skip(1).any(|l| f + 3 >= l.start && f <= l.start + 3);
    let (mut at, mut inside) = (0f32, 0f32);
    for f in 1..351 {
        if join(f) { at = at.max(speed(f)) } else { inside = inside.max(speed(f)) }
    }
    assert!(at <= inside, "joins {at} vs inside {inside} per frame");
}

#[test]
fn spans_beyond_ten_minutes_are_refused_clearly() {
    let p = prior();
    let clip = long_clip(&p, 128);
    // Longer than the 10-minute limit, with keys close and far apart.
    let mut huge = clip.slice(0, 1);
    let one = huge.clone();
    for _ in 0..18_100 {
        huge.rotations.extend_from_slice(&one.rotations);
        huge.translations.extend_from_slice(&one.translations);
    }
    for keys in [(0..huge.frames()).step_by(100).map(Key::full).collect::<Vec<_>>(), vec![Key::full(0), Key::full(18_100)]] {
        let e = inbetween(&p, &huge, None, &keys, &quick(), &AtomicBool::new(false), &mut |_| {}).err().unwrap();
        assert!(matches!(e, InbetweenError::SpanTooLong(..)), "{e}");
        assert!(e.to_string().contains("600 s"), "{e}");
    }
}

/// Largest joint acceleration (per frame²) in frames `inside` against the rest.
fn accel(m: &Motion, f: usize) -> f32 {
    let w = m.fk();
    (0..m.joints()).map(|j| (w.frame_positions(f + 1)[j] - 2.0 * w.frame_positions(f)[j] + w.frame_positions(f - 1)[j]).length()).fold(0.0, f32::max)
}

#[test]
fn a_900_frame_sample_is_a_chain_of_windows_without_pops() {
    let p = prior();
    let m = nemf::edit::sample::sample(&p, 900, 30.0, 3).unwrap();
    assert_eq!(m.frames(), 900);
    assert!(m.rotations.iter().all(|q| q.is_finite()) && m.translations.iter().all(|t| t.is_finite()));
    let starts = nemf::edit::chain::chain_starts(900, 128, 30);
    assert!(starts.len() >= 8, "{starts:?}");
    let join = |f: usize| starts.iter().skip(1).any(|&s| f >= s && f <= s + 30);
    let (mut at, mut inside) = (0f32, 0f32);
    for f in 1..899 {
        let a = accel(&m, f);
        if join(f) { at = at.max(a) } else { inside = inside.max(a) }
    }
    assert!(at <= 1.5 * inside, "joins {at} vs inside {inside}");
}

#[test]
fn long_clips_blend_and_swap_over_their_whole_length() {
    let p = prior();
    let a = long_clip(&p, 300);
    let b = nemf::edit::sample::sample(&p, 260, 30.0, 40).unwrap();
    let m = nemf::edit::blend::blend(&p, &a, &b, 0.5, 0.5, 30.0).unwrap();
    assert_eq!(m.frames(), 260, "as long as the shorter clip");
    let s = nemf::edit::blend::swap(&p, &a, &b, 30.0).unwrap();
    assert_eq!(s.frames(), 260);
    // α = 0 gives A back (through the VAE): root-relative poses close to A's.
    let z = nemf::edit::blend::blend(&p, &a, &b, 0.0, 0.0, 30.0).unwrap();
    let (wz, wa) = (z.fk(), a.fk());
    let mut err = 0f32;
    for f in 0..260 {
        let (rz, ra) = (wz.frame_positions(f)[1], wa.frame_positions(f)[1]);
        for j in 0..a.joints() {
            err += ((wz.frame_positions(f)[j] - rz) - (wa.frame_positions(f)[j] - ra)).length();
        }
    }
    let err = err / (260 * a.joints()) as f32;
    assert!(err < 6.0, "α = 0 is {err} cm from A");
}

#[test]
fn a_path_three_times_the_clips_stride_gives_a_longer_motion_along_it() {
    let p = prior();
    let clip = nemf::edit::sample::sample(&p, 128, 30.0, 11).unwrap();
    let w = clip.fk();
    let travel: f32 = (1..128)
        .map(|f| {
            let (a, b) = (w.frame_positions(f - 1)[1], w.frame_positions(f)[1]);
            glam::Vec2::new(b.x - a.x, b.z - a.z).length()
        })
        .sum();
    let start = w.frame_positions(0)[1];
    let len = 3.0 * travel.max(60.0);
    let path: Vec<[f32; 2]> = (0..=30).map(|i| [start.x + len * i as f32 / 30.0, start.z + 20.0 * (i as f32 / 5.0).sin()]).collect();
    let cfg = nemf::edit::renav::RenavConfig { tto: TtoConfig { iters: 150, ..Default::default() }, ..Default::default() };
    let mut windows = std::collections::BTreeSet::new();
    let r = nemf::edit::renav::renavigate(&p, &clip, &path, &cfg, &AtomicBool::new(false), &mut |pr| {
        if let Some(w) = pr.stage.window {
            windows.insert(w.index);
        }
    })
    .unwrap();
    assert!(windows.len() >= 3, "{windows:?}");
    assert!(r.motion.frames() > 2 * 128, "{} frames", r.motion.frames());
    // It ends near the path's end and never jumps.
    let wr = r.motion.fk();
    let end = wr.frame_positions(r.motion.frames() - 1)[1];
    let goal = path[path.len() - 1];
    let miss = glam::Vec2::new(end.x - goal[0], end.z - goal[1]).length();
    assert!(miss < 0.25 * len, "ends {miss} cm from the path's end (path {len} cm, mean path error {}, {} frames)", r.path_err, r.motion.frames());
    let step = (1..r.motion.frames()).map(|f| (wr.frame_positions(f)[1] - wr.frame_positions(f - 1)[1]).length()).fold(0f32, f32::max);
    assert!(step < 15.0, "root jumps {step} cm in one frame");
}

/// Keys 0, 180 and 0, 150, 300 on up to 8 validation clips of at least 301
/// frames, where `data/val` has been made (README, *Data and licence*):
/// keys exact, no joint faster than 1.6× the clip's own fastest. (The
/// fastest is a swinging toe just before a key: 1.50× on
/// `walk_elderly_005` with f32 products, 1.52× with the bf16 products of
/// CPUs that have AVX-512 BF16; a pop is 3× and more.)
#[test]
fn long_gaps_on_real_clips_when_available() {
    let dir = std::path::Path::new("data/val");
    if !dir.is_dir() {
        eprintln!("data/val not present: skipped");
        return;
    }
    let p = prior();
    let mut files: Vec<_> = std::fs::read_dir(dir).unwrap().flatten().map(|e| e.path()).collect();
    files.sort();
    let clips: Vec<Motion> = files.iter().filter_map(|f| nemf::motion::bvh::load(f).ok()).filter(|m| m.frames() >= 301 && m.fps == 30.0).take(8).collect();
    assert!(!clips.is_empty());
    let fastest = |w: &nemf::motion::skeleton::WorldPose, n: usize, joints: usize| {
        (1..n).map(|f| (0..joints).map(|j| (w.frame_positions(f)[j] - w.frame_positions(f - 1)[j]).length()).fold(0.0, f32::max)).fold(0.0, f32::max)
    };
    let mut worst = 0f32;
    for clip in &clips {
        for frames in [vec![0, 180], vec![0, 150, 300]] {
            let keys: Vec<Key> = frames.iter().copied().map(Key::full).collect();
            let r = inbetween(&p, clip, None, &keys, &InbetweenConfig::default(), &AtomicBool::new(false), &mut |_| {}).unwrap();
            let span = &r.solutions[0].span;
            let (ws, wc) = (span.fk(), clip.fk());
            for &k in &frames {
                for j in 0..clip.joints() {
                    let d = (ws.frame_positions(k)[j] - wc.frame_positions(k)[j]).length();
                    assert!(d < 0.5, "key {k} joint {j} missed by {d}");
                }
            }
            let ratio = fastest(&ws, span.frames(), clip.joints()) / fastest(&wc, clip.frames(), clip.joints());
            worst = worst.max(ratio);
            assert!(ratio <= 1.6, "keys {frames:?}: fastest joint {ratio:.2}× the clip's");
        }
    }
    eprintln!("{} clips: fastest joint at most {worst:.2}× the clip's own", clips.len());
}
