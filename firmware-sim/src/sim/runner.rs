//! Runners: put a [`SimRig`] on any [`CanBus`] and move time.
//!
//! Two modes, one loop shape (receive a frame, hand it to the rig, send what the drives
//! queued), differing only in what moves simulated time:
//!
//! - [`Mode::LockStep`]: time moves **only on SYNC**. A SYNC frame at simulated time `t`
//!   is handed to the rig (drives apply their RPDOs and queue their TPDOs), everything
//!   queued is sent, then the rig runs to `t + period` and what it queued meanwhile
//!   (heartbeats, EMCYs, event TPDOs) is sent. Other frames are handled at the current
//!   simulated time. `period` is the communication cycle period 0x1006 of the first live
//!   drive (the host writes it at bring-up), else [`RunOptions::fallback_period`], else the
//!   run stops with [`SimError::NoPeriod`]. The output is a function of the input frame
//!   sequence alone: same frames in, same frames out, bit for bit. Note that nothing
//!   happens on the sim side between SYNCs — a host that expects heartbeats before it
//!   starts SYNC must not use lock-step. With [`RunOptions::events_at_next_sync`] what
//!   the physics queues waits for the next SYNC: the frames on the bus and their order
//!   then depend on the frames received alone, never on how long the physics took, which
//!   lets [`run_on_worker`] run the physics on another thread while the host computes.
//! - [`Mode::RealTime`]: simulated time follows the wall clock (tokio's clock, so paused
//!   test runtimes work too). Every [`RunOptions::slice`] the rig runs up to now; a frame
//!   that arrives is handled after running the rig up to its arrival. After each slice the
//!   lag (wall time − simulated time) is measured ([`LagStats`]); above
//!   [`RunOptions::lag_warning`] a [`RunnerEvent::Lagging`] is reported (at most once a
//!   second), above [`RunOptions::max_lag`] the run fails with [`SimError::FellBehind`].
//!
//! Fault injection on the wire: [`RunOptions::drop_rate`] drops frames at a seeded rate in
//! both directions (each direction its own deterministic generator), counted in
//! [`RunnerStats`]. Per-axis faults live in the rig ([`SimRig::schedule_fault`]).
//!
//! [`run`] boots the drives first (boot-up messages go out), then serves until `stop`
//! completes or the bus fails.

use std::future::Future;
use std::pin::pin;
use std::sync::Arc;

use tether_drivers::{BusError, CanAnyFrame, CanBus, ManualClock};
use tether_hal::can::Frame;
use tether_hal::can::Id;
use tether_hal::time::Duration;
use tether_hal::Instant;
use tether_models::plant::Plant;

use super::rig::{RigStats, SimRig};
use super::worker::{Job, PhysicsWorker};

/// What moves simulated time.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// One SYNC period per SYNC frame; deterministic.
    LockStep,
    /// The wall clock.
    RealTime,
}

impl Mode {
    /// `lock-step` or `real-time`.
    pub fn name(self) -> &'static str {
        match self {
            Mode::LockStep => "lock-step",
            Mode::RealTime => "real-time",
        }
    }
}

impl std::str::FromStr for Mode {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "lock-step" | "lockstep" => Ok(Mode::LockStep),
            "real-time" | "realtime" => Ok(Mode::RealTime),
            _ => Err(format!(
                "unknown mode `{s}`: expected `lock-step` or `real-time`"
            )),
        }
    }
}

/// Something a running runner reports as it happens.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum RunnerEvent {
    /// Real time: the simulation is this far behind the wall clock (above the warning
    /// threshold).
    Lagging {
        /// Wall time − simulated time.
        lag: Duration,
        /// Simulated time.
        sim_time: Instant,
    },
}

/// Receives [`RunnerEvent`]s.
pub type EventSink = Box<dyn FnMut(RunnerEvent) + Send>;

