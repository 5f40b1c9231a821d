//! Which vector instructions the kernels use, chosen at run time, so that a plain
//! `cargo build` (no `target-cpu`) runs at full speed on a recent CPU and still runs on any
//! x86-64 or aarch64 one.
//!
//! Every path gives the same bits: the vector kernels do the same multiply-adds, in the same
//! order, as the scalar ones (Rust never contracts `a * b + c` into a fused multiply-add
//! behind one's back, and `mul_add` is exact everywhere), so [`set_max_level`] changes speed,
//! never results.

use std::sync::atomic::{AtomicU8, Ordering};

/// An instruction-set level, from the baseline up.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Level {
    /// What the build targets (SSE2 on x86-64, NEON on aarch64): plain Rust loops.
    Baseline,
    /// x86-64 with AVX2 and FMA (x86-64-v3).
    Avx2,
    /// x86-64 with AVX-512F besides.
    Avx512,
}

/// The cap set by [`set_max_level`] (255: none).
static CAP: AtomicU8 = AtomicU8::new(u8::MAX);

fn detected() -> Level {
    #[cfg(target_arch = "x86_64")]
    {
        use std::sync::OnceLock;
        static LEVEL: OnceLock<Level> = OnceLock::new();
        *LEVEL.get_or_init(|| {
            let v3 = is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma");
            match (v3, is_x86_feature_detected!("avx512f")) {
                (true, true) => Level::Avx512,
                (true, false) => Level::Avx2,
                _ => Level::Baseline,
            }
        })
    }
    #[cfg(not(target_arch = "x86_64"))]
    Level::Baseline
}

/// The level the kernels use now: the CPU's, capped by [`set_max_level`].
#[inline]
pub fn level() -> Level {
    let d = detected();
    match CAP.load(Ordering::Relaxed) {
        0 => Level::Baseline,
        1 => d.min(Level::Avx2),
        _ => d,
    }
}

/// Caps the level for the whole process (`None` lifts the cap): to check that the fallbacks
/// give the same results, or to time them. Kernels read it at each call.
pub fn set_max_level(cap: Option<Level>) {
    let v = match cap {
        Some(Level::Baseline) => 0,
        Some(Level::Avx2) => 1,
        Some(Level::Avx512) | None => u8::MAX,
    };
    CAP.store(v, Ordering::Relaxed);
}

/// Defines a function whose body is compiled twice, for the build's baseline and, on x86-64,
/// for AVX2 + FMA, the second taken when [`level`] allows: the hot plain-Rust loops (copies,
/// gathers, epilogues, reductions) that LLVM vectorises wider with those features.
#[macro_export]
#[doc(hidden)]
macro_rules! multiversion {
    ($(#[$m:meta])* $vis:vis unsafe fn $name:ident($($arg:ident: $ty:ty),* $(,)?) $(-> $ret:ty)? $body:block) => {
        $(#[$m])*
        $vis unsafe fn $name($($arg: $ty),*) $(-> $ret)? {
            #[inline(always)]
            unsafe fn inner($($arg: $ty),*) $(-> $ret)? $body
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx2,fma")]
                unsafe fn v3($($arg: $ty),*) $(-> $ret)? {
                    unsafe { inner($($arg),*) }
                }
                if $crate::simd::level() >= $crate::simd::Level::Avx2 {
                    // SAFETY: `level` found AVX2 and FMA; the rest is the caller's contract.
                    return unsafe { v3($($arg),*) };
                }
            }
            // SAFETY: the caller's contract.
            unsafe { inner($($arg),*) }
        }
    };
    ($(#[$m:meta])* $vis:vis fn $name:ident($($arg:ident: $ty:ty),* $(,)?) $(-> $ret:ty)? $body:block) => {
        $(#[$m])*
        $vis fn $name($($arg: $ty),*) $(-> $ret)? {
            #[inline(always)]
            fn inner($($arg: $ty),*) $(-> $ret)? $body
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx2,fma")]
                unsafe fn v3($($arg: $ty),*) $(-> $ret)? {
                    inner($($arg),*)
                }
                if $crate::simd::level() >= $crate::simd::Level::Avx2 {
                    // SAFETY: `level` found AVX2 and FMA.
                    return unsafe { v3($($arg),*) };
                }
            }
            inner($($arg),*)
        }
    };
}
