//! Fuzz target: `nemf::readers::renav_path`, the reader the CLI and the studio use.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = nemf::readers::renav_path(data, "fuzz-input");
});
