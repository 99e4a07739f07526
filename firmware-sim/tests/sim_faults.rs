//! Fault injection from the sim rig description (what `--silent-node`, `--encoder-stuck`
//! and `--over-current` add): the drives react on the bus as real ones would.

mod support;

use support::Bench;
use tether_canopen::emcy::EmcyCode;
use tether_canopen::master::MasterEvent;
use tether_firmware_sim::sim::config::{BuiltRig, FaultPlan, RigKind, SimRigConfig, TimedNode};
use tether_hal::time::Duration;
use tether_hal::Instant;
use tether_models::plant::Plant;
use tether_models::puma::FollowerPlant;
use tether_models::stewart::LeaderPlant;

const SYNC: Option<Duration> = Some(Duration::from_millis(1));

fn leader_with(faults: FaultPlan) -> Bench<LeaderPlant> {
    let mut c = SimRigConfig::builtin(RigKind::Leader).unwrap();
    c.add_faults(&faults).unwrap();
    match c.build().unwrap() {
        BuiltRig::Leader(rig) => Bench::new(rig),
        BuiltRig::Follower(_) => unreachable!(),
    }
}

fn follower_with(faults: FaultPlan) -> Bench<FollowerPlant> {
    let mut c = SimRigConfig::builtin(RigKind::Follower).unwrap();
    c.add_faults(&faults).unwrap();
    match c.build().unwrap() {
        BuiltRig::Follower(rig) => Bench::new(rig),
        BuiltRig::Leader(_) => unreachable!(),
    }
}

fn at(node: u8, at_s: f64) -> Vec<TimedNode> {
    vec![TimedNode { node, at_s }]
}

fn emcy_codes<P: Plant>(b: &Bench<P>, id: u8) -> Vec<(Instant, u16)> {
    b.events
        .iter()
        .filter_map(|(t, e)| match e {
            MasterEvent::Emcy { node, msg } if node.raw() == id && msg.code != 0 => {
                Some((*t, msg.code))
            }
            _ => None,
        })
        .collect()
}

#[test]
fn a_silent_node_stops_its_heartbeat_at_the_given_time() {
    let mut b = leader_with(FaultPlan {
        silent: at(3, 0.25),
        ..FaultPlan::default()
    });
    b.nmt_start_all();
    b.run_for(Duration::from_millis(600), SYNC);
    let beats = |id: u16| -> Vec<f64> {
        b.from_drives
            .iter()
            .filter(|(_, f)| f.id() == 0x700 + id && f.data() == [0x05])
            .map(|(t, _)| t.as_secs_f64())
            .collect()
    };
    let three = beats(3);
    assert_eq!(three, [0.1, 0.2], "node 3 beats until 0.25 s, then nothing");
    assert_eq!(beats(4).len(), 6, "the others go on");
    // Its TPDOs stop too, and its axis is braked (a dead drive's brake holds).
    let late_tpdo = b
        .from_drives
        .iter()
        .any(|(t, f)| t.as_secs_f64() > 0.26 && f.id() == 0x183);
    assert!(!late_tpdo);
    assert_ne!(b.rig.brakes() & (1 << 2), 0);
}

/// On the follower's waist: with the encoder frozen the speed loop drives the motor
/// towards its no-load speed, and the waist's Coulomb friction keeps the current above
/// the firmware's plausibility threshold (10 % of rated) while no count moves.
#[test]
fn a_stuck_encoder_leads_to_an_encoder_emcy_and_fault() {
    let mut b = follower_with(FaultPlan {
        encoder_stuck: at(1, 0.02),
        ..FaultPlan::default()
    });
    b.nmt_start_all();
    b.write_ok(1, 0x6060, 0, &[9]); // CSV
    b.enable(1);
    let v = (100.0 * 16384.0 / std::f64::consts::TAU) as i32;
    b.write_ok(1, 0x60FF, 0, &v.to_le_bytes());
    b.run_for(Duration::from_millis(150), SYNC);
    let codes = emcy_codes(&b, 1);
    let (t, code) = *codes.first().expect("an EMCY from node 1");
    assert_eq!(code, EmcyCode::IncrementalEncoder as u16);
    assert!(
        t.as_secs_f64() > 0.07,
        "not before the 50 ms plausibility window: {t:?}"
    );
    assert_eq!(b.read_u16(1, 0x6041) & 0x4F, 0x08, "fault");
    assert_eq!(b.read_u16(1, 0x603F), 0x7305);
}

#[test]
fn an_over_current_injection_trips_the_drive() {
    let mut b = leader_with(FaultPlan {
        over_current: at(5, 0.01),
        ..FaultPlan::default()
    });
    b.nmt_start_all();
    b.enable(5);
    b.run_for(Duration::from_millis(20), SYNC);
    let codes = emcy_codes(&b, 5);
    assert_eq!(
        codes.first().map(|c| c.1),
        Some(EmcyCode::OverCurrentContinuous as u16),
        "{codes:?}"
    );
    assert!(emcy_codes(&b, 4).is_empty(), "only node 5");
}
