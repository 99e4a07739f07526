//! [`Cia402Rig`]: a [`RigCore`] driven over a [`CanBus`] — the async edge. It paces cycles
//! (lock-step or real time), moves frames, waits for feedback, keeps timing statistics and
//! runs the state walks (enable, disable, quick stop, fault reset) and SDO transfers that
//! span cycles.

use socketcan::CanAnyFrame;
use tether_canopen::cia402::State402;
use tether_canopen::sdo::{ObjectAddr, SdoData};
use tether_canopen::CanMsg;
use tether_hal::axis::{DriveState, MotorDrive, StateRequest};
use tether_hal::cycle::{ControlCycle, CycleReport};
use tether_hal::time::Duration;
use tether_hal::Instant;
use tokio::time::Instant as TokioInstant;

use super::axis::Cia402Axis;
use super::config::{Pacing, RigBusConfig};
use super::core::{RigCore, SdoTicket};
use super::error::RigError;
use super::layout::FrameBudget;
use super::stats::TimingStats;
use crate::bus::{CanBus, Received};
use crate::clock::SharedClock;
use crate::error::BusError;

/// What a wait produced.
pub(crate) enum Wake {
    /// A frame.
    Frame(Received),
    /// The deadline passed.
    Timeout,
}

/// One rig bus, brought up by [`super::bring_up`]: its axes, cycled together.
pub struct Cia402Rig<B: CanBus> {
    bus: B,
    pub(crate) core: RigCore,
    clock: SharedClock,
    /// Protocol time of lock-step cycle 0.
    t0: Instant,
    /// Protocol time of the last cycle (or of bring-up).
    last_now: Instant,
    /// Real time: wall instant of deadline 0, and the next deadline's index.
    rt_epoch: Option<TokioInstant>,
    rt_next: u64,
    lockstep_cycles: u64,
    last_feedback_in: Option<TokioInstant>,
    stats: TimingStats,
    /// [`Self::flush`]'s batch, kept for its capacity.
    outgoing: Vec<CanAnyFrame>,
    /// The latest deadline a wait on a settled bus skipped to ([`Self::wait_clock`]).
    waited_to: Option<TokioInstant>,
}

impl<B: CanBus> Cia402Rig<B> {
    pub(crate) fn new(bus: B, core: RigCore, clock: SharedClock) -> Self {
        let t0 = clock.now();
        let c = core.config();
        let stats = TimingStats {
            bus: c.name.clone(),
            pacing: match c.pacing {
                Pacing::LockStep { .. } => "lock_step".into(),
                Pacing::RealTime => "real_time".into(),
            },
            period_us: c.cycle_period_us,
            missing_per_axis: vec![0; c.axes.len()],
            sdo_retries_per_axis: vec![0; c.axes.len()],
            ..TimingStats::default()
        };
        Cia402Rig {
            bus,
            core,
            clock,
            t0,
            last_now: t0,
            rt_epoch: None,
            rt_next: 0,
            lockstep_cycles: 0,
            last_feedback_in: None,
            outgoing: Vec::new(),
            stats,
            waited_to: None,
        }
    }

    // ---- getters ----

    /// The configuration.
    pub fn config(&self) -> &RigBusConfig {
        self.core.config()
    }

    /// The bus name, for messages.
    pub fn name(&self) -> &str {
        &self.core.config().name
    }

    /// The transport.
    pub fn bus(&self) -> &B {
        &self.bus
    }

    /// The sans-I/O core (counters, layouts, NMT states).
    pub fn core(&self) -> &RigCore {
        &self.core
    }

    /// The axes, read-only.
    pub fn axis_list(&self) -> &[Cia402Axis] {
        self.core.axes()
    }

    /// Timing statistics since bring-up.
    pub fn stats(&self) -> &TimingStats {
        &self.stats
    }

    /// Bring-up counts its SDO retries here.
    pub(crate) fn stats_mut(&mut self) -> &mut TimingStats {
        &mut self.stats
    }

    /// The frames of one cycle, for a bus-load calculator.
    pub fn frame_budget(&self) -> Vec<FrameBudget> {
        self.core.frame_budget()
    }

    /// Protocol time of the last cycle.
    pub fn now(&self) -> Instant {
        self.last_now
    }

    /// Mark an axis lost once its feedback was missing for `cycles` consecutive cycles
    /// (0: only the heartbeat consumer marks drives lost); see
    /// [`RigCore::set_lost_after_missing_cycles`].
    pub fn set_lost_after_missing_cycles(&mut self, cycles: u32) {
        self.core.set_lost_after_missing_cycles(cycles);
    }

