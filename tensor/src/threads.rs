//! The thread count the caller sets. Every parallel op runs on the rayon pool it is called in:
//! the global one (all cores) by default, or a [`Threads`] pool through [`Threads::install`].

use crate::{Result, TensorError};

/// A pool of `n` worker threads for the tensor ops.
pub struct Threads {
    pool: rayon::ThreadPool,
}

impl Threads {
    /// A pool of `n` threads (`0` means one per core).
    pub fn new(n: usize) -> Result<Self> {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .thread_name(|i| format!("tensor-{i}"))
            .build()
            .map_err(|e| TensorError::Threads(e.to_string()))?;
        Ok(Threads { pool })
    }

    /// Runs `f` with every op inside it on this pool.
    pub fn install<R: Send>(&self, f: impl FnOnce() -> R + Send) -> R {
        self.pool.install(f)
    }

    /// The number of threads.
    pub fn count(&self) -> usize {
        self.pool.current_num_threads()
    }
}

/// The number of threads the ops called from here will use.
pub fn current_threads() -> usize {
    rayon::current_num_threads()
}
