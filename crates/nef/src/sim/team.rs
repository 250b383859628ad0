//! A fixed team of helper threads for the simulator's per-step parallel loops.
//!
//! Why not rayon here: a simulator step is short (0.1–0.5 ms) and, in a closed loop, separated
//! from the next by serial work (physics, controller). Rayon's idle workers park within a few
//! microseconds, so every step paid futex wake-ups and context switches (an inter-processor
//! interrupt each, expensive in a VM): measured at ~19 % of all samples of the 2-thread paper
//! CPG benchmark. The team's helpers spin (then yield) for [`SPIN`] after each loop before they
//! park, so back-to-back steps start without a wake-up; the calling thread always takes part.
//! How items are handed out: each thread owns one contiguous segment of the items and runs it
//! from its bottom, or from its top when asked (`reverse`; the simulator alternates by step), so
//! a thread's first items of a step are the ones it ran last the step before, still in its own
//! L2 cache; a thread that runs out of its own takes the last item, then the others' from their
//! far ends (their least recently used items), one at a time (dynamic balance). Which thread
//! runs an item never changes its result. (The decoder solves of the build still use rayon.)

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicBool, AtomicPtr, AtomicU64, AtomicUsize, Ordering::*};
use std::sync::{Arc, Condvar, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// How long an idle helper keeps looking for the next loop before it parks.
const SPIN: Duration = Duration::from_micros(300);

/// One parallel loop, on the caller's stack while [`Team::run`] runs.
struct Job<'a> {
    f: &'a (dyn Fn(usize) + Sync),
    /// Items `0..n`; `n - 1` is the tail item, the others are split into `segs`.
    n: usize,
    /// The segments' remaining ranges, one per thread (caller first).
    segs: &'a [Seg],
    /// Owners run their segment downwards (from its top).
    reverse: bool,
    /// The tail item has been claimed.
    tail_taken: AtomicBool,
    panicked: AtomicBool,
}

/// The remaining items `lo..hi` of one thread's segment, packed `lo | hi << 32` so that both
/// ends move with one compare-and-swap; on a cache line of its own.
#[repr(align(128))]
struct Seg(AtomicU64);

impl Seg {
    /// Claims the lowest (`top == false`) or highest remaining item.
    fn take(&self, top: bool) -> Option<usize> {
        let mut x = self.0.load(SeqCst);
        loop {
            let (lo, hi) = (x & 0xffff_ffff, x >> 32);
            if lo >= hi {
                return None;
            }
            let (item, next) = if top {
                (hi - 1, lo | (hi - 1) << 32)
            } else {
                (lo, (lo + 1) | hi << 32)
            };
            match self.0.compare_exchange_weak(x, next, SeqCst, SeqCst) {
                Ok(_) => return Some(item as usize),
                Err(now) => x = now,
            }
        }
    }

    /// Empties the segment (no new items, e.g. after a panic).
    fn close(&self) {
        self.0.store(0, SeqCst);
    }
}

struct Shared {
    /// Bumped once per loop (and on exit).
    epoch: AtomicU64,
    /// The current loop, or null between loops.
    job: AtomicPtr<Job<'static>>,
    /// Helpers between "joined the current loop" and "left it".
    active: AtomicUsize,
    /// Helpers parked (or about to park) on `bell`.
    sleepers: AtomicUsize,
    /// One segment per thread (the caller's first), reset by each loop.
    segs: Box<[Seg]>,
    exit: AtomicBool,
    lock: Mutex<()>,
    bell: Condvar,
}

/// `helpers` threads plus the caller.
pub(crate) struct Team {
    shared: Arc<Shared>,
    threads: Vec<JoinHandle<()>>,
}

impl std::fmt::Debug for Team {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Team({} helpers)", self.threads.len())
    }
}

impl Team {
    /// A team with `helpers` helper threads (0: the caller does everything).
    pub(crate) fn new(helpers: usize) -> std::io::Result<Team> {
        let shared = Arc::new(Shared {
            epoch: AtomicU64::new(0),
            job: AtomicPtr::new(std::ptr::null_mut()),
            active: AtomicUsize::new(0),
            sleepers: AtomicUsize::new(0),
            segs: (0..=helpers).map(|_| Seg(AtomicU64::new(0))).collect(),
            exit: AtomicBool::new(false),
            lock: Mutex::new(()),
            bell: Condvar::new(),
        });
        let mut team = Team {
            shared,
            threads: Vec::with_capacity(helpers),
        };
        for k in 0..helpers {
            let s = Arc::clone(&team.shared);
            // the epoch as of now, not as of when the thread first runs: a helper that starts
            // late must still see every later bump (the exit one above all)
            let seen = s.epoch.load(SeqCst);
            let h = std::thread::Builder::new()
                .name(format!("nef-step-{k}"))
                .spawn(move || helper(&s, seen, k + 1))?;
            team.threads.push(h);
        }
        Ok(team)
    }

