//! FBX import (ufbx): skeleton, every take sampled at the file's rate,
//! joint world positions equal to the clip the file was written from,
//! nodes above the skeleton baked in, the animation picked by name or
//! index, and bad files refused with one line naming the file.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use glam::{Quat, Vec3};
use nemf::io::{AnimationPick, load_animation};
use nemf::motion::Motion;

use common::fbx::{Extras, ascii};

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// Largest joint world-position difference over all frames.
fn max_world_diff(a: &Motion, b: &Motion, shift: Vec3, scale: f32) -> f32 {
    let (wa, wb) = (a.fk(), b.fk());
    let mut d = 0f32;
    for f in 0..a.frames() {
        for (x, y) in wa.frame_positions(f).iter().zip(wb.frame_positions(f)) {
            d = d.max((*x - (shift + *y * scale)).length());
        }
    }
    d
}

/// A synthetic walk; `phase` frames in, so two takes differ.
fn walk(phase: usize, frames: usize) -> Motion {
    let m = common::walk(frames + phase, 30.0);
    m.slice(phase, frames + phase)
}

#[test]
fn an_fbx_clip_has_the_joints_frames_and_world_positions_it_was_written_with() {
    let dir = tempfile::tempdir().unwrap();
    let m = walk(3, 40);
    let p = write(dir.path(), "walk.fbx", &ascii(&[("Walk", &m)], Extras::default()));
    let (back, _) = load_animation(&p, None, &AnimationPick::First).unwrap();
    assert_eq!(back.skeleton.names(), m.skeleton.names());
    assert_eq!(back.frames(), m.frames());
    assert!((back.fps - m.fps).abs() < 1e-3, "fps {}", back.fps);
    let d = max_world_diff(&back, &m, Vec3::ZERO, 1.0);
    assert!(d < 1e-2, "joint world positions differ by {d} cm");
    // Through the one entry every command uses, by extension.
    let again = nemf::io::load_motion(&p, None).unwrap();
    assert_eq!(again.frames(), m.frames());
}

#[test]
fn every_take_is_listed_and_picked_by_name_or_index() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (walk(1, 30), walk(2, 45));
    let p = write(dir.path(), "two.fbx", &ascii(&[("Idle", &a), ("Run", &b)], Extras::default()));
    let list = nemf::io::animations(&p).unwrap();
    let names: Vec<&str> = list.iter().map(|x| x.name.as_str()).collect();
    assert_eq!(names, ["Idle", "Run"]);
    assert_eq!((list[0].frames, list[1].frames), (30, 45));
    for pick in [AnimationPick::Name("Run".into()), AnimationPick::Name("run".into()), AnimationPick::Index(1)] {
        let (m, _) = load_animation(&p, None, &pick).unwrap();
        assert_eq!(m.frames(), 45, "{pick:?}");
        let d = max_world_diff(&m, &b, Vec3::ZERO, 1.0);
        assert!(d < 1e-2, "{pick:?}: {d}");
    }
    let e = load_animation(&p, None, &AnimationPick::Name("Walk".into())).unwrap_err().to_string();
    assert!(e.starts_with(&format!("{}:0:", p.display())) && e.contains("Idle, Run"), "{e}");
    // Every take as its own clip.
    let all = nemf::io::load_all(&p, None).unwrap();
    assert_eq!(all.iter().map(|(n, m)| (n.as_str(), m.frames())).collect::<Vec<_>>(), [("Idle", 30), ("Run", 45)]);
}

#[test]
fn an_armature_node_above_the_skeleton_is_baked_into_the_root() {
    let dir = tempfile::tempdir().unwrap();
    let m = walk(5, 20);
    let shift = Vec3::new(30.0, 0.0, -12.0);
    for scale in [1.0f32, 2.0] {
        let p = write(dir.path(), "armature.fbx", &ascii(&[("Take", &m)], Extras { armature: Some(shift), armature_scale: scale, ..Default::default() }));
        let (back, _) = load_animation(&p, None, &AnimationPick::First).unwrap();
        assert_eq!(back.skeleton.names(), m.skeleton.names(), "the armature is not a joint");
        let d = max_world_diff(&back, &m, shift, scale);
        assert!(d < 2e-2, "scale {scale}: positions differ by {d}");
    }
}

