//! PDOs on a slave node: default mappings on SYNC, remapping through SDO with the CiA 301
//! procedure and its abort codes, dummy entries, transmission types and timers.

mod support;

use support::rig::*;
use tether_canopen::cob::PdoNum;
use tether_canopen::emcy::{EmcyCode, EmcyMessage};
use tether_canopen::nmt::NmtCommand;
use tether_canopen::pdo::{Direction, MapEntry, COB_INVALID};
use tether_canopen::sdo::{ObjectAddr, SdoClientEvent, SdoFailure};
use tether_canopen::slave::Event;
use tether_canopen::{AbortCode, CanMsg};
use tether_hal::time::Duration;

fn ok(e: SdoClientEvent) {
    assert!(matches!(e, SdoClientEvent::WriteDone { .. }), "{e:?}");
}

fn aborted(e: SdoClientEvent, code: AbortCode) {
    match e {
        SdoClientEvent::Failed {
            error: SdoFailure::ServerAbort(raw),
            ..
        } => assert_eq!(AbortCode::try_from(raw), Ok(code)),
        other => panic!("expected {code}, got {other:?}"),
    }
}

fn rpdo1(cw: u16, target: i32) -> CanMsg {
    let mut d = [0u8; 6];
    d[..2].copy_from_slice(&cw.to_le_bytes());
    d[2..].copy_from_slice(&target.to_le_bytes());
    CanMsg::new(0x203, &d).unwrap()
}

#[test]
fn rpdo_latched_until_sync_and_tpdo_sampled_at_sync() {
    let mut r = Rig::new();
    r.nmt(NmtCommand::Start);
    r.node.od_mut().write_u16(0x6041, 0, 0x0237).unwrap();
    r.node.od_mut().write_i32(0x6064, 0, -42).unwrap();
    r.clear();
    r.send(rpdo1(0x0F, 5000));
    assert_eq!(
        r.node.od().read_i32(0x607A, 0),
        Ok(0),
        "latched, not applied"
    );
    assert!(r.events.is_empty());
    r.send(rpdo1(0x0F, 6000)); // a newer one replaces the latch
    r.sync();
    assert_eq!(r.node.od().read_i32(0x607A, 0), Ok(6000));
    assert_eq!(r.node.od().read_u16(0x6040, 0), Ok(0x0F));
    assert_eq!(
        r.events,
        [
            Event::RpdoApplied { pdo: PdoNum::P1 },
            Event::Sync { counter: None }
        ]
    );
    let t = r.sent_with_id(0x183);
    assert_eq!(t.len(), 1);
    assert_eq!(t[0].data(), &[0x37, 0x02, 0xD6, 0xFF, 0xFF, 0xFF]);
    // No RPDO since: the next SYNC applies nothing.
    r.clear();
    r.sync();
    assert_eq!(r.events, [Event::Sync { counter: None }]);
}

#[test]
fn short_rpdo_is_dropped_with_emcy_8210() {
    let mut r = Rig::new();
    r.nmt(NmtCommand::Start);
    r.clear();
    r.send(CanMsg::new(0x203, &[0x0F, 0, 1, 2]).unwrap());
    r.sync();
    assert!(r
        .events
        .contains(&Event::RpdoLengthError { pdo: PdoNum::P1 }));
    assert!(!r
        .events
        .iter()
        .any(|e| matches!(e, Event::RpdoApplied { .. })));
    let emcy = r.sent_with_id(0x083);
    assert_eq!(
        EmcyMessage::decode(&emcy[0]).unwrap().known_code(),
        Some(EmcyCode::PdoLengthError)
    );
}