/// How a runner runs.
pub struct RunOptions {
    /// What moves time.
    pub mode: Mode,
    /// Lock-step: SYNC period when 0x1006 is 0.
    pub fallback_period: Option<Duration>,
    /// Probability that a frame is dropped, each direction, 0–1.
    pub drop_rate: f64,
    /// Seed of the drop generators.
    pub drop_seed: u64,
    /// Real time: how often the physics catches up with the wall clock.
    pub slice: Duration,
    /// Real time: lag above which [`RunnerEvent::Lagging`] is reported.
    pub lag_warning: Duration,
    /// Real time: lag above which the run fails; `None` never fails.
    pub max_lag: Option<Duration>,
    /// Lock-step: a clock to set to simulated time before each send (give it the
    /// in-process bus, and frames are stamped with simulated time).
    pub clock: Option<ManualClock>,
    /// Where [`RunnerEvent`]s go (`None`: nowhere).
    pub events: Option<EventSink>,
    /// Lock-step: what the physics queues between two SYNCs (heartbeats, EMCYs, event
    /// TPDOs) is sent when the next SYNC arrives, just before that SYNC's answer (or
    /// before the rig's reply to any other frame, or when the run stops), instead of as
    /// soon as the physics has run. The SYNC's answer (the TPDOs sampled at it) still goes
    /// out at once, before the physics runs, so the host computes meanwhile. For rigs and a
    /// host in one process: a host that answers a SYNC's TPDOs with its RPDOs and the next
    /// SYNC can no longer race the physics' frames, so the frames and their order depend
    /// on the frames received alone, whichever thread runs which physics
    /// ([`run_on_worker`]). Those frames reach the host one SYNC later, still before the
    /// next answer and with the same time stamps; a lock-step host reads them there
    /// anyway, because it stops reading once a cycle's answers are in. Off by default:
    /// across processes there is no race to remove.
    pub events_at_next_sync: bool,
}

impl RunOptions {
    /// Defaults for `mode`: no fallback period, no drops, 0.5 ms slices, warn at 5 ms of
    /// lag, never fail on lag.
    pub fn new(mode: Mode) -> Self {
        RunOptions {
            mode,
            fallback_period: None,
            drop_rate: 0.0,
            drop_seed: super::config::DEFAULT_DROP_SEED,
            slice: Duration::from_micros(500),
            lag_warning: Duration::from_millis(5),
            max_lag: None,
            clock: None,
            events: None,
            events_at_next_sync: false,
        }
    }
}

impl std::fmt::Debug for RunOptions {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RunOptions")
            .field("mode", &self.mode)
            .field("fallback_period", &self.fallback_period)
            .field("drop_rate", &self.drop_rate)
            .field("slice", &self.slice)
            .field("max_lag", &self.max_lag)
            .finish_non_exhaustive()
    }
}

/// How far a real-time run lagged the wall clock, measured after each slice.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LagStats {
    /// Slices measured.
    pub samples: u64,
    /// Largest lag.
    pub max: Duration,
    /// Sum of lags (for the mean).
    pub total: Duration,
    /// Slices whose lag exceeded the warning threshold.
    pub over_warning: u64,
}

impl LagStats {
    /// Mean lag.
    pub fn mean(&self) -> Duration {
        if self.samples == 0 {
            Duration::ZERO
        } else {
            self.total / u32::try_from(self.samples).unwrap_or(u32::MAX)
        }
    }

    fn record(&mut self, lag: Duration, warning: Duration) {
        self.samples += 1;
        self.max = self.max.max(lag);
        self.total += lag;
        self.over_warning += u64::from(lag > warning);
    }
}

/// What a runner did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RunnerStats {
    /// Frames received and handed to the rig.
    pub frames_in: u64,
    /// Frames the rig sent.
    pub frames_out: u64,
    /// Received frames dropped by injection.
    pub dropped_in: u64,
    /// Frames of the rig dropped by injection.
    pub dropped_out: u64,
    /// SYNC frames handled.
    pub syncs: u64,
    /// Transient bus errors survived (error frames, full transmit queue).
    pub bus_errors: u64,
    /// Real time: lag statistics.
    pub lag: LagStats,
}

