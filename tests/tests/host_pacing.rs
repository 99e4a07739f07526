//! Cycle pacing: real-time deadlines on tokio's (here paused) clock with skipped cycles
//! counted when the controller is late (against tether-sim's runner in real time),
//! determinism of lock-step runs across threads, and a dead simulator (the lock-step
//! stepper's) turned into an error that names the bus.

use std::sync::Arc;
use std::time::Duration;

use tether_drivers::cia402::{bring_up, Pacing, RigBusConfig, RigError};
use tether_drivers::{TokioClock, VirtualBus, VirtualEndpoint};
use tether_firmware_sim::sim::config::{BuiltRig, FaultPlan, RigKind, SimRigConfig, TimedNode};
use tether_firmware_sim::sim::inprocess;
use tether_firmware_sim::sim::lockstep::Events;
use tether_firmware_sim::sim::rig::SimRig;
use tether_firmware_sim::sim::runner::{Mode, RunOptions};
use tether_firmware_sim::sim::stepped::SimFailure;
use tether_hal::axis::{Command, Encoder, Error, ErrorKind, MotorDrive};
use tether_hal::cycle::ControlCycle;
use tether_models::stewart::LeaderPlant;
use tether_tests::sim::{
    leader_config, leader_sim, spawn_runner, stepped_clock, stepped_with, Jittery,
};

#[tokio::test(start_paused = true)]
async fn real_time_cycles_sit_on_the_deadline_grid_and_late_controllers_skip() {
    let bus = VirtualBus::new("leader");
    let sim_rig = leader_sim();
    let mut config = leader_config(sim_rig.plant());
    config.pacing = Pacing::RealTime;
    let sim = spawn_runner(
        sim_rig,
        bus.endpoint("sim"),
        RunOptions::new(Mode::RealTime),
    );
    let mut rig = bring_up(bus.endpoint("host"), config, Arc::new(TokioClock::new()))
        .await
        .expect("bring-up");
    rig.enable_all().await.expect("enable");
    let mut last = rig.cycle().await.unwrap().sync_time;
    for _ in 0..200 {
        let r = rig.cycle().await.unwrap();
        assert_eq!(r.missing_feedback, 0);
        assert_eq!(r.sync_time - last, Duration::from_millis(2), "on the grid");
        last = r.sync_time;
    }
    assert_eq!(rig.stats().deadline_misses, 0);
    assert_eq!(rig.stats().skipped_cycles, 0);
    // The controller stalls for 5 ms: the next SYNC goes at the next free grid point,
    // two periods are counted skipped.
    tokio::time::sleep(Duration::from_millis(5)).await;
    let r = rig.cycle().await.unwrap();
    assert_eq!(r.sync_time - last, Duration::from_millis(6));
    assert_eq!(rig.stats().skipped_cycles, 2);
    assert_eq!(r.missing_feedback, 0);
    let json = serde_json::to_string(rig.stats()).unwrap();
    assert!(json.contains("\"pacing\":\"real_time\""), "{json}");
    // The runner served the whole run without an error and got every SYNC.
    let (_, stats) = sim.stop().await;
    assert!(stats.syncs >= 202, "{} SYNCs", stats.syncs);
}

/// Enable and move a little in lock-step; what the host saw, cycle by cycle.
async fn lockstep_run(
    host: VirtualEndpoint,
    config: RigBusConfig,
) -> Vec<(u64, u64, u64, Vec<i32>, Vec<(u16, u64)>)> {
    let mut rig = bring_up(host, config, Arc::new(TokioClock::new()))
        .await
        .expect("bring-up");
    rig.enable_all().await.expect("enable");
    let start: Vec<f64> = rig.axes().iter().map(|a| a.position().unwrap()).collect();
    let mut seen = vec![(rig.core().next_cycle_index(), 0, 0, Vec::new(), Vec::new())];
    for k in 0..200 {
        for (a, x0) in rig.axes().iter_mut().zip(&start) {
            if a.is_enabled() {
                a.set_command(Command::Position {
                    position: x0 + 2e-6 * k as f64,
                    velocity_ff: 0.0,
                })
                .unwrap();
            }
        }
        let r = rig.cycle().await.unwrap();
        let counts = rig
            .axis_list()
            .iter()
            .map(|a| a.position_counts().unwrap())
            .collect();
        // Statusword and current come in the event-driven status TPDO, partly from the
        // simulator's second burst (its 10 ms event timer fires inside the period).
        let status = rig
            .axis_list()
            .iter()
            .map(|a| (a.statusword().unwrap(), a.status().current_a.to_bits()))
            .collect();
        // Which frames were handled in which cycle: the heart of lock-step determinism.
        let c = rig.core().counters();
        seen.push((r.index, c.frames_in, c.frames_out, counts, status));
        // A host that takes its time, more or less (the simulator's second burst may then
        // be waiting before the next cycle starts, or not).
        tokio::time::sleep(Duration::from_micros(100 * (k % 5))).await;
    }
    seen
}

