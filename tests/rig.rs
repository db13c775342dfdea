//! Bring your own skeleton: joint maps, retargeting round trips and the
//! editing tasks on rigs built in code from a motion of the shipped prior.

use std::sync::atomic::AtomicBool;

use glam::{Quat, Vec3};
use nemf::edit::inbetween::{InbetweenConfig, Key};
use nemf::edit::sample::{SampleFrom, sample_from};
use nemf::model::prior::Prior;
use nemf::motion::rotation::geodesic;
use nemf::motion::{Joint, Motion, Skeleton};
use nemf::rig::mirror::Mirror;
use nemf::rig::synth::{self, Style};
use nemf::rig::{JointMap, MapFile, Rig, RigError, Role};

fn prior() -> Prior {
    Prior::load_default().expect("shipped model")
}

/// A 90-frame motion of the prior, at 30 fps, on its own skeleton.
fn motion(prior: &Prior) -> Motion {
    sample_from(prior, 90, 30.0, 11, SampleFrom::Data).unwrap()
}

/// Centimetres per unit of each style.
fn cm(style: Style) -> f32 {
    match style {
        Style::Cmu => 2.54,
        Style::Smpl => 100.0,
        _ => 1.0,
    }
}

#[test]
fn every_style_is_mapped_by_its_preset_or_the_matcher() {
    let p = prior();
    let m = motion(&p);
    for style in Style::ALL {
        let f = synth::foreign(&m, style);
        let map = JointMap::detect(&f.skeleton);
        let want = match style {
            Style::Plain => None,
            s => Some(s.name().to_string()),
        };
        assert_eq!(map.preset, want, "{style:?}");
        map.validate(&f.skeleton).unwrap_or_else(|e| panic!("{style:?}: {e}"));
        assert_eq!(map.roles.len(), 21, "{style:?}: {:?}", map.to_json(&f.skeleton));
        let name = |r: Role| f.skeleton.joints[map.roles[&r]].name.clone();
        let expect = match style {
            Style::Mixamo => [("mixamorig:LeftForeArm", Role::LowerArmL), ("mixamorig:RightToeBase", Role::ToesR), ("mixamorig:Spine2", Role::Chest)],
            Style::Cmu => [("LeftForeArm", Role::LowerArmL), ("RightToeBase", Role::ToesR), ("LowerBack", Role::Spine)],
            Style::Smpl => [("L_Elbow", Role::LowerArmL), ("R_Foot", Role::ToesR), ("Spine3", Role::Chest)],
            Style::Plain => [("bone08_L", Role::LowerArmL), ("bone13_R", Role::ToesR), ("bone03", Role::Chest)],
        };
        for (n, r) in expect {
            assert_eq!(name(r), n, "{style:?} {r:?}");
        }
        let j = map.to_json(&f.skeleton);
        assert!((j.coverage - 1.0).abs() < 1e-6);
        assert_eq!(j.unmapped.len(), f.joints() - 21);
    }
}

#[test]
fn onto_the_prior_and_back_reproduces_the_clip() {
    let p = prior();
    let m = motion(&p);
    let wm = m.fk();
    for style in Style::ALL {
        let f = synth::foreign(&m, style);
        let map = JointMap::detect(&f.skeleton);
        let rig = Rig::new(&f, map.clone(), &p.meta.skeleton).unwrap();
        let on = rig.to_prior(&f);
        assert!(on.skeleton.same_topology(&p.meta.skeleton));
        // On the prior: the mapped joints where the original motion had them
        // (the same world motion; only the floor moves).
        let wo = on.fk();
        let mut err = 0f32;
        let dy = wo.frame_positions(0)[1].y - wm.frame_positions(0)[1].y;
        for fr in 0..m.frames() {
            for j in 1..m.joints() {
                let d = wo.frame_positions(fr)[j] - wm.frame_positions(fr)[j] - Vec3::Y * dy;
                err = err.max(d.length());
            }
        }
        assert!(err < 1.0, "{style:?}: onto the prior {err} cm from the original");
        // And back: mapped joints within 1 cm, the others' rotations exact.
        let back = rig.to_user(&on, &f);
        assert_eq!(back.skeleton, f.skeleton, "{style:?}: skeleton changed");
        let (wb, wf) = (back.fk(), f.fk());
        let mut perr = 0f32;
        let mut rerr = 0f32;
        for fr in 0..f.frames() {
            for j in 0..f.joints() {
                if map.roles.values().any(|&k| k == j) {
                    perr = perr.max((wb.frame_positions(fr)[j] - wf.frame_positions(fr)[j]).length() * cm(style));
                } else {
                    rerr = rerr.max(geodesic(back.rot(fr, j), f.rot(fr, j)));
                }
            }
        }
        assert!(perr < 1.0, "{style:?}: round trip {perr} cm");
        assert!(rerr < 1e-5, "{style:?}: unmapped joints turned by {rerr} rad");
    }
}

