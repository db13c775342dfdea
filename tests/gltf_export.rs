//! glTF export: structure read back with the `gltf` crate, and the Khronos
//! validator (installed by .ci/run) reports no errors and no warnings.

mod common;

use std::path::Path;
use std::process::Command;

fn export(m: &nemf::motion::Motion, dir: &Path, name: &str) -> std::path::PathBuf {
    let p = dir.join(name);
    nemf::io::gltf::save_glb(m, 1.0, &p).unwrap();
    p
}

#[test]
fn glb_structure() {
    let dir = tempfile::tempdir().unwrap();
    let m = common::walk(40, 30.0);
    let p = export(&m, dir.path(), "walk.glb");
    let g = gltf::Gltf::open(&p).unwrap();
    let skin = g.skins().next().unwrap();
    assert_eq!(skin.joints().count(), 15);
    let names: Vec<String> = skin.joints().map(|n| n.name().unwrap().to_string()).collect();
    assert_eq!(names, m.skeleton.names());
    // Joint nodes, 5 end sites, the mesh node.
    assert_eq!(g.nodes().count(), 15 + 5 + 1);
    let anim = g.animations().next().unwrap();
    // A rotation channel per joint plus the root's translation.
    assert_eq!(anim.channels().count(), 16);
    let acc = anim.samplers().next().unwrap().input();
    assert_eq!(acc.count(), 40);
    // Centimetres became metres: the hips rest 0.9 m up.
    let hips = g.nodes().find(|n| n.name() == Some("Hips")).unwrap();
    let (t, _, _) = hips.transform().decomposed();
    assert!((t[1] - 0.9).abs() < 1e-5, "{t:?}");
    let prim = g.meshes().next().unwrap().primitives().next().unwrap();
    assert!(prim.get(&gltf::Semantic::Joints(0)).is_some() && prim.get(&gltf::Semantic::Weights(0)).is_some());
}

use common::validate;

#[test]
fn khronos_validator_reports_no_errors_or_warnings() {
    let dir = tempfile::tempdir().unwrap();
    let mut files = vec![export(&common::walk(90, 30.0), dir.path(), "walk.glb"), export(&common::walk(7, 24.0), dir.path(), "short.glb")];
    let prior = nemf::model::prior::Prior::load_default().unwrap();
    let s = nemf::edit::sample::sample(&prior, 120, 60.0, 8).unwrap();
    files.push(export(&s, dir.path(), "sample.glb"));
    let required = std::env::var("NEMF_REQUIRE_GLTF_VALIDATOR").is_ok();
    for f in files {
        match validate(&f) {
            Some(r) => {
                assert_eq!(r["errors"], 0, "{r}");
                assert_eq!(r["warnings"], 0, "{r}");
            }
            None if required => panic!("gltf-validator is not installed (.ci/run installs it)"),
            None => eprintln!("gltf-validator not installed: only structural checks ran"),
        }
    }
}

#[test]
fn bvh_gltf_bvh_round_trip_within_a_millimetre() {
    let dir = tempfile::tempdir().unwrap();
    let m = common::walk(61, 30.0);
    let p = export(&m, dir.path(), "rt.glb");
    let back = nemf::io::gltf::load(&p, Some(30.0)).unwrap();
    assert_eq!(back.frames(), m.frames());
    assert_eq!(back.skeleton.names(), m.skeleton.names());
    assert_eq!(back.skeleton.end_sites.len(), 5);
    let err = common::max_position_error(&m, &back);
    assert!(err < 0.1, "{err} cm");
    // Through BVH text as well, and resampled on import.
    let bvh = nemf::motion::bvh::parse(&nemf::motion::bvh::write(&back, None)).unwrap();
    assert!(common::max_position_error(&m, &bvh) < 0.1);
    let at60 = nemf::io::gltf::load(&p, Some(60.0)).unwrap();
    assert_eq!(at60.frames(), 121);
    let (a, b) = (m.fk(), at60.fk());
    for f in 0..61 {
        for (x, y) in a.frame_positions(f).iter().zip(b.frame_positions(2 * f)) {
            assert!((*x - *y).length() < 0.1);
        }
    }
}

