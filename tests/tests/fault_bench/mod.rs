//! The bench of the fault-matrix tests (`docs/fault-matrix.md`, `tests/tests/fault_*.rs`):
//! both rigs as `tether demo` wires them — the committed sim descriptions on in-process
//! buses, the CLI's unit scaling and limits, the teleoperation model — with faults injected
//! through tether-sim (sim file `[faults]`, [`SimRig::set_faults`] between steps, the
//! simulator's frame drops) or at the host's end of the bus (error frames, loss).
//!
//! In lock-step ([`SimKind::Stepped`], the default) each rig is behind `tether demo`'s
//! stepper ([`SteppedBus`]): one thread, and a wait on a settled bus ends at once. In real
//! time ([`SimKind::RealTime`]) tether-sim's runner serves each rig over the in-process
//! virtual bus on tokio's clock. Runs on tokio's paused clock: time bounds are exact and
//! the tests take no wall time waiting.

#![allow(dead_code)] // each fault_*.rs uses its own part of the bench

use std::collections::VecDeque;
use std::future::Future;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use tether_cli::config::rig_bus_from_plant;
use tether_cli::rigs::{follower_limits, leader_limits};
use tether_drivers::cia402::{bring_up, BringUpError, Cia402Rig, Pacing};
use tether_drivers::socketcan::{CanError, CanErrorFrame};
use tether_drivers::{
    BusError, BusStats, CanAnyFrame, CanBus, EndpointConfig, Received, SharedClock, TokioClock,
    VirtualBus, VirtualEndpoint,
};
use tether_firmware_sim::sim::config::{BuiltRig, FaultPlan, PlantDesc, RigKind, SimRigConfig};
use tether_firmware_sim::sim::lockstep::{Events, LockStepOptions};
use tether_firmware_sim::sim::rig::SimRig;
use tether_firmware_sim::sim::runner::{Mode, RunOptions, RunnerStats};
use tether_firmware_sim::sim::stepped::SteppedBus;
use tether_hal::axis::{AxisKind, Mode as DriveMode};
use tether_hal::cycle::ControlCycle;
use tether_host::run::{AxisCurrents, LoopPlacement, Observer, Overrun, OverrunPolicy, RunPlan};
use tether_host::teleop::TeleopSettings;
use tether_host::teleop::{build_model, CycleRecord, Feedback, Phase, Setpoints, TeleopModel};
use tether_models::plant::Plant;
use tether_models::puma::FollowerPlant;
use tether_models::stewart::LeaderPlant;
use tether_tests::sim::{recorder, spawn_runner, RunnerSim, Seen};

/// SYNC period of every bench run, s (the demo's).
pub const PERIOD_S: f64 = 0.002;

/// How the simulators move time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SimKind {
    /// One SYNC period per SYNC: `tether demo`'s stepper, whose rig the test can reach
    /// between cycles.
    Stepped,
    /// tether-sim's runner in real time (on the paused clock): time goes on without SYNC,
    /// as for real drives. `drop_rate` is the runner's own frame loss, each direction, from
    /// boot on; [`Bench::set_loss`] adds loss at the simulator's endpoint at any time.
    RealTime {
        /// The runner's frame loss per direction, 0–1, from boot on.
        drop_rate: f64,
    },
}

/// Switchable seeded frame loss at a simulator's endpoint, counted.
#[derive(Debug, Default)]
pub struct LossControl {
    rate_bits: AtomicU64,
    state: AtomicU64,
    /// Frames to the simulator dropped.
    pub dropped_in: AtomicU64,
    /// Frames of the simulator dropped.
    pub dropped_out: AtomicU64,
}

impl LossControl {
    /// Drop each frame with probability `rate` from now on.
    pub fn set(&self, rate: f64) {
        self.rate_bits.store(rate.to_bits(), Ordering::Relaxed);
    }

    fn drop_next(&self) -> bool {
        let rate = f64::from_bits(self.rate_bits.load(Ordering::Relaxed));
        if rate <= 0.0 {
            return false;
        }
        // SplitMix64 on a shared counter: reproducible for one order of frames.
        let mut z = self
            .state
            .fetch_add(0x9E37_79B9_7F4A_7C15, Ordering::Relaxed)
            .wrapping_add(0x9E37_79B9_7F4A_7C15);
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        ((z >> 11) as f64 / (1u64 << 53) as f64) < rate
    }

