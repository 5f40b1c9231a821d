//! Per-worker scratch buffers and the static task partition the parallel kernels share.
//!
//! Kernels split their work into independent tasks and give each worker a contiguous run of
//! them, with a scratch buffer of its own that outlives the call: once warm, nothing allocates,
//! and the split (hence every floating-point sum) is the same on every run.

use rayon::prelude::*;

/// One worker's buffers.
#[derive(Default, Debug)]
pub struct WorkerBuf {
    /// im2col columns (or their gradient).
    pub col: Vec<f32>,
    /// A per-worker accumulator (weight gradients).
    pub acc: Vec<f32>,
    /// Offsets (the thin convolution's tap offsets).
    pub idx: Vec<usize>,
}

/// Scratch space reused across calls; keep one per graph or model.
#[derive(Default, Debug)]
pub struct Scratch {
    workers: Vec<WorkerBuf>,
    /// A buffer one call prepares for all its workers (reordered weights).
    pub(crate) shared: Vec<f32>,
}

impl Scratch {
    /// An empty scratch; buffers grow on first use.
    pub fn new() -> Self {
        Self::default()
    }

    /// Bytes held, for memory reports.
    pub fn bytes(&self) -> usize {
        self.workers
            .iter()
            .map(|w| 4 * (w.col.capacity() + w.acc.capacity()))
            .sum::<usize>()
            + 4 * self.shared.capacity()
    }

    /// Runs `ntasks` tasks over the current pool's threads, each worker taking a contiguous
    /// run, with buffers of at least `col_len` and `acc_len` floats (`acc` zeroed). With one
    /// worker it runs inline. Returns the workers' buffers used, for reducing `acc`.
    pub(crate) fn run<F>(
        &mut self,
        ntasks: usize,
        col_len: usize,
        acc_len: usize,
        f: F,
    ) -> &[WorkerBuf]
    where
        F: Fn(usize, &mut WorkerBuf) + Sync,
    {
        let workers = rayon::current_num_threads().min(ntasks).max(1);
        if self.workers.len() < workers {
            self.workers.resize_with(workers, WorkerBuf::default);
        }
        let bufs = &mut self.workers[..workers];
        for b in bufs.iter_mut() {
            if b.col.len() < col_len {
                b.col.resize(col_len, 0.0);
            }
            b.acc.clear();
            b.acc.resize(acc_len, 0.0);
        }
        let body = |(wi, buf): (usize, &mut WorkerBuf)| {
            for t in wi * ntasks / workers..(wi + 1) * ntasks / workers {
                f(t, buf);
            }
        };
        if workers == 1 {
            body((0, &mut bufs[0]));
        } else {
            bufs.par_iter_mut().enumerate().for_each(body);
        }
        &self.workers[..workers]
    }
}

/// A raw pointer that tasks writing disjoint parts of one buffer may share.
#[derive(Clone, Copy)]
pub(crate) struct SyncPtr(pub *mut f32);
// SAFETY: only used by kernels whose tasks write provably disjoint elements.
unsafe impl Send for SyncPtr {}
unsafe impl Sync for SyncPtr {}

impl SyncPtr {
    /// The pointer (a method, so closures capture the whole `Sync` wrapper).
    pub(crate) fn get(self) -> *mut f32 {
        self.0
    }
}
