//! The pose layer in the document and the project file: posing a key never
//! writes into the clip's original, the project keeps both, deleting a key
//! takes its pose away, baking makes the poses the original.

use nemf::app::document::{self, Document};
use nemf::edit::inbetween::Key;
use nemf::motion::Motion;

mod common;

fn posed(doc: &mut Document, f: usize) {
    doc.insert_key(f);
    let m = doc.active_motion_mut().unwrap();
    let mut rot = m.frame_rotations(f).to_vec();
    rot[7] = glam::Quat::from_rotation_z(1.0) * rot[7];
    let trans = m.frame_translations(f).to_vec();
    m.set_frame(f, &rot, &trans);
}

fn same(a: &Motion, b: &Motion) -> bool {
    common::max_position_error(a, b) < 1e-3
}

#[test]
fn a_posed_key_leaves_the_original_as_it_came_through_a_save() {
    let clip = common::walk(30, 30.0);
    let mut doc = Document::default();
    doc.add_clip("walk".into(), None, clip.clone());
    doc.insert_key(0);
    posed(&mut doc, 12);
    assert!(!same(&doc.clips[0].motion, &clip), "the keyed clip shows the pose");
    assert!(same(&doc.clips[0].original, &clip), "the original is untouched");
    let back = document::from_json(&document::to_json(&doc), "p.json").unwrap();
    assert!(same(&back.clips[0].original, &clip));
    assert!(same(&back.clips[0].motion, &doc.clips[0].motion), "the pose comes back over it");
    // The project embeds the original as it came: the BVH the file had.
    let text = document::to_json(&doc);
    assert!(text.contains(&serde_json::to_string(&nemf::motion::bvh::write(&clip, None)).unwrap()), "original embedded unchanged");
}

#[test]
fn deleting_a_posed_key_takes_its_pose_away_and_baking_keeps_it() {
    let clip = common::walk(30, 30.0);
    let mut doc = Document::default();
    doc.add_clip("walk".into(), None, clip.clone());
    posed(&mut doc, 12);
    doc.keys.retain(|k| k.frame != 12);
    doc.unpose(&[12]);
    assert!(same(&doc.clips[0].motion, &clip));
    posed(&mut doc, 20);
    doc.bake();
    assert!(same(&doc.clips[0].original, &doc.clips[0].motion));
    doc.keys.retain(|k| k.frame != 20);
    doc.unpose(&[20]);
    assert!(!same(&doc.clips[0].motion, &clip), "baked: the pose is the clip's own now");
}

#[test]
fn bad_posed_frames_in_a_project_are_refused_by_field() {
    let clip = common::walk(30, 30.0);
    let mut doc = Document::default();
    doc.add_clip("walk".into(), None, clip);
    posed(&mut doc, 12);
    let text = document::to_json(&doc);
    assert!(text.contains(r#""poses":[{"frame":12"#), "{}", &text[..200.min(text.len())]);
    let e = document::from_json(&text.replace(r#""poses":[{"frame":12"#, r#""poses":[{"frame":99"#), "p.json").unwrap_err().to_string();
    assert!(e.starts_with("p.json:0:") && e.contains("posed frame 99") && e.contains("walk"), "{e}");
    // Files from before the layer (no poses): the clip is its own original.
    let old = text.replace(&text[text.find(r#","poses":"#).unwrap()..text.find(r#"}],"active""#).unwrap()], "");
    let back = document::from_json(&old, "old.json").unwrap();
    assert!(same(&back.clips[0].motion, &back.clips[0].original));
    assert_eq!(back.keys, vec![Key::full(12)]);
}

#[test]
fn each_clip_keeps_its_own_solve_settings() {
    let mut doc = Document::default();
    doc.add_clip("a".into(), None, common::walk(10, 30.0));
    doc.settings.alternatives = 1;
    let b = doc.add_clip("b".into(), None, common::walk(10, 30.0));
    doc.switch_to(b);
    assert_eq!(doc.settings.alternatives, 1, "a new clip starts with the settings in use");
    doc.settings.alternatives = 5;
    doc.settings.foot_cleanup = false;
    let mut back = document::from_json(&document::to_json(&doc), "p.json").unwrap();
    back.switch_to(0);
    assert_eq!((back.settings.alternatives, back.settings.foot_cleanup), (1, true));
    back.switch_to(1);
    assert_eq!((back.settings.alternatives, back.settings.foot_cleanup), (5, false));
    // A clip's settings are checked like the project's.
    back.switch_to(0);
    back.clips[1].shelved.settings.as_mut().unwrap().rate = -3.0;
    let e = document::from_json(&document::to_json(&back), "p.json").unwrap_err().to_string();
    assert!(e.contains("settings of clip 'b'") && e.contains("rate -3"), "{e}");
}

#[test]
fn contacts_and_pins_are_kept_per_clip_through_a_save_and_bad_ones_refused_by_field() {
    use nemf::app::holds::{Holds, PinAt, Span};
    let clip = common::walk(30, 30.0);
    let foot = clip.skeleton.find("Foot_L").unwrap();
    let hand = clip.skeleton.find("Foot_R").unwrap();
    let mut doc = Document::default();
    doc.add_clip("walk".into(), None, clip.clone());
    doc.add_clip("other".into(), None, clip.clone());
    let mine = Holds {
        contacts: Some(vec![Span { joint: foot, from: 3, to: 12 }]),
        pins: vec![PinAt { span: Span { joint: hand, from: 5, to: 9 }, position: [1.0, 90.0, 3.0] }],
    };
    doc.holds = mine.clone();
    // Switching clips shelves them with the clip; a save keeps both clips' own.
    doc.switch_to(1);
    assert!(doc.holds.is_empty(), "the other clip has none");
    let back = document::from_json(&document::to_json(&doc), "p.json").unwrap();
    assert_eq!(back.clips[0].shelved.holds, mine);
    let mut back = back;
    back.switch_to(0);
    assert_eq!(back.holds, mine, "the active clip's come back with it");
    let text = document::to_json(&back);
    assert_eq!(document::from_json(&text, "p.json").unwrap().holds, mine);
    // A pin past the clip's end, a joint it lacks, a spine joint: refused, naming the hold.
    for (from, to, bad, why) in [
        (r#""to":9"#, r#""to":40"#, "pin", "pin 0: frames 5–40"),
        (&format!(r#""joint":{hand}"#), r#""joint":99"#, "pin", "pin 0: joint 99"),
        (&format!(r#""joint":{foot}"#), r#""joint":1"#, "contact", "does not end a two-bone limb"),
    ] {
        let broken = text.replacen(from, to, 1);
        assert_ne!(broken, text, "{bad}: the edit applies");
        let e = document::from_json(&broken, "p.json").unwrap_err().to_string();
        assert!(e.starts_with("p.json:0:") && e.contains(why), "{e}");
    }
}