/// Everything a finished run reports.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SimReport {
    /// The rig's physics.
    pub rig: RigStats,
    /// The runner's traffic and timing.
    pub runner: RunnerStats,
    /// Simulated time at the end.
    pub sim_time: Instant,
}

/// Why a run stopped early.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The bus failed (not a transient error).
    #[error("{0}")]
    Bus(#[from] BusError),
    /// Lock-step needs a SYNC period and had none.
    #[error(
        "lock-step: a SYNC arrived on `{bus}` but the communication cycle period 0x1006 is 0 \
         and no fallback period is set; write 0x1006 at bring-up or give --period-ms"
    )]
    NoPeriod {
        /// The bus.
        bus: String,
    },
    /// Real time: the simulation fell too far behind the wall clock.
    #[error(
        "real-time: the simulation on `{bus}` lags the wall clock by {lag:?} (limit {limit:?}); \
         the machine is too slow for real time, use lock-step or a coarser setting"
    )]
    FellBehind {
        /// The bus.
        bus: String,
        /// Lag when it gave up.
        lag: Duration,
        /// The limit.
        limit: Duration,
    },
    /// The simulator thread could not start or died.
    #[error("simulator thread: {0}")]
    Thread(String),
}

/// SplitMix64: a tiny deterministic generator for the drop decisions.
#[derive(Clone, Copy, Debug)]
struct Drops {
    state: u64,
    rate: f64,
}

impl Drops {
    fn new(rate: f64, seed: u64) -> Self {
        let rate = if rate.is_nan() {
            0.0
        } else {
            rate.clamp(0.0, 1.0)
        };
        Drops { state: seed, rate }
    }

    fn drop_next(&mut self) -> bool {
        if self.rate <= 0.0 {
            return false;
        }
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        ((z >> 11) as f64 * (1.0 / (1u64 << 53) as f64)) < self.rate
    }
}

/// Where the rig is while a loop runs.
enum Home<'a, P: Plant> {
    /// The caller's.
    Borrowed(&'a mut SimRig<P>),
    /// Boxed, so that it can go to a physics worker and come back; `None` only while it is
    /// there, and then the loop awaits it and does nothing else.
    Boxed(Option<Box<SimRig<P>>>),
}

const AWAY: &str = "the rig is away only while the loop awaits the physics worker";

/// Hands a boxed rig and its physics up to an instant to a worker; gives both back (or
/// the job's panic).
type Offload<'a, P> = Box<
    dyn Fn(Box<SimRig<P>>, Physics, Instant) -> Job<(Box<SimRig<P>>, Physics)> + Send + Sync + 'a,
>;

struct Loop<'a, P: Plant, B: CanBus> {
    home: Home<'a, P>,
    offload: Option<Offload<'a, P>>,
    bus: &'a B,
    opts: &'a mut RunOptions,
    stats: RunnerStats,
    drop_in: Drops,
    drop_out: Drops,
    last_warning: Option<tokio::time::Instant>,
    /// [`RunOptions::events_at_next_sync`]: the frames of the last physics run, not sent yet.
    held: Physics,
    /// A SYNC's answer, sent at once (a buffer kept for its capacity).
    answer: Vec<CanAnyFrame>,
    /// A SYNC the physics worker took and handed to the rig, with the time it runs to:
    /// [`Loop::lock_step`] goes on with it.
    taken_sync: Option<Instant>,
}

/// A rig's physics from one SYNC to the next with [`RunOptions::events_at_next_sync`]:
/// what it queued (heartbeats, EMCYs, event TPDOs) is kept until the next SYNC. Travels
/// with the rig to the worker and back; there, the frames the host sent meanwhile are
/// handled as well ([`Physics::take_frames`]).
#[derive(Debug, Default)]
struct Physics {
    queued: Vec<CanAnyFrame>,
    /// Where taking frames stopped.
    taken: Taken,
    /// Frames taken off the bus, and transient bus errors skipped, by [`Physics::take_frames`].
    frames_in: u64,
    bus_errors: u64,
}

