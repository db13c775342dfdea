//! A soak of the studio: random actions through the real app state (keys
//! inserted, deleted and moved, viewport drags, undo and redo, tab and clip
//! switches, playback, copy/paste, solves started and cancelled by newer
//! edits or undo), with the invariants checked after every action and, after
//! every round, undo back to the round's start giving that document exactly
//! and redo giving the round's end. Resident memory is sampled and must stay
//! bounded.
//!
//! Bounded for CI: `NEMF_SOAK_SECS` (default 150) of rounds, at most
//! `NEMF_SOAK_ACTIONS` (default 3000) actions; run longer by hand, e.g.
//! `NEMF_SOAK_SECS=1800 cargo test --release --test soak -- --nocapture`.

use std::time::{Duration, Instant};

use egui::{Key, Modifiers, Pos2};
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use nemf::app::studio::AppAction;
use nemf::app::timeline::TimelineAction;
use nemf::app::{StudioApp, StudioOptions};
use nemf::render::figure::Show;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

mod common;

fn env_or(name: &str, default: u64) -> u64 {
    std::env::var(name).ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}

/// Resident memory of this process (MB), from /proc (0 where there is none).
fn rss_mb() -> f64 {
    let pages = std::fs::read_to_string("/proc/self/statm").ok().and_then(|s| s.split_whitespace().nth(1).and_then(|p| p.parse::<f64>().ok()));
    pages.map_or(0.0, |p| p * 4096.0 / 1e6)
}

/// Steps the UI until no job runs (60 s at most: a stuck job fails the soak).
fn settle(h: &mut Harness<'static, StudioApp>) {
    let t0 = Instant::now();
    loop {
        while h.state().busy() {
            assert!(t0.elapsed() < Duration::from_secs(60), "a job never ended; status: {}", h.state().monitor.status);
            h.step();
            std::thread::sleep(Duration::from_millis(10));
        }
        h.step();
        // That frame may start a job of its own (a solve the last action
        // asked for): idle means idle after it too.
        if !h.state().busy() {
            break;
        }
    }
}

/// What must hold after every action.
fn check(s: &StudioApp, what: &str) {
    let doc = &s.doc;
    assert!(doc.clips.is_empty() || doc.active < doc.clips.len(), "{what}: active clip {} of {}", doc.active, doc.clips.len());
    if let Some(c) = doc.active_clip() {
        let n = c.motion.frames();
        assert!(doc.keys.windows(2).all(|w| w[0].frame < w[1].frame), "{what}: keys out of order {:?}", doc.keys);
        assert!(doc.keys.iter().all(|k| k.frame < n), "{what}: a key past the clip's {n} frames: {:?}", doc.keys);
        assert_eq!(c.original.frames(), n, "{what}: the pose layer and the clip differ in length");
        assert!(s.timeline.frame < s.timeline_frames().max(1), "{what}: playhead {} past {}", s.timeline.frame, s.timeline_frames());
    }
    if let Some(r) = &doc.result {
        assert!(r.motion.frames() > 0, "{what}: an empty result");
        assert!(r.motion.rotations.iter().all(|q| q.is_finite()) && r.motion.translations.iter().all(|t| t.is_finite()), "{what}: a result that is not finite");
    }
    for e in [&s.error, &s.notice].into_iter().flatten() {
        assert!(!e.contains("panicked"), "{what}: {e}");
    }
}

fn seek(h: &mut Harness<'static, StudioApp>, f: usize) {
    h.state_mut().apply(AppAction::Timeline(TimelineAction::Seek(f)));
}

/// Undo steps of this round: those still to undo (`depth`) and those undone
/// that redo gives back (`redoable`). Undo and redo stay inside the round,
/// so undoing `depth` times at its end returns to its start.
#[derive(Default)]
struct Round {
    depth: usize,
    redoable: usize,
}

impl Round {
    /// `made` new undo steps: each can be undone, and they drop the redo.
    fn recorded(&mut self, made: usize) {
        if made > 0 {
            self.depth += made;
            self.redoable = 0;
        }
    }
}

