//! A physics worker: one thread that runs jobs (a rig's physics between two SYNCs) while
//! the submitting task's thread runs something else (the other rig, the host).
//!
//! Why not a tokio worker: in lock-step a rig's physics takes 10–30 µs per SYNC, and a
//! futex wake-up of a parked thread costs about as much on these VMs (a demo on two tokio
//! threads took 1.3× longer than on one). So both sides *spin* for a while before they
//! sleep: the worker waits [`SPIN`] for the next job, the awaiting task re-polls itself
//! for [`SPIN`] before it registers its waker. Between runs of cycles (bring-up, plots)
//! both fall back to sleeping, so an idle worker costs nothing.
//!
//! Only worth having with two or more CPUs; [`PhysicsWorker::useful`] says whether there
//! are. Jobs run one at a time, in submission order. A job that panics hands the panic to
//! whoever awaits it ([`Job`] resolves to `Err(payload)`), and the worker goes on.

use std::collections::VecDeque;
use std::future::Future;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::pin::Pin;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::task::{Context, Poll, Waker};
use std::thread::{self, JoinHandle, Thread};
use std::time::{Duration, Instant};

/// How long either side spins before it sleeps: longer than the demo's waits between the
/// two threads (a cycle is ≈ 27 µs of work on each), short enough that a side whose
/// partner lost its CPU to another process soon gives its own CPU back. Measured with two
/// busy processes on two cores: with 300 µs, demos took up to 4.5 s (medians 0.78–2.0 s);
/// with 100 µs at most 1.2 s (median 0.80 s); quiet, 100 and 300 µs did not differ and
/// 20 µs was 1.2× slower (parking and waking on most cycles).
pub const SPIN: Duration = Duration::from_micros(100);

type Task = Box<dyn FnOnce() + Send>;

/// Jobs first, then background work, each in submission order. Background work becomes
/// runnable only once a job has finished after it was queued (or the worker found nothing
/// else to do for a whole spin): queued while the host computes, just before the host's
/// SYNC sends the next job, it would delay that job; run after it, it fills the host's
/// turn instead.
#[derive(Default)]
struct Tasks {
    jobs: VecDeque<Task>,
    background: VecDeque<Task>,
    /// How many of `background`'s first items may run.
    runnable: usize,
}

impl Tasks {
    /// The next task to run, and whether it is a job.
    fn next(&mut self) -> Option<(Task, bool)> {
        if let Some(job) = self.jobs.pop_front() {
            return Some((job, true));
        }
        if self.runnable == 0 {
            return None;
        }
        self.runnable -= 1;
        self.background.pop_front().map(|t| (t, false))
    }

    fn release_background(&mut self) {
        self.runnable = self.background.len();
    }

    fn is_empty(&self) -> bool {
        self.jobs.is_empty() && self.background.is_empty()
    }
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    // Jobs run outside every lock (and inside catch_unwind), so a poisoned lock only
    // means a panic between two plain assignments: the data is consistent.
    m.lock().unwrap_or_else(|p| p.into_inner())
}

struct Queue {
    tasks: Mutex<Tasks>,
    /// Set with a queue non-empty, cleared by the worker when it empties both: what the
    /// worker spins on, so that spinning takes no lock.
    pending: AtomicBool,
    /// The worker is parked (or about to): a submitter must unpark it.
    sleeping: AtomicBool,
    shutdown: AtomicBool,
    /// The first panic of a piece of background work, for [`PhysicsWorker::wait_background`].
    background_panic: Mutex<Option<Box<dyn std::any::Any + Send>>>,
}

/// The worker thread. Dropping it finishes the queued jobs and joins the thread.
pub struct PhysicsWorker {
    queue: Arc<Queue>,
    thread: Option<JoinHandle<()>>,
    handle: Thread,
}

impl PhysicsWorker {
    /// Whether a worker can help here: at least two CPUs are available to this process.
    pub fn useful() -> bool {
        thread::available_parallelism().is_ok_and(|n| n.get() >= 2)
    }

    /// Start the worker thread, named `name`.
    pub fn start(name: &str) -> std::io::Result<Self> {
        let queue = Arc::new(Queue {
            tasks: Mutex::new(Tasks::default()),
            pending: AtomicBool::new(false),
            sleeping: AtomicBool::new(false),
            shutdown: AtomicBool::new(false),
            background_panic: Mutex::new(None),
        });
        let q = queue.clone();
        let thread = thread::Builder::new()
            .name(name.into())
            .spawn(move || serve(&q))?;
        let handle = thread.thread().clone();
        Ok(PhysicsWorker {
            queue,
            thread: Some(thread),
            handle,
        })
    }

