//! One parallel region for a whole frame: [`with_team`] holds every thread of the current pool
//! for the duration of its closure, and each parallel kernel inside hands its tasks to them
//! through a shared counter, instead of a rayon fork (and a wake-up of sleeping workers) per
//! layer. The other threads spin between kernels (a rayon op the leader starts meanwhile runs
//! on the leader alone: the kernels' parallel loops go through [`for_each_task`] instead).
//!
//! Tasks go first come, first served, so a thread the OS has descheduled holds up no one: the
//! leader waits for the tasks to be done, not for every thread to check in. A task is claimed
//! by a compare-and-swap on one word holding (job number, task count, next task), so a thread
//! that wakes late can never claim a task of a job other than the one it read.

use std::cell::Cell;
use std::sync::atomic::{AtomicBool, AtomicPtr, AtomicU64, AtomicUsize, Ordering};
use std::sync::Mutex;

use crate::scratch::SyncPtr;

/// A job's body: task index, participant index.
type Body<'a> = dyn Fn(usize, usize) + Sync + 'a;
/// Where a job's body is: a thin pointer to the leader's reference to it.
type BodyRef = *mut &'static Body<'static>;

/// The state word: job number (32 bits), task count (16), next task (16).
const TASK_BITS: u32 = 16;
const TASK_MASK: u64 = (1 << TASK_BITS) - 1;
/// Idle polls before a member starts yielding its core (about 20-50 us).
const SPINS: u32 = 1 << 12;
/// Most tasks one job can have (more go through rayon).
pub(crate) const MAX_TASKS: usize = TASK_MASK as usize;

fn pack(job: u64, ntasks: usize, next: usize) -> u64 {
    (job << (2 * TASK_BITS)) | ((ntasks as u64) << TASK_BITS) | next as u64
}

fn unpack(s: u64) -> (u64, usize, usize) {
    (
        s >> (2 * TASK_BITS),
        ((s >> TASK_BITS) & TASK_MASK) as usize,
        (s & TASK_MASK) as usize,
    )
}

pub(crate) struct Team {
    threads: usize,
    state: AtomicU64,
    /// Participants allowed in each job (those with an index below it), by job parity.
    width: [AtomicUsize; 2],
    /// The body of each job, by job parity: a job's slot is only rewritten two jobs later,
    /// once no claim on it can succeed.
    body: [AtomicPtr<&'static Body<'static>>; 2],
    completed: AtomicUsize,
    quit: AtomicBool,
    /// A member's task panicked.
    poisoned: AtomicBool,
    /// Members started so far (each takes the next participant index, from 1).
    joined: AtomicUsize,
}

thread_local! {
    /// The team this thread leads, while it runs a [`with_team`] closure.
    static LEADING: Cell<*const Team> = const { Cell::new(std::ptr::null()) };
    /// Whether this thread runs one side of a [`join`], where kernels run on it alone.
    static SOLO: Cell<bool> = const { Cell::new(false) };
}

/// A stand-in for an empty body slot (never called: no task is claimable before a job).
fn no_body() -> BodyRef {
    static NOTHING: &Body<'static> = &|_, _| {};
    &NOTHING as *const &Body<'static> as BodyRef
}

impl Team {
    fn new(threads: usize) -> Self {
        Team {
            threads,
            state: AtomicU64::new(0),
            width: [AtomicUsize::new(0), AtomicUsize::new(0)],
            body: [AtomicPtr::new(no_body()), AtomicPtr::new(no_body())],
            completed: AtomicUsize::new(0),
            quit: AtomicBool::new(false),
            poisoned: AtomicBool::new(false),
            joined: AtomicUsize::new(0),
        }
    }

    /// The number of threads in the team (the leader included).
    pub(crate) fn threads(&self) -> usize {
        self.threads
    }

    /// Claims and runs tasks of job `job` as participant `me` until none is left; returns how
    /// many it ran.
    ///
    /// # Safety
    /// `body` must be job `job`'s: it is dereferenced only after a claim on that job succeeds,
    /// when the job is running and its body alive.
    unsafe fn work(&self, job: u64, me: usize, body: BodyRef) -> usize {
        let mut ran = 0;
        let mut s = self.state.load(Ordering::Acquire);
        loop {
            let (j, n, next) = unpack(s);
            if j != job || next >= n {
                return ran;
            }
            match self
                .state
                .compare_exchange_weak(s, s + 1, Ordering::AcqRel, Ordering::Acquire)
            {
                Ok(_) => {
                    (*body)(next, me);
                    ran += 1;
                    s = self.state.load(Ordering::Acquire);
                }
                Err(now) => s = now,
            }
        }
    }