/// Where [`Physics::take_frames`] stopped.
#[derive(Debug, Default)]
enum Taken {
    /// At an empty queue: the loop receives what comes next.
    #[default]
    Nothing,
    /// After a SYNC: its answer waits in the rig's queue.
    Sync,
    /// After a frame the rig replied to: the reply's first frame (the rest wait in the
    /// rig's queue).
    Reply(CanAnyFrame),
    /// The bus failed.
    Failed(BusError),
}

fn is_sync<P: Plant>(rig: &SimRig<P>, f: &CanAnyFrame) -> bool {
    matches!(f.id(), Id::Standard(s) if s.as_raw() == rig.sync_cob_id())
        && !f.is_remote_frame()
        && f.dlc() <= 1
}

impl Physics {
    fn run<P: Plant>(&mut self, rig: &mut SimRig<P>, until: Instant) {
        rig.advance_to(until);
        self.queued
            .extend(std::iter::from_fn(|| rig.poll_transmit::<CanAnyFrame>()));
    }

    /// On the worker, after the physics: hand the rig the frames queued meanwhile (the
    /// host's RPDOs and next SYNC), up to and including the next SYNC or the first frame
    /// the rig replies to, and leave the sending to the loop. The rig sees the same frames
    /// in the same order as when the loop hands them over, and the loop sends the same
    /// frames in the same order; only the work of handling them moves off the loop's
    /// thread, where the host and the other rig wait for it.
    fn take_frames<P: Plant, B: CanBus>(&mut self, rig: &mut SimRig<P>, bus: &B) {
        self.taken = Taken::Nothing;
        loop {
            let f = match bus.try_recv() {
                Ok(Some(rx)) => rx.frame,
                Ok(None) => return,
                Err(e) if e.is_transient() => {
                    self.bus_errors += 1;
                    continue;
                }
                Err(e) => {
                    self.taken = Taken::Failed(e);
                    return;
                }
            };
            self.frames_in += 1;
            let sync = is_sync(rig, &f);
            rig.handle_frame(&f);
            if sync {
                self.taken = Taken::Sync;
                return;
            }
            if let Some(first) = rig.poll_transmit::<CanAnyFrame>() {
                self.taken = Taken::Reply(first);
                return;
            }
        }
    }
}

/// Pending once (re-scheduled at once, behind the tasks already ready), then ready. Not
/// `tokio::task::yield_now`: that defers the task until after the runtime has polled its
/// I/O driver, a system call per SYNC.
struct YieldOnce(bool);

impl Future for YieldOnce {
    type Output = ();
    fn poll(
        mut self: std::pin::Pin<&mut Self>,
        cx: &mut std::task::Context<'_>,
    ) -> std::task::Poll<()> {
        if self.0 {
            return std::task::Poll::Ready(());
        }
        self.0 = true;
        cx.waker().wake_by_ref();
        std::task::Poll::Pending
    }
}