    /// Frames dropped so far, both directions.
    pub fn dropped(&self) -> u64 {
        self.dropped_in.load(Ordering::Relaxed) + self.dropped_out.load(Ordering::Relaxed)
    }
}

/// A real-time simulator's endpoint that loses frames as its [`LossControl`] says.
pub struct Lossy {
    inner: VirtualEndpoint,
    loss: Arc<LossControl>,
}

impl CanBus for Lossy {
    fn send(&self, frame: &CanAnyFrame) -> impl Future<Output = Result<(), BusError>> + Send {
        let lost = self.loss.drop_next();
        if lost {
            self.loss.dropped_out.fetch_add(1, Ordering::Relaxed);
        }
        let frame = *frame;
        async move {
            if lost {
                return Ok(());
            }
            self.inner.send(&frame).await
        }
    }
    fn try_send(&self, frame: &CanAnyFrame) -> Result<(), BusError> {
        if self.loss.drop_next() {
            self.loss.dropped_out.fetch_add(1, Ordering::Relaxed);
            return Ok(());
        }
        self.inner.try_send(frame)
    }
    async fn recv(&self) -> Result<Received, BusError> {
        loop {
            let rx = self.inner.recv().await?;
            if !self.loss.drop_next() {
                return Ok(rx);
            }
            self.loss.dropped_in.fetch_add(1, Ordering::Relaxed);
        }
    }
    fn try_recv(&self) -> Result<Option<Received>, BusError> {
        loop {
            match self.inner.try_recv()? {
                Some(_) if self.loss.drop_next() => {
                    self.loss.dropped_in.fetch_add(1, Ordering::Relaxed);
                }
                r => return Ok(r),
            }
        }
    }
    fn stats(&self) -> BusStats {
        self.inner.stats()
    }
    fn name(&self) -> &str {
        self.inner.name()
    }
    fn supports_fd(&self) -> bool {
        self.inner.supports_fd()
    }
}

/// What a bench is built with.
#[derive(Clone, Debug)]
pub struct Options {
    /// Host pacing of both rigs.
    pub pacing: Pacing,
    /// Simulator time.
    pub sim: SimKind,
    /// Faults of the leader sim description (`[faults]`).
    pub leader_faults: FaultPlan,
    /// Faults of the follower sim description.
    pub follower_faults: FaultPlan,
    /// [`Cia402Rig::set_lost_after_missing_cycles`] of both rigs (the CLI's setting).
    pub lost_after_missing: u32,
    /// Keep a monitor on each bus that sees every frame.
    pub monitor: bool,
    /// The host's heartbeat consumer timeout of the drives, ms (`None`: the default).
    pub drive_timeout_ms: Option<u16>,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            pacing: Pacing::LockStep { watchdog_ms: 2000 },
            sim: SimKind::Stepped,
            leader_faults: FaultPlan::default(),
            follower_faults: FaultPlan::default(),
            lost_after_missing: 10,
            monitor: false,
            drive_timeout_ms: None,
        }
    }
}

/// A simulated rig being served.
pub enum Sim<P: Plant + Send + 'static> {
    /// Behind the lock-step stepper; its rig is reachable between cycles.
    Stepped(Arc<SteppedBus<P>>),
    /// tether-sim's runner in real time on a task of its own.
    Runner(RunnerSim<P>),
}

impl<P: Plant + Send + 'static> Sim<P> {
    /// Work on the stepped rig between two cycles (panics for a runner, whose rig is on
    /// its task, and for a simulator that panicked).
    pub fn with_rig<R>(&self, f: impl FnOnce(&mut SimRig<P>) -> R) -> R {
        match self {
            Sim::Stepped(bus) => bus.with_rig(f).expect("the simulator is alive"),
            Sim::Runner(_) => panic!("a runner's rig is reached through stop()"),
        }
    }

    /// End the simulator: its rig and traffic (panics if it failed).
    pub async fn stop(self) -> (SimRig<P>, RunnerStats) {
        match self {
            Sim::Runner(r) => r.stop().await,
            Sim::Stepped(bus) => {
                let out = bus.finish();
                out.result.expect("the simulator ran cleanly");
                (*out.rig.expect("the simulator did not panic"), out.stats)
            }
        }
    }
}

/// What the host's end has waiting before whatever the simulator sends next.
enum Pending {
    Frame(Received),
    Error(CanErrorFrame, tether_hal::Instant),
}

