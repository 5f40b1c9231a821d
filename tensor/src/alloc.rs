//! A counting global allocator, for checking that a warm frame allocates nothing.
//!
//! Register it in a binary or test with
//! `#[global_allocator] static A: tensor::alloc::CountingAlloc = tensor::alloc::CountingAlloc;`
//! and read [`allocations`] / [`allocated_bytes`] around the code to check.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

/// Forwards to the system allocator and counts calls and bytes (process-wide).
pub struct CountingAlloc;

static CALLS: AtomicUsize = AtomicUsize::new(0);
static BYTES: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards every call to `System` unchanged; only counts.
unsafe impl GlobalAlloc for CountingAlloc {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        CALLS.fetch_add(1, Ordering::Relaxed);
        BYTES.fetch_add(l.size(), Ordering::Relaxed);
        System.alloc(l)
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        System.dealloc(p, l)
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        CALLS.fetch_add(1, Ordering::Relaxed);
        BYTES.fetch_add(n, Ordering::Relaxed);
        System.realloc(p, l, n)
    }
}

/// Allocations (and reallocations) so far, when [`CountingAlloc`] is the global allocator.
pub fn allocations() -> usize {
    CALLS.load(Ordering::Relaxed)
}

/// Bytes allocated so far, when [`CountingAlloc`] is the global allocator.
pub fn allocated_bytes() -> usize {
    BYTES.load(Ordering::Relaxed)
}
