//! Replays the fuzzers' corpus and every crash they found (tests/fuzz) through
//! the same readers, on the stable toolchain: each input is read or refused
//! with one line naming the file — never a panic. The fuzzing itself runs
//! with cargo-fuzz on nightly (tests/fuzz/README.md); this keeps what it
//! found fixed.

mod common;

use std::path::{Path, PathBuf};

use nemf::readers::{self, Context, Kind};

fn fuzz_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fuzz")
}

fn context() -> Context {
    let rig = readers::bvh(&std::fs::read(fuzz_dir().join("fixtures/mixamo.bvh")).unwrap(), "mixamo.bvh").unwrap();
    Context::new(rig.skeleton)
}

fn inputs(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir).map(|r| r.flatten().map(|e| e.path()).filter(|p| p.is_file()).collect()).unwrap_or_default();
    v.sort();
    v
}

/// Reads every input of `kind` from `sub` (corpus or regressions); the
/// number read.
fn replay(kind: Kind, sub: &str, cx: &Context) -> usize {
    let files = inputs(&fuzz_dir().join(sub).join(kind.name()));
    for f in &files {
        let bytes = std::fs::read(f).unwrap();
        let name = format!("{}/{}", kind.name(), f.file_name().unwrap().to_string_lossy());
        let out = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| readers::read(kind, &bytes, &name, cx)));
        match out {
            Err(_) => panic!("{kind:?} reader panicked on {}", f.display()),
            Ok(Err(msg)) => {
                assert!(msg.starts_with(&name), "{kind:?}: the error does not name the file: {msg}");
                assert!(!msg.contains('\n'), "{kind:?}: a multi-line error for {}: {msg}", f.display());
            }
            Ok(Ok(())) => {}
        }
    }
    files.len()
}

#[test]
fn every_corpus_and_regression_input_is_read_or_refused_by_name() {
    let cx = context();
    for kind in Kind::ALL {
        let n = replay(kind, "corpus", &cx);
        assert!(n > 0, "no corpus for the {} fuzz target", kind.name());
        replay(kind, "regressions", &cx);
    }
}

/// The fuzzer's 126 kB FBX whose array asks ufbx for 3.96 GB: refused by
/// the memory bound that scales with the file, before anything that size
/// is allocated (unbounded, ufbx took the allocation and failed later).
#[test]
fn an_fbx_declaring_a_huge_array_is_refused_before_it_is_allocated() {
    let bytes = std::fs::read(fuzz_dir().join("regressions/fbx/oom-huge-array.fbx")).unwrap();
    let e = readers::read(Kind::Fbx, &bytes, "fbx/oom-huge-array.fbx", &context()).unwrap_err();
    assert!(e.starts_with("fbx/oom-huge-array.fbx:0:") && e.contains("Memory limit exceeded"), "{e}");
}

/// The fuzzer's 8.7 kB FBX whose take over a rest pose lasts 3 000 001
/// frames: refused for its size (it was sampled, seconds of work into
/// hundreds of megabytes).
#[test]
fn a_tiny_fbx_declaring_a_take_of_hours_is_refused_at_once() {
    let bytes = std::fs::read(fuzz_dir().join("regressions/fbx/timeout-long-empty-take.fbx")).unwrap();
    let e = readers::read(Kind::Fbx, &bytes, "fbx/timeout-long-empty-take.fbx", &context()).unwrap_err();
    assert!(e.contains("3000001 frames") && e.contains("from a file of 8779 bytes"), "{e}");
}

/// The crash that opened the fuzzing issue: gltf-json's validation indexes
/// out of bounds; the reader says the file is malformed.
#[test]
fn the_170_byte_gltf_is_refused_without_a_panic() {
    let bytes = std::fs::read(fuzz_dir().join("regressions/gltf/issue15-mesh-accessor.gltf")).unwrap();
    let err = readers::gltf(&bytes, "issue15.gltf").unwrap_err();
    assert!(err.starts_with("issue15.gltf:0: not a valid glTF file"), "{err}");
}