/// The host's end of a stepped bus, with error frames injected in bus order. A bus-off
/// controller sends nothing until the host has read that it went off.
pub struct SteppedEnd<P: Plant + Send + 'static> {
    bus: Arc<SteppedBus<P>>,
    pending: Arc<Mutex<VecDeque<Pending>>>,
}

impl<P: Plant + Send + 'static> SteppedEnd<P> {
    /// Whether a bus-off waits for the host: its controller sends nothing until then.
    fn off(&self) -> bool {
        self.pending
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .iter()
            .any(|p| matches!(p, Pending::Error(f, _) if CanError::from(*f).is_bus_off()))
    }

    fn take(&self) -> Option<Result<Received, BusError>> {
        let p = self
            .pending
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .pop_front()?;
        Some(match p {
            Pending::Frame(rx) => Ok(rx),
            Pending::Error(frame, timestamp) => Err(BusError::ErrorFrame {
                bus: self.bus.name().to_owned(),
                error: CanError::from(frame),
                timestamp,
            }),
        })
    }
}

/// A rig's end of its bus.
pub enum HostEnd<P: Plant + Send + 'static> {
    /// The stepper's.
    Stepped(SteppedEnd<P>),
    /// An endpoint of the virtual bus a runner serves.
    Virtual(VirtualEndpoint),
}

impl<P: Plant + Send + 'static> HostEnd<P> {
    /// The host's clock: the stepped bus's simulated time, or `real_time`.
    fn clock(&self, real_time: &SharedClock) -> SharedClock {
        match self {
            HostEnd::Stepped(s) => Arc::new(s.bus.clock()),
            HostEnd::Virtual(_) => real_time.clone(),
        }
    }
}

impl<P: Plant + Send + 'static> CanBus for HostEnd<P> {
    async fn send(&self, frame: &CanAnyFrame) -> Result<(), BusError> {
        match self {
            HostEnd::Stepped(s) if s.off() => Ok(()),
            HostEnd::Stepped(s) => s.bus.send(frame).await,
            HostEnd::Virtual(v) => v.send(frame).await,
        }
    }
    async fn send_all(&self, frames: &[CanAnyFrame]) -> (usize, Result<(), BusError>) {
        match self {
            HostEnd::Stepped(s) if s.off() => (frames.len(), Ok(())),
            HostEnd::Stepped(s) => s.bus.send_all(frames).await,
            HostEnd::Virtual(v) => v.send_all(frames).await,
        }
    }
    fn try_send(&self, frame: &CanAnyFrame) -> Result<(), BusError> {
        match self {
            HostEnd::Stepped(s) if s.off() => Ok(()),
            HostEnd::Stepped(s) => s.bus.try_send(frame),
            HostEnd::Virtual(v) => v.try_send(frame),
        }
    }
    async fn recv(&self) -> Result<Received, BusError> {
        match self {
            HostEnd::Stepped(s) => match s.take() {
                Some(r) => r,
                None => s.bus.recv().await,
            },
            HostEnd::Virtual(v) => v.recv().await,
        }
    }
    fn try_recv(&self) -> Result<Option<Received>, BusError> {
        match self {
            HostEnd::Stepped(s) => match s.take() {
                Some(r) => r.map(Some),
                None => s.bus.try_recv(),
            },
            HostEnd::Virtual(v) => v.try_recv(),
        }
    }
    fn stats(&self) -> BusStats {
        match self {
            HostEnd::Stepped(s) => s.bus.stats(),
            HostEnd::Virtual(v) => v.stats(),
        }
    }
    fn name(&self) -> &str {
        match self {
            HostEnd::Stepped(s) => s.bus.name(),
            HostEnd::Virtual(v) => v.name(),
        }
    }
    fn supports_fd(&self) -> bool {
        match self {
            HostEnd::Stepped(s) => s.bus.supports_fd(),
            HostEnd::Virtual(v) => v.supports_fd(),
        }
    }
    fn settled(&self) -> bool {
        match self {
            HostEnd::Stepped(s) => {
                s.pending
                    .lock()
                    .unwrap_or_else(|p| p.into_inner())
                    .is_empty()
                    && s.bus.settled()
            }
            HostEnd::Virtual(v) => v.settled(),
        }
    }
}

/// A bus's error frames: what its CAN controller would report to the host.
#[derive(Clone)]
pub struct BusFaults(Arc<dyn Fn(CanErrorFrame) + Send + Sync>);

impl BusFaults {
    /// The host's next receive after every frame already on the bus reports
    /// [`BusError::ErrorFrame`] with this error.
    pub fn inject_error(&self, frame: CanErrorFrame) {
        (self.0)(frame)
    }
}