    /// Queue `f`; the returned [`Job`] resolves to its result (or its panic).
    pub fn run<T: Send + 'static>(&self, f: impl FnOnce() -> T + Send + 'static) -> Job<T> {
        let slot = Arc::new(Slot {
            done: AtomicBool::new(false),
            value: Mutex::new(None),
            waker: Mutex::new(None),
        });
        let s = slot.clone();
        let task: Task = Box::new(move || {
            let r = catch_unwind(AssertUnwindSafe(f));
            *lock(&s.value) = Some(r);
            s.done.store(true, Ordering::Release);
            if let Some(w) = lock(&s.waker).take() {
                w.wake();
            }
        });
        self.push(task, false);
        Job {
            slot,
            spin_until: None,
        }
    }

    /// Queue `f` behind every job: work off the critical path (formatting logs) that fills
    /// the worker's waits. It runs once the next job has ended (or the worker idled for a
    /// spin): queued just before a job, it would delay it. Keep each piece
    /// short (microseconds): a job that comes while it runs waits for it. Background work
    /// runs in submission order; dropping the worker runs what is queued.
    /// A piece that panics does not stop the worker: its panic is kept and raised again
    /// by the next [`Self::wait_background`].
    pub fn background(&self, f: impl FnOnce() + Send + 'static) {
        let q = self.queue.clone();
        self.push(
            Box::new(move || {
                if let Err(panic) = catch_unwind(AssertUnwindSafe(f)) {
                    lock(&q.background_panic).get_or_insert(panic);
                }
            }),
            true,
        );
    }

    /// Block until every piece of background work queued before this call has run; the
    /// first panic of one since the last call is raised again here.
    pub fn wait_background(&self) {
        let (tx, rx) = std::sync::mpsc::sync_channel::<()>(1);
        self.push(
            Box::new(move || {
                let _ = tx.send(());
            }),
            true,
        );
        lock(&self.queue.tasks).release_background();
        // The worker runs it unless its thread died, and then the sender is dropped: both
        // end the wait.
        let _ = rx.recv();
        if let Some(panic) = lock(&self.queue.background_panic).take() {
            std::panic::resume_unwind(panic);
        }
    }

    fn push(&self, task: Task, background: bool) {
        {
            let mut tasks = lock(&self.queue.tasks);
            if background {
                tasks.background.push_back(task);
            } else {
                tasks.jobs.push_back(task);
            }
        }
        // SeqCst here and in the worker's sleep: of "I queued, are you asleep?" and "I am
        // going to sleep, is anything queued?" at least one side sees the other.
        self.queue.pending.store(true, Ordering::SeqCst);
        if self.queue.sleeping.load(Ordering::SeqCst) {
            self.handle.unpark();
        }
    }
}

impl Drop for PhysicsWorker {
    fn drop(&mut self) {
        self.queue.shutdown.store(true, Ordering::Release);
        self.handle.unpark();
        if let Some(t) = self.thread.take() {
            // The worker catches every job's panic, so it only ends by shutdown.
            let _ = t.join();
        }
    }
}

fn serve(q: &Queue) {
    loop {
        let next = lock(&q.tasks).next();
        if let Some((task, job)) = next {
            task();
            if job {
                lock(&q.tasks).release_background();
            }
            continue;
        }
        // Nothing to run: clear `pending` (under the lock, so that a push cannot be lost
        // between the check and the clear), then spin on it, then sleep.
        {
            let mut tasks = lock(&q.tasks);
            if q.shutdown.load(Ordering::Acquire) {
                if tasks.is_empty() {
                    return;
                }
                tasks.release_background();
                continue;
            }
            if !tasks.jobs.is_empty() {
                continue;
            }
            q.pending.store(false, Ordering::Release);
        }
        let spin_end = Instant::now() + SPIN;
        while !q.pending.load(Ordering::Acquire) && Instant::now() < spin_end {
            std::hint::spin_loop();
        }
        if q.pending.load(Ordering::Acquire) {
            continue;
        }
        {
            // A whole spin without a job: run the background work before sleeping.
            let mut tasks = lock(&q.tasks);
            if !tasks.background.is_empty() {
                tasks.release_background();
                continue;
            }
        }
        q.sleeping.store(true, Ordering::SeqCst);
        // Re-check after announcing the sleep: a submitter that pushed before it saw
        // `sleeping` did not unpark us. `park` may also wake spuriously: harmless.
        if !q.pending.load(Ordering::SeqCst) && !q.shutdown.load(Ordering::SeqCst) {
            thread::park();
        }
        q.sleeping.store(false, Ordering::SeqCst);
    }
}

struct Slot<T> {
    done: AtomicBool,
    value: Mutex<Option<thread::Result<T>>>,
    waker: Mutex<Option<Waker>>,
}

/// A queued job's result: a future that resolves to `Ok(value)` or `Err(panic payload)`.
/// Dropping it does not cancel the job; its result is then dropped on the worker.
pub struct Job<T> {
    slot: Arc<Slot<T>>,
    spin_until: Option<Instant>,
}

impl<T> Future for Job<T> {
    type Output = thread::Result<T>;

