//! The tools against the leader rig of `tether-sim`, in-process and in real time (the same
//! drive firmware a vcan test talks to across processes). Real time, not the lock-step
//! stepper: the tools send no SYNC (a jog runs for a wall-clock time, profile velocity
//! moves the drive between SDO reads), and a lock-step simulator's time moves only on SYNC.

use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::Duration;

use tether_canopen::NodeId;
use tether_drivers::probe::Probe;
use tether_drivers::{MonotonicClock, SharedClock, VirtualBus, VirtualEndpoint};
use tether_firmware_sim::sim::config::{BuiltRig, RigKind, SimRigConfig};
use tether_firmware_sim::sim::inprocess::{self, SimHandle};
use tether_firmware_sim::sim::runner::{Mode, RunOptions};
use tether_models::stewart::LeaderPlant;

use super::drive::{self, Jog};
use super::{object, scan, sdo};

fn leader() -> (SimHandle<LeaderPlant>, Probe<VirtualEndpoint>) {
    let bus = VirtualBus::new("leader");
    let sim_end = bus.endpoint("tether-sim");
    let host_end = bus.endpoint("tools");
    let BuiltRig::Leader(rig) = SimRigConfig::builtin(RigKind::Leader)
        .unwrap()
        .build()
        .unwrap()
    else {
        unreachable!()
    };
    let sim = inprocess::spawn(rig, sim_end, RunOptions::new(Mode::RealTime)).unwrap();
    let clock: SharedClock = Arc::new(MonotonicClock);
    // Wall-clock SDO timeout against a real-time simulator: 50 ms failed on a loaded CI
    // machine (hundreds of exchanges per test); absent nodes cost it per batch in the scan.
    (sim, Probe::new(host_end, clock, Duration::from_millis(500)))
}

fn node(id: u8) -> NodeId {
    NodeId::new(id).unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn scan_finds_the_six_drives_and_only_them() {
    let (_sim, mut p) = leader();
    let nodes: Vec<NodeId> = (1..=20).map(node).collect();
    let found = scan::scan(&mut p, &nodes, Duration::from_millis(250))
        .await
        .unwrap();
    let ids: Vec<u8> = found.iter().map(|r| r.node).collect();
    assert_eq!(ids, vec![1, 2, 3, 4, 5, 6]);
    for r in &found {
        assert_eq!(r.device_type, 0x0002_0192, "node {}", r.node);
        assert!(
            r.identity[0].is_some_and(|v| v != 0),
            "vendor of {}",
            r.node
        );
        assert_eq!(r.state, Some("Switch on disabled"), "node {}", r.node);
        assert_eq!(r.nmt, Some("pre-operational"), "node {}", r.node);
    }
    let t = scan::table("leader", &found);
    assert!(t.starts_with("6 node(s) on leader"), "{t}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn jog_moves_one_axis_by_speed_times_time_and_disables_it() {
    let (_sim, mut p) = leader();
    let stop = AtomicBool::new(false);
    let cpr = 4096; // rigs/leader-sim.toml encoder
    let jog = Jog {
        velocity_counts_s: 120 * cpr / 60, // 120 rpm
        duration: Duration::from_millis(600),
        host_node: node(0x7F),
        state_timeout: Duration::from_secs(2),
    };
    let before_other = drive::status(&mut p, node(2)).await.unwrap();
    let mut ran = Duration::ZERO;
    let r = drive::jog(&mut p, node(1), jog, &stop, |t, _, _| ran = t)
        .await
        .unwrap();
    let moved = f64::from(r.end_counts - r.start_counts);
    // 8192 counts/s for as long as the jog ran (0.6 s, and one 10 ms listen past its last
    // report; longer when a loaded machine slows the SDO exchanges), plus the speed loop's
    // rise and the stop ramp.
    // The loop stops at its duration: its last report comes before 0.6 s plus one pass
    // of SDO reads (each well under the 500 ms timeout, or the jog fails).
    assert!(
        ran >= Duration::from_millis(500) && ran < jog.duration + Duration::from_secs(1),
        "ran {ran:?}"
    );
    let expected = 8192.0 * (ran.as_secs_f64() + 0.01);
    assert!(
        (moved - expected).abs() < 0.25 * expected,
        "moved {moved} counts, expected about {expected}"
    );
    assert!(r.peak_velocity_counts_s > 7000, "{r:?}");
    let after = drive::status(&mut p, node(1)).await.unwrap();
    assert_eq!(after.state, "Switch on disabled");
    // The other axes did not move.
    let other = drive::status(&mut p, node(2)).await.unwrap();
    let drift = (other.position_counts.unwrap() - before_other.position_counts.unwrap()).abs();
    assert!(drift < 5, "axis 2 moved {drift} counts");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_interrupted_jog_quick_stops_and_disables() {
    let (_sim, mut p) = leader();
    let stop = AtomicBool::new(false);
    let jog = Jog {
        velocity_counts_s: 8192,
        duration: Duration::from_secs(20),
        host_node: node(0x7F),
        state_timeout: Duration::from_secs(2),
    };
    let mut calls = 0;
    let t0 = std::time::Instant::now();
    let r = drive::jog(&mut p, node(3), jog, &stop, |t, _, _| {
        calls += 1;
        if t > Duration::from_millis(300) {
            stop.store(true, std::sync::atomic::Ordering::Relaxed);
        }
    })
    .await;
    assert!(
        matches!(r, Err(drive::DriveError::Interrupted { node: 3 })),
        "{r:?}"
    );
    assert!(
        t0.elapsed() < Duration::from_secs(5),
        "the stop took {:?}",
        t0.elapsed()
    );
    assert!(calls > 3);
    let s = drive::status(&mut p, node(3)).await.unwrap();
    assert_eq!(s.state, "Switch on disabled");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sdo_reads_name_the_object_and_bad_requests_name_the_abort() {
    let (_sim, mut p) = leader();
    let line = sdo::read(&mut p, node(4), (0x1000, 0), None).await.unwrap();
    assert_eq!(line, "node 4 0x1000:0 (Device type) = 131474 (0x00020192)");
    let line = sdo::write(&mut p, node(4), (0x6060, 0), None, "9")
        .await
        .unwrap();
    assert_eq!(line, "node 4 0x6060:0 <- 9");
    let line = sdo::read(&mut p, node(4), (0x6061, 0), None).await.unwrap();
    assert!(line.ends_with("= 9"), "{line}");
    // Mode 1 (profile position) is not supported: the drive aborts, the message says so.
    let e = sdo::write(&mut p, node(4), (0x6060, 0), None, "1")
        .await
        .unwrap_err();
    assert!(e.to_string().contains("node 4, object 0x6060:0"), "{e}");
    // Read-only object.
    let e = sdo::write(&mut p, node(4), (0x6041, 0), None, "0")
        .await
        .unwrap_err();
    assert!(e.to_string().to_lowercase().contains("read"), "{e}");
    // Unknown object without a type: refused before anything is sent.
    let e = sdo::write(&mut p, node(4), (0x5000, 0), None, "1")
        .await
        .unwrap_err();
    assert!(matches!(e, sdo::WriteError::BadValue(_)), "{e}");
    assert_eq!(object::resolve_type(0x5000, 0, None), None);
}