/// Writes the seed inputs (and the joint-map fixture) from synthetic clips
/// and the shipped model's files: `cargo test --release --test fuzz_corpus
/// -- --ignored write_seeds`. The fuzzers grow the corpus from these.
#[test]
#[ignore]
fn write_seeds() {
    use nemf::app::document::{self, Document};
    use nemf::edit::inbetween::Key;
    let dir = fuzz_dir();
    let put = |kind: &str, name: &str, bytes: &[u8]| {
        let d = dir.join("corpus").join(kind);
        std::fs::create_dir_all(&d).unwrap();
        std::fs::write(d.join(name), bytes).unwrap();
    };
    let prior = nemf::model::prior::Prior::load_default().unwrap();
    let bandai = nemf::edit::sample::sample(&prior, 3, 30.0, 7).unwrap();
    let mixamo = nemf::rig::synth::foreign(&bandai, nemf::rig::synth::Style::Mixamo);
    std::fs::create_dir_all(dir.join("fixtures")).unwrap();
    std::fs::write(dir.join("fixtures/mixamo.bvh"), nemf::motion::bvh::write(&mixamo, None)).unwrap();
    let walk = common::walk(4, 30.0);
    put("bvh", "seed-humanoid.bvh", nemf::motion::bvh::write(&walk, None).as_bytes());
    put("bvh", "seed-bandai.bvh", nemf::motion::bvh::write(&bandai, None).as_bytes());
    put("bvh", "seed-mixamo-xyz.bvh", nemf::motion::bvh::write(&mixamo, Some(nemf::motion::rotation::EulerOrder::parse("XYZ").unwrap())).as_bytes());
    put("gltf", "seed-humanoid.glb", &nemf::io::gltf::to_glb(&walk, 1.0).unwrap());
    put("gltf", "seed-mixamo.glb", &nemf::io::gltf::to_glb(&nemf::rig::synth::foreign(&common::walk(2, 30.0), nemf::rig::synth::Style::Plain), 1.0).unwrap());
    use common::fbx::{Extras, ascii};
    put("fbx", "seed-humanoid.fbx", ascii(&[("Take", &walk)], Extras::default()).as_bytes());
    put(
        "fbx",
        "seed-two-takes-skinned.fbx",
        ascii(&[("Idle", &walk), ("Run", &common::walk(3, 30.0))], Extras { skinned_mesh: true, ..Default::default() }).as_bytes(),
    );
    put(
        "fbx",
        "seed-armature.fbx",
        ascii(&[("Take", &walk)], Extras { armature: Some(glam::Vec3::new(5.0, 0.0, 1.0)), armature_scale: 0.01, unit_scale: 100.0, ..Default::default() })
            .as_bytes(),
    );
    let mut doc = Document::default();
    doc.add_clip("walk".into(), None, walk.clone());
    doc.keys = vec![Key::full(0), Key::full(3)];
    doc.path = vec![[0.0, 0.0], [50.0, 20.0]];
    put("project", "seed-walk.nemf.json", document::to_json(&doc).as_bytes());
    let assets = nemf::model::checkpoint::default_assets();
    for f in ["nemf.json", "gmp.json", "latent.json"] {
        put("model_meta", f, &std::fs::read(assets.join(f)).unwrap());
    }
    let vars = readers::weights_template();
    let tensors = nemf::model::checkpoint::varmap_tensors(&vars);
    let tmp = tempfile::tempdir().unwrap();
    for (name, f16) in [("seed-f32.safetensors", false), ("seed-f16.safetensors", true)] {
        nemf::model::checkpoint::save_tensors(&tensors, &tmp.path().join(name), f16).unwrap();
        put("weights", name, &std::fs::read(tmp.path().join(name)).unwrap());
    }
    put("renav_path", "seed-arc.json", b"[[0, 0], [100, 0], [180, 60], [200, 150]]");
    let map = nemf::rig::JointMap::detect(&mixamo.skeleton).to_json(&mixamo.skeleton);
    put("joint_map", "seed-mixamo.json", serde_json::to_string_pretty(&map).unwrap().as_bytes());
}
