//! Intel AMX tile products for the bf16 decodes and optimisation steps
//! ([`super::bf16gemm`]).
//! Where a CPU has AMX-BF16 (Sapphire Rapids and later), one `tdpbf16ps`
//! multiplies a 16 × 32 bf16 tile by a 32 × 16 one into 16 × 16 f32 sums:
//! 8192 multiply-adds per instruction against `vdpbf16ps`'s 32 (measured
//! here: ~500 GFLOP/s a core against ~90 for the vector kernel, its tile
//! loads being the limit; the instruction alone runs at 2.5 TFLOP/s). The operands are the same
//! bf16 values as the vector kernel's and the sums are f32, so the two differ
//! only in the order of their additions (tested in `bf16gemm`).
//!
//! The weight panels of [`super::bf16gemm::PackedBf16`] already have the
//! tile unit's B layout (for each pair of input depths, 16 columns × 2
//! values in 64 bytes), so a B tile is 16 consecutive pair rows of one
//! panel half, read with the panel's 128-byte stride.
//!
//! Linux hands out the tile registers' 8 KB of state only on request
//! (`arch_prctl(ARCH_REQ_XCOMP_PERM, XFEATURE_XTILEDATA)`, once per
//! process); without the grant the first tile instruction faults, so
//! [`available`] asks for it before saying yes. `NEMF_AMX=off` turns the
//! path off (to compare with the vector kernel).

use std::sync::OnceLock;

/// Whether AMX-TILE and AMX-BF16 are there and this process may use them.
pub fn available() -> bool {
    static OK: OnceLock<bool> = OnceLock::new();
    *OK.get_or_init(detect)
}

#[cfg(all(target_arch = "x86_64", target_os = "linux"))]
fn detect() -> bool {
    if std::env::var("NEMF_AMX").is_ok_and(|v| matches!(v.trim(), "off" | "0" | "no")) {
        return false;
    }
    use std::arch::x86_64::__cpuid_count;
    if __cpuid_count(0, 0).eax < 7 {
        return false;
    }
    let edx = __cpuid_count(7, 0).edx;
    let (bf16, tile) = (edx >> 22 & 1 == 1, edx >> 24 & 1 == 1);
    bf16 && tile && super::simd::bf16() && request_tile_state()
}

#[cfg(not(all(target_arch = "x86_64", target_os = "linux")))]
fn detect() -> bool {
    false
}

/// Asks Linux for the tile data state; true when granted (kernels before
/// 5.16 answer EINVAL: no AMX for user code there).
#[cfg(all(target_arch = "x86_64", target_os = "linux"))]
fn request_tile_state() -> bool {
    const SYS_ARCH_PRCTL: i64 = 158;
    const ARCH_REQ_XCOMP_PERM: i64 = 0x1023;
    const XFEATURE_XTILEDATA: i64 = 18;
    let ret: i64;
    // SAFETY: arch_prctl(ARCH_REQ_XCOMP_PERM, n) reads and writes no user
    // memory; it only records a permission for this process. The `syscall`
    // instruction overwrites rcx and r11, declared as clobbered.
    unsafe {
        std::arch::asm!(
            "syscall",
            inlateout("rax") SYS_ARCH_PRCTL => ret,
            in("rdi") ARCH_REQ_XCOMP_PERM,
            in("rsi") XFEATURE_XTILEDATA,
            lateout("rcx") _,
            lateout("r11") _,
            options(nostack),
        );
    }
    ret == 0
}

/// Rows per block: two A tiles of 16 rows.
pub const MB: usize = 32;

/// The tile configuration: palette 1, all eight tiles 16 rows × 64 bytes
/// (tmm0–3 the 2 × 2 f32 sums, tmm4–5 two row tiles of x, tmm6–7 the two
/// halves of a weight panel).
#[cfg(target_arch = "x86_64")]
#[repr(C, align(64))]
struct Config([u8; 64]);

#[cfg(target_arch = "x86_64")]
impl Config {
    fn new() -> Self {
        Self::with_rows(16)
    }

    /// The sums (tmm0–3) and row tiles (tmm4–5) `rows` ≤ 16 rows high; the
    /// weight tiles (tmm6–7) 16 pair rows.
    fn with_rows(rows: u8) -> Self {
        let mut c = [0u8; 64];
        c[0] = 1;
        for t in 0..8 {
            c[16 + 2 * t..18 + 2 * t].copy_from_slice(&64u16.to_le_bytes());
            c[48 + t] = if t >= 6 { 16 } else { rows };
        }
        Config(c)
    }
}