impl<P: Plant, B: CanBus> Loop<'_, P, B> {
    fn rig(&mut self) -> &mut SimRig<P> {
        match &mut self.home {
            Home::Borrowed(r) => r,
            Home::Boxed(b) => b.as_mut().expect(AWAY),
        }
    }

    fn rig_ref(&self) -> &SimRig<P> {
        match &self.home {
            Home::Borrowed(r) => r,
            Home::Boxed(b) => b.as_ref().expect(AWAY),
        }
    }

    /// The physics up to `until` ([`Physics`]): here, or on the physics worker while this
    /// task yields (other tasks of this thread run meanwhile: the host, the other rig),
    /// and there the frames queued meanwhile too.
    async fn physics(&mut self, until: Instant) {
        let mut held = std::mem::take(&mut self.held);
        if let (Some(offload), Home::Boxed(slot)) = (&self.offload, &mut self.home) {
            let rig = slot.take().expect(AWAY);
            match offload(rig, held, until).await {
                Ok((rig, done)) => {
                    *slot = Some(rig);
                    held = done;
                }
                // As if the physics had panicked here, as it does without a worker.
                Err(panic) => std::panic::resume_unwind(panic),
            }
        } else {
            // A rig that hands its physics to a worker may be next in line: let it start.
            YieldOnce(false).await;
            held.run(self.rig(), until);
        }
        self.stats.frames_in += std::mem::take(&mut held.frames_in);
        self.stats.bus_errors += std::mem::take(&mut held.bus_errors);
        self.held = held;
    }

    /// [`RunOptions::events_at_next_sync`]: send what the last physics run queued, stamped
    /// with the rig's time (the SYNC it ran to).
    async fn send_held(&mut self) -> Result<(), SimError> {
        if self.held.queued.is_empty() {
            return Ok(());
        }
        self.stamp_at_rig_time();
        let held = std::mem::take(&mut self.held.queued);
        let (held, sent) = self.send_kept(held).await;
        self.held.queued = held;
        sent
    }

    /// Lock-step: what is sent next is stamped with the rig's time.
    fn stamp_at_rig_time(&self) {
        if let Some(c) = &self.opts.clock {
            c.set(self.rig_ref().time());
        }
    }

    /// Send a buffer's frames and hand the buffer back empty, for its capacity.
    async fn send_kept(
        &mut self,
        mut frames: Vec<CanAnyFrame>,
    ) -> (Vec<CanAnyFrame>, Result<(), SimError>) {
        let sent = self.send_all(&frames).await;
        frames.clear();
        (frames, sent)
    }

    async fn flush(&mut self) -> Result<(), SimError> {
        self.stamp_at_rig_time();
        while let Some(f) = self.rig().poll_transmit::<CanAnyFrame>() {
            self.send(&f).await?;
        }
        Ok(())
    }

    async fn send(&mut self, f: &CanAnyFrame) -> Result<(), SimError> {
        if self.drop_out.drop_next() {
            self.stats.dropped_out += 1;
            return Ok(());
        }
        match self.bus.send(f).await {
            Ok(()) => self.stats.frames_out += 1,
            Err(e) if e.is_transient() => self.stats.bus_errors += 1,
            Err(e) => return Err(e.into()),
        }
        Ok(())
    }

    fn is_sync(&self, f: &CanAnyFrame) -> bool {
        is_sync(self.rig_ref(), f)
    }

    /// A received frame (or error): the frame to handle, if any survives.
    fn receive(
        &mut self,
        r: Result<tether_drivers::Received, BusError>,
    ) -> Result<Option<CanAnyFrame>, SimError> {
        match r {
            Ok(_) if self.drop_in.drop_next() => {
                self.stats.dropped_in += 1;
                Ok(None)
            }
            Ok(rx) => {
                self.stats.frames_in += 1;
                Ok(Some(rx.frame))
            }
            Err(e) if e.is_transient() => {
                self.stats.bus_errors += 1;
                Ok(None)
            }
            Err(e) => Err(e.into()),
        }
    }

    async fn lock_step_frame(&mut self, f: CanAnyFrame) -> Result<(), SimError> {
        let sync = self.is_sync(&f);
        let deferred = self.opts.events_at_next_sync;
        if deferred && sync {
            self.send_held().await?;
        }
        self.rig().handle_frame(&f);
        if !sync {
            if let Some(first) = deferred.then(|| self.rig().poll_transmit()).flatten() {
                return self.reply(first).await;
            }
            return self.flush().await;
        }
        let until = self.next_sync_time()?;
        if !deferred {
            self.flush().await?;
            self.rig().advance_to(until);
            return self.flush().await;
        }
        self.answer_and_run(until).await
    }

    /// A SYNC was handed to the rig: count it; when it runs to (the next SYNC's time).
    fn next_sync_time(&mut self) -> Result<Instant, SimError> {
        self.stats.syncs += 1;
        // A SYNC does not change 0x1006: reading it before or after handing the SYNC over
        // is the same.
        let period = self
            .rig_ref()
            .communication_cycle_period()
            .or(self.opts.fallback_period)
            .ok_or_else(|| SimError::NoPeriod {
                bus: self.bus.name().to_owned(),
            })?;
        Ok(self.rig_ref().time() + period)
    }

    /// [`RunOptions::events_at_next_sync`]: the rig replied to a frame other than a SYNC.
    /// The reply follows what the rig queued before it.
    async fn reply(&mut self, first: CanAnyFrame) -> Result<(), SimError> {
        self.send_held().await?;
        self.stamp_at_rig_time();
        self.send(&first).await?;
        self.flush().await
    }

    /// [`RunOptions::events_at_next_sync`], a SYNC handed to the rig: send its answer, run
    /// the physics to `until`, and go on as the frames the worker took ask. A SYNC it took
    /// is left in [`Loop::taken_sync`] for the loop, which looks at its stop first.
    async fn answer_and_run(&mut self, until: Instant) -> Result<(), SimError> {
        self.flush_answer(until).await?;
        self.physics(until).await;
        match std::mem::take(&mut self.held.taken) {
            Taken::Nothing => Ok(()),
            Taken::Failed(e) => Err(e.into()),
            Taken::Reply(first) => self.reply(first).await,
            Taken::Sync => {
                // As `lock_step_frame` does for a SYNC it hands over itself.
                self.send_held().await?;
                self.taken_sync = Some(self.next_sync_time()?);
                Ok(())
            }
        }
    }

    /// Send a SYNC's answer (what the rig queued on it) at the SYNC's time, then move the
    /// clock to where the rig's run to `until` will end: whatever is sent from now on (the
    /// host's RPDOs and next SYNC, the held frames) is stamped there, whether or not the
    /// physics has run yet.
    async fn flush_answer(&mut self, until: Instant) -> Result<(), SimError> {
        let mut answer = std::mem::take(&mut self.answer);
        answer.extend(std::iter::from_fn(|| {
            self.rig().poll_transmit::<CanAnyFrame>()
        }));
        self.stamp_at_rig_time();
        let (answer, sent) = self.send_kept(answer).await;
        self.answer = answer;
        if let Some(c) = &self.opts.clock {
            // Whole physics steps: where the rig will be, `until` rounded down to a step.
            c.set(self.rig_ref().time_reached_by(until));
        }
        sent
    }

    async fn send_all(&mut self, frames: &[CanAnyFrame]) -> Result<(), SimError> {
        if self.drop_out.rate > 0.0 {
            for f in frames {
                self.send(f).await?;
            }
            return Ok(());
        }
        // As `send` frame by frame, in one batch.
        let done = tether_drivers::send_all_past_transient(self.bus, frames).await;
        self.stats.frames_out += done.sent as u64;
        self.stats.bus_errors += done.transient as u64;
        done.result.map_err(SimError::from)
    }

    async fn lock_step(&mut self, stop: impl Future<Output = ()>) -> Result<(), SimError> {
        let mut stop = pin!(stop);
        let mut stopped = false;
        loop {
            let r = tokio::select! {
                biased;
                // What the last physics run queued is still news to whoever listens.
                _ = &mut stop => return self.send_held().await,
                r = self.bus.recv() => r,
            };
            let mut next = Some(r);
            while let Some(r) = next {
                if let Some(f) = self.receive(r)? {
                    self.lock_step_frame(f).await?;
                }
                // A SYNC the worker took: go on with it, after a look at `stop` (a worker
                // keeping up with the host takes SYNC after SYNC, and an injected failure
                // waits in `stop`). A stop seen here ends the run after the frames already
                // queued, as one seen at an empty queue does.
                while let Some(until) = self.taken_sync.take() {
                    if !stopped {
                        stopped = std::future::poll_fn(|cx| {
                            std::task::Poll::Ready(stop.as_mut().poll(cx).is_ready())
                        })
                        .await;
                    }
                    self.answer_and_run(until).await?;
                }
                // Frames already queued are taken before `stop` is looked at again: fewer
                // polls (a cycle brings four frames), and the same frames either way,
                // since a stop only comes once the queue is empty.
                next = self.bus.try_recv().transpose();
            }
            if stopped {
                return self.send_held().await;
            }
        }
    }

    /// Real time: run the rig up to the wall clock.
    fn catch_up(&mut self, start_wall: tokio::time::Instant, start_sim: Instant) {
        let target = start_sim + start_wall.elapsed();
        self.rig().advance_to(target);
    }

    fn measure_lag(
        &mut self,
        start_wall: tokio::time::Instant,
        start_sim: Instant,
    ) -> Result<(), SimError> {
        let wall = start_sim + start_wall.elapsed();
        let lag = wall - self.rig_ref().time();
        self.stats.lag.record(lag, self.opts.lag_warning);
        if let Some(limit) = self.opts.max_lag.filter(|l| lag > *l) {
            return Err(SimError::FellBehind {
                bus: self.bus.name().to_owned(),
                lag,
                limit,
            });
        }
        if lag > self.opts.lag_warning {
            let now = tokio::time::Instant::now();
            let due = self
                .last_warning
                .is_none_or(|t| now - t >= Duration::from_secs(1));
            if due {
                self.last_warning = Some(now);
                let sim_time = self.rig_ref().time();
                if let Some(sink) = self.opts.events.as_mut() {
                    sink(RunnerEvent::Lagging { lag, sim_time });
                }
            }
        }
        Ok(())
    }

    async fn real_time(&mut self, stop: impl Future<Output = ()>) -> Result<(), SimError> {
        let mut stop = pin!(stop);
        let start_wall = tokio::time::Instant::now();
        let start_sim = self.rig_ref().time();
        let mut tick = tokio::time::interval(self.opts.slice.max(Duration::from_micros(50)));
        tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        loop {
            // The bus before the slice timer: when the physics lags, every catch-up outlasts
            // a slice and the timer is always ready, so a timer-first select would never
            // look at the bus again (a loaded VM saw SDO answers 0.6 s apart).
            tokio::select! {
                biased;
                _ = &mut stop => return Ok(()),
                r = self.bus.recv() => {
                    let first = self.receive(r)?;
                    self.catch_up(start_wall, start_sim);
                    // Everything that queued meanwhile, at this time, before the next catch-up.
                    let mut next = first;
                    loop {
                        if let Some(f) = next {
                            self.stats.syncs += u64::from(self.is_sync(&f));
                            self.rig().handle_frame(&f);
                        }
                        let r = match self.bus.try_recv() {
                            Ok(None) => break,
                            Ok(Some(rx)) => Ok(rx),
                            Err(e) => Err(e),
                        };
                        next = self.receive(r)?;
                    }
                    self.flush().await?;
                }
                _ = tick.tick() => {
                    self.catch_up(start_wall, start_sim);
                    self.flush().await?;
                    self.measure_lag(start_wall, start_sim)?;
                }
            }
        }
    }
}

