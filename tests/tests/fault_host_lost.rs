//! Fault matrix, "the host dies or stalls": every drive's heartbeat consumer (0x1016, the
//! host's 200 ms) sees the host heartbeat stop, sends EMCY 0x8130, quick-stops on its ramp
//! and ends in Switch on disabled with its brake on — on both rigs, with the simulators in
//! real time (time goes on without SYNC, as for real drives). The host stalls on one bus and
//! dies on the other: the drives cannot tell the difference.

mod fault_bench;

use std::time::Duration;

use fault_bench::{frames, Bench, Options, SimKind, Watch, PERIOD_S};
use tether_drivers::cia402::Pacing;
use tether_host::run::run_phase;
use tether_host::teleop::Teleop;
use tether_models::plant::Plant;

/// What one bus showed after the host went quiet: per node, the EMCY 0x8130 time minus
/// the last host heartbeat, and the statuswords it reported after it.
fn host_loss_on(
    frames: &[(tether_hal::Instant, u16, Vec<u8>)],
    nodes: [u8; 6],
    host_id: u8,
) -> Vec<(u8, Duration, Vec<u16>)> {
    let last_hb = frames
        .iter()
        .rev()
        .find(|(_, id, _)| *id == 0x700 + u16::from(host_id))
        .map(|(t, _, _)| *t)
        .expect("the host sent heartbeats");
    nodes
        .iter()
        .map(|&n| {
            let (t_emcy, _, _) = frames
                .iter()
                .find(|(t, id, d)| {
                    *t > last_hb && *id == 0x080 + u16::from(n) && d[..2] == [0x30, 0x81]
                })
                .unwrap_or_else(|| panic!("node {n}: no EMCY 0x8130 after the host stopped"));
            let words = frames
                .iter()
                .filter(|(t, id, d)| t >= t_emcy && *id == 0x280 + u16::from(n) && d.len() >= 2)
                .map(|(_, _, d)| u16::from_le_bytes([d[0], d[1]]))
                .collect();
            (n, *t_emcy - last_hb, words)
        })
        .collect()
}

#[tokio::test(start_paused = true)]
async fn every_drive_quick_stops_itself_when_the_host_goes_quiet() {
    let mut b = Bench::enabled(Options {
        pacing: Pacing::RealTime,
        sim: SimKind::RealTime { drop_rate: 0.0 },
        monitor: true,
        ..Options::default()
    })
    .await;
    let timeout_ms = b.leader.config().heartbeat.host_timeout_ms;
    let host_id = b.leader.config().heartbeat.host_node_id;
    let nodes = |c: &tether_drivers::cia402::RigBusConfig| -> [u8; 6] {
        core::array::from_fn(|i| c.axes[i].node_id)
    };
    let (lnodes, fnodes) = (nodes(b.leader.config()), nodes(b.follower.config()));
    // Half a second of the record phase: both rigs moving when the host dies.
    b.plan.phase_duration_s = 0.5;
    let mut teleop = Teleop::record(b.model.clone(), PERIOD_S);
    run_phase(
        &mut b.leader,
        &mut b.follower,
        &mut teleop,
        &b.plan,
        &mut Watch::new(),
    )
    .await
    .expect("the record phase runs");
    // Mid-motion the host stalls on the leader bus (it keeps its endpoint and sends
    // nothing) and dies on the follower bus (its endpoint leaves the bus).
    let Bench {
        leader,
        follower,
        lsim,
        fsim,
        lmon,
        fmon,
        ..
    } = b;
    let _stalled = leader;
    drop(follower);
    tokio::time::sleep(Duration::from_millis(u64::from(timeout_ms) + 300)).await;
    let (lrig, _) = lsim.stop().await;
    let (frig, _) = fsim.stop().await;
    for (name, mon, ids, rig_brakes) in [
        ("leader", lmon.unwrap(), lnodes, lrig.brakes()),
        ("follower", fmon.unwrap(), fnodes, frig.brakes()),
    ] {
        for (node, after, words) in host_loss_on(&frames(&mon), ids, host_id) {
            let ms = after.as_secs_f64() * 1e3;
            eprintln!("{name} node {node}: EMCY 0x8130 {ms:.2} ms after the last host heartbeat");
            // Within the configured 0x1016 time, give or take one runner slice (0.5 ms).
            assert!(
                (f64::from(timeout_ms) - 0.6..=f64::from(timeout_ms) + 0.6).contains(&ms),
                "{name} node {node}: {ms} ms"
            );
            // Quick stop active (0x07 under mask 0x6F) while the ramp runs — a ramp shorter
            // than the status TPDO's inhibit time (4 ms) is not reported — then Switch on
            // disabled (0x40) for good.
            let off = words
                .iter()
                .position(|w| w & 0x4F == 0x40)
                .unwrap_or_else(|| panic!("{name} node {node}: never disabled: {words:04X?}"));
            assert!(
                words[..off].iter().all(|w| matches!(w & 0x6F, 0x27 | 0x07)),
                "{name} node {node}: {words:04X?}"
            );
            assert!(
                words[off..].iter().all(|w| w & 0x4F == 0x40),
                "{name} node {node} left Switch on disabled: {words:04X?}"
            );
            let ramp = words.iter().any(|w| w & 0x6F == 0x07);
            eprintln!("{name} node {node}: quick stop reported: {ramp}");
        }
        assert_eq!(rig_brakes, 0x3F, "{name}: every brake holds");
    }
    for i in 0..6 {
        assert!(lrig.plant().motor_speed_rad_s(i).abs() < 1e-9);
        assert!(frig.plant().motor_speed_rad_s(i).abs() < 1e-9);
        let sw = |r: &tether_firmware_sim::drive::DriveFirmware<_>| {
            r.node().od().read_u16(0x6041, 0).unwrap()
        };
        assert_eq!(sw(&lrig.drives()[i]) & 0x4F, 0x40);
        assert_eq!(sw(&frig.drives()[i]) & 0x4F, 0x40);
    }
}
