//! Fuzz target: `nemf::readers::fbx`, the FBX reader the CLI and the studio
//! use (ufbx's C code: build it with the sanitizer, see run.sh).
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = nemf::readers::fbx(data, "fuzz-input");
});
