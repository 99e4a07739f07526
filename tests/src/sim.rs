//! The simulated leader rig (six drive firmwares on the Stewart platform) as a host test
//! sees it, and a small lock-step pump that puts it on an in-process bus.
//!
//! The pump is a stand-in for `tether_firmware_sim::sim::runner`, which was not committed
//! when these tests were written: on every frame it feeds the rig; on SYNC it simulates one
//! cycle period; then it sends everything the drives queued, in one burst (no await in
//! between), so a host on the same current-thread runtime sees each step whole.

use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

use tether_canopen::CanMsg;
use tether_drivers::cia402::{AxisConfig, Pacing, RigBusConfig, SoftLimits};
use tether_drivers::{CanAnyFrame, CanBus, VirtualEndpoint};
use tether_firmware_sim::drive::DriveParams;
use tether_firmware_sim::sim::rig::{AxisFaults, RigSettings, SimRig};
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

/// A rig being pumped in lock-step on its own task.
pub struct LockStepSim<P: Plant> {
    rig: Arc<Mutex<SimRig<P>>>,
    task: tokio::task::JoinHandle<()>,
}

impl<P: Plant> LockStepSim<P> {
    /// The rig, to look at the plant or inject faults (between cycles).
    pub fn rig(&self) -> MutexGuard<'_, SimRig<P>> {
        self.rig.lock().unwrap_or_else(|p| p.into_inner())
    }
}

impl<P: Plant> Drop for LockStepSim<P> {
    fn drop(&mut self) {
        self.task.abort();
    }
}

/// Boot `rig` and pump it from `endpoint`: each SYNC simulates `period`.
pub fn spawn_lockstep<P>(
    mut rig: SimRig<P>,
    endpoint: VirtualEndpoint,
    period: Duration,
) -> LockStepSim<P>
where
    P: Plant + Send + 'static,
{
    rig.boot();
    let rig = Arc::new(Mutex::new(rig));
    let shared = Arc::clone(&rig);
    let task = tokio::spawn(async move {
        loop {
            let rx = match endpoint.recv().await {
                Ok(rx) => rx,
                Err(e) if e.is_transient() => continue,
                Err(_) => return,
            };
            let Some(m) = CanMsg::from_frame(&rx.frame) else {
                continue;
            };
            let mut r = shared.lock().unwrap_or_else(|p| p.into_inner());
            r.handle_frame(&m);
            if m.id() == tether_canopen::cob::SYNC {
                let t = r.time() + period;
                r.advance_to(t);
            }
            while let Some(f) = r.poll_transmit::<CanAnyFrame>() {
                // An in-process send fails only for FD or error frames, which drives never make.
                let _ = endpoint.send_now(&f);
            }
        }
    });
    LockStepSim { rig, task }
}

/// A rig pumped in lock-step on its own OS thread, the way a simulator process (or
/// `tether_firmware_sim::sim::inprocess`) runs: on SYNC it first sends what the drives
/// queued at the SYNC (their TPDOs), then simulates the period and sends the rest, with
/// seeded random pauses of up to `jitter` before each burst. A host that is lock-step
/// deterministic sees the same thing however the threads interleave.
pub struct ThreadedSim<P: Plant> {
    stop: Arc<std::sync::atomic::AtomicBool>,
    thread: Option<std::thread::JoinHandle<SimRig<P>>>,
}

impl<P: Plant> ThreadedSim<P> {
    /// Stop the pump and give the rig back.
    pub fn stop(mut self) -> Option<SimRig<P>> {
        self.stop.store(true, std::sync::atomic::Ordering::Release);
        self.thread.take().and_then(|t| t.join().ok())
    }
}

impl<P: Plant> Drop for ThreadedSim<P> {
    fn drop(&mut self) {
        self.stop.store(true, std::sync::atomic::Ordering::Release);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// Boot `rig` and pump it from `endpoint` on a thread of its own. Each entry of `faults`
/// (simulated time, axis, faults) is injected at the start of the period containing it.
pub fn spawn_threaded<P>(
    mut rig: SimRig<P>,
    endpoint: VirtualEndpoint,
    period: Duration,
    jitter: Duration,
    seed: u64,
    mut faults: Vec<(Duration, usize, AxisFaults)>,
) -> ThreadedSim<P>
where
    P: Plant + Send + 'static,
{
    use std::sync::atomic::{AtomicBool, Ordering};
    let stop = Arc::new(AtomicBool::new(false));
    let flag = Arc::clone(&stop);
    let thread = std::thread::spawn(move || {
        let mut state = seed;
        let mut pause = move || {
            // SplitMix64: a reproducible schedule of pauses per seed.
            state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = state;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            let frac = ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64;
            std::thread::sleep(jitter.mul_f64(frac));
        };
        let send_all = |r: &mut SimRig<P>| {
            while let Some(f) = r.poll_transmit::<CanAnyFrame>() {
                let _ = endpoint.send_now(&f);
            }
        };
        rig.boot();
        send_all(&mut rig);
        while !flag.load(Ordering::Acquire) {
            let rx = match endpoint.try_recv() {
                Ok(Some(rx)) => rx,
                Ok(None) => {
                    std::thread::sleep(Duration::from_micros(20));
                    continue;
                }
                Err(_) => continue,
            };
            let Some(m) = CanMsg::from_frame(&rx.frame) else {
                continue;
            };
            rig.handle_frame(&m);
            if m.id() == tether_canopen::cob::SYNC {
                pause();
                send_all(&mut rig);
                let t = rig.time() + period;
                faults.retain(|&(at, axis, f)| {
                    let due = tether_hal::Instant::ZERO + at < t;
                    if due {
                        rig.set_faults(axis, f);
                    }
                    !due
                });
                rig.advance_to(t);
                pause();
            }
            send_all(&mut rig);
        }
        rig
    });
    ThreadedSim {
        stop,
        thread: Some(thread),
    }
}