/// The committed leader with over-currents on the six axes at times spread over the run:
/// each fault appears inside a simulated period, goes out after the SYNC's answer (the
/// simulator's second burst), and changes what the host sends (the controlword falls back
/// to disable voltage).
fn leader_with_faults() -> SimRig<LeaderPlant> {
    let mut desc = SimRigConfig::builtin(RigKind::Leader).expect("committed description");
    // Bring-up and the enable walk take about 20 cycles of simulated time (40 ms).
    let plan = FaultPlan {
        over_current: (0..6u8)
            .map(|i| TimedNode {
                node: i + 1,
                at_s: 0.100 + 0.061 * f64::from(i),
            })
            .collect(),
        ..FaultPlan::default()
    };
    desc.add_faults(&plan).expect("valid faults");
    match desc.build().expect("the leader builds") {
        BuiltRig::Leader(rig) => rig,
        BuiltRig::Follower(_) => panic!("the leader description builds a leader"),
    }
}

/// Lock-step on two threads, as against a simulator process: tether-sim's runner on a
/// thread of its own sends each SYNC's answer, then what the physics queued, with random
/// pauses between frames; the host runs on a multi-threaded runtime in wall-clock time.
/// The host still sees the same frames in the same cycles, run after run.
#[test]
fn lock_step_runs_are_repeatable_across_threads() {
    let run = |seed| {
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_all()
            .build()
            .unwrap();
        rt.block_on(async {
            let bus = VirtualBus::new("leader");
            let sim_rig = leader_with_faults();
            let mut config = leader_config(sim_rig.plant());
            // Wall-clock wait for a cycle's TPDOs: a simulator thread preempted for longer
            // than the default 20 ms on a loaded machine would cut a cycle short.
            config.cycle.lockstep_settle_us = 1_000_000;
            // The host listens before the drives boot, so it sees every frame in every run.
            let host = bus.endpoint("host");
            let endpoint = Jittery::new(bus.endpoint("sim"), Duration::from_micros(300), seed);
            let mut opts = RunOptions::new(Mode::LockStep);
            opts.lock_step_events = Events::AtOnce;
            let sim = inprocess::spawn(sim_rig, endpoint, opts).expect("simulator thread");
            let seen = lockstep_run(host, config).await;
            sim.stop().expect("the runner ran cleanly");
            seen
        })
    };
    let a = run(1);
    assert_eq!(a.len(), 201);
    let last = &a[200].4;
    assert!(
        last.iter().all(|(sw, _)| sw & 0x4F == 0x08),
        "every axis faulted on the way: {last:?}"
    );
    for seed in 2..=4 {
        assert!(
            run(seed) == a,
            "thread schedule {seed} changed what the host saw"
        );
    }
}

#[tokio::test(start_paused = true)]
async fn a_dead_simulator_is_an_error_naming_the_bus() {
    let sim_rig = leader_sim();
    let mut config = leader_config(sim_rig.plant());
    config.name = "follower".into();
    let bus = stepped_with("follower", sim_rig, None);
    let mut rig = bring_up(bus.clone(), config, stepped_clock(&bus))
        .await
        .expect("bring-up");
    rig.cycle().await.unwrap();
    // The simulator panics at the next frame it gets: from then on nothing answers.
    bus.panic_at(tether_hal::Instant::ZERO);
    let t0 = tokio::time::Instant::now();
    let e = rig.cycle().await.unwrap_err();
    eprintln!("{e}");
    assert!(matches!(e, RigError::Stalled { .. }), "{e:?}");
    assert_eq!(e.kind(), ErrorKind::Timeout);
    assert!(e.to_string().contains("`follower`"), "{e}");
    // The 2 s watchdog is not waited out: a settled bus ends the wait at once.
    assert_eq!(t0.elapsed(), Duration::ZERO, "the watchdog");
    assert!(!bus.alive());
    let outcome = bus.finish();
    assert!(
        matches!(&outcome.result, Err(SimFailure::Panic(m)) if m.contains("injected panic")),
        "{:?}",
        outcome.result.as_ref().err()
    );
}
