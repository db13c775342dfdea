//! The studio driven through its real UI with egui_kittest (rendered by
//! kittest's wgpu renderer on lavapipe when a snapshot is taken): files
//! dropped on the window, keys inserted and dragged on the timeline, the
//! worker's results arriving, undo, the blend slider, bad files, crash
//! recovery and a missing model.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

use egui_kittest::kittest::Queryable;
use egui_kittest::{Harness, SnapshotOptions};
use nemf::app::{StudioApp, StudioOptions};
use nemf::motion::Motion;

mod common;

#[derive(Debug)]
struct PathFile(PathBuf);

impl egui::DroppedFile for PathFile {
    fn path(&self) -> &Path {
        &self.0
    }
    fn bytes(&self) -> Result<Vec<u8>, String> {
        std::fs::read(&self.0).map_err(|e| e.to_string())
    }
}

fn gpu_required() -> bool {
    std::env::var_os("NEMF_REQUIRE_GPU").is_some()
}

/// Two clips on the model's skeleton, made by the shipped prior (tests never read ../shared).
fn model_clips(dir: &Path) -> (PathBuf, PathBuf) {
    let prior = nemf::model::prior::Prior::load_default().expect("shipped model");
    let a = nemf::edit::sample::sample(&prior, 90, 30.0, 11).unwrap();
    let b = nemf::edit::sample::sample(&prior, 90, 30.0, 23).unwrap();
    let (pa, pb) = (dir.join("clip_a.bvh"), dir.join("clip_b.bvh"));
    nemf::motion::bvh::save(&a, &pa, None).unwrap();
    nemf::motion::bvh::save(&b, &pb, None).unwrap();
    (pa, pb)
}

fn harness(home: &Path, file: Option<PathBuf>, model: Option<PathBuf>, wgpu: bool) -> Harness<'static, StudioApp> {
    let home = home.to_path_buf();
    let mut b = Harness::builder().with_size(egui::vec2(1280.0, 800.0)).with_max_steps(10_000);
    if wgpu {
        b = b.wgpu();
    }
    b.build_eframe(move |cc| {
        let mut opts = StudioOptions { home, file, ..StudioOptions::default() };
        if let Some(m) = model {
            opts.model = m;
        }
        StudioApp::new(cc, opts)
    })
}

fn drop_file(h: &mut Harness<'static, StudioApp>, p: &Path) {
    h.input_mut().dropped_files.push(Arc::new(PathFile(p.to_path_buf())));
    h.step();
}

/// Steps the UI until `done` holds (the worker runs on its own thread).
fn wait_for(h: &mut Harness<'static, StudioApp>, what: &str, mut done: impl FnMut(&StudioApp) -> bool) {
    let t0 = Instant::now();
    while !done(h.state()) {
        assert!(t0.elapsed() < Duration::from_secs(120), "timed out waiting for {what}; status: {}", h.state().monitor.status);
        h.step();
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn pose(m: &Motion, f: usize) -> Vec<glam::Vec3> {
    m.fk().frame_positions(f.min(m.frames() - 1)).to_vec()
}

fn max_diff(a: &[glam::Vec3], b: &[glam::Vec3]) -> f32 {
    a.iter().zip(b).map(|(x, y)| (*x - *y).length()).fold(0.0, f32::max)
}

/// Quick solves (60 iterations, one answer), playback stopped, a key at each
/// of `frames` (I pressed there), then the in-between's result once it is done.
fn key_and_solve(h: &mut Harness<'static, StudioApp>, frames: &[usize], what: &str) -> Arc<Motion> {
    h.state_mut().doc.settings.iterations = 60;
    h.state_mut().doc.settings.alternatives = 1;
    h.state_mut().timeline.playing = false;
    h.step();
    for &f in frames {
        seek(h, f);
        h.key_press(egui::Key::I);
        h.step();
    }
    wait_for(h, what, |s| s.doc.result.as_ref().is_some_and(|r| r.kind == "in-between") && !s.busy());
    // The status says how close the keys came, in words, not an energy.
    let status = &h.state().monitor.status;
    assert!(status.contains("keys within") && status.contains(" cm") && !status.contains("energy"), "{status}");
    h.state().doc.result.clone().unwrap().motion
}

/// File → Export glTF through the studio's own dialog ("Save here", into
/// `dir`) of a result `r` on a character opened from `character.glb`: the
/// status names that character, the file plays `r` within 0.01 cm; returns
/// the exported file's glTF JSON.
fn export_onto_character(h: &mut Harness<'static, StudioApp>, dir: &std::path::Path, r: &Motion) -> serde_json::Value {
    h.state_mut().apply(nemf::app::studio::AppAction::Export(nemf::io::ExportFormat::Glb));
    h.step();
    h.step();
    h.get_by_label("Save here").click();
    h.step();
    let out = dir.join("motion.glb");
    assert!(out.exists(), "nothing exported; error: {:?}", h.state().error);
    assert!(h.state().notice.as_deref().is_some_and(|n| n.contains("character.glb's character")), "{:?} / {:?}", h.state().notice, h.state().error);
    let back = nemf::io::load_motion(&out, Some(r.fps)).unwrap();
    assert_eq!(back.frames(), r.frames());
    let d = (0..r.frames()).map(|f| max_diff(&pose(&back, f), &pose(r, f))).fold(0.0, f32::max);
    assert!(d < 0.01, "the exported file plays the result within {d} cm");
    let out_bytes = std::fs::read(&out).unwrap();
    serde_json::from_slice(&gltf::binary::Glb::from_slice(&out_bytes).unwrap().json).unwrap()
}

fn seek(h: &mut Harness<'static, StudioApp>, frame: usize) {
    // → steps one frame at a time, like a user would.
    h.key_press(egui::Key::Home);
    h.step();
    for _ in 0..frame {
        h.key_press(egui::Key::ArrowRight);
        h.step();
    }
    assert_eq!(h.state().timeline.frame, frame);
}

#[test]
fn keys_drive_the_worker_drag_reshapes_and_undo_restores() {
    let dir = tempfile::tempdir().unwrap();
    let (a, _) = model_clips(dir.path());
    let mut h = harness(dir.path(), None, None, false);
    drop_file(&mut h, &a);
    assert_eq!(h.state().doc.clips.iter().filter(|c| c.source.as_deref() == Some(a.as_path())).count(), 1);
    h.state_mut().doc.settings.iterations = 60;
    h.state_mut().doc.settings.alternatives = 1;
    h.key_press(egui::Key::Space); // the sample started playing; stop it
    h.step();
    h.state_mut().timeline.playing = false;
    seek(&mut h, 0);
    h.key_press(egui::Key::I);
    h.step();
    seek(&mut h, 40);
    h.key_press(egui::Key::I);
    h.step();
    assert_eq!(h.state().doc.keys.iter().map(|k| k.frame).collect::<Vec<_>>(), vec![0, 40]);
    wait_for(&mut h, "the first in-between", |s| s.doc.result.as_ref().is_some_and(|r| r.kind == "in-between") && !s.busy());
    let first = h.state().doc.result.clone().unwrap().motion;
    assert_eq!(first.frames(), 90, "result spliced into the 90-frame clip at 30 fps");

    // Drag the key at 40 to the right on the timeline.
    let key = h.get_by_label("key 40").rect().center();
    h.hover_at(key);
    h.step();
    h.drag_at(key);
    h.step();
    for dx in [10.0, 40.0, 80.0, 120.0] {
        h.hover_at(key + egui::vec2(dx, 0.0));
        h.step();
    }
    h.drop_at(key + egui::vec2(120.0, 0.0));
    h.step();
    let moved = h.state().doc.keys.iter().map(|k| k.frame).collect::<Vec<_>>();
    assert_eq!(moved.len(), 2);
    assert!(moved[1] > 45, "key not dragged: {moved:?}");
    wait_for(&mut h, "the re-solved in-between", |s| !s.busy() && s.doc.result.as_ref().is_some_and(|r| !Arc::ptr_eq(&r.motion, &first)));
    let second = h.state().doc.result.clone().unwrap().motion;
    let f = 30;
    let change = max_diff(&pose(&first, f), &pose(&second, f));
    assert!(change > 1.0, "moving a key should reshape the motion at frame {f} (max joint move {change})");

    // Undo: keys and the shown motion are back.
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::Z);
    h.step();
    assert_eq!(h.state().doc.keys.iter().map(|k| k.frame).collect::<Vec<_>>(), vec![0, 40]);
    let back = h.state().shown_motion().unwrap();
    assert!(max_diff(&pose(&back, f), &pose(&first, f)) < 1e-4);
    // Redo brings the moved key back.
    h.key_press_modifiers(egui::Modifiers::COMMAND | egui::Modifiers::SHIFT, egui::Key::Z);
    h.step();
    assert_eq!(h.state().doc.keys.iter().map(|k| k.frame).collect::<Vec<_>>(), moved);
}

#[test]
fn dragging_a_hand_in_the_viewport_poses_it_by_ik_and_keys_it() {
    let dir = tempfile::tempdir().unwrap();
    let mut h = still_at_30(dir.path());
    let clip = h.state().doc.active_clip().unwrap().motion.clone();
    let hand = clip.skeleton.joints.iter().position(|j| j.name.to_ascii_lowercase().contains("hand")).expect("a hand joint");
    let before = clip.fk().frame_positions(30)[hand];
    let at = h.state().viewport.screen_of(before).expect("hand on screen");
    h.key_press(egui::Key::G);
    h.hover_at(at);
    h.step();
    h.drag_at(at);
    h.step();
    for dy in [-8.0, -20.0, -40.0] {
        h.hover_at(at + egui::vec2(10.0, dy));
        h.step();
    }
    h.drop_at(at + egui::vec2(10.0, -40.0));
    h.step();
    assert_eq!(h.state().selected, Some(hand));
    assert!(h.state().doc.key_at(30).is_some(), "editing off a key inserts one");
    let edited = h.state().doc.active_clip().unwrap().motion.clone();
    let after = edited.fk().frame_positions(30)[hand];
    assert!((after - before).length() > 3.0, "hand moved only {}", (after - before).length());
    // Other frames are untouched, and bone lengths are kept by the IK.
    assert!(max_diff(&pose(&clip, 60), &pose(&edited, 60)) < 1e-4);
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::Z);
    h.step();
    let undone = h.state().doc.active_clip().unwrap().motion.clone();
    assert!((undone.fk().frame_positions(30)[hand] - before).length() < 1e-4);
    assert!(h.state().doc.key_at(30).is_none());
}