    /// Give the transport back.
    pub fn into_bus(self) -> B {
        self.bus
    }

    fn period(&self) -> Duration {
        self.core.config().cycle_period()
    }

    /// The clock bring-up's time-outs are measured on: tokio's, moved forward to every
    /// deadline a wait on a settled bus ended at early (nothing could have come before it,
    /// so the time-out has in effect passed: a retry is due, not another wait).
    pub(crate) fn wait_clock(&self) -> TokioInstant {
        let now = TokioInstant::now();
        self.waited_to.map_or(now, |w| w.max(now))
    }

    /// Protocol time now: virtual in lock-step, the clock in real time.
    pub(crate) fn protocol_now(&mut self) -> Instant {
        let t = match self.core.config().pacing {
            Pacing::LockStep { .. } => {
                let p = self.period().as_nanos() as u64;
                self.t0 + Duration::from_nanos(p.saturating_mul(self.lockstep_cycles))
            }
            Pacing::RealTime => self.clock.now(),
        };
        self.last_now = self.last_now.max(t);
        self.last_now
    }

    // ---- I/O helpers ----

    fn bus_error(&self, source: BusError) -> RigError {
        RigError::Bus {
            bus: self.name().to_string(),
            source,
        }
    }

    /// Send everything the core queued. A frame the transport refuses for the moment (a
    /// full transmit queue) is lost like a frame lost on the wire: counted in
    /// [`TimingStats::send_failures`], and the cyclic protocol sends its successor next
    /// cycle.
    pub(crate) async fn flush(&mut self) -> Result<(), BusError> {
        // In one batch (a cycle's RPDOs and SYNC), as frame by frame.
        let mut frames = std::mem::take(&mut self.outgoing);
        frames.clear();
        while let Some(m) = self.core.poll_transmit() {
            frames.extend(m.to_frame::<CanAnyFrame>());
        }
        let done = crate::bus::send_all_past_transient(&self.bus, &frames).await;
        self.stats.send_failures += done.transient as u64;
        if done.transient > 0 {
            tracing::debug!(bus = %self.bus.name(), lost = done.transient, "transmit queue full: frames lost");
        }
        if let Err(e) = &done.result {
            tracing::error!(bus = %self.bus.name(), "send failed: {e}");
        }
        self.outgoing = frames;
        done.result
    }

    /// Whether a receive error ends the cycle: everything but transient errors, and a
    /// bus-off among those (the host's controller has left the bus). Others are counted.
    fn fatal(&mut self, e: &BusError) -> bool {
        if !e.is_transient() {
            tracing::error!(bus = %self.bus.name(), "receive failed: {e}");
            return true;
        }
        self.stats.bus_errors += 1;
        tracing::debug!(bus = %self.bus.name(), "bus error: {e}");
        matches!(e, BusError::ErrorFrame { error, .. } if error.is_bus_off())
    }

    /// Feed one received frame to the core at protocol time `now`.
    pub(crate) fn feed(&mut self, now: Instant, rx: &Received) {
        if let Some(m) = CanMsg::from_frame(&rx.frame) {
            self.core.handle_frame(now, &m);
        }
    }

    /// Feed the frames already waiting; with `to_completion`, stop right after the frame
    /// that completes this cycle's feedback. True if the feedback is complete. A bus-off
    /// error frame (or a transport failure) is returned; other error frames are counted.
    pub(crate) fn drain(&mut self, now: Instant, to_completion: bool) -> Result<bool, BusError> {
        loop {
            if to_completion && self.core.feedback_complete() {
                return Ok(true);
            }
            match self.bus.try_recv() {
                Ok(Some(rx)) => self.feed(now, &rx),
                Ok(None) => return Ok(self.core.feedback_complete()),
                Err(e) if self.fatal(&e) => return Err(e),
                Err(_) => {}
            }
        }
    }

    /// The next frame, or `Timeout` at `until` (transient bus errors are counted and
    /// skipped; a bus-off is returned).
    pub(crate) async fn recv_until(&mut self, until: TokioInstant) -> Result<Wake, BusError> {
        loop {
            if self.bus.settled() {
                // An in-memory lock-step peer said all it will say: waiting longer is idle.
                // The wait ends at once, as if `until` had come ([`Self::wait_clock`]).
                self.waited_to = Some(self.waited_to.map_or(until, |w| w.max(until)));
                return Ok(Wake::Timeout);
            }
            let r = tokio::select! {
                biased;
                r = self.bus.recv() => r,
                _ = tokio::time::sleep_until(until) => return Ok(Wake::Timeout),
            };
            match r {
                Ok(rx) => return Ok(Wake::Frame(rx)),
                Err(e) if self.fatal(&e) => return Err(e),
                Err(_) => {}
            }
        }
    }

