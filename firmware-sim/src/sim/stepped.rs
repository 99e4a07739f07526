//! [`SteppedBus`]: a simulated rig behind an in-memory bus, stepped by the host that uses
//! it — the in-process lock-step stepper (the quinn-proto `Pair` pattern: two sans-I/O
//! ends exchanging datagrams through queues in one defined order).
//!
//! The host's end is a [`CanBus`], so the host's rig (bring-up, cycles, state walks, SDO)
//! runs over it unchanged, and one `ControlCycle::cycle` advances one SYNC period. What
//! the host sends is put on the bus (stamped, numbered, shown to the tap) and queued for
//! the simulator; the simulator handles its queue, in order, when the host next waits for
//! frames with none left to read ([`CanBus::recv`], [`CanBus::settled`]: the moment a
//! simulator on a task of its own would get to run), through the same [`LockStep`] state
//! machine the tokio runner uses, and its answers are queued for the host. Nothing waits and nothing runs
//! on another thread: what goes over the bus is a function of the frame sequence alone,
//! and a third process holding a core slows the run down in proportion instead of
//! breaking a hand-off.
//!
//! Once the simulator has handled everything and the host has read everything, nothing
//! more can come until the host sends: [`CanBus::settled`] says so, and the host's waits
//! (lock-step settle time, watchdog, bring-up time-outs) end at once instead of on a
//! timer. A simulator that fails (a missing SYNC period, a panic: `--inject-panic`) is
//! dead from then on: frames to it are still on the bus, and none come back, as with a
//! drive whose power failed.

use std::collections::VecDeque;
use std::panic::AssertUnwindSafe;
use std::sync::{Mutex, MutexGuard};

use tether_drivers::{
    BusError, BusStats, CanAnyFrame, CanBus, Clock as _, ManualClock, Received, StatsRecorder,
};
use tether_hal::Instant;
use tether_models::plant::Plant;

use super::lockstep::{LockStep, LockStepOptions, Outgoing};
use super::rig::SimRig;
use super::runner::{RunnerStats, SimError};

/// Sees every frame on the bus, in bus order, with its time stamp (a bus log).
pub type FrameTap = Box<dyn FnMut(&Received) + Send>;

/// Why a stepped simulator stopped answering.
#[derive(Debug, thiserror::Error)]
pub enum SimFailure {
    /// The lock-step state machine refused to go on.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// The simulator panicked (the message).
    #[error("panicked: {0}")]
    Panic(String),
}

/// What a stepped simulator leaves: the rig (unless it panicked), its traffic, and how it
/// ended.
pub struct SteppedOutcome<P: Plant> {
    /// The rig, for its figures; `None` after a panic (its state is unknown).
    pub rig: Option<Box<SimRig<P>>>,
    /// Frames in and out, drops, SYNCs.
    pub stats: RunnerStats,
    /// `Err` if it failed.
    pub result: Result<(), SimFailure>,
}

struct Inner<P: Plant> {
    /// `None` while it is on the physics thread, or for good once it panicked.
    rig: Option<Box<SimRig<P>>>,
    /// The rig's physics runs here between a SYNC's answer and the next frame, if set.
    physics: Option<PhysicsThread<P>>,
    /// The rig is on the physics thread.
    away: bool,
    /// When to use the physics thread.
    handoff: Handoff,
    lockstep: LockStep,
    failure: Option<SimFailure>,
    to_sim: VecDeque<CanAnyFrame>,
    to_host: VecDeque<Received>,
    /// Bus order number of the next frame.
    seq: u64,
    tap: Option<FrameTap>,
    /// Panic once simulated time reaches this (a test of the exit paths).
    panic_at: Option<Instant>,
    /// The simulator's answers, a buffer kept for its capacity.
    out: Vec<Outgoing>,
}

/// A simulated rig behind an in-memory lock-step bus; the host's end of it is the
/// [`CanBus`] (see the module documentation).
pub struct SteppedBus<P: Plant> {
    name: String,
    clock: ManualClock,
    /// The host end's traffic.
    host: StatsRecorder,
    /// Every frame on the bus.
    wire: StatsRecorder,
    inner: Mutex<Inner<P>>,
}

