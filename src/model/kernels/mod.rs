//! The hand-written SIMD kernels in one place, each with its reference test
//! against the plain version: which vector path runs (`simd`, `NEMF_SIMD`),
//! packed f32 products (`sgemm`: AVX-512, AVX2 + FMA and NEON), bf16
//! products (`bf16gemm`), 16-bit integer products for the AVX2 path
//! (`i16gemm`) and Intel AMX tiles (`amx`). The hand-written
//! candle ops built on them (`fastdec`, `fastgmp`, `fk`, `ops`) stay with
//! the networks they run.

pub mod amx;
pub mod bf16gemm;
pub mod i16gemm;
pub mod reduced;
pub mod sgemm;
pub mod simd;