fn rewrite_json(src: &Path, dst: &Path, edit: impl Fn(&mut serde_json::Value)) {
    let bytes = std::fs::read(src).unwrap();
    let glb = gltf::binary::Glb::from_slice(&bytes).unwrap();
    let mut v: serde_json::Value = serde_json::from_slice(&glb.json).unwrap();
    edit(&mut v);
    let mut json = serde_json::to_vec(&v).unwrap();
    while !json.len().is_multiple_of(4) {
        json.push(b' ');
    }
    let bin = glb.bin.clone().unwrap();
    let out = gltf::binary::Glb {
        header: gltf::binary::Header { magic: *b"glTF", version: 2, length: (28 + json.len() + bin.len()) as u32 },
        json: std::borrow::Cow::Owned(json),
        bin: Some(bin),
    };
    std::fs::write(dst, out.to_vec().unwrap()).unwrap();
}

#[test]
fn unsupported_and_malformed_files_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let good = export(&common::walk(10, 30.0), dir.path(), "good.glb");
    let err = |p: &Path| nemf::io::gltf::load(p, Some(30.0)).expect_err("error").to_string();
    let cubic = dir.path().join("cubic.glb");
    rewrite_json(&good, &cubic, |v| v["animations"][0]["samplers"][0]["interpolation"] = "CUBICSPLINE".into());
    assert!(err(&cubic).contains("CUBICSPLINE"));
    let two = dir.path().join("two.glb");
    rewrite_json(&good, &two, |v| {
        let s = v["skins"][0].clone();
        v["skins"].as_array_mut().unwrap().push(s);
    });
    assert!(err(&two).contains("2 skins"));
    let none = dir.path().join("none.gltf");
    std::fs::write(&none, r#"{"asset":{"version":"2.0"},"nodes":[{"name":"a"}],"scenes":[{"nodes":[0]}]}"#).unwrap();
    let e = err(&none);
    assert!(e.contains("no skin") && e.contains("none.gltf:0:"), "{e}");
    let junk = dir.path().join("junk.glb");
    std::fs::write(&junk, b"glTF\x02\x00\x00\x00garbage").unwrap();
    assert!(err(&junk).contains("not a valid glTF"));
    let bytes = std::fs::read(&good).unwrap();
    let cut = dir.path().join("cut.glb");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    assert!(err(&cut).contains("cut.glb"));
    // The CLI turns these into exit code 2 and one line.
    let out = Command::new(env!("CARGO_BIN_EXE_nemf")).args(["convert", cubic.to_str().unwrap(), "/tmp/x.bvh"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert_eq!(String::from_utf8_lossy(&out.stderr).lines().count(), 1);
}

#[test]
fn a_60_fps_clip_comes_back_at_60_fps_with_all_its_frames() {
    let dir = tempfile::tempdir().unwrap();
    let m = common::walk(50, 60.0);
    let p = export(&m, dir.path(), "walk60.glb");
    let (back, rate) = nemf::io::gltf::load_with_rate(&p, None).unwrap();
    assert_eq!(rate, nemf::io::gltf::KeyRate::FileKeys(60.0));
    assert_eq!(back.fps, 60.0);
    assert_eq!(back.frames(), m.frames());
    // A rate asked for wins.
    assert_eq!(nemf::io::gltf::load_with_rate(&p, Some(24.0)).unwrap().1, nemf::io::gltf::KeyRate::Given(24.0));
}

/// Wraps the scene's root nodes in one "Armature" node with this transform
/// (as Blender exports an armature object above its bones).
fn wrap_in_armature(v: &mut serde_json::Value, armature: serde_json::Value) -> usize {
    let roots = v["scenes"][0]["nodes"].clone();
    let mut node = armature;
    node["name"] = "Armature".into();
    node["children"] = roots;
    let nodes = v["nodes"].as_array_mut().unwrap();
    nodes.push(node);
    let idx = nodes.len() - 1;
    v["scenes"][0]["nodes"] = serde_json::json!([idx]);
    idx
}

#[test]
fn nodes_above_the_skeleton_place_it_in_the_scene() {
    let dir = tempfile::tempdir().unwrap();
    let m = common::walk(30, 30.0);
    let good = export(&m, dir.path(), "walk.glb");
    let base = nemf::io::gltf::load(&good, Some(30.0)).unwrap();
    // Z-up to Y-up as a scene root does it, scaled 2×, moved 1 m along x.
    let q = glam::Quat::from_rotation_x(-std::f32::consts::FRAC_PI_2);
    let placed = dir.path().join("placed.glb");
    rewrite_json(&good, &placed, |v| {
        wrap_in_armature(v, serde_json::json!({"rotation": q.to_array(), "scale": [2.0, 2.0, 2.0], "translation": [1.0, 0.0, 0.0]}));
    });
    let got = nemf::io::gltf::load(&placed, Some(30.0)).unwrap();
    assert_eq!(got.skeleton.names(), base.skeleton.names());
    let (a, b) = (base.fk(), got.fk());
    let mut worst = 0f32;
    for (p, r) in a.positions.iter().zip(&b.positions) {
        let want = q * (*p * 2.0) + glam::Vec3::new(100.0, 0.0, 0.0);
        worst = worst.max((want - *r).length());
    }
    assert!(worst < 0.05, "{worst} cm off the placed skeleton");
    // Bone lengths scale with it: the skeleton's offsets, not only the root path.
    let (o0, o1) = (base.skeleton.joints[2].offset.length(), got.skeleton.joints[2].offset.length());
    assert!((o1 - 2.0 * o0).abs() < 1e-3, "{o0} → {o1}");

    // An animated armature: its rotation keyed with joint 1's rotation track.
    let animated = dir.path().join("animated.glb");
    rewrite_json(&good, &animated, |v| {
        let arm = wrap_in_armature(v, serde_json::json!({}));
        let ch =
            v["animations"][0]["channels"].as_array().unwrap().iter().find(|c| c["target"]["node"] == 1 && c["target"]["path"] == "rotation").unwrap().clone();
        let mut c = ch;
        c["target"]["node"] = arm.into();
        v["animations"][0]["channels"].as_array_mut().unwrap().push(c);
    });
    let got = nemf::io::gltf::load(&animated, Some(30.0)).unwrap();
    let b = got.fk();
    let nj = base.joints();
    let mut worst = 0f32;
    for f in 0..base.frames() {
        // Joint 1's own rotation at frame f (the armature's now).
        let r = base.rotations[f * nj + 1];
        for j in 0..nj {
            let want = r * a.frame_positions(f)[j];
            worst = worst.max((want - b.frame_positions(f)[j]).length());
        }
    }
    assert!(worst < 0.05, "{worst} cm off the animated armature");

    // What cannot be applied is a clear error naming the node.
    let uneven = dir.path().join("uneven.glb");
    rewrite_json(&good, &uneven, |v| {
        wrap_in_armature(v, serde_json::json!({"scale": [1.0, 2.0, 1.0]}));
    });
    let e = nemf::io::gltf::load(&uneven, Some(30.0)).expect_err("uneven scale").to_string();
    assert!(e.contains("uneven.glb:0:") && e.contains("'Armature'") && e.contains("uniform"), "{e}");
}

/// World joint positions of two clips, the largest distance (cm).
fn worst_gap(a: &nemf::motion::Motion, b: &nemf::motion::Motion) -> f32 {
    let (wa, wb) = (a.fk(), b.fk());
    wa.positions.iter().zip(&wb.positions).map(|(p, q)| (*p - *q).length()).fold(0.0, f32::max)
}

fn glb_json(p: &Path) -> serde_json::Value {
    let bytes = std::fs::read(p).unwrap();
    serde_json::from_slice(&gltf::binary::Glb::from_slice(&bytes).unwrap().json).unwrap()
}

#[test]
fn export_onto_the_users_character_keeps_its_file_and_plays_the_clip() {
    use nemf::io::{Saved, save_motion_on};
    let dir = tempfile::tempdir().unwrap();
    let plain = export(&common::walk(30, 30.0), dir.path(), "walk.glb");
    // A character as Blender writes one: an armature node above the bones
    // (Z-up turned Y-up, scaled, moved), a material, and data in `extras`
    // that typed glTF structs would drop.
    let q = glam::Quat::from_rotation_x(std::f32::consts::FRAC_PI_2);
    let character = dir.path().join("character.glb");
    rewrite_json(&plain, &character, |v| {
        wrap_in_armature(v, serde_json::json!({"rotation": q.to_array(), "scale": [0.5, 0.5, 0.5], "translation": [0.0, 0.2, 1.0]}));
        v["materials"] = serde_json::json!([{"name": "skin", "extras": {"studio": "keep me"}}]);
        v["meshes"][0]["primitives"][0]["material"] = 0.into();
    });
    let base = nemf::io::gltf::load(&character, Some(30.0)).unwrap();
    // An edit: joint 3 turned 30° and the root moved 10 cm along x.
    let mut edited = base.clone();
    let nj = edited.joints();
    for f in 0..edited.frames() {
        edited.rotations[f * nj + 3] *= glam::Quat::from_rotation_z(0.5);
        edited.translations[f * nj].x += 10.0;
    }
    let out = dir.path().join("out.glb");
    assert_eq!(save_motion_on(&edited, &out, None, Some(&character)).unwrap(), Saved::OnCharacter);
    let back = nemf::io::gltf::load(&out, Some(30.0)).unwrap();
    assert_eq!(back.skeleton.names(), base.skeleton.names());
    assert_eq!(back.frames(), edited.frames());
    let gap = worst_gap(&edited, &back);
    assert!(gap < 0.01, "{gap} cm between the edit and the character's file read back");
    assert!(worst_gap(&base, &back) > 5.0, "the file plays the edit, not its old animation");
    // The user's file is still theirs: armature, mesh, material and extras as they were.
    let (src, got) = (glb_json(&character), glb_json(&out));
    let arm = |v: &serde_json::Value| v["nodes"].as_array().unwrap().iter().find(|n| n["name"] == "Armature").cloned().unwrap();
    assert_eq!(arm(&src), arm(&got));
    assert_eq!(src["meshes"], got["meshes"]);
    assert_eq!(got["materials"][0]["extras"]["studio"], "keep me");
    assert_eq!(got["scenes"], src["scenes"]);
    assert_eq!(got["animations"].as_array().unwrap().len(), 1);
    if let (Some(a), Some(b)) = (validate(&character), validate(&out)) {
        assert_eq!(b["errors"], 0, "{b}");
        assert_eq!(b["warnings"], a["warnings"], "no warning the character's own file does not have: {b}");
    }

    // A .gltf with its buffer and a texture in files beside it: one .glb with both inside.
    let split = dir.path().join("split");
    std::fs::create_dir(&split).unwrap();
    let bytes = std::fs::read(&character).unwrap();
    let glb = gltf::binary::Glb::from_slice(&bytes).unwrap();
    let mut v: serde_json::Value = serde_json::from_slice(&glb.json).unwrap();
    v["buffers"][0]["uri"] = "character data.bin".into();
    v["images"] = serde_json::json!([{"uri": "skin%20tex.png"}]);
    let png: &[u8] = b"\x89PNG\r\n\x1a\n not really an image";
    std::fs::write(split.join("character data.bin"), glb.bin.as_deref().unwrap()).unwrap();
    std::fs::write(split.join("skin tex.png"), png).unwrap();
    let gltf_file = split.join("character.gltf");
    std::fs::write(&gltf_file, serde_json::to_vec(&v).unwrap()).unwrap();
    let out2 = dir.path().join("out2.glb");
    assert_eq!(save_motion_on(&edited, &out2, None, Some(&gltf_file)).unwrap(), Saved::OnCharacter);
    assert!(worst_gap(&edited, &nemf::io::gltf::load(&out2, Some(30.0)).unwrap()) < 0.01);
    let j = glb_json(&out2);
    assert!(j["images"][0].get("uri").is_none() && j["images"][0]["mimeType"] == "image/png", "{}", j["images"]);
    let view = &j["bufferViews"][j["images"][0]["bufferView"].as_u64().unwrap() as usize];
    let out2_bytes = std::fs::read(&out2).unwrap();
    let bin = gltf::binary::Glb::from_slice(&out2_bytes).unwrap().bin.unwrap();
    let start = view["byteOffset"].as_u64().unwrap() as usize;
    assert_eq!(&bin[start..start + png.len()], png);

    // A clip on another skeleton cannot go into this file: the plain export, and why.
    let mut other = edited.clone();
    other.skeleton.joints[2].name = "Elsewhere".into();
    match save_motion_on(&other, &out, None, Some(&character)).unwrap() {
        Saved::PlainBecause(why) => assert!(why.contains("character.glb:0:") && why.contains("Elsewhere"), "{why}"),
        s => panic!("{s:?}"),
    }
    assert!(nemf::io::gltf::load(&out, Some(30.0)).unwrap().skeleton.find("Elsewhere").is_some());
    // Other units or proportions are another rig too.
    let mut scaled = edited.clone();
    scaled.skeleton.joints[4].offset *= 2.0;
    assert!(matches!(save_motion_on(&scaled, &out, None, Some(&character)).unwrap(), Saved::PlainBecause(_)));
    // Buffers this export cannot merge: the plain export, and why.
    let packed = dir.path().join("packed.glb");
    rewrite_json(&character, &packed, |v| v["extensionsUsed"] = serde_json::json!(["EXT_meshopt_compression"]));
    match save_motion_on(&edited, &out, None, Some(&packed)).unwrap() {
        Saved::PlainBecause(why) => assert!(why.contains("meshopt"), "{why}"),
        s => panic!("{s:?}"),
    }
    // A BVH character, or none: plain.
    assert_eq!(save_motion_on(&edited, &out, None, None).unwrap(), Saved::Plain);
}

/// Skinned vertex positions of a file's own mesh at frame `f` of its clip.
fn skinned_at(p: &Path, f: usize) -> Vec<glam::Vec3> {
    let m = nemf::io::gltf::load(p, Some(30.0)).unwrap();
    let mesh = nemf::io::load_mesh(p).unwrap().expect("the file's mesh");
    mesh.skin(&mesh.skin_matrices(&nemf::motion::mesh::joint_matrices(&m.fk(), f)))
}

#[test]
fn a_skinned_gltf_character_brings_its_mesh_bound_to_its_skeleton() {
    let dir = tempfile::tempdir().unwrap();
    let m = common::walk(20, 30.0);
    let good = export(&m, dir.path(), "walk.glb");
    let base = nemf::io::gltf::load(&good, Some(30.0)).unwrap();
    let mesh = nemf::io::load_mesh(&good).unwrap().expect("the box figure is a skinned mesh");
    assert_eq!(mesh.inverse_bind.len(), base.joints());
    // Each box vertex, bound in the rest pose, moves rigidly with its joint:
    // the joint's world transform applied to where it sits from the joint at rest.
    let skel = &base.skeleton;
    let mut rest = vec![glam::Vec3::ZERO; skel.len()];
    for (j, joint) in skel.joints.iter().enumerate() {
        rest[j] = joint.parent.map_or(glam::Vec3::ZERO, |p| rest[p]) + joint.offset;
    }
    let world = base.fk();
    for f in [0, 7, 19] {
        let got = skinned_at(&good, f);
        for (v, p) in mesh.vertices.iter().zip(&got) {
            let j = v.joints[0] as usize;
            let want = world.frame_rotations(f)[j] * (v.position - rest[j]) + world.frame_positions(f)[j];
            assert!((want - *p).length() < 0.01, "frame {f}: vertex of joint {j} at {p}, want {want}");
        }
    }
    // Under a placed armature (rotated, scaled 2×, moved 1 m) the mesh goes with the skeleton.
    let q = glam::Quat::from_rotation_x(-std::f32::consts::FRAC_PI_2);
    let placed = dir.path().join("placed.glb");
    rewrite_json(&good, &placed, |v| {
        wrap_in_armature(v, serde_json::json!({"rotation": q.to_array(), "scale": [2.0, 2.0, 2.0], "translation": [1.0, 0.0, 0.0]}));
    });
    for f in [0, 11] {
        let (a, b) = (skinned_at(&good, f), skinned_at(&placed, f));
        let worst = a.iter().zip(&b).map(|(x, y)| (q * (*x * 2.0) + glam::Vec3::new(100.0, 0.0, 0.0) - *y).length()).fold(0f32, f32::max);
        assert!(worst < 0.05, "frame {f}: the placed mesh is {worst} cm off");
    }
}
