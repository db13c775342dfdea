//! Fuzz target: `nemf::readers::gltf`, the reader the CLI and the studio use.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = nemf::readers::gltf(data, "fuzz-input");
});