    /// Runs `ntasks` tasks of `body` on the participants `0..width` (the caller, the leader,
    /// being 0) and returns when all are done.
    pub(crate) fn run(&self, ntasks: usize, width: usize, body: &Body<'_>) {
        debug_assert!(ntasks <= MAX_TASKS);
        let (last, _, _) = unpack(self.state.load(Ordering::Relaxed));
        let job = (last + 1) & 0xffff_ffff;
        let slot = (job & 1) as usize;
        // Lifetime erased: a participant calls the body only after claiming one of this
        // job's tasks, and this function returns only once every claimed task is done.
        let ptr = &body as *const &Body<'_> as BodyRef;
        self.body[slot].store(ptr, Ordering::Release);
        self.width[slot].store(width, Ordering::Release);
        self.completed.store(0, Ordering::Relaxed);
        self.state.store(pack(job, ntasks, 0), Ordering::Release);
        // SAFETY: `ptr` is this job's body, alive for this call.
        let mine = unsafe { self.work(job, 0, ptr) };
        if self.completed.fetch_add(mine, Ordering::AcqRel) + mine == ntasks {
            return;
        }
        while self.completed.load(Ordering::Acquire) < ntasks {
            assert!(
                !self.poisoned.load(Ordering::Acquire),
                "a task of a parallel kernel panicked on another thread"
            );
            std::hint::spin_loop();
        }
    }

    /// A non-leading participant: takes tasks of each new job until the leader is done.
    fn member(&self) {
        let me = self.joined.fetch_add(1, Ordering::Relaxed) + 1;
        let mut seen = 0u64;
        let mut idle = 0u32;
        while !self.quit.load(Ordering::Acquire) {
            let (job, _, _) = unpack(self.state.load(Ordering::Acquire));
            if job == seen {
                // Spin through the short gaps between a frame's kernels; past that, let other
                // processes have the core.
                idle = idle.saturating_add(1);
                if idle < SPINS {
                    std::hint::spin_loop();
                } else {
                    std::thread::yield_now();
                }
                continue;
            }
            idle = 0;
            seen = job;
            let slot = (job & 1) as usize;
            if me >= self.width[slot].load(Ordering::Acquire) {
                continue;
            }
            let body = self.body[slot].load(Ordering::Acquire);
            // SAFETY: the body of job `job` (a later job's would fail every claim on `job`).
            let work = std::panic::AssertUnwindSafe(|| unsafe { self.work(job, me, body) });
            match std::panic::catch_unwind(work) {
                Ok(ran) if ran > 0 => {
                    self.completed.fetch_add(ran, Ordering::AcqRel);
                }
                Ok(_) => {}
                // The leader would wait for the task forever: tell it, and leave.
                Err(_) => {
                    self.poisoned.store(true, Ordering::Release);
                    return;
                }
            }
        }
    }
}

/// Tells the members to stop when the leader leaves, even by a panic.
struct QuitOnDrop<'a>(&'a Team);

impl Drop for QuitOnDrop<'_> {
    fn drop(&mut self) {
        self.0.quit.store(true, Ordering::Release);
        LEADING.with(|l| l.set(std::ptr::null()));
    }
}

/// Whether the calling thread runs one side of a [`join`]: parallel kernels run inline there.
pub(crate) fn solo() -> bool {
    SOLO.with(Cell::get)
}

/// Runs `a` and `b` at once on two threads of the calling thread's team (see [`with_team`]),
/// each alone: the kernels inside either run on that one thread. Outside a team (or inside
/// one side of a join) it runs `a`, then `b`. For independent small branches of a network
/// (UL-VIO's inertial encoder beside the visual head: a tenth of a millisecond each), whose
/// kernels are too small to split across threads. A panic in either is resumed here once both
/// have finished.
pub fn join<RA: Send, RB: Send>(
    a: impl FnOnce() -> RA + Send,
    b: impl FnOnce() -> RB + Send,
) -> (RA, RB) {
    let Some(team) = leading().filter(|t| t.threads() >= 2 && !solo()) else {
        return (a(), b());
    };
    // Each side runs once, catching its own panic, so that the job always completes (the
    // other thread may still be using this frame's closures); a panic is resumed after.
    let (a, b) = (Mutex::new(Some(a)), Mutex::new(Some(b)));
    let (ra, rb) = (Mutex::new(None), Mutex::new(None));
    team.run(2, 2, &|t, _| {
        if t == 0 {
            run_side(&a, &ra)
        } else {
            run_side(&b, &rb)
        }
    });
    (side_result(ra), side_result(rb))
}