#[test]
fn remap_tpdo1_with_the_cia_301_procedure() {
    let mut r = Rig::new();
    // 1. disable, 2. clear, 3. entries, 4. count, 5. enable.
    ok(r.write_u32(0x1800, 1, COB_INVALID | 0x183));
    ok(r.write_u8(0x1A00, 0, 0));
    ok(r.write_u32(0x1A00, 1, POS));
    ok(r.write_u32(0x1A00, 2, VEL));
    ok(r.write_u8(0x1A00, 0, 2));
    ok(r.write_u32(0x1800, 1, 0x183));
    let cfg = r.node.pdo_config(Direction::Tx, PdoNum::P1).unwrap();
    assert_eq!(
        cfg.mapped(),
        &[MapEntry::from_raw(POS), MapEntry::from_raw(VEL)]
    );
    r.nmt(NmtCommand::Start);
    r.node.od_mut().write_i32(0x6064, 0, 0x0102_0304).unwrap();
    r.node.od_mut().write_i32(0x606C, 0, -1).unwrap();
    r.clear();
    r.sync();
    assert_eq!(
        r.sent_with_id(0x183)[0].data(),
        &[4, 3, 2, 1, 0xFF, 0xFF, 0xFF, 0xFF]
    );
}

#[test]
fn remap_abort_codes() {
    let mut r = Rig::new();
    // While the PDO is valid.
    aborted(r.write_u8(0x1A00, 0, 0), AbortCode::UnsupportedAccess);
    aborted(r.write_u32(0x1A00, 1, POS), AbortCode::UnsupportedAccess);
    // Changing the id of a valid PDO.
    aborted(r.write_u32(0x1800, 1, 0x190), AbortCode::InvalidValue);
    ok(r.write_u32(0x1800, 1, COB_INVALID | 0x183));
    // Entry while count ≠ 0.
    aborted(r.write_u32(0x1A00, 1, POS), AbortCode::UnsupportedAccess);
    ok(r.write_u8(0x1A00, 0, 0));
    aborted(
        r.write_u32(0x1A00, 1, MapEntry::new(0x6099, 0, 32).raw()),
        AbortCode::NoSuchObject,
    );
    aborted(
        r.write_u32(0x1A00, 1, MapEntry::new(0x6060, 0, 8).raw()),
        AbortCode::NotMappable,
    );
    aborted(
        r.write_u32(0x1A00, 1, MapEntry::new(0x6064, 0, 8).raw()),
        AbortCode::NotMappable,
    );
    for k in 1..=3 {
        ok(r.write_u32(0x1A00, k, POS));
    }
    aborted(r.write_u8(0x1A00, 0, 3), AbortCode::MappingTooLong);
    aborted(r.write_u8(0x1A00, 0, 9), AbortCode::ValueTooHigh);
    // Operational: no mapping change at all.
    r.nmt(NmtCommand::Start);
    aborted(r.write_u8(0x1A00, 0, 2), AbortCode::DeviceState);
    // A statusword (read-only) cannot go into an RPDO.
    r.nmt(NmtCommand::EnterPreOperational);
    ok(r.write_u32(0x1400, 1, COB_INVALID | 0x203));
    ok(r.write_u8(0x1600, 0, 0));
    aborted(r.write_u32(0x1600, 1, SW), AbortCode::NotMappable);
    // Reserved and RTR transmission types.
    aborted(r.write_u8(0x1800, 2, 250), AbortCode::InvalidValue);
    aborted(r.write_u8(0x1800, 2, 253), AbortCode::InvalidValue);
}

#[test]
fn dummy_entries_pick_this_axis_out_of_a_shared_frame() {
    let mut r = Rig::new();
    // RPDO2 (disabled by default, event-driven): [other axis' u32 | our target position].
    ok(r.write_u8(0x1601, 0, 0));
    ok(r.write_u32(0x1601, 1, MapEntry::new(0x0007, 0, 32).raw()));
    ok(r.write_u32(0x1601, 2, TPOS));
    ok(r.write_u8(0x1601, 0, 2));
    ok(r.write_u32(0x1401, 1, 0x310));
    r.nmt(NmtCommand::Start);
    r.clear();
    let mut d = [0xAAu8; 8];
    d[4..].copy_from_slice(&(-77i32).to_le_bytes());
    r.send(CanMsg::new(0x310, &d).unwrap());
    // Event-driven: applied on receipt.
    assert_eq!(r.node.od().read_i32(0x607A, 0), Ok(-77));
    assert_eq!(r.events, [Event::RpdoApplied { pdo: PdoNum::P2 }]);
}