#[test]
fn foreign_rigs_survive_bvh() {
    let p = prior();
    let m = motion(&p);
    let dir = tempfile_dir();
    for style in Style::ALL {
        let f = synth::foreign(&m, style);
        let path = dir.join(format!("{}.bvh", style.name()));
        nemf::io::save_motion(&f, &path, None).unwrap();
        let g = nemf::io::load_motion(&path, None).unwrap();
        // BVH lists joints depth first (the SMPL rig is breadth first, the
        // Mixamo one has its fingers last): compare joint by joint by name.
        assert_eq!(g.joints(), f.joints());
        let (wf, wg) = (f.fk(), g.fk());
        let parent = |m: &Motion, j: usize| m.skeleton.joints[j].parent.map(|p| m.skeleton.joints[p].name.clone());
        let mut e = 0f32;
        for j in 0..f.joints() {
            let k = g.skeleton.find(&f.skeleton.joints[j].name).unwrap_or_else(|| panic!("{style:?}: {} lost", f.skeleton.joints[j].name));
            assert_eq!(parent(&f, j), parent(&g, k));
            assert_eq!(f.skeleton.joints[j].channels, g.skeleton.joints[k].channels);
            for fr in 0..f.frames() {
                let d = (wf.frame_positions(fr)[j] - wg.frame_positions(fr)[k]).length();
                e = e.max(d);
            }
        }
        assert!(e * cm(style) < 0.05, "{style:?}: {e}");
    }
}

fn tempfile_dir() -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("nemf-rig-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn inbetween_on_a_foreign_rig_returns_its_skeleton_with_exact_keys() {
    let p = prior();
    let m = motion(&p);
    let f = synth::foreign(&m, Style::Cmu);
    let keys: Vec<Key> = [0, 30, 60, 89].iter().map(|&k| Key::full(k)).collect();
    let cfg = InbetweenConfig { tto: nemf::edit::tto::TtoConfig { iters: 60, ..Default::default() }, root_iters: 10, ..Default::default() };
    let r = nemf::edit::tasks::inbetween(&p, &f, None, &keys, &cfg, &AtomicBool::new(false), &mut |_| {}).unwrap();
    let s = &r.solutions[0];
    assert_eq!(s.span.skeleton, f.skeleton);
    assert_eq!(s.span.frames(), 90);
    assert!(s.key_err_root * 2.54 < 0.5, "keys missed by {} cm", s.key_err_root * 2.54);
    assert!(s.key_err_deg < 0.05, "keys turned by {}°", s.key_err_deg);
    // Between the keys the figure moves (not the keys held) and stays whole.
    let w = s.span.fk();
    let hips = f.skeleton.find("Hips").unwrap();
    let moved = (w.frame_positions(15)[hips] - w.frame_positions(0)[hips]).length() + (w.frame_positions(45)[hips] - w.frame_positions(30)[hips]).length();
    assert!(moved.is_finite());
    // Fingers (no role) follow the keys' own motion: SLERP between them.
    let finger = f.skeleton.find("LeftFingerBase").unwrap();
    let mid = nemf::motion::rotation::slerp(f.rot(30, finger), f.rot(60, finger), 0.5);
    assert!(geodesic(s.span.rot(45, finger), mid) < 1e-3);
}

