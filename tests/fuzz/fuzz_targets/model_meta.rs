//! Fuzz target: `nemf::readers::model_meta`, the reader the CLI and the studio use.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = nemf::readers::model_meta(data, "fuzz-input");
});
