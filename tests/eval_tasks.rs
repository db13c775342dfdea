//! The task benchmarks (`eval inbetween`, `eval sample`) with the shipped
//! model and feature extractor on clips sampled from the model (tests never
//! read ../shared), plus the FID machinery on known inputs.

use std::process::Command;

use nemf::eval::fid::{self, Extractor};

fn nemf(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_nemf")).args(args).output().expect("run nemf")
}

fn clips(dir: &std::path::Path, n: usize, frames: usize) {
    let prior = nemf::model::prior::Prior::load_default().unwrap();
    for i in 0..n {
        let m = nemf::edit::sample::sample(&prior, frames, 30.0, 100 + i as u64).unwrap();
        nemf::motion::bvh::save(&m, &dir.join(format!("clip{i}.bvh")), None).unwrap();
    }
}

#[test]
fn extractor_features_separate_real_motion_from_noise() {
    let ex = Extractor::load_default().expect("shipped feature extractor");
    let prior = nemf::model::prior::Prior::load_default().unwrap();
    let a: Vec<_> = (0..12).map(|i| nemf::edit::sample::sample(&prior, 128, 30.0, i).unwrap()).collect();
    let fa = ex.features(&a.iter().collect::<Vec<_>>()).unwrap();
    assert_eq!(fa.len(), 24, "two 64-frame windows per 128-frame clip");
    assert_eq!(fa[0].len(), ex.meta.config.feature);
    // Jittered copies (every joint shaken each frame) must sit further from the originals than the originals from themselves.
    let mut rng = 1u64;
    let jittered: Vec<_> = a
        .iter()
        .map(|m| {
            let mut m = m.clone();
            for q in m.rotations.iter_mut() {
                rng = rng.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                let ang = ((rng >> 40) as f32 / (1u64 << 24) as f32 - 0.5) * 0.6;
                *q = (glam::Quat::from_rotation_x(ang) * *q).normalize();
            }
            m
        })
        .collect();
    let fj = ex.features(&jittered.iter().collect::<Vec<_>>()).unwrap();
    let (ma, ca) = fid::stats(&fa);
    let (mj, cj) = fid::stats(&fj);
    let self_fid = fid::frechet(&ma, &ca, &ma, &ca);
    let cross = fid::frechet(&ma, &ca, &mj, &cj);
    assert!(self_fid < 1e-6, "{self_fid}");
    assert!(cross > 0.05, "jitter should move the features: FID {cross}");
    assert!(ex.fid_to_reference(&fa).is_finite());
}

#[test]
fn eval_inbetween_reports_rows_for_every_method_and_gap() {
    let dir = tempfile::tempdir().unwrap();
    clips(dir.path(), 2, 140);
    let d = dir.path().to_str().unwrap();
    let o = nemf(&[
        "eval",
        "inbetween",
        "--data",
        d,
        "--mode",
        "keyframe",
        "--gaps",
        "10,20",
        "--max-windows",
        "2",
        "--iters",
        "30",
        "--root-iters",
        "0",
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let rows = v["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 4);
    for r in rows {
        assert!(["nemf", "slerp"].contains(&r["method"].as_str().unwrap()));
        assert!(r["fid"].as_f64().unwrap().is_finite() && r["fid"].as_f64().unwrap() >= 0.0);
        assert!(r["fs"].as_f64().unwrap() >= 0.0);
        let ci = |k: &str| [r[k][0].as_f64().unwrap(), r[k][1].as_f64().unwrap()];
        let (fid_ci, fs_ci) = (ci("fid_ci"), ci("fs_ci"));
        assert!(fid_ci[0].is_finite() && 0.0 <= fid_ci[0] && fid_ci[0] <= fid_ci[1], "{r}");
        let fid = r["fid"].as_f64().unwrap();
        assert!(fid_ci[0] <= fid + 1e-9 && fid <= fid_ci[1] + 1e-9, "the FID interval holds the estimate: {r}");
        // The mean FS over the windows lies inside its bootstrap interval.
        let fs = r["fs"].as_f64().unwrap();
        assert!(fs_ci[0] <= fs + 1e-9 && fs <= fs_ci[1] + 1e-9, "{r}");
        if r["method"] == "nemf" {
            let (raw, fixed) = (r["key_err_deg_raw"].as_f64().unwrap(), r["key_err_deg"].as_f64().unwrap());
            assert!(fixed <= 0.1 && fixed <= raw + 1e-6, "keys must be hit: {raw} → {fixed}");
        }
    }
    let o = nemf(&["eval", "inbetween", "--data", d, "--mode", "clip", "--gaps", "10", "--max-windows", "1", "--iters", "20", "--root-iters", "0", "--json"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let methods: Vec<&str> = v["rows"].as_array().unwrap().iter().map(|r| r["method"].as_str().unwrap()).collect();
    assert_eq!(methods, ["nemf", "slerp", "inertialization"]);
    // Bad input: exit 2 with the field named.
    for (args, needle) in [
        (vec!["eval", "inbetween", "--data", d, "--mode", "sideways"], "--mode"),
        (vec!["eval", "inbetween", "--data", d, "--gaps", "5,x"], "--gaps"),
        (vec!["eval", "inbetween", "--data", d, "--gaps", "400", "--max-windows", "1"], "--gaps"),
        (vec!["eval", "inbetween", "--data", "/nonexistent-dir"], "/nonexistent-dir"),
        (vec!["eval", "sample", "--n", "1"], "--n"),
    ] {
        let o = nemf(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
    }
}

#[test]
fn eval_sample_reports_fid_diversity_and_fs() {
    let o = nemf(&["eval", "sample", "--n", "12", "--json"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["n"], 12);
    assert!(v["fid"].as_f64().unwrap().is_finite());
    assert!(v["diversity"].as_f64().unwrap() > 0.0, "different seeds give different motions");
    assert!(v["fs"].as_f64().unwrap() >= 0.0);
}

#[test]
fn eval_sample_against_data_measures_the_data_floor_between_clip_halves() {
    let dir = tempfile::tempdir().unwrap();
    clips(dir.path(), 6, 256);
    let o = nemf(&["eval", "sample", "--n", "16", "--data", dir.path().to_str().unwrap(), "--json"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["reference"], "data (clip halves)");
    let (fid, floor) = (v["fid"].as_f64().unwrap(), v["data_fid"].as_f64().unwrap());
    assert!(fid.is_finite() && floor.is_finite() && floor >= 0.0, "{v}");
    // The halves share no clip, so real motion does not score ~0 against itself.
    assert!(floor > 0.01, "{v}");
    assert!(v["data_diversity"].as_f64().unwrap() > 0.0);
    // Clips shorter than a sample: a clear error naming the folder, exit 2.
    let short = tempfile::tempdir().unwrap();
    clips(short.path(), 2, 40);
    let o = nemf(&["eval", "sample", "--n", "4", "--data", short.path().to_str().unwrap(), "--json"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains(short.path().to_str().unwrap()));
}
