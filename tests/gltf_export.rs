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

/// Runs the Khronos validator; `None` when it is not installed here.
fn validate(path: &Path) -> Option<serde_json::Value> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let modules = root.join(".ci/validator/node_modules");
    if !modules.join("gltf-validator").exists() {
        return None;
    }
    let out = Command::new("node").arg(root.join(".ci/gltf-validate.js")).arg(path).env("NODE_PATH", &modules).output().ok()?;
    Some(serde_json::from_slice(&out.stdout).unwrap_or_else(|_| panic!("validator said: {}", String::from_utf8_lossy(&out.stderr))))
}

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
