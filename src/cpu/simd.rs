//! Run-time choice of vector extension for the packet paths and the mip chains' downsampling:
//! each hot function is compiled once per extension ([`simd_variants!`]) and the widest one the
//! CPU has is called. The image is the same bits whatever the extension (Rust never contracts
//! to fma, and vector division and square root round like scalar ones).

use std::sync::atomic::{AtomicU8, Ordering};

/// A vector extension of the packet paths and the mip downsampling.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Simd {
    Sse2 = 0,
    Avx2 = 1,
    Avx512 = 2,
}

/// The widest extension the packet paths and the mip downsampling may use (process-wide; the
/// binary maps `EYERAYS_SIMD` onto it for benchmarks).
static SIMD_CAP: AtomicU8 = AtomicU8::new(Simd::Avx512 as u8);

/// Caps the vector extension of every later packet trace and mip chain build in this process.
pub fn set_simd_cap(cap: Simd) {
    SIMD_CAP.store(cap as u8, Ordering::Relaxed);
}

/// Widest vector extension in use: 2 AVX-512F, 1 AVX2, 0 baseline (what the CPU has, capped
/// by [`set_simd_cap`]).
#[cfg(target_arch = "x86_64")]
pub(crate) fn simd_level() -> u8 {
    static HAVE: std::sync::OnceLock<u8> = std::sync::OnceLock::new();
    let have = *HAVE.get_or_init(|| {
        if std::arch::is_x86_feature_detected!("avx512f") {
            2
        } else if std::arch::is_x86_feature_detected!("avx2") {
            1
        } else {
            0
        }
    });
    have.min(SIMD_CAP.load(Ordering::Relaxed))
}

/// `$vis fn $name(args) { body }` whose body is compiled three times: for AVX-512F, for AVX2
/// and for the baseline, the call taking the widest the CPU has ([`simd_level`]). The body
/// should call `#[inline(always)]` code, so each copy gets its own instructions.
macro_rules! simd_variants {
    ($(#[$doc:meta])* $vis:vis fn $name:ident($($arg:ident: $ty:ty),* $(,)?) $body:block) => {
        $(#[$doc])*
        $vis fn $name($($arg: $ty),*) {
            #[inline(always)]
            fn body($($arg: $ty),*) $body
            #[cfg(target_arch = "x86_64")]
            {
                /// # Safety
                /// The CPU must support AVX-512F.
                #[target_feature(enable = "avx512f")]
                unsafe fn avx512($($arg: $ty),*) {
                    body($($arg),*)
                }
                /// # Safety
                /// The CPU must support AVX2.
                #[target_feature(enable = "avx2")]
                unsafe fn avx2($($arg: $ty),*) {
                    body($($arg),*)
                }
                match $crate::cpu::simd::simd_level() {
                    // SAFETY: the CPU supports AVX-512F (checked by simd_level).
                    2 => return unsafe { avx512($($arg),*) },
                    // SAFETY: the CPU supports AVX2 (checked by simd_level).
                    1 => return unsafe { avx2($($arg),*) },
                    _ => {}
                }
            }
            body($($arg),*)
        }
    };
}
pub(crate) use simd_variants;
