//! The threads the kernels run on, and their floating-point mode.
//!
//! Every parallel op runs on the rayon pool it is called in: a [`Threads`] pool through
//! [`Threads::install`], or the global one. The workers of a [`Threads`] pool flush subnormal
//! numbers to zero (x86-64: MXCSR FTZ and DAZ; aarch64: FPCR FZ), set once when each worker
//! starts. Trained weights hold many subnormal floats (weight decay drives unused weights
//! towards zero), and arithmetic on them is 10-100x slower on every current CPU; flushed, a
//! subnormal input or result reads as a zero of the same sign. No value a network computes
//! depends on numbers below `f32::MIN_POSITIVE` (1.2e-38), so poses are unchanged.
//!
//! [`flushed`] is how the model's entry points (inference, training, adaptation) run: on the
//! current thread when it is already a worker of a [`Threads`] pool, else on a default pool of
//! one worker per core, made on first use. The calling thread's own floating-point mode is never
//! changed: a library must not alter its host's arithmetic behind its back.

use crate::{Result, TensorError};
use std::cell::Cell;
use std::sync::OnceLock;

thread_local! {
    /// Whether this thread is a worker of a [`Threads`] pool (and so flushes subnormals).
    static FLUSHING_WORKER: Cell<bool> = const { Cell::new(false) };
}

/// A pool of `n` worker threads for the tensor ops, each flushing subnormals to zero.
pub struct Threads {
    pool: rayon::ThreadPool,
}

impl Threads {
    /// A pool of `n` threads (`0` means one per core).
    pub fn new(n: usize) -> Result<Self> {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .thread_name(|i| format!("tensor-{i}"))
            .start_handler(|_| {
                fp::set(fp::get() | fp::FLUSH);
                FLUSHING_WORKER.with(|f| f.set(true));
            })
            .build()
            .map_err(|e| TensorError::Threads(e.to_string()))?;
        Ok(Threads { pool })
    }

    /// Runs `f` on this pool's workers, with every op inside it on this pool.
    pub fn install<R: Send>(&self, f: impl FnOnce() -> R + Send) -> R {
        self.pool.install(f)
    }

    /// The number of threads.
    pub fn count(&self) -> usize {
        self.pool.current_num_threads()
    }
}

/// Runs `f` where subnormals flush to zero: right here if this thread is a worker of a
/// [`Threads`] pool (so `f` uses that pool), else on the default pool (one thread per core,
/// made on first use). The calling thread's floating-point mode is left as it was.
pub fn flushed<R: Send>(f: impl FnOnce() -> R + Send) -> R {
    if FLUSHING_WORKER.with(Cell::get) {
        return f();
    }
    static DEFAULT: OnceLock<Option<Threads>> = OnceLock::new();
    match DEFAULT.get_or_init(|| Threads::new(0).ok()) {
        Some(pool) => pool.install(f),
        // No threads could be spawned: flush on this thread for the call, then restore its mode.
        None => {
            let _restore = ModeGuard(fp::get());
            fp::set(fp::get() | fp::FLUSH);
            f()
        }
    }
}

/// Puts a thread's floating-point mode back as it was, even when the work panics.
struct ModeGuard(fp::Word);

impl Drop for ModeGuard {
    fn drop(&mut self) {
        fp::set(self.0);
    }
}

/// The floating-point control state of the calling thread (MXCSR on x86-64, FPCR on
/// aarch64), to check that a call left it unchanged.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FloatMode(fp::Word);

impl FloatMode {
    /// The calling thread's current mode (its control bits: rounding, flushing, exception
    /// masks; not the sticky exception flags arithmetic raises).
    pub fn current() -> Self {
        FloatMode(fp::get() & fp::CONTROL)
    }

    /// Whether subnormal inputs and results are flushed to zero in this mode.
    pub fn flushes_subnormals(self) -> bool {
        fp::FLUSH != 0 && self.0 & fp::FLUSH == fp::FLUSH
    }
}

/// The number of threads the ops called from here will use.
pub fn current_threads() -> usize {
    rayon::current_num_threads()
}

#[cfg(target_arch = "x86_64")]
mod fp {
    pub type Word = u32;
    /// MXCSR flush-to-zero (bit 15) and denormals-are-zero (bit 6).
    pub const FLUSH: Word = (1 << 15) | (1 << 6);
    /// Everything but the six sticky exception flags (bits 0-5).
    pub const CONTROL: Word = 0xffc0;

    pub fn get() -> Word {
        let mut v: Word = 0;
        // SAFETY: stmxcsr stores the 4-byte MXCSR into `v`, which is valid for writes.
        unsafe {
            core::arch::asm!("stmxcsr [{}]", in(reg) &mut v, options(nostack, preserves_flags))
        };
        v
    }

    pub fn set(v: Word) {
        // SAFETY: ldmxcsr loads 4 bytes from `v`; the value came from `get` with only the FTZ
        // and DAZ bits changed, so no reserved bit is set.
        unsafe {
            core::arch::asm!("ldmxcsr [{}]", in(reg) &v, options(nostack, readonly, preserves_flags))
        };
    }
}

#[cfg(target_arch = "aarch64")]
mod fp {
    pub type Word = u64;
    /// FPCR.FZ (bit 24): flush subnormal inputs and results of single and double precision.
    pub const FLUSH: Word = 1 << 24;
    /// FPCR holds control bits only (the flags are in FPSR).
    pub const CONTROL: Word = !0;

    pub fn get() -> Word {
        let v: Word;
        // SAFETY: reading FPCR has no side effect.
        unsafe {
            core::arch::asm!("mrs {}, fpcr", out(reg) v, options(nomem, nostack, preserves_flags))
        };
        v
    }

    pub fn set(v: Word) {
        // SAFETY: the value came from `get` with only FZ changed.
        unsafe {
            core::arch::asm!("msr fpcr, {}", in(reg) v, options(nomem, nostack, preserves_flags))
        };
    }
}

#[cfg(not(any(target_arch = "x86_64", target_arch = "aarch64")))]
mod fp {
    //! Elsewhere the mode is left alone (subnormals stay exact, and slow where the CPU is).
    pub type Word = u32;
    pub const FLUSH: Word = 0;
    pub const CONTROL: Word = 0;
    pub fn get() -> Word {
        0
    }
    pub fn set(_: Word) {}
}
