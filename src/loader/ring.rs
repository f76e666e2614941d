//! Batches made ahead by worker threads and handed out in order, in buffers that are reused once their
//! holder lets go of them.
//!
//! Batch `i` is a function of `i` alone ([`Batches::fill`]), so which worker makes it, and when, changes
//! nothing in it: the same batches in the same order whatever the thread count and the prefetch depth.
//! Workers claim the next batch index while fewer than `ahead` batches are made or waiting ahead of the
//! consumer; the consumer takes batch `delivered` once it is ready. A delivered batch ([`Lent`]) gives
//! its buffer back to the pool when dropped; while its holder keeps it, a worker that finds the pool
//! empty allocates another, so a consumer that keeps batches never stalls the loader (it costs memory:
//! [`Ring::buffers`] counts them).

use super::batch::Batch;
use crate::{Error, Result};
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// What a ring makes: a number of batches, each filled from its index alone.
pub trait Batches: Send + Sync + 'static {
    /// Batches in all.
    fn count(&self) -> usize;
    /// An empty buffer the size of a full batch.
    fn buffer(&self) -> Batch;
    /// Fills `out` with batch `index` (`out` may hold an earlier batch's values: every value it
    /// reports in `out.len` rows is written), leaving it unfinished once `abandon` is set (the
    /// consumer has gone: nobody reads it).
    ///
    /// # Errors
    /// An image of the batch that cannot be loaded; `abandon` set.
    fn fill(&self, index: usize, out: &mut Batch, abandon: &AtomicBool) -> Result<()>;
}

/// The state workers and the consumer share.
struct State {
    /// The next batch index a worker takes.
    next: usize,
    /// The next batch index the consumer takes.
    delivered: usize,
    /// Batches made, waiting for the consumer.
    ready: BTreeMap<usize, Result<Batch>>,
    /// Buffers given back.
    free: Vec<Batch>,
    /// Buffers made so far.
    buffers: usize,
    /// Seconds workers waited because `ahead` batches were already made or being made.
    idle: Duration,
}

struct Shared<B> {
    batches: B,
    ahead: usize,
    state: Mutex<State>,
    /// Signalled when a batch is ready.
    made: Condvar,
    /// Signalled when the consumer takes a batch, or on stop.
    taken: Condvar,
    /// No batch is claimed after it is set (a batch failed, or the consumer stopped the ring).
    stop: AtomicBool,
    /// The consumer has stopped the ring: a batch being made is left unfinished.
    abandon: AtomicBool,
}

impl<B> Shared<B> {
    fn lock(&self) -> MutexGuard<'_, State> {
        // A worker that panicked while holding the lock left the state as it was between two updates;
        // the panic itself is reported as its batch's error.
        self.state
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner())
    }
}

/// A batch handed out by a [`Ring`]: its buffer goes back to the ring's pool when this is dropped.
pub struct Lent {
    batch: Option<Batch>,
    pool: Arc<dyn Pool>,
}

/// Where a lent buffer goes back to.
trait Pool: Send + Sync {
    fn give_back(&self, batch: Batch);
}

impl<B: Send + Sync> Pool for Shared<B> {
    fn give_back(&self, batch: Batch) {
        self.lock().free.push(batch);
    }
}

impl std::ops::Deref for Lent {
    type Target = Batch;
    fn deref(&self) -> &Batch {
        self.batch
            .as_ref()
            .expect("a lent batch holds its buffer until dropped")
    }
}

impl std::ops::DerefMut for Lent {
    fn deref_mut(&mut self) -> &mut Batch {
        self.batch
            .as_mut()
            .expect("a lent batch holds its buffer until dropped")
    }
}

/// What [`Ring::next_batch_within`] found.
pub enum Next {
    /// The next batch (or its error).
    Batch(Result<Lent>),
    /// Every batch was handed out (or one failed).
    End,
    /// The next batch was not ready within the wait.
    NotYet,
}

impl Drop for Lent {
    fn drop(&mut self) {
        if let Some(batch) = self.batch.take() {
            self.pool.give_back(batch);
        }
    }
}

/// Worker threads making the batches of a [`Batches`] ahead of the consumer, handed out in order.
pub struct Ring<B: Batches> {
    shared: Arc<Shared<B>>,
    workers: Vec<JoinHandle<()>>,
    /// Time the consumer waited for a batch.
    waited: Duration,
    /// Whether a batch failed: the ring hands out nothing after it.
    failed: bool,
}

