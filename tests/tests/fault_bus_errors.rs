//! Fault matrix, "bus error frames / bus-off": error frames the controller reports come to
//! the host as typed errors (`BusError::ErrorFrame` with the decoded `CanError`). Protocol
//! errors, lost arbitration and error-counter warnings are counted (`bus_errors` in
//! timing.json) and the run goes on; a bus-off ends the cycle with `RigError::Bus` naming
//! the bus, the run stops and both rigs are quick-stopped over whatever still works.
//! Recovery from bus-off is the CAN controller's own restart (SocketCAN `restart-ms`);
//! Tether does not resume a run on a bus that went off.

mod fault_bench;

use fault_bench::{none_enabled, Bench, Options, Watch, PERIOD_S};
use tether_drivers::cia402::RigError;
use tether_drivers::socketcan::CanErrorFrame;
use tether_drivers::BusError;
use tether_hal::axis::{Error, ErrorKind};
use tether_hal::cycle::ControlCycle;
use tether_host::run::{run_phase, stop_safely, RunError};
use tether_host::teleop::Teleop;

/// An error frame of class `class` (CAN_ERR_* bits) with its data bytes.
fn error_frame(class: u32, data: [u8; 8]) -> CanErrorFrame {
    CanErrorFrame::new_error(class, &data).expect("valid error frame")
}

#[tokio::test(start_paused = true)]
async fn error_frames_are_counted_and_the_run_goes_on() {
    let mut b = Bench::enabled(Options::default()).await;
    let Bench {
        leader,
        follower,
        lbus,
        fbus,
        model,
        plan,
        ..
    } = &mut b;
    plan.phase_duration_s = 1.2;
    // Lost arbitration (0x002), a controller warning (0x004, rx/tx warning), a protocol
    // violation (0x008, bit stuffing in the data field), no ACK (0x020), bus error (0x080).
    let frames = [
        error_frame(0x002, [5, 0, 0, 0, 0, 0, 0, 0]),
        error_frame(0x004, [0, 0x0C, 0, 0, 0, 0, 0, 0]),
        error_frame(0x008, [0, 0, 0x04, 0x0A, 0, 0, 0, 0]),
        error_frame(0x020, [0; 8]),
        error_frame(0x080, [0; 8]),
    ];
    let mut watch = Watch::new();
    for (k, f) in frames.iter().enumerate() {
        let (lb, fb) = (&*lbus, &*fbus);
        watch = watch.at(100 + 50 * k as u64, move || {
            lb.inject_error(*f);
            fb.inject_error(*f);
        });
    }
    let mut teleop = Teleop::record(model.clone(), PERIOD_S);
    let exp = run_phase(leader, follower, &mut teleop, plan, &mut watch)
        .await
        .expect("error frames do not stop the run");
    for (name, stats) in [("leader", leader.stats()), ("follower", follower.stats())] {
        assert_eq!(stats.bus_errors, 5, "{name}: every error frame counted");
        assert_eq!(stats.missing_feedback, 0, "{name}");
    }
    assert_eq!(exp.missing_feedback_cycles, (0, 0));
}

#[tokio::test(start_paused = true)]
async fn a_bus_off_stops_the_run_naming_the_bus_and_both_rigs_quick_stop() {
    let mut b = Bench::enabled(Options::default()).await;
    let Bench {
        leader,
        follower,
        fbus,
        model,
        plan,
        ..
    } = &mut b;
    const K: u64 = 200;
    let fb = &*fbus;
    let mut watch = Watch::new().at(K, move || {
        fb.inject_error(error_frame(0x040, [0; 8]));
    });
    let mut teleop = Teleop::record(model.clone(), PERIOD_S);
    let e = run_phase(leader, follower, &mut teleop, plan, &mut watch)
        .await
        .unwrap_err();
    eprintln!(
        "bus-off at cycle {K}, stopped after {} cycles: {e}",
        watch.cycles - K
    );
    // Reported in the cycle it arrives in: the host has left the bus.
    assert_eq!(watch.cycles, K + 1);
    assert!(
        matches!(&e, RunError::Cycle { rig: "follower", cycle, .. } if *cycle == K),
        "{e:?}"
    );
    let text = e.to_string();
    assert!(text.contains("rig bus `follower`"), "{text}");
    assert!(
        text.to_lowercase().contains("bus off") || text.to_lowercase().contains("bus-off"),
        "{text}"
    );
    // The in-process bus itself stays up (a real controller restarts after restart-ms):
    // the safe stop reaches both rigs.
    let stop = stop_safely(leader, follower, PERIOD_S).await;
    eprintln!("safe stop: {stop:?}");
    assert!(stop.quick_stopped_after.is_some_and(|c| c <= 3), "{stop:?}");
    assert!(stop.at_rest_after.is_some(), "{stop:?}");
    assert!(none_enabled(leader) && none_enabled(follower));
}

#[tokio::test(start_paused = true)]
async fn the_bus_off_error_is_typed() {
    let mut b = Bench::enabled(Options::default()).await;
    b.lbus.inject_error(error_frame(0x040, [0; 8]));
    let e = b.leader.cycle().await.unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Communication);
    match e {
        RigError::Bus {
            bus,
            source: BusError::ErrorFrame { error, .. },
        } => {
            assert_eq!(bus, "leader");
            assert!(error.is_bus_off(), "{error}");
        }
        other => panic!("expected a bus-off error frame, got {other:?}"),
    }
    // Counted too, and the next cycle on a bus that came back runs.
    assert_eq!(b.leader.stats().bus_errors, 1);
    b.leader
        .cycle()
        .await
        .expect("a cycle after the bus came back");
}
