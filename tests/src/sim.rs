//! The simulated leader rig (six drive firmwares on the Stewart platform) as a host test
//! sees it, behind the in-process lock-step stepper of `tether demo`
//! ([`SteppedBus`]: one thread, the host steps it, a wait on a settled bus ends at once).

use std::future::Future;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use tether_drivers::cia402::{AxisConfig, Pacing, RigBusConfig, SoftLimits};
use tether_drivers::{BusError, BusStats, CanAnyFrame, CanBus, Received, SharedClock};
use tether_firmware_sim::drive::DriveParams;
use tether_firmware_sim::sim::lockstep::{Events, LockStepOptions};
use tether_firmware_sim::sim::rig::{RigSettings, SimRig};
use tether_firmware_sim::sim::runner::{self, RunOptions, RunnerStats, SimError};
use tether_firmware_sim::sim::stepped::{FrameTap, SteppedBus};
use tether_hal::axis::{AxisKind, Mode};
use tether_models::plant::Plant;
use tether_models::stewart::{LeaderPlant, LeaderRig};

/// Encoder counts per motor revolution of the simulated drives.
pub const COUNTS_PER_REV: u32 = 4096;

/// Stewart leg drive tuning, from `rigs/leader-sim.toml`.
pub fn leader_params() -> DriveParams {
    // The committed rig description is the one source of this tuning.
    leader_description()
        .file
        .axis_params()
        .expect("rigs/leader-sim.toml has one [drive] table")[0]
}

/// Rig settings of the committed leader description: nodes 1–6, 100 µs physics, 24 V.
pub fn settings() -> RigSettings {
    leader_description().file.settings()
}

fn leader_description() -> tether_firmware_sim::sim::config::SimRigConfig {
    use tether_firmware_sim::sim::config::{RigKind, SimRigConfig};
    SimRigConfig::builtin(RigKind::Leader).expect("rigs/leader-sim.toml is valid")
}

/// The leader rig in its neutral pose, not yet booted.
pub fn leader_sim() -> SimRig<LeaderPlant> {
    SimRig::new(
        LeaderPlant::new(&LeaderRig::paper()),
        leader_params(),
        settings(),
    )
    .expect("leader rig builds")
}

/// Half the travel the soft limits allow either side of the neutral leg length, m.
pub const SOFT_TRAVEL_M: f64 = 0.015;

/// The six legs: count 0 is the neutral length (the drives count from where they booted).
pub fn leader_axes(plant: &LeaderPlant) -> Vec<AxisConfig> {
    let r = 1.0 / plant.mechanics().dynamics().motor_rad_per_leg_m();
    (0..6)
        .map(|i| {
            let l0 = plant.neutral_lengths_m()[i];
            AxisConfig {
                node_id: i as u8 + 1,
                kind: AxisKind::Linear,
                counts_per_revolution: COUNTS_PER_REV,
                load_per_motor_rad: r,
                load_at_zero_count: l0,
                soft_limits: SoftLimits {
                    min: l0 - SOFT_TRAVEL_M,
                    max: l0 + SOFT_TRAVEL_M,
                },
                max_step: 0.5e-3,
                max_effort: None,
            }
        })
        .collect()
}

/// The leader bus: six CSP legs, packed layout, 2 ms lock-step.
pub fn leader_config(plant: &LeaderPlant) -> RigBusConfig {
    let mut c = RigBusConfig::new("leader", leader_axes(plant), Mode::Position, 2000);
    c.pacing = Pacing::LockStep { watchdog_ms: 2000 };
    c
}

/// The lock-step options of `tether demo`'s simulators: the physics' frames go out just
/// before the next answer, no frame loss.
pub fn lock_step_options() -> LockStepOptions {
    LockStepOptions {
        events: Events::AtNextSync,
        fallback_period: None,
        drop_rate: 0.0,
        drop_seed: 1,
    }
}

/// `rig` behind an in-memory lock-step bus called `leader` that the host steps (as in
/// `tether demo`); give the host [`stepped_clock`] as its clock.
pub fn stepped(rig: SimRig<LeaderPlant>) -> Arc<SteppedBus<LeaderPlant>> {
    stepped_with("leader", rig, None)
}

/// [`stepped`] on a bus called `name`, with `tap` seeing every frame on the bus.
pub fn stepped_with<P: Plant>(
    name: &str,
    rig: SimRig<P>,
    tap: Option<FrameTap>,
) -> Arc<SteppedBus<P>> {
    Arc::new(SteppedBus::new(name, rig, lock_step_options(), tap))
}

/// The host's clock for a stepped bus: its simulated time.
pub fn stepped_clock<P: Plant>(bus: &SteppedBus<P>) -> SharedClock {
    Arc::new(bus.clock())
}

/// The rig behind a stepped bus, between two steps (panics once the simulator panicked).
pub fn with_rig<P: Plant, R>(bus: &SteppedBus<P>, f: impl FnOnce(&mut SimRig<P>) -> R) -> R {
    bus.with_rig(f).expect("the simulator is alive")
}

/// A host's end that never says it is [`CanBus::settled`]: its waits run to their
/// time-outs on tokio's clock, as over a real bus. Bring-up's SDO retry needs that: it
/// counts a time-out only once its deadline passed on tokio's clock, which a wait cut
/// short by a settled bus never moves.
pub struct Unsettled<B>(pub B);