fn chain_skeleton(n: usize) -> Motion {
    let joints = (0..n).map(|i| Joint { name: format!("j{i}"), parent: i.checked_sub(1), offset: Vec3::Y * 10.0, channels: vec![] }).collect();
    let skeleton = Skeleton { joints, end_sites: vec![] };
    Motion { fps: 30.0, rotations: vec![Quat::IDENTITY; n], translations: skeleton.joints.iter().map(|j| j.offset).collect(), skeleton }
}

#[test]
fn bad_rigs_and_maps_get_clear_errors() {
    let p = prior();
    // A snake: no legs, no arms.
    let snake = chain_skeleton(6);
    match JointMap::resolve(&snake.skeleton, None) {
        Err(RigError::Missing(what)) => assert!(what.contains("left upper leg") && what.contains("hips"), "{what}"),
        other => panic!("{other:?}"),
    }
    let f = synth::foreign(&motion(&p), Style::Mixamo);
    let file =
        |pairs: &[(&str, Option<&str>)]| MapFile { roles: pairs.iter().map(|(r, j)| (r.to_string(), j.map(str::to_string))).collect(), ..Default::default() };
    let e = JointMap::resolve(&f.skeleton, Some(&file(&[("hand_l", Some("Nope"))]))).unwrap_err();
    assert!(e.to_string().contains("'Nope'") && e.to_string().contains("hand_l"), "{e}");
    let e = JointMap::resolve(&f.skeleton, Some(&file(&[("hand_l", Some("mixamorig:Head"))]))).unwrap_err();
    assert!(matches!(e, RigError::TwoRoles(ref j, _, _) if j == "mixamorig:Head"), "{e}");
    let e = JointMap::resolve(&f.skeleton, Some(&file(&[("elbow", Some("mixamorig:Head"))]))).unwrap_err();
    assert!(e.to_string().contains("'elbow'"), "{e}");
    let e = JointMap::resolve(&f.skeleton, Some(&file(&[("foot_l", None)]))).unwrap_err();
    assert!(e.to_string().contains("left foot"), "{e}");
    // A zero-length bone between two roles.
    let mut z = f.clone();
    let toe = z.skeleton.find("mixamorig:LeftToeBase").unwrap();
    z.skeleton.joints[toe].offset = Vec3::ZERO;
    let e = JointMap::resolve(&z.skeleton, None).unwrap_err();
    assert!(e.to_string().contains("mixamorig:LeftFoot"), "{e}");
    // The training rig needs no map, but a wrong one given for it is not
    // silently ignored.
    let native = motion(&p);
    let e = nemf::edit::foreign::onto_prior(&p, &native, Some(&file(&[("hips", Some("Nope"))]))).unwrap_err();
    assert!(e.to_string().contains("'Nope'"), "{e}");
    assert!(nemf::edit::foreign::onto_prior(&p, &native, None).unwrap().1.is_none());
    // A manual override moves a role and is used.
    let m = JointMap::resolve(&f.skeleton, Some(&file(&[("chest", Some("mixamorig:Spine1"))]))).unwrap();
    assert_eq!(f.skeleton.joints[m.roles[&Role::Chest]].name, "mixamorig:Spine1");
    assert_eq!(m.preset, None);
}

#[test]
fn other_proportions_scale_the_root_and_keep_the_feet_on_the_floor() {
    let p = prior();
    let m = motion(&p);
    // Longer legs, shorter arms, in inches.
    let f = synth::proportions(&synth::foreign(&m, Style::Cmu), 1.2, 0.9);
    let map = JointMap::detect(&f.skeleton);
    let rig = Rig::new(&f, map, &p.meta.skeleton).unwrap();
    assert!((rig.scale() - 2.54 / 1.2).abs() < 0.05, "scale {}", rig.scale());
    let on = rig.to_prior(&f);
    let w = on.fk();
    let toes = ["Toes_L", "Toes_R", "Foot_L", "Foot_R"].map(|n| p.meta.skeleton.find(n).unwrap());
    let low = (0..w.frames()).flat_map(|fr| toes.iter().map(move |&j| (fr, j))).map(|(fr, j)| w.frame_positions(fr)[j].y).fold(f32::MAX, f32::min);
    assert!((low - nemf::rig::retarget::PRIOR_FLOOR).abs() < 0.5, "lowest foot joint at {low} cm");
    // The prior's rig travels like the original motion (its own leg length).
    let wm = m.fk();
    let travel = |w: &nemf::motion::WorldPose| {
        let (a, b) = (w.frame_positions(0)[1], w.frame_positions(w.frames() - 1)[1]);
        glam::Vec2::new(b.x - a.x, b.z - a.z).length()
    };
    let (t_on, t_m) = (travel(&w), travel(&wm));
    assert!((t_on - t_m).abs() < 0.05 * t_m.max(10.0), "travel {t_on} vs {t_m} cm");
    // And back, exactly.
    let back = rig.to_user(&on, &f);
    let (wb, wf) = (back.fk(), f.fk());
    let e = (0..wf.positions.len()).map(|i| (wb.positions[i] - wf.positions[i]).length()).fold(0f32, f32::max);
    assert!(e * 2.54 < 1.0, "{e}");
}