impl<B: Batches> Ring<B> {
    /// Starts `threads` workers (at least one) making `batches`, at most `ahead` (at least one)
    /// batches ahead of the consumer, made or being made: give at least `threads` for every worker to
    /// be busy, and more for made batches to wait.
    pub fn start(batches: B, threads: usize, ahead: usize) -> Ring<B> {
        let shared = Arc::new(Shared {
            batches,
            ahead: ahead.max(1),
            state: Mutex::new(State {
                next: 0,
                delivered: 0,
                ready: BTreeMap::new(),
                free: Vec::new(),
                buffers: 0,
                idle: Duration::ZERO,
            }),
            made: Condvar::new(),
            taken: Condvar::new(),
            stop: AtomicBool::new(false),
            abandon: AtomicBool::new(false),
        });
        let workers = (0..threads.max(1))
            .map(|n| {
                let shared = Arc::clone(&shared);
                std::thread::Builder::new()
                    .name(format!("coldforge-loader-{n}"))
                    .spawn(move || work(&shared))
                    .expect("the system starts a loader thread")
            })
            .collect();
        Ring {
            shared,
            workers,
            waited: Duration::ZERO,
            failed: false,
        }
    }

    /// What the ring makes.
    pub fn batches(&self) -> &B {
        &self.shared.batches
    }

    /// The next batch in order, or None after the last.
    ///
    /// # Errors
    /// The batch's own error (an image that cannot be loaded), or its worker's failure; after an
    /// error the ring makes nothing more.
    pub fn next_batch(&mut self) -> Option<Result<Lent>> {
        loop {
            match self.next_batch_within(Duration::from_secs(3600)) {
                Next::Batch(made) => return Some(made),
                Next::End => return None,
                Next::NotYet => {}
            }
        }
    }

    /// [`Ring::next_batch`], waiting at most `wait` for it (a caller that must look up now and then:
    /// Python, for Ctrl-C).
    pub fn next_batch_within(&mut self, wait: Duration) -> Next {
        if self.failed {
            return Next::End;
        }
        let t = Instant::now();
        let mut state = self.shared.lock();
        if state.delivered >= self.shared.batches.count() {
            return Next::End;
        }
        let index = state.delivered;
        let made = loop {
            if let Some(made) = state.ready.remove(&index) {
                break made;
            }
            let left = wait.saturating_sub(t.elapsed());
            if left.is_zero() {
                drop(state);
                self.waited += t.elapsed();
                return Next::NotYet;
            }
            state = self
                .shared
                .made
                .wait_timeout(state, left)
                .unwrap_or_else(|poisoned| poisoned.into_inner())
                .0;
        };
        state.delivered += 1;
        drop(state);
        self.shared.taken.notify_all();
        self.waited += t.elapsed();
        Next::Batch(match made {
            Ok(batch) => Ok(Lent {
                batch: Some(batch),
                pool: Arc::clone(&self.shared) as Arc<dyn Pool>,
            }),
            Err(e) => {
                self.failed = true;
                self.stop();
                Err(e)
            }
        })
    }

    /// Time the consumer has waited for batches.
    pub fn waited(&self) -> Duration {
        self.waited
    }

    /// Time the workers have waited because the consumer was `ahead` batches behind, divided by the
    /// workers: the share of the loader that data did not need.
    pub fn idle(&self) -> Duration {
        self.shared.lock().idle / self.workers.len().max(1) as u32
    }

    /// Buffers made so far: `ahead` plus those the consumer holds, at most.
    pub fn buffers(&self) -> usize {
        self.shared.lock().buffers
    }

    /// Stops the workers (each leaves the batch it is making between two images) and waits for them.
    pub fn stop(&mut self) {
        self.shared.abandon.store(true, Ordering::Relaxed);
        self.shared.stop.store(true, Ordering::Relaxed);
        {
            // Under the lock, so that no worker misses the wake-up between its check and its wait.
            let _state = self.shared.lock();
            self.shared.taken.notify_all();
        }
        for worker in self.workers.drain(..) {
            // A worker's panic was already reported as its batch's error.
            let _ = worker.join();
        }
    }
}

impl<B: Batches> Drop for Ring<B> {
    fn drop(&mut self) {
        self.stop();
    }
}