/// Boot the rig's drives and serve `bus` in `opts.mode` until `stop` completes (`Ok`) or
/// the bus fails / lock-step lacks a period / real time falls behind (`Err`). The rig
/// stays the caller's: read its stats and plant after. Returns the runner's statistics
/// (also on error, through [`run_with_stats`]).
pub async fn run<P: Plant, B: CanBus>(
    rig: &mut SimRig<P>,
    bus: &B,
    opts: &mut RunOptions,
    stop: impl Future<Output = ()>,
) -> Result<RunnerStats, SimError> {
    let (stats, r) = run_with_stats(rig, bus, opts, stop).await;
    r.map(|()| stats)
}

/// [`run`], returning the statistics whatever the outcome.
pub async fn run_with_stats<P: Plant, B: CanBus>(
    rig: &mut SimRig<P>,
    bus: &B,
    opts: &mut RunOptions,
    stop: impl Future<Output = ()>,
) -> (RunnerStats, Result<(), SimError>) {
    let mut l = Loop::new(Home::Borrowed(rig), None, bus, opts);
    let r = l.serve(stop).await;
    (l.stats, r)
}

/// [`run_with_stats`] with the rig's lock-step SYNC work on `worker`: from a SYNC to the
/// next the rig is on the worker thread and this task yields, so that another rig on this
/// thread runs at the same time. After the physics the job also hands the rig the frames
/// that arrived meanwhile, up to the next SYNC (not with frame loss injected: the drop
/// generator is this task's). Sets [`RunOptions::events_at_next_sync`]: frames are sent by
/// this task, and the bus sees the same frames in the same order with the same time stamps
/// as in such a run without a worker, bit for bit. Real time runs its physics here.
/// Gives the rig back.
pub async fn run_on_worker<P: Plant + Send + 'static, B: CanBus + Send + Sync + 'static>(
    rig: Box<SimRig<P>>,
    bus: Arc<B>,
    opts: &mut RunOptions,
    stop: impl Future<Output = ()>,
    worker: &PhysicsWorker,
) -> (Box<SimRig<P>>, RunnerStats, Result<(), SimError>) {
    // With frame loss injected the loop must see every frame (the drop generator is its).
    let take_frames = opts.drop_rate.is_nan() || opts.drop_rate <= 0.0;
    let job_bus = bus.clone();
    let offload: Offload<'_, P> = Box::new(move |mut rig, mut physics, until| {
        let bus = job_bus.clone();
        worker.run(move || {
            physics.run(&mut rig, until);
            if take_frames {
                physics.take_frames(&mut rig, &*bus);
            }
            (rig, physics)
        })
    });
    opts.events_at_next_sync = true;
    let mut l = Loop::new(Home::Boxed(Some(rig)), Some(offload), &*bus, opts);
    let r = l.serve(stop).await;
    let rig = match l.home {
        Home::Boxed(b) => b.expect(AWAY),
        Home::Borrowed(_) => unreachable!("run_on_worker boxes the rig"),
    };
    (rig, l.stats, r)
}