impl<P: Plant> SteppedBus<P> {
    /// Boot `rig`'s drives behind a bus called `name` (their boot-ups are the first frames
    /// the host reads), `tap` seeing every frame. The bus time starts at the rig's time.
    pub fn new(name: &str, rig: SimRig<P>, opts: LockStepOptions, tap: Option<FrameTap>) -> Self {
        let mut rig = Box::new(rig);
        let clock = ManualClock::new(rig.time());
        let mut inner = Inner {
            lockstep: LockStep::new(name, opts),
            rig: None,
            physics: None,
            away: false,
            handoff: Handoff::new(HandoffPolicy::Always),
            failure: None,
            to_sim: VecDeque::new(),
            to_host: VecDeque::new(),
            seq: 0,
            tap,
            panic_at: None,
            out: Vec::new(),
        };
        let mut out = std::mem::take(&mut inner.out);
        inner.lockstep.boot(&mut rig, &mut out);
        inner.rig = Some(rig);
        let bus = SteppedBus {
            name: name.to_owned(),
            clock,
            host: StatsRecorder::new(),
            wire: StatsRecorder::new(),
            inner: Mutex::new(inner),
        };
        {
            let mut g = bus.lock();
            bus.deliver(&mut g, &mut out);
            g.out = out;
        }
        bus
    }

    /// Panic the simulator once its time reaches `t` (`tether demo --inject-panic`).
    pub fn panic_at(&self, t: Instant) {
        self.lock().panic_at = Some(t);
    }

    /// The bus clock: simulated time as the bus stamps frames (give it to the host).
    pub fn clock(&self) -> ManualClock {
        self.clock.clone()
    }

    /// Every frame on the bus so far, from both ends (`tx_*`: the whole bus's traffic).
    pub fn wire_stats(&self) -> BusStats {
        self.wire.snapshot()
    }

    /// Work on the rig between two steps (inject a fault, read the plant); `None` once it
    /// panicked.
    pub fn with_rig<R>(&self, f: impl FnOnce(&mut SimRig<P>) -> R) -> Option<R> {
        let mut g = self.lock();
        bring_home(&mut g);
        g.rig.as_deref_mut().map(f)
    }

    /// Run the rig's physics on a thread of its own (called `name`), from each SYNC's
    /// answer until the rig gets its next frame, while the host goes on: the hand-off
    /// blocks (no spinning). `policy` says when ([`HandoffPolicy`]). The frames are the
    /// same either way.
    pub fn with_physics_thread(self, name: &str, policy: HandoffPolicy) -> std::io::Result<Self>
    where
        P: Send + 'static,
    {
        let t = PhysicsThread::start(name)?;
        let mut g = self.lock();
        g.physics = Some(t);
        g.handoff = Handoff::new(policy);
        drop(g);
        Ok(self)
    }

    /// How many SYNC periods of physics ran on the physics thread, and how many here.
    pub fn physics_split(&self) -> (u64, u64) {
        let g = self.lock();
        (g.handoff.offloaded, g.handoff.inline)
    }

    /// Whether the simulator is still answering.
    pub fn alive(&self) -> bool {
        let mut g = self.lock();
        bring_home(&mut g);
        g.failure.is_none()
    }

    /// End the run: the simulator handles what the host sent last and sends what its
    /// physics queued (the tap sees it); the rig, its traffic and how it ended.
    pub fn finish(&self) -> SteppedOutcome<P> {
        let mut guard = self.lock();
        let g = &mut *guard;
        self.pump(g);
        bring_home(g);
        if let Some(rig) = g.rig.as_deref() {
            let mut out = std::mem::take(&mut g.out);
            g.lockstep.finish(rig, &mut out);
            self.deliver(g, &mut out);
            g.out = out;
        }
        SteppedOutcome {
            rig: g.rig.take(),
            stats: g.lockstep.stats(),
            result: g.failure.take().map_or(Ok(()), Err),
        }
    }

    fn lock(&self) -> MutexGuard<'_, Inner<P>> {
        // A panic is caught inside the simulator's step, never while the guard is held
        // elsewhere: a poisoned lock still holds a consistent queue.
        self.inner.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Put `frame` on the bus at the bus time and queue it for `to`.
    fn on_wire(&self, g: &mut Inner<P>, at: Instant, frame: CanAnyFrame) -> Received {
        let rx = Received {
            frame,
            timestamp: at,
            seq: g.seq,
            kernel_time: None,
        };
        g.seq += 1;
        self.wire.record_tx(&frame);
        if let Some(tap) = &mut g.tap {
            tap(&rx);
        }
        rx
    }