/// Where a panel's sums are loaded from and stored to: y itself when the
/// tiles cover exactly the panel's rows and 32 columns, otherwise the
/// scratch tile (rows of 32 f32), filled from y's `rows` × `cols` values
/// first when `accumulate`. Returns the address and row stride in bytes.
///
/// # Safety
/// `y` points at `rows` rows (stride `ldy`) holding columns p·32 ..
/// p·32 + cols; `scratch` holds `rows` · 32 values.
#[cfg(target_arch = "x86_64")]
#[allow(clippy::too_many_arguments)]
unsafe fn stage_in(y: *mut f32, ldy: usize, p: usize, rows: usize, cols: usize, direct: bool, accumulate: bool, scratch: &mut [f32]) -> (*mut u8, usize) {
    if direct {
        // SAFETY: column p·32 of y's first row exists (`# Safety`).
        return (unsafe { y.add(p * 32) } as *mut u8, ldy * 4);
    }
    debug_assert!(scratch.len() >= rows * 32 && cols <= 32);
    if accumulate {
        for r in 0..rows {
            // SAFETY: row r of y holds `cols` values from column p·32, and
            // scratch row r 32 (`# Safety`).
            unsafe { std::ptr::copy_nonoverlapping(y.add(r * ldy + p * 32), scratch.as_mut_ptr().add(r * 32), cols) };
        }
    }
    (scratch.as_mut_ptr() as *mut u8, 128)
}

/// The scratch tile's `rows` × `cols` sums back into y (the other half of
/// [`stage_in`] for a panel that was not direct).
///
/// # Safety
/// As [`stage_in`].
#[cfg(target_arch = "x86_64")]
unsafe fn stage_out(y: *mut f32, ldy: usize, p: usize, rows: usize, cols: usize, scratch: &[f32]) {
    debug_assert!(scratch.len() >= rows * 32 && cols <= 32);
    for r in 0..rows {
        // SAFETY: as in `stage_in`.
        unsafe { std::ptr::copy_nonoverlapping(scratch.as_ptr().add(r * 32), y.add(r * ldy + p * 32), cols) };
    }
}

/// y (+)= x · Wᵀ for `rows` ≤ 16 rows (an optimisation step's keys): tiles
/// configured `rows` high, so nothing is padded, and one row tile against
/// both halves of each panel (two sums, three loads a depth step). Layout
/// and rules as [`block`]; a partial last panel goes through a scratch tile.
///
/// # Safety
/// As [`block`], with `xq` holding `rows · q` pairs and `y` `rows` rows;
/// 1 ≤ rows ≤ 16.
#[cfg(target_arch = "x86_64")]
#[allow(clippy::too_many_arguments)]
pub unsafe fn few(xq: &[u32], q: usize, panels: &[u16], n_out: usize, y: *mut f32, ldy: usize, rows: usize, accumulate: bool) {
    let np = n_out.div_ceil(32);
    debug_assert!((1..=16).contains(&rows) && q > 0 && q.is_multiple_of(16) && xq.len() >= rows * q && panels.len() >= np * q * 64);
    let cfg = Config::with_rows(rows as u8);
    let (sa, sb) = (q * 4, 128usize);
    // SAFETY: as in `block`: the grant is there (`# Safety`); x tile loads
    // read `rows` rows of 64 bytes at byte offset 64·k < 4q; weight tiles 16
    // pair rows of one panel; y's tiles are `rows` rows × 16 f32 inside the
    // panel's 32 columns, or in the scratch tile whose `cols` existing
    // columns are copied.
    unsafe {
        std::arch::asm!("ldtilecfg [{0}]", in(reg) cfg.0.as_ptr(), options(nostack, readonly));
        let mut scratch = [0f32; 16 * 32];
        for p in 0..np {
            let cols = (n_out - p * 32).min(32);
            let w = panels.as_ptr().add(p * q * 64) as *const u8;
            let (y0, sy) = stage_in(y, ldy, p, rows, cols, cols == 32, accumulate, &mut scratch);
            std::arch::asm!(
                "test {acc}, {acc}",
                "jz 3f",
                "tileloadd tmm0, [{y0} + {sy}*1]",
                "tileloadd tmm1, [{y0} + {sy}*1 + 64]",
                "jmp 2f",
                "3:",
                "tilezero tmm0",
                "tilezero tmm1",
                "2:",
                "tileloadd tmm4, [{a0} + {sa}*1]",
                "tileloadd tmm6, [{w} + {sb}*1]",
                "tileloadd tmm7, [{w} + {sb}*1 + 64]",
                "tdpbf16ps tmm0, tmm4, tmm6",
                "tdpbf16ps tmm1, tmm4, tmm7",
                "add {a0}, 64",
                "add {w}, 2048",
                "dec {k}",
                "jnz 2b",
                "tilestored [{y0} + {sy}*1], tmm0",
                "tilestored [{y0} + {sy}*1 + 64], tmm1",
                acc = in(reg) accumulate as usize,
                a0 = inout(reg) xq.as_ptr() => _,
                w = inout(reg) w => _,
                k = inout(reg) q / 16 => _,
                sa = in(reg) sa,
                sb = in(reg) sb,
                y0 = in(reg) y0,
                sy = in(reg) sy,
                options(nostack),
            );
            if cols < 32 {
                stage_out(y, ldy, p, rows, cols, &scratch);
            }
        }
        std::arch::asm!("tilerelease", options(nostack, nomem));
    }
}

