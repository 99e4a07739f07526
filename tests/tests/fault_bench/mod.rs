//! The bench of the fault-matrix tests (`docs/fault-matrix.md`, `tests/tests/fault_*.rs`):
//! both rigs as `tether demo` wires them — the committed sim descriptions on in-process
//! buses, the CLI's unit scaling and limits, the teleoperation model — with faults injected
//! through tether-sim (sim file `[faults]`, [`SimRig::set_faults`], the runner's frame
//! drops) or the virtual bus (error frames). Runs on tokio's paused clock: time bounds are
//! exact and the tests take no wall time waiting.

#![allow(dead_code)] // each fault_*.rs uses its own part of the bench

use std::future::Future;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

use tether_drivers::cia402::{
    bring_up, AxisConfig, BringUpError, Cia402Rig, Pacing, RigBusConfig, SoftLimits,
};
use tether_drivers::{
    BusError, BusStats, CanAnyFrame, CanBus, EndpointConfig, Received, SharedClock, TokioClock,
    VirtualBus, VirtualEndpoint,
};
use tether_firmware_sim::sim::config::{BuiltRig, FaultPlan, PlantDesc, RigKind, SimRigConfig};
use tether_firmware_sim::sim::rig::SimRig;
use tether_firmware_sim::sim::runner::{self, Mode, RunOptions, RunnerStats, SimError};
use tether_hal::axis::{AxisKind, Mode as DriveMode};
use tether_hal::cycle::ControlCycle;
use tether_host::run::{AxisCurrents, LoopPlacement, Observer, Overrun, OverrunPolicy, RunPlan};
use tether_host::teleop::TeleopSettings;
use tether_host::teleop::{build_model, CycleRecord, Feedback, Phase, Setpoints, TeleopModel};
use tether_models::plant::Plant;
use tether_models::puma::{FollowerPlant, FollowerRig};
use tether_models::stewart::{LeaderPlant, LeaderRig};
use tether_tests::sim::{spawn_lockstep, LockStepSim};

/// SYNC period of every bench run, s (the demo's).
pub const PERIOD_S: f64 = 0.002;

/// How the simulators move time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SimKind {
    /// One SYNC period per SYNC (a pump whose rig the test can reach between cycles).
    Pump,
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

/// A simulator's endpoint that loses frames as its [`LossControl`] says.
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
    /// Keep a monitor endpoint on each bus that sees every frame.
    pub monitor: bool,
    /// The host's heartbeat consumer timeout of the drives, ms (`None`: the default).
    pub drive_timeout_ms: Option<u16>,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            pacing: Pacing::LockStep { watchdog_ms: 2000 },
            sim: SimKind::Pump,
            leader_faults: FaultPlan::default(),
            follower_faults: FaultPlan::default(),
            lost_after_missing: 10,
            monitor: false,
            drive_timeout_ms: None,
        }
    }
}

type RunnerTask<P> = tokio::task::JoinHandle<(SimRig<P>, RunnerStats, Result<(), SimError>)>;

/// A simulated rig being served.
pub enum Sim<P: Plant + Send + 'static> {
    /// The lock-step pump; its rig is reachable between cycles.
    Pump(LockStepSim<P>),
    /// The real-time runner on a task of its own.
    Runner {
        /// Set to stop the runner.
        stop: tokio::sync::watch::Sender<bool>,
        /// The runner; gives the rig back.
        task: RunnerTask<P>,
    },
}

impl<P: Plant + Send + 'static> Sim<P> {
    /// The pump's rig (panics for a runner: its rig is on its task).
    pub fn rig(&self) -> std::sync::MutexGuard<'_, SimRig<P>> {
        match self {
            Sim::Pump(p) => p.rig(),
            Sim::Runner { .. } => panic!("a runner's rig is reached through stop()"),
        }
    }

    /// Stop a runner and take its rig and statistics back.
    pub async fn stop(self) -> (SimRig<P>, RunnerStats) {
        match self {
            Sim::Runner { stop, task } => {
                let _ = stop.send(true);
                let (rig, stats, r) = task.await.expect("runner task");
                r.expect("the runner ran cleanly");
                (rig, stats)
            }
            Sim::Pump(_) => panic!("a pump's rig is reached through rig()"),
        }
    }
}

fn spawn<P: Plant + Send + 'static>(
    rig: SimRig<P>,
    endpoint: VirtualEndpoint,
    kind: SimKind,
    loss: Arc<LossControl>,
) -> Sim<P> {
    match kind {
        SimKind::Pump => Sim::Pump(spawn_lockstep(
            rig,
            endpoint,
            Duration::from_secs_f64(PERIOD_S),
        )),
        SimKind::RealTime { drop_rate } => {
            let (stop, mut rx) = tokio::sync::watch::channel(false);
            let endpoint = Lossy {
                inner: endpoint,
                loss,
            };
            let task = tokio::spawn(async move {
                let mut rig = rig;
                let mut opts = RunOptions::new(Mode::RealTime);
                opts.drop_rate = drop_rate;
                let (stats, r) =
                    runner::run_with_stats(&mut rig, &endpoint, &mut opts, async move {
                        let _ = rx.wait_for(|s| *s).await;
                    })
                    .await;
                (rig, stats, r)
            });
            Sim::Runner { stop, task }
        }
    }
}