    /// The simulator's answers onto the bus, for the host.
    fn deliver(&self, g: &mut Inner<P>, out: &mut Vec<Outgoing>) {
        for o in out.drain(..) {
            let rx = self.on_wire(g, o.at, o.frame);
            g.to_host.push_back(rx);
        }
        self.clock.set(g.lockstep.bus_time());
    }

    /// Let the simulator handle every frame queued for it.
    fn pump(&self, g: &mut Inner<P>) {
        let mut out = std::mem::take(&mut g.out);
        while let Some(f) = g.to_sim.pop_front() {
            bring_home(g);
            if g.failure.is_some() {
                continue; // dead: the frame was on the bus, nobody answers
            }
            let Some(rig) = g.rig.as_deref_mut() else {
                continue;
            };
            let inline = g.physics.is_none() || !g.handoff.offload_next();
            let (lockstep, panic_at, handoff) = (&mut g.lockstep, g.panic_at, &mut g.handoff);
            let step = std::panic::catch_unwind(AssertUnwindSafe(|| {
                if panic_at.is_some_and(|t| rig.time() >= t) {
                    panic!(
                        "injected panic (--inject-panic) at {} s of simulated time",
                        panic_at.map_or(0.0, |t| t.as_secs_f64())
                    );
                }
                let physics = lockstep.receive_before_physics(rig, &f, &mut out)?;
                match physics {
                    Some(until) if inline => {
                        let started = std::time::Instant::now();
                        rig.advance_to(until);
                        lockstep.physics_done(rig);
                        handoff.ran_inline(started.elapsed());
                        Ok(None)
                    }
                    p => Ok(p),
                }
            }));
            match step {
                Ok(Ok(None)) => {}
                Ok(Ok(Some(until))) => {
                    if let (Some(t), Some(rig)) = (&g.physics, g.rig.take()) {
                        t.send(rig, until);
                        g.away = true;
                        g.handoff.offloaded += 1;
                    }
                }
                Ok(Err(e)) => g.failure = Some(SimFailure::Sim(e)),
                Err(payload) => {
                    g.failure = Some(SimFailure::Panic(panic_message(&*payload)));
                    g.rig = None;
                }
            }
            self.deliver(g, &mut out);
        }
        g.out = out;
    }

    /// The host's next frame. Only a host that waits (`wait`, at an empty queue) lets the
    /// simulator handle what it sent, as a simulator on a task of its own gets to run only
    /// once the host awaits: so the frames and their order are those of such a run.
    fn take(&self, wait: bool) -> Option<Received> {
        let mut g = self.lock();
        if wait && g.to_host.is_empty() {
            self.pump(&mut g);
        }
        let rx = g.to_host.pop_front();
        if let Some(rx) = &rx {
            self.host.record_rx(&rx.frame, false);
        }
        rx
    }

    fn put(&self, frame: &CanAnyFrame) {
        let mut g = self.lock();
        let rx = self.on_wire(&mut g, self.clock.now(), *frame);
        self.host.record_tx(frame);
        g.to_sim.push_back(rx.frame);
    }
}

/// Wait for the rig's physics on its thread, if it is there, and take the rig back.
fn bring_home<P: Plant>(g: &mut Inner<P>) {
    if !std::mem::take(&mut g.away) {
        return;
    }
    let started = std::time::Instant::now();
    let back = match &g.physics {
        Some(t) => t.wait(),
        None => return,
    };
    g.handoff.waited(started.elapsed());
    match back {
        Ok(mut rig) => {
            g.lockstep.physics_done(&mut rig);
            g.rig = Some(rig);
        }
        Err(why) => g.failure = Some(SimFailure::Panic(why)),
    }
}

/// When a stepped bus with a physics thread hands a SYNC period's physics to it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum HandoffPolicy {
    /// Every period.
    Always,
    /// While it pays: the host's wait for the thread's result is measured, and once it
    /// averages more than [`WAIT_LIMIT`] of what the physics takes here, the physics runs here for
    /// a stretch of periods ([`INLINE_STRETCH`], doubled after each try of the thread
    /// that does not pay, up to [`MAX_INLINE_STRETCH`]) before the thread is tried again.
    /// On an idle machine the thread's result is ready when needed; when other processes
    /// hold the cores, the thread waits for one and the host would wait for it.
    Adaptive,
}