#[test]
fn blend_slider_changes_the_pose() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = model_clips(dir.path());
    let mut h = harness(dir.path(), Some(a.clone()), None, false);
    drop_file(&mut h, &b);
    let n = h.state().doc.clips.len();
    h.state_mut().doc.latent.a = n - 2;
    h.state_mut().doc.latent.b = n - 1;
    h.state_mut().doc.latent.alpha_g = 0.0;
    h.step();
    // The slider and its text share the label; the slider is the wider one.
    let slider = h.get_all_by_label("α_l").map(|n| n.rect()).max_by(|a, b| a.width().total_cmp(&b.width())).unwrap();
    let from = egui::pos2(slider.left() + 2.0, slider.center().y);
    let to = egui::pos2(slider.right() - 2.0, slider.center().y);
    h.hover_at(from);
    h.step();
    h.drag_at(from);
    h.step();
    h.hover_at(from + egui::vec2(10.0, 0.0));
    h.step();
    h.hover_at(to);
    h.step();
    h.drop_at(to);
    h.step();
    assert!(h.state().doc.latent.alpha_l > 0.9, "slider at {}", h.state().doc.latent.alpha_l);
    wait_for(&mut h, "the blend", |s| !s.busy() && s.doc.result.as_ref().is_some_and(|r| r.kind == "blend"));
    let at_b = h.state().doc.result.clone().unwrap().motion;
    // Drag back to A: the pose changes.
    h.hover_at(to);
    h.step();
    h.drag_at(to);
    h.step();
    h.hover_at(to - egui::vec2(10.0, 0.0));
    h.step();
    h.hover_at(from);
    h.step();
    h.drop_at(from);
    h.step();
    assert!(h.state().doc.latent.alpha_l < 0.1);
    wait_for(&mut h, "the second blend", |s| !s.busy() && s.doc.result.as_ref().is_some_and(|r| !Arc::ptr_eq(&r.motion, &at_b)));
    let at_a = h.state().doc.result.clone().unwrap().motion;
    let d = max_diff(&pose(&at_a, 45), &pose(&at_b, 45));
    assert!(d > 1.0, "α_l 0 vs 1 changed the pose by only {d}");
    // Each slider gesture is one undo step back to the value before it.
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::Z);
    h.step();
    assert!(h.state().doc.latent.alpha_l > 0.9, "undo returns to the end of the first drag: {}", h.state().doc.latent.alpha_l);
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::Z);
    h.step();
    assert!((h.state().doc.latent.alpha_l - 0.5).abs() < 1e-6, "and then to the start: {}", h.state().doc.latent.alpha_l);
}

#[test]
fn joining_two_clips_fills_the_gap_with_the_prior() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = model_clips(dir.path());
    let mut h = harness(dir.path(), Some(a), None, false);
    drop_file(&mut h, &b);
    h.state_mut().doc.latent.a = 0;
    h.state_mut().doc.latent.b = 1;
    h.state_mut().doc.settings.iterations = 60;
    h.state_mut().doc.settings.alternatives = 1;
    h.step();
    h.get_by_label("Join A then B").click();
    h.step();
    let s = h.state();
    assert_eq!(s.doc.clips.len(), 3);
    let joined = s.doc.active_clip().unwrap().motion.clone();
    assert_eq!(joined.frames(), 90 + 20 + 90);
    let keys: Vec<usize> = s.doc.keys.iter().map(|k| k.frame).collect();
    assert!(keys.contains(&89) && keys.contains(&110) && !keys.contains(&100), "{keys:?}");
    wait_for(&mut h, "the clip in-between", |s| !s.busy() && s.doc.result.is_some());
    let r = h.state().doc.result.clone().unwrap().motion;
    assert_eq!(r.frames(), joined.frames());
    // The gap no longer holds A's last pose.
    assert!(max_diff(&pose(&r, 100), &pose(&joined, 100)) > 1.0);
}

#[test]
fn a_malformed_file_dropped_on_the_window_shows_an_error_and_changes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let (a, _) = model_clips(dir.path());
    let mut h = harness(dir.path(), Some(a), None, false);
    h.step();
    let before = h.state().doc.clone();
    let bad = dir.path().join("broken.bvh");
    std::fs::write(&bad, "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 zero\n").unwrap();
    drop_file(&mut h, &bad);
    h.step();
    let err = h.state().error.clone().expect("an error message");
    assert!(err.contains("broken.bvh") && err.contains(":4"), "{err}");
    assert!(h.state().doc == before, "the document changed");
    // The message is on screen, and OK dismisses it.
    let _ = h.get_by_label_contains("broken.bvh");
    h.get_by_label("OK").click();
    h.step();
    assert!(h.state().error.is_none());
    // Unsupported type and a project with a bad field.
    let txt = dir.path().join("notes.txt");
    std::fs::write(&txt, "hello").unwrap();
    drop_file(&mut h, &txt);
    assert!(h.state().error.clone().unwrap().contains("notes.txt"));
    let proj = dir.path().join("bad.nemf.json");
    std::fs::write(&proj, "{\"version\": 1, \"clips\": 3}").unwrap();
    drop_file(&mut h, &proj);
    assert!(h.state().error.clone().unwrap().contains("bad.nemf.json:1"));
    assert!(h.state().doc == before);
}

#[test]
fn first_start_shows_a_moving_character_from_the_model() {
    let dir = tempfile::tempdir().unwrap();
    let mut h = harness(dir.path(), None, None, false);
    wait_for(&mut h, "the startup sample", |s| !s.doc.clips.is_empty());
    // A hint says what to do first (open or drop a clip, press I).
    let _ = h.get_by_label_contains("then press I to key the frame");
    let s = h.state();
    assert!(s.timeline.playing, "it should play");
    let m = s.shown_motion().unwrap();
    assert!(m.frames() >= 200);
    assert!(max_diff(&pose(&m, 0), &pose(&m, 60)) > 5.0, "the sample does not move");
}

#[test]
fn a_missing_model_is_reported_and_the_ui_keeps_working() {
    let dir = tempfile::tempdir().unwrap();
    let (a, _) = model_clips(dir.path());
    let mut h = harness(dir.path(), None, Some(dir.path().join("no-model-here")), false);
    wait_for(&mut h, "the model error", |s| s.monitor.last_error.is_some());
    assert!(h.state().monitor.last_error.clone().unwrap().contains("no-model-here"));
    h.state_mut().error = None;
    drop_file(&mut h, &a);
    assert_eq!(h.state().doc.clips.len(), 1, "opening clips still works");
}

#[test]
fn autosave_recovers_work_after_a_crash_and_saves_are_atomic_projects() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = model_clips(dir.path());
    {
        let mut h = harness(dir.path(), Some(a.clone()), None, false);
        drop_file(&mut h, &b);
        seek(&mut h, 10);
        h.key_press(egui::Key::I);
        h.step();
        // Wait for the autosave interval, then "crash": the harness is dropped without on_exit.
        std::thread::sleep(nemf::app::autosave::INTERVAL + Duration::from_millis(200));
        h.step();
        let project = dir.path().join("p.nemf.json");
        h.state_mut().save_project(&project);
        let loaded = nemf::app::document::load(&project).unwrap();
        assert_eq!(loaded.clips.len(), 2);
        assert_eq!(loaded.keys.iter().map(|k| k.frame).collect::<Vec<_>>(), vec![10]);
    }
    let mut h = harness(dir.path(), None, None, false);
    h.step();
    let _ = h.get_by_label("Restore");
    h.get_by_label("Restore").click();
    h.step();
    h.step();
    assert_eq!(h.state().doc.clips.len(), 2);
    assert_eq!(h.state().doc.keys.iter().map(|k| k.frame).collect::<Vec<_>>(), vec![10]);
    // A clean exit leaves nothing to restore.
    h.state_mut().shutdown();
    let h2 = harness(dir.path(), None, None, false);
    assert!(h2.query_by_label("Restore").is_none());
}

#[test]
fn main_window_snapshot() {
    use nemf::model::fastdec::Precision;
    let dir = tempfile::tempdir().unwrap();
    // f32 throughout, so CPUs with and without bf16 / AMX draw the same pixels.
    let mut prior = nemf::model::prior::Prior::load_default().unwrap();
    prior.precision = Precision::Exact;
    let m = nemf::edit::sample::sample(&prior, 60, 30.0, 5).unwrap();
    let p = dir.path().join("snapshot_clip.bvh");
    nemf::motion::bvh::save(&m, &p, None).unwrap();
    let home = dir.path().to_path_buf();
    let file = Some(p.clone());
    let result = std::panic::catch_unwind(|| {
        Harness::builder()
            .with_size(egui::vec2(1280.0, 800.0))
            .with_max_steps(10_000)
            .wgpu()
            .build_eframe(move |cc| StudioApp::new(cc, StudioOptions { home, file, precision: Some(Precision::Exact), ..StudioOptions::default() }))
    });
    let mut h = match result {
        Ok(h) => h,
        Err(_) if !gpu_required() => {
            eprintln!("skipping: no wgpu adapter for kittest");
            return;
        }
        Err(e) => std::panic::resume_unwind(e),
    };
    h.state_mut().timeline.playing = false;
    seek(&mut h, 20);
    h.key_press(egui::Key::I);
    h.step();
    wait_for(&mut h, "idle", |s| !s.busy());
    h.state_mut().notice = None;
    h.step();
    h.step();
    h.snapshot_options("studio_main", &SnapshotOptions::new().threshold(2.0).max_failed_pixels(2000));
}

fn harness_with(opts: StudioOptions) -> Harness<'static, StudioApp> {
    Harness::builder().with_size(egui::vec2(1280.0, 800.0)).with_max_steps(10_000).build_eframe(move |cc| StudioApp::new(cc, opts))
}

/// The studio on a model clip held still at frame 30, the camera not following.
fn still_at_30(dir: &Path) -> Harness<'static, StudioApp> {
    let (a, _) = model_clips(dir);
    let mut h = harness(dir, Some(a), None, false);
    h.state_mut().timeline.playing = false;
    h.state_mut().viewport.follow = false;
    seek(&mut h, 30);
    h.step();
    h
}

/// The studio on a model clip with a key inserted at frame 5 (unsaved work).
fn keyed_at_5(dir: &Path) -> Harness<'static, StudioApp> {
    let (a, _) = model_clips(dir);
    let mut h = harness(dir, Some(a), None, false);
    h.state_mut().timeline.playing = false;
    h.step();
    seek(&mut h, 5);
    h.key_press(egui::Key::I);
    h.step();
    h
}

#[test]
fn quitting_with_unsaved_changes_asks_first() {
    use nemf::app::studio::Quit;
    let dir = tempfile::tempdir().unwrap();
    let mut h = keyed_at_5(dir.path());
    assert!(h.state().dirty());
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::Q);
    h.step();
    assert_eq!(h.state().quit_state(), Quit::Asking);
    let _ = h.get_by_label_contains("not saved");
    h.get_by_label("Cancel").click();
    h.step();
    assert_eq!(h.state().quit_state(), Quit::No, "Cancel keeps the window");
    assert_eq!(h.state().doc.keys.len(), 1);
    // Save from the question: the project exists and quitting goes ahead.
    let project = dir.path().join("q.nemf.json");
    h.state_mut().save_project(&project);
    assert!(!h.state().dirty());
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::Q);
    h.step();
    assert_eq!(h.state().quit_state(), Quit::Confirmed, "nothing unsaved: no question");
    // The window closes as on a confirmed quit (its autosave, written while
    // the key was unsaved, is marked clean), so the next start offers no restore.
    h.state_mut().shutdown();
    drop(h);
    // A new change, then Discard.
    let mut h = harness(dir.path(), Some(project), None, false);
    h.step();
    seek(&mut h, 8);
    h.key_press(egui::Key::I);
    h.step();
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::Q);
    h.step();
    h.get_by_label("Discard").click();
    h.step();
    assert_eq!(h.state().quit_state(), Quit::Confirmed);
}