/// A worker: claims batch indices in order and makes each one, while fewer than `ahead` are ahead.
fn work<B: Batches>(shared: &Shared<B>) {
    let count = shared.batches.count();
    loop {
        let (index, mut buffer) = {
            let mut state = shared.lock();
            let waiting = Instant::now();
            while !shared.stop.load(Ordering::Relaxed)
                && state.next < count
                && state.next >= state.delivered + shared.ahead
            {
                state = shared
                    .taken
                    .wait(state)
                    .unwrap_or_else(|poisoned| poisoned.into_inner());
            }
            state.idle += waiting.elapsed();
            if shared.stop.load(Ordering::Relaxed) || state.next >= count {
                return;
            }
            let index = state.next;
            state.next += 1;
            let buffer = state.free.pop().unwrap_or_else(|| {
                state.buffers += 1;
                shared.batches.buffer()
            });
            (index, buffer)
        };
        let made = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            shared.batches.fill(index, &mut buffer, &shared.abandon)
        }))
        .unwrap_or_else(|panic| {
            let message = crate::error::panic_message(panic.as_ref()).unwrap_or("no message");
            Err(Error::invalid(format!(
                "the data loader's thread failed at batch {index} ({message})"
            )))
        });
        let failed = made.is_err();
        shared.lock().ready.insert(index, made.map(|()| buffer));
        shared.made.notify_all();
        if failed {
            // The consumer stops at this batch; nothing after it is needed.
            shared.stop.store(true, Ordering::Relaxed);
            return;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::loader::batch::Dtype;

    /// Batch `i` holds `i` in each of its values; batch `fail` (if any) fails, batch `panic` panics.
    struct Numbered {
        count: usize,
        fail: Option<usize>,
        panic: Option<usize>,
    }

    impl Batches for Numbered {
        fn count(&self) -> usize {
            self.count
        }
        fn buffer(&self) -> Batch {
            Batch::new(4, 2, Dtype::F32, false)
        }
        fn fill(&self, index: usize, out: &mut Batch, _abandon: &AtomicBool) -> Result<()> {
            if Some(index) == self.fail {
                return Err(Error::invalid(format!("batch {index} is damaged")));
            }
            if Some(index) == self.panic {
                panic!("batch {index} panicked");
            }
            // Uneven work, so that workers finish out of order.
            std::thread::sleep(Duration::from_micros(((index * 7919) % 5) as u64 * 200));
            out.len = 4;
            out.labels.clear();
            out.labels.extend([index as f32; 4]);
            Ok(())
        }
    }

    fn labels(threads: usize, ahead: usize) -> Vec<f32> {
        let mut ring = Ring::start(
            Numbered {
                count: 50,
                fail: None,
                panic: None,
            },
            threads,
            ahead,
        );
        let mut out = Vec::new();
        while let Some(batch) = ring.next_batch() {
            out.extend_from_slice(&batch.unwrap().labels);
        }
        out
    }

    #[test]
    fn batches_come_in_order_whatever_the_threads_and_the_depth() {
        let want: Vec<f32> = (0..50).flat_map(|i| [i as f32; 4]).collect();
        for (threads, ahead) in [(1, 1), (2, 2), (4, 3), (8, 16)] {
            assert_eq!(
                labels(threads, ahead),
                want,
                "{threads} threads, {ahead} ahead"
            );
        }
    }

    #[test]
    fn buffers_are_reused_once_given_back_and_added_while_held() {
        let numbered = || Numbered {
            count: 40,
            fail: None,
            panic: None,
        };
        let mut ring = Ring::start(numbered(), 2, 3);
        while let Some(batch) = ring.next_batch() {
            drop(batch.unwrap());
        }
        assert!(ring.buffers() <= 3 + 1, "{} buffers", ring.buffers());
        let mut ring = Ring::start(numbered(), 2, 3);
        let mut held = Vec::new();
        while let Some(batch) = ring.next_batch() {
            held.push(batch.unwrap());
        }
        assert_eq!(ring.buffers(), 40, "every held batch has its own buffer");
        assert!(
            held.iter()
                .enumerate()
                .all(|(i, b)| b.labels[0] == i as f32)
        );
    }

    #[test]
    fn an_error_or_a_panic_comes_at_its_batch_and_ends_the_ring() {
        for (fail, panic, what) in [
            (Some(7), None, "batch 7 is damaged"),
            (None, Some(7), "batch 7 panicked"),
        ] {
            let mut ring = Ring::start(
                Numbered {
                    count: 50,
                    fail,
                    panic,
                },
                3,
                4,
            );
            for i in 0..7 {
                assert_eq!(ring.next_batch().unwrap().unwrap().labels[0], i as f32);
            }
            let e = ring.next_batch().unwrap().err().expect("batch 7 fails");
            assert!(e.to_string().contains(what), "{e}");
            assert!(
                ring.next_batch().is_none(),
                "nothing after the failed batch"
            );
        }
    }

    /// Batches of ten seconds each, made in steps that look at `abandon`.
    struct Slow;

    impl Batches for Slow {
        fn count(&self) -> usize {
            4
        }
        fn buffer(&self) -> Batch {
            Batch::new(1, 1, Dtype::F32, false)
        }
        fn fill(&self, _index: usize, _out: &mut Batch, abandon: &AtomicBool) -> Result<()> {
            for _ in 0..10_000 {
                if abandon.load(Ordering::Relaxed) {
                    return Err(Error::interrupted("abandoned"));
                }
                std::thread::sleep(Duration::from_millis(1));
            }
            Ok(())
        }
    }

    #[test]
    fn a_ring_stopped_leaves_a_long_batch_unfinished() {
        let ring = Ring::start(Slow, 2, 2);
        std::thread::sleep(Duration::from_millis(50));
        let started = Instant::now();
        drop(ring);
        assert!(
            started.elapsed() < Duration::from_millis(500),
            "{:?}",
            started.elapsed()
        );
    }

    #[test]
    fn a_ring_dropped_early_stops_its_workers() {
        for _ in 0..200 {
            let mut ring = Ring::start(
                Numbered {
                    count: 1000,
                    fail: None,
                    panic: None,
                },
                2,
                2,
            );
            let _ = ring.next_batch();
            let started = Instant::now();
            drop(ring);
            assert!(started.elapsed() < Duration::from_secs(1));
        }
    }
}
