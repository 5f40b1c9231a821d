//! Which vector instructions the kernels use, chosen at run time, so that a plain
//! `cargo build` (no `target-cpu`) runs at full speed on a recent CPU and still runs on any
//! x86-64 or aarch64 one.
//!
//! Every path gives the same bits: the vector kernels do the same multiply-adds, in the same
//! order, as the scalar ones (Rust never contracts `a * b + c` into a fused multiply-add
//! behind one's back, and `mul_add` is exact everywhere), so [`set_max_level`] changes speed,
//! never results.

use std::sync::atomic::{AtomicU8, Ordering};

/// An instruction-set level, from the baseline up. Each CPU architecture has its own levels
/// (x86-64: baseline, AVX2, AVX-512; aarch64: baseline, NEON); the order is what caps compare.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Level {
    /// Plain Rust loops, vectorised by LLVM for what the build targets (SSE2 on x86-64, NEON
    /// on aarch64), without the hand-written kernels.
    Baseline,
    /// aarch64's hand-written NEON kernels (every aarch64 CPU has NEON).
    Neon,
    /// x86-64 with AVX2 and FMA (x86-64-v3).
    Avx2,
    /// x86-64 with AVX-512F besides.
    Avx512,
}

impl Level {
    /// Every level, lowest first.
    pub const ALL: [Level; 4] = [Level::Baseline, Level::Neon, Level::Avx2, Level::Avx512];

    /// The name [`Level::from_str`](std::str::FromStr) reads and `Display` writes:
    /// `baseline`, `neon`, `avx2` or `avx512`.
    pub fn name(self) -> &'static str {
        match self {
            Level::Baseline => "baseline",
            Level::Neon => "neon",
            Level::Avx2 => "avx2",
            Level::Avx512 => "avx512",
        }
    }

    /// Whether the level belongs to the architecture this build is for.
    fn native(self) -> bool {
        match self {
            Level::Baseline => true,
            Level::Neon => cfg!(target_arch = "aarch64"),
            Level::Avx2 | Level::Avx512 => cfg!(target_arch = "x86_64"),
        }
    }
}

impl std::fmt::Display for Level {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// A level name that is none of `baseline`, `neon`, `avx2`, `avx512`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ParseLevelError(pub String);

impl std::fmt::Display for ParseLevelError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "unknown kernel level {:?} (expected baseline, neon, avx2 or avx512)",
            self.0
        )
    }
}

impl std::error::Error for ParseLevelError {}

impl std::str::FromStr for Level {
    type Err = ParseLevelError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let t = s.trim().to_ascii_lowercase();
        Level::ALL
            .into_iter()
            .find(|l| l.name() == t)
            .ok_or_else(|| ParseLevelError(s.to_string()))
    }
}

/// The environment variable that caps the level for a process (`baseline`, `neon`, `avx2`,
/// `avx512`), read once, before the first kernel runs, unless [`set_max_level`] came first.
pub const ENV_VAR: &str = "ULVIO_SIMD";

/// The cap: a [`Level`]'s index in [`Level::ALL`], [`NONE`] for none, [`UNREAD`] before
/// [`ENV_VAR`] is read.
static CAP: AtomicU8 = AtomicU8::new(UNREAD);
const NONE: u8 = u8::MAX;
const UNREAD: u8 = u8::MAX - 1;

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
    #[cfg(target_arch = "aarch64")]
    return Level::Neon;
    #[cfg(not(any(target_arch = "x86_64", target_arch = "aarch64")))]
    Level::Baseline
}

/// The cap [`ENV_VAR`] asks for: `Ok(None)` when it is unset or empty, an error naming the
/// value when it is not a level. (The kernels ignore a value they cannot read; a program
/// that reads its environment calls this to report it.)
pub fn env_cap() -> Result<Option<Level>, ParseLevelError> {
    match std::env::var(ENV_VAR) {
        Ok(v) if !v.trim().is_empty() => v.parse().map(Some),
        _ => Ok(None),
    }
}

fn encode(cap: Option<Level>) -> u8 {
    cap.map_or(NONE, |l| l as u8)
}

/// The cap now in force, reading [`ENV_VAR`] the first time.
fn cap() -> Option<Level> {
    let mut c = CAP.load(Ordering::Relaxed);
    if c == UNREAD {
        let from_env = encode(env_cap().ok().flatten());
        // A `set_max_level` that raced ahead wins.
        c = match CAP.compare_exchange(UNREAD, from_env, Ordering::Relaxed, Ordering::Relaxed) {
            Ok(_) => from_env,
            Err(now) => now,
        };
    }
    Level::ALL.get(c as usize).copied()
}

/// The level the kernels use now: the CPU's, capped by [`set_max_level`] or [`ENV_VAR`] to
/// the highest level of this architecture at or below the cap.
#[inline]
pub fn level() -> Level {
    let d = detected();
    match cap() {
        Some(c) if c < d => Level::ALL
            .into_iter()
            .rev()
            .find(|l| *l <= c && l.native())
            .unwrap_or(Level::Baseline),
        _ => d,
    }
}

/// The highest level this CPU has, whatever the cap.
pub fn detected_level() -> Level {
    detected()
}

/// The CPU's model name as the system reports it (`model name` in Linux's `/proc/cpuinfo`;
/// on ARM boards, which leave it out, the `CPU implementer` and `CPU part`), else the
/// architecture: to name the machine beside a timing.
pub fn cpu_name() -> String {
    let info = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
    let field = |key: &str| {
        info.lines()
            .filter_map(|l| l.split_once(':'))
            .find(|(k, _)| k.trim() == key)
            .map(|(_, v)| v.trim().to_string())
            .filter(|v| !v.is_empty())
    };
    field("model name")
        .or_else(|| {
            let part = field("CPU part")?;
            Some(format!(
                "{} CPU implementer {} part {part}",
                std::env::consts::ARCH,
                field("CPU implementer").unwrap_or_default()
            ))
        })
        .unwrap_or_else(|| std::env::consts::ARCH.to_string())
}

/// Caps the level for the whole process (`None` lifts the cap), overriding [`ENV_VAR`]: to
/// check that the fallbacks give the same results, or to time them. Kernels read it at each
/// call.
pub fn set_max_level(cap: Option<Level>) {
    CAP.store(encode(cap), Ordering::Relaxed);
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