#[test]
fn tpdo_every_second_sync() {
    let mut r = Rig::new();
    ok(r.write_u8(0x1800, 2, 2));
    r.nmt(NmtCommand::Start);
    r.clear();
    let mut pattern = Vec::new();
    for _ in 0..6 {
        let before = r.sent_with_id(0x183).len();
        r.sync();
        pattern.push(r.sent_with_id(0x183).len() > before);
    }
    assert_eq!(pattern, [false, true, false, true, false, true]);
}

#[test]
fn acyclic_sync_tpdo_goes_on_the_sync_after_a_trigger() {
    let mut r = Rig::new();
    ok(r.write_u8(0x1800, 2, 0));
    r.nmt(NmtCommand::Start);
    r.clear();
    r.sync();
    assert!(r.sent_with_id(0x183).is_empty());
    r.node.trigger_tpdo(r.time, PdoNum::P1);
    r.drain();
    assert!(r.sent_with_id(0x183).is_empty(), "waits for SYNC");
    r.sync();
    r.sync();
    assert_eq!(r.sent_with_id(0x183).len(), 1);
}

#[test]
fn event_tpdo_honours_inhibit_time_and_event_timer() {
    let mut r = Rig::new();
    // TPDO2 disabled by default, type 255: inhibit 1 ms, event timer 5 ms, velocity.
    ok(r.write_u8(0x1A01, 0, 0));
    ok(r.write_u32(0x1A01, 1, VEL));
    ok(r.write_u8(0x1A01, 0, 1));
    ok(r.write(0x1801, 3, &10u16.to_le_bytes()));
    ok(r.write(0x1801, 5, &5u16.to_le_bytes()));
    ok(r.write_u32(0x1801, 1, 0x283));
    // Inhibit time cannot change while valid.
    aborted(
        r.write(0x1801, 3, &20u16.to_le_bytes()),
        AbortCode::InvalidValue,
    );
    r.nmt(NmtCommand::Start);
    r.clear();
    let t0 = r.time;
    r.node.trigger_tpdo(r.time, PdoNum::P2);
    r.drain();
    r.advance(Duration::from_micros(300));
    r.node.trigger_tpdo(r.time, PdoNum::P2);
    r.drain();
    assert_eq!(
        r.sent_with_id(0x283).len(),
        1,
        "second held by inhibit time"
    );
    r.advance_to(t0 + Duration::from_micros(999));
    assert_eq!(r.sent_with_id(0x283).len(), 1);
    r.advance_to(t0 + Duration::from_micros(1000));
    assert_eq!(r.sent_with_id(0x283).len(), 2, "released when inhibit ends");
    // Then the event timer: 5 ms after the last transmission, periodically.
    r.advance_to(t0 + Duration::from_millis(16));
    let times: Vec<_> = r
        .sent
        .iter()
        .filter(|(_, m)| m.id() == 0x283)
        .map(|(t, _)| *t - t0)
        .collect();
    assert_eq!(times, [0, 1, 6, 11, 16].map(Duration::from_millis).to_vec());
}

#[test]
fn cob_id_and_mapping_survive_a_read_back() {
    let mut r = Rig::new();
    match r.read(0x1A00, 1) {
        SdoClientEvent::ReadDone { addr, data } => {
            assert_eq!(addr, ObjectAddr::new(0x1A00, 1));
            assert_eq!(data.as_u32(), Some(SW));
        }
        e => panic!("{e:?}"),
    }
    match r.read(0x1400, 1) {
        SdoClientEvent::ReadDone { data, .. } => assert_eq!(data.as_u32(), Some(0x203)),
        e => panic!("{e:?}"),
    }
}