#[test]
fn saving_without_a_system_dialog_uses_the_studio_dialog() {
    let dir = tempfile::tempdir().unwrap();
    let (a, _) = model_clips(dir.path());
    let opts = StudioOptions { home: dir.path().to_path_buf(), file: Some(a), native_dialogs: false, ..StudioOptions::default() };
    let mut h = harness_with(opts);
    h.state_mut().timeline.playing = false;
    h.step();
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::S);
    h.step();
    h.step();
    // It starts in the folder of the last file, with a project name filled in.
    h.get_by_label("Save here").click();
    h.step();
    let saved = dir.path().join("project.nemf.json");
    assert!(saved.exists(), "no project written; error: {:?}", h.state().error);
    assert_eq!(nemf::app::document::load(&saved).unwrap().clips.len(), 1);
    assert!(h.state().notice.as_deref().is_some_and(|n| n.contains("saved")));
    h.step();
    assert!(h.query_by_label("Save here").is_none(), "the dialog closed");
    // Export and Open go the same way; Cancel closes without a change.
    h.state_mut().apply(nemf::app::studio::AppAction::Export(nemf::io::ExportFormat::Bvh));
    h.step();
    h.step();
    h.get_by_label("Cancel").click();
    h.step();
    h.step();
    assert!(h.query_by_label("Save here").is_none());
    assert!(!dir.path().join("motion.bvh").exists());
}

#[test]
fn a_missing_desktop_portal_falls_back_to_the_studio_dialog() {
    // Only where no session bus can answer: there rfd's portal backend fails at once.
    if std::env::var_os("DBUS_SESSION_BUS_ADDRESS").is_some() {
        eprintln!("skipping: a session bus is present, a real dialog could open");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let (a, _) = model_clips(dir.path());
    let opts = StudioOptions { home: dir.path().to_path_buf(), file: Some(a), native_dialogs: true, ..StudioOptions::default() };
    let mut h = harness_with(opts);
    h.step();
    h.state_mut().apply(nemf::app::studio::AppAction::Export(nemf::io::ExportFormat::Glb));
    h.step();
    h.step();
    let _ = h.get_by_label_contains("could not open");
    h.get_by_label("Save here").click();
    h.step();
    assert!(dir.path().join("motion.glb").exists(), "error: {:?}", h.state().error);
}

#[test]
fn an_edit_is_autosaved_even_when_no_input_follows() {
    let dir = tempfile::tempdir().unwrap();
    let (a, _) = model_clips(dir.path());
    let mut h = harness(dir.path(), Some(a), None, false);
    h.state_mut().timeline.playing = false;
    h.step();
    std::thread::sleep(nemf::app::autosave::INTERVAL + Duration::from_millis(100));
    h.step();
    seek(&mut h, 12);
    h.key_press(egui::Key::I);
    h.step();
    // No more frames: the autosave's own timer writes the key.
    std::thread::sleep(nemf::app::autosave::INTERVAL * 2 + Duration::from_millis(500));
    let text = std::fs::read_to_string(h.state().autosave_path()).unwrap();
    let (mark, body) = text.split_once('\n').unwrap();
    assert_eq!(mark, "dirty");
    let doc = nemf::app::document::from_json(body, "recovery").unwrap();
    assert_eq!(doc.keys.iter().map(|k| k.frame).collect::<Vec<_>>(), vec![12]);
}

#[test]
fn a_file_given_at_start_is_kept_when_a_recovery_is_pending() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = model_clips(dir.path());
    {
        let mut h = harness(dir.path(), Some(a), None, false);
        h.step();
        seek(&mut h, 10);
        h.key_press(egui::Key::I);
        h.step();
        std::thread::sleep(nemf::app::autosave::INTERVAL + Duration::from_millis(300));
        h.step();
        // Dropped without on_exit: a crash.
    }
    let mut h = harness(dir.path(), Some(b.clone()), None, false);
    h.step();
    assert!(h.state().doc.clips.is_empty(), "nothing replaced before the user answers");
    h.get_by_label("Restore").click();
    h.step();
    let s = h.state();
    assert_eq!(s.doc.clips.len(), 2, "the restored clip and the file from the command line");
    assert!(s.doc.clips.iter().any(|c| c.source.as_deref() == Some(b.as_path())));
    assert!(s.notice.as_deref().is_some_and(|n| n.contains("clip_b")), "{:?}", s.notice);
}

#[test]
fn undo_ends_a_running_job_and_blend_says_what_it_did() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = model_clips(dir.path());
    let mut h = harness(dir.path(), Some(a), None, false);
    drop_file(&mut h, &b);
    h.state_mut().timeline.playing = false;
    h.state_mut().doc.settings.iterations = 2000;
    // The full schedule (a long job to cancel), not the key encoder's polish.
    h.state_mut().doc.settings.learned_start = false;
    seek(&mut h, 0);
    h.key_press(egui::Key::I);
    h.step();
    seek(&mut h, 60);
    h.key_press(egui::Key::I);
    h.step();
    wait_for(&mut h, "the solve to start", |s| s.monitor.status.contains("main solve"));
    assert!(h.state().monitor.status.contains("/2000"), "{}", h.state().monitor.status);
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::Z);
    h.step();
    assert!(!h.state().busy() && !h.state().monitor.busy);
    assert!(h.state().monitor.status.contains("cancelled"), "{}", h.state().monitor.status);
    for _ in 0..20 {
        h.step();
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(h.state().monitor.status.contains("cancelled"), "no stale progress after the cancel: {}", h.state().monitor.status);
    // A blend reports what it did, not an energy.
    h.state_mut().doc.latent.a = 0;
    h.state_mut().doc.latent.b = 1;
    h.state_mut().apply(nemf::app::studio::AppAction::Timeline(nemf::app::timeline::TimelineAction::Seek(0)));
    let slider = h.get_all_by_label("α_l").map(|n| n.rect()).max_by(|a, b| a.width().total_cmp(&b.width())).unwrap();
    h.hover_at(slider.center());
    h.step();
    h.drag_at(slider.center());
    h.step();
    h.drop_at(slider.center() + egui::vec2(20.0, 0.0));
    h.step();
    wait_for(&mut h, "the blend", |s| !s.busy() && s.doc.result.as_ref().is_some_and(|r| r.kind == "blend"));
    let status = h.state().monitor.status.clone();
    assert!(status.contains("blend of") && !status.contains("energy"), "{status}");
}

/// Where joint `j` is drawn now, in screen points.
fn joint_on_screen(h: &Harness<'static, StudioApp>, j: usize) -> egui::Pos2 {
    let (m, f) = h.state().drawn_pose().expect("a motion on screen");
    h.state().viewport.screen_of(m.fk().frame_positions(f)[j]).expect("joint on screen")
}

#[test]
fn a_dragged_hand_or_elbow_stays_under_the_pointer() {
    let dir = tempfile::tempdir().unwrap();
    let (a, _) = model_clips(dir.path());
    let mut h = harness(dir.path(), Some(a), None, false);
    h.state_mut().timeline.playing = false;
    h.state_mut().doc.settings.iterations = 60;
    h.state_mut().doc.settings.alternatives = 1;
    h.step();
    for k in [0, 30, 60] {
        seek(&mut h, k);
        h.key_press(egui::Key::I);
        h.step();
    }
    wait_for(&mut h, "the in-between", |s| !s.busy() && s.doc.result.is_some());
    seek(&mut h, 45);
    h.step();
    let skel = h.state().doc.active_clip().unwrap().motion.skeleton.clone();
    let find = |part: &str| skel.joints.iter().position(|j| j.name.to_ascii_lowercase().contains(part)).unwrap_or_else(|| panic!("no {part}"));
    let root = find("hips");
    let (m, f) = h.state().drawn_pose().unwrap();
    assert!(m.fk().frame_positions(f)[root].length() > 20.0, "the test wants the character away from the origin");
    h.key_press(egui::Key::G);
    h.step();
    for joint in [find("hand_r"), find("lowerarm_l")] {
        let start = joint_on_screen(&h, joint);
        h.hover_at(start);
        h.step();
        h.drag_at(start);
        h.step();
        let mut worst = 0.0f32;
        let camera = h.state().viewport.screen_of(glam::Vec3::ZERO);
        for (k, (dx, dy)) in [(4.0, -4.0), (10.0, -8.0), (16.0, -14.0), (22.0, -18.0)].into_iter().enumerate() {
            let p = start + egui::vec2(dx, dy);
            h.hover_at(p);
            h.step();
            h.step();
            // The first move only passes egui's drag threshold.
            if k > 0 {
                worst = worst.max((joint_on_screen(&h, joint) - p).length());
            }
            let moved = h.state().viewport.screen_of(glam::Vec3::ZERO).zip(camera).map_or(0.0, |(a, b)| (a - b).length());
            assert!(moved < 0.5, "the view moved by {moved} px during the drag");
        }
        let end = start + egui::vec2(22.0, -18.0);
        h.drop_at(end);
        h.step();
        assert!(worst < 4.0, "joint {} lagged the pointer by {worst} px", skel.joints[joint].name);
        wait_for(&mut h, "the solve after the drag", |s| !s.busy());
        h.step();
        let settled = joint_on_screen(&h, joint);
        assert!((settled - end).length() < 4.0, "after release joint {} is {} px from where it was dropped", skel.joints[joint].name, (settled - end).length());
    }
}

#[test]
fn a_gltf_that_panics_its_reader_is_a_message_not_a_crash() {
    let dir = tempfile::tempdir().unwrap();
    let (a, _) = model_clips(dir.path());
    let mut h = harness(dir.path(), Some(a), None, false);
    h.step();
    let before = h.state().doc.clone();
    let bad = dir.path().join("panics.gltf");
    std::fs::write(
        &bad,
        r#"{"asset":{"version":"2.0"},"scenes":[{"nodes":[0]}],"nodes":[{"mesh":0}],"meshes":[{"primitives":[{"attributes":{"POSITION":0}}]}],"accessors":[]}"#,
    )
    .unwrap();
    drop_file(&mut h, &bad);
    h.step();
    let err = h.state().error.clone().expect("an error message");
    assert!(err.contains("panics.gltf"), "{err}");
    assert!(h.state().doc == before, "the document changed");
    let _ = h.get_by_label_contains("panics.gltf");
    // Every crash the fuzzers found, opened as a user would: a message each.
    // Their messages quote characters no font here has; the studio draws
    // boxes for them (as egui does by default and the studio asks for),
    // while kittest's own default would panic.
    let mut h = Harness::builder().with_size(egui::vec2(1280.0, 800.0)).allow_missing_glyphs().build_eframe({
        let home = dir.path().to_path_buf();
        let file = Some(dir.path().join("clip_a.bvh"));
        move |cc| StudioApp::new(cc, StudioOptions { home, file, ..StudioOptions::default() })
    });
    h.step();
    let before = h.state().doc.clone();
    let found = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fuzz/regressions");
    let mut opened = 0;
    for kind in ["bvh", "gltf", "fbx", "project"] {
        for f in std::fs::read_dir(found.join(kind)).into_iter().flatten().flatten() {
            let name = f.file_name().to_string_lossy().into_owned();
            // Projects are told by their extension.
            let name = if kind == "project" && !name.ends_with(".json") { format!("{name}.nemf.json") } else { name };
            let copy = dir.path().join(&name);
            std::fs::copy(f.path(), &copy).unwrap();
            h.state_mut().error = None;
            drop_file(&mut h, &copy);
            h.step();
            let err = h.state().error.clone().unwrap_or_else(|| panic!("no message for {name}"));
            assert!(err.contains(&name), "{err}");
            assert!(h.state().doc == before, "{name} changed the document");
            opened += 1;
        }
    }
    assert!(opened >= 3, "only {opened} fuzz findings replayed");
}

