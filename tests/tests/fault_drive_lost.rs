//! Fault matrix, "a drive stops answering": its feedback goes missing and the rig marks it
//! lost after `lost_after_missing` SYNC cycles (the CLI: `stale_after_cycles`, 10 = 20 ms);
//! the run stops with an error naming the rig (its bus) and the node, and both rigs are
//! quick-stopped to rest, then disabled. Without feedback to wait for, the host's heartbeat
//! consumer marks it lost within its timeout (here 3 heartbeat periods).

mod fault_bench;

use fault_bench::{none_enabled, Bench, Options, Watch, PERIOD_S};
use tether_drivers::cia402::{Lost, RigError};
use tether_firmware_sim::sim::rig::AxisFaults;
use tether_hal::axis::{Command, DriveState, Encoder, FaultCause, MotorDrive};
use tether_hal::cycle::ControlCycle;
use tether_host::run::{run_phase, stop_safely, RunError};
use tether_host::teleop::Teleop;
use tether_models::plant::Plant;

const SILENT: AxisFaults = AxisFaults {
    silent: true,
    encoder_stuck: false,
    current_offset_a: 0.0,
};

/// Silence `axis` of `rig` at cycle `k` of the record phase; what the host did about it.
async fn silence_during_the_run(rig: &'static str, axis: usize) {
    let mut b = Bench::enabled(Options::default()).await;
    let node = b.node(rig, axis);
    const K: u64 = 300;
    let Bench {
        leader,
        follower,
        lsim,
        fsim,
        model,
        plan,
        ..
    } = &mut b;
    let mut teleop = Teleop::record(model.clone(), PERIOD_S);
    let mut watch = Watch::new().at(K, || match rig {
        "leader" => lsim.with_rig(|r| r.set_faults(axis, SILENT)),
        _ => fsim.with_rig(|r| r.set_faults(axis, SILENT)),
    });
    let e = run_phase(leader, follower, &mut teleop, plan, &mut watch)
        .await
        .unwrap_err();
    let cycles = watch.cycles - K;
    eprintln!("{rig} node {node} silent at cycle {K}: stopped after {cycles} cycles: {e}");
    // Detected in `lost_after_missing` SYNC periods: 10 × 2 ms, far inside three heartbeat
    // periods (150 ms).
    assert_eq!(cycles, 10, "{e}");
    assert!(
        matches!(&e, RunError::Axis { rig: r, axis: a, .. } if *r == rig && *a == axis),
        "{e:?}"
    );
    let text = e.to_string();
    assert!(
        text.starts_with(rig) && text.contains(&format!("node {node}")),
        "the error names the rig's bus and the node: {text}"
    );
    // (the lost axis: why and its state; whether every axis of the other rig is enabled)
    let (lost, state, others_enabled) = match rig {
        "leader" => (
            leader.axis_list()[axis].lost(),
            leader.axis_list()[axis].status().state,
            follower.axis_list().iter().all(|a| a.is_enabled()),
        ),
        _ => (
            follower.axis_list()[axis].lost(),
            follower.axis_list()[axis].status().state,
            leader.axis_list().iter().all(|a| a.is_enabled()),
        ),
    };
    assert_eq!(lost, Some(Lost::NoFeedback));
    assert_eq!(state, DriveState::Fault(FaultCause::DriveLost));
    assert!(others_enabled);

    // Reaction: every other axis of both rigs quick-stopped to rest, then disabled.
    let stop = stop_safely(leader, follower, PERIOD_S).await;
    eprintln!("safe stop: {stop:?}");
    assert!(stop.unreachable.is_empty(), "{stop:?}");
    // The controlword goes out with the next SYNC; the status TPDO (on change, inhibit 2
    // cycles) reports the state a cycle or two later.
    assert!(stop.quick_stopped_after.is_some_and(|c| c <= 3), "{stop:?}");
    let rest = stop
        .at_rest_after
        .expect("both rigs at rest within the bound");
    assert!(rest <= 60, "{rest} cycles to rest");
    assert!(none_enabled(leader) && none_enabled(follower));
    for _ in 0..5 {
        let _ = tokio::join!(leader.cycle(), follower.cycle());
    }
    lsim.with_rig(|l| {
        assert_eq!(l.brakes(), 0x3F, "every leader brake holds");
        for i in 0..6 {
            assert!(l.plant().motor_speed_rad_s(i).abs() < 1e-9);
        }
    });
    fsim.with_rig(|f| {
        assert_eq!(f.brakes(), 0x3F, "every follower brake holds");
        for i in 0..6 {
            assert!(f.plant().motor_speed_rad_s(i).abs() < 1e-9);
        }
    });
}

#[tokio::test(start_paused = true)]
async fn a_silent_leader_drive_stops_the_run_and_quick_stops_both_rigs() {
    silence_during_the_run("leader", 2).await;
}

#[tokio::test(start_paused = true)]
async fn a_silent_follower_drive_stops_the_run_and_quick_stops_both_rigs() {
    silence_during_the_run("follower", 4).await;
}

#[tokio::test(start_paused = true)]
async fn the_heartbeat_consumer_marks_a_silent_drive_lost_within_three_periods() {
    // Feedback watchdog off: only the heartbeat consumer (3 × the 50 ms producer period).
    let mut b = Bench::enabled(Options {
        lost_after_missing: 0,
        drive_timeout_ms: Some(150),
        ..Options::default()
    })
    .await;
    let hold: Vec<f64> = b
        .leader
        .axes()
        .iter()
        .map(|a| a.position().unwrap())
        .collect();
    b.lsim.with_rig(|r| r.set_faults(2, SILENT));
    let mut lost_after = None;
    for k in 1..=200u64 {
        for (a, &x) in b.leader.axes().iter_mut().zip(&hold) {
            if a.is_enabled() {
                a.set_command(Command::Position {
                    position: x,
                    velocity_ff: 0.0,
                })
                .unwrap();
            }
        }
        b.leader.cycle().await.unwrap();
        if b.leader.axis_list()[2].lost().is_some() {
            lost_after = Some(k);
            break;
        }
    }
    let k = lost_after.expect("lost within 200 cycles");
    let ms = k as f64 * PERIOD_S * 1e3;
    eprintln!("heartbeat consumer: node 3 lost {ms} ms after it fell silent");
    assert_eq!(b.leader.axis_list()[2].lost(), Some(Lost::Heartbeat));
    // The last heartbeat came at most one producer period (50 ms) before the silence.
    assert!((100.0..=152.0).contains(&ms), "{ms} ms");
    // Commands to it are refused naming the node; enabling names it too.
    let e = b.leader.axes()[2]
        .set_command(Command::Position {
            position: hold[2],
            velocity_ff: 0.0,
        })
        .unwrap_err();
    assert!(e.to_string().contains("node 3"), "{e}");
    let e = b.leader.enable_all().await.unwrap_err();
    assert!(
        matches!(
            e,
            RigError::Axis(tether_drivers::cia402::AxisError::Faulted {
                node: 3,
                cause: FaultCause::DriveLost
            })
        ),
        "{e}"
    );
}