    /// Runs `f(0..n)`, each index exactly once, on the team; returns when all are done.
    /// Items `0..n - 1` are split into one segment per thread, run from its bottom (from its
    /// top when `reverse`), item `n - 1` goes to the first thread that runs out of its own
    /// (see the module docs); alone, the caller runs them in that order too.
    /// A panic in `f` is re-raised here.
    pub(crate) fn run(&self, n: usize, reverse: bool, f: &(dyn Fn(usize) + Sync)) {
        if self.threads.is_empty() || n <= 1 {
            let m = n.saturating_sub(1);
            if reverse {
                (0..m).rev().for_each(f);
            } else {
                (0..m).for_each(f);
            }
            if n > 0 {
                f(m);
            }
            return;
        }
        assert!(n <= u32::MAX as usize, "team: {n} items (at most 2^32 - 1)");
        let s = &*self.shared;
        let (m, t) = (n - 1, s.segs.len());
        for (k, seg) in s.segs.iter().enumerate() {
            let (lo, hi) = (m * k / t, m * (k + 1) / t);
            seg.0.store(lo as u64 | (hi as u64) << 32, SeqCst);
        }
        let job = Job {
            f,
            n,
            segs: &s.segs,
            reverse,
            tail_taken: AtomicBool::new(false),
            panicked: AtomicBool::new(false),
        };
        // Publish. SAFETY of the lifetime erasure: `Finish` (below) clears the pointer and waits
        // until no helper is inside the loop before `job` goes out of scope, panic or not.
        let ptr = &job as *const Job<'_> as *mut Job<'static>;
        s.job.store(ptr, SeqCst);
        s.epoch.fetch_add(1, SeqCst);
        if s.sleepers.load(SeqCst) > 0 {
            let _g = s.lock.lock().unwrap_or_else(|e| e.into_inner());
            s.bell.notify_all();
        }
        struct Finish<'a>(&'a Shared, &'a Job<'a>);
        impl Drop for Finish<'_> {
            fn drop(&mut self) {
                self.1.close(); // no new items (if unwinding)
                self.0.job.store(std::ptr::null_mut(), SeqCst);
                while self.0.active.load(SeqCst) != 0 {
                    std::hint::spin_loop();
                }
            }
        }
        let finish = Finish(s, &job);
        work(&job, 0);
        drop(finish);
        if job.panicked.load(SeqCst) {
            panic!("a simulator step panicked on a helper thread");
        }
    }
}

impl Job<'_> {
    /// Hands out no more items.
    fn close(&self) {
        self.tail_taken.store(true, SeqCst);
        self.segs.iter().for_each(Seg::close);
    }
}

/// Runs thread `me`'s segment, then the tail item, then the others' leftovers, until no item
/// is left.
fn work(job: &Job<'_>, me: usize) {
    let t = job.segs.len();
    while let Some(i) = job.segs[me].take(job.reverse) {
        (job.f)(i);
    }
    if !job.tail_taken.swap(true, SeqCst) {
        (job.f)(job.n - 1);
    }
    for k in 1..t {
        let seg = &job.segs[(me + k) % t];
        while let Some(i) = seg.take(!job.reverse) {
            (job.f)(i);
        }
    }
}

/// Helper thread `me` (1, 2, …; the caller is 0).
fn helper(s: &Shared, mut seen: u64, me: usize) {
    loop {
        // wait for the next loop: spin, then yield, then park
        let t0 = Instant::now();
        let mut spins = 0u32;
        while s.epoch.load(SeqCst) == seen {
            if spins < 1000 {
                spins += 1;
                std::hint::spin_loop();
            } else if t0.elapsed() < SPIN {
                std::thread::yield_now();
            } else {
                s.sleepers.fetch_add(1, SeqCst);
                let mut g = s.lock.lock().unwrap_or_else(|e| e.into_inner());
                while s.epoch.load(SeqCst) == seen {
                    g = s.bell.wait(g).unwrap_or_else(|e| e.into_inner());
                }
                drop(g);
                s.sleepers.fetch_sub(1, SeqCst);
            }
        }
        seen = s.epoch.load(SeqCst);
        if s.exit.load(SeqCst) {
            return;
        }
        // join the loop first, then look at it (see `Team::run`'s `Finish`)
        s.active.fetch_add(1, SeqCst);
        let ptr = s.job.load(SeqCst);
        if !ptr.is_null() {
            // SAFETY: non-null while the loop's caller waits for `active` to drop to zero
            let job = unsafe { &*ptr };
            if catch_unwind(AssertUnwindSafe(|| work(job, me))).is_err() {
                job.panicked.store(true, SeqCst);
                job.close();
            }
        }
        s.active.fetch_sub(1, SeqCst);
    }
}