#[test]
fn a_skinned_mesh_file_gives_its_skeleton_and_files_without_one_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let m = walk(7, 10);
    let p = write(dir.path(), "skinned.fbx", &ascii(&[("Take", &m)], Extras { skinned_mesh: true, ..Default::default() }));
    let (back, _) = load_animation(&p, None, &AnimationPick::First).unwrap();
    assert_eq!(back.joints(), m.joints());
    // The quad comes with it, bound to the skeleton: two triangles, each
    // vertex following one of the two clustered joints.
    let (clips, mesh) = nemf::io::load_all_with_mesh(&p, None).unwrap();
    assert_eq!(clips.len(), 1);
    let mesh = mesh.expect("the skinned quad");
    assert_eq!(mesh.inverse_bind.len(), m.joints());
    assert_eq!(mesh.triangles(), 2);
    assert!(mesh.vertices.iter().all(|v| v.joints[0] <= 1 && (v.weights[0] - 1.0).abs() < 1e-6), "{:?}", mesh.vertices);
    let p = write(dir.path(), "mesh.fbx", &ascii(&[("Take", &m)], Extras { mesh_only: true, ..Default::default() }));
    let e = nemf::io::load_motion(&p, None).unwrap_err().to_string();
    assert!(e.starts_with(&format!("{}:0:", p.display())) && e.contains("a mesh but no skin"), "{e}");
    let empty = "; FBX 7.4.0 project file\nFBXHeaderExtension:  {\n\tFBXHeaderVersion: 1003\n\tFBXVersion: 7400\n}\nObjects:  {\n\tModel: 1, \"Model::Empty\", \"Null\" {\n\t}\n}\nConnections:  {\n\tC: \"OO\",1,0\n}\n";
    let p = write(dir.path(), "empty.fbx", empty);
    let e = nemf::io::load_motion(&p, None).unwrap_err().to_string();
    assert!(e.contains("no skeleton"), "{e}");
}

/// Skinned vertex positions of `mesh` at every frame of `m`.
fn skinned(mesh: &nemf::motion::mesh::SkinnedMesh, m: &Motion) -> Vec<Vec<Vec3>> {
    let world = m.fk();
    (0..m.frames()).map(|f| mesh.skin(&mesh.skin_matrices(&nemf::motion::mesh::joint_matrices(&world, f)))).collect()
}

#[test]
fn a_clip_on_an_fbx_character_exports_as_a_glb_of_that_character() {
    let dir = tempfile::tempdir().unwrap();
    let m = walk(3, 12);
    let p = write(dir.path(), "hero.fbx", &ascii(&[("Take", &m)], Extras { skinned_mesh: true, ..Default::default() }));
    let (clips, mesh) = nemf::io::load_all_with_mesh(&p, None).unwrap();
    let (clip, mesh) = (&clips[0].1, mesh.unwrap());
    let out = dir.path().join("hero.glb");
    let saved = nemf::io::save_motion_on(clip, &out, None, Some(&p)).unwrap();
    assert_eq!(saved, nemf::io::Saved::OnCharacter);
    if let Some(r) = common::validate(&out) {
        assert_eq!((r["errors"].as_u64(), r["warnings"].as_u64()), (Some(0), Some(0)), "{r}");
    }
    // The .glb carries the character's mesh (not the box figure), and
    // reading it back skins it where the FBX puts it, on every frame.
    let back = nemf::io::load_motion(&out, None).unwrap();
    let back_mesh = nemf::io::load_mesh(&out).unwrap().expect("the character's mesh");
    assert_eq!(back_mesh.triangles(), mesh.triangles());
    let (a, b) = (skinned(&mesh, clip), skinned(&back_mesh, &back));
    assert_eq!(a.len(), b.len());
    let worst = a.iter().flatten().zip(b.iter().flatten()).map(|(x, y)| (*x - *y).length()).fold(0f32, f32::max);
    assert!(worst < 0.01, "the exported mesh is {worst} cm from the FBX's");
    // A clip on another skeleton gets the plain export and says why.
    let mut other = clip.clone();
    other.skeleton.joints[1].name = "Renamed".into();
    let saved = nemf::io::save_motion_on(&other, &dir.path().join("other.glb"), None, Some(&p)).unwrap();
    assert!(matches!(&saved, nemf::io::Saved::PlainBecause(why) if why.contains("not on this character's skeleton")), "{saved:?}");
}