/// Every frame on a bus since before boot.
pub enum Monitor {
    /// The stepper's tap.
    Tap(Seen),
    /// An endpoint of the virtual bus.
    Endpoint(VirtualEndpoint),
}

/// One rig's simulator, the host's end, its error frames and its monitor.
type Served<P> = (Sim<P>, HostEnd<P>, BusFaults, Option<Monitor>);

/// Serve `rig` (described by `desc`) on a bus called `name` as `o` says.
fn serve<P: Plant + Send + 'static>(
    name: &str,
    rig: SimRig<P>,
    desc: &SimRigConfig,
    o: &Options,
    clock: &SharedClock,
    loss: Arc<LossControl>,
) -> Served<P> {
    match o.sim {
        SimKind::Stepped => {
            let (tap, seen) = match o.monitor {
                true => {
                    let (t, s) = recorder();
                    (Some(t), Some(Monitor::Tap(s)))
                }
                false => (None, None),
            };
            // As `tether demo` runs its simulators.
            let opts = LockStepOptions {
                events: Events::AtNextSync,
                fallback_period: None,
                drop_rate: desc.file.faults.drop_rate,
                drop_seed: desc.file.faults.drop_seed,
            };
            let bus = Arc::new(SteppedBus::new(name, rig, opts, tap));
            let pending = Arc::new(Mutex::new(VecDeque::new()));
            let faults = {
                let (bus, pending) = (bus.clone(), pending.clone());
                BusFaults(Arc::new(move |frame| {
                    let mut q = pending.lock().unwrap_or_else(|p| p.into_inner());
                    // The frames already on the bus come first.
                    while let Ok(Some(rx)) = bus.try_recv() {
                        q.push_back(Pending::Frame(rx));
                    }
                    q.push_back(Pending::Error(
                        frame,
                        tether_drivers::Clock::now(&bus.clock()),
                    ));
                }))
            };
            let end = HostEnd::Stepped(SteppedEnd {
                bus: bus.clone(),
                pending,
            });
            (Sim::Stepped(bus), end, faults, seen)
        }
        SimKind::RealTime { drop_rate } => {
            let vbus = VirtualBus::builder(name)
                .queue_capacity(1 << 16)
                .shared_clock(clock.clone())
                .build();
            let monitor = o.monitor.then(|| {
                Monitor::Endpoint(vbus.endpoint_with(
                    "monitor",
                    EndpointConfig {
                        queue_capacity: Some(1 << 22),
                        ..EndpointConfig::default()
                    },
                ))
            });
            let host = vbus.endpoint("host");
            let endpoint = Lossy {
                inner: vbus.endpoint("sim"),
                loss,
            };
            let mut opts = RunOptions::new(Mode::RealTime);
            opts.drop_rate = drop_rate;
            let sim = Sim::Runner(spawn_runner(rig, endpoint, opts));
            let faults = BusFaults(Arc::new(move |frame| {
                vbus.inject_error(frame);
            }));
            (sim, HostEnd::Virtual(host), faults, monitor)
        }
    }
}

/// A committed sim description with `faults` added.
pub fn description(kind: RigKind, faults: &FaultPlan) -> SimRigConfig {
    let mut c = SimRigConfig::builtin(kind).expect("committed description");
    c.add_faults(faults).expect("valid faults");
    c
}

/// Both rigs, their simulators, buses and the controller's model.
pub struct Bench {
    /// The leader rig (Stewart platform).
    pub leader: Cia402Rig<HostEnd<LeaderPlant>>,
    /// The follower rig (PUMA 560).
    pub follower: Cia402Rig<HostEnd<FollowerPlant>>,
    /// The leader's simulator.
    pub lsim: Sim<LeaderPlant>,
    /// The follower's simulator.
    pub fsim: Sim<FollowerPlant>,
    /// Error frames on the leader's bus.
    pub lbus: BusFaults,
    /// Error frames on the follower's bus.
    pub fbus: BusFaults,
    /// Every frame of the leader bus since before boot (with [`Options::monitor`]).
    pub lmon: Option<Monitor>,
    /// The same for the follower bus.
    pub fmon: Option<Monitor>,
    /// The controller's model.
    pub model: TeleopModel,
    /// The run plan: 2 ms, 1.5 s phases, positions in the drives.
    pub plan: RunPlan,
    /// Loss at the leader simulator's endpoint (real-time simulators only).
    pub lloss: Arc<LossControl>,
    /// Loss at the follower simulator's endpoint.
    pub floss: Arc<LossControl>,
}