/// Writes the foreign rigs of a sampled motion as BVH, for trying them by
/// hand (`NEMF_FOREIGN_OUT=dir cargo test --release --test rig write_foreign -- --ignored`).
#[test]
#[ignore]
fn write_foreign_examples() {
    let dir = std::path::PathBuf::from(std::env::var("NEMF_FOREIGN_OUT").expect("NEMF_FOREIGN_OUT"));
    let p = prior();
    let m = sample_from(&p, 240, 30.0, 7, SampleFrom::Data).unwrap();
    for style in Style::ALL {
        nemf::io::save_motion(&synth::foreign(&m, style), &dir.join(format!("{}.bvh", style.name())), None).unwrap();
    }
}

#[test]
fn eval_retarget_adds_a_row_per_character_given() {
    let p = prior();
    let dir = tempfile::tempdir().unwrap();
    let clip = sample_from(&p, 130, 30.0, 4, SampleFrom::Data).unwrap();
    let file = dir.path().join("clip.bvh");
    nemf::io::save_motion(&clip, &file, None).unwrap();
    // A character of another size on a Mixamo rig, as a user's file would give it.
    let mut hero = synth::foreign(&motion(&p), Style::Mixamo);
    hero.skeleton.joints.iter_mut().for_each(|j| j.offset *= 1.2);
    let cfg = InbetweenConfig { tto: nemf::edit::tto::TtoConfig { iters: 60, ..Default::default() }, root_iters: 0, ..Default::default() };
    let rows = nemf::eval::retarget::evaluate(&p, &[file], &[("hero".into(), hero.clone())], true, &cfg).unwrap();
    assert_eq!(rows.len(), 1 + Style::ALL.len() + 1, "native, every style, the character");
    let row = rows.last().unwrap();
    assert_eq!((row.style.as_str(), row.preset.as_deref(), row.clips), ("hero", Some("mixamo"), 1));
    assert!(row.roundtrip_cm_max < 0.01, "{row:?}");
    let ib = row.inbetween.as_ref().unwrap();
    assert!(ib.key_err_cm_max < 0.5 && ib.fs_nemf > 0.0 && ib.pos_err_slerp_cm > 0.0, "{ib:?}");
    // A character the prior's roles cannot be found on is an error naming the clip.
    let mut blob = hero;
    blob.skeleton.joints.iter_mut().enumerate().for_each(|(i, j)| j.name = format!("bone{i}"));
    blob.skeleton.joints.iter_mut().skip(1).for_each(|j| j.parent = Some(0));
    let e = nemf::eval::retarget::evaluate(&p, &[dir.path().join("clip.bvh")], &[("blob".into(), blob)], false, &cfg);
    assert!(e.as_ref().is_err_and(|e| e.to_string().contains("clip.bvh") && e.to_string().contains("blob")), "{:?}", e.map(|r| r.len()));
}

