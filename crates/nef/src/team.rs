//! A fixed team of helper threads for the simulator's per-step parallel loops.
//!
//! Why not rayon here: a simulator step is short (0.1–0.5 ms) and, in a closed loop, separated
//! from the next by serial work (physics, controller). Rayon's idle workers park within a few
//! microseconds, so every step paid futex wake-ups and context switches (an inter-processor
//! interrupt each, expensive in a VM): measured at ~19 % of all samples of the 2-thread paper
//! CPG benchmark. The team's helpers spin (then yield) for [`SPIN`] after each loop before they
//! park, so back-to-back steps start without a wake-up; the calling thread always takes part.
//! Items are handed out one at a time from an atomic counter (dynamic balance, like rayon's
//! `with_max_len(1)`); which thread runs an item never changes its result.
//! (The decoder solves of the build still use rayon.)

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
    n: usize,
    next: AtomicUsize,
    panicked: AtomicBool,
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
                .spawn(move || helper(&s, seen))?;
            team.threads.push(h);
        }
        Ok(team)
    }

    /// Runs `f(0..n)`, each index exactly once, on the team; returns when all are done.
    /// A panic in `f` is re-raised here.
    pub(crate) fn run(&self, n: usize, f: &(dyn Fn(usize) + Sync)) {
        if self.threads.is_empty() || n <= 1 {
            (0..n).for_each(f);
            return;
        }
        let job = Job {
            f,
            n,
            next: AtomicUsize::new(0),
            panicked: AtomicBool::new(false),
        };
        let s = &*self.shared;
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
                self.1.next.store(usize::MAX / 2, SeqCst); // no new items (if unwinding)
                self.0.job.store(std::ptr::null_mut(), SeqCst);
                while self.0.active.load(SeqCst) != 0 {
                    std::hint::spin_loop();
                }
            }
        }
        let finish = Finish(s, &job);
        work(&job);
        drop(finish);
        if job.panicked.load(SeqCst) {
            panic!("a simulator step panicked on a helper thread");
        }
    }
}

/// Claims and runs items until none are left.
fn work(job: &Job<'_>) {
    loop {
        let i = job.next.fetch_add(1, SeqCst);
        if i >= job.n {
            return;
        }
        (job.f)(i);
    }
}

fn helper(s: &Shared, mut seen: u64) {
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
            if catch_unwind(AssertUnwindSafe(|| work(job))).is_err() {
                job.panicked.store(true, SeqCst);
                job.next.store(usize::MAX / 2, SeqCst);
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
            for _ in 0..50 {
                team.run(n, &|i| {
                    hits[i].fetch_add(1, SeqCst);
                });
            }
            assert!(hits.iter().all(|h| h.load(SeqCst) == 50), "n = {n}");
        }
    }

    #[test]
    fn a_team_dropped_before_its_helpers_first_ran_shuts_down() {
        // more helpers than cores, dropped at once, many times: a helper that starts only after
        // the drop must still see the exit
        for _ in 0..200 {
            let team = Team::new(4).unwrap();
            team.run(8, &|_| {});
            drop(team);
        }
    }

    #[test]
    fn loops_after_the_helpers_parked_still_run() {
        let team = Team::new(1).unwrap();
        let sum = AtomicUsize::new(0);
        team.run(10, &|i| {
            sum.fetch_add(i, SeqCst);
        });
        std::thread::sleep(SPIN * 4); // helpers park
        team.run(10, &|i| {
            sum.fetch_add(i, SeqCst);
        });
        assert_eq!(sum.load(SeqCst), 90);
    }

    #[test]
    fn a_panic_in_a_loop_reaches_the_caller_and_the_team_survives() {
        let team = Team::new(2).unwrap();
        let r = catch_unwind(AssertUnwindSafe(|| {
            team.run(64, &|i| {
                if i == 40 {
                    panic!("boom");
                }
            })
        }));
        assert!(r.is_err());
        let count = AtomicUsize::new(0);
        team.run(64, &|_| {
            count.fetch_add(1, SeqCst);
        });
        assert_eq!(count.load(SeqCst), 64);
    }
}