#[test]
fn a_large_file_opens_in_the_background_and_a_large_broken_one_is_a_message() {
    let dir = tempfile::tempdir().unwrap();
    let (a, _) = model_clips(dir.path());
    let mut h = harness(dir.path(), Some(a), None, false);
    h.step();
    let before = h.state().doc.clone();
    // Almost 7 minutes of a 15-joint clip at 30 fps: over the threshold.
    let big = dir.path().join("long_take.bvh");
    let m = common::walk(12_000, 30.0);
    nemf::motion::bvh::save(&m, &big, None).unwrap();
    assert!(std::fs::metadata(&big).unwrap().len() >= nemf::app::studio::BACKGROUND_LOAD_BYTES);
    drop_file(&mut h, &big);
    assert!(h.state().loading().is_some(), "a large file is read off the UI thread");
    assert!(h.state().notice.as_deref().is_some_and(|n| n.contains("opening") && n.contains("long_take.bvh")), "{:?}", h.state().notice);
    assert!(h.state().doc == before, "nothing changes until the file is read");
    let _ = h.get_by_label_contains("opening");
    wait_for(&mut h, "the large clip", |s| s.loading().is_none());
    assert!(h.state().error.is_none(), "{:?}", h.state().error);
    assert_eq!(h.state().doc.active_clip().map(|c| c.motion.frames()), Some(12_000));
    // A large file that is not a BVH after all.
    let broken = dir.path().join("broken_take.bvh");
    let mut text = std::fs::read_to_string(&big).unwrap();
    text.truncate(text.len() / 2);
    text.push_str("\n1 2 three\n");
    std::fs::write(&broken, text).unwrap();
    let with_big = h.state().doc.clone();
    drop_file(&mut h, &broken);
    wait_for(&mut h, "the broken clip", |s| s.loading().is_none());
    let err = h.state().error.clone().expect("an error message");
    assert!(err.contains("broken_take.bvh"), "{err}");
    assert!(h.state().doc == with_big, "the document changed");
}

#[test]
fn an_autosave_folder_that_cannot_be_written_is_a_warning_and_a_failed_save_keeps_the_work() {
    let dir = tempfile::tempdir().unwrap();
    let (a, _) = model_clips(dir.path());
    let home = dir.path().join("home");
    std::fs::write(&home, "a file where the folder should be").unwrap();
    let mut h = harness(&home, Some(a), None, false);
    h.step();
    assert!(h.state().doc.active_clip().is_some(), "the studio runs and opens the clip");
    let warning = h.state().autosave_failure().expect("a warning");
    assert!(warning.contains("not writable"), "{warning}");
    let _ = h.get_by_label_contains("autosave folder");
    // Saving into a folder that was removed: a message, the work still unsaved.
    h.key_press(egui::Key::I);
    h.step();
    assert!(h.state().dirty());
    let gone = dir.path().join("gone");
    std::fs::create_dir(&gone).unwrap();
    std::fs::remove_dir(&gone).unwrap();
    h.state_mut().save_project(&gone.join("shot.nemf.json"));
    h.step();
    let err = h.state().error.clone().expect("an error message");
    assert!(err.contains("shot.nemf.json"), "{err}");
    assert!(h.state().dirty(), "a failed save does not count as saved");
}

