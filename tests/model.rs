//! The model end to end on a tiny configuration: training writes resumable,
//! deterministic checkpoints; weights files are checked tensor by tensor.

mod common;

use std::path::Path;

use nemf::model::checkpoint::{self, WeightsError};
use nemf::model::nemf::Config;
use nemf::model::prior::{Prior, PriorError};
use nemf::model::train::{self, TrainArgs, TrainConfig};
use nemf::motion::dataset::{self, WindowConfig};

fn tiny_config() -> TrainConfig {
    let skel = common::humanoid();
    let model = Config {
        joints: skel.len(),
        parents: skel.parents(),
        window: 32,
        z_local: 8,
        z_global: 4,
        enc_channels: vec![4, 4],
        root_channels: vec![8, 8],
        kernel: 4,
        width: 32,
        local_layers: 2,
        global_layers: 1,
        pe_freqs: 7,
    };
    TrainConfig {
        model: Some(model),
        batch: 4,
        frames_per_window: 8,
        lr: 1e-3,
        window: WindowConfig { len: 32, stride: 16, min_len: 8, fps: 30.0 },
        ..Default::default()
    }
}

fn make_data(dir: &Path) {
    let clips: Vec<(String, nemf::motion::Motion)> = (0..12).map(|i| (format!("clip_{i}.bvh"), common::walk(40 + i * 7, 30.0))).collect();
    let refs: Vec<(&str, &nemf::motion::Motion)> = clips.iter().map(|(n, m)| (n.as_str(), m)).collect();
    dataset::write_dir(dir, &refs).unwrap();
}

fn run(data: &Path, out: &Path, resume: bool, epochs: usize) {
    train::train(TrainArgs { data: data.into(), out: out.into(), config: tiny_config(), resume, init: None, run_epochs: Some(epochs) }).unwrap();
}

fn log_rows(out: &Path) -> Vec<Vec<String>> {
    let s = std::fs::read_to_string(out.join("log.csv")).unwrap();
    s.lines().skip(1).map(|l| l.split(',').map(String::from).collect()).collect()
}

#[test]
fn training_is_deterministic_and_resumable() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    make_data(&data);
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    run(&data, &a, false, 2);
    // Same seed, but stopped after one epoch and resumed for the second.
    run(&data, &b, false, 1);
    run(&data, &b, true, 1);
    let (ra, rb) = (log_rows(&a), log_rows(&b));
    assert_eq!(ra.len(), 2);
    assert_eq!(rb.len(), 2);
    assert_eq!(ra[0][2], rb[0][2], "epoch 1 train loss is reproducible");
    assert_eq!(ra[1][2], rb[1][2], "resuming restores weights and optimiser state");
    assert_eq!(std::fs::read_to_string(b.join("latest")).unwrap().trim(), "epoch-0002");
    assert!(!b.join("epoch-0001").exists(), "older checkpoints are pruned");
    // Loss goes down on this easy data.
    let l1: f32 = ra[0][2].parse().unwrap();
    let l2: f32 = ra[1][2].parse().unwrap();
    assert!(l2 < l1, "{l1} → {l2}");

    // The checkpoint loads as a prior and reconstructs a clip.
    let prior = Prior::load(&b.join("epoch-0002")).unwrap();
    let clip = common::walk(50, 30.0);
    let rec = prior.reconstruct_window(&clip, 0, 32).unwrap();
    assert_eq!(rec.frames(), 32);
    assert!(rec.rotations.iter().all(|q| q.is_finite()));
    // Another skeleton is refused with a clear reason.
    let mut other = clip.clone();
    other.skeleton.joints[3].name = "Elbow".into();
    match prior.check(&other) {
        Err(PriorError::Skeleton(msg)) => assert!(msg.contains("Elbow") && msg.contains("UpperArm_L"), "{msg}"),
        r => panic!("expected a skeleton error, got {r:?}"),
    }

    // Bad weights files name the file and the tensor.
    let ck = b.join("epoch-0002");
    let w = ck.join("nemf.safetensors");
    let tensors = checkpoint::read_tensors(&w).unwrap();
    let bad = tmp.path().join("bad");
    std::fs::create_dir_all(&bad).unwrap();
    std::fs::copy(ck.join("nemf.json"), bad.join("nemf.json")).unwrap();
    let mut missing = tensors.clone();
    let gone = "dec.local0.wz.weight".to_string();
    missing.remove(&gone);
    checkpoint::save_tensors(&missing, &bad.join("nemf.safetensors"), false).unwrap();
    match Prior::load(&bad) {
        Err(WeightsError::Missing { path, name }) => {
            assert_eq!(name, gone);
            assert!(path.ends_with("nemf.safetensors"));
        }
        r => panic!("expected a missing-tensor error, got {:?}", r.err()),
    }
    let mut wrong = tensors.clone();
    wrong.insert(gone.clone(), candle_core::Tensor::zeros((3, 3), candle_core::DType::F32, &candle_core::Device::Cpu).unwrap());
    checkpoint::save_tensors(&wrong, &bad.join("nemf.safetensors"), true).unwrap();
    let e = Prior::load(&bad).err().expect("shape error");
    assert!(matches!(&e, WeightsError::Shape { name, .. } if *name == gone), "{e}");
    assert!(e.to_string().contains("[3, 3]"), "{e}");
    let bytes = std::fs::read(&w).unwrap();
    std::fs::write(bad.join("nemf.safetensors"), &bytes[..bytes.len() / 2]).unwrap();
    let e = Prior::load(&bad).err().expect("truncated");
    assert!(matches!(e, WeightsError::Format { .. }), "{e}");
    std::fs::write(bad.join("nemf.json"), "{\"config\": 3}").unwrap();
    let e = Prior::load(&bad).err().expect("bad json");
    assert!(matches!(e, WeightsError::Meta { .. }) && e.to_string().contains("nemf.json"), "{e}");
    // f16 export loads back to the same numbers, to f16 precision.
    let assets = tmp.path().join("assets");
    train::export(&ck, &assets, train::Stem::Nemf).unwrap();
    let p16 = Prior::load(&assets).unwrap();
    let r16 = p16.reconstruct_window(&clip, 0, 32).unwrap();
    let err = common::max_position_error(&rec, &r16);
    assert!(err < 0.5, "f16 weights move joints by {err}");
}