    // ---- the cycle ----

    pub(crate) async fn run_cycle(&mut self) -> Result<CycleReport, RigError> {
        let entered = TokioInstant::now();
        let period = self.period();
        let deadline = match self.core.config().pacing {
            Pacing::LockStep { .. } => None,
            Pacing::RealTime => {
                // What came in since the last cycle, before the wait: after the deadline
                // only what arrived during the wait is left to read, so the SYNC's delay
                // past its deadline does not grow with the frames of the period.
                let before = self.protocol_now();
                self.drain(before, false).map_err(|e| self.bus_error(e))?;
                Some(self.wait_deadline(period).await)
            }
        };
        // Real time: the wait for the deadline is no part of the host's turnaround.
        let waited = deadline.map(|_| TokioInstant::now() - entered);
        let now = self.protocol_now();
        let lockstep = deadline.is_none();
        if !lockstep {
            // Real time: act on everything that came in since the last cycle.
            self.drain(now, false).map_err(|e| self.bus_error(e))?;
        }
        self.core.begin_cycle(now);
        let out = TokioInstant::now();
        if let Some(t) = self.last_feedback_in.take() {
            let busy = out.saturating_duration_since(t);
            self.stats
                .turnaround
                .add(busy.saturating_sub(waited.unwrap_or_default()));
        }
        self.flush().await.map_err(|e| self.bus_error(e))?;
        let sync_out = TokioInstant::now();
        if let Some(d) = deadline {
            let late_us = sync_out.duration_since(d).as_secs_f64() * 1e6;
            let early_us = d.duration_since(sync_out).as_secs_f64() * 1e6;
            self.stats.period_jitter.add_us(late_us - early_us);
            if late_us > period.as_secs_f64() * 0.5e6 {
                self.stats.deadline_misses += 1;
            }
        }
        let last_in = match (self.core.config().pacing, deadline) {
            (Pacing::LockStep { watchdog_ms }, _) => self.wait_lockstep(now, watchdog_ms).await?,
            (Pacing::RealTime, Some(d)) => {
                // The window opens when the SYNC went out, not at its deadline: a late SYNC
                // still gets the whole window for its answers.
                let pct = u32::from(self.core.config().cycle.feedback_window_percent);
                self.wait_realtime(d.max(sync_out) + period * pct / 100)
                    .await?
            }
            (Pacing::RealTime, None) => None,
        };
        if let Some(t) = last_in {
            self.stats
                .feedback_latency
                .add(t.saturating_duration_since(sync_out));
            self.last_feedback_in = Some(t);
        }
        let report = self.core.end_cycle();
        if let Pacing::LockStep { .. } = self.core.config().pacing {
            self.lockstep_cycles += 1;
        }
        self.stats.cycles += 1;
        let missing = report.missing_feedback;
        self.stats.missing_feedback += u64::from(missing.count_ones());
        for (i, m) in self.stats.missing_per_axis.iter_mut().enumerate() {
            *m += (missing >> i) & 1;
        }
        self.stats.cycle_time.add(entered.elapsed());
        Ok(report)
    }

