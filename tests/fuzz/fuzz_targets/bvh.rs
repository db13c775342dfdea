//! Fuzz target: `nemf::readers::bvh`, the reader the CLI and the studio use.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = nemf::readers::bvh(data, "fuzz-input");
});
