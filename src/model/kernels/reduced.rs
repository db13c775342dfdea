//! A map's copy for [`crate::model::fastdec::Precision::Fast`] products, in
//! the arithmetic the chosen vector path has: bf16 operands where the CPU
//! has AVX512_BF16 (`bf16gemm`), 16-bit integer operands on the AVX2 path
//! (`i16gemm`). Both keep every sum exact enough to stand in for f32 in
//! decodes and optimisation steps alike (docs/results.md, "Decoding
//! precision"); the callers need not know which one runs.

use super::bf16gemm::{self, PackedBf16};
use super::i16gemm::{self, PackedI16};

/// Whether this path has a reduced arithmetic (else Fast runs f32).
pub fn available() -> bool {
    bf16gemm::available() || i16gemm::available()
}

pub enum Reduced {
    Bf16(PackedBf16),
    Int16(PackedI16),
}

impl Reduced {
    /// W (n_out × n_in) in the path's reduced arithmetic, skipping a tile's
    /// zero inputs where `relu_inputs`; None where the path has none (f32
    /// runs then).
    pub fn new(w: &[f32], n_out: usize, n_in: usize, relu_inputs: bool) -> Option<Self> {
        if bf16gemm::available() {
            let p = PackedBf16::new(w, n_out, n_in);
            Some(Reduced::Bf16(if relu_inputs { p.skipping_zero_inputs() } else { p }))
        } else if i16gemm::available() {
            let p = PackedI16::new(w, n_out, n_in);
            Some(Reduced::Int16(if relu_inputs { p.skipping_zero_inputs() } else { p }))
        } else {
            None
        }
    }

    /// (n_in, n_out).
    pub fn dims(&self) -> (usize, usize) {
        match self {
            Reduced::Bf16(p) => (p.n_in, p.n_out),
            Reduced::Int16(p) => (p.n_in, p.n_out),
        }
    }

    /// y (m × n_out) (+)= x (m × n_in) · Wᵀ on the calling thread.
    pub fn apply(&self, y: &mut [f32], accumulate: bool, x: &[f32], m: usize) {
        match self {
            Reduced::Bf16(p) => p.apply(y, accumulate, x, m),
            Reduced::Int16(p) => p.apply(y, accumulate, x, m),
        }
    }

    /// [`Reduced::apply`] for a few rows, the columns split over two cores.
    pub fn apply_small(&self, y: &mut [f32], accumulate: bool, x: &[f32], m: usize) {
        match self {
            Reduced::Bf16(p) => p.apply_small(y, accumulate, x, m),
            Reduced::Int16(p) => p.apply_small(y, accumulate, x, m),
        }
    }
}