    /// Real time: sleep until this cycle's deadline; a cycle that starts late goes at the
    /// next grid point, the periods in between counted skipped.
    async fn wait_deadline(&mut self, period: Duration) -> TokioInstant {
        let epoch = *self.rt_epoch.get_or_insert_with(|| first_deadline(period));
        let p_ns = u64::try_from(period.as_nanos()).unwrap_or(u64::MAX).max(1);
        let at = |k: u64| epoch + Duration::from_nanos(p_ns.saturating_mul(k));
        let mut k = self.rt_next;
        let now = TokioInstant::now();
        let tolerance = period * LATE_START_PERCENT / 100;
        if now > at(k) + tolerance {
            // Started late: go at the next grid point, as if the periods in between were
            // skipped. SYNC intervals stay whole periods, which is what a CSP drive
            // interpolating each target over 0x1006 expects (a SYNC 0.6 periods late
            // followed by one 0.4 periods after it would cut the next interpolation
            // short), and two rigs cycled together, whatever their last cycles, meet on
            // the same grid point (docs/design.md §5).
            let late = (now - tolerance - at(k)).as_nanos();
            let behind = u64::try_from(late.div_ceil(u128::from(p_ns))).unwrap_or(0);
            self.stats.skipped_cycles += behind;
            k += behind;
        }
        self.rt_next = k + 1;
        let deadline = at(k);
        let spin = Duration::from_micros(self.core.config().cycle.realtime_spin_us.into());
        if spin.is_zero() {
            tokio::time::sleep_until(deadline).await;
            return deadline;
        }
        if !clock_paused() && blocking_allowed() {
            // The thread's own high-resolution timer (nanosleep) wakes within tens of µs,
            // so the busy-wait after it needs only HR_SPIN of the period, not tokio's tick:
            // the host burns ~0.2 ms of CPU per cycle, not ~1 ms, which on a small
            // machine is CPU the simulator, the recorders and the OS need.
            let spin = spin.min(HR_SPIN);
            // Once back to the runtime first: rigs cycled together (`join!`) each enter
            // their cycle before one of them sleeps the thread.
            tokio::task::yield_now().await;
            let now = TokioInstant::now();
            if deadline > now + spin {
                let nap = (deadline - spin) - now;
                // Blocks this worker, as the busy-wait does: the control loop keeps a
                // worker of its own; the runtime's other tasks run on the others.
                std::thread::sleep(nap);
            }
        } else if deadline > now + spin {
            // tokio timers fire on a 1 ms wheel, up to a tick late: sleep to `spin` before
            // the deadline, then busy-wait the rest.
            tokio::time::sleep_until(deadline - spin).await;
        }
        let (wall0, tokio0) = (std::time::Instant::now(), TokioInstant::now());
        while TokioInstant::now() < deadline {
            if TokioInstant::now() == tokio0 && wall0.elapsed() > Duration::from_micros(50) {
                // tokio's clock is paused (a test): only sleeping moves it.
                tokio::time::sleep_until(deadline).await;
                break;
            }
            std::hint::spin_loop();
        }
        deadline
    }

    /// Lock-step: until every expected feedback is in; once some came, a quiet bus for
    /// the settle time ends the wait; nothing at all within the watchdog is an error.
    ///
    /// Frames are handled in bus order and the wait stops right after the frame that
    /// completes the feedback; whatever the simulator sent after it is handled in the next
    /// cycle, after that cycle's frames went out. So what the host sends is a function of
    /// the frame sequence alone, however threads are scheduled: deterministic lock-step.
    async fn wait_lockstep(
        &mut self,
        now: Instant,
        watchdog_ms: u32,
    ) -> Result<Option<TokioInstant>, RigError> {
        let start = TokioInstant::now();
        let watchdog = start + Duration::from_millis(watchdog_ms.into());
        let settle = Duration::from_micros(self.core.config().cycle.lockstep_settle_us.into());
        let mut last_in = None;
        loop {
            if self.drain(now, true).map_err(|e| self.bus_error(e))? {
                return Ok(last_in.or(Some(TokioInstant::now())));
            }
            let until = if self.core.any_feedback() {
                TokioInstant::now() + settle
            } else {
                watchdog
            };
            match self
                .recv_until(until)
                .await
                .map_err(|e| self.bus_error(e))?
            {
                Wake::Frame(rx) => {
                    self.feed(now, &rx);
                    if self.core.any_feedback() {
                        last_in = Some(TokioInstant::now());
                    }
                }
                Wake::Timeout if self.core.any_feedback() => return Ok(last_in),
                Wake::Timeout => {
                    return Err(RigError::Stalled {
                        bus: self.name().to_string(),
                        cycle: self.core.next_cycle_index(),
                        waited_ms: start.elapsed().as_millis() as u64,
                        settled: self.bus.settled(),
                    })
                }
            }
        }
    }

    /// Real time: until every expected feedback is in or `until`.
    async fn wait_realtime(
        &mut self,
        until: TokioInstant,
    ) -> Result<Option<TokioInstant>, RigError> {
        let mut last_in = None;
        while !self.core.feedback_complete() {
            match self
                .recv_until(until)
                .await
                .map_err(|e| self.bus_error(e))?
            {
                Wake::Frame(rx) => {
                    let now = self.protocol_now();
                    self.feed(now, &rx);
                    last_in = Some(TokioInstant::now());
                }
                Wake::Timeout => break,
            }
        }
        Ok(last_in)
    }

    // ---- state walks ----

