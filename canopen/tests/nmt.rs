//! NMT on a slave node: boot-up, state changes, what each state allows, and the resets.

mod support;

use support::rig::{Rig, NODE};
use support::*;
use tether_canopen::nmt::{self, NmtCommand, NmtState, Target};
use tether_canopen::sdo::SdoClientEvent;
use tether_canopen::slave::Event;
use tether_canopen::CanMsg;
use tether_hal::time::Duration;

#[test]
fn boot_up_message_then_pre_operational() {
    let mut r = Rig::unbooted();
    assert_eq!(r.node.nmt_state(), NmtState::BootUp);
    // Nothing is processed before boot: no SDO answer, no timers.
    r.send(CanMsg::new(0x603, &[0x40, 0, 0x10, 0, 0, 0, 0, 0]).unwrap());
    assert!(r.sent.is_empty());
    assert_eq!(r.node.poll_timeout(), None);
    r.node.boot(r.time);
    r.drain();
    assert_eq!(r.sent_with_id(0x703).len(), 1);
    assert_eq!(r.sent_with_id(0x703)[0].data(), &[0x00]);
    assert_eq!(r.node.nmt_state(), NmtState::PreOperational);
}

#[test]
fn state_changes_are_events_and_target_filtering_works() {
    let mut r = Rig::new();
    r.nmt(NmtCommand::Start);
    assert_eq!(
        r.events,
        [Event::NmtStateChanged {
            from: NmtState::PreOperational,
            to: NmtState::Operational
        }]
    );
    r.clear();
    r.send(nmt::encode_command(
        NmtCommand::Stop,
        Target::Node(node(NODE + 1)),
    ));
    assert_eq!(r.node.nmt_state(), NmtState::Operational, "not for us");
    r.send(nmt::encode_command(NmtCommand::Stop, Target::All));
    assert_eq!(r.node.nmt_state(), NmtState::Stopped);
    r.send(nmt::encode_command(
        NmtCommand::EnterPreOperational,
        Target::All,
    ));
    assert_eq!(r.node.nmt_state(), NmtState::PreOperational);
    // Malformed NMT frames are ignored.
    r.send(CanMsg::new(0x000, &[0x33, NODE]).unwrap());
    r.send(CanMsg::new(0x000, &[0x01]).unwrap());
    assert_eq!(r.node.nmt_state(), NmtState::PreOperational);
    assert_eq!(r.events.len(), 2);
}

#[test]
fn stopped_node_answers_only_nmt_and_keeps_its_heartbeat() {
    let mut r = Rig::new();
    assert!(matches!(
        r.write(0x1017, 0, &100u16.to_le_bytes()),
        SdoClientEvent::WriteDone { .. }
    ));
    r.nmt(NmtCommand::Start);
    r.nmt(NmtCommand::Stop);
    r.clear();
    // SDO: no answer (the client times out).
    let e = r.read(0x1000, 0);
    assert!(matches!(e, SdoClientEvent::Failed { .. }), "{e:?}");
    assert!(r.sent_with_id(0x583).is_empty());
    // SYNC: no TPDO, no event.
    r.sync();
    assert!(r.sent_with_id(0x183).is_empty());
    assert!(!r.events.iter().any(|e| matches!(e, Event::Sync { .. })));
    // Heartbeat carries "stopped".
    r.advance(Duration::from_millis(250));
    let hb = r.sent_with_id(0x703);
    assert!(!hb.is_empty());
    assert!(hb.iter().all(|m| m.data() == [0x04]));
    r.nmt(NmtCommand::Start);
    assert!(matches!(r.read(0x1000, 0), SdoClientEvent::ReadDone { .. }));
}

#[test]
fn pdos_run_only_in_operational() {
    let mut r = Rig::new();
    r.sync();
    assert!(
        r.sent_with_id(0x183).is_empty(),
        "no TPDO in pre-operational"
    );
    assert!(
        r.events.contains(&Event::Sync { counter: None }),
        "SYNC still seen"
    );
    r.send(CanMsg::new(0x203, &[0x0F, 0, 1, 0, 0, 0]).unwrap());
    r.sync();
    assert_eq!(r.node.od().read_u16(0x6040, 0), Ok(0), "RPDO ignored");
    r.nmt(NmtCommand::Start);
    r.sync();
    assert_eq!(r.sent_with_id(0x183).len(), 1);
}

#[test]
fn reset_communication_restores_the_communication_area_only() {
    let mut r = Rig::new();
    r.write(0x1017, 0, &100u16.to_le_bytes());
    r.node.od_mut().write_i32(0x607A, 0, 1234).unwrap();
    r.nmt(NmtCommand::Start);
    r.clear();
    r.nmt(NmtCommand::ResetCommunication);
    assert_eq!(r.events, [Event::ResetCommunication]);
    assert_eq!(
        r.sent_with_id(0x703).first().map(|m| m.data().to_vec()),
        Some(vec![0])
    );
    assert_eq!(r.node.nmt_state(), NmtState::PreOperational);
    assert_eq!(r.node.od().read_u16(0x1017, 0), Ok(0));
    assert_eq!(r.node.od().read_i32(0x607A, 0), Ok(1234));
    // Heartbeat production stopped with 0x1017 back at 0.
    r.clear();
    r.advance(Duration::from_millis(500));
    assert!(r.sent_with_id(0x703).is_empty());
}

#[test]
fn reset_node_restores_everything() {
    let mut r = Rig::new();
    r.node.od_mut().write_i32(0x607A, 0, 1234).unwrap();
    r.write_u32(0x1800, 1, 0x8000_0183);
    r.clear();
    r.send(nmt::encode_command(NmtCommand::ResetNode, Target::All));
    assert_eq!(r.events, [Event::ResetNode]);
    assert_eq!(r.node.od().read_i32(0x607A, 0), Ok(0));
    assert_eq!(r.node.od().read_u32(0x1800, 1), Ok(0x183));
    assert_eq!(r.sent_with_id(0x703).len(), 1);
}