#[test]
fn the_in_between_arrives_with_its_alternatives_and_streams_the_main_answer() {
    let dir = tempfile::tempdir().unwrap();
    let (a, _) = model_clips(dir.path());
    let mut h = harness(dir.path(), Some(a), None, false);
    h.state_mut().timeline.playing = false;
    h.state_mut().doc.settings.iterations = 60;
    h.state_mut().doc.settings.alternatives = 3;
    h.step();
    for k in [0, 40] {
        seek(&mut h, k);
        h.key_press(egui::Key::I);
        h.step();
    }
    // While it runs the viewport shows a preview of the main answer, and the
    // status names the answer being reported.
    let mut previewed = false;
    let t = std::time::Instant::now();
    while h.state().busy() && t.elapsed() < std::time::Duration::from_secs(120) {
        h.step();
        previewed |= h.state().jobs_preview().is_some();
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    assert!(previewed, "no preview while solving");
    let r = h.state().doc.result.clone().expect("a result");
    assert_eq!(r.alternatives.len(), 3, "the main answer and two alternatives, in one job");
    assert!(Arc::ptr_eq(&r.alternatives[0], &r.motion), "the shown answer comes first");
    assert!(h.state().monitor.status.contains("done"), "{}", h.state().monitor.status);
}

#[test]
fn a_clip_on_another_rig_is_keyed_solved_and_exported_on_that_rig() {
    let dir = tempfile::tempdir().unwrap();
    let prior = nemf::model::prior::Prior::load_default().expect("shipped model");
    let m = nemf::edit::sample::sample(&prior, 90, 30.0, 11).unwrap();
    let mixamo = nemf::rig::synth::foreign(&m, nemf::rig::synth::Style::Mixamo);
    let path = dir.path().join("mixamo.bvh");
    nemf::io::save_motion(&mixamo, &path, None).unwrap();
    let clip = nemf::io::load_motion(&path, None).unwrap();
    let mut h = harness(dir.path(), None, None, false);
    drop_file(&mut h, &path);
    let r = key_and_solve(&mut h, &[0, 40, 80], "the in-between on the Mixamo rig");
    assert!(h.state().monitor.last_error.is_none(), "{:?}", h.state().monitor.last_error);
    assert_eq!(r.skeleton.names(), clip.skeleton.names(), "the result is on the user's own skeleton");
    for f in [0, 40, 80] {
        let d = max_diff(&pose(&r, f), &pose(&clip, f));
        assert!(d < 0.5, "key {f} missed by {d} cm");
    }
    let moved = max_diff(&pose(&r, 20), &pose(&clip, 0));
    assert!(moved > 1.0, "the in-between should move between the keys");
    // Exported as glTF, the rig's joints come back by name.
    let glb = dir.path().join("out.glb");
    nemf::io::save_motion(&r, &glb, None).unwrap();
    let back = nemf::io::load_motion(&glb, None).unwrap();
    let mut want = clip.skeleton.names();
    let mut got = back.skeleton.names();
    want.sort();
    got.sort();
    assert_eq!(got, want);

    // The Rig tab shows the detected map.
    h.get_by_label("Rig").click();
    h.step();
    h.step();
    assert!(h.query_by_label_contains("preset: mixamo").is_some(), "rig tab shows the preset");
    // A map naming a joint the rig lacks is refused and changes nothing.
    use nemf::app::rig_panel::RigAction;
    use nemf::rig::MapFile;
    let before = h.state().doc.clone();
    let bad = MapFile { roles: [("hand_l".to_string(), Some("NoSuchHand".to_string()))].into_iter().collect(), ..Default::default() };
    h.state_mut().apply_rig(RigAction::SetMap(Some(bad)));
    h.step();
    assert!(h.state().error.as_deref().is_some_and(|e| e.contains("NoSuchHand")), "{:?}", h.state().error);
    assert_eq!(h.state().doc, before, "a refused map leaves the project as it was");
    h.state_mut().error = None;
    // A good override is kept with the clip and saved with the project.
    let good = MapFile { roles: [("chest".to_string(), Some("mixamorig:Spine1".to_string()))].into_iter().collect(), ..Default::default() };
    h.state_mut().apply_rig(RigAction::SetMap(Some(good.clone())));
    h.step();
    assert_eq!(h.state().doc.active_clip().unwrap().map.as_ref(), Some(&good));
    let project = dir.path().join("rig.nemf.json");
    nemf::app::document::save(&h.state().doc, &project).unwrap();
    let loaded = nemf::app::document::load(&project).unwrap();
    assert_eq!(loaded.active_clip().unwrap().map.as_ref(), Some(&good));
    wait_for(&mut h, "the re-solve with the new map", |s| !s.busy());
    assert!(h.state().monitor.last_error.is_none(), "{:?}", h.state().monitor.last_error);
}

/// The user's character, as Blender writes a Mixamo rig: `m` exported,
/// its bones put under a Z-up "Armature" node, and a material of theirs.
fn character_glb(dir: &Path, m: &Motion) -> PathBuf {
    let plain = dir.join("plain.glb");
    nemf::io::save_motion(m, &plain, None).unwrap();
    let bytes = std::fs::read(&plain).unwrap();
    let glb = gltf::binary::Glb::from_slice(&bytes).unwrap();
    let mut v: serde_json::Value = serde_json::from_slice(&glb.json).unwrap();
    let roots = v["scenes"][0]["nodes"].clone();
    let q = glam::Quat::from_rotation_x(std::f32::consts::FRAC_PI_2);
    v["nodes"].as_array_mut().unwrap().push(serde_json::json!({"name": "Armature", "rotation": q.to_array(), "children": roots}));
    let arm = v["nodes"].as_array().unwrap().len() - 1;
    v["scenes"][0]["nodes"] = serde_json::json!([arm]);
    v["materials"] = serde_json::json!([{"name": "their skin"}]);
    v["meshes"][0]["primitives"][0]["material"] = 0.into();
    let mut json = serde_json::to_vec(&v).unwrap();
    while !json.len().is_multiple_of(4) {
        json.push(b' ');
    }
    let bin = glb.bin.clone().unwrap();
    let header = gltf::binary::Header { magic: *b"glTF", version: 2, length: (28 + json.len() + bin.len()) as u32 };
    let character = dir.join("character.glb");
    std::fs::write(&character, gltf::binary::Glb { header, json: json.into(), bin: Some(bin) }.to_vec().unwrap()).unwrap();
    character
}

#[test]
fn a_motion_is_put_onto_a_t_posed_character_keyed_and_exported_into_its_file() {
    let dir = tempfile::tempdir().unwrap();
    let prior = nemf::model::prior::Prior::load_default().expect("shipped model");
    let walk = nemf::edit::sample::sample(&prior, 90, 30.0, 11).unwrap();
    // The user's character has no motion of its own: a three-frame T-pose.
    let t_pose = nemf::rig::synth::foreign(&walk, nemf::rig::synth::Style::Mixamo).slice(0, 3);
    let character = character_glb(dir.path(), &t_pose);
    let motion = dir.path().join("walk.bvh");
    nemf::io::save_motion(&walk, &motion, None).unwrap();
    let opts = StudioOptions { home: dir.path().to_path_buf(), native_dialogs: false, ..StudioOptions::default() };
    let mut h = harness_with(opts);
    drop_file(&mut h, &character);
    drop_file(&mut h, &motion);
    h.state_mut().timeline.playing = false;
    h.step();
    assert_eq!(h.state().doc.active_clip().unwrap().motion.frames(), 90, "the walk is the active clip");
    // Rig tab → Retarget (onto the other clip, the character).
    h.get_by_label("Rig").click();
    h.step();
    h.step();
    h.get_by_label("Retarget").click();
    h.step();
    wait_for(&mut h, "the retarget", |s| s.doc.result.as_ref().is_some_and(|r| r.kind == "retarget") && !s.busy());
    let on = h.state().doc.result.clone().unwrap().motion;
    let char_clip = nemf::io::load_motion(&character, Some(30.0)).unwrap();
    assert_eq!(on.skeleton.names(), char_clip.skeleton.names(), "the motion is on the character's skeleton");
    assert_eq!(on.frames(), 90);
    assert!(h.state().monitor.status.contains("retarget of 'walk' onto 'character'"), "{}", h.state().monitor.status);
    // Keep it as a clip, key it, solve, and export: into the character's file.
    h.get_by_label("Latent").click();
    h.step();
    h.step();
    h.get_by_label("Duplicate the retarget take as a clip").click();
    h.step();
    assert_eq!(h.state().doc.active_clip().unwrap().motion.skeleton.names(), char_clip.skeleton.names());
    let r = key_and_solve(&mut h, &[0, 40, 80], "the in-between");
    let j = export_onto_character(&mut h, dir.path(), &r);
    assert_eq!(j["materials"][0]["name"], "their skin");
}

#[test]
fn a_gltf_character_is_solved_and_exported_back_onto_its_own_file() {
    let dir = tempfile::tempdir().unwrap();
    let prior = nemf::model::prior::Prior::load_default().expect("shipped model");
    let m = nemf::edit::sample::sample(&prior, 90, 30.0, 11).unwrap();
    let mixamo = nemf::rig::synth::foreign(&m, nemf::rig::synth::Style::Mixamo);
    let character = character_glb(dir.path(), &mixamo);
    let clip = nemf::io::load_motion(&character, Some(30.0)).unwrap();

    let opts = StudioOptions { home: dir.path().to_path_buf(), native_dialogs: false, ..StudioOptions::default() };
    let mut h = harness_with(opts);
    drop_file(&mut h, &character);
    let r = key_and_solve(&mut h, &[0, 40, 80], "the in-between on the character");
    assert_eq!(r.skeleton.names(), clip.skeleton.names());
    // File → Export glTF, through the studio's own dialog: the character's file comes back with the new motion.
    let j = export_onto_character(&mut h, dir.path(), &r);
    assert!(j["nodes"].as_array().unwrap().iter().any(|n| n["name"] == "Armature"), "the armature is kept");
    assert_eq!(j["materials"][0]["name"], "their skin");
}

#[test]
fn a_30_second_shot_plays_and_in_betweens_keys_across_several_windows() {
    let dir = tempfile::tempdir().unwrap();
    let prior = nemf::model::prior::Prior::load_default().expect("shipped model");
    let shot = nemf::edit::sample::sample(&prior, 900, 30.0, 5).unwrap();
    let path = dir.path().join("shot.bvh");
    nemf::io::save_motion(&shot, &path, None).unwrap();
    let mut h = harness(dir.path(), None, None, false);
    drop_file(&mut h, &path);
    h.state_mut().doc.settings.iterations = 40;
    h.state_mut().doc.settings.alternatives = 1;
    h.state_mut().timeline.playing = false;
    h.step();
    // Keys every 20 frames from 300 to 540 (8 s: three model windows).
    for f in (300..=540).step_by(20) {
        h.state_mut().timeline.frame = f;
        h.step();
        h.key_press(egui::Key::I);
        h.step();
    }
    assert_eq!(h.state().doc.keys.len(), 13);
    wait_for(&mut h, "the long in-between", |s| s.doc.result.as_ref().is_some_and(|r| r.kind == "in-between") && !s.busy());
    assert!(h.state().monitor.last_error.is_none(), "{:?}", h.state().monitor.last_error);
    let r = h.state().doc.result.clone().unwrap().motion;
    assert_eq!(r.frames(), 900);
    let clip = nemf::io::load_motion(&path, None).unwrap();
    let errs: Vec<f32> = (300..=540).step_by(20).map(|f| max_diff(&pose(&r, f), &pose(&clip, f))).collect();
    assert!(errs.iter().all(|&d| d < 0.5), "keys missed by {errs:?} cm; status {}", h.state().monitor.status);
    // Frames outside the keyed span are the shot's own.
    assert!(max_diff(&pose(&r, 100), &pose(&clip, 100)) < 1e-3);
    assert!(max_diff(&pose(&r, 800), &pose(&clip, 800)) < 1e-3);
    // Playback runs over the whole shot.
    h.state_mut().timeline.frame = 890;
    h.state_mut().timeline.playing = true;
    for _ in 0..5 {
        h.step();
        std::thread::sleep(Duration::from_millis(30));
    }
    assert!(h.state().timeline.frame < 900);
}

#[test]
fn the_foot_cleanup_is_a_checkbox_in_the_edit_menu() {
    let dir = tempfile::tempdir().unwrap();
    let mut h = harness(dir.path(), None, None, false);
    assert!(h.state().doc.settings.foot_cleanup, "on by default");
    h.get_by_label("Edit").click();
    h.run();
    h.get_by_label("Detected contacts").click();
    h.run();
    assert!(!h.state().doc.settings.foot_cleanup, "the checkbox turns it off");
}

#[test]
fn a_foreign_clip_is_mirrored_from_the_rig_tab_and_kept_as_a_clip() {
    let dir = tempfile::tempdir().unwrap();
    let prior = nemf::model::prior::Prior::load_default().expect("shipped model");
    let walk = nemf::edit::sample::sample(&prior, 60, 30.0, 5).unwrap();
    let cmu = nemf::rig::synth::foreign(&walk, nemf::rig::synth::Style::Cmu);
    let file = dir.path().join("walk.bvh");
    nemf::io::save_motion(&cmu, &file, None).unwrap();
    let opts = StudioOptions { home: dir.path().to_path_buf(), native_dialogs: false, ..StudioOptions::default() };
    let mut h = harness_with(opts);
    drop_file(&mut h, &file);
    h.state_mut().timeline.playing = false;
    h.step();
    h.get_by_label("Rig").click();
    h.step();
    h.step();
    h.get_by_label("Mirror left/right").click();
    h.step();
    wait_for(&mut h, "the mirror", |s| s.doc.result.as_ref().is_some_and(|r| r.kind == "mirror") && !s.busy());
    let clip = h.state().doc.active_clip().unwrap().motion.clone();
    let mirrored = h.state().doc.result.clone().unwrap().motion;
    assert_eq!(mirrored.skeleton, clip.skeleton, "the mirror stays on the clip's own skeleton");
    assert_eq!(mirrored.frames(), clip.frames());
    // The left hand now does what the right hand did, reflected.
    let (a, b) = (clip.fk(), mirrored.fk());
    let (l, r) = (clip.skeleton.find("LeftHand").unwrap(), clip.skeleton.find("RightHand").unwrap());
    let hips = clip.skeleton.find("Hips").unwrap();
    for f in [0, 30, 59] {
        let (pa, pb) = (a.frame_positions(f), b.frame_positions(f));
        let (ra, lb) = (pa[r] - pa[hips], pb[l] - pb[hips]);
        assert!((ra.y - lb.y).abs() < 0.05 && (ra.length() - lb.length()).abs() < 0.05, "frame {f}: {ra} vs {lb}");
    }
    assert!(h.state().monitor.status.contains("mirror of 'walk'"), "{}", h.state().monitor.status);
    h.get_by_label("Latent").click();
    h.step();
    h.step();
    h.get_by_label("Duplicate the mirror take as a clip").click();
    h.step();
    assert_eq!(h.state().doc.clips.len(), 2);
    assert_eq!(h.state().doc.active_clip().unwrap().motion.skeleton, clip.skeleton);
}

#[test]
fn reduce_to_keys_from_the_edit_menu_keys_the_clip_and_undo_restores() {
    let dir = tempfile::tempdir().unwrap();
    let (a, _) = model_clips(dir.path());
    let mut h = harness(dir.path(), Some(a), None, false);
    wait_for(&mut h, "the clip", |s| s.doc.active_clip().is_some() && !s.busy());
    h.state_mut().timeline.playing = false;
    let frames = h.state().doc.active_clip().unwrap().motion.frames();
    let before = h.state().doc.keys.clone();
    h.get_by_label("Edit").click();
    h.run();
    h.get_by_label("Reduce to keys").click();
    h.run();
    wait_for(&mut h, "the keys", |s| s.doc.keys.len() >= 2 && s.doc.keys != before);
    let keys: Vec<usize> = h.state().doc.keys.iter().map(|k| k.frame).collect();
    assert_eq!(keys[0], 0);
    assert_eq!(*keys.last().unwrap(), frames - 1);
    assert!(keys.len() < frames / 2, "{keys:?}");
    assert!(h.state().notice.as_deref().is_some_and(|n| n.contains("frames per key")), "{:?}", h.state().notice);
    // The in-between from them follows; undo gives the old keys back.
    wait_for(&mut h, "the in-between", |s| s.doc.result.as_ref().is_some_and(|r| r.kind == "in-between") && !s.busy());
    h.state_mut().undo();
    assert_eq!(h.state().doc.keys, before);
}

#[test]
fn key_ghosts_can_be_turned_off_in_the_view_menu() {
    let dir = tempfile::tempdir().unwrap();
    let mut h = harness(dir.path(), None, None, false);
    assert_eq!(h.state().doc.settings.ghosts, nemf::app::document::Ghosts::All);
    h.get_by_label("View").click();
    h.run();
    h.get_by_label("Key ghosts").hover();
    h.run();
    h.get_by_label("None").click();
    h.run();
    assert_eq!(h.state().doc.settings.ghosts, nemf::app::document::Ghosts::None);
    // Stored with the project.
    let text = nemf::app::document::to_json(&h.state().doc);
    assert!(text.contains("\"ghosts\": \"none\"") || text.contains("\"ghosts\":\"none\""), "{text}");
}

#[test]
fn switching_clips_keeps_each_clips_keys_and_result_also_through_a_save() {
    use nemf::app::studio::AppAction;
    use nemf::app::timeline::TimelineAction;
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = model_clips(dir.path());
    let mut h = harness(dir.path(), Some(a), None, false);
    wait_for(&mut h, "clip A", |s| s.doc.active_clip().is_some() && !s.busy());
    let ra = key_and_solve(&mut h, &[0, 40], "A's in-between");
    drop_file(&mut h, &b);
    wait_for(&mut h, "clip B", |s| s.doc.clips.len() == 2 && s.doc.active == 1 && !s.busy());
    assert!(h.state().doc.keys.is_empty(), "B starts with no keys");
    let rb = key_and_solve(&mut h, &[10, 50, 80], "B's in-between");
    h.state_mut().apply(AppAction::Timeline(TimelineAction::ActivateClip(0)));
    h.step();
    let frames = |s: &StudioApp| s.doc.keys.iter().map(|k| k.frame).collect::<Vec<_>>();
    assert_eq!(frames(h.state()), [0, 40]);
    assert!(Arc::ptr_eq(&h.state().doc.result.as_ref().unwrap().motion, &ra), "A's result is back");
    // Saved and reopened: both clips' keys and results.
    let project = dir.path().join("two.nemf.json");
    nemf::app::document::save(&h.state().doc, &project).unwrap();
    drop(h);
    let home = tempfile::tempdir().unwrap();
    let mut h2 = harness(home.path(), Some(project), None, false);
    wait_for(&mut h2, "the project", |s| s.doc.clips.len() == 2 && !s.busy() || s.error.is_some());
    assert!(h2.state().error.is_none(), "{:?}", h2.state().error);
    assert_eq!(frames(h2.state()), [0, 40]);
    h2.state_mut().apply(AppAction::Timeline(TimelineAction::ActivateClip(1)));
    h2.step();
    assert_eq!(frames(h2.state()), [10, 50, 80]);
    let back = &h2.state().doc.result.as_ref().expect("B's result").motion;
    assert_eq!(back.frames(), rb.frames());
}

#[test]
fn a_result_longer_than_its_clip_plays_and_scrubs_to_its_end() {
    let dir = tempfile::tempdir().unwrap();
    let (a, _) = model_clips(dir.path());
    let mut h = harness(dir.path(), Some(a), None, false);
    wait_for(&mut h, "the clip", |s| s.doc.active_clip().is_some() && !s.busy());
    h.state_mut().timeline.playing = false;
    assert_eq!(h.state().timeline_frames(), 90);
    // An 8 s sample on a 3 s clip.
    h.get_by_label("Sample a motion").click();
    h.run();
    wait_for(&mut h, "the sample", |s| s.doc.result.as_ref().is_some_and(|r| r.kind == "sample") && !s.busy());
    let m = h.state().doc.result.clone().unwrap().motion;
    assert!(m.frames() > 200, "{}", m.frames());
    assert_eq!(h.state().timeline_frames(), m.frames());
    h.state_mut().timeline.playing = false;
    h.key_press(egui::Key::End);
    h.step();
    assert_eq!(h.state().timeline.frame, m.frames() - 1, "the playhead reaches the result's last frame");
}

#[test]
fn every_finished_solve_is_a_take_of_its_clip_and_takes_can_be_picked_and_undone() {
    let dir = tempfile::tempdir().unwrap();
    let (a, _) = model_clips(dir.path());
    let mut h = harness(dir.path(), Some(a), None, false);
    wait_for(&mut h, "the clip", |s| s.doc.active_clip().is_some() && !s.busy());
    let first = key_and_solve(&mut h, &[0, 40], "the first in-between");
    assert_eq!(h.state().doc.takes.len(), 1);
    h.state_mut().apply(nemf::app::studio::AppAction::SolveNow);
    wait_for(&mut h, "the second in-between", |s| !s.busy() && s.doc.takes.len() == 2);
    // Back to the first take from the list, then undo.
    h.state_mut().apply_latent(nemf::app::latent::LatentAction::PickTake(0));
    assert!(Arc::ptr_eq(&h.state().doc.result.as_ref().unwrap().motion, &first));
    h.state_mut().undo();
    assert!(!Arc::ptr_eq(&h.state().doc.result.as_ref().unwrap().motion, &first), "undo gives the later take back");
}

#[test]
fn a_posed_key_leaves_the_clip_as_its_file_has_it() {
    use nemf::app::studio::AppAction;
    let dir = tempfile::tempdir().unwrap();
    let (a, _) = model_clips(dir.path());
    let file = nemf::motion::bvh::load(&a).unwrap();
    let mut h = harness(dir.path(), Some(a), None, false);
    wait_for(&mut h, "the clip", |s| s.doc.active_clip().is_some() && !s.busy());
    h.state_mut().timeline.playing = false;
    // Copy frame 60's pose, paste it onto frame 30 (a key there).
    seek(&mut h, 60);
    h.state_mut().apply(AppAction::CopyPose);
    seek(&mut h, 30);
    h.state_mut().apply(AppAction::PastePose);
    h.step();
    let doc = &h.state().doc;
    assert_eq!(doc.keys.iter().map(|k| k.frame).collect::<Vec<_>>(), [30]);
    let clip = &doc.clips[0];
    assert!(max_diff(&pose(&clip.motion, 30), &pose(&file, 30)) > 1.0, "the key shows the pasted pose");
    assert!(max_diff(&pose(&clip.original, 30), &pose(&file, 30)) < 1e-3, "the clip itself is as its file has it");
    // Saved and opened again: the embedded clip is the file's, the pose is the key's.
    let project = dir.path().join("posed.nemf.json");
    nemf::app::document::save(doc, &project).unwrap();
    let text = std::fs::read_to_string(&project).unwrap();
    assert!(text.contains(&serde_json::to_string(&nemf::motion::bvh::write(&file, None)).unwrap()), "the saved clip is the file's BVH");
    let back = nemf::app::document::load(&project).unwrap();
    assert!(max_diff(&pose(&back.clips[0].motion, 30), &pose(&clip.motion, 30)) < 1e-3);
}

#[test]
fn new_and_opening_a_project_over_unsaved_edits_ask_first() {
    let dir = tempfile::tempdir().unwrap();
    let mut h = keyed_at_5(dir.path());
    let project = dir.path().join("p.nemf.json");
    h.state_mut().save_project(&project);
    seek(&mut h, 9);
    h.key_press(egui::Key::I);
    h.step();
    assert!(h.state().dirty());
    // File → New over unsaved work: Cancel keeps everything.
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::N);
    h.step();
    assert_eq!(h.state().replace_pending(), Some(&nemf::app::studio::Replace::New));
    let _ = h.get_by_label_contains("before starting a new project");
    h.get_by_label("Cancel").click();
    h.step();
    assert!(h.state().replace_pending().is_none());
    assert_eq!(h.state().doc.keys.len(), 2, "Cancel changes nothing");
    // Opening a project over it asks too; Discard opens it (its one key).
    h.state_mut().open_path(&project);
    h.step();
    let _ = h.get_by_label_contains("before opening p.nemf.json");
    assert_eq!(h.state().doc.keys.len(), 2, "nothing replaced while asking");
    h.get_by_label("Discard").click();
    h.step();
    assert_eq!(h.state().doc.keys.len(), 1);
    assert!(!h.state().dirty());
    // Save from the question saves to the project, then goes ahead.
    seek(&mut h, 12);
    h.key_press(egui::Key::I);
    h.step();
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::N);
    h.step();
    h.get_by_label("Save").click();
    h.step();
    assert!(h.state().doc.clips.is_empty(), "saved to its project, then new");
    assert_eq!(nemf::app::project::load(&project).unwrap().keys.len(), 2);
    // New with nothing unsaved: no question; undo brings the document back.
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::Z);
    h.step();
    assert_eq!(h.state().doc.keys.len(), 2, "undo brings the document back");
    h.state_mut().save_project(&project);
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::N);
    h.step();
    assert!(h.state().replace_pending().is_none());
    assert!(h.state().doc.clips.is_empty() && h.state().doc.keys.is_empty());
}

