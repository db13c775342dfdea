//! Fuzz target: `nemf::readers::weights`, the reader the CLI and the studio use
//! (against a Mixamo-style skeleton and a few model-like variables).
#![no_main]

use std::sync::LazyLock;

static CX: LazyLock<nemf::readers::Context> = LazyLock::new(|| {
    let rig = nemf::readers::bvh(include_bytes!("../fixtures/mixamo.bvh"), "mixamo.bvh").expect("fixture parses");
    nemf::readers::Context::new(rig.skeleton)
});

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = nemf::readers::read(nemf::readers::Kind::Weights, data, "fuzz-input", &CX);
});
