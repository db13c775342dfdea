//! The CLI's JSON contracts and its error convention (exit 2, one line
//! `error: FILE:LINE: reason` on stderr).

mod common;

use std::process::Command;

fn nemf(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_nemf")).args(args).output().expect("run nemf")
}

fn write(dir: &std::path::Path, name: &str, text: &str) -> String {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p.display().to_string()
}

#[test]
fn info_json_contract() {
    let dir = tempfile::tempdir().unwrap();
    let m = common::walk(45, 30.0);
    let p = write(dir.path(), "walk.bvh", &nemf::motion::bvh::write(&m, None));
    let out = nemf(&["info", &p, "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["joints"], 15);
    assert_eq!(v["frames"], 45);
    assert_eq!(v["fps"].as_f64().unwrap(), 30.0);
    let names: Vec<&str> = v["names"].as_array().unwrap().iter().map(|n| n.as_str().unwrap()).collect();
    assert_eq!(names[0], "Hips");
    assert_eq!(names.len(), 15, "End Sites are not joints");
    assert_eq!(names[14], "Toes_R");
}

#[test]
fn fk_json_contract() {
    let dir = tempfile::tempdir().unwrap();
    let m = common::walk(7, 30.0);
    let p = write(dir.path(), "walk.bvh", &nemf::motion::bvh::write(&m, None));
    let out = nemf(&["fk", &p, "--json"]);
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let pos = v["positions"].as_array().unwrap();
    assert_eq!(pos.len(), 7);
    assert_eq!(pos[0].as_array().unwrap().len(), 15);
    assert_eq!(v["names"].as_array().unwrap().len(), 15);
    let w = m.fk();
    for f in [0, 6] {
        for j in [0, 4, 14] {
            let p = &pos[f][j];
            let e = w.frame_positions(f)[j];
            for (k, c) in [e.x, e.y, e.z].iter().enumerate() {
                assert!((p[k].as_f64().unwrap() as f32 - c).abs() < 1e-3, "frame {f} joint {j}");
            }
        }
    }
}

#[test]
fn convert_resamples_and_reorders() {
    let dir = tempfile::tempdir().unwrap();
    let m = common::walk(31, 30.0);
    let src = write(dir.path(), "in.bvh", &nemf::motion::bvh::write(&m, None));
    let dst = dir.path().join("out.bvh").display().to_string();
    let out = nemf(&["convert", &src, &dst, "--fps", "60", "--order", "XYZ"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let back = nemf::motion::bvh::load(std::path::Path::new(&dst)).unwrap();
    assert_eq!(back.fps, 60.0);
    assert_eq!(back.frames(), 61);
    assert!(back.skeleton.joints.iter().all(|j| j.rotation_order().name() == "XYZ"));
    // Every second frame at 60 fps is an original frame.
    let (wa, wb) = (m.fk(), back.fk());
    for f in 0..31 {
        for (a, b) in wa.frame_positions(f).iter().zip(wb.frame_positions(2 * f)) {
            assert!((*a - *b).length() < 1e-3);
        }
    }
}

#[test]
fn bad_input_exits_2_with_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(
        dir.path(),
        "bad.bvh",
        "HIERARCHY\nROOT a\n{\n  OFFSET 0 0 0\n  CHANNELS 3 Xrotation Yrotation Qrotation\n}\nMOTION\nFrames: 0\nFrame Time: 0.1\n",
    );
    for args in [vec!["info", &p, "--json"], vec!["fk", &p, "--json"], vec!["convert", &p, "/tmp/never.bvh"]] {
        let out = nemf(&args);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8(out.stderr).unwrap();
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(err.starts_with(&format!("error: {p}:5: unknown channel name 'Qrotation'")), "{err}");
        assert!(out.stdout.is_empty());
    }
    let missing = dir.path().join("missing.bvh").display().to_string();
    let out = nemf(&["info", &missing, "--json"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8(out.stderr).unwrap().starts_with(&format!("error: {missing}:0:")));
    let good = write(dir.path(), "good.bvh", &nemf::motion::bvh::write(&common::walk(3, 30.0), None));
    let out = nemf(&["convert", &good, "/tmp/x.bvh", "--order", "XXY"]);
    assert_eq!(out.status.code(), Some(2));
    let out = nemf(&["convert", &good, "/tmp/x.bvh", "--fps", "-3"]);
    assert_eq!(out.status.code(), Some(2));
    let path = write(dir.path(), "path.json", "[[0, 0], [100, 0]]");
    for follow in ["-1", "nan", "11"] {
        let out = nemf(&["renavigate", &good, "--path", &path, "--out", "/tmp/never.bvh", &format!("--follow={follow}")]);
        assert_eq!(out.status.code(), Some(2), "--follow {follow}");
        let err = String::from_utf8(out.stderr).unwrap();
        assert!(err.lines().count() == 1 && err.starts_with("error: --follow:"), "{err}");
    }
    for every in ["0", "-2", "x"] {
        let out = nemf(&["inbetween", &good, "--keys", "0,2", "--out", "/tmp/never.bvh", &format!("--root-gradient-every={every}")]);
        assert_eq!(out.status.code(), Some(2), "--root-gradient-every {every}");
        let err = String::from_utf8(out.stderr).unwrap();
        assert!(err.lines().count() == 1 && err.contains("--root-gradient-every"), "{err}");
    }
}

#[test]
fn a_gltf_that_panics_its_reader_is_one_error_line() {
    let dir = tempfile::tempdir().unwrap();
    // Index out of bounds inside gltf-json's validation (issue 15).
    let text =
        r#"{"asset":{"version":"2.0"},"scenes":[{"nodes":[0]}],"nodes":[{"mesh":0}],"meshes":[{"primitives":[{"attributes":{"POSITION":0}}]}],"accessors":[]}"#;
    let p = write(dir.path(), "bad.gltf", text);
    for args in [vec!["info", &p], vec!["fk", &p, "--json"]] {
        let out = nemf(&args);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8(out.stderr).unwrap();
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(err.starts_with(&format!("error: {p}:0:")), "{err}");
    }
}

#[test]
fn mirror_swaps_sides_and_refuses_what_it_cannot_read() {
    let dir = tempfile::tempdir().unwrap();
    let good = dir.path().join("sample.bvh").display().to_string();
    assert_eq!(nemf(&["sample", "--out", &good, "--frames", "30", "--seed", "3"]).status.code(), Some(0));
    let once = dir.path().join("once.bvh").display().to_string();
    let twice = dir.path().join("twice.bvh").display().to_string();
    for (from, to) in [(&good, &once), (&once, &twice)] {
        let out = nemf(&["mirror", from, "--out", to]);
        assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
    }
    let (a, b) = (nemf::io::load_motion(std::path::Path::new(&good), None).unwrap(), nemf::io::load_motion(std::path::Path::new(&once), None).unwrap());
    assert_eq!(a.skeleton.joints.iter().map(|j| &j.name).collect::<Vec<_>>(), b.skeleton.joints.iter().map(|j| &j.name).collect::<Vec<_>>());
    assert!(common::max_position_error(&a, &b) > 1.0, "the mirror changed nothing");
    let c = nemf::io::load_motion(std::path::Path::new(&twice), None).unwrap();
    assert!(common::max_position_error(&a, &c) < 1e-2, "mirrored twice, {} off", common::max_position_error(&a, &c));
    // A rig without legs: one error line naming the file and what is missing, no output.
    let chain = "HIERARCHY\nROOT a\n{\n  OFFSET 0 0 0\n  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n  JOINT b\n  {\n    OFFSET 0 10 0\n    CHANNELS 3 Zrotation Xrotation Yrotation\n    End Site\n    {\n      OFFSET 0 10 0\n    }\n  }\n}\nMOTION\nFrames: 2\nFrame Time: 0.033333\n0 0 0 0 0 0 0 0 0\n0 0 0 0 0 0 0 0 0\n";
    let bad = write(dir.path(), "chain.bvh", chain);
    let never = dir.path().join("never.bvh");
    let out = nemf(&["mirror", &bad, "--out", &never.display().to_string()]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8(out.stderr).unwrap();
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.starts_with(&format!("error: {bad}:0:")) && err.contains("leg"), "{err}");
    assert!(!never.exists());
}

#[test]
fn a_forced_vector_path_the_cpu_lacks_is_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(dir.path(), "walk.bvh", &nemf::motion::bvh::write(&common::walk(5, 30.0), None));
    let run = |v: &str| Command::new(env!("CARGO_BIN_EXE_nemf")).args(["info", &p]).env("NEMF_SIMD", v).output().unwrap();
    let out = run("sse9");
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("NEMF_SIMD=sse9"), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(run("portable").status.success(), "the plain path runs everywhere");
    for path in [nemf::model::kernels::simd::Simd::Avx512, nemf::model::kernels::simd::Simd::Avx2, nemf::model::kernels::simd::Simd::Neon] {
        let out = run(path.name());
        if path.supported() {
            assert!(out.status.success(), "{}: {}", path.name(), String::from_utf8_lossy(&out.stderr));
        } else {
            assert_eq!(out.status.code(), Some(2), "{}", path.name());
            let err = String::from_utf8_lossy(&out.stderr);
            assert!(err.starts_with("error: ") && err.contains(path.name()) && err.lines().count() == 1, "{err}");
        }
    }
}

/// Each subcommand's help says what it takes: the formats and the
/// subcommands of its own.
#[test]
fn help_names_the_formats_and_subcommands() {
    let help = |args: &[&str]| {
        let out = nemf(args);
        assert!(out.status.success(), "{args:?}");
        String::from_utf8_lossy(&out.stdout).into_owned()
    };
    let top = help(&["--help"]);
    for line in ["info", "convert", "fk"] {
        let l = top.lines().find(|l| l.trim_start().starts_with(line)).unwrap_or_else(|| panic!("no `{line}` in --help"));
        assert!(l.contains("BVH") && l.contains("glTF") && l.contains("FBX"), "{l}");
    }
    let bench = top.lines().find(|l| l.trim_start().starts_with("bench")).unwrap();
    let eval = top.lines().find(|l| l.trim_start().starts_with("eval")).unwrap();
    for (line, sub) in [(bench, "bench"), (eval, "eval")] {
        let own = help(&[sub, "--help"]);
        let listed: Vec<&str> = own
            .lines()
            .skip_while(|l| !l.starts_with("Commands:"))
            .skip(1)
            .take_while(|l| l.starts_with("  "))
            .filter_map(|l| l.split_whitespace().next())
            .filter(|c| *c != "help")
            .collect();
        assert!(!listed.is_empty(), "{sub} lists its subcommands");
        for c in listed {
            assert!(line.contains(&format!("`{c}`")), "`nemf --help` line for {sub} names `{c}`: {line}");
        }
    }
    for (cmd, words) in [
        ("info", &["BVH", "glTF", "FBX", "--animation"][..]),
        ("convert", &["BVH", "glTF", "FBX"]),
        ("train-keys", &["key encoder"]),
        ("inbetween", &["--start", "learned", "slerp"]),
    ] {
        let h = help(&[cmd, "--help"]);
        for w in words {
            assert!(h.contains(w), "`nemf {cmd} --help` names {w}");
        }
    }
}

#[test]
fn keys_reduces_a_clip_and_refuses_bad_requests_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let good = dir.path().join("sample.bvh").display().to_string();
    assert_eq!(nemf(&["sample", "--out", &good, "--frames", "60", "--seed", "4"]).status.code(), Some(0));
    let out = nemf(&["keys", &good, "--tolerance", "3", "--json"]);
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let keys: Vec<u64> = v["keys"].as_array().unwrap().iter().map(|k| k.as_u64().unwrap()).collect();
    assert_eq!((keys[0], *keys.last().unwrap()), (0, 59), "{v}");
    assert!(v["mean_err_cm"].as_f64().unwrap() <= 3.0 && v["max_err_cm"].as_f64().is_some(), "{v}");
    for t in ["0", "nan"] {
        let out = nemf(&["keys", &good, "--tolerance", t]);
        assert_eq!(out.status.code(), Some(2), "--tolerance {t}");
        assert!(String::from_utf8_lossy(&out.stderr).contains("--tolerance"), "{}", String::from_utf8_lossy(&out.stderr));
    }
    let one = write(dir.path(), "one.bvh", &nemf::motion::bvh::write(&common::walk(1, 30.0), None));
    let out = nemf(&["keys", &one]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("one.bvh:0:") && err.contains("1 frame"), "{err}");
}

/// `bench renav --json`: the fresh solve and the redrawn path's warm
/// re-solve (the shorter schedule), both near their paths.
#[test]
fn bench_renav_reports_the_redrawn_paths_warm_re_solve() {
    let out = nemf(&["bench", "renav", "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["stages"][0]["iterations"], nemf::edit::renav::RENAV_ITERS);
    assert_eq!(v["edit_iterations"], nemf::edit::renav::RENAV_WARM_ITERS, "{v}");
    for k in ["converged_ms", "edit_converged_ms", "path_err_cm", "edit_path_err_cm"] {
        assert!(v[k].as_f64().is_some_and(|x| x.is_finite() && x > 0.0), "{k}: {v}");
    }
    assert!(v["path_err_cm"].as_f64().unwrap() < 3.0 && v["edit_path_err_cm"].as_f64().unwrap() < 3.0, "{v}");
}
