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
    /// blocks (no spinning). The frames are the same either way.
    pub fn with_physics_thread(self, name: &str) -> std::io::Result<Self>
    where
        P: Send + 'static,
    {
        let t = PhysicsThread::start(name)?;
        self.lock().physics = Some(t);
        Ok(self)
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
            let (lockstep, panic_at, inline) = (&mut g.lockstep, g.panic_at, g.physics.is_none());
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
                        rig.advance_to(until);
                        lockstep.physics_done(rig);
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
    let back = match &g.physics {
        Some(t) => t.wait(),
        None => return,
    };
    match back {
        Ok(mut rig) => {
            g.lockstep.physics_done(&mut rig);
            g.rig = Some(rig);
        }
        Err(why) => g.failure = Some(SimFailure::Panic(why)),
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