/// A model clip with a ring finger three joints long below the right hand
/// (each bone 3 cm), as dense rigs have.
fn clip_with_fingers(dir: &Path) -> (PathBuf, usize, usize) {
    let (a, _) = model_clips(dir);
    let m = nemf::io::load_motion(&a, None).unwrap();
    let hand = m.skeleton.joints.iter().position(|j| j.name == "Hand_R").expect("Hand_R");
    // Finger bones of 3 cm on a 170 cm body, in the clip's units.
    let cm = nemf::render::figure::character_height(&m) / 170.0;
    let mut m = nemf::rig::synth::add_leaf(&m, hand, glam::Vec3::new(-3.0, -1.0, 0.0) * cm, "RightHandRing1", &|_| glam::Quat::IDENTITY);
    for k in 2..=3 {
        let parent = m.joints() - 1;
        m = nemf::rig::synth::add_leaf(&m, parent, glam::Vec3::new(-3.0, 0.0, 0.0) * cm, &format!("RightHandRing{k}"), &|_| glam::Quat::IDENTITY);
    }
    let path = dir.join("fingers.bvh");
    nemf::motion::bvh::save(&m, &path, None).unwrap();
    // The file lists the joints depth first: find them by name there.
    let back = nemf::io::load_motion(&path, None).unwrap();
    (path, back.skeleton.find("Hand_R").unwrap(), back.skeleton.find("RightHandRing3").unwrap())
}

/// A left-button drag from `from` to `to` in four moves, as a hand would.
fn drag_from_to(h: &mut Harness<'static, StudioApp>, from: egui::Pos2, to: egui::Pos2) {
    h.hover_at(from);
    h.step();
    h.drag_at(from);
    h.step();
    for k in 1..=4 {
        h.hover_at(from + (to - from) * (k as f32 / 4.0));
        h.step();
    }
    h.drop_at(to);
    h.step();
}

/// A left click at `pos` in the window: moved there, pressed, released.
fn click_at(h: &mut Harness<'static, StudioApp>, pos: egui::Pos2) {
    h.hover_at(pos);
    h.step();
    let button = |pressed| egui::Event::PointerButton { pos, button: egui::PointerButton::Primary, pressed, modifiers: egui::Modifiers::NONE };
    h.input_mut().events.push(button(true));
    h.step();
    h.input_mut().events.push(button(false));
}

#[test]
fn a_click_by_the_hand_picks_the_hand_unless_zoomed_in_on_the_fingers() {
    let dir = tempfile::tempdir().unwrap();
    let (path, hand, tip) = clip_with_fingers(dir.path());
    let mut h = harness(dir.path(), Some(path), None, false);
    h.state_mut().timeline.playing = false;
    h.state_mut().viewport.follow = false;
    seek(&mut h, 30);
    h.step();
    let at = joint_on_screen(&h, tip);
    click_at(&mut h, at);
    h.step();
    assert_eq!(h.state().selected, Some(hand), "a click on the fingertip at body zoom picks the hand");
    // Zoomed in on the hand, the fingers are told apart and picked themselves.
    let (p, finger) = {
        let (m, f) = h.state().drawn_pose().unwrap();
        let w = m.fk();
        (w.frame_positions(f)[tip], (w.frame_positions(f)[tip] - w.frame_positions(f)[hand]).length())
    };
    // From the standard view that sees the finger longest (not end on).
    let mut best = (0.0, egui::Key::Num1);
    for key in [egui::Key::Num1, egui::Key::Num3, egui::Key::Num7, egui::Key::Num1] {
        let last = key == egui::Key::Num1 && best.0 > 0.0;
        let key = if last { best.1 } else { key };
        h.key_press(key);
        h.step();
        h.state_mut().viewport.frame_point(p, finger);
        h.step();
        h.step();
        let apart = joint_on_screen(&h, tip).distance(joint_on_screen(&h, hand));
        if last {
            break;
        }
        if apart > best.0 {
            best = (apart, key);
        }
    }
    let at = joint_on_screen(&h, tip);
    let apart = at.distance(joint_on_screen(&h, hand));
    click_at(&mut h, at);
    h.step();
    assert_eq!(h.state().selected, Some(tip), "zoomed in, the fingertip itself ({apart} px from the hand, finger {finger})");
}