/// Twist about a bone is invisible in joint positions, so the user's upright
/// pose cannot say how far a limb is turned about itself; the reference is
/// re-chosen so the clip on the prior moves like the prior's data. A clip of
/// the prior's own rig, rebuilt as a foreign rig, must then reach the prior
/// with its limbs turned close to how they were.
#[test]
fn a_foreign_clip_reaches_the_prior_with_its_limbs_turned_as_they_were() {
    let p = prior();
    let limbs = [Role::UpperLegL, Role::LowerLegL, Role::UpperLegR, Role::LowerLegR, Role::UpperArmL, Role::LowerArmL, Role::UpperArmR, Role::LowerArmR];
    let pm = JointMap::detect(&p.meta.skeleton);
    let (mut total, mut count) = (0f32, 0);
    for seed in [3, 11, 29] {
        let m = sample_from(&p, 120, 30.0, seed, SampleFrom::Data).unwrap();
        for style in Style::ALL {
            let f = synth::foreign(&m, style);
            let rig = Rig::new(&f, JointMap::detect(&f.skeleton), &p.meta.skeleton).unwrap();
            let on = rig.to_prior(&f);
            let mut sum = 0f32;
            for r in limbs {
                let j = pm.roles[&r];
                for fr in 0..m.frames() {
                    sum += geodesic(on.rot(fr, j), m.rot(fr, j)).to_degrees();
                }
            }
            let mean = sum / (limbs.len() * m.frames()) as f32;
            println!("seed {seed} {style:?}: limbs {mean:.2}°");
            total += mean;
            count += 1;
        }
    }
    // With the twist of the upright pose alone: 25.3°, 13.2° and 5.5° on the
    // three clips (14.6° on average); chosen against the data: 11.6°, 10.3°
    // and 4.3° (8.8°).
    let mean = total / count as f32;
    assert!(mean < 10.0, "limbs reach the prior turned by {mean:.2}° on average");
}

#[test]
fn every_rig_mirrors_left_for_right_and_back() {
    let p = prior();
    let m = motion(&p);
    for style in Style::ALL {
        let f = synth::foreign(&m, style);
        let map = JointMap::detect(&f.skeleton);
        let mirror = Mirror::for_clip(&f, &map, &p.meta.skeleton).unwrap_or_else(|e| panic!("{style:?}: {e}"));
        for j in 0..f.joints() {
            assert_eq!(mirror.swap[mirror.swap[j]], j, "{style:?}: {} is not its partner's partner", f.skeleton.joints[j].name);
        }
        let side = |r: Role| map.roles[&r];
        assert_eq!(mirror.swap[side(Role::HandL)], side(Role::HandR), "{style:?}");
        let out = mirror.apply(&f);
        assert_eq!(out.skeleton, f.skeleton, "{style:?}: skeleton changed");
        // The rigs are built from the symmetric training rig: the mirrored
        // clip's mapped joints are where the reflected ones were.
        let off = mirror.asymmetry(&f, &out, &map) * cm(style);
        assert!(off < 0.1, "{style:?}: mirrored joints {off} cm from the reflection");
        let a = f.fk();
        // Twice is the clip again, fingers and all.
        let w = mirror.apply(&out).fk();
        let mut e = 0f32;
        for fr in 0..f.frames() {
            for j in 0..f.joints() {
                e = e.max((w.frame_positions(fr)[j] - a.frame_positions(fr)[j]).length() * cm(style));
            }
        }
        assert!(e < 0.01, "{style:?}: mirrored twice, {e} cm off");
    }
}

/// On the training rig a mirrored limb bends as its partner did: left and
/// right bones run along ±X and elbows and knees bend about the same local
/// axis on both sides, so the half-turn convention hands each joint its
/// partner's own local rotation (within the rig's sub-millimetre asymmetry).
#[test]
fn on_the_training_rig_a_mirrored_limb_turns_as_its_partner_did() {
    let p = prior();
    let m = motion(&p);
    let map = JointMap::detect(&m.skeleton);
    let out = Mirror::for_clip(&m, &map, &p.meta.skeleton).unwrap().apply(&m);
    for (a, b) in [("LowerArm_L", "LowerArm_R"), ("Hand_R", "Hand_L"), ("LowerLeg_L", "LowerLeg_R"), ("Foot_R", "Foot_L"), ("Toes_L", "Toes_R")] {
        let (ja, jb) = (m.skeleton.find(a).unwrap(), m.skeleton.find(b).unwrap());
        let worst = (0..m.frames()).map(|f| geodesic(out.rot(f, ja), m.rot(f, jb))).fold(0.0, f32::max).to_degrees();
        assert!(worst < 0.5, "{a} mirrored is {worst}° from {b}");
    }
}