/// y (+)= x · Wᵀ for one block of `MB` rows and `n_out` columns: the
/// block's rows already in bf16 pairs (`xq`, row r at `xq[r·q ..]`, q pairs
/// a row, q a multiple of 16) and the ⌈n_out/32⌉ weight panels of
/// [`super::bf16gemm::PackedBf16`] (q pair rows × 64 values each; columns
/// past n_out are zero). Only the first `rows` ≤ `MB` rows of y are written
/// (rows past them in `xq` are read but their results dropped); a last
/// panel of fewer than 32 columns, and every panel of a short block, goes
/// through a 32 × 32 scratch tile so nothing outside those rows and columns
/// is written.
///
/// # Safety
/// * [`available`] returned true.
/// * `xq` holds `MB · q` pairs; `panels` holds ⌈n_out/32⌉ · q · 64 values;
///   q > 0 and q % 16 == 0.
/// * `y` points at `rows` ≤ `MB` rows of at least `n_out` writable f32s,
///   row r at `y + r·ldy`, not overlapping `xq` or `panels`.
#[cfg(target_arch = "x86_64")]
#[allow(clippy::too_many_arguments)]
pub unsafe fn block(xq: &[u32], q: usize, panels: &[u16], n_out: usize, y: *mut f32, ldy: usize, rows: usize, accumulate: bool) {
    let np = n_out.div_ceil(32);
    debug_assert!(q > 0 && q.is_multiple_of(16) && xq.len() >= MB * q && panels.len() >= np * q * 64 && rows <= MB);
    let cfg = Config::new();
    let (sa, sb) = (q * 4, 128usize);
    // SAFETY: the tile instructions need the grant `available` obtained
    // (`# Safety`). Every tile load reads 16 rows of 64 bytes: x from rows
    // 0..16 or 16..32 at byte offset 64·k < 4q, a weight tile from pair rows
    // 16k..16k+16 of one panel (q rows of 128 bytes); y's tiles are 16 rows ×
    // 16 f32 inside the block's MB rows and a whole panel's 32 columns, or in
    // the scratch tile (MB rows of 128 bytes), of which the `rows` rows and
    // `cols` columns that exist in y are copied. Compiled
    // code never uses tmm0–7; each asm block leaves no tile state that a
    // later one relies on except the configuration, loaded first and
    // released last.
    unsafe {
        std::arch::asm!("ldtilecfg [{0}]", in(reg) cfg.0.as_ptr(), options(nostack, readonly));
        let a0 = xq.as_ptr() as *const u8;
        let a1 = a0.add(16 * sa);
        // The scratch tile for a partial last panel or a short block (MB rows × 32 f32).
        let mut scratch = [0f32; MB * 32];
        for p in 0..np {
            let cols = (n_out - p * 32).min(32);
            let w = panels.as_ptr().add(p * q * 64) as *const u8;
            let direct = cols == 32 && rows == MB;
            let (y0, sy) = stage_in(y, ldy, p, rows, cols, direct, accumulate, &mut scratch);
            let y1 = y0.add(16 * sy);
            std::arch::asm!(
                "test {acc}, {acc}",
                "jz 3f",
                "tileloadd tmm0, [{y0} + {sy}*1]",
                "tileloadd tmm1, [{y0} + {sy}*1 + 64]",
                "tileloadd tmm2, [{y1} + {sy}*1]",
                "tileloadd tmm3, [{y1} + {sy}*1 + 64]",
                "jmp 2f",
                "3:",
                "tilezero tmm0",
                "tilezero tmm1",
                "tilezero tmm2",
                "tilezero tmm3",
                "2:",
                "tileloadd tmm4, [{a0} + {sa}*1]",
                "tileloadd tmm5, [{a1} + {sa}*1]",
                "tileloadd tmm6, [{w} + {sb}*1]",
                "tileloadd tmm7, [{w} + {sb}*1 + 64]",
                "tdpbf16ps tmm0, tmm4, tmm6",
                "tdpbf16ps tmm1, tmm4, tmm7",
                "tdpbf16ps tmm2, tmm5, tmm6",
                "tdpbf16ps tmm3, tmm5, tmm7",
                "add {a0}, 64",
                "add {a1}, 64",
                "add {w}, 2048",
                "dec {k}",
                "jnz 2b",
                "tilestored [{y0} + {sy}*1], tmm0",
                "tilestored [{y0} + {sy}*1 + 64], tmm1",
                "tilestored [{y1} + {sy}*1], tmm2",
                "tilestored [{y1} + {sy}*1 + 64], tmm3",
                acc = in(reg) accumulate as usize,
                a0 = inout(reg) a0 => _,
                a1 = inout(reg) a1 => _,
                w = inout(reg) w => _,
                k = inout(reg) q / 16 => _,
                sa = in(reg) sa,
                sb = in(reg) sb,
                y0 = in(reg) y0,
                y1 = in(reg) y1,
                sy = in(reg) sy,
                options(nostack),
            );
            if !direct {
                stage_out(y, ldy, p, rows, cols, &scratch);
            }
        }
        std::arch::asm!("tilerelease", options(nostack, nomem));
    }
}