    fn state_name(a: &Cia402Axis) -> String {
        match (a.lost(), a.state402()) {
            (Some(l), _) => format!("drive lost ({l:?})"),
            (None, Some(s)) => format!("{s:?}"),
            (None, None) => "nothing (no statusword received)".into(),
        }
    }

    /// Cycle until `done` holds for every axis in `which`, or the state timeout.
    async fn walk(
        &mut self,
        which: &[usize],
        expected: &'static str,
        done: fn(&Cia402Axis) -> bool,
    ) -> Result<(), RigError> {
        let timeout_ms = self.core.config().bring_up.state_timeout_ms;
        let p_us = u64::from(self.core.config().cycle_period_us).max(1);
        let cycles = (u64::from(timeout_ms) * 1000).div_ceil(p_us).max(1);
        for _ in 0..cycles {
            if which.iter().all(|&i| done(&self.core.axes()[i])) {
                return Ok(());
            }
            self.run_cycle().await?;
        }
        match which.iter().find(|&&i| !done(&self.core.axes()[i])) {
            None => Ok(()),
            Some(&i) => {
                let a = &self.core.axes()[i];
                Err(RigError::StateWalk {
                    bus: self.name().to_string(),
                    node: a.node().raw(),
                    expected,
                    found: Self::state_name(a),
                    waited_ms: timeout_ms.into(),
                })
            }
        }
    }

    fn live_axes(&self) -> Vec<usize> {
        (0..self.core.axes().len())
            .filter(|&i| self.core.axes()[i].lost().is_none())
            .collect()
    }

    /// Walk every drive to Operation enabled (shutdown → switch on → enable operation, one
    /// step per statusword), cycling meanwhile with the drives holding where they are.
    /// Refused (nothing requested) if any axis is faulted or lost.
    pub async fn enable_all(&mut self) -> Result<(), RigError> {
        for a in self.core.axes() {
            if let DriveState::Fault(cause) = a.status().state {
                return Err(RigError::Axis(super::error::AxisError::Faulted {
                    node: a.node().raw(),
                    cause,
                }));
            }
        }
        for a in self.core.axes_mut() {
            a.request(StateRequest::Enable)?;
        }
        let all: Vec<usize> = (0..self.core.axes().len()).collect();
        self.walk(&all, "Operation enabled", |a| {
            a.state402() == Some(State402::OperationEnabled) && a.lost().is_none()
        })
        .await
    }

    /// Disable voltage on every live drive and cycle until each reports Switch on disabled
    /// (or Fault, whose bridge is off too).
    pub async fn disable_all(&mut self) -> Result<(), RigError> {
        for a in self.core.axes_mut() {
            a.request(StateRequest::Disable)?;
        }
        let live = self.live_axes();
        self.walk(&live, "Switch on disabled", |a| {
            matches!(
                a.state402(),
                Some(
                    State402::SwitchOnDisabled
                        | State402::NotReadyToSwitchOn
                        | State402::Fault
                        | State402::FaultReactionActive
                )
            )
        })
        .await
    }

    /// Quick stop every live drive and cycle until each reports Quick stop active (or has
    /// finished it in Switch on disabled, or is in Fault).
    pub async fn quick_stop_all(&mut self) -> Result<(), RigError> {
        for a in self.core.axes_mut() {
            a.request(StateRequest::QuickStop)?;
        }
        let live = self.live_axes();
        self.walk(&live, "Quick stop active", |a| {
            matches!(
                a.state402(),
                Some(
                    State402::QuickStopActive
                        | State402::SwitchOnDisabled
                        | State402::Fault
                        | State402::FaultReactionActive
                )
            )
        })
        .await
    }

    /// Reset the fault of `axis` (rising edge of controlword bit 7) and cycle until it is
    /// no longer in fault; it ends disabled.
    pub async fn fault_reset(&mut self, axis: usize) -> Result<(), RigError> {
        let bus = self.name().to_string();
        let a = self
            .core
            .axes_mut()
            .get_mut(axis)
            .ok_or(RigError::NoSuchAxis { bus, axis })?;
        a.request(StateRequest::FaultReset)?;
        self.walk(&[axis], "the fault cleared (Switch on disabled)", |a| {
            !matches!(a.status().state, DriveState::Fault(_))
                && a.request_state() != StateRequest::FaultReset
        })
        .await
    }

    // ---- SDO while cycling ----

    /// Start reading `index:sub` of `axis`'s drive; it completes during cycles
    /// ([`Self::take_sdo`]).
    pub fn start_sdo_read(
        &mut self,
        axis: usize,
        index: u16,
        sub: u8,
    ) -> Result<SdoTicket, RigError> {
        let now = self.last_now;
        self.core
            .start_sdo_read(now, axis, ObjectAddr::new(index, sub))
    }