#[test]
fn a_drag_that_ends_where_it_began_adds_no_undo_step_and_no_solve() {
    let dir = tempfile::tempdir().unwrap();
    let mut h = still_at_30(dir.path());
    let hand = h.state().doc.active_clip().unwrap().motion.skeleton.joints.iter().position(|j| j.name == "Hand_R").unwrap();
    let at = joint_on_screen(&h, hand);
    h.state_mut().selected = Some(hand);
    h.key_press(egui::Key::R);
    h.step();
    let (doc, recorded) = (h.state().doc.clone(), h.state().edits_recorded());
    // Round the joint with the rotate tool and come back to the start angle,
    // starting where no joint is (a press on one would grab it instead).
    let joints: Vec<egui::Pos2> = (0..h.state().doc.active_clip().unwrap().motion.joints()).map(|j| joint_on_screen(&h, j)).collect();
    let turn = (0..8)
        .map(|k| egui::emath::Rot2::from_angle(k as f32 * std::f32::consts::FRAC_PI_4))
        .find(|r| joints.iter().all(|p| p.distance(at + *r * egui::vec2(60.0, 0.0)) > 24.0))
        .expect("a free place beside the hand");
    let start = at + turn * egui::vec2(60.0, 0.0);
    h.hover_at(start);
    h.step();
    h.drag_at(start);
    h.step();
    for p in [egui::vec2(50.0, 30.0), egui::vec2(30.0, 50.0), egui::vec2(50.0, 30.0), egui::vec2(60.0, 0.0)] {
        h.hover_at(at + turn * p);
        h.step();
    }
    assert!(h.state().doc != doc, "the drag turned the hand on its way");
    h.drop_at(start);
    h.step();
    assert_eq!(h.state().edits_recorded(), recorded, "no undo step");
    assert!(!h.state().busy(), "no solve started");
    assert_eq!(h.state().doc.keys, doc.keys, "no key inserted");
    let (now, before) = (h.state().doc.active_clip().unwrap().motion.clone(), doc.active_clip().unwrap().motion.clone());
    assert!(max_diff(&pose(&now, 30), &pose(&before, 30)) < 1e-3);
}

#[test]
fn the_camera_stays_above_the_floor_and_views_frame_the_motion() {
    let dir = tempfile::tempdir().unwrap();
    let (a, _) = model_clips(dir.path());
    let mut h = harness(dir.path(), Some(a), None, false);
    h.state_mut().timeline.playing = false;
    h.step();
    // Orbit downwards with the middle button, far past the horizon.
    let c = h.state().viewport.screen_of(h.state().viewport.camera.target).unwrap();
    h.input_mut().events.push(egui::Event::PointerMoved(c));
    h.input_mut().events.push(egui::Event::PointerButton { pos: c, button: egui::PointerButton::Middle, pressed: true, modifiers: egui::Modifiers::NONE });
    h.step();
    for k in 1..=12 {
        h.input_mut().events.push(egui::Event::PointerMoved(c + egui::vec2(0.0, -40.0 * k as f32)));
        h.step();
    }
    h.input_mut().events.push(egui::Event::PointerButton { pos: c, button: egui::PointerButton::Middle, pressed: false, modifiers: egui::Modifiers::NONE });
    h.step();
    let cam = h.state().viewport.camera;
    assert!(cam.pitch < 0.2, "the orbit went down (pitch {})", cam.pitch);
    assert!(cam.eye().y > 0.0, "the eye is under the floor at {}", cam.eye());
    // 1 / 3 / 7: front, side, top; each frames the whole motion.
    h.key_press(egui::Key::Num7);
    h.step();
    let top = h.state().viewport.camera;
    assert!(top.eye().y > top.target.y + 0.9 * top.distance, "7 looks from above");
    h.key_press(egui::Key::Num3);
    h.step();
    let side = h.state().viewport.camera;
    assert!(side.eye().x > side.target.x + 0.9 * side.distance, "3 looks from the side (+X)");
    h.key_press(egui::Key::Num1);
    h.step();
    h.step();
    let m = h.state().doc.active_clip().unwrap().motion.clone();
    let w = m.fk();
    for f in [0, m.frames() / 2, m.frames() - 1] {
        for &p in w.frame_positions(f) {
            let s = h.state().viewport.screen_of(p).expect("in front of the camera");
            assert!(s.x > 0.0 && s.x < 1280.0 && s.y > 0.0 && s.y < 800.0, "frame {f}: a joint off screen at {s:?}");
        }
    }
}

#[test]
fn the_studio_file_dialog_is_modal_filtered_typed_into_and_enter_opens_folders() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = model_clips(dir.path());
    let data = dir.path().join("data");
    std::fs::create_dir(&data).unwrap();
    std::fs::copy(&b, data.join("walk_b.bvh")).unwrap();
    std::fs::write(data.join("walk_b.json"), r#"{"content": 2, "style": 4}"#).unwrap();
    let opts = StudioOptions { home: dir.path().to_path_buf(), file: Some(a), native_dialogs: false, ..StudioOptions::default() };
    let mut h = harness_with(opts);
    h.state_mut().timeline.playing = false;
    seek(&mut h, 20);
    h.key_press(egui::Key::I);
    h.step();
    assert_eq!(h.state().doc.keys.len(), 1);
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::O);
    h.step();
    h.step();
    assert!(h.state().modal_open(), "the dialog is open");
    // The field has the keyboard: typed letters go into it, and editor keys do nothing behind it.
    h.state_mut().timeline.selected = [20].into();
    h.key_press(egui::Key::X);
    h.key_press(egui::Key::Delete);
    h.step();
    assert_eq!(h.state().doc.keys.len(), 1, "a key was deleted behind the dialog");
    // Enter on a folder lists it (no "unsupported file type").
    h.get_by_label("Path").focus();
    h.step();
    // A path that is not there: said in the dialog, which stays.
    h.get_by_label("Path").set_text_value_accesskit(&format!("{}", dir.path().join("nowhere").display()));
    h.step();
    h.key_press(egui::Key::Enter);
    h.step();
    assert!(h.state().modal_open() && h.query_by_label_contains("no file or folder").is_some(), "{:?}", h.state().error);
    h.get_by_label("Path").set_text_value_accesskit(&format!("{}", data.display()));
    h.step();
    h.key_press(egui::Key::Enter);
    h.step();
    h.step();
    assert!(h.state().error.is_none(), "{:?}", h.state().error);
    assert!(h.query_by_label("walk_b.bvh").is_some(), "the folder is listed; the field has {:?}", h.get_by_label("Path").value());
    assert!(h.query_by_label("walk_b.json").is_none(), "a label sidecar is not a project");
    // Type-ahead: one file matches "walk", Enter opens it.
    h.get_by_label("Path").focus();
    h.step();
    h.get_by_label("Path").type_text("walk");
    h.step();
    h.key_press(egui::Key::Enter);
    h.step();
    wait_for(&mut h, "the clip opened", |s| s.doc.clips.len() == 2);
    assert!(!h.state().modal_open(), "the dialog closed");
    // Escape cancels a dialog; a save starts in a folder that can be written to.
    h.state_mut().apply(nemf::app::studio::AppAction::Export(nemf::io::ExportFormat::Bvh));
    h.step();
    h.step();
    assert!(h.state().modal_open());
    h.key_press(egui::Key::Escape);
    h.step();
    assert!(!h.state().modal_open(), "Escape closed it");
}

#[test]
fn clip_lanes_show_whole_names_and_clips_can_be_renamed_and_removed() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = model_clips(dir.path());
    let long_a = dir.path().join("dataset-1_walk_happy_003.bvh");
    let long_b = dir.path().join("dataset-1_walk_tired_017.bvh");
    std::fs::copy(&a, &long_a).unwrap();
    std::fs::copy(&b, &long_b).unwrap();
    let mut h = harness(dir.path(), Some(long_a), None, false);
    h.state_mut().timeline.playing = false;
    h.step();
    drop_file(&mut h, &long_b);
    wait_for(&mut h, "the second clip", |s| s.doc.clips.len() == 2);
    h.step();
    let names: Vec<String> = h.state().doc.clips.iter().map(|c| c.name.clone()).collect();
    for n in &names {
        assert!(h.query_by_label(&format!("clip {n}")).is_some(), "a lane for {n}");
    }
    // Hovering a lane tells its whole name.
    use nemf::app::studio::AppAction::Timeline as T;
    use nemf::app::timeline::TimelineAction as TA;
    h.state_mut().apply(T(TA::RenameClip(1, names[0].clone())));
    h.step();
    assert!(h.state().error.as_deref().is_some_and(|e| e.contains("another clip")), "{:?}", h.state().error);
    h.state_mut().apply(nemf::app::studio::AppAction::DismissError);
    h.state_mut().apply(T(TA::RenameClip(1, "tired walk".into())));
    h.step();
    assert_eq!(h.state().doc.clips[1].name, "tired walk");
    assert!(h.query_by_label("clip tired walk").is_some());
    h.state_mut().apply(T(TA::RemoveClip(0)));
    h.step();
    assert_eq!(h.state().doc.clips.iter().map(|c| c.name.as_str()).collect::<Vec<_>>(), ["tired walk"]);
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::Z);
    h.step();
    assert_eq!(h.state().doc.clips.len(), 2, "undo brings the clip back");
}

#[test]
fn a_key_selection_is_scaled_in_time_by_its_edge_and_solved_at_the_new_timing() {
    let dir = tempfile::tempdir().unwrap();
    let (a, _) = model_clips(dir.path());
    let mut h = harness(dir.path(), Some(a), None, false);
    key_and_solve(&mut h, &[0, 20, 40], "the in-between of three keys");
    let posed_before = h.state().doc.active_clip().unwrap().motion.frame_rotations(40).to_vec();
    // Select the keys at 20 and 40 (Shift+click), then drag the selection's end handle right.
    h.get_by_label("key 20").click();
    h.step();
    h.get_by_label("key 40").click_modifiers(egui::Modifiers::SHIFT);
    h.step();
    assert_eq!(h.state().timeline.selected.iter().copied().collect::<Vec<_>>(), [20, 40]);
    let handle = h.get_by_label("scale selection end").rect().center();
    let key20 = h.get_by_label("key 20").rect().center();
    let key40 = h.get_by_label("key 40").rect().center();
    let per_frame = (key40.x - key20.x) / 20.0;
    let target = handle + egui::vec2(per_frame * 20.0, 0.0);
    drag_from_to(&mut h, handle, target);
    let frames: Vec<usize> = h.state().doc.keys.iter().map(|k| k.frame).collect();
    assert_eq!(frames.len(), 3);
    assert_eq!(frames[0], 0, "keys outside the selection stay");
    assert_eq!(frames[1], 20, "the selection's other edge stays");
    assert!((58..=62).contains(&frames[2]), "the end moved about 20 frames: {frames:?}");
    assert_eq!(h.state().doc.active_clip().unwrap().motion.frame_rotations(frames[2]), posed_before.as_slice(), "the key's pose went with it");
    assert!(h.state().busy() || h.state().doc.result.as_ref().is_some_and(|r| r.motion.frames() > frames[2]), "solved at the new timing");
    wait_for(&mut h, "the solve at the new timing", |s| !s.busy());
    // One undo step puts the timing back.
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::Z);
    h.step();
    assert_eq!(h.state().doc.keys.iter().map(|k| k.frame).collect::<Vec<_>>(), [0, 20, 40]);
    // A play range over the selected keys: playback stays inside it.
    h.state_mut().timeline.selected = [20, 40].into();
    h.step();
    h.get_by_label("Play range: selected keys").click();
    h.step();
    assert_eq!(h.state().doc.settings.play_range, Some([20, 40]));
    h.state_mut().timeline.playing = true;
    for _ in 0..40 {
        h.step();
        std::thread::sleep(Duration::from_millis(15));
        let f = h.state().timeline.frame;
        assert!((20..=40).contains(&f), "playback left the range at frame {f}");
    }
    h.state_mut().timeline.playing = false;
    h.get_by_label_contains("Clear play range").click();
    h.step();
    assert_eq!(h.state().doc.settings.play_range, None);
}

