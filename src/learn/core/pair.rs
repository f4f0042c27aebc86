//! Two cores on one small step: a helper thread that runs the other half of a split batch.
//! Between a small network's updates (a DQN step of ~200 us) a sleeping pool thread takes
//! longer to wake (a futex and, under a hypervisor, an inter-processor interrupt) than half a
//! step saves, so `rayon::join` there is slower than one core. The helper spins for a while
//! after each job, then parks; a job that finds it parked unparks it.

use std::any::Any;
use std::cell::UnsafeCell;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU8, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

const IDLE: u8 = 0;
const WORK: u8 = 1;
const DONE: u8 = 2;
const STOP: u8 = 3;

/// How long the helper waits for the next job before it parks.
const SPIN: Duration = Duration::from_micros(500);

type Job = *mut (dyn FnMut() + Send);
type Payload = Box<dyn Any + Send>;

struct Shared {
    state: AtomicU8,
    parked: AtomicBool,
    job: UnsafeCell<Option<Job>>,
    /// The payload of a panic in the helper's half, handed to the owner as it is (the
    /// helper never drops it: a payload whose `Drop` panics cannot stop it reaching DONE).
    panic: UnsafeCell<Option<Payload>>,
}

// SAFETY: `job` and `panic` are written and taken by the owner only while the state is IDLE
// or DONE, and by the helper (it takes `job`, writes `panic`) only while it is WORK; the
// state's release/acquire orders those accesses.
unsafe impl Sync for Shared {}
unsafe impl Send for Shared {}

/// The helper thread, or none where the machine has one core (both halves then run on the
/// caller, in the same order of arithmetic).
pub struct Pair {
    shared: Arc<Shared>,
    thread: Option<JoinHandle<()>>,
}

impl Default for Pair {
    fn default() -> Self {
        Self::new()
    }
}

impl Pair {
    pub fn new() -> Self {
        let shared = Arc::new(Shared {
            state: AtomicU8::new(IDLE),
            parked: AtomicBool::new(false),
            job: UnsafeCell::new(None),
            panic: UnsafeCell::new(None),
        });
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        let thread = (cores > 1)
            .then(|| {
                let s = shared.clone();
                std::thread::Builder::new().name("gpugym-pair".into()).spawn(move || helper(&s)).ok()
            })
            .flatten();
        Self { shared, thread }
    }

    /// Runs `a` here and `b` on the helper and returns both results when both are done. A
    /// panic in either half is raised here, with its own payload, once both have stopped
    /// (`a`'s where both panicked); the pair stays usable.
    pub fn join<RA, RB: Send, A: FnOnce() -> RA, B: FnOnce() -> RB + Send>(&mut self, a: A, b: B) -> (RA, RB) {
        let Some(thread) = &self.thread else {
            let ra = a();
            return (ra, b());
        };
        let mut b = Some(b);
        let mut rb = None;
        let mut call = || {
            if let Some(b) = b.take() {
                rb = Some(b())
            }
        };
        let job: &mut (dyn FnMut() + Send) = &mut call;
        // SAFETY: the helper drops its use of the pointer before it stores DONE, and this
        // function does not return (nor unwind, see below) before it has seen DONE, so
        // the borrow outlives every use; the lifetime is erased only for the hand-over.
        let job: Job = unsafe { std::mem::transmute::<&mut (dyn FnMut() + Send), Job>(job) };
        // SAFETY: the state is IDLE: the helper does not read `job` now.
        unsafe { *self.shared.job.get() = Some(job) };
        self.shared.state.store(WORK, Ordering::SeqCst);
        if self.shared.parked.load(Ordering::SeqCst) {
            thread.thread().unpark();
        }
        // `a` may panic: the helper must be done with `b`'s borrows before this frame unwinds.
        let ran = std::panic::catch_unwind(std::panic::AssertUnwindSafe(a));
        let mut spins = 0u32;
        while self.shared.state.load(Ordering::Acquire) != DONE {
            spins = spins.wrapping_add(1);
            if spins.is_multiple_of(1024) {
                std::thread::yield_now();
            } else {
                std::hint::spin_loop();
            }
        }
        // SAFETY: the state is DONE: the helper wrote `panic` before it and reads nothing now.
        let helper_panic = unsafe { (*self.shared.panic.get()).take() };
        self.shared.state.store(IDLE, Ordering::Release);
        match (ran, helper_panic) {
            (Ok(ra), None) => (ra, rb.expect("the helper ran its half")),
            (Ok(_), Some(p)) => std::panic::resume_unwind(p),
            (Err(e), other) => {
                // Both halves panicked: `a`'s is raised; the helper's payload is dropped here,
                // and a panic in its `Drop` is caught and its own payload forgotten.
                if let Some(p) = other
                    && let Err(q) = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| drop(p)))
                {
                    std::mem::forget(q);
                }
                std::panic::resume_unwind(e)
            }
        }
    }
}

