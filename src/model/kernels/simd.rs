//! Which vector path the hand-written kernels take: the fastest this CPU
//! has, or the one `NEMF_SIMD=avx512|avx2|neon|portable` forces — so a
//! machine with AVX-512 can measure the laptop path. A forced path the CPU
//! lacks is an error ([`select`], checked by the CLI at start) rather than
//! an illegal instruction; inside the library such a request falls back to
//! the best path there is.

use std::sync::OnceLock;

/// A vector path of the packed f32 kernels (`sgemm`). AVX-512 also
/// enables the bf16 and AMX kernels where the CPU has them.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Simd {
    Avx512,
    Avx2,
    Neon,
    /// No hand-written kernel: the `gemm` crate's products.
    Portable,
}

impl Simd {
    pub fn name(self) -> &'static str {
        match self {
            Simd::Avx512 => "avx512",
            Simd::Avx2 => "avx2",
            Simd::Neon => "neon",
            Simd::Portable => "portable",
        }
    }

    fn parse(s: &str) -> Option<Simd> {
        [Simd::Avx512, Simd::Avx2, Simd::Neon, Simd::Portable].into_iter().find(|p| p.name() == s.trim().to_ascii_lowercase())
    }

    /// Whether this CPU can run the path.
    pub fn supported(self) -> bool {
        match self {
            Simd::Portable => true,
            #[cfg(target_arch = "x86_64")]
            Simd::Avx512 => std::arch::is_x86_feature_detected!("avx512f"),
            #[cfg(target_arch = "x86_64")]
            Simd::Avx2 => std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma"),
            #[cfg(target_arch = "aarch64")]
            Simd::Neon => std::arch::is_aarch64_feature_detected!("neon"),
            #[allow(unreachable_patterns)]
            _ => false,
        }
    }

    /// The fastest path this CPU has.
    pub fn best() -> Simd {
        [Simd::Avx512, Simd::Avx2, Simd::Neon].into_iter().find(|p| p.supported()).unwrap_or(Simd::Portable)
    }
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SimdError {
    #[error("NEMF_SIMD={0}: expected avx512, avx2, neon or portable")]
    Unknown(String),
    #[error("NEMF_SIMD={0}: this CPU does not have {0} (it has: {1})")]
    Unsupported(&'static str, String),
}

/// The path `request` (the value of `NEMF_SIMD`, None: unset) asks for.
pub fn choose(request: Option<&str>) -> Result<Simd, SimdError> {
    let Some(r) = request.filter(|r| !r.trim().is_empty()) else { return Ok(Simd::best()) };
    let p = Simd::parse(r).ok_or_else(|| SimdError::Unknown(crate::escape_controls(r)))?;
    if !p.supported() {
        let have: Vec<&str> = [Simd::Avx512, Simd::Avx2, Simd::Neon, Simd::Portable].into_iter().filter(|p| p.supported()).map(Simd::name).collect();
        return Err(SimdError::Unsupported(p.name(), have.join(", ")));
    }
    Ok(p)
}

/// [`choose`] for this process's `NEMF_SIMD`.
pub fn select() -> Result<Simd, SimdError> {
    choose(std::env::var("NEMF_SIMD").ok().as_deref())
}

/// Whether the bf16 kernels run: on the AVX-512 path of a CPU with AVX512_BF16.
pub fn bf16() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        level() == Simd::Avx512 && std::arch::is_x86_feature_detected!("avx512bf16")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Whether the 16-bit integer kernels run (`i16gemm`, the AVX2 path's
/// counterpart of the bf16 products).
pub fn int16() -> bool {
    level() == Simd::Avx2
}

/// The path every kernel of this process takes (chosen once).
pub fn level() -> Simd {
    static LEVEL: OnceLock<Simd> = OnceLock::new();
    *LEVEL.get_or_init(|| select().unwrap_or_else(|_| Simd::best()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_request_is_honoured_checked_or_refused() {
        assert_eq!(choose(None), Ok(Simd::best()));
        assert_eq!(choose(Some("")), Ok(Simd::best()));
        assert_eq!(choose(Some("portable")), Ok(Simd::Portable));
        assert_eq!(choose(Some(" AVX2 ")).is_ok(), Simd::Avx2.supported());
        assert!(matches!(choose(Some("sse9")), Err(SimdError::Unknown(s)) if s == "sse9"));
        for p in [Simd::Avx512, Simd::Avx2, Simd::Neon] {
            match choose(Some(p.name())) {
                Ok(got) => assert!(got == p && p.supported()),
                Err(e) => {
                    assert!(!p.supported());
                    assert!(e.to_string().contains(p.name()), "{e}");
                }
            }
        }
        assert!(Simd::best().supported());
    }
}