#[test]
fn body_part_lanes_show_partial_keys_and_shift_i_keys_the_selected_part() {
    let dir = tempfile::tempdir().unwrap();
    let (a, _) = model_clips(dir.path());
    let mut h = harness(dir.path(), Some(a), None, false);
    key_and_solve(&mut h, &[0, 40], "the in-between of two keys");
    let skel = h.state().doc.active_clip().unwrap().motion.skeleton.clone();
    let hand = skel.joints.iter().position(|j| j.name == "Hand_R").unwrap();
    // Shift+I with nothing selected says what to do and keys nothing.
    h.state_mut().selected = None;
    seek(&mut h, 20);
    h.key_press_modifiers(egui::Modifiers::SHIFT, egui::Key::I);
    h.step();
    assert_eq!(h.state().doc.keys.len(), 2);
    assert!(h.state().notice.as_deref().is_some_and(|n| n.contains("select a joint")), "{:?}", h.state().notice);
    h.state_mut().selected = Some(hand);
    h.key_press_modifiers(egui::Modifiers::SHIFT, egui::Key::I);
    h.step();
    let k = h.state().doc.keys.iter().find(|k| k.frame == 20).expect("a key at 20").clone();
    let joints = k.joints.expect("a partial key");
    let names: Vec<&str> = joints.iter().map(|&j| skel.joints[j].name.as_str()).collect();
    assert_eq!(names, ["Shoulder_R", "UpperArm_R", "LowerArm_R", "Hand_R"], "the right arm only");
    assert!(!k.root, "an arm key leaves the root to the prior");
    // The lanes: open the body parts, then the right arm's joints.
    h.get_by_label("body part lanes").click();
    h.step();
    h.step();
    for p in ["Root", "Spine / head", "Left arm", "Right arm", "Left leg", "Right leg"] {
        assert!(h.query_by_label(&format!("lane {p}")).is_some(), "a lane for {p}");
    }
    h.get_by_label("lane Right arm").click();
    h.step();
    h.step();
    assert!(h.query_by_label("lane Hand_R").is_some(), "the arm's joints are listed");
    wait_for(&mut h, "the solve with the arm key", |s| !s.busy());
    let r = h.state().doc.result.clone().unwrap().motion;
    let clip = h.state().doc.active_clip().unwrap().motion.clone();
    // The keyed arm is held: its rotations at the key are the clip's.
    let (rc, rr) = (clip.frame_rotations(20), r.frame_rotations(20));
    for &j in &joints {
        assert!(rc[j].angle_between(rr[j]).to_degrees() < 0.1, "{} off by {}°", skel.joints[j].name, rc[j].angle_between(rr[j]).to_degrees());
    }
}

/// The user's contacts and pins of the active clip as the solver's constraints.
fn holds_fit(h: &Harness<'static, StudioApp>, r: &Motion) -> nemf::edit::constraints::Fit {
    let d = &h.state().doc;
    let clip = d.active_clip().unwrap();
    d.holds.constraints(&d.keys).fit(r, clip.motion.fps)
}

#[test]
fn contact_lanes_show_the_detected_contacts_which_are_resized_split_and_deleted_and_held() {
    let dir = tempfile::tempdir().unwrap();
    let (a, _) = model_clips(dir.path());
    let mut h = harness(dir.path(), Some(a), None, false);
    let r = key_and_solve(&mut h, &[0, 80], "the in-between of two keys");
    h.get_by_label("contact lanes").click();
    h.step();
    h.step();
    for l in ["Left foot", "Right foot", "Left hand", "Right hand"] {
        assert!(h.query_by_label(&format!("contacts {l}")).is_some(), "a contact lane for the {l}");
    }
    let clip = h.state().doc.active_clip().unwrap().motion.clone();
    let detected = nemf::app::holds::detected(&clip, &r);
    assert!(h.state().doc.holds.contacts.is_none(), "the detected contacts until the user edits them");
    let joint_label = |j: usize| if clip.skeleton.joints[j].name.ends_with("_L") { "Left foot" } else { "Right foot" };
    let longest = detected.iter().max_by_key(|c| c.to - c.from).expect("the solved walk stands on a foot somewhere").clone();
    assert!(longest.to - longest.from >= 6, "a stance of some length: {detected:?}");
    let name = format!("contact {} {}–{}", joint_label(longest.joint), longest.from, longest.to);
    assert!(h.query_by_label(&name).is_some(), "the lane shows {name}");
    // Drag its end half-way back: the contacts become the user's, the stance shorter.
    let end = h.get_by_label(&format!("{name} end")).rect().center();
    let start = h.get_by_label(&format!("{name} start")).rect().center();
    let target = egui::pos2((start.x + end.x) / 2.0, end.y);
    drag_from_to(&mut h, end, target);
    let mine = h.state().doc.holds.contacts.clone().expect("the user's contacts now");
    let edited = mine.iter().find(|c| c.joint == longest.joint && c.from == longest.from).expect("the dragged contact").clone();
    let mid = (longest.from + longest.to) / 2;
    assert!(edited.to + 2 >= mid && edited.to <= mid + 2 && edited.to < longest.to, "its end went to about frame {mid}: {edited:?}");
    assert_eq!(mine.len(), detected.len(), "the others are kept as they were found");
    wait_for(&mut h, "the solve holding the contacts", |s| !s.busy());
    let held = h.state().doc.result.clone().unwrap().motion;
    let cm = nemf::motion::units::units_to_cm(&clip);
    let drift = holds_fit(&h, &held).contact_drift * cm;
    assert!(drift <= 1.0, "every foot stays within 1 cm over its contacts: {drift} cm");
    // Split it at the playhead, then delete the second half, from its menu.
    let at = edited.from + (edited.to - edited.from) / 2 + 1;
    seek(&mut h, at);
    let name = format!("contact {} {}–{}", joint_label(edited.joint), edited.from, edited.to);
    h.get_by_label(&name).click_secondary();
    h.step();
    h.step();
    h.get_by_label(&format!("Split at frame {at}")).click();
    h.step();
    h.step();
    let split = h.state().doc.holds.contacts.clone().unwrap();
    assert!(split.contains(&nemf::app::holds::Span { joint: edited.joint, from: edited.from, to: at - 1 }), "{split:?}");
    let second = format!("contact {} {}–{}", joint_label(edited.joint), at, edited.to);
    h.get_by_label(&second).click_secondary();
    h.step();
    h.step();
    h.get_by_label("Delete contact").click();
    h.step();
    h.step();
    assert_eq!(h.state().doc.holds.contacts.as_ref().unwrap().len(), mine.len(), "split in two, one deleted");
    // Undo steps back through the delete; a contact's menu goes back to the detected ones.
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::Z);
    h.step();
    assert_eq!(h.state().doc.holds.contacts.as_ref().unwrap().len(), mine.len() + 1);
    h.get_by_label(&format!("contact {} {}–{}", joint_label(edited.joint), at, edited.to)).click_secondary();
    h.step();
    h.step();
    h.get_by_label("Use the detected contacts").click();
    h.step();
    h.step();
    assert!(h.state().doc.holds.contacts.is_none());
    // Adding one where the foot has none: from the lane's menu.
    h.state_mut().apply(nemf::app::studio::AppAction::Timeline(nemf::app::timeline::TimelineAction::SetContacts(Some(vec![nemf::app::holds::Span {
        joint: 1,
        from: 0,
        to: 4,
    }]))));
    h.step();
    assert!(h.state().error.as_deref().is_some_and(|e| e.contains("does not end a two-bone limb")), "a contact on the spine is refused: {:?}", h.state().error);
    assert!(h.state().doc.holds.contacts.is_none(), "and changes nothing");
}

#[test]
fn pin_here_holds_the_selected_hand_where_it_is_and_the_pin_is_removed_from_its_lane() {
    let dir = tempfile::tempdir().unwrap();
    let (a, _) = model_clips(dir.path());
    let mut h = harness(dir.path(), Some(a), None, false);
    key_and_solve(&mut h, &[0, 80], "the in-between of two keys");
    let skel = h.state().doc.active_clip().unwrap().motion.skeleton.clone();
    let hand = skel.find("Hand_R").unwrap();
    // Nothing selected: P says what to do.
    h.state_mut().selected = None;
    h.state_mut().timeline.selected.clear();
    seek(&mut h, 40);
    h.key_press(egui::Key::P);
    h.step();
    assert!(h.state().doc.holds.pins.is_empty());
    assert!(h.state().notice.as_deref().is_some_and(|n| n.contains("select a hand or a foot")), "{:?}", h.state().notice);
    // The hand selected, no keys selected: pinned over 10 frames either side.
    h.state_mut().selected = Some(hand);
    let before = h.state().doc.result.clone().unwrap().motion;
    let there = before.fk().frame_positions(40)[hand];
    h.key_press(egui::Key::P);
    h.step();
    let pins = h.state().doc.holds.pins.clone();
    assert_eq!(pins.len(), 1);
    assert_eq!((pins[0].span.joint, pins[0].span.from, pins[0].span.to), (hand, 30, 50));
    assert!((glam::Vec3::from(pins[0].position) - there).length() < 1e-3, "where the hand is at the playhead");
    assert!(h.query_by_label("pin Hand_R 30–50").is_some(), "the pins lane shows it");
    wait_for(&mut h, "the solve with the pin", |s| !s.busy());
    let r = h.state().doc.result.clone().unwrap().motion;
    let cm = nemf::motion::units::units_to_cm(&r);
    let err = holds_fit(&h, &r).pin_err * cm;
    assert!(err <= 0.5, "the hand is within 0.5 cm of the pin on every pinned frame: {err} cm");
    let moved = (30..=50).map(|f| (before.fk().frame_positions(f)[hand] - there).length() * cm).fold(0.0, f32::max);
    assert!(moved > 1.0, "unpinned, the hand moves ({moved} cm) over those frames: the pin is what holds it");
    // Keys stay exact.
    let k = h.state().doc.active_clip().unwrap().motion.clone();
    assert!(max_diff(&pose(&k, 80), &pose(&r, 80)) * cm < 0.5);
    h.get_by_label("pin Hand_R 30–50").click_secondary();
    h.step();
    h.step();
    h.get_by_label("Remove pin").click();
    h.step();
    h.step();
    assert!(h.state().doc.holds.pins.is_empty());
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::Z);
    h.step();
    assert_eq!(h.state().doc.holds.pins.len(), 1, "undo brings the pin back");
}
