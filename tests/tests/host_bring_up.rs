//! Bring-up of the CiA 402 axis driver against six real drive firmwares on the in-process
//! lock-step stepper: the packed layout as the drives hold it afterwards, profile and
//! identity checks, silent nodes, and the frame budget against the traffic it predicts.

use std::sync::Arc;
use std::time::Duration;

use tether_drivers::cia402::{
    bring_up, BringUpError, Cia402Rig, ExpectedIdentity, RigBusConfig, Step,
};
use tether_firmware_sim::sim::rig::AxisFaults;
use tether_firmware_sim::sim::stepped::SteppedBus;
use tether_hal::axis::{DriveState, MotorDrive};
use tether_hal::cycle::ControlCycle;
use tether_models::stewart::LeaderPlant;
use tether_tests::sim::{
    frames_seen, leader_config, leader_sim, recorder, stepped_clock, stepped_with, with_rig, Seen,
    Unsettled,
};

type Bus = Arc<SteppedBus<LeaderPlant>>;

struct Setup {
    /// The host's end, and the simulator behind it.
    bus: Bus,
    /// Every frame on the bus.
    seen: Seen,
    config: RigBusConfig,
}

fn setup(faults: &[(usize, AxisFaults)]) -> Setup {
    let mut rig = leader_sim();
    for &(axis, f) in faults {
        rig.set_faults(axis, f);
    }
    let config = leader_config(rig.plant());
    let (tap, seen) = recorder();
    Setup {
        bus: stepped_with("leader", rig, Some(tap)),
        seen,
        config,
    }
}

async fn up(s: Setup) -> (Cia402Rig<Bus>, Bus) {
    let rig = bring_up(s.bus.clone(), s.config, stepped_clock(&s.bus))
        .await
        .expect("bring-up");
    (rig, s.bus)
}

fn u32_of(d: &tether_canopen::sdo::SdoData) -> u32 {
    d.as_u32().expect("1 to 4 bytes")
}

#[tokio::test(start_paused = true)]
async fn six_nodes_come_up_with_the_packed_layout() {
    let (mut rig, sim) = up(setup(&[])).await;
    for a in rig.axes() {
        assert_eq!(a.status().state, DriveState::Disabled, "nothing enabled");
    }
    // Read the mapping back through SDO while cycling: what bring-up wrote is what the
    // drives hold.
    for axis in 0..6 {
        let node = axis as u32 + 1;
        let pair_first = (axis & !1) as u32 + 1;
        let r = |index, sub| (index, sub);
        let mut read = Vec::new();
        for (index, sub) in [
            r(0x1400, 1),
            r(0x1400, 2),
            r(0x1600, 0),
            r(0x1600, 1),
            r(0x1600, 2),
            r(0x1401, 1),
            r(0x1401, 2),
            r(0x1601, 1),
            r(0x1402, 1),
            r(0x1800, 1),
            r(0x1800, 2),
            r(0x1A00, 1),
            r(0x1A00, 2),
            r(0x1801, 2),
            r(0x1801, 3),
            r(0x1801, 5),
            r(0x1A01, 0),
            r(0x1803, 1),
            r(0x1006, 0),
            r(0x1017, 0),
            r(0x1016, 1),
            r(0x6061, 0),
        ] {
            let d = rig.sdo_read(axis, index, sub).await.expect("SDO read");
            read.push(u32_of(&d));
        }
        let (target, dummy) = (0x607A_0020, 0x0004_0020);
        let rpdo1 = if axis % 2 == 0 {
            [target, dummy]
        } else {
            [dummy, target]
        };
        assert_eq!(
            read,
            [
                0x200 + pair_first,
                1,
                2,
                rpdo1[0],
                rpdo1[1],
                0x300 + node,
                255,
                0x6040_0010,
                0x8000_0400 + node,
                // Bit 30 (no RTR) stays set whatever bring-up writes: the drives answer no
                // remote frames.
                0x4000_0180 + node,
                1,
                0x6064_0020,
                0x606C_0020,
                255,
                40,
                10,
                3,
                0xC000_0480 + node,
                2000,
                50,
                (0x7F << 16) | 200,
                8,
            ],
            "node {node}"
        );
    }
    assert_eq!(rig.stats().missing_feedback, 0, "no TPDO lost meanwhile");
    drop(sim);
}

#[tokio::test(start_paused = true)]
async fn the_frame_budget_matches_the_traffic() {
    let (mut rig, bus) = up(setup(&[])).await;
    // Steady state: disabled drives hold, nothing changes. Count over a multiple of every
    // period in the layout (10 ms status timer, 50 ms heartbeats, 50-cycle refresh).
    for _ in 0..50 {
        rig.cycle().await.unwrap();
    }
    let before = bus.wire_stats().tx_frames;
    let cycles = 500u64;
    for _ in 0..cycles {
        let r = rig.cycle().await.unwrap();
        assert_eq!(r.missing_feedback, 0);
    }
    let frames = (bus.wire_stats().tx_frames - before) as f64 / cycles as f64;
    let budget = rig.frame_budget();
    let predicted: f64 = budget.iter().map(|b| b.per_cycle).sum();
    eprintln!("frames per cycle: measured {frames:.3}, budget {predicted:.3}");
    for b in &budget {
        eprintln!(
            "  {:<45} {} bytes  {:.3}/cycle",
            b.name, b.data_len, b.per_cycle
        );
    }
    assert!(
        (frames - predicted).abs() < 0.02 * predicted,
        "measured {frames} vs budget {predicted}"
    );
}