impl<B: CanBus> CanBus for Unsettled<B> {
    fn send(&self, frame: &CanAnyFrame) -> impl Future<Output = Result<(), BusError>> + Send {
        self.0.send(frame)
    }
    fn send_all(
        &self,
        frames: &[CanAnyFrame],
    ) -> impl Future<Output = (usize, Result<(), BusError>)> + Send {
        self.0.send_all(frames)
    }
    fn try_send(&self, frame: &CanAnyFrame) -> Result<(), BusError> {
        self.0.try_send(frame)
    }
    fn recv(&self) -> impl Future<Output = Result<Received, BusError>> + Send {
        self.0.recv()
    }
    fn try_recv(&self) -> Result<Option<Received>, BusError> {
        self.0.try_recv()
    }
    fn stats(&self) -> BusStats {
        self.0.stats()
    }
    fn name(&self) -> &str {
        self.0.name()
    }
    fn supports_fd(&self) -> bool {
        self.0.supports_fd()
    }
}

/// A bus monitor: every frame the [`FrameTap`] saw, in bus order.
pub type Seen = Arc<Mutex<Vec<Received>>>;

/// A tap that keeps every frame, and where it keeps them.
pub fn recorder() -> (FrameTap, Seen) {
    let seen: Seen = Arc::default();
    let keep = Arc::clone(&seen);
    let tap: FrameTap = Box::new(move |rx: &Received| {
        keep.lock().unwrap_or_else(|p| p.into_inner()).push(*rx);
    });
    (tap, seen)
}

/// The standard frames a monitor saw: (time, COB-ID, data).
pub fn frames_seen(seen: &Seen) -> Vec<(tether_hal::Instant, u16, Vec<u8>)> {
    use tether_hal::can::{Frame as _, Id};
    seen.lock()
        .unwrap_or_else(|p| p.into_inner())
        .iter()
        .filter_map(|rx| match rx.frame.id() {
            Id::Standard(id) => Some((rx.timestamp, id.as_raw(), rx.frame.data().to_vec())),
            Id::Extended(_) => None,
        })
        .collect()
}

/// tether-sim's runner ([`runner::run_with_stats`]) serving a rig on a task of its own,
/// for runs in real time (on tokio's clock, paused in tests: time goes on without SYNC,
/// as for real drives).
pub struct RunnerSim<P: Plant + Send + 'static> {
    stop: tokio::sync::watch::Sender<bool>,
    task: tokio::task::JoinHandle<(SimRig<P>, RunnerStats, Result<(), SimError>)>,
}

impl<P: Plant + Send + 'static> RunnerSim<P> {
    /// Stop the runner; the rig and its traffic (panics if the runner failed).
    pub async fn stop(self) -> (SimRig<P>, RunnerStats) {
        let _ = self.stop.send(true);
        let (rig, stats, r) = self.task.await.expect("runner task");
        r.expect("the runner ran cleanly");
        (rig, stats)
    }
}

/// Serve `rig` (not yet booted: the runner boots it) from `bus` with `opts`.
pub fn spawn_runner<P, B>(rig: SimRig<P>, bus: B, mut opts: RunOptions) -> RunnerSim<P>
where
    P: Plant + Send + 'static,
    B: CanBus + 'static,
{
    let (stop, mut rx) = tokio::sync::watch::channel(false);
    let task = tokio::spawn(async move {
        let mut rig = rig;
        let (stats, r) = runner::run_with_stats(&mut rig, &bus, &mut opts, async move {
            let _ = rx.wait_for(|s| *s).await;
        })
        .await;
        (rig, stats, r)
    });
    RunnerSim { stop, task }
}

/// A simulator's endpoint that pauses before about one frame in four it sends, a seeded
/// random time of up to `max`, as a simulator process the scheduler preempts. A host that is lock-step
/// deterministic sees the same frames in the same cycles however long the pauses are.
pub struct Jittery<B> {
    inner: B,
    max: Duration,
    state: Mutex<u64>,
}

impl<B> Jittery<B> {
    /// `inner`, pausing up to `max` before some sends, the pauses drawn from `seed`.
    pub fn new(inner: B, max: Duration, seed: u64) -> Self {
        Jittery {
            inner,
            max,
            state: Mutex::new(seed),
        }
    }

    fn pause(&self) {
        let frac = {
            let mut state = self.state.lock().unwrap_or_else(|p| p.into_inner());
            // SplitMix64: a reproducible schedule of pauses per seed.
            *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = *state;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
        };
        // Few but long pauses: a sleep costs tens of µs however short it is asked to be.
        if frac < 0.25 {
            // The simulator's own thread: blocking it is the point.
            std::thread::sleep(self.max.mul_f64(frac * 4.0));
        }
    }
}

impl<B: CanBus> CanBus for Jittery<B> {
    async fn send(&self, frame: &CanAnyFrame) -> Result<(), BusError> {
        self.pause();
        self.inner.send(frame).await
    }
    fn try_send(&self, frame: &CanAnyFrame) -> Result<(), BusError> {
        self.pause();
        self.inner.try_send(frame)
    }
    fn recv(&self) -> impl Future<Output = Result<Received, BusError>> + Send {
        self.inner.recv()
    }
    fn try_recv(&self) -> Result<Option<Received>, BusError> {
        self.inner.try_recv()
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