impl Bench {
    /// Build both rigs, start their simulators and bring them up (not enabled).
    pub async fn new(o: Options) -> Bench {
        match Bench::try_new(o).await {
            Ok(b) => b,
            Err((rig, e)) => panic!("{rig} bring-up: {e}"),
        }
    }

    /// [`Self::new`], or the first rig whose bring-up failed and why.
    pub async fn try_new(o: Options) -> Result<Bench, (&'static str, BringUpError)> {
        let ld = description(RigKind::Leader, &o.leader_faults);
        let fd = description(RigKind::Follower, &o.follower_faults);
        let (PlantDesc::Leader(lrig), PlantDesc::Follower(frig)) = (&ld.plant, &fd.plant) else {
            panic!("the committed descriptions are a leader and a follower");
        };
        let (BuiltRig::Leader(lsim), BuiltRig::Follower(fsim)) =
            (ld.build().expect("leader"), fd.build().expect("follower"))
        else {
            panic!("leader and follower rigs");
        };
        // The rig buses as `tether` builds them (the composition-root library), soft
        // limits from the rig files' margins.
        let mut lcfg = rig_bus_from_plant(
            "leader",
            lsim.plant(),
            AxisKind::Linear,
            ld.file.node_ids,
            ld.file.encoder_counts_per_rev,
            leader_limits(lrig, ld.file.host.leader_margin_m()),
            0.001,
            DriveMode::Position,
            2000,
            o.pacing,
        );
        let mut fcfg = rig_bus_from_plant(
            "follower",
            fsim.plant(),
            AxisKind::Rotary,
            fd.file.node_ids,
            fd.file.encoder_counts_per_rev,
            follower_limits(frig, fd.file.host.follower_margin_deg()),
            0.02,
            DriveMode::Position,
            2000,
            o.pacing,
        );
        // Real drives answer in microseconds; a lock-step simulator on this runtime too.
        lcfg.cycle.lockstep_settle_us = 20_000;
        fcfg.cycle.lockstep_settle_us = 20_000;
        if let Some(t) = o.drive_timeout_ms {
            lcfg.heartbeat.drive_timeout_ms = t;
            fcfg.heartbeat.drive_timeout_ms = t;
        }
        // Real time: buses and rigs on tokio's clock; lock-step: each rig on its bus's.
        let tokio_clock: SharedClock = Arc::new(TokioClock::new());
        let (lloss, floss) = (
            Arc::new(LossControl::default()),
            Arc::new(LossControl::default()),
        );
        let (lsim, lhost, lbus, lmon) = serve("leader", lsim, &ld, &o, &tokio_clock, lloss.clone());
        let (fsim, fhost, fbus, fmon) =
            serve("follower", fsim, &fd, &o, &tokio_clock, floss.clone());
        let (lclock, fclock) = (lhost.clock(&tokio_clock), fhost.clock(&tokio_clock));
        let (l, f) = tokio::join!(bring_up(lhost, lcfg, lclock), bring_up(fhost, fcfg, fclock));
        let mut leader = l.map_err(|e| ("leader", e))?;
        let mut follower = f.map_err(|e| ("follower", e))?;
        leader.set_lost_after_missing_cycles(o.lost_after_missing);
        follower.set_lost_after_missing_cycles(o.lost_after_missing);
        let model = build_model(lrig, frig, &TeleopSettings::default());
        Ok(Bench {
            leader,
            follower,
            lsim,
            fsim,
            lbus,
            fbus,
            lmon,
            fmon,
            model,
            plan: RunPlan {
                period_s: PERIOD_S,
                phase_duration_s: 1.5,
                enable_timeout_cycles: 500,
                placement: LoopPlacement::Drive,
            },
            lloss,
            floss,
        })
    }

    /// Lose frames at both simulators' endpoints with probability `rate` from now on
    /// (real-time simulators only).
    pub fn set_loss(&self, rate: f64) {
        assert!(
            matches!(self.lsim, Sim::Runner(_)),
            "endpoint loss is for real-time simulators; a stepped one loses frames by its \
             sim file's drop_rate"
        );
        self.lloss.set(rate);
        self.floss.set(rate);
    }