    /// Start writing `data` to `index:sub` of `axis`'s drive.
    pub fn start_sdo_write(
        &mut self,
        axis: usize,
        index: u16,
        sub: u8,
        data: &[u8],
    ) -> Result<SdoTicket, RigError> {
        let now = self.last_now;
        self.core
            .start_sdo_write(now, axis, ObjectAddr::new(index, sub), data)
    }

    /// The outcome of a transfer, once it finished.
    pub fn take_sdo(&mut self, ticket: SdoTicket) -> Option<Result<SdoData, RigError>> {
        self.core.take_sdo(ticket)
    }

    async fn sdo_finish(&mut self, t: SdoTicket) -> Result<SdoData, RigError> {
        loop {
            if let Some(r) = self.take_sdo(t) {
                return r;
            }
            self.run_cycle().await?;
        }
    }

    /// Read `index:sub` of `axis`'s drive, cycling (set points held) until the answer or
    /// the SDO timeout.
    pub async fn sdo_read(
        &mut self,
        axis: usize,
        index: u16,
        sub: u8,
    ) -> Result<SdoData, RigError> {
        let t = self.start_sdo_read(axis, index, sub)?;
        self.sdo_finish(t).await
    }

    /// Write `data` to `index:sub` of `axis`'s drive, cycling until it is confirmed.
    pub async fn sdo_write(
        &mut self,
        axis: usize,
        index: u16,
        sub: u8,
        data: &[u8],
    ) -> Result<(), RigError> {
        let t = self.start_sdo_write(axis, index, sub, data)?;
        self.sdo_finish(t).await.map(|_| ())
    }
}

/// Real time: a cycle that starts more than this share of the period after its deadline,
/// percent, waits for the next grid point instead (and counts the period skipped).
const LATE_START_PERCENT: u32 = 10;

/// Real time on the thread's high-resolution timer: how long before a deadline the sleep
/// ends and the busy-wait starts. nanosleep wakes up to its timer slack (50 µs for normal
/// threads, none under `SCHED_FIFO`) plus the wake-up latency late.
const HR_SPIN: Duration = Duration::from_micros(200);

/// Where a rig's real-time deadlines start: now, on a paused clock (tests); on the real
/// clock the next point of one grid of `period` shared by every rig of the process, so that
/// two rigs cycled together (`join!`) have the same deadlines. Apart, each rig's wait would
/// hold the thread past the other's deadline: a grid offset by 1.4 ms left the other rig
/// that late every cycle.
fn first_deadline(period: Duration) -> TokioInstant {
    static GRID: std::sync::OnceLock<std::time::Instant> = std::sync::OnceLock::new();
    let now = TokioInstant::now();
    if clock_paused() {
        return now;
    }
    let base = TokioInstant::from_std(*GRID.get_or_init(std::time::Instant::now));
    let p_ns = period.as_nanos().max(1);
    let k = (now - base).as_nanos().div_ceil(p_ns);
    base + Duration::from_nanos(u64::try_from(k * p_ns).unwrap_or(u64::MAX))
}

/// Whether tokio's clock is paused (a test): it then moves only when the runtime sleeps,
/// and a sleep on the thread's own timer would wait wall-clock time for nothing. Running,
/// it moves between two reads (nanosecond resolution); paused, not within 20 µs.
fn clock_paused() -> bool {
    let (wall0, tokio0) = (std::time::Instant::now(), TokioInstant::now());
    while wall0.elapsed() < Duration::from_micros(20) {
        if TokioInstant::now() != tokio0 {
            return false;
        }
        std::hint::spin_loop();
    }
    true
}

/// Whether the cycle may sleep on its thread: only on a multi-threaded runtime. On a
/// current-thread one (a simulator in the same runtime) the thread must come back to the
/// runtime until the busy-wait.
fn blocking_allowed() -> bool {
    tokio::runtime::Handle::try_current()
        .is_ok_and(|h| h.runtime_flavor() != tokio::runtime::RuntimeFlavor::CurrentThread)
}

impl<B: CanBus> ControlCycle for Cia402Rig<B> {
    type Axis = Cia402Axis;
    type Error = RigError;

    fn axes(&mut self) -> &mut [Cia402Axis] {
        self.core.axes_mut()
    }

    async fn cycle(&mut self) -> Result<CycleReport, RigError> {
        self.run_cycle().await
    }
}
