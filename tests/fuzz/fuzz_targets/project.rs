//! Fuzz target: `nemf::readers::project`, the reader the CLI and the studio use.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = nemf::readers::project(data, "fuzz-input");
});
