//! Constraints beyond whole-pose keys (`nemf inbetween --constraints`):
//! partial keys, pins and contacts are held, keys stay exact, the limb
//! enters a pin without a jump, and a constraint the clip cannot have is a
//! one-line error naming the field.

mod common;

use std::path::Path;
use std::process::Command;

use nemf::edit::constraints::Constraints;
use nemf::motion::Motion;

/// A walk on the prior's skeleton (hands, feet and toes as a real rig has them).
fn walk(frames: usize, seed: u64) -> Motion {
    let prior = nemf::model::prior::Prior::load_default().unwrap();
    common::carried(&prior, frames, seed, 110.0)
}

fn nemf(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_nemf")).args(args).output().unwrap()
}

/// The angle between two rotations (radians; 0 for the same one).
fn angle(a: glam::Quat, b: glam::Quat) -> f32 {
    // From the relative rotation's vector part: acos of a dot near 1 loses
    // the small angles to rounding.
    2.0 * (a.conjugate() * b).xyz().length().min(1.0).asin()
}

/// The fastest an effector moves between frames `a..b` (cm a frame).
fn peak_speed(m: &Motion, j: usize, a: usize, b: usize) -> f32 {
    let w = m.fk();
    (a..b).map(|f| (w.frame_positions(f + 1)[j] - w.frame_positions(f)[j]).length()).fold(0.0, f32::max)
}

#[test]
fn pins_and_contacts_are_held_and_the_limb_eases_into_them() {
    let mut m = walk(90, 3);
    let w = m.fk();
    let hand = m.skeleton.find("Hand_R").unwrap();
    // 25 cm above where the hand is over frames 40..=59.
    let path: Vec<[f32; 3]> = (40..60).map(|f| (w.frame_positions(f)[hand] + glam::Vec3::Y * 25.0).to_array()).collect();
    let text = serde_json::json!({
        "keys": [{"frame": 0}, {"frame": 89}],
        "pins": [{"joint": "Hand_R", "from": 40, "to": 59, "path": path}],
        "contacts": [{"joint": "Foot_L", "from": 10, "to": 25}],
    })
    .to_string();
    let c = Constraints::parse(&text, "c.json", &m).unwrap();
    let own = peak_speed(&m, hand, 0, 89);
    let before = m.clone();
    c.hold(&mut m, 30.0);
    let fit = c.fit(&m, 30.0);
    assert!(fit.pin_err < 0.5, "pinned hand {} cm off", fit.pin_err);
    assert!(fit.contact_drift < 1.0, "planted foot drifts {} cm", fit.contact_drift);
    let peak = peak_speed(&m, hand, 20, 80);
    assert!(peak <= (1.5 * own).max(4.0), "the hand jumps at {peak} cm a frame (its own fastest: {own})");
    // The keys are as they were, and so is every joint no constraint holds.
    let nj = m.joints();
    for k in [0, 89] {
        for j in 0..nj {
            assert!(angle(m.rotations[k * nj + j], before.rotations[k * nj + j]) < 1e-4, "key {k}, joint {j}");
        }
    }
    let head = m.skeleton.find("Head").unwrap();
    for f in 0..m.frames() {
        assert!(angle(m.rotations[f * nj + head], before.rotations[f * nj + head]) < 1e-6);
    }
}

#[test]
fn a_pin_next_to_a_key_leaves_the_key_exact() {
    let mut m = walk(60, 5);
    let w = m.fk();
    let hand = m.skeleton.find("Hand_L").unwrap();
    let p = (w.frame_positions(30)[hand] + glam::Vec3::new(0.0, 20.0, 0.0)).to_array();
    let text = serde_json::json!({"keys": [{"frame": 0}, {"frame": 35, "joints": ["Hand_L"]}, {"frame": 59}],
        "pins": [{"joint": "Hand_L", "from": 25, "to": 33, "position": p}]})
    .to_string();
    let c = Constraints::parse(&text, "c.json", &m).unwrap();
    assert_eq!(c.keys[1].joints, Some(vec![hand]));
    assert!(!c.keys[1].root, "a partial key leaves the root to the prior");
    let before = m.clone();
    c.hold(&mut m, 30.0);
    let nj = m.joints();
    let up = m.skeleton.joints[hand].parent.unwrap();
    for j in [hand, up] {
        assert!(angle(m.rotations[35 * nj + j], before.rotations[35 * nj + j]) < 1e-5, "the key at 35 moved joint {j}");
    }
    assert!(c.fit(&m, 30.0).pin_err < 0.5);
}

