//! Runners: put a [`SimRig`] on any [`CanBus`] and move time.
//!
//! Two modes, one loop shape (receive a frame, hand it to the rig, send what the drives
//! queued), differing only in what moves simulated time:
//!
//! - [`Mode::LockStep`]: time moves **only on SYNC**: the [`LockStep`] state machine (see
//!   [`super::lockstep`]) with this bus around it. The output is a function of the input
//!   frame sequence alone: same frames in, same frames out, bit for bit. Nothing happens on
//!   the sim side between SYNCs — a host that expects heartbeats before it starts SYNC
//!   must not use lock-step. A host in the same process steps a rig itself instead
//!   ([`super::stepped`]).
//! - [`Mode::RealTime`]: simulated time follows the wall clock (tokio's clock, so paused
//!   test runtimes work too). Every [`RunOptions::slice`] the rig runs up to now; a frame
//!   that arrives is handled after running the rig up to its arrival. After each slice the
//!   lag (wall time − simulated time) is measured ([`LagStats`]); above
//!   [`RunOptions::lag_warning`] a [`RunnerEvent::Lagging`] is reported (at most once a
//!   second), above [`RunOptions::max_lag`] the run fails with [`SimError::FellBehind`].
//!
//! Fault injection on the wire: [`RunOptions::drop_rate`] drops frames at a seeded rate in
//! both directions (each direction its own deterministic generator, [`Drops`]), counted
//! in [`RunnerStats`]. Per-axis faults live in the rig ([`SimRig::schedule_fault`]).
//!
//! [`run`] boots the drives first (boot-up messages go out), then serves until `stop`
//! completes or the bus fails.

use std::future::Future;
use std::pin::pin;

use tether_drivers::{BusError, CanAnyFrame, CanBus, ManualClock};
use tether_hal::time::Duration;
use tether_hal::Instant;
use tether_models::plant::Plant;

use super::lockstep::{
    is_sync, Drops, Events, LockStep, LockStepOptions, Outgoing, DROP_OUT_SEED_XOR,
};
use super::rig::{RigStats, SimRig};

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
    /// Lock-step: when what the physics queues between two SYNCs (heartbeats, EMCYs,
    /// event TPDOs) goes out ([`Events`]); [`Events::AtOnce`] by default.
    pub lock_step_events: Events,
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
            lock_step_events: Events::AtOnce,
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

struct Loop<'a, P: Plant, B: CanBus> {
    rig: &'a mut SimRig<P>,
    bus: &'a B,
    opts: &'a mut RunOptions,
    /// Real time: the traffic (lock-step keeps its own in [`LockStep`]).
    stats: RunnerStats,
    drop_in: Drops,
    drop_out: Drops,
    last_warning: Option<tokio::time::Instant>,
}

/// Send a lock-step answer, each frame stamped with its bus time on the in-process bus;
/// then the clock is where the state machine's bus time is.
async fn send_out<B: CanBus>(
    bus: &B,
    clock: Option<&ManualClock>,
    ls: &mut LockStep,
    out: &mut Vec<Outgoing>,
) -> Result<(), SimError> {
    for o in out.drain(..) {
        if let Some(c) = clock {
            c.set(o.at);
        }
        match bus.send(&o.frame).await {
            Ok(()) => {}
            Err(e) if e.is_transient() => ls.count_unsent(),
            Err(e) => return Err(e.into()),
        }
    }
    if let Some(c) = clock {
        c.set(ls.bus_time());
    }
    Ok(())
}

impl<P: Plant, B: CanBus> Loop<'_, P, B> {
    async fn flush(&mut self) -> Result<(), SimError> {
        while let Some(f) = self.rig.poll_transmit::<CanAnyFrame>() {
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

    /// Lock-step: every frame through [`LockStep`], its answer sent before the next frame
    /// is taken. A stop is looked at only at an empty queue, so a run ends after the frames
    /// already queued, with what the last physics run queued (if held) sent.
    async fn lock_step(&mut self, stop: impl Future<Output = ()>) -> Result<(), SimError> {
        let mut ls = LockStep::new(
            self.bus.name(),
            LockStepOptions {
                events: self.opts.lock_step_events,
                fallback_period: self.opts.fallback_period,
                drop_rate: self.opts.drop_rate,
                drop_seed: self.opts.drop_seed,
            },
        );
        let clock = self.opts.clock.clone();
        let mut out = Vec::new();
        let r = async {
            ls.boot(self.rig, &mut out);
            send_out(self.bus, clock.as_ref(), &mut ls, &mut out).await?;
            let mut stop = pin!(stop);
            loop {
                let r = tokio::select! {
                    biased;
                    _ = &mut stop => {
                        ls.finish(self.rig, &mut out);
                        return send_out(self.bus, clock.as_ref(), &mut ls, &mut out).await;
                    }
                    r = self.bus.recv() => r,
                };
                let mut next = Some(r);
                while let Some(r) = next {
                    match r {
                        Ok(rx) => ls.receive(self.rig, &rx.frame, &mut out)?,
                        Err(e) if e.is_transient() => ls.count_bus_error(),
                        Err(e) => return Err(e.into()),
                    }
                    send_out(self.bus, clock.as_ref(), &mut ls, &mut out).await?;
                    // Frames already queued before `stop` is looked at again: fewer polls.
                    next = self.bus.try_recv().transpose();
                }
            }
        }
        .await;
        self.stats = ls.stats();
        r
    }

    /// Real time: run the rig up to the wall clock.
    fn catch_up(&mut self, start_wall: tokio::time::Instant, start_sim: Instant) {
        let target = start_sim + start_wall.elapsed();
        self.rig.advance_to(target);
    }

    fn measure_lag(
        &mut self,
        start_wall: tokio::time::Instant,
        start_sim: Instant,
    ) -> Result<(), SimError> {
        let wall = start_sim + start_wall.elapsed();
        let lag = wall - self.rig.time();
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
                let sim_time = self.rig.time();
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
        let start_sim = self.rig.time();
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
                            self.stats.syncs += u64::from(is_sync(self.rig, &f));
                            self.rig.handle_frame(&f);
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
    let mut l = Loop {
        rig,
        bus,
        drop_in: Drops::new(opts.drop_rate, opts.drop_seed),
        drop_out: Drops::new(opts.drop_rate, opts.drop_seed ^ DROP_OUT_SEED_XOR),
        opts,
        stats: RunnerStats::default(),
        last_warning: None,
    };
    let r = match l.opts.mode {
        Mode::LockStep => l.lock_step(stop).await,
        Mode::RealTime => {
            l.rig.boot();
            match l.flush().await {
                Ok(()) => l.real_time(stop).await,
                Err(e) => Err(e),
            }
        }
    };
    (l.stats, r)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn modes_parse() {
        assert_eq!("lock-step".parse::<Mode>().unwrap(), Mode::LockStep);
        assert_eq!("real-time".parse::<Mode>().unwrap(), Mode::RealTime);
        assert!("fast".parse::<Mode>().is_err());
    }
}