/// Periods of physics run here after the thread was first found not to pay.
pub const INLINE_STRETCH: u32 = 512;
/// The longest such stretch (16 s at a 2 ms SYNC).
pub const MAX_INLINE_STRETCH: u32 = 8192;
/// Periods run here first, to learn what the physics costs here.
const LEARN: u32 = 32;
/// Offloaded periods whose waits are averaged before the thread is judged.
const JUDGE_AFTER: u32 = 32;
/// The thread pays while the host's mean wait for it stays below this share of what the
/// physics takes here (the rest of the hand-off, two channel operations, costs a few µs).
const WAIT_LIMIT: f64 = 0.3;

/// [`HandoffPolicy`] and its measurements (exponential averages, weight 1/16).
#[derive(Debug)]
struct Handoff {
    policy: HandoffPolicy,
    /// Periods still to run here before the thread is (tried) again.
    inline_left: u32,
    /// Offloaded periods since the thread was last (re)tried.
    tried: u32,
    /// The next stretch of periods run here.
    stretch: u32,
    inline_s: f64,
    wait_s: f64,
    offloaded: u64,
    inline: u64,
}

impl Handoff {
    fn new(policy: HandoffPolicy) -> Self {
        Handoff {
            policy,
            inline_left: if policy == HandoffPolicy::Adaptive {
                LEARN
            } else {
                0
            },
            tried: 0,
            stretch: INLINE_STRETCH,
            inline_s: 0.0,
            wait_s: 0.0,
            offloaded: 0,
            inline: 0,
        }
    }

    /// Whether the next period's physics goes to the thread.
    fn offload_next(&mut self) -> bool {
        if self.policy == HandoffPolicy::Always {
            return true;
        }
        if self.inline_left > 0 {
            self.inline_left -= 1;
            if self.inline_left == 0 {
                (self.tried, self.wait_s) = (0, 0.0);
            }
            return false;
        }
        if self.tried >= JUDGE_AFTER {
            if self.wait_s > WAIT_LIMIT * self.inline_s {
                // This period is the stretch's first.
                self.inline_left = self.stretch - 1;
                self.stretch = (self.stretch * 2).min(MAX_INLINE_STRETCH);
                return false;
            }
            if self.tried == JUDGE_AFTER {
                self.stretch = INLINE_STRETCH; // it pays again: back to short stretches
            }
        }
        true
    }

    fn ran_inline(&mut self, took: std::time::Duration) {
        self.inline += 1;
        let s = took.as_secs_f64();
        self.inline_s = if self.inline == 1 {
            s
        } else {
            self.inline_s + (s - self.inline_s) / 16.0
        };
    }

    fn waited(&mut self, took: std::time::Duration) {
        self.tried = self.tried.saturating_add(1);
        // The plain mean over a try's first periods (an average from zero would need many
        // long waits to show), then the exponential one.
        let weight = f64::from(self.tried.min(16));
        self.wait_s += (took.as_secs_f64() - self.wait_s) / weight;
    }
}

type PhysicsJob<P> = (Box<SimRig<P>>, Instant);

/// A thread that runs a rig's physics to an instant and gives the rig back (or the
/// panic's message). Blocking channels both ways: a waiting side sleeps and leaves the
/// core to whoever else needs it.
struct PhysicsThread<P: Plant> {
    jobs: Option<std::sync::mpsc::Sender<PhysicsJob<P>>>,
    done: std::sync::mpsc::Receiver<Result<Box<SimRig<P>>, String>>,
    handle: Option<std::thread::JoinHandle<()>>,
}

impl<P: Plant + Send + 'static> PhysicsThread<P> {
    fn start(name: &str) -> std::io::Result<Self> {
        let (jobs, rx) = std::sync::mpsc::channel::<PhysicsJob<P>>();
        let (tx, done) = std::sync::mpsc::channel();
        let handle = std::thread::Builder::new()
            .name(name.to_owned())
            .spawn(move || {
                for (mut rig, until) in rx {
                    let r = std::panic::catch_unwind(AssertUnwindSafe(move || {
                        rig.advance_to(until);
                        rig
                    }));
                    let back = r.map_err(|p| panic_message(&*p));
                    if tx.send(back).is_err() {
                        return; // the bus is gone
                    }
                }
            })?;
        Ok(PhysicsThread {
            jobs: Some(jobs),
            done,
            handle: Some(handle),
        })
    }
}