    fn poll(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<Self::Output> {
        if let Some(v) = self.take_if_done() {
            return Poll::Ready(v);
        }
        let now = Instant::now();
        let until = *self.spin_until.get_or_insert(now + SPIN);
        if now < until {
            // Spin through the executor: other ready tasks on this thread run first.
            cx.waker().wake_by_ref();
            return Poll::Pending;
        }
        *lock(&self.slot.waker) = Some(cx.waker().clone());
        // The job may have finished between the first look and the registration.
        match self.take_if_done() {
            Some(v) => Poll::Ready(v),
            None => Poll::Pending,
        }
    }
}

impl<T> Job<T> {
    fn take_if_done(&self) -> Option<thread::Result<T>> {
        if !self.slot.done.load(Ordering::Acquire) {
            return None;
        }
        lock(&self.slot.value).take()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn block_on<F: Future>(f: F) -> F::Output {
        tokio::runtime::Builder::new_current_thread()
            .build()
            .unwrap()
            .block_on(f)
    }

    #[test]
    fn jobs_run_in_order_and_return_their_values() {
        let w = PhysicsWorker::start("test-worker").unwrap();
        let log = Arc::new(Mutex::new(Vec::new()));
        let jobs: Vec<_> = (0..100)
            .map(|i| {
                let log = log.clone();
                w.run(move || {
                    log.lock().unwrap().push(i);
                    i * 2
                })
            })
            .collect();
        let values: Vec<i32> = block_on(async {
            let mut v = Vec::new();
            for j in jobs {
                v.push(j.await.unwrap());
            }
            v
        });
        assert_eq!(values, (0..100).map(|i| i * 2).collect::<Vec<_>>());
        assert_eq!(*log.lock().unwrap(), (0..100).collect::<Vec<_>>());
    }

    #[test]
    fn a_job_runs_on_the_worker_thread() {
        let w = PhysicsWorker::start("physics-test").unwrap();
        let name = block_on(w.run(|| thread::current().name().map(str::to_owned))).unwrap();
        assert_eq!(name.as_deref(), Some("physics-test"));
    }

    #[test]
    fn a_panicking_job_reports_its_panic_and_the_worker_goes_on() {
        let w = PhysicsWorker::start("test-worker").unwrap();
        let r = block_on(w.run(|| -> u8 { panic!("boom") }));
        let payload = r.unwrap_err();
        assert_eq!(payload.downcast_ref::<&str>(), Some(&"boom"));
        assert_eq!(block_on(w.run(|| 7)).unwrap(), 7);
    }

    #[test]
    fn a_sleeping_worker_wakes_for_a_job_and_an_awaiting_task_wakes_for_its_result() {
        let w = PhysicsWorker::start("test-worker").unwrap();
        // Longer than both spins: the worker is asleep when the job comes, and the task
        // has registered its waker when the result comes.
        thread::sleep(SPIN * 4);
        let r = block_on(w.run(|| {
            thread::sleep(SPIN * 4);
            42
        }));
        assert_eq!(r.unwrap(), 42);
    }

    #[test]
    fn background_work_runs_in_order_after_jobs_and_can_be_waited_for() {
        let w = PhysicsWorker::start("test-worker").unwrap();
        let log = Arc::new(Mutex::new(Vec::new()));
        // Hold the worker in a job while work queues behind it.
        let (go_tx, go_rx) = std::sync::mpsc::channel::<()>();
        let first = w.run(move || go_rx.recv().unwrap());
        for i in 0..50 {
            let log = log.clone();
            w.background(move || log.lock().unwrap().push(i));
        }
        let l = log.clone();
        let job = w.run(move || l.lock().unwrap().push(-1));
        go_tx.send(()).unwrap();
        block_on(first).unwrap();
        block_on(job).unwrap();
        w.wait_background();
        let log = log.lock().unwrap();
        assert_eq!(log[0], -1, "a job goes before queued background work");
        assert_eq!(log[1..], (0..50).collect::<Vec<_>>());
    }

    #[test]
    fn background_work_runs_without_a_job_once_the_worker_spun_idle() {
        let w = PhysicsWorker::start("test-worker").unwrap();
        let (tx, rx) = std::sync::mpsc::channel();
        w.background(move || tx.send(()).unwrap());
        // No job comes to release it: the worker's idle spin ([`SPIN`]) does.
        rx.recv_timeout(Duration::from_secs(5))
            .expect("background work ran without a job");
    }

    #[test]
    fn a_panicking_piece_of_background_work_is_raised_by_the_wait_and_the_worker_goes_on() {
        let w = PhysicsWorker::start("test-worker").unwrap();
        w.background(|| panic!("format bug"));
        let caught = std::panic::catch_unwind(AssertUnwindSafe(|| w.wait_background()));
        let payload = caught.unwrap_err();
        assert_eq!(payload.downcast_ref::<&str>(), Some(&"format bug"));
        assert_eq!(block_on(w.run(|| 3)).unwrap(), 3);
        w.wait_background(); // raised once, not again
    }

    #[test]
    fn dropping_the_worker_finishes_queued_jobs() {
        let w = PhysicsWorker::start("test-worker").unwrap();
        let done = Arc::new(AtomicBool::new(false));
        let d = done.clone();
        let job = w.run(move || {
            thread::sleep(Duration::from_millis(5));
            d.store(true, Ordering::SeqCst);
        });
        drop(w);
        assert!(done.load(Ordering::SeqCst));
        assert!(block_on(job).is_ok());
    }
}