#[test]
fn truncated_and_corrupted_files_are_one_line_errors_naming_the_file() {
    let m = walk(9, 12);
    let text = ascii(&[("Take", &m)], Extras { skinned_mesh: true, ..Default::default() });
    let bytes = text.as_bytes();
    let mut cases: Vec<Vec<u8>> = (1..20).map(|k| bytes[..bytes.len() * k / 20].to_vec()).collect();
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    for _ in 0..40 {
        let mut b = bytes.to_vec();
        for _ in 0..8 {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            let i = (state as usize) % b.len();
            b[i] = (state >> 32) as u8;
        }
        cases.push(b);
    }
    cases.push(b"Kaydara FBX Binary  \x00\x1a\x00\xe8\x1c\x00\x00".to_vec());
    cases.push(vec![]);
    for (i, b) in cases.iter().enumerate() {
        let name = format!("case{i}.fbx");
        match nemf::readers::fbx(b, &name) {
            Ok(_) => {}
            Err(e) => {
                assert!(e.starts_with(&format!("{name}:0:")), "{e}");
                assert!(!e.contains('\n'), "{e}");
            }
        }
    }
}

#[test]
fn the_cli_lists_animations_and_reads_the_one_asked_for() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (walk(1, 30), walk(2, 45));
    let p = write(dir.path(), "two.fbx", &ascii(&[("Idle", &a), ("Run", &b)], Extras::default()));
    let nemf = env!("CARGO_BIN_EXE_nemf");
    let out = Command::new(nemf).args(["info", p.to_str().unwrap(), "--json"]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["frames"], 30);
    assert_eq!(v["animations"][1]["name"], "Run");
    assert_eq!(v["animations"][1]["frames"], 45);
    assert_eq!(v["animations"][1]["fps"], 30.0);
    let out = Command::new(nemf).args(["info", p.to_str().unwrap(), "--json", "--animation", "Run"]).output().unwrap();
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["frames"], 45);
    // Converted to BVH, the take keeps its joint positions.
    let bvh = dir.path().join("run.bvh");
    let out = Command::new(nemf).args(["convert", p.to_str().unwrap(), bvh.to_str().unwrap(), "--animation", "1"]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let back = nemf::motion::bvh::load(&bvh).unwrap();
    assert!(max_world_diff(&back, &b, Vec3::ZERO, 1.0) < 1e-2);
    // A missing take and a broken file: exit 2, one error line naming the file.
    let out = Command::new(nemf).args(["info", p.to_str().unwrap(), "--animation", "Walk"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.starts_with("error: ") && err.contains("two.fbx") && err.contains("Idle, Run"), "{err}");
    let broken = write(dir.path(), "broken.fbx", "; FBX 7.4.0 project file\nObjects:  {\n\tModel: 1, \"Model::");
    let out = Command::new(nemf).args(["info", broken.to_str().unwrap()]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("broken.fbx"), "{err}");
}

#[test]
fn quaternions_of_a_take_stay_on_one_hemisphere() {
    let dir = tempfile::tempdir().unwrap();
    let mut m = walk(4, 30);
    // A joint spinning past 180° about Y: Euler curves wrap, quaternions must not flip.
    for f in 0..m.frames() {
        let j = 1;
        let i = f * m.joints() + j;
        m.rotations[i] = Quat::from_rotation_y(f as f32 * 0.2);
    }
    let p = write(dir.path(), "spin.fbx", &ascii(&[("Spin", &m)], Extras::default()));
    let (back, _) = load_animation(&p, None, &AnimationPick::First).unwrap();
    for f in 1..back.frames() {
        assert!(back.rot(f, 1).dot(back.rot(f - 1, 1)) > 0.0, "frame {f} flips");
    }
}

/// The prior's rig (a sampled clip) renamed as a HumanIK character, with IK
/// control bones beside the hips under the root: every role is found.
#[test]
fn a_humanik_character_with_ik_control_bones_maps_all_roles() {
    let prior = nemf::model::prior::Prior::load_default().expect("shipped model");
    let mut m = nemf::edit::sample::sample(&prior, 20, 30.0, 3).unwrap();
    let hik = |n: &str| -> String {
        let side = |s: &str| if s == "L" { "Left" } else { "Right" };
        let name = match n.split_once('_') {
            Some(("Shoulder", s)) => format!("{}Shoulder", side(s)),
            Some(("UpperArm", s)) => format!("{}Arm", side(s)),
            Some(("LowerArm", s)) => format!("{}ForeArm", side(s)),
            Some(("Hand", s)) => format!("{}Hand", side(s)),
            Some(("UpperLeg", s)) => format!("{}UpLeg", side(s)),
            Some(("LowerLeg", s)) => format!("{}Leg", side(s)),
            Some(("Foot", s)) => format!("{}Foot", side(s)),
            Some(("Toes", s)) => format!("{}ToeBase", side(s)),
            _ => match n {
                "joint_Root" => "Reference".into(),
                "Chest" => "Spine1".into(),
                other => other.into(),
            },
        };
        format!("Character1_{name}")
    };
    for j in &mut m.skeleton.joints {
        j.name = hik(&j.name);
    }
    // IK helpers: children of the root, standing where the feet and hands are.
    let nj = m.joints();
    let root = m.skeleton.joints.iter().position(|j| j.parent.is_none()).unwrap();
    let w = m.fk();
    for (name, at) in [("LeftFootIK", "Character1_LeftFoot"), ("RightFootIK", "Character1_RightFoot"), ("LeftHandIK_Ctrl", "Character1_LeftHand")] {
        let a = m.skeleton.find(at).unwrap();
        let off = w.frame_positions(0)[a] - w.frame_positions(0)[root];
        m.skeleton.joints.push(nemf::motion::Joint { name: name.into(), parent: Some(root), offset: off, channels: vec![] });
    }
    let k = m.joints();
    let (mut rot, mut tr) = (Vec::new(), Vec::new());
    for f in 0..m.frames() {
        rot.extend_from_slice(&m.rotations[f * nj..(f + 1) * nj]);
        tr.extend_from_slice(&m.translations[f * nj..(f + 1) * nj]);
        for j in nj..k {
            rot.push(Quat::IDENTITY);
            tr.push(m.skeleton.joints[j].offset);
        }
    }
    (m.rotations, m.translations) = (rot, tr);
    let dir = tempfile::tempdir().unwrap();
    let p = write(dir.path(), "character.fbx", &ascii(&[("Take 001", &m)], Extras::default()));
    let back = nemf::io::load_motion(&p, None).unwrap();
    assert_eq!(back.joints(), k);
    let map = nemf::rig::JointMap::detect(&back.skeleton);
    assert_eq!(map.roles.len(), 21, "roles found: {:?}", map.roles);
    for &j in map.roles.values() {
        let name = &back.skeleton.joints[j].name;
        assert!(!name.contains("IK"), "an IK helper got a role: {name}");
    }
    assert!(max_world_diff(&back, &m, Vec3::ZERO, 1.0) < 1e-2);
}