impl Drop for Pair {
    fn drop(&mut self) {
        if let Some(t) = self.thread.take() {
            self.shared.state.store(STOP, Ordering::SeqCst);
            t.thread().unpark();
            let _ = t.join();
        }
    }
}

fn helper(s: &Shared) {
    loop {
        let since = Instant::now();
        let mut spins = 0u32;
        let state = loop {
            let st = s.state.load(Ordering::Acquire);
            if st == WORK || st == STOP {
                break st;
            }
            spins = spins.wrapping_add(1);
            if spins.is_multiple_of(256) && since.elapsed() > SPIN {
                s.parked.store(true, Ordering::SeqCst);
                // A job posted before `parked` was visible is seen here; one posted after
                // it unparks this thread (an unpark before the park makes the park return).
                let st = s.state.load(Ordering::SeqCst);
                if st != WORK && st != STOP {
                    std::thread::park();
                }
                s.parked.store(false, Ordering::SeqCst);
            } else {
                std::hint::spin_loop();
            }
        };
        if state == STOP {
            return;
        }
        // SAFETY: the state is WORK: the owner wrote `job` before it and waits for DONE.
        let job = unsafe { (*s.job.get()).take() };
        if let Some(job) = job {
            // SAFETY: see `Pair::join`: the closure lives until DONE is stored.
            let ran = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| unsafe { (*job)() }));
            if let Err(p) = ran {
                // SAFETY: the state is WORK: the owner does not touch `panic` until DONE.
                unsafe { *s.panic.get() = Some(p) };
            }
        }
        s.state.store(DONE, Ordering::Release);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn both_halves_run_and_write_their_own_data() {
        let mut pair = Pair::new();
        for round in 0..2000u64 {
            let (mut x, mut y) = (vec![0u64; 64], vec![0u64; 64]);
            let (sx, sy) = pair.join(
                || {
                    x.iter_mut().enumerate().for_each(|(i, v)| *v = i as u64 + round);
                    x.iter().sum::<u64>()
                },
                || {
                    y.iter_mut().enumerate().for_each(|(i, v)| *v = 2 * i as u64 + round);
                    y.iter().sum::<u64>()
                },
            );
            assert_eq!((sx, sy), (64 * 63 / 2 + 64 * round, 64 * 63 + 64 * round));
            assert!(x.iter().enumerate().all(|(i, &v)| v == i as u64 + round));
            assert!(y.iter().enumerate().all(|(i, &v)| v == 2 * i as u64 + round));
            if round % 500 == 0 {
                // Past the spin: the helper parks and the next job wakes it.
                std::thread::sleep(Duration::from_millis(2));
            }
        }
    }

    /// The message of a caught panic.
    fn message(p: &Payload) -> &str {
        p.downcast_ref::<&str>().copied().or(p.downcast_ref::<String>().map(|s| s.as_str())).unwrap_or("?")
    }

    /// Catches a join's panic, then checks that the next join succeeds with both halves.
    fn caught(pair: &mut Pair, a: impl FnOnce() + Send, b: impl FnOnce() + Send) -> String {
        let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| pair.join(a, b)));
        let msg = message(&r.expect_err("the join panics")).to_string();
        let (mut x, mut y) = (false, false);
        pair.join(|| x = true, || y = true);
        assert!(x && y, "the next join runs both halves");
        msg
    }

    #[test]
    fn a_panic_in_either_half_reaches_the_caller_with_its_payload_and_the_pair_goes_on() {
        let mut pair = Pair::new();
        assert_eq!(caught(&mut pair, || (), || panic!("helper's half")), "helper's half");
        assert_eq!(caught(&mut pair, || panic!("caller's half"), || ()), "caller's half");
        // Both: the caller's payload; the helper's is not left to fail the next join.
        assert_eq!(caught(&mut pair, || panic!("caller's half"), || panic!("helper's half")), "caller's half");
        assert_eq!(caught(&mut pair, || (), || panic!("{}", 7)), "7");
    }

    #[test]
    fn a_helper_payload_whose_drop_panics_still_lets_the_join_return() {
        struct Loud;
        impl Drop for Loud {
            fn drop(&mut self) {
                panic!("payload drop");
            }
        }
        let mut pair = Pair::new();
        let msg = caught(&mut pair, || panic!("caller's half"), || std::panic::panic_any(Loud));
        assert_eq!(msg, "caller's half");
    }
}