/// A rig bus configuration from a plant's own transmission, as the CLI's
/// `rig_bus_from_plant` builds it (count 0 at the plant's initial state).
#[allow(clippy::too_many_arguments)]
pub fn bus_config<P: Plant>(
    name: &str,
    plant: &P,
    kind: AxisKind,
    node_ids: [u8; 6],
    counts_per_revolution: u32,
    limits: [(f64, f64); 6],
    max_step: f64,
    pacing: Pacing,
) -> RigBusConfig {
    let axes = (0..6)
        .map(|i| {
            let per = plant.axis_per_motor_rad(i);
            AxisConfig {
                node_id: node_ids[i],
                kind,
                counts_per_revolution,
                load_per_motor_rad: per,
                load_at_zero_count: plant.axis_position(i) - plant.motor_angle_rad(i) * per,
                soft_limits: SoftLimits {
                    min: limits[i].0,
                    max: limits[i].1,
                },
                max_step,
                max_effort: None,
            }
        })
        .collect();
    let mut c = RigBusConfig::new(name, axes, DriveMode::Position, 2000);
    c.pacing = pacing;
    c
}

/// The CLI's leader soft limits: 1 mm inside the stroke's end stops.
pub fn leader_limits(r: &LeaderRig) -> [(f64, f64); 6] {
    [(
        r.actuator.min_length_m + 1e-3,
        r.actuator.max_length_m - 1e-3,
    ); 6]
}

/// The CLI's follower soft limits: 2° inside the hard stops of Table IV.
pub fn follower_limits(r: &FollowerRig) -> [(f64, f64); 6] {
    core::array::from_fn(|i| {
        let j = &r.joints[i];
        (
            (j.min_deg + 2.0).to_radians(),
            (j.max_deg - 2.0).to_radians(),
        )
    })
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
    pub leader: Cia402Rig<VirtualEndpoint>,
    /// The follower rig (PUMA 560).
    pub follower: Cia402Rig<VirtualEndpoint>,
    /// The leader's simulator.
    pub lsim: Sim<LeaderPlant>,
    /// The follower's simulator.
    pub fsim: Sim<FollowerPlant>,
    /// The leader's bus.
    pub lbus: VirtualBus,
    /// The follower's bus.
    pub fbus: VirtualBus,
    /// Every frame of the leader bus since before boot (with [`Options::monitor`]).
    pub lmon: Option<VirtualEndpoint>,
    /// The same for the follower bus.
    pub fmon: Option<VirtualEndpoint>,
    /// The controller's model.
    pub model: TeleopModel,
    /// The run plan: 2 ms, 1.5 s phases, positions in the drives.
    pub plan: RunPlan,
    /// The clock of buses and rigs (tokio's, paused in tests).
    pub clock: SharedClock,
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
        let mut lcfg = bus_config(
            "leader",
            lsim.plant(),
            AxisKind::Linear,
            ld.file.node_ids,
            ld.file.encoder_counts_per_rev,
            leader_limits(lrig),
            0.001,
            o.pacing,
        );
        let mut fcfg = bus_config(
            "follower",
            fsim.plant(),
            AxisKind::Rotary,
            fd.file.node_ids,
            fd.file.encoder_counts_per_rev,
            follower_limits(frig),
            0.02,
            o.pacing,
        );
        // Real drives answer in microseconds; a lock-step simulator on this runtime too.
        lcfg.cycle.lockstep_settle_us = 20_000;
        fcfg.cycle.lockstep_settle_us = 20_000;
        if let Some(t) = o.drive_timeout_ms {
            lcfg.heartbeat.drive_timeout_ms = t;
            fcfg.heartbeat.drive_timeout_ms = t;
        }
        let clock: SharedClock = Arc::new(TokioClock::new());
        let make = |name: &str| {
            VirtualBus::builder(name)
                .queue_capacity(1 << 16)
                .shared_clock(clock.clone())
                .build()
        };
        let (lbus, fbus) = (make("leader"), make("follower"));
        let monitor = |bus: &VirtualBus| {
            o.monitor.then(|| {
                bus.endpoint_with(
                    "monitor",
                    EndpointConfig {
                        queue_capacity: Some(1 << 22),
                        ..EndpointConfig::default()
                    },
                )
            })
        };
        let (lmon, fmon) = (monitor(&lbus), monitor(&fbus));
        let (lhost, fhost) = (lbus.endpoint("host"), fbus.endpoint("host"));
        let (lloss, floss) = (
            Arc::new(LossControl::default()),
            Arc::new(LossControl::default()),
        );
        let lsim = spawn(lsim, lbus.endpoint("sim"), o.sim, lloss.clone());
        let fsim = spawn(fsim, fbus.endpoint("sim"), o.sim, floss.clone());
        let (l, f) = tokio::join!(
            bring_up(lhost, lcfg, clock.clone()),
            bring_up(fhost, fcfg, clock.clone())
        );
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
            clock,
            lloss,
            floss,
        })
    }

    /// Lose frames at both simulators' endpoints with probability `rate` from now on
    /// (real-time simulators only).
    pub fn set_loss(&self, rate: f64) {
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
pub fn frames(monitor: &VirtualEndpoint) -> Vec<(tether_hal::Instant, u16, Vec<u8>)> {
    use tether_hal::can::{Frame as _, Id};
    let mut out = Vec::new();
    while let Ok(Some(rx)) = monitor.try_recv() {
        if let Id::Standard(id) = rx.frame.id() {
            out.push((rx.timestamp, id.as_raw(), rx.frame.data().to_vec()));
        }
    }
    out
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