/// One random action; returns its name.
fn act(h: &mut Harness<'static, StudioApp>, rng: &mut StdRng, round: &mut Round) -> &'static str {
    let frames = h.state().doc.active_clip().map_or(1, |c| c.motion.frames());
    let keys: Vec<usize> = h.state().doc.keys.iter().map(|k| k.frame).collect();
    let any_key = |rng: &mut StdRng| (!keys.is_empty()).then(|| keys[rng.gen_range(0..keys.len())]);
    match rng.gen_range(0..100) {
        0..16 => {
            seek(h, rng.gen_range(0..frames));
            h.key_press(Key::I);
            "key (I)"
        }
        16..23 => {
            if let Some(k) = any_key(rng) {
                seek(h, k);
                h.state_mut().timeline.selected = [k].into();
                h.key_press(Key::X);
            }
            "delete key (X)"
        }
        23..30 => {
            if let Some(k) = any_key(rng) {
                let delta = rng.gen_range(-12i64..=12);
                h.state_mut().apply(AppAction::Timeline(TimelineAction::MoveKeys { frames: vec![k], delta }));
            }
            "move key"
        }
        30..40 => {
            if round.depth > 0 {
                h.key_press_modifiers(Modifiers::COMMAND, Key::Z);
                round.depth -= 1;
                round.redoable += 1;
            }
            "undo (Ctrl+Z)"
        }
        40..46 => {
            if round.redoable > 0 {
                h.key_press_modifiers(Modifiers::COMMAND | Modifiers::SHIFT, Key::Z);
                round.depth += 1;
                round.redoable -= 1;
            }
            "redo (Ctrl+Shift+Z)"
        }
        46..53 => {
            let tab = ["Latent", "Trajectory", "Optimisation", "Rig"][rng.gen_range(0..4)];
            if let Some(n) = h.query_by_label(tab) {
                n.click();
            }
            "tab switch"
        }
        53..58 => {
            h.key_press(Key::Space);
            "play/pause"
        }
        58..63 => {
            h.key_press([Key::ArrowLeft, Key::ArrowRight, Key::Home, Key::End][rng.gen_range(0..4)]);
            "step"
        }
        63..68 => {
            let n = h.state().doc.clips.len();
            h.state_mut().apply(AppAction::Timeline(TimelineAction::ActivateClip(rng.gen_range(0..n.max(1)))));
            "switch clip"
        }
        68..75 => {
            // A drag in the viewport: orbits, or poses the joint it starts on.
            let from = Pos2::new(rng.gen_range(250.0..1000.0), rng.gen_range(80.0..560.0));
            let to = from + egui::vec2(rng.gen_range(-80.0..80.0), rng.gen_range(-80.0..80.0));
            h.hover_at(from);
            h.step();
            h.drag_at(from);
            h.step();
            h.hover_at(from.lerp(to, 0.5));
            h.step();
            h.hover_at(to);
            h.step();
            h.drop_at(to);
            "viewport drag"
        }
        75..78 => {
            if let Some(k) = any_key(rng) {
                h.state_mut().apply(AppAction::Timeline(TimelineAction::ToggleRoot(k)));
            }
            "toggle root"
        }
        78..80 => {
            // A view setting, not an edit (ghosts and the other settings are
            // not undo steps, so they stay out of the undo invariant).
            h.state_mut().apply(AppAction::SetShow([Show::Mesh, Show::Bones, Show::Both][rng.gen_range(0..3)]));
            "mesh/bones"
        }
        80..84 => {
            seek(h, rng.gen_range(0..frames));
            h.state_mut().apply(AppAction::CopyPose);
            seek(h, rng.gen_range(0..frames));
            h.state_mut().apply(AppAction::PastePose);
            "copy/paste pose"
        }
        84..88 => {
            h.state_mut().apply(AppAction::SolveNow);
            "solve now"
        }
        _ => {
            // Let the worker get on (a solve streams, lands or is superseded).
            for _ in 0..rng.gen_range(1..6) {
                h.step();
                std::thread::sleep(Duration::from_millis(15));
            }
            "wait"
        }
    }
}

#[test]
fn random_actions_keep_the_studio_consistent_and_undo_returns_to_the_start() {
    let dir = tempfile::tempdir().unwrap();
    let prior = nemf::model::prior::Prior::load_default().expect("shipped model");
    let clips: Vec<std::path::PathBuf> = [(120, 5), (90, 9)]
        .into_iter()
        .enumerate()
        .map(|(i, (n, seed))| {
            let p = dir.path().join(format!("soak_{i}.bvh"));
            nemf::motion::bvh::save(&nemf::edit::sample::sample(&prior, n, 30.0, seed).unwrap(), &p, None).unwrap();
            p
        })
        .collect();
    let home = dir.path().join("home");
    let mut h = Harness::builder()
        .with_size(egui::vec2(1280.0, 800.0))
        .with_max_steps(10_000)
        .build_eframe(move |cc| StudioApp::new(cc, StudioOptions { home, file: Some(clips[0].clone()), ..StudioOptions::default() }));
    settle(&mut h);
    h.state_mut().apply(AppAction::OpenRecent(dir.path().join("soak_1.bvh")));
    settle(&mut h);
    assert_eq!(h.state().doc.clips.len(), 2, "both clips open: {:?}", h.state().error);
    // Quick solves keep the rounds short; the code paths are the same.
    h.state_mut().apply(AppAction::SetIterations(10));
    h.state_mut().apply(AppAction::SetAlternatives(1));

    let budget = Duration::from_secs(env_or("NEMF_SOAK_SECS", 150));
    let max_actions = env_or("NEMF_SOAK_ACTIONS", 3000) as usize;
    let mut rng = StdRng::seed_from_u64(env_or("NEMF_SOAK_SEED", 7));
    let t0 = Instant::now();
    let (mut actions, mut rounds) = (0usize, 0usize);
    let mut rss = vec![rss_mb()];
    while t0.elapsed() < budget && actions < max_actions {
        settle(&mut h);
        let mut start = h.state().doc.clone();
        let mut states: Vec<(&str, nemf::app::document::Document)> = Vec::new();
        let mut round = Round::default();
        for _ in 0..30 {
            // Until the round's first edit, its start is the document just
            // before it (a solve landing meanwhile is a take, not an undo step).
            // An edit made with all of the round's steps undone drops their
            // redo and starts the chain again: the start is then the document
            // just before that edit (takes may have landed since).
            let at_start = round.depth == 0;
            if at_start {
                settle(&mut h);
                if round.redoable == 0 {
                    start = h.state().doc.clone();
                }
            }
            let restart = (at_start && round.redoable > 0).then(|| h.state().doc.clone());
            let before = h.state().edits_recorded();
            let what = act(&mut h, &mut rng, &mut round);
            h.step();
            let made = (h.state().edits_recorded() - before) as usize;
            if let (true, Some(d)) = (made > 0, restart) {
                start = d;
            }
            round.recorded(made);
            actions += 1;
            check(h.state(), what);
            states.push((what, h.state().doc.clone()));
        }
        // An undo step the round's actions record while it settles (a
        // gesture closed on a later frame) is one of its steps too.
        let before = h.state().edits_recorded();
        settle(&mut h);
        round.recorded((h.state().edits_recorded() - before) as usize);
        check(h.state(), "round end");
        let end = h.state().doc.clone();
        // Undo the round's steps (the history holds 200; a round makes at
        // most 30 and its own undos stay inside it), then redo them.
        let mut undos = 0;
        let mut visited = vec![h.state().doc.clone()];
        for _ in 0..round.depth {
            h.state_mut().undo();
            undos += 1;
            visited.push(h.state().doc.clone());
        }
        if h.state().doc != start {
            {
                // The first action whose document no undo step gives back.
                let lost = states.iter().position(|(_, d)| !visited.contains(d) && d != &start);
                eprintln!(
                    "round {rounds}: actions {:?}; first not restored by undo: {:?}",
                    states.iter().map(|x| x.0).collect::<Vec<_>>(),
                    lost.map(|i| (i, states[i].0))
                );
                let d = &h.state().doc;
                let differ: Vec<&str> = [
                    ("clips", d.clips != start.clips),
                    ("active", d.active != start.active),
                    ("keys", d.keys != start.keys),
                    ("path", d.path != start.path),
                    ("latent", d.latent != start.latent),
                    ("settings", d.settings != start.settings),
                    ("result", d.result != start.result),
                    ("takes", d.takes != start.takes),
                ]
                .into_iter()
                .filter_map(|(n, x)| x.then_some(n))
                .collect();
                panic!("round {rounds}: {undos} undos did not return to the round's start (differs in {differ:?})");
            }
        }
        check(h.state(), "undone to the round's start");
        for _ in 0..undos {
            h.state_mut().redo();
        }
        assert!(h.state().doc == end, "round {rounds}: redo after {undos} undos did not give the round's end");
        h.step();
        rounds += 1;
        rss.push(rss_mb());
    }
    settle(&mut h);
    let half = rss.len() / 2;
    let (mid, last) = (rss[half], rss[rss.len() - 1]);
    let peak = rss.iter().cloned().fold(0.0, f64::max);
    eprintln!(
        "soak: {actions} actions in {rounds} rounds, {:.0} s; resident memory {:.0} MB at the start, {mid:.0} at half time, {last:.0} at the end, peak {peak:.0}",
        t0.elapsed().as_secs_f64(),
        rss[0]
    );
    assert!(actions >= 300 || t0.elapsed() >= budget, "too few actions ran: {actions}");
    assert!(peak < 2000.0, "resident memory peaked at {peak:.0} MB");
    if rounds >= 8 {
        assert!(last <= mid * 1.25 + 20.0, "memory grew from {mid:.0} to {last:.0} MB over the second half");
    }
}