#[test]
fn constraints_the_clip_cannot_have_are_errors_naming_the_field() {
    let m = walk(40, 1);
    let err = |t: &str| Constraints::parse(t, "c.json", &m).unwrap_err().to_string();
    let e = err(r#"{"pins": [{"joint": "Hand_X", "from": 1, "to": 5, "position": [0, 0, 0]}]}"#);
    assert!(e.starts_with("c.json:0: pins[0].joint: no joint 'Hand_X'"), "{e}");
    let e = err(r#"{"contacts": [{"joint": "Foot_L", "from": 10, "to": 400}]}"#);
    assert!(e.contains("contacts[0].to") && e.contains("frame 400 is outside the clip (0..39)"), "{e}");
    let e = err(r#"{"keys": [{"frame": 3, "joints": ["Nope"]}]}"#);
    assert!(e.contains("keys[0].joints[0]") && e.contains("'Nope'"), "{e}");
    let e = err(r#"{"pins": [{"joint": "Spine", "from": 1, "to": 5, "position": [0, 0, 0]}]}"#);
    assert!(e.contains("does not end a two-bone limb"), "{e}");
    let e = err(r#"{"pins": [{"joint": "Foot_R", "from": 1, "to": 3, "path": [[0, 0, 0]]}]}"#);
    assert!(e.contains("pins[0].path") && e.contains("1 positions for the 3 frames"), "{e}");
    let e = err("{\n  \"pins\": 3\n}");
    assert!(e.starts_with("c.json:2:"), "{e}");
    let e = err(r#"{"pin": []}"#);
    assert!(e.contains("unknown field"), "{e}");
}

#[test]
fn the_cli_solves_with_constraints_and_refuses_bad_ones() {
    let dir = tempfile::tempdir().unwrap();
    let m = walk(61, 9);
    let clip = dir.path().join("walk.bvh");
    nemf::motion::bvh::save(&m, &clip, None).unwrap();
    // The pin 15 cm below where the in-between of the keys alone has the
    // hand (this sample holds its arm up: above is out of reach).
    let keys = serde_json::json!([{"frame": 0}, {"frame": 30, "joints": ["Hand_L"]}, {"frame": 60}]);
    let plain = dir.path().join("keys.json");
    std::fs::write(&plain, serde_json::json!({ "keys": keys }).to_string()).unwrap();
    let out = dir.path().join("out.bvh");
    let o = nemf(&["inbetween", clip.to_str().unwrap(), "--constraints", plain.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let w = nemf::motion::bvh::load(&out).unwrap().fk();
    let hand = m.skeleton.find("Hand_R").unwrap();
    let p = (w.frame_positions(40)[hand] - glam::Vec3::Y * 15.0).to_array();
    let good = dir.path().join("c.json");
    let body = serde_json::json!({"keys": keys,
        "pins": [{"joint": "Hand_R", "from": 38, "to": 44, "position": p}], "contacts": [{"joint": "Foot_R", "from": 5, "to": 12}]});
    std::fs::write(&good, body.to_string()).unwrap();
    let o = nemf(&["inbetween", clip.to_str().unwrap(), "--constraints", good.to_str().unwrap(), "--out", out.to_str().unwrap(), "--json"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let s = &j["solutions"][0];
    assert!(s["pin_err_cm"].as_f64().unwrap() < 0.5, "{s}");
    assert!(s["contact_drift_cm"].as_f64().unwrap() < 1.0, "{s}");
    assert!(s["key_err_deg"].as_f64().unwrap() < 0.1, "{s}");
    let bad = dir.path().join("bad.json");
    std::fs::write(&bad, r#"{"keys": [{"frame": 0}, {"frame": 60}], "contacts": [{"joint": "Foot_Left", "from": 1, "to": 9}]}"#).unwrap();
    let o = nemf(&["inbetween", clip.to_str().unwrap(), "--constraints", bad.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.starts_with("error: ") && e.contains("bad.json:0: contacts[0].joint: no joint 'Foot_Left'") && e.lines().count() == 1, "{e}");
    let o = nemf(&["inbetween", clip.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "no keys at all");
    assert!(Path::new(&out).exists());
}