impl Drop for Team {
    fn drop(&mut self) {
        let s = &*self.shared;
        s.exit.store(true, SeqCst);
        s.epoch.fetch_add(1, SeqCst);
        {
            let _g = s.lock.lock().unwrap_or_else(|e| e.into_inner());
            s.bell.notify_all();
        }
        for h in self.threads.drain(..) {
            let _ = h.join();
        }
    }
}

/// A pointer that may be shared between the team's threads; the user guarantees that each
/// element is touched by one thread at a time.
pub(crate) struct SharedMut<T>(pub(crate) *mut T);

// a pointer copy, whatever T is (derive would ask T: Copy)
impl<T> Clone for SharedMut<T> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<T> Copy for SharedMut<T> {}

impl<T> SharedMut<T> {
    /// The element pointer at `i` (a method, so closures capture the whole `Sync` wrapper).
    ///
    /// # Safety
    /// `i` must be in bounds of the allocation the pointer came from.
    #[inline(always)]
    pub(crate) unsafe fn at(&self, i: usize) -> *mut T {
        // SAFETY: the caller keeps `i` in bounds
        unsafe { self.0.add(i) }
    }
}
// SAFETY: `SharedMut` is only dereferenced at distinct indices by the threads of one loop.
unsafe impl<T: Send> Send for SharedMut<T> {}
// SAFETY: as above.
unsafe impl<T: Send> Sync for SharedMut<T> {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_index_runs_exactly_once() {
        let team = Team::new(3).unwrap();
        for n in [0usize, 1, 2, 7, 100, 1000] {
            let hits: Vec<AtomicUsize> = (0..n).map(|_| AtomicUsize::new(0)).collect();
            for step in 0..50 {
                team.run(n, step % 2 == 1, &|i| {
                    hits[i].fetch_add(1, SeqCst);
                });
            }
            assert!(hits.iter().all(|h| h.load(SeqCst) == 50), "n = {n}");
        }
    }

    #[test]
    fn alone_the_caller_runs_the_segment_either_way_then_the_tail() {
        let team = Team::new(0).unwrap();
        for (reverse, want) in [(false, [0, 1, 2, 3, 4]), (true, [3, 2, 1, 0, 4])] {
            let order = Mutex::new(Vec::new());
            team.run(5, reverse, &|i| order.lock().unwrap().push(i));
            assert_eq!(order.into_inner().unwrap(), want);
        }
    }

    #[test]
    fn a_segment_hands_out_each_item_once_from_either_end() {
        let seg = Seg(AtomicU64::new(3 | 7 << 32));
        let got: Vec<_> = [false, true, true, false, false, true]
            .iter()
            .map(|&top| seg.take(top))
            .collect();
        assert_eq!(got, [Some(3), Some(6), Some(5), Some(4), None, None]);
    }

    #[test]
    fn a_team_dropped_before_its_helpers_first_ran_shuts_down() {
        // more helpers than cores, dropped at once, many times: a helper that starts only after
        // the drop must still see the exit
        for _ in 0..200 {
            let team = Team::new(4).unwrap();
            team.run(8, false, &|_| {});
            drop(team);
        }
    }

    #[test]
    fn loops_after_the_helpers_parked_still_run() {
        let team = Team::new(1).unwrap();
        let sum = AtomicUsize::new(0);
        team.run(10, false, &|i| {
            sum.fetch_add(i, SeqCst);
        });
        std::thread::sleep(SPIN * 4); // helpers park
        team.run(10, false, &|i| {
            sum.fetch_add(i, SeqCst);
        });
        assert_eq!(sum.load(SeqCst), 90);
    }

    #[test]
    fn a_panic_in_a_loop_reaches_the_caller_and_the_team_survives() {
        let team = Team::new(2).unwrap();
        let r = catch_unwind(AssertUnwindSafe(|| {
            team.run(64, true, &|i| {
                if i == 40 {
                    panic!("boom");
                }
            })
        }));
        assert!(r.is_err());
        let count = AtomicUsize::new(0);
        team.run(64, true, &|_| {
            count.fetch_add(1, SeqCst);
        });
        assert_eq!(count.load(SeqCst), 64);
    }
}