impl<P: Plant> PhysicsThread<P> {
    fn send(&self, rig: Box<SimRig<P>>, until: Instant) {
        // The thread ends only when `jobs` is dropped, so a send can fail only after a
        // panic outside `catch_unwind`, and then `wait` reports it.
        if let Some(j) = &self.jobs {
            let _ = j.send((rig, until));
        }
    }

    fn wait(&self) -> Result<Box<SimRig<P>>, String> {
        self.done
            .recv()
            .unwrap_or_else(|_| Err("the physics thread ended".into()))
    }
}

impl<P: Plant> Drop for PhysicsThread<P> {
    fn drop(&mut self) {
        self.jobs = None;
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    payload
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "a panic without a message".into())
}

impl<P: Plant + Send> CanBus for SteppedBus<P> {
    async fn send(&self, frame: &CanAnyFrame) -> Result<(), BusError> {
        self.put(frame);
        Ok(())
    }

    fn try_send(&self, frame: &CanAnyFrame) -> Result<(), BusError> {
        self.put(frame);
        Ok(())
    }

    async fn recv(&self) -> Result<Received, BusError> {
        match self.take(true) {
            Some(rx) => Ok(rx),
            // Settled: nothing comes until this end sends, as on a quiet bus.
            None => std::future::pending().await,
        }
    }

    fn try_recv(&self) -> Result<Option<Received>, BusError> {
        Ok(self.take(false))
    }

    fn settled(&self) -> bool {
        let mut g = self.lock();
        if g.to_host.is_empty() {
            self.pump(&mut g);
        }
        g.to_host.is_empty()
    }

    fn stats(&self) -> BusStats {
        self.host.snapshot()
    }

    fn name(&self) -> &str {
        &self.name
    }

    fn supports_fd(&self) -> bool {
        true // memory carries any frame
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration as StdDuration;

    /// Run `periods` through the policy, the physics costing 100 µs here and the host
    /// waiting `wait` for the thread; how many went to the thread.
    fn run(h: &mut Handoff, periods: u32, wait: StdDuration) -> u32 {
        let mut offloaded = 0;
        for _ in 0..periods {
            if h.offload_next() {
                offloaded += 1;
                h.waited(wait);
            } else {
                h.ran_inline(StdDuration::from_micros(100));
            }
        }
        offloaded
    }

    #[test]
    fn adaptive_keeps_the_thread_while_it_pays() {
        let mut h = Handoff::new(HandoffPolicy::Adaptive);
        // It learns the cost here first, then hands every period over.
        assert_eq!(run(&mut h, LEARN, StdDuration::ZERO), 0);
        assert_eq!(run(&mut h, 1000, StdDuration::from_micros(5)), 1000);
    }

    #[test]
    fn adaptive_backs_off_when_the_host_would_wait_and_tries_again() {
        let mut h = Handoff::new(HandoffPolicy::Adaptive);
        run(&mut h, LEARN, StdDuration::ZERO);
        // Waits of 80 µs against 100 µs here: judged after a try of JUDGE_AFTER periods,
        // then a stretch here, doubled after every try that does not pay.
        let slow = StdDuration::from_micros(80);
        assert_eq!(run(&mut h, JUDGE_AFTER + INLINE_STRETCH, slow), JUDGE_AFTER);
        assert_eq!(
            run(&mut h, JUDGE_AFTER + 2 * INLINE_STRETCH, slow),
            JUDGE_AFTER
        );
        assert_eq!(
            run(&mut h, JUDGE_AFTER + 4 * INLINE_STRETCH, slow),
            JUDGE_AFTER
        );
        // When it pays again, it stays, and the next stretch is short again.
        assert_eq!(run(&mut h, 500, StdDuration::from_micros(5)), 500);
        assert_eq!(h.stretch, INLINE_STRETCH);
    }

    #[test]
    fn always_never_measures_itself_out() {
        let mut h = Handoff::new(HandoffPolicy::Always);
        assert_eq!(run(&mut h, 1000, StdDuration::from_millis(5)), 1000);
    }
}