type Slot<T> = Mutex<Option<T>>;

/// Takes the closure out of `f` and runs it as one side of a [`join`], into `r`.
fn run_side<R>(f: &Slot<impl FnOnce() -> R>, r: &Slot<std::thread::Result<R>>) {
    let Some(f) = lock(f).take() else { return };
    let was = SOLO.with(|s| s.replace(true));
    let out = std::panic::catch_unwind(std::panic::AssertUnwindSafe(f));
    SOLO.with(|s| s.set(was));
    *lock(r) = Some(out);
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// A side's value, or its panic resumed.
fn side_result<R>(r: Slot<std::thread::Result<R>>) -> R {
    match r
        .into_inner()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
    {
        Some(Ok(v)) => v,
        Some(Err(panic)) => std::panic::resume_unwind(panic),
        None => unreachable!("both sides of a join run before it returns"),
    }
}

/// Runs `f(i)` for every `i` in `0..n`, in parallel: on the calling thread's team when it
/// leads one (a rayon op there would run on the leader alone while the others spin), inline
/// inside one side of a [`join`], else on the current rayon pool. For tasks that write
/// disjoint outputs, so that which thread runs a task changes no bit.
pub(crate) fn for_each_task(n: usize, f: impl Fn(usize) + Sync + Send) {
    if n <= 1 || solo() {
        return (0..n).for_each(f);
    }
    match leading() {
        Some(team) if n <= MAX_TASKS => team.run(n, team.threads(), &|t, _| f(t)),
        _ => {
            use rayon::prelude::*;
            (0..n).into_par_iter().for_each(f)
        }
    }
}

/// `f(i, chunk)` for each `chunk`-long piece `i` of `y` (the last may be shorter), in
/// parallel as [`for_each_task`].
pub(crate) fn for_each_chunk_mut<T: Send>(
    y: &mut [T],
    chunk: usize,
    f: impl Fn(usize, &mut [T]) + Sync + Send,
) {
    let (len, chunk) = (y.len(), chunk.max(1));
    let base = SyncPtr(y.as_mut_ptr());
    for_each_task(len.div_ceil(chunk), |i| {
        let at = i * chunk;
        // SAFETY: task i alone touches elements at..at + chunk (clipped to y), inside `y`,
        // which is borrowed exclusively for the call.
        let piece =
            unsafe { std::slice::from_raw_parts_mut(base.get().add(at), chunk.min(len - at)) };
        f(i, piece)
    });
}

/// The team the calling thread leads, if any.
pub(crate) fn leading() -> Option<&'static Team> {
    let p = LEADING.with(Cell::get);
    // SAFETY: set only for the duration of `with_team`'s closure, on the leading thread,
    // where the team outlives every use.
    (!p.is_null()).then(|| unsafe { &*p })
}

/// Runs `f` with every thread of the current rayon pool held as one team (see the module
/// docs); parallel kernels inside use the team. Runs `f` as it is when the pool has one
/// thread, when called outside a pool, or inside another team. Allocates nothing: the other
/// threads join through `rayon::join`, whose jobs live on the stack.
pub fn with_team<R: Send>(f: impl FnOnce() -> R + Send) -> R {
    let threads = rayon::current_num_threads();
    if threads < 2 || rayon::current_thread_index().is_none() || leading().is_some() {
        return f();
    }
    let team = Team::new(threads);
    let (r, ()) = rayon::join(
        || {
            let _quit = QuitOnDrop(&team);
            LEADING.with(|l| l.set(&team));
            f()
        },
        || members(&team, threads - 1),
    );
    r
}

/// Starts `k` members: each a job other threads steal (one run by the leader after it is done
/// finds the team quit and returns at once).
fn members(team: &Team, k: usize) {
    match k {
        0 => {}
        1 => team.member(),
        _ => {
            rayon::join(|| team.member(), || members(team, k - 1));
        }
    }
}