/// `gmp_input_noise` perturbs the predictor's training inputs: a run with
/// noise differs from one without and is as reproducible.
#[test]
fn predictor_training_with_input_noise_is_reproducible() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    make_data(&data);
    let skel = common::humanoid();
    let gmp = nemf::model::gmp::GmpConfig { joints: skel.len(), parents: skel.parents(), skel_channels: vec![2], conv_channels: vec![8], kernel: 5 };
    let loss = |name: &str, noise: f32| {
        let out = tmp.path().join(name);
        let config = TrainConfig { gmp: Some(gmp.clone()), gmp_input_noise: noise, ..tiny_config() };
        train::train_gmp(TrainArgs { data: data.clone(), out: out.clone(), config, resume: false, init: None, run_epochs: Some(1) }).unwrap();
        log_rows(&out)[0][2].clone()
    };
    let (plain, noisy, again) = (loss("plain", 0.0), loss("noisy", 0.05), loss("again", 0.05));
    assert_ne!(plain, noisy, "the noise changed nothing");
    assert_eq!(noisy, again, "noisy training is not reproducible");
}

/// `gmp_reversed`: every training clip is also played backwards (twice the
/// training windows, the validation windows as they were), and a run with it
/// trains on them.
#[test]
fn predictor_training_can_add_every_clip_played_backwards() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    make_data(&data);
    let wcfg = tiny_config().window;
    let plain = nemf::model::data::prepare(&data, &wcfg, None).unwrap();
    let reversed = nemf::model::data::Augment { reversed: true, mirrored: false };
    let both = nemf::model::data::prepare_with(&data, &wcfg, None, reversed).unwrap();
    // These clips' figure has no arms: mirroring them is refused, naming a clip.
    let mirrored = nemf::model::data::Augment { reversed: false, mirrored: true };
    let err = nemf::model::data::prepare_with(&data, &wcfg, None, mirrored).err().expect("an armless figure cannot be mirrored").to_string();
    assert!(err.starts_with("cannot mirror the training clips: ") && err.contains(".bvh") && err.contains("arm"), "{err}");
    assert_eq!(both.train.count(), 2 * plain.train.count());
    assert_eq!(both.val.count(), plain.val.count());
    assert_eq!(both.train_clips, plain.train_clips);
    let n = plain.train.x.len();
    assert_eq!(&both.train.x[..n], &plain.train.x[..], "the clips as they were come first");
    assert_ne!(&both.train.x[n..], &plain.train.x[..], "the added windows are other motion");
    let skel = common::humanoid();
    let gmp = nemf::model::gmp::GmpConfig { joints: skel.len(), parents: skel.parents(), skel_channels: vec![2], conv_channels: vec![8], kernel: 5 };
    let out = tmp.path().join("rev");
    let config = TrainConfig { gmp: Some(gmp), gmp_reversed: true, ..tiny_config() };
    train::train_gmp(TrainArgs { data: data.clone(), out: out.clone(), config, resume: false, init: None, run_epochs: Some(1) }).unwrap();
    assert_eq!(log_rows(&out).len(), 1);
    // The VAE's `reversed` takes the same clips: twice the steps per epoch.
    let steps = |name: &str, reversed: bool| {
        let out = tmp.path().join(name);
        let config = TrainConfig { reversed, ..tiny_config() };
        train::train(TrainArgs { data: data.clone(), out: out.clone(), config, resume: false, init: None, run_epochs: Some(1) }).unwrap();
        log_rows(&out)[0][1].parse::<usize>().unwrap()
    };
    let (rev, plain) = (steps("vae_rev", true), steps("vae_plain", false));
    assert!(rev + 1 >= 2 * plain && rev <= 2 * plain, "{rev} steps with the clips played backwards too, {plain} without");
}
