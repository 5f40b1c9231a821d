//! Per-worker scratch buffers and the task partitions the parallel kernels share.
//!
//! Kernels split their work into independent tasks, and each worker gets a scratch buffer of
//! its own that outlives the call, so once warm nothing allocates. Where workers keep sums of
//! their own (weight gradients), each takes a fixed contiguous run of tasks, so every
//! floating-point sum is the same on every run; where tasks write disjoint outputs (forward
//! convolutions), workers take the next free task, and the result is the same whoever ran it.

use rayon::prelude::*;
use std::sync::atomic::{AtomicUsize, Ordering};

/// How [`Scratch`] hands tasks to workers.
#[derive(Clone, Copy)]
enum Split {
    /// Contiguous runs fixed in advance: per-worker sums always cover the same tasks.
    Static,
    /// First come, first served.
    Dynamic,
}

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

/// Names a weight tensor's values for the kernels that derive work from them (the direct
/// convolution's reordered copy, the output channels whose weights are all zero, which the
/// forward then skips): `slot` a place (a parameter's index), `version` its values' version
/// (autograd-lite's `Param::version`). The same key must always mean the same values.
/// A [`Scratch`] keeps one derived copy per slot, redone when the slot's version changes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct WeightKey {
    /// The place the weights live in (say, a parameter's index in its model).
    pub slot: usize,
    /// The version of the values now in that place.
    pub version: u64,
}

/// Scratch space reused across calls; keep one per graph or model.
#[derive(Default, Debug)]
pub struct Scratch {
    workers: Vec<WorkerBuf>,
    /// Buffers one call prepares for all its workers (derived weights of up to two layers),
    /// for weights without a key.
    pub(crate) shared: [crate::derived::Derived; 2],
    /// Derived weights kept between calls, by key (one per slot).
    pub(crate) kept: Vec<(WeightKey, crate::derived::Derived)>,
    /// The direct kernel's slabs when several tasks share each (filled beforehand).
    pub(crate) slabs: Vec<f32>,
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
            + 4 * self.shared.iter().map(|d| d.floats()).sum::<usize>()
            + 4 * self.kept.iter().map(|(_, d)| d.floats()).sum::<usize>()
            + 4 * self.slabs.capacity()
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
        self.run_as(Split::Static, ntasks, col_len, acc_len, f)
    }

    /// [`Scratch::run`] for tasks whose results do not depend on which worker runs them
    /// (each writes its own outputs, with no per-worker sums): workers take the next task as
    /// they come free, so a worker that starts late, or a core another tenant slows, holds up
    /// no one. `acc` is scratch here: at least `acc_len` floats, contents unspecified.
    pub(crate) fn run_dynamic<F>(&mut self, ntasks: usize, col_len: usize, acc_len: usize, f: F)
    where
        F: Fn(usize, &mut WorkerBuf) + Sync,
    {
        self.run_as(Split::Dynamic, ntasks, col_len, acc_len, f);
    }

    fn run_as<F>(
        &mut self,
        split: Split,
        ntasks: usize,
        col_len: usize,
        acc_len: usize,
        f: F,
    ) -> &[WorkerBuf]
    where
        F: Fn(usize, &mut WorkerBuf) + Sync,
    {
        // One side of a `join` runs its kernels alone.
        let threads = if crate::team::solo() {
            1
        } else {
            rayon::current_num_threads()
        };
        let workers = threads.min(ntasks).max(1);
        if self.workers.len() < workers {
            self.workers.resize_with(workers, WorkerBuf::default);
        }
        let bufs = &mut self.workers[..workers];
        for b in bufs.iter_mut() {
            if b.col.len() < col_len {
                b.col.resize(col_len, 0.0);
            }
            match split {
                Split::Static => {
                    b.acc.clear();
                    b.acc.resize(acc_len, 0.0);
                }
                Split::Dynamic if b.acc.len() < acc_len => b.acc.resize(acc_len, 0.0),
                Split::Dynamic => {}
            }
        }
        let next = AtomicUsize::new(0);
        let body = |(wi, buf): (usize, &mut WorkerBuf)| match split {
            Split::Static => {
                for t in wi * ntasks / workers..(wi + 1) * ntasks / workers {
                    f(t, buf);
                }
            }
            Split::Dynamic => loop {
                let t = next.fetch_add(1, Ordering::Relaxed);
                if t >= ntasks {
                    break;
                }
                f(t, buf);
            },
        };
        if workers == 1 {
            body((0, &mut bufs[0]));
        } else if let (Split::Dynamic, Some(team), true) = (
            split,
            crate::team::leading(),
            ntasks <= crate::team::MAX_TASKS,
        ) {
            // Inside a frame's team: its threads are already running; no fork.
            let bp = BufPtr(bufs.as_mut_ptr());
            team.run(ntasks, workers.min(team.threads()), &|t, wi| {
                // SAFETY: participant `wi` (< workers) is the only one using buffer `wi`.
                f(t, unsafe { &mut *bp.get().add(wi) })
            });
        } else {
            bufs.par_iter_mut().enumerate().for_each(body);
        }
        &self.workers[..workers]
    }
}

/// The workers' buffers, shared with a team whose participants each use their own.
#[derive(Clone, Copy)]
struct BufPtr(*mut WorkerBuf);
// SAFETY: each participant dereferences only its own index.
unsafe impl Send for BufPtr {}
unsafe impl Sync for BufPtr {}

impl BufPtr {
    fn get(self) -> *mut WorkerBuf {
        self.0
    }
}

/// A raw pointer that tasks writing disjoint parts of one buffer may share.
pub(crate) struct SyncPtr<T = f32>(pub *mut T);
// SAFETY: only used by kernels whose tasks write provably disjoint elements.
unsafe impl<T: Send> Send for SyncPtr<T> {}
unsafe impl<T: Send> Sync for SyncPtr<T> {}

impl<T> Clone for SyncPtr<T> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<T> Copy for SyncPtr<T> {}

impl<T> SyncPtr<T> {
    /// The pointer (a method, so closures capture the whole `Sync` wrapper).
    pub(crate) fn get(self) -> *mut T {
        self.0
    }
}
