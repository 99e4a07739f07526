//! Fault matrix, "EMCY from a drive": the drive's own protection trips (over-current,
//! following error; a stuck encoder), sends its EMCY and goes to Fault; the host sees a typed
//! fault (`DriveState::Fault(cause)` from the error code), stops the run naming the rig and
//! axis (the CLI adds bus and node), quick-stops every other axis of both rigs; the fault is
//! cleared through the API (`Cia402Rig::fault_reset`; the CLI: `tether drive N
//! fault-reset`) once its cause is gone, and the rigs run again.

mod fault_bench;

use fault_bench::{hold_both, none_enabled, Bench, Options, Watch, PERIOD_S};
use tether_drivers::cia402::fault_cause;
use tether_firmware_sim::sim::rig::AxisFaults;
use tether_hal::axis::{DriveState, FaultCause, MotorDrive};
use tether_hal::cycle::ControlCycle;
use tether_host::run::{enable_all, run_phase, stop_safely, RunError};
use tether_host::teleop::Teleop;

/// Inject `faults` on `axis` of `rig` at cycle `k` of the record phase; expect a fault
/// stop with `cause` within `bound` cycles; stop safely; clear and reset; run again.
/// Returns the cycles the host took to see the fault.
async fn trip(
    rig: &'static str,
    axis: usize,
    faults: AxisFaults,
    cause: FaultCause,
    code: u16,
    bound: u64,
) -> u64 {
    let mut b = Bench::enabled(Options::default()).await;
    const K: u64 = 400;
    let Bench {
        leader,
        follower,
        lsim,
        fsim,
        model,
        plan,
        ..
    } = &mut b;
    let inject = |f: AxisFaults| match rig {
        "leader" => lsim.with_rig(|r| r.set_faults(axis, f)),
        _ => fsim.with_rig(|r| r.set_faults(axis, f)),
    };
    let mut watch = Watch::new().at(K, || inject(faults));
    let mut teleop = Teleop::record(model.clone(), PERIOD_S);
    let e = run_phase(leader, follower, &mut teleop, plan, &mut watch)
        .await
        .unwrap_err();
    let cycles = watch.cycles - K;
    eprintln!("{rig} axis {axis} {cause:?}: seen after {cycles} cycles: {e}");
    assert!(
        matches!(&e, RunError::Fault { rig: r, axis: a, cause: c, .. }
            if *r == rig && *a == axis && *c == cause),
        "{e:?}"
    );
    assert!(cycles <= bound, "{cycles} cycles > {bound}");
    let faulted = match rig {
        "leader" => &leader.axis_list()[axis],
        _ => &follower.axis_list()[axis],
    };
    assert_eq!(faulted.error_code(), code, "the drive's EMCY / 0x603F code");

    let stop = stop_safely(leader, follower, PERIOD_S).await;
    eprintln!("safe stop: {stop:?}");
    assert!(stop.quick_stopped_after.is_some_and(|c| c <= 3), "{stop:?}");
    assert!(stop.at_rest_after.is_some(), "{stop:?}");
    assert!(none_enabled(leader) && none_enabled(follower));

    // Reset while the cause persists: the drive trips again. In lock-step order (the
    // reset's Switch on disabled goes out with the SYNC's answer, the re-trip's EMCY from
    // the physics after it) the walk can see the one and end before the other: then the
    // next cycles must show the fault again.
    let r = match rig {
        "leader" => leader.fault_reset(axis).await,
        _ => follower.fault_reset(axis).await,
    };
    if cause == FaultCause::OverCurrent {
        let mut state = match rig {
            "leader" => leader.axis_list()[axis].status().state,
            _ => follower.axis_list()[axis].status().state,
        };
        for _ in 0..2 {
            if r.is_err() || state == DriveState::Fault(cause) {
                break;
            }
            state = match rig {
                "leader" => {
                    leader.cycle().await.expect("a cycle");
                    leader.axis_list()[axis].status().state
                }
                _ => {
                    follower.cycle().await.expect("a cycle");
                    follower.axis_list()[axis].status().state
                }
            };
        }
        assert!(
            r.is_err() || state == DriveState::Fault(cause),
            "an over-current that persists trips again: reset {r:?}, then {state:?}"
        );
    }
    // Cause gone: the reset clears it, the drive ends disabled, both rigs run again.
    inject(AxisFaults::default());
    let r = match rig {
        "leader" => leader.fault_reset(axis).await,
        _ => follower.fault_reset(axis).await,
    };
    r.expect("fault reset once the cause is gone");
    let state = match rig {
        "leader" => leader.axis_list()[axis].status().state,
        _ => follower.axis_list()[axis].status().state,
    };
    assert_eq!(state, DriveState::Disabled);
    enable_all(leader, follower, plan)
        .await
        .expect("enabled again");
    hold_both(leader, follower, 200).await;
    cycles
}

#[tokio::test(start_paused = true)]
async fn over_current_is_a_typed_fault_and_stops_both_rigs() {
    // The current sense reads 6 A more than flows: above the 5 A trip of the leg drives.
    let f = AxisFaults {
        current_offset_a: 6.0,
        ..AxisFaults::default()
    };
    trip("leader", 3, f, FaultCause::OverCurrent, 0x2310, 3).await;
}

#[tokio::test(start_paused = true)]
async fn a_following_error_is_a_typed_fault_and_stops_both_rigs() {
    // 4 A of sense offset, below the trip: the current loop then drives 4 A less than it
    // believes, more than the speed loop's 3.4 A limit can make up, and the leg falls
    // behind its target until the 50 ms following-error timeout.
    let f = AxisFaults {
        current_offset_a: 4.0,
        ..AxisFaults::default()
    };
    trip("leader", 1, f, FaultCause::FollowingError, 0x8611, 60).await;
}

#[tokio::test(start_paused = true)]
async fn a_stuck_encoder_trips_the_drive_and_stops_both_rigs() {
    // A frozen count under CSP: the position error grows while the leg really moves. The
    // firmware's encoder plausibility check wants 50 ms of hard driving with no count
    // (firmware-sim/tests/sim_faults.rs shows it in CSV); at teleoperation speeds the
    // following-error check (50 motor rad for 50 ms) comes first. Either way: a typed
    // fault, the same reaction.
    let f = AxisFaults {
        encoder_stuck: true,
        ..AxisFaults::default()
    };
    trip("leader", 4, f, FaultCause::FollowingError, 0x8611, 100).await;
}

#[tokio::test(start_paused = true)]
async fn a_follower_over_current_stops_the_leader_too() {
    // 12 A full scale: reads above the follower's 9 A trip.
    let f = AxisFaults {
        current_offset_a: 10.0,
        ..AxisFaults::default()
    };
    trip("follower", 1, f, FaultCause::OverCurrent, 0x2310, 3).await;
}

#[test]
fn limit_codes_are_typed_as_position_limit() {
    // The simulated firmware enforces 0x607D by clamping its target (fault_limits.rs);
    // a real drive reports a limit with 0x8612 (CiA 402) or a manufacturer code.
    assert_eq!(fault_cause(0x8612), FaultCause::PositionLimit);
    assert_eq!(fault_cause(0xFF00), FaultCause::PositionLimit);
    assert_eq!(fault_cause(0x8611), FaultCause::FollowingError);
    assert_eq!(fault_cause(0x2310), FaultCause::OverCurrent);
    assert_eq!(fault_cause(0x1234), FaultCause::Other(0x1234));
}