    /// [`Self::new`], then every axis walked to Operation enabled by the host loop.
    pub async fn enabled(o: Options) -> Bench {
        let mut b = Bench::new(o).await;
        tether_host::run::enable_all(&mut b.leader, &mut b.follower, &b.plan)
            .await
            .expect("enable both rigs");
        b
    }

    /// The node id of `axis` of `rig`.
    pub fn node(&self, rig: &str, axis: usize) -> u8 {
        let c = match rig {
            "leader" => self.leader.config(),
            _ => self.follower.config(),
        };
        c.axes[axis].node_id
    }
}

/// An action at the start of a cycle of the run (before its commands go out).
pub type Action<'a> = Box<dyn FnMut() + Send + 'a>;

/// The tests' observer: counts cycles, runs actions at given cycles, answers overruns
/// with `policy` and keeps them.
pub struct Watch<'a> {
    /// Cycles observed.
    pub cycles: u64,
    /// Actions by cycle number.
    pub at: Vec<(u64, Action<'a>)>,
    /// The answer to an overrun.
    pub policy: OverrunPolicy,
    /// Overruns reported.
    pub overruns: Vec<Overrun>,
    /// Largest leader leg set point and follower joint set point seen (for limit checks).
    pub setpoints: Vec<Setpoints>,
}

impl<'a> Watch<'a> {
    /// No actions, skip overruns.
    pub fn new() -> Self {
        Watch {
            cycles: 0,
            at: Vec::new(),
            policy: OverrunPolicy::Skip,
            overruns: Vec::new(),
            setpoints: Vec::new(),
        }
    }

    /// Run `f` at the start of cycle `k`.
    pub fn at(mut self, k: u64, f: impl FnMut() + Send + 'a) -> Self {
        self.at.push((k, Box::new(f)));
        self
    }
}

impl Observer for Watch<'_> {
    fn cycle(
        &mut self,
        _phase: Phase,
        _fb: &Feedback,
        sp: &Setpoints,
        _rec: &CycleRecord,
        _i: &AxisCurrents,
    ) {
        let k = self.cycles;
        for (at, f) in &mut self.at {
            if *at == k {
                f();
            }
        }
        self.setpoints.push(*sp);
        self.cycles += 1;
    }

    fn on_overrun(&mut self, overrun: &Overrun) -> OverrunPolicy {
        self.overruns.push(*overrun);
        self.policy
    }
}

/// Every frame a monitor saw: (time, COB-ID, data).
pub fn frames(monitor: &Monitor) -> Vec<(tether_hal::Instant, u16, Vec<u8>)> {
    use tether_hal::can::{Frame as _, Id};
    match monitor {
        Monitor::Tap(seen) => tether_tests::sim::frames_seen(seen),
        Monitor::Endpoint(ep) => {
            let mut out = Vec::new();
            while let Ok(Some(rx)) = ep.try_recv() {
                if let Id::Standard(id) = rx.frame.id() {
                    out.push((rx.timestamp, id.as_raw(), rx.frame.data().to_vec()));
                }
            }
            out
        }
    }
}

/// Whether no axis of `g` is enabled.
pub fn none_enabled<G: ControlCycle>(g: &mut G) -> bool {
    use tether_hal::axis::{DriveState, MotorDrive};
    g.axes()
        .iter()
        .all(|a| a.status().state != DriveState::Enabled)
}

/// Hold every enabled axis of `g` where it is (stage its actual position).
pub fn hold<G: ControlCycle>(g: &mut G) {
    use tether_hal::axis::{Command, Encoder, MotorDrive};
    for a in g.axes() {
        if let (true, Ok(x)) = (a.is_enabled(), a.position()) {
            let _ = a.set_command(Command::Position {
                position: x,
                velocity_ff: 0.0,
            });
        }
    }
}

/// Cycle both rigs `cycles` times holding position; every axis must stay enabled.
pub async fn hold_both<L: ControlCycle, F: ControlCycle>(
    leader: &mut L,
    follower: &mut F,
    cycles: u64,
) where
    L::Error: std::fmt::Debug,
    F::Error: std::fmt::Debug,
{
    use tether_hal::axis::MotorDrive;
    for k in 0..cycles {
        hold(leader);
        hold(follower);
        let (l, f) = tokio::join!(leader.cycle(), follower.cycle());
        l.expect("leader cycle");
        f.expect("follower cycle");
        assert!(
            leader.axes().iter().all(|a| a.is_enabled())
                && follower.axes().iter().all(|a| a.is_enabled()),
            "an axis left Operation enabled at hold cycle {k}"
        );
    }
}