#[tokio::test(start_paused = true)]
async fn a_wrong_vendor_id_is_refused_naming_node_and_values() {
    let mut s = setup(&[]);
    s.config.identity = Some(ExpectedIdentity {
        vendor_id: 0x1234_5678,
        product_code: 0x0000_0402,
    });
    let e = match bring_up(s.bus.clone(), s.config, stepped_clock(&s.bus)).await {
        Err(e) => e,
        Ok(_) => panic!("a foreign drive was accepted"),
    };
    let msg = e.to_string();
    eprintln!("{msg}");
    assert!(
        matches!(
            e,
            BringUpError::Mismatch {
                node: 1,
                step: Step::Identity,
                ..
            }
        ),
        "{e:?}"
    );
    assert!(msg.contains("expected vendor id 0x12345678"), "{msg}");
    assert!(msg.contains("found vendor id 0x54455448"), "{msg}");
    // Nothing was configured: the drives still have their own mapping (RPDO1 cw + target).
    let d = with_rig(&s.bus, |r| r.drives()[0].node().od().read_u8(0x1600, 0)).unwrap();
    assert_eq!(d, 2);
    let rpdo1_entry = with_rig(&s.bus, |r| r.drives()[0].node().od().read_u32(0x1600, 1)).unwrap();
    assert_eq!(rpdo1_entry, 0x6040_0010, "default mapping untouched");
}

#[tokio::test(start_paused = true)]
async fn a_silent_node_is_named_at_boot_up_and_at_its_first_sdo() {
    let silent = AxisFaults {
        silent: true,
        ..Default::default()
    };
    let s = setup(&[(2, silent)]);
    let e = match bring_up(s.bus.clone(), s.config, stepped_clock(&s.bus)).await {
        Err(e) => e,
        Ok(_) => panic!("a dead node was accepted"),
    };
    eprintln!("{e}");
    assert!(
        matches!(&e, BringUpError::Silent { nodes, step: Step::ResetCommunication, .. } if nodes == &[3]),
        "{e:?}"
    );
    // Without the reset, the first SDO to node 3 times out.
    let mut s = setup(&[(2, silent)]);
    s.config.bring_up.reset_communication = false;
    let attempts = u32::from(s.config.sdo_retries) + 1;
    let t0 = tokio::time::Instant::now();
    let host = Unsettled(s.bus.clone());
    let e = match bring_up(host, s.config, stepped_clock(&s.bus)).await {
        Err(e) => e,
        Ok(_) => panic!("a dead node was accepted"),
    };
    let msg = e.to_string();
    eprintln!("{msg}");
    assert!(
        matches!(
            e,
            BringUpError::Sdo {
                node: 3,
                step: Step::DeviceType,
                failure: tether_canopen::sdo::SdoFailure::Timeout,
                ..
            }
        ),
        "{e:?}"
    );
    assert!(msg.contains("node 3") && msg.contains("0x1000:0"), "{msg}");
    let waited = t0.elapsed();
    let each = Duration::from_millis(200);
    assert!(
        waited >= each * attempts && waited < each * (attempts + 1),
        "waited the 200 ms SDO timeout once per attempt ({attempts}): {waited:?}"
    );
    let asked = frames_seen(&s.seen)
        .iter()
        .filter(|(_, id, d)| *id == 0x603 && d.first().is_some_and(|b| b >> 5 != 4))
        .count();
    assert_eq!(asked, attempts as usize, "one SDO request per attempt");
}

#[tokio::test(start_paused = true)]
async fn a_cycle_period_the_drives_cannot_step_is_refused_naming_node_and_object() {
    // The drives run their loops in 100 µs steps (0x2004:1): 2050 µs falls between two.
    let mut s = setup(&[]);
    s.config.cycle_period_us = 2050;
    let e = match bring_up(s.bus.clone(), s.config, stepped_clock(&s.bus)).await {
        Err(e) => e,
        Ok(_) => panic!("a cycle period between two loop steps was accepted"),
    };
    let msg = e.to_string();
    eprintln!("{msg}");
    assert!(
        matches!(
            e,
            BringUpError::Sdo {
                node: 1,
                step: Step::Communication,
                failure: tether_canopen::sdo::SdoFailure::ServerAbort(0x0609_0030),
                ..
            }
        ),
        "{e:?}"
    );
    assert!(msg.contains("0x1006:0"), "{msg}");
    let stored = with_rig(&s.bus, |r| r.drives()[0].node().od().read_u32(0x1006, 0)).unwrap();
    assert_eq!(stored, 0, "the refused period was not stored");
}