impl<'a, P: Plant, B: CanBus> Loop<'a, P, B> {
    fn new(
        home: Home<'a, P>,
        offload: Option<Offload<'a, P>>,
        bus: &'a B,
        opts: &'a mut RunOptions,
    ) -> Self {
        Loop {
            home,
            offload,
            bus,
            drop_in: Drops::new(opts.drop_rate, opts.drop_seed),
            drop_out: Drops::new(opts.drop_rate, opts.drop_seed ^ 0xD1B5_4A32_D192_ED03),
            opts,
            stats: RunnerStats::default(),
            last_warning: None,
            held: Physics::default(),
            answer: Vec::new(),
            taken_sync: None,
        }
    }

    async fn serve(&mut self, stop: impl Future<Output = ()>) -> Result<(), SimError> {
        self.rig().boot();
        self.flush().await?;
        match self.opts.mode {
            Mode::LockStep => self.lock_step(stop).await,
            Mode::RealTime => self.real_time(stop).await,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn drops_follow_the_rate_and_the_seed() {
        let count = |seed| {
            let mut d = Drops::new(0.2, seed);
            (0..10_000).filter(|_| d.drop_next()).count()
        };
        let n = count(1);
        assert!((1_800..2_200).contains(&n), "{n}");
        assert_eq!(count(1), n);
        assert_ne!(count(2), n);
        let mut none = Drops::new(0.0, 1);
        assert!(!(0..1000).any(|_| none.drop_next()));
    }

    #[test]
    fn modes_parse() {
        assert_eq!("lock-step".parse::<Mode>().unwrap(), Mode::LockStep);
        assert_eq!("real-time".parse::<Mode>().unwrap(), Mode::RealTime);
        assert!("fast".parse::<Mode>().is_err());
    }
}
